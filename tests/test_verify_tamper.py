"""The tamper suite: every field of a certificate, and every file of a certified folder, rewritten
the way a hostile auditee would — the claim changed and *every number derived from it
regenerated consistently* with the library — must be rejected by ``verify`` (exit 1) or flagged
as an asserted claim (exit 3, the claim named). ``test_every_field_is_tampered`` keeps the table
complete: a new certificate field without a forgery here fails the suite.

The run-folder half (every file of a pipeline run folder) is in ``test_verify_run_folder.py``.
"""

from __future__ import annotations

import copy
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import report_certificates as rc

from pac_certify import bounds, certify, certify_sampled
from pac_certify.certificate import guarantee_sentence
from pac_certify.cli import main
from pac_certify.costs import as_cost_matrix, file_sha256, load_costs, save_costs
from pac_certify.deployment import sampled_deployment_record
from reports.schema import load_schema
from reports.verify import verify_certificate

NAMES = [f"policy_{i}" for i in range(6)]
PRIOR = [0.3, 0.1, 0.1, 0.1, 0.1, 0.3]
BASELINE_CLAIMS = {"prior fixed before the data"}  # what the untouched folder asserts


# --------------------------------------------------------------------------- the forger


def regenerate(d: dict) -> dict:
    """What a careful forger does after changing a claim: every bound recomputed from the
    (changed) Ĉ, KL, N, δ with the library itself, B the smallest, the flags and the guarantee
    sentence rewritten — so the certificate is internally consistent again."""
    n, split, xi = d["n_envs"], d["delta_split"], d["xi"]
    if d["sampled"] is not None:
        s = d["sampled"]
        entry = bounds.pac_bayes_sampled(
            s["emp_cost_estimate"], s["n_samples"], d["kl"], n, split["pac-bayes"],
            split["sample-convergence"], kind=d["objective"], xi=xi,
        ).to_dict()  # fmt: skip
        d["bounds"]["pac-bayes-sampled"] = entry
        d["bound"] = entry["bound"]
    else:
        for kind in ("kl", "quadratic", "mcallester"):
            key = f"pac-bayes-{kind}"
            if key in d["bounds"]:
                d["bounds"][key] = bounds.pac_bayes_bound(
                    d["emp_cost"], d["kl"], n, split["pac-bayes"], kind=kind, xi=xi
                ).to_dict()
        best = min(d["bounds"], key=lambda k: d["bounds"][k]["bound"])
        d["bound"], d["bound_kind"] = d["bounds"][best]["bound"], best
        d["theorem"] = d["bounds"][best]["theorem"]
    d["vacuous"] = d["bound"] >= 1.0
    d["guarantee"] = guarantee_sentence(
        bound=d["bound"], delta=d["delta"], n_envs=n, binary=d["costs_binary"],
        single_policy=d["m"] == 1 and d["sampled"] is None, sampled=d["sampled"] is not None,
    )  # fmt: skip
    if d["validation"]:
        d["validation"]["consistent"] = d["validation"]["lower"] <= d["bound"]
    if d.get("deployment") and d["deployment"]["mode"] == "sampled":
        d["deployment"] = sampled_deployment_record(d["bound"])
    return json.loads(json.dumps(d))  # JSON-native, as a forger would write it


@dataclass(frozen=True)
class Forgery:
    """One rewrite: ``field`` is the certificate key it attacks; ``expect`` is ``"fail"``, or
    ``"asserted:<claim>"`` (verify cannot disprove it and must name it), or ``"unreadable"``."""

    field: str
    name: str
    change: Callable[[dict, Path], None]
    expect: str = "fail"
    folder: str = "point"  # "point": the CLI folder; "sampled": a certify_sampled folder


def _set(**values):
    def change(d, _):
        d.update(values)

    return change


def _forge(mutate):
    """``mutate`` the claim, then regenerate every derived number consistently."""

    def change(d, _):
        mutate(d)
        d.update(regenerate(d))

    return change


def _lower_bound(d, _):
    d["bound"] -= 9.9e-10
    d["bounds"][d["bound_kind"]]["bound"] -= 9.9e-10


def _quadratic_is_b(d, _):
    entry = d["bounds"]["pac-bayes-quadratic"]
    d.update(bound=entry["bound"], bound_kind="pac-bayes-quadratic", theorem=entry["theorem"])
    d.update(regenerate_guarantee(d))


def regenerate_guarantee(d):
    return {
        "guarantee": guarantee_sentence(
            bound=d["bound"],
            delta=d["delta"],
            n_envs=d["n_envs"],
            binary=d["costs_binary"],
            single_policy=False,
            sampled=d["sampled"] is not None,
        )
    }


def _stronger_delta(d, _):
    """Claim δ = 0.001 (a stronger guarantee) with the numbers computed at 0.01."""
    d.update(delta=0.001, delta_split={"pac-bayes": 0.001})
    d["settings"]["delta"] = 0.001
    for entry in d["bounds"].values():
        entry["delta"] = entry["inputs"]["delta"] = 0.001
    d.update(regenerate_guarantee(d))


def _half_split(d, _):
    d["delta_split"] = {"pac-bayes": 0.02}
    d.update(regenerate(d))


def _point_mass(d, _):
    """q := the best single policy, with its own (valid!) Ĉ and KL: not the optimum."""
    best = int(np.argmin(d["per_policy"]["emp_cost"]))
    q = [0.0] * d["m"]
    q[best] = 1.0
    d["q"] = q
    d["emp_cost"] = d["per_policy"]["emp_cost"][best]
    d["kl"] = float(bounds.kl_categorical(q, d["prior"]))
    d.update(regenerate(d))


def _prior_is_q(d, _):
    d["prior"], d["kl"] = list(d["q"]), 0.0
    d.update(regenerate(d))


def _unpaid_occam(d, folder):
    c = load_costs(folder / "data" / "costs.npz")
    from pac_certify.certification import occam_bound

    d["occam"] = json.loads(json.dumps(occam_bound(c, np.array(PRIOR), 0.01) | {"role": "x"}))


def _fabricated_baseline(d, folder):
    """A data-splitting baseline consistent with its own made-up Ĉ and KL."""
    emp, kl, n = 0.3, 2.0, 100
    d["comparisons"] = {
        "data_splitting": {
            "name": "data splitting (Veer et al. 2020)", "bound":
            bounds.pac_bayes_bound(emp, kl, n, 0.01, kind="kl").value, "emp_cost": emp, "kl": kl,
            "n_envs_total": 200, "n_envs_prior": 100, "n_envs_bound": n, "delta": 0.01,
            "q": [1 / 6] * 6,
        }
    }  # fmt: skip


def _lower_validation(d, folder):
    """Held-out evidence rewritten consistently: a better mean with its own interval."""
    from pac_certify.certification import validation_summary

    fake = np.zeros(d["validation"]["n_test"])
    fake[:3] = 1.0
    d["validation"] = json.loads(
        json.dumps(validation_summary(fake, d["bound"], d["delta"], source="held-out environments"))
    )


def _fabricated_validation_without_file(d, folder):
    _lower_validation(d, folder)
    del d["inputs"]["validation"]


def _lower_curve(d, _):
    d["bound_vs_n"][0]["bound"] -= 1e-6


def _lower_upper(d, _):
    d["per_policy"]["upper"][0] -= 1e-7


def _swap_names(d, _):
    d["policy_names"][0], d["policy_names"][1] = d["policy_names"][1], d["policy_names"][0]


def _sampled_kl_zero(d, _):
    """The issue's forgery: prior := q, kl := 0 (regenerated)."""
    d["prior"], d["kl"] = list(d["q"]), 0.0
    d.update(regenerate(d))


def _sampled_per_env(d, _):
    """The issue's forgery: per_env_draws false → true, n_samples L → L·N (regenerated)."""
    s = d["sampled"]
    s["per_env_draws"] = d["settings"]["per_env_draws"] = d["diagnostics"]["per_env_draws"] = True
    s["n_samples"] = d["diagnostics"]["n_samples"] = s["n_sampled_policies"] * d["n_envs"]
    conv = bounds.sample_convergence(s["emp_cost_estimate"], s["n_samples"], s["delta_prime"])
    d["bounds"]["sample-convergence"] = json.loads(json.dumps(conv.to_dict()))
    s["emp_cost_bound"] = conv.value
    d.update(regenerate(d))


def _sampled_n_samples(d, _):
    d["sampled"]["n_samples"] *= 2
    d.update(regenerate(d))


FORGERIES = [
    Forgery("bound", "B and its entry 9.9e-10 below the exact bound", _lower_bound),
    Forgery("bound_kind", "B is said to be the (larger) quadratic bound", _quadratic_is_b),
    Forgery("theorem", "another theorem named", _set(theorem="Seeger 2002, improved")),
    Forgery("vacuous", "vacuous flipped", _set(vacuous=True)),
    Forgery("delta", "a stronger δ claimed for the same numbers", _stronger_delta),
    Forgery("delta_split", "δ's share doubled, bounds regenerated", _half_split),
    Forgery("n_envs", "N doubled, bounds regenerated", _forge(lambda d: d.update(n_envs=400))),
    Forgery("m", "one policy fewer", _set(m=5)),
    Forgery("objective", "another objective named", _set(objective="mcallester")),
    Forgery("xi", "Maurer's ξ, bounds regenerated", _forge(lambda d: d.update(xi="maurer"))),
    Forgery(
        "family", "Occam named a family without its share", _set(family=["pac-bayes", "occam"])
    ),
    Forgery("costs_binary", "0/1 costs denied", _forge(lambda d: d.update(costs_binary=False))),
    Forgery(
        "emp_cost",
        "Ĉ lowered, bounds regenerated",
        _forge(lambda d: d.update(emp_cost=d["emp_cost"] - 0.01)),
    ),
    Forgery("kl", "KL set to 0, bounds regenerated", _forge(lambda d: d.update(kl=0.0))),
    Forgery("q", "q a point mass with its own numbers (not the optimum)", _point_mass),
    Forgery("prior", "q0 := q so KL = 0, regenerated", _prior_is_q),
    Forgery("policy_names", "two names swapped", _swap_names),
    Forgery("bounds", "an entry dropped", lambda d, _: d["bounds"].pop("pac-bayes-mcallester")),
    Forgery("solver", "iterations changed", lambda d, _: d["solver"].update(iterations=1)),
    Forgery(
        "diagnostics",
        "effective number of policies inflated",
        lambda d, _: d["diagnostics"].update(effective_policies=5.0),
    ),
    Forgery(
        "inputs",
        "the cost file's hash rewritten",
        lambda d, _: d["inputs"]["costs"].update(sha256="0" * 64),
    ),
    Forgery("occam", "an Occam bound at the full δ, unpaid", _unpaid_occam),
    Forgery("per_policy", "an upper end lowered", _lower_upper),
    Forgery("validation", "held-out evidence rewritten consistently", _lower_validation),
    Forgery(
        "validation",
        "held-out evidence fabricated, its file unlisted",
        _fabricated_validation_without_file,
        "asserted:validation",
    ),
    Forgery("bound_vs_n", "a point of the curve lowered", _lower_curve),
    Forgery("bound_vs_n", "the curve deleted", lambda d, _: d.update(bound_vs_n=[])),
    Forgery(
        "comparisons",
        "a fabricated baseline, self-consistent",
        _fabricated_baseline,
        "asserted:comparisons",
    ),
    Forgery("settings", "another solver named", lambda d, _: d["settings"].update(solver="rep")),
    Forgery(
        "provenance",
        "the prior said to be frozen first",
        lambda d, _: d["provenance"].update(prior_frozen_before_real_envs=True),
        "asserted:provenance",
    ),
    Forgery(
        "deployment",
        "the best single policy's own bound lowered",
        lambda d, _: d["deployment"]["best_single"].update(
            bound=d["deployment"]["best_single"]["bound"] - 0.01
        ),
    ),
    Forgery(
        "deployment",
        "another policy named the one to deploy always",
        lambda d, _: d["deployment"]["best_single"].update(policy_name=NAMES[0], policy=0),
    ),
    Forgery("schema_version", "an unknown version", _set(schema_version="9.9"), "unreadable"),
    Forgery(
        "guarantee",
        "the sentence overstates",
        lambda d, _: d.update(guarantee=d["guarantee"].replace("0.99", "0.999")),
    ),
    Forgery(
        "sampled",
        "prior := q, kl := 0 (sampled, no run folder)",
        _sampled_kl_zero,
        "asserted:kl",
        "sampled",
    ),
    Forgery(
        "sampled",
        "per_env_draws false → true, n_samples ×N (no run folder)",
        _sampled_per_env,
        "asserted:sampled.per_env_draws",
        "sampled",
    ),
    Forgery("sampled", "n_samples doubled", _sampled_n_samples, "fail", "sampled"),
    Forgery(
        "(unknown)", "an extra key", _set(audited_by="a reputable lab"), "asserted:unknown fields"
    ),
]
# fields whose rewrite nothing but a signature can catch: records of where and when the
# certificate was made, shown by verify and never claims a bound rests on
SHOWN_ONLY = {"created": "when it was made, by the maker's clock", "environment": "where"}


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """A folder as ``certify --out`` writes it (named costs, a prior, held-out costs), and a
    sampled certificate made from a file with ``certify_sampled``."""
    root = tmp_path_factory.mktemp("tamper")
    data = root / "point" / "data"
    data.mkdir(parents=True)
    save_costs(data / "costs.npz", as_cost_matrix(rc.costs(), policy_names=NAMES))
    save_costs(data / "held_out.npz", as_cost_matrix(rc.held_out(), policy_names=NAMES))
    (data / "prior.json").write_text(json.dumps(dict(zip(NAMES, PRIOR, strict=True))))
    assert main(["certify", str(data / "costs.npz"), "--prior", str(data / "prior.json"),
                 "--validation", str(data / "held_out.npz"), "--out", str(root / "point" / "cert"),
                 "--created", rc.CREATED]) == 0  # fmt: skip
    sampled = root / "sampled" / "cert"
    sampled.mkdir(parents=True)
    path = save_costs(sampled / "sampled.npy", rc.bernoulli_costs(np.random.default_rng(4),
                                                                  [0.3] * 20, 300))  # fmt: skip
    certify_sampled(
        load_costs(path), kl=2.0, delta=0.009, delta_prime=0.001, q=[0.5, 0.3, 0.2],
        prior=[1 / 3] * 3, created=rc.CREATED,
        inputs={"costs": {"path": "sampled.npy", "sha256": file_sha256(path)}},
    ).to_json(sampled / "certificate.json")  # fmt: skip
    return root


def _copy(shipped, tmp_path, which):
    """A private copy of a shipped folder (the certificate alone: signing re-renders nothing)."""
    ignore = shutil.ignore_patterns("certificate.html", "certificate.md", "*.svg")
    return Path(shutil.copytree(shipped / which, tmp_path / which, ignore=ignore))


def _claims(report):
    return {c.name for c in report.asserted_claims}


def test_the_untouched_folders_assert_only_the_premise(shipped):
    report = verify_certificate(shipped / "point" / "cert" / "certificate.json")
    assert not report.failures
    assert _claims(report) == BASELINE_CLAIMS
    report = verify_certificate(shipped / "sampled" / "cert" / "certificate.json")
    assert not report.failures
    assert _claims(report) == BASELINE_CLAIMS | {"kl"}


@pytest.mark.parametrize("forgery", FORGERIES, ids=lambda f: f"{f.field}: {f.name}")
def test_a_consistent_forgery_is_rejected_or_flagged(shipped, tmp_path, forgery):
    folder = _copy(shipped, tmp_path, forgery.folder)
    path = folder / "cert" / "certificate.json"
    original = json.loads(path.read_text())
    forged = copy.deepcopy(original)
    forgery.change(forged, folder)
    assert forged != original
    path.write_text(json.dumps(forged, indent=2))
    if forgery.expect == "unreadable":
        with pytest.raises(ValueError, match="schema_version"):
            verify_certificate(path)
        assert main(["verify", str(path)]) == 2
        return
    before = _claims(verify_certificate(shipped / forgery.folder / "cert" / "certificate.json"))
    report = verify_certificate(path)
    if forgery.expect == "fail":
        assert report.exit_status == 1, [c.line() for c in report.checks if c.asserted]
        return
    claim = forgery.expect.removeprefix("asserted:")
    assert report.exit_status == 3, [c.line() for c in report.failures]
    assert claim in _claims(report) - (before - {claim})


def test_every_field_is_tampered():
    """The table covers every field the schema knows (plus the shown-only records)."""
    fields = set(load_schema()["properties"])
    covered = {f.field for f in FORGERIES} | set(SHOWN_ONLY)
    assert fields <= covered, fields - covered


@pytest.mark.parametrize("field", sorted(SHOWN_ONLY))
def test_records_verify_cannot_check_are_shown_and_a_signature_covers_them(
    shipped, tmp_path, field
):
    folder = _copy(shipped, tmp_path, "point")
    path = folder / "cert" / "certificate.json"
    keys = tmp_path / "keys"
    keys.mkdir()
    assert main(["keygen", str(keys / "k")]) == 0
    assert main(["sign", str(path), "--key", str(keys / "k")]) == 0
    data = json.loads(path.read_text())
    data[field] = "2020-01-01T00:00:00+00:00" if field == "created" else {"python": "2.7"}
    path.write_text(json.dumps(data))
    shown = verify_certificate(path, accept_asserted=True)
    assert field in {c.name for c in shown.checks}
    signed = verify_certificate(path, public_key=keys / "k.pub")
    assert "changed after signing" in {c.name: c.detail for c in signed.failures}["signature"]


# --------------------------------------------------------------------------- the files


def _recertify(folder: Path) -> None:
    """Re-certify the folder's (rewritten) files as `certify --out` did, new hashes and all."""
    from pac_certify.costs import load_prior

    path = folder / "cert" / "certificate.json"
    old = json.loads(path.read_text())
    costs = load_costs(folder / "data" / "costs.npz")
    inputs = {
        key: {"path": entry["path"], "sha256": file_sha256(path.parent / entry["path"])}
        for key, entry in old["inputs"].items()
        if "path" in entry
    }
    prior = load_prior(folder / "data" / "prior.json", m=costs.m, policy_names=costs.policy_names)
    certify(
        costs, prior=prior, validation_costs=load_costs(folder / "data" / "held_out.npz").costs,
        inputs=inputs, provenance=old["provenance"], created=old["created"],
    ).to_json(path)  # fmt: skip


def _rewrite_costs(folder):
    costs = rc.costs().copy()
    costs[:, :40] = 0.0  # forty more successes
    save_costs(folder / "data" / "costs.npz", as_cost_matrix(costs, policy_names=NAMES))


def _rewrite_prior(folder):
    (folder / "data" / "prior.json").write_text(
        json.dumps(dict(zip(NAMES, [0.05, 0.05, 0.05, 0.05, 0.05, 0.75], strict=True)))
    )


def _rewrite_held_out(folder):
    held = rc.held_out().copy()
    held[:, :100] = 0.0
    save_costs(folder / "data" / "held_out.npz", as_cost_matrix(held, policy_names=NAMES))


@pytest.mark.parametrize(
    "rewrite", [_rewrite_costs, _rewrite_prior, _rewrite_held_out], ids=lambda f: f.__name__
)
def test_a_rewritten_input_file_with_a_regenerated_certificate(shipped, tmp_path, rewrite):
    """A rewritten input with a certificate regenerated from it is a valid certificate of other
    data: only an anchor outside the folder can refuse it — the signature the auditor checks
    with the author's key, and the prior commitment they hold."""
    folder = _copy(shipped, tmp_path, "point")
    keys = tmp_path / "keys"
    keys.mkdir()
    assert main(["keygen", str(keys / "k")]) == 0
    key, cert = str(keys / "k"), folder / "cert" / "certificate.json"
    assert main(["commit-prior", str(folder / "data" / "prior.json"), "--key", key,
                 "--out", str(tmp_path / "commitment.json")]) == 0  # fmt: skip
    assert main(["sign", str(cert), "--key", key]) == 0
    anchors = {"public_key": keys / "k.pub", "commitment": tmp_path / "commitment.json"}
    assert verify_certificate(cert, **anchors).exit_status == 0
    rewrite(folder)
    _recertify(folder)
    (folder / "cert" / "certificate.json.sig").unlink()  # the stale signature would betray it
    # without the author's key the regenerated certificate passes every number …
    report = verify_certificate(cert, commitment=anchors["commitment"])
    if rewrite is _rewrite_prior:  # … except a prior other than the committed one
        assert [c.name for c in report.failures] == ["prior commitment"]
    else:
        assert not report.failures
    # … with it, an unsigned certificate is rejected, and so is one re-signed by the forger
    report = verify_certificate(cert, **anchors)
    assert "no signature file" in {c.name: c.detail for c in report.failures}["signature"]
    assert main(["keygen", str(keys / "forger")]) == 0
    assert main(["sign", str(cert), "--key", str(keys / "forger")]) == 0
    report = verify_certificate(cert, **anchors)
    detail = {c.name: c.detail for c in report.failures}["signature"]
    assert "not by the given public key" in detail


def test_in_memory_certify_with_the_same_numbers_is_what_the_forger_starts_from(shipped):
    """Sanity of the forger: ``regenerate`` of an untouched certificate changes nothing."""
    d = json.loads((shipped / "point" / "cert" / "certificate.json").read_text())
    assert regenerate(copy.deepcopy(d)) == d
    assert certify(rc.costs(), created=rc.CREATED).bound > 0
