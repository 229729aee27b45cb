"""The ``pac-certify`` command line. Each sub-command lives in its own module of this package.

Errors on bad input (``InvalidInputError``, a missing optional dependency, an unreadable file)
are printed as one line on stderr and exit with status 2, never with a traceback.
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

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


def _redeliver(signum: int, thread_id: int) -> None:
    if hasattr(signal, "pthread_kill"):
        signal.pthread_kill(thread_id, signum)  # wakes the main thread from a blocking call
    else:  # pragma: no cover - Windows
        _thread.interrupt_main(signum)


@contextlib.contextmanager
def _interrupts_never_ignored() -> Iterator[None]:
    """A Ctrl-C or SIGTERM that Python would drop is delivered again (main thread only).

    Python raises ``KeyboardInterrupt`` (and ``Terminated``) wherever the main thread is when
    it handles the signal; if that is a weakref callback or a ``__del__`` (importlib runs one
    after every import: ``_get_module_lock.<locals>.cb``) the exception is "ignored" by
    ``sys.unraisablehook`` and the run goes on as if no signal had come (CPython issues
    86190, 95959). This hook sends the signal again instead, from a new thread (a signal
    raised from the hook itself would be raised, and dropped, inside the hook), so it is
    handled once the callback has returned.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: Callable[[Any], object] = sys.unraisablehook
    main_thread = threading.get_ident()

    def hook(unraisable: Any) -> None:
        kind = unraisable.exc_type
        if kind is not None and issubclass(kind, KeyboardInterrupt):
            signum = signal.SIGTERM if issubclass(kind, Terminated) else signal.SIGINT
            _thread.start_new_thread(_redeliver, (signum, main_thread))
            return
        previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    SIGTERM (its handler is installed first) and Ctrl-C end it with 143 and 130 and one line on
    stderr at any moment, the parsing of the command line (which imports every sub-command)
    included, and are never lost (``_interrupts_never_ignored``). A SIGINT that this process
    inherited as ignored (a background job of a shell script) stays ignored, as Python leaves
    it: send SIGTERM.
    """
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: leave signals alone
        previous = None
    try:
        with _interrupts_never_ignored():
            return _parse_and_run(argv)
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
    except Exception as exc:
        # Python 3.11 wraps what `__set_name__` raises in a RuntimeError: Ctrl-C while a class
        # (a dataclass field) is being defined, on import
        cause = exc.__cause__
        while cause is not None and not isinstance(cause, KeyboardInterrupt):
            cause = cause.__cause__
        if cause is None:
            raise
        return _interrupted(cause)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _interrupted(exc: BaseException) -> int:
    if isinstance(exc, Terminated):
        print("pac-certify: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    print("pac-certify: interrupted", file=sys.stderr)
    return 130


def _parse_and_run(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    return _run(args)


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
