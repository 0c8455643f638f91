"""A run's errors from its columns, written once: the position error as the loop measures it, the true velocity error.

Columns are those of a run (``t``, ``counts``, ``x1``, ``x2``, ``r1``, ``r2``, with ``_i``
suffixes for several axes, and a reference either for every axis or per axis); ``cpu`` is
encoder counts per unit of x1.
"""

from __future__ import annotations

import numpy as np


def stacked(cols: dict[str, np.ndarray], name: str) -> np.ndarray:
    """The entries of a signal (``x1`` or ``x1_1 .. x1_n``), one row per entry (no row when absent)."""
    if name in cols:
        return np.atleast_2d(np.asarray(cols[name], dtype=float))
    out, i = [], 1
    while f"{name}_{i}" in cols:
        out.append(np.asarray(cols[f"{name}_{i}"], dtype=float))
        i += 1
    return np.vstack(out) if out else np.zeros((0, len(cols["t"])))


def reference(cols: dict[str, np.ndarray], name: str, n: int) -> np.ndarray:
    """The reference ``name`` (``r1``, ``r2``) of each of n axes, a row per axis: one ``r1`` for every axis, or
    ``r1_1 .. r1_n`` (a reference per axis); zeros without a reference (regulation)."""
    rows = stacked(cols, name)
    if rows.shape[0] == 0:
        return np.zeros((n, len(cols["t"])))
    return rows if rows.shape[0] == n else np.broadcast_to(rows[:1], (n, rows.shape[1]))


def positions(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, bool]:
    """Each position as the run knows it, a row per axis, and whether in counts: the encoder's counts in the
    quantised loops (what the controller reads), else the true position in x1's unit."""
    counts = stacked(cols, "counts")
    if counts.shape[0]:
        return counts, True
    return stacked(cols, "x1"), False


def position_error_counts(cols: dict[str, np.ndarray], cpu: float) -> np.ndarray:
    """|position error| per sample in encoder counts, the largest over the axes: what the encoder reads in the
    loops (``counts - floor(r1 * cpu)``), the true error ``(x1 - r1) * cpu`` in the continuous run (r1 = 0
    when regulating)."""
    pos, in_counts = positions(cols)
    ref = reference(cols, "r1", pos.shape[0])
    err = pos - np.floor(ref * cpu) if in_counts else (pos - ref) * cpu
    return np.max(np.abs(err), axis=0)


def true_position_error(cols: dict[str, np.ndarray]) -> np.ndarray:
    """|x1 - r1| per sample in x1's unit (the plant's true position), the largest over the axes."""
    x1 = stacked(cols, "x1")
    return np.max(np.abs(x1 - reference(cols, "r1", x1.shape[0])), axis=0)


def velocity_error(cols: dict[str, np.ndarray]) -> np.ndarray:
    """|x2 - r2| per sample (the true velocity, in x1's unit per second), the largest over the axes."""
    x2 = stacked(cols, "x2")
    return np.max(np.abs(x2 - reference(cols, "r2", x2.shape[0])), axis=0)


def map_positions(cols: dict[str, np.ndarray], cpu: float, relative: bool) -> list[np.ndarray]:
    """Each axis's position as the sampled loop's map has it (the certificate's operating-point convention, in
    counts of the true position): ``x1 * cpu``, less ``r1 * cpu`` when the step tracks r1 in integer counts
    (``relative``: a velocity reference met only through e1)."""
    x1 = stacked(cols, "x1")
    if relative:
        x1 = x1 - reference(cols, "r1", x1.shape[0])
    return list(x1 * cpu)
