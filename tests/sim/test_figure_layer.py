"""The figure test layer: every plot function on every built-in, checked on the figure objects.

Each figure must have a title, every panel's axes ``quantity [unit]`` (u in ``[target] u_unit``),
each legend entry once and the legend off the data, a clipped panel marked clipped, and the
thresholds its run has: the saturation where the actuator saturates, the requirements where they
are asked, the certified bounds of a quantised run with a certificate. On main before this layer:
the compare title named the last baseline only, maglev's two estimates had one legend text, u
read "[plant unit]".
"""

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

import adaptive_of as aof
from adaptive_of.experiments import comparison
from adaptive_of.sim import RequirementResult
from adaptive_of.sim import figures as plots
from adaptive_of.sim import plotkit as kit

from ..conftest import ALL_BUILTINS
from ..figure_checks import legend_texts, overlaps, problems, threshold_kinds

T_END = 0.5  # the figures' conventions do not depend on the run's length


@pytest.fixture(scope="module")
def runs():
    """Per built-in: its derivation, a continuous run and (with a [target]) a discrete one, with summaries."""
    out = {}
    for name in ALL_BUILTINS:
        d = aof.derive(name)
        trajs = [aof.simulate(d, "continuous", T_END)]
        if d.spec.target is not None:
            trajs.append(aof.simulate(d, "discrete", T_END))
        out[name] = (d, [(t, t.summary()) for t in trajs])
    return out


def _u_axes(fig: Figure) -> list:
    return [ax for ax in fig.axes if ax.get_ylabel().startswith(("control u", "command u"))]


@pytest.mark.parametrize("name", ALL_BUILTINS)
def test_every_figure_of_every_built_in_reads_in_its_units(runs, name):
    d, trajs = runs[name]
    target = d.spec.target
    for traj, summary in trajs:
        figs = plots.figures(traj, summary)
        assert set(figs) >= {"states.png", "errors.png", "control.png", "lyapunov.png", "report_figure.png"}
        for fname, fig in figs.items():
            assert problems(fig) == [], (traj.mode, fname)
        u_axes = _u_axes(figs["control.png"])
        assert u_axes, "the control figure has a u axis"
        if target is not None:
            labels = [ax.get_ylabel() for ax in u_axes]
            assert all(lab.endswith(f"[{target.u_unit}]") for lab in labels), labels
            assert "saturation" in threshold_kinds(figs["control.png"])
        asked = {r.requirement for r in summary.requirements}
        if asked & {"position_band", "position_band_counts", "velocity_band", "settling_time"}:
            assert "requirement" in threshold_kinds(figs["errors.png"]), (traj.mode, asked)
        if "peak_command" in asked:
            assert "requirement" in threshold_kinds(figs["control.png"])
        if traj.truth:
            assert "truth" in threshold_kinds(figs["estimates.png"])
            texts = [t for ax in figs["estimates.png"].axes for t in legend_texts(ax) if t.startswith("estimate")]
            assert len(set(texts)) == len(texts) == len(traj.truth), texts  # maglev: kappa_1/b and 1/b differ
    if len(trajs) > 1:
        fig = plots.modes_figure([t for t, _ in trajs], [s for _, s in trajs])
        assert problems(fig) == []
        assert " vs " in fig._suptitle.get_text()
        assert "saturation" in threshold_kinds(fig)


def test_maglev_s_estimates_are_told_apart(runs):
    d, trajs = runs["maglev"]
    traj = trajs[0][0]
    labels = plots.estimate_labels(traj)
    assert len(set(labels.values())) == len(labels) == 2, labels


def test_a_run_without_excitation_says_why_its_estimates_do_not_converge(runs):
    # the pendulum at its set-point: no persistent excitation (the run's measure), so the estimates stay
    # where the error vanished; the estimates' panel says so, in the run's numbers
    _, trajs = runs["pendulum"]
    traj, summary = trajs[-1]
    pe = summary.excitation
    assert pe["measure"] <= pe["threshold"]
    fig = plots.estimates_figure(traj, summary)
    notes = [t.get_text().replace("\n", " ") for ax in fig.axes for t in ax.texts if t.get_gid() == "note"]
    assert any("no persistent excitation" in n and f"{pe['measure']:.3g}" in n for n in notes), notes


def test_legends_and_notes_cover_no_panel_once_laid_out(runs):
    # rendered: legends and notes stand beside the panels, never on one (every figure kind, two designs)
    for name in ("pendulum", "cmg_rotor"):
        _, trajs = runs[name]
        traj, summary = trajs[-1]
        for fname, fig in plots.figures(traj, summary).items():
            assert overlaps(fig) == [], (name, fname)
        assert overlaps(plots.modes_figure([t for t, _ in trajs], [s for _, s in trajs])) == []


def test_the_comparison_names_every_controller_and_draws_band_and_saturation(runs):
    d, _ = runs["cmg_rotor"]
    cols = comparison.controller_runs(d, 1.0, progress=False)
    fig = comparison.figure(cols, d.spec)
    title = fig._suptitle.get_text().replace("\n", " ")
    assert all(name in title for name in cols), title  # on main: only the last baseline's name
    assert " vs " in title and "baseline" in title
    assert problems(fig) == []
    assert {"saturation", "requirement"} <= threshold_kinds(fig)
    assert all(ax.get_ylabel() == "command u [counts]" for ax in fig.axes[1::2])
    assert overlaps(fig) == []


def test_the_checks_can_fail():
    # a figure with every fault the layer exists to prevent: each is named
    fig = Figure()
    ax, ax2 = fig.subplots(2, 1)
    t = np.linspace(0, 1, 50)
    ax.plot(t, 10 * t, label="u")
    ax.plot(t, t, label="u")
    ax.set_ylabel("control u [plant unit]")
    ax.set_ylim(0, 1)
    ax.legend()
    ax2.plot(t, t)
    ax2.set_ylabel("x1")
    found = "\n".join(problems(fig))
    for fault in ("no title", "a unit that says nothing", "legend entries twice", "legend on the data",
                  "no 'clipped' mark", "y axis without 'quantity [unit]'", "bottom x axis without"):  # fmt: skip
        assert fault in found, (fault, found)
    fig2 = Figure(figsize=(4, 3))
    ax = fig2.subplots()
    ax.plot(t, t, label="a very long legend entry that stands on the data")
    ax.legend(loc="center")
    assert overlaps(fig2)
    kit.title(fig2, "t")
    assert "no title" not in problems(fig2)


def test_the_tuning_cost_is_never_negative_and_its_figure_says_what_it_is():
    from adaptive_of.experiments import tuning

    def summary(*pairs):
        reqs = tuple(RequirementResult("position_band_counts", lim, "counts", m, "holds" if m <= lim else "fails", "")
                     for lim, m in pairs)  # fmt: skip
        return SimpleNamespace(diverged=False, requirements=reqs)

    # below the limit: only the tie-break 1e-3 measured/limit (on main: 1e-3 ln(0.5) < 0); above: ln(ratio) + 1e-3
    assert tuning._cost([summary((2.0, 1.0))]) == (pytest.approx(1e-3 * 0.5), 1)
    assert tuning._cost([summary((2.0, 4.0))]) == (pytest.approx(np.log(2.0) + 1e-3), 0)
    assert tuning._cost([summary((2.0, 0.0))])[0] >= 0.0
    history = tuple(tuning.TuningStep(i, c, True, c < 0.01) for i, c in enumerate((3.0, 0.7, 0.002)))
    fig = tuning.convergence_figure(SimpleNamespace(design="slow", evaluations=3, wall_s=4.0, history=history))
    assert problems(fig) == []
    assert "cost = sum over the runs and requirements of max(0, ln(measured/limit))" in fig._supxlabel.get_text()
    assert fig.axes[0].get_ylabel() == "cost [1]"
