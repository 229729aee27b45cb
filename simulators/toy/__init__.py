"""The ``toy`` task: a point robot with range beams crossing a field of discs (numpy only)."""

from __future__ import annotations

from .task import ToyTask

__all__ = ["ToyTask"]
