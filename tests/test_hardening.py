"""Issue 13's table, row by row (files, API, messages): each input gets one line naming the
problem (``InvalidInputError``; exit 2 from the CLI), never a traceback or a wrong reason.

The rows about runs (refused configs, concurrent starts, killed runs, ``real.n_test = 0``) are in
``test_hardening_runs.py``, the corrupted ES unit in ``test_pipeline_costs.py``, the SVG escapes
in ``test_svg.py``, the fuzzing of every loader in ``test_fuzz_loaders.py``.
"""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

import pac_certify
from pac_certify import InvalidInputError
from pac_certify.certificate import confidence_text, guarantee_sentence
from pac_certify.config import resolve_config
from pac_certify.costs import load_costs, load_prior
from pac_certify.executors import make_executor

COSTS = np.random.default_rng(0).binomial(1, 0.3, size=(3, 60)).astype(float)


def _npy(arr: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, arr)
    return buffer.getvalue()


def _npy_header(shape: tuple[int, ...], data: bytes) -> bytes:
    header = f"{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}".encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + data


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buffer.getvalue()


GOOD = _npy(np.full((2, 3), 0.5))
HUGE = _npy_header((20000, 100000), b"\0" * 64)

# name of the file, its bytes, the reason the message must give
FILES = {
    "zip magic then junk": ("g.npz", b"PK\x03\x04junk", "is not a valid .npz (zip) archive"),
    "several arrays, none named costs": (
        "g.npz",
        _zip({"a.npy": GOOD, "b.npy": GOOD}),
        "no array named 'costs' (found a, b)",
    ),
    "no arrays": ("g.npz", _zip({}), "holds no arrays"),
    "truncated npy in npz": ("g.npz", _zip({"costs.npy": GOOD[:-10]}), "is truncated"),
    "huge claim in npz": ("g.npz", _zip({"costs.npy": HUGE}), "14.9 GiB), but only 64 bytes"),
    "truncated npy": ("g.npy", GOOD[:-10], "is truncated"),
    "huge claim": ("g.npy", HUGE, "shape (20000, 100000) of float64 (14.9 GiB), but only 64"),
    "bytes after the array": ("g.npy", GOOD + b"x", "1 bytes after its array"),
    "pickled objects": (
        "g.npy",
        _npy(np.array([0.5, None], dtype=object)),
        "holds Python objects (dtype object); pickles are never loaded",
    ),
    "not numpy": ("g.npy", b"not numpy at all", "is not a valid NumPy .npy file"),
    "complex npy": ("g.npy", _npy(np.full((2, 2), 0.5 + 3j)), "got dtype complex128"),
    "non-UTF-8 csv": ("g.csv", b"0.5,0.\xff5\n", "is not UTF-8 text"),
}


@pytest.mark.parametrize(("name", "data", "reason"), FILES.values(), ids=FILES.keys())
def test_bad_cost_files_give_their_own_reason(tmp_path, name, data, reason):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(InvalidInputError) as info:
        load_costs(path)
    message = str(info.value)
    assert reason in message
    assert name in message
    if reason != FILES["pickled objects"][2]:
        assert "pickle" not in message  # the wrong reason the issue saw


def test_a_huge_claim_is_refused_before_anything_is_allocated(tmp_path):
    import tracemalloc

    path = tmp_path / "g.npy"
    path.write_bytes(HUGE)
    tracemalloc.start()
    with pytest.raises(InvalidInputError):
        load_costs(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 10_000_000  # bytes: nowhere near the 14.9 GiB announced


def test_a_compressed_member_may_not_inflate_beyond_the_cap(tmp_path, monkeypatch):
    import pac_certify._npy as npy

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("costs.npy", _npy(np.zeros((100, 100))))  # 80 kB of zeros: ~100 bytes
    (tmp_path / "bomb.npz").write_bytes(buffer.getvalue())
    monkeypatch.setattr(npy, "MAX_INFLATED_BYTES", 50_000)  # the real cap is 2 GiB
    with pytest.raises(
        InvalidInputError, match=r"compressed member that would inflate to 78\.1 KiB"
    ):
        load_costs(tmp_path / "bomb.npz")
    monkeypatch.setattr(npy, "MAX_INFLATED_BYTES", 100_000)
    assert load_costs(tmp_path / "bomb.npz").costs.shape == (100, 100)


@pytest.mark.parametrize(
    ("name", "data", "reason"),
    [
        ("q.npy", b"\x93NUMPYjunk", "prior file 'q.npy' has a damaged .npy header"),
        ("q.npy", _npy(np.array(["a", "b"])), "prior file 'q.npy': expected a numeric array"),
        ("q.csv", b"0.5\n0.\xff5\n", "prior file 'q.csv' is not UTF-8 text"),
        ("q.csv", b"a,0.5\na,0.5\n", "gives a weight to 'a' twice"),
        ("q.json", b'{"a": 0.5, "a": 0.5}', "the key 'a' appears twice"),
        ("q.json", b"[" * 100_000 + b"]" * 100_000, "is not valid JSON"),
        ("q.json", b"\xff", "is not UTF-8 text"),
    ],
)
def test_bad_prior_files_name_the_prior_file(tmp_path, name, data, reason):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(InvalidInputError) as info:
        load_prior(path, m=2, policy_names=["a", "b"])
    assert reason in str(info.value)
    assert "costs file" not in str(info.value)


def test_a_folder_or_a_fifo_is_not_read_as_a_file(tmp_path):
    import os

    (tmp_path / "x.csv").mkdir()
    with pytest.raises(InvalidInputError, match=r"x\.csv' is a folder, not a file to read"):
        load_costs(tmp_path / "x.csv")
    os.mkfifo(tmp_path / "f.csv")  # reading it would block for ever
    with pytest.raises(InvalidInputError, match="is not a regular file"):
        load_costs(tmp_path / "f.csv")
    with pytest.raises(InvalidInputError, match="is a folder"):
        load_prior(tmp_path / "x.csv", m=2)


# --------------------------------------------------------------------------- the API

API = {
    "complex costs": (
        lambda: pac_certify.certify(np.full((2, 3), 0.5 + 3j)),
        "costs must be real numbers, got complex ones",
    ),
    "complex entry in a list": (
        lambda: pac_certify.certify([[0.5, 1j, 0.5]]),
        "costs must be real numbers",
    ),
    "None in the costs": (lambda: pac_certify.certify([[0.5, None]]), "got the entry None"),
    "two deltas": (
        lambda: pac_certify.certify(COSTS, delta=[0.01, 0.02]),
        "delta must be a single number, got an array of shape (2,)",
    ),
    "delta None": (lambda: pac_certify.certify(COSTS, delta=None), "delta must be a number"),
    "unknown solver option": (
        lambda: pac_certify.certify(COSTS, solver_options={"bogus": 1}),
        "solver_options: 'bogus' is not an option of solver 'exact' (known: atol, max_evaluations)",
    ),
    "unknown rep option": (
        lambda: pac_certify.certify(COSTS, solver="rep", solver_options={"bogus": 1}),
        "'bogus' is not an option of solver 'rep'",
    ),
    "bad rep option value": (
        lambda: pac_certify.certify(COSTS, solver="rep", solver_options={"max_iter": "x"}),
        "refused by Clarabel",
    ),
    "bad exact option value": (
        lambda: pac_certify.certify(COSTS, solver_options={"atol": -1}),
        "solver_options['atol'] must be > 0",
    ),
    "ragged list": (
        lambda: pac_certify.certify([[0.1, 0.2], [0.3]]),
        "costs must be a numeric m×N matrix of one shape",
    ),
    "ragged list to optimize_posterior": (
        lambda: pac_certify.optimize_posterior([[0.1, 0.2], [0.3]], delta=0.01),
        "rows of equal length",
    ),
    "a bare family name": (
        lambda: pac_certify.certify(COSTS, family="occam"),
        "family must include 'pac-bayes', got ['occam']",  # one name, not 'o', 'c', …
    ),
    "a family that is not a name": (
        lambda: pac_certify.certify(COSTS, family=3),
        "family must be a name or a list of names",
    ),
    "kl of several values": (
        lambda: pac_certify.certify_sampled(COSTS, kl=[1, 2], delta=0.01, delta_prime=0.01),
        "kl must be a single number",
    ),
    "a ragged delta to a result-form bound": (
        lambda: pac_certify.bounds.sample_convergence(0.1, 10, [[0.1], [0.1, 0.2]]),
        "delta must be a scalar",
    ),
    "an integer beyond float64": (
        lambda: pac_certify.certify([[10**400, 0]]),
        "that fit in float64",
    ),
}


@pytest.mark.parametrize(("call", "message"), API.values(), ids=API.keys())
def test_bad_api_arguments_are_refused_by_name(call, message):
    with pytest.raises(InvalidInputError) as info:
        call()
    assert message in str(info.value)


def test_a_bare_family_name_is_one_family():
    assert pac_certify.certify(COSTS, family="pac-bayes").family == ("pac-bayes",)


def test_a_delta_too_small_to_share_and_an_underflowing_occam_share_are_safe():
    with pytest.raises(InvalidInputError, match="too small to be shared"):
        pac_certify.certify(COSTS, delta=5e-324)  # δ/2 is 0 in float64
    # δ·q0_i underflows to 0 for the policies of weight 1e-310: they are certified nothing
    prior = np.array([1 - 2e-310, 1e-310, 1e-310])
    cert = pac_certify.certify(COSTS, delta=1e-15, prior=prior, family=["pac-bayes", "occam"])
    assert cert.occam["policy"] == 0
    assert cert.occam["bound"] < 1.0


@pytest.mark.parametrize("delta", [1e-320, 1e-300, 1e-7])
def test_a_tiny_delta_never_reads_probability_one(delta):
    cert = pac_certify.certify(COSTS, delta=delta)
    assert "at least 1 (" not in cert.guarantee  # what the issue saw
    assert f"at least {confidence_text(delta)} " in cert.guarantee
    assert confidence_text(1e-320) == "1 − 1e-320"
    assert confidence_text(1.234e-7) == "1 − 1.24e-7"  # δ rounded up: the confidence down


def test_confidence_and_success_rate_are_rounded_down_exactly():
    from decimal import Decimal

    for delta in (0.01, 0.05, 0.0123456789, 1e-6, 0.9999999, 0.987654321):
        shown = Decimal(confidence_text(delta))
        assert shown <= 1 - Decimal(repr(delta)) < shown + Decimal("1e-6") * 10
    sentence = guarantee_sentence(
        bound=1e-30, delta=0.01, n_envs=5, binary=True, single_policy=False, sampled=False
    )
    assert "at least 99.99%" in sentence  # not the 100.00% that 28-digit arithmetic gives


# --------------------------------------------------------------------------- run configs


def test_ray_is_refused_with_the_alternative():
    with pytest.raises(InvalidInputError, match="ray is not supported; use dask"):
        resolve_config({"task": "toy", "execution": {"backend": "ray"}})
    with pytest.raises(InvalidInputError, match="ray is not supported; use dask"):
        make_executor("ray")


def test_set_task_must_agree_with_the_task_flag():
    import simulators
    from pac_certify.experiment import experiment_config

    resolve = simulators.resolve_task
    with pytest.raises(InvalidInputError, match="--task 'toy' contradicts --set task='drone'"):
        experiment_config("toy", overrides=["task=drone"], resolve=resolve)
    with pytest.raises(InvalidInputError, match="--preset 'smoke' contradicts --set preset"):
        experiment_config("toy", preset="smoke", overrides=["preset=laptop"], resolve=resolve)
    config = experiment_config(None, overrides=["task=toy", "preset=smoke"], resolve=resolve)
    assert config["task"] == "toy"  # --set task= alone is honoured, not ignored
    assert config["prior"]["m"] == 4
