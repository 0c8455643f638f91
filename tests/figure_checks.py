"""What every figure of the tool must show a reader, checked on the matplotlib objects.

:func:`problems` lists, one line each: a figure without a title; a panel with data whose y axis
has no ``quantity [unit]`` label, or a column whose bottom panel has no x label with its unit; a
unit that says nothing (``plant unit``); a legend entry twice in one legend, or two panels of one
figure with the same label and the same legend; a legend not to the right of its panel (on the
data); a panel whose y range leaves data out without saying so. :func:`overlaps` renders the
figure and lists legends and notes that cover any panel's data area. :func:`threshold_kinds`
gives the kinds of thresholds drawn (``saturation``, ``requirement``, ``pass``, ``certified``,
``truth``), by the ``gid`` the plotting layer gives them.
"""

from __future__ import annotations

import re

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

UNIT_LABEL = re.compile(r"^.*\S \[[^\[\]]+\]$")
MEANINGLESS_UNITS = ("plant unit", "[-]", "[]")


def _has_data(ax: Axes) -> bool:
    lines = [ln for ln in ax.get_lines() if not str(ln.get_gid() or "").startswith("threshold:")]
    return bool(lines or ax.patches or ax.collections or ax.images)


def _title(fig: Figure) -> str:
    sup = fig._suptitle.get_text() if fig._suptitle is not None else ""  # noqa: SLF001 - matplotlib has no getter
    return sup


def threshold_kinds(fig: Figure) -> set[str]:
    """The kinds of the thresholds drawn in the figure (the ``gid`` ``threshold:<kind>`` of their artists)."""
    kinds = set()
    for ax in fig.axes:
        for artist in [*ax.get_lines(), *ax.collections, *ax.patches]:
            gid = str(artist.get_gid() or "")
            if gid.startswith("threshold:"):
                kinds.add(gid.split(":", 1)[1])
    return kinds


def legend_texts(ax: Axes) -> list[str]:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg is not None else []


def _clipped_data(ax: Axes) -> bool:
    """Do the panel's data lines go beyond its y range?"""
    lo, hi = ax.get_ylim()
    lo, hi = min(lo, hi), max(lo, hi)
    span = hi - lo
    for ln in ax.get_lines():
        if str(ln.get_gid() or "").startswith("threshold:"):
            continue
        y = np.asarray(ln.get_ydata(), dtype=float)
        y = y[np.isfinite(y)]
        if len(y) and (np.max(y) > hi + 1e-9 * span or np.min(y) < lo - 1e-9 * span):
            return True
    return False


def problems(fig: Figure) -> list[str]:
    """Everything a reader would miss in ``fig`` (empty: none), one line each."""
    out = []
    if not _title(fig).strip():
        out.append("no title")
    axes = [ax for ax in fig.axes if ax.get_visible()]
    bottoms: dict[int, Axes] = {}
    for ax in axes:
        spec = ax.get_subplotspec()
        if spec is None:
            continue
        col, row = spec.colspan.start, spec.rowspan.stop
        if col not in bottoms or row > bottoms[col].get_subplotspec().rowspan.stop:
            bottoms[col] = ax
    for i, ax in enumerate(axes):
        where = f"panel {i + 1} ({ax.get_ylabel() or 'unlabelled'})"
        if not _has_data(ax):
            continue
        if not UNIT_LABEL.match(ax.get_ylabel()):
            out.append(f"{where}: y axis without 'quantity [unit]': {ax.get_ylabel()!r}")
        for text in (ax.get_ylabel(), ax.get_xlabel(), *legend_texts(ax)):
            if any(m in text for m in MEANINGLESS_UNITS):
                out.append(f"{where}: a unit that says nothing in {text!r}")
        texts = legend_texts(ax)
        if len(set(texts)) != len(texts):
            out.append(f"{where}: legend entries twice: {texts}")
        leg = ax.get_legend()
        if leg is not None:
            anchor = leg.get_bbox_to_anchor()
            if anchor.x0 < ax.bbox.x1 - 1e-6 or leg._loc not in (2,):  # noqa: SLF001 - "upper left" of the anchor
                out.append(f"{where}: legend on the data (not to the right of the panel)")
        marks = [*ax.texts, ax.title, ax._left_title, ax._right_title]  # noqa: SLF001 - the three title slots
        if _clipped_data(ax) and not any(t.get_gid() == "clipped" for t in marks):
            out.append(f"{where}: data beyond the y range and no 'clipped' mark")
    for col, ax in bottoms.items():
        if _has_data(ax) and not UNIT_LABEL.match(ax.get_xlabel()):
            out.append(f"column {col + 1}: bottom x axis without 'quantity [unit]': {ax.get_xlabel()!r}")
    seen: dict[tuple[str, str, tuple[str, ...]], int] = {}
    for i, ax in enumerate(axes):
        key = (ax.get_ylabel(), ax.get_xlabel(), tuple(legend_texts(ax)))
        if _has_data(ax) and key in seen and key[2]:
            out.append(f"panels {seen[key] + 1} and {i + 1} carry the same label and legend: {key}")
        seen.setdefault(key, i)
    return out


def overlaps(fig: Figure) -> list[str]:
    """Legends and notes that cover a panel's data area, once the figure is drawn (laid out)."""
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    boxes = [ax.bbox for ax in fig.axes if ax.get_visible()]
    out = []
    for ax in fig.axes:
        covers = [("legend", ax.get_legend())] if ax.get_legend() is not None else []
        covers += [("note", t) for t in ax.texts if t.get_gid() == "note"]
        for what, artist in covers:
            box = artist.get_window_extent(renderer)
            for j, other in enumerate(boxes):
                if box.overlaps(other) and box.intersection(box, other).width > 1 and box.intersection(
                        box, other).height > 1:  # fmt: skip
                    out.append(f"{what} of panel {ax.get_ylabel()!r} covers panel {j + 1}")
    return out
