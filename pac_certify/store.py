"""The resumable run folder: every finished unit on disk, atomically, with a SHA-256 in a manifest.

Layout of a run folder (``RUN/``)::

    run.json              identity: config hash, creation time, pac-certify version
    config.toml           the resolved run config (the user's file, preset and defaults merged)
    manifest.jsonl        one JSON line per written file: key, file, sha256, session
    units/...             one .npz per finished work unit (ES training, cost chunk)
    prior/...             the frozen prior (parameters, datasets, their hashes and times)
    envs/real.json        the N real environments (sampled after the prior was frozen)
    envs/test.json        the held-out environments (validation only)
    costs.npy, costs_test.npy, certificate.json, result.json   final outputs

Durability: a file is written to a temporary name in its folder, flushed and ``fsync``-ed, then
``os.replace``-d into place (atomic on POSIX) and the folder is ``fsync``-ed; only then is its
manifest line appended (and ``fsync``-ed). So after a SIGKILL at any instant every manifest line
names a complete file; a torn last line is dropped on the next open. A unit whose file is
missing or whose bytes no longer match the recorded SHA-256 counts as not done and is recomputed.

Nothing is pickled: arrays are ``.npz`` written by ``npz_bytes`` (``allow_pickle=False``, fixed
zip timestamps, so equal arrays give equal bytes and equal hashes), everything else JSON.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import io
import json
import os
import re
import uuid
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import _npy
from .errors import InvalidInputError

__all__ = [
    "RunStore",
    "StoreStats",
    "atomic_write",
    "canonical_json",
    "json_sha256",
    "npz_bytes",
    "read_npz_bytes",
    "sha256_bytes",
    "utc_now",
]

RUN_FILE = "run.json"
CONFIG_FILE = "config.toml"
MANIFEST_FILE = "manifest.jsonl"
LOCK_FILE = ".lock"
_KEY = re.compile(r"^[A-Za-z0-9_.=\-]+(/[A-Za-z0-9_.=\-]+)*$")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def utc_now() -> str:
    """The current time, ISO 8601 in UTC with microseconds (for provenance records)."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def canonical_json(obj: Any) -> str:
    """Sorted keys, no spaces, no NaN: the same object always gives the same text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def json_sha256(obj: Any) -> str:
    """Content hash of a JSON-serialisable object (e.g. a list of environment specs)."""
    return sha256_bytes(canonical_json(obj).encode())


def _c_order(arr: np.ndarray) -> np.ndarray:
    """C-contiguous, keeping 0-d arrays 0-d (``np.ascontiguousarray`` would make them 1-d)."""
    return arr if arr.flags.c_contiguous else np.array(arr, order="C")


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An ``.npz`` archive of ``arrays`` with deterministic bytes (sorted names, fixed dates)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            arr = np.asarray(arrays[name])
            if arr.dtype == object:
                raise InvalidInputError(f"array {name!r} has dtype object; refusing to pickle it")
            member = io.BytesIO()
            np.lib.format.write_array(member, _c_order(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def read_npz_bytes(data: bytes) -> dict[str, np.ndarray]:
    """Parse ``npz_bytes`` output (never unpickles; a damaged archive raises
    ``InvalidInputError`` before anything it announces is allocated)."""
    return _npy.read_npz_bytes(data, "a stored .npz archive")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: temporary file, fsync, ``os.replace``, fsync dir."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)


def _lock(root: Path) -> Any:
    """An exclusive advisory lock on ``root/.lock`` (released by the OS if the process dies)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no lock
        return None
    fh = open(root / LOCK_FILE, "a+b")  # noqa: SIM115 - held open for the store's lifetime
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        fh.close()
        raise InvalidInputError(
            f"{root} is in use by another pac-certify process (locked); wait for it to finish"
        ) from exc
    return fh


# what a run folder holds before its first result: the lock, the identity, the config
_BOOKKEEPING = {LOCK_FILE, RUN_FILE, CONFIG_FILE}


def _is_leftover(name: str) -> bool:
    """A temporary file of ``atomic_write`` left by a killed process."""
    return name.startswith(".") and ".tmp-" in name


def _refuse_foreign(root: Path, *, locked: bool = False) -> None:
    """Refuse a non-empty folder that is not a pac-certify run folder.

    Unlocked (before the lock is taken, so nothing is written into someone else's folder): a
    folder with a lock file or ``run.json`` is left to the locked check, which sees it whole.
    """
    if not root.is_dir():
        return
    names = [p.name for p in root.iterdir()]
    if not locked and (LOCK_FILE in names or RUN_FILE in names):
        return
    foreign = [n for n in names if n != LOCK_FILE and not _is_leftover(n)]
    if foreign:
        raise InvalidInputError(
            f"{root} is not empty and is not a pac-certify run folder "
            f"(no {RUN_FILE}); refusing to write into it"
        )


def _holds_results(root: Path) -> bool:
    """Anything beyond the bookkeeping of a run that never stored a result."""
    for path in root.iterdir():
        if path.name in _BOOKKEEPING or _is_leftover(path.name):
            continue
        if path.name == MANIFEST_FILE and path.stat().st_size == 0:
            continue
        return True
    return False


@dataclass
class StoreStats:
    """What this session did with the run folder (for logs, the summary and tests)."""

    computed: list[str] = field(default_factory=list)
    reused: int = 0
    corrupt: list[str] = field(default_factory=list)


def _diff(old: Any, new: Any, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new)):
            path = f"{prefix}{key}"
            if key not in old:
                out.append(f"{path} (new)")
            elif key not in new:
                out.append(f"{path} (removed)")
            else:
                out.extend(_diff(old[key], new[key], f"{path}."))
        return out
    return [] if old == new else [f"{prefix.rstrip('.')}: {old!r} -> {new!r}"]


class RunStore:
    """A run folder bound to one config identity; resumable after any crash.

    Opening an existing folder whose ``run.json`` records a different config hash raises
    ``InvalidInputError`` listing the differing keys: results of two configs are never mixed.
    A folder whose run never stored a result (refused or killed before its first unit) holds
    nothing to mix and is taken over (``taken_over``: the old hash). A non-empty folder that is
    not a run folder is refused, without writing into it. The folder is locked (``.lock``,
    ``fcntl.flock``) before anything else is read or written, so of two processes started on
    the same folder the second is told that it is in use.
    """

    def __init__(
        self,
        root: str | Path,
        *,
        config_hash: str,
        identity: Mapping[str, Any] | None = None,
        config_toml: str | None = None,
        version: str = "",
    ) -> None:
        self.root = Path(root)
        self.session = f"{utc_now()}-{os.getpid()}"
        self.stats = StoreStats()
        self.config_hash = config_hash
        self.taken_over: str | None = None  # the identity of a result-less run replaced here
        self._fresh = True  # run.json written by this session
        self._closed = False
        if self.root.exists() and not self.root.is_dir():
            raise InvalidInputError(f"{self.root} exists and is not a folder")
        _refuse_foreign(self.root)  # before writing anything (even the lock) into it
        self._made_folder = not self.root.exists()
        self.root.mkdir(parents=True, exist_ok=True)
        # the lock comes first: of two runs started at once on a fresh folder, the second
        # is told that the folder is in use, not that it holds something else
        self._lock = _lock(self.root)
        try:
            self.created = self._open_or_create(config_hash, identity or {}, version)
            if config_toml is not None:
                atomic_write(self.root / CONFIG_FILE, config_toml.encode())
            self._entries = self._read_manifest()
        except BaseException:
            self.close()
            raise

    def _open_or_create(self, config_hash: str, identity: Mapping[str, Any], version: str) -> str:
        """Check the recorded identity (or record it); returns the folder's creation time."""
        run_file = self.root / RUN_FILE
        if run_file.exists():
            try:
                recorded = json.loads(run_file.read_text(encoding="utf-8"))
                old_hash = recorded["config_hash"]
            except (ValueError, KeyError, TypeError) as exc:
                raise InvalidInputError(
                    f"{run_file} is unreadable; not a usable run folder"
                ) from exc
            if old_hash == config_hash:
                self._fresh = False
                return str(recorded.get("created", ""))
            if not _holds_results(self.root):
                # a run refused or killed before its first result: nothing to mix, start over
                self.taken_over = old_hash
            else:
                changes = _diff(recorded.get("identity", {}), dict(identity))
                listed = "; ".join(changes[:8]) + (" ..." if len(changes) > 8 else "")
                raise InvalidInputError(
                    f"{self.root} holds a run with a different config (hash {old_hash[:12]} "
                    f"!= {config_hash[:12]}; changed: {listed or 'unknown'}). Refusing to mix "
                    "results: use a new --out folder, or restore the original config to resume"
                )
        else:
            _refuse_foreign(self.root, locked=True)
        created = utc_now()
        record = {
            "config_hash": config_hash,
            "created": created,
            "identity": dict(identity),
            "pac_certify_version": version,
        }
        atomic_write(run_file, (json.dumps(record, indent=2, sort_keys=True) + "\n").encode())
        return created

    def abandon(self) -> None:
        """Undo the bookkeeping of a run that stored no result (it failed or was interrupted
        before its first unit): its files go, and the folder too if this session made it.
        A folder holding any result is left exactly as it is."""
        if self._closed or not self._fresh or _holds_results(self.root):
            return  # once closed, the folder may belong to another process
        for name in (RUN_FILE, CONFIG_FILE, MANIFEST_FILE, LOCK_FILE):
            (self.root / name).unlink(missing_ok=True)
        if self._made_folder:
            with contextlib.suppress(OSError):  # something else appeared in it: leave it
                self.root.rmdir()

    def close(self) -> None:
        """Release the folder lock. Safe to call twice."""
        lock, self._lock = self._lock, None
        self._closed = True
        if lock is not None:
            lock.close()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ manifest

    def _read_manifest(self) -> dict[str, dict[str, Any]]:
        path = self.root / MANIFEST_FILE
        if not path.exists():
            return {}
        raw = path.read_bytes()
        pieces = raw.split(b"\n")
        complete = pieces[:-1]  # the piece after the last newline is empty or a torn append
        entries: dict[str, dict[str, Any]] = {}
        kept = 0
        for line in complete:
            try:
                entry = json.loads(line)
                key, name, digest = entry["key"], entry["file"], entry["sha256"]
                if not (isinstance(key, str) and isinstance(name, str) and isinstance(digest, str)):
                    raise TypeError
            except (ValueError, KeyError, TypeError):
                break  # a damaged line: drop it and everything after it
            entries[key] = entry
            kept += len(line) + 1
        if kept < len(raw):
            atomic_write(path, raw[:kept])
        return entries

    def _append_manifest(self, key: str, name: str, digest: str) -> None:
        line = canonical_json({"key": key, "file": name, "sha256": digest, "session": self.session})
        with open(self.root / MANIFEST_FILE, "ab") as fh:
            fh.write(line.encode() + b"\n")
            fh.flush()
            os.fsync(fh.fileno())
        self._entries[key] = {"key": key, "file": name, "sha256": digest}

    def manifest(self) -> dict[str, dict[str, Any]]:
        """The manifest entries by key (last write wins)."""
        return {k: dict(v) for k, v in self._entries.items()}

    # ------------------------------------------------------------------ files

    def _path(self, relpath: str) -> Path:
        if not _KEY.match(relpath) or ".." in relpath.split("/"):
            raise InvalidInputError(f"invalid run-folder path {relpath!r}")
        return self.root / relpath

    def write_file(self, relpath: str, data: bytes) -> str:
        """Write an artefact atomically and record its SHA-256; returns the hash."""
        digest = sha256_bytes(data)
        atomic_write(self._path(relpath), data)
        self._append_manifest(f"file:{relpath}", relpath, digest)
        return digest

    def write_json(self, relpath: str, obj: Any) -> str:
        """``obj`` as pretty, key-sorted JSON (deterministic bytes); returns the SHA-256."""
        text = json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n"
        return self.write_file(relpath, text.encode())

    def write_npy(self, relpath: str, arr: np.ndarray) -> str:
        buf = io.BytesIO()
        np.lib.format.write_array(buf, _c_order(np.asarray(arr)), allow_pickle=False)
        return self.write_file(relpath, buf.getvalue())

    def read_file(self, relpath: str) -> bytes | None:
        """The artefact's bytes if it exists and matches its recorded SHA-256, else ``None``."""
        entry = self._entries.get(f"file:{relpath}")
        return self._verified(entry, f"file:{relpath}") if entry else None

    def read_json(self, relpath: str) -> Any | None:
        data = self.read_file(relpath)
        return None if data is None else json.loads(data)

    def sha256_of(self, relpath: str) -> str | None:
        """The recorded SHA-256 of an artefact (``None`` if never written)."""
        entry = self._entries.get(f"file:{relpath}")
        return entry["sha256"] if entry else None

    def _verified(self, entry: Mapping[str, Any], key: str) -> bytes | None:
        try:
            data = self._path(entry["file"]).read_bytes()
        except OSError:
            self.stats.corrupt.append(key)
            return None
        if sha256_bytes(data) != entry["sha256"]:
            self.stats.corrupt.append(key)
            return None
        return data

    # ------------------------------------------------------------------ work units

    @staticmethod
    def unit_file(key: str) -> str:
        return f"units/{key}.npz"

    def load_unit(self, key: str) -> dict[str, np.ndarray] | None:
        """The stored arrays of a finished unit, or ``None`` if missing or corrupt."""
        entry = self._entries.get(key)
        if entry is None:
            return None
        data = self._verified(entry, key)
        if data is None:
            return None
        try:
            arrays = read_npz_bytes(data)
        except (ValueError, OSError, zipfile.BadZipFile):
            self.stats.corrupt.append(key)
            return None
        self.stats.reused += 1
        return arrays

    def save_unit(self, key: str, arrays: Mapping[str, np.ndarray]) -> str:
        """Store a finished unit atomically, then record it; returns its SHA-256."""
        name = self.unit_file(key)
        self._path(name)
        data = npz_bytes(arrays)
        digest = sha256_bytes(data)
        atomic_write(self.root / name, data)
        self._append_manifest(key, name, digest)
        self.stats.computed.append(key)
        return digest
