"""The conventions every figure of the tool is drawn with: units on the axes, thresholds, legends off the data.

One small layer over matplotlib's object API (never pyplot: no global state, the user's backend
untouched). Each axis is labelled ``quantity [unit]``; a threshold (a requirement, a pass
criterion, a certified bound, the actuator's saturation) is a line or a band of its own style that
the legend names with its number and unit; legends stand to the right of their panel, outside the
data, each entry once; a panel whose y range leaves data out says so above it; a note states what
a verdict needs said (estimates without excitation, V in a sampled loop). The artists carry their
role in ``gid`` (``threshold:<kind>``, ``clipped``, ``note``), so that a test can find them.
"""

from __future__ import annotations

import io
import math
import textwrap
from collections.abc import Iterable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

#: How each kind of threshold is drawn: a requirement the user asked for, a pass criterion of a
#: campaign, a bound a certificate proves, the actuator's saturation, a true value to converge to.
THRESHOLDS = {
    "requirement": {"color": "C2", "ls": "-.", "lw": 1.2},
    "pass": {"color": "k", "ls": "--", "lw": 1.2},
    "certified": {"color": "C4", "ls": ":", "lw": 1.4},
    "saturation": {"color": "C3", "ls": "--", "lw": 1.0},
    "truth": {"color": "k", "ls": "--", "lw": 1.0},
}
LEGEND_FONT = 8
#: Width added to a figure per column of panels for the legends and notes to their right (inches).
MARGIN_IN = 2.4
DIVERGED_DRAWN = 1e12  # a diverged run's samples are drawn at most this far from 0


def figure(width: float, height: float, rows: int = 1, cols: int = 1, **kw: object) -> tuple[Figure, np.ndarray]:
    """A Figure with a rows x cols array of axes (always 2-D), laid out so that legends outside fit.

    ``width`` is the data's width; each column gets :data:`MARGIN_IN` more for its legends and notes.
    """
    fig = Figure(figsize=(width + MARGIN_IN * cols, height), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def axis_text(quantity: str, unit: str) -> str:
    """``quantity [unit]``: how every axis is labelled (``1`` for a ratio, ``counts`` for a count)."""
    return f"{quantity} [{unit}]"


def label(ax: Axes, x: tuple[str, str] | None = None, y: tuple[str, str] | None = None) -> None:
    """Label the axes of a panel with (quantity, unit) pairs, and grid it."""
    if x is not None:
        ax.set_xlabel(axis_text(*x))
    if y is not None:
        ax.set_ylabel(axis_text(*y))
    ax.grid(alpha=0.3, which="both")


def finite(v: np.ndarray) -> np.ndarray:
    """Values for drawing: non-finite samples left out, a diverged run's huge ones drawn at +-1e12."""
    return np.clip(np.where(np.isfinite(v), v, np.nan), -DIVERGED_DRAWN, DIVERGED_DRAWN)


def number(value: float, unit: str) -> str:
    """A threshold's number as a legend says it: up to 6 significant digits (32767, not 3.277e+04) and the unit."""
    return f"{value:.6g} {unit}".rstrip()


def threshold(ax: Axes, value: float | Sequence[float], kind: str, text: str, axis: str = "y") -> None:
    """Draw a threshold of ``kind`` (:data:`THRESHOLDS`) at each value, named once in the legend by ``text``.

    ``axis="x"`` draws vertical lines (a time, a value on a histogram's axis). Non-finite values are
    not drawn.
    """
    style = THRESHOLDS[kind]
    values = [value] if isinstance(value, (int, float)) else list(value)
    shown = False
    for v in values:
        if v is None or not math.isfinite(v):
            continue
        draw = ax.axhline if axis == "y" else ax.axvline
        draw(v, **style, label=None if shown else text, gid=f"threshold:{kind}", zorder=3)
        shown = True


def band(ax: Axes, lo: float, hi: float, kind: str, text: str, center: np.ndarray | None = None,
         t: np.ndarray | None = None) -> None:  # fmt: skip
    """A band of ``kind`` from ``lo`` to ``hi`` (about ``center(t)`` when given), its edges drawn, named once."""
    style = THRESHOLDS[kind]
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return
    if center is None:
        ax.axhspan(lo, hi, color=style["color"], alpha=0.10, lw=0, gid=f"threshold:{kind}")
        threshold(ax, [lo, hi], kind, text)
        return
    ax.fill_between(t, center + lo, center + hi, color=style["color"], alpha=0.10, lw=0, gid=f"threshold:{kind}")
    kw = {k: v for k, v in style.items()}
    ax.plot(t, center + hi, **kw, label=text, gid=f"threshold:{kind}")
    ax.plot(t, center + lo, **kw, gid=f"threshold:{kind}")


def legend(ax: Axes, title: str | None = None) -> None:
    """The panel's legend to its right, outside the data, each label once (the first artist of a label)."""
    handles, labels = ax.get_legend_handles_labels()
    seen: dict[str, object] = {}
    for h, lab in zip(handles, labels, strict=True):
        if lab and not lab.startswith("_") and lab not in seen:
            seen[lab] = h
    if not seen:
        return
    ax.legend(list(seen.values()), list(seen), loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
              fontsize=LEGEND_FONT, title=title, title_fontsize=LEGEND_FONT, frameon=False)  # fmt: skip


def note(ax: Axes, text: str, width: int = 34) -> None:
    """A note to the panel's right, under its legend: what the figure's reader must know to read a verdict."""
    wrapped = "\n".join(textwrap.fill(p, width) for p in text.split("\n"))
    ax.text(1.01, 0.0, wrapped, transform=ax.transAxes, ha="left", va="bottom", fontsize=7, color="0.25",
            gid="note")  # fmt: skip


def limits_after_transient(ax: Axes, t: np.ndarray, series: Iterable[np.ndarray], unit: str,
                           keep: Iterable[float] = (), fraction: float = 0.1) -> None:  # fmt: skip
    """The y range from the data after the first ``fraction`` of the run (and the ``keep`` values, thresholds),
    symmetric about 0; when data fall outside it, the panel says it is clipped and how far the data go."""
    series = [finite(np.asarray(v, dtype=float)) for v in series]
    if not series or not len(t):
        return
    late = t >= t[0] + fraction * (t[-1] - t[0])
    values = np.concatenate([np.abs(v[late]) for v in series])
    values = values[np.isfinite(values)]
    kept = [abs(k) for k in keep if k is not None and math.isfinite(k)]
    if not len(values) and not kept:
        return
    top = max([float(np.max(values)) if len(values) else 0.0, *kept]) * 1.2
    top = max(top, 1e-12)
    ax.set_ylim(-top, top)
    peak = max(float(np.nanmax(np.abs(v))) if np.any(np.isfinite(v)) else 0.0 for v in series)
    if peak > top:
        clipped(ax, -top, top, peak, unit)


def clipped(ax: Axes, lo: float, hi: float, peak: float, unit: str) -> None:
    """Say above the panel (never on its data) that its y range [lo, hi] leaves data out, and how far they go."""
    mark = ax.set_title(f"clipped to [{lo:.3g}, {hi:.3g}] {unit}: the data reach {peak:.3g}", loc="right",
                        fontsize=7, color="C3")  # fmt: skip
    mark.set_gid("clipped")


def title(fig: Figure, text: str, caption: str | None = None) -> Figure:
    """The figure's title (what is compared) and, under the panels, its caption (how a number is defined)."""
    fig.suptitle(textwrap.fill(text, 110), fontsize=11)
    if caption:
        fig.supxlabel(textwrap.fill(caption, 150), fontsize=8, color="0.25")
    return fig


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    """The figure as PNG bytes (no creation time or software in the metadata: the same figure, the same bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def histogram(ax: Axes, counts: Sequence[float], edges: Sequence[float], quantity: str, unit: str,
              thresholds: Iterable[tuple[float, str, str]] = (), missing: int = 0) -> None:  # fmt: skip
    """One metric's histogram: counts of runs over its bins, its unit on x, each threshold a vertical line.

    ``thresholds`` holds (value, kind, text); ``missing`` counts the runs without a value (a run that
    never settled has no settling time), said in the panel's title.
    """
    edges = np.asarray(edges, dtype=float)
    if len(edges) > 1 and edges[-1] - edges[0] <= 1e-6 * max(1.0, abs(edges[0])):
        # every run at one value (no sample saturated): one bin of width 1 about it, visible
        counts, edges = [float(np.sum(counts))], np.array([edges[0] - 0.5, edges[0] + 0.5])
    ax.stairs(counts, edges, fill=True, color="C0", alpha=0.8, label="runs")
    for value, kind, text in thresholds:
        threshold(ax, value, kind, text, axis="x")
    label(ax, x=(quantity, unit), y=("runs", "count"))
    ax.xaxis.set_major_locator(MaxNLocator(nbins=5))  # long tick labels (1e4 counts) stay apart
    if missing:
        ax.set_title(f"{missing} runs without a value (never settled)", fontsize=8, loc="left")
    legend(ax)
