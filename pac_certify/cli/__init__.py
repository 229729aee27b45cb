"""The ``pac-certify`` command line. Each sub-command lives in its own module of this package.

Errors on bad input (``InvalidInputError``, a missing optional dependency, an unreadable file)
are printed as one line on stderr and exit with status 2, never with a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import InvalidInputError

__all__ = ["main"]

# sub-command modules, in the order `pac-certify --help` lists them; each defines
# `register(subparsers)`, which adds its parser with `set_defaults(handler=...)`.
COMMANDS: tuple[str, ...] = (
    "demo",
    "certify",
    "run",
    "verify",
    "sign",
    "keygen",
    "commit_prior",
    "report",
    "sample",
    "bound",
    "test_set",
    "tasks",
    "export_mugs",
)

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="pac-certify",
        description="PAC-Bayes generalization certificates for robot policies.",
    )
    parser.add_argument("--version", action="version", version=f"pac-certify {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every ``finally`` runs (workers stopped, folder
    lock released) before the process exits with status 143."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: leave signals alone
        previous = None
    try:
        return _run(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    try:
        return int(args.handler(args) or EXIT_OK)
    except InvalidInputError as exc:
        print(f"pac-certify: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except ImportError as exc:  # e.g. simulators.MissingDependencyError naming the extra
        print(f"pac-certify: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. `pac-certify ... | head`: the reader left, not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"pac-certify: error: {exc.strerror or _one_line(exc)}{where}", file=sys.stderr)
        return EXIT_USAGE
    except Terminated:
        print("pac-certify: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("pac-certify: interrupted", file=sys.stderr)
        return 130
