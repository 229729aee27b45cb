"""User meshes: load a folder of OBJ/STL objects (e.g. your own ShapeNet mugs) as real environments.

``MeshLibrary(folder, units="m", up_axis="z")`` lists the ``*.obj`` / ``*.stl`` files under
``folder`` (sorted, so the i-th mesh is the same on every machine) and checks every one of them
when it is made (``load_mesh``), so a bad file is refused before a run starts, not hours into it.
Each check gives a one-line ``InvalidInputError`` naming the file:

- missing, empty, not a regular file, not ``.obj`` / ``.stl``;
- an OBJ or ASCII STL that is not UTF-8 text (random bytes), or a binary STL whose header claims
  another number of triangles than its size holds (84 + 50 per triangle bytes);
- more than ``max_vertices`` vertices or ``max_faces`` triangles (default ``MAX_VERTICES``,
  ``MAX_FACES``; task parameters ``mesh_max_vertices`` / ``mesh_max_faces`` raise them), counted
  on the raw file before it is parsed;
- no triangles, or a non-finite coordinate (``v nan 0 0``);
- an implausible size in metres after ``units`` and ``scale`` (with a hint at the unit);
- flat or degenerate: a bounding-box side under ``MIN_EXTENT`` or a convex-hull volume under
  ``MIN_VOLUME`` (V-HACD spins without end on a zero-volume mesh).

A valid mesh becomes an ``ObjectGeometry``: stood upright on z = 0 and centred on its bounding
box in x, y.

Collision uses a compound of convex hulls from PyBullet's V-HACD (``pybullet.vhacd``), because a
user mesh is an arbitrary, possibly concave and not necessarily watertight triangle soup, and
V-HACD handles any of them (the procedural mugs instead use their exact convex parts from
``shapes``). V-HACD takes ~0.7 s per mesh, so its result is cached on disk under the mesh's SHA-256
and the V-HACD settings: in ``cache_dir`` if given, else ``$PAC_CERTIFY_CACHE`` or the user cache
directory (``$XDG_CACHE_HOME/pac-certify`` or ``~/.cache/pac-certify``), sub-folder ``grasp/vhacd``.
V-HACD is deterministic (the same input gives byte-identical output), so a cache built on another
machine with the same PyBullet gives the same hulls. V-HACD runs in a child process killed after
``vhacd_timeout`` seconds (task parameter ``vhacd_timeout``), in a temporary folder of the cache:
a failure or a timeout is a one-line error and leaves nothing behind, since only a finished result
is renamed into the cache; the child is killed if its parent dies (see ``_VHACD_CHILD``).

Specs carry the mesh's path relative to the folder and its SHA-256; a rollout refuses a spec whose
file changed since the spec was drawn.
"""

from __future__ import annotations

import codecs
import hashlib
import io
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
    "MAX_FACES",
    "MAX_VERTICES",
    "MESH_SUFFIXES",
    "UNITS",
    "VHACD_TIMEOUT",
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
#: default caps on a mesh's size (a ShapeNet mug has ~10⁴ vertices); raise them explicitly
MAX_VERTICES, MAX_FACES = 200_000, 400_000
#: a solid object's smallest bounding-box side (m) and convex-hull volume (m³), after units
MIN_EXTENT, MIN_VOLUME = 0.001, 1e-7
#: seconds V-HACD may take on one mesh (~0.7 s for a mug) before it is stopped
VHACD_TIMEOUT = 120.0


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
        raise InvalidInputError(f"{name} {str(path)!r} is not a regular file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InvalidInputError(
            f"{name} {str(path)!r} must be an OBJ or STL file (suffix .obj or .stl), "
            f"got {path.suffix!r}"
        )
    if path.stat().st_size == 0:
        raise InvalidInputError(f"{name} {str(path)!r} is empty")


def _is_binary_stl(path: Path, size: int) -> bool:
    """Binary unless it reads as ASCII (``solid`` first): some binary STLs start with "solid"
    too, so a file whose size matches its triangle count is binary whatever its first bytes."""
    with open(path, "rb") as fh:
        head = fh.read(84)
    if not head[:5].lower().startswith(b"solid"):
        return True
    return len(head) == 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little")


def _count_binary_stl(path: Path, size: int, name: str) -> tuple[int, int]:
    """(vertices, triangles) of a binary STL, from its header, checked against its size."""
    if size < 84:
        raise InvalidInputError(
            f"{name} {str(path)!r} is not an STL file ({size} bytes, shorter than a binary "
            "STL's 84-byte header, and not ASCII 'solid …' text)"
        )
    with open(path, "rb") as fh:
        claimed = int.from_bytes(fh.read(84)[80:84], "little")
    if size != 84 + 50 * claimed:
        raise InvalidInputError(
            f"{name} {str(path)!r}: its binary STL header claims {claimed} triangles "
            f"({84 + 50 * claimed} bytes) but the file has {size} bytes"
        )
    return 3 * claimed, claimed


def _finite_coordinates(line: bytes) -> bool:
    """False when a vertex line spells a non-finite number (nan, inf, 1e999) before any ``#``."""
    text = line.split(b"#", 1)[0].lower()
    if not any(c in text for c in (b"n", b"i", b"e")):  # the fast path: plain decimals
        return True
    for word in text.split()[1:]:
        try:
            if not math.isfinite(float(word)):
                return False
        except ValueError:  # not a number at all: the parser's business
            pass
    return True


def _count_text(path: Path, name: str, stl: bool) -> tuple[int, int]:
    """(vertices, triangles) of an OBJ or ASCII STL, read in blocks without parsing it.

    Refuses a file that is not UTF-8 text (a NUL byte, an invalid sequence) and a non-finite
    vertex coordinate (also one no face uses). Counts ``v`` (STL: ``vertex``) lines, and
    n − 2 triangles per OBJ ``f`` line of n corners (STL: one per ``facet``).
    """
    decoder = codecs.getincrementaldecoder("utf-8")()
    vertices = triangles = offset = 0
    tail = b""

    def count(lines: list[bytes]) -> None:
        nonlocal vertices, triangles
        for line in lines:
            words = line.split(None, 1)
            head = words[0] if words else b""
            if head == (b"vertex" if stl else b"v"):
                vertices += 1
                if not _finite_coordinates(line):  # also where no face uses the vertex
                    shown = line.strip().decode("utf-8", "replace")[:80]
                    raise InvalidInputError(
                        f"{name} {str(path)!r} has a non-finite vertex coordinate (vertex "
                        f"{vertices}: {shown!r})"
                    )
            elif stl:
                triangles += head == b"facet"
            elif head == b"f":
                triangles += max(len(line.split()) - 3, 0)

    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            try:
                if b"\0" in block:
                    raise UnicodeDecodeError("utf-8", block, block.index(b"\0"), 0, "NUL byte")
                decoder.decode(block)
            except UnicodeDecodeError as exc:
                kind = "an STL" if stl else "an OBJ"
                raise InvalidInputError(
                    f"{name} {str(path)!r} is not {kind} file: not UTF-8 text at byte "
                    f"{offset + exc.start} (binary or corrupted data)"
                ) from None
            offset += len(block)
            lines = (tail + block).split(b"\n")
            tail = lines.pop()
            count(lines)
    count([tail])
    return vertices, triangles


def _check_caps(path: Path, name: str, counts: tuple[int, int], caps: tuple[int, int]) -> None:
    for what, count, cap, option in zip(
        ("vertices", "triangles"), counts, caps, ("max_vertices", "max_faces"), strict=True
    ):
        if count > cap:
            raise InvalidInputError(
                f"{name} {str(path)!r} has {count} {what}, more than the cap of {cap} (simplify "
                f"the mesh, or raise the cap: {option}=…, task parameter mesh_{option})"
            )


def _check_cap_value(value: object, option: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidInputError(f"{option} must be a positive integer, got {value!r}")
    return value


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
    """Read an OBJ/STL file into a ``trimesh.Trimesh`` in metres, z up, checked.

    Parameters
    ----------
    path : path-like
        An ``.obj`` or ``.stl`` file (binary or ASCII STL).
    units : {"m", "cm", "mm"}
        The length unit of the file.
    scale : float
        An extra positive factor.
    up_axis : {"z", "y"}
        The file's up direction (``y`` as in ShapeNet).
    name : str
        How messages name the file.
    max_vertices, max_faces : int
        Caps on the file's vertices and triangles, checked before it is parsed.

    Raises
    ------
    InvalidInputError
        Naming the file, for every check of the module docstring (with a hint at the unit a
        wrongly sized mesh is probably in).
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
    caps = (
        _check_cap_value(max_vertices, "max_vertices"),
        _check_cap_value(max_faces, "max_faces"),
    )
    size_bytes = path.stat().st_size
    stl = path.suffix.lower() == ".stl"
    if stl and _is_binary_stl(path, size_bytes):
        _check_caps(path, name, _count_binary_stl(path, size_bytes, name), caps)
    else:  # text: trimesh then never guesses an encoding (charset_normalizer) for it
        _check_caps(path, name, _count_text(path, name, stl), caps)
    try:
        with open(path, "rb") as fh:
            mesh = trimesh.load(
                io.BytesIO(fh.read()), file_type="stl" if stl else "obj", force="mesh",
                process=False,
            )  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types on malformed files
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidInputError(
            f"{name} {str(path)!r} could not be read as a mesh: {reason}"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InvalidInputError(f"{name} {str(path)!r} contains no triangles")
    _check_caps(path, name, (len(mesh.vertices), len(mesh.faces)), caps)
    vertices, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InvalidInputError(
            f"{name} {str(path)!r} is not a triangle mesh in 3-D (vertices of shape "
            f"{vertices.shape}, faces of shape {faces.shape}): a vertex line lacks coordinates?"
        )
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InvalidInputError(
            f"{name} {str(path)!r} has a face that refers to a vertex it does not have "
            f"(index {int(faces.max()) + 1 if faces.max() >= len(vertices) else int(faces.min())}"
            f" of {len(vertices)} vertices)"
        )
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        row = int(np.flatnonzero(~finite)[0])
        raise InvalidInputError(
            f"{name} {str(path)!r} has a non-finite vertex coordinate (vertex {row + 1}: "
            f"{vertices[row].tolist()})"
        )
    mesh.process()  # merge duplicate vertices (as trimesh.load(process=True) does)
    vertices = np.asarray(mesh.vertices, dtype=np.float64) * (UNITS[units] * float(scale))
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
    try:  # qhull only on a mesh with some thickness: a flat one is refused without it
        volume = float(ConvexHull(vertices).volume) if extent.min() >= MIN_EXTENT else 0.0
    except QhullError:
        volume = 0.0
    if volume < MIN_VOLUME:
        raise InvalidInputError(
            f"{name} {str(path)!r} is flat or degenerate (extents "
            f"{', '.join(f'{e:.4g}' for e in extent)} m, convex-hull volume {volume:.3g} m³; a "
            f"solid object is at least {MIN_EXTENT:g} m thick and {MIN_VOLUME:g} m³)"
        )
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    return trimesh.Trimesh(vertices, np.asarray(mesh.faces), process=False)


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


# The child. V-HACD holds the GIL for its whole run, so no thread of the child can end it; a
# forked watcher (POSIX) kills it instead when the child's stdin reaches EOF, that is when the
# parent is gone (even by SIGKILL): the parent holds the pipe open until the child is done. So an
# abandoned V-HACD never outlives its run; the time limit is the parent's.
_VHACD_CHILD = """
import os, signal, sys
vhacd_pid = os.getpid()
if hasattr(os, "fork") and os.fork() == 0:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while os.read(0, 1):
        pass
    if os.getppid() == vhacd_pid:  # still running: its parent is gone
        os.kill(vhacd_pid, signal.SIGKILL)
    os._exit(0)
import pybullet
src, out, log, resolution, depth, concavity, vertices = sys.argv[1:8]
pybullet.vhacd(src, out, log, resolution=int(resolution), depth=int(depth),
               concavity=float(concavity), maxNumVerticesPerCH=int(vertices))
"""


def _run_vhacd(src: Path, out: Path, settings: VhacdSettings, timeout: float, label: str) -> None:
    """V-HACD on ``src`` into ``out`` in a child process, stopped after ``timeout`` seconds."""
    args = [str(src), str(out), str(src.with_name("vhacd.log")), str(settings.resolution)]
    args += [str(settings.max_hulls_depth), repr(settings.concavity)]
    args += [str(settings.max_vertices_per_hull)]
    errors = src.with_name("stderr.txt")
    with open(errors, "wb") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-c", _VHACD_CHILD, *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,  # V-HACD prints its progress
            stderr=stderr,
        )
        try:
            code = proc.wait(timeout=timeout)
        except BaseException:  # the time limit, or Ctrl-C: the child goes too
            proc.kill()
            proc.wait()
            raise
        finally:
            proc.stdin.close()
    if code != 0:
        lines = errors.read_bytes().decode("utf-8", "replace").strip().splitlines()
        raise InvalidInputError(
            f"V-HACD failed on {label} (exit status {code}" + (f": {lines[-1]})" if lines else ")")
        )


def convex_decomposition(
    mesh,
    sha256: str,
    cache_dir: Path,
    settings: VhacdSettings = VhacdSettings(),
    *,
    timeout: float = VHACD_TIMEOUT,
    label: str | None = None,
) -> tuple[tuple[np.ndarray, ...], bool]:
    """Convex hulls of ``mesh`` by V-HACD, cached as ``<sha256>-<settings>.obj``.

    Returns (hulls, cache_hit). V-HACD runs in a child process stopped after ``timeout``
    seconds (``InvalidInputError``), in a temporary folder removed whatever happens; the cache
    file is renamed into place only when finished, so concurrent workers at worst compute the
    same hulls twice and a failed or stopped run leaves nothing that blocks the next one.
    ``label`` names the mesh in messages.
    """
    label = label or f"mesh {sha256[:12]}"
    folder = Path(cache_dir) / "grasp" / "vhacd"
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{sha256}-{settings.key()}.obj"
    if target.exists():
        try:
            hulls = _read_hulls(target)
        except (OSError, ValueError):  # a damaged cache file is computed again
            hulls = []
        if hulls:
            return tuple(hulls), True
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src, out = Path(tmp) / "in.obj", Path(tmp) / "out.obj"
        mesh.export(str(src), file_type="obj")
        try:
            _run_vhacd(src, out, settings, timeout, label)
        except subprocess.TimeoutExpired:
            raise InvalidInputError(
                f"V-HACD did not finish within {timeout:g} s on {label} (simplify the mesh, "
                "or raise the limit: task parameter vhacd_timeout)"
            ) from None
        hulls = _read_hulls(out) if out.exists() else []
        if not hulls:
            raise InvalidInputError(f"V-HACD found no convex parts for {label}")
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
        if isinstance(vhacd_timeout, bool) or not (
            isinstance(vhacd_timeout, (int, float)) and 0 < vhacd_timeout < math.inf
        ):
            raise InvalidInputError(
                f"vhacd_timeout must be a positive number of seconds, got {vhacd_timeout!r}"
            )
        self.units, self.scale, self.up_axis = units, float(scale), up_axis
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self.vhacd = vhacd
        self.caps = {
            "max_vertices": _check_cap_value(max_vertices, "max_vertices"),
            "max_faces": _check_cap_value(max_faces, "max_faces"),
        }
        self.vhacd_timeout = float(vhacd_timeout)
        self.last_cache_hit: bool | None = None
        for file in self.files:  # every file is checked now, not at its first rollout
            self._load(file)

    def _load(self, file: str):
        return load_mesh(
            self.folder / file,
            units=self.units,
            scale=self.scale,
            up_axis=self.up_axis,
            name="mesh file",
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
        mesh = self._load(file)
        hulls, self.last_cache_hit = convex_decomposition(
            mesh,
            f"{actual}-{self.units}-{self.scale:g}-{self.up_axis}",
            self.cache_dir,
            self.vhacd,
            timeout=self.vhacd_timeout,
            label=f"mesh file {file!r}",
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
