"""The Python twin of codegen/loop.c: encoder, generated-step controller, DAC and RK4 rotor plant.

Every floating-point operation of the plant and the quantisers is done in the order
codegen/plant.c and codegen/loop.c do it, so that the two agree sample by sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .discrete import Controller, Step
from .spec import Spec

SUBSTEPS = 4  # as codegen/loop.c


@dataclass
class RotorPlant:
    """x1' = x2, x2' = -c x2 - f tanh(a x2) + b u (report eq 4.6), counts and counts/s."""

    x1: float
    x2: float
    a: float
    b: float
    c: float
    f: float

    def accel(self, x2: float, u: float) -> float:
        return -self.c * x2 - self.f * math.tanh(self.a * x2) + self.b * u

    def step(self, u: float, dt: float, n: int = SUBSTEPS) -> None:
        """n classic RK4 substeps with u held."""
        h = dt / float(n)
        for _ in range(n):
            v1 = self.x2
            a1 = self.accel(v1, u)
            v2 = self.x2 + 0.5 * h * a1
            a2 = self.accel(v2, u)
            v3 = self.x2 + 0.5 * h * a2
            a3 = self.accel(v3, u)
            v4 = self.x2 + h * a3
            a4 = self.accel(v4, u)
            self.x1 = self.x1 + h / 6.0 * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
            self.x2 = self.x2 + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


def dac(u: float, dac_max: float) -> float:
    """Round to the nearest count and saturate, as write_dac() in codegen/loop.c."""
    code = math.floor(u + 0.5)
    code = min(code, dac_max)
    code = max(code, -dac_max)
    return float(code)


def rotor_plant(spec: Spec) -> RotorPlant:
    if spec.plant_class != "rotor_friction":
        raise ValueError("the target loop simulates the rotor_friction plant")
    u = spec.unknowns
    return RotorPlant(spec.initial["x1"], spec.initial["x2"], spec.plant["a"], u["b"].true, u["c"].true, u["f"].true)


COLUMNS = ("t", "counts", "x1", "x2", "u", "u_cmd", "u_unsat")


def run(
    step: Step,
    spec: Spec,
    t_end: float,
    every: int = 1,
    quantize: bool = True,
    progress: Callable[[float], None] | None = None,
) -> dict[str, np.ndarray]:
    """Run the loop; the columns of codegen/loop.c's CSV as arrays.

    ``quantize=False`` feeds the true position (rounded to the nearest integer count is
    not done) and the unrounded command: a reference run without encoder and DAC.
    """
    ctl = Controller.start(step)
    plant = rotor_plant(spec)
    rate = spec.target.rate_hz
    dac_max = float(int(spec.target.u_max))
    n = int(math.floor(t_end * rate + 0.5))
    nest = len(step.est_names)
    th_idx = [step.state_names.index(f"theta_hat_{i + 1}") for i in range(nest)]
    rows = []
    for k in range(n + 1):
        t = k / rate
        if progress is not None and k % 1000 == 0:
            progress(t)
        counts = math.floor(plant.x1)
        raw = ((counts & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000
        r1, r2 = ctl.reference()  # the sample's reference and estimates, before the step
        th = [ctl.xc[i] for i in th_idx]
        xc = list(ctl.xc)
        if quantize:
            cmd = ctl.step(raw)
            u = dac(cmd, dac_max)
        else:
            cmd = ctl.step_real(plant.x1)
            u = min(max(cmd, -dac_max), dac_max)
        if k % every == 0:
            rows.append(
                [t, counts, plant.x1, plant.x2, u, cmd, ctl.u, *ctl.est, *th, *ctl.beta, r1, r2, float(ctl.fault), *xc]
            )
        plant.step(u, 1.0 / rate)
    names = [*COLUMNS, *[f"est_{i + 1}" for i in range(nest)], *[f"theta_hat_{i + 1}" for i in range(nest)]]
    names += [*[f"beta_{i + 1}" for i in range(nest)], "r1", "r2", "fault", *[f"xc_{n}" for n in step.state_names]]
    if progress is not None:
        progress(t_end)
    data = np.array(rows)
    return {name: data[:, i] for i, name in enumerate(names)}
