"""pac-certify verify: a folder written by the CLI verifies; every kind of tampering is caught
and named; in-memory certificates need --numbers-only; bad files exit 2."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import report_certificates as rc

from pac_certify import InvalidInputError, certify_sampled
from pac_certify.cli import main
from pac_certify.costs import as_cost_matrix, file_sha256, load_costs, save_costs
from reports.schema import load_schema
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
    cert = str(folder / "cert" / "certificate.json")
    proc = run_cli("verify", cert)
    # everything re-derived from the files; only the prior-before-data premise is asserted
    assert proc.returncode == 3, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[-1].startswith("verified except asserted claims (inputs and numbers): ")
    assert "only asserted: prior fixed before the data;" in lines[-1]
    assert "|Δ| ≤ 1e-09 absolute" in lines[-1]
    names = [line.split(":")[0].split(maxsplit=1)[1] for line in lines[:-1]]
    expected = ["input costs", "input prior", "input validation", "bound", "q", "bounds"]
    expected += ["per_policy", "validation", "occam", "bound_vs_n", "kl", "emp_cost", "schema"]
    for name in expected:
        assert name in names, name
    claims = [line for line in lines[:-1] if not line.startswith(("ok", "FAIL"))]
    assert [c.split(":")[0] for c in claims] == ["ASSERTED  prior fixed before the data"]
    assert "--accept-asserted" in proc.stderr
    proc = run_cli("verify", "--accept-asserted", cert)
    assert proc.returncode == 0, proc.stdout
    assert proc.stdout.splitlines()[-1].startswith("verified (inputs and numbers): all ")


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
    assert proc.returncode == 3, proc.stdout  # the inputs themselves are only asserted
    assert "ASSERTED  inputs: numbers only" in proc.stdout
    proc = run_cli("verify", "--numbers-only", "--accept-asserted", str(path))
    assert proc.returncode == 0, proc.stdout
    assert "verified (numbers only)" in proc.stdout


@pytest.mark.parametrize("kind", ["multi", "single", "sampled", "sampled-mixture", "family",
                                  "trials", "comparisons", "graded", "vacuous"])  # fmt: skip
def test_numbers_only_passes_on_real_certificates_and_catches_edits(kind, tmp_path):
    cert = rc.cached(kind)
    path = tmp_path / "certificate.json"
    cert.to_json(path)
    report = verify_certificate(path, numbers_only=True)
    assert not report.failures, report.failures
    assert "inputs" in {c.name for c in report.asserted_claims}
    assert report.exit_status == 3
    assert verify_certificate(path, numbers_only=True, accept_asserted=True).ok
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
    proc = run_cli("verify", "--accept-asserted", str(out / "certificate.json"))
    assert proc.returncode == 0, proc.stdout
    assert "ok    occam:" in proc.stdout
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
    assert not report.failures, report.failures
    # the KL of a continuous posterior is the caller's word: nothing in the matrix shows it
    assert {c.name for c in report.asserted_claims} == {"kl", "prior fixed before the data"}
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


# --------------------------------------------------------------------------- one-sided bounds


def _lower_bound_consistently(d, by):
    """B and its bounds entry lowered together, as a forger who wants both to agree would."""
    kind = d["bound_kind"]
    d["bound"] -= by
    d["bounds"][kind]["bound"] -= by


@pytest.mark.parametrize("numbers_only", [False, True])
def test_a_bound_below_the_recomputed_one_fails_whatever_the_tolerance(folder, numbers_only):
    cert = folder / "cert" / "certificate.json"
    _edit(cert, lambda d: _lower_bound_consistently(d, 9.9e-10))
    for tolerance in (1e-9, 1.0):
        report = verify_certificate(cert, numbers_only=numbers_only, tolerance=tolerance)
        assert report.exit_status == 1
        below = [c for c in report.failures if "below the recomputed" in c.detail]
        assert below, [c.line() for c in report.failures]
        assert "whatever the tolerance" in below[0].detail


def test_a_bound_above_the_recomputed_one_by_more_than_the_tolerance_is_reported(folder):
    cert = folder / "cert" / "certificate.json"
    _edit(cert, lambda d: _lower_bound_consistently(d, -1e-6))  # raised: conservative
    report = verify_certificate(cert)
    assert report.exit_status == 1
    assert any("|Δ| = 1e-06 > 1e-09" in c.detail for c in report.failures)
    assert verify_certificate(cert, tolerance=1e-5, accept_asserted=True).ok


def test_a_lower_interval_end_above_the_recomputed_one_fails(folder):
    cert = folder / "cert" / "certificate.json"
    _edit(cert, lambda d: d["validation"].update(lower=d["validation"]["lower"] + 1e-12))
    report = verify_certificate(cert, numbers_only=True, tolerance=1.0)
    assert any("a lower end may never be higher" in c.detail for c in report.failures)


# --------------------------------------------------------------------------- structure


REQUIRED = sorted(load_schema()["required"])
OPTIONAL = sorted(set(load_schema()["properties"]) - set(REQUIRED))


def test_the_schema_requires_every_section_but_the_deployment_record():
    """``deployment`` came after schema 1.0 was first written: older certificates lack it."""
    assert OPTIONAL == ["deployment"]
    assert set(REQUIRED) | set(OPTIONAL) == set(rc.cached("multi").to_dict())


@pytest.mark.parametrize("key", REQUIRED)
def test_a_missing_section_is_a_clear_failure(tmp_path, key):
    data = rc.cached("multi").to_dict()
    del data[key]
    path = tmp_path / "certificate.json"
    path.write_text(json.dumps(data))
    if key == "schema_version":
        with pytest.raises(InvalidInputError, match="schema_version"):
            verify_certificate(path)
        return
    for numbers_only in (False, True):
        report = verify_certificate(path, numbers_only=numbers_only)
        assert report.exit_status == 1
        assert report.failures[0].name == "schema"
        assert f"'{key}' is a required property" in report.failures[0].detail


def test_a_certificate_without_the_deployment_record_still_verifies(tmp_path):
    data = rc.cached("multi").to_dict()
    del data["deployment"]
    path = tmp_path / "certificate.json"
    path.write_text(json.dumps(data))
    report = verify_certificate(path, numbers_only=True, accept_asserted=True)
    assert report.ok, [c.line() for c in report.failures]


@pytest.mark.parametrize(
    ("change", "where"),
    [
        (lambda d: d.update(validation={}), "validation"),
        (lambda d: d["bounds"]["pac-bayes-kl"].pop("inputs"), "bounds.pac-bayes-kl"),
        (lambda d: d.update(q="0.5"), "q"),
        (lambda d: d["per_policy"]["upper"].__setitem__(0, None), "per_policy.upper[0]"),
        (lambda d: d.update(inputs=[]), "inputs"),
        (lambda d: d.update(comparisons={"data_splitting": {"bound": 0.1}}),
         "comparisons.data_splitting"),
    ],
)  # fmt: skip
def test_a_malformed_section_is_a_clear_failure(capsys, tmp_path, change, where):
    data = rc.cached("multi").to_dict()
    change(data)
    path = tmp_path / "certificate.json"
    path.write_text(json.dumps(data))
    assert main(["verify", "--numbers-only", str(path)]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert f"FAIL  schema: does not match schema 1.0: {where}" in out


def test_unknown_keys_are_listed_as_asserted_claims(tmp_path):
    data = rc.cached("multi").to_dict()
    data["certified_by"] = "a reputable lab"
    data["bounds"]["pac-bayes-kl"]["note"] = "tight"
    path = tmp_path / "certificate.json"
    path.write_text(json.dumps(data))
    report = verify_certificate(path, numbers_only=True)
    assert not report.failures
    (claim,) = [c for c in report.asserted_claims if c.name == "unknown fields"]
    assert "certified_by" in claim.detail
    assert "bounds.pac-bayes-kl.note" in claim.detail


# --------------------------------------------------------------------------- sampled


def _sampled_folder(tmp_path, **kwargs):
    rng = np.random.default_rng(4)
    path = save_costs(tmp_path / "sampled.npy", rc.bernoulli_costs(rng, [0.3] * 20, 300))
    cert = certify_sampled(
        load_costs(path), delta=0.009, delta_prime=0.001, created=rc.CREATED,
        inputs={"costs": {"path": "sampled.npy", "sha256": file_sha256(path)}}, **kwargs,
    )  # fmt: skip
    cert.to_json(tmp_path / "certificate.json")
    return cert, tmp_path / "certificate.json"


def test_sampled_forgeries_without_a_run_folder_are_flagged_as_asserted(tmp_path):
    """The issue's forgeries of a sampled certificate made through the API (no run folder):
    they cannot be disproved from the sampled matrix, so verify must not pass them as proven."""
    honest, path = _sampled_folder(tmp_path, kl=2.0, q=[0.5, 0.3, 0.2], prior=[1 / 3] * 3)
    # prior := q and kl := 0, every derived number regenerated: a lower bound
    forged, _ = _sampled_folder(tmp_path, kl=0.0, q=[0.5, 0.3, 0.2], prior=[0.5, 0.3, 0.2])
    assert forged.bound < honest.bound
    report = verify_certificate(path)
    assert not report.failures
    assert report.exit_status == 3
    assert "kl" in {c.name for c in report.asserted_claims}
    # per_env_draws flipped to true: n_samples 20 → 6000
    flipped, _ = _sampled_folder(tmp_path, kl=2.0, per_env_draws=True)
    assert flipped.sampled["n_samples"] == 6000
    report = verify_certificate(path)
    assert {"kl", "sampled.per_env_draws"} <= {c.name for c in report.asserted_claims}
    assert report.exit_status == 3
    # and a flip in the JSON alone (not regenerated) fails outright
    _edit(path, lambda d: d["sampled"].update(per_env_draws=False))
    assert verify_certificate(path).exit_status == 1


# --------------------------------------------------------------------------- bound families


def _graded(tmp_path):
    rng = np.random.default_rng(0)
    costs = np.round(np.clip(rng.uniform(0, 1, (5, 200)) * rng.uniform(0.2, 1, (5, 1)), 0, 1) * 12)
    return save_costs(
        tmp_path / "graded.npz", as_cost_matrix(costs / 12, policy_names=list("abcde"))
    )


@pytest.mark.parametrize(
    "family", ["auto", "pac-bayes,split-kl", "pac-bayes,bernstein", "pac-bayes,occam,split-kl"]
)
def test_certificates_of_every_bound_family_verify_and_a_lowered_one_fails(tmp_path, family):
    costs = _graded(tmp_path)
    grid = [] if family == "auto" else ["--cost-grid", "uniform:12"]
    out = tmp_path / "cert"
    assert main(["certify", str(costs), "--family", family, *grid, "--out", str(out)]) == 0
    path = out / "certificate.json"
    report = verify_certificate(path)
    assert not report.failures, [c.line() for c in report.failures]
    claims = {c.name: c.detail for c in report.asserted_claims}
    if family == "auto":  # the grid was inferred from the data: the certificate says so
        assert "cost grid inferred from the data" in claims["assumption"]
    else:
        assert "assumption" not in claims
    _edit(path, lambda d: _lower_bound_consistently(d, 1e-12))
    report = verify_certificate(path, numbers_only=True, tolerance=1.0)
    assert any("below the recomputed" in c.detail for c in report.failures)
