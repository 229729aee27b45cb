"""Drone task throughput: rollouts/s per core for each backend, depth images/s, and the ratio.

    PYTHONPATH=. python benchmarks/bench_drone.py            # ~1-2 min
    PYTHONPATH=. python benchmarks/bench_drone.py --quick    # ~20 s

Everything runs in this one process (one core; BLAS threads pinned to 1), and the two backends
are timed in the same run on the same policies and environments, so the ratio is meaningful
on a shared machine even when the absolute numbers are not. Times are CPU seconds of this
process (``time.process_time``) next to wall-clock seconds.

Policies: an ES-like population (the initial parameters plus seeded N(0, 0.03²) perturbations,
what ``evaluate`` sees during prior training) and a "straight" population whose bias favours
flying straight on (longer episodes: more steps per rollout). Environments: D_gen with
N_O = 23. Targets (issue 6): pybullet ≥ 18 rollouts/s/core, analytic ≥ 150 rollouts/s/core
and ≥ 6× pybullet.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from simulators.drone import DroneTask  # noqa: E402


def populations(task: DroneTask, size: int) -> dict[str, np.ndarray]:
    theta = task.initial_params()
    rng = np.random.default_rng(2024)
    es_like = theta + 0.03 * rng.standard_normal((size, theta.size))
    es_like[0] = theta
    straight = es_like.copy()
    for row in straight:
        task.policy.unpack(row)["fc2_b"][12] += 3.0  # primitive 12: dx = dz = 0
    return {"es_like": es_like, "straight": straight}


def timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def bench_rollouts(tasks, pops, envs_analytic, envs_pybullet) -> dict:
    out = {}
    analytic, pybullet = tasks
    for name, params in pops.items():
        row = {}
        for label, task, envs in (
            ("analytic", analytic, envs_analytic),
            ("pybullet", pybullet, envs_pybullet),
        ):
            batch, wall, cpu = timed(lambda t=task, e=envs, p=params: t.run(p, e))
            n = params.shape[0] * len(envs)
            steps = int((batch.primitives >= 0).sum())
            row[label] = {
                "rollouts": n,
                "steps_per_rollout": round(steps / n, 2),
                "cpu_s": round(cpu, 3),
                "wall_s": round(wall, 3),
                "rollouts_per_s": round(n / cpu, 1),
                "steps_per_s": round(steps / cpu, 1),
            }
        # same policies on the common environments: the costs must agree exactly
        common = envs_pybullet
        same = np.array_equal(analytic.evaluate(params, common), pybullet.evaluate(params, common))
        row["ratio_rollouts_per_s"] = round(
            row["analytic"]["rollouts_per_s"] / row["pybullet"]["rollouts_per_s"], 1
        )
        row["ratio_steps_per_s"] = round(
            row["analytic"]["steps_per_s"] / row["pybullet"]["steps_per_s"], 1
        )
        row["costs_identical_on_common_envs"] = bool(same)
        out[name] = row
    return out


def bench_images(tasks, envs, n_positions: int) -> dict:
    """Depth images per second: analytic (batched), pybullet refined, pybullet raw render."""
    analytic, pybullet = tasks
    rng = np.random.default_rng(7)
    pos = np.stack(
        [
            rng.choice([-1.0, -0.5, 0.0, 0.5, 1.0], n_positions),
            1.25 * rng.integers(0, 8, n_positions),
            2.0 + rng.choice([-0.5, 0.0, 0.5], n_positions),
        ],
        axis=1,
    )
    env = envs[0]
    a_scene = analytic.scene(env)
    _, _, cpu_a = timed(lambda: a_scene.sense(np.zeros(n_positions, np.intp), pos))
    p_scene = pybullet.scene(env)
    _, _, cpu_p = timed(lambda: p_scene.sense(np.zeros(n_positions, np.intp), pos))
    _, _, cpu_r = timed(lambda: [p_scene.render_raw(q) for q in pos])
    return {
        "analytic_images_per_s": round(n_positions / cpu_a, 1),
        "pybullet_images_per_s": round(n_positions / cpu_p, 1),
        "pybullet_raw_tinyrenderer_images_per_s": round(n_positions / cpu_r, 1),
        "ratio": round(cpu_p / cpu_a, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller batches (~20 s)")
    args = parser.parse_args()
    size, n_a, n_p, n_img = (8, 20, 4, 40) if args.quick else (16, 50, 10, 200)
    analytic, pybullet = DroneTask(backend="analytic"), DroneTask(backend="pybullet")
    envs = [
        analytic.sample_generated(np.random.default_rng([99, i]), n_obstacles=23)
        for i in range(n_a)
    ]
    pops = populations(analytic, size)
    analytic.evaluate(pops["es_like"][:2], envs[:2])  # warm-up (imports, caches)
    pybullet.evaluate(pops["es_like"][:1], envs[:1])
    report = {
        "population": size,
        "envs": {"analytic": n_a, "pybullet": n_p},
        "rollouts": bench_rollouts((analytic, pybullet), pops, envs, envs[:n_p]),
        "images": bench_images((analytic, pybullet), envs, n_img),
        "targets": {"pybullet_rollouts_per_s": 18, "analytic_rollouts_per_s": 150, "ratio": 6},
    }
    pybullet.close()
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
