"""Ed25519 signatures of certificates and pre-registered prior commitments.

Needs the ``sign`` extra (``pip install 'pac-certify[sign]'``: the ``cryptography`` package).

**What is signed** is always a small JSON *statement*, serialised canonically:
``json.dumps(statement, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
allow_nan=False)`` encoded as UTF-8 (so: keys sorted by code point, no whitespace, non-ASCII as
``\\uXXXX`` escapes, numbers as Python's shortest round-trip ``repr``; ``canonical_bytes``).
A signed file (``SignedStatement.to_dict``) is the JSON object::

    {"statement": {...},
     "signature": {"algorithm": "Ed25519", "public_key": "<base64 of the 32 raw key bytes>",
                   "key_id": "<SHA-256 of the raw public key, hex>", "value": "<base64 of the
                   64-byte signature of canonical_bytes(statement)>"}}

Two statements:

- ``certificate_statement(certificate)``: ``{"kind": "pac-certify certificate", "version": 1,
  "certificate_sha256": SHA-256 of canonical_bytes(the certificate dict), "inputs": {name:
  {"sha256", "content_sha256"}}, "bound", "delta", "n_envs"}`` — the canonical JSON covers every
  field of the certificate, and the input files' hashes are repeated so the signed file says
  on its own which data the signer vouches for. ``pac-certify sign`` writes it next to the
  certificate as ``certificate.json.sig``.
- ``prior_commitment(policies, prior)``: ``{"kind": "pac-certify prior commitment", "version":
  1, "m", "policies": [identity of policy i], "policies_sha256", "prior": q0,
  "prior_content_sha256", "created"}`` — what an auditor holds *before* the real data are
  collected, so that the prior the certificate uses can be checked against it afterwards.
  A policy's identity is a string: its name (the cost matrix's row label) for a prior file, or
  ``"sha256:<hash>"`` of the frozen prior policy's parameters for a pipeline run folder
  (``policy_identity``).

Keys are PEM files: the private key PKCS#8 (unencrypted, written with mode 0600), the public
key SubjectPublicKeyInfo (``generate_key``).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "CERTIFICATE_STATEMENT",
    "COMMITMENT_STATEMENT",
    "SignedStatement",
    "canonical_bytes",
    "certificate_statement",
    "generate_key",
    "key_id",
    "load_private_key",
    "load_public_key",
    "load_signed",
    "policy_identity",
    "prior_commitment",
    "sign_statement",
    "verify_signed",
]

CERTIFICATE_STATEMENT = "pac-certify certificate"
COMMITMENT_STATEMENT = "pac-certify prior commitment"
ALGORITHM = "Ed25519"


def _crypto() -> Any:
    try:
        from cryptography.hazmat.primitives import serialization
        from cryptography.hazmat.primitives.asymmetric import ed25519
    except ImportError as exc:
        raise ImportError(
            "signing needs the 'sign' extra (the cryptography package): "
            "pip install 'pac-certify[sign]'"
        ) from exc
    return serialization, ed25519


def canonical_bytes(obj: Any) -> bytes:
    """The canonical JSON of ``obj`` (see module docstring): what is hashed and signed."""
    try:
        text = json.dumps(
            obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
        )
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"cannot serialise for signing: {exc}") from exc
    return text.encode("utf-8")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# --------------------------------------------------------------------------- keys


def generate_key(path: str | Path) -> tuple[Path, Path]:
    """Write a new Ed25519 key pair: the private key to ``path`` (mode 0600, refused if it
    exists) and the public key to ``path + ".pub"``. Returns both paths."""
    serialization, ed25519 = _crypto()
    private_path = Path(path)
    public_path = private_path.with_name(private_path.name + ".pub")
    for target in (private_path, public_path):
        if target.exists():
            raise InvalidInputError(f"key file {str(target)!r} exists; refusing to overwrite it")
    key = ed25519.Ed25519PrivateKey.generate()
    private_pem = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    public_pem = key.public_key().public_bytes(
        serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
    )
    private_path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(private_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(private_pem)
    public_path.write_bytes(public_pem)
    return private_path, public_path


def _read(path: str | Path, what: str) -> bytes:
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(f"{what} file {str(p)!r} does not exist")
    return p.read_bytes()


def load_private_key(path: str | Path) -> Any:
    """An Ed25519 private key from a PEM (PKCS#8) file."""
    serialization, ed25519 = _crypto()
    try:
        key = serialization.load_pem_private_key(_read(path, "private key"), password=None)
    except (ValueError, TypeError) as exc:
        raise InvalidInputError(f"{path}: not an unencrypted PEM private key ({exc})") from exc
    if not isinstance(key, ed25519.Ed25519PrivateKey):
        raise InvalidInputError(f"{path}: not an Ed25519 key")
    return key


def load_public_key(path: str | Path) -> Any:
    """An Ed25519 public key from a PEM file (a private key file gives its public key)."""
    serialization, ed25519 = _crypto()
    raw = _read(path, "public key")
    try:
        key = serialization.load_pem_public_key(raw)
    except (ValueError, TypeError):
        key = load_private_key(path).public_key()
    if not isinstance(key, ed25519.Ed25519PublicKey):
        raise InvalidInputError(f"{path}: not an Ed25519 key")
    return key


def _raw_public(key: Any) -> bytes:
    serialization, _ = _crypto()
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def key_id(public_key: Any) -> str:
    """SHA-256 (hex) of the 32 raw bytes of an Ed25519 public key: its fingerprint."""
    return _sha256(_raw_public(public_key))


# --------------------------------------------------------------------------- statements


def certificate_statement(certificate: Mapping[str, Any]) -> dict[str, Any]:
    """The statement a certificate signature covers (see module docstring)."""
    inputs = {
        name: {k: entry[k] for k in ("sha256", "content_sha256") if k in entry}
        for name, entry in certificate.get("inputs", {}).items()
        if isinstance(entry, Mapping)
    }
    return {
        "kind": CERTIFICATE_STATEMENT,
        "version": 1,
        "certificate_sha256": _sha256(canonical_bytes(dict(certificate))),
        "inputs": inputs,
        "bound": certificate.get("bound"),
        "delta": certificate.get("delta"),
        "n_envs": certificate.get("n_envs"),
    }


def policy_identity(params: Mapping[str, np.ndarray]) -> str:
    """``"sha256:<hash>"`` of one frozen prior policy's parameter arrays (name → array): the
    SHA-256 of the canonical JSON of {name: [shape, dtype, SHA-256 of the C-order bytes]}."""
    parts = {}
    for name, value in params.items():
        arr = np.ascontiguousarray(value)
        parts[name] = [list(arr.shape), arr.dtype.str, _sha256(arr.tobytes())]
    return "sha256:" + _sha256(canonical_bytes(parts))


def prior_commitment(
    policies: Sequence[str], prior: Sequence[float], *, created: str, source: str = ""
) -> dict[str, Any]:
    """The statement of a commitment to the prior: the m policies' identities and q0."""
    from .costs import matrix_sha256

    names = [str(p) for p in policies]
    weights = np.asarray(prior, dtype=np.float64)
    if weights.shape != (len(names),):
        raise InvalidInputError(
            f"prior must have one weight per policy ({len(names)}), got shape {weights.shape}"
        )
    if len(set(names)) != len(names):
        raise InvalidInputError("policy identities must be distinct")
    return {
        "kind": COMMITMENT_STATEMENT,
        "version": 1,
        "m": len(names),
        "policies": names,
        "policies_sha256": _sha256(canonical_bytes(names)),
        "prior": weights.tolist(),
        "prior_content_sha256": matrix_sha256(weights),
        "created": created,
        "source": source,
    }


# --------------------------------------------------------------------------- signed files


@dataclass(frozen=True)
class SignedStatement:
    """A statement with its Ed25519 signature (the content of a ``.sig`` / commitment file)."""

    statement: Mapping[str, Any]
    public_key: str  # base64 of the raw 32 bytes
    key_id: str
    value: str  # base64 of the 64-byte signature

    def to_dict(self) -> dict[str, Any]:
        return {
            "statement": dict(self.statement),
            "signature": {
                "algorithm": ALGORITHM,
                "public_key": self.public_key,
                "key_id": self.key_id,
                "value": self.value,
            },
        }

    def write(self, path: str | Path) -> Path:
        from ._files import write_text_atomic

        text = json.dumps(self.to_dict(), indent=2, sort_keys=True, ensure_ascii=True)
        return write_text_atomic(Path(path), text + "\n")


def sign_statement(statement: Mapping[str, Any], private_key: Any) -> SignedStatement:
    """Sign ``canonical_bytes(statement)`` with an Ed25519 private key."""
    public = private_key.public_key()
    value = private_key.sign(canonical_bytes(dict(statement)))
    return SignedStatement(
        statement=dict(statement),
        public_key=base64.b64encode(_raw_public(public)).decode("ascii"),
        key_id=key_id(public),
        value=base64.b64encode(value).decode("ascii"),
    )


def load_signed(path: str | Path) -> SignedStatement:
    """Read a signed statement file (structure only; ``verify_signed`` checks the signature)."""
    raw = _read(path, "signed statement")
    try:
        data = json.loads(raw.decode("utf-8"))
        sig = data["signature"]
        if sig["algorithm"] != ALGORITHM or not isinstance(data["statement"], dict):
            raise ValueError(f"algorithm {sig['algorithm']!r}")
        return SignedStatement(
            data["statement"], str(sig["public_key"]), str(sig["key_id"]), str(sig["value"])
        )
    except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"{path}: not a pac-certify signed statement ({exc})") from exc


def verify_signed(signed: SignedStatement, public_key: Any = None) -> str | None:
    """Why ``signed`` is not a valid signature (None: it is).

    Without ``public_key`` the signature is checked against the key it names (integrity only:
    anyone can sign with their own key); with it, that key must also be the given one.
    """
    _, ed25519 = _crypto()
    from cryptography.exceptions import InvalidSignature

    try:
        raw = base64.b64decode(signed.public_key, validate=True)
        embedded = ed25519.Ed25519PublicKey.from_public_bytes(raw)
        value = base64.b64decode(signed.value, validate=True)
    except (ValueError, TypeError) as exc:
        return f"malformed key or signature ({exc})"
    if key_id(embedded) != signed.key_id:
        return "the key_id is not the fingerprint of the key it comes with"
    if public_key is not None and key_id(public_key) != signed.key_id:
        return (
            f"signed by key {signed.key_id[:16]}…, not by the given public key "
            f"{key_id(public_key)[:16]}…"
        )
    try:
        embedded.verify(value, canonical_bytes(dict(signed.statement)))
    except InvalidSignature:
        return "the signature does not match the statement (it was changed after signing)"
    return None
