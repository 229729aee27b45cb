"""Alg. 1 up to the cost matrices: bitwise determinism across backends, resume, provenance."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pac_certify import InvalidInputError
from pac_certify.config import resolve_config
from pac_certify.executors import make_executor
from pac_certify.pipeline import RunContext, compute_costs
from pac_certify.pipeline.evaluate import baseline_setups
from pac_certify.store import RunStore, json_sha256
from simulators import RegisteredTask
from simulators.toy import ToyTask

TINY = {
    "task": "toy",
    "generator": {"n_discs": 4},
    "prior": {"m": 3, "l": 8, "seed": 11},
    "es": {"iterations": 6, "pairs": 3, "sigma": 0.3, "learning_rate": 0.1},
    "real": {"n_envs": 60, "n_test": 50, "seed": 5},
    "baseline": {"enabled": True, "prior_fraction": 0.5},
    "sweep": {"generator": {"n_discs": [2, 8]}, "n_envs": [30]},
    "execution": {"chunk_size": 16},
}
FACTORY = RegisteredTask.of("toy", {})


def _config(**changes):
    user = json.loads(json.dumps(TINY))
    for dotted, value in changes.items():
        section, key = dotted.split(".")
        user[section][key] = value
    return resolve_config(user, source="test")


def _compute(root, config, backend="serial", workers=1, executor=None):
    store = RunStore(root, config_hash=config.hash, identity=config.identity())
    try:
        if executor is not None:
            return compute_costs(
                config, task_factory=FACTORY, executor=executor, store=store
            ), store
        with make_executor(backend, workers=workers) as ex:
            return compute_costs(config, task_factory=FACTORY, executor=ex, store=store), store
    finally:
        store.close()


def _arrays(tables):
    out = {"initial_real": tables.initial_real_costs, "initial_test": tables.initial_test_costs}
    for p in range(len(tables.generator_points)):
        out[f"real{p}"] = tables.real_costs[p]
        out[f"test{p}"] = tables.test_costs[p]
    for b in tables.baseline:
        out[f"base{b.n_envs}"] = b.costs
        out[f"base_test{b.n_envs}"] = b.test_costs
    return out


def _params_hashes(tables):
    return [rec["params_sha256"] for rec in tables.prior["points"]]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("ref") / "run"
    tables, _ = _compute(root, _config())
    return root, tables


def test_shapes_and_sweep_structure(reference):
    _, tables = reference
    assert tables.generator_points == ({"n_discs": 4}, {"n_discs": 2}, {"n_discs": 8})
    assert tables.n_envs_values == (30, 60)
    for p in range(3):
        assert tables.real_costs[p].shape == (3, 60)
        assert tables.test_costs[p].shape == (3, 50)
    assert [(b.n_envs, b.n_prior, b.costs.shape) for b in tables.baseline] == [
        (30, 15, (3, 15)),
        (60, 30, (3, 30)),
    ]
    assert tables.units == {"computed": tables.units["computed"], "reused": 0, "corrupt": 0}
    # 9 prior ES + (3 points × 3 policies × (4 + 4 chunks)) + initial (4 + 4) + 6 baseline ES
    # + baseline costs: N=30 → 3 × (1 + 4), N=60 → 3 × (2 + 4)
    assert tables.units["computed"] == 9 + 72 + 8 + 6 + 15 + 18


@pytest.mark.parametrize(("backend", "workers"), [("process", 1), ("process", 2)])
def test_process_pool_matches_serial_bitwise(reference, tmp_path, backend, workers):
    _, ref = reference
    tables, _ = _compute(tmp_path / "run", _config(), backend, workers)
    for name, arr in _arrays(ref).items():
        assert np.array_equal(_arrays(tables)[name], arr), name
    assert _params_hashes(tables) == _params_hashes(ref)


def test_dask_local_cluster_matches_serial_bitwise(reference, tmp_path):
    _, ref = reference
    for workers in (2, 1):
        with make_executor("dask", workers=workers) as ex:
            assert ex.workers == workers
            # no memory limit: a worker paused at Dask's limit would stall the run silently
            limits = [w["memory_limit"] for w in ex._client.scheduler_info()["workers"].values()]
            assert limits == [0] * workers
            tables, _ = _compute(tmp_path / f"run{workers}", _config(), executor=ex)
        for name, arr in _arrays(ref).items():
            assert np.array_equal(_arrays(tables)[name], arr), (workers, name)
        assert _params_hashes(tables) == _params_hashes(ref)


def test_resume_recomputes_exactly_the_missing_and_corrupt_units(reference, tmp_path):
    ref_root, ref = reference
    root = tmp_path / "run"
    shutil.copytree(ref_root, root)
    units = root / "units"
    (units / "costs" / "p1" / "real" / "2" / "3.npz").unlink()
    (units / "baseline" / "N60" / "test" / "0" / "1.npz").unlink()
    corrupt = units / "costs" / "initial" / "test" / "0" / "2.npz"
    data = bytearray(corrupt.read_bytes())
    data[-8] ^= 0x01
    corrupt.write_bytes(bytes(data))
    tables, store = _compute(root, _config())
    assert sorted(store.stats.computed) == [
        "baseline/N60/test/0/1",
        "costs/initial/test/0/2",
        "costs/p1/real/2/3",
    ]
    # recorded in the manifest but missing or with other bytes: both count as damaged
    assert sorted(store.stats.corrupt) == sorted(store.stats.computed)
    for name, arr in _arrays(ref).items():
        assert np.array_equal(_arrays(tables)[name], arr), name
    # a second resume finds everything and computes nothing
    _, again = _compute(root, _config())
    assert again.stats.computed == []


def _rewrite_unit(root, key, change):
    """Rewrite a stored unit *and* its manifest line consistently (what a hash check alone
    cannot catch)."""
    from pac_certify.store import npz_bytes, read_npz_bytes, sha256_bytes

    path = root / "units" / f"{key}.npz"
    arrays = change(read_npz_bytes(path.read_bytes()))
    data = npz_bytes(arrays)
    path.write_bytes(data)
    manifest = root / "manifest.jsonl"
    lines = [json.loads(x) for x in manifest.read_text().splitlines()]
    for line in lines:
        if line["key"] == key:
            line["sha256"] = sha256_bytes(data)
    manifest.write_text("".join(json.dumps(x) + "\n" for x in lines))


def test_an_es_unit_damaged_after_the_prior_was_frozen_is_detected_and_restored(
    reference, tmp_path
):
    ref_root, ref = reference
    root = tmp_path / "run"
    shutil.copytree(ref_root, root)
    unit = root / "units" / "prior" / "p1" / "es" / "2.npz"
    data = bytearray(unit.read_bytes())
    data[-8] ^= 0x01  # a flipped bit: the manifest's hash no longer matches
    unit.write_bytes(bytes(data))
    (root / "units" / "prior" / "p0" / "es" / "0.npz").unlink()
    _rewrite_unit(root, "prior/p2/es/1", lambda a: a | {"mean": a["mean"] + 1.0})  # consistent
    tables, store = _compute(root, _config())
    # recomputed (A is deterministic), found equal to the frozen prior, restored
    assert sorted(store.stats.computed) == ["prior/p0/es/0", "prior/p1/es/2", "prior/p2/es/1"]
    assert "prior/p1/es/2" in store.stats.corrupt
    for name, arr in _arrays(ref).items():
        assert np.array_equal(_arrays(tables)[name], arr), name
    _, again = _compute(root, _config())
    assert again.stats.computed == []
    assert again.stats.corrupt == []


def test_a_frozen_prior_that_algorithm_a_does_not_reproduce_is_refused(reference, tmp_path):
    from pac_certify.store import npz_bytes, read_npz_bytes, sha256_bytes

    ref_root, _ = reference
    root = tmp_path / "run"
    shutil.copytree(ref_root, root)
    # the prior's params rewritten with every hash made consistent (file, manifest, index),
    # and one ES unit along with it: recomputing that unit shows the prior is not A's output
    params_file = root / "prior" / "p0" / "params.npz"
    params = read_npz_bytes(params_file.read_bytes())
    params["mean"] = params["mean"] + 0.5
    data = npz_bytes(params)
    params_file.write_bytes(data)
    index_file = root / "prior" / "index.json"
    index = json.loads(index_file.read_text())
    index["points"][0]["params_sha256"] = sha256_bytes(data)
    index_bytes = (json.dumps(index, indent=1, sort_keys=True) + "\n").encode()
    index_file.write_bytes(index_bytes)
    manifest = root / "manifest.jsonl"
    lines = [json.loads(x) for x in manifest.read_text().splitlines()]
    for line in lines:
        if line["key"] == "file:prior/p0/params.npz":
            line["sha256"] = sha256_bytes(data)
        if line["key"] == "file:prior/index.json":
            line["sha256"] = sha256_bytes(index_bytes)
    manifest.write_text("".join(json.dumps(x) + "\n" for x in lines))
    _rewrite_unit(root, "prior/p0/es/1", lambda a: a | {"mean": a["mean"] + 0.5})
    (root / "units" / "prior" / "p0" / "es" / "0.npz").unlink()  # forces the recomputation
    with pytest.raises(InvalidInputError, match="not what algorithm A computes"):
        _compute(root, _config())


def test_prior_is_frozen_and_hashed_before_real_envs(reference):
    root, tables = reference
    manifest = [json.loads(x) for x in (root / "manifest.jsonl").read_text().splitlines()]
    keys = [x["key"] for x in manifest]
    assert keys.index("file:prior/index.json") < keys.index("file:envs/real.json")
    assert keys.index("file:envs/real.json") < keys.index("costs/p0/real/0/0")
    # every prior ES unit was finished before the index, every cost unit after the real envs
    assert max(i for i, k in enumerate(keys) if k.startswith("prior/")) < keys.index(
        "file:prior/index.json"
    )
    assert tables.prior["frozen"] < tables.real_envs["created"]
    real = json.loads((root / "envs" / "real.json").read_text())
    recorded = {x["key"]: x["sha256"] for x in manifest}
    assert real["prior_index_sha256"] == recorded["file:prior/index.json"]
    assert real["specs_sha256"] == json_sha256(real["specs"])
    for rec in tables.prior["points"]:
        assert recorded[f"file:{rec['params_file']}"] == rec["params_sha256"]
        datasets = json.loads((root / rec["datasets_file"]).read_text())
        assert len(datasets) == 3
        assert all(len(ds) == 8 for ds in datasets)
        n_discs = rec["generator"]["n_discs"]
        assert all(len(env["discs"]) == n_discs for ds in datasets for env in ds)


def test_real_and_held_out_envs_are_distinct_real_samples(reference):
    root, _ = reference
    real = json.loads((root / "envs" / "real.json").read_text())["specs"]
    test = json.loads((root / "envs" / "test.json").read_text())["specs"]
    assert len(real) == 60
    assert len(test) == 50
    texts = {json.dumps(e, sort_keys=True) for e in real}
    assert not texts & {json.dumps(e, sort_keys=True) for e in test}
    assert all(len(e["discs"]) == 10 for e in real + test)  # the real distribution D


def test_baseline_trains_only_on_the_first_split(reference):
    root, _ = reference
    config = _config()
    real = json.loads((root / "envs" / "real.json").read_text())["specs"]
    with RunStore(root, config_hash=config.hash, identity=config.identity()) as store:
        ctx = RunContext.open(config, FACTORY, make_executor("serial"), store)
        setups = baseline_setups(ctx, real)
    assert [s.n_envs for s in setups] == [30, 60]
    for setup in setups:
        allowed = {json.dumps(e, sort_keys=True) for e in real[: setup.n_prior]}
        for unit in setup.es_units:
            assert len(unit.envs) == min(8, setup.n_prior)
            assert {json.dumps(e, sort_keys=True) for e in unit.envs} <= allowed


def test_trained_priors_beat_the_initial_policy(reference):
    _, tables = reference
    initial = tables.initial_test_costs.mean()
    for p in range(3):
        assert tables.es_final_losses[p].mean() < tables.es_initial_losses[p].mean()
        assert tables.test_costs[p].mean() < initial


def test_unknown_generator_parameter_is_refused(tmp_path):
    config = _config(**{"generator.n_disks": 3})
    with pytest.raises(InvalidInputError, match="unknown generator parameter 'n_disks'"):
        _compute(tmp_path / "run", config)


def test_a_damaged_prior_after_real_sampling_is_refused(reference, tmp_path):
    ref_root, _ = reference
    root = tmp_path / "run"
    shutil.copytree(ref_root, root)
    (root / "prior" / "p0" / "params.npz").write_bytes(b"tampered")
    with pytest.raises(InvalidInputError, match="fixed before the real data"):
        _compute(root, _config())


def test_toy_task_config_round_trips_through_the_factory():
    task = RegisteredTask.of("toy", {"hidden": 2})()
    assert isinstance(task, ToyTask)
    assert task.config() == {"n_beams": 7, "hidden": 2}
    with pytest.raises(InvalidInputError, match="task_params"):
        RegisteredTask.of("toy", {"wings": 2})()
