"""Regenerate the shipped base networks (the warm start of algorithm A for the drone task).

    OPENBLAS_NUM_THREADS=1 python -m simulators.drone.train_base --n-obstacles 10 15 20 23 25 30

trains by ``imitation.train_base_network`` on D_gen(N_O) only (fixed seeds; no real
environment is ever drawn) and writes ``simulators/drone/data/base_no{N_O}.npz`` (``params``
and the recipe as JSON, no pickles) and prints its SHA-256. With BLAS pinned to one thread the
result is bit for bit the same on the same machine and library versions.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import io
import json
import os
import time
from pathlib import Path

import numpy as np

from .imitation import ImitationConfig, train_base_network
from .weights import base_path

__all__ = ["BASE_CONFIG", "SWEEP_N_O", "main", "write_base"]

#: the generator sweep of paper §V-A (Fig. 3): a base network is shipped for each
SWEEP_N_O = (10, 15, 20, 23, 25, 30)
#: the recipe of the shipped weights (one per N_O; the same settings for every N_O)
BASE_CONFIG = {
    "envs_per_round": 160,
    "rounds": 7,
    "epochs": 15,
    "learning_rate": 0.003,
    "lr_schedule": "cosine",
    "validation_envs": 300,
    "seed": 0,
    "planner": "search",
}


def write_base(theta: np.ndarray, config: ImitationConfig, record: dict, path: Path) -> str:
    """Write the weights and their recipe to ``path``; returns the file's SHA-256 (a pure
    function of the two: the training history is printed, not stored)."""
    meta = {"config": dataclasses.asdict(config)}
    for row in record["history"]:
        print(json.dumps(row))
    buf = io.BytesIO()
    np.savez(buf, params=np.asarray(theta, np.float64), recipe=np.array(json.dumps(meta)))
    data = buf.getvalue()
    path.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--n-obstacles", type=int, nargs="+", required=True, help="N_O, one or more (the sweep: "
        + " ".join(str(n) for n in SWEEP_N_O) + ")"
    )  # fmt: skip
    parser.add_argument("--out", type=Path, help="folder (default: simulators/drone/data)")
    parser.add_argument(
        "--recipe", type=json.loads, default={},
        help="JSON overrides of the recipe (e.g. a reduced one for tests)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if os.environ.get("OPENBLAS_NUM_THREADS") != "1":
        print("warning: set OPENBLAS_NUM_THREADS=1 for bit-for-bit results")
    for n_obstacles in args.n_obstacles:
        config = ImitationConfig(n_obstacles=n_obstacles, **{**BASE_CONFIG, **args.recipe})
        wall, cpu = time.perf_counter(), time.process_time()
        theta, record = train_base_network(config)
        path = base_path(n_obstacles)
        if args.out is not None:
            path = args.out / path.name
        digest = write_base(theta, config, record, path)
        print(f"{path}: sha256 {digest} ({time.perf_counter() - wall:.0f} s wall, "
              f"{time.process_time() - cpu:.0f} s CPU)")  # fmt: skip


if __name__ == "__main__":
    main()
