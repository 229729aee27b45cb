"""Environment specs: where the objects stand (shared by D and D_gen), and their short names.

The paper's placement distribution: x ~ U[0.45, 0.55] m, y ~ U[−0.05, 0.05] m, yaw ~ U[−π, π],
upright (§V-B; the paper writes the ranges in "cm", clearly meaning metres: the Panda's base is
at the origin).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["POSE_RANGES", "describe_object", "sample_pose"]

#: x, y in metres, yaw in radians
POSE_RANGES = {"x": (0.45, 0.55), "y": (-0.05, 0.05), "yaw": (-math.pi, math.pi)}


def sample_pose(rng: np.random.Generator) -> dict[str, float]:
    """A pose {"x", "y", "yaw"} drawn from ``POSE_RANGES`` (in that order)."""
    return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in POSE_RANGES.items()}


def describe_object(obj: Mapping[str, Any]) -> str:
    """A short name for an env spec's ``object``: "mug 12", "cylinder", "mesh file 'cup.obj'"."""
    kind = obj.get("kind") if isinstance(obj, Mapping) else None
    if kind == "mug":
        return f"mug {obj.get('index')}"
    if kind == "mesh":
        return f"mesh file {obj.get('file')!r}"
    return str(kind)
