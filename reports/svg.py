"""SVG for documents: inline our own plots safely, and vet figures supplied by others.

- ``inline(svg, prefix)`` turns a matplotlib SVG document into an element that can sit inside an
  HTML page next to others: no XML declaration, DOCTYPE, metadata, comments or namespace URLs,
  and every id (glyphs, clip paths, markers) prefixed so that two plots never share one.
- ``check_figure(text)`` accepts an SVG from a file only if everything in it is on an
  allow-list of what a plot needs — the elements and attributes matplotlib's SVG backend writes,
  and a few basic shapes — so that nothing can run code or load anything from outside it:
  elements in the SVG namespace only (no script, foreign content, animation or links), no event
  handler, ``href`` only to ``#ids`` (and embedded raster images), no DOCTYPE, entity or
  processing instruction. CSS (the ``style`` attribute, ``<style>`` rules and the presentation
  attributes) is checked after it is *parsed as CSS reads it*: comments dropped outside strings,
  then every escape decoded (``u\\72l(``, ``@\\69mport``) — then only known properties, no
  at-rule, and no function but ``url(#id)``, colours and transforms (so no ``image-set(``,
  ``expression(``, remote ``url(``). ``embed(text)`` then wraps it as an ``<img>`` with a data
  URI, which browsers render in isolation (no scripts, no styles leaking into the page).
"""

from __future__ import annotations

import base64
import re
import xml.etree.ElementTree as ET

__all__ = ["UnsafeSVGError", "check_figure", "embed", "inline"]

MAX_FIGURE_BYTES = 5_000_000

_SVG = "{http://www.w3.org/2000/svg}"
_XLINK_HREF = "{http://www.w3.org/1999/xlink}href"
_XML_SPACE = "{http://www.w3.org/XML/1998/namespace}space"

# what matplotlib's SVG backend writes (plots, images, hatches, Gouraud shading, text) and the
# basic shapes; nothing that scripts, animates, links, embeds foreign content or fetches
ALLOWED_ELEMENTS = frozenset({
    "svg", "g", "defs", "style", "title", "desc", "symbol", "use", "path", "rect", "circle",
    "ellipse", "line", "polyline", "polygon", "text", "tspan", "clipPath", "mask", "pattern",
    "marker", "linearGradient", "radialGradient", "stop", "filter", "feColorMatrix",
    "feComposite", "image",
})  # fmt: skip
ALLOWED_ATTRIBUTES = frozenset({
    "id", "class", "version", "width", "height", "viewBox", "preserveAspectRatio", "x", "y",
    "x1", "y1", "x2", "y2", "cx", "cy", "r", "rx", "ry", "fx", "fy", "dx", "dy", "d", "points",
    "transform", "style", "type", "href", "clip-path", "clip-rule", "clipPathUnits", "mask",
    "maskUnits", "maskContentUnits", "fill", "fill-opacity", "fill-rule", "stroke",
    "stroke-width", "stroke-linecap", "stroke-linejoin", "stroke-miterlimit",
    "stroke-dasharray", "stroke-dashoffset", "stroke-opacity", "opacity", "shape-rendering",
    "filter", "filterUnits", "primitiveUnits", "in", "in2", "operator", "k1", "k2", "k3", "k4",
    "values", "result", "offset", "stop-color", "stop-opacity", "gradientUnits",
    "gradientTransform", "spreadMethod", "patternUnits", "patternContentUnits",
    "patternTransform", "font-family", "font-size", "font-style", "font-weight",
    "text-anchor", "dominant-baseline", "letter-spacing", "marker-start", "marker-mid",
    "marker-end", "markerWidth", "markerHeight", "markerUnits", "refX", "refY", "orient",
    "visibility", "display", "overflow", "color",
})  # fmt: skip
ALLOWED_CSS_PROPERTIES = frozenset({
    "fill", "fill-opacity", "fill-rule", "stroke", "stroke-width", "stroke-linecap",
    "stroke-linejoin", "stroke-miterlimit", "stroke-dasharray", "stroke-dashoffset",
    "stroke-opacity", "opacity", "stop-color", "stop-opacity", "clip-path", "clip-rule", "mask",
    "filter", "font", "font-family", "font-size", "font-style", "font-weight", "font-variant",
    "font-stretch", "text-anchor", "dominant-baseline", "alignment-baseline", "letter-spacing",
    "word-spacing", "white-space", "text-decoration", "shape-rendering", "text-rendering",
    "image-rendering", "color", "visibility", "display", "overflow", "mix-blend-mode",
    "isolation", "paint-order", "vector-effect",
})  # fmt: skip
# CSS functions a plot needs: a local reference, colours, transforms
ALLOWED_FUNCTIONS = frozenset({
    "url", "rgb", "rgba", "hsl", "hsla", "matrix", "translate", "scale", "rotate", "skewx",
    "skewy",
})  # fmt: skip
# attributes whose value is not CSS (path data, numbers) or is checked as a reference
_NOT_CSS = {"d", "points", "values", "href", "id", "class", "version", "type"}
_LOCAL_REF = re.compile(r"^#[\w.:-]+$")
_RASTER = re.compile(r"^data:image/(png|jpeg|gif|webp);base64,[A-Za-z0-9+/=\s]*$")
# (a name only where one starts: a scan from inside a long name would take quadratic time)
_FUNCTION = re.compile(r"(?<![\w-])([a-z_-][\w-]*)\s*\(")
_URL = re.compile(r"url\s*\(([^)]*)")
_ESCAPE = re.compile(r"\\(?:([0-9a-fA-F]{1,6})[ \t\n\r\f]?|(\r\n|[\n\r\f])|(.))", re.S)
_SELECTOR = re.compile(r"^[\w\s*#.,>+~-]*$")
# every character of CSS in one of: an escape, a string, a comment, a run of anything else
_CSS_TOKENS = re.compile(
    r"""\\.|"(?:[^"\\\n]|\\.)*["\n]?|'(?:[^'\\\n]|\\.)*['\n]?|/\*.*?(?:\*/|\Z)|[^\\"'/]+|[/\\]""",
    re.S,
)


class UnsafeSVGError(ValueError):
    """An SVG figure that could run code or load something from outside the document."""


def _local(name: str) -> str:
    return name.rsplit("}", 1)[-1]


def _without_comments(css: str) -> str:
    """``css`` with its comments removed as the CSS tokenizer sees them: not inside strings
    (which a newline ends), and an escaped character never starts or ends one."""
    return "".join(t for t in _CSS_TOKENS.findall(css) if not t.startswith("/*"))


def _unescape(css: str) -> str:
    """Decode CSS escapes (CSS Syntax 3, §4.3.7): ``\\72`` → ``r``, ``\\@`` → ``@``."""

    def decode(m: re.Match[str]) -> str:
        if m.group(1):
            code = int(m.group(1), 16)
            valid = 0 < code <= 0x10FFFF and not 0xD800 <= code <= 0xDFFF
            return chr(code) if valid else "\ufffd"
        return "" if m.group(2) else m.group(3)

    return _ESCAPE.sub(decode, css)


def _css(text: str) -> str:
    """CSS as a browser reads it: comments out, escapes decoded, lower case."""
    return _unescape(_without_comments(text)).lower()


def _check_value(css: str, where: str) -> None:
    """A parsed CSS value (or any attribute value): only allowed functions, ``url(#id)``."""
    if "@" in css:
        raise UnsafeSVGError(f"{where} contains an at-rule (@)")
    for name in _FUNCTION.findall(css):
        if name not in ALLOWED_FUNCTIONS:
            raise UnsafeSVGError(f"{where} uses the CSS function {name}(), not allowed")
    for argument in _URL.findall(css):  # each url( up to the next ")"
        target = argument.strip().strip("'\"").strip()
        if not _LOCAL_REF.match(target):
            raise UnsafeSVGError(f"{where} refers to url({target}) outside the figure")


def _check_declarations(css: str, where: str) -> None:
    """``prop: value; …`` (already parsed): known properties with safe values only."""
    for declaration in css.split(";"):
        if not declaration.strip():
            continue
        prop, colon, value = declaration.partition(":")
        prop = prop.strip()
        if not colon or prop not in ALLOWED_CSS_PROPERTIES:
            raise UnsafeSVGError(f"{where} sets the CSS property {prop!r}, not allowed")
        _check_value(value, f"{where} ({prop})")


def _check_stylesheet(text: str) -> None:
    """``selector { declarations }`` rules and nothing else (no at-rule, no nesting)."""
    css = _css(text)
    if "@" in css:
        raise UnsafeSVGError("a <style> element contains an at-rule (@)")
    pos = 0
    while (start := css.find("{", pos)) >= 0:
        end = css.find("}", start)
        if end < 0 or "{" in css[start + 1 : end]:
            raise UnsafeSVGError("a <style> element has an unclosed or nested rule")
        selector = css[pos:start]
        if not _SELECTOR.match(selector):
            raise UnsafeSVGError(f"a <style> element has the selector {selector.strip()[:40]!r}")
        _check_declarations(css[start + 1 : end], "a <style> rule")
        pos = end + 1
    if css[pos:].strip():
        raise UnsafeSVGError(f"a <style> element holds {css[pos:].strip()[:40]!r} outside rules")


def _check_reference(tag: str, attr: str, value: str) -> None:
    value = value.strip()
    if _LOCAL_REF.match(value) or (tag == "image" and _RASTER.match(value)):
        return
    raise UnsafeSVGError(f"<{tag} {attr}=…> refers outside the figure")


def _check_element(element: ET.Element) -> None:
    if not element.tag.startswith(_SVG) or _local(element.tag) not in ALLOWED_ELEMENTS:
        raise UnsafeSVGError(f"contains a <{_local(element.tag)}> element, not allowed")
    tag = _local(element.tag)
    for name, value in element.attrib.items():
        attr = _local(name)
        if attr.lower().startswith("on"):
            raise UnsafeSVGError(f"<{tag}> has an event handler {attr}=")
        if name == _XML_SPACE:
            continue
        if name == _XLINK_HREF or name == "href":
            _check_reference(tag, attr, value)
            continue
        if name != attr or attr not in ALLOWED_ATTRIBUTES:
            raise UnsafeSVGError(f"<{tag}> has the attribute {attr}=, not allowed")
        where = f"attribute {attr} of <{tag}>"
        if attr == "style":
            _check_declarations(_css(value), where)
        elif attr not in _NOT_CSS:
            _check_value(_css(value), where)
        elif _FUNCTION.search(value.lower()):
            raise UnsafeSVGError(f"{where} holds a function call")
    if tag == "style":
        _check_stylesheet(element.text or "")


def check_figure(text: str) -> None:
    """Raise ``UnsafeSVGError`` unless ``text`` is a self-contained, script-free SVG."""
    if len(text.encode("utf-8")) > MAX_FIGURE_BYTES:
        raise UnsafeSVGError(f"larger than {MAX_FIGURE_BYTES} bytes")
    text = _clean(text)
    if re.search(r"<!(DOCTYPE|ENTITY)", text, re.I):
        raise UnsafeSVGError("has a DOCTYPE or entity declaration other than SVG 1.1's")
    if re.search(r"<\?", re.sub(r"^\s*<\?xml\s[^>]*\?>", "", text)):
        raise UnsafeSVGError("has a processing instruction (e.g. xml-stylesheet)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UnsafeSVGError(f"is not well-formed XML: {exc}") from exc
    if _local(root.tag) != "svg":
        raise UnsafeSVGError(f"root element is <{_local(root.tag)}>, not <svg>")
    for element in root.iter():
        _check_element(element)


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
