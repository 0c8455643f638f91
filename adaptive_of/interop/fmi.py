"""Run the controller and plant FMUs in FMPy: the controller fed recorded counters, or the two connected."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..core import require


class _Instance:
    """One FMU instantiated in FMPy (FMI 2 or 3), its variables by name."""

    def __init__(self, path: Path, folder: Path, name: str):
        fmpy = require("fmpy", "fmu")
        md = fmpy.read_model_description(str(path))
        self.fmi = 3 if md.fmiVersion.startswith("3") else 2
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.step_size = float(md.defaultExperiment.stepSize)
        fmpy.extract(str(path), str(folder))
        cls = fmpy.fmi3.FMU3Slave if self.fmi == 3 else fmpy.fmi2.FMU2Slave
        guid = md.instantiationToken if self.fmi == 3 else md.guid
        self.fmu = cls(guid=guid, unzipDirectory=str(folder), modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName=name)  # fmt: skip
        self.fmu.instantiate()
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def get_real(self, names: Sequence[str]) -> list[float]:
        vrs = [self.vr[n] for n in names]
        return list(self.fmu.getFloat64(vrs) if self.fmi == 3 else self.fmu.getReal(vrs))

    def set_real(self, names: Sequence[str], values: Sequence[float]) -> None:
        vrs = [self.vr[n] for n in names]
        (self.fmu.setFloat64 if self.fmi == 3 else self.fmu.setReal)(vrs, [float(v) for v in values])

    def get_int(self, names: Sequence[str]) -> list[int]:
        vrs = [self.vr[n] for n in names]
        return list(self.fmu.getInt32(vrs) if self.fmi == 3 else self.fmu.getInteger(vrs))

    def set_int(self, names: Sequence[str], values: Sequence[int]) -> None:
        vrs = [self.vr[n] for n in names]
        (self.fmu.setInt32 if self.fmi == 3 else self.fmu.setInteger)(vrs, [int(v) for v in values])

    def do_step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


@contextmanager
def _instances(*paths: str | Path) -> Iterator[list[_Instance]]:
    tmp = Path(tempfile.mkdtemp(prefix="aof-fmpy-"))
    made: list[_Instance] = []
    try:
        for k, p in enumerate(paths):
            made.append(_Instance(Path(p), tmp / str(k), f"i{k}"))
        yield made
    finally:
        for inst in made:
            inst.close()
        shutil.rmtree(tmp, ignore_errors=True)


def _names(inst: _Instance, base: str) -> list[str]:
    return (
        [base]
        if base in inst.vr
        else sorted(
            (n for n in inst.vr if n.startswith(base + "_") and n[len(base) + 1 :].isdigit()),
            key=lambda n: int(n.rsplit("_", 1)[1]),
        )
    )


def run_controller(path: str | Path, raw: np.ndarray) -> dict[str, np.ndarray]:
    """The controller FMU fed raw counter values, one row of ``raw`` a sample; its outputs per sample.

    At each communication point the counters are set, the outputs read (the sample's command,
    estimates, fault, and the states before the step), then one sample period is stepped.
    """
    raw = np.asarray(raw, dtype=np.int64).reshape(len(raw), -1)
    with _instances(path) as (c,):
        counts, u = _names(c, "counts"), _names(c, "u")
        outs = [n for n in c.vr if n.startswith(("est_", "xc_"))]
        rows: dict[str, list[float]] = {n: [] for n in [*u, *outs, "fault"]}
        h = c.step_size
        for k, r in enumerate(raw):
            c.set_int(counts, [int(v) for v in r])
            for n, v in zip([*u, *outs], c.get_real([*u, *outs]), strict=True):
                rows[n].append(v)
            rows["fault"].append(float(c.get_int(["fault"])[0]))
            c.do_step(k * h, h)
    return {n: np.array(v) for n, v in rows.items()}


def cosimulate(controller: str | Path, plant: str | Path, t_end: float) -> dict[str, np.ndarray]:
    """The controller FMU and the plant FMU connected (Gauss-Seidel at the sample period); columns per sample.

    At sample k: the plant's counters go to the controller, its command to the plant, then both
    step one period: the order of the C target loop (encoder, step, DAC, plant).
    """
    with _instances(controller, plant) as (c, p):
        h = c.step_size
        n = int(np.floor(t_end / h + 0.5))
        counts, u, x1, x2 = _names(c, "counts"), _names(c, "u"), _names(p, "x1"), _names(p, "x2")
        cols: dict[str, list[float]] = {k: [] for k in ["t", *counts, *x1, *x2, *u]}
        for k in range(n + 1):
            t = k * h
            raw = p.get_int(counts)
            c.set_int(counts, raw)
            cmd = c.get_real(u)
            p.set_real(u, cmd)
            cols["t"].append(t)
            for name, v in zip([*counts, *x1, *x2, *u], [*raw, *p.get_real(x1), *p.get_real(x2), *cmd], strict=True):
                cols[name].append(float(v))
            c.do_step(k * h, h)
            p.do_step(k * h, h)
    return {k: np.array(v) for k, v in cols.items()}
