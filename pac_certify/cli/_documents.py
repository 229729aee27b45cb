"""Certificate documents from the CLI: JSON always, HTML/Markdown when the report extra is there."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

__all__ = ["render_documents", "write_documents"]


def render_documents(cert: Any, out_dir: Path) -> list[Path]:
    """Write ``certificate.html``/``.md`` (with the Markdown's plot files) into ``out_dir`` when
    the ``report`` extra is installed; otherwise say on stderr how to get them."""
    try:
        from reports.rendering import render  # needs jinja2 and matplotlib
    except ImportError as exc:
        missing = getattr(exc, "name", None) or "jinja2/matplotlib"
        print(
            f"pac-certify: certificate.html and certificate.md not written ({missing} is not "
            "installed): pip install 'pac-certify[report]'",
            file=sys.stderr,
        )
        return []
    paths = render(cert, out_dir, formats=("html", "md"))
    return [paths["html"], paths["md"]]


def write_documents(cert: Any, out_dir: Path) -> list[Path]:
    """Write ``certificate.json`` into ``out_dir`` and, if possible, the HTML and Markdown.

    Every file is written atomically."""
    from .._files import write_text_atomic

    out_dir.mkdir(parents=True, exist_ok=True)
    written = [write_text_atomic(out_dir / "certificate.json", cert.to_json() + "\n")]
    return [*written, *render_documents(cert, out_dir)]
