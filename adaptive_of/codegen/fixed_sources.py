"""The C of the fixed-point step: the integer law, its tables and the embedded API, from the template files.

Everything structural (functions, loops, optional blocks) is in ``templates/fixed/``; the one C
form of each kind of integer statement is a line of ``templates/fixed/statements.tmpl``. What
Python does is fill them: a node's operands, shift amounts and constants, in the order of the law.
"""

from __future__ import annotations

import math
import re
from string import Template

from ..core import escape
from ..spec import Spec
from . import layout
from .fixed_law import FixedLaw, Node, Term
from .fixed_step import FRAC_BITS, FixedStep
from .sources import TEMPLATES, Generated, abi_sizes, banner, nu_macro, render, sim_files, struct_text
from .step import OUTPUTS

_STATEMENTS: dict[str, Template] | None = None


def statements() -> dict[str, Template]:
    """The statement forms of ``templates/fixed/statements.tmpl``, by name."""
    global _STATEMENTS
    if _STATEMENTS is None:
        out = {}
        for line in (TEMPLATES / "fixed" / "statements.tmpl").read_text(encoding="utf-8").splitlines():
            if not line.strip() or line.startswith("#"):
                continue
            name, text = line.split(":", 1)
            out[name.strip()] = Template(text.strip())
        _STATEMENTS = out
    return _STATEMENTS


def _st(form: str, **values: object) -> str:
    return statements()[form].substitute({k: str(v) for k, v in values.items()})


def _int(v: int) -> str:
    """An int32 literal (the most negative one written as an expression)."""
    if v == -(2**31):
        return "(-2147483647 - 1)"
    return str(int(v))


def _i64(v: int) -> str:
    if v == -(2**63):
        return "(-INT64_C(9223372036854775807) - 1)"
    return f"INT64_C({int(v)})"


def _var(slot: int) -> str:
    return f"a{slot:02d}"


def _term(t: Term) -> str | None:
    """A term's C (None: a shift past the word, which rounds to exactly 0)."""
    a = _var(t.slot)
    if t.shift == 0:
        text = _st("term", a=a)
    elif t.shift < 0:
        text = _st("term_left", a=a, m=1 << -t.shift)
    elif t.floor:
        text = _st("term_floor", a=a, s=min(t.shift, 31))  # floor of a 32-bit value past bit 31: its sign
    elif t.shift >= 32:
        return None
    else:
        text = _st("term_round", a=a, h=1 << (t.shift - 1), s=t.shift)
    return text


def _shifted(kernel: str, node: Node, p: str, **kw: object) -> str:
    """A product kernel's statement, with its rounding shift (floored where the plan says so) when it has one."""
    o = _var(node.slot)
    if node.shift == 0:
        return _st(kernel, o=o, p=p, **kw)
    if node.shift >= 32:
        raise ValueError(f"a shift of {node.shift} after {kernel}")
    if node.floor:
        return _st(f"{kernel}_floor", o=o, p=p, s=node.shift, **kw)
    return _st(f"{kernel}_round", o=o, p=p, h=1 << (node.shift - 1), s=node.shift, **kw)


def node_statement(law: FixedLaw, node: Node, p: str) -> str:
    """The C statement of one node, with its format and proven range as a comment."""
    o = _var(node.slot)
    k = node.kind
    if k == "input":
        text = _st("input", o=o, arg="y" if node.arg[0] == 0 else "xc", j=node.arg[1])
    elif k == "lin":
        parts = []
        for t in node.terms:
            tt = _term(t)
            if tt is not None:
                parts.append(("-" if t.sign < 0 else "+", tt))
        if node.const:
            parts.append(("-" if node.const < 0 else "+", _int(abs(node.const))))
        if not parts:
            expr = "0"
        else:
            first_sign, first = parts[0]
            expr = ("-" if first_sign == "-" else "") + first
            for sign, tt in parts[1:]:
                expr += f" {sign} {tt}"
        text = _st("lin", o=o, expr=expr)
    elif k == "mulhi":
        b = _var(node.args[1]) if len(node.args) > 1 else _int(node.const)
        text = _shifted("mulhi", node, p, a=_var(node.args[0]), b=b)
    elif k == "sqhi":
        text = _shifted("sqhi", node, p, a=_var(node.args[0]))
    elif k == "mulc":
        text = _mulc(law, node, p)
    elif k == "abs":
        text = _st("abs", o=o, a=_var(node.args[0]))
    elif k in ("min", "max"):
        ta = _term(node.terms[0]) or "0"
        tb = (_term(node.terms[1]) or "0") if len(node.terms) > 1 else _int(node.const)
        text = _st(k, o=o, ta=ta, tb=tb)
    elif k == "func":
        ta = _term(node.terms[0]) or "0"
        text = _st("func", o=o, p=p, name=node.table, ta=ta)
    else:
        raise ValueError(f"no C form for a {k} node")
    lo, hi = node.raw[0] * 2.0**-node.frac, node.raw[1] * 2.0**-node.frac
    return f"{text} /* Q{node.frac} [{lo:.6g}, {hi:.6g}] */"


def _mulc(law: FixedLaw, node: Node, p: str) -> str:
    """round(a m / 2^s) exactly: in one product where it fits 32 bits, else from the halves of a."""
    o, a, m, s = _var(node.slot), _var(node.args[0]), node.const, node.shift
    if s <= 0:
        return _st("mulc_exact", o=o, a=a, m=_int(m * (1 << -s)))
    if _arg_magnitude(law, node) * abs(m) + (1 << (s - 1)) <= 2**31 - 1:
        return _st("mulc_fits", o=o, a=a, m=_int(m), h=1 << (s - 1), s=s)
    if s <= 16:
        return _st("mulc_lo", o=o, p=p, a=a, m=_int(m), s=s)
    return _st("mulc_hi", o=o, p=p, a=a, m=_int(m), s=s)


def _arg_magnitude(law: FixedLaw, node: Node) -> int:
    """The largest |raw| of a node's first operand: the latest node before it that wrote the slot."""
    i = law.nodes.index(node)
    for prev in reversed(law.nodes[:i]):
        if prev.slot == node.args[0]:
            return max(-prev.raw[0], prev.raw[1])
    raise ValueError("an operand never written")


def table_text(law: FixedLaw, name: str, p: str) -> str:
    """One table's coefficients and its evaluation (``templates/fixed/table.c.tmpl``)."""
    from .fixed_law import table_error

    t = law.tables[name]
    rows = ",\n".join("  {" + ", ".join(_int(c) for c in row) + "}" for row in t.coeffs)
    horner = []
    for j in range(t.degree - 1, -1, -1):
        s = t.coeff_frac[j + 1] - t.coeff_frac[j]
        mul = f"{p}_mulhi(acc, u)"
        if s > 0:
            mul = f"(({mul} + {1 << (s - 1)}) >> {s})"
        elif s < 0:
            mul = f"({mul} * {1 << -s})"
        horner.append("  " + _st("horner", mul=mul, p=p, name=name, j=j))
    out_lo, out_hi = table_clamp(t)
    eps = table_error(t)
    lo, hi = t.lo * 2.0**-t.x_frac, t.hi * 2.0**-t.x_frac
    return render(
        "fixed/table.c.tmpl",
        p=p,
        name=name,
        x_frac=t.x_frac,
        doc=f"argument clamped to [{lo:.6g}, {hi:.6g}], value in [{t.f_range[0]:.6g}, {t.f_range[1]:.6g}]",
        segments=t.segments,
        K=t.K,
        width=f"{2.0 ** (t.K - t.x_frac):g}",
        degree=t.degree,
        fracs=", ".join(str(f) for f in t.coeff_frac),
        error=f"{eps:.3g}",
        approx=f"{t.approx_error:.3g}",
        tail=f"{t.tail_error:.3g}",
        horner="\n".join(horner),
        ncoef=t.degree + 1,
        rows=rows,
        lo=_int(t.lo),
        hi=_int(t.hi),
        mask=(1 << t.K) - 1,
        ushift=31 - t.K,
        out_lo=_int(out_lo),
        out_hi=_int(out_hi),
        offset=_st(
            "table_offset" if t.hi - t.lo <= 2**31 - 1 else "table_offset_wide", lo=_int(t.lo), span=t.hi - t.lo
        ),  # fmt: skip
    ).rstrip("\n")


def table_clamp(t) -> tuple[int, int]:  # noqa: ANN001 - an elementary.Table
    """The raw range a table's value is clamped to: its function's range widened by its whole error."""
    from .fixed_law import table_error

    eps = table_error(t)
    lo = math.floor((t.f_range[0] - eps) * 2.0 ** t.coeff_frac[0]) - 1
    hi = math.ceil((t.f_range[1] + eps) * 2.0 ** t.coeff_frac[0]) + 1
    return max(lo, -(2**31) + 1), min(hi, 2**31 - 1)


def law_text(fx: FixedStep, spec: Spec) -> tuple[str, str]:
    """``<p>_law.c`` and ``<p>_law.h``: the integer law, its kernels and tables."""
    law, step = fx.law, fx.step
    p = step.prefix
    name = f"{p}_law"
    written = sorted({n.slot for n in law.nodes})
    decls = "\n".join(f"  int32_t {_var(s)};" for s in written)
    pending = sorted(
        ((o.after, k, j, o) for k, row in enumerate(law.outputs) for j, o in enumerate(row) if o is not None),
        key=lambda t: (t[0], t[1], t[2]),
    )
    lines, q = [], 0

    def flush(upto: int) -> None:
        nonlocal q
        while q < len(pending) and pending[q][0] <= upto:
            _, k, j, o = pending[q]
            value = _var(o.slot) if o.slot is not None else _int(o.const)
            field_name = OUTPUTS[k]
            if field_name == "dr1":
                lines.append("  " + _st("output_one", name=field_name, a=value))
            else:
                lines.append("  " + _st("output", name=field_name, j=j, a=value))
            q += 1

    for i, node in enumerate(law.nodes):
        flush(i)
        lines.append("  " + node_statement(law, node, p))
    flush(len(law.nodes))
    tables = "\n\n".join(table_text(law, n, p) for n in sorted(law.tables))
    fields = []
    for k, out_name in enumerate(OUTPUTS):
        row = law.outputs[k]
        if all(o is None for o in row) and out_name in ("xc_lo", "xc_hi"):
            continue
        fr = ", ".join(str(o.frac) if o is not None else "0" for o in row) or "none"
        if out_name == "dr1":
            fields.append(
                f"  int32_t dr1; /* Q{row[0].frac if row and row[0] else 0}: the reference's advance, counts */"
            )
        else:
            fields.append(f"  int32_t {out_name}[{max(len(row), 1)}]; /* Q{{{fr}}} */")
    values = {
        "banner": banner(spec, fx.real),
        "name": name,
        "NAME": re.sub(r"[^A-Za-z0-9]", "_", name).upper(),
        "p": p,
        "P": p.upper(),
        "real": fx.real,
        "ny": step.ny,
        "nx": step.nx,
        "y_doc": "the position error, counts" if step.r1_tracked else "the positions, counts",
        "xc_doc": escape.c_comment(", ".join(step.state_names)),
    }
    header = render("fixed/law.h.tmpl", fields="\n".join(fields), **values)
    code = render(
        "fixed/law.c.tmpl",
        kernels=render("fixed/kernels.c.tmpl", p=p).rstrip("\n"),
        tables=tables,
        declarations=decls,
        statements="\n".join(lines),
        w=fx.word - 1,
        word=fx.word,
        **values,
    )
    return code, header


def _out_words(law: FixedLaw) -> int:
    """int32 words of the law's output struct (every field an int32 array: no padding)."""
    n = 0
    for k, name in enumerate(OUTPUTS):
        row = law.outputs[k]
        if name in ("xc_lo", "xc_hi") and all(o is None for o in row):
            continue
        n += 1 if name == "dr1" else max(len(row), 1)
    return n


def _state_fields(fx: FixedStep) -> list[layout.Field]:
    step = fx.step
    P, ny, nx = step.prefix.upper(), step.ny, step.nx
    nest, nbeta = len(step.est_names), step.function.size1_out("beta")
    f = layout.field
    return [
        f("int64_t", "position", "unwrapped encoder positions, counts", f"{P}_NY", ny),
        f("int64_t", "r1_int", "position reference: integer counts ..."),
        f("int64_t", "xc", f"{escape.c_comment(', '.join(step.state_names))}: accumulators, Q {P}_XC_FRAC", f"{P}_NX",
          nx),  # fmt: skip
        f("int32_t", "last_counts", "last raw counter values", f"{P}_NY", ny),
        f("uint32_t", "counter_mask", f"{P}_COUNTER_MASK, or set after init"),
        f("uint32_t", "started", "0 until the first sample"),
        f("uint32_t", "fault", f"{P}_FAULT_* bits, latched until init"),
        f("uint32_t", "r1_frac", "... plus r1_frac / 2^32"),
        f("uint32_t", "saturated", "samples whose inputs the step saturated at the envelope"),
        f("int32_t", "u", f"commands before saturation, Q{fx.u_frac} DAC counts, last sample", nu_macro(step),
          step.nu),
        f("int32_t", "est", f"theta_hat_i + beta_i, Q {P}_EST_FRAC, last sample", f"{P}_NEST" if nest else 1,
          max(nest, 1)),
        f("int32_t", "beta", f"beta_i, Q {P}_BETA_FRAC, last sample", f"{P}_NBETA" if nbeta else 1, max(nbeta, 1)),
    ]  # fmt: skip


def _work_text(fx: FixedStep) -> str:
    return render("fixed/work.h.tmpl", P=fx.step.prefix.upper(), p=fx.step.prefix).rstrip("\n")


def struct_sizes_fixed(fx: FixedStep) -> dict[str, dict[str, int]]:
    """sizeof state and work under each ABI of :data:`layout.ABIS`."""
    words = fx.step.ny + fx.step.nx + _out_words(fx.law)
    return {a.name: {"state": layout.size_of(_state_fields(fx), a), "work": 4 * words} for a in layout.ABIS}


def _list(values: list[int] | tuple[int, ...]) -> str:
    return ", ".join(str(v) for v in values) or "0"


def api_header_fixed(fx: FixedStep, spec: Spec) -> str:
    """``<p>.h`` in q31: the API, the formats, the proven bounds in its comment."""
    from .sources import _macro  # noqa: PLC2701 - the one macro spelling of the module

    step = fx.step
    P, p = step.prefix.upper(), step.prefix
    target = spec.target
    sizes = struct_sizes_fixed(fx)
    fault_domain = ""
    if step.domain is not None:
        fault_domain = render("domain_fault.h.tmpl", P=P, lo=step.domain[0], hi=step.domain[1]).rstrip("\n")
    dxc = fx.errors["dxc"]
    return render(
        "fixed/controller.h.tmpl",
        banner=banner(spec, fx.real),
        P=P,
        p=p,
        real=fx.real,
        rate_doc=f"{target.rate_hz:g} times a second",
        NU=nu_macro(step),
        u_frac=fx.u_frac,
        envelope_source=escape.c_comment(fx.ranges.source or "the ranges given"),
        y_clamp="; ".join(f"{a}, {b}" for a, b in fx.y_clamp),
        u_bound=f"{max(fx.errors['u_sat']):.3g}",
        dxc_bounds=escape.c_comment(", ".join(f"{n} {b:.3g}" for n, b in zip(step.state_names, dxc, strict=True))),
        **abi_sizes(sizes),
        nx=step.nx,
        ny=step.ny,
        xc_doc=escape.c_comment(", ".join(step.state_names)),
        ny_doc="measured positions (encoder counters)" + (" and commands" if step.nu == step.ny else ""),
        nu_define="" if step.nu == step.ny else render("nu_define.h.tmpl", P=P, nu=step.nu).rstrip("\n"),
        nest=len(step.est_names),
        nbeta=step.function.size1_out("beta"),
        rate_int=int(round(target.rate_hz)) if float(target.rate_hz).is_integer() else f"/* {target.rate_hz!r} */ 0",
        u_max=f"{step.u_max:g}",
        u_min=f"{step.u_lo:g}",
        u_max_raw=f"INT32_C({round(step.u_max * 2**fx.u_frac)})",
        u_min_raw=f"INT32_C({round(step.u_lo * 2**fx.u_frac)})",
        y_frac=_list(fx.y_frac),
        view_frac=_list([s.view for s in fx.states]),
        xc_frac=_list([s.frac for s in fx.states]),
        est_frac=_list(fx.out_frac("est")),
        beta_frac=_list(fx.out_frac("beta")),
        units_doc=""
        if target.position_unit == "counts"
        else f"/* The law works in {target.position_unit}: the step converts the counter at "
        f"{step.counts_per_unit!r} counts per {target.position_unit} and the command to DAC counts at "
        f"{1.0 / step.u_per_dac!r} per unit of u. */",
        xc_index="\n".join(f"#define {P}_XC_{_macro(n)} {i}" for i, n in enumerate(step.state_names)),
        fault_domain=fault_domain,
        state_struct=struct_text(_state_fields(fx), f"{p}_state"),
        work_struct=_work_text(fx),
    )


def _align_expr(value: str, frac: int, to: int) -> str:
    """An int32 value of Q frac in Q to: exact when finer, rounded half up when coarser."""
    if to == frac:
        return value
    if to > frac:
        return f"({value} * {1 << (to - frac)})"
    s = frac - to
    return f"(({value} + {1 << (s - 1)}) >> {s})"


def api_source_fixed(fx: FixedStep, spec: Spec) -> str:
    """``<p>.c`` in q31: init and step around the integer law."""
    step = fx.step
    P, p = step.prefix.upper(), step.prefix
    init_xc = "\n".join(f"  s->xc[{j}] = {_i64(st.x0)}; /* {escape.c_comment(st.name)} = {st.x0 * 2.0**-st.frac:.9g} */"
                         for j, st in enumerate(fx.states))  # fmt: skip
    init_position = "\n".join(f"  s->position[{i}] = {v};" for i, v in enumerate(step.position0))
    form = []
    for i, ((lo, hi), f) in enumerate(zip(fx.y_clamp, fx.y_frac, strict=True)):
        if step.r1_tracked:
            sh = FRAC_BITS - f
            form.append(render("fixed/y_error.c.tmpl", lo=_i64(lo), hi=_i64(hi), scale=1 << f,
                               h=(1 << (sh - 1)) if sh > 0 else 0, s=sh).rstrip("\n"))  # fmt: skip
        else:
            form.append(render("fixed/y_position.c.tmpl", i=i, lo=_i64(lo), hi=_i64(hi), scale=1 << f).rstrip("\n"))
    views, updates = [], []
    k_lo, k_hi = OUTPUTS.index("xc_lo"), OUTPUTS.index("xc_hi")
    dxc_out = fx.law.outputs[OUTPUTS.index("dxc")]
    for j, st in enumerate(fx.states):
        name = escape.c_comment(st.name)
        if st.shift == 0:
            views.append(f"    w.x[{j}] = (int32_t)s->xc[{j}]; /* {name}: Q{st.frac} */")
        else:
            views.append(render("fixed/view.c.tmpl", j=j, h=_i64(1 << (st.shift - 1)), s=st.shift, name=name,
                                frac=st.frac, view=st.view).rstrip("\n"))  # fmt: skip
        dfrac = dxc_out[j].frac if dxc_out[j] is not None else st.frac
        if st.dxc_shift >= 0:
            inc = f"(int64_t)w.out.dxc[{j}] * {_i64(1 << st.dxc_shift)}"
        else:
            sh = -st.dxc_shift
            inc = f"(int64_t)((w.out.dxc[{j}] + {1 << (sh - 1)}) >> {sh})"
        projection = ""
        if step.clamped:
            lo_o, hi_o = fx.law.outputs[k_lo][j], fx.law.outputs[k_hi][j]
            projection = render("fixed/projection.c.tmpl", j=j, lo_scale=_i64(1 << (st.frac - lo_o.frac)),
                                hi_scale=_i64(1 << (st.frac - hi_o.frac))).rstrip("\n")  # fmt: skip
        updates.append(render(
            "fixed/update.c.tmpl", j=j, name=name, dfrac=dfrac, frac=st.frac, increment=inc, projection=projection,
            lo=_i64(st.box[0]), hi=_i64(st.box[1]), lo_doc=f"{st.box[0] * 2.0**-st.frac:.6g}",
            hi_doc=f"{st.box[1] * 2.0**-st.frac:.6g}",
        ).rstrip("\n"))  # fmt: skip
    r1_update = ""
    if step.r1_tracked:
        sh = FRAC_BITS - fx.dr1_frac
        dr1 = (
            f"(int64_t)w.out.dr1 * {_i64(1 << sh)}"
            if sh >= 0
            else f"(int64_t)((w.out.dr1 + {1 << (-sh - 1)}) >> {-sh})"
        )
        r1_update = render("fixed/r1_update.c.tmpl", dr1=dr1, dr1_frac=fx.dr1_frac).rstrip("\n")
    commands = []
    k_u, k_sat = OUTPUTS.index("u"), OUTPUTS.index("u_sat")
    for i in range(step.nu):
        sat, un = fx.law.outputs[k_sat][i], fx.law.outputs[k_u][i]
        commands.append(f"    u[{i}] = {_align_expr(f'w.out.u_sat[{i}]', sat.frac, fx.u_frac)};")
        commands.append(f"    s->u[{i}] = {_align_expr(f'w.out.u[{i}]', un.frac, fx.u_frac)};")
    domain_guard = render("domain_guard.c.tmpl", P=P).rstrip("\n") if step.domain is not None else ""
    return render(
        "fixed/controller.c.tmpl",
        banner=banner(spec, fx.real),
        p=p,
        P=P,
        NU=nu_macro(step),
        init_xc=init_xc,
        init_position=init_position,
        est_len=f"{P}_NEST" if step.est_names else 1,
        beta_len=f"{P}_NBETA" if step.function.size1_out("beta") else 1,
        domain_guard=domain_guard,
        form_y="\n".join(form),
        views="\n".join(views),
        updates="\n".join(updates),
        r1_update=r1_update,
        commands="\n".join(commands),
        nest=len(step.est_names),
        nbeta=step.function.size1_out("beta"),
    )


def generate_fixed(fx: FixedStep, spec: Spec, model=None) -> Generated:  # noqa: ANN001 - a PlantModel
    """Every file of the fixed-point controller, in memory; the target loop's files under ``sim/``."""
    p = fx.step.prefix
    code, header = law_text(fx, spec)
    files = {
        f"{p}_law.c": code,
        f"{p}_law.h": header,
        f"{p}.h": api_header_fixed(fx, spec),
        f"{p}.c": api_source_fixed(fx, spec),
    }
    if model is not None:
        files.update(sim_files(fx.step, spec, model, fx.real, fx))
    return Generated(f"{p}_{fx.real}", files)
