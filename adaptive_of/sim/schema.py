"""The loop's data schema, typed once: its full-rate statistics and the names of its columns.

The C target loop, its Python twin and the continuous integration all report a run in these
terms; the C loop prints the statistics as one ``stats:`` line on stderr (``--stats``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, replace

from ..core import AdaptiveOfError, Result

_STATS = re.compile(
    r"stats: samples (\d+), every (\d+), saturated (\d+), max \|u\| (\S+), diverged (\d), diverged_at (\S+?)[,\n]"
)
_AFTER = re.compile(r"max \|x2 - r2\| after (\S+) s (\S+?),")


@dataclass(frozen=True)
class LoopStats:
    """Full-rate figures of a run, whatever the decimation of its rows.

    ``peak_abs_u`` (the largest unsaturated command) and ``saturated`` (samples beyond the DAC's
    full scale) are None where the run does not count them (the continuous loop: its summary
    takes them from the rows). ``stats_after_s`` and ``max_abs_e2_after`` are the C loop's
    ``--stats-after S``: the largest |x2 - r2| from S seconds on.
    """

    samples: int
    every: int = 1
    saturated: int | None = None
    peak_abs_u: float | None = None
    diverged: bool = False
    diverged_at: float | None = None
    stats_after_s: float | None = None
    max_abs_e2_after: float | None = None
    why: str | None = None  # why the run stopped early, when not a state beyond 1e12 (the integrator, a budget)

    @classmethod
    def from_c(cls, stderr: str) -> LoopStats:
        """The statistics line a C loop run with ``--stats`` prints on stderr.

        Raises
        ------
        AdaptiveOfError
            When the line is missing (the loop failed before its end).
        """
        m = _STATS.search(stderr)
        if m is None:
            raise AdaptiveOfError(f"the C loop printed no statistics: {stderr.strip()[:200]}")
        after = _AFTER.search(stderr)
        return cls(
            samples=int(m.group(1)),
            every=int(m.group(2)),
            saturated=int(m.group(3)),
            peak_abs_u=float(m.group(4)),
            diverged=m.group(5) == "1",
            diverged_at=float(m.group(6)) if m.group(5) == "1" else None,
            stats_after_s=float(after.group(1)) if after else None,
            max_abs_e2_after=float(after.group(2)) if after else None,
        )

    def scaled(self, u_per_code: float) -> LoopStats:
        """The same figures with the peak command in the plant's unit (the loop counts DAC codes)."""
        peak = None if self.peak_abs_u is None else self.peak_abs_u * u_per_code
        return replace(self, peak_abs_u=peak)


def column(element: str) -> str:
    """The column of a symbol element: ``x1[2]`` -> ``x1_2``."""
    return element.replace("[", "_").replace("]", "")


def state_column(state: str) -> str:
    """The loop's column of a controller state (``xc_z``, ``xc_theta_hat_1``)."""
    return f"xc_{column(state)}"


def indexed(base: str, i: int, n: int) -> str:
    """The column of entry i of a signal with n entries: ``u`` for one, ``u_1 .. u_n`` for several."""
    return base if n == 1 else f"{base}_{i + 1}"


@dataclass(frozen=True)
class CertificateCheck(Result):
    """What a quantised run is checked against (``Trajectory.certificate``): a certificate's bounds and operating point.

    ``bounds`` holds ``position_counts``, ``velocity`` and ``command``: the ultimate bounds on the deviations from
    the operating point (``pos_operating`` in counts of each axis, as :func:`adaptive_of.core.map_positions` maps
    the position, ``x2_operating``, ``u_operating``); a certificate that did not pass (``certified`` False, with
    its ``reason``) bounds nothing a run could break. ``Certificate.check()`` makes one.

    Examples
    --------
    >>> from adaptive_of.sim import CertificateCheck
    >>> c = CertificateCheck({"position_counts": 2.3, "velocity": 1e-3, "command": 0.1}, (1000.0,), (0.0,), (0.0,))
    >>> c.certified, c.as_dict()["pos_operating"]
    (True, [1000.0])
    """

    bounds: Mapping[str, float | None]
    pos_operating: tuple[float, ...]
    x2_operating: tuple[float, ...]
    u_operating: tuple[float, ...]
    pos_relative_to_r1: bool = False
    certified: bool = True
    reason: str = ""
