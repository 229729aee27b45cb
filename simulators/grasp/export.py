"""Write the shipped procedural mugs as OBJ files so people can look at them."""

from __future__ import annotations

import os
from pathlib import Path

from pac_certify._validate import check_positive_int
from pac_certify.errors import InvalidInputError

from .shapes import MUG_SET, mug

__all__ = ["export_mugs", "write_obj"]


def write_obj(path: str | os.PathLike, vertices, faces, *, comment: str = "") -> None:
    """A minimal Wavefront OBJ (vertices in metres, 1-based triangle indices)."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    Path(path).write_text("\n".join(lines) + "\n", encoding="ascii")


def export_mugs(out_dir: str | os.PathLike, n: int = 500) -> list[Path]:
    """Write mugs 0 … n-1 of the procedural set as ``mug-0000.obj`` … in ``out_dir``.

    Units are metres, z is up, the mug stands on z = 0 with its handle towards +x. Returns the
    paths written. The files load back with ``meshes.load_mesh`` (and in any mesh viewer).
    """
    count = int(check_positive_int(n, "n"))
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"out_dir {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(count):
        g = mug(i)
        path = out / f"{g.name}.obj"
        info = g.info
        write_obj(
            path,
            g.vertices,
            g.faces,
            comment=f"pac-certify {MUG_SET} mug {i} ({info['profile']} body); metres, z up",
        )
        paths.append(path)
    return paths
