"""optimize_posterior: exact vs REP, global optimality, honesty of the reported numbers."""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref

from pac_certify import InvalidInputError, bounds, optimize_posterior
from pac_certify.gibbs import GibbsFamily, solve_exact
from pac_certify.posterior import posterior_at

BOUND_FNS = {
    "kl": bounds.pac_bayes_kl,
    "quadratic": bounds.pac_bayes_quadratic,
    "mcallester": bounds.pac_bayes_mcallester,
}


def random_costs(rng, m, n, *, binary=True):
    p = rng.uniform(0.05, 0.6, size=m)
    if binary:
        return (rng.uniform(size=(m, n)) < p[:, None]).astype(float)
    return np.clip(rng.beta(2, 5, size=(m, n)) + p[:, None] - 0.3, 0.0, 1.0)


def bound_at(q, costs, prior, delta, objective="kl"):
    """The bound certified by an arbitrary q, with the library's bound functions."""
    emp = float(np.clip(q @ costs.mean(axis=1), 0, 1))
    return float(BOUND_FNS[objective](emp, bounds.kl_categorical(q, prior), costs.shape[1], delta))


@pytest.mark.parametrize("m", [1, 2, 10, 50, 500])
@pytest.mark.parametrize("objective", ["kl", "quadratic", "mcallester"])
def test_exact_agrees_with_rep(m, objective):
    rng = np.random.default_rng(m)
    costs = random_costs(rng, m, 150)
    exact = optimize_posterior(costs, delta=0.01, objective=objective)
    rep = optimize_posterior(costs, delta=0.01, objective=objective, solver="rep")
    assert rep.status == "optimal"
    assert abs(exact.bound - rep.bound) <= 1e-6
    assert exact.bound <= rep.bound + 1e-9  # the exact search is the global minimum
    assert exact.solver == "exact"
    assert rep.solver == "rep"


def test_exact_agrees_with_rep_nonbinary_and_nonuniform_prior():
    rng = np.random.default_rng(7)
    costs = random_costs(rng, 30, 80, binary=False)
    prior = rng.dirichlet(np.ones(30) * 0.5)
    exact = optimize_posterior(costs, prior=prior, delta=0.05)
    rep = optimize_posterior(costs, prior=prior, delta=0.05, solver="rep")
    assert abs(exact.bound - rep.bound) <= 1e-6


@pytest.mark.parametrize("objective", ["kl", "quadratic", "mcallester"])
def test_no_simplex_point_beats_the_exact_bound(objective):
    rng = np.random.default_rng(3)
    m, delta = 12, 0.01
    costs = random_costs(rng, m, 60)
    prior = rng.dirichlet(np.ones(m))
    best = optimize_posterior(costs, prior=prior, delta=delta, objective=objective).bound
    candidates = [rng.dirichlet(np.ones(m) * a) for a in (0.05, 0.3, 1.0, 5.0) for _ in range(500)]
    candidates += list(np.eye(m))  # every point mass
    values = [bound_at(q, costs, prior, delta, objective) for q in candidates]
    assert min(values) >= best - 1e-12


def test_search_is_global_for_a_non_unimodal_objective():
    """A bound increasing in both arguments but with several local minima along the frontier."""
    rng = np.random.default_rng(11)
    means = rng.uniform(0.1, 0.9, size=40)
    prior = np.full(40, 1 / 40)

    def objective(emp, kl):
        emp, kl = np.asarray(emp), np.asarray(kl)
        return emp + 0.03 * kl + 0.05 * np.floor(12 * emp) / 12  # increasing, not quasiconvex

    solution = solve_exact(means, prior, objective, concave=False, atol=1e-7, max_evaluations=4000)
    family = GibbsFamily.build(means, prior)
    dense = np.concatenate([[0.0], np.geomspace(1e-4, 1e5, 20000)])
    values = [p.value for p in family.points(dense, objective)]
    assert solution.search.converged
    assert solution.search.best.value <= min(values) + 1e-7


def test_reported_numbers_are_honest_against_mpmath():
    rng = np.random.default_rng(5)
    m, n, delta = 25, 300, 0.02
    costs = random_costs(rng, m, n)
    prior = rng.dirichlet(np.ones(m))
    for objective in ("kl", "quadratic", "mcallester"):
        res = optimize_posterior(costs, prior=prior, delta=delta, objective=objective)
        q = [float(v) for v in res.q]
        row_means = [ref.mp.fsum(row.tolist()) / n for row in costs]
        emp = ref.dot(q, row_means) / ref.mp.fsum(q)
        kl = ref.kl_categorical(q, prior)
        assert res.emp_cost >= emp
        assert res.emp_cost - emp < 1e-14
        assert res.kl >= kl
        assert res.kl - kl < 1e-11
        for kind, fn in ref.PAC_BAYES.items():
            exact = fn(emp, kl, n, delta)
            assert res.bounds[kind] >= exact, kind  # never optimistic
            assert res.bounds[kind] - exact < 1e-9, kind  # and not sloppy
        assert res.bound == res.bounds[objective]
        assert res.bounds["kl"] <= res.bounds["quadratic"]
        assert res.bounds["kl"] <= res.bounds["mcallester"]


def test_vector_of_means_matches_matrix():
    rng = np.random.default_rng(2)
    costs = random_costs(rng, 8, 40)
    a = optimize_posterior(costs, delta=0.1)
    b = optimize_posterior(costs.mean(axis=1), n_envs=40, delta=0.1)
    assert abs(a.bound - b.bound) < 1e-12
    assert np.allclose(a.q, b.q, atol=1e-12)


def test_all_zero_costs_keep_the_prior():
    prior = np.array([0.5, 0.3, 0.2])
    res = optimize_posterior(np.zeros((3, 50)), prior=prior, delta=0.01)
    assert np.allclose(res.q, prior)
    assert res.kl < 1e-15
    assert res.bound == pytest.approx(float(ref.kl_inv_upper(0, ref.budget(0, 50, 0.01))), abs=1e-9)


def test_all_one_costs_are_vacuous():
    res = optimize_posterior(np.ones((4, 20)), delta=0.01)
    assert res.bound == 1.0
    assert res.vacuous


def test_ties_share_weight_in_proportion_to_the_prior():
    costs = np.array([[0, 0, 0, 1], [0, 0, 0, 1], [1, 1, 1, 1], [1, 1, 0, 1.0]])
    prior = np.array([0.1, 0.3, 0.3, 0.3])
    res = optimize_posterior(costs, prior=prior, delta=0.5)
    assert res.q[1] == pytest.approx(3 * res.q[0], rel=1e-12)


def test_single_policy_and_single_env():
    res = optimize_posterior(np.array([[0.0, 1.0, 0.0]]), delta=0.1)
    assert res.q.tolist() == [1.0]
    assert res.kl == 0.0
    res = optimize_posterior(np.array([[0.0], [1.0]]), delta=0.1)  # N = 1
    assert res.n_envs == 1
    assert 0.0 <= res.bound <= 1.0


def test_prior_with_zeros_never_gets_weight():
    costs = np.array([[0.0] * 30, [1.0] * 30, [0.5] * 30])
    prior = np.array([0.0, 0.5, 0.5])
    for solver in ("exact", "rep"):
        res = optimize_posterior(costs, prior=prior, delta=0.05, solver=solver)
        assert res.q[0] == 0.0
        assert np.isfinite(res.kl)


def test_large_m_with_binary_costs_uses_few_levels():
    rng = np.random.default_rng(0)
    means = rng.integers(0, 101, size=200_000) / 100  # at most 101 distinct costs
    res = optimize_posterior(means, n_envs=100, delta=0.01)
    assert res.status == "optimal"
    assert abs(res.q.sum() - 1) < 1e-12


def test_result_helpers():
    rng = np.random.default_rng(1)
    res = optimize_posterior(random_costs(rng, 6, 30), delta=0.1)
    assert 1.0 <= res.effective_policies <= 6.0
    top = res.top_policies(3)
    assert len(top) <= 3
    assert top[0][1] == res.q.max()
    br = res.bound_result("quadratic")
    assert br.value == res.bounds["quadratic"]
    assert br.delta == 0.1


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"delta": 0.0}, "delta"),
        ({"delta": 1.0}, "delta"),
        ({"delta": float("nan")}, "delta"),
        ({"delta": 0.1, "objective": "catoni"}, "objective"),
        ({"delta": 0.1, "solver": "gurobi"}, "solver"),
        ({"delta": 0.1, "prior": [0.5, 0.5]}, "prior"),
        ({"delta": 0.1, "prior": [0.5, 0.6, -0.1]}, "prior"),
        ({"delta": 0.1, "n_envs": 7}, "n_envs"),
        ({"delta": 0.1, "xi": "3sqrtn"}, "xi"),
    ],
)
def test_bad_arguments(kwargs, fragment):
    costs = np.zeros((3, 5))
    with pytest.raises(InvalidInputError, match=fragment):
        optimize_posterior(costs, **kwargs)


def test_bad_costs():
    with pytest.raises(InvalidInputError, match="n_envs"):
        optimize_posterior(np.array([0.1, 0.2]), delta=0.1)
    with pytest.raises(InvalidInputError, match="finite"):
        optimize_posterior(np.array([[0.1, np.nan]]), delta=0.1)
    with pytest.raises(InvalidInputError, match=r"\[0, 1\]"):
        optimize_posterior(np.array([[0.1, 1.2]]), delta=0.1)
    with pytest.raises(InvalidInputError, match="costs"):
        optimize_posterior(np.array([0.1, 1.2]), n_envs=3, delta=0.1)


@pytest.mark.parametrize("solver", ["exact", "rep"])
def test_posterior_at_as_given_gives_bitwise_the_numbers_of_the_optimised_q(solver):
    rng = np.random.default_rng(12)
    costs = (rng.uniform(size=(7, 150)) < rng.uniform(0.1, 0.6, size=(7, 1))).astype(float)
    prior = rng.dirichlet(np.ones(7))
    res = optimize_posterior(costs, prior=prior, delta=0.02, solver=solver)
    again = posterior_at(res.q, costs, prior=prior, delta=0.02, as_given=True)
    assert (again.emp_cost, again.kl, dict(again.bounds)) == (
        res.emp_cost,
        res.kl,
        dict(res.bounds),
    )
    other = posterior_at(np.full(7, 1 / 7), costs, prior=prior, delta=0.02, as_given=True)
    assert other.bounds["kl"] >= res.bounds["kl"] - 1e-9  # any q is certified, none better
    with pytest.raises(InvalidInputError, match=r"^q "):
        posterior_at([0.5, 0.5], costs, delta=0.02, as_given=True)
