"""The real set: procedural mugs as diverse as ShapeNet's (set ``procedural-v3``).

Mug ``index`` is a pure function of ``[MUG_SET_SEED, index]`` (``mug_params``), so the set is
shipped as code and regenerated bit for bit; ``export_mugs`` writes it as OBJ files. The ranges
follow what ShapeNet's mug category spans:

- **body profile** (outer radius r(z) from the rim radius R at the top): ``straight``;
  ``tapered`` (mostly narrower at the base, sometimes wider); ``bulged`` (a belly at
  mid-height); ``flared`` (a rim that opens outwards over the top third); ``waisted`` (narrower
  in the middle); height 6–13 cm, rim radius R 2.5–5 cm, wall 2.5–8 mm, bottom 4–12 mm;
- **handle** swept along a centre line in the plane of the mug's +x axis: ``round`` (a C),
  ``squared`` (a D: a superellipse), ``loop`` (a thin wire loop), ``angular`` (a trapezoid with
  sharp corners) and ``small`` (a short ear), with reach 1–3.5 cm, tube radius 2.5–7 mm, attached
  0.6–3 cm below the rim;
- **mass** from a density of 900–2200 kg/m³ (plastic to stoneware), at most 0.6 kg.

Geometry: the body is a closed surface of revolution (``_revolve``) and the handle a capped tube
(``_tube``) whose ends sink into the wall; both shells are watertight and overlap only inside the
wall. Collision parts (what PyBullet touches; ``v3`` since the layout changed): a solid bottom
slab, the mug's whole outer section up to the inside floor, on which alone an upright mug stands
(one contact manifold with the table instead of one per wall sector); ``MUG_SECTORS`` wall
sectors standing on it, split into height bands where a curved profile needs them in the top
``FINGER_ZONE`` (a band's hull strays at most ``WALL_CHORD`` from the profile; below the zone,
out of the fingers' reach, one band, whose hull fills in a curved wall's inside); a sector's
inner face is the chord of its arc (≤ 1.7 mm inside the wall at the middle); and the handle as
hulls of consecutive tube rings. Mass and inertia come from the watertight mesh, not the parts.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from pac_certify.errors import InvalidInputError

from .shapes import ObjectGeometry, make_geometry

__all__ = [
    "HANDLE_KINDS",
    "MUG_SECTORS",
    "MUG_SET",
    "MUG_SET_SEED",
    "PROFILES",
    "MugParams",
    "mug",
    "mug_params",
]

#: version tag of the procedural mug set; stored in every spec so a changed generator never
#: silently reinterprets an old spec
MUG_SET = "procedural-v3"
MUG_SET_SEED = 20_240_611
PROFILES = ("straight", "tapered", "bulged", "flared", "waisted")
HANDLE_KINDS = ("round", "squared", "loop", "angular", "small")
MUG_SECTORS = 12
_SECTIONS = 40  # angular resolution of the rendered body
_PROFILE_POINTS = 25  # z samples of the profile
_HANDLE_POINTS = 25  # samples of the handle's centre line
_HANDLE_SIDES = 10
_MAX_MASS = 0.6
#: how deep below the rim the wall's collision parts follow a curved profile closely
FINGER_ZONE = 0.07
#: the most a wall band's hull may stray from a curved profile, m
WALL_CHORD = 0.001


@dataclass(frozen=True)
class MugParams:
    """The numbers that define one procedural mug (metres, kilograms)."""

    index: int
    profile: str
    height: float
    rim_radius: float  # outer radius at the rim
    base_radius: float  # outer radius of the straight/tapered part at the base
    shape: float  # bulge (+), waist (−) or flare depth, m (0 for straight/tapered)
    flare_start: float  # share of the height where a flare begins
    wall: float
    bottom: float
    handle: str
    handle_top: float  # height of the handle's top attachment
    handle_span: float  # top minus bottom attachment height
    handle_reach: float  # how far the handle's centre line stands out of the wall
    handle_radius: float  # radius of the handle's cross-section
    density: float  # kg/m³

    def outer_radius(self, z: np.ndarray | float) -> np.ndarray:
        """Outer radius of the body at height z (the profile r(z))."""
        s = np.clip(np.asarray(z, dtype=np.float64) / self.height, 0.0, 1.0)
        if self.profile == "flared":
            top = self.rim_radius - self.shape  # the body's radius where the flare ends
            body = self.base_radius + (top - self.base_radius) * s
            t = np.clip((s - self.flare_start) / (1.0 - self.flare_start), 0.0, 1.0)
            return body + self.shape * t * t
        linear = self.base_radius + (self.rim_radius - self.base_radius) * s
        return linear + self.shape * np.sin(math.pi * s)

    @property
    def curved(self) -> bool:
        """The profile is not a straight line in (r, z) (its collision parts need bands)."""
        return self.profile in ("bulged", "flared", "waisted")


def mug_params(index: int) -> MugParams:
    """Parameters of mug ``index`` of the shipped set; a pure function of the index."""
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise InvalidInputError(f"mug index must be an integer >= 0, got {index!r}")
    rng = np.random.default_rng([MUG_SET_SEED, int(index)])
    profile = PROFILES[int(rng.integers(len(PROFILES)))]
    height = float(rng.uniform(0.06, 0.13))
    rim = float(rng.uniform(0.025, 0.05))
    base, shape, flare_start = rim, 0.0, 1.0
    if profile == "tapered":  # mostly narrower at the base, like most mugs
        base = rim * (rng.uniform(0.72, 0.92) if rng.random() < 0.75 else rng.uniform(1.04, 1.12))
    elif profile == "bulged":
        base = rim * rng.uniform(0.85, 1.0)
        shape = float(rng.uniform(0.003, 0.01))
    elif profile == "flared":
        shape = float(rng.uniform(0.004, 0.01))
        base = (rim - shape) * rng.uniform(0.85, 1.0)
        flare_start = float(rng.uniform(0.55, 0.8))
    elif profile == "waisted":
        base = rim * rng.uniform(0.95, 1.08)
        shape = -float(rng.uniform(0.003, 0.008))
    wall = float(rng.uniform(0.0025, 0.008))
    bottom = float(rng.uniform(0.004, 0.012))
    handle = HANDLE_KINDS[int(rng.integers(len(HANDLE_KINDS)))]
    below_rim, span, reach, radius = {
        "round": ((0.006, 0.025), (0.035, 0.07), (0.015, 0.03), (0.004, 0.007)),
        "squared": ((0.006, 0.025), (0.04, 0.08), (0.015, 0.03), (0.004, 0.007)),
        "loop": ((0.006, 0.02), (0.03, 0.06), (0.02, 0.035), (0.0025, 0.0035)),
        "angular": ((0.006, 0.025), (0.035, 0.075), (0.015, 0.03), (0.0035, 0.006)),
        "small": ((0.01, 0.03), (0.018, 0.03), (0.01, 0.016), (0.003, 0.005)),
    }[handle]
    top = height - float(rng.uniform(*below_rim))
    span_m = min(float(rng.uniform(*span)), top - bottom - 0.008)
    return MugParams(
        index=int(index),
        profile=profile,
        height=height,
        rim_radius=rim,
        base_radius=float(base),
        shape=shape,
        flare_start=flare_start,
        wall=wall,
        bottom=bottom,
        handle=handle,
        handle_top=top,
        handle_span=span_m,
        handle_reach=float(rng.uniform(*reach)),
        handle_radius=float(rng.uniform(*radius)),
        density=float(rng.uniform(900.0, 2200.0)),
    )


# --------------------------------------------------------------------------- meshes


def _revolve(profile_rz: np.ndarray, sections: int) -> tuple[np.ndarray, np.ndarray]:
    """Closed surface of revolution of an (r, z) polyline that starts and ends on the axis.

    The polyline runs from the axis at the bottom, up the outside and back down the inside, so
    the surface is oriented outwards; the two axis points become single vertices (poles).
    """
    ring_pts = profile_rz[1:-1]
    n_ring, angles = len(ring_pts), 2.0 * math.pi * np.arange(sections) / sections
    ring = np.stack(
        [
            np.outer(ring_pts[:, 0], np.cos(angles)),
            np.outer(ring_pts[:, 0], np.sin(angles)),
            np.repeat(ring_pts[:, 1][:, None], sections, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    bottom_pole, top_pole = n_ring * sections, n_ring * sections + 1
    vertices = np.vstack([ring, [[0.0, 0.0, profile_rz[0, 1]], [0.0, 0.0, profile_rz[-1, 1]]]])
    j = np.arange(sections)
    jn = (j + 1) % sections
    faces = [np.stack([np.full(sections, bottom_pole), jn, j], axis=1)]
    for i in range(n_ring - 1):
        a, b = i * sections + j, i * sections + jn
        c, d = (i + 1) * sections + jn, (i + 1) * sections + j
        faces.append(np.stack([a, b, c], axis=1))
        faces.append(np.stack([a, c, d], axis=1))
    last = (n_ring - 1) * sections
    faces.append(np.stack([np.full(sections, top_pole), last + j, last + jn], axis=1))
    return vertices, np.vstack(faces)


def _handle_centre_line(p: MugParams) -> np.ndarray:
    """Points (x, 0, z) of the handle's centre line, from the top attachment to the bottom."""
    u = np.linspace(0.0, 1.0, _HANDLE_POINTS)
    if p.handle == "angular":  # out and down, straight down, back in: sharp corners
        corners_u = np.array([0.0, 0.3, 0.7, 1.0])
        out = np.interp(u, corners_u, [0.0, 1.0, 1.0, 0.0])
        drop = np.interp(u, corners_u, [0.0, 0.2, 0.8, 1.0])
    elif p.handle == "squared":  # a superellipse: a D
        c, s = np.cos(math.pi * u), np.sin(math.pi * u)
        out = np.abs(s) ** 0.3
        drop = 0.5 * (1.0 - np.sign(c) * np.abs(c) ** 0.3)
    else:  # round, loop, small: a half-sine C
        out = np.sin(math.pi * u)
        drop = 0.5 * (1.0 - np.cos(math.pi * u))
    z = p.handle_top - p.handle_span * drop
    x_wall = p.outer_radius(z) - 0.5 * p.wall
    # the ends sit in the wall, their cross-section inside it (not poking into the mug)
    end = max(0.0, p.handle_radius - 0.5 * p.wall + 0.0005)
    x = x_wall + end + (p.handle_reach + 0.5 * p.wall - end) * out
    return np.stack([x, np.zeros_like(x), z], axis=1)


def _tube(centre: np.ndarray, radius: float, sides: int) -> tuple[np.ndarray, np.ndarray, list]:
    """A capped tube along a planar (x, z) centre line; returns vertices, faces, circle rings."""
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    binormal = np.array([0.0, 1.0, 0.0])
    normal = np.cross(binormal, tangent)
    phi = 2.0 * math.pi * np.arange(sides) / sides
    rings = [
        c + radius * (np.cos(phi)[:, None] * nrm + np.sin(phi)[:, None] * binormal)
        for c, nrm in zip(centre, normal, strict=True)
    ]
    vertices = np.vstack([*rings, centre[0], centre[-1]])
    n = len(centre)
    j = np.arange(sides)
    jn = (j + 1) % sides
    faces = []
    for i in range(n - 1):
        a, b = i * sides + j, i * sides + jn
        c, d = (i + 1) * sides + jn, (i + 1) * sides + j
        faces.append(np.stack([a, c, b], axis=1))
        faces.append(np.stack([a, d, c], axis=1))
    start, end = n * sides, n * sides + 1
    faces.append(np.stack([np.full(sides, start), j, jn], axis=1))
    last = (n - 1) * sides
    faces.append(np.stack([np.full(sides, end), last + jn, last + j], axis=1))
    return vertices, np.vstack(faces), rings


def _chord_gap(p: MugParams, z0: float, z1: float) -> float:
    """Largest radial gap between the profile r(z) on [z0, z1] and the chord between its ends
    (what the hull of a wall band there adds to or cuts from the wall)."""
    z = np.linspace(z0, z1, 17)
    r = p.outer_radius(z)
    chord = r[0] + (r[-1] - r[0]) * (z - z0) / (z1 - z0)
    return float(np.abs(r - chord).max())


def _band_edges(p: MugParams) -> list[float]:
    """Heights that split the wall (from the bottom's top up to the rim) into bands.

    In the top ``FINGER_ZONE`` (as deep as a finger can reach: the network's grasps stay within
    ~5.3 cm of the top, the planner's within 4 cm) the bands are short enough that a band's hull
    is within ``WALL_CHORD`` of the profile; below it, where only a tilting mug can touch
    anything, the wall is one band (its hull fills in a curved profile's inside).
    """
    if not p.curved:  # a straight or tapered wall's hulls are exact
        return [p.bottom, p.height]
    zone = max(p.bottom, p.height - FINGER_ZONE)
    edges = [p.height]
    while edges[-1] > zone + 1e-9:
        top, low = edges[-1], zone
        while _chord_gap(p, low, top) > WALL_CHORD:
            low = 0.5 * (low + top)
        edges.append(low)
    if zone > p.bottom + 1e-9:
        edges.append(p.bottom)
    return edges[::-1]


def _wall_parts(p: MugParams) -> list[np.ndarray]:
    """Convex collision parts: the bottom, and the wall as sectors × height bands.

    The bottom is one solid slab, the mug's full outer section from the table to the inside
    floor, so an upright mug touches the table with a single convex part (a few contacts, not one
    manifold per wall sector); the wall's sectors stand on it.
    """
    parts = []
    angles = math.pi * np.arange(2 * MUG_SECTORS) / MUG_SECTORS  # sector edges and middles
    slab_z = np.array([0.0, p.bottom])
    slab_r = p.outer_radius(slab_z)
    parts.append(
        np.array(
            [
                (r * math.cos(a), r * math.sin(a), z)
                for r, z in zip(slab_r, slab_z, strict=True)
                for a in angles
            ]
        )
    )
    edges = _band_edges(p)
    for z0, z1 in itertools.pairwise(edges):
        z = np.linspace(z0, z1, 6 if p.curved else 2)
        r_out = p.outer_radius(z)
        r_in = r_out - p.wall
        for k in range(MUG_SECTORS):
            a0, a1 = 2.0 * math.pi * k / MUG_SECTORS, 2.0 * math.pi * (k + 1) / MUG_SECTORS
            am = 0.5 * (a0 + a1)
            pts = [
                (r * math.cos(a), r * math.sin(a), zz)
                for r_list, sector_angles in ((r_out, (a0, am, a1)), (r_in, (a0, a1)))
                for r, zz in zip(r_list, z, strict=True)
                for a in sector_angles
            ]
            parts.append(np.array(pts))
    return parts


def mug(index: int) -> ObjectGeometry:
    """Mug ``index`` of the procedural set (deterministic): body, bottom and handle."""
    p = mug_params(index)
    z_out = np.linspace(0.0, p.height, _PROFILE_POINTS)
    z_in = np.linspace(p.height, p.bottom, _PROFILE_POINTS)
    profile = np.vstack(
        [
            [[0.0, 0.0]],
            np.stack([p.outer_radius(z_out), z_out], 1),
            np.stack([p.outer_radius(z_in) - p.wall, z_in], 1),
            [[0.0, p.bottom]],
        ]
    )
    body_v, body_f = _revolve(profile, _SECTIONS)
    handle_v, handle_f, rings = _tube(_handle_centre_line(p), p.handle_radius, _HANDLE_SIDES)
    vertices = np.vstack([body_v, handle_v])
    faces = np.vstack([body_f, handle_f + len(body_v)])
    parts = _wall_parts(p)
    step = 3
    parts += [np.vstack(rings[i : i + step + 1]) for i in range(0, len(rings) - 1, step)]
    info = {
        "kind": "mug",
        "set": MUG_SET,
        "index": p.index,
        "profile": p.profile,
        "handle": p.handle,
    }
    return make_geometry(
        f"mug-{p.index:04d}", vertices, faces, parts, info, density=p.density, max_mass=_MAX_MASS
    )
