"""Importing a PyBullet task prints nothing: pybullet's C banner is kept off standard error."""

from __future__ import annotations

import subprocess
import sys


def _stderr_of(code: str) -> str:
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stderr


def test_plain_pybullet_prints_its_banner():
    """The control: without the quiet import the banner is there (so the next test can fail)."""
    assert "pybullet build time" in _stderr_of("import pybullet")


def test_the_grasp_task_and_the_pybullet_backend_import_quietly():
    code = (
        "import sys\n"
        "import simulators.grasp\n"
        "from simulators._pybullet import import_pybullet\n"
        "assert import_pybullet() is sys.modules['pybullet']\n"
        "print('after', file=sys.stderr)\n"
    )
    assert _stderr_of(code) == "after\n"
