"""Run presets of the drone task (partial configs, keys of CONFIG_SCHEMA)."""

from __future__ import annotations

PRESETS: dict = {}
