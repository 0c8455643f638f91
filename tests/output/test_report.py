"""derivation.md: every symbol defined, the numbers listed, multi-line equations in an aligned environment."""

import math
import random
import re
import tomllib

import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.core.sympy_bridge import to_sympy
from adaptive_of.output.report import markdown
from adaptive_of.spec.reader import DESIGNS_DIR

from ..conftest import ALL_BUILTINS  # the built-ins that design (attitude, two_link_arm exit 1)


@pytest.fixture(scope="module")
def derived():
    return {name: aof.derive(name) for name in ALL_BUILTINS}


@pytest.fixture(scope="module")
def reports(derived):
    """derivation.md of every built-in, made once (its steps take a second or two each)."""
    return {name: markdown(d) for name, d in derived.items()}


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
def test_every_symbol_of_the_laws_and_V_is_defined(derived, reports, name):
    d = derived[name]
    defined = _table(_section(reports[name], "Symbols"))
    used = set()
    for law in d.design.laws():
        used |= _names(to_sympy([law.expr]))
    used |= _names(to_sympy([d.design.lyapunov.V, d.design.lyapunov.claimed + d.design.lyapunov.perturbation]))
    assert used, name
    assert used <= set(defined), sorted(used - set(defined))
    assert all(row[2] for row in defined.values())  # each with a meaning


def test_rotor_reference_jerk_is_defined_with_its_formula(reports):
    row = _table(_section(reports["cmg_rotor"], "Symbols"))["r4"]
    # r4 = r3' of the critically damped reference (report eq 4.42): its formula uses omega_n, zeta, r3
    assert "jerk" in row[2] and "=" in row[2] and r"\omega_n" in row[2] and r"\zeta" in row[2]


def test_rotor_numbers_list_gains_and_parameters(reports):
    spec = tomllib.loads((DESIGNS_DIR / "cmg_rotor.toml").read_text())
    alpha, eta, lam = (spec["design"][k] for k in ("alpha", "eta", "lambda"))
    # report eq 4.26-4.27: kp = alpha (eta - alpha), kz = lambda - (eta - alpha)
    expected = {"kp": alpha * (eta - alpha), "kz": lam - (eta - alpha), "alpha": alpha, "eta": eta, "lambda": lam}
    expected |= {f"gamma_{i + 1}": g for i, g in enumerate(spec["design"]["gamma"])}
    expected["a"] = spec["plant"]["a"]
    rows = _table(_section(reports["cmg_rotor"], "Numbers"))
    for key, value in expected.items():
        assert float(rows[key][2]) == pytest.approx(value, rel=1e-12), key
    assert expected["kp"] == 8 and expected["kz"] == 8  # the report's numbers


@pytest.mark.parametrize("name", ALL_BUILTINS)
def test_gains_are_numbers_in_every_design(derived, reports, name):
    d = derived[name]
    rows = _table(_section(reports[name], "Numbers"))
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
def test_multi_line_equations_are_aligned(reports, name):
    md = reports[name]
    blocks = _display_blocks(md)
    assert blocks
    plant = _display_blocks(_section(md, "Plant"))[0]
    assert r"\begin{aligned}" in plant and r"\end{aligned}" in plant and "&=" in plant
    for block in blocks:
        # a line break outside an environment (aligned, bmatrix) does not render in a $$ block
        bare = re.sub(r"\\begin\{(\w+)\}.*?\\end\{\1\}", "", block, flags=re.S)
        assert r"\\" not in bare, block


# --- derivation.md as a derivation a student can follow (issue 35) ------------------------------------
# Each check below builds its expected expressions from the report's own equations, written here by hand
# (Ch. 2: s = x2 + alpha x1 - zdot, N_i = gamma_i s phi_i; Ch. 4: sbar = -r2 + alpha e1 - zdot, s = x2 + sbar,
# N_i = gamma_i s phi_i with sign(b) = +1), and compares them with the text the report prints.

_NAMES = ("x1", "x2", "z", "zdot", "e1", "r1", "r2", "r3", "s", "alpha", "eta", "lambda", "a", "c", "f", "theta_2",
          "theta_tilde_1", "theta_tilde_2", "theta_tilde_3")  # fmt: skip
_SYMS = {n: sp.Symbol(n) for n in _NAMES}


def _text(md: str, key: str) -> sp.Expr:
    """The expression the report prints as ``Text: `key = ...` `` (its first occurrence), in SymPy."""
    m = re.search(rf"Text: `{re.escape(key)} = ([^`]+)`", md)
    assert m, f"no text form of {key}"
    local = dict(_SYMS) | {"lncosh": lambda u: sp.log(sp.cosh(u)), "lam": _SYMS["lambda"]}
    local |= {f"gamma_{i}": sp.Symbol(f"gamma_{i}") for i in (1, 2, 3)}
    return sp.sympify(re.sub(r"\blambda\b", "lam", m.group(1)), locals=local)  # lambda: a Python keyword


def _same(a: sp.Expr, b: sp.Expr) -> bool:
    """a == b: by expansion, else at five random points to 40 digits (tanh against ln cosh's derivative)."""
    d = sp.expand(a - b)
    if d == 0:
        return True
    syms = sorted(d.free_symbols, key=str)
    rng = random.Random(7)
    for _ in range(5):
        point = {v: sp.Rational(rng.randint(-900, 900), 1000) + sp.Rational(1, 7) for v in syms}
        if abs(sp.N(d.subs(point), 40)) > 1e-25 * (1 + abs(sp.N(a.subs(point), 40))):
            return False
    return True


def _scalar_ch2(regressor_1):
    x1, x2, z, alpha, eta, lam = (_SYMS[k] for k in ("x1", "x2", "z", "alpha", "eta", "lambda"))
    zdot = eta * x1 - lam * z  # report eq 2.16
    s = x2 + alpha * x1 - zdot  # eq 2.21 (stabilization)
    xhat2 = -alpha * x1 + zdot  # eq 2.28
    g1, g2 = sp.Symbol("gamma_1"), sp.Symbol("gamma_2")
    return [g1 * s * regressor_1, g2 * s * xhat2]  # eq 2.30-2.31


def _rotor_ch4():
    x1, x2, z, r1, r2, r3, alpha, eta, lam, a = (_SYMS[k] for k in ("x1", "x2", "z", "r1", "r2", "r3", "alpha", "eta",
                                                                      "lambda", "a"))  # fmt: skip
    e1 = x1 - r1
    zdot = eta * e1 - lam * z  # eq 4.12
    sbar = -r2 + alpha * e1 - zdot  # eq 4.18
    s = x2 + sbar  # eq 4.17
    kp, kz = alpha * (eta - alpha), lam - (eta - alpha)  # eq 4.26-4.27
    w = kp * e1 + kz * zdot - r3
    gs = [sp.Symbol(f"gamma_{i}") for i in (1, 2, 3)]
    return [gs[0] * s * sbar, gs[1] * s * sp.tanh(a * sbar), gs[2] * s * w]  # eq 4.32-4.34, b > 0


BETA_CASES = {
    "pendulum": lambda: _scalar_ch2(sp.sin(_SYMS["x1"])),
    "pendulum_eq": lambda: _scalar_ch2(sp.Rational(981, 100) * sp.sin(_SYMS["x1"])),  # g = 9.81 known
    "cmg_rotor": _rotor_ch4,
}


@pytest.mark.parametrize("name", sorted(BETA_CASES))
def test_each_estimate_shows_the_integral_that_built_beta(reports, name):
    md = reports[name]
    section = _section(md, r"How each estimate was built \(Immersion and Invariance\)")
    needs = BETA_CASES[name]()
    x1, x2 = _SYMS["x1"], _SYMS["x2"]
    ref = _SYMS["r1"] if name == "cmg_rotor" else 0
    assert section.count("### Estimate ") == len(needs)
    for i, N in enumerate(needs, 1):
        assert _same(_text(section, f"N_{i}"), N), i
        g = sp.diff(N, x2)  # the velocity part, computed here
        assert _same(_text(section, f"g_{i}"), g), i
        beta = _text(section, f"beta_{i}")
        # beta is the integral of g over the position error from 0, the other signals held
        assert _same(sp.diff(beta, x1), g) and _same(beta.subs(x1, ref), 0), (i, beta)
        assert x2 not in beta.free_symbols
    for step in ("1. What V-dot needs", "2. Its velocity part", "3. The integral over the position error",
                 r"\int_0^", "4. Checked", "5. The update law"):  # fmt: skip
        assert step in section, step
    assert "FAILS" not in section and "not shown" not in section


def test_v_dot_is_reduced_to_the_closed_form(reports):
    s, x1, zdot, alpha, eta, th2 = (_SYMS[k] for k in ("s", "x1", "zdot", "alpha", "eta", "theta_2"))
    t1, t2, t3 = _SYMS["theta_tilde_1"], _SYMS["theta_tilde_2"], _SYMS["theta_tilde_3"]
    # pendulum (Ch. 2): s' = -(eta - alpha - theta_2) s - theta_tilde_1 sin x1 - theta_tilde_2 xhat2
    md = _section(reports["pendulum"], "V-dot, step by step")
    expected = -(eta - alpha - th2) * s - t1 * sp.sin(x1) - t2 * (-alpha * x1 + zdot)
    assert _same(_text(md, "s'"), expected)
    assert _same(_text(md, "V'"), -(eta - alpha - th2) * s**2)
    assert md.count("sum 0") == 2 and "NOT" not in md
    # cmg_rotor (Ch. 4): V' = -(eta - alpha + c) s^2 - f s (tanh(a sbar) + tanh(a x2)), sbar = -r2 + alpha e1 - zdot
    md = _section(reports["cmg_rotor"], "V-dot, step by step")
    e1, r2, a, c, f, x2 = (_SYMS[k] for k in ("e1", "r2", "a", "c", "f", "x2"))
    sbar = -r2 + alpha * e1 - zdot
    v_dot = _text(md, "V'")
    assert _same(v_dot, -(eta - alpha + c) * s**2 - f * s * (sp.tanh(a * sbar) + sp.tanh(a * x2))), v_dot
    assert md.count("sum 0") == 3 and "NOT" not in md
    for step in ("1. The chain rule", "2. Each part's rate", "3. Substituted and expanded", "4. What remains"):
        assert step in md
    assert t3 in _text(md, "s'").free_symbols


@pytest.mark.parametrize("name", ["pendulum", "cmg_rotor", "pendulum_eq"])
def test_the_sign_argument_states_its_lemmas(reports, name):
    md = _section(reports[name], r"Why V-dot <= 0 \(the sign argument\)")
    assert "**Lemma 1 (a negative square).**" in md
    if name == "cmg_rotor":
        assert "**Lemma 2 (the tanh sector).**" in md and r"\sinh(A + B)/(\cosh A \cosh B)" in md
    assert "(holds)" in md


def _cells(md: str, title: str) -> dict[str, str]:
    m = re.search(rf"^### {re.escape(title)}\n(.*?)(?=^#|\Z)", md, flags=re.M | re.S)
    assert m, title
    out = {}
    for line in m.group(1).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 2 and not set(cells[0]) <= set("-"):
            out[cells[0].strip("`")] = cells[1:]
    return out


@pytest.mark.parametrize("name", ["pendulum", "cmg_rotor", "pendulum_eq"])
def test_the_numbers_tables_hold_the_spec_s_values(reports, name):
    md = reports[name]
    spec = tomllib.loads((DESIGNS_DIR / f"{name}.toml").read_text())  # the TOML itself, not the reader
    unknowns = {row[0].replace("\\", ""): row[1:] for row in _cells(md, "The unknown parameters").values()}
    for key, u in spec["unknowns"].items():
        # an equations spec's unknowns are estimated as written (p) or negated (-d, of a damping term -d x2)
        flip = f"-{key}" in unknowns
        lower, upper, sign, true = unknowns[f"-{key}" if flip else key]
        k = -1.0 if flip else 1.0
        assert float(true) == pytest.approx(k * u["true"], rel=1e-12), key
        # a known sign is a bound at 0 (the spec format: sign = "positive" means lower = 0)
        lo = u.get("lower", 0.0 if u.get("sign") == "positive" else None)
        hi = u.get("upper", 0.0 if u.get("sign") == "negative" else None)
        if flip:
            lo, hi = (None if hi is None else -hi), (None if lo is None else -lo)
        for got, want in ((lower, lo), (upper, hi)):
            assert (got == "-") if want is None else float(got) == pytest.approx(want, rel=1e-12), (key, got)
        assert sign == u.get("sign", "-"), key
    initial = _cells(md, "Initial conditions")
    for key, value in spec["initial"].items():
        assert initial[key][0] == (str([float(v) if v != int(v) else int(v) for v in value]).replace("'", "")
                                   if isinstance(value, list) else f"{value:g}"), key  # fmt: skip
    t = spec["target"]
    pos_unit = t.get("position_unit", "counts")
    assert initial["x1"][1] == pos_unit and initial["x2"][1] == f"{pos_unit}/s"
    units = _cells(md, "Units")
    assert units["command u"] == [t.get("u_unit", "counts")] and units["position x1"] == [pos_unit]
    target = _cells(md, "The target: rate, encoder, DAC")
    assert float(target["sample rate"][0].split()[0]) == pytest.approx(t["rate_hz"])
    assert float(target["sample period"][0].split()[0]) == pytest.approx(1.0 / t["rate_hz"])
    per_unit = t["counts_per_rev"] / (2 * math.pi) if pos_unit == "rad" else 1.0
    assert float(target[f"counts per {pos_unit}"][0]) == pytest.approx(per_unit, rel=1e-9)
    dac = t.get("dac_max", 32767)
    assert float(target["one DAC code"][0].split()[0]) == pytest.approx(t["u_max"] / dac, rel=1e-9)
    assert f"+-{dac} codes" in target["DAC full scale"][0]
    assert target["encoder"][0] == f"{t['counts_per_rev']} counts per revolution"


def test_a_run_links_every_figure_it_wrote(tmp_path):
    r = aof.run_all("scalar_stabilization", t_end=1.0)
    md = r.files["derivation.md"]
    pngs = sorted(k for k in r.files if k.endswith(".png"))
    assert pngs and all(f"]({p})" in md for p in pngs)
