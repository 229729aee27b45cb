"""Run presets of the drone task: partial run configs (the keys of CONFIG_SCHEMA).

Sizing. Rollouts per generator setting g (ES evaluates its mean and 2·pairs perturbations per
iteration, on l environments):

    ES          m · iterations · (2·pairs + 1) · l
    evaluation  m · (N + N_test)          (+ N + N_test once for the initial policy)
    baseline    per N of the sweep: m · iterations · (2·pairs + 1) · min(l, N/2)
                                    + m · (N/2 + N_test)

Measured throughput of the analytic backend (``benchmarks/bench_drone.py``, one core of this
2-core machine): ~2,500 rollout steps/s whatever the batch shape, i.e. ~800 rollouts/s for
untrained policies (~3 steps) and ~550/s for policies that survive ~4.7 steps. We size with
300 rollouts/s per core for the whole pipeline (a shared machine, longer episodes as ES
improves, pipeline overhead), i.e. 600/s on 2 cores.

Measured end to end with the pipeline's ``pac-certify run --workers 2`` on this machine while
other jobs ran (load 2–4.5): smoke 3,392 rollouts in 7.6 s; demo 80,536 in 107 s; laptop
774,550 in 1,227 s (20.5 min, 634 rollouts/s).

ES hyper-parameters: σ = 0.03, Adam step 0.03 (mean and log-σ). With the He-initialised
network they improve the held-out cost on D_gen (N_O = 30) of every one of four priors, from
0.815 to 0.61–0.72 (mean 0.68) in 15 iterations with l = 16 and 8 pairs, and to 0.67–0.79
(mean 0.74) in 10 iterations with l = 12 and 6 pairs; ``tests/test_drone_es.py`` runs the
latter on two datasets. With σ = 0.1 every perturbed policy is random (no progress in 30
iterations), and PyTorch's default (smaller) initialisation makes small perturbations no-ops
(see ``DepthPolicy.initial_params``).
"""

from __future__ import annotations

from typing import Any

__all__ = ["PRESETS"]

_ES = {"sigma": 0.03, "learning_rate": 0.03, "std_learning_rate": 0.03, "optimizer": "adam"}
_SWEEP_N_O = [10, 15, 20, 23, 25, 30]

PRESETS: dict[str, dict[str, Any]] = {
    # CI: 4 priors, 3 ES iterations on 8 envs.
    # ES 4·3·9·8 = 864, eval 4·(100+100) = 800 (+200), baseline 864 + 4·(50+100) = 600:
    # ~3.3K rollouts ≈ 6 s of compute; < 2 min with process start-up.
    "smoke": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 4, "l": 8, "seed": 0},
        "es": {**_ES, "iterations": 3, "pairs": 4},
        "real": {"n_envs": 100, "n_test": 100, "seed": 1},
        "sweep": {"generator": {}, "n_envs": []},
        "execution": {"chunk_size": 64},
    },
    # `pac-certify demo`: one generator setting (Table I's N_O = 30), ≤ 5 min on 2 cores.
    # ES 8·15·17·16 = 32.6K, eval 8·(500+500) = 8K (+1K), baseline at N = 500:
    # 8·15·17·16 = 32.6K + 8·(250+500) = 6K: ~80K rollouts ≈ 135 s at 600/s.
    "demo": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 8, "l": 16, "seed": 0},
        "es": {**_ES, "iterations": 15, "pairs": 8},
        "real": {"n_envs": 500, "n_test": 500, "seed": 1},
        "sweep": {"generator": {}, "n_envs": []},
        "execution": {"chunk_size": 64},
    },
    # The full pipeline at laptop scale: Fig. 3's sweep over N_O and three N, ≤ 30 min.
    # ES 10·20·17·20 = 68K per N_O, ×6 = 408K; eval 10·(1000+1000) ×6 = 120K (+2K);
    # baseline at N ∈ {250, 500, 1000}: 3·68K = 204K + 10·(125+250+500+3·1000) = 39K.
    # ~773K rollouts ≈ 21 min at 600/s.
    "laptop": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 10, "l": 20, "seed": 0},
        "es": {**_ES, "iterations": 20, "pairs": 8},
        "real": {"n_envs": 1000, "n_test": 1000, "seed": 1},
        "sweep": {"generator": {"n_obstacles": _SWEEP_N_O}, "n_envs": [250, 500, 1000]},
        "execution": {"chunk_size": 64},
    },
    # The paper's scale (§V-A): m = l = 50, N ∈ {980, 1480, 4480}; meant for Dask on a cluster.
    # ES 50·100·17·50 = 4.25M per N_O, ×6 = 25.5M; baseline 3·4.25M = 12.8M; eval
    # 50·(4480+10000)·6 + 50·(490+740+2240+3·10000) ≈ 6.0M: ~44M rollouts ≈ 25 core-hours.
    "paper": {
        "task_params": {"backend": "analytic"},
        "generator": {"n_obstacles": 30},
        "prior": {"m": 50, "l": 50, "seed": 0},
        "es": {**_ES, "iterations": 100, "pairs": 8},
        "real": {"n_envs": 4480, "n_test": 10000, "seed": 1},
        "certify": {"delta": 0.01, "objective": "kl"},
        "sweep": {"generator": {"n_obstacles": _SWEEP_N_O}, "n_envs": [980, 1480, 4480]},
        "execution": {"backend": "dask", "chunk_size": 64},
    },
}
