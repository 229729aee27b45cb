"""One call from a task name (or a TOML config) to a finished, resumable pipeline run.

>>> config = experiment_config("drone", preset="laptop")            # doctest: +SKIP
>>> result = run_experiment(config, "runs/drone-laptop")            # doctest: +SKIP
>>> result.certificate.bound, result.sweep                          # doctest: +SKIP

This is what ``pac-certify run`` does, as a library function: the task is found through the
simulator registry (imported lazily), its presets are merged under the user's config, and the
run folder is created or resumed (a different config on an existing folder is refused).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .config import RunConfig, load_toml, merge_overrides, parse_override, resolve_config
from .errors import InvalidInputError

__all__ = ["experiment_config", "run_experiment"]


def experiment_config(
    task: str | None = None,
    *,
    preset: str | None = None,
    config_path: str | Path | None = None,
    overrides: Sequence[str] | Mapping[str, Any] = (),
    execution: Mapping[str, Any] | None = None,
) -> RunConfig:
    """Resolve a run config: defaults ← the task's preset ← ``config_path`` ← ``overrides``.

    ``overrides`` are ``"key=value"`` strings (as ``--set``) or a nested mapping; ``execution``
    (backend, workers, scheduler) wins over everything, as the CLI flags do.
    """
    import simulators  # the registry: plugins are imported only when a task is made

    user = load_toml(config_path) if config_path else {}
    source = str(config_path) if config_path else "config"
    if not isinstance(user.get("task", ""), str):
        raise InvalidInputError(f"task in {source} must be a string")
    name = task or user.get("task")
    if not name:
        raise InvalidInputError("no task given: pass a task name or a config with task = ...")
    if isinstance(overrides, Mapping):
        extra = dict(overrides)
    else:
        extra = merge_overrides([parse_override(item) for item in overrides])
    top: dict[str, Any] = {"task": name}
    if preset:
        top["preset"] = preset
    chosen = {k: v for k, v in (execution or {}).items() if v is not None}
    if chosen:
        top["execution"] = chosen
    made = simulators.make(name)  # presets come from the task built with default arguments
    try:
        presets = made.presets()
    finally:
        made.close()
    return resolve_config(
        user, presets=presets, overrides=merge_overrides([extra, top]), source=source
    )


def run_experiment(
    config: RunConfig,
    out_dir: str | Path,
    *,
    progress: Callable[[str, int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> Any:
    """Run (or resume) the pipeline of ``config`` in ``out_dir``; returns its ``RunResult``."""
    from . import __version__
    from .executors import RegisteredTask, make_executor
    from .pipeline import run_pipeline
    from .store import RunStore

    execution = config["execution"]
    store = RunStore(
        out_dir,
        config_hash=config.hash,
        identity=config.identity(),
        config_toml=config.to_toml(),
        version=__version__,
    )
    try:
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
            return run_pipeline(
                config,
                task_factory=RegisteredTask.of(config["task"], config["task_params"]),
                executor=executor,
                store=store,
                progress=progress,
                log=log,
            )
    finally:
        store.close()
