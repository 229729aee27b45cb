"""Shared fixtures: run the CLI in a subprocess exactly as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    # make the checkout importable even when the package is not installed (e.g. a worktree)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


@pytest.fixture
def run_cli():
    """``run_cli("bound", "--emp", "0.1", ...)`` → CompletedProcess (text, not checked)."""

    def run(
        *args: str, cwd: Path | None = None, timeout: float = 300
    ) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "pac_certify", *args],
            capture_output=True,
            text=True,
            cwd=cwd,
            env=_env(),
            timeout=timeout,
        )

    return run
