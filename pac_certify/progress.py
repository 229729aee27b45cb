"""Progress of a long run on the console, with elapsed time and an estimate of the time left.

``ConsoleProgress`` is both callbacks of ``pac_certify.run_experiment`` / ``run_pipeline``:
``progress(phase, done, total)`` and ``log(message)``. Everything goes to stderr.

On a terminal (and with the ``progress`` extra, tqdm) each phase gets a bar, which shows its own
elapsed time and ETA; log messages are written through ``tqdm.write`` so they never land on a
bar. Otherwise (a log file, CI, a pipe) a plain line is printed about every 10% of a phase, at
least every ``interval`` seconds while it runs, and when it ends:

    pac-certify: prior: 12/40 units (30%), elapsed 0:45, ETA 1:45

The ETA assumes the rest of the phase goes at the rate measured so far in this run; units
reused from an earlier run (resume) do not count towards that rate.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

__all__ = ["ConsoleProgress", "clock_text", "eta_seconds"]


def clock_text(seconds: float | None) -> str:
    """``0:45``, ``12:03``, ``1:02:03`` (h:mm:ss past an hour); ``?`` when unknown."""
    if seconds is None or not math.isfinite(seconds) or seconds < 0:
        return "?"
    whole = round(seconds)
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def eta_seconds(done: int, total: int, first: int, elapsed: float) -> float | None:
    """Seconds left at the rate measured since the phase started (``first`` units were
    already done then); None before anything was measured."""
    computed = done - first
    if done >= total:
        return 0.0
    if computed <= 0 or elapsed <= 0:
        return None
    return (total - done) * elapsed / computed


@dataclass
class _Phase:
    start: float
    first: int
    last_done: int
    last_line: float
    bar: Any = None


class ConsoleProgress:
    """The pipeline's ``progress(phase, done, total)`` callback and ``log(message)`` function.

    ``stream`` (default stderr) decides the mode: a terminal gets tqdm bars when tqdm is
    installed. ``clock`` is injectable for tests.
    """

    STEP = 0.1  # a plain line about every 10% of a phase

    def __init__(
        self,
        quiet: bool = False,
        *,
        stream: TextIO | None = None,
        interval: float = 30.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.interval = interval
        self.clock = clock
        self.phases: dict[str, _Phase] = {}
        self._tqdm = None
        if self.stream.isatty():
            try:
                import tqdm

                self._tqdm = tqdm.tqdm
            except ImportError:
                pass

    def log(self, message: str) -> None:
        """One line on the stream; through ``tqdm.write`` while a bar is shown."""
        if self.quiet:
            return
        line = f"pac-certify: {message}"
        if self._tqdm is not None and any(p.bar is not None for p in self.phases.values()):
            self._tqdm.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def __call__(self, phase: str, done: int, total: int) -> None:
        if self.quiet or total <= 0:
            return
        now = self.clock()
        state = self.phases.get(phase)
        if state is None or done < state.last_done:  # a new phase (or the phase again)
            self._close(state)
            state = self.phases[phase] = _Phase(now, done, done, now)
            if self._tqdm is not None:
                state.bar = self._tqdm(
                    total=total, initial=done, desc=phase, unit="unit", file=self.stream,
                    dynamic_ncols=True,
                )  # fmt: skip
            else:
                self._line(phase, state, done, total, now)
        elif self._tqdm is not None:
            state.bar.update(done - state.last_done)
        else:
            step = max(1, math.ceil(total * self.STEP))
            crossed = done // step > state.last_done // step
            if done >= total or crossed or now - state.last_line >= self.interval:
                self._line(phase, state, done, total, now)
        state.last_done = done
        if done >= total:
            self._close(state)

    def _line(self, phase: str, state: _Phase, done: int, total: int, now: float) -> None:
        state.last_line = now
        elapsed = now - state.start
        if done >= total:
            text = f"{phase}: {done}/{total} units, done in {clock_text(elapsed)}"
        else:
            eta = eta_seconds(done, total, state.first, elapsed)
            text = (
                f"{phase}: {done}/{total} units ({done / total:.0%}), elapsed "
                f"{clock_text(elapsed)}, ETA {clock_text(eta)}"
            )
        print(f"pac-certify: {text}", file=self.stream, flush=True)

    @staticmethod
    def _close(state: _Phase | None) -> None:
        if state is not None and state.bar is not None:
            state.bar.close()
            state.bar = None

    def close(self) -> None:
        """Close every open bar (call when the run ends, normally or not)."""
        for state in self.phases.values():
            self._close(state)
