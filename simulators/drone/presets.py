"""Run presets of the drone task (partial run configs, the keys of CONFIG_SCHEMA).

Sizing (rollouts per generator setting, ES evaluating its mean and 2·pairs perturbations per
iteration on l environments): ES m·iterations·(2·pairs + 1)·l; evaluation m·(N + N_test);
baseline per N of the sweep m·iterations·(2·pairs + 1)·min(l, N/2) + m·(N/2 + N_test).
Measured here (``benchmarks/bench_drone.py``, load 3.75): 13,200–15,700 primitive steps/s per
CPU second, ~11 steps per rollout with the base network, i.e. ~1,200 rollouts/s per core.

Algorithm A: ES from θ = 0 (the DepthFilter policy; smoke, σ = Adam steps = 0.01) or, with
``prior.warm_start`` (demo, laptop, paper), from the shipped base network of the generator's
N_O (``DroneTask.warm_start``; one for each N_O of the sweep, trained on D_gen(N_O) only).
From the base network ES takes σ = 0.001 and Adam steps 0.001 (floor σ ≥ 0.0005), so every
prior stays a small correction to it (with the original's σ₀ = 2 every perturbed policy is a
random one), and A returns the ES mean with the lowest loss on all l environments of Ŝ_i, the
warm start included (``es.select = "best"``, recorded in the certificate). Measured on the
demo's 500 held-out envs (m = 8, l = 16, 10 iterations; the former base network alone: 0.2372): mean
held-out cost of the 8 priors 0.280 with σ = Adam steps = 0.01 (ES moves weights by ≈ 0.1 in
10 steps and overfits the 16 envs), 0.227 with steps 0.003, 0.219 with σ = steps = 0.001.
With the search planner's base networks (held-out cost of N_O = 30's alone on D ≈ 0.10) the
demo's priors score 0.080–0.095 held-out and the laptop's 0.077–0.091 (README).
"""

from __future__ import annotations

from typing import Any

__all__ = ["PRESETS"]

# from θ = 0 (smoke: no warm start) larger steps, as before
_ES_FROM_ZERO = {
    "sigma": 0.01,
    "learning_rate": 0.01,
    "std_learning_rate": 0.01,
    "optimizer": "adam",
}
# from the base network (demo, laptop, paper): small steps around it
_ES = {
    "sigma": 0.001,
    "learning_rate": 0.001,
    "std_learning_rate": 0.01,
    "min_sigma": 0.0005,
    "optimizer": "adam",
    "select": "best",
}
_SWEEP_N_O = [10, 15, 20, 23, 25, 30]

PRESETS: dict[str, dict[str, Any]] = {
    # CI: ES 4·3·9·8 = 864, eval 4·200 = 800, baseline ~1.4K: ~3K rollouts.
    "smoke": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 4, "l": 8, "seed": 0},
        "es": {**_ES_FROM_ZERO, "iterations": 3, "pairs": 4},
        "real": {"n_envs": 100, "n_test": 100, "seed": 1},
        "sweep": {"generator": {}, "n_envs": []},
        "execution": {"chunk_size": 64},
    },
    # one generator setting (Table I's N_O = 30): ES 8·10·17·16 = 21.8K, eval 8K (+1K),
    # baseline at N = 500: 21.8K + 6K: ~59K rollouts ≈ 90 s at 650/s.
    "demo": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 8, "l": 16, "seed": 0, "warm_start": True},
        "es": {**_ES, "iterations": 10, "pairs": 8},
        "real": {"n_envs": 500, "n_test": 500, "seed": 1},
        "sweep": {"generator": {}, "n_envs": []},
        "execution": {"chunk_size": 64},
    },
    # Fig. 3's sweep over N_O and three N: ES 10·15·17·20 = 51K per N_O (×6 = 306K), eval
    # 10·2000·6 = 120K, baseline 3·51K + 10·(125+250+500+3000) = 192K: ~620K rollouts ≈ 16 min.
    "laptop": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 10, "l": 20, "seed": 0, "warm_start": True},
        "es": {**_ES, "iterations": 15, "pairs": 8},
        "real": {"n_envs": 1000, "n_test": 1000, "seed": 1},
        "sweep": {"generator": {"n_obstacles": _SWEEP_N_O}, "n_envs": [250, 500, 1000]},
        "execution": {"chunk_size": 64},
    },
    # the paper's Table I (§V-A): N_O = 30, m = l = 50, N ∈ {980, 1480, 4480} and the
    # data-splitting baseline at each N (Fig. 3's sweep over N_O is the laptop preset's; add it
    # with --set 'sweep.generator.n_obstacles=[10, 15, 20, 23, 25, 30]', ~6× the time)
    "paper": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 50, "l": 50, "seed": 0, "warm_start": True},
        "es": {**_ES, "iterations": 20, "pairs": 8},
        "real": {"n_envs": 4480, "n_test": 10000, "seed": 1},
        "certify": {"delta": 0.01, "objective": "kl"},
        "sweep": {"generator": {}, "n_envs": [980, 1480, 4480]},
        "execution": {"backend": "process", "chunk_size": 64},
    },
}
