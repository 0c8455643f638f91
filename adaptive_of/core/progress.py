"""Progress of a long stage on stderr: a bar on a terminal, else one line when the stage ends."""

from __future__ import annotations

import sys
import time


class Progress:
    """Progress of a stage on stderr: a bar on a terminal, else one line when the stage ends.

    Shown only for stages expected to take more than about two seconds.
    """

    def __init__(self, label: str, total: float, expected_seconds: float, unit: str = "s"):
        self.label, self.total, self.unit = label, total, unit
        self.show = expected_seconds > 2.0
        self.last = -1
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def update(self, done: float) -> None:
        if not self.show:
            return
        pct = int(100 * done / self.total) if self.total else 100
        if not self.tty:
            if pct >= 100 and self.last < 100:
                took = time.perf_counter() - self.t0
                print(f"{self.label}: {self.total:g} {self.unit} done in {took:.1f} s", file=sys.stderr, flush=True)
            self.last = pct
            return
        if pct // 2 == self.last // 2 and pct != 100:
            return
        self.last = pct
        bar = "#" * (pct // 4) + "." * (25 - pct // 4)
        end = "\r" if pct < 100 else "\n"
        print(f"{self.label} [{bar}] {pct:3d}% ({done:.4g}/{self.total:g} {self.unit})", end=end, file=sys.stderr,
              flush=True)  # fmt: skip
