"""Issue 13, the rows about runs: refused configs leave no folder, two starts at once, killed runs
leave no process, ``real.n_test = 0`` runs to a verified certificate."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, _env

from pac_certify import InvalidInputError
from pac_certify.store import RunStore

# a whole toy run in a few seconds
TINY = [
    "--task", "toy", "--preset", "smoke", "--backend", "serial", "--quiet",
    "--set", "prior.m=2", "--set", "es.iterations=2", "--set", "real.n_envs=60",
    "--set", "sweep.n_envs=[]",
]  # fmt: skip


def _one_line_refusal(proc: subprocess.CompletedProcess, fragment: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("pac-certify: error: "), proc.stderr
    assert fragment in lines[0]
    assert "Traceback" not in proc.stderr


def test_refused_configs_leave_no_folder_and_the_corrected_run_with_no_held_out_envs_verifies(
    run_cli, tmp_path
):
    out = tmp_path / "X"
    for extra, fragment in (
        (["--set", "task_params.bogus=1"], "unexpected keyword argument 'bogus'"),
        (["--set", "generator.bogus=1"], "unknown generator parameter 'bogus'"),
        (["--set", "task=drone"], "--task 'toy' contradicts --set task='drone'"),
        (["--backend", "ray"], "ray is not supported; use dask"),
        (["--set", "execution.backend=process"], "contradicts --set execution.backend"),
    ):
        _one_line_refusal(run_cli("run", *TINY, *extra, "--out", str(out)), fragment)
        assert not out.exists(), extra  # refused before the run folder was made
    # a folder left by a run killed before its first result (another config) does not block
    out.mkdir()
    RunStore(out, config_hash="f" * 64, identity={"prior": {"m": 99}}).close()
    done = run_cli("run", *TINY, "--set", "real.n_test=0", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "held-out cost" not in done.stdout  # nothing to show, and no crash showing it
    assert "baseline:       B = " in done.stdout
    assert np.load(out / "costs_test.npy").shape == (2, 0)
    verified = run_cli("verify", str(out / "certificate.json"))
    assert verified.returncode == 0, verified.stdout + verified.stderr


def _open_at_once(root: str, start, hold, results) -> None:
    for k in range(25):
        start.wait()
        try:
            store = RunStore(Path(root) / str(k), config_hash="a" * 64, identity={})
            outcome = "ok"
        except InvalidInputError as exc:
            store, outcome = None, str(exc)
        results.put((k, outcome))
        hold.wait()  # the winner keeps its lock until both have tried
        if store is not None:
            store.close()


def test_two_stores_opened_at_the_same_instant_on_a_fresh_folder(tmp_path):
    context = multiprocessing.get_context("spawn")
    start, hold, results = context.Barrier(2), context.Barrier(2), context.Queue()
    procs = [
        context.Process(target=_open_at_once, args=(str(tmp_path), start, hold, results))
        for _ in range(2)
    ]
    for p in procs:
        p.start()
    outcomes: dict[int, list[str]] = {}
    for _ in range(50):
        k, outcome = results.get(timeout=120)
        outcomes.setdefault(k, []).append(outcome)
    for p in procs:
        p.join(timeout=60)
    for k, pair in outcomes.items():
        assert sorted(pair)[1] == "ok", (k, pair)  # exactly one winner ...
        assert "is in use by another pac-certify process" in sorted(pair)[0], (k, pair)


def test_two_runs_started_at_once_the_second_is_told_the_folder_is_in_use(tmp_path):
    out = tmp_path / "X"
    command = [sys.executable, "-m", "pac_certify", "run", *TINY, "--out", str(out)]
    procs = [
        subprocess.Popen(command, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for _ in range(2)
    ]
    finished = [(p.wait(timeout=300), p.stderr.read().decode()) for p in procs]
    codes = sorted(rc for rc, _ in finished)
    assert codes == [0, 2], finished
    loser = next(err for rc, err in finished if rc == 2)
    assert "is in use by another pac-certify process" in loser
    assert len(loser.strip().splitlines()) == 1


def _alive_in_group(pgid: int) -> list[int]:
    """Processes of process group ``pgid`` that are not zombies (Linux /proc)."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        state, _ppid, group = stat[stat.rindex(")") + 2 :].split()[:3]
        if int(group) == pgid and state != "Z":
            alive.append(int(entry.name))
    return alive


# the run's own SIGINT disposition, whatever this process inherited: started as a background
# job of a non-interactive shell (`pytest ... &` in a CI script) SIGINT is ignored (SIG_IGN),
# the child inherits that, Python then installs no KeyboardInterrupt handler and the run ignores
# the test's SIGINT (exit 0, or a 60 s timeout) - as a command is expected to
_DEFAULT_SIGINT = (
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    "os.execv(sys.argv[1], sys.argv[1:])"
)


def _start_run(out: Path) -> subprocess.Popen:
    """A process-backend toy run far longer than any test (100,000 ES iterations per unit: it
    ends only if interrupted), in a session of its own (its pid is its process group)."""
    command = [
        sys.executable, "-c", _DEFAULT_SIGINT, sys.executable, "-m", "pac_certify", "run",
        "--task", "toy", "--preset", "smoke", "--set", "prior.m=8",
        "--set", "es.iterations=100000", "--backend", "process", "--workers", "2",
        "--out", str(out), "--quiet",
    ]  # fmt: skip
    return subprocess.Popen(
        command, env=_env(), cwd=REPO, start_new_session=True, stderr=subprocess.PIPE
    )


def _check_interrupted(proc: subprocess.Popen, sig: str, out: Path) -> None:
    """After ``sig``: the run ended at once, with nothing left alive; SIGINT and SIGTERM with
    their status, one line on stderr and no folder (no unit had finished: it was abandoned)."""
    try:
        proc.wait(timeout=60)
        killed = time.monotonic()
        while _alive_in_group(proc.pid) and time.monotonic() - killed < 15:
            time.sleep(0.1)
        assert _alive_in_group(proc.pid) == [], "processes outlived the run"
        stderr = proc.stderr.read().decode()
        if sig != "SIGKILL":
            expected = {"SIGINT": 130, "SIGTERM": 143}[sig]
            assert proc.returncode == expected, stderr
            assert stderr.strip() in ("pac-certify: interrupted", "pac-certify: terminated"), stderr
            assert not out.exists()  # the lock released with the rest: a new run may start
    finally:
        if _alive_in_group(proc.pid):  # never leave them to the next test
            os.killpg(proc.pid, signal.SIGKILL)


def _interrupt_when(out, sig: str, *, processes: int, poll: float) -> None:
    """Start the run, send ``sig`` once ``processes`` of its processes are alive, check the end."""
    proc = _start_run(out)
    try:
        deadline = time.monotonic() + 180
        while len(_alive_in_group(proc.pid)) < processes:
            assert proc.poll() is None, f"the run ended before {processes} processes were up"
            assert time.monotonic() < deadline, f"{processes} processes never came up"
            time.sleep(poll)
        os.kill(proc.pid, getattr(signal, sig))
    finally:
        _check_interrupted(proc, sig, out)


@pytest.mark.parametrize("sig", ["SIGKILL", "SIGINT", "SIGTERM"])
def test_an_interrupted_process_backend_run_leaves_no_process_behind(tmp_path, sig):
    # main, forkserver, resource tracker and two pool workers, all in the run's group
    _interrupt_when(tmp_path / "run", sig, processes=5, poll=0.1)


@pytest.mark.parametrize(
    ("sig", "processes"), [("SIGINT", 3), ("SIGINT", 4), ("SIGTERM", 3), ("SIGTERM", 4)]
)
def test_a_process_backend_run_interrupted_while_its_pool_starts_ends_cleanly(
    tmp_path, sig, processes
):
    # the moment the forkserver appears (3 processes) its first worker is being forked, and the
    # moment that worker appears (4) the second one: an interrupt there used to leave the pool
    # half-built (its manager thread not started: RuntimeError, exit 1) or a worker not
    # recorded, never joined, which started after the run had gone (a traceback)
    _interrupt_when(tmp_path / "run", sig, processes=processes, poll=0.002)


@pytest.fixture
def default_sigint():
    """Ctrl-C raises KeyboardInterrupt here, whatever this process inherited: a test runner
    started as a background job of a shell script has SIGINT ignored, and Python keeps that."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_signals_held_by_the_pool_start_are_delivered_after_it_never_inside(default_sigint):
    from pac_certify.executors import _signals_deferred

    # sent by another thread: with the main thread's signal mask blocking SIGINT (the former
    # way) the kernel handed it to a thread that did not block it and the main thread raised
    # it inside the block all the same
    done: list[str] = []

    def block() -> None:
        with _signals_deferred():
            sender = threading.Thread(target=os.kill, args=(os.getpid(), signal.SIGINT))
            sender.start()
            sender.join()
            time.sleep(0.05)  # where a KeyboardInterrupt would be raised
            done.append("block")

    with pytest.raises(KeyboardInterrupt):
        block()
    assert done == ["block"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    # a signal this process ignores stays ignored
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with _signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        time.sleep(0.05)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


class _RaisesWhenCollected:
    def __init__(self, exc: type[BaseException]) -> None:
        self.exc = exc

    def __del__(self) -> None:
        raise self.exc


def _drop_and_wait(exc: type[BaseException]) -> None:
    _RaisesWhenCollected(exc)  # collected at once: its __del__ raises
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        time.sleep(0.01)


@pytest.mark.parametrize("kind", ["KeyboardInterrupt", "Terminated"])
def test_an_interrupt_python_would_drop_in_a_finalizer_is_delivered_again(kind, default_sigint):
    from pac_certify.cli import Terminated, _interrupts_never_ignored, _on_sigterm

    # Python "ignores" an exception raised in a __del__ or a weakref callback (importlib runs
    # one after every import): a Ctrl-C handled there was lost and the run went on
    exc = {"KeyboardInterrupt": KeyboardInterrupt, "Terminated": Terminated}[kind]
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        with pytest.raises(exc) as raised, _interrupts_never_ignored():
            _drop_and_wait(exc)
        assert isinstance(raised.value, Terminated) == (kind == "Terminated")
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_an_interrupt_wrapped_by_a_class_definition_is_an_interrupt(monkeypatch, capsys):
    import pac_certify.cli as cli

    class Field:
        def __set_name__(self, owner: type, name: str) -> None:
            raise KeyboardInterrupt  # Python 3.11 wraps it in a RuntimeError

    def define_a_class(argv: object) -> int:
        type("Defined", (), {"field": Field()})
        return 0

    monkeypatch.setattr(cli, "_parse_and_run", define_a_class)
    assert cli.main([]) == 130
    assert capsys.readouterr().err == "pac-certify: interrupted\n"
