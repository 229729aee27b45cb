"""Task classes that are not in the simulator registry, for tests of the task hooks and of
running a task by its importable reference (``custom_tasks:WeightedToy``)."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from simulators.toy import ToyTask

WARM_START_CALLS: list[dict[str, Any]] = []  # what SpyToy.warm_start received (same process)


class SpyToy(ToyTask):
    """The toy task, recording every call of its warm start."""

    def warm_start(self, generator: Mapping[str, Any]):
        WARM_START_CALLS.append(dict(generator))
        return super().warm_start(generator)


class NoWarmStartToy(ToyTask):
    """The toy task without a warm start (the ``Task`` default)."""

    def warm_start(self, generator: Mapping[str, Any]):
        return None


class WeightedToy(ToyTask):
    """The toy task depending on a data file (``weights``), declared by its fingerprint."""

    def __init__(self, *, weights: str = "", **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.weights = weights

    def fingerprint(self) -> dict[str, str]:
        if not self.weights:
            return {}
        return {"weights": hashlib.sha256(Path(self.weights).read_bytes()).hexdigest()}

    def config(self) -> dict[str, Any]:
        return {**super().config(), "weights": self.weights}


class GridToy(ToyTask):
    """The toy task declaring the values its cost 1 − k/12 can take (``Task.cost_grid``)."""

    cost_grid = tuple(k / 12 for k in range(13))


class BadGridToy(ToyTask):
    """The toy task declaring a cost grid that is not increasing."""

    cost_grid = (0.0, 0.5, 0.25, 1.0)
