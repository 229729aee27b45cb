"""User meshes: load a folder of OBJ/STL objects (e.g. your own ShapeNet mugs) as real environments.

``MeshLibrary(folder, units="m", up_axis="z")`` lists the ``*.obj`` / ``*.stl`` files under
``folder`` (sorted, so the i-th mesh is the same on every machine), checks each file when it is
first used (exists, not empty, has triangles, finite, a plausible size in metres after ``units``
and ``scale``) and turns it into an ``ObjectGeometry``: the mesh stood upright on z = 0 and centred
on its bounding box in x, y.

Collision uses a compound of convex hulls from PyBullet's V-HACD (``pybullet.vhacd``), because a
user mesh is an arbitrary, possibly concave and not necessarily watertight triangle soup, and
V-HACD handles any of them (the procedural mugs instead use their exact convex parts from
``shapes``). V-HACD takes ~0.7 s per mesh, so its result is cached on disk under the mesh's SHA-256
and the V-HACD settings: in ``cache_dir`` if given, else ``$PAC_CERTIFY_CACHE`` or the user cache
directory (``$XDG_CACHE_HOME/pac-certify`` or ``~/.cache/pac-certify``), sub-folder ``grasp/vhacd``.
V-HACD is deterministic (the same input gives byte-identical output), so a cache built on another
machine with the same PyBullet gives the same hulls.

Specs carry the mesh's path relative to the folder and its SHA-256; a rollout refuses a spec whose
file changed since the spec was drawn.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pac_certify.errors import InvalidInputError

from .shapes import DENSITY, ObjectGeometry

__all__ = [
    "MESH_SUFFIXES",
    "UNITS",
    "MeshLibrary",
    "VhacdSettings",
    "default_cache_dir",
    "file_sha256",
    "load_mesh",
]

MESH_SUFFIXES = (".obj", ".stl")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: plausible size of a graspable object, metres (largest bounding-box side)
MIN_SIZE, MAX_SIZE = 0.01, 0.5


@dataclass(frozen=True)
class VhacdSettings:
    """The V-HACD parameters used (part of the cache key)."""

    resolution: int = 100_000
    max_hulls_depth: int = 20  # V-HACD's ``depth``
    concavity: float = 0.0025
    max_vertices_per_hull: int = 64

    def key(self) -> str:
        return (
            f"r{self.resolution}-d{self.max_hulls_depth}-c{self.concavity:g}"
            f"-v{self.max_vertices_per_hull}"
        )


def default_cache_dir() -> Path:
    """``$PAC_CERTIFY_CACHE``, else ``$XDG_CACHE_HOME/pac-certify``, else ``~/.cache/...``."""
    env = os.environ.get("PAC_CERTIFY_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "pac-certify"


def file_sha256(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_file(path: Path, name: str) -> None:
    if not path.exists():
        raise InvalidInputError(f"{name} {str(path)!r} does not exist")
    if not path.is_file():
        raise InvalidInputError(f"{name} {str(path)!r} is not a file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InvalidInputError(
            f"{name} {str(path)!r} must be an OBJ or STL file (suffix .obj or .stl), "
            f"got {path.suffix!r}"
        )
    if path.stat().st_size == 0:
        raise InvalidInputError(f"{name} {str(path)!r} is empty")


def load_mesh(
    path: str | os.PathLike,
    *,
    units: str = "m",
    scale: float = 1.0,
    up_axis: str = "z",
    name: str = "mesh_path",
):
    """Read an OBJ/STL file into a ``trimesh.Trimesh`` in metres, z up, checked.

    ``units`` is the length unit of the file (``m``, ``cm``, ``mm``), ``scale`` an extra factor,
    ``up_axis`` the file's up direction (``z``, or ``y`` as in ShapeNet). Raises
    ``InvalidInputError`` naming the file for a missing, empty, unreadable, non-finite or
    implausibly sized mesh (with a hint at the unit it probably is in).
    """
    import trimesh

    path = Path(path)
    _check_file(path, name)
    if units not in UNITS:
        raise InvalidInputError(f"units must be one of {', '.join(UNITS)}; got {units!r}")
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise InvalidInputError(f"scale must be a positive number, got {scale!r}")
    if up_axis not in ("z", "y"):
        raise InvalidInputError(f"up_axis must be 'z' or 'y', got {up_axis!r}")
    try:
        mesh = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types on malformed files
        raise InvalidInputError(f"{name} {str(path)!r} could not be read as a mesh: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InvalidInputError(f"{name} {str(path)!r} contains no triangles")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.isfinite(vertices).all():
        raise InvalidInputError(f"{name} {str(path)!r} has non-finite vertex coordinates")
    vertices = vertices * (UNITS[units] * float(scale))
    if up_axis == "y":  # (x, y, z) with y up → (x, -z, y) with z up (a right-handed rotation)
        vertices = np.stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]], axis=1)
    size = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
    if not (MIN_SIZE <= size <= MAX_SIZE):
        raw = size / (UNITS[units] * float(scale))  # the size in the file's own numbers
        hints = [u for u, f in UNITS.items() if MIN_SIZE <= raw * f * float(scale) <= MAX_SIZE]
        hint = f" (is the file in {' or '.join(hints)}? pass units=...)" if hints else ""
        raise InvalidInputError(
            f"{name} {str(path)!r} is {size:.4g} m across after units={units!r}, "
            f"scale={scale!r}; a graspable object is {MIN_SIZE}-{MAX_SIZE} m{hint}"
        )
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    return trimesh.Trimesh(vertices, np.asarray(mesh.faces), process=False)


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (V-HACD prints its progress there)."""
    try:
        fd = os.dup(1)
    except OSError:  # no real stdout (e.g. some notebook kernels): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def _read_hulls(path: Path) -> list[np.ndarray]:
    """The vertex sets of the objects (``o`` groups) of a V-HACD output OBJ file."""
    hulls: list[list[list[float]]] = []
    for line in path.read_text(encoding="ascii").splitlines():
        if line.startswith("o "):
            hulls.append([])
        elif line.startswith("v "):
            if not hulls:
                hulls.append([])
            hulls[-1].append([float(v) for v in line.split()[1:4]])
    return [np.asarray(h, dtype=np.float64) for h in hulls if len(h) >= 4]


def convex_decomposition(
    mesh, sha256: str, cache_dir: Path, settings: VhacdSettings = VhacdSettings()
) -> tuple[tuple[np.ndarray, ...], bool]:
    """Convex hulls of ``mesh`` by V-HACD, cached as ``<sha256>-<settings>.obj``.

    Returns (hulls, cache_hit). The cache file is written atomically (temp file + rename), so
    concurrent workers at worst compute the same hulls twice.
    """
    import pybullet as pb

    folder = Path(cache_dir) / "grasp" / "vhacd"
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{sha256}-{settings.key()}.obj"
    if target.exists():
        return tuple(_read_hulls(target)), True
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src = Path(tmp) / "in.obj"
        out = Path(tmp) / "out.obj"
        mesh.export(str(src), file_type="obj")
        with _quiet_stdout():
            pb.vhacd(
                str(src),
                str(out),
                str(Path(tmp) / "vhacd.log"),
                resolution=settings.resolution,
                depth=settings.max_hulls_depth,
                concavity=settings.concavity,
                maxNumVerticesPerCH=settings.max_vertices_per_hull,
            )
        hulls = _read_hulls(out) if out.exists() else []
        if not hulls:
            raise InvalidInputError(f"V-HACD found no convex parts for mesh {sha256[:12]}")
        os.replace(out, target)
    return tuple(hulls), False


class MeshLibrary:
    """A folder of user meshes, the real environments' objects; meshes are loaded on demand."""

    def __init__(
        self,
        folder: str | os.PathLike,
        *,
        units: str = "m",
        scale: float = 1.0,
        up_axis: str = "z",
        cache_dir: str | os.PathLike | None = None,
        vhacd: VhacdSettings = VhacdSettings(),
    ):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InvalidInputError(f"mesh_folder {str(self.folder)!r} is not a directory")
        self.files = tuple(
            sorted(
                p.relative_to(self.folder).as_posix()
                for p in self.folder.rglob("*")
                if p.is_file() and p.suffix.lower() in MESH_SUFFIXES
            )
        )
        if not self.files:
            raise InvalidInputError(
                f"mesh_folder {str(self.folder)!r} contains no .obj or .stl files"
            )
        if units not in UNITS:
            raise InvalidInputError(f"units must be one of {', '.join(UNITS)}; got {units!r}")
        self.units, self.scale, self.up_axis = units, float(scale), up_axis
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self.vhacd = vhacd
        self.last_cache_hit: bool | None = None

    def spec(self, index: int) -> dict[str, str]:
        """The object part of an environment spec for the ``index``-th file."""
        rel = self.files[index]
        return {"kind": "mesh", "file": rel, "sha256": file_sha256(self.folder / rel)}

    def geometry(self, file: str, sha256: str) -> ObjectGeometry:
        """Load, check and decompose the mesh ``file`` (relative path), verifying its hash."""
        path = self.folder / file
        _check_file(path, "mesh file")
        actual = file_sha256(path)
        if actual != sha256:
            raise InvalidInputError(
                f"mesh file {file!r} changed since the spec was drawn "
                f"(sha256 {actual[:12]}…, spec says {sha256[:12]}…)"
            )
        mesh = load_mesh(
            path, units=self.units, scale=self.scale, up_axis=self.up_axis, name="mesh file"
        )
        hulls, self.last_cache_hit = convex_decomposition(
            mesh, f"{actual}-{self.units}-{self.scale:g}-{self.up_axis}", self.cache_dir, self.vhacd
        )
        solid = mesh if mesh.is_volume else mesh.convex_hull  # mass from the hull if not closed
        inertia = solid.moment_inertia * DENSITY
        return ObjectGeometry(
            name=Path(file).stem,
            vertices=np.asarray(mesh.vertices, dtype=np.float64),
            faces=np.asarray(mesh.faces, dtype=np.int64),
            convex_parts=hulls,
            mass=float(DENSITY * solid.volume),
            center_of_mass=tuple(float(c) for c in solid.center_mass),
            inertia_diagonal=tuple(float(v) for v in np.diag(inertia)),
            top_height=float(mesh.vertices[:, 2].max()),
            info={"kind": "mesh", "file": file, "sha256": actual},
        )
