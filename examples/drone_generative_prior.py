"""The paper's drone experiment (Section V-A, Fig. 3 and Table I) at laptop scale.

    python examples/drone_generative_prior.py                      # laptop preset, ≤ 30 min
    python examples/drone_generative_prior.py --preset demo        # one generator setting, ~2 min
    python examples/drone_generative_prior.py --preset paper       # Table I at N_O = 30, m = l = 50
    python examples/drone_generative_prior.py --preset paper --backend dask --scheduler tcp://...

For every generative model D_gen (number of obstacles N_O) it trains m prior policies by
evolution strategies on generated obstacle fields (from the shipped base network of that N_O,
trained on D_gen(N_O) only), freezes them, certifies the best posterior on N real environments
(N_O = 23: the ceiling, two walls and 20 cylinders) for several N, and compares with the
data-splitting baseline of Veer et al. (2020) on the same N. The same run is ``pac-certify run
--task drone --preset laptop --out RUN``; the run folder's certificate.html holds the figure and
the table. Re-running resumes.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict

import simulators
from pac_certify import InvalidInputError, experiment_config, run_experiment


def _pct(x: float | None) -> str:
    return "    -   " if x is None else f"{100 * x:7.2f}%"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="drone", help="a registered task (default: drone)")
    parser.add_argument("--preset", default="laptop", help="demo, smoke, laptop or paper")
    parser.add_argument("--out", default="runs/drone-generative-prior", help="run folder")
    parser.add_argument("--backend", choices=("serial", "process", "dask"))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--scheduler", help="Dask scheduler address")
    args = parser.parse_args()

    config = experiment_config(
        args.task,
        preset=args.preset,
        execution={"backend": args.backend, "workers": args.workers, "scheduler": args.scheduler},
        resolve=simulators.resolve_task,
    )
    result = run_experiment(config, args.out, resolve=simulators.resolve_task)
    try:  # the certificate documents (needs the `report` extra)
        import reports

        paths = reports.render(result.certificate, args.out)
        print(f"report: {paths['html']}")
    except ImportError:
        print("install pac-certify[report] for certificate.html")

    by_obstacles: dict[object, list] = defaultdict(list)
    for point in result.sweep:
        by_obstacles[point.generator.get("n_obstacles")].append(point)

    print("\nFig. 3 — PAC-Bayes bound for each generative model (rows) and N (columns):")
    ns = sorted({p.n_envs for p in result.sweep})
    print("  N_O  " + "".join(f"  N={n:<6}" for n in ns) + "  baseline (same N)")
    for n_obstacles, points in sorted(by_obstacles.items(), key=lambda kv: str(kv[0])):
        cells = {p.n_envs: p for p in points}
        row = "".join(f" {_pct(cells[n].bound)}" if n in cells else "      -  " for n in ns)
        base = "".join(f" {_pct(cells[n].baseline_bound)}" for n in ns if n in cells)
        print(f"  {n_obstacles!s:>4} {row}   {base}")

    best = max(by_obstacles, key=lambda k: (k is not None, k))  # the paper's Table I: N_O = 30
    print(f"\nTable I — N_O = {best}: bound and held-out true cost, ours vs data splitting")
    print("   N      ours: bound  true cost   Veer et al.: bound  true cost")
    for p in sorted(by_obstacles[best], key=lambda p: p.n_envs):
        print(
            f"  {p.n_envs:<6} {_pct(p.bound)}   {_pct(p.test_cost)}         "
            f"{_pct(p.baseline_bound)}   {_pct(p.baseline_test_cost)}"
        )
    cert = result.certificate
    print(f"\n{cert.guarantee}")


if __name__ == "__main__":
    try:
        main()
    except InvalidInputError as err:  # bad input: one line, exit 2 (as the CLI does)
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
