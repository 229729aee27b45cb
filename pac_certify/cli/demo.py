"""``pac-certify demo``: certify a built-in example end to end and write the certificate."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "demo",
        help="run the built-in example and write its certificate",
        description="Certify a built-in example: 50 prior policies with known failure rates "
        "on 980 real environments (the size of the paper's smallest real dataset).",
    )
    parser.add_argument("--out", default="pac-certify-demo", help="output folder")
    parser.add_argument("--delta", type=float, default=0.01)
    parser.set_defaults(handler=run)


def example_costs(seed: int = 0, m: int = 50, n_envs: int = 980) -> np.ndarray:
    """A reproducible m×N 0/1 cost matrix: policies with failure rates spread over [0.1, 0.5]."""
    rng = np.random.default_rng(seed)
    rates = np.sort(rng.uniform(0.1, 0.5, size=m))
    return (rng.uniform(size=(m, n_envs)) < rates[:, None]).astype(np.float64)


def run(args: argparse.Namespace) -> int:
    from ..costs import save_costs
    from .certify import certify_file

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    costs_path = save_costs(out / "costs.npy", example_costs())
    return certify_file(costs_path, out=out, delta=args.delta)
