"""Progress output of long runs: elapsed time and ETA in plain log lines and on tqdm bars, and no
log line written onto a bar."""

from __future__ import annotations

import io
import re

import pytest

from pac_certify.progress import ConsoleProgress as Progress
from pac_certify.progress import clock_text, eta_seconds


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_clock_text_and_eta():
    assert clock_text(45.2) == "0:45"
    assert clock_text(723) == "12:03"
    assert clock_text(3723) == "1:02:03"
    assert clock_text(None) == "?"
    assert clock_text(float("inf")) == "?"
    assert eta_seconds(10, 40, 0, 30.0) == pytest.approx(90.0)
    assert eta_seconds(25, 40, 20, 10.0) == pytest.approx(30.0)  # 20 reused: 5 units in 10 s
    assert eta_seconds(20, 40, 20, 10.0) is None  # nothing computed yet
    assert eta_seconds(40, 40, 0, 10.0) == 0.0


def test_plain_lines_have_elapsed_time_and_eta():
    out, clock = io.StringIO(), Clock()
    progress = Progress(stream=out, clock=clock, interval=1e9)
    progress("prior", 0, 40)
    for done in range(1, 41):
        clock.now += 3.0
        progress("prior", done, 40)
    lines = out.getvalue().splitlines()
    assert lines[0] == "pac-certify: prior: 0/40 units (0%), elapsed 0:00, ETA ?"
    assert "pac-certify: prior: 4/40 units (10%), elapsed 0:12, ETA 1:48" in lines
    assert lines[-1] == "pac-certify: prior: 40/40 units, done in 2:00"
    assert len(lines) == 1 + 10  # about every 10%, not once per unit


def test_slow_phases_still_report_and_resumed_units_do_not_count():
    out, clock = io.StringIO(), Clock()
    progress = Progress(stream=out, clock=clock, interval=60.0)
    progress("evaluate", 900, 1000)  # 900 reused from an earlier run
    clock.now += 61.0
    progress("evaluate", 901, 1000)  # below the next 10% step, but a minute has passed
    last = out.getvalue().splitlines()[-1]
    assert last == "pac-certify: evaluate: 901/1000 units (90%), elapsed 1:01, ETA 1:40:39"


def test_a_phase_run_again_starts_afresh():
    out, clock = io.StringIO(), Clock()
    progress = Progress(stream=out, clock=clock)
    for _ in range(2):
        for done in (0, 5, 10):
            clock.now += 10.0
            progress("certify", done, 10)
    assert out.getvalue().count("certify: 10/10 units, done in 0:20") == 2


def test_quiet_prints_nothing():
    out = io.StringIO()
    progress = Progress(quiet=True, stream=out)
    progress("prior", 1, 2)
    progress.log("hello")
    assert out.getvalue() == ""


def test_terminal_bars_and_log_lines_never_share_a_line():
    out = Terminal()
    progress = Progress(stream=out)
    progress("prior", 0, 10)
    progress("prior", 3, 10)
    progress.log("prior: 7 of 10 units to compute")
    progress("prior", 6, 10)
    progress.close()
    text = out.getvalue()
    assert re.search(r"prior:\s+\d+%", text), "a tqdm bar was drawn"
    assert re.search(r"\d\d:\d\d<\d\d:\d\d", text), "the bar shows elapsed<remaining"
    # the log line starts a fresh line (the bar was cleared first) and ends with a newline
    segments = [seg for line in text.split("\n") for seg in line.split("\r")]
    assert "pac-certify: prior: 7 of 10 units to compute" in segments
    line = next(ln for ln in text.split("\n") if "units to compute" in ln)
    assert line.split("\r")[-1] == "pac-certify: prior: 7 of 10 units to compute"
