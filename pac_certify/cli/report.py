"""``pac-certify report CERTIFICATE.json --format html|md``: re-render a certificate's document."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "report",
        help="render a certificate.json as HTML or Markdown",
        description="Render CERTIFICATE.json (any known schema version) as a self-contained "
        "HTML page or as Markdown. Figures it lists are read from its folder.",
    )
    parser.add_argument("certificate", help="the certificate.json to render")
    parser.add_argument("--format", choices=("html", "md", "json"), default="html")
    parser.add_argument(
        "--out",
        help="file to write (default: standard output); for Markdown the plot SVG files are "
        "written next to it",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    try:
        from reports.rendering import render_string, write_document
        from reports.schema import read_certificate
    except ImportError as exc:
        raise ImportError(
            f"rendering needs the report extra ({getattr(exc, 'name', None) or exc} is missing): "
            "pip install 'pac-certify[report]'"
        ) from exc
    path = Path(args.certificate)
    data = read_certificate(path)
    if args.out is None:
        sys.stdout.write(render_string(data, args.format, base_dir=path.parent))
        return 0
    written = write_document(data, args.format, args.out, base_dir=path.parent)
    print(f"wrote {', '.join(str(p) for p in written.values())}")
    return 0
