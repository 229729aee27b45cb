"""Certificate documents by inversion: renderers are plugins found through an entry-point group.

The core never imports a document package (``reports`` sits above it). A package that renders
certificates registers an object under the entry-point group ``pac_certify.renderers``, e.g. in
its ``pyproject.toml``::

    [project.entry-points."pac_certify.renderers"]
    reports = "reports.rendering"

The object (a module is fine) provides ``FORMATS`` (the format names it renders, e.g. ``"html"``,
``"md"``), ``render_string(certificate, fmt, *, base_dir=None) -> str`` and
``render(certificate, out_dir, *, formats) -> dict[str, Path]``. Entry points are loaded only
when a document is asked for, one at a time, and a plugin that fails to load is skipped (its
error is quoted if no other renderer can do the job).
"""

from __future__ import annotations

from importlib import metadata
from typing import Any

__all__ = ["ENTRY_POINT_GROUP", "RendererUnavailableError", "renderer"]

ENTRY_POINT_GROUP = "pac_certify.renderers"
INSTALL_HINT = "pip install 'pac-certify[report]'"


class RendererUnavailableError(ImportError):
    """No installed renderer can write the requested document; names the extra to install."""


def renderer(fmt: str) -> Any:
    """The first registered renderer (by entry-point name) that renders ``fmt``.

    Raises
    ------
    RendererUnavailableError
        No entry point of ``pac_certify.renderers`` loads and lists ``fmt``; the message names
        the ``report`` extra and quotes why each registered renderer failed to load.
    """
    failures = []
    for entry in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            plugin = entry.load()
        except Exception as exc:  # noqa: BLE001 (a broken plugin must not break the others)
            failures.append(f"{entry.name} ({entry.value}): {' '.join(str(exc).split())}")
            continue
        if fmt in tuple(getattr(plugin, "FORMATS", ())):
            return plugin
    why = (
        "; ".join(failures)
        if failures
        else f"no renderer is registered under the entry-point group {ENTRY_POINT_GROUP!r}"
    )
    raise RendererUnavailableError(
        f"writing the {fmt} document needs the report extra: {INSTALL_HINT} ({why})"
    )
