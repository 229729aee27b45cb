"""Run presets of the grasp task (partial configs, see CONFIG_SCHEMA); sized in the comments."""

from __future__ import annotations

PRESETS: dict = {}
