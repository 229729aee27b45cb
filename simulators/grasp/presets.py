"""Run presets of the grasp task: partial configs (keys of ``pac_certify.config.SCHEMA``).

All use Gaussian prior policies (``prior.policy = "gaussian"``), as the paper does (§V-B): prior
policy i is the ES search distribution N(μ_i, diag σ_i²) over the network's latent z trained on
cylinder dataset Ŝ_i, the posterior a mixture of them, certified with the sampled bound at
δ + δ′ (``pac_certify.gaussian_prior``). ES starts at the latent prior's mean μ = 0 (the
planner's pinch halfway into the hole, 2 cm deep) with σ = 0.5. The planner's family holds
pinches that cannot work (a pad at the wall, fingertips at the rim); the controller's clearance
check (``clearance``) moves those that would land on a rim, and draws from the whole latent prior
N(0, I) fail on ~4 % of cylinders (without the check: 20-30 %).

The real environments of ``demo``, ``laptop`` and ``paper`` are drawn with seeds (``real.seed``
101, 104, 105) that were never used while the network, the planner's family, the controller or
these settings were chosen (that was done on cylinders and on other draws of mugs), so the
certified sets are independent of every choice made before them. Retired: 102 (its mugs were
studied while the controller was designed) and 103 (the paper preset's first certificate, with
20 posterior draws, was seen before the preset took 50).

Rollouts per run ≈ ES          m · (iterations · (2·pairs + 1) + 1) · l
                 + baseline ES the same again (its datasets are l real mugs)
                 + prior draws m · (N + n_test) · draws   (the matrix that chooses q)
                 + posterior   posterior_draws · (N + N/2 for the baseline)
                 + validation  validation_draws · n_test · 2 (ours and the baseline's)
                 + initial     N + n_test                  (the latent prior's mean z = 0)

Measured wall times and bounds are in the README (grasp section).
"""

from __future__ import annotations

ES_SETTINGS = {"sigma": 0.5, "std_learning_rate": 0.1, "min_sigma": 0.05, "learning_rate": 0.3}
_ES = ES_SETTINGS
_GAUSSIAN = {"policy": "gaussian", "draws": 1}

# smoke (CI): ES 2·(3·5+1)·5 = 160, baseline 160, prior draws 2·40 = 80, posterior 3·20 + 3·10,
# validation 2·20, initial 40 → ≈ 570 rollouts
SMOKE = {
    "prior": {"m": 2, "l": 5, "seed": 0, **_GAUSSIAN},
    "es": {**_ES, "iterations": 3, "pairs": 2},
    "real": {"n_envs": 20, "n_test": 20, "seed": 1},
    "certify": {
        "delta": 0.045,
        "delta_prime": 0.005,
        "objective": "kl",
        "posterior_draws": 3,
        "validation_draws": 1,
    },
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

# demo (≤ 10 min on 2 cores): ES 4·(8·9+1)·16 = 4.7k, baseline 4.7k, prior draws 4·300 = 1.2k,
# posterior 10·150 + 10·75 = 2.25k, validation 300, initial 300 → ≈ 13.5k rollouts
DEMO = {
    "prior": {"m": 4, "l": 16, "seed": 0, **_GAUSSIAN},
    "es": {**_ES, "iterations": 8, "pairs": 4},
    "real": {"n_envs": 150, "n_test": 150, "seed": 101},
    "certify": {
        "delta": 0.009,
        "delta_prime": 0.001,
        "objective": "kl",
        "posterior_draws": 10,
        "validation_draws": 1,
    },
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

# laptop (≤ 45 min on 2 cores, N = 500 shipped mugs): ES 10·(12·9+1)·20 = 21.8k, baseline
# 21.8k, prior draws 10·800 = 8k, posterior 10·500 + 10·250 = 7.5k, validation 600, initial
# 800 → ≈ 60k rollouts
LAPTOP = {
    "prior": {"m": 10, "l": 20, "seed": 0, **_GAUSSIAN},
    "es": {**_ES, "iterations": 12, "pairs": 4},
    # seed 102, the laptop's until 2026-12-25, is retired: its mugs' failures were studied while
    # the clearance check and the force-controlled close were designed
    "real": {"n_envs": 500, "n_test": 300, "seed": 104},
    "certify": {
        "delta": 0.009,
        "delta_prime": 0.001,
        "objective": "kl",
        "posterior_draws": 10,
        "validation_draws": 1,
    },
    "baseline": {"enabled": True, "prior_fraction": 0.5},
}

# paper (m = l = 50, N = 500; Dask): ES 50·(8·9+1)·50 = 182.5k, prior draws 50·1000 = 50k,
# posterior 50·500 = 25k, validation 2·500, initial 1000 → ≈ 260k rollouts (≈ 1 h 10 on 2 cores).
# 50 posterior draws: the sample convergence bound over L = 25,000 (draw, mug) pairs costs
# ~0.003 above the estimate at δ′ = 0.001, over 10,000 ~0.005
# ES as long as demo's (on cylinders the latent prior N(0, I) already fails only ~4 %); no
# data-splitting baseline (laptop has it): its ES on real mugs would double the cost
PAPER = {
    "prior": {"m": 50, "l": 50, "seed": 0, **_GAUSSIAN},
    "es": {**_ES, "iterations": 8, "pairs": 4},
    "real": {"n_envs": 500, "n_test": 500, "seed": 105},
    "certify": {
        "delta": 0.009,
        "delta_prime": 0.001,
        "objective": "kl",
        "posterior_draws": 50,
        "validation_draws": 2,
    },
    "baseline": {"enabled": False},
    "execution": {"backend": "dask"},
}

PRESETS = {"smoke": SMOKE, "demo": DEMO, "laptop": LAPTOP, "paper": PAPER}
