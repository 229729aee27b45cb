"""Run presets of the ``toy`` task (partial run configs, see CONFIG_SCHEMA / pac_certify.config)."""

from __future__ import annotations

from typing import Any

_ES = {"pairs": 8, "sigma": 0.3, "learning_rate": 0.1, "std_learning_rate": 0.05}

PRESETS: dict[str, dict[str, Any]] = {
    # CI: the whole pipeline (priors, real/held-out costs, baseline, N sweep) in a few seconds
    "smoke": {
        "generator": {"n_discs": 4},
        "prior": {"m": 4, "l": 12, "seed": 0},
        "es": {**_ES, "iterations": 20, "pairs": 6},
        "real": {"n_envs": 300, "n_test": 600, "seed": 1},
        "baseline": {"enabled": True, "prior_fraction": 0.5},
        "sweep": {"n_envs": [100, 300]},
        "execution": {"chunk_size": 100},
    },
    # a small study on 2 cores: a generator sweep over n_discs (cf. the paper's Fig. 3) and N
    "laptop": {
        "generator": {"n_discs": 4},
        "prior": {"m": 20, "l": 30, "seed": 0},
        "es": {**_ES, "iterations": 60},
        "real": {"n_envs": 2000, "n_test": 5000, "seed": 1},
        "baseline": {"enabled": True, "prior_fraction": 0.5},
        "sweep": {"generator": {"n_discs": [2, 4, 6, 8, 10, 12, 15]}, "n_envs": [250, 500, 1000]},
        "execution": {"chunk_size": 250},
    },
    # the paper's scale (m = l = 50, N up to 4480), meant for a cluster (--backend dask)
    "paper": {
        "generator": {"n_discs": 4},
        "prior": {"m": 50, "l": 50, "seed": 0},
        "es": {**_ES, "iterations": 100},
        "real": {"n_envs": 4480, "n_test": 10000, "seed": 1},
        "baseline": {"enabled": True, "prior_fraction": 0.5},
        "sweep": {"generator": {"n_discs": [2, 4, 6, 8, 10, 12, 15]}, "n_envs": [980, 1480]},
        "execution": {"chunk_size": 500},
    },
}
