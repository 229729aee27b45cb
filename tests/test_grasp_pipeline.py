"""The paper's grasp experiment through the pipeline: the smoke preset end to end via the CLI
(Gaussian prior policies, sampled certificate, held-out validation, baseline, the report picture)
and ``pac-certify export-mugs``."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from fractions import Fraction

import mpmath as mp
import numpy as np
import pytest
import reference as ref

from simulators.grasp import mugs as mug_set
from simulators.grasp.meshes import load_mesh
from simulators.grasp.presets import SMOKE

DELTA, DELTA_PRIME = SMOKE["certify"]["delta"], SMOKE["certify"]["delta_prime"]
R, N, N_TEST = SMOKE["certify"]["posterior_draws"], SMOKE["real"]["n_envs"], SMOKE["real"]["n_test"]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    import subprocess
    import sys

    from conftest import _env

    root = tmp_path_factory.mktemp("grasp") / "run"
    args = ["run", "--task", "grasp", "--preset", "smoke", "--out", str(root), "--json"]
    proc = subprocess.run(
        [sys.executable, "-m", "pac_certify", *args],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    cert = json.loads((root / "certificate.json").read_text())
    return root, summary, cert


def test_the_certificate_is_sampled_with_confidence_1_minus_delta_minus_delta_prime(smoke):
    root, summary, cert = smoke
    assert summary["prior_policy"] == "gaussian"
    assert cert["bound_kind"] == "pac-bayes-sampled"
    assert cert["delta_split"] == {"pac-bayes": DELTA, "sample-convergence": DELTA_PRIME}
    assert cert["delta"] == pytest.approx(DELTA + DELTA_PRIME, rel=1e-12)
    assert Fraction(cert["delta"]) >= Fraction(DELTA) + Fraction(DELTA_PRIME)  # rounded up
    assert f"{1 - DELTA - DELTA_PRIME:g}" in cert["guarantee"]
    assert cert["n_envs"] == N
    assert cert["m"] == SMOKE["prior"]["m"]
    sampled = np.load(root / "sampled_costs.npy", allow_pickle=False)
    assert sampled.shape == (R, N)
    assert set(np.unique(sampled).tolist()) <= {0.0, 1.0}  # grasp costs are 0/1
    # the bound, recomputed from the stored draws with mpmath (0/1 costs: exact mean)
    emp = Fraction(int(sampled.sum()), sampled.size)
    kl = ref.kl_categorical(cert["q"], cert["prior"])
    assert kl <= cert["kl"] <= kl + 1e-12
    c_bar = ref.kl_inv_upper(
        mp.mpf(emp.numerator) / emp.denominator, mp.log(2 / DELTA_PRIME) / (R * N)
    )
    expected = ref.pac_bayes_kl(c_bar, kl, N, DELTA)
    assert expected <= cert["bound"] <= expected + 1e-9


def test_the_bound_covers_the_held_out_failure_rate(smoke):
    root, summary, cert = smoke
    held = np.load(root / "sampled_costs_test.npy", allow_pickle=False)
    assert held.shape == (SMOKE["certify"]["validation_draws"], N_TEST)
    failure_rate = held.mean()
    assert cert["validation"]["emp_cost"] == pytest.approx(failure_rate)
    assert summary["test_cost"] == pytest.approx(failure_rate)
    assert cert["bound"] >= failure_rate
    assert cert["validation"]["consistent"] is True
    # the data-splitting baseline is certified the same way, on its own fresh draws
    base = cert["comparisons"]["data_splitting"]
    assert base["bound_kind"] == "pac-bayes-sampled"
    assert base["n_envs_bound"] == N - base["n_envs_prior"]
    assert base["bound"] >= base["held_out_cost"]


def test_the_certificate_records_the_networks_hash_and_the_es_progress(smoke):
    import hashlib

    from simulators.grasp.network import WEIGHTS_FILE

    _, summary, cert = smoke
    sha = hashlib.sha256(WEIGHTS_FILE.read_bytes()).hexdigest()
    assert cert["provenance"]["task_fingerprint"] == {"grasp_network_sha256": sha}
    assert 0.0 <= summary["initial_test_cost"] <= 1.0  # z = 0 on the held-out mugs
    assert len(summary["prior_test_costs"]) == SMOKE["prior"]["m"]
    # on the cylinders they were trained on, ES never returned a mean worse than its start
    es = cert["comparisons"]["es"]
    assert all(f <= i for f, i in zip(es["final_losses"][0], es["initial_losses"][0], strict=True))


def test_the_report_picture_is_an_svg_listed_in_the_certificate(smoke):
    root, summary, cert = smoke
    figures = cert["comparisons"]["figures"]
    assert [f["path"] for f in figures] == ["figures/00-mugs-cylinders-and-one-grasp.svg"]
    assert summary["figures"] == [figures[0]["path"]]
    assert "highest-weight prior policy" in figures[0]["caption"]
    data = (root / figures[0]["path"]).read_bytes()
    svg = ET.fromstring(data)
    assert svg.tag.endswith("svg")
    assert 10_000 < len(data) < 1_000_000  # rasterised meshes: not megabytes
    manifest = [json.loads(line) for line in (root / "manifest.jsonl").read_text().splitlines()]
    assert any(e["key"] == f"file:{figures[0]['path']}" for e in manifest)


def test_export_mugs_writes_loadable_obj_files(run_cli, tmp_path):
    proc = run_cli("export-mugs", str(tmp_path / "mugs"), "--n", "3")
    assert proc.returncode == 0, proc.stderr
    assert "wrote 3 mug(s)" in proc.stdout
    files = sorted((tmp_path / "mugs").glob("*.obj"))
    assert [f.name for f in files] == ["mug-0000.obj", "mug-0001.obj", "mug-0002.obj"]
    for i, path in enumerate(files):
        mesh = load_mesh(path)  # the task's own loader for user meshes: units and size checked
        assert mesh.is_watertight
        original = mug_set.mug(i)
        assert len(mesh.vertices) == len(original.vertices)
        extent = original.vertices.max(axis=0) - original.vertices.min(axis=0)
        assert np.allclose(mesh.extents, extent, atol=2e-6)
    bad = run_cli("export-mugs", str(tmp_path / "none"), "--n", "0")
    assert bad.returncode == 2
    assert "--n must be at least 1" in bad.stderr
    huge = run_cli("export-mugs", str(tmp_path / "none"), "--n", "100000000")
    assert huge.returncode == 2
    assert "Traceback" not in huge.stderr
    assert not (tmp_path / "none").exists()
    again = run_cli("export-mugs", str(tmp_path / "mugs"), "--n", "3")  # would overwrite
    assert again.returncode == 2
    assert "already holds 3 of the 3 files" in again.stderr
    assert "--force" in again.stderr


def test_export_mugs_without_pybullet_names_the_sim_extra(tmp_path):
    import subprocess
    import sys

    from conftest import REPO

    code = (
        "import sys; sys.modules['pybullet'] = None\n"
        "from pac_certify.cli import main\n"
        f"sys.exit(main(['export-mugs', {str(tmp_path / 'm')!r}]))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
        timeout=60,
    )
    assert proc.returncode == 2
    assert "pac-certify[sim]" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "m").exists()


def test_the_html_report_inlines_the_picture(smoke):
    root, _, _ = smoke
    html = (root / "certificate.html").read_text(encoding="utf-8")
    assert "Mugs, cylinders and one grasp" in html
    assert "data:image/svg+xml;base64," in html
    assert "figures/00-mugs-cylinders-and-one-grasp.svg" in (root / "certificate.md").read_text()


def test_the_example_script_resumes_the_run_and_prints_the_three_results(smoke):
    import subprocess
    import sys

    from conftest import REPO, _env

    root, summary, cert = smoke
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "examples" / "grasp_generative_prior.py"),
            "--preset",
            "smoke",
            "--out",
            str(root),
            "--backend",
            "serial",
        ],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "0 rollouts computed" in out  # everything was reused from the CLI run
    assert cert["guarantee"] in out
    assert "data-splitting baseline" in out
    assert f"held-out validation ({N_TEST} fresh mugs" in out
    assert f"the latent prior's mean z = 0: {summary['initial_test_cost']:.3f}" in out


def test_the_example_script_reports_bad_input_in_one_line(tmp_path):
    import subprocess
    import sys

    from conftest import REPO, _env

    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    script = str(REPO / "examples" / "grasp_generative_prior.py")
    proc = subprocess.run(
        [sys.executable, script, "--preset", "smoke", "--out", str(foreign)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().count("\n") == 0  # one line, no traceback
    assert "not a pac-certify run folder" in proc.stderr
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]  # nothing written


def test_the_sampled_run_verifies(smoke, run_cli):
    root, _, cert = smoke
    assert cert["comparisons"]["data_splitting"]["bound_kind"] == "pac-bayes-sampled"
    proc = run_cli("verify", str(root / "certificate.json"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "comparisons.data_splitting.bound" in proc.stdout
