"""The drone task through the whole pipeline (smoke preset): certificate, report, verify."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO, _env


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("drone") / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "pac_certify", "run", "--task", "drone", "--preset", "smoke",
         "--out", str(out), "--backend", "serial", "--quiet"],
        capture_output=True, text=True, env=_env(), timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_smoke_run_certifies_and_validates(smoke_run):
    out, stdout = smoke_run
    cert = json.loads((out / "certificate.json").read_text())
    assert "bound:" in stdout
    assert cert["provenance"]["prior_frozen_before_real_envs"] is True
    assert cert["provenance"]["config"]["task"] == "drone"
    held_out = cert["validation"]["emp_cost"]
    assert cert["bound"] >= held_out  # the certified bound covers the held-out estimate
    assert cert["validation"]["consistent"] is True
    baseline = cert["comparisons"]["data_splitting"]
    assert baseline["n_envs_total"] == cert["n_envs"]
    # ES improved every prior on its own generated dataset (algorithm A did something)
    es = cert["comparisons"]["es"]
    for initial, final in zip(es["initial_losses"][0], es["final_losses"][0], strict=True):
        assert final < initial
    # and the certified posterior is better than the untrained policy on held-out real envs
    assert held_out < cert["comparisons"]["initial_policy"]["held_out_cost"]


def test_smoke_run_report_and_verify(smoke_run, run_cli):
    out, _ = smoke_run
    html = (out / "certificate.html").read_text()
    assert "Generalization certificate" in html
    assert "http://" not in html
    assert "https://" not in html
    proc = run_cli("verify", str(out / "certificate.json"))
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_example_script_prints_the_papers_table(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(REPO / "examples" / "drone_generative_prior.py"), "--preset",
         "smoke", "--out", str(tmp_path / "ex"), "--backend", "serial"],
        capture_output=True, text=True, env=_env(), timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Table I" in proc.stdout
    assert "Fig. 3" in proc.stdout
    assert (tmp_path / "ex" / "certificate.html").is_file()
    # a folder that is not a run folder is refused: one line, exit 2, nothing written
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    proc = subprocess.run(
        [sys.executable, str(REPO / "examples" / "drone_generative_prior.py"), "--preset",
         "smoke", "--out", str(foreign)],
        capture_output=True, text=True, env=_env(), timeout=600,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().count("\n") == 0
    assert "not a pac-certify run folder" in proc.stderr
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_smoke_run_report_shows_an_environment_and_a_rollout(smoke_run):
    out, _ = smoke_run
    cert = json.loads((out / "certificate.json").read_text())
    (figure,) = cert["comparisons"]["figures"]
    assert figure["title"] == "One environment and one rollout"
    svg = (out / figure["path"]).read_text()
    assert svg.lstrip().startswith("<?xml") or svg.lstrip().startswith("<svg")
    assert "depth image" in figure["caption"]
