"""``pac-certify verify CERTIFICATE.json``: prove every claim that can be re-derived, flag the rest.

Exit status:

- 0 — verified: every check passed, every claim re-derived from evidence (or the asserted ones
  accepted with ``--accept-asserted``);
- 1 — not verified: a check failed (a changed or missing input, a number that does not match,
  a bound below what the evidence gives, a malformed part, a bad signature);
- 2 — unreadable certificate (bad JSON, unknown schema version) or bad arguments;
- 3 — verified except asserted claims: nothing failed, but some claims could not be re-derived
  from any evidence (listed as ASSERTED); review them and pass ``--accept-asserted``.
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "verify",
        help="re-check a certificate: every claim re-derived from its evidence, the rest listed",
        description="Re-read the inputs listed in CERTIFICATE.json (paths relative to its "
        "folder; a pac-certify run folder is read as evidence too), check their SHA-256, "
        "re-derive every number from them and compare: bounds one-sided (a recorded bound "
        "below the recomputed one fails whatever the tolerance), other floats to |Δ| ≤ "
        "TOLERANCE absolute, integers, strings and booleans exactly. Claims no evidence "
        "re-derives are listed as ASSERTED. Exit 0 verified, 1 a check failed, 2 unreadable, "
        "3 verified except asserted claims.",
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
        help="largest absolute difference accepted between floats (default 1e-9); a bound "
        "below its recomputed value fails whatever the tolerance",
    )
    parser.add_argument(
        "--accept-asserted",
        action="store_true",
        help="exit 0 even if some claims are only asserted (they are still listed)",
    )
    parser.add_argument(
        "--public-key",
        help="the signer's Ed25519 public key (PEM): the certificate's signature "
        "(CERTIFICATE.json.sig) must exist and be by this key; a prior commitment too",
    )
    parser.add_argument("--signature", help="signature file (default: CERTIFICATE.json.sig)")
    parser.add_argument(
        "--commitment",
        help="your copy of a signed prior commitment (pac-certify commit-prior), held before "
        "the real data: the certificate's prior must be the one committed to",
    )
    parser.add_argument(
        "--deep",
        nargs="?",
        const="8",
        metavar="K|all",
        help="in a run folder, re-run work instead of trusting the stored units: rebuild the "
        "frozen prior from its seeds (every ES unit of a small prior, else K), re-sample the "
        "environments and re-run K random stored units of each kind (default 8), or every "
        "unit with 'all'; each must equal the stored one bit for bit",
    )
    parser.add_argument(
        "--deep-seed",
        type=int,
        help="seed of --deep's random sample (default: fresh entropy, printed)",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="processes for --deep's re-runs (default 1)"
    )
    parser.add_argument("--quiet", action="store_true", help="print only the verdict")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import simulators  # the composition root: the registry resolves a run folder's task

    from ..errors import InvalidInputError

    if not args.tolerance >= 0.0:
        raise InvalidInputError(f"--tolerance must be ≥ 0, got {args.tolerance!r}")
    try:
        from reports.verify import verify_certificate  # core only: no jinja2/matplotlib
    except ImportError as exc:
        raise ImportError(
            f"pac-certify verify needs the 'reports' package shipped with pac-certify: {exc}"
        ) from exc
    deep = _deep_plan(args)
    if deep is not None:
        print(f"deep seed {deep.seed} (repeat this audit with --deep-seed {deep.seed})")
    report = verify_certificate(
        args.certificate,
        numbers_only=args.numbers_only,
        tolerance=args.tolerance,
        accept_asserted=args.accept_asserted,
        public_key=args.public_key,
        signature=args.signature,
        commitment=args.commitment,
        resolve=simulators.resolve_task,
        deep=deep,
        workers=args.workers,
    )
    if not args.quiet:
        for check in report.checks:
            print(check.line())
    print(report.summary())
    if report.failures:
        first = report.failures[0]
        print(f"pac-certify: verification failed: {first.name}: {first.detail}", file=sys.stderr)
    elif not report.ok:
        names = ", ".join(dict.fromkeys(c.name for c in report.asserted_claims))
        print(
            f"pac-certify: verified except asserted claims ({names}); review them, then pass "
            "--accept-asserted",
            file=sys.stderr,
        )
    return report.exit_status


def _deep_plan(args: argparse.Namespace):  # -> DeepPlan | None
    from reports.audit.run_folder import DeepPlan

    from ..errors import InvalidInputError

    if args.deep is None:
        if args.deep_seed is not None:
            raise InvalidInputError("--deep-seed needs --deep")
        return None
    if args.workers < 1:
        raise InvalidInputError(f"--workers must be ≥ 1, got {args.workers}")
    seed = args.deep_seed
    if seed is None:
        import secrets

        seed = secrets.randbits(63)  # unpredictable to whoever made the run folder
    if args.deep == "all":
        return DeepPlan(seed=seed, everything=True)
    try:
        sample = int(args.deep)
    except ValueError:
        sample = 0
    if sample < 1:
        raise InvalidInputError(f"--deep takes a number of units ≥ 1 or 'all', got {args.deep!r}")
    return DeepPlan(seed=seed, sample=sample)
