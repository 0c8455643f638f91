"""What is left of an underactuated plant: its actuated subsystem, the couplings it takes as a bounded input.

An equation no input enters (an elastic joint's link, a cart-pole's pole) breaks report eq 3.1's one
input per velocity, and no procedure designs the whole plant. The equations the inputs do enter,
each through its own input, form a subsystem the method can design once the terms of the unactuated
axes' positions and velocities are taken out of it: those couplings are then an input d(t) of the
subsystem, bounded while the unactuated axes stay bounded (which the subsystem's design does not
ensure: the link swings on its spring, a pole falls), and the Lyapunov argument of the subsystem
gives ``V' = (its claimed V-dot, <= 0) + s'd``: the subsystem's errors ultimately within a bound of
|d|, not convergence. ``derive --subsystem`` designs it so; the notes say it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp

from ...core import DesignError, to_text
from .classify import Plant, eq_name


@dataclass(frozen=True)
class Subsystem:
    """The actuated subsystem of an underactuated plant, or why there is none.

    Attributes
    ----------
    unactuated : tuple of int
        The 0-based equations no input enters (their velocities are unactuated).
    actuated : tuple of int
        The equations of the subsystem, each with one input of its own.
    x2_dot : tuple of str
        The subsystem's equations in its own names (x1, x2, u for one axis; x1[i], ... for several).
    couplings : tuple of str
        The terms taken out: the unactuated axes' positions and velocities, the subsystem's bounded input.
    unknowns : tuple of str
        The user's unknowns the subsystem's equations hold.
    why_not : str
        Empty when the subsystem exists; else why the method cannot design one.
    """

    unactuated: tuple[int, ...]
    actuated: tuple[int, ...]
    x2_dot: tuple[str, ...]
    couplings: tuple[str, ...]
    unknowns: tuple[str, ...]
    why_not: str = ""

    def reason(self, p: Plant, i: int) -> str:
        """Why equation ``i`` is unactuated: no input at all, or only another axis's input."""
        others = [p.u[j].name for j, uj in enumerate(p.u) if _expand(sp.diff(p.F[i], uj)) != 0]
        if not others:
            return f"is unactuated: no input enters {eq_name(p, i)}"
        return (
            f"is unactuated: no input of its own ({p.u[i].name}) enters {eq_name(p, i)}, only "
            f"{', '.join(others)} of another axis"
        )

    def velocities(self, p_n: int) -> str:
        return ", ".join(f"x2[{i + 1}]" if p_n > 1 else "x2" for i in self.unactuated)

    def as_dict(self) -> dict[str, Any]:
        return {
            "unactuated": list(self.unactuated),
            "actuated": list(self.actuated),
            "x2_dot": list(self.x2_dot),
            "couplings": list(self.couplings),
            "unknowns": list(self.unknowns),
            "why_not": self.why_not,
        }


def _expand(e: sp.Expr) -> sp.Expr:
    return sp.expand(e, power_exp=False, power_base=False, log=False)


def subsystem(p: Plant) -> Subsystem | None:
    """The actuated subsystem of ``p``; None when every equation has an input (the plant is not underactuated)."""
    inputs = [[j for j, uj in enumerate(p.u) if _expand(sp.diff(F, uj)) != 0] for F in p.F]
    unactuated = tuple(i for i, used in enumerate(inputs) if not used)
    if len({j for used in inputs for j in used}) < p.n:
        # fewer inputs than velocities (a cart-pole's force reaches the pole through cos): an equation its own
        # input does not enter is driven only through another axis's input, so it is unactuated too
        unactuated = tuple(i for i, used in enumerate(inputs) if i not in used)
    if not unactuated:
        return None
    actuated = tuple(i for i in range(p.n) if i not in unactuated)
    why = ""
    if not actuated:
        why = "no input enters any equation"
    elif any(len(inputs[i]) != 1 for i in actuated) or len({inputs[i][0] for i in actuated}) != len(actuated):
        why = "the actuated equations do not each have one input of their own"
    foreign = {s for i in unactuated for s in (p.x1[i], p.x2[i])}
    if not why:
        # a gain through the unactuated axes' states (a full cart-pole's u/(M + m sin(theta)**2)) is not a coupling
        # that can be left out: the input itself would go with it
        through = [(i, _expand(sp.diff(p.F[i], p.u[inputs[i][0]]))) for i in actuated]
        through = [(i, g) for i, g in through if g.free_symbols & foreign]
        if through:
            i, g = through[0]
            why = (
                f"the input gain of {eq_name(p, i)} ({to_text(g)} of {p.u[inputs[i][0]].name}) depends on the "
                "unactuated axes"
            )
    if why:
        return Subsystem(unactuated, actuated, (), (), (), why)
    m = len(actuated)
    names = {}
    for k, i in enumerate(actuated):  # the subsystem's own names: x1, x2, u for one axis
        for base, syms in (("x1", p.x1), ("x2", p.x2)):
            names[syms[i]] = sp.Symbol(base if m == 1 else f"{base}[{k + 1}]", real=True)
        names[p.u[inputs[i][0]]] = sp.Symbol("u" if m == 1 else f"u[{k + 1}]", real=True)
    texts, couplings, used = [], [], set()
    for i in actuated:
        kept, out = [], []
        for t in sp.Add.make_args(_expand(p.F[i])):
            (out if t.free_symbols & foreign else kept).append(t)
        e = sp.Add(*kept).subs(names, simultaneous=True)
        texts.append(to_text(e))
        couplings += [f"{eq_name(p, i)}: {to_text(t)}" for t in out]
        used |= e.free_symbols
    unknowns = tuple(k for k, s in p.syms.items() if s in used)
    return Subsystem(unactuated, actuated, tuple(texts), tuple(couplings), unknowns)


def message(p: Plant, sub: Subsystem) -> str:
    """What the refusal says is left: the subsystem that can be designed, with its couplings, or why none."""
    which = ", ".join(eq_name(p, i) for i in sub.actuated)
    if sub.why_not:
        return f"no subsystem designs either: {sub.why_not}"
    coupled = "; ".join(sub.couplings) or "none"
    return (
        f"the actuated subsystem {which} can still be designed, its couplings to the unactuated axes ({coupled}) "
        "taken as a bounded input: adaptive-of derive --subsystem"
    )


def tables(spec: Any) -> tuple[dict[str, Any], tuple[str, ...]] | None:
    """The subsystem of an underactuated ``spec`` as spec tables (:func:`spec_data`) and the notes on what it leaves
    out; None when the plant is not underactuated.

    Raises
    ------
    DesignError
        When no subsystem can be designed either (the reason named).
    """
    sub = spec.plant.get("subsystem")
    if sub is None:
        return None
    if sub["why_not"]:
        raise DesignError(f"{spec.source}: no subsystem designs: {sub['why_not']}")
    eqs = ", ".join(f"x2_dot[{i + 1}]" for i in sub["actuated"])
    off = ", ".join(f"x2[{i + 1}]" for i in sub["unactuated"])
    notes = (
        f"subsystem: the actuated equations {eqs} of {spec.name}, whose {off} no input of its own reaches; the "
        f"couplings {'; '.join(sub['couplings']) or 'none'} are left out as a bounded input d(t) of the subsystem, "
        "so its V' is the claimed one below plus s'd: its errors are ultimately bounded by |d| over the claimed rate, "
        "not zero, and only while the unactuated axes stay bounded, which this design does not ensure",
    )
    data = spec_data(spec)
    if "reference" in data:
        notes += (
            f"subsystem: the [reference] entries of {_positions(sub['actuated'])} are tracked; those of the "
            f"unactuated {_positions(sub['unactuated'])} are not (no input of their own)",
        )
    return data, notes


def _positions(axes: list[int]) -> str:
    return ", ".join(f"x1[{i + 1}]" for i in axes)


def spec_data(spec: Any) -> dict[str, Any]:
    """The TOML tables of the subsystem's own spec (equations class), from an underactuated ``spec``.

    [design] and [initial] are the spec's, for the subsystem's procedure; an [initial] x1 or x2 given for
    every axis of the whole plant keeps the subsystem's entries, and so does a [reference] (each actuated
    axis tracks its own entry: the law designed is the one the spec asks for). [target] is dropped (the
    subsystem is designed and proved, not run: its plant is not the whole one).
    """
    plant = spec.plant
    sub = plant["subsystem"]
    raw = plant["raw"]
    actuated = sub["actuated"]
    m = len(actuated)
    initial = dict(raw.get("initial") or {})
    for key in ("x1", "x2"):
        v = initial.get(key)
        if isinstance(v, list) and len(v) == plant["n"]:
            picked = [v[i] for i in actuated]
            initial[key] = picked[0] if m == 1 else picked
    unknowns = {k: v for k, v in (raw.get("unknowns") or {}).items() if k in sub["unknowns"]}
    which = ", ".join(f"x2_dot[{i + 1}]" for i in actuated)
    data: dict[str, Any] = {
        "name": f"{spec.name}_subsystem"[:48],
        "title": f"{spec.title}: the actuated subsystem {which}",
        "plant": {"class": "equations", "x2_dot": sub["x2_dot"][0] if m == 1 else list(sub["x2_dot"])},
        "unknowns": unknowns,
        "design": dict(raw.get("design") or {}),
        "initial": initial,
    }
    if m > 1:
        data["plant"]["n"] = m
    reference = _picked(raw.get("reference"), plant["n"], actuated)
    if reference is not None:
        data["reference"] = reference
    return data


def _picked(table: dict[str, Any] | None, n: int, actuated: tuple[int, ...]) -> dict[str, Any] | None:
    """A [reference] table with, of every per-axis entry (``value``, ``r1``), the actuated axes' entries."""
    if not table:
        return None
    out = dict(table)
    for key in ("value", "r1"):
        v = out.get(key)
        if isinstance(v, list) and len(v) == n:
            picked = [v[i] for i in actuated]
            out[key] = picked[0] if len(actuated) == 1 else picked
    return out
