"""Gaussian prior policies and the sampled certificate of their mixture posterior (paper §V-B).

In the paper's grasp example the network is fixed and the policy distribution is a Gaussian on
its latent input z. With Alg. 1 this becomes: ES (algorithm A) on synthetic dataset Ŝ_i returns
a search distribution N(μ_i, diag σ_i²); that *distribution* is prior policy i. The prior is
P0 = Σ_i q0_i N(μ_i, σ_i²) with q0 uniform, and the posterior P = Σ_i q_i N(μ_i, σ_i²).

Why this is certified by the sampled bound (``certification.certify_sampled``):

- **KL.** P and P0 are the push-forwards of the categorical q and q0 through the same Markov
  kernel i ↦ N(μ_i, σ_i²), so by the data-processing inequality (Cover & Thomas 2006, Thm 2.8.1;
  the paper's proof of Theorem 2 uses it the same way) KL(P‖P0) ≤ KL(q‖q0), which is computed
  exactly and rounded up (``bounds.kl_categorical``).
- **Choosing q.** q is chosen by ``optimize_posterior`` on an m×N matrix C whose entry (i, j) is
  the cost of one (or ``prior.draws``, averaged) draw z_ij = μ_i + σ_i ⊙ ε_ij on real env j.
  That is legitimate because the PAC-Bayes bound holds for all posteriors simultaneously; C is
  used for nothing else.
- **Empirical cost.** The PAC-Bayes bound needs C_S(P) = (1/N) Σ_j E_{z~P} C(π_z, E_j), which
  cannot be computed exactly. With q fixed, *fresh* independent draws (their own seed domain,
  drawn after q) are made: for every env j and repetition r = 1..R, a component i ~ q and
  ε ~ N(0, I), z = μ_i + σ_i ⊙ ε. The R·N costs are independent [0, 1] variables whose mean has
  expectation C_S(P), so the sample-convergence bound (Langford & Caruana 2002, with Hoeffding's
  inequality for independent bounded variables) bounds C_S(P) with probability ≥ 1 − δ′ over the
  draws, and the PAC-Bayes bound at δ on top gives, by the union bound, a guarantee that holds
  with probability ≥ 1 − δ − δ′ over the real environments and the draws together.
- **Validation.** Held-out environments get their own fresh draws from P the same way.

The uniform prior's own bound (q = q0, KL = 0) can be certified from C itself: q0 was fixed
before C was drawn, and with equal weights the mean of the m·N·draws entries is a mean of
independent [0, 1] variables with expectation C_S(P0) (stratified sampling of the mixture).

All randomness comes from ``numpy.random.SeedSequence`` spawn keys given by the caller, one
generator per (policy or repetition, environment), so every draw is a pure function of the config.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ._sums import sum_with_error
from ._validate import check_probability_vector
from .errors import InvalidInputError

__all__ = ["GaussianMixture", "component_draws", "mean_rounded_up", "pick_component"]


def _rng(entropy: int, spawn_key: Sequence[int]) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=tuple(spawn_key)))


def component_draws(
    mean: np.ndarray, std: np.ndarray, count: int, *, entropy: int, spawn_key: Sequence[int]
) -> np.ndarray:
    """``count`` draws z = μ + σ ⊙ ε, ε ~ N(0, I), from one prior policy N(μ, diag σ²).

    The generator is ``SeedSequence(entropy, spawn_key)``; returns a ``count × d`` array.
    """
    mean = np.asarray(mean, dtype=np.float64)
    std = np.asarray(std, dtype=np.float64)
    if mean.ndim != 1 or std.shape != mean.shape or not (std > 0).all():
        raise InvalidInputError("a Gaussian prior policy needs a mean vector and a positive std")
    eps = _rng(entropy, spawn_key).standard_normal((count, mean.size))
    return mean[None, :] + std[None, :] * eps


def pick_component(cumulative: Sequence[float], weights: Sequence[float], u: float) -> int:
    """Inverse-CDF draw of a component: the first i with u < Σ_{k≤i} q_k.

    ``cumulative`` are the running sums of ``weights``; a component of weight 0 is never drawn
    (its running sum equals its predecessor's). If rounding leaves u ≥ the last running sum, the
    last component of positive weight is taken.
    """
    for i, c in enumerate(cumulative):
        if u < c and weights[i] > 0.0:
            return i
    return max(i for i, w in enumerate(weights) if w > 0.0)


@dataclass(frozen=True)
class GaussianMixture:
    """The policy distribution Σ_i q_i N(μ_i, diag σ_i²) over m Gaussian prior policies."""

    q: np.ndarray  # m mixture weights (validated, renormalised)
    means: np.ndarray  # m × d
    stds: np.ndarray  # m × d, > 0
    cumulative: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        means = np.asarray(self.means, dtype=np.float64)
        stds = np.asarray(self.stds, dtype=np.float64)
        if means.ndim != 2 or stds.shape != means.shape or not (stds > 0).all():
            raise InvalidInputError("means and stds must be m × d arrays, stds > 0")
        weights = check_probability_vector(self.q, "q", length=means.shape[0])
        running, cumulative = 0.0, []
        for w in weights.tolist():  # a fixed left-to-right order: the same sums everywhere
            running += w
            cumulative.append(running)
        object.__setattr__(self, "q", weights)
        object.__setattr__(self, "means", means)
        object.__setattr__(self, "stds", stds)
        object.__setattr__(self, "cumulative", tuple(cumulative))

    def draw(self, *, entropy: int, spawn_key: Sequence[int]) -> tuple[int, np.ndarray]:
        """One draw: a component i ~ q, then z = μ_i + σ_i ⊙ ε with ε ~ N(0, I).

        One generator per call (``SeedSequence(entropy, spawn_key)``): first u ~ U[0, 1) picks
        the component (``pick_component``), then ε is drawn.
        """
        rng = _rng(entropy, spawn_key)
        i = pick_component(self.cumulative, self.q.tolist(), float(rng.random()))
        eps = rng.standard_normal(self.means.shape[1])
        return i, self.means[i] + self.stds[i] * eps


def mean_rounded_up(values: np.ndarray) -> float:
    """The mean of ``values`` in [0, 1], rounded up (the sampled bounds increase with it)."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise InvalidInputError("cannot take the mean of no costs")
    total, err = sum_with_error(x)
    return min(float(np.nextafter((total + err) / x.size, math.inf)), 1.0)
