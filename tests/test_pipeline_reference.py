"""The pipeline's numbers do not move when its code does: two toy smoke runs (point and Gaussian
prior policies) against the reference stored in ``tests/data`` (``pipeline_reference.py`` says
how it was made). Costs bit for bit; prior parameters to 1e-12 (ES's updates go through numpy's
SIMD loops, whose last bits differ between CPUs: AVX2 and AVX-512 machines give costs alike but
means 1 ulp apart); certificate numbers to 1e-9 (they go through a solver, whose last digits
may change between releases)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pipeline_reference import CONFIGS, arrays, numbers, run

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def reference():
    with np.load(DATA / "pipeline_reference.npz", allow_pickle=False) as npz:
        stored = {name: npz[name] for name in npz.files}
    return stored, json.loads((DATA / "pipeline_reference.json").read_text())


@pytest.mark.parametrize("kind", sorted(CONFIGS))
def test_smoke_run_matches_the_stored_reference(kind, reference, tmp_path):
    stored_arrays, stored_numbers = reference
    result = run(kind, tmp_path / "run")
    got = arrays(result)
    prefix = f"{kind}/"
    expected = {k[len(prefix) :]: v for k, v in stored_arrays.items() if k.startswith(prefix)}
    assert sorted(got) == sorted(expected)
    for name, value in expected.items():
        assert got[name].dtype == value.dtype, name
        assert got[name].shape == value.shape, name
        if name.endswith("costs") or got[name].dtype.kind != "f":
            assert got[name].tobytes() == value.tobytes(), f"{kind}: {name} differs"
        else:  # ES parameters: their last bits follow numpy's SIMD loops (AVX2 or AVX-512)
            np.testing.assert_allclose(got[name], value, rtol=1e-12, atol=1e-15, err_msg=name)
    now = numbers(result)
    missing = sorted(set(stored_numbers[kind]) - set(now))
    assert not missing, f"{kind}: certificate numbers gone: {missing[:10]}"
    differ = [
        (path, value, now[path])
        for path, value in stored_numbers[kind].items()
        if not math.isclose(now[path], value, rel_tol=1e-9, abs_tol=1e-9)
    ]
    assert not differ, f"{kind}: {differ[:10]}"
