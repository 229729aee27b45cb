"""Algorithm A as a recorded, pluggable stage (``[prior] warm_start``, ``Task.warm_start``) and a
task's data files as part of a run's identity (``Task.fingerprint``); running a task that is not
registered, by its importable reference, from Python and from the CLI."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import custom_tasks
import numpy as np
import pytest

from pac_certify import InvalidInputError, experiment_config, run_experiment
from pac_certify.config import resolve_config
from pac_certify.pipeline import WarmStartUnit
from pac_certify.pipeline.units import params_sha256
from simulators.toy import ToyTask

TESTS = Path(__file__).parent
SMALL = {
    "prior": {"m": 3, "l": 8},
    "es": {"iterations": 4},
    "real": {"n_envs": 60, "n_test": 40},
    "sweep": {"n_envs": [30]},
    "execution": {"backend": "serial", "chunk_size": 32},
}
WARM = resolve_config(
    {
        "task": "toy",
        "preset": "smoke",
        **SMALL,
        "prior": {**SMALL["prior"], "warm_start": True},
        "sweep": {"generator": {"n_discs": [2]}, "n_envs": [30]},
    },
    presets=ToyTask().presets(),
)


def _manifest_keys(root):
    return [json.loads(line)["key"] for line in (root / "manifest.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    root = tmp_path_factory.mktemp("warm") / "run"
    custom_tasks.WARM_START_CALLS.clear()
    result = run_experiment(WARM, root, task_factory=custom_tasks.SpyToy, progress=False)
    return root, result, list(custom_tasks.WARM_START_CALLS)


def test_the_hook_sees_only_each_generator_point_before_any_real_environment(warm):
    root, _, calls = warm
    assert calls == [{"n_discs": 4}, {"n_discs": 2}]  # once per point, generator keys only
    assert [f.name for f in dataclasses.fields(WarmStartUnit)] == ["key", "task", "generator"]
    keys = _manifest_keys(root)
    real = keys.index("file:envs/real.json")
    assert keys.index("prior/p0/warm_start") < real
    assert keys.index("prior/p1/warm_start") < real
    assert keys.index("file:prior/index.json") < real


def test_es_starts_from_the_warm_start_of_each_point_and_the_baseline_from_the_first(warm):
    root, result, _ = warm
    task = ToyTask()
    index = json.loads((root / "prior" / "index.json").read_text())
    expected = [task.warm_start(g) for g in ({"n_discs": 4}, {"n_discs": 2})]
    for p, start in enumerate(expected):
        with np.load(root / "prior" / f"p{p}" / "warm_start.npz", allow_pickle=False) as npz:
            assert npz["params"].tobytes() == start.params.tobytes()
        record = index["points"][p]["warm_start"]
        assert (record["sha256"], record["description"]) == (start.sha256, start.description)
        # the loss of ES's first iterate μ_0 on dataset i is the warm start's loss on it
        datasets = json.loads((root / "prior" / f"p{p}" / "datasets.json").read_text())
        for i, dataset in enumerate(datasets):
            costs = task.evaluate(start.params[None, :], dataset)[0]
            loss = math.fsum(costs.tolist()) / len(dataset)
            assert result.tables.es_initial_losses[p][i] == loss
        theta0 = task.evaluate(task.initial_params()[None, :], datasets[0])[0].mean()
        assert result.tables.es_initial_losses[p][0] != pytest.approx(theta0)
    with np.load(root / "units" / "baseline" / "N30" / "es" / "0.npz") as npz:
        assert str(npz["start_sha256"]) == params_sha256(expected[0].params)


def test_the_certificate_records_algorithm_a(warm):
    root, result, _ = warm
    algorithm = json.loads((root / "certificate.json").read_text())["provenance"]["algorithm"]
    assert algorithm["es"]["iterations"] == 4
    assert "warm start" in algorithm["start"]
    assert algorithm["es"]["select"] == "best"  # A may return the warm start itself
    assert "Ŝ_i" in algorithm["output"]
    assert "t = 0 is the start" in algorithm["output"]
    assert [w["generator"] for w in algorithm["warm_starts"]] == [{"n_discs": 4}, {"n_discs": 2}]
    first = ToyTask().warm_start({"n_discs": 4})
    assert algorithm["warm_starts"][0]["sha256"] == first.sha256
    assert algorithm["warm_starts"][0]["params_sha256"] == params_sha256(first.params)
    assert result.bound >= result.test_cost


def test_a_rerun_reuses_the_warm_starts(warm):
    root, result, _ = warm
    custom_tasks.WARM_START_CALLS.clear()
    again = run_experiment(WARM, root, task_factory=custom_tasks.SpyToy, progress=False)
    assert custom_tasks.WARM_START_CALLS == []
    assert again.units["computed"] == 0
    assert again.bound == result.bound


def test_warm_start_true_on_a_task_without_one_is_refused(tmp_path):
    with pytest.raises(InvalidInputError, match="has no warm start"):
        run_experiment(
            WARM, tmp_path / "r", task_factory=custom_tasks.NoWarmStartToy, progress=False
        )


# --------------------------------------------------------------------------- fingerprint


def _weighted_config(weights: Path):
    return experiment_config(
        "custom_tasks:WeightedToy",
        preset="smoke",
        overrides={
            **SMALL,
            "task_params": {"weights": str(weights)},
            "baseline": {"enabled": False},
        },
    )


def test_a_changed_task_data_file_refuses_the_resume(tmp_path):
    weights = tmp_path / "weights.bin"
    weights.write_bytes(b"trained once")
    config = _weighted_config(weights)
    assert config["task"] == "custom_tasks:WeightedToy"  # not in the registry
    phases = []
    result = run_experiment(
        config, tmp_path / "run", progress=lambda phase, done, total: phases.append(phase)
    )
    assert {"prior ES", "real costs"} <= set(phases)
    digest = hashlib.sha256(b"trained once").hexdigest()
    index = json.loads((tmp_path / "run" / "prior" / "index.json").read_text())
    assert index["task"]["fingerprint"] == {"weights": digest}
    assert result.certificate.provenance["task_fingerprint"] == {"weights": digest}
    assert run_experiment(config, tmp_path / "run", progress=False).units["computed"] == 0
    weights.write_bytes(b"trained twice")
    with pytest.raises(InvalidInputError, match=r"task_fingerprint\.weights"):
        run_experiment(config, tmp_path / "run", progress=False)


def test_cli_runs_a_task_class_that_is_not_registered(run_cli, tmp_path):
    args = ["run", "--task", "custom_tasks:WeightedToy", "--preset", "smoke", "--backend", "serial"]
    small = ["prior.m=2", "es.iterations=2", "real.n_envs=40", "real.n_test=20", "sweep.n_envs=[]"]
    for item in small:
        args += ["--set", item]
    proc = run_cli(*args, "--out", str(tmp_path / "r"), "--json", cwd=TESTS)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["task"] == "custom_tasks:WeightedToy"
    assert summary["m"] == 2
    bad = run_cli("run", "--task", "custom_tasks:Nope", "--out", str(tmp_path / "b"), cwd=TESTS)
    assert bad.returncode == 2
    assert "has no attribute 'Nope'" in bad.stderr
    assert "Traceback" not in bad.stderr
