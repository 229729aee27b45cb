"""pac-certify: PAC-Bayes generalization certificates for robot policies.

The core works on any cost matrix C ∈ [0, 1]^{m×N} (m candidate policies, N real environments),
as a NumPy array, a pandas DataFrame (index = policies, columns = environments, or a long table)
or a file (``load_costs``):

>>> import numpy as np, pac_certify
>>> costs = np.random.default_rng(0).binomial(1, 0.2, size=(10, 500)).astype(float)
>>> cert = pac_certify.certify(costs, delta=0.01, created="2026-01-01T00:00:00+00:00")
>>> f"B = {cert.bound:.3f} ({cert.bound_kind})"
'B = 0.250 (pac-bayes-kl)'
>>> policy = cert.sample(np.random.default_rng(1))  # draw one policy per deployment
>>> pac_certify.optimize_posterior(costs, delta=0.01).bound == cert.bound
True

Heavy submodules (CVXPY for the REP solver) are imported only when first used.
"""

from __future__ import annotations

import importlib
from typing import Any

from .errors import InvalidInputError

__version__ = "0.1.0"

# public name -> submodule that defines it (imported lazily on first access)
_LAZY = {
    "bounds": None,
    "optimize_posterior": "posterior",
    "PosteriorResult": "posterior",
    "certify": "certification",
    "certify_sampled": "certification",
    "data_splitting_baseline": "certification",
    "Certificate": "certificate",
    "load_certificate": "certificate",
    "load_costs": "costs",
    "as_cost_matrix": "costs",
    "save_costs": "costs",
    "CostMatrix": "costs",
    "RendererUnavailableError": "_renderers",
    "run_pipeline": "pipeline",
    "RunResult": "pipeline",
    "run_experiment": "experiment",
    "experiment_config": "experiment",
    "TaskRef": "tasks",
    "WarmStart": "tasks",
    "resolve_config": "config",
    "RunConfig": "config",
    "train_es": "es",
    "ESConfig": "es",
    "ESResult": "es",
}

__all__ = ["InvalidInputError", "__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'pac_certify' has no attribute {name!r}")
    module_name = _LAZY[name]
    if module_name is None:
        return importlib.import_module(f".{name}", __name__)
    return getattr(importlib.import_module(f".{module_name}", __name__), name)


def __dir__() -> list[str]:
    return sorted(__all__)
