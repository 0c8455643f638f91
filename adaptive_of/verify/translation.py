"""Translation validation: Frama-C WP proves, in real arithmetic, that the generated law computes the proof's law.

The statement. Each output of the step's law (``NAME_law``: the command, its saturation, every
Euler increment, estimate, beta and the reference's advance) equals, in real arithmetic, the
law of the proof: :func:`adaptive_of.codegen.exact_step.exact_step`, the SymPy expressions the
prover checked, printed as ACSL by :class:`AcslPrinter` (never from CasADi's graph). WP
(``frama-c -wp -wp-model real``) reads the C, the provers Debian has (Qed, CVC4, Z3) close
the goals. Each goal is an ACSL ``check`` (proven on its own, assumed by none).

What WP reads. CasADi's law file with two mechanical changes (:func:`wp_copy`): every floating
literal is written as the exact number it rounds (:func:`~adaptive_of.codegen.exact_step.literal_value`:
``9.9999999999999995e-08`` -> ``(1.0/10000000.0)``; the table is in the report, and the round-off
bound carries each literal's distance to its number), and each output is written
unconditionally (the ``res[i] != NULL`` tests, true in the step for every output it uses, are
dropped). The libm functions are ACSL logic functions (``codegen/templates/wp_libm.h.tmpl``).

Two spellings help the provers without changing what is proven. The command is stated in terms
of the law's own estimates (``u = -sbar theta_1 - ...``, the estimates being the step's ``est``
outputs, each a goal of its own), and the saturated command in terms of the C's command
(``u_sat = min(max(u, -u_max), u_max)``, ``u`` being goal ``u_j``): the chain of them is the law. And an odd function's
argument may be negated (``tanh t = -tanh(-t)``; an even one's too): a goal the provers do not
close is retried with those arguments negated, then split on its cases (``-wp-split``). A goal
still open is reported as unproven, with the prover's last word, and not counted.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import sympy as sp

from ..codegen import (
    OUTPUTS,
    ExactStep,
    Step,
    banner,
    build_step,
    c_literal,
    cache_root,
    exact_step,
    law_files,
    law_numbers,
    literal_value,
    render,
)
from ..core import AdaptiveOfError, JSONObject, Result, lncosh

#: The provers asked, in turn, after Qed (those why3 finds on the machine: Debian's cvc4 and z3).
PROVERS = ("cvc4", "z3")
TIMEOUT_S = (10, 10, 30)  # each prover, each goal: per attempt (as written, negated, split)
#: Wall seconds of one attempt (None: bounded by the per-goal timeouts alone). The split attempt can make
#: hundreds of parts (cmg_rotor_robust's took 33 min on a loaded machine); what is still open at the limit
#: stays listed as unproven.
WALL_S: tuple[float | None, ...] = (None, None, 240.0)
#: WP options that keep Qed's simplification fast (measured: 14 s -> 5 s a goal on cmg_rotor's law).
WP_OPTIONS = ("-wp-no-pruning", "-wp-no-core", "-wp-no-ground")
HARNESS = "wp_harness.c.tmpl"
LIBM = "wp_libm.h.tmpl"
ODD = ("tanh", "sin", "tan", "atan", "sinh", "asinh")
EVEN = ("lncosh", "cos", "cosh")


class WPError(AdaptiveOfError):
    """WP could not be run (Frama-C stopped on an error of its own)."""


@dataclass(frozen=True)
class Goal(Result):
    """One equality goal: its name (``u_0``, ``dxc_3``), what it states, its status and the prover that closed it."""

    name: str
    states: str
    proved: bool
    prover: str = ""
    seconds: float = 0.0
    attempt: str = ""
    note: str = ""

    def as_dict(self) -> JSONObject:
        """JSON-ready."""
        return {"name": self.name, "states": self.states, "proved": self.proved, "prover": self.prover,
                "seconds": self.seconds, "attempt": self.attempt, "note": self.note}  # fmt: skip


@dataclass(frozen=True)
class LawProof(Result):
    """WP's verdict on the law: :meth:`as_dict` is ``prove-c --roundoff``'s ``wp``."""

    design: str
    real: str
    goals: tuple[Goal, ...]
    provers: tuple[str, ...]
    seconds: float
    version: str
    folder: str
    command: str
    literals: tuple[dict[str, str], ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def proved(self) -> int:
        return sum(g.proved for g in self.goals)

    @property
    def unproven(self) -> list[str]:
        return [g.name for g in self.goals if not g.proved]

    def as_dict(self) -> JSONObject:
        """JSON-ready: the goals' counts and status, the harness and its command."""
        return {
            "goals": len(self.goals),
            "proved": self.proved,
            "prover": "Qed, " + ", ".join(p.upper() for p in self.provers) if self.provers else "Qed",
            "seconds": self.seconds,
            "unproven": self.unproven,
            "status": [g.as_dict() for g in self.goals],
            "version": self.version,
            "harness": self.folder,
            "command": self.command,
            "literals": list(self.literals),
            "notes": list(self.notes),
        }

    def text(self) -> str:
        rows = [f"  WP (real model, {', '.join(('Qed',) + self.provers)}): {self.proved} of {len(self.goals)} "
                f"equality goals proved in {self.seconds:.1f} s"]  # fmt: skip
        rows += [f"    unproven: {g.name} ({g.note or 'no prover closed it'})" for g in self.goals if not g.proved]
        return "\n".join(rows)


# ------------------------------------------------------------------------------------------- the C WP reads
_LITERAL = re.compile(r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(f?)(?![\w.])")
_STORE = re.compile(r"if \(res\[(\d+)\] != NULL\) \{ (res\[\1\]\[\d+\]=[^;\n]+;) \}")


def spell(c: sp.Expr) -> str:
    """An exact number as a C expression whose value in WP's real model is that number (aof_ln2, aof_pi named)."""
    c = sp.sympify(c)
    if c == sp.log(2):
        return "aof_ln2"
    coeff, rest = c.as_coeff_Mul()
    coeff = sp.Rational(coeff)
    num = f"{coeff.p}.0" if coeff.q == 1 else f"({coeff.p}.0/{coeff.q}.0)"
    if rest == 1:
        return num
    base, power = rest.as_base_exp()
    if base != sp.pi or not power.is_Integer:
        raise ValueError(f"no C spelling of the exact number {c}")
    pis = "*".join(["aof_pi"] * abs(int(power)))
    return f"({num}*{pis})" if power > 0 else f"({num}/({pis}))"


def literal_table(step: Step, real: str, numbers: frozenset = frozenset()) -> dict[str, sp.Expr]:
    """Each literal of the law's C (its text) -> the exact number it stands for (a number of the law's first).

    The literals come from the step Function's constants (double: CasADi's 17 digits; float: that
    double rounded to float); literals the C adds (the sign helper's 0 and 1) are their own value.
    """
    table: dict[str, sp.Expr] = {}
    f = step.function
    for k in range(f.n_instructions()):
        if f.instruction_id(k) != ca.OP_CONST:
            continue
        v = abs(float(f.instruction_constant(k)))  # the C writes a negative literal as - and the number
        exact = literal_value(v, numbers)
        for text in filter(None, _texts(v, real)):
            if text in table and table[text] != exact:
                raise WPError(f"the literal {text} stands for both {table[text]} and {exact}")

            table[text] = exact
    return table


def _texts(v: float, real: str) -> list[str]:
    """The spellings a constant may have in the law's C (CasADi's for double, c_literal's for float)."""
    if real == "float":
        return [c_literal(abs(v), "float")[:-1]]
    return [f"{abs(v):.16e}", repr(abs(v)), f"{abs(v):.16g}", f"{int(abs(v))}." if float(v).is_integer() else ""]


def wp_copy(law_c: str, table: dict[str, sp.Expr]) -> tuple[str, list[dict[str, str]]]:
    """The law's C as WP reads it: literals spelled exactly, every output stored, the libm header of logic functions."""
    start = law_c.index("static ")
    used: dict[str, str] = {}

    def respell(m: re.Match) -> str:
        text = m.group(1)
        exact = table.get(text)
        if exact is None:
            exact = sp.Rational(text) if "." in text or "e" in text.lower() else sp.Integer(text)
        used[text + m.group(2)] = sp.sstr(exact)
        return spell(exact)

    body = _LITERAL.sub(respell, law_c[start:])
    body = _STORE.sub(r"\2", body)
    head = law_c[:start].replace("#include <math.h>", '#include "aof_wp_libm.h"')
    rows = [{"literal": k, "exact": v} for k, v in sorted(used.items())]
    return head + body, rows


# ------------------------------------------------------------------------------------------- the law in ACSL
class AcslPrinter(sp.printing.str.StrPrinter):
    """ACSL for the SymPy law: exact rationals, the libm as logic functions, tanh and ln cosh in the step's forms.

    ``shared``: the step writes tanh and ln cosh with one expm1 (:mod:`adaptive_of.codegen.shared_exp`),
    tanh t = sgn(t) (-m / (2 + m)) and ln cosh t = |t| + log1p(m + 1) - ln 2 with m = expm1(-2|t|);
    else tanh is the libm's and ln cosh is |t| + log1p(exp(-2|t|)) - ln 2. ``flip``: write each odd
    function as minus itself at the negated argument (and each even one at the negated argument).
    ``names``: symbol -> ACSL name (the estimates as the step's ``est`` outputs).
    """

    def __init__(self, shared: bool, flip: bool = False, names: dict[sp.Symbol, str] | None = None) -> None:
        super().__init__()
        self.shared, self.flip, self.names = shared, flip, names or {}

    def _print_Symbol(self, s: sp.Symbol) -> str:
        return self.names.get(s) or re.sub(r"\W", "_", s.name)

    def _print_Integer(self, e: sp.Integer) -> str:
        return f"{e.p}.0"

    def _print_Rational(self, e: sp.Rational) -> str:
        return f"({e.p}.0/{e.q}.0)"

    def _print_Float(self, e: sp.Float) -> str:
        raise ValueError(f"a float {e} in the exact law")

    def _print_Pi(self, e: sp.Expr) -> str:
        return "aof_pi"

    def _print_Exp1(self, e: sp.Expr) -> str:
        return "aof_exp(1.0)"

    def _print_Pow(self, e: sp.Pow) -> str:
        b, x = e.args
        if x.is_Integer and x > 0:
            return "(" + "*".join([f"({self._print(b)})"] * int(x)) + ")"
        if x.is_Integer and x < 0:
            return "(1.0/(" + "*".join([f"({self._print(b)})"] * int(-x)) + "))"
        if x == sp.Rational(1, 2):
            return f"aof_sqrt({self._print(b)})"
        raise ValueError(f"no ACSL for the power {e}")

    def _print_Mul(self, e: sp.Mul) -> str:
        return "(" + "*".join(f"({self._print(a)})" for a in e.args) + ")"

    def _print_Add(self, e: sp.Add) -> str:
        return "(" + "+".join(f"({self._print(a)})" for a in e.args) + ")"

    def _print_Abs(self, e: sp.Abs) -> str:
        return f"\\abs({self._print(e.args[0])})"

    def _print_sign(self, e: sp.Expr) -> str:
        t = self._print(e.args[0])
        return f"({t} < 0.0 ? -1.0 : ({t} > 0.0 ? 1.0 : 0.0))"

    def _print_Min(self, e: sp.Expr) -> str:
        out = self._print(e.args[0])
        for a in e.args[1:]:
            out = f"\\min({out}, {self._print(a)})"
        return out

    def _print_Max(self, e: sp.Expr) -> str:
        out = self._print(e.args[0])
        for a in e.args[1:]:
            out = f"\\max({out}, {self._print(a)})"
        return out

    def _forms(self, name: str, t: str) -> str:
        abs_t = f"\\abs({t})"
        if name == "tanh" and self.shared:
            m = f"aof_expm1(-2.0*{abs_t})"
            return f"(({t} < 0.0 ? -1.0 : ({t} > 0.0 ? 1.0 : 0.0)) * (-(({m}) / (2.0 + ({m})))))"
        if name == "lncosh":
            e2 = f"(aof_expm1(-2.0*{abs_t}) + 1.0)" if self.shared else f"aof_exp(-2.0*{abs_t})"
            return f"({abs_t} + aof_log1p({e2}) - aof_ln2)"
        return f"aof_{name}({t})"

    def _print_Function(self, e: sp.Expr) -> str:
        name = "lncosh" if isinstance(e, lncosh) else type(e).__name__
        if name not in ODD + EVEN + ("exp", "log", "sqrt"):
            raise ValueError(f"no ACSL for {name}")
        t = self._print(e.args[0])
        if self.flip and name in ODD:
            return f"(-{self._forms(name, f'(-{t})')})"
        if self.flip and name in EVEN:
            return self._forms(name, f"(-{t})")
        return self._forms(name, t)


def _staged_u(law: ExactStep) -> tuple[dict[sp.Symbol, sp.Expr], dict[sp.Symbol, str]]:
    """theta_hat_i -> est_i - (est_i - theta_hat_i): the command stated in terms of the estimates (see the module)."""
    est = law.outputs["est"]
    marks = sp.symbols(f"aof_est_0:{len(est)}", real=True)
    stage: dict[sp.Symbol, sp.Expr] = {}
    for k, e in enumerate(est):
        for s in law.xc:
            if s not in stage and sp.diff(e, s) == 1 and not (e - s).has(s):
                stage[s] = marks[k] - (e - s)
                break
    return stage, {m: f"aof_est[{k}]" for k, m in enumerate(marks)}


def checks(law: ExactStep, step: Step, shared: bool, flip: set[str] | None = None) -> list[tuple[str, str, str]]:
    """(goal name, ACSL check line, what it states) for every output of the law the C computes."""
    flip = flip or set()
    stage, names = _staged_u(law)
    out = []
    arrays = _arrays(step)
    for oname in OUTPUTS:
        if oname in ("xc_lo", "xc_hi") and not step.clamped:
            continue
        for j, e in enumerate(law.outputs[oname]):
            goal = f"{oname}_{j}"
            what, known = "the law", None
            if oname == "u_sat":  # the saturation of the C's own command, which goal u_j states is the law
                mark = sp.Symbol(f"aof_u_mark_{j}", real=True)
                e = e.xreplace({law.outputs["u"][j]: mark})
                if e.has(mark):
                    what, known = f"the saturation of the command (goal u_{j}: the command is the law)", {
                        mark: f"aof_u[{j}]"}  # fmt: skip
            elif oname == "u" and stage:
                e = sp.expand(e.xreplace(stage))
                what, known = "the law in terms of the estimates (each an est goal)", names
            pr = AcslPrinter(shared, goal in flip, known)
            out.append((goal, f"  //@ check {goal}: {arrays[oname]}[{j}] == {pr.doprint(e)};", what))
    return out


def _arrays(step: Step) -> dict[str, str]:
    return {name: f"aof_{name}" for name in OUTPUTS}


def harness(step: Step, law: ExactStep, real: str, spec: Any, shared: bool, flip: set[str], command: str) -> str:
    """The WP harness (``codegen/templates/wp_harness.c.tmpl``): the law called once, one check per output."""
    f = step.function
    params = [re.sub(r"\W", "_", s.name) for s in law.inputs]
    outs = "\n".join(f"static {real} aof_{name}[{max(f.nnz_out(i), 1)}];" for i, name in enumerate(OUTPUTS))
    return render(
        HARNESS,
        banner=banner(spec, real),
        law=f.name(),
        p=step.prefix,
        command=command,
        real=real,
        ny=step.ny,
        nx=step.nx,
        nres=len(OUTPUTS),
        outputs=outs,
        params=", ".join(f"{real} {p}" for p in params),
        set_inputs="\n".join(
            [f"  aof_y[{i}] = {p};" for i, p in enumerate(params[: step.ny])]
            + [f"  aof_xc[{i}] = {p};" for i, p in enumerate(params[step.ny :])]
        ),  # fmt: skip
        set_outputs="\n".join(f"  aof_res[{i}] = aof_{name};" for i, name in enumerate(OUTPUTS)),
        checks="\n".join(line for _, line, _ in checks(law, step, shared, flip)),
    )


# ------------------------------------------------------------------------------------------- running WP
def frama_c() -> str:
    """The frama-c executable (prove-c checks for it first; this says so again for a direct call)."""
    exe = shutil.which("frama-c")
    if exe is None:
        raise WPError("WP needs Frama-C: frama-c not found (Debian: apt-get install -y frama-c-base why3 cvc4 z3)")
    return exe


def why3_config() -> Path:
    """A why3 configuration listing the provers found on this machine (made once, in the build cache)."""
    path = cache_root() / "why3.conf"
    if path.is_file():
        return path
    why3 = shutil.which("why3")
    path.parent.mkdir(parents=True, exist_ok=True)
    if why3 is None:
        path.write_text("[main]\nmagic = 14\nmemlimit = 4000\ntimelimit = 5\n", encoding="utf-8")
        return path
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    subprocess.run([why3, "config", "detect", "-C", str(tmp)], capture_output=True, text=True)
    text = tmp.read_text(encoding="utf-8") if tmp.is_file() else "[main]\nmagic = 14\n"
    text = re.sub(r"^memlimit = \d+", "memlimit = 4000", text, flags=re.M)
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def provers(config: Path) -> tuple[str, ...]:
    """The provers of :data:`PROVERS` that why3 found (Debian's cvc4 and z3, when installed)."""
    text = config.read_text(encoding="utf-8")
    return tuple(p for p in PROVERS if re.search(rf'^name = "{p}"', text, flags=re.M | re.I))


_RESULT = re.compile(r"^\[wp\] \[(?P<who>[^\]]+)\] Goal typed_real_aof_wp_check_(?P<goal>\w+?)(?:_part\d+)?"
                     r"(?= |$)(?: : (?P<status>\w+))?(?P<rest>.*)$", re.M)  # fmt: skip


def _run(folder: Path, files: list[str], inline: list[str], goals: list[str], found: tuple[str, ...], split: bool,
         config: Path, timeout: int, wall: float | None) -> tuple[dict[str, tuple[bool, str, str]], str]:  # fmt: skip
    cmd = ["frama-c", "-wp", "-wp-model", "real", "-wp-prover", ",".join(("qed", *found))]
    cmd += ["-wp-timeout", str(timeout), "-wp-par", "2", *WP_OPTIONS, "-inline-calls", ",".join(inline)]
    cmd += ["-wp-fct", "aof_wp"]
    if split:
        cmd += ["-wp-split", "-wp-split-depth", "8"]
    if goals:
        cmd += ["-wp-prop", ",".join(goals)]
    cmd += files
    # its own process group, so that the limit stops the provers why3 started as well
    proc = subprocess.Popen([frama_c(), *cmd[1:]], cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            env={**os.environ, "PWD": str(folder.resolve()), "WHY3CONFIG": str(config)})  # fmt: skip
    try:
        stdout, stderr = proc.communicate(timeout=wall)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        note = f"open: the attempt stopped at its {wall:g} s limit"
        return {g: (False, "", note) for g in goals}, " ".join(cmd)
    log = stdout + stderr
    if proc.returncode != 0 or "[kernel] User Error" in log or "Plug-in wp aborted" in log:
        last = next((ln for ln in reversed(log.splitlines()) if ln.strip()), "no output")
        raise WPError(f"frama-c -wp failed on {folder}: {last.strip()}")
    parts: dict[str, list[tuple[bool, str, str]]] = {}
    for m in _RESULT.finditer(log):
        who = m.group("who")
        status = m.group("status") or who
        ok = status == "Valid"
        verdict = status if who == status else f"{status} ({who})"
        parts.setdefault(m.group("goal"), []).append((ok, who if ok else "", verdict))
    out = {}
    for g, ps in parts.items():
        ok = all(p[0] for p in ps)
        who = ", ".join(sorted({p[1] for p in ps if p[1]}))
        open_ = [p[2] for p in ps if not p[0]]
        out[g] = (ok, who, "" if ok else f"{len(open_)} of {len(ps)} part(s) open: " + ", ".join(sorted(set(open_))))
    return out, " ".join(cmd)


#: The attempts on the goals still open, in order: (name, odd/even arguments negated, split on cases).
ATTEMPTS = (("as written", False, False), ("arguments negated", True, False), ("arguments negated, split", True, True))


def prove_law(d: Any, real: str, folder: str | Path, law_c: str | None = None, goals: list[str] | None = None,
              attempts: int | None = None, timeout: int | None = None) -> LawProof:  # fmt: skip
    """WP on the law of ``d`` in ``real``: one equality goal per output (see the module's description).

    Parameters
    ----------
    d : Derivation
        The design.
    real : {"double", "float"}
        The precision of the C read.
    folder : str or Path
        Where the WP copy, the harness and the logs go.
    law_c : str, optional
        The law's C to read instead of the generated one (the tests' mutants).
    goals : list of str, optional
        Only these goals (``u_0``, ``dxc_2``, ...; default all).
    attempts : int, optional
        Only the first attempts of :data:`ATTEMPTS` (default all).
    timeout : int, optional
        Seconds per prover and goal (default :data:`TIMEOUT_S`, per attempt).
    """
    t0 = time.perf_counter()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    step = build_step(d.design)
    law = exact_step(d.design, step)
    spec = d.spec
    gen = law_files(step.function, spec, real)
    text = gen.code if law_c is None else law_c
    wp_c, literals = wp_copy(text, literal_table(step, real, law_numbers(law)))
    p = step.prefix
    f = step.function
    (folder / f"{p}_law.c").write_text(wp_c, encoding="utf-8")
    (folder / f"{p}_law.h").write_text(gen.header, encoding="utf-8")
    (folder / "aof_wp_libm.h").write_text(render(LIBM, banner=banner(spec, real), real=real,
                                                 f="f" if real == "float" else ""), encoding="utf-8")  # fmt: skip
    shared = any(f.instruction_id(k) == ca.OP_EXPM1 for k in range(f.n_instructions()))
    inline = sorted({f.name(), *re.findall(rf"static \w+ ({re.escape(f.name())}_\w+)\(", wp_c)})
    config = why3_config()
    found = provers(config)
    version = subprocess.run([frama_c(), "-version"], capture_output=True, text=True).stdout.strip()
    names = [g for g, _, _ in checks(law, step, shared) if goals is None or g in goals]
    states = {g: w for g, _, w in checks(law, step, shared)}
    result: dict[str, tuple[bool, str, str, str]] = {}
    command = ""
    # attempts: as written; the odd and even functions' arguments negated; then split on the cases
    tries = list(zip(ATTEMPTS, TIMEOUT_S, WALL_S, strict=True))[: attempts or len(ATTEMPTS)]
    for (attempt, flip, split), limit, wall in tries:
        todo = [g for g in names if not result.get(g, (False,))[0]]
        if not todo:
            break
        harness_c = f"{p}_wp.c"
        cmd_files = [harness_c, f"{p}_law.c"]
        (folder / harness_c).write_text(harness(step, law, real, spec, shared, set(todo) if flip else set(),
                                                "see the report's wp.command"), encoding="utf-8")  # fmt: skip
        got, command = _run(folder, cmd_files, inline, todo, found, split, config, timeout or limit, wall)
        for g in todo:
            ok, who, note = got.get(g, (False, "", "not scheduled"))
            if ok or g not in result:
                result[g] = (ok, who, attempt, note)
    goals = tuple(Goal(g, states[g], result[g][0], result[g][1] or ("Qed" if result[g][0] else ""), 0.0,
                       result[g][2], result[g][3]) for g in names)  # fmt: skip
    notes = []
    if not found:
        notes.append("why3 found neither cvc4 nor z3: only Qed was asked (Debian: apt-get install -y cvc4 z3)")
    return LawProof(spec.name, real, goals, found, time.perf_counter() - t0, version, str(folder), command,
                    tuple(literals), tuple(notes))  # fmt: skip


__all__ = ["AcslPrinter", "Goal", "LawProof", "WPError", "checks", "prove_law", "spell", "wp_copy"]
