"""The built wheel, installed into a clean virtual environment, runs the README's commands.

This proves the packaging — package data (templates, schema, presets), the console script, the
``pac_certify.renderers`` entry point, ``py.typed`` — as a user gets it, not as the source tree
happens to be importable. To stay CI-sized (~1 minute) the wheel is installed with ``--no-deps``
into a venv that sees the running interpreter's site-packages (numpy, scipy, cvxpy, jinja2, …)
through a ``.pth`` file, instead of downloading and installing them again: the checkout itself
is not importable there (no PYTHONPATH, another working directory), and the editable install's
finder in those site-packages is not activated (``.pth`` files of a path added by a ``.pth`` line
are not processed). The wheel is built with pip's build isolation, from a copy of the tree.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

pytestmark = pytest.mark.slow

# README commands run as written (in a folder holding the example's costs.csv); each must appear
# in the README verbatim, so README and test cannot drift apart
README_COMMANDS = (
    "pac-certify certify costs.csv --delta 0.01 --out cert/",
    "pac-certify certify runs.csv --long seed,episode,failure",
    "pac-certify verify cert/certificate.json",
    "pac-certify report cert/certificate.json --format md",
    "pac-certify sample cert/certificate.json --size 5 --seed 0",
    "pac-certify bound --kind kl --emp 0.1381 --kl 3.91 --n 980 --delta 0.01",
    "pac-certify test-set --failures 3 --n 100 --delta 0.01",
    "pac-certify tasks",
    "pac-certify run --task toy --preset smoke --out runs/toy",
)
# a certificate made by `certify` from files: every number re-derived, but that the prior was
# fixed before the data is the author's word (exit 3, as the README says)
EXPECTED_EXIT = {"pac-certify verify cert/certificate.json": 3}
# README commands too long for CI, run in their `--help` form instead (the demo itself is tested
# at smoke size elsewhere)
HELP_ONLY = ("pac-certify demo",)
IGNORED = (".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
           ".ruff_cache", ".hypothesis", "runs", "pac-certify-demo", "site")  # fmt: skip


def _readme() -> str:
    return (REPO / "README.md").read_text(encoding="utf-8")


def _env(bin_dir: Path) -> dict[str, str]:
    """The environment without PYTHONPATH & co., the venv's bin first on PATH."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["PATH"] = os.pathsep.join([str(bin_dir), env.get("PATH", "")])
    return env


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    """(bin folder of a venv with only the wheel installed, a working folder)."""
    root = tmp_path_factory.mktemp("wheel")
    source = root / "src"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*IGNORED))
    pip = [sys.executable, "-m", "pip"]
    subprocess.run(
        [*pip, "wheel", "--no-deps", "-q", "-w", str(root / "dist"), str(source)],
        check=True, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    (wheel,) = (root / "dist").glob("pac_certify-*.whl")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [*pip, "--python", str(python), "install", "--no-deps", "--no-index", "-q", str(wheel)],
        check=True, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    # the dependencies: this interpreter's site-packages, after the venv's own
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    Path(purelib, "_outer_site_packages.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    work = root / "work"
    work.mkdir()
    shutil.copy(REPO / "reports" / "examples" / "costs.csv", work / "costs.csv")
    rows = [f"{seed},{episode},{int((seed * 7 + episode) % 5 == 0)}"
            for seed in range(3) for episode in range(40)]  # fmt: skip
    (work / "runs.csv").write_text("seed,episode,failure\n" + "\n".join(rows) + "\n")
    return venv / "bin", work


def _run(bin_dir: Path, work: Path, args: list[str], timeout: float = 300):
    return subprocess.run(
        args, cwd=work, env=_env(bin_dir), capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def test_the_wheel_is_what_runs(wheel_env):
    bin_dir, work = wheel_env
    code = (
        "import pac_certify, reports, simulators, pathlib, json\n"
        "print(json.dumps([m.__file__ for m in (pac_certify, reports, simulators)]))\n"
    )
    proc = _run(bin_dir, work, [str(bin_dir / "python"), "-c", code])
    assert proc.returncode == 0, proc.stderr
    venv = bin_dir.parent.resolve()
    for path in json.loads(proc.stdout):
        assert Path(path).resolve().is_relative_to(venv), path  # not the checkout
    assert not any(Path(p).resolve().is_relative_to(REPO) for p in json.loads(proc.stdout))


def test_readme_commands_run_from_the_installed_console_script(wheel_env):
    bin_dir, work = wheel_env
    readme = _readme()
    output = {}
    for command in README_COMMANDS:
        assert command in readme, f"README no longer says {command!r}: update this test"
        proc = _run(bin_dir, work, shlex.split(command))
        expected = EXPECTED_EXIT.get(command, 0)
        assert proc.returncode == expected, f"{command}\n{proc.stdout}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr, command
        output[command] = proc.stdout
    for name in ("certificate.json", "certificate.html", "certificate.md"):
        assert (work / "cert" / name).is_file(), name  # templates shipped as package data
    assert (
        "only asserted: prior fixed before the data"
        in (output["pac-certify verify cert/certificate.json"])
    )
    assert (work / "runs" / "toy" / "certificate.json").is_file()  # presets shipped
    for command in HELP_ONLY:
        assert command in readme
        proc = _run(bin_dir, work, [*shlex.split(command), "--help"])
        assert proc.returncode == 0, proc.stderr
        assert "usage: pac-certify" in proc.stdout
    assert len(output["pac-certify sample cert/certificate.json --size 5 --seed 0"].split()) == 5
    assert "m = 3" in output["pac-certify certify runs.csv --long seed,episode,failure"]


def test_readme_python_quickstart_and_documents_through_the_entry_point(wheel_env):
    bin_dir, work = wheel_env
    blocks = re.findall(r"```python\n(.*?)```", _readme(), flags=re.S)
    assert blocks, "the README has a Python quickstart"
    proc = _run(bin_dir, work, [str(bin_dir / "python"), "-c", blocks[0]])
    assert proc.returncode == 0, proc.stderr
    assert "With probability at least 0.99" in proc.stdout
    code = (
        "import json, numpy as np, pathlib, pac_certify\n"
        "cert = pac_certify.certify(np.eye(3), delta=0.1)\n"
        "assert cert.to_html().startswith('<!DOCTYPE html>')\n"
        "print(json.dumps(sorted(cert.save('saved'))))\n"
        "print((pathlib.Path(pac_certify.__file__).parent / 'py.typed').is_file())\n"
    )
    proc = _run(bin_dir, work, [str(bin_dir / "python"), "-c", code])
    assert proc.returncode == 0, proc.stderr
    saved, typed = proc.stdout.splitlines()
    assert {"json", "html", "md"} <= set(json.loads(saved))
    assert typed == "True"
