"""The loop as python-control systems: plant and continuous controller, their interconnection, the sampled controller.

The continuous systems carry the laws the proof used (the same field as ``simulate --mode
continuous``): the plant with the spec's true parameters, input ``u`` (the command, saturated at
``u_max`` by the controller as the hardware does), output ``y = x1``; the controller with input
``y`` and output ``u``. The sampled controller is the generated step's Python twin
(:class:`~adaptive_of.codegen.step.Controller`, integer unwrap, Kahan update and all) as a
discrete-time system of period ``1 / rate_hz``: raw encoder counters in, the saturated command in
DAC counts out. With the sampled plant (the generated RK4 Function behind the DAC and the floor
encoder of the C loop) it makes the quantised loop of ``simulate --mode discrete``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .. import plants
from ..codegen import Controller, Step, build_step, initial_value, plant_substeps
from ..core import DesignError, Role, dac, require
from ..design import Design
from ..sim import PlantSim, encoder, wrap32

if TYPE_CHECKING:
    from control import InputOutputSystem  # python-control: an optional extra, imported where it is used


def _signal(name: str) -> str:
    """A python-control signal name of a design element: ``x1[2]`` -> ``x1_2``."""
    return name.replace("[", "_").replace("]", "")


@dataclass(frozen=True, eq=False)
class ControlSystems:
    """A design's loop in python-control.

    Attributes
    ----------
    plant, controller : control.NonlinearIOSystem
        Continuous time: the plant (``u`` -> ``y``) and the controller (``y`` -> ``u``).
    closed_loop : control.InterconnectedSystem
        Their interconnection; outputs ``y`` and ``u``; no inputs.
    x0 : numpy.ndarray
        The closed loop's initial state (the spec's), in ``closed_loop.state_labels`` order.
    sampled_controller, sampled_plant : control.NonlinearIOSystem or None
        Discrete time, ``dt = 1 / rate_hz`` (None without [target]): the generated step's twin
        (raw ``counts`` in, ``u`` in DAC counts out) and the RK4 plant behind DAC and encoder.
    sampled_loop : control.InterconnectedSystem or None
        Their interconnection (outputs ``counts``, ``u``).
    sampled_x0 : numpy.ndarray or None
        Its initial state.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> systems = aof.to_control("pendulum")
    >>> systems.sampled_loop.output_labels
    ['counts', 'u']
    """

    plant: InputOutputSystem
    controller: InputOutputSystem
    closed_loop: InputOutputSystem
    x0: np.ndarray
    sampled_controller: InputOutputSystem | None = None
    sampled_plant: InputOutputSystem | None = None
    sampled_loop: InputOutputSystem | None = None
    sampled_x0: np.ndarray | None = None


class _Memo:
    """A function of (x, u) that remembers its last call: python-control asks an output several times
    at one point (it resolves the interconnection's signals by iteration)."""

    def __init__(self, fun: Any):
        self.fun = fun
        self.key: tuple[bytes, bytes] | None = None
        self.value: np.ndarray | None = None

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        key = (np.asarray(x, dtype=float).tobytes(), np.asarray(u, dtype=float).tobytes())
        if key != self.key:
            self.key, self.value = key, np.asarray(self.fun(x, u), dtype=float).ravel()
        return self.value.copy()


def _continuous(design: Design, ct: Any) -> tuple[Any, Any, Any, np.ndarray]:
    spec = design.spec
    names = [n for n, _ in design.field]
    field = dict(design.field)
    plant_names = [n for n in names if design.symbols.element(n).role in (Role.MEASURED, Role.UNMEASURED)
                   and design.symbols.element(n).group != "t"]  # fmt: skip
    x1_names = [n for n in plant_names if design.symbols.element(n).group == "x1"]
    x2_names = [n for n in plant_names if n not in x1_names]
    plant_names = x1_names + x2_names
    ctrl_names = [n for n in names if n not in plant_names]
    sym = {n: design.symbols.element(n).sx for n in names}
    u_ph = design.definition("u").placeholder
    ny, nu = len(x1_names), int(u_ph.numel())  # nu may differ from ny (a quaternion measured, three torques)
    u_in = ca.SX.sym("u", nu)
    y_in = ca.SX.sym("y", ny)
    xp = ca.vertcat(*[sym[n] for n in plant_names])
    xc = ca.vertcat(*[sym[n] for n in ctrl_names])
    x1 = ca.vertcat(*[sym[n] for n in x1_names])
    # the plant: its rows of the field with the command an input
    f_plant = design.numeric(design.expand(ca.substitute(ca.vertcat(*[field[n] for n in plant_names]), u_ph, u_in)))
    u_sat = u_ph
    if spec.target is not None:  # the hardware saturates the command at u_max (as simulate --mode continuous)
        u_sat = ca.fmin(ca.fmax(u_ph, spec.target.u_low), spec.target.u_max)
    rows = [design.expand(ca.substitute(field[n], u_ph, u_sat)) for n in ctrl_names]
    f_ctrl = design.numeric(ca.substitute(ca.vertcat(*rows), x1, y_in))
    h_ctrl = design.numeric(ca.substitute(design.expand(u_sat), x1, y_in))
    unmeasured = {sym[n].name() for n in x2_names}
    leak = {v.name() for v in ca.symvar(ca.vertcat(f_ctrl, h_ctrl))} & unmeasured
    if leak:
        raise DesignError(f"the controller depends on unmeasured states {sorted(leak)}")
    fp = ca.Function("plant", [xp, u_in], [f_plant])
    fc = ca.Function("controller", [xc, y_in], [f_ctrl])
    hc = _Memo(ca.Function("command", [xc, y_in], [h_ctrl]))
    u_names = [_signal(f"u[{i + 1}]") if nu > 1 else "u" for i in range(nu)]
    y_names = [_signal(f"y[{i + 1}]") if ny > 1 else "y" for i in range(ny)]

    def plant_update(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return np.asarray(fp(x, u)).ravel()

    def plant_output(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return np.asarray(x[:ny], dtype=float)

    def ctrl_update(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return np.asarray(fc(x, u)).ravel()

    def ctrl_output(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return hc(x, u)

    plant = ct.nlsys(plant_update, plant_output, inputs=u_names, outputs=y_names,
                     states=[_signal(n) for n in plant_names], name="plant")  # fmt: skip
    controller = ct.nlsys(ctrl_update, ctrl_output, inputs=y_names, outputs=u_names,
                          states=[_signal(n) for n in ctrl_names], name="controller")  # fmt: skip
    closed = ct.interconnect([plant, controller], inputs=[], outputs=[*y_names, *u_names], name="closed_loop")
    x0 = []
    for n in plant_names + ctrl_names:
        s = design.symbols.element(n)
        if s.role in (Role.MEASURED, Role.UNMEASURED) and s.group != "t":
            v = spec.initial[s.group]
            x0.append(float(v[int(n[n.index("[") + 1 : -1]) - 1]) if isinstance(v, tuple) else float(v))
        else:
            x0.append(initial_value(design, n))
    return plant, controller, closed, np.array(x0)


#: The sampled controller's state vector: the twin's fields, packed (integers exactly: |value| < 2^53).
def _pack(c: Controller) -> np.ndarray:
    return np.array([*c.xc, *c.comp, *c.position, *c.last_counts, float(c.started), float(c.r1_int), c.r1_frac,
                     float(c.fault)], dtype=float)  # fmt: skip


def _unpack(step: Step, x: np.ndarray, mask: int) -> Controller:
    nx, ny = step.nx, step.ny
    v = [float(a) for a in x]
    k = 2 * nx + 2 * ny
    return Controller(step, v[:nx], comp=v[nx : 2 * nx], position=[int(a) for a in v[2 * nx : 2 * nx + ny]],
                      last_counts=[int(a) for a in v[2 * nx + ny : k]], started=bool(v[k]), r1_int=int(v[k + 1]),
                      r1_frac=v[k + 2], fault=bool(v[k + 3]), counter_mask=mask)  # fmt: skip


def _sampled(design: Design, step: Step, ct: Any) -> tuple[Any, Any, Any, np.ndarray]:
    spec = design.spec
    target = spec.target
    dt = 1.0 / target.rate_hz
    ny, nu = step.ny, step.nu
    mask = 0xFFFFFFFF
    counts = ["counts"] if ny == 1 else [f"counts_{i + 1}" for i in range(ny)]
    u_names = ["u"] if nu == 1 else [f"u_{i + 1}" for i in range(nu)]

    def command(c: Controller, raw: np.ndarray) -> list[float]:
        r = [int(v) for v in raw]
        out = c.step(r[0]) if ny == 1 else c.step(r)
        return [out] if ny == 1 else list(out)

    def ctrl_update(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        c = _unpack(step, x, mask)
        command(c, u)
        return _pack(c)

    output = _Memo(lambda x, u: command(_unpack(step, x, mask), u))

    def ctrl_output(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return output(x, u)

    c0 = Controller.start(step)
    states = [*(f"xc_{n}" for n in step.state_names), *(f"comp_{n}" for n in step.state_names),
              *(f"position_{i + 1}" for i in range(ny)), *(f"last_counts_{i + 1}" for i in range(ny)),
              "started", "r1_int", "r1_frac", "fault"]  # fmt: skip
    controller = ct.nlsys(ctrl_update, ctrl_output, inputs=counts, outputs=u_names, states=states, dt=dt,
                          name="sampled_controller")  # fmt: skip
    model = plants.get(spec.plant_class).model(spec)
    x1_0 = spec.initial["x1"] if isinstance(spec.initial["x1"], tuple) else (spec.initial["x1"],)
    x2_0 = spec.initial["x2"] if isinstance(spec.initial["x2"], tuple) else (spec.initial["x2"],)
    sim = PlantSim(model, list(x1_0), list(x2_0), substeps=plant_substeps(model, spec).n)  # the twin's plant
    cpu, dac_max, per_dac = target.counts_per_position_unit, float(target.dac_max), target.u_per_dac_count
    dac_min = float(target.dac_min)

    def plant_update(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        applied = [dac(float(c), dac_max, dac_min) * per_dac for c in u]  # the DAC, then the plant's unit
        return np.asarray(sim.fun([float(a) for a in x], applied, sim.p, dt)).ravel()

    def plant_output(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return np.array([float(wrap32(encoder(float(v), cpu))) for v in x[:ny]])

    x1s = ["x1"] if ny == 1 else [f"x1_{i + 1}" for i in range(ny)]
    x2s = ["x2"] if model.n2 == 1 else [f"x2_{i + 1}" for i in range(model.n2)]
    plant = ct.nlsys(plant_update, plant_output, inputs=u_names, outputs=counts, states=[*x1s, *x2s], dt=dt,
                     name="sampled_plant")  # fmt: skip
    loop = ct.interconnect([plant, controller], inputs=[], outputs=[*counts, *u_names], dt=dt, name="sampled_loop")
    x0 = np.concatenate([np.array([*x1_0, *x2_0], dtype=float), _pack(c0)])
    return controller, plant, loop, x0


def to_control(design: Design) -> ControlSystems:
    """The design's loop as python-control systems (see :class:`ControlSystems`).

    Raises
    ------
    MissingExtraError
        Without python-control (``pip install 'adaptive-of[control]'``).
    DesignError
        If the controller would need an unmeasured state.
    """
    ct = require("control", "control")
    plant, controller, closed, x0 = _continuous(design, ct)
    if design.spec.target is None:
        return ControlSystems(plant, controller, closed, x0)
    sc, sp, sl, sx0 = _sampled(design, build_step(design), ct)
    return ControlSystems(plant, controller, closed, x0, sc, sp, sl, sx0)
