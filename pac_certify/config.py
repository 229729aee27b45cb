"""The run configuration: one TOML file per pipeline run, validated, with task presets.

Resolution order (later wins): the defaults below ← the task's preset (``Task.presets()[name]``,
a *partial* nested dict) ← the user's TOML file ← command-line overrides (``--backend``,
``--set prior.m=5``, …). Tables merge key by key, except ``sweep.generator`` and lists, which are
replaced whole (so a user can switch a preset's sweep off with ``sweep.generator = {}``).

Every key is checked: an unknown key, a wrong type or a value out of range raises
``InvalidInputError`` naming the key and where it came from ("prior.mm in run.toml: unknown key").

Presets, the contract for task plugins: ``Task.presets()`` returns ``{name: partial_config}`` with
at least ``smoke``, ``laptop`` and ``paper``; each partial config uses only the keys of ``SCHEMA``
(any other key is an error naming the preset), never sets ``task`` to another task and never
sets ``preset``. ``generator`` and ``sweep.generator`` keys must be keyword arguments of the
task's ``sample_generated`` (listed in ``Task.generator_defaults``); ``task_params`` are its
constructor arguments. ``presets()`` is called on a task built with default arguments, so the
constructor must be cheap (no simulator started before the first rollout).

Prior policies (``[prior] policy``): ``"point"`` (default) makes prior policy i the ES mean μ_i
and certifies the posterior over those m fixed policies exactly from the m×N cost matrix;
``"gaussian"`` makes it the ES search distribution N(μ_i, diag σ_i²) (the paper's grasp example,
§V-B) and certifies the mixture posterior Σ q_i N(μ_i, σ_i²) with the sampled bound
(``pac_certify.gaussian_prior``). Keys used only in gaussian mode (ignored, but part of the run's
identity, in point mode): ``prior.draws`` (draws per (policy, environment) averaged in the cost
matrix that chooses q), ``certify.delta_prime`` (δ′ of the sample-convergence step; the guarantee
then holds with probability ≥ 1 − δ − δ′), ``certify.posterior_draws`` (R: independent posterior
draws per real environment for the bound) and ``certify.validation_draws`` (L′: per held-out
environment, for validation).

Bound families (``[certify] family``, point prior policies): ``""`` (default) lets ``certify``
decide — ``"auto"`` when the task declares the values its cost can take (``Task.cost_grid``), else
PAC-Bayes-kl alone; or a family name or list (``pac_certify.families``). The main certificate,
every sweep cell and the data-splitting baseline use the same families and the task's grid.

Algorithm A (``[prior] warm_start``): ``false`` (default) starts ES on every synthetic dataset
from the task's initial parameters; ``true`` starts it from the task's warm start for that
generator setting (``Task.warm_start(generator)``, e.g. a base network trained beforehand on
environments of the same D_gen only), computed before any real environment is sampled and
frozen with the prior. A task without a warm start refuses ``true``.

``RunConfig.hash`` is the SHA-256 of the canonical JSON of the resolved config *without*
``execution.backend``, ``execution.workers`` and ``execution.scheduler``: those only decide where
the work runs and provably do not change any number (the results are bitwise identical on every
backend), so a run may be resumed on another backend. Everything else is part of the run's identity,
and so are the hashes of the task's data files (``RunConfig.run_hash``, ``Task.fingerprint``).
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InvalidInputError
from .es import OPTIMIZERS, SELECTIONS
from .families import AUTO, FAMILIES
from .posterior import OBJECTIVES, SOLVERS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "BACKENDS",
    "DEFAULTS",
    "OBJECTIVES",
    "RunConfig",
    "dumps_toml",
    "load_toml",
    "merge_overrides",
    "parse_override",
    "resolve_config",
]

BACKENDS = ("serial", "process", "dask")
PRIOR_POLICIES = ("point", "gaussian")
# keys that choose *where* the work runs; excluded from the run's identity hash
EXECUTION_ONLY = ("backend", "workers", "scheduler")
_MAX_INT = 2**63 - 1

DEFAULTS: dict[str, Any] = {
    "task": "",
    "preset": "",
    "task_params": {},
    "generator": {},
    "prior": {"m": 50, "l": 50, "seed": 0, "policy": "point", "draws": 1, "warm_start": False},
    "es": {
        "iterations": 100,
        "pairs": 8,
        "sigma": 0.1,
        "learning_rate": 0.05,
        "std_learning_rate": 0.05,
        "optimizer": "adam",
        "min_sigma": 0.001,
        "select": "best",
    },
    "real": {"n_envs": 980, "n_test": 1000, "seed": 1},
    "certify": {
        "delta": 0.01,
        "objective": "kl",
        "solver": "exact",
        "delta_prime": 0.001,
        "posterior_draws": 10,
        "validation_draws": 1,
        "family": "",
    },
    "baseline": {"enabled": True, "prior_fraction": 0.5},
    "sweep": {"generator": {}, "n_envs": []},
    "execution": {"backend": "process", "workers": 0, "scheduler": "", "chunk_size": 64},
}


# --------------------------------------------------------------------------- leaf checks


def _where(path: str, source: str) -> str:
    return f"{path} in {source}" if source else path


def _int(lo: int, hi: int = _MAX_INT):
    def check(value: Any, path: str, source: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InvalidInputError(
                f"{_where(path, source)} must be an integer, got {type(value).__name__} {value!r}"
            )
        if not lo <= value <= hi:
            raise InvalidInputError(
                f"{_where(path, source)} must be an integer in [{lo}, {hi}], got {value!r}"
            )
        return value

    return check


def _float(lo: float, hi: float = math.inf, *, open_lo: bool = True, open_hi: bool = False):
    def check(value: Any, path: str, source: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidInputError(
                f"{_where(path, source)} must be a number, got {type(value).__name__} {value!r}"
            )
        out = float(value)
        below = out <= lo if open_lo else out < lo
        above = out >= hi if open_hi else out > hi
        if not math.isfinite(out) or below or above:
            interval = f"{'(' if open_lo else '['}{lo}, {hi}{')' if open_hi else ']'}"
            raise InvalidInputError(f"{_where(path, source)} must lie in {interval}, got {value!r}")
        return out

    return check


def _choice(*choices: str):
    def check(value: Any, path: str, source: str) -> str:
        if not isinstance(value, str) or value not in choices:
            raise InvalidInputError(
                f"{_where(path, source)} must be one of {', '.join(choices)}; got {value!r}"
            )
        return value

    return check


def _backend(value: Any, path: str, source: str) -> str:
    if value == "ray":
        raise InvalidInputError(
            f"{_where(path, source)} = 'ray': ray is not supported; use dask (with "
            "execution.scheduler = 'tcp://HOST:8786' for a cluster), or process on one machine"
        )
    return _choice(*BACKENDS)(value, path, source)


def _str(value: Any, path: str, source: str) -> str:
    if not isinstance(value, str):
        raise InvalidInputError(
            f"{_where(path, source)} must be a string, got {type(value).__name__} {value!r}"
        )
    return value


def _bool(value: Any, path: str, source: str) -> bool:
    if not isinstance(value, bool):
        raise InvalidInputError(
            f"{_where(path, source)} must be true or false, got {type(value).__name__} {value!r}"
        )
    return value


def _family(value: Any, path: str, source: str) -> str | list[str]:
    """``certify.family``: "" (the default: "auto" when the task declares its cost grid, else
    PAC-Bayes-kl alone, as ``certify`` decides), a family name, or a list of names."""
    names = [value] if isinstance(value, str) else value
    allowed = ("", *FAMILIES, AUTO) if isinstance(value, str) else (*FAMILIES, AUTO)
    if not isinstance(names, list) or not names:
        raise InvalidInputError(
            f"{_where(path, source)} must be a bound family or a list of them "
            f"({', '.join((*FAMILIES, AUTO))}), got {value!r}"
        )
    for i, name in enumerate(names):
        if not isinstance(name, str) or name not in allowed:
            where = path if isinstance(value, str) else f"{path}[{i}]"
            raise InvalidInputError(
                f"{_where(where, source)} must be one of {', '.join((*FAMILIES, AUTO))}; "
                f"got {name!r}"
            )
    return value


def _json_value(value: Any, path: str, source: str) -> Any:
    """A task parameter: a TOML scalar, list or table that JSON can represent exactly."""
    if isinstance(value, float) and not math.isfinite(value):
        raise InvalidInputError(f"{_where(path, source)} must be finite, got {value!r}")
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list):
        return [_json_value(v, f"{path}[{i}]", source) for i, v in enumerate(value)]
    if isinstance(value, dict):
        return {str(k): _json_value(v, f"{path}.{k}", source) for k, v in value.items()}
    raise InvalidInputError(
        f"{_where(path, source)} must be a number, string, boolean, list or table, "
        f"got {type(value).__name__}"
    )


def _free_table(value: Any, path: str, source: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InvalidInputError(f"{_where(path, source)} must be a table, got {value!r}")
    return {str(k): _json_value(v, f"{path}.{k}", source) for k, v in value.items()}


def _sweep_generator(value: Any, path: str, source: str) -> dict[str, list[Any]]:
    if not isinstance(value, dict):
        raise InvalidInputError(
            f"{_where(path, source)} must be a table of lists, e.g. {{ n_discs = [2, 4, 8] }}"
        )
    out = {}
    for key, values in value.items():
        where = f"{path}.{key}"
        if not isinstance(values, list) or not values:
            raise InvalidInputError(f"{_where(where, source)} must be a non-empty list of values")
        checked = [_json_value(v, f"{where}[{i}]", source) for i, v in enumerate(values)]
        texts = [json.dumps(v, sort_keys=True) for v in checked]
        if len(set(texts)) != len(texts):
            raise InvalidInputError(f"{_where(where, source)} has duplicate values: {values!r}")
        out[str(key)] = checked
    return out


def _int_list(lo: int):
    item = _int(lo)

    def check(value: Any, path: str, source: str) -> list[int]:
        if not isinstance(value, list):
            raise InvalidInputError(f"{_where(path, source)} must be a list of integers")
        out = [item(v, f"{path}[{i}]", source) for i, v in enumerate(value)]
        if len(set(out)) != len(out):
            raise InvalidInputError(f"{_where(path, source)} has duplicate values: {value!r}")
        return out

    return check


SCHEMA: dict[str, Any] = {
    "task": _str,
    "preset": _str,
    "task_params": _free_table,
    "generator": _free_table,
    "prior": {
        "m": _int(1, 1_000_000),
        "l": _int(1, 10_000_000),
        "seed": _int(0),
        "policy": _choice(*PRIOR_POLICIES),
        "draws": _int(1, 100_000),
        "warm_start": _bool,
    },
    "es": {
        "iterations": _int(0, 10_000_000),
        "pairs": _int(1, 1_000_000),
        "sigma": _float(0.0),
        "learning_rate": _float(0.0),
        "std_learning_rate": _float(0.0),
        "optimizer": _choice(*OPTIMIZERS),
        "min_sigma": _float(0.0),
        "select": _choice(*SELECTIONS),
    },
    "real": {"n_envs": _int(1, 100_000_000), "n_test": _int(0, 100_000_000), "seed": _int(0)},
    "certify": {
        "delta": _float(0.0, 1.0, open_hi=True),
        "objective": _choice(*OBJECTIVES),
        "solver": _choice(*SOLVERS),
        "delta_prime": _float(0.0, 1.0, open_hi=True),
        "posterior_draws": _int(1, 100_000),
        "validation_draws": _int(1, 100_000),
        "family": _family,
    },
    "baseline": {"enabled": _bool, "prior_fraction": _float(0.0, 1.0, open_hi=True)},
    "sweep": {"generator": _sweep_generator, "n_envs": _int_list(1)},
    "execution": {
        "backend": _backend,
        "workers": _int(0, 100_000),
        "scheduler": _str,
        "chunk_size": _int(1, 100_000_000),
    },
}
# leaves that are tables but are replaced whole, not merged key by key
_REPLACED_TABLES = {"sweep.generator"}


def _validate(raw: Any, schema: Mapping[str, Any], prefix: str, source: str) -> dict[str, Any]:
    """Check a (partial) config against the schema; returns a normalised deep copy."""
    if not isinstance(raw, Mapping):
        raise InvalidInputError(f"{_where(prefix or 'config', source)} must be a table")
    out: dict[str, Any] = {}
    for key, value in raw.items():
        path = f"{prefix}{key}"
        if key not in schema:
            close = difflib.get_close_matches(str(key), list(schema), n=1)
            hint = f" (did you mean {prefix}{close[0]!r}?)" if close else ""
            known = ", ".join(f"{prefix}{k}" for k in schema)
            raise InvalidInputError(
                f"unknown key {path!r} in {source or 'config'}{hint}; known keys: {known}"
            )
        rule = schema[key]
        if isinstance(rule, Mapping):
            if not isinstance(value, Mapping):
                raise InvalidInputError(f"{_where(path, source)} must be a table [{path}]")
            out[key] = _validate(value, rule, f"{path}.", source)
        else:
            out[key] = rule(value, path, source)
    return out


def _merge(base: dict[str, Any], over: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in over.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            if path in _REPLACED_TABLES:
                out[key] = copy.deepcopy(dict(value))
            else:
                out[key] = _merge(out[key], value, f"{path}.")
        else:
            out[key] = copy.deepcopy(value)
    return out


# --------------------------------------------------------------------------- the resolved config


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class RunConfig:
    """A validated, fully resolved run configuration (a nested dict plus its identity hash)."""

    data: Mapping[str, Any]
    sources: tuple[str, ...] = field(default_factory=tuple)

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def get(self, dotted: str) -> Any:
        """``config.get("prior.m")``."""
        node: Any = self.data
        for part in dotted.split("."):
            node = node[part]
        return node

    def to_dict(self) -> dict[str, Any]:
        """A deep copy of the resolved config (JSON-serialisable)."""
        return copy.deepcopy(dict(self.data))

    def identity(self) -> dict[str, Any]:
        """The resolved config minus the keys that only choose where the work runs."""
        ident = self.to_dict()
        for key in EXECUTION_ONLY:
            ident["execution"].pop(key, None)
        return ident

    @property
    def hash(self) -> str:
        """SHA-256 of the canonical JSON of ``identity()`` (the config's identity)."""
        return hashlib.sha256(_canonical(self.identity()).encode()).hexdigest()

    def run_identity(self, task_fingerprint: Mapping[str, str] | None = None) -> dict[str, Any]:
        """``identity()`` plus the task's data-file hashes (``Task.fingerprint``), if any."""
        ident = self.identity()
        if task_fingerprint:
            ident["task_fingerprint"] = dict(sorted(task_fingerprint.items()))
        return ident

    def run_hash(self, task_fingerprint: Mapping[str, str] | None = None) -> str:
        """SHA-256 of ``run_identity``: the run folder's identity (``hash`` for tasks without
        data files), so a changed weights file is never resumed with stale units."""
        return hashlib.sha256(_canonical(self.run_identity(task_fingerprint)).encode()).hexdigest()

    def to_toml(self) -> str:
        return dumps_toml(self.to_dict())

    def with_execution(self, **execution: Any) -> RunConfig:
        """The same run with other execution settings (same ``hash``)."""
        data = self.to_dict()
        data["execution"].update(execution)
        return RunConfig(_check_consistency(_validate(data, SCHEMA, "", "execution")), self.sources)

    @property
    def max_n_envs(self) -> int:
        """Number of real environments to sample: the largest N of the run and its sweep."""
        return max([self.data["real"]["n_envs"], *self.data["sweep"]["n_envs"]])

    def n_envs_values(self) -> list[int]:
        """The N values certified: the sweep's (sorted) plus ``real.n_envs``."""
        return sorted({self.data["real"]["n_envs"], *self.data["sweep"]["n_envs"]})

    def generator_points(self) -> list[dict[str, Any]]:
        """Generator parameter settings: ``generator`` first, then the sweep's grid points.

        The sweep grid is the Cartesian product of ``sweep.generator``'s lists (keys sorted),
        each merged over ``generator``; duplicates of an earlier point are dropped.
        """
        base = dict(self.data["generator"])
        points = [base]
        grid = self.data["sweep"]["generator"]
        keys = sorted(grid)
        combos: list[dict[str, Any]] = [{}]
        for key in keys:
            combos = [{**c, key: v} for c in combos for v in grid[key]]
        seen = {_canonical(base)}
        for combo in combos if keys else []:
            point = {**base, **combo}
            text = _canonical(point)
            if text not in seen:
                seen.add(text)
                points.append(point)
        return points


def _check_consistency(cfg: dict[str, Any]) -> dict[str, Any]:
    """Cross-key rules that a single-key check cannot see."""
    if not cfg["task"]:
        raise InvalidInputError(
            'no task given: set task = "NAME" in the config or pass --task NAME '
            "(see `pac-certify tasks`)"
        )
    es = cfg["es"]
    if es["min_sigma"] > es["sigma"]:
        raise InvalidInputError(
            f"es.min_sigma ({es['min_sigma']!r}) must not exceed es.sigma ({es['sigma']!r})"
        )
    cert = cfg["certify"]
    if cfg["prior"]["policy"] == "gaussian" and not cert["delta"] + cert["delta_prime"] < 1.0:
        raise InvalidInputError(
            f"certify.delta + certify.delta_prime must be < 1 with prior.policy = 'gaussian' "
            f"(the guarantee holds with probability 1 - delta - delta_prime), got "
            f"{cert['delta']!r} + {cert['delta_prime']!r}"
        )
    if cfg["baseline"]["enabled"]:
        frac = cfg["baseline"]["prior_fraction"]
        for n in sorted({cfg["real"]["n_envs"], *cfg["sweep"]["n_envs"]}):
            n_prior = math.floor(frac * n)
            if n_prior < 1 or n - n_prior < 1:
                raise InvalidInputError(
                    f"baseline.prior_fraction = {frac!r} leaves no environments for the "
                    f"baseline's prior or for its bound at N = {n}; change it or set "
                    "baseline.enabled = false"
                )
    return cfg


def resolve_config(
    user: Mapping[str, Any] | None = None,
    *,
    presets: Mapping[str, Mapping[str, Any]] | None = None,
    overrides: Mapping[str, Any] | None = None,
    source: str = "config",
) -> RunConfig:
    """Defaults ← preset ← ``user`` (a parsed TOML table) ← ``overrides``, validated.

    The preset's name is ``overrides["preset"]`` or ``user["preset"]`` (empty: no preset);
    ``presets`` maps names to partial configs (``Task.presets()``). Raises ``InvalidInputError``.
    """
    user_cfg = _validate(user or {}, SCHEMA, "", source)
    over_cfg = _validate(overrides or {}, SCHEMA, "", "command-line options")
    preset = over_cfg.get("preset") or user_cfg.get("preset") or ""
    task = over_cfg.get("task") or user_cfg.get("task") or ""
    if user_cfg.get("task") and over_cfg.get("task") and user_cfg["task"] != over_cfg["task"]:
        raise InvalidInputError(
            f"--task {over_cfg['task']!r} contradicts task = {user_cfg['task']!r} in {source}"
        )
    merged = copy.deepcopy(DEFAULTS)
    sources = ["defaults"]
    if preset:
        available = dict(presets or {})
        if preset not in available:
            names = ", ".join(sorted(available)) or "(none)"
            raise InvalidInputError(
                f"unknown preset {preset!r} for task {task!r}; presets: {names}"
            )
        label = f"preset {preset!r} of task {task!r}"
        preset_cfg = _validate(available[preset], SCHEMA, "", label)
        if preset_cfg.get("task", task) != task:
            raise InvalidInputError(f"{label} sets task = {preset_cfg['task']!r}")
        merged = _merge(merged, preset_cfg)
        sources.append(label)
    merged = _merge(merged, user_cfg)
    if user:
        sources.append(source)
    merged = _merge(merged, over_cfg)
    if overrides:
        sources.append("command-line options")
    merged["preset"] = preset
    return RunConfig(_check_consistency(_validate(merged, SCHEMA, "", "config")), tuple(sources))


# --------------------------------------------------------------------------- TOML in and out


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a syntax error becomes ``InvalidInputError`` naming the file."""
    path = Path(path)
    if path.exists() and not path.is_file():
        raise InvalidInputError(f"config file {str(path)!r} is not a regular file")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise InvalidInputError(f"config file {str(path)!r} does not exist") from exc
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"config file {str(path)!r} is not UTF-8 text") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{path}: invalid TOML: {exc}") from exc
    except RecursionError as exc:  # tomllib recurses once per level of nested arrays/tables
        raise InvalidInputError(f"{path}: invalid TOML: nested too deeply") from exc


def parse_override(assignment: str) -> dict[str, Any]:
    """``"es.iterations=10"`` → ``{"es": {"iterations": 10}}`` (the value is TOML; a bare word
    that is not valid TOML is taken as a string)."""
    key, sep, value = assignment.partition("=")
    key = key.strip()
    if not sep or not key or any(not part.strip() for part in key.split(".")):
        raise InvalidInputError(f"--set expects KEY=VALUE (e.g. prior.m=5), got {assignment!r}")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    out: dict[str, Any] = {}
    node = out
    parts = [p.strip() for p in key.split(".")]
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = parsed
    return out


def merge_overrides(items: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Merge several ``parse_override`` results (later wins)."""
    out: dict[str, Any] = {}
    for item in items:
        out = _merge(out, item)
    return out


def _toml_key(key: str) -> str:
    bare = key and all(c.isalnum() or c in "-_" for c in key)
    return key if bare else json.dumps(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InvalidInputError(f"cannot write non-finite number {value!r} to TOML")
        text = repr(value)
        return text if any(c in text for c in ".en") else f"{text}.0"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        inner = ", ".join(f"{_toml_key(str(k))} = {_toml_value(v)}" for k, v in value.items())
        return "{ " + inner + " }" if inner else "{}"
    raise InvalidInputError(f"cannot write {type(value).__name__} to TOML")


def dumps_toml(data: Mapping[str, Any]) -> str:
    """Write a config (scalars, lists, tables; one level of [tables]) as TOML.

    Round trip: ``tomllib.loads(dumps_toml(d)) == d`` for every resolved config.
    """
    lines = []
    tables = []
    for key, value in data.items():
        if isinstance(value, Mapping):
            tables.append((key, value))
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, table in tables:
        lines.append("")
        lines.append(f"[{_toml_key(key)}]")
        for sub, value in table.items():
            lines.append(f"{_toml_key(str(sub))} = {_toml_value(value)}")
    return "\n".join(lines).lstrip("\n") + "\n"
