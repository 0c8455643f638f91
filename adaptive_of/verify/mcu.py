"""The controller on a microcontroller: build a bare-metal Cortex-M image, run it under QEMU, compare with the host."""

from __future__ import annotations

import math
import os
import re
import shutil
import statistics
import string
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..codegen import WORDS, flags
from ..core import AdaptiveOfError, MissingToolError, SpecError

HARNESS = flags.HARNESS / "mcu"
HARNESS_FILES = (
    "startup.c",
    "measure.c",
    "replay.c",
    "mcu.h",
    "mcu.ld",
    "controller.h.tmpl",
    "libm_log.c",
    "libm_log.h",
    "replay_counts.h.tmpl",
    "replay_counts.c.tmpl",
    "libm_wrap_list.h.tmpl",
    "Makefile",  # the builds (host replay, board image, their libm-log twins): harness/mcu/Makefile
)
# libm functions the libm-log builds can wrap, by arity (double names; float adds "f")
UNARY = frozenset(
    "exp expm1 exp2 log log1p log2 log10 sqrt cbrt sin cos tan asin acos atan sinh cosh tanh asinh acosh atanh"
    " floor ceil trunc round fabs erf erfc".split()
)
BINARY = frozenset("fmax fmin pow atan2 hypot fmod copysign".split())
DEBIAN_PACKAGES = "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
# -ffp-contract=off on both sides: a fused multiply-add on one side only would differ in
# the last bit; the strict warnings are those the generated C is held to on the host.
CLOCK_HZ = 168e6  # the budget's reference clock: 1 ms at 168 MHz, one instruction per cycle
MAX_STEPS = 50001  # every sample's command and timing stay in the board's 1 MiB RAM (50 s at 1 kHz)
QEMU_SPIN_INSNS = 40000  # replay.c's aof_spin(20000): two instructions per turn
HEAP_SYMBOLS = frozenset({"malloc", "calloc", "realloc", "free", "_sbrk", "_malloc_r", "_free_r"})


class ToolchainError(MissingToolError):
    """A program the MCU build or run needs is not installed (exit 4)."""


class McuError(AdaptiveOfError):
    """Building or running the replay image failed."""


@dataclass(frozen=True)
class Cpu:
    """One supported target: the precision it runs, the QEMU board and the compiler flags."""

    name: str
    real: str
    machine: str
    flags: tuple[str, ...]


CPUS = {
    "cortex-m4f": Cpu(
        "cortex-m4f", "float", "mps2-an386", ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
    ),
    "cortex-m7d": Cpu(
        "cortex-m7d", "double", "mps2-an500", ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard")
    ),
    # ARMv6-M code (the M0/M0+ instruction set, no FPU, no 32 x 32 -> 64 multiply) on the Cortex-M3 board:
    # QEMU's only M0 board (microbit) has 16 KiB of RAM; the image's ELF attributes are checked to be v6-M
    "cortex-m0": Cpu("cortex-m0", "q31", "mps2-an385", ("-mcpu=cortex-m0", "-mthumb", "-mfloat-abi=soft")),
}
#: Short names accepted for the targets (the issue's spelling of the fixed-point one).
ALIASES = {"m0": "cortex-m0"}
#: The software floating-point helpers of libgcc: none may be called by a fixed-point controller.
FLOAT_HELPER = re.compile(
    r"^__aeabi_[fd]|^__(?:add|sub|mul|div|neg|fix|float|extend|trunc|cmp|eq|ne|lt|le|gt|ge|un)[sdt]f"
)


@dataclass(frozen=True, eq=False)
class McuReport:
    """What one replay on the emulated microcontroller measured.

    Attributes
    ----------
    design, cpu, machine, real : str
        The design, the target name, the QEMU board and the controller's precision.
    t_end : float
        Seconds of the host loop replayed.
    steps : int
        Samples replayed (``t_end * rate + 1``).
    counts_source : str
        Where the replayed encoder counts come from.
    u_bitexact_steps : int
        Samples whose command has the same bits on the target as on the host build.
    max_abs_u_diff : float
        Largest ``|u_target - u_host|`` over the replay, counts.
    first_diff_step : int or None
        The first sample whose command differs, ``None`` when all are equal.
    flash_bytes_controller : int
        text + rodata + data of the controller's object files (arm-none-eabi-size).
    flash_bytes_libm : int
        Code and constants the image links from newlib's libm for the controller.
    flash_bytes_counts : int
        The embedded counts (harness data, not part of a deployment).
    flash_bytes_image : int
        text + data of the whole replay image (harness, newlib, counts included).
    state_bytes : int
        ``sizeof`` the controller's state struct on the target.
    stack_bytes : dict
        ``painted``: the step's measured high-water mark (libm included); ``su``: the
        controller's own frames on the step's call chain from ``-fstack-usage``.
    ram_bytes : int
        ``state_bytes`` plus the painted stack high-water mark.
    insns_per_step : dict
        ``min``, ``median``, ``max``, ``mean`` instructions per step, measurement overhead
        (an empty call through the same code) subtracted.
    overhead_insns : float
        The subtracted overhead per timed call.
    insns_per_tick : float
        Instructions per SysTick tick, measured on a loop of known length (40 expected).
    resolution_insns : float
        Resolution of one per-step figure: instructions per tick over the timed repetitions.
    fraction_of_1ms_at_168mhz : dict
        ``median`` and ``max`` instructions per step over 168,000 (one instruction per cycle).
    libm_calls : tuple of str
        The libm functions the controller objects call.
    libm_ulps : dict
        Per libm function, newlib (target) against glibc (host) on the arguments of the run:
        ``target_calls``, ``host_calls`` (the host may inline some, e.g. ``floorf``),
        ``compared`` (target calls whose arguments the host also saw), ``differing`` and
        ``max_ulp`` among those; -1 for a function the log cannot wrap.
    runtime_calls : tuple of str
        Other external calls of the controller objects (libgcc helpers, ``memset``).
    fault : int
        The controller's fault flags at the end of the target replay.
    build_seconds, qemu_seconds : float
        Wall time of the builds and of the QEMU run.
    """

    design: str
    cpu: str
    machine: str
    real: str
    t_end: float
    steps: int
    counts_source: str
    u_bitexact_steps: int
    max_abs_u_diff: float
    first_diff_step: int | None
    flash_bytes_controller: int
    flash_bytes_libm: int
    flash_bytes_counts: int
    flash_bytes_image: int
    state_bytes: int
    stack_bytes: dict[str, int]
    ram_bytes: int
    insns_per_step: dict[str, float]
    overhead_insns: float
    insns_per_tick: float
    resolution_insns: float
    fraction_of_1ms_at_168mhz: dict[str, float]
    libm_calls: tuple[str, ...]
    libm_ulps: dict[str, dict[str, int]]
    runtime_calls: tuple[str, ...]
    fault: int
    build_seconds: float
    qemu_seconds: float
    notes: tuple[str, ...] = field(default=())
    elf_attributes: str = field(default="", repr=False)  # arm-none-eabi-readelf -A of the image, as read
    float_helpers: tuple[str, ...] = field(default=())  # software floating-point helpers the controller calls
    twin_bitexact_steps: int | None = None  # samples whose command equals the Python twin's (fixed point)
    cpu_arch: str = ""  # Tag_CPU_arch of the image
    u_frac: int | None = None  # fraction bits of a fixed-point command

    @property
    def bitexact(self) -> bool:
        """Every command bit-identical to the host build."""
        return self.u_bitexact_steps == self.steps

    def as_dict(self) -> dict[str, Any]:
        """The report as JSON-ready values.

        Returns
        -------
        dict
            One key per attribute (tuples as lists).
        """
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def text(self) -> str:
        """The report as lines for a terminal.

        Returns
        -------
        str
            A few labelled lines, newline-terminated.
        """
        ins, frac, st = self.insns_per_step, self.fraction_of_1ms_at_168mhz, self.stack_bytes
        exact = "bit-identical" if self.bitexact else f"first difference at sample {self.first_diff_step}"
        lines = [
            f"{self.design} ({self.real}) on {self.cpu}, QEMU {self.machine}, {self.t_end:g} s replayed",
            f"  counts: {self.counts_source}",
            f"  commands: {self.u_bitexact_steps}/{self.steps} bit-identical to the host {self.real} build"
            f" ({exact}; max |du| {self.max_abs_u_diff:.3g} counts)",
            *(
                [
                    f"  commands: {self.twin_bitexact_steps}/{self.steps} bit-identical to the Python twin of the"
                    f" {self.real} step (Q{self.u_frac} integers)"
                ]
                if self.twin_bitexact_steps is not None
                else []
            ),
            *(
                [
                    f"  instruction set: {self.cpu_arch} (the image's ELF attributes); software floating-point helpers"
                    f" called by the controller: {', '.join(self.float_helpers) or 'none'}"
                ]
                if self.cpu_arch
                else []
            ),
            f"  instructions per step: min {ins['min']:.0f}, median {ins['median']:.0f}, max {ins['max']:.0f},"
            f" mean {ins['mean']:.1f} (QEMU -icount shift=0, SysTick; overhead of an empty call,"
            f" {self.overhead_insns:.1f}, subtracted; resolution {self.resolution_insns:g})",
            f"  share of a 1 ms period at 168 MHz, assuming one instruction per cycle:"
            f" median {100 * frac['median']:.2f} %, max {100 * frac['max']:.2f} %",
            f"  flash: controller objects {self.flash_bytes_controller} B, newlib libm linked for it"
            f" {self.flash_bytes_libm} B; whole replay image {self.flash_bytes_image} B"
            f" (of which {self.flash_bytes_counts} B recorded counts)",
            f"  RAM: {self.ram_bytes} B = state {self.state_bytes} B + stack high-water {st['painted']} B"
            f" (painted; -fstack-usage of the controller's own frames: {st['su']} B, libm not included)",
            f"  libm calls: {', '.join(self.libm_calls) or 'none'}; other calls:"
            f" {', '.join(self.runtime_calls) or 'none'}; fault flags at the end: {self.fault}",
            f"  build {self.build_seconds:.2f} s, QEMU run {self.qemu_seconds:.2f} s",
            "  libm, newlib (target) against glibc (host) on the arguments of this run:",
        ]
        for f, row in self.libm_ulps.items():
            if row["target_calls"] < 0:
                lines.append(f"    {f}: not compared (no logging wrapper for its signature)")
            else:
                lines.append(
                    f"    {f}: {row['target_calls']} calls on the target, {row['host_calls']} on the host,"
                    f" {row['compared']} with the same arguments, {row['differing']} differ, max {row['max_ulp']} ulp"
                )
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines) + "\n"


def compare(
    host_bits: Sequence[int], target_bits: Sequence[int], real: str, per_sample: int = 1
) -> tuple[int, float, int | None]:
    """Compare two command sequences given as raw IEEE bits.

    Parameters
    ----------
    host_bits, target_bits : sequence of int
        The commands' bit patterns, ``per_sample`` a sample (32-bit for float, 64-bit for double).
    real : {"float", "double"}
        The precision of both.
    per_sample : int
        Commands a sample: a sample is equal when all of its commands are.

    Returns
    -------
    equal : int
        Samples with identical bits.
    max_abs_diff : float
        Largest absolute difference of the values (``inf`` where only one is finite).
    first : int or None
        Index of the first differing sample, ``None`` when all agree.
    """
    if len(host_bits) != len(target_bits):
        raise McuError(f"the target sent {len(target_bits)} commands, the host {len(host_bits)}")
    if real in ("q31", "q15"):  # integers: the difference of the raw values (the caller scales them)
        ints, floats = np.uint32, np.int32
    else:
        ints, floats = (np.uint32, np.float32) if real == "float" else (np.uint64, np.float64)
    h = np.asarray(host_bits, dtype=ints)
    t = np.asarray(target_bits, dtype=ints)
    same = h == t
    rows = same.reshape(-1, per_sample).all(axis=1)
    if same.all():
        return len(rows), 0.0, None
    with np.errstate(invalid="ignore", over="ignore"):
        diff = np.abs(h.view(floats).astype(np.float64) - t.view(floats).astype(np.float64))
    diff = np.where(same, 0.0, np.nan_to_num(diff, nan=math.inf))
    return int(rows.sum()), float(diff.max()), int(np.argmin(rows))


def _need(program: str) -> str:
    path = shutil.which(program)
    if path is None:
        raise ToolchainError(f"{program} not found: install the Debian packages {DEBIAN_PACKAGES} (and gcc)")
    return path


def _run(cmd: list[str], cwd: Path, what: str, timeout: float = 120.0) -> str:
    """Run a program in ``cwd`` and return its standard output.

    The output goes through a file, not a pipe: through a pipe, one QEMU run delivered only
    14881 of 20001 commands (its semihosting console appears to drop output into a full pipe).
    """
    with tempfile.TemporaryFile("w+") as out:
        try:
            res = subprocess.run(cmd, cwd=cwd, stdout=out, stderr=subprocess.PIPE, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise McuError(f"{what} did not finish within {timeout:g} s") from None
        out.seek(0)
        text = out.read()
    if res.returncode != 0:
        detail = (res.stderr.strip() or text.strip()).splitlines()
        raise McuError(f"{what} failed (exit {res.returncode}): {detail[0] if detail else 'no output'}")
    return text


def _counts(design: Any, t_end: float, fixed: Any = None) -> tuple[np.ndarray, str]:
    """Encoder counts per sample of the host loop, as the raw 32-bit counter the step reads.

    The loop logs every sample (``every=1``), whatever the rate: a simulation decimates a long
    run to about 25,000 rows, which a 2 kHz design reaches at 12.5 s. The log stays small: the
    replay holds at most :data:`MAX_STEPS` samples, checked before the run.
    """
    from ..sim import runs

    what = f" of the {fixed.real} controller" if fixed is not None else ""
    kw = {"fixed": fixed} if fixed is not None else {}
    try:
        counts = _count_columns(runs.simulate(design, "c", t_end, every=1, **kw))
        source = f"the host C loop{what} (aof.simulate, mode c)"
    except (AdaptiveOfError, KeyError) as exc:
        if isinstance(exc, SpecError):
            raise
        # Where the C loop cannot be built, its Python twin, tested equal to it to the last bit.
        counts = _count_columns(runs.simulate(design, "discrete", t_end, every=1, **kw))
        source = "the Python twin of the host loop (aof.simulate, mode discrete; the C loop failed here)"
    c = np.asarray(counts, dtype=np.float64)
    n = int(math.floor(t_end * design.spec.target.rate_hz + 0.5)) + 1
    if len(c) != n:
        raise McuError(f"the host loop logged {len(c)} samples of {n}: a decimated log cannot be replayed")
    if not np.all(np.isfinite(c)) or np.any(c != np.floor(c)):
        raise McuError("the host loop's counts column is not integer")
    # the hardware counter wraps at 32 bits, as the loop's read_encoder()
    raw = ((c.astype(np.int64) & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000
    return raw.astype(np.int32), source


def _count_columns(run: Any) -> np.ndarray:
    """The counters of a run, one row per sample (one column per measured position)."""
    c = run.columns
    if "counts" in c:
        return np.asarray(c["counts"])
    return np.column_stack([np.asarray(v) for v in _series(c, "counts")])


def _series(c: dict[str, Any], name: str) -> list[Any]:
    out, i = [], 1
    while f"{name}_{i}" in c:
        out.append(c[f"{name}_{i}"])
        i += 1
    if not out:
        raise KeyError(name)
    return out


def _counts_source(counts: np.ndarray) -> tuple[str, str]:
    """replay_counts.h and .c: the samples' counters, row after row (AOF_N_COUNTS samples of AOF_NY each)."""
    n = len(counts)
    flat = np.asarray(counts).reshape(n, -1).ravel()
    size = "AOF_N_COUNTS" if flat.size == n else f"AOF_N_COUNTS * {flat.size // n}"
    header = _template("replay_counts.h.tmpl", n=n, size=size)
    # INT32_MIN cannot be written as a literal; (-2147483647 - 1) can
    vals = [str(int(v)) if v != -(2**31) else "(-2147483647 - 1)" for v in flat]
    rows = ",\n".join(", ".join(vals[i : i + 12]) for i in range(0, len(vals), 12))
    return header, _template("replay_counts.c.tmpl", size=size, rows=rows)


def _template(name: str, **values: object) -> str:
    """A file of the MCU harness's templates (``harness/mcu/*.tmpl``, string.Template: no logic) filled in."""
    return string.Template((HARNESS / name).read_text()).substitute({k: str(v) for k, v in values.items()})


def _parse(text: str, widths: dict[str, int] | None = None) -> tuple[dict[str, list[int]], dict[str, int]]:
    """replay.c's output: hex arrays by tag (words of ``widths[tag]`` digits) and ``k NAME VALUE`` scalars."""
    hexes: dict[str, list[str]] = {}
    scalars: dict[str, int] = {}
    for line in text.splitlines():
        if line.startswith("k "):
            _, name, value = line.split()
            scalars[name] = int(value)
        elif len(line) > 2 and line[1] == ":":
            hexes.setdefault(line[0], []).append(line[2:])
    if scalars.get("done") != 1:
        raise McuError("the replay output is incomplete (no end marker)")
    width = {"u": 2 * scalars["real_bytes"], "t": 8, "e": 8, **(widths or {})}
    arrays = {}
    for tag, parts in hexes.items():
        s, w = "".join(parts), width[tag]
        if len(s) % w or not re.fullmatch(r"[0-9a-f]*", s):
            raise McuError(f"the replay output is garbled (array {tag!r})")
        arrays[tag] = [int(s[i : i + w], 16) for i in range(0, len(s), w)]
        if _checksum(arrays[tag], w) != scalars.get(f"sum_{tag}"):
            raise McuError(f"the replay output is garbled (checksum of array {tag!r})")
    return arrays, scalars


def _checksum(words: list[int], digits: int) -> int:
    """replay.c's checksum: the sum of the 32-bit pieces of every word modulo 2^32."""
    if digits <= 16:
        return sum((v & 0xFFFFFFFF) + (v >> 32) for v in words) % 2**32
    # a libm record: a function index (2 digits) then three words; only the words are summed
    w = (digits - 2) // 3 * 4
    mask = (1 << w) - 1
    parts = [(v >> (k * w)) & mask for v in words for k in range(3)]
    return sum((p & 0xFFFFFFFF) + (p >> 32) for p in parts) % 2**32


def _undefined(nm: str, objs: list[str], cwd: Path) -> set[str]:
    """The symbols the object files call but do not define."""
    lines = _run([nm, "-u", *objs], cwd, Path(nm).name).splitlines()
    return {line.split()[1] for line in lines if line.split()[:1] == ["U"]}


def _arity(name: str, real: str) -> int | None:
    """1 or 2 for a libm function the log can wrap, None otherwise."""
    base = name[:-1] if real == "float" and name.endswith("f") else name
    if real == "float" and base == name:
        return None  # a double function in a float build: not this log's signature
    return 1 if base in UNARY else 2 if base in BINARY else None


def _ordered(bits: int, real: str) -> int:
    """The IEEE bits as an integer that counts ulps across zero."""
    sign = 1 << (31 if real == "float" else 63)
    return -(bits & (sign - 1)) if bits & sign else bits


def _libm_table(names: list[str], host: list[int], target: list[int], real: str) -> dict[str, dict[str, int]]:
    """Compare each target libm call with the host's result for the same arguments."""
    w = 32 if real == "float" else 64
    mask = (1 << w) - 1

    def split(rec: int) -> tuple[int, int, int, int]:
        return rec >> (3 * w), (rec >> (2 * w)) & mask, (rec >> w) & mask, rec & mask

    table = {f: {"target_calls": 0, "host_calls": 0, "compared": 0, "differing": 0, "max_ulp": 0} for f in names}
    seen: dict[tuple[int, int, int], int] = {}
    for rec in host:
        i, a, b, y = split(rec)
        table[names[i]]["host_calls"] += 1
        seen.setdefault((i, a, b), y)
    for rec in target:
        i, a, b, y = split(rec)
        row = table[names[i]]
        row["target_calls"] += 1
        if (i, a, b) in seen:
            ulp = abs(_ordered(seen[(i, a, b)], real) - _ordered(y, real))
            row["compared"] += 1
            row["differing"] += ulp != 0
            row["max_ulp"] = max(row["max_ulp"], ulp)
    return table


def _sizes(size_tool: str, files: list[str], cwd: Path) -> list[tuple[int, int]]:
    """(text, data) of each file, Berkeley format (text includes read-only data)."""
    out = _run([size_tool, *files], cwd, "arm-none-eabi-size").splitlines()[1:]
    return [(int(line.split()[0]), int(line.split()[1])) for line in out]


_MAP_ENTRY = re.compile(r"^ (\.(?:text|rodata|data)\S*)?\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)$")


def _libm_bytes(map_text: str) -> int:
    """Bytes of code and constants the linker kept from libm.a (after --gc-sections)."""
    body = map_text.split("Linker script and memory map", 1)[-1]
    total, pending = 0, False
    for line in body.splitlines():
        # a long input-section name stands alone and its address/size/file follow on the next line
        if re.fullmatch(r" \.(?:text|rodata|data)\S*", line):
            pending = True
            continue
        m = _MAP_ENTRY.match(line)
        if m and (m.group(1) or pending) and "libm.a(" in m.group(4):
            total += int(m.group(3), 16)
        pending = False
    return total


def _su_chain(su_text: str, prefix: str) -> int:
    """The controller's own stack frames on the step's call chain, from -fstack-usage."""
    frames = {}
    for line in su_text.splitlines():
        parts = line.split("\t")
        if len(parts) >= 2:
            frames[parts[0].rsplit(":", 1)[-1]] = int(parts[1])
    chain = (f"{prefix}_step", f"{prefix}_law", f"{prefix}_law_f0", "casadi_f0")
    return sum(frames.get(name, 0) for name in chain)


def run_mcu(design: Any, cpu: str = "cortex-m4f", t_end: float = 20.0) -> McuReport:
    """Replay the host loop's encoder counts into the controller on an emulated Cortex-M.

    Generates the design's controller C in the target's precision, builds a bare-metal
    image around it (our start-up, linker script, newlib-nano with semihosting) and the
    same replay program for the host, runs the image under QEMU with ``-icount shift=0``
    and compares every command bit for bit with the host build.

    Parameters
    ----------
    design : Derivation, Spec, str or Path
        A derivation (its proof is used), a spec, a built-in name or a spec path, with a [target].
    cpu : {"cortex-m4f", "cortex-m7d"}
        Cortex-M4 with single-precision FPU (float controller, board mps2-an386) or
        Cortex-M7 with double-precision FPU (double controller, board mps2-an500).
    t_end : float
        Seconds of the host loop to replay, at most 50 at 1 kHz (50001 samples).

    Returns
    -------
    McuReport
        Bit-exactness, instructions per step, flash, RAM and stack figures.

    Raises
    ------
    SpecError
        For an unknown ``cpu``, a bad ``t_end`` or an invalid spec.
    ToolchainError
        When arm-none-eabi-gcc, qemu-system-arm or gcc is missing.
    McuError
        When the design fails verification, or a build or the QEMU run fails.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> report = aof.run_mcu("pendulum", cpu="cortex-m0", t_end=0.2)  # the q31 step on a Cortex-M0
    >>> report.real, report.bitexact
    ('q31', True)
    """
    from ..codegen import build_step, generate
    from ..pipeline import as_derivation, as_spec

    target, spec = _checked_inputs(design, cpu, t_end, as_spec)
    cpu = ALIASES.get(cpu, cpu)
    tools = _Tools.find()
    proved = as_derivation(spec if isinstance(design, str | os.PathLike) else design)  # a name is read once
    if proved.failed:
        raise McuError(f"{spec.name}: refusing to build a controller that fails {', '.join(proved.failed)}")
    step = build_step(proved.design)
    fx = None
    if target.real in WORDS:  # the fixed-point step over prove-c's envelope, and its own loop's counts
        from ..codegen import generate_fixed
        from .fixedpoint import fixed_step

        fx = fixed_step(proved, target.real)
        step = fx.step
        counts, source = _counts(proved.design, float(t_end), fx)
        gen = generate_fixed(fx, spec)
    else:
        counts, source = _counts(proved.design, float(t_end))
        gen = generate(step, spec, target.real)
    with tempfile.TemporaryDirectory(prefix="adaptive-of-mcu-") as tmp:
        d = Path(tmp)
        _write_sources(d, gen.files, step, counts)
        build = _build_images(d, tools, target, step.prefix)
        timeout = 60.0 + 1e-3 * len(counts)
        host = _run([str(d / "host_replay")], d, "the host replay")
        t1 = time.perf_counter()
        # -icount shift=0: one instruction per nanosecond of virtual time, so SysTick counts instructions
        mcu = _run([*build.board, "-icount", "shift=0", "-kernel", "replay.elf"], d, f"QEMU {target.machine}", timeout)
        qemu_seconds = time.perf_counter() - t1
        names, host_log, mcu_log = _libm_logs(d, tools, target, build, timeout)
    report = _report(spec, cpu, target, float(t_end), counts, source, build, host, mcu, names, host_log, mcu_log,
                     qemu_seconds, step.nu, fx)  # fmt: skip
    return report


def _checked_inputs(design: Any, cpu: str, t_end: float, load_spec: Any) -> tuple[Cpu, Any]:
    """The target and the spec, after every check of the arguments (bad input: SpecError before any build)."""
    cpu = ALIASES.get(cpu, cpu)
    if cpu not in CPUS:
        raise SpecError(f"unknown cpu {cpu!r}; choose one of {', '.join(CPUS)} (or {', '.join(ALIASES)})")
    if isinstance(t_end, bool) or not isinstance(t_end, int | float) or not math.isfinite(t_end) or t_end <= 0:
        raise SpecError(f"t_end must be a positive number of seconds, got {t_end!r}")
    spec = load_spec(design)
    if spec.target is None:
        raise SpecError("the MCU replay needs the embedded target: the spec has no [target] table", spec.source)
    n = int(math.floor(t_end * spec.target.rate_hz + 0.5)) + 1
    if n > MAX_STEPS:
        raise SpecError(f"t_end {t_end:g} s is {n} samples; the replay keeps at most {MAX_STEPS} in the board's RAM")
    missing = [name for name in HARNESS_FILES if not (HARNESS / name).is_file()]
    if missing:
        raise McuError(f"the installed package lacks its MCU harness {HARNESS / missing[0]} (package data)")
    return CPUS[cpu], spec


@dataclass(frozen=True)
class _Tools:
    """The cross toolchain, QEMU, make and the host compiler."""

    arm_gcc: str
    arm_size: str
    arm_nm: str
    arm_readelf: str
    qemu: str
    make: str
    host_cc: str

    @classmethod
    def find(cls) -> _Tools:
        names = (
            "arm-none-eabi-gcc",
            "arm-none-eabi-size",
            "arm-none-eabi-nm",
            "arm-none-eabi-readelf",
            "qemu-system-arm",
            "make",
        )
        found = [_need(p) for p in names]
        host_cc = shutil.which("gcc") or shutil.which("cc")
        if host_cc is None:
            raise ToolchainError("no host C compiler (gcc or cc) found: install the Debian package gcc")
        return cls(*found, host_cc)

    def make_targets(self, d: Path, target: Cpu, prefix: str, *goals: str, **variables: str) -> str:
        """Build ``goals`` with the harness's Makefile in ``d`` for the target's precision and flags."""
        settings = {"PREFIX": prefix, "REAL": target.real, "CPU_FLAGS": " ".join(target.flags),
                    "ARM_CC": self.arm_gcc, "HOST_CC": self.host_cc, **variables}  # fmt: skip
        return _run([self.make, "--no-print-directory", "-s", *(f"{k}={v}" for k, v in settings.items()), *goals],
                    d, f"make {' '.join(goals)} (harness/mcu/Makefile)")  # fmt: skip


def _write_sources(d: Path, files: dict[str, str], step: Any, counts: np.ndarray) -> None:
    """The controller's own files, the harness, the binding and the recorded counts, into ``d``."""
    for name, text in files.items():
        if "/" not in name:  # the controller's own files; the simulation loop's are not needed
            (d / name).write_text(text)
    for name in HARNESS_FILES:
        shutil.copyfile(HARNESS / name, d / name)
    shutil.copyfile(flags.HARNESS / "strict.flags", d / "strict.flags")  # the host loop's flags, read by make
    from ..codegen import nu_macro

    binding = string.Template((HARNESS / "controller.h.tmpl").read_text())
    binding = binding.substitute(prefix=step.prefix, PREFIX=step.prefix.upper(), NU=nu_macro(step))
    (d / "replay_controller.h").write_text(binding)
    header, source_c = _counts_source(counts)
    (d / "replay_counts.h").write_text(header)
    (d / "replay_counts.c").write_text(source_c)


@dataclass(frozen=True)
class _Build:
    """What the builds made: object files, sizes and the calls out of the controller."""

    board: list[str]
    host_objs: list[str]
    objs: list[str]
    seconds: float
    flash_controller: int
    flash_image: int
    undefined: set[str]
    calls: list[str]
    runtime: list[str]
    libm: int
    su: int
    elf_attributes: str


def _build_images(d: Path, tools: _Tools, target: Cpu, prefix: str) -> _Build:
    """The host replay and the bare-metal image (harness/mcu/Makefile); their sizes and external calls."""
    objs = [f"{prefix}.o", f"{prefix}_law.o"]
    t0 = time.perf_counter()
    tools.make_targets(d, target, prefix, "host_replay", "replay.elf")
    seconds = time.perf_counter() - t0
    sizes = _sizes(tools.arm_size, [*objs, "replay.elf"], d)
    undefined = _undefined(tools.arm_nm, objs, d)
    external = sorted(s for s in undefined if not s.startswith(prefix))
    # libgcc's helpers (int64 <-> float) and the C library's mem* are not libm
    calls = [s for s in external if not s.startswith("__") and not s.startswith("mem")]
    board = [tools.qemu, "-M", target.machine, "-nographic", "-monitor", "none",
             "-semihosting-config", "enable=on,target=native"]  # fmt: skip
    return _Build(
        board=board,
        host_objs=["host_" + o for o in objs],
        objs=objs,
        seconds=seconds,
        flash_controller=sum(t + dt for t, dt in sizes[:-1]),
        flash_image=sizes[-1][0] + sizes[-1][1],
        undefined=undefined,
        calls=calls,
        runtime=[s for s in external if s not in calls],
        libm=_libm_bytes((d / "replay.map").read_text()),
        su=_su_chain("".join((d / (o[:-2] + ".su")).read_text() for o in objs), prefix),
        elf_attributes=_run([tools.arm_readelf, "-A", "replay.elf"], d, "readelf of the MCU image"),
    )


def _libm_logs(d: Path, tools: _Tools, target: Cpu, build: _Build, timeout: float) -> tuple[list[str], str, str]:
    """Every libm call's arguments and result, logged on the host and on the target by separate builds.

    Separate builds (host_libm, libm.elf), so that the wrappers cost the measured image nothing.
    """
    wrapped = [(f, a) for f in build.calls if (a := _arity(f, target.real))]
    names = [f for f, _ in wrapped]
    if not wrapped:  # the controller calls no libm function on this target (fmax/fmin as instructions)
        return [], "", ""
    wraps = "\n".join(f"AOF_WRAP{a}({i}, {f})" for i, (f, a) in enumerate(wrapped))
    host_wrap, sincos_wrap = [], ""
    sin, cos, sincos = ("sinf", "cosf", "sincosf") if target.real == "float" else ("sin", "cos", "sincos")
    if sincos in _undefined(shutil.which("nm") or "nm", build.host_objs, d) and {sin, cos} <= set(names):
        sincos_wrap = f"AOF_WRAP_SINCOS({names.index(sin)}, {names.index(cos)}, {sincos})"
        host_wrap += ["-DAOF_LOG_SINCOS", f"-Wl,--wrap={sincos}"]
    (d / "libm_wrap_list.h").write_text(_template("libm_wrap_list.h.tmpl", wraps=wraps, sincos=sincos_wrap))
    wrap = " ".join(f"-Wl,--wrap={f}" for f in names)
    tools.make_targets(d, target, build.objs[0][:-2], "host_libm", "libm.elf", WRAP=wrap, HOST_WRAP=" ".join(host_wrap))
    host_log = _run([str(d / "host_libm")], d, "the host libm-log replay")
    mcu_log = _run([*build.board, "-kernel", "libm.elf"], d, f"QEMU {target.machine} (libm log)", timeout)
    return names, host_log, mcu_log


def _report(  # noqa: PLR0913 - the one place the outputs meet
    spec: Any, cpu: str, target: Cpu, t_end: float, counts: np.ndarray, source: str, build: _Build,
    host: str, mcu: str, names: list[str], host_log: str, mcu_log: str, qemu_seconds: float, nu: int = 1,
    fixed: Any = None,
) -> McuReport:  # fmt: skip
    """The figures of one replay from the programs' outputs."""
    h_arrays, h_scalars = _parse(host)
    m_arrays, m = _parse(mcu)
    rec = 2 + 6 * m["real_bytes"]
    h_log = _parse(host_log, {"l": rec})[0].get("l", []) if names else []  # no libm call: nothing logged
    m_log = _parse(mcu_log, {"l": rec})[0].get("l", []) if names else []
    ulps = _libm_table(names, h_log, m_log, target.real)
    for f in build.calls:
        ulps.setdefault(f, {"host_calls": -1, "target_calls": -1, "compared": 0, "differing": 0, "max_ulp": 0})
    equal, max_diff, first = compare(h_arrays["u"], m_arrays["u"], target.real, nu)
    twin_equal = None
    if fixed is not None:
        max_diff *= 2.0**-fixed.u_frac  # raw integers to DAC counts
        twin = _twin_commands(fixed, counts)
        target_u = np.asarray(m_arrays["u"], dtype=np.uint32).view(np.int32).reshape(len(counts), -1)
        twin_equal = int(np.all(target_u == twin, axis=1).sum())
    helpers = tuple(sorted(s for s in build.undefined if FLOAT_HELPER.search(s)))
    arch = re.search(r"Tag_CPU_arch:\s*(\S+)", build.elf_attributes)
    ipt = QEMU_SPIN_INSNS / m["spin_ticks"]
    reps = m["reps"]
    overhead = statistics.median(m_arrays["e"]) * ipt / reps
    insns = np.array(m_arrays["t"], dtype=np.float64) * ipt / reps - overhead
    per_step = {
        "min": float(insns.min()),
        "median": float(np.median(insns)),
        "max": float(insns.max()),
        "mean": float(insns.mean()),
    }
    budget = CLOCK_HZ * 1e-3  # instructions in 1 ms at one per cycle
    notes = []
    heap = sorted(HEAP_SYMBOLS.intersection(build.undefined))
    if heap:
        notes.append(f"the controller objects reference heap functions: {', '.join(heap)}")
    differing = [f"{f} ({r['differing']} calls, max {r['max_ulp']} ulp)" for f, r in ulps.items() if r["differing"]]
    if equal != len(counts):
        if differing:
            notes.append(f"the commands differ after newlib and glibc differ: {', '.join(differing)}")
        else:
            notes.append("the commands differ but no logged libm result does: look beyond libm")
    if h_scalars["fault"] != m["fault"]:
        notes.append(f"fault flags differ: host {h_scalars['fault']}, target {m['fault']}")
    return McuReport(
        design=spec.name,
        cpu=cpu,
        machine=target.machine,
        real=target.real,
        t_end=t_end,
        steps=len(counts),
        counts_source=source,
        u_bitexact_steps=equal,
        max_abs_u_diff=max_diff,
        first_diff_step=first,
        flash_bytes_controller=build.flash_controller,
        flash_bytes_libm=build.libm,
        flash_bytes_counts=4 * counts.size,
        flash_bytes_image=build.flash_image,
        state_bytes=m["state_bytes"],
        stack_bytes={"painted": m["stack_used"], "su": build.su},
        ram_bytes=m["state_bytes"] + m["stack_used"],
        insns_per_step=per_step,
        overhead_insns=float(overhead),
        insns_per_tick=float(ipt),
        resolution_insns=float(ipt / reps),
        fraction_of_1ms_at_168mhz={"median": per_step["median"] / budget, "max": per_step["max"] / budget},
        libm_calls=tuple(build.calls),
        libm_ulps=ulps,
        runtime_calls=tuple(build.runtime),
        fault=m["fault"],
        build_seconds=build.seconds,
        qemu_seconds=qemu_seconds,
        notes=tuple(notes),
        elf_attributes=build.elf_attributes,
        float_helpers=helpers,
        twin_bitexact_steps=twin_equal,
        cpu_arch=arch.group(1) if arch else "",
        u_frac=fixed.u_frac if fixed is not None else None,
    )


def _twin_commands(fixed: Any, counts: np.ndarray) -> np.ndarray:
    """The Python twin's raw commands for the recorded counters, sample by sample."""
    from ..codegen import FixedController

    ctl = FixedController.start(fixed)
    rows = np.asarray(counts).reshape(len(counts), -1)
    out = np.empty((len(rows), fixed.step.nu), dtype=np.int64)
    for k, row in enumerate(rows):
        ctl.step([int(v) for v in row])
        out[k] = ctl.raw_u
    return out
