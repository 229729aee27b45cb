"""``pac-certify tasks``: list the registered simulator tasks."""

from __future__ import annotations

import argparse

from ._output import emit_json


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("tasks", help="list the registered simulator tasks")
    parser.add_argument("--json", action="store_true", help="print a JSON list")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import simulators  # the registry; plugins are imported only when made

    tasks = simulators.registered_tasks()
    if args.json:
        emit_json(
            [
                {"name": t.name, "extra": t.extra, "description": t.description, "source": t.source}
                for t in tasks
            ]
        )
        return 0
    if not tasks:
        print("no tasks registered")
    for t in tasks:
        extra = f"  [needs pac-certify[{t.extra}]]" if t.extra else ""
        print(f"{t.name:<10} {t.description}{extra}")
    return 0
