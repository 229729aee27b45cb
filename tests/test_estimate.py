"""The demo's time estimate: a timed probe against a recorded reference run."""

from __future__ import annotations

import argparse
import io

import pytest

from pac_certify.cli import _estimate, demo
from simulators.toy import ToyTask


def test_probe_measures_rate_and_share():
    found = _estimate.probe(ToyTask(), {}, cpu_seconds=0.05)
    assert found.rate > 0
    assert 0.05 <= found.share <= 1.0


def test_estimate_scales_the_reference_by_speed_load_and_workers(monkeypatch):
    preset = {"prior": {"m": 8}, "generator": {}}
    ref = _estimate.Reference(_estimate.preset_sha256(preset), cpu_seconds=200.0,
                              probe_rate=1000.0, note="test")  # fmt: skip
    monkeypatch.setitem(_estimate.REFERENCES, ("toy", "x"), ref)
    monkeypatch.setattr(_estimate, "probe", lambda task, gen: _estimate.Probe(500.0, 0.5))
    monkeypatch.setattr("pac_certify.executors.default_workers", lambda: 2)
    monkeypatch.setattr(_estimate.os, "getloadavg", lambda: (2.0, 2.0, 2.0))
    found = _estimate.estimate("toy", "x", preset, ToyTask(), workers=4)
    # half as fast; 2 processes at once (4 asked, 2 cores) with 2 others running: each gets
    # 2/(2 + 2) of a core; 200 CPU s · 2 / (2 · 0.5)
    assert found.share == pytest.approx(0.5)
    assert found.seconds == pytest.approx(400.0)
    assert (found.low, found.high) == pytest.approx((300.0, 600.0))
    assert found.workers == 2
    assert "estimated 5:00 to 10:00" in found.text()
    monkeypatch.setattr(_estimate.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    idle = _estimate.estimate("toy", "x", preset, ToyTask(), workers=1)
    assert idle.seconds == pytest.approx(400.0)  # 1 process, a whole core: 200 · 2 / 1
    changed = {**preset, "prior": {"m": 9}}  # the preset changed since it was measured
    assert _estimate.estimate("toy", "x", changed, ToyTask(), workers=4) is None
    assert _estimate.estimate("toy", "unknown", preset, ToyTask(), workers=4) is None


def test_the_demo_reference_is_for_the_current_demo_preset():
    """Changing the demo preset must come with a new measured reference."""
    import simulators

    preset = simulators.make(demo.DEMO_TASK).presets()[demo.DEMO_PRESET]
    ref = _estimate.REFERENCES[(demo.DEMO_TASK, demo.DEMO_PRESET)]
    assert ref.preset_sha256 == _estimate.preset_sha256(preset), (
        "the demo preset changed: re-measure with benchmarks/bench_demo_estimate.py"
    )


def test_the_demo_says_its_estimated_time_first(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    demo._announce(argparse.Namespace(backend=None, workers=None, quiet=False))
    first = err.getvalue().splitlines()[0]
    assert first.startswith("pac-certify: demo: estimated ")
    assert "(m:ss) on this machine now" in first
