"""The bound families in the pipeline: a task's declared ``cost_grid`` and ``[certify] family``
reach the main certificate, every sweep cell and the data-splitting baseline alike."""

from __future__ import annotations

import numpy as np
import pytest

from pac_certify import InvalidInputError, certify, experiment_config, run_experiment
from pac_certify.certification import data_splitting_baseline
from pac_certify.config import resolve_config

GRID = tuple(k / 12 for k in range(13))
SMALL = {
    "prior": {"m": 3, "l": 6},
    "es": {"iterations": 2, "pairs": 2},
    "real": {"n_envs": 80, "n_test": 20},
    "sweep": {"generator": {}, "n_envs": [40]},
    "execution": {"backend": "serial", "chunk_size": 32},
}


def _run(root, task, **certify_keys):
    overrides = {**SMALL, "certify": certify_keys}
    config = experiment_config(f"custom_tasks:{task}", preset="smoke", overrides=overrides)
    return run_experiment(config, root / f"{task}{len(certify_keys)}", progress=False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("families")
    declared = _run(root, "GridToy")
    classic = _run(root, "GridToy", family="pac-bayes")
    undeclared = _run(root, "ToyTask")
    return declared, classic, undeclared


def test_a_declared_grid_makes_auto_the_families_of_certificate_cells_and_baseline(runs):
    declared, _, _ = runs
    cert = declared.certificate
    assert cert.settings["cost_grid"] == list(GRID)
    assert cert.settings["family"] == ["auto"]
    assert set(cert.delta_split) == {"pac-bayes", "split-kl", "bernstein"}
    (main,) = [p for p in declared.sweep if p.n_envs == cert.n_envs]
    assert main.bound == cert.bound  # the main cell is certified exactly as the certificate
    costs = declared.costs
    for point in declared.sweep:  # every cell: certify with the same families, on S[:N]
        want = certify(costs[:, : point.n_envs], delta=cert.delta, cost_grid=GRID)
        assert point.bound == want.bound
    baseline = cert.comparisons["data_splitting"]
    assert baseline["n_envs_bound"] < cert.n_envs


def test_the_baseline_uses_the_same_families():
    rng = np.random.default_rng(0)
    costs = rng.integers(0, 13, size=(4, 300)) / 12
    with_grid = data_splitting_baseline(costs, n_prior_envs=300, cost_grid=GRID)
    assert with_grid["bound"] == certify(costs, cost_grid=GRID).bound
    classic = data_splitting_baseline(costs, n_prior_envs=300)
    assert classic["bound"] == certify(costs).bounds["pac-bayes-kl"]["bound"]


def test_family_key_and_no_grid_keep_the_classic_certificate(runs):
    declared, classic, undeclared = runs
    for result in (classic, undeclared):
        assert result.certificate.delta_split == {"pac-bayes": result.certificate.delta}
        (main,) = [p for p in result.sweep if p.n_envs == result.certificate.n_envs]
        assert main.bound == result.certificate.bound
    assert "cost_grid" not in undeclared.certificate.settings
    assert classic.certificate.settings["family"] == ["pac-bayes"]
    # the same prior and costs: only the families differ
    assert np.array_equal(classic.costs, declared.costs)


@pytest.mark.parametrize(
    ("family", "message"),
    [
        ("bogus", "certify.family in config must be one of"),
        (["auto", 3], r"certify.family\[1\] in config must be one of"),
        ([], "must be a bound family or a list of them"),
    ],
)
def test_family_key_is_validated(family, message):
    with pytest.raises(InvalidInputError, match=message):
        resolve_config({"task": "toy", "certify": {"family": family}})


def test_a_bad_declared_grid_is_named(tmp_path):
    with pytest.raises(InvalidInputError, match="'toy': cost_grid must be strictly increasing"):
        _run(tmp_path, "BadGridToy")


def test_check_task_checks_the_declared_grid():
    import custom_tasks

    import simulators

    report = simulators.check_task(custom_tasks.GridToy(), n_envs=2)
    assert "cost_grid: None or increasing values in [0, 1] holding the costs" in report.checks
    with pytest.raises(simulators.TaskCheckError, match="'toy': cost_grid must be strictly"):
        simulators.check_task(custom_tasks.BadGridToy(), n_envs=2)


def test_a_baseline_certified_with_families_is_verified_entry_by_entry(runs):
    import copy

    from reports.verify import consistency_checks

    declared, _, _ = runs
    d = declared.certificate.to_dict()
    baseline = d["comparisons"]["data_splitting"]
    assert set(baseline["delta_split"]) == {"pac-bayes", "split-kl", "bernstein"}
    assert baseline["bound"] == baseline["bounds"][baseline["bound_kind"]]["bound"]
    failed = [c.name for c in consistency_checks(d) if not c.ok]
    assert failed == []
    for key in baseline["bounds"]:  # any recorded entry made smaller is caught
        tampered = copy.deepcopy(d)
        tampered["comparisons"]["data_splitting"]["bounds"][key]["bound"] -= 1e-3
        assert any(not c.ok and "data_splitting" in c.name for c in consistency_checks(tampered))
    tampered = copy.deepcopy(d)
    tampered["comparisons"]["data_splitting"]["bound"] -= 1e-3
    assert any(not c.ok and "data_splitting" in c.name for c in consistency_checks(tampered))
