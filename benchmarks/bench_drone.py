"""Drone throughput: primitive steps/s per core, the analytic kernel against PyBullet.

    PYTHONPATH=. python benchmarks/bench_drone.py            # ~40 s
    PYTHONPATH=. python benchmarks/bench_drone.py --quick    # ~5 s (+ ~30 s compiling after an edit)

Environments are parsed (their meshes built) before the timing, which is reported apart.
A primitive step is one depth image, one policy decision and the collision checks of the
primitive's 20 waypoints. One process, BLAS pinned to one thread; both backends run the same
policies in the same run (the ratio is meaningful on a shared machine even when the absolute
numbers are not). Rates are per CPU second of this process; CPU and wall seconds are printed
side by side. Policies: θ = 0 (the DepthFilter alone: untrained, what ES starts from without a
warm start), the shipped base network of N_O = 30 (trained: the warm start; its episodes are
longer) and that network perturbed by N(0, 0.01²) per weight (what ES evaluates).
Environments: D (N_O = 23). Target (issue 10): ≥ 10,000 steps/s/core (analytic).
The "kernel" rows time the compiled rollouts alone (``episode.run_rollouts`` on the packed
scene built once); ``DroneTask.run`` also looks the environments up by their parse-cache keys
and packs a list it has not seen (``envs.build_scenes``, kept in a small per-task cache, so
ES's repeated calls on one dataset pack it once): that first packing is timed apart as
"packing", the "analytic" rows are repeated calls on the packed list.
Every row is the fastest of ``--repeat`` runs (3; 1 with ``--quick``), both backends alike:
on a shared machine the fastest run is the least disturbed one. "stages" splits a primitive
step of the trained policy into the depth image and the policy's forward pass (µs per image,
compiled loops over the states its rollouts visited, fastest of the repeats).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import simulators  # noqa: E402
from simulators.drone._jit import njit  # noqa: E402
from simulators.drone.envs import build_scenes  # noqa: E402
from simulators.drone.episode import run_rollouts  # noqa: E402
from simulators.drone.policy import kernel_layout, policy_scores  # noqa: E402
from simulators.drone.render import render_depth  # noqa: E402
from simulators.drone.world import CAMERA, IMAGE_SIZE  # noqa: E402


def timed(fn, repeat: int = 1):
    """fn's result and the wall and CPU seconds of its fastest (CPU) run of ``repeat``."""
    best = None
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        out = fn()
        run = (out, time.perf_counter() - wall, time.process_time() - cpu)
        best = run if best is None or run[2] < best[2] else best
    return best


@njit
def _render_all(eyes, env_of, scene_arrays, depths) -> None:
    cyl_start, cores, face_start, planes, vert_start, verts, tris = scene_arrays
    winner = np.empty(depths.shape[1:], np.int64)
    for s in range(eyes.shape[0]):
        e = env_of[s]
        render_depth(
            eyes[s], cyl_start[e], cyl_start[e + 1], cores, face_start, planes, vert_start,
            verts, tris, depths[s], winner,
        )  # fmt: skip


@njit
def _policy_all(weights, depths, scores) -> None:
    h1, h2, h3 = np.empty((2, 24, 24)), np.empty(529), np.empty(25)
    for s in range(depths.shape[0]):
        policy_scores(weights, depths[s], h1, h2, h3, scores[s])


def stages(theta: np.ndarray, scene, repeat: int) -> dict[str, float]:
    """µs per image of the depth image and of the policy, on the states ``theta`` visits."""
    out = run_rollouts(theta, np.zeros(scene.n_envs, np.int64), np.arange(scene.n_envs), scene)
    rollout, step = np.nonzero(out["primitives"] >= 0)
    eyes = np.ascontiguousarray(out["positions"][rollout, step] + CAMERA.offset)
    depths = np.empty((len(eyes), IMAGE_SIZE, IMAGE_SIZE))
    arrays = (scene.cyl_start, scene.cores, scene.face_start, scene.planes, scene.vert_start,
              scene.verts, scene.tris)  # fmt: skip
    weights, scores = kernel_layout(theta)[0], np.empty((len(eyes), 25))
    jobs = {
        "render_us": lambda: _render_all(eyes, rollout.astype(np.int64), arrays, depths),
        "policy_us": lambda: _policy_all(weights, depths, scores),
    }
    result = {"states": len(eyes)}
    for name, job in jobs.items():
        job()  # compile (or load the cache) first
        result[name] = round(1e6 * timed(job, repeat)[2] / len(eyes), 1)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeat", type=int, default=None, help="runs per row (fastest kept)")
    args = parser.parse_args()
    n_a, n_p = (100, 4) if args.quick else (1000, 12)
    repeat = args.repeat or (1 if args.quick else 3)
    analytic = simulators.make("drone")
    pybullet = simulators.make("drone", backend="pybullet")
    envs = [analytic.sample_real(np.random.default_rng([99, i])) for i in range(n_a)]
    rng = np.random.default_rng(2024)
    trained = analytic.warm_start({"n_obstacles": 30}).params[None, :]
    pops = {
        "untrained": np.zeros((1, analytic.policy_dim)),
        "trained": trained,
        "perturbed": trained + 0.01 * rng.standard_normal((1, analytic.policy_dim)),
    }
    analytic.evaluate(pops["untrained"], envs[:2])  # warm-up: numba compile or cache load
    pybullet.evaluate(pops["untrained"], envs[:1])
    _, _, parse_cpu = timed(lambda: [analytic.parse(e) for e in envs[2:]])
    for env in envs[:n_p]:  # the same parsed environments for the pybullet backend
        pybullet.parse(env)
    scene = build_scenes([analytic.parse(e) for e in envs])
    none = np.zeros(0, np.int64)  # no rollout: the task only packs the list (and keeps it)
    _, _, pack_cpu = timed(lambda: analytic.run(pops["untrained"], none, none, envs))
    rows = {}
    for name, theta in pops.items():
        row = {}
        for label, task, sub in (("analytic", analytic, envs), ("pybullet", pybullet, envs[:n_p])):
            idx = np.arange(len(sub))
            out, wall, cpu = timed(
                lambda t=task, s=sub, i=idx, th=theta: t.run(th, 0 * i, i, s), repeat
            )
            steps = int((out["primitives"] >= 0).sum())
            row[label] = {
                "rollouts": len(sub),
                "steps_per_rollout": round(steps / len(sub), 2),
                "steps_per_s": round(steps / cpu, 1),
                "rollouts_per_s": round(len(sub) / cpu, 1),
                "cpu_s": round(cpu, 3),
                "wall_s": round(wall, 3),
            }
        idx = np.arange(n_a)
        out, wall, cpu = timed(lambda th=theta, i=idx: run_rollouts(th, 0 * i, i, scene), repeat)
        steps = int(out["steps"])
        row["kernel"] = {
            "rollouts": n_a,
            "steps_per_rollout": round(steps / n_a, 2),
            "steps_per_s": round(steps / cpu, 1),
            "rollouts_per_s": round(n_a / cpu, 1),
            "cpu_s": round(cpu, 3),
            "wall_s": round(wall, 3),
        }
        same = np.array_equal(
            analytic.evaluate(theta, envs[:n_p]), pybullet.evaluate(theta, envs[:n_p])
        )
        row["ratio_steps_per_s"] = round(
            row["analytic"]["steps_per_s"] / row["pybullet"]["steps_per_s"], 1
        )
        row["costs_identical"] = bool(same)
        rows[name] = row
    pybullet.close()
    report = {
        "load_average": os.getloadavg(),
        "repeat": repeat,
        "stages_trained": stages(pops["trained"], scene, repeat),
        "parse_ms_per_env": round(1000 * parse_cpu / max(1, n_a - 2), 2),
        "packing_cpu_s": round(pack_cpu, 3),
        "rollouts": rows,
        "target_steps_per_s": 10_000,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"load average {report['load_average'][0]:.2f} (numbers are upper bounds under load)")
    print(f"parsing an environment (20 drawn meshes): {report['parse_ms_per_env']} ms CPU")
    print(f"packing {n_a} parsed environments (once per list and task): {pack_cpu:.3f} s CPU")
    st = report["stages_trained"]
    print(
        f"stages of the trained policy's {st['states']} steps: depth image {st['render_us']} µs, "
        f"policy {st['policy_us']} µs per image (CPU)"
    )
    print(f"each row: the fastest of {repeat} runs")
    print(
        f"{'policy':<10} {'backend':<9} {'rollouts':>8} {'steps/s':>9} {'rollouts/s':>11} "
        f"{'steps/rollout':>14} {'CPU s':>8} {'wall s':>8}"
    )
    for name, row in rows.items():
        for backend in ("analytic", "kernel", "pybullet"):
            r = row[backend]
            print(
                f"{name:<10} {backend:<9} {r['rollouts']:>8} {r['steps_per_s']:>9.0f} "
                f"{r['rollouts_per_s']:>11.1f} {r['steps_per_rollout']:>14.2f} {r['cpu_s']:>8.2f} "
                f"{r['wall_s']:>8.2f}"
            )
        same = "identical" if row["costs_identical"] else "DIFFERENT"
        print(f"{name:<10} {'ratio':<9} {row['ratio_steps_per_s']:>8.1f}x   costs {same}")


if __name__ == "__main__":
    main()
