"""Signatures and prior commitments: what ``verify`` checks, and what the report says of them.

- A **signature** (``pac-certify sign``) is a detached file, by default ``certificate.json.sig``
  next to the certificate, signing ``pac_certify.signing.certificate_statement``: the SHA-256 of
  the certificate's canonical JSON and its input hashes. ``verify`` checks it against the key
  it names (a bad signature fails: the certificate was changed after signing) and, with
  ``public_key``, that this key is the auditor's trusted one; without a trusted key who signed
  is only asserted.
- A **prior commitment** (``pac-certify commit-prior``) names the m policies and q0 before the
  real data are collected. ``verify --commitment`` checks its signature, then that the
  certificate's prior — the policies' identities and q0, re-derived from the evidence — is the
  one committed to. Without one, that the prior was fixed before the data is asserted (unless a
  run folder records it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pac_certify.errors import InvalidInputError

from .checks import Check, asserted

__all__ = ["SIGNATURE_SUFFIX", "commitment_checks", "describe", "signature_checks"]

SIGNATURE_SUFFIX = ".sig"


def _signing() -> Any:
    from pac_certify import signing

    return signing


def signature_checks(
    d: Mapping[str, Any],
    certificate_path: Path,
    *,
    public_key: str | Path | None = None,
    signature: str | Path | None = None,
) -> list[Check]:
    """The certificate's signature file (``signature``, default ``<certificate>.sig``)."""
    path = (
        Path(signature)
        if signature
        else certificate_path.with_name(certificate_path.name + SIGNATURE_SUFFIX)
    )
    if not path.is_file():
        if public_key is not None or signature is not None:
            return [Check("signature", False, f"no signature file {path.name} to check")]
        return []
    signing = _signing()
    try:
        signed = signing.load_signed(path)
        trusted = None if public_key is None else signing.load_public_key(public_key)
    except InvalidInputError as exc:
        return [Check("signature", False, str(exc))]
    problem = signing.verify_signed(signed, trusted)
    if problem:
        return [Check("signature", False, f"{path.name}: {problem}")]
    statement = signed.statement
    expected = signing.certificate_statement(d)
    if statement.get("kind") != signing.CERTIFICATE_STATEMENT:
        return [Check("signature", False, f"{path.name} signs a {statement.get('kind')!r}")]
    if statement.get("certificate_sha256") != expected["certificate_sha256"]:
        return [
            Check(
                "signature",
                False,
                f"{path.name} signs another certificate (canonical SHA-256 "
                f"{str(statement.get('certificate_sha256'))[:16]}…, this one "
                f"{expected['certificate_sha256'][:16]}…): changed after signing",
            )
        ]
    if statement != expected:
        return [Check("signature", False, f"{path.name}: the signed input hashes differ")]
    who = f"Ed25519 key {signed.key_id[:16]}…"
    if trusted is None:
        return [
            asserted(
                "signature",
                f"{path.name} is a valid signature of this certificate by {who}; whose key "
                "that is, nothing shows (pass --public-key with the signer's key)",
            )
        ]
    return [Check("signature", True, f"{path.name}: signed by the given key ({who})")]


def commitment_checks(
    commitment: str | Path,
    *,
    identities: Sequence[str] | None,
    prior: Sequence[float] | None,
    public_key: str | Path | None = None,
    where: str,
) -> list[Check]:
    """The certificate's prior (``identities`` and ``prior``, re-derived from ``where``)
    against a signed prior commitment the auditor holds."""
    signing = _signing()
    try:
        signed = signing.load_signed(commitment)
        trusted = None if public_key is None else signing.load_public_key(public_key)
    except InvalidInputError as exc:
        return [Check("prior commitment", False, str(exc))]
    name = Path(commitment).name
    problem = signing.verify_signed(signed, trusted)
    if problem:
        return [Check("prior commitment", False, f"{name}: {problem}")]
    s = signed.statement
    if s.get("kind") != signing.COMMITMENT_STATEMENT:
        return [Check("prior commitment", False, f"{name} is a {s.get('kind')!r}, not a prior "
                      "commitment")]  # fmt: skip
    if identities is None or prior is None:
        return [Check("prior commitment", False, f"the certificate's prior cannot be re-derived "
                      f"({where}) to compare with {name}")]  # fmt: skip
    problem = _prior_difference(s, list(identities), prior)
    if problem:
        return [Check("prior commitment", False, f"the certificate's prior ({where}) is not the "
                      f"one committed to in {name}: {problem}")]  # fmt: skip
    checks = [
        Check(
            "prior commitment",
            True,
            f"the {len(identities)} policies and q0 ({where}) are those committed to in {name} "
            f"(created {s.get('created')!r})",
        )
    ]
    who = f"Ed25519 key {signed.key_id[:16]}…"
    if trusted is None:
        checks.append(
            asserted(
                "prior commitment key",
                f"{name} is validly signed by {who}; that this is the certificate author's "
                "key is not shown (pass --public-key)",
            )
        )
    return checks


def _prior_difference(
    statement: Mapping[str, Any], identities: list[str], prior: Sequence[float]
) -> str | None:
    """How the committed (policies, q0) differ from the certificate's (None: the same prior).

    Both q0 are normalised as certify does (``check_probability_vector``) and compared to 4
    units in the last place: the same prior read through two paths, nothing a forger can use.
    """
    import numpy as np

    from pac_certify._validate import check_probability_vector

    names, weights = statement.get("policies"), statement.get("prior")
    if not isinstance(names, list) or not isinstance(weights, list) or len(names) != len(weights):
        return "the commitment lists no policies with weights"
    if len(set(names)) != len(names) or set(names) != set(identities):
        only = sorted(set(names) ^ set(identities))
        return f"{len(only)} policies are in one but not the other, e.g. {only[:2]}"
    order = [names.index(k) for k in identities]
    try:
        a = check_probability_vector(np.asarray(weights, dtype=float)[order], "committed prior")
        b = check_probability_vector(np.asarray(prior, dtype=float), "prior")
    except InvalidInputError as exc:
        return str(exc)
    differ = np.flatnonzero(~(np.abs(a - b) <= 4 * np.spacing(np.maximum(a, b))))
    if differ.size:
        i = int(differ[0])
        return f"q0 of {identities[i]!r} is {float(b[i])!r}, committed {float(a[i])!r}"
    return None


def prior_timing_claim() -> Check:
    """Without a run folder or a commitment: the prior-before-data premise is the author's word."""
    return asserted(
        "prior fixed before the data",
        "that the policies and q0 were fixed before the real environments were seen (the "
        "theorem's premise) is the author's word: no run folder records it and no prior "
        "commitment was checked (--commitment)",
    )


def describe(d: Mapping[str, Any], base_dir: Path | None) -> dict[str, Any]:
    """For the report: whether the certificate is signed and its prior pre-registered."""
    signature = None
    if base_dir is not None:
        path = Path(base_dir) / ("certificate.json" + SIGNATURE_SUFFIX)
        if path.is_file():
            signature = _describe_signature(d, path)
    commitment = d["inputs"].get("prior_commitment")
    return {
        "signature": signature
        or "none: nothing attests who made this certificate (pac-certify sign)",
        "commitment": (
            f"recorded: {commitment.get('path', '(no file)')} (SHA-256 "
            f"{str(commitment.get('sha256', '—'))[:16]}…); check the prior against your own "
            "copy with pac-certify verify --commitment"
            if isinstance(commitment, Mapping)
            else "none: that the prior was fixed before the real data rests on the "
            "provenance below (pac-certify commit-prior pre-registers it)"
        ),
    }


def _describe_signature(d: Mapping[str, Any], path: Path) -> str:
    import json

    from pac_certify.signing import CERTIFICATE_STATEMENT, canonical_bytes
    from pac_certify.store import sha256_bytes

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        statement, key = data["statement"], data["signature"]["key_id"]
    except (OSError, ValueError, KeyError, TypeError):
        return f"{path.name} is present but unreadable"
    if statement.get("kind") != CERTIFICATE_STATEMENT or statement.get(
        "certificate_sha256"
    ) != sha256_bytes(canonical_bytes(dict(d))):
        return f"{path.name} is present but signs another certificate"
    return (
        f"{path.name}: Ed25519, key {str(key)[:16]}…; check it with pac-certify verify "
        "--public-key KEY.pub"
    )
