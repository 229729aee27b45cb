"""The paper's training pipeline (Alg. 1) end to end: parallel, deterministic and resumable.

One module per stage of Alg. 1 (the paper's lines in brackets):

- ``seeds``: every random draw and its seed, one table (lines 1, 4, 5);
- ``priors``: m synthetic datasets Ŝ_i ~ D_gen^l per generator setting (line 5), algorithm A on
  each (line 4: ES with a fixed seed, optionally from the task's warm start), frozen and hashed
  before any real environment exists (q0 uniform, line 6);
- ``evaluate``: the real environments S ~ D^N and held-out ones (line 1), the cost tables of
  every prior policy (line 7's C), the data-splitting baseline's priors and costs;
- ``certify``: q by the REP and its bound for every (generator, N) cell, and the baseline
  (line 7);
- ``run``: the orchestration (``run_pipeline``), returning a ``RunResult`` (``result``);
- ``units``: the work units of lines 4 and 7 and their stored, resumable execution;
- ``kinds``: what a prior policy is (``prior.policy``: ``point`` = the ES mean, ``gaussian`` =
  the ES search distribution), one module per kind behind one interface.

Every unit has its own seed (``seeds``), runs on any ``Executor`` and is stored atomically in a
``RunStore`` as soon as it finishes: a re-run of the same config recomputes only what is missing,
and every number is a pure function of the config, whatever the backend.
"""

from __future__ import annotations

from .certify import SweepPoint
from .context import RunContext, es_config
from .evaluate import BaselineCosts, CostTables, compute_costs
from .kinds import PRIOR_KINDS, PriorKind
from .result import RunResult
from .run import check_runnable, run_pipeline
from .units import DrawUnit, ESUnit, EvalUnit, WarmStartUnit, run_unit

__all__ = [
    "PRIOR_KINDS",
    "BaselineCosts",
    "CostTables",
    "DrawUnit",
    "ESUnit",
    "EvalUnit",
    "PriorKind",
    "RunContext",
    "RunResult",
    "SweepPoint",
    "WarmStartUnit",
    "check_runnable",
    "compute_costs",
    "es_config",
    "run_pipeline",
    "run_unit",
]
