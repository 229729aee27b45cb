"""The documentation site builds with ``mkdocs build --strict``, and every tutorial's code runs.

A tutorial page is executed top to bottom in an empty folder: a ```python block whose first line
is ``# file.py`` is written to that file, ```pycon blocks run as one doctest (shared names), and
the ``pac-certify`` lines of ```bash blocks run as commands.
"""

from __future__ import annotations

import doctest
import re
import shlex
import subprocess
import sys

import pytest
from conftest import REPO

DOCS = REPO / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
FENCE = re.compile(r"^```(\w+)\n(.*?)^```\s*$", flags=re.S | re.M)
FILE_HEADER = re.compile(r"^# ([\w/.-]+\.py)\n")
EXIT_COMMENT = re.compile(r"exit (\d+)\b")  # a command's documented exit status, "cmd  # exit 3"


def test_site_builds_strictly(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site"),
         "--config-file", str(REPO / "mkdocs.yml")],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    site = tmp_path / "site"
    assert (site / "example" / "certificate.html").is_file()
    page = (site / "example" / "certificate" / "index.html").read_text(encoding="utf-8")
    assert "How to deploy" in page
    for name in ("own-policies", "simulator-plugin"):
        assert (site / "tutorials" / name / "index.html").is_file()
    assert (site / "reference" / "bounds" / "index.html").is_file()


def test_every_tutorial_is_in_the_navigation():
    nav = (REPO / "mkdocs.yml").read_text(encoding="utf-8")
    for page in TUTORIALS:
        assert f"tutorials/{page.name}" in nav, page.name


@pytest.mark.parametrize("page", TUTORIALS, ids=[p.stem for p in TUTORIALS])
def test_tutorial_code_runs(page, tmp_path, monkeypatch, run_cli):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    text = page.read_text(encoding="utf-8")
    namespace: dict = {}
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    parser = doctest.DocTestParser()
    ran = 0
    for lang, body in FENCE.findall(text):
        header = FILE_HEADER.match(body)
        if lang == "python" and header:
            (tmp_path / header.group(1)).write_text(body, encoding="utf-8")
        elif lang == "pycon":
            report: list[str] = []
            test = parser.get_doctest(body, namespace, page.stem, str(page), 0)
            runner.run(test, out=report.append, clear_globs=False)
            assert runner.failures == 0, "".join(report)
            namespace = test.globs  # the next block sees this one's names
            ran += len(test.examples)
        elif lang == "bash":
            for line in body.splitlines():
                command, _, comment = (part.strip() for part in line.partition("  #"))
                if command.startswith("pac-certify "):
                    proc = run_cli(*shlex.split(command)[1:], cwd=tmp_path)
                    status = EXIT_COMMENT.match(comment)  # "# exit 3": the page says so
                    expected = int(status.group(1)) if status else 0
                    assert proc.returncode == expected, f"{command}\n{proc.stdout}\n{proc.stderr}"
                    ran += 1
    assert ran > 0, f"{page.name} has no code to run"
