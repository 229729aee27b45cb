"""What a certificate covers when a policy is deployed, and the best single policy's bound.

A PAC-Bayes bound B is about the posterior q as a *randomised* policy: it bounds
E_{i∼q} C_D(π_i), the expected cost on a new environment *on average over a policy drawn from
q for each deployment*. It says nothing about always deploying the policy with the largest weight.

The PAC-Bayes-kl inequality holds simultaneously for every posterior (Maurer 2004, Thm 5; the
paper's Thm 1), point masses included. For the point mass δ_i on policy i, KL(δ_i‖q0) =
−log q0_i, so on the *same* event of probability ≥ 1 − δ as B,

    C_D(π_i) ≤ B_i = kl⁻¹(Ĉ_i, (−log q0_i + log(ξ/δ))/N)      for every i at once,

at no extra δ. The certificate therefore offers two deployments, both covered at confidence
1 − δ: draw from q for each deployment (bound B), or always deploy the best single policy i*
(bound B_{i*}; B ≤ B_{i*} when q minimises the kl bound, as point masses are among the
candidates). When the certificate is already about one policy (m = 1, or the Occam bound won),
it names that policy and covers deploying it every time.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from . import bounds
from .costs import CostMatrix
from .posterior import mean_cost_bounds

__all__ = [
    "deployment_record",
    "point_mass_kl",
    "sampled_deployment_record",
    "single_policy_bounds",
]

PAC_BAYES_KINDS = ("pac-bayes-kl", "pac-bayes-quadratic", "pac-bayes-mcallester")
SINGLE_THEOREM = (
    "PAC-Bayes-kl at the point mass on the policy (KL = −log q0_i), on the same event as B: "
    "no extra δ (Maurer 2004)"
)


def point_mass_kl(prior: np.ndarray) -> np.ndarray:
    """KL(δ_i‖q0) = −log q0_i for every i, rounded up (two ulps: np.log errs by < 1 ulp);
    +inf where q0_i = 0."""
    weights = np.asarray(prior, dtype=np.float64)
    with np.errstate(divide="ignore"):
        kl = -np.log(weights)
    kl = np.nextafter(np.nextafter(kl, np.inf), np.inf)
    return np.where(weights >= 1.0, 0.0, np.maximum(kl, 0.0))


def single_policy_bounds(
    matrix: CostMatrix, prior: np.ndarray, delta: float, *, xi: str = "2sqrtn"
) -> np.ndarray:
    """B_i = kl⁻¹(Ĉ_i, (−log q0_i + log(ξ/δ))/N) for every policy i (see the module docstring).

    Sound: Ĉ_i and −log q0_i are rounded up and ``bounds.pac_bayes_kl`` rounds its budget up.

    Examples
    --------
    >>> import numpy as np
    >>> from pac_certify.costs import as_cost_matrix
    >>> from pac_certify.deployment import single_policy_bounds
    >>> costs = as_cost_matrix(np.array([[0.0] * 90 + [1.0] * 10, [0.0] * 80 + [1.0] * 20]))
    >>> b = single_policy_bounds(costs, np.array([0.5, 0.5]), 0.01)
    >>> bool(b[0] < b[1]), round(float(b[0]), 3)
    (True, 0.263)
    """
    emp = np.minimum(mean_cost_bounds(matrix)[1], 1.0)
    kl = point_mass_kl(prior)
    return np.asarray(bounds.pac_bayes_kl(emp, kl, matrix.n_envs, delta, xi=xi), dtype=float)


def _policy(matrix: CostMatrix, prior: np.ndarray, i: int) -> dict[str, Any]:
    return {
        "policy": int(i),
        "policy_name": matrix.policy_names[i],
        "prior_weight": float(prior[i]),
        "kl": float(point_mass_kl(prior)[i]),
        "emp_cost": float(np.asarray(matrix.costs)[i].mean()),
    }


def deployment_record(
    matrix: CostMatrix,
    q: np.ndarray,
    prior: np.ndarray,
    *,
    bound: float,
    delta: float,
    xi: str,
    single: int | None,
    occam: Mapping[str, Any] | None = None,
    bound_kind: str = "pac-bayes-kl",
) -> dict[str, Any]:
    """The certificate's ``deployment`` entry: how to deploy, with what bound, and what not.

    ``single`` is the certified policy when the certificate is about one policy (m = 1, or the
    Occam bound won); otherwise q is a mixture and the best single policy's bound B_i under
    the same PAC-Bayes event (at ``delta``, the PAC-Bayes share of δ) is offered beside it.
    ``occam`` is the Occam record when that family holds its own share of δ (then its best
    policy is covered too, and offered when its bound is the smaller). ``bound_kind`` is B's:
    when another family won (e.g. split-kl, at its own share of δ), B_i is not on B's event but
    still covered at the same total confidence (the union bound over the families).
    """
    q = np.asarray(q, dtype=np.float64)
    support = np.flatnonzero(q > 0.0)
    if single is None and support.size == 1:
        single = int(support[0])  # a posterior on one policy is that policy
    if single is not None:
        chosen = _policy(matrix, prior, single)
        return {
            "mode": "single",
            **chosen,
            "bound": float(bound),
            "statement": f"Deploy policy {chosen['policy_name']!r} every time: B = "
            f"{_up(bound)} covers always deploying this one policy.",
        }
    values = single_policy_bounds(matrix, prior, delta, xi=xi)
    best = int(np.argmin(values))
    top = int(np.argmax(q))
    best_single = {
        **_policy(matrix, prior, best),
        "bound": float(values[best]),
        "delta": float(delta),
        "kind": "pac-bayes-kl",
        "theorem": SINGLE_THEOREM,
    }
    if occam is not None and occam["bound"] < values[best]:  # covered by its own δ share
        best = int(occam["policy"])
        best_single = {
            **_policy(matrix, prior, best),
            "bound": float(occam["bound"]),
            "delta": float(occam["delta"]),
            "kind": "occam",
            "theorem": f"{occam['theorem']} (its share of δ)",
        }
    top_weighted = {
        "policy": top,
        "policy_name": matrix.policy_names[top],
        "weight": float(q[top]),
        "bound": float(values[top]),
    }
    relation = "≥" if best_single["bound"] >= bound else "<"
    statement = (
        "Deploy the posterior q as a randomised policy: before each deployment (each new "
        "environment) draw one policy from q (Certificate.sample, or pac-certify sample) and "
        f"run it; B = {_up(bound)} bounds the expected cost on average over that draw. "
        f"If one fixed policy must be deployed, deploy {best_single['policy_name']!r} every "
        f"time: its own bound B_i = {_up(best_single['bound'])} ({relation} B) holds "
        + (
            "on the same event as B, at no extra δ."
            if best_single["kind"] == "pac-bayes-kl" and bound_kind in PAC_BAYES_KINDS
            else "at the same total confidence 1 − δ (each bound family holds its own share of δ)."
        )
    )
    warning = (
        f"Deploying only the top-weighted policy {top_weighted['policy_name']!r} "
        f"(q = {q[top]:.3g}) is not covered by B"
        + (
            f"; its own bound is B_i = {_up(values[top])}."
            if top != best
            else f"; it is covered by its own bound B_i = {_up(best_single['bound'])}, not by B."
        )
    )
    return {
        "mode": "mixture",
        "bound": float(bound),
        "support": int(support.size),
        "statement": statement,
        "warning": warning,
        "best_single": best_single,
        "top_weighted": top_weighted,
    }


def sampled_deployment_record(bound: float) -> dict[str, Any]:
    """The ``deployment`` entry of a continuous (sampled) posterior P."""
    return {
        "mode": "sampled",
        "bound": float(bound),
        "statement": "Deploy the posterior P as a randomised policy: draw fresh policy "
        "parameters θ ∼ P before each deployment (for a mixture over prior components, a "
        f"component from q, then θ from that component); B = {_up(bound)} bounds the expected "
        "cost on average over that draw. No single parameter vector is covered by B.",
    }


def _up(x: float) -> str:
    """``x`` to 4 significant digits, rounded up (a bound shown in text is never optimistic)."""
    from decimal import ROUND_CEILING, Decimal

    d = Decimal(repr(float(x)))
    if d == 0:
        return "0"
    quantum = Decimal(1).scaleb(d.adjusted() - 3)
    return f"{d.quantize(quantum, rounding=ROUND_CEILING).normalize():f}"
