"""A read-only view of a pac-certify run folder, for auditors (``verify``, ``commit-prior``).

``RunStore`` (``pac_certify.store``) owns a run folder while a run writes it: it takes a lock
and repairs a torn manifest. An auditor must change nothing, so ``RunFolder`` only reads: the
manifest as written (``manifest.jsonl``, one JSON line per file: key, file, sha256; the last
line for a key wins), and every file through its recorded SHA-256. A file that is missing,
unlisted or whose bytes do not match its hash reads as ``None``, with the reason in
``problems``.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InvalidInputError
from .store import MANIFEST_FILE, RUN_FILE, read_npz_bytes, sha256_bytes

__all__ = ["RunFolder", "frozen_prior_identities", "is_run_folder"]


def is_run_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder written by ``RunStore`` (it has run.json and a manifest)."""
    root = Path(path)
    return (root / RUN_FILE).is_file() and (root / MANIFEST_FILE).is_file()


@dataclass
class RunFolder:
    """Read-only access to a run folder (see module docstring)."""

    root: Path
    entries: dict[str, dict[str, Any]] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)  # manifest keys in the order first written
    problems: list[str] = field(default_factory=list)
    run: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def open(cls, root: str | Path) -> RunFolder:
        root = Path(root)
        if not is_run_folder(root):
            raise InvalidInputError(f"{root} is not a pac-certify run folder (no {RUN_FILE})")
        view = cls(root)
        try:
            view.run = json.loads((root / RUN_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise InvalidInputError(f"{root / RUN_FILE} is unreadable: {exc}") from exc
        if not isinstance(view.run, dict):
            raise InvalidInputError(f"{root / RUN_FILE} must hold a JSON object")
        for number, line in enumerate((root / MANIFEST_FILE).read_bytes().split(b"\n"), 1):
            if not line.strip():
                continue
            try:
                entry = json.loads(line)
                key, name, digest = entry["key"], entry["file"], entry["sha256"]
                if not all(isinstance(v, str) for v in (key, name, digest)):
                    raise TypeError
            except (ValueError, KeyError, TypeError):
                view.problems.append(f"{MANIFEST_FILE} line {number} is not a manifest entry")
                continue
            if key not in view.entries:
                view.order.append(key)
            view.entries[key] = entry
        return view

    def sha256_of(self, relpath: str) -> str | None:
        entry = self.entries.get(f"file:{relpath}")
        return None if entry is None else entry["sha256"]

    def _verified(self, key: str) -> bytes | None:
        entry = self.entries.get(key)
        if entry is None:
            self.problems.append(f"{key} is not in the manifest")
            return None
        name = str(entry["file"])
        target = (self.root / name).resolve()
        if self.root.resolve() not in target.parents or ".." in name.split("/"):
            self.problems.append(f"{key}: file {name!r} is outside the run folder")
            return None
        try:
            data = target.read_bytes()
        except OSError:
            self.problems.append(f"{name} is missing")
            return None
        if sha256_bytes(data) != entry["sha256"]:
            self.problems.append(f"{name} does not match its manifest SHA-256")
            return None
        return data

    def read_file(self, relpath: str) -> bytes | None:
        """An artefact's bytes, if present and matching the manifest (else None)."""
        return self._verified(f"file:{relpath}")

    def read_json(self, relpath: str) -> Any | None:
        data = self.read_file(relpath)
        if data is None:
            return None
        try:
            return json.loads(data)
        except (ValueError, UnicodeDecodeError):
            self.problems.append(f"{relpath} is not JSON")
            return None

    def read_npz(self, relpath: str) -> dict[str, np.ndarray] | None:
        data = self.read_file(relpath)
        return None if data is None else self._npz(data, relpath)

    def load_unit(self, key: str) -> dict[str, np.ndarray] | None:
        """A stored work unit's arrays (``units/<key>.npz``), verified against the manifest."""
        data = self._verified(key)
        return None if data is None else self._npz(data, key)

    def _npz(self, data: bytes, what: str) -> dict[str, np.ndarray] | None:
        try:
            return read_npz_bytes(data)
        except (ValueError, OSError, zipfile.BadZipFile):
            self.problems.append(f"{what} is not an .npz archive")
            return None


def frozen_prior_identities(
    params: Mapping[str, np.ndarray],
) -> list[str]:
    """The identity of each frozen prior policy (``signing.policy_identity`` of its ES mean and
    std) from the arrays of a ``prior/p*/params.npz``."""
    from .signing import policy_identity

    means, stds = np.asarray(params["mean"]), np.asarray(params["std"])
    return [policy_identity({"mean": means[i], "std": stds[i]}) for i in range(means.shape[0])]
