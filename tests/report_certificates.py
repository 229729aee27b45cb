"""Real certificates of every kind, made by ``certify``/``certify_sampled`` on real cost matrices,
for the report and verify tests (built once per process: ``functools.cache``)."""

from __future__ import annotations

import functools

import numpy as np

from pac_certify import certify, certify_sampled, data_splitting_baseline, optimize_posterior

CREATED = "2026-01-01T00:00:00+00:00"
RATES = np.array([0.1, 0.12, 0.3, 0.3, 0.5, 0.05])
NAMES = ["steady", "<script>alert(1)</script>", "b|c", "$x$", "e_f*", "[www.evil.example](#top)"]


def bernoulli_costs(rng: np.random.Generator, rates, n: int) -> np.ndarray:
    """0/1 costs: row i fails with probability rates[i] on each of n environments."""
    return (rng.uniform(size=(len(rates), n)) < np.asarray(rates)[:, None]).astype(float)


@functools.cache
def costs() -> np.ndarray:
    return bernoulli_costs(np.random.default_rng(0), RATES, 200)


@functools.cache
def held_out() -> np.ndarray:
    return bernoulli_costs(np.random.default_rng(1), RATES, 300)


def _sweep() -> dict:
    """A real sweep: for each 'generator setting' a shifted set of policies, certified on N envs,
    next to the data-splitting baseline on the same N (the pipeline's comparisons format)."""
    rows = []
    rng = np.random.default_rng(7)
    for value in (10, 20, 30):
        rates = np.clip(RATES * (1.5 - value / 40), 0.01, 0.9)
        for n in (60, 120):
            c = bernoulli_costs(rng, rates, n)
            res = optimize_posterior(c, delta=0.01)
            base = data_splitting_baseline(c[:, n // 2 :], n_prior_envs=n // 2, delta=0.01)
            rows.append(
                {
                    "value": value,
                    "n_envs": n,
                    "bound": res.bounds["kl"],
                    "held_out_cost": float(np.asarray(res.q) @ rates),
                    "baseline_bound": base["bound"],
                    "baseline_held_out_cost": float(np.asarray(base["q"]) @ rates),
                }
            )
    return {"parameter": "n_obstacles", "rows": rows}


@functools.cache
def comparisons() -> dict:
    c = costs()
    base = data_splitting_baseline(c[:, 100:], n_prior_envs=100, delta=0.01)
    base["held_out_cost"] = float(np.asarray(base["q"]) @ held_out().mean(axis=1))
    return {"data_splitting": base, "sweep": _sweep()}


def make(kind: str, *, figures: list | None = None):
    """A certificate of the named kind."""
    c = costs()
    if kind == "multi":
        return certify(c, policy_names=NAMES, validation_costs=held_out(), created=CREATED)
    if kind == "single":
        return certify(c[:1], policy_names=NAMES[:1], created=CREATED)
    if kind == "single-graded":
        graded = np.random.default_rng(3).uniform(0.0, 0.6, size=(1, 80))
        return certify(graded, delta=0.05, created=CREATED)
    if kind == "graded":
        graded = np.clip(c * 0.7 + np.random.default_rng(5).uniform(0, 0.3, c.shape), 0, 1)
        return certify(graded, objective="quadratic", created=CREATED)
    if kind == "sampled":
        rng = np.random.default_rng(4)
        sampled = bernoulli_costs(rng, [0.1] * 20, 100)
        return certify_sampled(
            sampled,
            kl=2.0,
            delta=0.009,
            delta_prime=0.001,
            validation_costs=bernoulli_costs(rng, [0.1] * 20, 50),
            created=CREATED,
        )
    if kind == "sampled-mixture":  # a mixture of 3 prior components, one draw per entry
        sampled = bernoulli_costs(np.random.default_rng(8), [0.1] * 20, 100)
        return certify_sampled(
            sampled, kl=2.0, delta=0.009, delta_prime=0.001, per_env_draws=True,
            q=[0.5, 0.3, 0.2], prior=[1 / 3] * 3, created=CREATED,
        )  # fmt: skip
    if kind == "family":
        return certify(c, family=("pac-bayes", "occam"), delta=0.02, created=CREATED)
    if kind == "trials":
        trials = np.zeros(30)
        trials[4] = 1.0  # 29 successes in 30 hardware trials
        return certify(c, validation_trials=trials, created=CREATED)
    if kind == "vacuous":
        return certify(np.ones((3, 5)), created=CREATED)
    if kind == "large-m":
        rng = np.random.default_rng(6)
        big = bernoulli_costs(rng, rng.uniform(0.05, 0.6, size=6000), 30)
        return certify(big, created=CREATED)
    if kind == "comparisons":
        extra = comparisons() | ({"figures": figures} if figures is not None else {})
        return certify(
            c,
            policy_names=NAMES,
            validation_costs=held_out(),
            comparisons=extra,
            provenance={
                "command": "pac-certify run --task toy --preset smoke --out RUN/",
                "config": {"task": "toy", "prior": {"m": 6, "l": 50, "seed": 0}},
                "config_sha256": "0" * 64,
                "prior_sha256": "1" * 64,
                "prior_created": "2025-12-31T23:00:00+00:00",
                "seeds": {"prior": 0, "real": 1},
            },
            created=CREATED,
        )
    raise ValueError(kind)


KINDS = (
    "multi",
    "single",
    "single-graded",
    "graded",
    "sampled",
    "sampled-mixture",
    "family",
    "trials",
    "vacuous",
    "large-m",
    "comparisons",
)


@functools.cache
def cached(kind: str):
    return make(kind)
