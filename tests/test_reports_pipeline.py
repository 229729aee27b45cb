"""A real pipeline run (the toy task, tiny): its certificate matches the schema, renders the
comparison figure and tables, and verifies from the run folder as written."""

from __future__ import annotations

import json
import re

import pytest
from test_reports import Page

import reports
from reports import schema

TINY = [
    "--task", "toy", "--preset", "smoke", "--backend", "serial", "--quiet",
    "--set", "prior.m=3", "--set", "prior.l=4", "--set", "es.iterations=3",
    "--set", "real.n_envs=60", "--set", "real.n_test=60",
    "--set", "sweep.n_envs=[30,60]", "--set", "sweep.generator={n_discs=[3,5]}",
]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    import subprocess
    import sys

    from conftest import _env

    out = tmp_path_factory.mktemp("pipeline") / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "pac_certify", "run", *TINY, "--out", str(out)],
        capture_output=True, text=True, env=_env(), timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


def test_pipeline_certificate_renders_its_comparisons(run_dir):
    data = json.loads((run_dir / "certificate.json").read_text())
    schema.validate(data)
    written = reports.render(data, run_dir, formats=("html", "md"))
    page = Page(written["html"].read_text())
    labels = [a["aria-label"] for t, a in page.tags if t == "svg" and a.get("class") == "plot"]
    assert labels[-1] == "Bound vs generator parameter"
    shown = {a["data-field"]: float(a["data-value"]) for a, _ in page.numbers if "data-field" in a}
    rows = data["comparisons"]["sweep"]["rows"]
    assert len(rows) == 6  # the main generator setting and the 2 swept ones, × 2 N
    for i, row in enumerate(rows):
        assert shown[f"comparisons.sweep.rows[{i}].bound"] == row["bound"]
        assert shown[f"comparisons.sweep.rows[{i}].baseline_bound"] == row["baseline_bound"]
    for i, row in enumerate(data["comparisons"]["baseline_by_n"]):
        assert shown[f"comparisons.baseline_by_n[{i}].bound"] == row["bound"]
    md = written["md"].read_text()
    assert "### Sweep over n\\_discs" in md
    assert "### Data-splitting baseline at every N" in md
    table = md.split("### Sweep over n\\_discs")[1].split("\n\n")[1].splitlines()
    assert [re.split(r"\s*\|\s*", r)[1] for r in table[2:]] == ["3", "3", "4", "4", "5", "5"]
    body = " ".join(page.text)
    assert "prior.frozen" in body  # provenance of the prior
    assert "config.generator" in body


def test_pipeline_run_folder_verifies(run_cli, run_dir, tmp_path):
    proc = run_cli("verify", str(run_dir / "certificate.json"))
    assert proc.returncode == 0, proc.stdout
    assert "input validation_costs: file costs_test.npy" in proc.stdout
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    (copy / "costs_test.npy").unlink()
    proc = run_cli("verify", str(copy / "certificate.json"))
    assert proc.returncode == 1
    assert "file costs_test.npy is missing" in proc.stdout
