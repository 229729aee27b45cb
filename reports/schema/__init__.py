"""The published JSON Schema of ``certificate.json`` and the upgrade path between its versions.

``certificate.schema.json`` (JSON Schema draft 2020-12) describes schema_version 1.0. When the
format changes, the new version gets its own schema file and ``UPGRADES`` gains one step that
turns a dict of the old version into the next one, so every older certificate stays readable:
``upgrade(data)`` applies the steps in turn up to ``CURRENT``. ``validate`` and
``structure_problems`` use ``jsonschema`` (in the ``report`` extra, with the rest of ``verify``).

The schema is closed: every object whose keys it lists admits no others, so a key it does not
describe is found (``structure_problems`` reports it as *unknown*, which ``verify`` lists as an
asserted claim), and every other violation as *malformed*.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from pac_certify.certificate import SCHEMA_VERSION
from pac_certify.errors import InvalidInputError

__all__ = [
    "CURRENT",
    "SCHEMA_PATH",
    "UPGRADES",
    "load_schema",
    "read_certificate",
    "structure_problems",
    "upgrade",
    "validate",
]

CURRENT = SCHEMA_VERSION
SCHEMA_PATH = Path(__file__).with_name("certificate.schema.json")

Step = Callable[[dict[str, Any]], dict[str, Any]]
# old version -> (the version it upgrades to, the function doing it). Empty while 1.0 is the only
# version ever written.
UPGRADES: Mapping[str, tuple[str, Step]] = MappingProxyType({})


def load_schema() -> dict[str, Any]:
    """The JSON Schema of the current certificate version, as a dict."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


def upgrade(
    data: Mapping[str, Any], *, steps: Mapping[str, tuple[str, Step]] | None = None
) -> dict[str, Any]:
    """A copy of the certificate dict ``data`` brought to the ``CURRENT`` schema version.

    ``steps`` defaults to ``UPGRADES``. An unknown or missing ``schema_version`` raises
    ``InvalidInputError`` naming it.
    """
    if not isinstance(data, Mapping):
        raise InvalidInputError(f"a certificate must be a JSON object, got {type(data).__name__}")
    steps = UPGRADES if steps is None else steps
    out = copy.deepcopy(dict(data))
    seen: list[str] = []
    while True:
        version = out.get("schema_version")
        if version == CURRENT:
            return out
        if not isinstance(version, str) or version not in steps or version in seen:
            known = ", ".join([*steps, CURRENT])
            raise InvalidInputError(
                f"certificate schema_version {version!r} is not one this pac-certify reads "
                f"(known: {known})"
            )
        seen.append(version)
        target, step = steps[version]
        out = step(out)
        out["schema_version"] = target


def read_certificate(path: str | Path) -> dict[str, Any]:
    """Read a ``certificate.json`` and bring it to the current version (``upgrade``).

    A missing file, bad JSON, a non-object, an unknown version or a missing field raise
    ``InvalidInputError`` with a one-line message.
    """
    from pac_certify.certificate import Certificate, read_certificate_json

    data = upgrade(read_certificate_json(path))
    Certificate.from_dict(data)  # every field present
    return data


def _errors(data: Any) -> list[Any]:
    try:
        import jsonschema
    except ImportError as exc:  # pragma: no cover - part of the report extra
        raise ImportError(
            "validating against the JSON Schema needs jsonschema: pip install 'pac-certify[report]'"
        ) from exc
    validator = jsonschema.Draft202012Validator(load_schema())
    return sorted(validator.iter_errors(data), key=lambda e: [str(p) for p in e.absolute_path])


def _where(path: Any) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def structure_problems(data: Any) -> tuple[list[str], list[str]]:
    """``(malformed, unknown)``: every violation of the schema other than an unknown key, as
    ``"where: what"``, and the path of every key the schema does not describe."""
    malformed, unknown = [], []
    for error in _errors(data):
        where = _where(error.absolute_path)
        if error.validator == "additionalProperties" and isinstance(error.instance, Mapping):
            known = error.schema.get("properties", {})
            extra = sorted(k for k in error.instance if k not in known)
            unknown += [f"{where}.{k}" if where else str(k) for k in extra]
        else:
            malformed.append(f"{where or '(top level)'}: {error.message}")
    return malformed, unknown


def validate(data: Mapping[str, Any]) -> None:
    """Check ``data`` against the schema; ``InvalidInputError`` names the first violation."""
    errors = _errors(data)
    if errors:
        first = errors[0]
        where = "/".join(str(p) for p in first.absolute_path) or "(top level)"
        raise InvalidInputError(
            f"certificate does not match the schema at {where}: {first.message}"
        )
