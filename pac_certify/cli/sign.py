"""``pac-certify sign CERTIFICATE.json --key KEY``: an Ed25519 signature of a certificate."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "sign",
        help="sign a certificate (Ed25519) so auditors can check who made it",
        description="Sign the canonical JSON of CERTIFICATE.json and its input hashes (see "
        "pac_certify.signing) with the Ed25519 private KEY; writes CERTIFICATE.json.sig next "
        "to it and re-renders certificate.html/.md there if they exist. Check with "
        "`pac-certify verify CERTIFICATE.json --public-key KEY.pub`. Needs the sign extra.",
    )
    parser.add_argument("certificate", help="the certificate.json to sign")
    parser.add_argument("--key", required=True, help="Ed25519 private key (PEM), see keygen")
    parser.add_argument("--out", help="signature file (default: CERTIFICATE.json.sig)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..certificate import read_certificate_json
    from ..signing import certificate_statement, load_private_key, sign_statement

    path = Path(args.certificate)
    data = read_certificate_json(path)
    key = load_private_key(args.key)
    signed = sign_statement(certificate_statement(data), key)
    target = Path(args.out) if args.out else path.with_name(path.name + ".sig")
    signed.write(target)
    print(f"wrote {target}: Ed25519 signature by key {signed.key_id}")
    if args.out is None:
        _rerender(data, path.parent)
    return 0


def _rerender(data: dict, folder: Path) -> None:
    """The documents next to the certificate say it is signed (when they exist)."""
    formats = tuple(f for f in ("html", "md") if (folder / f"certificate.{f}").is_file())
    if not formats:
        return
    try:
        from reports.rendering import render
    except ImportError:  # the report extra is not installed: the documents stay as they are
        return
    render(data, folder, formats=formats)
    print(f"re-rendered {', '.join(f'certificate.{f}' for f in formats)}")
