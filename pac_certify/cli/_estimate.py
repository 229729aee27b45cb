"""How long a preset run will take on this machine: a tiny timed probe against a recorded run.

A reference run of the preset was measured once: the CPU seconds it used and, just before, the
*probe* — rollouts of the task's untrained policy per CPU second in one process. Before a run
the same probe is timed here and now (a fraction of a second): the ratio of the two rates carries
this machine's speed over to the CPU seconds the run will need. The load average says how much
of a core each of the run's processes will get (cores / (load + workers), at most 1). So

    wall ≈ reference CPU seconds × (reference rate / rate now) / (workers × share of a core)

with workers = the processes that can run at once (≤ cores, ≤ m). The range shown is ×0.75 …
×1.5 of that; the progress lines that follow give the time left as the run goes.
``benchmarks/bench_demo_estimate.py`` measures a reference and checks an estimate against a real
run: on the 2-core dev machine at load 6.1, the demo with 2 workers was estimated at 790 s
(range 593–1,186 s) and took 889 s (ratio 1.12; the load rose during the run).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "REFERENCES",
    "Estimate",
    "Probe",
    "Reference",
    "core_share",
    "estimate",
    "preset_sha256",
    "probe",
]


@dataclass(frozen=True)
class Reference:
    """One measured run: CPU seconds of all its processes and the probe's rate beforehand."""

    preset_sha256: str
    cpu_seconds: float
    probe_rate: float  # rollouts per CPU second
    note: str


# (task, preset) -> measured reference; re-measure when the preset changes (a test checks the
# hash) with `python benchmarks/bench_demo_estimate.py`
REFERENCES: dict[tuple[str, str], Reference] = {
    ("drone", "demo"): Reference(
        "44d3e169de4f79727489ffa8f315f065a0a52975367c7b710aefb654d5d0d5d0",
        cpu_seconds=100.8,
        probe_rate=207.0,
        note="serial run on the 2-core dev machine at load 2.9-3.2 (nice 10, the laptop preset "
        "running beside it): 188.0 s wall",
    ),
}


@dataclass(frozen=True)
class Probe:
    rate: float  # rollouts per CPU second, one process
    share: float  # CPU seconds per wall second of that process (≤ 1), over the probe only


@dataclass(frozen=True)
class Estimate:
    seconds: float  # the central estimate
    low: float
    high: float
    probe: Probe
    workers: int
    share: float  # of a core, per worker
    reference: Reference

    def text(self) -> str:
        from ..progress import clock_text

        return (
            f"estimated {clock_text(self.low)} to {clock_text(self.high)} (m:ss) on this "
            f"machine now (a probe: {self.probe.rate:,.0f} rollouts per CPU second; "
            f"{self.workers} worker(s) at {self.share:.0%} of a core each)"
        )


def preset_sha256(config: Mapping[str, Any]) -> str:
    """SHA-256 of a preset's content (canonical JSON), to tie a reference to what it measured."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def probe(
    task: Any, generator: Mapping[str, Any], *, cpu_seconds: float = 0.25, max_wall: float = 3.0
) -> Probe:
    """Time ``task``'s untrained policy on 64 generated environments, repeatedly, for about
    ``cpu_seconds`` of CPU (at most ``max_wall`` seconds of wall time)."""
    rng = np.random.default_rng(0)
    envs = [task.sample_generated(rng, **generator) for _ in range(64)]
    params = np.asarray(task.initial_params(), dtype=np.float64)[None, :]
    task.evaluate(params, envs[:4])  # warm-up: caches, lazy imports
    done = 0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    while True:
        task.evaluate(params, envs)
        done += len(envs)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        if cpu >= cpu_seconds or wall >= max_wall:
            cpu = max(cpu, 1e-6)
            return Probe(done / cpu, min(1.0, max(0.05, cpu / wall)))


def estimate(
    task_name: str,
    preset: str,
    preset_config: Mapping[str, Any],
    task: Any,
    *,
    workers: int,
) -> Estimate | None:
    """The estimated wall time of ``task_name``'s ``preset`` with ``workers`` processes, or None
    without a valid reference (no measured run, or the preset changed since)."""
    from ..executors import default_workers

    ref = REFERENCES.get((task_name, preset))
    if ref is None or ref.preset_sha256 != preset_sha256(preset_config):
        return None
    now = probe(task, preset_config.get("generator", {}))
    m = int(preset_config.get("prior", {}).get("m", workers))
    cores = default_workers()
    parallel = max(1, min(workers, cores, m))
    share = core_share(cores, parallel, fallback=now.share)
    seconds = ref.cpu_seconds * (ref.probe_rate / now.rate) / (parallel * share)
    return Estimate(seconds, 0.75 * seconds, 1.5 * seconds, now, parallel, share, ref)


def core_share(cores: int, workers: int, *, fallback: float) -> float:
    """The share of a core each of ``workers`` new processes gets: cores / (load + workers),
    at most 1, from the 1-minute load average (``fallback`` where there is none)."""
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - Windows
        return fallback
    return min(1.0, cores / (load + workers))
