"""SVG for documents: inline our own plots safely, and vet figures supplied by others.

- ``inline(svg, prefix)`` turns a matplotlib SVG document into an element that can sit inside an
  HTML page next to others: no XML declaration, DOCTYPE, metadata, comments or namespace URLs,
  and every id (glyphs, clip paths, markers) prefixed so that two plots never share one.
- ``check_figure(text)`` accepts an SVG from a file only if it is an ``<svg>`` document with no
  script, no event handler, no foreign content and no reference to anything outside itself
  (``href`` only to ``#ids`` or embedded raster images, ``url()`` only to ``#ids``), and no
  DOCTYPE or entity declaration. ``embed(text)`` then wraps it as an ``<img>`` with a data URI,
  which browsers render in isolation (no scripts, no styles leaking into the page).
"""

from __future__ import annotations

import base64
import re
import xml.etree.ElementTree as ET

__all__ = ["UnsafeSVGError", "check_figure", "embed", "inline"]

MAX_FIGURE_BYTES = 5_000_000

_FORBIDDEN_TAGS = {
    "script", "foreignobject", "iframe", "object", "embed", "audio", "video", "canvas",
    "set", "animate", "animatemotion", "animatetransform", "handler", "listener", "link", "meta",
}  # fmt: skip
_SAFE_HREF = re.compile(r"^(#[\w.:-]+|data:image/(png|jpeg|gif|webp);base64,[A-Za-z0-9+/=\s]*)$")
_URL = re.compile(r"url\(\s*([^)]*?)\s*\)", re.I)


class UnsafeSVGError(ValueError):
    """An SVG figure that could run code or load something from outside the document."""


def _local(name: str) -> str:
    return name.rsplit("}", 1)[-1].lower()


def _check_css(text: str, where: str) -> None:
    lowered = text.lower()
    for word in ("@import", "expression(", "javascript:", "behavior:", "-moz-binding"):
        if word in lowered:
            raise UnsafeSVGError(f"{where} contains {word!r}")
    for target in _URL.findall(text):
        if not target.strip("'\"").startswith("#"):
            raise UnsafeSVGError(f"{where} refers to url({target}) outside the figure")


def check_figure(text: str) -> None:
    """Raise ``UnsafeSVGError`` unless ``text`` is a self-contained, script-free SVG."""
    if len(text.encode("utf-8")) > MAX_FIGURE_BYTES:
        raise UnsafeSVGError(f"larger than {MAX_FIGURE_BYTES} bytes")
    text = _clean(text)
    if re.search(r"<!(DOCTYPE|ENTITY)", text, re.I):
        raise UnsafeSVGError("has a DOCTYPE or entity declaration other than SVG 1.1's")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UnsafeSVGError(f"is not well-formed XML: {exc}") from exc
    if _local(root.tag) != "svg":
        raise UnsafeSVGError(f"root element is <{_local(root.tag)}>, not <svg>")
    for element in root.iter():
        tag = _local(element.tag)
        if tag in _FORBIDDEN_TAGS:
            raise UnsafeSVGError(f"contains a <{tag}> element")
        for name, value in element.attrib.items():
            attr = _local(name)
            if attr.startswith("on"):
                raise UnsafeSVGError(f"<{tag}> has an event handler {attr}=")
            if attr in ("href", "src", "action", "formaction", "data") and not _SAFE_HREF.match(
                value.strip()
            ):
                raise UnsafeSVGError(f"<{tag} {attr}=…> refers outside the figure")
            _check_css(value, f"attribute {attr} of <{tag}>")
        if tag == "style":
            _check_css(element.text or "", "a <style> element")


def embed(text: str, *, title: str) -> str:
    """An ``<img>`` element showing a checked SVG ``text`` (call ``check_figure`` first)."""
    from markupsafe import escape

    payload = base64.b64encode(_clean(text).encode("utf-8")).decode("ascii")
    return f'<img class="figure" alt="{escape(title)}" src="data:image/svg+xml;base64,{payload}">'


_DECLARATIONS = re.compile(r"<\?xml.*?\?>|<!DOCTYPE.*?>", re.S)
# the DOCTYPE matplotlib (and most tools) write: no internal subset, nothing to fetch
_SVG11_DOCTYPE = re.compile(
    r'<!DOCTYPE\s+svg\s+PUBLIC\s+"-//W3C//DTD SVG 1\.1//EN"\s+'
    r'"http://www\.w3\.org/Graphics/SVG/1\.1/DTD/svg11\.dtd"\s*>'
)
_METADATA = re.compile(r"<metadata>.*?</metadata>\s*", re.S)
_COMMENT = re.compile(r"<!--.*?-->\s*", re.S)


def _clean(text: str) -> str:
    """Drop the standard SVG 1.1 DOCTYPE, comments and RDF metadata (nothing else)."""
    return _METADATA.sub("", _COMMENT.sub("", _SVG11_DOCTYPE.sub("", text, count=1)))


_STYLE = re.compile(r"<style[^>]*>.*?</style>\s*", re.S)
_NAMESPACES = re.compile(r'\s+xmlns(:\w+)?="[^"]*"')
_SIZE = re.compile(r'\s(width|height)="[^"]*"')


def inline(svg: str, prefix: str, *, label: str) -> str:
    """Our own matplotlib ``svg`` as an element for an HTML page (see module docstring).

    matplotlib's only ``<style>`` rule (round line joins for every element) moves to the page's
    stylesheet, scoped to ``svg.plot``.
    """
    from markupsafe import escape

    out = _DECLARATIONS.sub("", svg)
    out = _METADATA.sub("", out)
    out = _COMMENT.sub("", out)
    out = _STYLE.sub("", out)
    out = re.sub(r"<defs>\s*</defs>\s*", "", out)
    head, sep, body = out.partition(">")
    head = _SIZE.sub("", _NAMESPACES.sub("", head))
    head = head.replace("<svg", f'<svg class="plot" role="img" aria-label="{escape(label)}"', 1)
    out = head + sep + body
    out = re.sub(r'\bid="', f'id="{prefix}-', out)
    out = re.sub(r'xlink:href="#', f'href="#{prefix}-', out)
    out = re.sub(r"url\(#", f"url(#{prefix}-", out)
    return out.strip() + "\n"
