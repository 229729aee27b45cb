"""A certificate made from files: the files' hashes, then ``certify`` re-run on them.

Every number is re-derived from the evidence — the cost file, the prior file (or the default
uniform prior), the held-out file — never from the certificate's own claims:

- ``certify`` (or ``certify_sampled``) is re-run with the recorded settings on the files, and
  every field of the fresh certificate is compared with the recorded one (``compare``: bounds
  one-sided). Numbers that depend on the optimiser's last digits (q and what follows from it)
  are compared two-sided there, and proven one-sided at the *recorded* q: the bounds, Ĉ, KL and
  the validation summary that q certifies, recomputed from the files with
  ``pac_certify.posterior.posterior_at`` (valid for any q: the PAC-Bayes bound holds for
  all posteriors at once).
- what the files cannot give is listed as an asserted claim: a prior or held-out evidence passed
  in memory, a sampled posterior's KL and draw scheme, comparisons and provenance given to
  ``certify`` (a run folder re-derives those: ``reports.audit.run_folder``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pac_certify.errors import InvalidInputError

from .checks import Check, asserted, shown
from .compare import close, compare_field

__all__ = ["NOT_COMPARED", "OPTIMISER_FIELDS", "VALIDATION_INPUTS", "input_checks", "recompute"]

NOT_COMPARED = ("environment", "inputs")
# fields whose last digits depend on an optimiser (re-run: two-sided; q's numbers are proven
# at the recorded q; the comparisons hold the sweep's and the baseline's re-optimised cells)
OPTIMISER_FIELDS = frozenset(
    ("q", "bound", "bound_kind", "theorem", "vacuous", "guarantee", "emp_cost", "kl", "bounds",
     "validation", "diagnostics", "solver", "bound_vs_n", "comparisons")
)  # fmt: skip
# input keys of held-out evidence: m×N_test costs of the policies (the CLI writes "validation",
# the pipeline "validation_costs"), or outcomes of trials of the deployed posterior
VALIDATION_INPUTS = ("validation", "validation_costs", "validation_trials")
# provenance keys that are records of how the certificate was made, not claims it rests on
PROVENANCE_RECORDS = ("command",)


def _resolve(folder: Path, path: str) -> Path:
    p = Path(path)
    return p if p.is_absolute() else folder / p


def input_checks(d: Mapping[str, Any], folder: Path) -> tuple[list[Check], dict[str, Path]]:
    """Every input listed with a ``path`` exists and has the recorded SHA-256."""
    from pac_certify.costs import file_sha256

    checks, files = [], {}
    for key, entry in d["inputs"].items():
        if "path" not in entry:
            if key == "costs":
                checks.append(
                    Check(
                        "input costs",
                        False,
                        "the certificate was made from an in-memory matrix (no file "
                        "path): cannot re-check the inputs; use --numbers-only to check "
                        "internal consistency only",
                    )
                )
            elif key != "prior" or set(entry) - {"content_sha256"}:
                checks.append(asserted(f"input {key}", f"recorded without a file: {sorted(entry)}"))
            continue
        target = _resolve(folder, str(entry["path"]))
        if not target.is_file():
            checks.append(
                Check(
                    f"input {key}", False, f"file {entry['path']} is missing (looked for {target})"
                )
            )
            continue
        found = file_sha256(target)
        expected = entry.get("sha256")
        if expected is None:
            checks.append(Check(f"input {key}", False, f"no SHA-256 recorded for {entry['path']}"))
        elif found != expected:
            checks.append(
                Check(
                    f"input {key}",
                    False,
                    f"file {entry['path']} has changed: SHA-256 {found}, the certificate "
                    f"records {expected}",
                )
            )
        else:
            checks.append(
                Check(f"input {key}", True, f"file {entry['path']}, SHA-256 {found[:16]}… matches")
            )
            files[key] = target
    return checks, files


def records_without_run(d: Mapping[str, Any]) -> list[Check]:
    """``comparisons``, ``provenance`` and ``created`` of a certificate with no run folder:
    nothing re-derives them, so they are asserted (or, for mere records, shown)."""
    checks = []
    if d["comparisons"]:
        checks.append(
            asserted(
                "comparisons",
                f"{', '.join(d['comparisons'])}: given to certify, no run folder to recompute "
                "them from",
            )
        )
    claims = [k for k in d["provenance"] if k not in PROVENANCE_RECORDS]
    if claims:
        checks.append(
            asserted("provenance", f"{', '.join(claims)}: given to certify, no run folder")
        )
    for key in PROVENANCE_RECORDS:
        if key in d["provenance"]:
            checks.append(shown(f"provenance.{key}", repr(d["provenance"][key])))
    checks.append(shown("created", repr(d["created"])))
    return checks


def sampled_claims(d: Mapping[str, Any]) -> list[Check]:
    """What a sampled certificate asserts when no run folder re-derives it."""
    s = d["sampled"]
    checks = [
        asserted(
            "kl",
            f"KL(P‖P0) ≤ {d['kl']!r} for the sampled posterior P and its prior P0"
            + (
                f" (a mixture over {d['m']} components; KL(q‖q0) of the recorded weights is "
                "checked below, that it bounds KL(P‖P0) and that q0 is the prior fixed "
                "beforehand are not)"
                if len(d["q"]) > 1
                else ""
            )
            + ": given to certify_sampled, not re-derivable from the sampled costs",
        )
    ]
    if s["per_env_draws"]:
        checks.append(
            asserted(
                "sampled.per_env_draws",
                f"every entry is its own independent draw from P, so n_samples = "
                f"{s['n_samples']} (L·N) rather than L = {s['n_sampled_policies']}: the matrix "
                "cannot show how it was drawn",
            )
        )
    return checks


def _prior_evidence(
    d: Mapping[str, Any], files: Mapping[str, Path], matrix: Any
) -> tuple[np.ndarray | None, list[Check]]:
    """q0 from the prior file, or the default uniform prior; else the certificate's (asserted)."""
    from pac_certify._validate import check_probability_vector
    from pac_certify.costs import load_prior

    if "prior" in files:
        prior = load_prior(files["prior"], m=matrix.m, policy_names=matrix.policy_names)
        return check_probability_vector(prior, "prior", length=matrix.m), []
    if d["m"] == 1 or list(d["prior"]) == np.full(matrix.m, 1.0 / matrix.m).tolist():
        return None, []  # the default, uniform: nothing to assert
    claim = asserted(
        "prior",
        "q0 is not uniform and no prior file is recorded (given in memory): the KL and every "
        "bound are re-derived from the recorded q0, which nothing re-derives",
    )
    return check_probability_vector(d["prior"], "prior", length=matrix.m), [claim]


def recompute(
    d: Mapping[str, Any],
    files: Mapping[str, Path],
    tolerance: float,
    *,
    evidence: Mapping[str, Any] | None = None,
    unknown: frozenset[str] = frozenset(),
) -> tuple[list[Check], dict[str, Any]]:
    """Re-run certify on the input files and compare every field (see module docstring).

    Returns the checks and the prior as re-derived (``policy_names``, ``prior`` q0 as certify
    uses it, ``where`` it came from), for the prior commitment.

    ``unknown`` are the paths of keys the schema does not describe (asserted, not compared).
    ``evidence`` (from a run folder) replaces the certificate's claims: ``comparisons``,
    ``provenance``, ``created`` and, for sampled certificates, ``kl``, ``q``, ``prior`` and
    ``per_env_draws``; the fields it re-derives are then compared, not asserted.
    """
    from pac_certify.certification import certify, certify_sampled
    from pac_certify.costs import as_cost_matrix, load_costs

    evidence = dict(evidence or {})
    checks: list[Check] = []
    matrix = load_costs(files["costs"])
    if (
        matrix.policy_names == tuple(str(i) for i in range(matrix.m))
        and len(d["policy_names"]) == matrix.m
    ):
        # the file carries no names (.npy): the certificate's, unless the evidence has them
        names = evidence.get("policy_names")
        matrix = as_cost_matrix(matrix, policy_names=names or d["policy_names"])
        if names is None and d["policy_names"] != [str(i) for i in range(matrix.m)]:
            checks.append(
                asserted(
                    "policy_names",
                    "the cost file carries no policy names: which policy each row is rests "
                    "on the certificate's word (a prior commitment can pin it)",
                )
            )
    recorded = d["inputs"]["costs"]
    same = matrix.sha256 == recorded.get("content_sha256", matrix.sha256)
    checks.append(
        Check(
            "content costs",
            same,
            f"matrix content SHA-256 {matrix.sha256[:16]}… "
            + ("matches" if same else f"differs from {recorded.get('content_sha256')}"),
        )
    )
    shape = [matrix.m, matrix.n_envs]
    if "shape" in recorded:
        checks.append(
            Check(
                "content costs shape",
                shape == list(recorded["shape"]),
                f"{shape[0]}×{shape[1]} (certificate: {recorded['shape']})",
            )
        )
    settings = dict(d["settings"])
    held_key = next((k for k in ("validation", "validation_costs") if k in files), None)
    held = None if held_key is None else load_costs(files[held_key]).costs
    trials = load_costs(files["validation_trials"]).costs if "validation_trials" in files else None
    skip = set(NOT_COMPARED)
    if d["validation"] and held is None and trials is None:
        checks.append(
            asserted(
                "validation",
                "held-out evidence is recorded but no validation input file: its interval is "
                "checked from its own numbers only",
            )
        )
        skip.add("validation")
    if "comparisons" not in evidence:
        checks += records_without_run(d)
        skip |= {"comparisons", "provenance", "created"}
    common = {key: evidence.get(key, d[key]) for key in ("comparisons", "provenance", "created")}
    prior_vec = None
    if d["sampled"] is not None:
        if "kl" not in evidence:
            checks += sampled_claims(d)
        mixture = {"q": d["q"], "prior": d["prior"]} if len(d["q"]) > 1 else {}
        mixture = evidence.get("mixture", mixture)
        cert = certify_sampled(
            matrix,
            kl=evidence.get("kl", d["kl"]),
            delta=settings["delta"],
            delta_prime=settings["delta_prime"],
            kind=settings.get("kind", d["objective"]),
            xi=settings.get("xi", d["xi"]),
            per_env_draws=evidence.get("per_env_draws", settings.get("per_env_draws", False)),
            validation_costs=held,
            **mixture,
            inputs=d["inputs"],
            **common,
        )
    else:
        if "prior" in evidence:  # the run's frozen prior (uniform), from the replay
            uniform = list(evidence["prior"]) == np.full(matrix.m, 1.0 / matrix.m).tolist()
            prior_vec = None if uniform else np.asarray(evidence["prior"], dtype=np.float64)
        else:
            prior_vec, claims = _prior_evidence(d, files, matrix)
            checks += claims
        cert = certify(
            matrix,
            prior=prior_vec,
            delta=settings["delta"],
            objective=settings.get("objective", "kl"),
            solver=settings.get("solver", "exact"),
            xi=settings.get("xi", "2sqrtn"),
            family=settings.get("family", ["pac-bayes"]),
            cost_grid=settings.get("cost_grid"),
            validation_costs=held,
            validation_trials=trials,
            inputs=d["inputs"],
            bound_vs_n=settings.get("bound_vs_n", True),
            **common,
        )
    fresh = cert.to_dict()
    for key, entry in d["inputs"].items():
        again = fresh["inputs"].get(key)
        if "content_sha256" in entry:
            same = (
                isinstance(again, Mapping)
                and again.get("content_sha256") == (entry["content_sha256"])
            )
            checks.append(Check(f"content {key} recomputed", same,
                                "content SHA-256 of what certify read "
                                + ("matches" if same else "differs")))  # fmt: skip
    optimised = d["sampled"] is None and d["m"] > 1
    for key in d:
        if key not in skip and key not in unknown:
            one_sided = not (optimised and key in OPTIMISER_FIELDS)
            checks.append(
                compare_field(
                    key, d[key], fresh.get(key), tolerance, one_sided=one_sided, ignore=unknown
                )
            )
    for key in fresh:
        if key not in d and key not in skip:
            checks.append(Check(key, False, "missing from the certificate"))
    if optimised:
        checks += at_recorded_q(d, matrix, prior_vec, held, trials, tolerance)
    derived = {
        "policy_names": list(cert.policy_names),
        "prior": list(cert.prior),
        "where": "from the run folder"
        if "prior" in evidence
        else "from the cost file and "
        + ("the prior file" if "prior" in files else "the recorded q0"),
    }
    return checks, derived


def at_recorded_q(
    d: Mapping[str, Any],
    matrix: Any,
    prior: np.ndarray | None,
    held: np.ndarray | None,
    trials: np.ndarray | None,
    tolerance: float,
) -> list[Check]:
    """The numbers the recorded q certifies, from the evidence, compared one-sided."""
    from pac_certify.certification import validation_summary
    from pac_certify.posterior import OBJECTIVES, posterior_at

    if d["bound_kind"] == "occam":  # a single policy: B is the Occam bound, checked with it
        return []
    try:
        res = posterior_at(
            d["q"], matrix, prior=prior, delta=d["delta_split"]["pac-bayes"],
            objective=d["objective"], xi=d["xi"], as_given=True,
        )  # fmt: skip
    except (InvalidInputError, KeyError) as exc:
        return [Check("q", False, f"the recorded q certifies nothing: {exc}")]
    what = "at the recorded q, from the cost file and q0"
    checks = [
        close("emp_cost", d["emp_cost"], res.emp_cost, tolerance, f"Ĉ {what}"),
        close("kl", d["kl"], res.kl, tolerance, f"KL(q‖q0) {what}"),
    ]
    for kind in OBJECTIVES:
        key = f"pac-bayes-{kind}"
        if key in d["bounds"]:
            found = compare_field(
                f"bounds.{key}", d["bounds"][key], res.bound_result(kind).to_dict(), tolerance
            )
            checks.append(Check(found.name, found.ok, f"{what}: {found.detail}"))
    if d["bound_kind"] in {f"pac-bayes-{kind}" for kind in OBJECTIVES}:  # else another family's
        checks.append(close("bound", d["bound"], min(res.bounds.values()), tolerance, f"B {what}"))
    per_env = None
    if held is not None:
        per_env, source = np.asarray(d["q"]) @ np.asarray(held), "held-out environments"
    elif trials is not None:
        per_env, source = np.asarray(trials).reshape(-1), "trials of the posterior"
    if per_env is not None and d["validation"]:
        fresh = validation_summary(per_env, d["bound"], d["delta"], source=source)
        found = compare_field("validation", d["validation"], fresh, tolerance)
        checks.append(Check(found.name, found.ok, f"{what}: {found.detail}"))
    return checks
