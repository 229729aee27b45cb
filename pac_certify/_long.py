"""Long-format cost tables: find the policy, environment and cost columns, then pivot.

A *long* table has one row per (policy, environment) pair. Its columns are found by name,
case-insensitively (spaces and hyphens read as underscores): the canonical names ``policy``,
``env`` and ``cost`` first, else one of the common synonyms below; or the caller names them
(``long=(policy_col, env_col, cost_col)``, CLI ``--long``). A column that holds successes or
rewards (higher is better) is never taken for a cost on its own: the error says so and how to
convert it. Every error lists the columns that were found.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = ["COST_NAMES", "ENV_NAMES", "NOT_COST_NAMES", "POLICY_NAMES", "LongColumns", "find"]

POLICY_NAMES = (
    "policy", "policy_id", "policy_name", "model", "model_id", "model_name", "seed",
    "train_seed", "agent", "agent_id", "checkpoint", "controller", "candidate", "run", "run_id",
)  # fmt: skip
ENV_NAMES = (
    "env", "env_id", "env_name", "environment", "environment_id", "episode", "episode_id",
    "task", "task_id", "scenario", "scenario_id", "instance", "trial", "eval_seed", "env_seed",
    "test_env",
)  # fmt: skip
COST_NAMES = (
    "cost", "costs", "loss", "failure", "failed", "fail", "failures", "collision", "crash",
    "crashed", "error", "regret",
)  # fmt: skip
# higher is better: never a cost unless the caller says so
NOT_COST_NAMES = (
    "reward", "rewards", "return", "returns", "success", "successes", "succeeded", "success_rate",
    "score", "accuracy", "solved", "passed",
)  # fmt: skip

_ROLES = (("policy", POLICY_NAMES), ("environment", ENV_NAMES), ("cost", COST_NAMES))

LongColumns = tuple[int, int, int]
"""Positions of the (policy, environment, cost) columns."""


def normalise(name: object) -> str:
    """A column name as matched: lower case, surrounding space dropped, `` ``/``-`` → ``_``."""
    return "_".join(str(name).strip().lower().replace("-", " ").split())


def _listing(columns: Sequence[object]) -> str:
    shown = ", ".join(repr(str(c)) for c in columns[:12])
    return shown + (f", … ({len(columns)} columns)" if len(columns) > 12 else "")


def _match(columns: Sequence[str], names: Sequence[str], role: str, where: str) -> int | None:
    """The one column playing ``role``: the canonical name (``names[0]``) wins, else a unique
    synonym; several synonyms are ambiguous."""
    exact = [i for i, c in enumerate(columns) if c == names[0]]
    if exact:
        return exact[0]
    hits = [i for i, c in enumerate(columns) if c in names]
    if len(hits) > 1:
        found = " and ".join(repr(columns[i]) for i in hits)
        raise InvalidInputError(
            f"{where}: both {found} look like the {role} column; name the columns with "
            "long=(policy_col, env_col, cost_col) (CLI: --long POLICY,ENV,COST)"
        )
    return hits[0] if hits else None


def find(columns: Sequence[object], given: Sequence[str] | None, where: str) -> LongColumns | None:
    """The (policy, environment, cost) column positions of a long table, or None for a wide one.

    ``given`` names the three columns (an error lists the columns when one is missing). Without
    it the table is long when at least two of the three roles are found by name; a long table
    with a role missing is an error that says which columns were found and what was looked for.
    """
    original = [str(c) for c in columns]
    norm = [normalise(c) for c in columns]
    if given is not None:
        names = [str(g) for g in given]
        if len(names) != 3:
            raise InvalidInputError(
                f"long must name 3 columns (policy, environment, cost), got {len(names)}: {names}"
            )
        positions = []
        for role, name in zip(("policy", "environment", "cost"), names, strict=True):
            hits = [i for i, c in enumerate(original) if c == name] or [
                i for i, c in enumerate(norm) if c == normalise(name)
            ]
            if not hits:
                raise InvalidInputError(
                    f"{where}: no {role} column {name!r} (columns: {_listing(original)})"
                )
            positions.append(hits[0])
        if len(set(positions)) != 3:
            raise InvalidInputError(f"long names the same column twice: {names}")
        return positions[0], positions[1], positions[2]
    found = {role: _match(norm, names, role, where) for role, names in _ROLES}
    rewards = [i for i, c in enumerate(norm) if c in NOT_COST_NAMES]
    roles_found = sum(v is not None for v in found.values()) + (
        found["cost"] is None and bool(rewards)
    )
    if roles_found < 2:
        return None
    policy, env, cost = found["policy"], found["environment"], found["cost"]
    seen = ", ".join(f"{role} column {original[i]!r}" for role, i in found.items() if i is not None)
    if cost is None and rewards:
        col = original[rewards[0]]
        raise InvalidInputError(
            f"{where}: column {col!r} holds successes or rewards (higher is better), not costs "
            f"(found {seen}): pac-certify bounds a cost in [0, 1], lower is better; add a "
            f"column cost = 1 − {col} (e.g. frame.assign(cost=1 - frame[{col!r}])), or name "
            "the columns with long=(policy_col, env_col, cost_col) (CLI: --long POLICY,ENV,COST)"
        )
    missing = [(role, names) for (role, names) in _ROLES if found[role] is None]
    if missing:
        role, names = missing[0]
        raise InvalidInputError(
            f"{where}: a long table needs {'an' if role[0] in 'aeiou' else 'a'} {role} column: "
            f"found {seen} but none of "
            f"{', '.join(names[:8])}, … among the columns {_listing(original)}; name them with "
            "long=(policy_col, env_col, cost_col) (CLI: --long POLICY,ENV,COST)"
        )
    return policy, env, cost  # type: ignore[return-value]  # none is missing


def pivot(
    rows: Iterable[tuple[str, Sequence[Any]]],
    columns: LongColumns,
    where: str,
    parse: Callable[[Any], float | None],
) -> tuple[np.ndarray, list[str], list[str]]:
    """Pivot long rows ``(label, cells)`` into an m×N matrix; every pair exactly once.

    Policies and environments keep the order of their first appearance. ``parse`` turns a cost
    cell into a float (``None`` when it is not a number); ``label`` (e.g. ``"line 3"``) names
    the row in messages.
    """
    p_col, e_col, c_col = columns
    policies: dict[str, int] = {}
    envs: dict[str, int] = {}
    cells: dict[tuple[int, int], float] = {}
    for label, row in rows:
        policy, env, cost = row[p_col], row[e_col], row[c_col]
        value = parse(cost)
        if value is None:
            raise InvalidInputError(f"{where}: {label}: cost {cost!r} is not a number")
        key = (
            policies.setdefault(str(policy), len(policies)),
            envs.setdefault(str(env), len(envs)),
        )
        if key in cells:
            raise InvalidInputError(
                f"{where}: {label}: duplicate pair (policy {str(policy)!r}, env {str(env)!r})"
            )
        cells[key] = value
    if not cells:
        raise InvalidInputError(f"{where} has no rows")
    values = np.zeros((len(policies), len(envs)))
    present = np.zeros(values.shape, dtype=bool)
    for (i, j), value in cells.items():
        values[i, j] = value
        present[i, j] = True
    if not present.all():
        i, j = (int(v) for v in np.argwhere(~present)[0])
        raise InvalidInputError(
            f"{where}: no cost for (policy {list(policies)[i]!r}, env {list(envs)[j]!r}); "
            "a long table needs every (policy, environment) pair"
        )
    return values, list(policies), list(envs)
