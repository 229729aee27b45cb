"""``pac-certify test-set``: the test-set bound for one fixed policy on n fresh environments."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InvalidInputError
from ._numbers import fmt_up, parse_float, parse_int
from ._output import emit_json, fmt


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "test-set",
        help="bound the expected cost of one fixed policy from its results on fresh environments",
        description=(
            "With probability >= 1 - delta over n fresh environments (not used to choose the "
            "policy): exact binomial tail inversion from --failures/--n, or from a --costs file "
            "(0/1 costs: binomial; costs in [0, 1]: kl-Chernoff bound on the mean)."
        ),
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--failures", metavar="K", help="number of failures (requires --n)")
    source.add_argument(
        "--costs",
        metavar="FILE",
        type=Path,
        help="one cost in [0, 1] per environment: a text/CSV column or a .npy array",
    )
    parser.add_argument("--n", "--n-test", dest="n", metavar="N", help="number of environments")
    parser.add_argument(
        "--delta", required=True, metavar="D", help="confidence parameter in (0, 1)"
    )
    parser.add_argument("--json", action="store_true", help="print a JSON object")
    parser.set_defaults(handler=run)


def _load_costs(path: Path):
    import numpy as np

    if path.suffix == ".npy":
        arr = np.load(path, allow_pickle=False)
    else:
        try:
            arr = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=1)
        except ValueError as exc:
            raise InvalidInputError(f"--costs {path}: not a column of numbers ({exc})") from None
    arr = np.asarray(arr)
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.ravel()
    if arr.ndim != 1 or arr.size == 0:
        raise InvalidInputError(
            f"--costs {path}: expected one column of costs, got shape {arr.shape}"
        )
    return arr


def run(args: argparse.Namespace) -> int:
    from .. import bounds

    delta = parse_float(args.delta, "--delta")
    if args.costs is not None:
        if args.n is not None:
            raise InvalidInputError("--n is taken from the --costs file; do not give both")
        result = bounds.test_set_bound(_load_costs(args.costs), delta)
    else:
        if args.n is None:
            raise InvalidInputError("--failures needs --n (the number of environments)")
        k = parse_int(args.failures, "--failures", minimum=0)
        n = parse_int(args.n, "--n", minimum=1)
        if k > n:
            raise InvalidInputError(f"--failures must be <= --n, got {k} > {n}")
        result = bounds.binomial_test_bound(k, n, delta)
    if args.json:
        emit_json(result.to_dict())
        return 0
    inputs = result.inputs
    if result.kind == "binomial":
        what = f"exact binomial, failures={inputs['k']}"
    else:
        what = f"kl-Chernoff, mean cost={fmt(inputs['mean'])}"
    line = f"test-set bound {fmt_up(result.value)} ({what}, n={inputs['n']}, δ={fmt(delta)})"
    if result.vacuous:
        line += " — vacuous: the bound reached 1"
    print(line)
    return 0
