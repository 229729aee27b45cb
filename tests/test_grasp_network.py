"""The learned grasp network: its weights reproduce from the script, ES on cylinders improves on
the untrained latent prior N(0, I), and the cylinder-trained policy on mugs is measured (the gap
between the generative model and the real mugs)."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from pac_certify.es import ESConfig, train_es
from simulators.grasp import GraspTask
from simulators.grasp.mugs import mug_params
from simulators.grasp.network import LATENT_DIM, WEIGHTS_FILE
from simulators.grasp.planner import planner_grasp
from simulators.grasp.policy import observe, propose


@pytest.fixture(scope="module")
def task():
    t = GraspTask()
    yield t
    t.close()


@pytest.mark.slow
def test_the_shipped_weights_reproduce_bit_for_bit_from_the_script(tmp_path):
    out = tmp_path / "w.npz"
    proc = subprocess.run(
        [sys.executable, "-m", "simulators.grasp.train_network", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
        timeout=1200,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    shipped = hashlib.sha256(WEIGHTS_FILE.read_bytes()).hexdigest()
    assert hashlib.sha256(out.read_bytes()).hexdigest() == shipped
    assert shipped in proc.stdout


def _gaussian_cost(task, mean, std, envs, seed):
    """Cost of the policy distribution N(mean, diag std²): one fresh draw per environment."""
    rng = np.random.default_rng(seed)
    return float(
        np.mean([task.rollout(mean + std * rng.standard_normal(LATENT_DIM), e) for e in envs])
    )


@pytest.fixture(scope="module")
def es_prior(task):
    """ES (algorithm A) on 10 cylinders from z = 0 with the presets' ES settings."""
    from simulators.grasp.presets import ES_SETTINGS

    train = [task.sample_generated(np.random.default_rng([20, i])) for i in range(10)]
    config = ESConfig(iterations=5, pairs=4, **ES_SETTINGS)
    res = train_es(task.evaluate, train, task.initial_params(), seed=0, config=config)
    return np.asarray(res.mean), np.asarray(res.std)


def test_es_on_cylinders_improves_on_the_untrained_latent_prior(task, es_prior):
    # 100 cylinders never used by ES, two draws of z each
    held_out = [task.sample_generated(np.random.default_rng([21, i])) for i in range(100)] * 2
    untrained = _gaussian_cost(task, np.zeros(LATENT_DIM), np.ones(LATENT_DIM), held_out, 1)
    trained = _gaussian_cost(task, *es_prior, held_out, 1)
    print(f"\ncylinders: N(0, I) fails {untrained:.3f}, the ES prior fails {trained:.3f}")
    assert trained <= untrained / 2
    assert untrained - trained >= 0.02


def _grasp_errors(task, mean, std, envs, dims_of, seed):
    """Distances (m) between the network's grasps and the privileged planner's for the same z."""
    rng = np.random.default_rng(seed)
    scene = task._scene_()
    errors = []
    for env in envs:
        o, p = env["object"], env["pose"]
        scene.place_object(json.dumps(o), task.geometry(o), p["x"], p["y"], p["yaw"])
        obs = observe(task.camera.normalise(scene.render_depth()), task.camera, task.network)
        z = mean + std * rng.standard_normal(LATENT_DIM)
        net = propose(obs, z, task.camera, task.network)  # the network's own, before clearance
        x, y, _, _ = planner_grasp(dims_of(o), z).world(p["x"], p["y"])
        errors.append(math.hypot(net.x - x, net.y - y))
    return np.array(errors)


def _mug_rim(obj):
    p = mug_params(obj["index"])
    return {"inner_radius": p.rim_radius - p.wall, "height": p.height}


def test_the_cylinder_trained_policy_on_mugs_is_measured(task, es_prior):
    """The generator-vs-real gap: the network places its grasps on mugs (never seen) less
    accurately than on cylinders, measured against the privileged planner's grasp for the same
    z; the ES prior's failure rates on both are reported."""
    cylinders = [task.sample_generated(np.random.default_rng([22, i])) for i in range(30)]
    mugs = [task.sample_real(np.random.default_rng([23, i])) for i in range(30)]
    on_cylinders = _gaussian_cost(task, *es_prior, cylinders, 2)
    on_mugs = _gaussian_cost(task, *es_prior, mugs, 2)
    cyl_err = _grasp_errors(task, *es_prior, cylinders, lambda o: o, 3)
    mug_err = _grasp_errors(task, *es_prior, mugs, _mug_rim, 3)
    print(
        f"\nES prior fails {on_cylinders:.2f} of cylinders and {on_mugs:.2f} of mugs; grasp "
        f"error vs the planner: median {1e3 * np.median(cyl_err):.1f} mm on cylinders, "
        f"{1e3 * np.median(mug_err):.1f} mm on mugs"
    )
    assert 0.0 <= on_mugs <= 1.0
    assert np.median(cyl_err) < 0.005  # the network learned the planner on cylinders
    assert np.median(mug_err) > 1.5 * np.median(cyl_err)  # and generalises worse to mugs
