"""Object geometry: the generator's hollow cylinders (D_gen) and the procedural mug set (D).

Every object is an ``ObjectGeometry``: a closed triangle mesh (what the depth camera sees and what
``export_mugs`` writes) plus a list of convex parts (what PyBullet collides with). Coordinates are
metres in the object frame: the object stands upright on z = 0, its body axis is the z axis.

- ``hollow_cylinder`` is the paper's generative model: a ``trimesh`` annulus (open at both ends, no
  bottom), collided as a ring of ``CYLINDER_SECTORS`` convex annular sectors.
- ``mug`` builds mug number ``index`` of the procedural set from the seed ``[MUG_SET_SEED, index]``:
  a revolved body (straight, tapered or bulged profile, wall thickness, a closed bottom) and a
  handle swept along a half-sine arc, its ends sunk into the wall. The body and the handle are two
  closed, consistently wound shells whose ends overlap inside the wall (no boolean library is
  needed and both shells are watertight). The convex parts are exact for the outside of the mug:
  ``MUG_SECTORS`` wall sectors (the outer profile is convex in z for every profile kind), one bottom
  slab and ``HANDLE_SEGMENTS`` handle pieces; the hull of a wall sector also fills the part of the
  mug's inside between the inner profile's chord and the inner wall, which only matters for a
  finger inside the mug.

Nothing here needs PyBullet; ``trimesh`` is used for the cylinder mesh and the mass properties.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pac_certify.errors import InvalidInputError

__all__ = [
    "CYLINDER_SECTORS",
    "DENSITY",
    "FINGER_TIP_BELOW_TARGET",
    "GRIPPER_OPENING",
    "HANDLE_SEGMENTS",
    "MUG_SECTORS",
    "MUG_SET",
    "MUG_SET_SEED",
    "MugParams",
    "ObjectGeometry",
    "hollow_cylinder",
    "mug",
    "mug_params",
    "sample_cylinder_dims",
]

#: version tag of the procedural mug set; stored in every spec so a changed generator never
#: silently reinterprets an old spec
MUG_SET = "procedural-v1"
MUG_SET_SEED = 20_210_507
#: total opening of the Panda gripper (two fingers of 4 cm travel), m
GRIPPER_OPENING = 0.08
#: the Panda's fingertips are this far below its ``panda_grasptarget`` link (URDF: finger joints
#: 58.4 mm below the hand, finger mesh 53.8 mm long; grasp target 105 mm below the hand)
FINGER_TIP_BELOW_TARGET = 0.0584 + 0.053849 - 0.105
#: density of every object, kg/m³ (a light plastic; both sets use the same)
DENSITY = 1000.0
CYLINDER_SECTORS = 12
MUG_SECTORS = 12
HANDLE_SEGMENTS = 6
_MESH_SECTIONS = 40  # angular resolution of the rendered meshes


@dataclass(frozen=True)
class ObjectGeometry:
    """A rigid object: a closed render mesh, convex collision parts and its mass properties."""

    name: str
    vertices: np.ndarray  # (n, 3) float64, m
    faces: np.ndarray  # (k, 3) int64, counter-clockwise seen from outside
    convex_parts: tuple[np.ndarray, ...]  # each (p, 3) float64: the points whose hull is a part
    mass: float  # kg
    center_of_mass: tuple[float, float, float]
    inertia_diagonal: tuple[float, float, float]  # kg m² about the centre of mass
    top_height: float  # highest point above the table, m
    info: dict[str, Any] = field(default_factory=dict, compare=False)
    friction: float = 0.8  # Bullet's lateral friction coefficient of the object's surface

    def trimesh(self):  # -> trimesh.Trimesh (imported lazily)
        """The render mesh as a ``trimesh.Trimesh``."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def _mass_properties(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, tuple, tuple]:
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    volume = float(mesh.volume)
    if not volume > 0.0:
        raise InvalidInputError(f"mesh must enclose a positive volume, got {volume!r} m³")
    mass = DENSITY * volume
    com = tuple(float(c) for c in mesh.center_mass)
    inertia = mesh.moment_inertia * DENSITY  # about the centre of mass, in the mesh frame
    return mass, com, tuple(float(v) for v in np.diag(inertia))


def _geometry(name: str, vertices, faces, parts, info) -> ObjectGeometry:
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    mass, com, inertia = _mass_properties(vertices, faces)
    return ObjectGeometry(
        name=name,
        vertices=vertices,
        faces=faces,
        convex_parts=tuple(np.ascontiguousarray(p, dtype=np.float64) for p in parts),
        mass=mass,
        center_of_mass=com,
        inertia_diagonal=inertia,
        top_height=float(vertices[:, 2].max()),
        info=info,
    )


# --------------------------------------------------------------------------- cylinders (D_gen)


def sample_cylinder_dims(
    rng: np.random.Generator,
    *,
    max_inner_radius: float,
    min_inner_radius: float,
    min_wall: float,
) -> dict[str, float]:
    """Draw (inner radius, outer radius, height) of a hollow cylinder, the paper's D_gen (§V-B).

    inner ~ U[min_inner_radius, max_inner_radius]; outer ~ U[inner + min_wall, 2 max_inner_radius]
    (the largest outer radius is twice the largest inner one); height ~ U[2 max_inner_radius,
    2 max_outer_radius] with max_outer_radius = 2 max_inner_radius.
    """
    r_in_max = float(max_inner_radius)
    r_in_min = float(min_inner_radius)
    wall = float(min_wall)
    for name, value in (
        ("max_inner_radius", r_in_max),
        ("min_inner_radius", r_in_min),
        ("min_wall", wall),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise InvalidInputError(f"{name} must be a positive length in metres, got {value!r}")
    if r_in_min > r_in_max:
        raise InvalidInputError(
            f"min_inner_radius must be <= max_inner_radius, got {r_in_min!r} > {r_in_max!r}"
        )
    r_out_max = 2.0 * r_in_max
    if 2.0 * r_out_max > GRIPPER_OPENING - 0.004:
        raise InvalidInputError(
            f"max_inner_radius must be <= {(GRIPPER_OPENING - 0.004) / 4:.4f} m so the widest "
            f"cylinder (outer diameter 4 * max_inner_radius) fits the {GRIPPER_OPENING * 100:.0f} "
            f"cm gripper, got {r_in_max!r}"
        )
    if r_in_max + wall >= r_out_max:
        raise InvalidInputError(
            f"min_wall must be < max_inner_radius so outer > inner is possible, got {wall!r}"
        )
    inner = float(rng.uniform(r_in_min, r_in_max))
    outer = float(rng.uniform(inner + wall, r_out_max))
    height = float(rng.uniform(2.0 * r_in_max, 2.0 * r_out_max))
    return {"inner_radius": inner, "outer_radius": outer, "height": height}


def hollow_cylinder(inner_radius: float, outer_radius: float, height: float) -> ObjectGeometry:
    """A hollow cylinder (open tube) standing on z = 0, made with ``trimesh.creation.annulus``."""
    import trimesh

    r_in, r_out, h = float(inner_radius), float(outer_radius), float(height)
    if not (0.0 < r_in < r_out and h > 0.0 and all(map(math.isfinite, (r_in, r_out, h)))):
        raise InvalidInputError(
            "cylinder needs 0 < inner_radius < outer_radius and height > 0, got "
            f"inner_radius={r_in!r}, outer_radius={r_out!r}, height={h!r}"
        )
    mesh = trimesh.creation.annulus(r_min=r_in, r_max=r_out, height=h, sections=_MESH_SECTIONS)
    vertices = np.asarray(mesh.vertices) + np.array([0.0, 0.0, h / 2.0])
    parts = []
    for k in range(CYLINDER_SECTORS):
        a0, a1 = (2.0 * math.pi * k / CYLINDER_SECTORS, 2.0 * math.pi * (k + 1) / CYLINDER_SECTORS)
        am = 0.5 * (a0 + a1)
        ring = [(r_in, a0), (r_in, a1), (r_out, a0), (r_out, am), (r_out, a1)]
        parts.append([(r * math.cos(a), r * math.sin(a), z) for z in (0.0, h) for r, a in ring])
    info = {"kind": "cylinder", "inner_radius": r_in, "outer_radius": r_out, "height": h}
    return _geometry("cylinder", vertices, mesh.faces, parts, info)


# --------------------------------------------------------------------------- mugs (D)


@dataclass(frozen=True)
class MugParams:
    """The numbers that define one procedural mug (metres)."""

    index: int
    profile: str  # "straight" | "tapered" | "bulged"
    height: float
    top_radius: float  # outer radius at the rim
    bottom_radius: float  # outer radius at the base
    bulge: float  # extra outer radius at mid-height (bulged profile only)
    wall: float  # horizontal wall thickness
    bottom: float  # thickness of the bottom
    handle_top: float  # heights where the handle's centre line enters the wall
    handle_bottom: float
    handle_reach: float  # how far the handle's centre line stands out of the wall
    handle_radius: float  # radius of the handle's round cross-section

    def outer_radius(self, z: np.ndarray | float) -> np.ndarray:
        """Outer radius of the body at height z (the profile r(z))."""
        s = np.clip(np.asarray(z, dtype=np.float64) / self.height, 0.0, 1.0)
        r = self.bottom_radius + (self.top_radius - self.bottom_radius) * s
        return r + self.bulge * np.sin(math.pi * s)


def mug_params(index: int) -> MugParams:
    """Parameters of mug ``index`` of the shipped set; a pure function of the index."""
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise InvalidInputError(f"mug index must be an integer >= 0, got {index!r}")
    rng = np.random.default_rng([MUG_SET_SEED, int(index)])
    profile = ("straight", "tapered", "bulged")[int(rng.integers(3))]
    height = rng.uniform(0.065, 0.105)
    top = rng.uniform(0.025, 0.0345)
    bottom, bulge = top, 0.0
    if profile == "tapered":  # mostly wider at the top, like most mugs; sometimes the other way
        bottom = top * (rng.uniform(0.72, 0.92) if rng.random() < 0.75 else rng.uniform(1.04, 1.1))
        bottom = min(bottom, 0.0355)
    elif profile == "bulged":
        bottom = top * rng.uniform(0.85, 1.0)
        bulge = min(rng.uniform(0.003, 0.008), 0.037 - max(top, bottom))
    wall = rng.uniform(0.003, 0.007)
    base = rng.uniform(0.004, 0.01)
    handle_top = height - rng.uniform(0.008, 0.022)
    handle_bottom = max(handle_top - rng.uniform(0.03, 0.055), base + 0.012)
    return MugParams(
        index=int(index),
        profile=profile,
        height=float(height),
        top_radius=float(top),
        bottom_radius=float(bottom),
        bulge=float(bulge),
        wall=float(wall),
        bottom=float(base),
        handle_top=float(handle_top),
        handle_bottom=float(handle_bottom),
        handle_reach=float(rng.uniform(0.012, 0.024)),
        handle_radius=float(rng.uniform(0.0035, 0.0065)),
    )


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
    faces = []
    j = np.arange(sections)
    jn = (j + 1) % sections
    faces.append(np.stack([np.full(sections, bottom_pole), jn, j], axis=1))
    for i in range(n_ring - 1):
        a, b = i * sections + j, i * sections + jn
        c, d = (i + 1) * sections + jn, (i + 1) * sections + j
        faces.append(np.stack([a, b, c], axis=1))
        faces.append(np.stack([a, c, d], axis=1))
    last = (n_ring - 1) * sections
    faces.append(np.stack([np.full(sections, top_pole), last + j, last + jn], axis=1))
    return vertices, np.vstack(faces)


def _handle_centre_line(p: MugParams, n: int) -> np.ndarray:
    """Points (x, 0, z) of the handle's centre line: a half-sine arc between the two ends."""
    u = np.linspace(0.0, 1.0, n)
    z = p.handle_bottom + (p.handle_top - p.handle_bottom) * 0.5 * (1.0 - np.cos(math.pi * u))
    x_wall = p.outer_radius(z) - 0.5 * p.wall  # the ends sit in the middle of the wall
    x = x_wall + (p.handle_reach + 0.5 * p.wall) * np.sin(math.pi * u)
    return np.stack([x, np.zeros(n), z], axis=1)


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


def mug(index: int) -> ObjectGeometry:
    """Mug ``index`` of the procedural set (deterministic): body + bottom + handle."""
    p = mug_params(index)
    n_prof = 14
    z_out = np.linspace(0.0, p.height, n_prof)
    z_in = np.linspace(p.height, p.bottom, n_prof)
    r_out = p.outer_radius(z_out)
    r_in = p.outer_radius(z_in) - p.wall
    profile = np.vstack(
        [[[0.0, 0.0]], np.stack([r_out, z_out], 1), np.stack([r_in, z_in], 1), [[0.0, p.bottom]]]
    )
    body_v, body_f = _revolve(profile, _MESH_SECTIONS)
    centre = _handle_centre_line(p, 3 * HANDLE_SEGMENTS + 1)
    handle_v, handle_f, rings = _tube(centre, p.handle_radius, 12)
    vertices = np.vstack([body_v, handle_v])
    faces = np.vstack([body_f, handle_f + len(body_v)])

    parts: list[np.ndarray] = []
    for k in range(MUG_SECTORS):
        a0, a1 = 2.0 * math.pi * k / MUG_SECTORS, 2.0 * math.pi * (k + 1) / MUG_SECTORS
        am = 0.5 * (a0 + a1)
        pts = [
            (r * math.cos(a), r * math.sin(a), z)
            for r_list, z_list, angs in (
                (r_out, z_out, (a0, am, a1)),
                (r_in, z_in, (a0, a1)),
            )
            for r, z in zip(r_list, z_list, strict=True)
            for a in angs
        ]
        parts.append(np.array(pts))
    disc = 2.0 * math.pi * np.arange(MUG_SECTORS) / MUG_SECTORS
    r_base = float(p.outer_radius(0.0)) - 0.5 * p.wall
    base = [(r_base * math.cos(a), r_base * math.sin(a), z) for z in (0.0, p.bottom) for a in disc]
    parts.append(np.array(base))
    for s in range(HANDLE_SEGMENTS):
        parts.append(np.vstack([rings[3 * s], rings[3 * s + 3]]))
    info = {"kind": "mug", "set": MUG_SET, "index": p.index, "profile": p.profile}
    return _geometry(f"mug-{p.index:04d}", vertices, faces, parts, info)
