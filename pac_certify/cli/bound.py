"""``pac-certify bound``: a PAC-Bayes bound from (emp_cost, KL, N, delta)."""

from __future__ import annotations

import argparse

from ._numbers import fmt_up, parse_float, parse_int
from ._output import emit_json, fmt

_LABELS = {"kl": "PAC-Bayes-kl", "quadratic": "PAC-Bayes-quadratic", "mcallester": "McAllester"}


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "bound",
        help="compute a PAC-Bayes bound from the empirical cost, KL, N and delta",
        description=(
            "Upper bound on the expected cost of a posterior P that holds with probability "
            ">= 1 - delta over the N environments: kl = PAC-Bayes-kl (Maurer/Seeger, tightest), "
            "quadratic = the paper's Theorem 1, eq. (3)-(4), mcallester = Cq + sqrt(R)."
        ),
    )
    parser.add_argument(
        "--kind", choices=("kl", "quadratic", "mcallester"), default="kl", help="default: kl"
    )
    parser.add_argument("--emp", required=True, metavar="C", help="empirical cost Ĉ in [0, 1]")
    parser.add_argument("--kl", required=True, metavar="KL", help="KL(P ‖ P0) >= 0")
    parser.add_argument(
        "--n", "--n-envs", dest="n", required=True, metavar="N", help="number of environments"
    )
    parser.add_argument(
        "--delta", required=True, metavar="D", help="confidence parameter in (0, 1)"
    )
    parser.add_argument(
        "--xi",
        choices=("2sqrtn", "maurer"),
        default="2sqrtn",
        help="2sqrtn: log(2√N/δ) as in the paper (default); maurer: Maurer's exact ξ(N) (tighter)",
    )
    parser.add_argument("--json", action="store_true", help="print a JSON object")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from .. import bounds

    emp = parse_float(args.emp, "--emp")
    kl = parse_float(args.kl, "--kl")
    n = parse_int(args.n, "--n", minimum=1)
    delta = parse_float(args.delta, "--delta")
    result = bounds.pac_bayes_bound(emp, kl, n, delta, kind=args.kind, xi=args.xi)
    if args.json:
        emit_json(result.to_dict())
        return 0
    xi = "" if args.xi == "2sqrtn" else ", ξ=Maurer"
    line = (
        f"{_LABELS[args.kind]} bound {fmt_up(result.value)} "
        f"(δ={fmt(delta)}, N={n}, KL={fmt(kl)}, Ĉ={fmt(emp)}{xi})"
    )
    if result.vacuous:
        line += " — vacuous: the bound reached 1"
    print(line)
    return 0
