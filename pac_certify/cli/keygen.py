"""``pac-certify keygen KEY``: a new Ed25519 key pair for ``sign`` and ``commit-prior``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "keygen",
        help="write a new Ed25519 key pair (KEY, mode 0600, and KEY.pub)",
        description="Write a new Ed25519 private key to KEY (PEM, PKCS#8, unencrypted, mode "
        "0600) and its public key to KEY.pub (PEM). Give KEY.pub to auditors: `pac-certify "
        "verify --public-key KEY.pub`. Needs the sign extra.",
    )
    parser.add_argument("key", help="private key file to create (refused if it exists)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..signing import generate_key, key_id, load_public_key

    private, public = generate_key(args.key)
    print(f"wrote {private} (private, keep it secret) and {public} (public)")
    print(f"key id {key_id(load_public_key(public))}")
    return 0
