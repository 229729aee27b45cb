"""Deployment semantics: what B covers, the single policy a certificate names, the best single
policy's bound on the same PAC-Bayes event, and drawing policies from q."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import reference as ref

from pac_certify import InvalidInputError, certify
from pac_certify.costs import as_cost_matrix, save_costs
from pac_certify.deployment import point_mass_kl, single_policy_bounds

CREATED = "2026-01-01T00:00:00+00:00"
RATES = np.array([0.1, 0.12, 0.3, 0.3, 0.5, 0.05])
NAMES = ["ppo-1", "ppo-2", "sac-1", "sac-2", "bc", "ppo-3"]


def bernoulli_costs(rng, p, n):
    return (rng.uniform(size=(len(p), n)) < np.asarray(p)[:, None]).astype(float)


@pytest.fixture(scope="module")
def costs():
    return bernoulli_costs(np.random.default_rng(0), RATES, 200)


def test_single_policy_bounds_match_mpmath(costs):
    prior = np.array([0.3, 0.2, 0.2, 0.1, 0.1, 0.1])
    values = single_policy_bounds(as_cost_matrix(costs), prior, 0.01)
    for i, value in enumerate(values):
        emp = int(costs[i].sum()) / ref.mp.mpf(200)
        expected = ref.pac_bayes_kl(emp, -ref.mp.log(ref.mp.mpf(float(prior[i]))), 200, 0.01)
        assert value >= expected  # never optimistic
        assert value - expected < 1e-9


def test_point_mass_kl_is_minus_log_prior_rounded_up():
    prior = np.array([0.5, 0.25, 0.25, 0.0])
    kl = point_mass_kl(prior)
    for k, w in zip(kl[:3], prior[:3], strict=True):
        exact = -ref.mp.log(ref.mp.mpf(float(w)))
        assert exact <= k < exact + 1e-15
    assert math.isinf(kl[3])
    assert point_mass_kl(np.array([1.0])).tolist() == [0.0]


def test_single_policy_bounds_hold_simultaneously():
    """Monte Carlo: on a fraction ≥ 1 − δ of draws, C(π_i) ≤ B_i for *every* i at once, so
    choosing the policy to deploy after seeing the data is covered."""
    rng = np.random.default_rng(12)
    p = np.array([0.1, 0.15, 0.2, 0.3, 0.45])
    prior = np.full(p.size, 1 / p.size)
    trials, n, delta = 2000, 50, 0.2
    misses = 0
    for _ in range(trials):
        values = single_policy_bounds(as_cost_matrix(bernoulli_costs(rng, p, n)), prior, delta)
        misses += bool(np.any(values < p))
    allowed = delta * trials + 3 * math.sqrt(delta * (1 - delta) * trials)
    assert misses <= allowed
    naive = 0  # teeth: each policy's raw empirical cost fails far more often
    for _ in range(200):
        naive += bool(np.any(bernoulli_costs(rng, p, n).mean(axis=1) < p))
    assert naive / 200 > delta


def test_mixture_certificate_explains_how_to_deploy(costs):
    cert = certify(costs, delta=0.01, policy_names=NAMES, created=CREATED)
    dep = cert.deployment
    assert dep["mode"] == "mixture"
    assert "on average over the random draw of a policy from q for each deployment" in (
        cert.guarantee
    )
    values = single_policy_bounds(as_cost_matrix(costs), np.full(6, 1 / 6), 0.01)
    best = int(np.argmin(values))
    assert dep["best_single"]["policy"] == best
    assert dep["best_single"]["policy_name"] == NAMES[best]
    assert dep["best_single"]["bound"] == values[best]
    assert dep["best_single"]["kl"] == pytest.approx(math.log(6))
    # q minimises the kl bound over every posterior, point masses included
    assert cert.bound <= dep["best_single"]["bound"] + 1e-12
    top = int(np.argmax(cert.q))
    assert dep["top_weighted"]["policy"] == top
    assert "not covered by B" in dep["warning"]
    assert NAMES[top] in dep["warning"]
    assert f"deploy {NAMES[best]!r} every time" in dep["statement"]


def test_occam_certificate_names_its_policy_and_records_its_kl(costs):
    """The issue's case: when Occam wins, kl was 0.0 and the policy unnamed."""
    prior = np.array([0.05, 0.05, 0.05, 0.05, 0.05, 0.75])
    cert = certify(
        costs, prior=prior, delta=0.02, family=("pac-bayes", "occam"), policy_names=NAMES,
        created=CREATED,
    )  # fmt: skip
    assert cert.bound_kind == "occam"
    i = cert.occam["policy"]
    assert cert.q[i] == 1.0
    assert cert.kl == pytest.approx(-math.log(prior[i]), rel=1e-15)
    assert cert.kl >= -math.log(prior[i])
    assert cert.deployment == {
        "mode": "single",
        "policy": i,
        "policy_name": NAMES[i],
        "prior_weight": prior[i],
        "kl": cert.kl,
        "emp_cost": costs[i].mean(),
        "bound": cert.bound,
        "statement": cert.deployment["statement"],
    }
    assert f"deploying the policy {NAMES[i]!r} every time" in cert.guarantee
    assert "on average" not in cert.guarantee


def test_one_policy_certificate_names_it():
    row = np.zeros((1, 100))
    row[0, :3] = 1
    cert = certify(row, delta=0.01, policy_names=["the-one"], created=CREATED)
    assert cert.deployment["mode"] == "single"
    assert cert.deployment["policy_name"] == "the-one"
    assert cert.deployment["kl"] == 0.0
    assert "deploying the policy 'the-one' every time" in cert.guarantee


def test_bounds_table_no_longer_says_b_is_the_smallest_when_occam_won(costs):
    from reports.context import build_context

    prior = np.array([0.05, 0.05, 0.05, 0.05, 0.05, 0.75])
    cert = certify(costs, prior=prior, delta=0.02, family=("pac-bayes", "occam"), created=CREATED)
    roles = [row["role"] for row in build_context(cert)["bounds_table"]]
    assert not any("B is the smallest" in r for r in roles)
    mixture = certify(costs, delta=0.01, created=CREATED)
    roles = [row["role"] for row in build_context(mixture)["bounds_table"]]
    assert sum("B is the smallest" in r for r in roles) == 2  # the other two PAC-Bayes kinds
    # an Occam bound that was not paid for in δ is not shown beside B at all (issue 16)
    labels = [row["label"] for row in build_context(mixture)["bounds_table"]]
    assert not any("Occam" in label for label in labels), labels


def test_sample_draws_from_q(costs):
    cert = certify(costs, delta=0.01, policy_names=NAMES, created=CREATED)
    draws = cert.sample(np.random.default_rng(0), 20000, as_index=True)
    freq = np.bincount(draws, minlength=6) / 20000
    sigma = np.sqrt(np.asarray(cert.q) * (1 - np.asarray(cert.q)) / 20000)
    assert np.all(np.abs(freq - np.asarray(cert.q)) <= 5 * sigma + 1e-12)
    assert cert.sample(3, 5) == cert.sample(np.random.default_rng(3), 5)  # seeded: repeatable
    assert isinstance(cert.sample(1), str)
    assert cert.sample(1) in NAMES
    with pytest.raises(InvalidInputError, match="size"):
        cert.sample(0, -1)


def test_cli_sample_and_certify_summary(run_cli, costs, tmp_path):
    path = save_costs(tmp_path / "costs.csv", as_cost_matrix(costs, policy_names=NAMES))
    proc = run_cli("certify", str(path), "--out", str(tmp_path / "cert"))
    assert proc.returncode == 0, proc.stderr
    assert "deploy: draw a policy from q for each deployment" in proc.stdout
    assert "not covered by B" in proc.stdout
    cert_path = str(tmp_path / "cert" / "certificate.json")
    proc = run_cli("sample", cert_path, "--size", "5", "--seed", "7")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 5
    assert set(lines) <= set(NAMES)
    assert "--seed 7" in proc.stderr
    again = run_cli("sample", cert_path, "--size", "5", "--seed", "7", "--json")
    assert json.loads(again.stdout) == lines
    bad = run_cli("sample", cert_path, "--size", "-2")
    assert bad.returncode == 2
    assert "--size" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_deployment_section_in_the_documents(costs):
    cert = certify(costs, delta=0.01, policy_names=NAMES, created=CREATED)
    html, md = cert.to_html(), cert.to_markdown()
    assert '<section id="deployment">' in html
    assert "## How to deploy" in md
    best = cert.deployment["best_single"]["policy_name"]
    assert f"Always deploy policy {best} (the best single policy)" in md
    assert md.index("## How to deploy") < md.index("## The numbers")


def test_with_occam_in_the_family_its_best_policy_is_offered_when_smaller():
    """δ split between PAC-Bayes and Occam: both events are covered at total 1 − δ, so the best
    single policy is the one with the smaller of its two bounds. Identical graded rows: the
    mixture (KL = 0 at q0) beats Occam, whose single-policy bound beats B_i (KL = log m)."""
    row = np.random.default_rng(0).integers(0, 5, size=(1, 400)) / 8
    costs = np.repeat(row, 50, axis=0)
    cert = certify(costs, delta=0.02, family=("pac-bayes", "occam"), created=CREATED)
    assert cert.bound_kind == "pac-bayes-kl"
    pac = single_policy_bounds(as_cost_matrix(costs), np.full(50, 1 / 50), 0.01)
    assert cert.occam["bound"] < pac.min()
    best = cert.deployment["best_single"]
    assert (best["kind"], best["bound"], best["delta"]) == ("occam", cert.occam["bound"], 0.01)
    assert "each bound family holds its own share of δ" in cert.deployment["statement"]
    rows = build_context_rows(cert)
    assert any("its Occam bound, at its own share of δ" in r["covered"] for r in rows)


def build_context_rows(cert):
    from reports.context import build_context

    return build_context(cert)["deployment"]["rows"]
