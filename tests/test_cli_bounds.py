"""``pac-certify bound`` and ``pac-certify test-set``: output formats and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pac_certify import bounds
from pac_certify.cli import main

BOUND_ARGS = ["--emp", "0.1381", "--kl", "3.91", "--n", "980", "--delta", "0.01"]


def test_bound_json_in_a_subprocess(run_cli):
    proc = run_cli("bound", "--kind", "quadratic", *BOUND_ARGS, "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["bound"] == bounds.pac_bayes_quadratic(0.1381, 3.91, 980, 0.01)
    assert out["kind"] == "pac-bayes-quadratic"
    assert "eq. (3)-(4)" in out["theorem"]
    assert out["vacuous"] is False
    assert out["inputs"] == {"emp": 0.1381, "kl": 3.91, "n": 980, "delta": 0.01, "xi": "2sqrtn"}


def test_bound_human_line(run_cli):
    proc = run_cli("bound", "--kind", "kl", *BOUND_ARGS)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    value = bounds.pac_bayes_kl(0.1381, 3.91, 980, 0.01)
    assert lines[0].startswith("PAC-Bayes-kl bound ")
    shown = float(lines[0].split()[2])
    assert value <= shown <= value + 1e-3  # printed rounded *up*, never down
    for part in ("δ=0.01", "N=980", "KL=3.91", "Ĉ=0.1381"):
        assert part in lines[0]


@pytest.mark.parametrize("kind", ["kl", "quadratic", "mcallester"])
@pytest.mark.parametrize("xi", ["2sqrtn", "maurer"])
def test_bound_kinds_and_xi_in_process(capsys, kind, xi):
    assert main(["bound", "--kind", kind, "--xi", xi, *BOUND_ARGS, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    expected = bounds.pac_bayes_bound(0.1381, 3.91, 980, 0.01, kind=kind, xi=xi)
    assert out == expected.to_dict()


def test_bound_vacuous_is_reported(capsys):
    assert main(["bound", "--emp", "0.3", "--kl", "1e4", "--n", "100", "--delta", "0.01"]) == 0
    line = capsys.readouterr().out
    assert "bound 1 " in line
    assert "vacuous" in line


def test_test_set_json_and_line(run_cli, capsys):
    proc = run_cli("test-set", "--failures", "3", "--n", "100", "--delta", "0.01", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["bound"] == bounds.binomial_tail_inv(3, 100, 0.01)
    assert out["kind"] == "binomial"
    assert out["inputs"] == {"k": 3, "n": 100, "delta": 0.01}
    assert main(["test-set", "--failures", "3", "--n", "100", "--delta", "0.01"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("test-set bound 0.09698 (exact binomial, failures=3, n=100")


def test_test_set_costs_file(tmp_path, capsys):
    binary = tmp_path / "binary.txt"
    binary.write_text("\n".join(["0"] * 97 + ["1"] * 3) + "\n")
    assert main(["test-set", "--costs", str(binary), "--delta", "0.01", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["bound"] == bounds.binomial_tail_inv(3, 100, 0.01)
    costs = np.r_[np.zeros(96), np.ones(3), 0.5]
    npy = tmp_path / "costs.npy"
    np.save(npy, costs)
    assert main(["test-set", "--costs", str(npy), "--delta", "0.01", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "kl-chernoff"
    assert out["bound"] == bounds.test_set_bound(costs, 0.01).value


BAD = [
    (["bound", "--emp", "1.5", "--kl", "1", "--n", "10", "--delta", "0.1"], "emp"),
    (["bound", "--emp", "0.1", "--kl", "1", "--n", "10", "--delta", "0"], "delta"),
    (["bound", "--emp", "0.1", "--kl", "1", "--n", "-3", "--delta", "0.1"], "--n"),
    (["bound", "--emp", "0.1", "--kl", "-1", "--n", "10", "--delta", "0.1"], "kl"),
    (["bound", "--emp", "abc", "--kl", "1", "--n", "10", "--delta", "0.1"], "--emp"),
    (["bound", "--emp", "0.1", "--kl", "1", "--n", "ten", "--delta", "0.1"], "--n"),
    (["bound", "--emp", "0.1", "--kl", "1", "--n", "10.5", "--delta", "0.1"], "--n"),
    (["bound", "--emp", "nan", "--kl", "1", "--n", "10", "--delta", "0.1"], "--emp"),
    (["bound", "--kind", "catoni", *BOUND_ARGS], "kind"),
    (["bound", "--emp", "0.1"], "required"),
    (["test-set", "--failures", "300", "--n", "100", "--delta", "0.01"], "--failures"),
    (["test-set", "--failures", "-1", "--n", "100", "--delta", "0.01"], "--failures"),
    (["test-set", "--failures", "3", "--n", "0", "--delta", "0.01"], "--n"),
    (["test-set", "--failures", "3", "--delta", "0.01"], "--n"),
    (["test-set", "--failures", "3", "--n", "100", "--delta", "1.5"], "delta"),
]


def _exit_code(argv: list[str]) -> int:
    """main(argv), or the status of the SystemExit that argparse raises on usage errors."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


@pytest.mark.parametrize(("argv", "word"), BAD)
def test_bad_input_in_process(capsys, argv, word):
    rc = _exit_code(argv)
    captured = capsys.readouterr()
    assert rc == 2
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert word in lines[0]


@pytest.mark.parametrize(
    "argv",
    [
        ["bound", "--emp", "1.5", "--kl", "3.91", "--n", "980", "--delta", "0.01"],
        ["bound", "--emp", "0.1", "--kl", "3.91", "--n", "-3", "--delta", "0.01"],
        ["test-set", "--failures", "5", "--n", "3", "--delta", "0.01"],
    ],
)
def test_bad_input_in_a_subprocess(run_cli, argv):
    proc = run_cli(*argv)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr


def test_bad_costs_file(tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("0.1\nfoo\n")
    assert main(["test-set", "--costs", str(bad), "--delta", "0.1"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    out_of_range = tmp_path / "range.txt"
    out_of_range.write_text("0.1\n1.5\n")
    assert main(["test-set", "--costs", str(out_of_range), "--delta", "0.1"]) == 2
    assert "costs" in capsys.readouterr().err
    assert main(["test-set", "--costs", str(tmp_path / "missing.txt"), "--delta", "0.1"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
