"""Write the shipped procedural mugs as OBJ files so people can look at them."""

from __future__ import annotations

import os
from pathlib import Path

from pac_certify._validate import check_positive_int
from pac_certify.errors import InvalidInputError
from pac_certify.store import atomic_write

from .mugs import MUG_SET, mug

__all__ = ["MAX_EXPORT", "export_mugs", "write_obj"]

#: most mugs one export writes (the file names have four digits; ~80 kB and ~12 ms each)
MAX_EXPORT = 10_000


def write_obj(path: str | os.PathLike, vertices, faces, *, comment: str = "") -> None:
    """A minimal Wavefront OBJ (metres, 1-based triangle indices), written atomically."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    atomic_write(path, ("\n".join(lines) + "\n").encode("ascii"))


def export_mugs(out_dir: str | os.PathLike, n: int = 500, *, overwrite: bool = False) -> list[Path]:
    """Write mugs 0 … n-1 of the procedural set as ``mug-0000.obj`` … in ``out_dir``.

    Units are metres, z is up, the mug stands on z = 0 with its handle towards +x. Returns the
    paths written. The files load back with ``meshes.load_mesh`` (and in any mesh viewer).

    ``n`` is at most ``MAX_EXPORT``. A file that exists already is never replaced unless
    ``overwrite`` (the CLI's ``--force``): every name is checked before the first file is written,
    so a refusal writes nothing. Each file is written atomically (no half-written mug).
    """
    count = int(check_positive_int(n, "n"))
    if count > MAX_EXPORT:
        raise InvalidInputError(f"n must be at most {MAX_EXPORT} mugs, got {count}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"out_dir {str(out)!r} exists and is not a directory")
    paths = [out / f"mug-{i:04d}.obj" for i in range(count)]  # mugs.mug(i).name + ".obj"
    existing = [p for p in paths if p.exists()]
    if existing and not overwrite:
        raise InvalidInputError(
            f"out_dir {str(out)!r} already holds {len(existing)} of the {count} files to write "
            f"(first: {existing[0].name}); choose another folder, or replace them (--force)"
        )
    out.mkdir(parents=True, exist_ok=True)
    for i, path in enumerate(paths):
        g = mug(i)
        info = g.info
        write_obj(
            path,
            g.vertices,
            g.faces,
            comment=f"pac-certify {MUG_SET} mug {i} ({info['profile']} body, {info['handle']} "
            "handle); metres, z up",
        )
    return paths
