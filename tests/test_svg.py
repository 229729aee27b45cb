"""The SVG allow-list of ``reports.svg.check_figure``: plots pass, no escape smuggles a URL."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from reports.svg import UnsafeSVGError, check_figure

HEAD = '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink">'


def _svg(body: str) -> str:
    return f"{HEAD}{body}</svg>"


def _matplotlib_figures() -> list[str]:
    """A kitchen-sink figure (lines, markers, legend, maths, image, hatches, Gouraud shading,
    contours, colour bar, annotations), in each of matplotlib's SVG text and image modes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    fig, axs = plt.subplots(2, 3)
    x = np.linspace(0, 1, 30)
    axs[0, 0].plot(x, x**2, "o--", label="a")
    axs[0, 0].legend()
    axs[0, 0].set_title(r"t $\alpha$")
    axs[0, 1].imshow(rng.random((6, 6)))
    axs[0, 1].bar([1, 2], [3, 4], hatch="//", alpha=0.5)
    pts = rng.random((3, 10))
    axs[0, 2].tripcolor(pts[0], pts[1], pts[2], shading="gouraud")
    axs[1, 0].fill_between(x, x, x**2, alpha=0.3)
    axs[1, 0].scatter(x, x, c=x, marker="s")
    axs[1, 1].contourf(rng.random((5, 5)))
    axs[1, 1].annotate("note", (0.5, 0.5), xytext=(0.2, 0.8), arrowprops={"arrowstyle": "->"})
    mesh = axs[1, 2].pcolormesh(rng.random((4, 4)))
    axs[1, 2].text(0.1, 0.1, "txt", bbox={"boxstyle": "round"})
    fig.colorbar(mesh)
    out = []
    for rc in ({}, {"svg.fonttype": "none"}, {"svg.image_inline": True}):
        buffer = io.StringIO()
        with matplotlib.rc_context(rc):
            fig.savefig(buffer, format="svg", metadata={"Date": None})
        out.append(buffer.getvalue())
    plt.close(fig)
    return out


def test_every_kind_of_matplotlib_figure_passes():
    for text in _matplotlib_figures():
        check_figure(text)


def test_the_tasks_own_figures_pass():
    import simulators
    from pac_certify.figures import figure_svg

    task = simulators.make("drone")
    env = task.sample_real(np.random.default_rng(0))
    figures = task.illustrate(np.asarray(task.initial_params()), env)
    assert figures
    for _, _, figure in figures:
        check_figure(figure_svg(figure).decode())


def test_our_report_plots_pass():
    import report_certificates as rc

    from reports import plots

    data = rc.cached("comparisons").to_dict()
    for name in ("posterior_weights", "per_policy", "bound_vs_n", "sweep"):
        check_figure(getattr(plots, name)(data))


SMUGGLED = {
    # the three, then more of each kind
    "escaped url": '<rect style="fill:u\\72l(https://evil.example/x)"/>',
    "escaped import": '<style>@\\69mport "https://evil.example/a.css";</style>',
    "image-set": "<rect style=\"fill:image-set('https://evil.example/a.png' 1x)\"/>",
    "hex escape with space": '<rect style="fill:\\75 rl(https://evil.example/x)"/>',
    "full escape": '<rect style="fill:\\000075\\000072\\00006c(https://evil.example/x)"/>',
    "escaped paren": '<rect style="fill:url\\28https://evil.example/x)"/>',
    "comment inside url": '<rect style="fill:u/**/rl(https://evil.example/x)"/>',
    "comment splits keyword": '<rect style="fill:url(/**/https://evil.example/x)"/>',
    "quoted url": "<rect style=\"fill:url('https://evil.example/x')\"/>",
    "spaced url": '<rect style="fill:url ( https://evil.example/x )"/>',
    "upper case": '<rect style="FILL:URL(https://evil.example/x)"/>',
    "second url after a local one": '<rect style="fill:url(#a) , url(https://evil.example/x)"/>',
    "comment hidden in a string": (
        "<rect style=\"font-family:'a/*'; fill:url(https://evil.example/x); /*'\"/>"
    ),
    "presentation attribute": '<rect fill="url(https://evil.example/x)"/>',
    "entity in attribute": '<rect fill="&#x75;rl(https://evil.example/x)"/>',
    "expression": '<rect style="fill:expression(alert(1))"/>',
    "escaped expression": '<rect style="fill:e\\78pression(alert(1))"/>',
    "unknown property": '<rect style="behavior:url(#a)"/>',
    "binding": '<rect style="-moz-binding:url(#a)"/>',
    "at-rule in a stylesheet": "<style>@font-face{src:url(#a)}</style>",
    "escaped at": '<style>\\40 import "x";</style>',
    "selector trick": "<style>a[href^='https']{fill:red}</style>",
    "text outside a rule": "<style>rect{fill:red} junk</style>",
    "stylesheet url": "<style>rect{fill:url(https://evil.example/x)}</style>",
    "javascript href": '<a xlink:href="javascript:alert(1)"><rect/></a>',
    "javascript href on use": '<use href="javascript:alert(1)"/>',
    "external xlink:href": '<use xlink:href="https://evil.example/s.svg#x"/>',
    "external image": '<image xlink:href="https://evil.example/a.png"/>',
    "svg data image": '<image href="data:image/svg+xml;base64,PHN2Zz4="/>',
    "foreignObject": "<foreignObject><div>x</div></foreignObject>",
    "script": "<script>alert(1)</script>",
    "xhtml script": '<h:script xmlns:h="http://www.w3.org/1999/xhtml">alert(1)</h:script>',
    "animation": '<set attributeName="fill" to="url(https://evil.example/x)"/>',
    "event handler": '<rect onload="alert(1)"/>',
    "upper-case handler": '<rect ONCLICK="alert(1)"/>',
    "unknown attribute": '<rect formaction="https://evil.example/"/>',
    "namespaced attribute": '<rect xmlns:e="urn:e" e:href="https://evil.example/"/>',
    "feImage": '<filter><feImage href="https://evil.example/a.png"/></filter>',
    "transform function": '<rect transform="url(https://evil.example/x)"/>',
}


@pytest.mark.parametrize("body", SMUGGLED.values(), ids=SMUGGLED.keys())
def test_no_escape_or_element_smuggles_code_or_a_url(body):
    with pytest.raises(UnsafeSVGError):
        check_figure(_svg(body))


@pytest.mark.parametrize(
    "text",
    [
        '<!DOCTYPE svg [<!ENTITY e "url(https://evil.example/x)">]>' + _svg('<rect fill="&e;"/>'),
        '<?xml-stylesheet href="https://evil.example/a.css"?>' + _svg("<rect/>"),
        '<svg><rect fill="red"/></svg>',  # not in the SVG namespace
        '<html xmlns="http://www.w3.org/2000/svg"/>',
        _svg("<rect") + "<",
    ],
    ids=["entity", "xml-stylesheet", "no namespace", "root", "malformed"],
)
def test_documents_that_are_not_plain_svg_are_refused(text):
    with pytest.raises(UnsafeSVGError):
        check_figure(text)


@pytest.mark.parametrize(
    "body",
    [
        '<rect style="fill:url(#grad-1);stroke:rgb(1, 2, 3);stroke-width:0.8"/>',
        "<rect style=\"fill:url('#a')\"/>",
        '<g transform="translate(1 2) rotate(-90) scale(2) matrix(1 0 0 1 0 0)"/>',
        "<style>*{stroke-linejoin: round; stroke-linecap: butt} .a, #b path{fill:none}</style>",
        "<text style=\"font: 10px 'DejaVu Sans'; text-anchor: middle\">a (b) @ c</text>",
        '<use xlink:href="#glyph-0"/>',
        '<image href="data:image/png;base64,iVBORw0KGgo="/>',
        '<rect style="fill:#1f77b4 /* a comment */"/>',
    ],
)
def test_what_a_plot_needs_is_allowed(body):
    check_figure(_svg(body))


ADVERSARIAL = {
    "a long name": '<rect style="fill:' + "a" * 200_000 + '"/>',
    "a long attribute": '<rect fill="' + "a" * 200_000 + '"/>',
    "a stylesheet without braces": "<style>" + "a" * 200_000 + "</style>",
    "many rules": "<style>" + "rect{fill:red}" * 20_000 + "</style>",
    "many urls": '<rect style="fill:url(#a)' + " url(#a)" * 30_000 + '"/>',
    "many escapes": '<rect style="fill:' + "\\61" * 60_000 + '"/>',
    "many strings": '<rect style="fill:' + "'a" * 100_000 + '"/>',
}


@pytest.mark.parametrize("body", ADVERSARIAL.values(), ids=ADVERSARIAL.keys())
def test_the_check_takes_linear_time(body):
    from test_fuzz_loaders import time_limit

    # linear: well under a second; a quadratic scan took minutes
    with time_limit(10.0), contextlib.suppress(UnsafeSVGError):
        check_figure(_svg(body))
