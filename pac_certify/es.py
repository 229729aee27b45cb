"""Algorithm A of the paper (Section IV-A): evolution strategies with a fixed seed.

A(Ŝ) minimises the dataset loss L(π_θ, Ŝ) = (1/l) Σ_{E∈Ŝ} C(π_θ, E) (the paper's eq. (10)) with
*separable natural evolution strategies* (SNES, Wierstra et al. 2014, Alg. 6) over a Gaussian
search distribution N(μ, diag σ²), as in Veer et al. 2020, Sec. 4.1:

- antithetic (mirrored) sampling: each iteration draws ``pairs`` vectors ε_k ~ N(0, I) and
  evaluates θ = μ ± σ ⊙ ε_k (population 2·pairs), plus the current mean μ for the loss history;
- rank-based fitness shaping (Wierstra et al. 2014, eq. (13)): utilities
  u_(r) ∝ max(0, log(λ/2 + 1) − log r) − 1/λ by rank r (1 = lowest loss), tied losses sharing
  the average of their utilities, so an antithetic pair with equal losses cancels exactly;
- natural gradients in the coordinates (μ, s = log σ):
  g_μ = σ ⊙ Σ_k u_k z_k and g_s = ½ Σ_k u_k (z_k² − 1) (SNES), where z_k = ±ε_k;
- update: ``optimizer = "sgd"`` is plain SNES, μ ← μ + η_μ g_μ, s ← s + η_σ g_s;
  ``optimizer = "adam"`` (the default, as Veer et al.'s implementation) feeds the same natural
  gradient to Adam (Kingma & Ba 2015) with step sizes η_μ and η_σ; σ is floored at ``min_sigma``;
- output: ``select = "best"`` (default) returns the search distribution N(μ_t, σ_t²) of the
  iterate with the lowest dataset loss L(π_{μ_t}, Ŝ) (t = 0..iterations, latest on ties), so A
  never returns a policy worse on Ŝ than its start; ``"last"`` returns the final iterate.

Determinism (what makes A a *deterministic* algorithm, as Theorem 2 requires): all randomness
comes from one ``numpy.random.Generator`` seeded by the caller, drawn in this process in a fixed
order; losses are exact-rounded sums (``math.fsum``), ranks use a stable sort. If ``evaluate`` is
deterministic, ``train_es`` is a pure function of (dataset, seed, config, θ_0): the same bits on
one worker or many, on any backend, given the same numpy build (``np.exp``/``np.sqrt`` results).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = ["ESConfig", "ESResult", "rank_utilities", "train_es"]

OPTIMIZERS = ("adam", "sgd")
SELECTIONS = ("best", "last")
_ADAM_BETA1, _ADAM_BETA2, _ADAM_EPS = 0.9, 0.999, 1e-8

Evaluate = Callable[[np.ndarray, Sequence[Any]], np.ndarray]


def _number(value: object, name: str, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"es.{name} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out) or (positive and out <= 0.0):
        raise InvalidInputError(f"es.{name} must be a finite number > 0, got {value!r}")
    return out


def _integer(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InvalidInputError(f"es.{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class ESConfig:
    """Hyper-parameters of algorithm A (the ``[es]`` table of the run config).

    ``std_learning_rate`` (η_σ) defaults to ``learning_rate`` (η_μ) when ``None``.
    """

    iterations: int = 100
    pairs: int = 8
    sigma: float = 0.1
    learning_rate: float = 0.05
    std_learning_rate: float | None = None
    optimizer: str = "adam"
    min_sigma: float = 1e-3
    select: str = "best"

    def __post_init__(self) -> None:
        _integer(self.iterations, "iterations", 0)
        _integer(self.pairs, "pairs", 1)
        _number(self.sigma, "sigma")
        _number(self.learning_rate, "learning_rate")
        if self.std_learning_rate is not None:
            _number(self.std_learning_rate, "std_learning_rate")
        _number(self.min_sigma, "min_sigma")
        if self.optimizer not in OPTIMIZERS:
            raise InvalidInputError(
                f"es.optimizer must be one of {', '.join(OPTIMIZERS)}; got {self.optimizer!r}"
            )
        if self.select not in SELECTIONS:
            raise InvalidInputError(
                f"es.select must be one of {', '.join(SELECTIONS)}; got {self.select!r}"
            )
        if self.min_sigma > self.sigma:
            raise InvalidInputError(
                f"es.min_sigma ({self.min_sigma!r}) must not exceed es.sigma ({self.sigma!r})"
            )

    @property
    def population(self) -> int:
        """Number of perturbed policies per iteration, 2·pairs."""
        return 2 * self.pairs

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=np.float64, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ESResult:
    """Output of A(Ŝ): the final search distribution N(mean, diag std²) and its history.

    The drone/toy prior policy is ``mean``; tasks with Gaussian policies (grasp) use both.
    ``loss_history[t]`` is L(π_{μ_t}, Ŝ) for t = 0..iterations (μ_0 = θ_0); ``selected`` is the
    t whose (μ_t, σ_t) is returned (``config.select``); ``population_loss[t]`` is the mean loss
    of iteration t's 2·pairs perturbed policies.
    """

    mean: np.ndarray
    std: np.ndarray
    loss_history: np.ndarray
    population_loss: np.ndarray
    n_rollouts: int
    config: ESConfig = field(default_factory=ESConfig)
    selected: int = -1

    @property
    def initial_loss(self) -> float:
        """L(π_{θ_0}, Ŝ), the untrained policy's loss on the dataset."""
        return float(self.loss_history[0])

    @property
    def final_loss(self) -> float:
        """L(π_μ, Ŝ) of the returned mean."""
        return float(self.loss_history[self.selected])


def rank_utilities(losses: np.ndarray) -> np.ndarray:
    """Rank-based fitness shaping (Wierstra et al. 2014, eq. (13)) for *minimisation*.

    u_(r) = max(0, log(λ/2 + 1) − log r) / Σ_j max(0, log(λ/2 + 1) − log j) − 1/λ for rank
    r = 1..λ (rank 1 = lowest loss); entries with equal losses get the mean of their utilities.
    The utilities sum to 0 and do not depend on the loss scale.
    """
    losses = np.asarray(losses, dtype=np.float64)
    lam = losses.shape[0]
    raw = np.array([max(0.0, math.log(lam / 2 + 1) - math.log(r)) for r in range(1, lam + 1)])
    by_rank = raw / math.fsum(raw.tolist()) - 1.0 / lam
    order = np.argsort(losses, kind="stable")
    utilities = np.empty(lam)
    start = 0
    sorted_losses = losses[order]
    while start < lam:  # average the utilities over each block of tied losses
        stop = start + 1
        while stop < lam and sorted_losses[stop] == sorted_losses[start]:
            stop += 1
        utilities[order[start:stop]] = math.fsum(by_rank[start:stop].tolist()) / (stop - start)
        start = stop
    return utilities


def _losses(evaluate: Evaluate, thetas: np.ndarray, envs: Sequence[Any]) -> np.ndarray:
    costs = np.asarray(evaluate(thetas, envs), dtype=np.float64)
    if costs.shape != (thetas.shape[0], len(envs)):
        raise InvalidInputError(
            f"evaluate returned costs of shape {costs.shape}, "
            f"expected {(thetas.shape[0], len(envs))}"
        )
    if not (np.isfinite(costs).all() and (costs >= 0.0).all() and (costs <= 1.0).all()):
        raise InvalidInputError("evaluate returned costs outside [0, 1] (or NaN)")
    # eq. (10): L(π_θ, Ŝ) = (1/l) Σ_E C(π_θ, E), summed exactly so no layout can change it
    return np.array([math.fsum(row) / len(envs) for row in costs.tolist()])


def train_es(
    evaluate: Evaluate,
    envs: Sequence[Any],
    initial_params: np.ndarray,
    *,
    seed: int | np.random.SeedSequence,
    config: ESConfig | None = None,
) -> ESResult:
    """Run algorithm A on the dataset ``envs`` from θ_0 = ``initial_params``.

    ``evaluate(params_batch (P×d), envs) -> costs (P×len(envs))`` must be deterministic (it may
    dispatch the population to parallel workers). Returns the final N(μ, diag σ²) as an
    ``ESResult``; the same inputs give bitwise the same result.
    """
    config = config or ESConfig()
    if not isinstance(config, ESConfig):
        raise InvalidInputError(f"config must be an ESConfig, got {type(config).__name__}")
    if len(envs) == 0:
        raise InvalidInputError("envs (the dataset Ŝ) must not be empty")
    mu = np.array(initial_params, dtype=np.float64, copy=True)
    if mu.ndim != 1 or mu.size == 0 or not np.isfinite(mu).all():
        raise InvalidInputError("initial_params must be a finite non-empty 1-D vector")
    if not isinstance(seed, (int, np.integer, np.random.SeedSequence)) or isinstance(seed, bool):
        raise InvalidInputError(f"seed must be an int or a SeedSequence, got {seed!r}")
    rng = np.random.default_rng(seed)
    dim = mu.size
    log_sigma = np.full(dim, math.log(config.sigma))
    log_min = math.log(config.min_sigma)
    eta_mu = config.learning_rate
    eta_sigma = config.std_learning_rate if config.std_learning_rate is not None else eta_mu
    adam_m = np.zeros(2 * dim)
    adam_v = np.zeros(2 * dim)
    history = []
    pop_history = []
    iterates = []  # (μ_t, log σ_t), kept only while they may be selected
    n_rollouts = 0
    for t in range(1, config.iterations + 1):
        sigma = np.exp(log_sigma)
        eps = rng.standard_normal((config.pairs, dim))
        z = np.concatenate([eps, -eps])  # antithetic: z_k and −z_k
        thetas = np.concatenate([mu[None, :], mu + sigma * z])
        losses = _losses(evaluate, thetas, envs)
        n_rollouts += thetas.shape[0] * len(envs)
        history.append(losses[0])
        if config.select == "best" and losses[0] <= min(history):
            iterates = [(mu, log_sigma)]  # the best so far (latest on ties)
        pop_history.append(math.fsum(losses[1:].tolist()) / config.population)
        u = rank_utilities(losses[1:])
        # SNES natural gradient (Wierstra et al. 2014, Alg. 6), ascent on utility = descent on L
        g_mu = sigma * _weighted_sum(u, z)
        g_s = 0.5 * _weighted_sum(u, z * z - 1.0)
        if config.optimizer == "sgd":
            mu = mu + eta_mu * g_mu
            log_sigma = log_sigma + eta_sigma * g_s
        else:
            g = np.concatenate([g_mu, g_s])
            adam_m = _ADAM_BETA1 * adam_m + (1.0 - _ADAM_BETA1) * g
            adam_v = _ADAM_BETA2 * adam_v + (1.0 - _ADAM_BETA2) * g * g
            m_hat = adam_m / (1.0 - _ADAM_BETA1**t)
            v_hat = adam_v / (1.0 - _ADAM_BETA2**t)
            step = m_hat / (np.sqrt(v_hat) + _ADAM_EPS)
            mu = mu + eta_mu * step[:dim]
            log_sigma = log_sigma + eta_sigma * step[dim:]
        log_sigma = np.maximum(log_sigma, log_min)
    final = _losses(evaluate, mu[None, :], envs)
    n_rollouts += len(envs)
    history.append(final[0])
    selected = len(history) - 1
    if config.select == "best" and final[0] > min(history):
        selected = max(t for t, loss in enumerate(history) if loss == min(history))
        mu, log_sigma = iterates[0]
    return ESResult(
        mean=_frozen(mu),
        std=_frozen(np.exp(log_sigma)),
        loss_history=_frozen(np.array(history)),
        population_loss=_frozen(np.array(pop_history)),
        n_rollouts=n_rollouts,
        config=config,
        selected=selected,
    )


def _weighted_sum(weights: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Σ_k w_k rows_k in a fixed order (no BLAS: the result must not depend on the machine)."""
    out = weights[0] * rows[0]
    for k in range(1, len(weights)):
        out = out + weights[k] * rows[k]
    return out
