"""certify(): the certificate's numbers, its special cases, coverage, JSON, and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import reference as ref

from pac_certify import (
    Certificate,
    InvalidInputError,
    certify,
    certify_sampled,
    data_splitting_baseline,
    optimize_posterior,
)
from pac_certify.certification import occam_bound
from pac_certify.costs import as_cost_matrix, save_costs

CREATED = "2026-01-01T00:00:00+00:00"


def bernoulli_costs(rng, p, n):
    return (rng.uniform(size=(len(p), n)) < np.asarray(p)[:, None]).astype(float)


def allowed_failures(delta: float, trials: int) -> float:
    return delta * trials + 3 * math.sqrt(delta * (1 - delta) * trials)


# --------------------------------------------------------------------------- coverage


def test_pac_bayes_and_occam_bounds_cover_the_true_cost():
    """Policies with known failure rates: each bound fails in at most δ (+3σ) of the trials."""
    rng = np.random.default_rng(2026)
    p = np.array([0.1, 0.15, 0.2, 0.3, 0.45])
    trials, n, delta = 1000, 50, 0.2
    prior = np.full(p.size, 1 / p.size)
    failures = {"kl": 0, "quadratic": 0, "mcallester": 0, "occam": 0, "empirical": 0}
    for _ in range(trials):
        costs = bernoulli_costs(rng, p, n)
        for objective in ("kl", "quadratic", "mcallester"):
            res = optimize_posterior(costs, delta=delta, objective=objective)
            failures[objective] += res.bound < float(res.q @ p)
        occam = occam_bound(as_cost_matrix(costs), prior, delta)
        failures["occam"] += occam["bound"] < p[occam["policy"]]
        best = int(np.argmin(costs.mean(axis=1)))
        failures["empirical"] += costs[best].mean() < p[best]  # no bound at all
    limit = allowed_failures(delta, trials)
    for kind in ("kl", "quadratic", "mcallester", "occam"):
        assert failures[kind] <= limit, (kind, failures)
    # the experiment has teeth: the raw empirical cost of the best policy is optimistic
    assert failures["empirical"] > limit


def test_single_policy_test_set_bound_covers():
    rng = np.random.default_rng(1)
    p, n, delta, trials = 0.2, 40, 0.1, 2000
    misses = 0
    for _ in range(trials):
        cert = certify(bernoulli_costs(rng, [p], n), delta=delta, bound_vs_n=False, created=CREATED)
        misses += cert.bound < p
    assert misses <= allowed_failures(delta, trials)
    assert misses > 0  # Clopper–Pearson is not absurdly conservative at δ = 0.1


# --------------------------------------------------------------------------- numbers


@pytest.fixture
def costs():
    rng = np.random.default_rng(0)
    return bernoulli_costs(rng, [0.1, 0.12, 0.3, 0.3, 0.5, 0.05], 200)


def test_default_certificate_is_the_papers(costs):
    cert = certify(costs, delta=0.01, objective="quadratic", created=CREATED)
    res = optimize_posterior(costs, delta=0.01, objective="quadratic")
    assert cert.bound == res.bounds["kl"]  # the smallest kind at the same q and δ
    assert cert.bound_kind == "pac-bayes-kl"
    assert cert.delta_split == {"pac-bayes": 0.01}
    assert np.allclose(cert.q, res.q)
    assert cert.bounds["pac-bayes-quadratic"]["bound"] == res.bounds["quadratic"]
    assert cert.occam is None  # not paid for in δ: not computed, never shown beside B
    assert "With probability at least 0.99" in cert.guarantee
    assert "success rate of at least" in cert.guarantee


def test_family_option_splits_delta(costs):
    cert = certify(costs, delta=0.02, family=("pac-bayes", "occam"), created=CREATED)
    assert cert.delta_split == {"pac-bayes": 0.01, "occam": 0.01}
    pac = optimize_posterior(costs, delta=0.01).bounds["kl"]
    k = costs.sum(axis=1).astype(int)
    occ = min(float(ref.binomial_tail_inv(int(ki), 200, 0.01 / 6)) for ki in k)
    assert cert.bound == pytest.approx(min(pac, occ), abs=1e-9)
    assert cert.bound >= min(pac, occ) - 1e-15
    assert cert.occam["role"] == "competes (δ split)"


def test_occam_bound_matches_mpmath(costs):
    cm = as_cost_matrix(costs)
    out = occam_bound(cm, np.full(6, 1 / 6), 0.05)
    k = int(costs[out["policy"]].sum())
    expected = ref.binomial_tail_inv(k, 200, 0.05 / 6)
    assert out["bound"] >= expected
    assert out["bound"] - expected < 1e-9


def test_single_policy_is_the_exact_test_set_bound():
    row = np.zeros((1, 100))
    row[0, :3] = 1
    cert = certify(row, delta=0.01, created=CREATED)
    assert cert.bound_kind == "binomial"
    expected = ref.binomial_tail_inv(3, 100, 0.01)
    assert cert.bound >= expected
    assert cert.bound - expected < 1e-9
    assert "one fixed policy" in cert.theorem
    graded = certify(np.full((1, 50), 0.25), delta=0.05, created=CREATED)
    assert graded.bound_kind == "kl-chernoff"
    expected = ref.kl_inv_upper(0.25, ref.mp.log(1 / ref.mp.mpf(0.05)) / 50)
    assert graded.bound >= expected
    assert graded.bound - expected < 1e-9


def test_validation_evidence(costs):
    rng = np.random.default_rng(9)
    held = bernoulli_costs(rng, [0.1, 0.12, 0.3, 0.3, 0.5, 0.05], 500)
    cert = certify(costs, delta=0.01, validation_costs=held, created=CREATED)
    v = cert.validation
    assert v["n_test"] == 500
    assert v["emp_cost"] == pytest.approx(float(np.asarray(cert.q) @ held.mean(axis=1)))
    assert v["lower"] <= v["emp_cost"] <= v["upper"]
    assert v["consistent"] == (v["lower"] <= cert.bound)


def test_hardware_trials_29_of_30(costs):
    trials = np.zeros(30)
    trials[0] = 1
    cert = certify(costs, delta=0.01, validation_trials=trials, created=CREATED)
    v = cert.validation
    assert v["failures"] == 1
    assert v["success_rate"] == pytest.approx(29 / 30)
    assert v["upper"] >= ref.binomial_tail_inv(1, 30, 0.005)


def test_diagnostics_count_duplicates_and_uninformative_envs():
    base = np.zeros((4, 10))
    base[0, :5] = 1
    base[1, :5] = 1  # duplicate of row 0
    base[2, 5:] = 1
    base[3, 5:] = 1  # duplicate of row 2
    base = np.concatenate([base, np.ones((4, 30))], axis=1)  # 30 envs where everyone fails
    cert = certify(base, delta=0.1, created=CREATED)
    d = cert.diagnostics
    assert d["distinct_rows"] == 2
    assert d["identical_env_fraction"] == pytest.approx(30 / 40)
    assert any("same cost" in w for w in d["warnings"])
    assert 1.0 <= d["effective_policies"] <= 4.0


def test_vacuous_certificate_says_so():
    cert = certify(np.ones((3, 5)), delta=0.01, created=CREATED)
    assert cert.vacuous
    assert cert.bound == 1.0
    assert "vacuous" in cert.guarantee
    assert any("vacuous" in w for w in cert.diagnostics["warnings"])
    assert len(cert.inputs["prior"]["content_sha256"]) == 64


def test_bound_vs_n_curve_is_decreasing_on_average(costs):
    cert = certify(costs, delta=0.01, created=CREATED)
    ns = [p["n_envs"] for p in cert.bound_vs_n]
    assert ns == sorted(ns)
    assert ns[-1] == 200
    assert cert.bound_vs_n[-1]["bound"] == pytest.approx(cert.bound, abs=1e-12)
    assert cert.bound_vs_n[0]["bound"] > cert.bound_vs_n[-1]["bound"]


def test_sampled_posterior_certificate():
    rng = np.random.default_rng(4)
    sampled = bernoulli_costs(rng, [0.1] * 20, 100)  # L = 20 sampled policies on N = 100 envs
    cert = certify_sampled(sampled, kl=2.0, delta=0.009, delta_prime=0.001, created=CREATED)
    assert cert.delta == pytest.approx(0.01)
    assert cert.delta_split == {"pac-bayes": 0.009, "sample-convergence": 0.001}
    emp = sampled.mean()
    emp_bound = ref.kl_inv_upper(emp, ref.mp.log(2 / ref.mp.mpf(0.001)) / 20)
    assert cert.sampled["emp_cost_bound"] >= emp_bound
    expected = ref.pac_bayes_kl(emp_bound, 2.0, 100, 0.009)
    assert cert.bound >= expected
    assert cert.bound - expected < 1e-8
    with pytest.raises(InvalidInputError, match="delta_prime"):
        certify_sampled(sampled, kl=1.0, delta=0.01, delta_prime=0.0)


def test_data_splitting_baseline(costs):
    out = data_splitting_baseline(costs[:, 100:], n_prior_envs=100, delta=0.01)
    assert out["n_envs_total"] == 200
    assert out["n_envs_bound"] == 100
    direct = optimize_posterior(costs[:, 100:], delta=0.01).bounds["kl"]
    assert out["bound"] == direct


def test_json_round_trip_is_exact_and_reproducible(costs, tmp_path):
    cert = certify(costs, delta=0.01, created=CREATED)
    text = cert.to_json()
    data = json.loads(text)
    for key in ("bound", "emp_cost", "kl", "q", "delta", "n_envs", "m", "schema_version"):
        assert key in data
    assert isinstance(data["bound"], float)
    back = Certificate.from_dict(data)
    assert back.to_dict() == data
    again = certify(costs, delta=0.01, created=CREATED)
    assert again.to_json() == text  # no wall-clock time inside: byte-identical


def test_unknown_schema_version_is_refused(costs):
    data = certify(costs, delta=0.01, created=CREATED).to_dict()
    data["schema_version"] = "99"
    with pytest.raises(InvalidInputError, match="schema_version"):
        Certificate.from_dict(data)


def test_bad_certify_arguments(costs):
    with pytest.raises(InvalidInputError, match="family"):
        certify(costs, family=("occam",))
    with pytest.raises(InvalidInputError, match="family"):
        certify(costs, family=("pac-bayes", "vc"))
    with pytest.raises(InvalidInputError, match="validation_costs"):
        certify(costs, validation_costs=np.zeros((2, 5)))
    with pytest.raises(InvalidInputError, match="delta"):
        certify(costs, delta=1.5)


# --------------------------------------------------------------------------- CLI


def test_cli_certify_summary_and_json(run_cli, costs, tmp_path):
    path = save_costs(tmp_path / "costs.csv", as_cost_matrix(costs))
    proc = run_cli("certify", str(path), "--delta", "0.01")
    assert proc.returncode == 0, proc.stderr
    assert "bound B =" in proc.stdout
    assert "effective policies" in proc.stdout
    proc = run_cli("certify", str(path), "--json", "--objective", "quadratic")
    data = json.loads(proc.stdout)
    assert {"bound", "emp_cost", "kl", "q"} <= set(data)
    expected = optimize_posterior(costs, delta=0.01, objective="quadratic").bounds["kl"]
    assert data["bound"] == pytest.approx(expected, abs=1e-12)


def test_cli_writes_certificate_with_relative_inputs(run_cli, costs, tmp_path):
    path = save_costs(tmp_path / "costs.npy", as_cost_matrix(costs))
    out = tmp_path / "cert"
    proc = run_cli("certify", str(path), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "certificate.json").read_text())
    assert data["inputs"]["costs"]["path"] == "../costs.npy"
    assert len(data["inputs"]["costs"]["sha256"]) == 64


@pytest.mark.parametrize(
    ("content", "args", "fragment"),
    [
        ("0,1\n0.5,nan\n", (), "finite"),
        ("0,1\n0.5,1.5\n", (), "[0, 1]"),
        ("0,1\n0.5,1\n", ("--delta", "0"), "delta"),
        ("0,1\n0.5,1\n", ("--delta", "abc"), "invalid float value"),
    ],
)
def test_cli_certify_bad_input(run_cli, tmp_path, content, args, fragment):
    (tmp_path / "c.csv").write_text(content)
    proc = run_cli("certify", str(tmp_path / "c.csv"), *args)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert fragment in lines[0]
    assert "Traceback" not in proc.stderr


def test_cli_missing_file(run_cli, tmp_path):
    proc = run_cli("certify", str(tmp_path / "missing.npy"))
    assert proc.returncode == 2
    assert "does not exist" in proc.stderr


def test_sampled_certificate_with_per_env_draws_and_mixture_weights():
    rng = np.random.default_rng(8)
    draws = bernoulli_costs(rng, [0.1] * 2, 150)  # 2 repetitions × N = 150, one draw each
    q, prior = np.array([0.7, 0.2, 0.1]), np.full(3, 1 / 3)
    kl = float(ref.kl_categorical(q, prior)) + 1e-12
    cert = certify_sampled(
        draws, kl=kl, delta=0.009, delta_prime=0.001, per_env_draws=True, q=q, prior=prior
    )
    assert cert.sampled["n_samples"] == 300
    assert cert.m == 3
    assert cert.q == pytest.approx(tuple(q))
    emp_bound = ref.kl_inv_upper(draws.mean(), ref.mp.log(2 / ref.mp.mpf(0.001)) / 300)
    assert cert.sampled["emp_cost_bound"] >= emp_bound
    expected = ref.pac_bayes_kl(emp_bound, kl, 150, 0.009)
    assert cert.bound >= expected
    assert cert.bound - expected < 1e-8
    with pytest.raises(InvalidInputError, match="below KL"):
        certify_sampled(draws, kl=0.01, delta=0.01, delta_prime=0.01, q=q, prior=prior)


def test_cli_hardware_trials_are_reported_and_verify(run_cli, costs, tmp_path):
    path = save_costs(tmp_path / "costs.npy", as_cost_matrix(costs))
    (tmp_path / "trials.csv").write_text(",".join(["0"] * 29 + ["1"]) + "\n")  # 29 of 30
    out = tmp_path / "cert"
    proc = run_cli(
        "certify", str(path), "--trials", str(tmp_path / "trials.csv"), "--out", str(out)
    )
    assert proc.returncode == 0, proc.stderr
    v = json.loads((out / "certificate.json").read_text())["validation"]
    assert v["failures"] == 1
    assert v["n_test"] == 30
    assert v["upper"] >= ref.binomial_tail_inv(1, 30, 0.005)
    assert run_cli("verify", "--accept-asserted", str(out / "certificate.json")).returncode == 0
