"""One simulated run as data: named columns on a time grid, its truth, units and full-rate statistics."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..spec import Spec
from .requirements import Measures
from .schema import CertificateCheck, LoopStats

if TYPE_CHECKING:  # annotations only: the summary and the figures import this module
    from matplotlib.figure import Figure

    from .summary import RunSummary


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One simulated run: named columns (numpy arrays) sampled on ``t``, and what they are measured against.

    ``t["x1"]`` is a column; :meth:`to_csv`, :meth:`summary` and :meth:`plot` give the files a
    run writes. ``stats`` holds full-rate figures of the quantised loop (peak command,
    saturated samples, divergence) where rows were decimated (``every`` > 1), ``every_sample``
    what every sample gave the requirements.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> t = aof.simulate("pendulum", mode="discrete", t_end=1.0)
    >>> t.mode, float(t["t"][-1]), float(t["x1"][0])
    ('discrete', 1.0, 0.3)
    """

    design: str
    mode: str
    columns: dict[str, np.ndarray]
    truth: dict[str, float]
    u_max: float | None
    tracking: bool
    units: tuple[str, str, str]  # position, velocity, control
    spec: Spec | None = None
    stats: LoopStats | None = None
    every: int = 1
    unproven: bool = False
    counts_per_unit: float = 1.0
    labels: dict[str, str] = field(default_factory=dict)  # est_1 -> what it estimates (c/b)
    monitors: tuple[str, ...] = ()  # columns of the design's error signals (Ch. 3's W estimate error)
    excitation: dict[str, float | None] = field(default_factory=dict)  # see adaptive_of.sim.runs.excitation
    certificate: CertificateCheck | None = None  # certify's bounds and operating point, to check the run against
    every_sample: Measures | None = None  # what every sample gave the requirements (sim.requirements.SampleMonitor)
    u_min: float | None = None  # the actuator's lower end (None with u_max: -u_max, a symmetric actuator)

    @property
    def u_range(self) -> tuple[float, float] | None:
        """(lowest, highest) command the actuator applies, in u's unit; None without a [target]."""
        if self.u_max is None:
            return None
        return (-self.u_max if self.u_min is None else self.u_min), self.u_max

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def to_csv(self) -> str:
        """trajectory.csv: a header row, then one row per (kept) sample."""
        return to_csv(self)

    def series(self, name: str) -> list[np.ndarray]:
        """The column ``name`` of a scalar signal, or ``name_1 .. name_n`` of a vector one, as a list."""
        if name in self.columns:
            return [self.columns[name]]
        out, i = [], 1
        while f"{name}_{i}" in self.columns:
            out.append(self.columns[f"{name}_{i}"])
            i += 1
        return out

    def reference(self, name: str, i: int) -> np.ndarray | None:
        """The reference column (``r1`` or ``r2``) of axis i (0-based): ``r1`` for one axis, ``r1_<i+1>`` for
        several; None without a reference."""
        refs = self.series(name)
        if not refs:
            return None
        return refs[i] if len(refs) > 1 else refs[0]

    def errors(self) -> dict[str, np.ndarray]:
        """The tracking errors (e1 = x1 - r1, e2 = x2 - r2; e1_i and e2_i per axis), or the states for
        stabilization."""
        c = self.columns
        if self.tracking:
            out = {}
            for name, ref in (("x1", "r1"), ("x2", "r2")):
                xs = self.series(name)
                for i, x in enumerate(xs):
                    out[f"e{name[1]}" if len(xs) == 1 else f"e{name[1]}_{i + 1}"] = x - self.reference(ref, i)
            return out
        out = {}
        for name in ("x1", "x2"):
            for i, v in enumerate(self.series(name)):
                out[name if name in c else f"{name}_{i + 1}"] = v
        return out

    def summary(self) -> RunSummary:
        """summary.json of the run (peaks, settling, estimates, claims)."""
        from .summary import summarize

        return summarize(self)

    def plot(self) -> dict[str, Figure]:
        """The run's figures, by file name (matplotlib Figures, no pyplot state)."""
        from .figures import figures

        return figures(self)

    def _repr_markdown_(self) -> str:
        return self.summary()._repr_markdown_()


def to_csv(traj: Trajectory) -> str:
    """trajectory.csv: a header row, then one row per sample."""
    names = list(traj.columns)
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    data = np.column_stack([traj.columns[n] for n in names])
    for k in range(0, len(data), 4096):  # in blocks: the text of a long run is built once, not twice
        np.savetxt(buf, data[k : k + 4096], fmt="%.17g", delimiter=",")
    return buf.getvalue()
