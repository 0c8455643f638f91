"""The numbers a spec leaves to the tool: learning rates (gamma = "auto") and initial estimates (theta_hat = "nominal").

Initial estimates. Each estimate stands for a combination of the unknowns in the design's own
coordinates (``c/b``, ``kappa/b = -k``, ``1/b = m``, ``g/l``); ``"nominal"`` sets it to that
combination of the unknowns' nominal values (``nominal =``, else the middle of finite bounds; never
the true values), signs included, less its beta at the initial state (the estimate is
``theta_hat + beta``): the loop starts at the engineer's model.

Learning rates. Along the estimate's direction the closed loop is, to first order,
``s' = -k s + sum_i (dx2'/dtheta_hat_i) theta_tilde_i`` and ``theta_tilde_i' = -gamma_i/w_i
(dx2'/dtheta_hat_i) s`` (V = s^2/2 + sum_i w_i theta_tilde_i^2/(2 gamma_i)), so that with s
following quickly the estimate error decays at ``gamma_i <(dx2'/dtheta_hat_i)^2> / (w_i k)``.
The regressor's size ``<(dx2'/dtheta_hat_i)^2>`` is measured along the nominal loop (the plant at
the nominal values, the estimates held at their nominal values) over the requirements' time scale
T (``settling_time``, else the time that loop takes to settle), ``w_i`` is read off V
(``gamma_i d^2V/dtheta_hat_i^2``) and ``k`` off V-dot (the coefficient of ``-s^2``); the rate
asked is ``3 / T`` (the estimate within 5 % by then), at most ``k / 5`` (slower than s, where the
first-order picture holds). Each choice is in ``Spec.auto`` and ``derivation.md``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from ..core import SpecError
from ..spec import AUTO, NOMINAL, AutoValue, Spec

FROZEN_GAMMA = 1e-12  # the estimates held still in the nominal run that measures the regressors
SETTLE_SHARE = 3.0  # the rate asked: this many time constants within the requirements' time scale
SLOWER_THAN_S = 5.0  # ... and at most k / this
LOOK_S = 20.0  # the nominal run's length (or twice the settling time asked)

Reader = Callable[[Mapping[str, Any], str, str], Spec]


def build_design(spec: Spec) -> Any:
    """The symbolic design of a spec, by its plant class."""
    from .. import plants

    return plants.get(spec.plant_class).build(spec)


def _slots(spec: Spec, table: Mapping[str, Any], keys: tuple[str, ...]) -> list[tuple[str, int]]:
    return [(k, i) for k in keys if k in table and isinstance(table[k], tuple) for i in range(len(table[k]))]


def _set(data: dict, table: str, slots: list[tuple[str, int]], values: list[Any], spec_table: Mapping) -> None:
    """Write ``values`` (one per slot) into ``data[table]``, as arrays of the spec's lengths."""
    out = {k: list(spec_table[k]) for k, _ in slots}
    for (k, i), v in zip(slots, values, strict=True):
        out[k][i] = v
    data[table] = dict(data[table], **out)


def _nominal_data(data: Mapping[str, Any], source: str) -> dict:
    """The spec's tables with every unknown's true value replaced by its nominal one (the engineer's plant), read
    from its own [unknowns] table (the user's unknowns, whatever combinations the design estimates)."""
    from ..spec import unknown

    out = copy.deepcopy(dict(data))
    for key, value in (out.get("unknowns") or {}).items():
        entries = value if isinstance(value, list) else [value]
        for j, entry in enumerate(entries):
            where = key if not isinstance(value, list) else f"{key}[{j + 1}]"
            if not isinstance(entry, dict):
                continue  # the reader has said what is wrong with it
            prior = unknown(key, entry, source, f"unknowns.{where}").prior
            if prior is None:
                raise SpecError(
                    f'gamma = "auto" and theta_hat = "nominal" start from the nominal plant: give {where} a '
                    "nominal value (or finite lower and upper bounds)",
                    source,
                    f"unknowns.{where}.nominal",
                )
            entry["true"] = float(prior)
    return out


def _estimate_states(design: Any) -> list[ca.SX]:
    """The adapted state theta_hat_i of each scalar estimate, in the order of the run's ``est_i`` columns."""
    from ..sim import estimates

    adapted = set(design.adapted_states)
    out = []
    for claim in estimates(design):
        own = [v for v in ca.symvar(design.expand(claim.estimate)) if v.name() in adapted]
        if len(own) != 1:
            raise SpecError(f"estimate {claim.label} has no adapted state of its own to size a learning rate for",
                            design.spec.source, "design")  # fmt: skip
        out.append(own[0])
    return out


def _k(design: Any) -> float | None:
    """The decay rate of s off the certificate of V-dot (the least ``-coef s^2`` coefficient), None if none."""
    from ..design import NegSquare, QuadForm

    rates = []
    for term in design.certificate:
        if isinstance(term, NegSquare):
            rates.append(float(ca.evalf(design.numeric(term.coef))))
        elif isinstance(term, QuadForm):
            A = np.array([[float(ca.evalf(design.numeric(a))) for a in row] for row in term.A])
            rates.append(float(np.min(np.linalg.eigvalsh(0.5 * (A + A.T)))))
    rates = [r for r in rates if r > 0 and math.isfinite(r)]
    return min(rates) if rates else None


def _evaluate(design: Any, exprs: list[ca.SX], cols: dict[str, np.ndarray]) -> np.ndarray:
    """Expressions of the design's symbols along a run's columns: one row per expression."""
    from ..sim import symbol_columns

    e = design.numeric(ca.vertcat(*exprs))
    inputs = ca.symvar(e)
    n = len(cols["t"])
    if not inputs:
        return np.tile(np.array(ca.evalf(e), dtype=float).reshape(-1, 1), (1, n))
    f = ca.Function("f", inputs, [e])
    data = [np.broadcast_to(d, (n,)) for d in symbol_columns(inputs, cols, None)]
    return np.array(f.map(n)(*[np.asarray(d).reshape(1, -1) for d in data])).reshape(len(exprs), n)


def _settle_time(cols: dict[str, np.ndarray], velocity: bool) -> float | None:
    """When the nominal run's error (the velocity error of a velocity reference) is within 2 % of its peak for good."""
    from ..core import true_position_error, velocity_error
    from ..sim import settling_time

    e = velocity_error(cols) if velocity else true_position_error(cols)
    return settling_time(cols["t"], e)


def _sentinel(j: int) -> float:
    """The placeholder learning rate of slot j: a number no spec writes, so that the design value holding it is
    found by its value (the classes name their rates ``gamma_1``, ``gamma_phi_2``, ...)."""
    return 1.0 + (j + 1) / 1024.0


def _rate_names(design: Any, n: int) -> list[str]:
    """The design value of each learning-rate slot (placeholders :func:`_sentinel`)."""
    out = []
    for j in range(n):
        hits = [k for k, v in design.values.items() if v == _sentinel(j)]
        if len(hits) != 1:
            raise SpecError(f'gamma = "auto": cannot find learning rate {j + 1} among the design numbers',
                            design.spec.source, "design")  # fmt: skip
        out.append(hits[0])
    return out


def _with(design: Any, names: list[str], rates: list[float], slots: list, initial: list[float]) -> Any:
    """The design with other learning rates (its numbers) and initial estimates (its spec's [initial])."""
    spec = design.spec
    init = dict(spec.initial)
    for (k, i), v in zip(slots, initial, strict=True):
        init[k] = tuple(v if n == i else init[k][n] for n in range(len(init[k])))
    values = dict(design.values, **dict(zip(names, rates, strict=True)))
    return replace(design, values=values, spec=replace(spec, initial=init))


def _rates(design_n: Any, names: list[str], rate_slots: list, est_slots: list,
           theta0: list[float]) -> tuple[list[float], list[str]]:  # fmt: skip
    """The learning rates of every estimate, and why (see the module's docstring)."""
    from ..sim import continuous, estimates

    spec_n = design_n.spec
    # the nominal loop, estimates held at their initial values
    design_f = _with(design_n, names, [FROZEN_GAMMA] * len(names), est_slots, theta0)
    asked = spec_n.requirements.settling_time if spec_n.requirements is not None else None
    look = max(LOOK_S, 2.0 * asked) if asked else LOOK_S
    cols = continuous(design_f, look).columns
    T = asked or _settle_time(cols, spec_n.reference.velocity) or look
    T = max(T, float(cols["t"][1] - cols["t"][0]) * 10)
    window = cols["t"] <= T
    states = _estimate_states(design_f)
    x2 = ca.vertcat(*[design_f.expand(e) for n, e in design_f.field if n == "x2" or n.startswith("x2[")])
    g = [ca.sum1(ca.jacobian(x2, th) ** 2) for th in states]  # |dx2'/dtheta_hat_i|^2, over the axes
    Q = np.mean(_evaluate(design_f, g, cols)[:, window], axis=1)
    V = design_n.expand(design_n.lyapunov.V)
    first = {k: v[:1] for k, v in cols.items()}
    # V's weight of theta_tilde_i^2 / (2 gamma_i): gamma_i d^2V/dtheta_hat_i^2, at the placeholder gamma_i
    H = _evaluate(design_n, [ca.hessian(V, th)[0] for th in _estimate_states(design_n)], first)[:, 0]
    w = [abs(h) * _sentinel(j) for j, h in enumerate(H)]
    k = _k(design_n)
    rate = SETTLE_SHARE / T if k is None else min(SETTLE_SHARE / T, k / SLOWER_THAN_S)
    labels = [c.shown for c in estimates(design_n)]
    out, why = [], []
    for i, (q, wi) in enumerate(zip(Q, w, strict=True)):
        if not (q > 0 and math.isfinite(q)):
            raise SpecError(f'gamma = "auto": the regressor of estimate {i + 1} ({labels[i]}) vanishes along the '
                            "nominal loop: nothing to size its learning rate by; give it a number", spec_n.source,
                            f"design.{rate_slots[i][0]}[{rate_slots[i][1] + 1}]")  # fmt: skip
        kk = k if k is not None else 1.0 / T
        out.append(float(f"{rate * wi * kk / q:.3g}"))
        why.append(
            f"auto: rate {rate:.3g}/s (min(3/T, k/5), T = {T:.3g} s, k = {kk:.3g}/s) x w {wi:.3g} x k / "
            f"<(dx2'/dtheta_hat_{i + 1})^2> {q:.3g} over the nominal loop's first {T:.3g} s ({labels[i]})"
        )
    return out, why


def resolve(data: Mapping[str, Any], source: str, sha256: str, read: Reader) -> Spec:
    """The spec of ``data`` with every ``"auto"`` learning rate and ``"nominal"`` initial estimate chosen.

    Raises
    ------
    SpecError
        When an unknown has no nominal value, or a regressor vanishes along the nominal loop.
    """
    from .. import plants
    from ..sim import estimates, initial_states, truth

    spec = read(data, source, sha256)
    rate_keys, estimate_keys = plants.get(spec.plant_class).learning(spec)
    rate_slots = _slots(spec, spec.design, rate_keys)
    est_slots = _slots(spec, spec.initial, estimate_keys)
    auto = [j for j, (k, i) in enumerate(rate_slots) if spec.design[k][i] == AUTO]
    nominal = [j for j, (k, i) in enumerate(est_slots) if spec.initial[k][i] == NOMINAL]
    if not auto and not nominal:
        return spec
    data_n = _nominal_data(data, source)
    rates = [1.0 if spec.design[k][i] == AUTO else spec.design[k][i] for k, i in rate_slots]
    start = [0.0 if spec.initial[k][i] == NOMINAL else spec.initial[k][i] for k, i in est_slots]
    _set(data_n, "design", rate_slots, [_sentinel(j) for j in range(len(rate_slots))], spec.design)
    _set(data_n, "initial", est_slots, start, spec.initial)
    design_n = build_design(read(data_n, source, sha256))  # the one build: other numbers are its values
    n_est = len(estimates(design_n))
    if not (n_est == len(rate_slots) == len(est_slots)):
        raise SpecError(
            f'gamma = "auto" / theta_hat = "nominal": this design has {n_est} estimates for '
            f"{len(rate_slots)} learning rates and {len(est_slots)} initial estimates",
            source,
            "design",
        )
    names = _rate_names(design_n, len(rate_slots))
    prior = list(truth(design_n).values())  # each estimate's combination of the nominal unknowns
    theta0 = [prior[j] if j in nominal else start[j] for j in range(n_est)]
    chosen: list[AutoValue] = []
    if auto:
        sized, why = _rates(design_n, names, rate_slots, est_slots, theta0)
        for j in auto:
            rates[j] = sized[j]
            k, i = rate_slots[j]
            chosen.append(AutoValue(f"design.{k}[{i + 1}]", sized[j], why[j]))
    final = copy.deepcopy(dict(data))
    _set(final, "design", rate_slots, rates, spec.design)
    if nominal:
        design_r = _with(design_n, names, rates, est_slots, theta0)
        x0 = initial_states(design_r)
        ests = estimates(design_r)
        states = _estimate_states(design_r)
        for j in nominal:
            e = design_r.numeric(design_r.expand(ests[j].estimate))
            syms = ca.symvar(e)
            vals = [0.0 if v.name() == states[j].name() else x0.get(v.name(), 0.0) for v in syms]
            beta0 = float(ca.evalf(ca.substitute(e, ca.vertcat(*syms), ca.DM(vals)))) if syms else float(ca.evalf(e))
            theta0[j] = prior[j] - beta0
            k, i = est_slots[j]
            chosen.append(AutoValue(
                f"initial.{k}[{i + 1}]", theta0[j],
                f"nominal: {ests[j].shown} = {prior[j]:.6g} at the nominal unknowns, less beta_{j + 1}(0) = "
                f"{beta0:.6g}"))  # fmt: skip
        _set(final, "initial", est_slots, theta0, spec.initial)
    out = read(final, source, sha256)
    order = {f"design.{k}[{i + 1}]": n for n, (k, i) in enumerate(rate_slots)}
    chosen.sort(key=lambda a: (a.key.startswith("initial"), order.get(a.key, 0), a.key))
    return replace(out, auto=tuple(chosen))
