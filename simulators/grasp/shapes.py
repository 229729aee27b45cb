"""Object geometry, and the generator's hollow cylinders (D_gen, the paper's §V-B).

Every object is an ``ObjectGeometry``: a closed triangle mesh (what the depth camera sees and what
``export_mugs`` writes) plus a list of convex parts (what PyBullet collides with). Coordinates are
metres in the object frame: the object stands upright on z = 0, its body axis is the z axis.

``hollow_cylinder`` is the paper's generative model: a ``trimesh`` annulus (open at both ends, no
bottom), collided as a ring of ``CYLINDER_SECTORS`` convex annular sectors; ``sample_cylinder_dims``
draws its sizes with the paper's rules. The real set (mugs) is in ``mugs``.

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
    "GENERATOR_DEFAULTS",
    "GRIPPER_OPENING",
    "MAX_CYLINDER_RADIUS",
    "ObjectGeometry",
    "hollow_cylinder",
    "make_geometry",
    "sample_cylinder_dims",
]

#: total opening of the Panda gripper (two fingers of 4 cm travel), m
GRIPPER_OPENING = 0.08
#: density of the generator's cylinders, kg/m³ (a light plastic)
DENSITY = 1000.0
#: the largest outer radius a generated cylinder may have (it must fit the camera's view)
MAX_CYLINDER_RADIUS = 0.06
CYLINDER_SECTORS = 12
#: the generator's parameters (``sample_cylinder_dims``): inner radius 1.5–3 cm (the hole always
#: fits a finger), outer radius up to 6 cm, heights 6–12 cm (spanning the mugs' 6–13 cm)
GENERATOR_DEFAULTS = {"max_inner_radius": 0.03, "min_inner_radius": 0.015, "min_wall": 0.003}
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


def make_geometry(
    name: str,
    vertices,
    faces,
    parts,
    info: dict[str, Any],
    *,
    density: float = DENSITY,
    max_mass: float | None = None,
) -> ObjectGeometry:
    """An ``ObjectGeometry`` with mass properties of the closed mesh at ``density``.

    With ``max_mass`` the mass is capped there (the density is lowered to match; the centre of
    mass and the inertia scale with it).
    """
    import trimesh

    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    volume = float(mesh.volume)
    if not volume > 0.0:
        raise InvalidInputError(f"mesh must enclose a positive volume, got {volume!r} m³")
    if max_mass is not None:
        density = min(density, max_mass / volume)
    mass = density * volume
    com = tuple(float(c) for c in mesh.center_mass)
    inertia = tuple(float(v) for v in np.diag(mesh.moment_inertia * density))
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

    The paper: "The inner radii, outer radii, and height of the cylinders are sampled from uniform
    distributions. The ratio of the maximum possible outer radius to inner radius is 2, and the
    height ranges from twice the maximum inner radius to twice the maximum outer radius." So,
    with r = ``max_inner_radius``: inner ~ U[min_inner_radius, r]; outer ~ U[inner + min_wall,
    2r] (the largest outer radius is twice the largest inner one, and outer > inner); height ~
    U[2r, 4r]. The paper gives no absolute sizes; the defaults (``GraspTask.generator_defaults``)
    make the outer radius span the real mugs' rim radii.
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
    if r_out_max > MAX_CYLINDER_RADIUS:
        raise InvalidInputError(
            f"max_inner_radius must be <= {MAX_CYLINDER_RADIUS / 2:g} m so the widest cylinder "
            f"(outer radius 2 * max_inner_radius) fits the camera's view, got {r_in_max!r}"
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
    return make_geometry("cylinder", vertices, mesh.faces, parts, info)
