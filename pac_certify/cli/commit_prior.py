"""``pac-certify commit-prior``: a signed commitment to a prior, made before the real data.

    pac-certify commit-prior prior.json --key KEY --out commitment.json   # {policy: weight}
    pac-certify commit-prior prior.csv --policies names.txt --key KEY --out commitment.json
    pac-certify commit-prior --uniform --policies names.txt --key KEY --out commitment.json
    pac-certify commit-prior RUN/ --key KEY --out commitment.json        # a run's frozen prior

Give the commitment (and KEY.pub) to the auditor before collecting the real environments; they
later check the certificate's prior against their copy: ``pac-certify verify CERT --commitment
commitment.json --public-key KEY.pub``. Policies are identified by name (the cost matrix's row
labels), or, for a run folder, by the SHA-256 of each frozen prior policy's parameters.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "commit-prior",
        help="write a signed commitment to a prior (policies and q0), before the real data",
        description="Commit to the prior q0 over named policies (a prior file, or --uniform "
        "with --policies), or to a run folder's frozen prior, and sign it with KEY (Ed25519). "
        "An auditor who holds it before the real data are collected can check any certificate "
        "against it: `pac-certify verify CERT --commitment FILE --public-key KEY.pub`.",
    )
    parser.add_argument(
        "source", nargs="?", help="prior file (.json mapping, .csv, .npy) or a run folder"
    )
    parser.add_argument(
        "--policies", help="text file naming the m policies, one per line, in the prior's order"
    )
    parser.add_argument("--uniform", action="store_true", help="q0 uniform over --policies")
    parser.add_argument("--key", required=True, help="Ed25519 private key (PEM), see keygen")
    parser.add_argument("--out", required=True, help="commitment file to write (JSON)")
    parser.add_argument("--created", help="timestamp to record (default: now, UTC)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import InvalidInputError
    from ..provenance import utc_now
    from ..run_folder import is_run_folder
    from ..signing import load_private_key, prior_commitment, sign_statement

    key = load_private_key(args.key)  # before any work: a bad key is refused first
    if args.source and is_run_folder(args.source):
        policies, prior, source = _from_run(Path(args.source))
    elif args.source or args.uniform:
        policies, prior, source = _from_prior(args)
    else:
        raise InvalidInputError("give a prior file, a run folder, or --uniform --policies FILE")
    statement = prior_commitment(policies, prior, created=args.created or utc_now(), source=source)
    signed = sign_statement(statement, key)
    signed.write(args.out)
    print(
        f"wrote {args.out}: commitment to a prior over {len(policies)} policies "
        f"(q0 SHA-256 {statement['prior_content_sha256'][:16]}…), signed by key {signed.key_id}"
    )
    return 0


def _names(path: str) -> list[str]:
    from ..errors import InvalidInputError

    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(f"--policies file {path!r} does not exist")
    try:
        names = [line.strip() for line in p.read_text(encoding="utf-8").splitlines()]
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"--policies file {path!r} is not UTF-8 text") from exc
    names = [n for n in names if n]
    if not names:
        raise InvalidInputError(f"--policies file {path!r} names no policy")
    return names


def _from_prior(args: argparse.Namespace) -> tuple[list[str], list[float], str]:
    import json

    import numpy as np

    from .._validate import check_probability_vector
    from ..costs import load_prior
    from ..errors import InvalidInputError

    names = _names(args.policies) if args.policies else None
    if args.uniform:
        if args.source or names is None:
            raise InvalidInputError("--uniform takes --policies and no prior file")
        return names, np.full(len(names), 1.0 / len(names)).tolist(), "uniform over --policies"
    path = Path(args.source)
    if names is None:
        try:  # a {policy: weight} mapping names its policies itself
            data = json.loads(path.read_text(encoding="utf-8")) if path.suffix == ".json" else None
        except (OSError, ValueError, UnicodeDecodeError):
            data = None
        if not isinstance(data, dict):
            raise InvalidInputError(
                f"prior file {path.name!r} does not name its policies: pass --policies"
            )
        names = [str(k) for k in data]
    prior = load_prior(path, m=len(names), policy_names=names)
    # the vector certify uses: validated and renormalised the same way
    prior = check_probability_vector(prior, "prior", length=len(names))
    return names, prior.tolist(), f"prior file {path.name}"


def _from_run(root: Path) -> tuple[list[str], list[float], str]:
    import numpy as np

    from ..errors import InvalidInputError
    from ..run_folder import RunFolder, frozen_prior_identities

    view = RunFolder.open(root)
    index = view.read_json("prior/index.json")
    if not isinstance(index, dict) or not index.get("points"):
        raise InvalidInputError(f"{root}: no frozen prior ({'; '.join(view.problems) or 'none'})")
    record = index["points"][0]
    params = view.read_npz(record["params_file"])
    if params is None or view.sha256_of(record["params_file"]) != record["params_sha256"]:
        raise InvalidInputError(f"{root}: the frozen prior {record['params_file']} is damaged")
    identities = frozen_prior_identities(params)
    m = len(identities)
    source = (
        f"frozen prior of run folder {root.name} (prior/index.json SHA-256 "
        f"{view.sha256_of('prior/index.json')})"
    )
    return identities, np.full(m, 1.0 / m).tolist(), source
