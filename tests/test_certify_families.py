"""certify(family=...): split-kl, bernstein and auto, the cost grid, the δ split, verify."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pac_certify import InvalidInputError, certify
from pac_certify import bounds as B
from pac_certify.cli import main
from pac_certify.costs import as_cost_matrix
from pac_certify.families import MAX_INFERRED_LEVELS, plan_families
from reports.verify import verify_certificate

CREATED = "2026-01-01T00:00:00Z"
GRID12 = B.uniform_cost_grid(12)


@pytest.fixture(scope="module")
def drone_like():
    """Costs 1 − k/12 concentrated on a few levels per policy (where split-kl can win)."""
    rng = np.random.default_rng(0)
    centre = rng.uniform(0.2, 0.6, size=(8, 1))
    k = np.rint(12 * np.clip(centre + 0.05 * rng.standard_normal((8, 400)), 0, 1))
    return k / 12.0  # exactly on the float grid k/12


@pytest.fixture(scope="module")
def binary():
    rng = np.random.default_rng(1)
    return (rng.uniform(size=(12, 300)) < rng.uniform(0.05, 0.5, size=(12, 1))).astype(float)


def run(costs, **kw):
    return certify(costs, delta=0.01, created=CREATED, bound_vs_n=False, **kw)


def test_auto_on_0_1_costs_certifies_exactly_as_before(binary):
    before = run(binary).to_dict()
    for kw in (
        {"family": "auto"},
        {"family": ["auto"], "cost_grid": [0, 1]},
        {"cost_grid": [0, 1]},
    ):
        after = run(binary, **kw).to_dict()
        assert after["delta_split"] == {"pac-bayes": 0.01}
        for key in before:
            if key not in ("diagnostics", "settings"):
                assert after[key] == before[key], key
        families = after["diagnostics"]["families"]
        assert families["resolved"] == ["pac-bayes"]
        if "cost_grid" in kw:
            assert families["cost_grid_source"] == "declared"
            assert families["assumptions"] == []
        else:  # inferred: the assumption is recorded, and a warning points at it
            assert families["cost_grid_source"] == "inferred from the data"
            assert "0 and 1" in families["assumptions"][0]
            assert any("inferred" in w for w in after["diagnostics"]["warnings"])


def test_default_without_a_grid_is_unchanged(binary, drone_like):
    for costs in (binary, drone_like):
        cert = run(costs)
        assert cert.family == ("pac-bayes",)
        assert "families" not in cert.diagnostics
        assert cert.settings["family"] == ["pac-bayes"]
        assert "cost_grid" not in cert.settings


def test_auto_on_a_declared_grid_splits_delta_and_reports_every_family_at_q(drone_like):
    cert = run(drone_like, cost_grid=GRID12)  # the default with a declared grid is auto
    third = 0.01 / 3
    assert cert.delta_split == {"pac-bayes": third, "split-kl": third, "bernstein": third}
    assert cert.family == ("pac-bayes", "split-kl", "bernstein")
    assert cert.settings["family"] == ["auto"]
    assert cert.settings["cost_grid"] == GRID12.tolist()
    kinds = {e["kind"]: e for e in cert.bounds.values()}
    assert set(kinds) >= {"pac-bayes-kl", "split-kl", "unexpected-bernstein"}
    assert kinds["split-kl"]["delta"] == third
    assert kinds["unexpected-bernstein"]["delta"] == third
    assert kinds["pac-bayes-kl"]["inputs"]["delta"] == third
    # B is the smallest bound at the certified q, each recomputable from its own inputs
    assert cert.bound == min(e["bound"] for e in cert.bounds.values())
    split = kinds["split-kl"]["inputs"]
    again = B.split_kl_bound(
        split["part_emp"], split["kl"], split["n"], split["delta"], grid=split["grid"]
    )
    assert again.value == kinds["split-kl"]["bound"]
    assert split["kl"] == cert.kl  # every family at the same q
    q = np.array(cert.q)
    assert cert.emp_cost >= float(q @ drone_like.mean(axis=1)) - 1e-15
    optima = cert.diagnostics["families"]["optima"]
    assert set(optima) == {"pac-bayes", "split-kl", "bernstein"}
    assert cert.diagnostics["families"]["certified_family"] == min(
        optima, key=lambda f: optima[f]["bound"]
    )
    # on these concentrated costs split-kl wins, even paying δ/3, against kl alone at δ
    assert cert.bound_kind == "split-kl"
    assert cert.bound < run(drone_like).bound


def test_named_families_and_their_errors(drone_like, binary):
    cert = run(drone_like, family=["pac-bayes", "bernstein"])
    assert cert.delta_split == {"pac-bayes": 0.005, "bernstein": 0.005}
    assert cert.diagnostics["families"]["cost_grid_source"] is None  # no grid needed
    cert = run(drone_like, family=("pac-bayes", "occam", "split-kl"), cost_grid=GRID12)
    assert set(cert.delta_split) == {"pac-bayes", "occam", "split-kl"}
    assert math.isclose(sum(cert.delta_split.values()), 0.01)
    with pytest.raises(InvalidInputError, match="pac-bayes"):
        run(drone_like, family=["split-kl"])
    with pytest.raises(InvalidInputError, match="family"):
        run(drone_like, family=["kl-magic"])
    with pytest.raises(InvalidInputError, match=r"cost_grid.*not on the declared cost grid"):
        run(drone_like, cost_grid=[0.0, 0.5, 1.0])
    with pytest.raises(InvalidInputError, match="cost_grid"):
        run(binary, cost_grid=[0.0, 1.0, 0.5])


def test_inferred_grids():
    rng = np.random.default_rng(3)
    few = rng.choice([0.0, 0.25, 0.5], size=(3, 50))
    plan = plan_families("auto", as_cost_matrix(few), 0.03)
    assert plan.cost_grid == (0.0, 0.25, 0.5)
    assert "3 values" in plan.assumptions[0]
    many = rng.uniform(size=(3, 50))
    plan = plan_families("auto", as_cost_matrix(many), 0.03)
    assert plan.cost_grid == (0.0, 0.5, 1.0)  # the fixed ternary grid
    assert f"more than {MAX_INFERRED_LEVELS}" in plan.assumptions[0]
    constant = np.full((2, 10), 0.4)
    with pytest.raises(InvalidInputError, match="pac-bayes"):
        plan_families("split-kl", as_cost_matrix(constant), 0.1)
    plan = plan_families(["pac-bayes", "split-kl"], as_cost_matrix(constant), 0.1)
    assert plan.cost_grid == (0.4, 1.0)


def test_certificates_are_deterministic(drone_like):
    a = run(drone_like, cost_grid=GRID12).to_json()
    b = run(drone_like, cost_grid=GRID12).to_json()
    assert a == b


def test_cli_auto_with_a_cost_grid_verifies_and_catches_tampering(tmp_path, drone_like, capsys):
    np.save(tmp_path / "costs.npy", drone_like)
    out = tmp_path / "cert"
    code = main(
        ["certify", str(tmp_path / "costs.npy"), "--cost-grid", "uniform:12", "--out", str(out)]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "split-kl" in text
    assert "each family's own optimum" in text
    report = verify_certificate(out / "certificate.json")
    assert not report.failures, report.summary()  # every number re-derived; only the premise
    assert {c.name for c in report.asserted_claims} == {"prior fixed before the data"}
    data = json.loads((out / "certificate.json").read_text())
    assert data["settings"]["cost_grid"] == GRID12.tolist()
    data["bounds"]["split-kl"]["bound"] -= 0.01  # an optimistic split-kl number
    data["bound"] -= 0.01
    (out / "tampered.json").write_text(json.dumps(data))
    tampered = verify_certificate(out / "tampered.json", numbers_only=True)
    assert not tampered.ok
    assert any(c.name == "bounds.split-kl.bound" for c in tampered.failures)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--cost-grid", "uniform:x"], "--cost-grid"),
        (["--cost-grid", "0,zero"], "--cost-grid"),
        (["--cost-grid", "0,0.5"], "not on the declared cost grid"),
        (["--family", "auto,nonsense"], "family"),
    ],
)
def test_cli_bad_family_or_grid_is_one_line_exit_2(tmp_path, drone_like, capsys, args, match):
    np.save(tmp_path / "costs.npy", drone_like)
    assert main(["certify", str(tmp_path / "costs.npy"), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert match in err
