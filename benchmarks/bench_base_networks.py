"""Mean cost on the real distribution D of θ = 0 and of the shipped base networks (evaluation only).

    PYTHONPATH=. python benchmarks/bench_base_networks.py                 # 400 envs, ~1 min
    PYTHONPATH=. python benchmarks/bench_base_networks.py --weights a.npz b.npz

Draws ``--n-envs`` environments of D (the drone task's ``sample_real``, N_O = 23) from
``SeedSequence(--seed, spawn_key=(j,))``; the default seed 400 is neither a preset's
``real.seed`` (those draw through ``pac_certify.pipeline.seeds``' domains, spawn keys of two
or more entries) nor any seed the base networks were trained or selected with (D_gen only).
Prints each policy's mean cost 1 − k/K, its ratio to θ = 0 measured in the same run, and CPU
beside wall time. This is how the README's "mean cost on 400 envs of D" is measured; never use
it to choose a recipe (selection is on D_gen data only).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from simulators.drone.task import DroneTask  # noqa: E402
from simulators.drone.train_base import SWEEP_N_O  # noqa: E402
from simulators.drone.weights import base_path, read_weights  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-envs", type=int, default=400)
    parser.add_argument("--seed", type=int, default=400)
    parser.add_argument(
        "--weights", type=Path, nargs="*", help="npz files (default: the shipped base networks)"
    )
    args = parser.parse_args()
    task = DroneTask(backend="analytic")
    envs = [
        task.sample_real(np.random.default_rng(np.random.SeedSequence(args.seed, spawn_key=(j,))))
        for j in range(args.n_envs)
    ]
    paths = args.weights if args.weights else [base_path(n) for n in SWEEP_N_O]
    policies = [("theta = 0 (DepthFilter)", task.initial_params())]
    policies += [(str(p.name), read_weights(p.read_bytes())[0]) for p in paths if p.is_file()]
    print(f"{args.n_envs} envs of D (N_O = {task.real_n_obstacles}), seed {args.seed}")
    print(f"{'policy':<28} {'mean cost':>9} {'ratio':>6} {'wall s':>7} {'CPU s':>6}")
    baseline = None
    for name, theta in policies:
        wall, cpu = time.perf_counter(), time.process_time()
        cost = float(task.evaluate(theta[None], envs).mean())
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        baseline = cost if baseline is None else baseline
        print(f"{name:<28} {cost:9.4f} {cost / baseline:6.3f} {wall:7.1f} {cpu:6.1f}")


if __name__ == "__main__":
    main()
