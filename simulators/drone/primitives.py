"""The motion-primitive library (paper §V-A, Fig. 2b): 25 smooth sigmoidal translations.

Primitive k moves the drone from its current position p to p + (dx, speed·T, dz) with
dx = offsets[k // 5], dz = offsets[k % 5]. Along the way

    p(t) = p + (dx·s(t), speed·t, dz·s(t)),
    s(t) = (σ(g(t − T/2)) − σ(−gT/2)) / (σ(gT/2) − σ(−gT/2)),

σ the logistic function, g = 6.5 (the original code's sigmoid(6.5(t − T/2)), normalised so the
primitive starts and ends exactly at its end points). Collisions are checked on the polyline
through the waypoints t_w = w·T/W, w = 1..W (W = 20): the drone, a sphere, sweeps each segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .world import DroneWorld

__all__ = ["PrimitiveLibrary", "build_library"]


@dataclass(frozen=True)
class PrimitiveLibrary:
    """Relative geometry of every primitive (independent of where it starts)."""

    #: (P, 3) end point minus start point
    end_offsets: np.ndarray
    #: (P, W, 3) waypoint w minus start point, w = 1..W (the last one equals ``end_offsets``)
    waypoints: np.ndarray
    #: (P,) max distance of a waypoint from the chord [0, end]: bounds the whole polyline
    chord_deviation: np.ndarray

    @property
    def size(self) -> int:
        return int(self.end_offsets.shape[0])


def _profile(world: DroneWorld, t: np.ndarray) -> np.ndarray:
    g, half = world.sigmoid_gain, world.duration / 2.0

    def sigma(x):
        return 1.0 / (1.0 + np.exp(-x))

    lo, hi = sigma(-g * half), sigma(g * half)
    s = (sigma(g * (t - half)) - lo) / (hi - lo)
    s[t >= world.duration] = 1.0  # exactly at the end point
    return s


def build_library(world: DroneWorld) -> PrimitiveLibrary:
    """The Cartesian product of ``world.offsets`` in (dx, dz), with its waypoints."""
    offsets = np.asarray(world.offsets, dtype=np.float64)
    dx = np.repeat(offsets, offsets.size)
    dz = np.tile(offsets, offsets.size)
    t = world.duration * np.arange(1, world.n_waypoints + 1) / world.n_waypoints
    s = _profile(world, t)
    waypoints = np.empty((dx.size, t.size, 3))
    waypoints[..., 0] = dx[:, None] * s[None, :]
    waypoints[..., 1] = (world.speed * t)[None, :]
    waypoints[..., 2] = dz[:, None] * s[None, :]
    end = waypoints[:, -1, :].copy()
    # distance of each waypoint (and the start, trivially 0) to the chord segment [0, end]
    ee = np.einsum("pi,pi->p", end, end)
    proj = np.clip(np.einsum("pwi,pi->pw", waypoints, end) / ee[:, None], 0.0, 1.0)
    gap = waypoints - proj[..., None] * end[:, None, :]
    deviation = np.sqrt(np.einsum("pwi,pwi->pw", gap, gap)).max(axis=1)
    for arr in (end, waypoints, deviation):
        arr.setflags(write=False)
    return PrimitiveLibrary(end, waypoints, deviation)
