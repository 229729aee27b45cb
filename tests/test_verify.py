"""pac-certify verify: a folder written by the CLI verifies; every kind of tampering is caught
and named; in-memory certificates need --numbers-only; bad files exit 2."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import report_certificates as rc

from pac_certify import certify_sampled
from pac_certify.cli import main
from pac_certify.costs import as_cost_matrix, file_sha256, load_costs, save_costs
from reports.verify import verify_certificate


@pytest.fixture(scope="module")
def shipped(tmp_path_factory, run_cli_module):
    """A folder as the CLI writes it: inputs (costs, prior, held-out costs) and certificate."""
    root = tmp_path_factory.mktemp("verify")
    data = root / "data"
    data.mkdir()
    save_costs(data / "costs.npz", as_cost_matrix(rc.costs(), policy_names=rc.NAMES))
    save_costs(data / "held_out.npz", as_cost_matrix(rc.held_out(), policy_names=rc.NAMES))
    prior = dict(zip(rc.NAMES, [0.3, 0.1, 0.1, 0.1, 0.1, 0.3], strict=True))
    (data / "prior.json").write_text(json.dumps(prior))
    out = root / "cert"
    proc = run_cli_module(
        "certify", str(data / "costs.npz"), "--prior", str(data / "prior.json"),
        "--validation", str(data / "held_out.npz"), "--out", str(out), "--created", rc.CREATED,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return root


@pytest.fixture(scope="module")
def run_cli_module():
    import subprocess
    import sys

    from conftest import _env

    def run(*args: str):
        return subprocess.run(
            [sys.executable, "-m", "pac_certify", *args],
            capture_output=True, text=True, env=_env(), timeout=300,
        )  # fmt: skip

    return run


@pytest.fixture
def folder(shipped, tmp_path):
    """A private copy of the shipped folder, free to tamper with."""
    copy = tmp_path / "shipped"
    shutil.copytree(shipped, copy)
    return copy


def _edit(path, change):
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data, indent=2, ensure_ascii=False))


def test_untouched_folder_verifies(run_cli, folder):
    proc = run_cli("verify", str(folder / "cert" / "certificate.json"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[-1].startswith("verified (inputs and numbers): all ")
    assert "|Δ| ≤ 1e-09 absolute" in lines[-1]
    names = [line.split(":")[0].split(maxsplit=1)[1] for line in lines[:-1]]
    expected = ["input costs", "input prior", "input validation", "bound", "q", "bounds"]
    expected += ["per_policy", "validation", "occam", "bound_vs_n", "kl", "emp_cost"]
    for name in expected:
        assert name in names, name
    assert all(line.startswith("ok") for line in lines[:-1])


def test_a_changed_byte_in_the_cost_file_is_caught(run_cli, folder):
    path = folder / "data" / "costs.npz"
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    path.write_bytes(bytes(raw))
    proc = run_cli("verify", str(folder / "cert" / "certificate.json"))
    assert proc.returncode == 1
    assert "FAIL  input costs: file ../data/costs.npz has changed" in proc.stdout
    assert "input costs" in proc.stderr
    assert "has changed" in proc.stderr


def test_a_changed_cost_with_a_rewritten_hash_is_caught_by_the_numbers(run_cli, folder):
    """Even if someone also rewrites the recorded file hash, the recomputed numbers differ."""
    costs = rc.costs().copy()
    costs[0, :20] = 1.0 - costs[0, :20]
    path = save_costs(folder / "data" / "costs.npz", as_cost_matrix(costs, policy_names=rc.NAMES))
    cert = folder / "cert" / "certificate.json"
    _edit(cert, lambda d: d["inputs"]["costs"].update(sha256=file_sha256(path)))
    proc = run_cli("verify", str(cert))
    assert proc.returncode == 1
    assert "FAIL  content costs" in proc.stdout
    assert "FAIL  per_policy: per_policy.emp_cost[0]: certificate says" in proc.stdout


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        (lambda d: d.update(bound=d["bound"] - 1e-6), "FAIL  bound: certificate says"),
        (lambda d: d["q"].__setitem__(2, d["q"][2] + 1e-6), "q[2]: certificate says"),
        (lambda d: d["validation"].update(upper=d["validation"]["upper"] - 1e-6),
         "validation.upper: certificate says"),
        (lambda d: d.update(n_envs=201), "n_envs: certificate says 201, recomputed 200"),
        (lambda d: d["policy_names"].__setitem__(0, "other"), "policy_names[0]"),
        (lambda d: d.update(guarantee=d["guarantee"].replace("at most", "at most about")),
         "guarantee: certificate says"),
    ],
)  # fmt: skip
def test_an_edited_number_in_the_json_is_caught(capsys, folder, change, fragment):
    cert = folder / "cert" / "certificate.json"
    _edit(cert, change)
    code = main(["verify", str(cert)])  # the command in-process (the subprocess path is above)
    out, err = capsys.readouterr()
    assert code == 1, out
    assert fragment in out
    assert "NOT verified" in out
    assert err.startswith("pac-certify: verification failed: ")


def test_lowering_the_bound_is_caught_even_without_the_inputs(run_cli, folder):
    cert = folder / "cert" / "certificate.json"
    _edit(cert, lambda d: d.update(bound=d["bound"] - 1e-6))
    proc = run_cli("verify", "--numbers-only", str(cert))
    assert proc.returncode == 1
    assert "FAIL  bound: B is the smallest PAC-Bayes bound" in proc.stdout


@pytest.mark.parametrize("name", ["costs.npz", "prior.json", "held_out.npz"])
def test_a_deleted_input_is_caught(run_cli, folder, name):
    (folder / "data" / name).unlink()
    proc = run_cli("verify", str(folder / "cert" / "certificate.json"))
    assert proc.returncode == 1
    assert f"file ../data/{name} is missing" in proc.stdout
    assert "recompute: skipped" in proc.stdout


def test_a_changed_prior_file_is_caught(run_cli, folder):
    prior = dict(zip(rc.NAMES, [0.25, 0.15, 0.1, 0.1, 0.1, 0.3], strict=True))
    (folder / "data" / "prior.json").write_text(json.dumps(prior))
    proc = run_cli("verify", str(folder / "cert" / "certificate.json"))
    assert proc.returncode == 1
    assert "FAIL  input prior: file ../data/prior.json has changed" in proc.stdout


def test_bad_json_and_unknown_schema_exit_2(run_cli, tmp_path, folder):
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    proc = run_cli("verify", str(bad))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "not valid JSON" in proc.stderr
    cert = folder / "cert" / "certificate.json"
    _edit(cert, lambda d: d.update(schema_version="7.0"))
    proc = run_cli("verify", str(cert))
    assert proc.returncode == 2
    assert "schema_version '7.0'" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = run_cli("verify", str(tmp_path / "absent.json"))
    assert proc.returncode == 2
    assert "does not exist" in proc.stderr


def test_in_memory_certificate_needs_numbers_only(run_cli, tmp_path):
    cert = rc.cached("multi")
    path = tmp_path / "certificate.json"
    cert.to_json(path)
    proc = run_cli("verify", str(path))
    assert proc.returncode == 1
    assert "cannot re-check the inputs" in proc.stdout
    assert "--numbers-only" in proc.stdout
    proc = run_cli("verify", "--numbers-only", str(path))
    assert proc.returncode == 0, proc.stdout
    assert "verified (numbers only)" in proc.stdout


@pytest.mark.parametrize("kind", ["multi", "single", "sampled", "sampled-mixture", "family",
                                  "trials", "comparisons", "graded", "vacuous"])  # fmt: skip
def test_numbers_only_passes_on_real_certificates_and_catches_edits(kind, tmp_path):
    cert = rc.cached(kind)
    path = tmp_path / "certificate.json"
    cert.to_json(path)
    report = verify_certificate(path, numbers_only=True)
    assert report.ok, report.failures
    data = cert.to_dict()
    data["kl"] = (data["kl"] or 0.0) + 0.01
    data["bound"] = data["bound"] - 1e-4
    path.write_text(json.dumps(data))
    assert not verify_certificate(path, numbers_only=True).ok


def test_family_split_certificate_from_the_cli_verifies(run_cli, folder):
    out = folder / "family"
    proc = run_cli("certify", str(folder / "data" / "costs.npz"), "--family", "pac-bayes,occam",
                   "--delta", "0.02", "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("verify", str(out / "certificate.json"))
    assert proc.returncode == 0, proc.stdout
    data = json.loads((out / "certificate.json").read_text())
    assert data["delta_split"] == {"pac-bayes": 0.01, "occam": 0.01}


def test_sampled_certificate_with_input_files_verifies(tmp_path):
    rng = np.random.default_rng(4)
    sampled = rc.bernoulli_costs(rng, [0.1] * 20, 100)
    path = save_costs(tmp_path / "sampled.npy", sampled)
    cert = certify_sampled(
        load_costs(path), kl=2.0, delta=0.009, delta_prime=0.001, created=rc.CREATED,
        inputs={"costs": {"path": "sampled.npy", "sha256": file_sha256(path)}},
    )  # fmt: skip
    cert.to_json(tmp_path / "certificate.json")
    report = verify_certificate(tmp_path / "certificate.json")
    assert report.ok, report.failures
    assert any(c.name == "sampled.emp_cost_bound" for c in report.checks)
    raw = bytearray(path.read_bytes())
    raw[-3] ^= 0x01
    path.write_bytes(bytes(raw))
    assert not verify_certificate(tmp_path / "certificate.json").ok


def test_numbers_only_catches_an_edited_prior(tmp_path):
    data = rc.cached("multi").to_dict()
    data["prior"][0] += 1e-3
    data["prior"][1] -= 1e-3  # still a distribution, but not the q0 the certificate hashed
    path = tmp_path / "certificate.json"
    path.write_text(json.dumps(data))
    report = verify_certificate(path, numbers_only=True)
    failed = {c.name for c in report.failures}
    assert "prior content" in failed
    assert "kl" in failed  # KL(q‖q0) no longer matches either
