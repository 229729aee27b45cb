"""Cost-matrix and prior files: round trips, names, and every bad-input case."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pac_certify import InvalidInputError
from pac_certify.costs import as_cost_matrix, load_costs, load_prior, matrix_sha256, save_costs


@pytest.fixture
def matrix():
    rng = np.random.default_rng(0)
    costs = rng.uniform(size=(4, 7))
    costs[0, :3] = [0.0, 1.0, 0.5]
    return as_cost_matrix(
        costs, policy_names=[f"pi{i}" for i in range(4)], env_names=[f"E{j}" for j in range(7)]
    )


@pytest.mark.parametrize("suffix", ["npz", "csv", "parquet"])
def test_round_trip_keeps_values_and_names(tmp_path, matrix, suffix):
    path = save_costs(tmp_path / f"c.{suffix}", matrix)
    back = load_costs(path)
    assert np.array_equal(back.costs, matrix.costs)  # repr() floats in CSV are exact
    assert back.policy_names == matrix.policy_names
    assert back.env_names == matrix.env_names
    assert back.sha256 == matrix.sha256
    assert back.source == str(path)
    assert len(back.source_sha256) == 64


def test_npy_round_trip_uses_index_names(tmp_path, matrix):
    back = load_costs(save_costs(tmp_path / "c.npy", matrix))
    assert np.array_equal(back.costs, matrix.costs)
    assert back.policy_names == ("0", "1", "2", "3")


def test_content_hash_depends_on_values_and_shape():
    a = np.zeros((2, 3))
    assert matrix_sha256(a) != matrix_sha256(a.reshape(3, 2))
    b = a.copy()
    b[1, 2] = 1e-300
    assert matrix_sha256(a) != matrix_sha256(b)


def test_wide_csv_without_header_or_index(tmp_path):
    (tmp_path / "c.csv").write_text("0,1,0\n1,1,0.25\n")
    cm = load_costs(tmp_path / "c.csv")
    assert np.array_equal(cm.costs, [[0, 1, 0], [1, 1, 0.25]])
    assert cm.env_names == ("0", "1", "2")
    assert cm.binary is False


def test_wide_csv_with_index_only(tmp_path):
    (tmp_path / "c.csv").write_text("alpha,0,1\nbeta,1,1\n")
    cm = load_costs(tmp_path / "c.csv")
    assert cm.policy_names == ("alpha", "beta")
    assert cm.binary is True


def test_long_csv(tmp_path):
    (tmp_path / "c.csv").write_text("policy,env,cost\na,e1,0\na,e2,1\nb,e1,0.5\nb,e2,0.25\n")
    cm = load_costs(tmp_path / "c.csv")
    assert cm.policy_names == ("a", "b")
    assert cm.env_names == ("e1", "e2")
    assert np.array_equal(cm.costs, [[0, 1], [0.5, 0.25]])


def test_long_parquet(tmp_path):
    import pandas as pd

    frame = pd.DataFrame(
        {"policy": ["a", "a", "b", "b"], "env": [1, 2, 1, 2], "cost": [0, 1, 1, 1.0]}
    )
    frame.to_parquet(tmp_path / "c.parquet")
    cm = load_costs(tmp_path / "c.parquet")
    assert np.array_equal(cm.costs, [[0, 1], [1, 1]])
    assert cm.env_names == ("1", "2")


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("0,1\n0.5,nan\n", "must be finite: value nan at policy 1, env 1"),
        ("0,1\n0.5,1.5\n", "must lie in [0, 1]: value 1.5 at policy 1, env 1"),
        ("0,-0.1\n", "must lie in [0, 1]: value -0.1 at policy 0, env 1"),
        ("0,1,1\n0.5,1\n", "ragged rows, line 2 has 2 values, expected 3"),
        ("", "is empty"),
        ("a,b\n", "has a header but no rows"),
        ("0,1\n0.5,x\n", "line 2, column 2: 'x' is not a number"),
        ("policy,env,cost\na,e1,0\na,e1,1\n", "line 3: duplicate pair (policy 'a', env 'e1')"),
        ("policy,env,cost\na,e1,0\nb,e2,1\n", "no cost for (policy 'a', env 'e2')"),
        ("policy,env,cost\na,e1,2\n", "value 2.0 at policy 0 ('a'), env 0 ('e1')"),
    ],
)
def test_bad_csv(tmp_path, text, fragment):
    (tmp_path / "c.csv").write_text(text)
    with pytest.raises(InvalidInputError) as err:
        load_costs(tmp_path / "c.csv")
    assert fragment in str(err.value)
    assert "c.csv" in str(err.value)


def test_pickled_npz_is_refused(tmp_path):
    np.savez(tmp_path / "c.npz", costs=np.array([[0.1, object()]], dtype=object))
    with pytest.raises(InvalidInputError, match="pickles are never loaded"):
        load_costs(tmp_path / "c.npz")


def test_npz_without_costs_key(tmp_path):
    np.savez(tmp_path / "c.npz", a=np.zeros((1, 2)), b=np.zeros((1, 2)))
    with pytest.raises(InvalidInputError, match="no array named 'costs'"):
        load_costs(tmp_path / "c.npz")


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(InvalidInputError, match="does not exist"):
        load_costs(tmp_path / "nope.csv")
    (tmp_path / "c.xlsx").write_text("x")
    with pytest.raises(InvalidInputError, match="unknown format 'xlsx'"):
        load_costs(tmp_path / "c.xlsx")
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    with pytest.raises(InvalidInputError, match="not a valid NumPy"):
        load_costs(tmp_path / "bad.npy")


def test_array_validation_messages():
    with pytest.raises(InvalidInputError, match=r"shape \(2, 2, 2\)"):
        as_cost_matrix(np.zeros((2, 2, 2)))
    with pytest.raises(InvalidInputError, match="empty"):
        as_cost_matrix(np.zeros((0, 3)))
    with pytest.raises(InvalidInputError, match="policy_names has 1 entries, expected 2"):
        as_cost_matrix(np.zeros((2, 3)), policy_names=["a"])
    with pytest.raises(InvalidInputError, match="duplicate name 'a'"):
        as_cost_matrix(np.zeros((2, 3)), policy_names=["a", "a"])
    with pytest.raises(InvalidInputError, match="numeric"):
        as_cost_matrix([["a", "b"]])


def test_matrix_is_read_only():
    cm = as_cost_matrix(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="read-only"):
        cm.costs[0, 0] = 1.0


# --------------------------------------------------------------------------- priors


def test_prior_formats(tmp_path):
    np.save(tmp_path / "p.npy", np.array([0.25, 0.75]))
    (tmp_path / "p.json").write_text(json.dumps({"b": 0.75, "a": 0.25}))
    (tmp_path / "p.csv").write_text("policy,weight\na,0.25\nb,0.75\n")
    (tmp_path / "q.csv").write_text("0.25\n0.75\n")
    for name in ("p.npy", "p.json", "p.csv", "q.csv"):
        prior = load_prior(tmp_path / name, m=2, policy_names=["a", "b"])
        assert np.allclose(prior, [0.25, 0.75]), name


@pytest.mark.parametrize(
    ("weights", "fragment"),
    [
        ([0.5, 0.5, 0.0], "must have 2 entries"),
        ([1.5, -0.5], "must be >= 0, got -0.5 at index 1"),
        ([0.5, 0.4], "must sum to 1"),
        ([0.5, float("nan")], "must not be NaN"),
    ],
)
def test_bad_prior(tmp_path, weights, fragment):
    (tmp_path / "p.json").write_text(json.dumps(weights).replace("NaN", "NaN"))
    with pytest.raises(InvalidInputError, match=None) as err:
        load_prior(tmp_path / "p.json", m=2)
    assert fragment in str(err.value)


def test_prior_names_must_match(tmp_path):
    (tmp_path / "p.json").write_text(json.dumps({"a": 0.5, "c": 0.5}))
    with pytest.raises(InvalidInputError, match="policy names do not match"):
        load_prior(tmp_path / "p.json", m=2, policy_names=["a", "b"])


def test_wide_csv_header_with_numeric_env_names(tmp_path):
    (tmp_path / "c.csv").write_text("policy,0,1\np0,0,1\np1,1,1\n")
    cm = load_costs(tmp_path / "c.csv")
    assert cm.policy_names == ("p0", "p1")
    assert cm.env_names == ("0", "1")
    (tmp_path / "d.csv").write_text(",e0,e1\np0,0,1\n")
    assert load_costs(tmp_path / "d.csv").env_names == ("e0", "e1")
