"""Certificate documents from the CLI: JSON always, HTML/Markdown when the report extra is there."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

__all__ = ["render_documents", "write_documents"]


def _save(cert: Any, out_dir: Path, formats: tuple[str, ...]) -> list[Path]:
    """``cert.save`` for ``formats``; without a renderer, say on stderr how to get one."""
    from .._renderers import RendererUnavailableError

    try:
        written = cert.save(out_dir, formats=formats)
    except RendererUnavailableError as exc:
        print(
            f"pac-certify: certificate.html and certificate.md not written: {exc}",
            file=sys.stderr,
        )
        return []
    return [written[f] for f in formats]


def render_documents(cert: Any, out_dir: Path) -> list[Path]:
    """Write ``certificate.html``/``.md`` (with the Markdown's plot files) into ``out_dir`` when
    a renderer (the ``report`` extra) is installed; otherwise say on stderr how to get them."""
    return _save(cert, out_dir, ("html", "md"))


def write_documents(cert: Any, out_dir: Path) -> list[Path]:
    """Write ``certificate.json`` into ``out_dir`` and, if possible, the HTML and Markdown.

    Every file is written atomically."""
    json_path = cert.save(out_dir, formats=("json",))["json"]
    return [json_path, *render_documents(cert, out_dir)]
