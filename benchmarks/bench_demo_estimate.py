"""The demo's time estimate against the real run: measure a reference, then check a prediction.

    PYTHONPATH=. python benchmarks/bench_demo_estimate.py [--preset demo] [--workers 2] [--check]

1. the probe (``pac_certify.cli._estimate.probe``): rollouts per CPU second, share of a core;
2. the preset run with the serial backend (``pac-certify run --task drone --preset PRESET
   --backend serial``, a fresh folder, in a subprocess): its CPU seconds are measurable there
   (process-pool workers are forked by a forkserver, whose children's CPU time the parent never
   sees) — they are the reference's ``cpu_seconds``;
3. unless ``--workers 0``: what ``estimate`` predicts for the process backend with that many
   workers (from the recorded reference, if any), the real wall time of that run, and their
   ratio; then the ``Reference(...)`` line to record in ``_estimate.py``. ``--check`` skips
   step 2 (it checks the recorded reference only).

All numbers come from one run on this machine; on a shared machine the load changes during a
run, so the ratio (actual / estimated) is what to look at, and the load is printed beside it.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

import simulators
from pac_certify.cli import _estimate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="drone")
    parser.add_argument("--preset", default="demo")
    parser.add_argument("--workers", type=int, default=2, help="0: only the serial run")
    parser.add_argument("--check", action="store_true", help="only check the recorded reference")
    args = parser.parse_args()

    preset = simulators.make(args.task).presets()[args.preset]
    task = simulators.make(args.task, **preset.get("task_params", {}))
    before = _estimate.probe(task, preset.get("generator", {}))
    rows = [
        ("probe: rollouts per CPU second", f"{before.rate:,.0f}"),
        ("probe: share of a core", f"{before.share:.2f}"),
        ("load average (1 min) at start", f"{os.getloadavg()[0]:.1f}"),
    ]
    cpu = None
    if not args.check:
        wall, cpu = _run(args, "serial")
        rows += [("serial run: wall seconds", f"{wall:,.1f}"),
                 ("serial run: CPU seconds", f"{cpu:,.1f}")]  # fmt: skip
    if args.workers:
        predicted = _estimate.estimate(args.task, args.preset, preset, task, workers=args.workers)
        load = os.getloadavg()[0]
        wall, _ = _run(args, "process")
        rows += [(f"process run ({args.workers} workers): wall s", f"{wall:,.1f}"),
                 ("load average (1 min) at its start", f"{load:.1f}")]  # fmt: skip
        if predicted is not None:
            rows += [
                ("estimate: central wall seconds", f"{predicted.seconds:,.1f}"),
                ("estimate: range", f"{predicted.low:,.0f}-{predicted.high:,.0f}"),
                ("ratio actual / central estimate", f"{wall / predicted.seconds:.2f}"),
            ]
    print(f"{'measure':<38}{'value':>14}")
    for name, value in rows:
        print(f"{name:<38}{value:>14}")
    if cpu is not None:
        print(
            f'\nReference("{_estimate.preset_sha256(preset)}", cpu_seconds={cpu:.1f}, '
            f'probe_rate={before.rate:.0f}, note="...")'
        )


def _run(args: argparse.Namespace, backend: str) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the subprocess) of one fresh run of the preset."""
    with tempfile.TemporaryDirectory() as out:
        usage0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "pac_certify", "run", "--task", args.task, "--preset",
             args.preset, "--out", out, "--backend", backend, "--workers", str(args.workers or 1),
             "--quiet"],
            check=True, stdout=subprocess.DEVNULL,
        )  # fmt: skip
        wall = time.perf_counter() - start
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (usage.ru_utime - usage0.ru_utime) + (usage.ru_stime - usage0.ru_stime)


if __name__ == "__main__":
    main()
