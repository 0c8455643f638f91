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

from ..core import __version__, escape, numeric
from ..plants import PlantModel
from ..spec import Spec
from . import layout
from .step import FLUSH, INPUTS, OUTPUTS, Step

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
    """The provenance comment of every generated file (no timestamp: output is deterministic).

    The spec is named by its file's name, reduced to safe characters, and its hash: a path is user
    text, and no folder's name reaches the code (nor makes the bytes depend on where the spec lies).
    """
    return (
        f"/* {escape.c_comment(spec.name)}: adaptive output-feedback controller step ({escape.c_comment(real)}).\n"
        f" * Spec {escape.c_comment(escape.safe_name(spec.source))}, SHA-256 {escape.c_comment(spec.sha256)}.\n"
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


def casadi_as_written(function: ca.Function, real: str) -> tuple[str, str]:
    """CasADi's C for one Function and its header, as CasADi writes them (the options the law is made with)."""
    name = function.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_int": "int", "casadi_real": real})
    cg.add(function)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        return Path(tmp, f"{name}.c").read_text(), Path(tmp, f"{name}.h").read_text()


def casadi_code(function: ca.Function, real: str) -> tuple[str, str]:
    """CasADi's C for one Function and its header, post-processed (unused parameters; float)."""
    code, header = casadi_as_written(function, real)
    code = mark_unused_parameters(code)
    if real == "float":
        code = to_float(code)
    return code, header


def _sizes(fun: ca.Function) -> dict[str, int]:
    return {"arg": fun.sz_arg(), "res": fun.sz_res(), "iw": fun.sz_iw(), "w": fun.sz_w()}


_SZ = re.compile(r"^#define (\w+)_SZ_(ARG|RES|IW|W) (\d+)$", re.M)


def casadi_sizes(header: str) -> dict[str, int]:
    """CasADi's own ``<name>_SZ_ARG/RES/IW/W`` from its generated header (the sizes its C needs).

    ``Function.sz_w()`` counts the virtual machine's work (21 for the rotor's law) where the
    generated C needs none (``SZ_W 0``): the C's sizes come from the C.
    """
    sizes = {kind.lower(): int(n) for _, kind, n in _SZ.findall(header)}
    if set(sizes) != {"arg", "res", "iw", "w"}:
        raise ValueError("CasADi's header has no complete set of _SZ_* macros")
    return sizes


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


def struct_text(fields: list[layout.Field], name: str) -> str:
    """``typedef struct { ... } name;`` (``templates/struct.h.tmpl``) with each member's comment aligned after it."""
    return render("struct.h.tmpl", members=layout.members_text(fields), name=name).rstrip("\n")


def _block(template: str, **values: object) -> str:
    """An optional block of C from its own template file, to fill a placeholder line of another."""
    return render(template, **values).rstrip("\n")


# --- CasADi's C for the law, cut to what the step calls --------------------------------------

_TOP_FUNC = re.compile(r"^(?:static )?(?:CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w ]*?[\s*](\w+)\([^)]*\)\s*\{", re.M)
_TOP_DATA = re.compile(r"^static const casadi_\w+ (\w+)\[\d+\] = \{[^}]*\};\n", re.M)
_PREFIXED = re.compile(r"^#define (casadi_\w+) CASADI_PREFIX\((\w+)\)$", re.M)
_PRE_C99 = re.compile(r"/\* Pre-c99 compatibility \*/\n#if __STDC_VERSION__ < 199901L\n.*?#else\n(.*?)#endif\n", re.S)
_NOTICE = re.compile(r"^/\* This file was automatically generated by CasADi.*?\*/\n", re.S | re.M)


def _top_items(code: str) -> dict[str, str]:
    """The file-scope functions and constant tables of CasADi's C, by name, in file order."""
    items = {}
    for m in _TOP_DATA.finditer(code):
        items[m.group(1)] = (m.start(), m.group(0))
    for m in _TOP_FUNC.finditer(code):
        depth, i = 0, m.end() - 1
        while True:  # CasADi's C has no braces in strings or comments: count them
            depth += {"{": 1, "}": -1}.get(code[i], 0)
            i += 1
            if depth == 0:
                break
        items[m.group(1)] = (m.start(), code[m.start() : i] + "\n")
    return {k: text for k, (_, text) in sorted(items.items(), key=lambda kv: kv[1][0])}


def _declarations_one_per_line(m: re.Match) -> str:
    return "".join(f"{m.group(1)}casadi_real {v.strip()};\n" for v in m.group(2).split(","))


#: CasADi's sign helper: integer constants against a real (MISRA C 10.4) and a nested conditional.
_SIGN = re.compile(r"^(static casadi_real \w+_sign\(casadi_real x\)) \{ return x<0 \? -1 : x>0 \? 1 : x;\}$", re.M)


def _sign_helper(m: re.Match, real: str) -> str:
    """The sign helper with real constants and one exit: -1 below 0, 1 above, else x itself (0, -0, NaN)."""
    return _block("sign_helper.c.tmpl", signature=m.group(1), zero=c_literal(0.0, real), one=c_literal(1.0, real))


def law_code(code: str, entry: str, real: str = "double") -> str:
    """CasADi's file cut to ``entry`` and what it calls, rewritten where MISRA C asks and the result is the same.

    Kept: the entry point, the functions and tables it reaches (``casadi_f0``, the helpers such
    as ``casadi_fabs``), named as CasADi's prefix macros would name them; the helpers ``static``
    and reduced to their C99 branch. Dropped: the sparsity, name, work-size, reference-count
    and version queries, the prefix and export macros. In the evaluation: one declaration per
    line, an input read as ``arg[i][j]`` (the step never passes a NULL input), an output
    stored as ``if (res[i] != NULL) { ... }``. The sign helper (a shared expm1's tanh) compares
    with constants of ``real`` and has one exit. The arithmetic is CasADi's, unchanged.
    """
    rename = dict(_PREFIXED.findall(code))
    prefix = re.search(r"#define CASADI_PREFIX\(ID\) (\w+)_ ## ID", code)
    if prefix is None or f"{entry}(" not in code:
        raise ValueError(f"not CasADi's C for {entry}")
    names = {k: f"{prefix.group(1)}_{v}" for k, v in rename.items()}
    items = _top_items(code)
    keep, todo = set(), [entry]
    while todo:
        name = todo.pop()
        if name in keep:
            continue
        keep.add(name)
        text = items[name]
        todo += [other for other in items if other not in keep and re.search(rf"\b{other}\b", text)]
    out = []
    for name, text in items.items():
        if name not in keep:
            continue
        text = _PRE_C99.sub(r"\1", text).replace("CASADI_SYMBOL_EXPORT ", "")
        if name != entry and not text.startswith("static "):
            text = "static " + text
        text = re.sub(r"^(\s+)casadi_real (a\d+(?:, a\d+)+);\n", _declarations_one_per_line, text, flags=re.M)
        text = re.sub(r"\barg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0", r"arg[\1][\2]", text)
        text = re.sub(r"if \(res\[(\d+)\]!=0\) (res\[\1\]\[\d+\]=[^;\n]+;)", r"if (res[\1] != NULL) { \2 }", text)
        text = _SIGN.sub(lambda m: _sign_helper(m, real), text)
        out.append(re.sub(r"\b(casadi_\w+)\b", lambda m: names.get(m.group(1), m.group(1)), text))
    return "\n".join(out).rstrip("\n")


@dataclass(frozen=True)
class LawC:
    """The law's two files and the work sizes its C needs."""

    code: str
    header: str
    sizes: dict[str, int]


def law_files(function: ca.Function, spec: Spec, real: str) -> LawC:
    """``<design>_law.c`` and ``<design>_law.h``: CasADi's evaluation of the step Function, cut and patched."""
    code, header = casadi_code(function, real)
    name = function.name()
    sizes = casadi_sizes(header)
    notice = _NOTICE.search(code)
    values = {
        "banner": banner(spec, real),
        "notice": notice.group(0) if notice else "",
        "name": name,
        "NAME": _macro(name),
    }
    body = law_code(code, name, real)
    outputs = ", ".join(function.name_out())
    law_h = render("law.h.tmpl", real=real, outputs=outputs, **{f"sz_{k}": v for k, v in sizes.items()}, **values)
    return LawC(render("law.c.tmpl", items=body, **values), law_h, sizes)


def _macro(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", name).strip("_").upper()


def nu_macro(step: Step) -> str:
    """The C name of the number of commands: ``<P>_NY``, or ``<P>_NU`` when the commands are not one per position.

    ``<P>_NU`` is in the header only when it differs from ``<P>_NY`` (a quaternion measured, three torques),
    so a design with one command per position has the header it had before commands were counted apart.
    """
    return f"{step.prefix.upper()}_{'NY' if step.nu == step.ny else 'NU'}"


def _state_fields(step: Step) -> list[layout.Field]:
    """The members of ``<design>_state``: 64-bit first, then 32-bit, then the reals (no inner padding)."""
    P, ny, nx = step.prefix.upper(), step.ny, step.nx
    real = f"{step.prefix}_real"
    nest, nbeta = len(step.est_names), step.function.size1_out("beta")
    f = layout.field
    return [
        f("int64_t", "position", "unwrapped encoder positions, counts", f"{P}_NY", ny),
        f("int64_t", "r1_int", "position reference: integer counts ..."),
        f("int32_t", "last_counts", "last raw counter values", f"{P}_NY", ny),
        f("uint32_t", "counter_mask", f"{P}_COUNTER_MASK, or set after init"),
        f("uint32_t", "started", "0 until the first sample"),
        f("uint32_t", "fault", f"{P}_FAULT_* bits, latched until init"),
        f(real, "xc", ", ".join(step.state_names), f"{P}_NX", nx),
        f(real, "comp", "Kahan compensation of each state", f"{P}_NX", nx),
        f(real, "r1_frac", "... plus a fraction in [0, 1)"),
        f(real, "u", "commands before saturation, DAC counts, last sample", nu_macro(step), step.nu),
        f(real, "est", "theta_hat_i + beta_i, last sample", f"{P}_NEST" if nest else 1, max(nest, 1)),
        f(real, "beta", "beta_i, last sample", f"{P}_NBETA" if nbeta else 1, max(nbeta, 1)),
    ]


def _work_fields(step: Step, sizes: dict[str, int]) -> list[layout.Field]:
    """The members of ``<design>_work``: CasADi's argument and result pointers, iw and w where CasADi needs them."""
    P, ny, nx = step.prefix.upper(), step.ny, step.nx
    real = f"{step.prefix}_real"
    f = layout.field
    fields = [
        f(f"const {real} *", "arg", "CasADi's inputs: y, xc", sizes["arg"]),
        f(f"{real} *", "res", "CasADi's outputs: " + ", ".join(step.function.name_out()), sizes["res"]),
    ]
    if sizes["iw"]:
        fields.append(f("int", "iw", "CasADi's integer work", sizes["iw"]))
    if sizes["w"]:
        fields.append(f(real, "w", "CasADi's real work", sizes["w"]))
    fields += [
        f(real, "y", "the law's input: position error or positions, counts", f"{P}_NY", ny),
        f(real, "xc_next", "the law's increments dxc, then the next states", f"{P}_NX", nx),
        f(real, "comp_next", "the next Kahan compensations", f"{P}_NX", nx),
    ]
    if step.clamped:
        fields += [
            f(real, "xc_lo", "the projection box: lower bounds of the states ...", f"{P}_NX", nx),
            f(real, "xc_hi", "... and its upper bounds", f"{P}_NX", nx),
        ]
    fields.append(f(real, "dr1", "the position reference's advance this sample, counts"))
    return fields


def struct_sizes(step: Step, real: str, sizes: dict[str, int]) -> dict[str, dict[str, int]]:
    """sizeof ``state`` and ``work`` under each ABI of :data:`layout.ABIS`, from the members' layout."""
    state, work = _state_fields(step), _work_fields(step, sizes)
    types = {f"{step.prefix}_real": real}
    return {
        a.name: {"state": layout.size_of(state, a, types), "work": layout.size_of(work, a, types)} for a in layout.ABIS
    }


def abi_sizes(sizes: dict[str, dict[str, int]]) -> dict[str, object]:
    """A header's template arguments for the state and work structs' sizes on LP64 and ILP32 (``sizes``: bytes by
    data model, then by struct) and the machines of each data model."""
    lp64, ilp32 = layout.LP64, layout.ILP32
    return {
        "state_lp64": sizes[lp64.name]["state"],
        "state_ilp32": sizes[ilp32.name]["state"],
        "work_lp64": sizes[lp64.name]["work"],
        "work_ilp32": sizes[ilp32.name]["work"],
        "lp64_machines": lp64.machines,
        "ilp32_machines": ilp32.machines,
    }


def api_header(step: Step, spec: Spec, real: str, sizes: dict[str, int]) -> str:
    """``<design>.h``: the embedded API (state and work structs, init, step), the structs' sizes in its comment."""
    P, p = step.prefix.upper(), step.prefix
    if sizes["arg"] < len(INPUTS) or sizes["res"] < len(OUTPUTS):
        raise ValueError(f"CasADi's work sizes {sizes} hold fewer than the law's inputs and outputs")
    idx = "\n".join(f"#define {P}_XC_{_macro(n)} {i}" for i, n in enumerate(step.state_names))
    bytes_ = struct_sizes(step, real, sizes)
    target = spec.target
    fault_domain = ""
    if step.domain is not None:  # a measured input gain: its domain in counts (ny = 1)
        fault_domain = _block("domain_fault.h.tmpl", P=P, lo=step.domain[0], hi=step.domain[1])
    return render(
        "controller.h.tmpl",
        fault_domain=fault_domain,
        banner=banner(spec, real),
        P=P,
        p=p,
        real=real,
        nx=step.nx,
        ny=step.ny,
        ny_doc="measured positions (encoder counters)" + (" and commands" if step.nu == step.ny else ""),
        NU=nu_macro(step),
        nu_define="" if step.nu == step.ny else render("nu_define.h.tmpl", P=P, nu=step.nu).rstrip("\n"),
        nest=len(step.est_names),
        nbeta=step.function.size1_out("beta"),
        dt=c_literal(step.dt, real),
        u_max=c_literal(step.u_max, real),
        u_min=c_literal(step.u_lo, real),
        units_doc=""
        if target.position_unit == "counts"
        else f"/* The law works in {target.position_unit}: the step converts the counter at "
        f"{step.counts_per_unit!r} counts per {target.position_unit} and the command to DAC counts at "
        f"{1.0 / step.u_per_dac!r} per unit of u. */",
        xc_index=idx,
        xc_doc=escape.c_comment(", ".join(step.state_names)),
        state_struct=struct_text(_state_fields(step), f"{p}_state"),
        work_struct=struct_text(_work_fields(step, sizes), f"{p}_work"),
        **abi_sizes(bytes_),
        **{f"sz_{k}": v for k, v in sizes.items()},
    )


def _u_zeroing(step: Step, zero: str) -> dict[str, str]:
    """Where init and step set the commands to 0: in the counters' loop when there is one command per
    counter (the header's one-size layout), else in a loop of their own over ``<P>_NU``."""
    if step.nu == step.ny:
        return {"init_u_in": f"    s->u[i] = {zero};", "init_u": "", "step_u_in": f"    u[i] = {zero};", "step_u": ""}

    def loop(array: str) -> str:
        return _block("u_zeroing.c.tmpl", nu=nu_macro(step), array=array, zero=zero)

    return {"init_u_in": "", "init_u": loop("s->u"), "step_u_in": "", "step_u": loop("u")}


def api_source(step: Step, spec: Spec, real: str, sizes: dict[str, int]) -> str:
    """``<design>.c``: init and step around CasADi's law (integer unwrap, Kahan update, fault latch)."""
    P, p = step.prefix.upper(), step.prefix
    zero = c_literal(0.0, real)
    pairs = zip(step.state_names, step.x0, strict=True)
    init_xc = "\n".join(f"  s->xc[{P}_XC_{_macro(n)}] = {c_literal(v, real)};" for n, v in pairs)
    init_position = "\n".join(f"  s->position[{i}] = {v};" for i, v in enumerate(step.position0))
    if step.r1_tracked:
        form_y = _block("y_error.c.tmpl", p=p)
        r1_update = _block("r1_update.c.tmpl", p=p, floor="floorf" if real == "float" else "floor")
    else:
        form_y = _block("y_position.c.tmpl", p=p, P=P)
        r1_update = ""
    # a measured input gain: outside its domain the law (u = v / h(x1)) is not evaluated
    domain_guard = _block("domain_guard.c.tmpl", P=P) if step.domain is not None else ""
    return render(
        "controller.c.tmpl",
        domain_guard=domain_guard,
        banner=banner(spec, real),
        P=P,
        p=p,
        zero=zero,
        init_xc=init_xc,
        init_position=init_position,
        NU=nu_macro(step),
        **_u_zeroing(step, zero),
        est_len=f"{P}_NEST" if step.est_names else 1,
        beta_len=f"{P}_NBETA" if step.function.size1_out("beta") else 1,
        form_y=form_y,
        flush=c_literal(FLUSH, real),
        r1_update=r1_update,
        # without projection the law's bounds are not computed (a NULL result: CasADi skips them)
        res_lo="w.xc_lo" if step.clamped else "NULL",
        res_hi="w.xc_hi" if step.clamped else "NULL",
        clamp=_block("clamp.c.tmpl", zero=zero) if step.clamped else "",
        iw_arg="w.iw" if sizes["iw"] else "NULL",
        w_arg="w.w" if sizes["w"] else "NULL",
    )


#: RK4 substeps of the plant per sample without a spec to choose them by (see :func:`plant_substeps`).
SUBSTEPS = 4
#: The simulated plant's substeps are the fewest of these whose error bound stays within RK4_TOL_COUNTS.
SUBSTEP_CHOICES = (1, 2, 4, 8, 16, 32)
#: Largest position error, in encoder counts, the RK4 integration may add over RK4_HORIZON_S seconds.
RK4_TOL_COUNTS = 1e-3
RK4_HORIZON_S = 20.0
RK4_POINTS = 256  # states and commands drawn in the spec's operating box for the error estimate


@dataclass(frozen=True)
class Substeps:
    """The plant's RK4 substeps per sample, chosen by step doubling, and the error bound they keep.

    ``local_counts`` is the largest one-sample position error of ``n`` substeps (the difference to
    ``2 n`` times 16/15, Richardson's estimate for a fourth-order method) over ``points`` states and
    commands in the operating box; ``bound_counts`` that error summed over the samples of
    ``horizon_s`` seconds (the errors of successive samples added, none damped), in counts;
    ``local_x2`` the same one-sample estimate of the velocity.
    """

    n: int
    local_counts: float
    local_x2: float
    bound_counts: float
    horizon_s: float
    points: int

    def text(self) -> str:
        """One line for the generated plant's banner and the bench."""
        return (f"{self.n} RK4 substeps a sample, chosen by step doubling: position error <= "
                f"{self.bound_counts:.2g} counts over {self.horizon_s:g} s "
                f"(local {self.local_counts:.2g} counts)")  # fmt: skip


_SUBSTEPS: dict[tuple, Substeps] = {}


def _operating_box(model: PlantModel, spec: Spec) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The box where the error is estimated: x1's lower and upper ends per position, x2's half-width per
    velocity, the command's. 1.5 times the largest of the initial state, the reference's set-point and
    one unit; x1 within half of the way to each end of the plant's domain (where one is given: a measured
    input gain's, singular at its ends); the command within the actuator's limit."""
    n, n2 = model.n, model.n2
    x1_0 = spec.initial["x1"] if isinstance(spec.initial["x1"], tuple) else (spec.initial["x1"],)
    x2_0 = spec.initial["x2"] if isinstance(spec.initial["x2"], tuple) else (spec.initial["x2"],)
    sp = spec.reference.setpoint if spec.reference.kind != "none" else None
    vel = bool(spec.reference.velocity)
    sp = max(abs(float(v)) for v in (sp if isinstance(sp, tuple) else (sp,))) if sp is not None else 0.0
    x1 = np.array([1.5 * max(abs(float(v)), 0.0 if vel else sp, 1.0) for v in x1_0] * (n // len(x1_0)))
    x2 = np.array([1.5 * max(abs(float(v)), sp if vel else 0.0, 1.0) for v in x2_0] * (n2 // len(x2_0)))
    lo, hi = -x1, x1.copy()
    if model.domain is not None:
        end_lo, end_hi = model.domain
        if end_lo is not None:
            lo = np.maximum(lo, 0.5 * float(end_lo))
        if end_hi is not None:
            hi = np.minimum(hi, 0.5 * float(end_hi))
    return lo, hi, x2, float(spec.target.u_max)


def plant_substeps(model: PlantModel, spec: Spec) -> Substeps:
    """The fewest RK4 substeps (of SUBSTEP_CHOICES) whose position error bound stays within RK4_TOL_COUNTS.

    Step doubling at RK4_POINTS states and commands drawn (a fixed seed) in the operating box of
    the spec, at the sample period and the spec's true parameters (a campaign's sampled plants
    are integrated with the same substeps); when none keeps it (rounding dominates), the largest
    with its bound; without a [target], SUBSTEPS. Cached per spec and parameters.
    """
    if spec.target is None:
        return Substeps(SUBSTEPS, float("nan"), float("nan"), float("nan"), RK4_HORIZON_S, 0)
    # everything the choice depends on (a spec edited in memory keeps its text's hash)
    key = (spec.sha256, spec.source, repr(spec.target), repr(spec.initial), repr(spec.reference),
           tuple(model.p_names), tuple(float(v) for v in model.p_values), model.n, model.n2, model.nu,
           str(model.accel), str(model.rate), model.unit_norm, model.domain)  # fmt: skip
    if key in _SUBSTEPS:
        return _SUBSTEPS[key]
    n = model.n
    x1_lo, x1_hi, x2, umax = _operating_box(model, spec)
    rng = np.random.default_rng(0)
    X1 = rng.uniform(x1_lo[:, None], x1_hi[:, None], (n, RK4_POINTS))
    if model.unit_norm:  # the positions the plant takes: on the unit sphere (a quaternion)
        X1 = X1 / np.linalg.norm(X1, axis=0, keepdims=True)
    X = np.vstack([X1, rng.uniform(-x2[:, None], x2[:, None], (model.n2, RK4_POINTS))])
    U = rng.uniform(spec.target.u_low, umax, (model.nu, RK4_POINTS))  # the actuator's range
    p = np.tile(np.asarray(model.p_values, dtype=float).reshape(-1, 1), (1, RK4_POINTS))
    dt = 1.0 / float(spec.target.rate_hz)
    cpu = float(spec.target.counts_per_position_unit)
    samples = RK4_HORIZON_S * float(spec.target.rate_hz)
    prev = None
    chosen = None
    for m in (*SUBSTEP_CHOICES, 2 * SUBSTEP_CHOICES[-1]):
        fun = plant_function(model, "plant", substeps=m).map(RK4_POINTS)
        args = [X, U] + ([p] if model.p_values else [np.zeros((0, RK4_POINTS))]) + [dt]
        xn = np.array(fun(*args))
        if prev is not None:
            diff = np.abs(prev[1] - xn) * 16.0 / 15.0
            local1 = float(np.max(diff[:n])) * cpu
            local2 = float(np.max(diff[n:]))
            chosen = Substeps(prev[0], local1, local2, local1 * samples, RK4_HORIZON_S, RK4_POINTS)
            if not chosen.bound_counts > RK4_TOL_COUNTS:  # within the tolerance (NaN: a bad box, take the next)
                break
        prev = (m, xn)
    assert chosen is not None
    _SUBSTEPS[key] = chosen
    return chosen


def plant_function(model: PlantModel, name: str, substeps: int = SUBSTEPS) -> ca.Function:
    r"""``substeps`` classic RK4 steps of the plant over one sample, ``(x, u, p, dt) -> x_next``, ``x = (x1, x2)``.

    The command is held (zero-order hold). The C target loop and its Python twin both evaluate
    this one Function (CasADi's C and CasADi's virtual machine run the same instructions). With
    ``model.rate`` the kinematics are :math:`\dot x_1` = rate instead of x2, and with
    ``model.unit_norm`` x1 is divided by its length after the sample (a quaternion).
    """
    n = model.n
    x = ca.SX.sym("x", n + model.n2)
    dt = ca.SX.sym("dt")
    h = dt / float(substeps)
    rate = model.x2 if model.rate is None else model.rate

    def f(xx: ca.SX) -> ca.SX:
        out = ca.substitute([rate, model.accel], [model.x1, model.x2], [xx[:n], xx[n:]])
        return ca.vertcat(*out)

    xk = x
    for _ in range(substeps):
        k1 = f(xk)
        k2 = f(xk + 0.5 * h * k1)
        k3 = f(xk + 0.5 * h * k2)
        k4 = f(xk + h * k3)
        xk = xk + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    if model.unit_norm:
        xk = ca.vertcat(xk[:n] / ca.norm_2(xk[:n]), xk[n:])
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
        position_unit=escape.c_comment(t.position_unit if t.position_unit != "counts" else "count (x1 is in counts)"),
        dac_max=t.dac_max,
        dac_min=t.dac_min,
        u_per_dac=repr(float(step.u_per_dac)),
        x1_0=", ".join(repr(float(v)) for v in x1_0),
        x2_0=", ".join(repr(float(v)) for v in x2_0),
        p_values=vals,
        p_names=escape.c_comment(", ".join(model.p_names) or "none"),
        p_names_c=", ".join(escape.c_string(n) for n in model.p_names) or '""',
        P_lower=step.prefix,
        sz_arg=max(sz["arg"], 4),
        sz_res=max(sz["res"], 1),
        sz_iw=max(sz["iw"], 1),
        sz_w=max(sz["w"], 1),
    )


def binding_header(step: Step, spec: Spec, real: str, fixed: object = None) -> str:
    """Generic names for the target loop: ``aof_state``, ``aof_init``, ``AOF_STEP``, sizes and names.

    ``fixed`` (a fixed-point step) makes the logged values its integers scaled by their formats.
    """
    P, p = step.prefix.upper(), step.prefix
    if fixed is None:
        values = _block("binding_values.h.tmpl")
    else:
        values = _block("fixed/binding_values.h.tmpl", P=P, real=real,
                        est_len=f"{P}_NEST" if step.est_names else 1,
                        beta_len=f"{P}_NBETA" if step.function.size1_out("beta") else 1)  # fmt: skip
    r2 = step.state_names.index("r2_dev") if "r2_dev" in step.state_names else -1
    x2_0 = spec.initial["x2"]
    nv = len(x2_0) if isinstance(x2_0, tuple) else 1
    shape = ""  # the loop's defaults are one command and one velocity per position
    if (step.nu, nv) != (step.ny, step.ny):
        shape = render("loop_shape.h.tmpl", NU=nu_macro(step), nv=nv).rstrip("\n")
    return render(
        "binding.h.tmpl",
        banner=banner(spec, real),
        P=P,
        p=p,
        real=real,
        xc_names=", ".join(escape.c_string(n) for n in step.state_names),
        est_names=", ".join(escape.c_string(n) for n in step.est_names) or '""',
        r2_index=r2,
        r2_offset=repr(float(step.r2_offset)),
        shape=shape,
        values=values,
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
    law = law_files(step.function, spec, real)
    p = step.prefix
    files = {
        f"{p}_law.c": law.code,
        f"{p}_law.h": law.header,
        f"{p}.h": api_header(step, spec, real, law.sizes),
        f"{p}.c": api_source(step, spec, real, law.sizes),
    }
    if model is not None:
        files.update(sim_files(step, spec, model, real))
    return Generated(f"{p}_{real}", files)


def sim_files(step: Step, spec: Spec, model: PlantModel, real: str, fixed: object = None) -> dict[str, str]:
    """The target loop's files, under ``sim/``: the simulated plant (CasADi's C, in double), the target's
    numbers and the generic binding (``fixed``: a fixed-point step's, see :func:`binding_header`)."""
    p = step.prefix
    sub = plant_substeps(model, spec)
    plant = plant_function(model, f"{p}_plant", substeps=sub.n)
    pcode, pheader = casadi_code(plant, "double")
    pban = banner(spec, "plant, double").replace(" * generated;", f" * {sub.text()}.\n * generated;")
    return {
        f"sim/{p}_plant.c": pban + pcode,
        f"sim/{p}_plant.h": pban + pheader,
        f"sim/{p}_target.h": target_header(step, spec, model, plant),
        "sim/aof_controller.h": binding_header(step, spec, real, fixed),
    }
