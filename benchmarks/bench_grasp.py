"""Grasp task speed: rollouts/s on one core, where the time goes, V-HACD build vs cache hit.

    PYTHONPATH=. python benchmarks/bench_grasp.py            # ~1 min
    PYTHONPATH=. python benchmarks/bench_grasp.py --fidelity 200   # + step-count check (~5 min)

Reports (one process, one core):
- cold rollouts/s (first time each environment is seen: object built, depth image rendered) and
  warm rollouts/s (features cached, as in ES and in the cost matrix where every env meets many
  policies), for generated cylinders and for mugs;
- the share of the time in setup (object swap, arm reset), camera, policy and physics (stepping
  plus the three inverse-kinematics solves);
- in-run baselines, as ratios: the default episode against a slow reference episode (descend at
  5 cm/s, close for a full 0.4 s, lift over 1 s, hold 1 s), and the 128×128 depth image with the Panda
  invisible to the camera (the default) against the Panda visible;
- V-HACD: build time of one mug exported as OBJ, and the cache-hit time;
- with ``--fidelity N``: on N random grasps, how often the default (few-steps) episode agrees
  with the slow reference, next to how often the reference agrees with itself when the grasp is
  moved by 0.1 mm (the simulator's own sensitivity: no shorter episode can do better than that).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from simulators.grasp import GraspTask, export_mugs, shapes
from simulators.grasp.meshes import MeshLibrary
from simulators.grasp.scene import EpisodeTiming, Grasp, GraspScene

REFERENCE = EpisodeTiming(descend_speed=0.05, close=96, settle=96, lift=240, hold=240)


def _z() -> np.ndarray:
    z = np.zeros(10)
    z[0], z[4] = 1.0, 1.0  # rim centre, fingertips 1 cm below the top: a good policy
    return z


def bench_rollouts(n: int) -> dict:
    out = {}
    for kind in ("cylinders", "mugs"):
        task = GraspTask()
        if kind == "cylinders":
            envs = [task.sample_generated(np.random.default_rng([1, i])) for i in range(n)]
        else:
            envs = [task.sample_real(np.random.default_rng([2, i])) for i in range(n)]
        z = _z()
        t0 = time.perf_counter()
        costs = [task.rollout(z, e) for e in envs]
        cold = time.perf_counter() - t0
        cold_profile = dict(task.profile)
        for key in ("setup", "camera", "policy", "physics", "n"):
            task.profile[key] = 0.0 if key != "n" else 0
        t0 = time.perf_counter()
        for e in envs:
            task.rollout(z + 0.01, e)
        warm = time.perf_counter() - t0
        warm_profile = dict(task.profile)
        steps = np.mean([task.run_episode(z, e).outcome.steps for e in envs[:20]])
        task.close()
        total = sum(cold_profile[k] for k in ("setup", "camera", "policy", "physics"))
        out[kind] = {
            "n": n,
            "success_rate": 1.0 - float(np.mean(costs)),
            "cold_rollouts_per_s": n / cold,
            "warm_rollouts_per_s": n / warm,
            "mean_steps": float(steps),
            "cold_share": {
                k: cold_profile[k] / total for k in ("setup", "camera", "policy", "physics")
            },
            "warm_share": {
                k: warm_profile[k]
                / sum(warm_profile[j] for j in ("setup", "camera", "policy", "physics"))
                for k in ("setup", "camera", "policy", "physics")
            },
        }
    return out


def bench_reference_episode(n: int) -> dict:
    """Default episode vs the slow reference episode, same grasps, same process."""
    task = GraspTask()
    envs = [task.sample_real(np.random.default_rng([3, i])) for i in range(n)]
    scene_fast, scene_ref = GraspScene(), GraspScene(timing=REFERENCE)
    times = {}
    for label, scene in (("default", scene_fast), ("reference", scene_ref)):
        t0, steps = time.perf_counter(), 0
        for e in envs:
            g = task.geometry(e["object"])
            p = e["pose"]
            scene.reset_arm()
            scene.place_object(json.dumps(e["object"]), g, p["x"], p["y"], p["yaw"])
            grasp = Grasp(p["x"], p["y"], g.top_height - 0.005, 0.0)
            steps += scene.execute(grasp).steps
        times[label] = {"s_per_episode": (time.perf_counter() - t0) / n, "steps": steps / n}
    scene_fast.close()
    scene_ref.close()
    task.close()
    times["speedup"] = times["reference"]["s_per_episode"] / times["default"]["s_per_episode"]
    return times


def bench_ik(n: int) -> dict:
    """Inverse kinematics solve time (three per rollout, counted in "physics" above)."""
    scene = GraspScene()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(n):
        scene.inverse_kinematics(
            rng.uniform(0.45, 0.55),
            rng.uniform(-0.05, 0.05),
            rng.uniform(0.02, 0.15),
            rng.uniform(-1.5, 1.5),
        )
    scene.close()
    return {"ms_per_solve": 1e3 * (time.perf_counter() - t0) / n}


def bench_camera(n: int) -> dict:
    scene = GraspScene()
    g = shapes.mug(0)
    scene.place_object("mug0", g, 0.5, 0.0, 0.3)
    t0 = time.perf_counter()
    for _ in range(n):
        scene.render_depth()
    hidden = (time.perf_counter() - t0) / n
    for link in range(-1, pb.getNumJoints(scene.arm, physicsClientId=scene.client)):
        pb.changeVisualShape(scene.arm, link, rgbaColor=[1, 1, 1, 1], physicsClientId=scene.client)
    t0 = time.perf_counter()
    for _ in range(n):
        scene.render_depth()
    visible = (time.perf_counter() - t0) / n
    scene.close()
    return {
        "ms_arm_hidden": 1e3 * hidden,
        "ms_arm_visible": 1e3 * visible,
        "ratio": visible / hidden,
    }


def bench_vhacd() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        export_mugs(Path(tmp) / "m", 1)
        lib = MeshLibrary(Path(tmp) / "m", cache_dir=Path(tmp) / "cache")
        spec = lib.spec(0)
        t0 = time.perf_counter()
        g = lib.geometry(spec["file"], spec["sha256"])
        build = time.perf_counter() - t0
        hit_first = lib.last_cache_hit
        t0 = time.perf_counter()
        lib.geometry(spec["file"], spec["sha256"])
        hit = time.perf_counter() - t0
        return {
            "build_s": build,
            "cache_hit_s": hit,
            "hulls": len(g.convex_parts),
            "cache_hit_flags": [hit_first, lib.last_cache_hit],
        }


def bench_fidelity(n: int, seed: int = 7) -> dict:
    """Agreement of the default episode with the slow reference on random, realistic grasps."""
    rng = np.random.default_rng(seed)
    fast, ref = GraspScene(), GraspScene(timing=REFERENCE)
    rows = []
    for k in range(n):
        if k % 2 == 0:
            dims = shapes.sample_cylinder_dims(
                rng, max_inner_radius=0.0175, min_inner_radius=0.01, min_wall=0.003
            )
            g, key = shapes.hollow_cylinder(**dims), json.dumps(dims)
        else:
            i = int(rng.integers(500))
            g, key = shapes.mug(i), f"mug{i}"
        x, y, yaw = rng.uniform(0.45, 0.55), rng.uniform(-0.05, 0.05), rng.uniform(-np.pi, np.pi)
        r, a = 0.008 * np.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
        grasp = Grasp(
            x + r * np.cos(a),
            y + r * np.sin(a),
            rng.uniform(0.3, 0.85) * g.top_height,
            rng.uniform(-np.pi / 2, np.pi / 2),
        )
        moved = Grasp(grasp.x + 1e-4, grasp.y, grasp.height, grasp.yaw)
        res = []
        for scene, gr in ((ref, grasp), (ref, moved), (fast, grasp)):
            scene.reset_arm()
            scene.place_object(key, g, x, y, yaw)
            res.append(scene.execute(gr).success)
        rows.append(res)
    fast.close()
    ref.close()
    r = np.array(rows)
    return {
        "n": n,
        "reference_success": float(r[:, 0].mean()),
        "default_success": float(r[:, 2].mean()),
        "default_agrees_with_reference": float((r[:, 2] == r[:, 0]).mean()),
        "reference_agrees_with_itself_moved_0.1mm": float((r[:, 1] == r[:, 0]).mean()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60, help="environments per rollout benchmark")
    ap.add_argument("--fidelity", type=int, default=0, help="random grasps for the step check")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    result = {
        "rollouts": bench_rollouts(args.n),
        "episode_vs_reference": bench_reference_episode(20),
        "camera": bench_camera(30),
        "ik": bench_ik(100),
        "vhacd": bench_vhacd(),
    }
    if args.fidelity:
        result["fidelity"] = bench_fidelity(args.fidelity)
    if args.json:
        print(json.dumps(result, indent=2))
        return
    for kind, r in result["rollouts"].items():
        share = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["cold_share"].items())
        wshare = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["warm_share"].items())
        print(
            f"{kind:9s}: cold {r['cold_rollouts_per_s']:.1f}/s ({share}); "
            f"warm {r['warm_rollouts_per_s']:.1f}/s ({wshare}); "
            f"{r['mean_steps']:.0f} steps; success {100 * r['success_rate']:.0f}%"
        )
    e = result["episode_vs_reference"]
    print(
        f"episode  : default {1e3 * e['default']['s_per_episode']:.1f} ms / "
        f"{e['default']['steps']:.0f} steps vs reference {1e3 * e['reference']['s_per_episode']:.1f}"
        f" ms / {e['reference']['steps']:.0f} steps: {e['speedup']:.1f}x"
    )
    c = result["camera"]
    print(
        f"camera   : {c['ms_arm_hidden']:.1f} ms (arm hidden) vs {c['ms_arm_visible']:.1f} ms "
        f"(arm visible): {c['ratio']:.1f}x"
    )
    print(f"ik       : {result['ik']['ms_per_solve']:.2f} ms per solve (3 per rollout)")
    v = result["vhacd"]
    print(
        f"vhacd    : build {v['build_s']:.2f} s ({v['hulls']} hulls), cache hit "
        f"{1e3 * v['cache_hit_s']:.1f} ms, hit flags {v['cache_hit_flags']}"
    )
    if "fidelity" in result:
        f = result["fidelity"]
        print(
            f"fidelity : n={f['n']}: default agrees with reference {100 * f['default_agrees_with_reference']:.1f}%"
            f" (reference vs itself moved 0.1 mm: {100 * f['reference_agrees_with_itself_moved_0.1mm']:.1f}%);"
            f" success default {100 * f['default_success']:.1f}% vs reference {100 * f['reference_success']:.1f}%"
        )


if __name__ == "__main__":
    main()
