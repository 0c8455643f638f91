"""The integer kernels of a fixed-point step: what each computes, bit for bit, and its rounding error.

Every kernel is written once here, with Python's integer operators only (``*``, ``+``, ``>>``,
``&``), so that it runs alike on Python ints and on NumPy ``int64`` arrays: the twin evaluates a
step on one input or on 1e5 at once with the same code. The generated C performs the same
operations (``templates/fixed/kernels.c.tmpl``): the twin and the C agree to the last bit as long
as no value leaves its proven range, which the plan checks and Eva proves.

Conventions. A value ``v`` held in a Q format of ``frac`` fraction bits is the integer
``raw = v * 2^frac``. A kernel's *error* is ``exact - result`` in units of the result's last
place (the exact value being the real-number result of the operation on the same raw inputs);
:data:`ERRORS` gives each kernel's interval. Right shifts of negative values are arithmetic
(C99 leaves them implementation-defined; GCC and every Cortex-M compiler sign-extend, and the
generated C checks it at compile time).
"""

from __future__ import annotations

from typing import Any

#: (lower, upper) of ``exact - result`` in units of the result's last place, per kernel.
ERRORS: dict[str, tuple[float, float]] = {
    "exact": (0.0, 0.0),
    # (x + 2^(s-1)) >> s: round half up
    "round": (-0.5, 0.5),
    # x >> s: floor (where adding the rounding constant could overflow)
    "floor": (0.0, 1.0),
    # mulhi32: a*b/2^32 from three 16 x 16 products (the low one dropped)
    "mulhi32": (-1.25, 1.75),
    # sqhi32: a*a/2^32 from two products
    "sqhi32": (-27307 / 32768, 1.0 + 5461 / 32768),
}


def rshift(x: Any, s: int) -> Any:
    """``round(x / 2^s)``, half up, for ``s >= 1``; ``x * 2^-s`` (exact) for ``s <= 0``."""
    if s <= 0:
        return x * (1 << -s)
    return (x + (1 << (s - 1))) >> s


def rshift_floor(x: Any, s: int) -> Any:
    """``floor(x / 2^s)`` for ``s >= 1`` (no rounding constant: never overflows); exact for ``s <= 0``."""
    if s <= 0:
        return x * (1 << -s)
    return x >> s


def mulhi32(a: Any, b: Any) -> Any:
    """About ``a * b / 2^32`` for int32 ``a``, ``b``: ARMv6-M has no 32 x 32 -> 64 multiply.

    ``a = ah 2^16 + al`` (``ah`` signed, ``al`` in [0, 2^16)), the same for ``b``; the result is
    ``ah bh + floor((ah bl + 2^15) / 2^16) + floor((al bh + 3 2^14) / 2^16)``, every partial
    product and sum within int32. The dropped ``al bl / 2^32`` (mean 1/4 for uniform low halves)
    and the two roundings leave ``a b / 2^32 - result`` in [-1.25, 1.75) with mean 0 (the second
    constant, 3/4 of a unit, cancels the dropped term's mean), so that an integrator fed by
    products does not drift.
    """
    ah, al = a >> 16, a & 0xFFFF
    bh, bl = b >> 16, b & 0xFFFF
    return ah * bh + ((ah * bl + 0x8000) >> 16) + ((al * bh + 0xC000) >> 16)


def sqhi32(a: Any) -> Any:
    """About ``a * a / 2^32`` from two products: ``ah^2 + floor((ah al + 27307) / 2^15)``.

    ``27307 / 2^15`` is 5/6 of a unit, which cancels the mean of the dropped ``al^2 / 2^32`` (1/3);
    the error is in [-0.834, 1.167).
    """
    ah, al = a >> 16, a & 0xFFFF
    return ah * ah + ((ah * al + 27307) >> 15)


def clamp(x: Any, lo: int, hi: int) -> Any:
    """``min(max(x, lo), hi)`` with comparisons only (works on ints and on NumPy arrays)."""
    import numpy as np

    if isinstance(x, np.ndarray):
        return np.minimum(np.maximum(x, lo), hi)
    return lo if x < lo else hi if x > hi else x


def select_min(a: Any, b: Any) -> Any:
    import numpy as np

    return np.minimum(a, b) if isinstance(a, np.ndarray) or isinstance(b, np.ndarray) else min(a, b)


def select_max(a: Any, b: Any) -> Any:
    import numpy as np

    return np.maximum(a, b) if isinstance(a, np.ndarray) or isinstance(b, np.ndarray) else max(a, b)


def absolute(a: Any) -> Any:
    import numpy as np

    return np.abs(a) if isinstance(a, np.ndarray) else abs(a)
