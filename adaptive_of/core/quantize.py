"""The DAC's rule, shared by the Python twin of the target loop and by controllers run in it."""

from __future__ import annotations

import math


def dac(u: float, dac_max: float, dac_min: float | None = None) -> float:
    """Round to the nearest count and saturate to [dac_min, dac_max] (dac_min None: -dac_max; a NaN gives 0),
    as aof_dac() (codegen/harness/aof_dac.h) in the C target loop and the plant FMU."""
    if u != u:
        return 0.0
    lo = -dac_max if dac_min is None else dac_min
    if math.isinf(u):  # C's floor(inf) is inf, then saturated; Python's math.floor(inf) raises
        return float(dac_max if u > 0 else lo)
    code = math.floor(u + 0.5)
    code = min(code, dac_max)
    code = max(code, lo)
    return float(code)


def beyond(u: float, dac_max: float, dac_min: float | None = None) -> bool:
    """Is an unsaturated command beyond the DAC's range (saturated)? As beyond_dac() in the C target loop."""
    return u > dac_max or u < (-dac_max if dac_min is None else dac_min)
