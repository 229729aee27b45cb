"""The run folder: atomic checksummed units, torn manifests, corruption, refusals, locking."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from pac_certify import InvalidInputError
from pac_certify.store import RunStore, atomic_write, npz_bytes, read_npz_bytes


def _store(root, config_hash="a" * 64, identity=None):
    return RunStore(root, config_hash=config_hash, identity=identity or {"prior": {"m": 3}})


def test_npz_bytes_are_deterministic_and_round_trip():
    arrays = {"b": np.arange(6.0).reshape(2, 3), "a": np.array([1, 2], dtype=np.int64)}
    data = npz_bytes(arrays)
    assert data == npz_bytes({"a": arrays["a"], "b": arrays["b"]})
    back = read_npz_bytes(data)
    assert set(back) == {"a", "b"}
    assert np.array_equal(back["b"], arrays["b"])
    assert back["a"].dtype == np.int64
    with pytest.raises(InvalidInputError, match="pickle"):
        npz_bytes({"x": np.array([{"a": 1}], dtype=object)})


def test_atomic_write_leaves_no_temporary_files(tmp_path):
    atomic_write(tmp_path / "sub" / "f.bin", b"hello")
    atomic_write(tmp_path / "sub" / "f.bin", b"world")
    assert (tmp_path / "sub" / "f.bin").read_bytes() == b"world"
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["f.bin"]


def test_units_survive_reopening_with_checksums(tmp_path):
    with _store(tmp_path / "run") as store:
        digest = store.save_unit("costs/p0/real/0/0", {"costs": np.array([0.0, 0.5, 1.0])})
        store.write_json("envs/real.json", {"specs": [1, 2]})
    path = tmp_path / "run" / "units" / "costs" / "p0" / "real" / "0" / "0.npz"
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
    lines = [json.loads(x) for x in (tmp_path / "run" / "manifest.jsonl").read_text().splitlines()]
    assert [x["key"] for x in lines] == ["costs/p0/real/0/0", "file:envs/real.json"]
    with _store(tmp_path / "run") as again:
        got = again.load_unit("costs/p0/real/0/0")
        assert np.array_equal(got["costs"], [0.0, 0.5, 1.0])
        assert again.load_unit("costs/p0/real/0/1") is None
        assert again.read_json("envs/real.json") == {"specs": [1, 2]}
        assert again.stats.reused == 1
        assert again.stats.corrupt == []


def test_a_corrupt_unit_is_detected(tmp_path):
    with _store(tmp_path / "run") as store:
        store.save_unit("u/0", {"costs": np.zeros(4)})
        store.save_unit("u/1", {"costs": np.ones(4)})
    path = tmp_path / "run" / "units" / "u" / "0.npz"
    data = bytearray(path.read_bytes())
    data[-20] ^= 0xFF  # flip bits inside the array payload
    path.write_bytes(bytes(data))
    (tmp_path / "run" / "units" / "u" / "1.npz").unlink()
    with _store(tmp_path / "run") as again:
        assert again.load_unit("u/0") is None
        assert again.load_unit("u/1") is None
        assert again.stats.corrupt == ["u/0", "u/1"]
        again.save_unit("u/0", {"costs": np.zeros(4)})  # recomputed: the last line wins
    with _store(tmp_path / "run") as third:
        assert np.array_equal(third.load_unit("u/0")["costs"], np.zeros(4))


def test_a_torn_manifest_line_is_dropped_and_appends_continue(tmp_path):
    with _store(tmp_path / "run") as store:
        store.save_unit("u/0", {"costs": np.zeros(2)})
    manifest = tmp_path / "run" / "manifest.jsonl"
    good = manifest.read_bytes()
    manifest.write_bytes(good + b'{"key": "u/1", "file": "units/u/1.np')  # SIGKILL mid-append
    with _store(tmp_path / "run") as again:
        assert set(again.manifest()) == {"u/0"}
        assert manifest.read_bytes() == good
        again.save_unit("u/1", {"costs": np.ones(2)})
    with _store(tmp_path / "run") as third:
        assert set(third.manifest()) == {"u/0", "u/1"}


def test_a_changed_config_is_refused_with_the_changed_keys(tmp_path):
    with _store(tmp_path / "run", "a" * 64, {"prior": {"m": 3}, "es": {"sigma": 0.1}}) as store:
        store.save_unit("u/0", {"x": np.zeros(2)})
    with pytest.raises(InvalidInputError) as info:
        _store(tmp_path / "run", "b" * 64, {"prior": {"m": 5}, "es": {"sigma": 0.1}})
    message = str(info.value)
    assert "different config" in message
    assert "prior.m: 3 -> 5" in message
    assert "new --out folder" in message


def test_a_run_that_stored_nothing_is_taken_over_by_another_config(tmp_path):
    # e.g. a run refused after its folder was made, or killed before its first unit
    _store(tmp_path / "run", "a" * 64, {"prior": {"m": 3}}).close()
    with _store(tmp_path / "run", "b" * 64, {"prior": {"m": 5}}) as store:
        assert store.taken_over == "a" * 64
        store.save_unit("u/0", {"x": np.zeros(2)})
    with _store(tmp_path / "run", "b" * 64, {"prior": {"m": 5}}) as store:
        assert store.taken_over is None
        assert store.load_unit("u/0") is not None
    with pytest.raises(InvalidInputError, match="different config"):
        _store(tmp_path / "run", "a" * 64, {"prior": {"m": 3}})


def test_a_foreign_folder_is_refused_without_writing_into_it(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInputError, match="not a pac-certify run folder"):
        _store(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]  # not even a lock file


def test_a_folder_in_use_is_refused(tmp_path):
    with _store(tmp_path / "run"), pytest.raises(InvalidInputError, match="in use"):
        _store(tmp_path / "run")
    _store(tmp_path / "run").close()  # free again once the first store is closed


def test_paths_cannot_escape_the_run_folder(tmp_path):
    with _store(tmp_path / "run") as store:
        for bad in ("../x", "a/../../x", "/abs", "a b"):
            with pytest.raises(InvalidInputError, match="invalid run-folder path"):
                store.write_file(bad, b"")
