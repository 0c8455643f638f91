"""The DAC's rule, shared by the Python twin of the target loop and by controllers run in it."""

from __future__ import annotations

import math


def dac(u: float, dac_max: float) -> float:
    """Round to the nearest count and saturate (a NaN gives 0), as write_dac() in the C target loop."""
    if u != u:
        return 0.0
    code = math.floor(u + 0.5)
    code = min(code, dac_max)
    code = max(code, -dac_max)
    return float(code)
