"""The only writer of C: CasADi's code for the step, made warning-free, and the embedded API around it."""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import __version__
from .discrete import FLUSH, Step
from .spec import Spec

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


def casadi_code(step: Step, real: str) -> tuple[str, str]:
    """CasADi's C for the law Function and its header, post-processed."""
    name = step.function.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_int": "int", "casadi_real": real})
    cg.add(step.function)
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


def api_header(step: Step, spec: Spec, real: str) -> str:
    P, p = step.prefix.upper(), step.prefix
    sz = _sizes(step.function)
    xc_doc = ", ".join(step.state_names)
    macro = [re.sub(r"[^A-Za-z0-9]", "_", n).strip("_").upper() for n in step.state_names]
    idx = "\n".join(f"#define {P}_XC_{m} {i}" for i, m in enumerate(macro))
    return f"""{banner(spec, real)}
#ifndef {P}_H
#define {P}_H

#include <stdint.h>

typedef {real} {p}_real;

#define {P}_NX {step.nx}          /* controller states: {xc_doc} */
#define {P}_NEST {len(step.est_names)}        /* estimates theta_hat_i + beta_i */
#define {P}_DT {c_literal(step.dt, real)}     /* sample period, s */
#define {P}_U_MAX {c_literal(step.u_max, real)} /* actuator limit, counts */
{idx}

/* Width of the hardware encoder counter: the step unwraps differences modulo 2^bits. */
#ifndef {P}_COUNTER_MASK
#define {P}_COUNTER_MASK 0xFFFFFFFFu /* 32-bit; 0xFFFFu for a 16-bit counter */
#endif

/* Fault flags (latched until {p}_init). */
#define {P}_FAULT_NONFINITE 1u

/* The whole controller: no heap, no globals. CasADi's work arrays are sized from
 * {p}_law_work (sz_arg {sz["arg"]}, sz_res {sz["res"]}, sz_iw {sz["iw"]}, sz_w {sz["w"]}). */
typedef struct {{
  {p}_real xc[{P}_NX];        /* {xc_doc} */
  int64_t position;          /* unwrapped encoder position, counts */
  int32_t last_counts;       /* last raw counter value */
  uint32_t counter_mask;     /* {P}_COUNTER_MASK, or set after init */
  int started;               /* 0 until the first sample */
  int64_t r1_int;            /* position reference: integer counts ... */
  {p}_real r1_frac;           /* ... plus a fraction in [0, 1) */
  {p}_real u;                 /* command before saturation, last sample */
  {p}_real est[{P}_NEST];     /* theta_hat_i + beta_i, last sample */
  {p}_real beta[{P}_NEST];    /* beta_i, last sample */
  uint32_t fault;            /* {P}_FAULT_* bits */
  /* outputs and work of the CasADi law */
  {p}_real comp[{P}_NX];      /* Kahan compensation of each state */
  {p}_real u_sat;
  {p}_real dxc[{P}_NX];       /* Euler increments T * f(xc, y) */
  {p}_real xc_lo[{P}_NX];
  {p}_real xc_hi[{P}_NX];
  {p}_real xc_next[{P}_NX];
  {p}_real comp_next[{P}_NX];
  {p}_real dr1;
  const {p}_real *arg[{max(sz["arg"], 1)}];
  {p}_real *res[{max(sz["res"], 1)}];
  int iw[{max(sz["iw"], 1)}];
  {p}_real w[{max(sz["w"], 1)}];
}} {p}_state;

/* Load the spec's initial conditions and clear the fault flags. */
void {p}_init({p}_state *s);

/* One sample: takes the raw encoder counter (it may wrap), returns the saturated
 * command in counts. On a non-finite result the command is 0 and the fault is latched. */
{p}_real {p}_step({p}_state *s, int32_t counts);

#endif
"""


def api_source(step: Step, spec: Spec, real: str) -> str:
    P, p = step.prefix.upper(), step.prefix
    floor = "floorf" if real == "float" else "floor"
    flush = c_literal(FLUSH, real)
    pairs = enumerate(zip(step.state_names, step.x0, strict=True))
    init_xc = "\n".join(f"  s->xc[{i}] = {c_literal(v, real)}; /* {n} */" for i, (n, v) in pairs)
    if step.r1_tracked:
        y = f"({p}_real)(s->position - s->r1_int) - s->r1_frac"
        r1_update = f"""  {{
    {p}_real frac = s->r1_frac + s->dr1;
    {p}_real k = {floor}(frac);
    s->r1_int += (int64_t)k;
    s->r1_frac = frac - k;
  }}"""
    else:
        y = f"({p}_real)s->position"
        r1_update = ""
    return f"""{banner(spec, real)}
#include "{p}.h"
#include "{p}_law.h"

#include <math.h>

void {p}_init({p}_state *s) {{
  int i;
{init_xc}
  s->position = {step.position0};
  s->last_counts = 0;
  s->counter_mask = {P}_COUNTER_MASK;
  s->started = 0;
  s->r1_int = 0;
  s->r1_frac = 0;
  s->u = 0;
  s->u_sat = 0;
  s->dr1 = 0;
  s->fault = 0u;
  for (i = 0; i < {P}_NEST; ++i) {{
    s->est[i] = 0;
    s->beta[i] = 0;
  }}
  for (i = 0; i < {P}_NX; ++i) s->comp[i] = 0;
}}

{p}_real {p}_step({p}_state *s, int32_t counts) {{
  {p}_real y;
  int i, ok;
  if (s->started) {{
    /* unwrap the counter in integers: the difference modulo 2^bits, as a signed step */
    uint32_t d = ((uint32_t)counts - (uint32_t)s->last_counts) & s->counter_mask;
    int64_t delta = (int64_t)d;
    if (d > (s->counter_mask >> 1)) delta -= (int64_t)s->counter_mask + 1;
    s->position += delta;
  }}
  s->started = 1;
  s->last_counts = counts;
  if (s->fault) return 0;
  /* position error formed in integer counts before any rounding */
  y = {y};
  s->arg[0] = &y;
  s->arg[1] = s->xc;
  s->res[0] = &s->u;
  s->res[1] = &s->u_sat;
  s->res[2] = s->dxc;
  s->res[3] = s->est;
  s->res[4] = s->beta;
  s->res[5] = &s->dr1;
  s->res[6] = s->xc_lo;
  s->res[7] = s->xc_hi;
  {p}_law(s->arg, s->res, s->iw, s->w, 0);
  /* xc + dxc by compensated (Kahan) summation, clamped, tiny values flushed (adaptive_of.discrete.integrate) */
  for (i = 0; i < {P}_NX; ++i) {{
    {p}_real d = s->dxc[i] - s->comp[i];
    {p}_real t = s->xc[i] + d;
    {p}_real c = (t - s->xc[i]) - d;
    if (t < s->xc_lo[i]) {{
      t = s->xc_lo[i];
      c = 0;
    }} else if (t > s->xc_hi[i]) {{
      t = s->xc_hi[i];
      c = 0;
    }}
    if (t > -{flush} && t < {flush}) {{
      t = 0;
      c = 0;
    }}
    s->xc_next[i] = t;
    s->comp_next[i] = c;
  }}
  ok = isfinite(s->u) && isfinite(s->dr1);
  for (i = 0; i < {P}_NX; ++i) ok = ok && isfinite(s->xc_next[i]);
  if (!ok) {{
    s->fault |= {P}_FAULT_NONFINITE;
    return 0;
  }}
  for (i = 0; i < {P}_NX; ++i) {{
    s->xc[i] = s->xc_next[i];
    s->comp[i] = s->comp_next[i];
  }}
{r1_update}
  return s->u_sat;
}}
"""


def target_header(step: Step, spec: Spec) -> str:
    """Constants of the simulated target: rate, encoder, DAC and the spec's true plant."""
    P = step.prefix.upper()
    t = spec.target
    lines = [
        banner(spec, "target"),
        f"#ifndef {P}_TARGET_H",
        f"#define {P}_TARGET_H",
        "",
        f"#define {P}_RATE_HZ {t.rate_hz!r}",
        f"#define {P}_COUNTS_PER_REV {t.counts_per_rev}",
        f"#define {P}_DAC_MAX {int(t.u_max)}",
        f"#define {P}_X1_0 {spec.initial['x1']!r}",
        f"#define {P}_X2_0 {spec.initial['x2']!r}",
    ]
    if spec.plant_class == "rotor_friction":
        lines.append(f"#define {P}_PLANT_A {spec.plant['a']!r}")
        for k in ("b", "c", "f"):
            true = spec.unknowns[k].true
            if true is not None:
                lines.append(f"#define {P}_PLANT_{k.upper()} {true!r}")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def binding_header(step: Step, spec: Spec, real: str) -> str:
    """Generic names for the hand-written loop: ``aof_state``, ``aof_init``, ``aof_step``, indices."""
    P, p = step.prefix.upper(), step.prefix
    th = [step.state_names.index(f"theta_hat_{i + 1}") for i in range(len(step.est_names))]
    r2 = step.state_names.index("r2_dev") if "r2_dev" in step.state_names else -1
    plant = ""
    if spec.plant_class == "rotor_friction":
        plant = "".join(f"#define AOF_PLANT_{k} {P}_PLANT_{k}\n" for k in "ABCF")
    return f"""{banner(spec, real)}
#ifndef AOF_CONTROLLER_H
#define AOF_CONTROLLER_H

#include "{p}.h"
#include "{p}_target.h"

typedef {p}_state aof_state;
typedef {p}_real aof_real;
#define aof_init {p}_init
#define aof_step {p}_step
#define AOF_NAME "{p}"
#define AOF_REAL "{real}"
#define AOF_NEST {P}_NEST
#define AOF_NX {P}_NX
#define AOF_U_MAX {P}_U_MAX
#define AOF_THETA_HAT_INDEX {{{", ".join(map(str, th))}}}
#define AOF_XC_NAMES {{{", ".join(f'"{n}"' for n in step.state_names)}}}
#define AOF_R2_INDEX {r2}   /* xc[AOF_R2_INDEX] is r2 - AOF_R2_OFFSET */
#define AOF_R2_OFFSET {step.r2_offset!r}
#define AOF_RATE_HZ {P}_RATE_HZ
#define AOF_DAC_MAX {P}_DAC_MAX
#define AOF_X1_0 {P}_X1_0
#define AOF_X2_0 {P}_X2_0
{plant}
#endif
"""


def generate(step: Step, spec: Spec, real: str) -> Generated:
    """Every file of the controller in one precision, in memory (the CLI writes them)."""
    if real not in ("double", "float"):
        raise ValueError(real)
    code, header = casadi_code(step, real)
    p = step.prefix
    ban = banner(spec, real)
    files = {
        f"{p}_law.c": ban + code,
        f"{p}_law.h": ban + header,
        f"{p}.h": api_header(step, spec, real),
        f"{p}.c": api_source(step, spec, real),
        f"{p}_target.h": target_header(step, spec),
        "aof_controller.h": binding_header(step, spec, real),
    }
    return Generated(f"{p}_{real}", files)
