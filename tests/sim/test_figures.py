"""Figures: estimates named by their parameter, one time label per column, no backend change, honest titles."""

import subprocess
import sys
from collections import Counter

import pytest

import adaptive_of as aof
from adaptive_of.spec.reader import DESIGNS_DIR


@pytest.fixture(scope="module")
def rotor_figures():
    return aof.simulate("cmg_rotor", mode="continuous", t_end=0.5).plot()


@pytest.fixture(scope="module")
def scalar_figures():
    return aof.simulate("scalar_stabilization", mode="continuous", t_end=2.0).plot()


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def test_rotor_estimates_name_their_parameters(rotor_figures):
    # The rotor's estimates stand for c/b, f/b and 1/b (report eq 4.21-4.23), in this order.
    fig = rotor_figures["estimates.png"]
    texts = _legend_texts(fig)
    for name in ("c/b", "f/b", "1/b"):
        assert any(name in t for t in texts), (name, texts)
    assert [ax.get_ylabel() for ax in fig.axes] == ["c/b [spec units]", "f/b [spec units]", "1/b [spec units]"]
    assert all(name in fig.get_suptitle() for name in ("c/b", "f/b", "1/b"))
    assert any("c/b" in t for t in _legend_texts(rotor_figures["report_figure.png"]))


def test_estimates_fall_back_to_the_parameter_name(scalar_figures):
    # The scalar class has no estimate_names: its estimates are of theta_1 and theta_2 (the spec's unknowns).
    unknowns = list(aof.load_spec("scalar_stabilization").unknowns)
    fig = scalar_figures["estimates.png"]
    assert [ax.get_ylabel() for ax in fig.axes] == [f"{u} [spec units]" for u in unknowns]
    texts = _legend_texts(fig)
    assert all(any(u in t for t in texts) for u in unknowns)
    assert not any("est_" in t for t in texts)


def _time_labels_per_column(fig) -> Counter:
    cols: Counter = Counter()
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        col = spec.colspan.start if spec is not None else 0
        cols.setdefault(col, 0)
        cols[col] += ax.get_xlabel() == "t [s]"
    return cols


@pytest.mark.parametrize("which", ["rotor_figures", "scalar_figures"])
def test_time_label_once_per_column(which, request):
    for name, fig in request.getfixturevalue(which).items():
        cols = _time_labels_per_column(fig)
        assert cols and all(n == 1 for n in cols.values()), (name, dict(cols))


def test_making_figures_keeps_the_backend_and_avoids_pyplot():
    # A fresh interpreter: the user's backend is chosen first, then the package makes and renders figures.
    code = (
        "import sys, matplotlib\n"
        "matplotlib.use('pdf')\n"
        "before = matplotlib.get_backend()\n"
        "import adaptive_of as aof\n"
        "from adaptive_of.sim import figures as plots\n"
        "figs = aof.simulate('scalar_stabilization', t_end=2.0).plot()\n"
        "assert all(plots.png_bytes(f).startswith(b'\\x89PNG') for f in figs.values())\n"
        "assert matplotlib.get_backend() == before == 'pdf', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("builtin", ["pendulum", "scalar_tracking"])
def test_user_spec_titles_claim_no_report_figure(builtin, tmp_path):
    # scalar_tracking as shipped reproduces a report figure; the same text under another name does not.
    text = (DESIGNS_DIR / f"{builtin}.toml").read_text().replace(f'name = "{builtin}"', 'name = "my_design"')
    path = tmp_path / "my_design.toml"
    path.write_text(text)
    traj = aof.simulate(str(path), mode="continuous", t_end=1.0)
    title = traj.plot()["report_figure.png"].get_suptitle()
    assert "my_design" in title and "report" not in title.lower(), title


def test_shipped_spec_title_names_its_report_figure():
    title = aof.simulate("scalar_tracking", mode="continuous", t_end=1.0).plot()["report_figure.png"].get_suptitle()
    assert "report Fig. 2.4" in title, title
