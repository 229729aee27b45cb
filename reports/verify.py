"""``verify``: prove every claim of a certificate that can be re-derived, and list the rest.

A certifier's audit command is only worth what a forger cannot get past it, so every number is
re-derived from *evidence* — the hashed input files, a run folder, the frozen prior re-run —
never from the certificate's own claims; what no evidence re-derives is listed as an
**asserted** claim. Checks, in order:

1. **structure**: the certificate matches its published JSON Schema (``reports.schema``): every
   required section present and well-formed, else a FAIL naming it (never a traceback); a key
   the schema does not describe is an asserted claim.
2. **inputs** (full mode, the default): every input listed in ``certificate.inputs`` with a
   ``path`` (relative to the certificate's folder) exists and has the recorded SHA-256.
3. **re-derivation** (``reports.audit.files``): ``certify`` / ``certify_sampled`` re-run on the
   files with the recorded settings, every field compared; q's numbers proven at the recorded
   q. A certificate in a pac-certify run folder is re-derived from the run store as well
   (``reports.audit.run_folder``): the frozen prior, the mixture components and draws of a
   sampled posterior, the comparisons, the provenance; ``deep`` re-runs the prior's training
   units and a sample of the rollouts.
4. **consistency**: every bound recomputed from the certificate's own (Ĉ, KL, N, δ), KL(q‖q0)
   from q and q0, the per-policy, Occam and validation intervals from their counts, the
   guarantee sentence, the vacuous flag. ``numbers_only=True`` makes only these (for
   certificates made from in-memory data); the inputs are then an asserted claim.
5. **attestations** (``reports.audit.attestations``): an Ed25519 signature of the certificate
   (``public_key``) and a pre-registered commitment to its prior (``commitment``).

Comparison rule (``reports.audit.compare``): bounds one-sided — a recorded bound below the
recomputed (outward-rounded) one fails whatever the tolerance, one above it by more than the
tolerance is reported; other floats to within ``tolerance`` absolute (default 1e-9); integers,
strings, booleans and nulls exactly. ``environment`` is shown, not compared.

Verdict (``VerificationReport.exit_status``): 0 verified, 1 a check failed, 3 verified except
asserted claims (0 with ``accept_asserted``); unreadable certificates raise
``InvalidInputError`` (the CLI's exit status 2).

This module needs only the core (``pac_certify``) and jsonschema: no jinja2, no matplotlib.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pac_certify.certificate import guarantee_for
from pac_certify.errors import InvalidInputError

from .audit.checks import (
    EXIT_ASSERTED,
    EXIT_FAILED,
    EXIT_UNREADABLE,
    EXIT_VERIFIED,
    Check,
    VerificationReport,
    asserted,
)
from .audit.compare import close as _close
from .audit.compare import differences, direction, number_problem
from .audit.files import VALIDATION_INPUTS
from .audit.run_folder import DeepPlan, Replayed

__all__ = [
    "EXIT_ASSERTED",
    "EXIT_FAILED",
    "EXIT_UNREADABLE",
    "EXIT_VERIFIED",
    "TOLERANCE",
    "VALIDATION_INPUTS",
    "Check",
    "VerificationReport",
    "consistency_checks",
    "differences",
    "verify_certificate",
]

TOLERANCE = 1e-9
_PAC_BAYES_KINDS = ("kl", "quadratic", "mcallester")
# bound kinds of the variance-sensitive families -> the family whose δ share they use
_VARIANCE_KINDS = {"split-kl": "split-kl", "unexpected-bernstein": "bernstein"}


# --------------------------------------------------------------------------- consistency


def consistency_checks(d: Mapping[str, Any], tolerance: float = TOLERANCE) -> list[Check]:
    """Checks that need only the certificate's own numbers (see module docstring)."""
    checks: list[Check] = []
    m, q = d["m"], d["q"]
    sampled = d["sampled"]
    # a sampled posterior lists its sampled policies' names, q/q0 are its mixture weights
    lengths_ok = len(q) == m and len(d["prior"]) == m
    if sampled is None:
        lengths_ok = lengths_ok and len(d["policy_names"]) == m
    checks.append(
        Check(
            "lengths",
            lengths_ok,
            f"q, prior and policy_names have m = {m} entries"
            if lengths_ok
            else f"q has {len(q)}, prior {len(d['prior'])}, policy_names "
            f"{len(d['policy_names'])} entries, m = {m}",
        )
    )
    if not lengths_ok:
        return checks
    total = math.fsum(q)
    simplex = all(0.0 <= x <= 1.0 for x in q) and abs(total - 1.0) <= tolerance
    checks.append(Check("q is a distribution", simplex, f"entries in [0, 1], Σq = {total!r}"))
    checks.append(
        Check(
            "vacuous",
            d["vacuous"] == (d["bound"] is None or d["bound"] >= 1.0),
            f"vacuous = {d['vacuous']} for B = {d['bound']!r}",
        )
    )
    split = d["delta_split"]
    checks.append(
        _close("delta", d["delta"], math.fsum(split.values()), tolerance, "δ = Σ of its shares")
    )
    kind = d["bound_kind"]
    expected = guarantee_for(d)
    checks.append(
        Check(
            "guarantee",
            d["guarantee"] == expected,
            "the sentence states B, δ and N as recorded"
            if d["guarantee"] == expected
            else f"certificate says {d['guarantee']!r}, expected {expected!r}",
        )
    )
    paid = "occam" in split
    if bool(d["occam"]) != (paid and sampled is None and m > 1):
        checks.append(
            Check(
                "occam",
                False,
                "an Occam bound is recorded but was not paid for with a share of δ"
                if d["occam"]
                else "δ has an Occam share but no Occam bound is recorded",
            )
        )
    groups = [_prior_hash_checks, _bound_entry_checks, _certified_checks, _per_policy_checks]
    groups.append(_validation_checks)
    groups.append(_baseline_checks)
    if sampled is not None and m > 1:
        groups.append(_mixture_checks)
    if sampled is None and m > 1:
        groups.append(_occam_checks)
        if kind != "occam":
            groups.append(_posterior_checks)
    for group in groups:
        try:
            checks += group(d, tolerance)
        except (InvalidInputError, KeyError, TypeError, ValueError) as exc:
            # a number the library refuses (e.g. q no longer sums to 1) is itself a finding
            name = group.__name__.strip("_").removesuffix("_checks").replace("_", " ")
            checks.append(Check(name, False, f"cannot be recomputed: {exc}"))
    return checks


def _mixture_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    """A sampled posterior's mixture weights: the stated KL covers KL(q‖q0)."""
    from pac_certify import bounds

    needed = float(bounds.kl_categorical(d["q"], d["prior"]))
    ok = d["kl"] is None or needed <= d["kl"] + tolerance
    return [Check("kl", ok, f"stated KL {d['kl']!r} ≥ KL(q‖q0) = {needed!r} of the mixture")]


def _prior_hash_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    """The recorded prior q0 is the one whose content hash the certificate records."""
    import numpy as np

    from pac_certify.costs import matrix_sha256

    entry = d["inputs"].get("prior")
    if not isinstance(entry, Mapping) or "content_sha256" not in entry or not d["prior"]:
        return []
    found = matrix_sha256(np.asarray(d["prior"], dtype=np.float64))
    same = found == entry["content_sha256"]
    detail = "matches" if same else f"differs from {entry['content_sha256']}"
    return [Check("prior content", same, f"content SHA-256 of q0 {found[:16]}… {detail}")]


def _posterior_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    """KL(q‖q0) from q and q0; Ĉ from q and the per-policy empirical costs."""
    from pac_certify import bounds

    q = d["q"]
    kl = float(bounds.kl_categorical(q, d["prior"]))
    checks = [_close("kl", d["kl"], kl, tolerance, "KL(q‖q0) from q and q0")]
    per = d["per_policy"]
    if per:
        emp = math.fsum(qi * ci for qi, ci in zip(q, per["emp_cost"], strict=True))
        checks.append(
            _close("emp_cost", d["emp_cost"], emp, tolerance, "Ĉ = Σ q_i Ĉ_i (per-policy costs)")
        )
    return checks


def _interval(mean: float, k: int | None, n: int, delta: float) -> tuple[float, float]:
    """The two-sided interval certify uses: Clopper–Pearson for counts, kl-Chernoff else."""
    from pac_certify import bounds

    half = delta / 2.0
    if k is not None:
        return (
            float(bounds.binomial_tail_inv_lower(k, n, half)),
            float(bounds.binomial_tail_inv(k, n, half)),
        )
    budget = math.log(1.0 / half) / n
    return float(bounds.kl_inv_lower(mean, budget)), float(bounds.kl_inv_upper(mean, budget))


def _count(mean: float, n: int) -> int | None:
    k = round(mean * n)
    return k if abs(k / n - mean) <= 1e-12 else None


def _per_policy_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    per = d["per_policy"]
    if not per:
        return []
    n, binary = d["n_envs"], d["costs_binary"]
    bad, worst = [], 0.0
    for i, mean in enumerate(per["emp_cost"]):
        k = _count(mean, n) if binary else None
        if binary and k is None:
            bad.append(f"policy {i}: empirical cost {mean!r} is not a count over N = {n}")
            continue
        lower, upper = _interval(mean, k, n, per["delta"])
        for side, expected in (("lower", lower), ("upper", upper)):
            worst = max(worst, abs(per[side][i] - expected))
            problem = number_problem(per[side][i], expected, tolerance, direction(side))
            if problem:
                bad.append(f"per_policy.{side}[{i}]: {problem}")
    if bad:
        return [
            Check(
                "per_policy intervals",
                False,
                bad[0] + (f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""),
            )
        ]
    return [
        Check(
            "per_policy intervals",
            True,
            f"{len(per['emp_cost'])} two-sided intervals at δ = {per['delta']:g} "
            f"(max |Δ| = {worst:.3g})",
        )
    ]


def _occam_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    from pac_certify import bounds

    occam, per = d["occam"], d["per_policy"]
    if not occam:
        return []
    if not (per and d["costs_binary"]):
        return [Check("occam", True, "not re-checkable without the cost matrix (skipped)")]
    n, prior = d["n_envs"], d["prior"]
    values = []
    for mean, weight in zip(per["emp_cost"], prior, strict=True):
        k = _count(mean, n)
        if weight <= 0.0 or k is None:
            values.append(1.0)
        else:
            values.append(float(bounds.binomial_tail_inv(k, n, min(occam["delta"] * weight, 0.5))))
    best = min(range(len(values)), key=values.__getitem__)
    checks = [
        _close(
            "occam.bound",
            occam["bound"],
            values[best],
            tolerance,
            "best single policy's binomial tail bound at δ·q0_i",
        ),
        Check(
            "occam.policy",
            values[occam["policy"]] <= values[best] + tolerance,
            f"policy {occam['policy']} ({occam['policy_name']!r}) has the smallest bound",
        ),
    ]
    return checks


def _recompute_entry(entry: Mapping[str, Any]) -> float | None:
    """The bound of a ``bounds`` entry recomputed from its own ``inputs`` (None: unknown kind)."""
    from pac_certify import bounds

    kind, a = entry["kind"], entry["inputs"]
    if kind in _VARIANCE_KINDS:
        kl = math.inf if a["kl"] is None else a["kl"]
        if kind == "split-kl":
            return bounds.split_kl_bound(
                a["part_emp"], kl, a["n"], a["delta"], grid=a["grid"], xi=a["xi"]
            ).value
        return bounds.unexpected_bernstein_bound(
            a["emp"], a["second_moment"], kl, a["n"], a["delta"]
        ).value
    if kind.startswith("pac-bayes-") and kind != "pac-bayes-sampled":
        plain = kind.removeprefix("pac-bayes-")
        kl = math.inf if a["kl"] is None else a["kl"]
        return bounds.pac_bayes_bound(
            a["emp"], kl, a["n"], a["delta"], kind=plain, xi=a["xi"]
        ).value
    if kind == "binomial":
        return bounds.binomial_test_bound(a["k"], a["n"], a["delta"]).value
    if kind == "kl-chernoff":
        return float(bounds.kl_chernoff_test_bound(a["mean"], a["n"], a["delta"]))
    if kind == "sample-convergence":
        two_sided = entry.get("details", {}).get("two_sided", "yes") == "yes"
        return bounds.sample_convergence(
            a["emp_estimate"], a["n_samples"], a["delta"], two_sided=two_sided
        ).value
    if kind == "pac-bayes-sampled":
        kl = math.inf if a["kl"] is None else a["kl"]
        return bounds.pac_bayes_sampled(
            a["emp_estimate"], a["n_samples"], kl, a["n"], a["delta"], a["delta_prime"],
            kind=a["kind"], xi=a["xi"],
        ).value  # fmt: skip
    return None


def _bound_entry_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    """Every entry of ``bounds`` recomputed from its inputs, and its inputs checked against the
    certificate's own numbers."""
    checks = []
    occam_won = d["bound_kind"] == "occam"
    split = d["delta_split"]
    for key, entry in d["bounds"].items():
        name = f"bounds.{key}"
        try:
            expected = _recompute_entry(entry)
        except (KeyError, TypeError, InvalidInputError) as exc:
            checks.append(Check(name, False, f"cannot recompute from its inputs: {exc}"))
            continue
        if expected is None:
            checks.append(Check(name, False, f"unknown bound kind {entry['kind']!r}"))
            continue
        a = entry["inputs"]
        checks.append(_close(f"{name}.bound", entry["bound"], expected, tolerance,
                             f"{entry['kind']} recomputed from its inputs"))  # fmt: skip
        checks.append(Check(f"{name}.vacuous", entry["vacuous"] == (entry["bound"] >= 1.0),
                            f"vacuous = {entry['vacuous']}"))  # fmt: skip
        wanted: dict[str, Any] = {}
        if entry["kind"] in ("pac-bayes-kl", "pac-bayes-quadratic", "pac-bayes-mcallester"):
            wanted = {"n": d["n_envs"], "delta": split.get("pac-bayes"), "xi": d["xi"]}
            if not occam_won:
                wanted |= {"emp": d["emp_cost"], "kl": d["kl"]}
        elif entry["kind"] in _VARIANCE_KINDS:
            wanted = {"n": d["n_envs"], "delta": split.get(_VARIANCE_KINDS[entry["kind"]]),
                      "kl": d["kl"]}  # fmt: skip
            if entry["kind"] == "split-kl":
                wanted["xi"] = d["xi"]
                grid = a["grid"]
                recomposed = grid[0] + math.fsum(
                    (hi - lo) * e
                    for lo, hi, e in zip(grid[:-1], grid[1:], a["part_emp"], strict=True)
                )
                checks.append(_close(f"{name}.inputs.part_emp", recomposed, d["emp_cost"],
                                     tolerance, "b_0 + Σ α_j Ĉ_j recomposes Ĉ"))  # fmt: skip
            else:
                wanted["emp"] = d["emp_cost"]
        elif entry["kind"] == "binomial":
            wanted = {"n": d["n_envs"], "delta": d["delta"]}
            checks.append(_close(f"{name}.inputs.k", a["k"] / a["n"], d["emp_cost"], tolerance,
                                 "k/n is the empirical cost"))  # fmt: skip
        elif entry["kind"] == "kl-chernoff":
            wanted = {"n": d["n_envs"], "delta": d["delta"]}
            checks.append(_close(f"{name}.inputs.mean", a["mean"], d["emp_cost"], tolerance,
                                 "the (rounded-up) mean is the empirical cost"))  # fmt: skip
        elif entry["kind"] == "pac-bayes-sampled" and d["sampled"]:
            s = d["sampled"]
            wanted = {"emp_estimate": s["emp_cost_estimate"], "n_samples": s["n_samples"],
                      "kl": d["kl"], "n": d["n_envs"], "delta_prime": s["delta_prime"],
                      "kind": d["objective"], "xi": d["xi"]}  # fmt: skip
        elif entry["kind"] == "sample-convergence" and d["sampled"]:
            s = d["sampled"]
            wanted = {"emp_estimate": s["emp_cost_estimate"], "n_samples": s["n_samples"],
                      "delta": s["delta_prime"]}  # fmt: skip
            checks.append(_close("sampled.emp_cost_bound", s["emp_cost_bound"], entry["bound"],
                                 tolerance, "the sample-convergence bound on Ĉ"))  # fmt: skip
        bad = [
            f"{k} = {a.get(k)!r}, the certificate says {v!r}"
            for k, v in wanted.items()
            if not _same(a.get(k), v, tolerance)
        ]
        checks.append(
            Check(
                f"{name}.inputs",
                not bad,
                "; ".join(bad) if bad else "its inputs are the certificate's numbers",
            )
        )
    return checks  # fmt: skip


def _same(a: Any, b: Any, tolerance: float) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and abs(a - b) <= tolerance
    return a == b


def _certified_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    """B is the bound it says it is: the smallest PAC-Bayes kind at the same δ, the test-set
    bound for m = 1, the sampled bound, or — when δ was split — the smaller family."""
    kind, entries = d["bound_kind"], d["bounds"]
    posterior_kinds = ("pac-bayes-kl", "pac-bayes-quadratic", "pac-bayes-mcallester",
                       *_VARIANCE_KINDS)  # fmt: skip
    pac = [e["bound"] for e in entries.values() if e["kind"] in posterior_kinds]
    if kind == "occam":
        occam = d["occam"] or {}
        checks = [
            _close("bound", d["bound"], occam.get("bound"), tolerance, "B is the Occam bound")
        ]
        checks.append(
            Check(
                "bound_kind",
                "occam" in d["delta_split"] and all(occam.get("bound", 1.0) <= p for p in pac),
                "Occam competes for its share of δ and is the smaller family",
            )
        )
        return checks  # fmt: skip
    if kind not in entries:
        return [Check("bound_kind", False, f"{kind!r} is not one of the bounds {list(entries)}")]
    checks = [
        _close("bound", d["bound"], entries[kind]["bound"], tolerance, f"B is the {kind} bound")
    ]
    if pac:
        several = any(e["kind"] in _VARIANCE_KINDS for e in entries.values())
        what = ("B is the smallest bound at q, each family at its δ share" if several
                else "B is the smallest PAC-Bayes bound at the same δ")  # fmt: skip
        checks.append(_close("bound", d["bound"], min(pac), tolerance, what))
    if d["occam"] and "occam" in d["delta_split"]:
        checks.append(Check("bound_kind", d["bound"] <= d["occam"]["bound"],
                            "PAC-Bayes is the smaller family"))  # fmt: skip
    return checks


def _validation_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    v = d["validation"]
    if not v:
        return []
    n = v["n_test"]
    k = v.get("failures")
    if k is not None:
        checks = [
            _close("validation.emp_cost", v["emp_cost"], k / n, tolerance, f"{k} failures in {n}")
        ]
    else:
        checks = []
    lower, upper = _interval(v["emp_cost"], k, n, v["delta"])
    checks += [
        _close("validation.lower", v["lower"], lower, tolerance, f"interval at δ = {v['delta']:g}"),
        _close("validation.upper", v["upper"], upper, tolerance, f"interval at δ = {v['delta']:g}"),
    ]
    bound = math.inf if d["bound"] is None else d["bound"]
    consistent = v["lower"] <= bound
    checks.append(
        Check(
            "validation.consistent",
            v["consistent"] == consistent,
            f"lower end {v['lower']!r} {'≤' if consistent else '>'} B: consistent = {consistent}",
        )
    )
    return checks


def _baseline_checks(d: Mapping[str, Any], tolerance: float) -> list[Check]:
    from pac_certify import bounds

    base = d["comparisons"].get("data_splitting")
    if not base:
        return []
    checks = [
        Check(
            "comparisons.data_splitting.n_envs_total",
            base["n_envs_total"] == base["n_envs_prior"] + base["n_envs_bound"],
            f"{base['n_envs_prior']} + {base['n_envs_bound']} = {base['n_envs_total']}",
        ),
    ]
    if base.get("bound_kind") == "pac-bayes-sampled":  # a Gaussian-mode (sampled) baseline
        split = base["delta_split"]
        res = bounds.pac_bayes_sampled(
            base["emp_cost"],
            base["n_samples"],
            base["kl"],
            base["n_envs_bound"],
            split["pac-bayes"],
            split["sample-convergence"],
        )
        how = "sampled PAC-Bayes-kl bound from its Ĉ_L, L, KL, N, δ, δ′"
    elif "bounds" in base:  # certified with certify's families: each entry, then the smallest
        return checks + _baseline_family_checks(base, tolerance)
    elif len(base.get("q", [])) > 1 and base.get("emp_cost") is not None:
        res = bounds.pac_bayes_bound(
            base["emp_cost"], base["kl"], base["n_envs_bound"], base["delta"], kind="kl"
        )
        how = "PAC-Bayes-kl bound from its Ĉ, KL, N, δ"
    else:
        return checks
    checks.append(
        _close("comparisons.data_splitting.bound", base["bound"], res.value, tolerance, how)
    )
    return checks


def _baseline_family_checks(base: Mapping[str, Any], tolerance: float) -> list[Check]:
    """A baseline certified with bound families: every entry recomputed from its inputs, at
    the baseline's N and δ shares, and B the entry its ``bound_kind`` names, the smallest."""
    checks = []
    name = "comparisons.data_splitting"
    split = base["delta_split"]
    checks.append(_close(f"{name}.delta", base["delta"], math.fsum(split.values()), tolerance,
                         "δ = Σ of its shares"))  # fmt: skip
    for key, entry in base["bounds"].items():
        try:
            expected = _recompute_entry(entry)
        except (KeyError, TypeError, InvalidInputError) as exc:
            checks.append(Check(f"{name}.bounds.{key}", False, f"cannot recompute: {exc}"))
            continue
        checks.append(_close(f"{name}.bounds.{key}.bound", entry["bound"], expected, tolerance,
                             f"{entry['kind']} recomputed from its inputs"))  # fmt: skip
        a = entry["inputs"]
        checks.append(Check(f"{name}.bounds.{key}.inputs", a.get("n") == base["n_envs_bound"]
                            and a.get("delta") in split.values(),
                            "at the baseline's N and one of its δ shares"))  # fmt: skip
    kind, occam = base["bound_kind"], base.get("occam") or {}
    entries = [e["bound"] for e in base["bounds"].values()] + [occam.get("bound", math.inf)]
    chosen = (occam if kind == "occam" else base["bounds"].get(kind, {})).get("bound")
    checks.append(
        _close(f"{name}.bound", base["bound"], chosen, tolerance, f"B is the {kind} bound")
    )
    checks.append(_close(f"{name}.bound", base["bound"], min(entries), tolerance,
                         "B is the smallest of its bounds"))  # fmt: skip
    return checks


# --------------------------------------------------------------------------- verify


def _structure_checks(data: Mapping[str, Any]) -> tuple[list[Check], frozenset[str]]:
    """The schema check, and the paths of the keys it does not describe."""
    from .schema import structure_problems

    malformed, unknown = structure_problems(data)
    if malformed:
        more = (
            f" (and {len(malformed) - 1} more: {'; '.join(malformed[1:4])})"
            if len(malformed) > 1
            else ""
        )
        return [Check("schema", False, f"does not match schema {data['schema_version']}: "
                      f"{malformed[0]}{more}")], frozenset(unknown)  # fmt: skip
    checks = [Check("schema", True, f"every section of schema {data['schema_version']} present")]
    if unknown:
        checks.append(
            asserted(
                "unknown fields",
                f"{', '.join(unknown)}: not described by schema {data['schema_version']}, so "
                "nothing verifies them",
            )
        )
    return checks, frozenset(unknown)


def verify_certificate(
    path: str | Path,
    *,
    numbers_only: bool = False,
    tolerance: float = TOLERANCE,
    accept_asserted: bool = False,
    public_key: str | Path | None = None,
    signature: str | Path | None = None,
    commitment: str | Path | None = None,
    resolve: Callable[[str, Mapping[str, Any]], Any] | None = None,
    deep: DeepPlan | None = None,
    workers: int = 1,
) -> VerificationReport:
    """Verify ``certificate.json`` at ``path`` (see module docstring); never raises on a
    mismatch or a malformed part — the report says what failed. Unreadable JSON or an unknown
    schema version raise ``InvalidInputError``.

    ``public_key``: the signer's Ed25519 public key (PEM); the signature (``signature``,
    default ``<path>.sig``) must then exist and be by that key. ``commitment``: the auditor's
    copy of a signed prior commitment, against which the certificate's re-derived prior is
    checked (its signature by ``public_key`` when given).

    A certificate in a pac-certify run folder is re-derived by replaying the pipeline on the
    folder (``reports.audit.run_folder``); ``resolve(task, params)`` gives the run's task
    factory (default ``pac_certify.tasks.resolve_reference``: importable references only; the
    CLI passes ``simulators.resolve_task``, which knows the registry). A task that cannot be
    built leaves the run folder's claims asserted. ``deep`` (a ``DeepPlan``) re-runs the
    frozen prior and a sample of the stored units on ``workers`` processes.
    """
    from pac_certify.certificate import read_certificate_json

    from .audit import attestations, files
    from .schema import upgrade

    path = Path(path)
    data = upgrade(read_certificate_json(path))
    mode = "numbers only" if numbers_only else "inputs and numbers"
    checks, unknown = _structure_checks(data)

    def report() -> VerificationReport:
        return VerificationReport(path, mode, float(tolerance), tuple(checks), accept_asserted)

    if not checks[0].ok:
        checks.append(Check("other checks", False, "skipped: the certificate is malformed"))
        return report()
    checks += [
        asserted("assumption", text)
        for text in (data["diagnostics"].get("families") or {}).get("assumptions", [])
    ]  # what the certificate says its guarantee rests on beyond the theorem's premises
    derived: dict[str, Any] = {}
    run = Replayed()
    if numbers_only:
        checks.append(
            asserted(
                "inputs",
                "numbers only: the cost matrix, prior and held-out evidence were not re-read; "
                "the numbers below are checked against the certificate's own",
            )
        )
        if data["sampled"] is not None:
            checks += files.sampled_claims(data)
        checks += files.records_without_run(data)
        derived = {"policy_names": data["policy_names"], "prior": data["prior"],
                   "where": "as recorded (numbers only)"}  # fmt: skip
    else:
        input_checks, found = files.input_checks(data, path.parent)
        checks += input_checks
        run = _run_folder(data, path, resolve, tolerance, deep, workers)
        checks += run.checks
        if all(c.ok for c in input_checks) and "costs" in found:
            try:
                more, derived = files.recompute(
                    data, found, tolerance, unknown=unknown, evidence=run.evidence
                )
                checks += more
                if run.identities is not None:
                    derived["policy_names"] = run.identities
            except (InvalidInputError, KeyError, TypeError, ValueError) as exc:
                checks.append(Check("recompute", False, f"could not re-run certify: {exc}"))
            checks.append(_environment_line(data["environment"]))
        else:
            checks.append(Check("recompute", False, "skipped: the inputs could not be re-read"))
    checks += consistency_checks(data, tolerance)
    checks += attestations.signature_checks(data, path, public_key=public_key, signature=signature)
    if run.evidence and commitment is None:
        recorded = "the run folder records it: the prior index hashed into the environments"
        checks.append(Check("prior fixed before the data", True, recorded))
    else:
        checks += _prior_timing(data, path, derived, commitment, public_key)
    return report()


def _run_folder(
    d: Mapping[str, Any],
    path: Path,
    resolve: Callable[[str, Mapping[str, Any]], Any] | None,
    tolerance: float,
    deep: DeepPlan | None,
    workers: int,
) -> Replayed:
    """The run folder's re-derivation (empty outside a run folder)."""
    from pac_certify.tasks import resolve_reference

    from .audit.run_folder import replay, run_folder_of

    folder = run_folder_of(path)
    if folder is None:
        if deep is not None:
            return Replayed([Check("run deep", False, "--deep needs a pac-certify run folder")])
        return Replayed()
    resolve = resolve or resolve_reference
    return replay(
        d, folder, task_factory=lambda c: resolve(c["task"], c["task_params"]),
        tolerance=tolerance, deep=deep, workers=workers,
    )  # fmt: skip


def _prior_timing(
    d: Mapping[str, Any],
    path: Path,
    derived: Mapping[str, Any],
    commitment: str | Path | None,
    public_key: str | Path | None,
) -> list[Check]:
    """That the prior was fixed before the data: a commitment the auditor holds proves it;
    one the certificate only records shows the prior matches it; else it is asserted."""
    from .audit import attestations

    recorded = d["inputs"].get("prior_commitment")
    target = commitment
    if target is None and isinstance(recorded, Mapping) and "path" in recorded:
        target = path.parent / str(recorded["path"])
    if target is None:
        return [attestations.prior_timing_claim()]
    checks = attestations.commitment_checks(
        target,
        identities=derived.get("policy_names"),
        prior=derived.get("prior"),
        public_key=public_key,
        where=derived.get("where", "not re-derived"),
    )
    if commitment is None:
        checks.append(
            asserted(
                "prior fixed before the data",
                "the certificate records a prior commitment, but that the auditor held it "
                "before the data were collected is not shown: pass --commitment YOUR_COPY",
            )
        )
    return checks


def _environment_line(recorded: Mapping[str, Any]) -> Check:
    from pac_certify.provenance import environment_info

    def describe(env: Mapping[str, Any]) -> str:
        packages = env.get("packages") or {}
        numpy, scipy = packages.get("numpy"), packages.get("scipy")
        return f"Python {env.get('python')}, numpy {numpy}, scipy {scipy}"

    return Check(
        "environment",
        True,
        f"made with {describe(recorded)}; re-checked with {describe(environment_info())} "
        "(shown, not compared)",
    )
