"""MkDocs hook: publish the example certificate of ``reports/examples`` under ``example/``.

The Markdown certificate (with its plot files) becomes a page of the site and the self-contained
HTML certificate a file next to it, straight from the shipped example (one source of truth:
``reports/examples/regenerate.py`` keeps it current).
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File, Files

EXAMPLE = Path(__file__).resolve().parents[1] / "reports" / "examples"
PUBLISHED = ("certificate.md", "certificate.html", "costs.csv", "prior.json", "validation.csv")


def on_files(files: Files, config) -> Files:
    names = [*PUBLISHED, *sorted(p.name for p in EXAMPLE.glob("certificate-*.svg"))]
    for name in names:
        files.append(File.generated(config, f"example/{name}", abs_src_path=str(EXAMPLE / name)))
    return files
