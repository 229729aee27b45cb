"""Render a certificate into ``certificate.json``, ``certificate.html`` and ``certificate.md``.

- The HTML is one self-contained file: inline CSS, plots as inline SVG, pipeline figures as
  ``data:`` images after a safety check, no script and no URL of any kind. Autoescaped.
- The Markdown says the same in GitHub-flavoured tables; its plots are SVG files written next to
  it (``certificate-<plot>.svg``) and referenced by relative links, pipeline figures by their own
  relative paths. Every value is escaped so that names and free text are shown, never
  interpreted.
- The JSON is ``Certificate.to_json()``.

Templates are Jinja2 package data (``reports/templates``) rendered with ``StrictUndefined``:
a field the template needs but the context lacks is an error, never a blank. Rendering is a pure
function of the certificate (and the figure files it names): same certificate → same bytes.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import jinja2
from markupsafe import Markup

from pac_certify._files import write_text_atomic
from pac_certify.certificate import Certificate
from pac_certify.errors import InvalidInputError

from . import plots, svg
from .context import build_context, certificate_data
from .formatting import Num

__all__ = [
    "FORMATS",
    "environment",
    "md_escape",
    "plot_filename",
    "render",
    "render_string",
    "template_context",
    "write_document",
]

FORMATS = ("json", "html", "md")
_FIGURE_PATH = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*(/[A-Za-z0-9_][A-Za-z0-9_.-]*)*\.svg$")


def plot_filename(key: str) -> str:
    """The file next to ``certificate.md`` that holds the plot ``key``."""
    return f"certificate-{key}.svg"


# --------------------------------------------------------------------------- escaping

_MD_SPECIAL = re.compile(r"([\\`*_\[\]{}|#~!$])")


def md_escape(value: Any) -> str:
    """Text for Markdown that renders literally: HTML entities for ``<>&``, backslashes for
    Markdown punctuation, newlines folded (safe inside table cells), autolinks broken."""
    text = " ".join(str(value).split())
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    text = _MD_SPECIAL.sub(r"\\\1", text)
    return text.replace("://", r":\/\/").replace("www.", r"www\.")


def _md_finalize(value: Any) -> Any:
    if isinstance(value, Markup):
        return value
    return md_escape(value)


def _md_code_block(text: Any, lang: str = "") -> Markup:
    body = str(text)
    fence = "`" * max(3, 1 + max((len(r) for r in re.findall(r"`+", body)), default=0))
    return Markup(f"{fence}{lang}\n{body}\n{fence}")


def _md_code(text: Any) -> Markup:
    """Inline code, safe in a table cell (pipes escaped, newlines folded)."""
    body = " ".join(str(text).split()).replace("|", r"\|")
    fence = "`" * (1 + max((len(r) for r in re.findall(r"`+", body)), default=0))
    pad = " " if body.startswith("`") or body.endswith("`") else ""
    return Markup(f"{fence}{pad}{body}{pad}{fence}")


def environment(fmt: str) -> jinja2.Environment:
    """The Jinja2 environment of ``fmt``: package templates, ``StrictUndefined``; HTML
    autoescaped, Markdown escaped by ``finalize`` (``md_escape``)."""
    common: dict[str, Any] = {
        "loader": jinja2.PackageLoader("reports", "templates"),
        "undefined": jinja2.StrictUndefined,
        "trim_blocks": True,
        "lstrip_blocks": True,
        "keep_trailing_newline": True,
    }
    if fmt == "html":
        env = jinja2.Environment(autoescape=True, **common)
    else:
        env = jinja2.Environment(autoescape=False, finalize=_md_finalize, **common)
        env.filters["code"] = _md_code
        env.filters["code_block"] = _md_code_block
    env.tests["num"] = lambda value: isinstance(value, Num)
    return env


# --------------------------------------------------------------------------- figures


def _figure_file(base_dir: Path | None, path: str) -> tuple[Path | None, str]:
    """The checked figure file, or None and the reason it is left out."""
    if base_dir is None:
        return None, "no certificate folder to read it from"
    if not _FIGURE_PATH.match(path) or ".." in path.split("/"):
        return None, "its path must be a relative .svg path inside the certificate's folder"
    base = Path(base_dir).resolve()
    target = (base / path).resolve()
    if base not in target.parents:
        return None, "its path leaves the certificate's folder"
    if not target.is_file():
        return None, "the file does not exist"
    return target, ""


def _figure_text(base_dir: Path | None, path: str) -> tuple[str | None, str]:
    target, reason = _figure_file(base_dir, path)
    if target is None:
        return None, reason
    try:
        text = target.read_text(encoding="utf-8")
        svg.check_figure(text)
    except (OSError, UnicodeDecodeError, svg.UnsafeSVGError) as exc:
        return None, f"refused: {exc}"
    return text, ""


class _Renderer:
    """One certificate's documents; plots are drawn once and shared by the formats."""

    def __init__(self, certificate: Certificate | Mapping[str, Any], base_dir: Path | None):
        self.data = certificate_data(certificate)
        self.certificate = (
            certificate
            if isinstance(certificate, Certificate)
            else Certificate.from_dict(self.data)
        )
        self.base_dir = None if base_dir is None else Path(base_dir)
        self._svgs: dict[str, str] = {}

    def plot_svg(self, key: str) -> str:
        if key not in self._svgs:
            self._svgs[key] = plots.FUNCTIONS[key](self.data)
        return self._svgs[key]

    def context(self, fmt: str) -> dict[str, Any]:
        from .audit.attestations import describe

        ctx = build_context(self.data)
        ctx["attestations"] = describe(self.data, self.base_dir)
        for item in ctx["plots"]:
            if fmt == "html":
                item["svg"] = Markup(
                    svg.inline(self.plot_svg(item["key"]), item["key"], label=item["title"])
                )
            else:
                item["file"] = plot_filename(item["key"])
        for figure in ctx["figures"]:
            text, reason = _figure_text(self.base_dir, figure["path"])
            figure["omitted"] = reason
            if fmt == "html":
                figure["html"] = (
                    None if text is None else Markup(svg.embed(text, title=figure["title"]))
                )
        return ctx

    def document(self, fmt: str) -> str:
        if fmt == "json":
            return self.certificate.to_json() + "\n"
        template = environment(fmt).get_template(f"certificate.{fmt}.j2")
        return template.render(self.context(fmt))


def _check_formats(formats: Iterable[str]) -> tuple[str, ...]:
    out = tuple(dict.fromkeys(formats))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise InvalidInputError(
            f"formats must be chosen from {', '.join(FORMATS)}, got {list(formats)!r}"
        )
    return out


def template_context(
    certificate: Certificate | Mapping[str, Any], fmt: str, *, base_dir: str | Path | None = None
) -> dict[str, Any]:
    """What the ``fmt`` template is rendered with: ``build_context`` plus the plots (inline SVG
    for HTML, file names for Markdown) and the vetted figures."""
    (fmt,) = _check_formats([fmt])
    return _Renderer(certificate, None if base_dir is None else Path(base_dir)).context(fmt)


def render_string(
    certificate: Certificate | Mapping[str, Any], fmt: str, *, base_dir: str | Path | None = None
) -> str:
    """The document ``fmt`` ("json", "html" or "md") of ``certificate`` as a string.

    ``certificate`` is a ``Certificate`` or its dict (any known schema version). ``base_dir`` is
    the certificate's folder, where the pipeline figures it lists are read from (without it they
    are left out, with a note). The Markdown links its plots as ``certificate-<plot>.svg``: use
    ``render`` to write them.
    """
    (fmt,) = _check_formats([fmt])
    return _Renderer(certificate, None if base_dir is None else Path(base_dir)).document(fmt)


def render(
    certificate: Certificate | Mapping[str, Any],
    out_dir: str | Path,
    *,
    formats: Iterable[str] = FORMATS,
    base_dir: str | Path | None = None,
) -> dict[str, Path]:
    """Write ``certificate.<fmt>`` for each of ``formats`` into ``out_dir``; return their paths.

    Keys of the result: the formats, plus ``"svg:<plot>"`` for each plot file written next to
    the Markdown. Every file is written atomically and only inside ``out_dir`` (created if
    needed). ``base_dir`` (default ``out_dir``) is where the figure paths listed in
    ``certificate.comparisons["figures"]`` are read from.
    """
    formats = _check_formats(formats)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    renderer = _Renderer(certificate, Path(base_dir) if base_dir is not None else out)
    written: dict[str, Path] = {}
    for fmt in formats:
        written[fmt] = write_text_atomic(out / f"certificate.{fmt}", renderer.document(fmt))
    if "md" in formats:
        for key in build_context(renderer.data)["plots"]:
            name = key["key"]
            written[f"svg:{name}"] = write_text_atomic(
                out / plot_filename(name), renderer.plot_svg(name)
            )
    return written


def write_document(
    certificate: Certificate | Mapping[str, Any],
    fmt: str,
    path: str | Path,
    *,
    base_dir: str | Path | None = None,
) -> dict[str, Path]:
    """Write the document ``fmt`` to the file ``path`` (atomically); for Markdown also its plot
    files next to it. Returns what was written, keyed like ``render``."""
    (fmt,) = _check_formats([fmt])
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    renderer = _Renderer(certificate, None if base_dir is None else Path(base_dir))
    written = {fmt: write_text_atomic(target, renderer.document(fmt))}
    if fmt == "md":
        for item in build_context(renderer.data)["plots"]:
            name = item["key"]
            written[f"svg:{name}"] = write_text_atomic(
                target.parent / plot_filename(name), renderer.plot_svg(name)
            )
    return written
