"""``pac-certify run``: the generative-prior pipeline (the paper's Alg. 1) as one command.

    pac-certify run --task toy --preset smoke --out RUN/
    pac-certify run CONFIG.toml --out RUN/ [--backend dask --scheduler tcp://HOST:8786]
    pac-certify run --task mypackage.tasks:MyTask --preset smoke --out RUN/

Re-running the same command on the same ``--out`` folder resumes: finished units are reused, only
missing or corrupt ones are recomputed. A different config on an existing folder is refused.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ._documents import render_documents
from ._output import emit_json, fmt, fmt_directed


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "run",
        help="run the generative-prior pipeline (train priors, certify, validate)",
        description="Run Alg. 1 end to end: synthetic datasets → ES priors (frozen, hashed) → "
        "real and held-out environments → cost matrices → posterior and certificate, plus "
        "the data-splitting baseline and the sweeps of the config. Resumable.",
    )
    parser.add_argument("config", nargs="?", help="run config (TOML); optional with --task")
    parser.add_argument(
        "--task",
        help="registered task (see `pac-certify tasks`) or an importable task class "
        "package.module:Class",
    )
    parser.add_argument("--preset", help="named preset of the task, e.g. smoke, laptop, paper")
    parser.add_argument("--out", required=True, help="run folder (created, or resumed)")
    parser.add_argument(
        "--backend",
        metavar="{serial,process,dask}",
        help="where the units run (default: process); ray is not supported",
    )
    parser.add_argument("--workers", type=int, help="worker processes (0 = all cores)")
    parser.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://HOST:8786")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one config key, e.g. --set prior.m=10 (repeatable)",
    )
    parser.add_argument(
        "--until",
        choices=("prior",),
        help="stop once the prior is frozen, before any real environment is drawn: commit to "
        "it (pac-certify commit-prior RUN), hand the commitment to the auditor, then run the "
        "same command without --until to resume",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import simulators  # the composition root: the registry resolves task names

    from ..experiment import experiment_config, run_experiment
    from ..progress import ConsoleProgress

    start = time.perf_counter()
    config = experiment_config(
        args.task,
        preset=args.preset,
        config_path=args.config,
        overrides=args.overrides,
        execution={"backend": args.backend, "workers": args.workers, "scheduler": args.scheduler},
        resolve=simulators.resolve_task,
    )
    progress = ConsoleProgress(args.quiet or args.json)
    try:
        result = run_experiment(
            config,
            args.out,
            resolve=simulators.resolve_task,
            progress=progress,
            log=progress.log,
            until=args.until,
        )
    finally:
        progress.close()
    if args.until == "prior":
        print(
            f"prior frozen in {args.out} (prior/index.json, {len(result['points'])} generator "
            f"point(s)); no real environment drawn yet. Commit to it: pac-certify commit-prior "
            f"{args.out} --key KEY --out commitment.json; then run this command again without "
            "--until to resume"
        )
        return 0
    documents = render_documents(result.certificate, Path(args.out))
    elapsed = time.perf_counter() - start
    summary = result.summary() | {"elapsed": elapsed, "documents": [str(p) for p in documents]}
    if args.json:
        emit_json(summary)
        return 0
    _print_summary(summary)
    return 0


def _print_summary(s: dict[str, Any]) -> None:
    from ..certificate import confidence_text

    docs = ", ".join(Path(p).name for p in s.get("documents", []))
    print(
        f"run folder:     {s['run_dir']}  (certificate.json, costs.npy, result.json"
        + (f", {docs})" if docs else ")")
    )
    split = s.get("delta_split") or {}
    if "sample-convergence" in split:
        confidence = (
            f"δ = {fmt(s['delta'])} = {fmt(split['pac-bayes'])} (PAC-Bayes) + "
            f"{fmt(split['sample-convergence'])} (sample convergence, "
            f"{s['posterior_draws']} posterior draws per env)"
        )
    else:
        confidence = f"δ = {fmt(s['delta'])}"
    print(
        f"bound:          B = {fmt_directed(s['bound'], 4, 'up')}  ({s['bound_kind']}, "
        f"{confidence}, N = {s['n_envs']}, m = {s['m']})"
    )
    print(f"confidence:     {confidence_text(s['delta'])} (prior policies: {s['prior_policy']})")
    print(f"empirical cost: {fmt(s['emp_cost'], 4)}  KL(q‖q0) = {fmt(s['kl'], 4)}")
    if s["test_cost"] is not None:
        print(
            f"held-out cost:  {fmt(s['test_cost'], 4)} on {s['n_test']} envs "
            f"(untrained policy: {fmt(s['initial_test_cost'], 4)})"
        )
    if s["baseline_bound"] is not None:
        held_out = s["baseline_test_cost"]
        print(
            f"baseline:       B = {fmt_directed(s['baseline_bound'], 4, 'up')}"
            + ("" if held_out is None else f", held-out {fmt(held_out, 4)}")
            + " (data splitting, Veer et al. 2020, same N)"
        )
    if s.get("figures"):
        print(f"figures:        {', '.join(s['figures'])}")
    rate = s["rollouts_per_s"]
    units = s["units"]
    print(
        f"time:           {s['elapsed']:.1f} s; {s['n_rollouts_computed']:,} rollouts computed"
        + (f" ({rate:,.0f} rollouts/s)" if rate else "")
        + f"; units computed {units['computed']}, reused {units['reused']}"
        + (f", corrupt {units['corrupt']}" if units["corrupt"] else "")
    )
