"""``pac-certify demo``: the paper's drone experiment at demo scale, end to end, with its report.

Equivalent to ``pac-certify run --task drone --preset demo --out pac-certify-demo``: m prior
policies trained by evolution strategies on generated obstacle fields, frozen and hashed, then
certified on real environments, with held-out validation, the data-splitting baseline and the
certificate documents. Re-running resumes (finished work is reused).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import run as run_command

DEMO_TASK, DEMO_PRESET = "drone", "demo"


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "demo",
        help="run the drone experiment at demo scale and write its certificate report",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("--out", default="pac-certify-demo", help="output folder")
    parser.add_argument("--backend", choices=("serial", "process", "dask"), help="default: process")
    parser.add_argument("--workers", type=int, help="worker processes (0 = all cores)")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.set_defaults(handler=run)


def _run_args(args: argparse.Namespace) -> argparse.Namespace:
    """The equivalent ``pac-certify run`` arguments, parsed by that command's own parser."""
    parser = argparse.ArgumentParser(prog="pac-certify")
    run_command.register(parser.add_subparsers(dest="command"))
    argv = ["run", "--task", DEMO_TASK, "--preset", DEMO_PRESET, "--out", str(args.out)]
    if args.backend:
        argv += ["--backend", args.backend]
    if args.workers is not None:
        argv += ["--workers", str(args.workers)]
    if args.quiet:
        argv.append("--quiet")
    return parser.parse_args(argv)


def _announce(args: argparse.Namespace) -> None:
    """The first line: the demo's estimated time on this machine (``_estimate``: a timed probe
    against a recorded run), or that the progress lines will tell."""
    import sys

    import simulators

    from ..executors import default_workers
    from ._estimate import estimate

    preset = simulators.make(DEMO_TASK).presets()[DEMO_PRESET]
    task = simulators.make(DEMO_TASK, **preset.get("task_params", {}))
    serial = args.backend == "serial"
    workers = 1 if serial else (args.workers or default_workers())
    found = estimate(DEMO_TASK, DEMO_PRESET, preset, task, workers=workers)
    task.close()
    text = (
        found.text()
        if found is not None
        else "no timing reference for this preset on record; the progress lines give the time left"
    )
    print(f"pac-certify: demo: {text}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    if not args.quiet:
        _announce(args)
    status = run_command.run(_run_args(args))
    report = Path(args.out) / "certificate.html"
    if status == 0:
        where = report if report.is_file() else Path(args.out) / "certificate.json"
        print(f"report:         {where}")
    return status
