"""The interface of a kind of prior policy (``prior.policy``): three questions, one class each.

Alg. 1 turns each synthetic dataset Ŝ_i into a prior policy via algorithm A, and line 7 chooses
q on the cost vector C of those policies on S. What "prior policy i" *is* can differ: the ES
mean μ_i (``point``), or the ES search distribution N(μ_i, diag σ_i²) (``gaussian``, the
paper's §V-B). A kind answers, for its policies:

1. **which rollouts form the selection matrix** — the m×N matrix that chooses q
   (``selection_units``, ``selection_matrix``; also on the held-out envs and, for the baseline,
   on its split);
2. **how a cell is certified** — a (generator, N) cell of the sweep (``certify_cell``) and the
   data-splitting baseline at one N (``certify_baseline``), after any extra rollouts the kind
   plans for it (``plan_cell``, e.g. fresh posterior draws);
3. **what the certificate records** — ``certificate`` for the main cell, plus ``description``
   and the seed domains it uses (``seed_domains``) for the provenance.

A new kind is one module with one subclass of ``PriorKind`` and one line in
``kinds.PRIOR_KINDS`` (and its name in ``config.PRIOR_POLICIES``, the config's list of choices).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ...certificate import Certificate
from ..context import RunContext
from ..seeds import SeedDomain
from ..units import Unit

__all__ = ["Cell", "CellPlan", "CellResult", "MainCertificate", "PriorKind", "policy_name"]


def policy_name(i: int) -> str:
    """The name of prior policy i in certificates and captions."""
    return f"prior_{i}"


@dataclass(frozen=True)
class Cell:
    """One certification problem: choose q on ``selection``, bound on the envs ``envs``.

    Ours: the m prior policies of generator point ``point`` on S[:N] (``n_prior = 0``). The
    baseline at N: priors trained on S[:n_prior], certified on S[n_prior:N] (``point = None``).
    """

    key: str  # store prefix of the cell's extra units, e.g. "posterior/p0/N300"
    n_envs: int  # N
    n_prior: int  # real environments spent on the prior (the baseline's split; 0 for ours)
    selection: np.ndarray  # m × (N − n_prior): chooses q
    held_out: np.ndarray | None  # m × n_test on the held-out envs (None: not computed)
    means: np.ndarray  # m × d, the ES means
    stds: np.ndarray  # m × d, the ES stds
    envs: Sequence[Any]  # the real environments of the bound, S[n_prior:N]
    test_envs: Sequence[Any]  # the held-out environments
    draw_seeds: tuple[tuple[int, ...], tuple[int, ...]]  # spawn-key prefixes: real, held-out
    point: int | None = None  # generator point (None for the baseline)
    prior_sha256: str = ""  # hash of the baseline's frozen prior policies

    @property
    def n_bound(self) -> int:
        """Real environments the bound is computed on."""
        return self.n_envs - self.n_prior


@dataclass(frozen=True)
class CellPlan:
    """Extra units a cell needs before it can be certified, and the kind's own state."""

    units: tuple[Unit, ...] = ()
    state: Any = None


@dataclass(frozen=True)
class CellResult:
    """The numbers of one certified (generator, N) cell (a row of the sweep)."""

    bound: float
    emp_cost: float
    kl: float
    prior_bound: float  # the uniform prior's own bound (q = q0): what choosing q gains
    test_cost: float | None  # the posterior's held-out cost
    delta: float  # total δ of the bound
    state: Any = None  # what ``certificate`` needs for this cell


@dataclass(frozen=True)
class MainCertificate:
    """The certificate of the main cell and the matrices it was computed from."""

    certificate: Certificate
    sampled_costs: np.ndarray | None = None  # R × N fresh posterior draws, if any
    sampled_test_costs: np.ndarray | None = None


class PriorKind(abc.ABC):
    """One kind of prior policy; see the module docstring."""

    #: the ``prior.policy`` value
    name: ClassVar[str] = ""
    #: what prior policy i is (recorded in the provenance)
    description: ClassVar[str] = ""
    #: seed domains this kind draws from, beyond the prior's and the environments'
    seed_domains: ClassVar[tuple[SeedDomain, ...]] = ()
    #: the baseline's held-out cost comes from its selection matrix on the held-out envs
    held_out_from_selection: ClassVar[bool] = True
    #: how the illustrated parameters of a prior policy relate to it (figure captions)
    figure_note: ClassVar[str] = ""
    #: task methods this kind calls beyond the ones every task has (checked before a run)
    task_methods: ClassVar[tuple[str, ...]] = ()

    # ------------------------------------------------------------ 1. the selection matrix

    @abc.abstractmethod
    def selection_units(
        self,
        ctx: RunContext,
        prefix: str,
        means: np.ndarray,
        stds: np.ndarray,
        envs: Sequence[Any],
        *,
        first_env: int,
        seed_key: tuple[int, ...],
    ) -> list[Unit]:
        """Units whose costs form the m × len(envs) selection matrix of these policies.

        ``envs[j]`` is real environment ``first_env + j``; ``seed_key`` is the spawn-key prefix
        for draws of the policies, if the kind makes any.
        """

    @abc.abstractmethod
    def selection_matrix(
        self, ctx: RunContext, results: Mapping[str, Any], prefix: str, m: int, n: int
    ) -> np.ndarray:
        """The m × n matrix from the results of ``selection_units(prefix, ...)``."""

    @abc.abstractmethod
    def baseline_prior_arrays(self, means: np.ndarray, stds: np.ndarray) -> dict[str, np.ndarray]:
        """What the baseline's prior policies are (hashed as its ``prior_sha256``)."""

    # ------------------------------------------------------------ 2. certifying the cells

    def plan_cell(self, ctx: RunContext, cell: Cell) -> CellPlan:
        """Extra units for ``cell`` (default: none)."""
        return CellPlan()

    @abc.abstractmethod
    def certify_cell(
        self, ctx: RunContext, cell: Cell, plan: CellPlan, results: Mapping[str, Any]
    ) -> CellResult:
        """Certify one (generator, N) cell; ``results`` hold the planned units' outputs."""

    @abc.abstractmethod
    def certify_baseline(
        self, ctx: RunContext, cell: Cell, plan: CellPlan, results: Mapping[str, Any]
    ) -> dict[str, Any]:
        """The data-splitting baseline at one N, as recorded in ``comparisons``."""

    # ------------------------------------------------------------ 3. the certificate

    @abc.abstractmethod
    def certificate(
        self,
        ctx: RunContext,
        cell: Cell,
        result: CellResult,
        *,
        files: Mapping[str, Mapping[str, str]],
        comparisons: Mapping[str, Any],
        provenance: Mapping[str, Any],
    ) -> MainCertificate:
        """The certificate of the main cell.

        ``files["costs"]`` and ``files["test_costs"]`` are the run folder's ``costs.npy`` and
        ``costs_test.npy`` (path and sha256): the main cell's selection matrices.
        """
