"""``pac-certify sample CERTIFICATE.json``: draw the policies to deploy from the posterior q."""

from __future__ import annotations

import argparse
import secrets
import sys

from ._numbers import parse_int
from ._output import emit_json


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "sample",
        help="draw policies to deploy from a certificate's posterior q",
        description="Draw policies from the certified posterior q, one per deployment: the "
        "bound B holds on average over a fresh draw for each deployment. Prints one policy "
        "name per line (the seed used goes to stderr, so a draw can be repeated).",
    )
    parser.add_argument("certificate", help="the certificate.json to draw from")
    parser.add_argument("--size", default="1", help="number of deployments to draw (default 1)")
    parser.add_argument("--seed", help="random seed (default: fresh entropy, printed on stderr)")
    parser.add_argument("--index", action="store_true", help="print row indices, not names")
    parser.add_argument("--json", action="store_true", help="print the draws as a JSON list")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..certificate import load_certificate

    size = parse_int(args.size, "--size", minimum=0)
    seed = secrets.randbits(63) if args.seed is None else parse_int(args.seed, "--seed", minimum=0)
    cert = load_certificate(args.certificate)
    draws = cert.sample(seed, size, as_index=args.index)
    mode = (cert.deployment or {}).get("mode")
    notes = [f"seed {seed} (pass --seed {seed} to repeat this draw)"]
    if mode == "single" or cert.m == 1:
        notes.append("this certificate covers a single policy: deploy it every time")
    for note in notes:
        print(f"pac-certify: {note}", file=sys.stderr)
    if args.json:
        emit_json(draws)
    else:
        sys.stdout.write("".join(f"{d}\n" for d in draws))
    return 0
