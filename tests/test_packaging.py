"""Packaging promises: the core imports without optional extras; CI runs the README's command."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap

import tomllib
from conftest import REPO, _env

OPTIONAL = (
    "pybullet",
    "jinja2",
    "matplotlib",
    "trimesh",
    "distributed",
    "dask",
    "simulators",
    "reports",
)


def _run_with_blocked_imports(code: str) -> subprocess.CompletedProcess:
    blocker = textwrap.dedent(
        f"""
        import sys, importlib.abc
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in {OPTIONAL!r}:
                    raise ImportError('blocked optional module ' + name)
        sys.meta_path.insert(0, Block())
        """
    )
    return subprocess.run(
        [sys.executable, "-c", blocker + code], capture_output=True, text=True, env=_env()
    )


def test_core_imports_without_optional_extras():
    proc = _run_with_blocked_imports(
        "import pac_certify, pac_certify.cli\n"
        "from pac_certify import InvalidInputError\n"
        "assert issubclass(InvalidInputError, ValueError)\n"
        "pac_certify.cli.build_parser()\n"
        "print('ok')\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_blocker_really_blocks():
    proc = _run_with_blocked_imports("import jinja2\n")
    assert proc.returncode != 0
    assert "blocked optional module" in proc.stderr


def test_ci_runs_the_readme_test_command():
    readme = (REPO / "README.md").read_text()
    commands = re.findall(r"```(?:bash|sh)?\n(.*?)```", readme, flags=re.S)
    assert len(commands) >= 2, "README must start with two set-up commands"
    test_command = commands[1].strip()
    ci_lines = [line.strip() for line in (REPO / ".ci" / "run").read_text().splitlines()]
    assert test_command in ci_lines, f"{test_command!r} not found in .ci/run"


def test_pyproject_declares_the_extras_and_script():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert {"sim", "report", "dask", "test", "all"} <= set(meta["optional-dependencies"])
    assert meta["scripts"]["pac-certify"] == "pac_certify.cli:main"
    core = " ".join(meta["dependencies"])
    for dep in ("numpy", "scipy", "cvxpy", "clarabel", "pandas"):
        assert dep in core
    for heavy in ("pybullet", "jinja2"):
        assert heavy not in core


def test_python_dash_m_runs_the_cli(run_cli):
    proc = run_cli("--version")
    assert proc.returncode == 0
    assert proc.stdout.startswith("pac-certify ")
