"""The only writer of C: CasADi's code for the step, made warning-free, and the embedded API around it."""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from ..core.constants import numeric
from ..core.version import __version__
from ..plants.protocol import PlantModel
from ..spec.model import Spec
from .step import FLUSH, Step

FLOAT_FUNCS = (
    "tanh",
    "exp",
    "log1p",
    "log",
    "fabs",
    "sqrt",
    "sin",
    "cos",
    "tan",
    "sinh",
    "cosh",
    "fmax",
    "fmin",
    "floor",
    "pow",
    "expm1",
)


@dataclass(frozen=True)
class Generated:
    """The files of one generated controller, by file name."""

    folder: str
    files: dict[str, str]


def banner(spec: Spec, real: str) -> str:
    """The provenance comment of every generated file (no timestamp: output is deterministic)."""
    return (
        f"/* {spec.name}: adaptive output-feedback controller step ({real}).\n"
        f" * Spec {spec.source}, SHA-256 {spec.sha256}.\n"
        f" * Written by adaptive-of {__version__} with casadi {ca.__version__}.\n"
        " * generated; do not edit. */\n"
    )


_FUNC_DEF = re.compile(r"^[A-Za-z_][\w ]*?[\s*](\w+)\(([^)]*)\)\s*\{\s*$", re.M)


def mark_unused_parameters(code: str) -> str:
    """Insert ``(void)p;`` for each parameter a function body never uses.

    CasADi 3.8.2 passes ``iw, w, mem`` to every function whether used or not, which
    ``-Wextra`` rejects (CasADi issue #1875 proposes the same fix).
    """
    out, pos = [], 0
    for m in _FUNC_DEF.finditer(code):
        start = m.end()
        end = code.index("\n}", start)
        body = code[start:end]
        names = []
        for param in m.group(2).split(","):
            param = param.strip()
            if param and param != "void":
                names.append(re.findall(r"\w+", param)[-1])
        unused = [n for n in names if not re.search(rf"\b{n}\b", body)]
        out.append(code[pos:start])
        out.append("".join(f"\n  (void){n};" for n in unused))
        pos = start
    out.append(code[pos:])
    return "".join(out)


_FLOAT_LITERAL = re.compile(r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(?![\w.])")


def c_literal(value: float, real: str) -> str:
    """A C floating literal of ``value`` in the build's precision (float: rounded, f-suffixed)."""
    if real == "float":
        text = f"{float(np.float32(value)):.9g}"
        suffix = "f"
    else:
        text = repr(float(value))
        suffix = ""
    if "." not in text and "e" not in text and "inf" not in text and "nan" not in text:
        text += ".0"
    return text + suffix


def _float_literal(m: re.Match) -> str:
    return c_literal(float(m.group(1)), "float")


def to_float(code: str) -> str:
    """Float throughout: f-suffixed constants (rounded to float) and the float libm functions."""
    code = _FLOAT_LITERAL.sub(_float_literal, code)
    return re.sub(rf"\b({'|'.join(FLOAT_FUNCS)})\(", r"\1f(", code)


def casadi_code(function: ca.Function, real: str) -> tuple[str, str]:
    """CasADi's C for one Function and its header, post-processed (unused parameters; float)."""
    name = function.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_int": "int", "casadi_real": real})
    cg.add(function)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        code = Path(tmp, f"{name}.c").read_text()
        header = Path(tmp, f"{name}.h").read_text()
    code = mark_unused_parameters(code)
    if real == "float":
        code = to_float(code)
    return code, header


def _sizes(fun: ca.Function) -> dict[str, int]:
    return {"arg": fun.sz_arg(), "res": fun.sz_res(), "iw": fun.sz_iw(), "w": fun.sz_w()}


TEMPLATES = Path(__file__).parent / "templates"


def render(template: str, **values: object) -> str:
    """Fill a template file of ``adaptive_of/templates`` (string.Template: ``${name}``, no logic).

    A line that holds nothing but a placeholder whose value is empty is dropped, so optional
    blocks leave no blank lines behind. A missing value is a KeyError (a bug, never silent).
    """
    text = (TEMPLATES / template).read_text(encoding="utf-8")
    lines = []
    for line in text.splitlines(keepends=True):
        m = re.fullmatch(r"\s*\$\{(\w+)\}\s*", line)
        if m and values[m.group(1)] == "":
            continue
        lines.append(line)
    return Template("".join(lines)).substitute({k: str(v) for k, v in values.items()})


def _macro(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", name).strip("_").upper()


def api_header(step: Step, spec: Spec, real: str) -> str:
    """``<design>.h``: the embedded API (state struct, init, step)."""
    P, p = step.prefix.upper(), step.prefix
    sz = _sizes(step.function)
    xc_doc = ", ".join(step.state_names)
    idx = "\n".join(f"#define {P}_XC_{_macro(n)} {i}" for i, n in enumerate(step.state_names))
    if step.ny == 1:
        position_fields = (
            "  int64_t position;          /* unwrapped encoder position, counts */\n"
            "  int32_t last_counts;       /* last raw counter value */"
        )
        u_field = f"  {p}_real u;                 /* command before saturation, last sample */"
        u_sat_field = f"  {p}_real u_sat;"
        step_doc = (
            "/* One sample: takes the raw encoder counter (it may wrap), returns the saturated\n"
            " * command in DAC counts. On a non-finite result the command is 0 and the fault is latched. */"
        )
    else:
        position_fields = (
            f"  int64_t position[{P}_NY];   /* unwrapped encoder positions, counts */\n"
            f"  int32_t last_counts[{P}_NY]; /* last raw counter values */"
        )
        u_field = f"  {p}_real u[{P}_NY];          /* commands before saturation, last sample */"
        u_sat_field = f"  {p}_real u_sat[{P}_NY];"
        step_doc = (
            f"/* One sample: takes the {step.ny} raw encoder counters (they may wrap), writes the saturated\n"
            " * commands in DAC counts to u_out. On a non-finite result the commands are 0 and the fault\n"
            " * is latched. */"
        )
    target = spec.target
    fault_domain = ""
    if step.domain is not None:  # a measured input gain: its domain in counts (ny = 1)
        fault_domain = render("domain_fault.h.tmpl", P=P, lo=step.domain[0], hi=step.domain[1])
    return render(
        "controller.h.tmpl",
        fault_domain=fault_domain,
        banner=banner(spec, real),
        P=P,
        p=p,
        real=real,
        nx=step.nx,
        ny=step.ny,
        nest=len(step.est_names),
        nbeta=step.function.size1_out("beta"),
        dt=c_literal(step.dt, real),
        u_max=c_literal(step.u_max, real),
        units_doc=""
        if target.position_unit == "counts"
        else f"/* The law works in {target.position_unit}: the step converts the counter at "
        f"{step.counts_per_unit!r} counts per {target.position_unit} and the command to DAC counts at "
        f"{1.0 / step.u_per_dac!r} per unit of u. */",
        xc_index=idx,
        xc_doc=xc_doc,
        sz_arg=sz["arg"],
        sz_res=sz["res"],
        sz_iw=sz["iw"],
        sz_w=sz["w"],
        position_fields=position_fields,
        clamp_fields=f"  {p}_real xc_lo[{P}_NX];       /* projection box of each state */\n  {p}_real xc_hi[{P}_NX];"
        if step.clamped
        else "",
        u_field=u_field,
        u_sat_field=u_sat_field,
        est_size=f"{P}_NEST" if step.est_names else "1",
        beta_size=f"{P}_NBETA" if step.function.size1_out("beta") else "1",
        arg_size=max(sz["arg"], 1),
        res_size=max(sz["res"], 1),
        iw_size=max(sz["iw"], 1),
        w_size=max(sz["w"], 1),
        step_doc=step_doc,
        step_decl=_step_decl(step),
    )


def _step_decl(step: Step) -> str:
    P, p = step.prefix.upper(), step.prefix
    if step.ny == 1:
        return f"{p}_real {p}_step({p}_state *s, int32_t counts)"
    return f"void {p}_step({p}_state *s, const int32_t counts[{P}_NY], {p}_real u_out[{P}_NY])"


_UNWRAP = """  {open}
    /* unwrap the counter in integers: the difference modulo 2^bits, as a signed step */
    uint32_t d = ((uint32_t){counts} - (uint32_t){last}) & s->counter_mask;
    int64_t delta = (int64_t)d;
    if (d > (s->counter_mask >> 1)) delta -= (int64_t)s->counter_mask + 1;
    {position} += delta;
  }}"""


_CLAMP = """    if (t < s->xc_lo[i]) {
      t = s->xc_lo[i];
      c = 0;
    } else if (t > s->xc_hi[i]) {
      t = s->xc_hi[i];
      c = 0;
    }"""


def api_source(step: Step, spec: Spec, real: str) -> str:
    """``<design>.c``: init and step around CasADi's law (integer unwrap, Kahan update, fault latch)."""
    P, p = step.prefix.upper(), step.prefix
    floor = "floorf" if real == "float" else "floor"
    pairs = enumerate(zip(step.state_names, step.x0, strict=True))
    init_xc = "\n".join(f"  s->xc[{i}] = {c_literal(v, real)}; /* {n} */" for i, (n, v) in pairs)
    r1_update = ""
    if step.r1_tracked:
        y = f"  y = ({p}_real)(s->position - s->r1_int) - s->r1_frac;"
        r1_update = f"""  {{
    {p}_real frac = s->r1_frac + s->dr1;
    {p}_real k = {floor}(frac);
    s->r1_int += (int64_t)k;
    s->r1_frac = frac - k;
  }}"""
    if step.ny == 1:
        if not step.r1_tracked:
            y = f"  y = ({p}_real)s->position;"
        values = {
            "init_position": f"  s->position = {step.position0[0]};\n  s->last_counts = 0;",
            "init_u": "  s->u = 0;\n  s->u_sat = 0;",
            "step_locals": f"  {p}_real y;",
            "unwrap": _UNWRAP.format(
                open="if (s->started) {", counts="counts", last="s->last_counts", position="s->position"
            ),
            "fault_return": "  if (s->fault) return 0;",
            "form_y": y,
            "y_arg": "&y",
            "u_res": "&s->u",
            "u_sat_res": "&s->u_sat",
            "u_finite": "isfinite(s->u)",
            "u_check": "",
            "fault_out": "    return 0;",
            "return_out": "  return s->u_sat;",
        }
        last_store = "  s->last_counts = counts;"
    else:
        pos = "\n".join(f"  s->position[{i}] = {v};" for i, v in enumerate(step.position0))
        values = {
            "init_position": pos + f"\n  for (i = 0; i < {P}_NY; ++i) s->last_counts[i] = 0;",
            "init_u": f"  for (i = 0; i < {P}_NY; ++i) {{\n    s->u[i] = 0;\n    s->u_sat[i] = 0;\n  }}",
            "step_locals": f"  {p}_real y[{P}_NY];",
            "unwrap": _UNWRAP.format(
                open=f"for (i = 0; i < {P}_NY; ++i) {{\n    if (!s->started) continue;",
                counts="counts[i]",
                last="s->last_counts[i]",
                position="s->position[i]",
            ),
            "fault_return": f"  if (s->fault) {{\n    for (i = 0; i < {P}_NY; ++i) u_out[i] = 0;\n    return;\n  }}",
            "form_y": f"  for (i = 0; i < {P}_NY; ++i) y[i] = ({p}_real)s->position[i];",
            "y_arg": "y",
            "u_res": "s->u",
            "u_sat_res": "s->u_sat",
            "u_finite": "1",
            "u_check": f"  for (i = 0; i < {P}_NY; ++i) ok = ok && isfinite(s->u[i]);",
            "fault_out": f"    for (i = 0; i < {P}_NY; ++i) u_out[i] = 0;\n    return;",
            "return_out": f"  for (i = 0; i < {P}_NY; ++i) u_out[i] = s->u_sat[i];",
        }
        last_store = f"  for (i = 0; i < {P}_NY; ++i) s->last_counts[i] = counts[i];"
    domain_guard = render("domain_guard.c.tmpl", P=P) if step.domain is not None else ""
    return render(
        "controller.c.tmpl",
        domain_guard=domain_guard,
        banner=banner(spec, real),
        P=P,
        p=p,
        init_xc=init_xc,
        step_decl=_step_decl(step),
        last_store=last_store,
        flush=c_literal(FLUSH, real),
        r1_update=r1_update,
        # without projection the law's bounds are not computed (a null res pointer: CasADi skips them)
        res_lo="s->xc_lo" if step.clamped else "0",
        res_hi="s->xc_hi" if step.clamped else "0",
        clamp=_CLAMP if step.clamped else "",
        **values,
    )


#: RK4 substeps of the plant per sample (0.25 ms at 1 kHz): one step already agrees with 100 to
#: 3e-8 counts over 20 s of the rotor loop; four keep the plant at rounding level.
SUBSTEPS = 4


def plant_function(model: PlantModel, name: str, substeps: int = SUBSTEPS) -> ca.Function:
    r"""``substeps`` classic RK4 steps of the plant over one sample, ``(x, u, p, dt) -> x_next``, ``x = (x1, x2)``.

    The command is held (zero-order hold). The C target loop and its Python twin both evaluate
    this one Function (CasADi's C and CasADi's virtual machine run the same instructions).
    """
    n = model.n
    x = ca.SX.sym("x", 2 * n)
    dt = ca.SX.sym("dt")
    h = dt / float(substeps)

    def f(xx: ca.SX) -> ca.SX:
        acc = ca.substitute([model.accel], [model.x1, model.x2], [xx[:n], xx[n:]])[0]
        return ca.vertcat(xx[n:], acc)

    xk = x
    for _ in range(substeps):
        k1 = f(xk)
        k2 = f(xk + 0.5 * h * k1)
        k3 = f(xk + 0.5 * h * k2)
        k4 = f(xk + h * k3)
        xk = xk + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    p = model.p if model.p.numel() else ca.SX.sym("p", 0)
    return ca.Function(name, [x, model.u, p, dt], [numeric(xk)], ["x", "u", "p", "dt"], ["x_next"])


def target_header(step: Step, spec: Spec, model: PlantModel, plant: ca.Function) -> str:
    """Constants of the simulated target: rate, encoder, DAC and the spec's true plant."""
    P = step.prefix.upper()
    sz = _sizes(plant)
    t = spec.target
    x1_0 = spec.initial["x1"] if isinstance(spec.initial["x1"], tuple) else (spec.initial["x1"],)
    x2_0 = spec.initial["x2"] if isinstance(spec.initial["x2"], tuple) else (spec.initial["x2"],)
    vals = ", ".join(repr(float(v)) for v in model.p_values) or "0.0"
    return render(
        "target.h.tmpl",
        banner=banner(spec, "target"),
        P=P,
        rate_hz=repr(float(t.rate_hz)),
        ny=step.ny,
        np=len(model.p_values),
        counts_per_unit=repr(float(step.counts_per_unit)),
        position_unit=t.position_unit if t.position_unit != "counts" else "count (x1 is in counts)",
        dac_max=t.dac_max,
        u_per_dac=repr(float(step.u_per_dac)),
        x1_0=", ".join(repr(float(v)) for v in x1_0),
        x2_0=", ".join(repr(float(v)) for v in x2_0),
        p_values=vals,
        p_names=", ".join(model.p_names) or "none",
        p_names_c=", ".join(f'"{n}"' for n in model.p_names) or '""',
        P_lower=step.prefix,
        sz_arg=max(sz["arg"], 4),
        sz_res=max(sz["res"], 1),
        sz_iw=max(sz["iw"], 1),
        sz_w=max(sz["w"], 1),
    )


def binding_header(step: Step, spec: Spec, real: str) -> str:
    """Generic names for the target loop: ``aof_state``, ``aof_init``, ``AOF_STEP``, sizes and names."""
    P, p = step.prefix.upper(), step.prefix
    r2 = step.state_names.index("r2_dev") if "r2_dev" in step.state_names else -1
    if step.ny == 1:
        step_macro = f"#define aof_step {p}_step\n#define AOF_STEP(s, raw, u) ((u)[0] = {p}_step((s), (raw)[0]))"
        u_macro = "#define AOF_U_UNSAT(s, i) ((double)(s)->u)"
    else:
        step_macro = f"#define AOF_STEP(s, raw, u) {p}_step((s), (raw), (u))"
        u_macro = "#define AOF_U_UNSAT(s, i) ((double)(s)->u[i])"
    return render(
        "binding.h.tmpl",
        banner=banner(spec, real),
        P=P,
        p=p,
        real=real,
        xc_names=", ".join(f'"{n}"' for n in step.state_names),
        est_names=", ".join(f'"{n}"' for n in step.est_names) or '""',
        r2_index=r2,
        r2_offset=repr(float(step.r2_offset)),
        step_macro=step_macro,
        u_macro=u_macro,
    )


#: The files a user embeds; the rest (``sim/``) serve the simulated target loop only.
def controller_files(prefix: str) -> tuple[str, ...]:
    return (f"{prefix}.c", f"{prefix}.h", f"{prefix}_law.c", f"{prefix}_law.h")


def generate(step: Step, spec: Spec, real: str, model: PlantModel | None = None) -> Generated:
    """Every file of the controller in one precision, in memory; the target loop's files under ``sim/``.

    ``model`` (the plant's equations with the spec's true parameters) adds the simulated
    plant, generated by CasADi too; the true parameters appear only under ``sim/``.
    """
    if real not in ("double", "float"):
        raise ValueError(real)
    code, header = casadi_code(step.function, real)
    p = step.prefix
    ban = banner(spec, real)
    files = {
        f"{p}_law.c": ban + code,
        f"{p}_law.h": ban + header,
        f"{p}.h": api_header(step, spec, real),
        f"{p}.c": api_source(step, spec, real),
    }
    if model is not None:
        plant = plant_function(model, f"{p}_plant")
        pcode, pheader = casadi_code(plant, "double")
        pban = banner(spec, "plant, double")
        files[f"sim/{p}_plant.c"] = pban + pcode
        files[f"sim/{p}_plant.h"] = pban + pheader
        files[f"sim/{p}_target.h"] = target_header(step, spec, model, plant)
        files["sim/aof_controller.h"] = binding_header(step, spec, real)
    return Generated(f"{p}_{real}", files)
