"""One call from a task to a finished, resumable pipeline run (what ``pac-certify run`` does).

A task given as an importable reference needs nothing else:

>>> config = experiment_config("mypackage.tasks:MyTask", preset="smoke")   # doctest: +SKIP
>>> result = run_experiment(config, "runs/mine")                          # doctest: +SKIP
>>> result.certificate.bound, result.sweep                               # doctest: +SKIP

A registered task name (``toy``, ``drone``, ``grasp``, plugins) is resolved by the registry's
resolver, which the core does not import (``simulators`` sits above it):

>>> import simulators                                                    # doctest: +SKIP
>>> config = experiment_config("drone", preset="laptop", resolve=simulators.resolve_task)
>>> result = run_experiment(config, "runs/drone", resolve=simulators.resolve_task)

The task's presets are merged under the user's config, and the run folder is created or resumed
(a different config, or a task whose data files changed, on an existing folder is refused).
Progress goes to stderr unless ``progress=False``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .config import RunConfig, load_toml, merge_overrides, parse_override, resolve_config
from .errors import InvalidInputError
from .tasks import Resolver, TaskFactory, check_fingerprint, resolve_reference

__all__ = ["experiment_config", "run_experiment"]


def experiment_config(
    task: str | None = None,
    *,
    preset: str | None = None,
    config_path: str | Path | None = None,
    overrides: Sequence[str] | Mapping[str, Any] = (),
    execution: Mapping[str, Any] | None = None,
    resolve: Resolver | None = None,
) -> RunConfig:
    """Resolve a run config: defaults ← the task's preset ← ``config_path`` ← ``overrides``.

    Parameters
    ----------
    task
        ``"package.module:Class"``, or a name ``resolve`` knows; default: the config file's.
    preset
        A preset of the task (``Task.presets()``), e.g. ``"smoke"``.
    config_path
        A TOML run config.
    overrides
        ``"key=value"`` strings (as ``--set``) or a nested mapping.
    execution
        ``backend``, ``workers``, ``scheduler``: wins over everything, as the CLI flags do.
    resolve
        ``resolve(task, params) -> factory``; default ``pac_certify.tasks.resolve_reference``
        (importable references only; ``simulators.resolve_task`` knows the registry too).

    Returns
    -------
    RunConfig
        The validated config; the presets come from the task built with default arguments.
    """
    resolve = resolve or resolve_reference
    user = load_toml(config_path) if config_path else {}
    source = str(config_path) if config_path else "config"
    if not isinstance(user.get("task", ""), str):
        raise InvalidInputError(f"task in {source} must be a string")
    if isinstance(overrides, Mapping):
        extra = dict(overrides)
    else:
        extra = merge_overrides([parse_override(item) for item in overrides])
    chosen = {k: v for k, v in (execution or {}).items() if v is not None}
    # a key given twice on the command line (a flag and --set) must agree: never one silently
    _agree("task", task, extra.get("task"))
    _agree("preset", preset, extra.get("preset"))
    set_execution = extra.get("execution") if isinstance(extra.get("execution"), Mapping) else {}
    for key, value in chosen.items():
        _agree(key, value, set_execution.get(key), set_key=f"execution.{key}")
    name = task or extra.get("task") or user.get("task")
    if not name:
        raise InvalidInputError("no task given: pass a task name or a config with task = ...")
    if not isinstance(name, str):
        raise InvalidInputError(f"task must be a string, got {name!r}")
    top: dict[str, Any] = {"task": name}
    if preset:
        top["preset"] = preset
    if chosen:
        top["execution"] = chosen
    made = resolve(name, {})()  # presets come from the task built with default arguments
    try:
        presets = made.presets()
    finally:
        close = getattr(made, "close", None)
        if close is not None:
            close()
    return resolve_config(
        user, presets=presets, overrides=merge_overrides([extra, top]), source=source
    )


def _agree(key: str, flag: Any, set_value: Any, *, set_key: str | None = None) -> None:
    """``--KEY flag`` and ``--set KEY=value`` both given must say the same."""
    if flag is not None and set_value is not None and flag != set_value:
        raise InvalidInputError(
            f"--{key} {flag!r} contradicts --set {set_key or key}={set_value!r}; give it once"
        )


def run_experiment(
    config: RunConfig,
    out_dir: str | Path,
    *,
    resolve: Resolver | None = None,
    task_factory: TaskFactory | None = None,
    progress: bool | Callable[[str, int, int], None] = True,
    log: Callable[[str], None] | None = None,
    until: str | None = None,
) -> Any:
    """Run (or resume) the pipeline of ``config`` in ``out_dir``.

    Parameters
    ----------
    config
        From ``experiment_config`` (or ``pac_certify.resolve_config``).
    out_dir
        The run folder: created, or resumed if it holds the same run.
    resolve
        Turns ``config["task"]`` and ``config["task_params"]`` into a picklable task factory;
        default: importable references only (``pac_certify.tasks.resolve_reference``).
    task_factory
        A ready picklable zero-argument factory instead (``resolve`` is then not used).
    progress
        ``True`` (default): a progress line per phase on stderr (a bar on a terminal) and log
        messages; ``False``: silent; or a callback ``progress(phase, done, total)``.
    log
        A callback ``log(message)`` (default with ``progress=True``: stderr).
    until
        ``"prior"``: stop once the prior is frozen, before any real environment is drawn
        (``pipeline.run.freeze_prior_only``; returns the prior index), so that it can be
        committed to first (``pac-certify commit-prior``); the same call without it resumes.

    Returns
    -------
    pac_certify.pipeline.RunResult
        The certificate, the cost matrices, the sweep and the timings.
    """
    if until not in (None, "prior"):
        raise InvalidInputError(f"until must be None or 'prior', got {until!r}")
    from . import __version__
    from .executors import cached_task, check_backend, make_executor
    from .pipeline.run import check_runnable, freeze_prior_only, run_pipeline
    from .progress import ConsoleProgress
    from .store import RunStore

    factory = task_factory or (resolve or resolve_reference)(config["task"], config["task_params"])
    console = ConsoleProgress() if progress is True else None
    callback = console if console is not None else (progress or None)
    log = log or (console.log if console is not None else None)
    # everything that can be refused is checked before the run folder exists: the task and its
    # parameters (built here), the generator keys, the backend; the run's identity includes the
    # task's data files, so their hashes are read here too
    task = cached_task(factory)
    fingerprint = check_fingerprint(task)
    check_runnable(config, task)
    execution = config["execution"]
    check_backend(execution["backend"])
    store = RunStore(
        out_dir,
        config_hash=config.run_hash(fingerprint),
        identity=config.run_identity(fingerprint),
        config_toml=config.to_toml(),
        version=__version__,
    )
    try:
        if log is not None and store.taken_over:
            log(f"{out_dir}: its run of another config had stored nothing; starting over")
        if log is not None:
            log(
                f"task {config['task']!r}"
                + (f" preset {config['preset']!r}" if config["preset"] else "")
                + f", config {config.hash[:12]}, run folder {out_dir}"
            )
        with make_executor(
            execution["backend"], workers=execution["workers"], scheduler=execution["scheduler"]
        ) as executor:
            if log is not None:
                log(f"backend {executor.name} with {executor.workers} worker(s)")
            run = freeze_prior_only if until == "prior" else run_pipeline
            return run(
                config,
                task_factory=factory,
                executor=executor,
                store=store,
                progress=callback,
                log=log,
            )
    except BaseException:
        store.abandon()  # a run that stored nothing leaves no folder behind
        raise
    finally:
        store.close()
        if console is not None:
            console.close()
