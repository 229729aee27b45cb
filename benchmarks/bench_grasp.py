"""Grasp task speed: CPU time per rollout (camera and network included), where it goes, and the
same grasps in a slow reference episode.

    PYTHONPATH=. python benchmarks/bench_grasp.py                 # ~2 min on one core
    PYTHONPATH=. python benchmarks/bench_grasp.py --fidelity 200  # + outcome agreement (~10 min)
    PYTHONPATH=. python benchmarks/bench_grasp.py --fidelity 200 --grasps network

One process, one core; every time is CPU time (``time.process_time``) beside wall time, so a
loaded machine inflates the wall column, not the CPU one. Rows:

- **cold** rollouts: every environment new (object built, image rendered, network encoding),
  for generated cylinders and real mugs, policy z ~ N(0, I);
- **warm** rollouts: the same environments again with other z (what ES and the cost matrices do:
  the observation is cached), with the time split into setup / camera+encoder / decoder /
  physics and the physics into approach / close / lift / hold;
- **reference episode** (same run, same grasps): 480 Hz, 100 solver iterations, the hold at
  480 Hz too; the ratio is its CPU time over the default's;
- camera render, network encoding and decoding alone; V-HACD build vs cache hit;
- ``--fidelity N``: on N random grasps around the planner's (cylinders and mugs; with
  ``--grasps network`` the network's grasps for z ~ N(0, I) instead), how often the
  outcome equals the reference's (agreements, optimistic and pessimistic errors, and which of the
  reference's outcomes — success, miss or slip, after a rim landing or not — the disagreements
  were) for the speed levers added one by one (``FIDELITY_RUNS``), the
  full Panda arm (``robot="arm"``), and the reference's own when the grasp moves by 0.1 mm (the
  contact physics' sensitivity).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from simulators.grasp import GraspTask, export_mugs, mugs, shapes
from simulators.grasp.meshes import MeshLibrary
from simulators.grasp.network import LATENT_DIM
from simulators.grasp.policy import command, observe
from simulators.grasp.scene import EpisodeSettings, Grasp, GraspScene

#: every step simulated: no kinematic free-space motion, no early end of a decided failure, the
#: object awake from the close on
REFERENCE = EpisodeSettings(
    time_step=1 / 480,
    solver_iterations=100,
    hold_time_step=None,
    kinematic_free_space=False,
    stop_when_decided=False,
    sleep_until_touched=False,
)


class Clock:
    def __enter__(self):
        self.cpu, self.wall = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.cpu = time.process_time() - self.cpu
        self.wall = time.perf_counter() - self.wall


def bench_rollouts(n: int) -> dict:
    out = {}
    rng = np.random.default_rng(0)
    for kind in ("cylinders", "mugs"):
        task = GraspTask()
        if kind == "cylinders":
            envs = [task.sample_generated(np.random.default_rng([1, i])) for i in range(n)]
        else:
            envs = [task.sample_real(np.random.default_rng([2, i])) for i in range(n)]
        zs = rng.standard_normal((2, n, LATENT_DIM))
        with Clock() as cold:
            costs = [task.rollout(z, e) for z, e in zip(zs[0], envs, strict=True)]
        task.profile = dict.fromkeys(task.profile, 0.0)
        task._scene_().phase_seconds.clear()
        with Clock() as warm:
            costs += [task.rollout(z, e) for z, e in zip(zs[1], envs, strict=True)]
        prof = {k: v / n for k, v in task.profile.items() if k != "n"}
        phases = {k: v / n for k, v in task._scene_().phase_seconds.items()}
        task.close()
        out[kind] = {
            "n": n,
            "success": 1.0 - float(np.mean(costs)),
            "cold_cpu_ms": 1e3 * cold.cpu / n,
            "cold_wall_ms": 1e3 * cold.wall / n,
            "warm_cpu_ms": 1e3 * warm.cpu / n,
            "warm_wall_ms": 1e3 * warm.wall / n,
            "warm_split_ms": {k: 1e3 * v for k, v in prof.items()},
            "physics_phases_cpu_ms": {k: 1e3 * v for k, v in phases.items()},
        }
    return out


def _grasps(n: int, seed: int):
    """Random grasps around the planner's pinches of cylinders and mugs (the pinch point ±3 cm
    radially, 0–4 cm deep, ±20°): successes, rim landings, misses and slips."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        if k % 2 == 0:
            dims = shapes.sample_cylinder_dims(rng, **shapes.GENERATOR_DEFAULTS)
            g, key, r_in = shapes.hollow_cylinder(**dims), json.dumps(dims), dims["inner_radius"]
        else:
            i = int(rng.integers(500))
            g, key = mugs.mug(i), f"mug{i}"
            p = mugs.mug_params(i)
            r_in = p.rim_radius - p.wall
        x, y, yaw = (
            rng.uniform(0.45, 0.55),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-math.pi, math.pi),
        )
        phi = rng.uniform(-math.pi, math.pi)
        rho = r_in + 0.03 + rng.uniform(-0.03, 0.03)
        depth = rng.uniform(0.0, 0.04)
        grasp = Grasp(
            x + rho * math.cos(phi), y + rho * math.sin(phi), g.top_height - depth,
            phi + rng.uniform(-0.35, 0.35),
        )  # fmt: skip
        rows.append((g, key, (x, y, yaw), grasp))
    return rows


def _network_grasps(n: int, seed: int):
    """The same kind of objects and poses, each grasped where the network puts z ~ N(0, I)
    (the grasps ES and the cost matrices try)."""
    task = GraspTask()
    scene = task._scene_()
    rows = []
    for g, key, (x, y, yaw), _ in _grasps(n, seed):
        scene.place_object(key, g, x, y, yaw)
        observation = observe(
            task.camera.normalise(scene.render_depth()), task.camera, task.network
        )
        z = np.random.default_rng([seed, len(rows)]).standard_normal(LATENT_DIM)
        rows.append((g, key, (x, y, yaw), command(observation, z, task.camera, task.network)))
    task.close()
    return rows


def _outcomes(scene: GraspScene, rows, shift: float = 0.0) -> tuple[list, Clock]:
    """Outcomes of ``rows``; the clock times ``execute`` alone (not placing the object)."""
    out, cpu, wall = [], 0.0, 0.0
    for g, key, (x, y, yaw), grasp in rows:
        scene.place_object(key, g, x, y, yaw)
        moved = Grasp(grasp.x + shift, grasp.y, grasp.height, grasp.yaw)
        with Clock() as clock:
            out.append(scene.execute(moved, g.top_height))
        cpu, wall = cpu + clock.cpu, wall + clock.wall
    clock.cpu, clock.wall = cpu, wall
    return out, clock


def bench_reference_episode(n: int) -> dict:
    rows = _grasps(n, seed=3)
    result = {}
    for label, settings in (("default", EpisodeSettings()), ("reference", REFERENCE)):
        scene = GraspScene(settings=settings)
        _, clock = _outcomes(scene, rows)
        scene.close()
        result[label] = {"cpu_ms": 1e3 * clock.cpu / n, "wall_ms": 1e3 * clock.wall / n}
    result["ratio"] = result["reference"]["cpu_ms"] / result["default"]["cpu_ms"]
    return result


#: the speed levers, added one by one to the settings of before (issue 11's first episode)
_ALL_OFF = EpisodeSettings(
    kinematic_free_space=False, stop_when_decided=False, sleep_until_touched=False
)
FIDELITY_RUNS = (
    ("no levers", _ALL_OFF, "hand", 0.0),
    ("+ decided failures end", replace(_ALL_OFF, stop_when_decided=True), "hand", 0.0),
    ("+ asleep until touched (default)", EpisodeSettings(), "hand", 0.0),
    (
        "+ kinematic free space (off)",
        replace(EpisodeSettings(), kinematic_free_space=True),
        "hand",
        0.0,
    ),
    ("reference moved 0.1 mm", REFERENCE, "hand", 1e-4),
    ("arm", EpisodeSettings(), "arm", 0.0),
)


def _kind(outcome) -> str:
    """What happened: success, miss (the fingers closed on nothing) or slip (they closed on the
    object, which did not stay up), each after a rim landing (the descent stopped on contact)
    or not."""
    if outcome.success:
        kind = "success"
    elif outcome.opening < 0.002:
        kind = "miss"
    else:
        kind = "slip"
    return f"{kind} after a rim landing" if outcome.guarded_stop else kind


def bench_fidelity(n: int, source: str = "planner") -> dict:
    rows = _grasps(n, seed=7) if source == "planner" else _network_grasps(n, seed=7)
    scene = GraspScene(settings=REFERENCE)
    reference, clock = _outcomes(scene, rows)
    scene.close()
    ref = np.array([o.success for o in reference])
    kinds = [_kind(o) for o in reference]
    runs = {"reference": {"cpu_ms": 1e3 * clock.cpu / n}}
    for label, settings, robot, shift in FIDELITY_RUNS:
        scene = GraspScene(settings=settings, robot=robot)
        outcomes, clock = _outcomes(scene, rows, shift)
        phases = {k: 1e3 * v / n for k, v in scene.phase_seconds.items()}
        scene.close()
        ok = np.array([o.success for o in outcomes])
        runs[label] = {
            "cpu_ms": 1e3 * clock.cpu / n,
            "phases_cpu_ms": phases,
            "success": float(ok.mean()),
            "agree": int((ok == ref).sum()),
            "optimistic": int((ok & ~ref).sum()),  # succeeds where the reference fails
            "pessimistic": int((ref & ~ok).sum()),
            "disagree_by_reference_kind": dict(
                Counter(k for k, a, b in zip(kinds, ok, ref, strict=True) if a != b)
            ),
        }
    return {
        "n": n,
        "grasps": source,
        "reference_success": float(ref.mean()),
        "reference_kinds": dict(Counter(kinds)),
        "runs": runs,
    }


def bench_components(n: int) -> dict:
    task = GraspTask()
    scene = task._scene_()
    scene.place_object("mug0", mugs.mug(0), 0.5, 0.0, 0.3)
    with Clock() as render:
        for _ in range(n):
            image = task.camera.normalise(scene.render_depth())
    with Clock() as encode:
        for _ in range(n):
            obs = observe(image, task.camera, task.network)
    zs = np.random.default_rng(0).standard_normal((n, LATENT_DIM))
    with Clock() as decode:
        for z in zs:
            task.network.decode(obs.encoding, z[None])
    task.close()
    return {
        "render_ms": 1e3 * render.cpu / n,
        "encode_ms": 1e3 * encode.cpu / n,
        "decode_us": 1e6 * decode.cpu / n,
    }


def bench_vhacd() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        export_mugs(Path(tmp) / "m", 1)
        lib = MeshLibrary(Path(tmp) / "m", cache_dir=Path(tmp) / "cache")
        spec = lib.spec(0)
        t0 = time.perf_counter()
        g = lib.geometry(spec["file"], spec["sha256"])
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        lib.geometry(spec["file"], spec["sha256"])
        hit = time.perf_counter() - t0
        return {"build_s": build, "cache_hit_s": hit, "hulls": len(g.convex_parts)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="environments per rollout benchmark")
    ap.add_argument("--fidelity", type=int, default=0, help="random grasps for the agreement")
    ap.add_argument(
        "--grasps",
        choices=("planner", "network"),
        default="planner",
        help="the fidelity's grasps: random around the planner's, or the network's with z ~ N(0, I)",
    )
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    result = {
        "rollouts": bench_rollouts(args.n),
        "episode_vs_reference": bench_reference_episode(max(4, args.n // 4)),
        "components": bench_components(20),
        "vhacd": bench_vhacd(),
    }
    if args.fidelity:
        result["fidelity"] = bench_fidelity(args.fidelity, args.grasps)
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{'rollouts':10s} {'success':>8s} {'cold CPU ms':>12s} {'warm CPU ms':>12s} "
          f"{'warm wall ms':>13s} {'rollouts/s/core (warm CPU)':>27s}")  # fmt: skip
    for kind, r in result["rollouts"].items():
        print(
            f"{kind:10s} {100 * r['success']:7.0f}% {r['cold_cpu_ms']:12.1f} "
            f"{r['warm_cpu_ms']:12.1f} {r['warm_wall_ms']:13.1f} {1e3 / r['warm_cpu_ms']:27.1f}"
        )
        split = ", ".join(f"{k} {v:.1f}" for k, v in r["warm_split_ms"].items())
        phases = ", ".join(f"{k} {v:.1f}" for k, v in r["physics_phases_cpu_ms"].items())
        print(f"{'':10s} warm wall ms: {split}; physics CPU ms: {phases}")
    e = result["episode_vs_reference"]
    print(
        f"episode   : default {e['default']['cpu_ms']:.1f} ms CPU vs reference (480 Hz, 100 "
        f"iterations) {e['reference']['cpu_ms']:.1f} ms CPU: ratio {e['ratio']:.1f}x"
    )
    c = result["components"]
    print(
        f"components: render {c['render_ms']:.2f} ms, network encode {c['encode_ms']:.2f} ms, "
        f"decode {c['decode_us']:.0f} us (CPU)"
    )
    v = result["vhacd"]
    print(
        f"vhacd     : build {v['build_s']:.2f} s ({v['hulls']} hulls), cache hit {1e3 * v['cache_hit_s']:.1f} ms"
    )
    if "fidelity" in result:
        f = result["fidelity"]
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(f["reference_kinds"].items()))
        print(f"fidelity  : {f['n']} grasps ({f['grasps']}'s); the reference's outcomes: {kinds}")
        print(
            f"{'':10s} {'episode':34s} {'CPU ms':>7s} {'agree':>7s} {'optim.':>7s} "
            f"{'pessim.':>7s}  physics CPU ms; disagreements by the reference's outcome"
        )
        for label, r in f["runs"].items():
            if label == "reference":
                print(f"{'':10s} {label:34s} {r['cpu_ms']:7.1f}")
                continue
            phases = ", ".join(f"{k} {v:.1f}" for k, v in r["phases_cpu_ms"].items())
            by = ", ".join(f"{k} {v}" for k, v in sorted(r["disagree_by_reference_kind"].items()))
            print(
                f"{'':10s} {label:34s} {r['cpu_ms']:7.1f} {r['agree']:7d} {r['optimistic']:7d} "
                f"{r['pessimistic']:7d}  {phases}; {by or '-'}"
            )


if __name__ == "__main__":
    main()
