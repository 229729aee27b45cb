"""Where a certificate came from: software versions, platform, git commit, timestamps."""

from __future__ import annotations

import datetime as _dt
import functools
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

__all__ = ["environment_info", "git_commit", "utc_now"]

_PACKAGES = ("pac-certify", "numpy", "scipy", "cvxpy", "clarabel", "pandas")


def utc_now() -> str:
    """The current time as an ISO 8601 UTC timestamp (seconds)."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


@functools.lru_cache(maxsize=8)
def git_commit(path: Path | None = None) -> str | None:
    """The commit of the git checkout containing ``path`` (default: this package), if any."""
    where = path or Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and len(commit) == 40 else None


@functools.lru_cache(maxsize=8)
def _versions(names: tuple[str, ...]) -> tuple[tuple[str, str | None], ...]:
    out = []
    for name in names:
        try:
            out.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            out.append((name, None))
    return tuple(out)


def environment_info(extra_packages: tuple[str, ...] = ()) -> dict[str, object]:
    """Python, platform, versions of the numerical packages and the project's git commit."""
    versions = dict(_versions((*_PACKAGES, *extra_packages)))
    return {
        "python": sys.version.split()[0],
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "packages": versions,
        "git_commit": git_commit(),
    }
