"""The task's pictures for the report: ``Task.illustrate`` → deterministic SVG files in the run.

After certification the pipeline asks the task (optional hook ``illustrate(params, env)``, which
returns ``(title, caption, matplotlib.figure.Figure)`` triples; the default returns none) for
pictures of one policy in one environment, writes each as ``figures/NN-<slug>.svg`` through the
run store (atomically, hashed in the manifest) and lists them as
``{"title", "caption", "path"}`` (paths relative to the run folder) for
``certificate.comparisons["figures"]``, which the report generator inlines.

The SVG bytes are reproducible: the element ids come from a fixed ``svg.hashsalt`` and the file
carries no date (``metadata={"Date": None}``), so the same figure gives the same file. matplotlib
(the ``report`` extra) is imported only by the task's hook and here, and only when a task has
pictures; if it is missing (the hook raises ``ImportError``) the pipeline logs one line and carries
on without pictures.
"""

from __future__ import annotations

import io
import re
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = ["SVG_HASHSALT", "figure_svg", "illustrate_policy"]

SVG_HASHSALT = "pac-certify"
_MAX_FIGURES = 20


def figure_svg(figure: Any) -> bytes:
    """A matplotlib ``Figure`` as SVG bytes that do not depend on when or where it was drawn."""
    import matplotlib

    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": SVG_HASHSALT}):
        figure.savefig(buf, format="svg", metadata={"Date": None})
    return buf.getvalue()


def _slug(title: str) -> str:
    text = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")
    return text[:40].rstrip("-") or "figure"


def _checked(items: object) -> list[tuple[str, str, Any]]:
    if not isinstance(items, Sequence) or isinstance(items, (str, bytes)):
        raise InvalidInputError(
            "Task.illustrate must return a list of (title, caption, figure) triples"
        )
    out = []
    for k, item in enumerate(items):
        if not (isinstance(item, Sequence) and len(item) == 3):
            raise InvalidInputError(f"Task.illustrate item {k} is not a (title, caption, figure)")
        title, caption, figure = item
        if not isinstance(title, str) or not isinstance(caption, str):
            raise InvalidInputError(f"Task.illustrate item {k}: title and caption must be str")
        if not hasattr(figure, "savefig"):
            raise InvalidInputError(f"Task.illustrate item {k}: the figure has no savefig()")
        out.append((title, caption, figure))
    if len(out) > _MAX_FIGURES:
        raise InvalidInputError(f"Task.illustrate returned {len(out)} figures (at most 20)")
    return out


def illustrate_policy(
    task: Any,
    params: np.ndarray,
    env: Any,
    store: Any,
    *,
    context: str = "",
    log: Callable[[str], None] | None = None,
) -> list[dict[str, str]]:
    """Write the task's pictures of policy ``params`` in ``env`` under ``figures/``.

    Returns the figure records ``[{"title", "caption", "path"}]`` (empty when the task has no
    pictures, or matplotlib is missing). ``context`` (which policy and environment are shown)
    is appended to every caption.
    """
    log = log or (lambda message: None)
    illustrate = getattr(task, "illustrate", None)
    if illustrate is None:
        return []
    try:
        items = _checked(illustrate(np.array(params, dtype=np.float64), env))
        if items:
            import matplotlib  # noqa: F401  (figure_svg needs it)
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        log(f"figures: skipped, {missing!r} is not installed (pip install 'pac-certify[report]')")
        return []
    records = []
    for k, (title, caption, figure) in enumerate(items):
        path = f"figures/{k:02d}-{_slug(title)}.svg"
        store.write_file(path, figure_svg(figure))
        text = caption.rstrip()
        if context:
            text = f"{text}{'' if text.endswith('.') or not text else '.'} Shown: {context}."
        records.append({"title": title, "caption": text.strip(), "path": path})
    return records
