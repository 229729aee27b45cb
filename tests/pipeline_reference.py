"""The stored reference of two toy smoke runs (point and Gaussian prior policies), made on the
code before the pipeline became a package (issue 14): what must not change when code moves.

``arrays(result)``: every cost matrix and prior parameter of a run (compared bit for bit);
``numbers(result)``: every number of its certificate except provenance (compared to 1e-9, never
bit for bit: the posterior comes from a solver). The point run's ``/occam/*`` numbers were taken
out of the stored reference since (issue 16): an Occam bound not paid for with a share of δ is no
longer computed.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

CONFIGS: dict[str, dict[str, Any]] = {
    "point": {"task": "toy", "preset": "smoke"},
    "gaussian": {"task": "toy", "preset": "smoke", "prior": {"policy": "gaussian"}},
}


def arrays(result: Any) -> dict[str, np.ndarray]:
    """Cost matrices and prior parameters of a ``RunResult`` (names → arrays)."""
    t = result.tables
    out = {
        "costs": result.costs,
        "test_costs": result.test_costs,
        "initial_real_costs": t.initial_real_costs,
        "initial_test_costs": t.initial_test_costs,
    }
    for p in range(len(t.generator_points)):
        out[f"p{p}/real_costs"] = t.real_costs[p]
        out[f"p{p}/test_costs"] = t.test_costs[p]
        out[f"p{p}/means"] = t.prior_means[p]
        out[f"p{p}/stds"] = t.prior_stds[p]
        out[f"p{p}/es_final_losses"] = t.es_final_losses[p]
    for b in t.baseline:
        out[f"baseline/N{b.n_envs}/costs"] = b.costs
        out[f"baseline/N{b.n_envs}/means"] = b.means
        if b.test_costs is not None:
            out[f"baseline/N{b.n_envs}/test_costs"] = b.test_costs
    if result.sampled_costs is not None:
        out["sampled_costs"] = result.sampled_costs
    if result.sampled_test_costs is not None:
        out["sampled_test_costs"] = result.sampled_test_costs
    return {k: np.ascontiguousarray(v) for k, v in out.items()}


def _leaves(node: Any, path: str, out: dict[str, float]) -> None:
    if isinstance(node, bool) or node is None or isinstance(node, str):
        return
    if isinstance(node, (int, float)):
        out[path] = float(node)
    elif isinstance(node, dict):
        for key, value in node.items():
            _leaves(value, f"{path}/{key}", out)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _leaves(value, f"{path}/{i}", out)


def numbers(result: Any) -> dict[str, float]:
    """Every numeric leaf of the certificate (provenance, inputs and figures left out)."""
    cert = json.loads(result.certificate.to_json())
    for key in ("provenance", "inputs", "created"):
        cert.pop(key, None)
    cert.get("comparisons", {}).pop("figures", None)
    out: dict[str, float] = {}
    _leaves(cert, "", out)
    assert all(math.isfinite(v) for v in out.values())
    return out


def run(kind: str, root: Any) -> Any:
    """The smoke run ``kind`` of ``CONFIGS`` in the run folder ``root`` (serial backend)."""
    from pac_certify.config import resolve_config
    from pac_certify.executors import make_executor
    from pac_certify.pipeline import run_pipeline
    from pac_certify.store import RunStore
    from simulators import RegisteredTask
    from simulators.toy import ToyTask

    config = resolve_config(CONFIGS[kind], presets=ToyTask().presets())
    with (
        RunStore(root, config_hash=config.hash, identity=config.identity()) as store,
        make_executor("serial") as executor,
    ):
        return run_pipeline(
            config, task_factory=RegisteredTask.of("toy", {}), executor=executor, store=store
        )


if __name__ == "__main__":  # regenerate, only for an intended and explained change of numbers
    import tempfile
    from pathlib import Path

    data = Path(__file__).parent / "data"
    stored_arrays, stored_numbers = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in CONFIGS:
            result = run(kind, Path(tmp) / kind)
            stored_arrays.update({f"{kind}/{k}": v for k, v in arrays(result).items()})
            stored_numbers[kind] = numbers(result)
    np.savez_compressed(data / "pipeline_reference.npz", **stored_arrays)
    text = json.dumps(stored_numbers, indent=1, sort_keys=True) + "\n"
    (data / "pipeline_reference.json").write_text(text)
