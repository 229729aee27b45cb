"""``pac-certify export-mugs OUT_DIR [--n 10] [--force]``: the grasp task's mugs as OBJ files.

The mugs are the grasp task's shipped "real" set (``simulators.grasp``, procedural set
``procedural-v3``): mug i is a pure function of i. The files are in metres, z up, each mug standing
on z = 0; open them in any mesh viewer, or use them as the template for a folder of your own
meshes (``task_params.real = "meshes"``). The plugin is reached lazily through the simulator
registry; without its dependencies the command exits with status 2 naming the extra to install.
At most 10000 mugs are written (``simulators.grasp.export.MAX_EXPORT``), and an existing mug file
is never replaced without ``--force``.
"""

from __future__ import annotations

import argparse

from ..errors import InvalidInputError


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "export-mugs",
        help="write the grasp task's procedural mugs as OBJ files",
        description="Write mugs 0 … n-1 of the grasp task's procedural mug set (the real "
        "environments of the grasp example) as mug-0000.obj, … in OUT_DIR (metres, z up).",
    )
    parser.add_argument("out_dir", metavar="OUT_DIR", help="folder to write (created if needed)")
    parser.add_argument(
        "--n", type=int, default=10, help="number of mugs (default 10, at most 10000)"
    )
    parser.add_argument(
        "--force", action="store_true", help="replace mug files that already exist in OUT_DIR"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import simulators  # the registry: importing it imports no simulator

    if args.n < 1:
        raise InvalidInputError(f"--n must be at least 1, got {args.n}")
    info = simulators.task_info("grasp")
    try:
        from simulators.grasp import export_mugs
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        raise simulators.MissingDependencyError(
            f"export-mugs needs {missing!r} (task {info.name!r}), which is not installed: "
            f"pip install 'pac-certify[{info.extra}]'"
        ) from exc
    paths = export_mugs(args.out_dir, n=args.n, overwrite=args.force)
    first, last = paths[0].name, paths[-1].name
    span = first if len(paths) == 1 else f"{first} … {last}"
    print(f"wrote {len(paths)} mug(s) to {args.out_dir}: {span} (OBJ, metres, z up)")
    return 0
