"""derivation.md: every symbol defined, the numbers listed, multi-line equations in an aligned environment."""

import re
import tomllib

import pytest

import adaptive_of as aof
from adaptive_of.core.sympy_bridge import to_sympy
from adaptive_of.output.report import markdown
from adaptive_of.spec.reader import DESIGNS_DIR

from ..conftest import ALL_BUILTINS  # the built-ins that design (attitude, two_link_arm exit 1)


@pytest.fixture(scope="module")
def derived():
    return {name: aof.derive(name) for name in ALL_BUILTINS}


def _section(md: str, title: str) -> str:
    m = re.search(rf"^## {title}\n(.*?)(?=^## |\Z)", md, flags=re.M | re.S)
    assert m, f"no section {title!r}"
    return m.group(1)


def _table(section: str) -> dict[str, list[str]]:
    """Rows of a Markdown table keyed by the backticked name in their second column."""
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) >= 3 and cells[1].startswith("`"):
            rows[cells[1].strip("`")] = cells
    return rows


def _names(exprs) -> set[str]:
    # x1[2] is an entry of the vector x1, which the section defines once
    return {str(s).split("[")[0] for e in exprs for s in e.free_symbols}


@pytest.mark.parametrize("name", ALL_BUILTINS)
def test_every_symbol_of_the_laws_and_V_is_defined(derived, name):
    d = derived[name]
    defined = _table(_section(markdown(d), "Symbols"))
    used = set()
    for law in d.design.laws():
        used |= _names(to_sympy([law.expr]))
    used |= _names(to_sympy([d.design.lyapunov.V, d.design.lyapunov.claimed + d.design.lyapunov.perturbation]))
    assert used, name
    assert used <= set(defined), sorted(used - set(defined))
    assert all(row[2] for row in defined.values())  # each with a meaning


def test_rotor_reference_jerk_is_defined_with_its_formula(derived):
    row = _table(_section(markdown(derived["cmg_rotor"]), "Symbols"))["r4"]
    # r4 = r3' of the critically damped reference (report eq 4.42): its formula uses omega_n, zeta, r3
    assert "jerk" in row[2] and "=" in row[2] and r"\omega_n" in row[2] and r"\zeta" in row[2]


def test_rotor_numbers_list_gains_and_parameters(derived):
    spec = tomllib.loads((DESIGNS_DIR / "cmg_rotor.toml").read_text())
    alpha, eta, lam = (spec["design"][k] for k in ("alpha", "eta", "lambda"))
    # report eq 4.26-4.27: kp = alpha (eta - alpha), kz = lambda - (eta - alpha)
    expected = {"kp": alpha * (eta - alpha), "kz": lam - (eta - alpha), "alpha": alpha, "eta": eta, "lambda": lam}
    expected |= {f"gamma_{i + 1}": g for i, g in enumerate(spec["design"]["gamma"])}
    expected["a"] = spec["plant"]["a"]
    rows = _table(_section(markdown(derived["cmg_rotor"]), "Numbers"))
    for key, value in expected.items():
        assert float(rows[key][2]) == pytest.approx(value, rel=1e-12), key
    assert expected["kp"] == 8 and expected["kz"] == 8  # the report's numbers


@pytest.mark.parametrize("name", ALL_BUILTINS)
def test_gains_are_numbers_in_every_design(derived, name):
    d = derived[name]
    rows = _table(_section(markdown(d), "Numbers"))
    for df in d.design.definitions:
        if df.kind == "gain":
            # the same gain from the SymPy form of its law, known numbers substituted
            (expr,) = to_sympy([d.design.expand(df.expr)])
            value = float(expr.subs({s: d.design.values[str(s)] for s in expr.free_symbols}))
            assert float(rows[df.name][2]) == pytest.approx(value, rel=1e-12), df.name
    for key, value in d.design.values.items():
        assert float(rows[key][2]) == pytest.approx(value, rel=1e-9), key


def _display_blocks(md: str) -> list[str]:
    return re.findall(r"\$\$(.*?)\$\$", md, flags=re.S)


@pytest.mark.parametrize("name", ALL_BUILTINS)
def test_multi_line_equations_are_aligned(derived, name):
    md = markdown(derived[name])
    blocks = _display_blocks(md)
    assert blocks
    plant = _display_blocks(_section(md, "Plant"))[0]
    assert r"\begin{aligned}" in plant and r"\end{aligned}" in plant and "&=" in plant
    for block in blocks:
        # a line break outside an environment (aligned, bmatrix) does not render in a $$ block
        bare = re.sub(r"\\begin\{(\w+)\}.*?\\end\{\1\}", "", block, flags=re.S)
        assert r"\\" not in bare, block
