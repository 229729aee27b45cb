"""The exact posterior solver: a certified 1-D search over the Gibbs family q_λ ∝ q0·exp(−λC).

For per-policy empirical costs C ∈ [0, 1]^m and a prior q0, the posteriors that minimise
KL(q‖q0) at a given empirical cost Cq are exactly the Gibbs posteriors (the Donsker–Varadhan
variational formula), λ ∈ [0, ∞], with λ = ∞ the prior restricted to argmin C. Along that family
Cq decreases and KL increases with λ, and dKL/d(Cq) = −λ. Any bound that increases in both Cq
and KL is minimised on this family, so the search over λ (``pac_certify.frontier``) is exact.

Policies with the same empirical cost always get weights proportional to their prior, so the
family is computed on the distinct cost levels only (for 0/1 costs on N environments there are at
most N + 1 of them, whatever m is). Everything is O(m log m) to prepare and O(#levels) per λ,
with a stable log-sum-exp.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .frontier import FrontierPoint, FrontierSearch, minimize_on_frontier

__all__ = ["GibbsFamily", "solve_exact"]


@dataclass(frozen=True)
class GibbsFamily:
    """The Gibbs posteriors of one problem, on the distinct cost levels of the prior's support."""

    levels: np.ndarray  # distinct per-policy costs on supp(q0), ascending
    gaps: np.ndarray  # levels − min level (≥ 0, ascending)
    log_mass: np.ndarray  # log prior mass of each level
    equal_mass: bool  # all levels carry the same prior mass (e.g. uniform prior, distinct costs)
    level_of: np.ndarray  # level index of each policy in the support
    support: np.ndarray  # indices of the policies with q0 > 0
    log_prior: np.ndarray  # log q0 on the support
    m: int
    log_mass_range: float  # max − min of log_mass

    @classmethod
    def build(cls, means: np.ndarray, prior: np.ndarray) -> GibbsFamily:
        support = np.flatnonzero(prior > 0.0)
        levels, level_of = np.unique(means[support], return_inverse=True)
        mass = np.bincount(level_of, weights=prior[support], minlength=levels.size)
        log_mass = np.log(mass)
        equal = bool(np.all(log_mass == log_mass[0]))
        log_prior = np.log(prior[support])
        return cls(
            levels,
            levels - levels[0],
            log_mass,
            equal,
            level_of,
            support,
            log_prior,
            means.size,
            float(log_mass.max() - log_mass.min()),
        )

    @property
    def spread(self) -> float:
        """max − min of the support's costs (0 when the frontier is a single point)."""
        return float(self.gaps[-1])

    def _active(self, lam: float) -> int:
        """Number of cheapest levels whose Gibbs weight does not underflow to exactly 0.

        Weights are exp(log mass − λ·gap − top) ≤ exp(log-mass range − λ·gap); below e^−746
        the double is 0, so those levels (a suffix, gaps being sorted) change no sum.
        """
        if lam <= 0.0:
            return self.levels.size
        cutoff = (746.0 + self.log_mass_range) / lam
        return int(np.searchsorted(self.gaps, cutoff, side="right"))

    def _exponent(self, lam: float, out: np.ndarray) -> float:
        """out ← (log mass − λ·gap) − top on the levels of ``out``'s length; returns top.

        top is the maximum, so exp(out) ≤ 1 (the stable log-sum-exp).
        """
        k = out.size
        np.multiply(self.gaps[:k], -lam, out=out)
        if self.equal_mass:  # the cheapest level (gap 0) has the largest exponent
            return float(self.log_mass[0])
        out += self.log_mass[:k]
        top = float(out.max())
        out -= top
        return top

    def _level_weights(self, lam: float) -> np.ndarray:
        """Gibbs weights of the levels at temperature λ (stable log-sum-exp)."""
        w = np.zeros(self.levels.size)
        if math.isinf(lam):
            w[0] = 1.0
            return w
        head = w[: self._active(lam)]
        self._exponent(lam, head)
        np.exp(head, out=head)
        return w / head.sum()

    def points(
        self, lams: Sequence[float], objective: Callable[[np.ndarray, np.ndarray], np.ndarray]
    ) -> list[FrontierPoint]:
        """Frontier points at temperatures λ: (λ, Cq_λ, KL(q_λ‖q0), slope λ, objective value).

        O(#levels) per λ with one work buffer; one objective call for the whole batch.
        """
        lams = np.asarray(lams, dtype=np.float64)
        excess = np.zeros(lams.size)
        log_z = np.full(lams.size, float(self.log_mass[0]))  # λ = ∞: Z = mass of argmin C
        buf = np.empty(self.levels.size)
        for i, lam in enumerate(lams.tolist()):
            if math.isinf(lam):
                continue
            k = self._active(lam)
            head = buf[:k]
            top = self._exponent(lam, head)
            np.exp(head, out=head)
            z = float(head.sum())
            excess[i] = float(head @ self.gaps[:k]) / z
            log_z[i] = top + math.log(z)
        emp = self.levels[0] + excess
        # KL(q_λ‖q0) = Σ w (log w − log mass) = −λ·(Cq − c_min) − log Z   (Donsker–Varadhan)
        finite = np.isfinite(lams)
        kl = np.maximum(-np.where(finite, lams, 0.0) * excess - log_z, 0.0)
        values = np.asarray(objective(emp, kl), dtype=np.float64).reshape(-1)
        return [
            FrontierPoint(float(t), float(e), float(k), float(t), float(v))
            for t, e, k, v in zip(lams, emp, kl, values, strict=True)
        ]

    def posterior(self, lam: float) -> np.ndarray:
        """q_λ over all m policies (zeros outside the prior's support)."""
        w = self._level_weights(lam)
        q = np.zeros(self.m)
        # within a level, q is proportional to the prior: q_i = w_level · q0_i / mass_level
        q[self.support] = w[self.level_of] * np.exp(self.log_prior - self.log_mass[self.level_of])
        return q


def _split(ta: float, tb: float, attempt: int = 0) -> float:
    """A temperature strictly inside (ta, tb); ta itself when the arc is below resolution."""
    if ta == 0.0:
        return tb / 8.0
    if math.isinf(tb):
        return ta * 8.0
    if tb <= ta * (1.0 + 1e-13):
        return ta
    mid = math.sqrt(ta) * math.sqrt(tb)
    return mid if ta < mid < tb else 0.5 * (ta + tb)


@dataclass(frozen=True)
class ExactSolution:
    """The minimiser q = q_λ over all m policies, its temperature λ and the search record."""

    q: np.ndarray
    lam: float
    search: FrontierSearch


def solve_exact(
    means: np.ndarray,
    prior: np.ndarray,
    objective: Callable[[np.ndarray, np.ndarray], np.ndarray],
    *,
    concave: bool = True,
    atol: float = 1e-11,
    max_evaluations: int = 400,
) -> ExactSolution:
    """Globally minimise ``objective(Cq, KL(q‖q0))`` over the simplex (to ``atol``).

    ``objective`` must be increasing in both arguments and vectorised over arrays; pass
    ``concave=False`` unless it is also jointly concave (as every PAC-Bayes bound here is).
    """
    family = GibbsFamily.build(means, prior)
    if family.levels.size == 1:  # every supported policy costs the same: nothing to learn
        (point,) = family.points([0.0], objective)
        return ExactSolution(family.posterior(0.0), 0.0, FrontierSearch(point, 1, 0.0, True))
    lam_lo = 1e-3 / family.spread
    # beyond lam_hi every level but the cheapest has relative weight < e^-50 (the second
    # cheapest level is the last to vanish)
    lam_hi = (50.0 + family.log_mass_range) / float(family.gaps[1])
    n_grid = int(min(max(math.log10(max(lam_hi / lam_lo, 10.0)), 6), 40))
    grid = np.geomspace(lam_lo, max(lam_hi, 2 * lam_lo), n_grid)
    initial = family.points([0.0, *grid.tolist(), math.inf], objective)
    search = minimize_on_frontier(
        lambda ts: family.points(ts, objective),
        objective,
        initial,
        _split,
        concave=concave,
        atol=atol,
        max_evaluations=max_evaluations,
    )
    search = FrontierSearch(
        search.best, search.evaluations + len(initial), search.gap, search.converged
    )
    return ExactSolution(family.posterior(search.best.t), search.best.t, search)
