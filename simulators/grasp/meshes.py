"""User meshes: load a folder of OBJ/STL objects (e.g. your own ShapeNet mugs) as real environments.

``MeshLibrary(folder, units="m", up_axis="z")`` lists the ``*.obj`` / ``*.stl`` files under
``folder`` (sorted, so the i-th mesh is the same on every machine) and validates every one of them
up front (``load_mesh``), so a bad file is refused when the task is made, not hours into a run.
Each check gives a one-line ``InvalidInputError`` naming the file: missing or empty; an OBJ that
is not text; a binary STL whose header claims more triangles than the file holds; more than
``max_vertices`` / ``max_faces`` (caps with an override, checked on the raw file before parsing);
no triangles; non-finite coordinates (``v nan 0 0``); flat or degenerate (convex-hull volume below
``MIN_VOLUME`` or an extent under 1 mm: V-HACD would spin on it); an implausible size in metres
after ``units`` and ``scale``. A valid mesh becomes an ``ObjectGeometry``: stood upright on z = 0
and centred on its bounding box in x, y.

Collision uses a compound of convex hulls from PyBullet's V-HACD (``pybullet.vhacd``), because a
user mesh is an arbitrary, possibly concave and not necessarily watertight triangle soup, and
V-HACD handles any of them (the procedural mugs instead use their exact convex parts from
``shapes``). V-HACD takes ~0.7 s per mesh, so its result is cached on disk under the mesh's SHA-256
and the V-HACD settings: in ``cache_dir`` if given, else ``$PAC_CERTIFY_CACHE`` or the user cache
directory (``$XDG_CACHE_HOME/pac-certify`` or ``~/.cache/pac-certify``), sub-folder ``grasp/vhacd``.
V-HACD is deterministic (the same input gives byte-identical output), so a cache built on another
machine with the same PyBullet gives the same hulls. It runs in a child process under a time
limit (``vhacd_timeout``, killed past it) inside a temporary folder of the cache: a failure or a
timeout leaves nothing behind, and only a finished result is renamed into the cache.

Specs carry the mesh's path relative to the folder and its SHA-256; a rollout refuses a spec whose
file changed since the spec was drawn.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys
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
#: default caps on a mesh's size (override with ``max_vertices`` / ``max_faces``)
MAX_VERTICES, MAX_FACES = 200_000, 400_000
#: smallest convex-hull volume (m³, after units) and bounding-box extent (m) of a solid object
MIN_VOLUME, MIN_EXTENT = 1e-7, 0.001
VHACD_TIMEOUT = 120.0  # s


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


def _count_elements(path: Path, name: str) -> tuple[int, int]:
    """(vertices, faces) a file claims, read from its raw bytes before any parsing.

    An OBJ must be text; a binary STL's triangle count must match its size (84 + 50 per
    triangle bytes); an ASCII STL counts its ``facet`` lines.
    """
    data = path.read_bytes()
    binary_size = 84 + 50 * int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    if path.suffix.lower() == ".stl" and (
        len(data) == binary_size or data[:5].lower() != b"solid"
    ):  # binary (some binary STLs start with "solid" too: their size decides)
        if len(data) < 84:
            raise InvalidInputError(f"{name} {str(path)!r} is too short for a binary STL")
        claimed = int.from_bytes(data[80:84], "little")
        if len(data) != binary_size:
            raise InvalidInputError(
                f"{name} {str(path)!r}: its binary STL header claims {claimed} triangles but the "
                f"file has {len(data)} bytes ({84 + 50 * claimed} expected)"
            )
        return 3 * claimed, claimed
    if b"\0" in data:
        raise InvalidInputError(
            f"{name} {str(path)!r} is not a text mesh file (it holds NUL bytes)"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InvalidInputError(
            f"{name} {str(path)!r} is not a text mesh file (not UTF-8 at byte {exc.start})"
        ) from None
    if path.suffix.lower() == ".stl":
        facets = sum(1 for line in text.splitlines() if line.lstrip().startswith("facet"))
        return 3 * facets, facets
    vertices = faces = 0
    for line in text.splitlines():
        head = line[:2]
        if head == "v " or head == "v\t":
            vertices += 1
        elif head == "f " or head == "f\t":
            faces += 1
    return vertices, faces


def load_mesh(
    path: str | os.PathLike,
    *,
    units: str = "m",
    scale: float = 1.0,
    up_axis: str = "z",
    name: str = "mesh_path",
    max_vertices: int = MAX_VERTICES,
    max_faces: int = MAX_FACES,
):
    """Read an OBJ/STL file into a ``trimesh.Trimesh`` in metres, z up, validated.

    ``units`` is the length unit of the file (``m``, ``cm``, ``mm``), ``scale`` an extra factor,
    ``up_axis`` the file's up direction (``z``, or ``y`` as in ShapeNet). Raises
    ``InvalidInputError`` naming the file for every check in the module docstring (with a hint at
    the unit a wrongly sized mesh is probably in).
    """
    import trimesh
    from scipy.spatial import ConvexHull, QhullError

    path = Path(path)
    _check_file(path, name)
    if units not in UNITS:
        raise InvalidInputError(f"units must be one of {', '.join(UNITS)}; got {units!r}")
    if isinstance(scale, bool) or not (
        isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0
    ):
        raise InvalidInputError(f"scale must be a positive number, got {scale!r}")
    if up_axis not in ("z", "y"):
        raise InvalidInputError(f"up_axis must be 'z' or 'y', got {up_axis!r}")
    n_vertices, n_faces = _count_elements(path, name)
    for what, count, cap, option in (
        ("vertices", n_vertices, max_vertices, "max_vertices"),
        ("faces", n_faces, max_faces, "max_faces"),
    ):
        if count > cap:
            raise InvalidInputError(
                f"{name} {str(path)!r} has {count} {what}, more than the cap of {cap} (simplify "
                f"the mesh, or raise the cap: {option} / task_params.mesh_{option})"
            )
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types on malformed files
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidInputError(
            f"{name} {str(path)!r} could not be read as a mesh: {reason}"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InvalidInputError(f"{name} {str(path)!r} contains no triangles")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.isfinite(vertices).all():
        row = int(np.flatnonzero(~np.isfinite(vertices).all(axis=1))[0])
        raise InvalidInputError(
            f"{name} {str(path)!r} has a non-finite vertex coordinate (vertex {row + 1}: "
            f"{vertices[row].tolist()})"
        )
    vertices = vertices * (UNITS[units] * float(scale))
    if up_axis == "y":  # (x, y, z) with y up → (x, -z, y) with z up (a right-handed rotation)
        vertices = np.stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]], axis=1)
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    size = float(extent.max())
    if not (MIN_SIZE <= size <= MAX_SIZE):
        raw = size / (UNITS[units] * float(scale))  # the size in the file's own numbers
        hints = [u for u, f in UNITS.items() if MIN_SIZE <= raw * f * float(scale) <= MAX_SIZE]
        hint = f" (is the file in {' or '.join(hints)}? pass units=...)" if hints else ""
        raise InvalidInputError(
            f"{name} {str(path)!r} is {size:.4g} m across after units={units!r}, "
            f"scale={scale!r}; a graspable object is {MIN_SIZE}-{MAX_SIZE} m{hint}"
        )
    try:
        hull_volume = float(ConvexHull(vertices).volume) if extent.min() >= MIN_EXTENT else 0.0
    except QhullError:
        hull_volume = 0.0
    if hull_volume < MIN_VOLUME:
        raise InvalidInputError(
            f"{name} {str(path)!r} is flat or degenerate (extents {np.round(extent, 4).tolist()} m,"
            f" convex-hull volume {hull_volume:.3g} m³ < {MIN_VOLUME:g}): not a solid object"
        )
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    out = trimesh.Trimesh(vertices, np.asarray(mesh.faces), process=True)
    if len(out.faces) == 0:
        raise InvalidInputError(f"{name} {str(path)!r} has only degenerate triangles")
    return out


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


_VHACD_CHILD = """
import sys, pybullet as pb
src, out, log, res, depth, conc, verts = sys.argv[1:8]
pb.vhacd(src, out, log, resolution=int(res), depth=int(depth), concavity=float(conc),
         maxNumVerticesPerCH=int(verts))
"""


def convex_decomposition(
    mesh,
    sha256: str,
    cache_dir: Path,
    settings: VhacdSettings = VhacdSettings(),
    *,
    timeout: float = VHACD_TIMEOUT,
) -> tuple[tuple[np.ndarray, ...], bool]:
    """Convex hulls of ``mesh`` by V-HACD, cached as ``<sha256>-<settings>.obj``.

    Returns (hulls, cache_hit). V-HACD runs in a child process (its output silenced) killed
    after ``timeout`` seconds; the cache file is written atomically (temp file + rename), so
    concurrent workers at worst compute the same hulls twice.
    """
    folder = Path(cache_dir) / "grasp" / "vhacd"
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{sha256}-{settings.key()}.obj"
    if target.exists():
        hulls = _read_hulls(target)
        if hulls:
            return tuple(hulls), True
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src, out = Path(tmp) / "in.obj", Path(tmp) / "out.obj"
        mesh.export(str(src), file_type="obj")
        args = [str(src), str(out), str(Path(tmp) / "vhacd.log")]
        args += [str(settings.resolution), str(settings.max_hulls_depth)]
        args += [repr(settings.concavity), str(settings.max_vertices_per_hull)]
        try:
            proc = subprocess.run(
                [sys.executable, "-c", _VHACD_CHILD, *args],
                capture_output=True,
                timeout=timeout,
                check=False,
            )
        except subprocess.TimeoutExpired:
            raise InvalidInputError(
                f"V-HACD did not finish within {timeout:g} s on mesh {sha256[:12]} (simplify the "
                "mesh or raise task_params.vhacd_timeout)"
            ) from None
        hulls = _read_hulls(out) if proc.returncode == 0 and out.exists() else []
        if not hulls:
            raise InvalidInputError(
                f"V-HACD found no convex parts for mesh {sha256[:12]} (exit {proc.returncode})"
            )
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
        max_vertices: int = MAX_VERTICES,
        max_faces: int = MAX_FACES,
        vhacd_timeout: float = VHACD_TIMEOUT,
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
        for option, value in (("max_vertices", max_vertices), ("max_faces", max_faces)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"{option} must be a positive integer, got {value!r}")
        if isinstance(vhacd_timeout, bool) or not (
            isinstance(vhacd_timeout, (int, float)) and 0 < vhacd_timeout < math.inf
        ):
            raise InvalidInputError(
                f"vhacd_timeout must be positive seconds, got {vhacd_timeout!r}"
            )
        self.units, self.scale, self.up_axis = units, float(scale), up_axis
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self.vhacd = vhacd
        self.caps = {"max_vertices": max_vertices, "max_faces": max_faces}
        self.vhacd_timeout = float(vhacd_timeout)
        self.last_cache_hit: bool | None = None
        for rel in self.files:  # every file is checked now, not at its first rollout
            self._load(rel, "mesh file")

    def _load(self, file: str, name: str):
        return load_mesh(
            self.folder / file,
            units=self.units,
            scale=self.scale,
            up_axis=self.up_axis,
            name=name,
            **self.caps,
        )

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
        mesh = self._load(file, "mesh file")
        hulls, self.last_cache_hit = convex_decomposition(
            mesh,
            f"{actual}-{self.units}-{self.scale:g}-{self.up_axis}",
            self.cache_dir,
            self.vhacd,
            timeout=self.vhacd_timeout,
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
