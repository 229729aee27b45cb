"""The bound families ``certify`` chooses between, ``auto``, the cost grid and the δ split.

A certificate may take the smallest of several bound families only if δ is split between them
(a union bound): every family's inequality then holds at its share, simultaneously, and the
smallest bound is valid at the total δ. Choosing among families *after* seeing which is smallest
at the full δ would not be. The families:

==============  ==============================================================================
``pac-bayes``   the PAC-Bayes-kl family (kl, quadratic, McAllester: one inequality), always in
``occam``       the Occam / union bound over the m single policies
``split-kl``    PAC-Bayes-split-kl on the cost grid (Wu & Seldin 2022)
``bernstein``   PAC-Bayes-Unexpected-Bernstein (Mhammedi, Grünwald & Guedj 2019)
``auto``        ``pac-bayes`` alone when the costs are 0/1, else ``pac-bayes``, ``split-kl`` and
                ``bernstein`` — the extra families only where they can win, so 0/1 costs lose
                nothing (the kl bound is already the tightest of these for Bernoulli costs)
==============  ==============================================================================

**What must be fixed before the environments are drawn.** The set of families (what ``auto``
resolves to) and the grid split-kl decomposes on are part of the bound's definition. They are
valid at 1 − δ when they follow from information available before the data: the cost grid the
task or the user *declares* (``cost_grid``; e.g. the drone's cost 1 − k/12 lies on
{0, 1/12, …, 1}, a grasp's on {0, 1}). Every observed cost must then lie on the declared grid.

When no grid is declared and one is needed (``auto``, or ``split-kl`` by name), it is
*inferred from the matrix*: {0, 1} if every cost is 0 or 1; the distinct observed values if
there are at most ``MAX_INFERRED_LEVELS`` of them; otherwise the data-independent ternary grid
{0, ½, 1} (Wu & Seldin's split at μ = ½). This is a function of the sample, so it is valid only
under an assumption, recorded in the certificate: that the N environments reveal which values the
cost can take — precisely, the rule applied to the sample gives what it gives applied to the cost
distribution. Without it the guarantee holds with probability ≥ 1 − δ − ε, where ε is the
probability that the sample misleads the rule (some value the cost can take appears in none of
the N environments). ε = 0 whenever the values are known in advance — then declare them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from ._bound_base import BoundResult
from ._validate import check_choice
from .costs import CostMatrix
from .errors import InvalidInputError
from .posterior import PosteriorResult, posterior_at
from .variance_bounds import check_cost_grid

__all__ = [
    "AUTO",
    "FAMILIES",
    "GRID_TOLERANCE",
    "MAX_INFERRED_LEVELS",
    "POSTERIOR_FAMILIES",
    "TERNARY_GRID",
    "Contest",
    "FamilyPlan",
    "compete",
    "plan_families",
]

FAMILIES: tuple[str, ...] = ("pac-bayes", "occam", "split-kl", "bernstein")
#: families that choose a posterior q (Occam certifies one policy)
POSTERIOR_FAMILIES: tuple[str, ...] = ("pac-bayes", "split-kl", "bernstein")
AUTO = "auto"
_AUTO_NON_BINARY: tuple[str, ...] = ("pac-bayes", "split-kl", "bernstein")
MAX_INFERRED_LEVELS = 16
TERNARY_GRID: tuple[float, ...] = (0.0, 0.5, 1.0)
#: an observed cost within this distance of a declared grid value lies on the grid (the
#: decomposition into parts is exact for any cost, so this only catches wrong declarations)
GRID_TOLERANCE = 1e-9


@dataclass(frozen=True)
class FamilyPlan:
    """The families a certificate competes over, how δ is shared, and what that rests on."""

    requested: tuple[str, ...]
    names: tuple[str, ...]
    delta_split: Mapping[str, float]
    cost_grid: tuple[float, ...] | None
    grid_source: str | None  # "declared", "inferred from the data" or None (no grid)
    assumptions: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta_split", MappingProxyType(dict(self.delta_split)))

    @property
    def trivial(self) -> bool:
        """True for the classic certificates (PAC-Bayes-kl, maybe with Occam; no cost grid)."""
        return set(self.requested) <= {"pac-bayes", "occam"} and self.grid_source is None

    def record(self) -> dict[str, Any]:
        """The plan as JSON-native data for the certificate's diagnostics."""
        return {
            "requested": list(self.requested),
            "resolved": list(self.names),
            "cost_grid": None if self.cost_grid is None else list(self.cost_grid),
            "cost_grid_source": self.grid_source,
            "assumptions": list(self.assumptions),
        }


def _names(family: str | Sequence[str]) -> tuple[str, ...]:
    items = [family] if isinstance(family, str) else list(family)
    if not items:
        raise InvalidInputError("family must name at least one bound family")
    return tuple(dict.fromkeys(check_choice(f, "family", (*FAMILIES, AUTO)) for f in items))


def _check_on_grid(matrix: CostMatrix, grid: np.ndarray) -> None:
    costs = np.asarray(matrix.costs)
    idx = np.clip(np.searchsorted(grid, costs), 1, grid.size - 1)
    distance = np.minimum(np.abs(costs - grid[idx - 1]), np.abs(costs - grid[idx]))
    off = distance > GRID_TOLERANCE
    if off.any():
        i, j = (int(v) for v in np.argwhere(off)[0])
        raise InvalidInputError(
            f"cost_grid: the cost {float(costs[i, j])!r} of policy {i} on environment {j} is "
            f"not on the declared cost grid {grid.tolist()!r}"
        )


def _inferred_grid(matrix: CostMatrix) -> tuple[np.ndarray, str]:
    """The grid read off the matrix and the assumption it rests on (see the module docstring)."""
    values = np.unique(np.asarray(matrix.costs))
    tail = (
        " Declare the cost grid (cost_grid / --cost-grid) to make this choice independent of "
        "the data; otherwise the guarantee holds with probability ≥ 1 − δ − ε, where ε is the "
        "probability that some value the cost can take appears in none of the N environments."
    )
    if matrix.binary:
        text = (
            "The costs take only the values 0 and 1 (cost grid inferred from the data: every "
            "observed cost is 0 or 1), so the bound families were chosen for 0/1 costs." + tail
        )
        return np.array([0.0, 1.0]), text
    if values.size <= MAX_INFERRED_LEVELS:
        if values.size == 1:  # a grid needs two points: add the nearer end of [0, 1]
            values = np.array([values[0], 1.0] if values[0] < 1.0 else [0.0, 1.0])
        shown = ", ".join(f"{v:.6g}" for v in values)
        text = (
            f"The costs take only the {values.size} values {{{shown}}} seen in the data (cost "
            "grid inferred from the data); the bound families and the grid split-kl decomposes "
            "on were chosen from them." + tail
        )
        return values, text
    text = (
        f"The costs take more than {MAX_INFERRED_LEVELS} distinct values (cost grid inferred "
        f"from the data: the matrix has {values.size}), so split-kl uses the fixed ternary grid "
        "{0, ½, 1} and the families for non-binary costs were chosen." + tail
    )
    return np.array(TERNARY_GRID), text


def plan_families(
    family: str | Sequence[str],
    matrix: CostMatrix,
    delta: float,
    *,
    cost_grid: object = None,
) -> FamilyPlan:
    """Resolve ``family`` (names and/or ``"auto"``) on ``matrix`` and split ``delta`` evenly.

    ``cost_grid``: the values the cost can take, declared before the data (validated; every
    cost of the matrix must lie on it). Without it a grid is inferred from the matrix when one
    is needed, and the assumption that makes this valid is recorded (module docstring).
    ``"pac-bayes"`` must be among the families (the certificate is built around it).
    """
    requested = _names(family)
    declared = None if cost_grid is None else check_cost_grid(cost_grid)
    needs_grid = AUTO in requested or "split-kl" in requested
    assumptions: list[str] = []
    if declared is not None:
        _check_on_grid(matrix, declared)
        grid, source = declared, "declared"
    elif needs_grid:
        grid, text = _inferred_grid(matrix)
        source = "inferred from the data"
        assumptions.append(text)
    else:
        grid, source = None, None
    binary = grid is not None and grid.tolist() == [0.0, 1.0]
    names: list[str] = []
    for name in requested:
        if name == AUTO:
            names.extend(("pac-bayes",) if binary else _AUTO_NON_BINARY)
        else:
            names.append(name)
    resolved = tuple(dict.fromkeys(names))
    if "pac-bayes" not in resolved:
        raise InvalidInputError(f"family must include 'pac-bayes', got {list(requested)!r}")
    share = delta / len(resolved)
    if not share / 2 > 0.0:  # two-sided intervals use half of a share
        raise InvalidInputError(
            f"delta = {delta!r} is too small to be shared: its parts underflow to 0 in float64"
        )
    return FamilyPlan(
        requested=requested,
        names=resolved,
        delta_split={name: share for name in resolved},
        cost_grid=None if grid is None else tuple(float(b) for b in grid),
        grid_source=source,
        assumptions=tuple(assumptions),
    )


# ----------------------------------------------------------------------------- the contest


@dataclass(frozen=True)
class Contest:
    """The outcome of :func:`compete`: the certified family and every bound at its q."""

    winner: str
    #: the PAC-Bayes-kl family's numbers at the certified q (its own optimum if it won)
    posterior: PosteriorResult
    #: the other posterior families' bounds at the certified q, each at its δ share
    results: tuple[BoundResult, ...]
    #: the certificate's ``solver`` entry when another family won (None: PAC-Bayes-kl's)
    solver: dict[str, Any] | None
    #: ``diagnostics["families"]`` (None for the classic certificate: nothing to record)
    record: dict[str, Any] | None


def compete(
    plan: FamilyPlan,
    matrix: CostMatrix,
    prior: np.ndarray,
    kl_optimum: PosteriorResult,
    *,
    objective: str,
    xi: str,
) -> Contest:
    """Let every posterior family of ``plan`` find its own optimum at its δ share, certify the
    q of the smallest, and evaluate every family at that q (each inequality holds for all q at
    its share, so all of them — and their minimum — are valid there at the total δ).

    ``kl_optimum`` is the PAC-Bayes-kl family's optimum (at ``plan.delta_split["pac-bayes"]``);
    it is also a starting candidate for split-kl. Ties go to the earlier family.
    """
    wanted = [f for f in ("split-kl", "bernstein") if f in plan.delta_split]
    record = None if plan.trivial else plan.record()
    if not wanted:
        if record is not None:
            record["optima"] = {"pac-bayes": _optimum(kl_optimum, plan)}
            record["certified_family"] = "pac-bayes"
        return Contest("pac-bayes", kl_optimum, (), None, record)
    from .variance_posterior import (
        CostStatistics,
        bernstein_at,
        optimize_bernstein,
        optimize_split_kl,
        split_kl_at,
    )

    split = plan.delta_split
    stats = CostStatistics.from_costs(matrix, grid=plan.cost_grid if "split-kl" in wanted else None)
    optima = {}
    if "split-kl" in wanted:
        optima["split-kl"] = optimize_split_kl(
            stats, prior=prior, delta=split["split-kl"], xi=xi, candidates=[kl_optimum.q]
        )
    if "bernstein" in wanted:
        optima["bernstein"] = optimize_bernstein(stats, prior=prior, delta=split["bernstein"])
    own = {"pac-bayes": min(kl_optimum.bounds.values()), **{f: o.bound for f, o in optima.items()}}
    winner = min(own, key=own.__getitem__)
    posterior = kl_optimum
    if winner != "pac-bayes":  # PAC-Bayes-kl holds for every q: its numbers at the winner's
        posterior = posterior_at(
            optima[winner].q, matrix, prior=prior, delta=split["pac-bayes"],
            objective=objective, xi=xi,
        )  # fmt: skip
    # every family at exactly the certified q (posterior_at may renormalise the winner's q in
    # the last bits: evaluating at the certificate's own q keeps every reported bound sound)
    q = np.asarray(posterior.q)
    results = [
        split_kl_at(q, prior, stats, split[name], xi=xi)
        if name == "split-kl"
        else bernstein_at(q, prior, stats, split[name])
        for name in optima
    ]
    if record is not None:
        record["optima"] = {"pac-bayes": _optimum(kl_optimum, plan)}
        for name, found in optima.items():
            record["optima"][name] = {
                "bound": float(found.bound),
                "delta": split[name],
                "solver": found.solver,
                "status": found.status,
            }
        record["certified_family"] = winner
    solver = None if winner == "pac-bayes" else optima[winner].solver_record()
    return Contest(winner, posterior, tuple(results), solver, record)


def _optimum(kl_optimum: PosteriorResult, plan: FamilyPlan) -> dict[str, Any]:
    return {
        "bound": float(min(kl_optimum.bounds.values())),
        "delta": plan.delta_split["pac-bayes"],
        "solver": kl_optimum.solver,
        "status": kl_optimum.status,
    }
