"""The design beside its plant class's baseline controllers, in the same quantised loop: runs, table, figure."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import plants
from ..codegen import build_step
from ..core import JSONObject, Progress, Result, SpecError, escape
from ..pipeline import Derivation, as_derivation, require_proof
from ..sim import png_bytes
from ..sim import truth as estimate_truth
from ..sim import twin as loop
from ..spec import Spec

TRANSIENT_S = 20.0  # metrics are taken after this


@dataclass(frozen=True)
class ControllerMetrics(Result):
    """One controller's numbers after the transient: rms velocity error and chatter, saturated samples, estimate
    drift (None: the controller has no estimates)."""

    rms_velocity_error: float
    chatter_rms_du: float
    saturated_samples: int
    estimate_drift: float | None


@dataclass(frozen=True)
class Comparison(Result):
    """The comparison's metrics per controller (the design first), its Markdown table, one headline and the files
    (:meth:`as_dict`: comparison.json; :meth:`to_pandas`: a row per controller)."""

    controllers: dict[str, ControllerMetrics]
    table: str
    headline: str
    files: dict[str, str | bytes]
    t_end: float

    def as_dict(self) -> JSONObject:
        """comparison.json: the run's length and each controller's metrics."""
        return {"t_end": self.t_end, "controllers": {k: m.as_dict() for k, m in self.controllers.items()}}

    def rows(self) -> list[JSONObject]:
        """One row per controller: its name and its metrics."""
        return [{"controller": k, **m.as_dict()} for k, m in self.controllers.items()]


def compare(d: Derivation | Spec | str | Path, t_end: float = 300.0) -> Comparison:
    """Run the design and its class's baselines (same plant, encoder, DAC, reference) for ``t_end`` s.

    Raises
    ------
    SpecError
        If the class has no baselines, the spec no [target] or velocity step, or t_end is too short.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> result = aof.compare("cmg_rotor", t_end=21.0)  # the shortest run: the transient's 20 s and one more
    >>> print(result.table)
    | controller (1000 Hz, floor encoder, DAC +-32767, 21 s) | rms x2 - r2 after 20 s [counts/s] | ...
    |---|---|---|---|---|
    | velocity_free (this design) | ...
    """
    if not (isinstance(t_end, (int, float)) and TRANSIENT_S < t_end < 1e5):
        raise SpecError(f"--t-end must be more than {TRANSIENT_S:g} s (the transient) and below 1e5, got {t_end!r}")
    d = as_derivation(d)
    spec = d.spec
    baselines = plants.get(spec.plant_class).baselines(d.design)
    if not baselines:
        raise SpecError(f"the plant class {spec.plant_class!r} has no baseline controllers to compare with")
    if spec.target is None or spec.reference.kind != "velocity_step":
        raise SpecError("compare runs the baselines on a design with a [target] and a velocity step reference")
    require_proof(d, "compare")
    truth = list(estimate_truth(d.design).values())
    runs = controller_runs(d, t_end)
    rows = {name: metrics(cols, truth, float(spec.target.dac_max)) for name, cols in runs.items()}
    table = table_markdown(rows, t_end, spec)
    names = list(rows)
    free, worst = rows[names[0]].chatter_rms_du, max(names[1:], key=lambda n: rows[n].chatter_rms_du)
    if free > 0:
        headline = f"chatter of {worst} / this design: {rows[worst].chatter_rms_du / free:.3g}"
    else:  # the design's DAC code never changed after the transient: no ratio to give
        headline = (f"chatter of {worst}: {rows[worst].chatter_rms_du:.3g} counts rms; this design: 0 "
                    f"(its command holds one DAC code after the {TRANSIENT_S:g} s transient)")  # fmt: skip
    json_of = Comparison(rows, table, headline, {}, t_end)
    files = {
        "comparison.md": table,
        "comparison.json": escape.json_text(json_of.as_dict()) + "\n",
        "comparison.png": png_bytes(figure(runs, spec)),
    }
    return Comparison(rows, table, headline, files, t_end)


def controller_runs(d: Derivation, t_end: float, progress: bool = True) -> dict[str, dict[str, np.ndarray]]:
    """The design and each baseline of its class in the same quantised loop: columns by controller, the design first."""
    spec = d.spec
    step = build_step(d.design)
    model = plants.get(spec.plant_class).model(spec)
    controllers = {"velocity_free (this design)": lambda: loop.DesignController(step)}
    controllers.update({b.title: b.controller for b in plants.get(spec.plant_class).baselines(d.design).values()})
    runs = {}
    for name, make in controllers.items():
        prog = Progress(f"compare: {name}", t_end, t_end * 0.03 if progress else 0.0)
        runs[name], _ = loop.run(make(), model, spec, t_end, every=1, progress=prog.update)
    return runs


def metrics(cols: dict[str, np.ndarray], truth: list[float], u_max: float) -> ControllerMetrics:
    """rms velocity error and chatter after the transient, saturated samples, estimate drift."""
    t = cols["t"]
    late = t >= TRANSIENT_S
    e = cols["x2"][late] - cols["r2"][late]
    du = np.diff(cols["u"][late])
    drift = None
    ests = [k for k in cols if k.startswith("est_")]
    if ests:
        i0 = int(np.argmax(late))
        drift = max(abs(float(cols[k][-1] - cols[k][i0])) / abs(tr) for k, tr in zip(ests, truth, strict=True))
    return ControllerMetrics(
        rms_velocity_error=float(np.sqrt(np.mean(e**2))),
        chatter_rms_du=float(np.sqrt(np.mean(du**2))),
        saturated_samples=int(np.sum(np.abs(cols["u_unsat"]) > u_max)),
        estimate_drift=drift,
    )


def table_markdown(rows: dict[str, ControllerMetrics], t_end: float, spec: Spec) -> str:
    """The comparison table (Markdown)."""
    t = spec.target
    loop_text = f"{t.rate_hz:g} Hz, floor encoder, DAC +-{t.dac_max}, {t_end:g} s"
    out = [
        f"| controller ({loop_text}) | rms x2 - r2 after "
        f"{TRANSIENT_S:g} s [counts/s] | chatter: rms of u[k] - u[k-1] [counts] | saturated samples | "
        f"estimate drift {TRANSIENT_S:g}-{t_end:g} s (max relative) |",
        "|---|---|---|---|---|",
    ]
    for name, m in rows.items():
        drift = "n/a (no estimates)" if m.estimate_drift is None else f"{m.estimate_drift:.3g}"
        rms, chatter, sat = m.rms_velocity_error, m.chatter_rms_du, m.saturated_samples
        out.append(f"| {name} | {rms:.3g} | {chatter:.3g} | {sat} | {drift} |")
    return "\n".join(out) + "\n"


def figure(runs: dict[str, dict[str, np.ndarray]], spec: Spec):  # noqa: ANN201 - a Figure
    """One plot: velocity error and command of every controller, one row each, the band and the saturation drawn.

    The title names what is compared (this design against each baseline, in the same quantised
    loop); each row's legend names its controller; the velocity error is clipped to +-25 of its unit
    (marked where data are left out) so that the band of the task stays readable.
    """
    from ..sim import asked
    from ..sim import plotkit as kit

    t_ = spec.target
    pu, uu = t_.position_unit, t_.u_unit
    vu = f"{pu}/s"
    wanted, _, _ = asked(spec, dict(plants.get(spec.plant_class).requirements(spec)))
    band = wanted.get("velocity_band")
    fig, axes = kit.figure(10, 2.3 * len(runs), len(runs), 2, sharex=True)
    for row, (controller, cols) in zip(axes, runs.items(), strict=True):
        t = cols["t"]
        e = cols["x2"] - cols["r2"]
        row[0].plot(t, kit.finite(e), lw=0.6, label=controller)
        if band is not None:
            late = t >= TRANSIENT_S  # where the comparison's metrics are taken
            kit.band(row[0], -band, band, "requirement", f"requirement |x2 - r2| <= {kit.number(band, vu)}",
                     center=np.zeros(int(np.sum(late))), t=t[late])  # fmt: skip
        row[0].set_ylim(-25, 25)
        peak = float(np.nanmax(np.abs(e))) if np.any(np.isfinite(e)) else 0.0
        if peak > 25:
            kit.clipped(row[0], -25, 25, peak, vu)
        kit.label(row[0], y=("x2 - r2", vu))
        row[1].plot(t, kit.finite(cols["u"]), lw=0.6, label=controller)
        kit.threshold(row[1], [t_.u_max, -t_.u_max], "saturation", f"saturation +-{kit.number(t_.u_max, uu)}")
        kit.label(row[1], y=("command u", uu))
        kit.legend(row[0])
        kit.legend(row[1])
    for ax in axes[-1]:
        ax.set_xlabel(kit.axis_text("t", "s"))
    names = list(runs)
    loop_text = f"{t_.rate_hz:g} Hz, floor encoder, DAC +-{t_.dac_max}"
    what = f"{names[0]} vs {len(names) - 1} baseline(s): {', '.join(names[1:])}"
    return kit.title(fig, f"{spec.name} in the same quantised loop ({loop_text}): {what}",
                     f"Left: velocity error (clipped to +-25 {vu}); right: the command. Metrics (comparison.md) are "
                     f"taken after {TRANSIENT_S:g} s, where the band is drawn.")  # fmt: skip
