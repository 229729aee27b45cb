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


# --------------------------------------------------------------------------- what users have


def test_dataframe_keeps_names_from_read_csv(tmp_path):
    """The issue's case: pd.read_csv(..., index_col=0) must not become '0', '1', …"""
    import pandas as pd

    (tmp_path / "wide.csv").write_text("policy,maze,hill,lake\nppo,0,1,0\nsac,1,1,0\n")
    cm = as_cost_matrix(pd.read_csv(tmp_path / "wide.csv", index_col=0))
    assert cm.policy_names == ("ppo", "sac")
    assert cm.env_names == ("maze", "hill", "lake")
    assert cm.costs.tolist() == [[0, 1, 0], [1, 1, 0]]
    # the same frame with the names as a column (df.reset_index())
    flat = pd.read_csv(tmp_path / "wide.csv")
    assert as_cost_matrix(flat).policy_names == ("ppo", "sac")


def test_orient_envs_transposes_arrays_and_frames():
    import pandas as pd

    by_env = pd.DataFrame({"ppo": [0.0, 1.0, 0.5], "sac": [1.0, 1.0, 0.0]}, index=["a", "b", "c"])
    cm = as_cost_matrix(by_env, orient="envs")
    assert cm.policy_names == ("ppo", "sac")
    assert cm.env_names == ("a", "b", "c")
    assert cm.costs.tolist() == [[0, 1, 0.5], [1, 1, 0]]
    assert as_cost_matrix(np.zeros((5, 2)), orient="envs").costs.shape == (2, 5)
    with pytest.raises(InvalidInputError, match="orient"):
        as_cost_matrix(np.zeros((2, 2)), orient="columns")


def test_long_dataframe_with_synonyms_and_extra_columns():
    import pandas as pd

    runs = pd.DataFrame(
        {
            "episode": [0, 1, 0, 1],
            "Seed": [7, 7, 9, 9],
            "Failure": [0.0, 1.0, 0.0, 0.0],
            "return": [10.0, -3.0, 12.0, 11.0],  # ignored: the failure column is the cost
        }
    )
    cm = as_cost_matrix(runs)
    assert cm.policy_names == ("7", "9")
    assert cm.env_names == ("0", "1")
    assert cm.costs.tolist() == [[0, 1], [0, 0]]


def test_long_dataframe_with_the_callers_column_names():
    import pandas as pd

    runs = pd.DataFrame({"ckpt": ["a", "a", "b", "b"], "map": ["x", "y", "x", "y"],
                         "crash_prob": [0.1, 0.2, 0.3, 0.4]})  # fmt: skip
    cm = as_cost_matrix(runs, long=("ckpt", "map", "crash_prob"))
    assert cm.costs.tolist() == [[0.1, 0.2], [0.3, 0.4]]
    with pytest.raises(InvalidInputError, match=r"no cost column 'cost'.*'crash_prob'"):
        as_cost_matrix(runs, long=("ckpt", "map", "cost"))
    with pytest.raises(InvalidInputError, match="not numeric"):
        as_cost_matrix(runs)  # nothing recognisable by name: read as wide, and says so


def test_success_or_reward_columns_are_never_silently_costs():
    import pandas as pd

    runs = pd.DataFrame({"seed": [1, 1], "episode": [0, 1], "success": [1.0, 0.0]})
    with pytest.raises(InvalidInputError) as err:
        as_cost_matrix(runs)
    message = str(err.value)
    assert "'success' holds successes or rewards" in message
    assert "policy column 'seed'" in message
    assert "environment column 'episode'" in message
    assert "1 − success" in message
    converted = runs.assign(cost=1 - runs["success"])
    assert as_cost_matrix(converted).costs.tolist() == [[0.0, 1.0]]


@pytest.mark.parametrize(
    ("header", "fragment"),
    [
        ("model,seed,env,cost", "both 'model' and 'seed' look like the policy column"),
        ("policy_id,episode,score", "'score' holds successes or rewards"),
        ("policy,scenario_name,cost", "needs an environment column: found policy column 'policy'"),
        ("agent,task,value", "needs a cost column: found policy column 'agent', environment"),
    ],
)
def test_long_csv_errors_say_what_was_found(tmp_path, header, fragment):
    width = header.count(",") + 1
    (tmp_path / "c.csv").write_text(header + "\n" + ",".join(["a"] * (width - 1) + ["0"]) + "\n")
    with pytest.raises(InvalidInputError) as err:
        load_costs(tmp_path / "c.csv")
    assert fragment in str(err.value)
    assert "c.csv" in str(err.value)


def test_long_csv_in_any_column_order_and_given_columns(tmp_path):
    """The issue's case: `policy,env_id,cost` read as a long table, not 'env_0000' is not a
    number; columns in any order; --long names the columns."""
    (tmp_path / "a.csv").write_text("policy,env_id,cost\np,env_0000,0\np,env_0001,1\n")
    assert load_costs(tmp_path / "a.csv").env_names == ("env_0000", "env_0001")
    (tmp_path / "b.csv").write_text("cost,Environment,Policy ID\n0.5,e1,a\n0.25,e1,b\n")
    cm = load_costs(tmp_path / "b.csv")
    assert cm.policy_names == ("a", "b")
    assert cm.costs.tolist() == [[0.5], [0.25]]
    (tmp_path / "c.csv").write_text("who,where,how_bad\na,e1,0.5\na,e2,0.75\n")
    cm = load_costs(tmp_path / "c.csv", long=("who", "where", "how_bad"))
    assert cm.costs.tolist() == [[0.5, 0.75]]
    (tmp_path / "d.csv").write_text("policy,env,cost\na,e1,0\na,e2\n")
    with pytest.raises(InvalidInputError, match="line 3 has 2 fields, expected 3"):
        load_costs(tmp_path / "d.csv")


def test_long_parquet_with_synonyms(tmp_path):
    import pandas as pd

    frame = pd.DataFrame({"agent": ["a", "b"], "task": ["t", "t"], "loss": [0.5, 0.0]})
    frame.to_parquet(tmp_path / "c.parquet")
    cm = load_costs(tmp_path / "c.parquet")
    assert cm.policy_names == ("a", "b")
    assert cm.costs.tolist() == [[0.5], [0.0]]


def test_wide_csv_with_a_numeric_seed_column_is_not_read_as_costs(tmp_path):
    (tmp_path / "c.csv").write_text("seed,e0,e1\n0,0,1\n1,1,1\n")
    cm = load_costs(tmp_path / "c.csv")
    assert cm.policy_names == ("0", "1")
    assert cm.costs.tolist() == [[0, 1], [1, 1]]  # the seeds are names, not a cost column


def test_xarray_dataarray_dims_by_name():
    import xarray as xr

    arr = xr.DataArray(
        np.array([[0.0, 1.0], [0.5, 0.0], [1.0, 1.0]]),
        dims=("episode", "policy"),
        coords={"policy": ["ppo", "sac"], "episode": [10, 11, 12]},
    )
    cm = as_cost_matrix(arr)
    assert cm.policy_names == ("ppo", "sac")
    assert cm.env_names == ("10", "11", "12")
    assert cm.costs.tolist() == [[0, 0.5, 1], [1, 0, 1]]
    plain = xr.DataArray(np.zeros((2, 3)))  # dims dim_0, dim_1: orient decides
    assert as_cost_matrix(plain).costs.shape == (2, 3)
    assert as_cost_matrix(plain, orient="envs").costs.shape == (3, 2)


def test_repeated_environment_names_are_allowed_policy_names_are_not():
    cm = as_cost_matrix(np.zeros((2, 3)), env_names=["a", "a", "b"])
    assert cm.env_names == ("a", "a", "b")
    with pytest.raises(InvalidInputError, match="duplicate name 'p'"):
        as_cost_matrix(np.zeros((2, 3)), policy_names=["p", "p"])
