"""Run presets of the grasp task: partial configs (keys of ``pac_certify.config.SCHEMA``).

All three use Gaussian prior policies (``prior.policy = "gaussian"``), as the paper does (§V-B):
prior policy i is the ES search distribution N(μ_i, diag σ_i²) over the latent z trained on
cylinder dataset Ŝ_i, the posterior a mixture of them, certified with the sampled bound at
δ + δ′ (``pac_certify.gaussian_prior``).

Rates, measured on the 2-core development machine shared with other jobs (load 3-5): one rollout
is ~86-94 physics steps; a core does 11-29 rollouts/s the first time it meets an environment
(object built, depth image rendered) and 18-43/s afterwards; whole pipeline runs reached
23-26 rollouts/s on 2 workers. Planning rate: 12 rollouts/s/core.

Rollouts per run ≈ ES          m · (iterations · (2·pairs + 1) + 1) · l
                 + baseline ES the same again (its datasets are l real envs)
                 + prior draws m · (N + n_test) · draws   (the matrix that chooses q)
                 + posterior   posterior_draws · (N + N/2 for the baseline)
                 + validation  validation_draws · n_test · 2 (ours and the baseline's)
                 + initial     N + n_test                  (the untrained z = 0)

ES hyper-parameters (re-measured with ``pac_certify.es``, Adam on the SNES natural gradient):
the prior policy is now the whole Gaussian, so σ matters as much as μ. Starting from σ = 0.5, σ
barely shrinks (the 0/1 costs tie most perturbations) and drawing z ~ N(μ, 0.5²) fails on 20-50 %
of mugs even when μ fails on 10-20 %. Starting from σ = 0.3 (a 3 mm step of the grasp depth or
centre per unit of z) with η_σ = 0.1 keeps σ ≈ 0.2-0.3 and the Gaussian close to its mean:
measured on 4 smoke-sized datasets (l = 6, 5 iterations, 2 pairs, η_μ = 0.25) the Gaussian prior
fails on 5-23 % of 40 held-out cylinders and 18-33 % of 40 mugs, against 40 % and 65 % for the
untrained z = 0; on 2 laptop-sized datasets (l = 20, 12 iterations, 4 pairs, η_μ = 0.2) 0-10 %
of cylinders and 23-28 % of mugs. (The cylinders do not teach the grasp's yaw relative to the
handle: that is the gap between D_gen and D left to the posterior.)
"""

from __future__ import annotations

_ES = {"sigma": 0.3, "std_learning_rate": 0.1, "min_sigma": 0.05}
_GAUSSIAN = {"policy": "gaussian", "draws": 1}

# smoke (CI, < 3 min for the whole pipeline on 2 cores):
#   ES 3·26·6 = 468, baseline ES 468, prior draws 3·60 = 180, posterior 5·45 = 225,
#   validation 2·30 = 60, initial 60, baseline prior draws 45 → ≈ 1.5k rollouts ≈ 60 s at 12/s/core
SMOKE = {
    "prior": {"m": 3, "l": 6, "seed": 0, **_GAUSSIAN},
    "es": {"iterations": 5, "pairs": 2, "learning_rate": 0.25, **_ES},
    "real": {"n_envs": 30, "n_test": 30, "seed": 1},
    "certify": {
        "delta": 0.045,
        "delta_prime": 0.005,
        "objective": "kl",
        "posterior_draws": 5,
        "validation_draws": 1,
    },
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

# laptop (≤ 45 min on 2 cores):
#   ES 10·109·20 = 21.8k, baseline ES 21.8k, prior draws 10·500 + 10·100 = 6k,
#   posterior 10·300 = 3k, validation 600, initial 500 → ≈ 54k rollouts ≈ 37 min at 12/s/core
LAPTOP = {
    "prior": {"m": 10, "l": 20, "seed": 0, **_GAUSSIAN},
    "es": {"iterations": 12, "pairs": 4, "learning_rate": 0.2, **_ES},
    "real": {"n_envs": 200, "n_test": 300, "seed": 1},
    "certify": {
        "delta": 0.009,
        "delta_prime": 0.001,
        "objective": "kl",
        "posterior_draws": 10,
        "validation_draws": 1,
    },
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

# paper (m = 50, l = 50, N = 500, for a cluster; the paper's δ = 0.01 in total):
#   ES 50·681·50 = 1.7M, baseline ES 1.7M, prior draws 50·1500 + 50·250 = 88k,
#   posterior 20·750 = 15k, validation 2·2·1000 = 4k → ≈ 3.5M rollouts ≈ 80 h on one core at
#   12/s, ≈ 1 h on 80 cores (the paper: ~3 h on 80 CPUs for the priors)
PAPER = {
    "prior": {"m": 50, "l": 50, "seed": 0, **_GAUSSIAN},
    "es": {"iterations": 40, "pairs": 8, "learning_rate": 0.2, **_ES},
    "real": {"n_envs": 500, "n_test": 1000, "seed": 1},
    "certify": {
        "delta": 0.009,
        "delta_prime": 0.001,
        "objective": "kl",
        "posterior_draws": 20,
        "validation_draws": 2,
    },
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

PRESETS = {"smoke": SMOKE, "laptop": LAPTOP, "paper": PAPER}
