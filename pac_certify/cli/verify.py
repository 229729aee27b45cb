"""``pac-certify verify CERTIFICATE.json``: re-check a certificate from its inputs.

Exit status: 0 when every check passes, 1 when one fails (a changed or missing input, a number
that does not match), 2 for an unreadable certificate (bad JSON, unknown schema version).
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "verify",
        help="re-check a certificate: input hashes, then every number recomputed",
        description="Re-read the inputs listed in CERTIFICATE.json (paths relative to its "
        "folder), check their SHA-256, re-run certify with the recorded settings and compare "
        "every number: floats to |Δ| ≤ TOLERANCE absolute, integers, strings and booleans "
        "exactly. Exit 0 only if everything matches.",
    )
    parser.add_argument("certificate", help="the certificate.json to verify")
    parser.add_argument(
        "--numbers-only",
        action="store_true",
        help="check internal consistency only (bounds recomputed from Ĉ, KL, N, δ): for "
        "certificates made from in-memory data, whose inputs cannot be re-read",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=1e-9,
        help="largest absolute difference accepted between floats (default 1e-9)",
    )
    parser.add_argument("--quiet", action="store_true", help="print only the verdict")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import InvalidInputError

    if not args.tolerance >= 0.0:
        raise InvalidInputError(f"--tolerance must be ≥ 0, got {args.tolerance!r}")
    try:
        from reports.verify import verify_certificate  # core only: no jinja2/matplotlib
    except ImportError as exc:
        raise ImportError(
            f"pac-certify verify needs the 'reports' package shipped with pac-certify: {exc}"
        ) from exc
    report = verify_certificate(
        args.certificate, numbers_only=args.numbers_only, tolerance=args.tolerance
    )
    if not args.quiet:
        for check in report.checks:
            print(check.line())
    print(report.summary())
    if not report.ok:
        first = report.failures[0]
        print(f"pac-certify: verification failed: {first.name}: {first.detail}", file=sys.stderr)
        return 1
    return 0
