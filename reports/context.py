"""The one context every template renders: built from ``Certificate.to_dict()`` alone.

The context holds only data (strings, ``Num`` numbers, lists and dicts), laid out in document
order: the guarantee, the numbers, every bound side by side, the top policies, the plots to
show, validation evidence, the assumptions with the provenance that supports them, diagnostics,
and the reproducibility block. Templates only arrange it; the HTML and Markdown therefore say the
same thing. Bounds are rounded up, lower ends of intervals down (see ``reports.formatting``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from decimal import Decimal
from typing import Any

import numpy as np

from pac_certify.certificate import Certificate, confidence_text

from .formatting import Num, format_number, num, percent
from .schema import upgrade

__all__ = ["PLOTS", "TOP_POLICIES", "available_plots", "build_context", "certificate_data"]

TOP_POLICIES = 10
_PAC_BAYES = {"kl": "PAC-Bayes-kl", "quadratic": "PAC-Bayes quadratic", "mcallester": "McAllester"}
# bound kinds of the variance-sensitive families (``pac_certify.variance_bounds``)
_VARIANCE = {
    "split-kl": "PAC-Bayes-split-kl",
    "unexpected-bernstein": "PAC-Bayes-Unexpected-Bernstein",
}


# plot key -> (title, caption); drawn by ``reports.plots.FUNCTIONS[key]``
PLOTS: dict[str, tuple[str, str]] = {
    "posterior-weights": (
        "Posterior weights",
        "The certified posterior q over the policies (bars) and the prior q0 (markers).",
    ),
    "per-policy": (
        "Per-policy empirical cost",
        "Each policy's empirical cost on the N real environments with its own two-sided "
        "interval (informational: not simultaneous), the certified bound B and the "
        "posterior's empirical cost Ĉ.",
    ),
    "bound-vs-n": (
        "Bound vs number of real environments",
        "The optimised bound recomputed on the first N′ of the N environments (each point its "
        "own certificate at the same δ): how the guarantee tightens with more real data.",
    ),
    "sweep": (
        "Bound vs generator parameter",
        "Bound for each generator setting, one line per N (or against N when one setting was "
        "run); the data-splitting baseline (Veer et al. 2020) dotted in the same colour. Each "
        "point is its own certificate at level δ.",
    ),
}


def available_plots(d: Mapping[str, Any]) -> list[str]:
    """The plots the certificate dict ``d`` has data for, in document order."""
    keys = []
    if d["m"] > 1 and d["sampled"] is None:
        keys.append("posterior-weights")
    if d["per_policy"]:
        keys.append("per-policy")
    if d["bound_vs_n"]:
        keys.append("bound-vs-n")
    if (d["comparisons"].get("sweep") or {}).get("rows"):
        keys.append("sweep")
    return keys


def sort_key(value: Any) -> tuple[int, Any]:
    """Numbers first in numeric order, then anything else by its text."""
    return (0, value) if isinstance(value, (int, float)) else (1, str(value))


def certificate_data(certificate: Certificate | Mapping[str, Any]) -> dict[str, Any]:
    """``certificate.to_dict()``; a dict (e.g. read from JSON) is upgraded and checked first."""
    if isinstance(certificate, Certificate):
        return certificate.to_dict()
    return Certificate.from_dict(upgrade(certificate)).to_dict()


def _kind_label(kind: str) -> str:
    name = kind.removeprefix("pac-bayes-")
    if kind in _VARIANCE:
        return _VARIANCE[kind]
    return _PAC_BAYES.get(name, kind.replace("_", " ").replace("-", " "))


def _json(value: Any) -> str:
    return json.dumps(value, indent=2, ensure_ascii=False, allow_nan=False)


def _scalar_text(value: Any) -> str:
    """A provenance value as one line of text (compact JSON for structures)."""
    if isinstance(value, str):
        return value
    if isinstance(value, (Mapping, list)):
        return json.dumps(value, ensure_ascii=False, separators=(", ", ": "))
    return format_number(value, 12) if isinstance(value, float) else str(value)


def _headline(d: Mapping[str, Any]) -> dict[str, Any]:
    bound = d["bound"]
    success = None
    if d["costs_binary"] and not d["vacuous"] and bound is not None:
        exact = 1 - Decimal(repr(bound))  # exact, then rounded down
        success = Num(percent(exact, "down"), 1.0 - bound, "", "down", "1 - bound")
    return {
        "bound": num(bound, "bound", "up"),
        "bound_kind": _kind_label(d["bound_kind"]),
        "success_rate": success,
        "vacuous": d["vacuous"],
        "confidence": Num(confidence_text(d["delta"]), 1.0 - d["delta"], "", "down", "1 - delta"),
        "delta": num(d["delta"], "delta", digits=6),
        "n_envs": num(d["n_envs"], "n_envs"),
    }


def _numbers(d: Mapping[str, Any]) -> list[dict[str, Any]]:
    sampled = d["sampled"] is not None
    rows: list[dict[str, Any]] = [
        {"label": "Certified bound", "symbol": "B", "value": num(d["bound"], "bound", "up")},
    ]
    if d["costs_binary"] and not d["vacuous"] and d["bound"] is not None:
        rows.append(
            {
                "label": "Guaranteed success rate",
                "symbol": "1 − B",
                "value": _headline(d)["success_rate"],
            }
        )
    rows += [
        {
            "label": "Empirical cost" + (" (estimate from the samples)" if sampled else ""),
            "symbol": "Ĉ",
            "value": num(d["emp_cost"], "emp_cost"),
        },
        {"label": "KL divergence", "symbol": "KL(q‖q0)", "value": num(d["kl"], "kl")},
        {"label": "Real environments", "symbol": "N", "value": num(d["n_envs"], "n_envs")},
        {
            "label": "Mixture components of the posterior" if sampled else "Policies",
            "symbol": "m",
            "value": num(d["m"], "m"),
        },
        {
            "label": "Confidence parameter",
            "symbol": "δ",
            "value": num(d["delta"], "delta", digits=6),
        },
    ]
    for part, share in d["delta_split"].items():
        rows.append(
            {
                "label": f"δ share: {part}",
                "symbol": "",
                "value": num(share, f"delta_split.{part}", digits=6),
            }
        )
    if d["sampled"]:
        s = d["sampled"]
        if "n_sampled_policies" in s:
            rows.append(
                {
                    "label": "Sampled policies",
                    "symbol": "L",
                    "value": num(s["n_sampled_policies"], "sampled.n_sampled_policies"),
                }
            )
        rows += [
            {
                "label": "Samples behind the estimate of Ĉ",
                "symbol": "L·N" if s.get("per_env_draws") else "L",
                "value": num(s["n_samples"], "sampled.n_samples"),
            },
            {
                "label": "Bound on Ĉ from the samples",
                "symbol": "Ĉ ≤",
                "value": num(s["emp_cost_bound"], "sampled.emp_cost_bound", "up"),
            },
            {
                "label": "Sample-convergence confidence",
                "symbol": "δ′",
                "value": num(s["delta_prime"], "sampled.delta_prime", digits=6),
            },
        ]
    eff = d["diagnostics"].get("effective_policies")
    if eff is not None and d["sampled"] is None:
        rows.append(
            {
                "label": "Effective number of policies",
                "symbol": "1/Σq²",
                "value": num(eff, "diagnostics.effective_policies"),
            }
        )
    rows += [
        {"label": "Bound kind", "symbol": "", "value": d["bound_kind"]},
        {"label": "Theorem", "symbol": "", "value": d["theorem"]},
        {"label": "Posterior objective", "symbol": "", "value": d["objective"]},
        {
            "label": "log(ξ/δ) term",
            "symbol": "ξ",
            "value": "2√N" if d["xi"] == "2sqrtn" else "Maurer's exact ξ(N)",
        },
        {"label": "Families competing for δ", "symbol": "", "value": ", ".join(d["family"])},
    ]
    return rows


def _is_certified(d: Mapping[str, Any], kind: str) -> bool:
    """Whether the ``bounds`` entry ``kind`` (``"kl"`` or ``"pac-bayes-kl"``) is B's."""
    plain = kind.removeprefix("pac-bayes-")
    return d["bound_kind"] in (kind, plain, f"pac-bayes-{plain}")


def _bounds_table(d: Mapping[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for kind, entry in d["bounds"].items():
        certified = _is_certified(d, kind)
        pac_bayes_b = d["bound_kind"].removeprefix("pac-bayes-") in _PAC_BAYES
        if certified:
            role = "certified: this is B"
        elif kind in _VARIANCE:
            role = "another bound family at its own share of δ (union bound), at the same q"
        elif kind.removeprefix("pac-bayes-") in _PAC_BAYES and pac_bayes_b:
            role = "same PAC-Bayes inequality at the same δ and q; B is the smallest of them"
        elif kind.removeprefix("pac-bayes-") in _PAC_BAYES:
            role = "the PAC-Bayes posterior's bound at its share of δ; not B"
        else:
            role = "ingredient of the certificate, at its own δ"
        delta = entry.get("delta")
        rows.append(
            {
                "label": _kind_label(kind),
                "value": num(entry["bound"], f"bounds.{kind}.bound", "up"),
                "delta": None if delta is None else num(delta, f"bounds.{kind}.delta", digits=6),
                "theorem": entry.get("theorem", ""),
                "role": role,
                "certified": certified,
            }
        )
    occam = d["occam"]
    if occam and "occam" in d["delta_split"]:  # only a family paid for in δ competes with B
        rows.append(
            {
                "label": f"Occam, best single policy ({occam['policy_name']})",
                "value": num(occam["bound"], "occam.bound", "up"),
                "delta": num(occam["delta"], "occam.delta", digits=6),
                "theorem": f"{occam['theorem']}; {occam['method']}",
                "role": ("certified: this is B; " if d["bound_kind"] == "occam" else "")
                + occam["role"],
                "certified": d["bound_kind"] == "occam",
            }
        )
    base = d["comparisons"].get("data_splitting")
    if base:
        rows.append(
            {
                "label": base["name"],
                "value": num(base["bound"], "comparisons.data_splitting.bound", "up"),
                "delta": num(base["delta"], "comparisons.data_splitting.delta", digits=6),
                "theorem": f"PAC-Bayes-kl on the {base['n_envs_bound']} environments left after "
                f"{base['n_envs_prior']} trained the prior",
                "role": f"baseline with the same N = {base['n_envs_total']} real environments",
                "certified": False,
            }
        )
    return rows


def _deployment(d: Mapping[str, Any]) -> dict[str, Any]:
    """How to deploy what is certified: the options covered at confidence 1 − δ, and what is
    not covered (from ``deployment``; inferred for certificates written without it)."""
    dep = d.get("deployment") or {}
    mode = dep.get("mode") or (
        "sampled"
        if d["sampled"] is not None
        else "single"
        if d["m"] == 1 or d["bound_kind"] == "occam"
        else "mixture"
    )
    bound = num(d["bound"], "bound", "up")
    rows: list[dict[str, Any]] = []
    if mode == "single":
        name = dep.get("policy_name") or (
            (d["occam"] or {}).get("policy_name") if d["m"] > 1 else d["policy_names"][0]
        )
        rows.append({"how": f"Always deploy policy {name}", "bound": bound, "covered": "B"})
    elif mode == "sampled":
        rows.append(
            {"how": "Draw fresh parameters θ ∼ P for each deployment", "bound": bound,
             "covered": "B"}
        )  # fmt: skip
    else:
        rows.append(
            {"how": "Draw a policy from q afresh for each deployment", "bound": bound,
             "covered": "B"}
        )  # fmt: skip
        best, top = dep.get("best_single"), dep.get("top_weighted")
        if best:
            rows.append(
                {
                    "how": f"Always deploy policy {best['policy_name']} (the best single policy)",
                    "bound": num(best["bound"], "deployment.best_single.bound", "up"),
                    "covered": "its own PAC-Bayes-kl bound at the point mass "
                    f"(KL = −log q0_i = {format_number(best['kl'], 4, 'up')}), same event as "
                    "B, no extra δ"
                    if best.get("kind", "pac-bayes-kl") == "pac-bayes-kl"
                    else "its Occam bound, at its own share of δ "
                    f"({format_number(best['delta'], 6)})",
                }
            )
        if top and (not best or top["policy"] != best["policy"]):
            rows.append(
                {
                    "how": f"Always deploy policy {top['policy_name']} (the top-weighted one, "
                    f"q = {format_number(top['weight'], 3)})",
                    "bound": num(top["bound"], "deployment.top_weighted.bound", "up"),
                    "covered": "its own bound only: NOT covered by B",
                }
            )
    default = {
        "mixture": "Deploy the posterior q as a randomised policy: draw one policy from q "
        "before each deployment. B bounds the expected cost on average over that draw.",
        "single": "Deploy the certified policy every time.",
        "sampled": "Draw fresh policy parameters from the posterior P before each deployment.",
    }
    return {
        "mode": mode,
        "statement": dep.get("statement") or default[mode],
        "warning": dep.get("warning"),
        "rows": rows,
    }


def _top_policies(d: Mapping[str, Any]) -> dict[str, Any] | None:
    if d["m"] == 1 or d["sampled"] is not None:
        return None
    q = np.asarray(d["q"], dtype=float)
    support = int(np.count_nonzero(q))
    order = [int(i) for i in np.argsort(-q, kind="stable")[:TOP_POLICIES] if q[i] > 0]
    per = d["per_policy"]
    rows = []
    for rank, i in enumerate(order, start=1):
        row = {
            "rank": rank,
            "index": i,
            "name": d["policy_names"][i],
            "q": num(d["q"][i], f"q[{i}]"),
            "prior": num(d["prior"][i], f"prior[{i}]") if d["prior"] else None,
            "emp_cost": None,
            "lower": None,
            "upper": None,
        }
        if per:
            row["emp_cost"] = num(per["emp_cost"][i], f"per_policy.emp_cost[{i}]")
            row["lower"] = num(per["lower"][i], f"per_policy.lower[{i}]", "down")
            row["upper"] = num(per["upper"][i], f"per_policy.upper[{i}]", "up")
        rows.append(row)
    return {
        "rows": rows,
        "support": support,
        "m": d["m"],
        "interval": None if not per else per["method"],
    }


def _validation(d: Mapping[str, Any]) -> dict[str, Any] | None:
    v = d["validation"]
    if not v:
        return None
    out = {
        "source": v["source"],
        "n_test": num(v["n_test"], "validation.n_test"),
        "emp_cost": num(v["emp_cost"], "validation.emp_cost"),
        "lower": num(v["lower"], "validation.lower", "down"),
        "upper": num(v["upper"], "validation.upper", "up"),
        "delta": num(v["delta"], "validation.delta", digits=6),
        "method": v["method"],
        "consistent": v["consistent"],
        "failures": None if "failures" not in v else num(v["failures"], "validation.failures"),
        "bound": num(d["bound"], "bound", "up"),
    }
    if v["consistent"]:
        out["verdict"] = (
            "Consistent with the certificate: the held-out interval's lower end does not exceed B."
        )
    else:
        out["verdict"] = (
            "INCONSISTENT with the certificate: even the lower end of the held-out interval "
            "exceeds B. An assumption (i.i.d. environments from the deployment distribution, a "
            "prior fixed before the data) is probably violated, or this is a 1-in-1/δ event."
        )
    return out


# leaves of nested provenance that are evidence: identities and times of artefacts, seeds
_EVIDENCE_LEAVES = ("sha256", "hash", "created", "frozen", "seed", "generator")
MAX_EVIDENCE = 12


def _flatten(prefix: str, value: Any) -> list[tuple[str, Any]]:
    """(dotted path, value) for every leaf of a nested mapping/list."""
    if isinstance(value, Mapping):
        return [p for k, v in value.items() for p in _flatten(f"{prefix}.{k}", v)]
    if isinstance(value, list) and any(isinstance(v, (Mapping, list)) for v in value):
        return [p for i, v in enumerate(value) for p in _flatten(f"{prefix}[{i}]", v)]
    return [(prefix, value)]


def _evidence(
    mapping: Mapping[str, Any], include: tuple[str, ...], exclude: tuple[str, ...] = ()
) -> list[tuple[str, str]]:
    """Provenance entries whose key mentions ``include`` (and none of ``exclude``): scalars as
    they are, structures reduced to their evidence leaves (hashes, times, seeds, generator)."""
    out: list[tuple[str, str]] = []
    for key, value in mapping.items():
        low = key.lower()
        if not any(w in low for w in include) or any(w in low for w in exclude):
            continue
        if not isinstance(value, (Mapping, list)):
            out.append((key, _scalar_text(value)))
            continue
        for path, leaf in _flatten(key, value):
            tail = path.rsplit(".", 1)[-1].lower()
            if any(w in tail for w in _EVIDENCE_LEAVES):
                out.append((path, _scalar_text(leaf)))
    return out


def _generator_config(prov: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The generative model's configuration from a recorded run config, if any."""
    config = prov.get("config")
    if not isinstance(config, Mapping):
        return []
    return [(f"config.{k}", _scalar_text(config[k])) for k in ("generator", "prior") if k in config]


def _capped(items: list[tuple[str, str]]) -> list[tuple[str, str]]:
    items = list(dict.fromkeys(items))
    if len(items) <= MAX_EVIDENCE:
        return items
    rest = len(items) - MAX_EVIDENCE
    return [*items[:MAX_EVIDENCE], ("…", f"{rest} more entries under Reproducibility")]


def _input_evidence(entry: Any) -> str:
    if not isinstance(entry, Mapping):
        return _scalar_text(entry)
    parts = []
    if "path" in entry:
        parts.append(f"file {entry['path']}")
    if "sha256" in entry:
        parts.append(f"SHA-256 {entry['sha256']}")
    if "content_sha256" in entry:
        parts.append(f"content SHA-256 {entry['content_sha256']}")
    if "shape" in entry:
        parts.append("shape " + "×".join(str(s) for s in entry["shape"]))
    for key, value in entry.items():
        if key not in ("path", "sha256", "content_sha256", "shape"):
            parts.append(f"{key} {_scalar_text(value)}")
    return "; ".join(parts)


def _assumptions(d: Mapping[str, Any]) -> list[dict[str, Any]]:
    prov, inputs = d["provenance"], d["inputs"]
    n = d["n_envs"]
    held = " and the held-out environments" if d["validation"] else ""
    iid = {
        "title": "Real environments are i.i.d. from the deployment distribution",
        "text": f"The N = {n} real environments{held} were drawn independently from the same "
        "distribution D as the environments the policy will meet. Nothing is guaranteed for "
        "environments from another distribution.",
        "evidence": _capped(
            [
                ("costs", _input_evidence(inputs["costs"])),
                *_evidence(prov, ("real", "test_env", "environment"), exclude=("prior",)),
            ]
        ),
    }
    prior_evidence = []
    if "prior" in inputs:
        prior_evidence.append(("prior", _input_evidence(inputs["prior"])))
    prior_evidence += [
        (k, _input_evidence(v))
        for k, v in inputs.items()
        if k not in ("costs", "prior", "validation") and "prior" in k.lower()
    ]
    # the generator's configuration first, then hashes and times of the prior artefacts
    prior_evidence += _generator_config(prov)
    prior_evidence += _evidence(prov, ("prior", "generator", "config_hash", "frozen"))
    prior_evidence = _capped(prior_evidence)
    if d["sampled"] is not None:
        prior_text = (
            "The prior P0 and the posterior P were chosen before the real environments were "
            "seen, except through the PAC-Bayes optimisation; the L policies were then sampled "
            "i.i.d. from P."
        )
    elif d["m"] == 1:
        prior_text = (
            "The one policy was fixed before the real environments were seen (they were not "
            "used to train or select it)."
        )
    else:
        uniform = len(set(d["prior"])) == 1
        prior_text = (
            f"The {d['m']} policies and the prior q0"
            + (" (uniform)" if uniform else "")
            + " were fixed before the real environments were seen: no real environment was "
            "used to train, select or weight them. The posterior may depend on the data (the "
            "bound holds for every posterior simultaneously)."
        )
    if not prior_evidence:
        prior_evidence = [
            ("record", "no provenance of the prior is recorded: this rests on the certifier's word")
        ]
    prior = {
        "title": "The prior was fixed before the real data was seen",
        "text": prior_text,
        "evidence": prior_evidence,
    }
    bounded = {
        "title": "Costs are bounded in [0, 1]",
        "text": "Every cost lies in [0, 1] (checked when the cost matrix was read)"
        + (
            "; the costs are 0/1 (failure/success), so B also bounds the failure probability."
            if d["costs_binary"]
            else "."
        ),
        "evidence": [],
    }
    out = [iid, prior, bounded]
    families = d["diagnostics"].get("families") or {}
    for text in families.get("assumptions", []):
        out.append({"title": "The cost grid was inferred from the data", "text": text,
                    "evidence": []})  # fmt: skip
    if families.get("cost_grid_source") == "declared":
        grid = ", ".join(format_number(v, 6) for v in families["cost_grid"])
        out.append({"title": "Costs lie on the declared cost grid",
                    "text": f"Every cost takes one of the values {{{grid}}}, declared before the "
                    "data (every observed cost was checked to lie on it).",
                    "evidence": []})  # fmt: skip
    if len(d["delta_split"]) > 1:
        shares = ", ".join(f"{k} {format_number(v, 6)}" for k, v in d["delta_split"].items())
        out.append(
            {
                "title": "δ is split by a union bound",
                "text": f"The guarantee holds at total confidence 1 − δ with δ shared as {shares}.",
                "evidence": [],
            }
        )
    return out


def _diagnostics(d: Mapping[str, Any]) -> dict[str, Any]:
    diag = d["diagnostics"]
    labels = {
        "effective_policies": "Effective number of policies of the posterior (1/Σq²)",
        "effective_prior_policies": "Effective number of policies of the prior (1/Σq0²)",
        "distinct_rows": "Policies that behave differently (distinct rows of C)",
        "identical_env_fraction": "Environments on which every policy has the same cost",
        "n_samples": "Samples behind the estimate of Ĉ",
    }
    rows = [
        {"label": label, "value": num(diag[key], f"diagnostics.{key}")}
        for key, label in labels.items()
        if key in diag and isinstance(diag[key], (int, float))
    ]
    warnings = list(diag["warnings"])
    if d["vacuous"] and not any("vacuous" in w for w in warnings):
        warnings.append("the bound is vacuous (B ≥ 1): it guarantees nothing")
    if d["validation"] and not d["validation"]["consistent"]:
        warnings.append("the held-out evidence is inconsistent with the bound (see Validation)")
    if d["provenance"].get("prior_frozen_before_real_envs") is False:
        warnings.append(
            "the provenance records that the prior was frozen AFTER the real environments were "
            "sampled: assumption 2 is not supported and the guarantee may not hold"
        )
    return {"rows": rows, "warnings": warnings}


def _reproducibility(d: Mapping[str, Any]) -> dict[str, Any]:
    env, prov, solver = d["environment"], d["provenance"], d["solver"]
    rows = [("created", d["created"])]
    if "command" in prov:
        rows.append(("command line", str(prov["command"])))
    for key, label in (
        ("python", "Python"),
        ("implementation", "implementation"),
        ("platform", "platform"),
        ("machine", "machine"),
        ("git_commit", "git commit of pac-certify"),
    ):
        if key in env:
            rows.append((label, "unknown" if env[key] is None else str(env[key])))
    solver_text = f"{solver['name']}, status {solver['status']}, {solver['iterations']} iterations"
    for key in ("optimality_gap", "temperature"):
        if solver.get(key) is not None:
            solver_text += f", {key.replace('_', ' ')} {_scalar_text(solver[key])}"
    rows.append(("solver", solver_text))
    packages = [
        (name, "not installed" if version is None else str(version))
        for name, version in (env.get("packages") or {}).items()
    ]
    inputs = []
    for key, entry in d["inputs"].items():
        entry = entry if isinstance(entry, Mapping) else {"value": entry}
        inputs.append(
            {
                "name": key,
                "path": entry.get("path", "(in memory: no file)"),
                "sha256": entry.get("sha256", "—"),
                "content_sha256": entry.get("content_sha256", "—"),
            }
        )
    seeds = {k: v for k, v in prov.items() if "seed" in k.lower()}
    config = prov.get("config")
    other = [
        (k, _scalar_text(v))
        for k, v in prov.items()
        if k != "command" and k != "config" and k not in seeds
    ]
    from_files = isinstance(d["inputs"]["costs"], Mapping) and "path" in d["inputs"]["costs"]
    return {
        "verify_command": "pac-certify verify certificate.json"
        if from_files
        else "pac-certify verify --numbers-only certificate.json",
        "from_files": from_files,
        "rows": rows,
        "packages": packages,
        "inputs": inputs,
        "settings": _json(d["settings"]),
        "seeds": _json(seeds) if seeds else None,
        "config": None if config is None else _json(config),
        "provenance": other,
    }


def _sweep(d: Mapping[str, Any]) -> dict[str, Any] | None:
    info = d["comparisons"].get("sweep")
    if not info or not info.get("rows"):
        return None
    indexed = list(enumerate(info["rows"]))
    indexed.sort(key=lambda t: (sort_key(t[1]["value"]), t[1]["n_envs"]))
    base = "comparisons.sweep.rows"

    def cell(i: int, row: Mapping[str, Any], key: str, rounding: str) -> Num | None:
        return None if row.get(key) is None else num(row[key], f"{base}[{i}].{key}", rounding)

    rows = [
        {
            "value": _scalar_text(row.get("generator", "—"))
            if row["value"] is None
            else _scalar_text(row["value"]),
            "n_envs": num(row["n_envs"], f"{base}[{i}].n_envs"),
            "bound": cell(i, row, "bound", "up"),
            "held_out_cost": cell(i, row, "held_out_cost", "nearest"),
            "baseline_bound": cell(i, row, "baseline_bound", "up"),
            "baseline_held_out_cost": cell(i, row, "baseline_held_out_cost", "nearest"),
        }
        for i, row in indexed
    ]
    return {
        "parameter": info["parameter"] or "generator setting",
        "rows": rows,
        "note": info.get("note"),
    }


def _baselines_by_n(d: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The data-splitting baseline at every N (pipeline runs: ``comparisons.baseline_by_n``)."""
    rows = []
    for i, b in enumerate(d["comparisons"].get("baseline_by_n") or []):
        p = f"comparisons.baseline_by_n[{i}]"

        def cell(key: str, rounding: str = "nearest", b=b, p=p) -> Num | None:
            return None if b.get(key) is None else num(b[key], f"{p}.{key}", rounding)

        rows.append(
            {
                "n_envs": cell("n_envs_total") or cell("n_envs"),
                "n_envs_prior": cell("n_envs_prior"),
                "n_envs_bound": cell("n_envs_bound"),
                "bound": cell("bound", "up"),
                "emp_cost": cell("emp_cost"),
                "held_out_cost": cell("held_out_cost"),
            }
        )
    return rows


def _initial_policy(d: Mapping[str, Any]) -> dict[str, Any] | None:
    """The untrained initial policy's costs (pipeline runs: ``comparisons.initial_policy``)."""
    init = d["comparisons"].get("initial_policy")
    if not isinstance(init, Mapping) or not any(v is not None for v in init.values()):
        return None
    p = "comparisons.initial_policy"
    return {
        key: None if init.get(key) is None else num(init[key], f"{p}.{key}")
        for key in ("held_out_cost", "real_cost")
    }


def _data_splitting(d: Mapping[str, Any]) -> dict[str, Any] | None:
    base = d["comparisons"].get("data_splitting")
    if not base:
        return None
    p = "comparisons.data_splitting"
    return {
        "name": base["name"],
        "bound": num(base["bound"], f"{p}.bound", "up"),
        "emp_cost": None
        if base.get("emp_cost") is None
        else num(base["emp_cost"], f"{p}.emp_cost"),
        "kl": None if base.get("kl") is None else num(base["kl"], f"{p}.kl"),
        "n_envs_total": num(base["n_envs_total"], f"{p}.n_envs_total"),
        "n_envs_prior": num(base["n_envs_prior"], f"{p}.n_envs_prior"),
        "n_envs_bound": num(base["n_envs_bound"], f"{p}.n_envs_bound"),
        "delta": num(base["delta"], f"{p}.delta", digits=6),
        "held_out_cost": None
        if base.get("held_out_cost") is None
        else num(base["held_out_cost"], f"{p}.held_out_cost"),
        "bound_here": num(d["bound"], "bound", "up"),
        "emp_cost_here": num(d["emp_cost"], "emp_cost"),
        "kl_here": num(d["kl"], "kl"),
        "held_out_here": num(d["validation"]["emp_cost"], "validation.emp_cost")
        if d["validation"]
        else None,
    }


def build_context(certificate: Certificate | Mapping[str, Any]) -> dict[str, Any]:
    """Everything the templates show, in document order (see module docstring)."""
    d = certificate_data(certificate)
    return {
        "title": "Generalization certificate",
        "guarantee": d["guarantee"],
        "headline": _headline(d),
        "deployment": _deployment(d),
        "numbers": _numbers(d),
        "bounds_table": _bounds_table(d),
        "top_policies": _top_policies(d),
        "plots": [
            {"key": key, "title": PLOTS[key][0], "caption": PLOTS[key][1]}
            for key in available_plots(d)
        ],
        "sweep": _sweep(d),
        "data_splitting": _data_splitting(d),
        "baselines_by_n": _baselines_by_n(d),
        "initial_policy": _initial_policy(d),
        "figures": [
            {"title": f["title"], "caption": f.get("caption", ""), "path": f["path"]}
            for f in d["comparisons"].get("figures", [])
        ],
        "validation": _validation(d),
        "assumptions": _assumptions(d),
        "diagnostics": _diagnostics(d),
        "reproducibility": _reproducibility(d),
        "created": d["created"],
        "schema_version": d["schema_version"],
    }
