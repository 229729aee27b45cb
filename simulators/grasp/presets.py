"""Run presets of the grasp task: partial configs (keys of CONFIG_SCHEMA), sized from measurements.

Measured with ``benchmarks/bench_grasp.py`` on the 2-core development machine, shared with other
jobs (load 2-3), three runs: one rollout is ~86-94 physics steps; a core does 11-29 rollouts/s the
first time it meets an environment (object built, depth image rendered) and 18-43/s afterwards
(ES and the cost matrix meet every environment many times). Planning rate: R = 20 rollouts/s/core,
on the machine's 2 cores.

Rollouts per run ≈ ES        m · iterations · 2 · pairs · l
                 + costs     m · N · L            (L latent samples per prior, if sampled)
                 + baseline  its ES on real envs + its costs (assumed ≈ the ES term again)
                 + test      m · n_test · L

The latent scale of the policy (``policy``) makes σ = 0.5 a step of ~5 mm in the grasp depth,
which is what ES needs to see successes next to failures from z = 0; the test suite's plain
antithetic NES (σ = 0.5, 4 pairs, 8 iterations, 8 cylinders) takes the failure rate on 24 held-out
cylinders from 0.33 (z = 0) to 0.
"""

from __future__ import annotations

# smoke (CI, < 3 min for the whole pipeline):
#   ES 3·4·2·2·6 = 288, costs 3·30·L(≤4) ≤ 360, baseline ≈ 300, test 3·30·4 = 360
#   → ≈ 1.3k rollouts ≈ 33 s on 2 cores at R (+ ~1 s PyBullet start per worker)
SMOKE = {
    "prior": {"m": 3, "l": 6, "seed": 0},
    "es": {"iterations": 4, "pairs": 2, "sigma": 0.5, "learning_rate": 0.2},
    "real": {"n_envs": 30, "n_test": 30, "seed": 1},
    "certify": {"delta": 0.05, "objective": "kl"},
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

# laptop (≤ 45 min on 2 cores):
#   ES 10·15·2·4·20 = 24k, costs 10·200·L(5) = 10k, baseline ≈ 24k + 1k, test 10·300·5 = 15k
#   → ≈ 74k rollouts ≈ 31 min on 2 cores at R (≈ 15 min at the best measured warm rate)
LAPTOP = {
    "prior": {"m": 10, "l": 20, "seed": 0},
    "es": {"iterations": 15, "pairs": 4, "sigma": 0.5, "learning_rate": 0.2},
    "real": {"n_envs": 200, "n_test": 300, "seed": 1},
    "certify": {"delta": 0.01, "objective": "kl"},
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

# paper (m = 50, l = 50, N = 500, for a cluster):
#   ES 50·40·2·8·50 = 1.6M, costs 50·500·L(10) = 250k, baseline ≈ 1.6M, test 50·1000·10 = 500k
#   → ≈ 4M rollouts ≈ 55 h on one core at R, ≈ 42 min on 80 cores (the paper: ~3 h on 80 CPUs)
PAPER = {
    "prior": {"m": 50, "l": 50, "seed": 0},
    "es": {"iterations": 40, "pairs": 8, "sigma": 0.5, "learning_rate": 0.2},
    "real": {"n_envs": 500, "n_test": 1000, "seed": 1},
    "certify": {"delta": 0.01, "objective": "kl"},
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

PRESETS = {"smoke": SMOKE, "laptop": LAPTOP, "paper": PAPER}
