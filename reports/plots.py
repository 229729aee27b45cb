"""The certificate's plots, drawn with matplotlib into deterministic SVG.

Each function takes the certificate dict (``Certificate.to_dict()``) and returns a standalone SVG
document. No pyplot and no global backend switch: figures are ``matplotlib.figure.Figure``
objects saved by the SVG backend, inside a style context that starts from matplotlib's defaults
(so a user's matplotlibrc cannot change the output) with a fixed ``svg.hashsalt`` and no date in
the metadata. Same certificate and matplotlib version → byte-identical SVG. Text is drawn as
glyph paths (``svg.fonttype = "path"``), so the SVG needs no font, and labels are never parsed as
mathtext (a policy named ``$x$`` is shown as typed).
"""

from __future__ import annotations

import io
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import matplotlib as mpl
import matplotlib.style
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from .context import sort_key

__all__ = ["FUNCTIONS", "bound_vs_n", "per_policy", "posterior_weights", "sweep"]

MAX_BARS = 40  # posterior weights: every policy up to this many, else the heaviest ones
MAX_POINTS = 60  # per-policy costs: error bars up to this many policies, else a band
NAME_LENGTH = 18

_RC = {
    "svg.hashsalt": "pac-certify",
    "svg.fonttype": "path",
    "font.size": 9.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": 100.0,
    "savefig.bbox": None,
}
_BLUE, _ORANGE, _GREY, _RED, _GREEN = "#1f5fa8", "#d9731a", "#7a7a7a", "#b3261e", "#2e7d32"


@contextmanager
def _style(salt: str) -> Iterator[None]:
    with mpl.style.context("default"), mpl.rc_context({**_RC, "svg.hashsalt": salt}):
        yield


def _svg(fig: Figure) -> str:
    buffer = io.StringIO()
    fig.savefig(buffer, format="svg", metadata={"Date": None})
    return buffer.getvalue()


def _short(name: str) -> str:
    name = " ".join(str(name).split())
    return name if len(name) <= NAME_LENGTH else name[: NAME_LENGTH - 1] + "…"


def _labels(ax: Any, axis: str, positions: Sequence[float], labels: Sequence[str]) -> None:
    """Tick labels shown verbatim (no mathtext), rotated when there are many."""
    rotate = 90 if len(labels) > 8 else 0
    if axis == "x":
        ax.set_xticks(list(positions))
        ax.set_xticklabels(list(labels), rotation=rotate, parse_math=False)
    else:
        ax.set_yticks(list(positions))
        ax.set_yticklabels(list(labels), parse_math=False)


def _legend(fig: Figure, columns: int = 4) -> None:
    """One legend above the axes, outside the data."""
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncol=columns, frameon=False, fontsize=8)


def posterior_weights(data: Mapping[str, Any]) -> str:
    """Bars of the posterior q over the policies, with the prior q0 as markers."""
    q = np.asarray(data["q"], dtype=float)
    prior = np.asarray(data["prior"], dtype=float)
    names = list(data["policy_names"])
    m = q.size
    if m <= MAX_BARS:
        order = np.arange(m)
        subtitle = f"all {m} policies"
    else:
        order = np.argsort(-q, kind="stable")[:MAX_BARS]
        subtitle = f"the {MAX_BARS} heaviest of {m} policies, by weight"
    with _style("pac-certify-posterior-weights"):
        fig = Figure(figsize=(7.0, 3.0), layout="constrained")
        ax = fig.add_subplot()
        x = np.arange(order.size)
        ax.bar(x, q[order], color=_BLUE, label="posterior q", zorder=2)
        if prior.size == m:
            ax.plot(x, prior[order], "_", color=_ORANGE, markersize=12, mew=2, label="prior q0")
        _labels(ax, "x", x, [_short(names[i]) for i in order])
        ax.set_ylabel("weight", parse_math=False)
        ax.set_xlabel(f"policy ({subtitle})", parse_math=False)
        ax.set_ylim(0.0, max(float(q.max()), float(prior.max()) if prior.size else 0.0) * 1.1)
        _legend(fig)
        return _svg(fig)


def per_policy(data: Mapping[str, Any]) -> str:
    """Each policy's empirical cost with its own interval; the certified B and Ĉ as lines."""
    info = data["per_policy"]
    emp = np.asarray(info["emp_cost"], dtype=float)
    lower = np.asarray(info["lower"], dtype=float)
    upper = np.asarray(info["upper"], dtype=float)
    names = list(data["policy_names"])
    with _style("pac-certify-per-policy"):
        fig = Figure(figsize=(7.0, 3.2), layout="constrained")
        ax = fig.add_subplot()
        if emp.size <= MAX_POINTS:
            x = np.arange(emp.size)
            ax.errorbar(
                x, emp, yerr=[emp - lower, upper - emp], fmt="o", color=_BLUE, ms=4,
                capsize=2, lw=1, label=f"empirical cost, {info['method'].split(' (')[0]} interval",
            )  # fmt: skip
            _labels(ax, "x", x, [_short(n) for n in names])
            ax.set_xlabel("policy", parse_math=False)
        else:
            order = np.argsort(emp, kind="stable")
            x = np.arange(emp.size)
            ax.fill_between(x, lower[order], upper[order], color=_BLUE, alpha=0.25, lw=0)
            ax.plot(x, emp[order], color=_BLUE, lw=1, label="empirical cost and its interval")
            ax.set_xlabel(f"policies sorted by empirical cost ({emp.size})", parse_math=False)
        bound = data["bound"]
        if bound is not None and bound <= 1.0:
            ax.axhline(bound, color=_RED, lw=1.2, label="certified bound B")
        if data["emp_cost"] is not None:
            ax.axhline(data["emp_cost"], color=_GREY, lw=1, ls="--", label="posterior Ĉ")
        ax.set_ylim(0.0, 1.0)
        ax.set_ylabel("cost", parse_math=False)
        _legend(fig)
        return _svg(fig)


def bound_vs_n(data: Mapping[str, Any]) -> str:
    """The optimised bound on the first N′ environments, for the recorded N′ (log scale)."""
    rows = list(data["bound_vs_n"])
    n = np.asarray([r["n_envs"] for r in rows], dtype=float)
    bound = np.asarray([np.nan if r["bound"] is None else r["bound"] for r in rows])
    with _style("pac-certify-bound-vs-n"):
        fig = Figure(figsize=(7.0, 3.0), layout="constrained")
        ax = fig.add_subplot()
        ax.plot(n, bound, "o-", color=_RED, ms=4, label="PAC-Bayes-kl bound on the first N′")
        if all(r.get("emp_cost") is not None for r in rows):
            emp = [r["emp_cost"] for r in rows]
            ax.plot(n, emp, "s--", color=_GREY, ms=3, lw=1, label="empirical cost Ĉ")
        validation = data.get("validation")
        if validation:
            ax.axhline(validation["emp_cost"], color=_GREEN, lw=1, ls=":", label="held-out cost")
        ax.set_xscale("log")
        ax.xaxis.set_minor_locator(NullLocator())
        _labels(ax, "x", n, [str(int(v)) for v in n])
        ax.set_xlabel("number of real environments N′", parse_math=False)
        ax.set_ylabel("cost", parse_math=False)
        ax.set_ylim(0.0, min(1.0, float(np.nanmax(bound)) * 1.15 + 0.02))
        _legend(fig)
        return _svg(fig)


def sweep(data: Mapping[str, Any]) -> str:
    """The paper's comparison figure: bound vs the generator parameter, one line per N,
    the data-splitting baseline dotted in the same colour."""
    info = data["comparisons"]["sweep"]
    rows = [
        dict(r, value=r["value"] if r["value"] is not None else _generator_text(r))
        for r in info["rows"]
    ]
    sizes = sorted({int(r["n_envs"]) for r in rows})
    if len({r["value"] for r in rows}) == 1:
        return _sweep_over_n(rows, str(info["parameter"] or "generator"))
    colours = mpl.color_sequences["tab10"]
    with _style("pac-certify-sweep"):
        fig = Figure(figsize=(7.0, 3.6), layout="constrained")
        ax = fig.add_subplot()
        values = sorted({r["value"] for r in rows}, key=sort_key)
        position = {v: i for i, v in enumerate(values)}
        numeric = all(isinstance(v, (int, float)) for v in values)
        for k, size in enumerate(sizes):
            own = sorted(
                (r for r in rows if int(r["n_envs"]) == size), key=lambda r: sort_key(r["value"])
            )
            x = [r["value"] if numeric else position[r["value"]] for r in own]
            colour = colours[k % len(colours)]
            y = [np.nan if r["bound"] is None else r["bound"] for r in own]
            ax.plot(x, y, "o-", color=colour, ms=4, label=f"N = {size}")
            base = [r.get("baseline_bound") for r in own]
            if any(b is not None for b in base):
                yb = [np.nan if b is None else b for b in base]
                ax.plot(x, yb, "o:", color=colour, ms=3, mfc="white", label=f"N = {size}, baseline")
        if not numeric:
            _labels(ax, "x", range(len(values)), [_short(str(v)) for v in values])
        elif len(values) <= 12:
            _labels(ax, "x", values, [f"{v:g}" for v in values])
        ax.set_xlabel(str(info["parameter"] or "generator setting"), parse_math=False)
        ax.set_ylabel("bound on the expected cost", parse_math=False)
        _legend(fig)
        return _svg(fig)


def _sweep_over_n(rows: list[dict[str, Any]], parameter: str) -> str:
    """One generator setting only: the bound against N, ours solid, the baseline dotted."""
    rows = sorted(rows, key=lambda r: int(r["n_envs"]))
    n = [int(r["n_envs"]) for r in rows]
    with _style("pac-certify-sweep"):
        fig = Figure(figsize=(7.0, 3.2), layout="constrained")
        ax = fig.add_subplot()
        ax.plot(n, [np.nan if r["bound"] is None else r["bound"] for r in rows], "o-",
                color=_RED, ms=4, label="bound (generative-model prior)")  # fmt: skip
        base = [r.get("baseline_bound") for r in rows]
        if any(b is not None for b in base):
            ax.plot(n, [np.nan if b is None else b for b in base], "o:", color=_RED, ms=3,
                    mfc="white", label="bound (data-splitting baseline)")  # fmt: skip
        held = [r.get("held_out_cost") for r in rows]
        if any(h is not None for h in held):
            ax.plot(n, [np.nan if h is None else h for h in held], "s--", color=_GREEN, ms=3,
                    lw=1, label="held-out cost")  # fmt: skip
        ax.set_xscale("log")
        ax.xaxis.set_minor_locator(NullLocator())
        _labels(ax, "x", n, [str(v) for v in n])
        ax.set_xlabel(f"number of real environments N ({parameter} = {rows[0]['value']})",
                      parse_math=False)  # fmt: skip
        ax.set_ylabel("cost", parse_math=False)
        _legend(fig)
        return _svg(fig)


def _generator_text(row: Mapping[str, Any]) -> str:
    generator = row.get("generator")
    if isinstance(generator, Mapping):
        return ", ".join(f"{k}={v}" for k, v in generator.items()) or "default"
    return "—"


FUNCTIONS: dict[str, Callable[[Mapping[str, Any]], str]] = {
    "posterior-weights": posterior_weights,
    "per-policy": per_policy,
    "bound-vs-n": bound_vs_n,
    "sweep": sweep,
}
