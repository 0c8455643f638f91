"""Functional Mock-up Units (FMI 2.0 / 3.0 co-simulation) of the generated controller and of the simulated plant.

An FMU is a zip: ``modelDescription.xml`` (from ``templates/fmu/*.xml.tmpl``), the C sources
(the generated files, the hand-written glue ``templates/fmu/*.c`` and a binding header rendered
from the :class:`~adaptive_of.codegen.step.Step`) and their shared library for this platform,
compiled with the strict flags. Every byte is a function of the design: the entries are sorted,
their timestamps fixed, and the instantiation token is a digest of the sources.
"""

from __future__ import annotations

import hashlib
import io
import os
import platform
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ..core import __version__, escape, require
from ..plants import PlantModel
from ..spec import Spec
from .flags import HARNESS, strict
from .sources import TEMPLATES, banner, c_literal, generate, nu_macro, render
from .step import Step
from .toolchain import BuildError

FMU_TEMPLATES = TEMPLATES / "fmu"
FMI_VERSIONS = (2, 3)
KINDS = ("controller", "plant")
ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # the zip format's earliest date: fixed, so the archive is deterministic
#: The glue, hand-written once for every design: the FMI API over one model, and the two models.
GLUE = {2: "fmi2.c", 3: "fmi3.c"}
MODELS = {"controller": "fmu_controller.c", "plant": "fmu_plant.c"}
#: The FMI headers of each version (the standard's own, shipped with FMPy).
FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}


@dataclass(frozen=True)
class Variable:
    """One FMU variable: its name, value reference, FMI type and role."""

    name: str
    vr: int
    type: str  # "Real" or "Integer" (FMI 2 names; Float64 / Int32 in FMI 3)
    causality: str  # input, output or parameter
    variability: str  # continuous, discrete or fixed
    description: str
    group: str  # the binding header's AOF_FMU_VR_<GROUP> is the group's first value reference
    start: float | int | None = None
    depends: tuple[int, ...] = ()  # value references of the inputs an output depends on at once


def _suffix(name: str, i: int, n: int) -> str:
    return name if n == 1 else f"{name}_{i + 1}"


def controller_variables(step: Step) -> tuple[Variable, ...]:
    """The controller FMU's variables: the raw counters in, the commands, estimates, states and fault out.

    Value references: 0 is time (FMI 3), then the counters, the commands, the estimates, the
    states and the fault, in that order (the binding header's ``AOF_FMU_VR_*`` are these).
    """
    ny, nu, nest, nx = step.ny, step.nu, len(step.est_names), step.nx
    vr_counts = 1
    vr_u, vr_est = vr_counts + ny, vr_counts + ny + nu
    vr_xc = vr_est + nest
    vr_fault = vr_xc + nx
    counts = tuple(vr_counts + i for i in range(ny))
    out = [
        Variable(_suffix("counts", i, ny), vr_counts + i, "Integer", "input", "discrete",
                 "raw encoder counter (it may wrap, 32 bits)", "counts", step.position0[i])
        for i in range(ny)
    ]  # fmt: skip
    out += [
        Variable(_suffix("u", i, nu), vr_u + i, "Real", "output", "discrete",
                 "command, saturated, DAC counts (the DAC rounds it)", "u", depends=counts)
        for i in range(nu)
    ]  # fmt: skip
    out += [
        Variable(f"est_{i + 1}", vr_est + i, "Real", "output", "discrete", f"estimate {n} of this sample", "est",
                 depends=counts)
        for i, n in enumerate(step.est_names)
    ]  # fmt: skip
    out += [
        Variable(f"xc_{n}", vr_xc + i, "Real", "output", "discrete", f"controller state {n} at this sample", "xc")
        for i, n in enumerate(step.state_names)
    ]
    out.append(
        Variable("fault", vr_fault, "Integer", "output", "discrete", "fault flags (latched)", "fault", depends=counts)
    )
    return tuple(out)


def plant_variables(step: Step, model: PlantModel) -> tuple[Variable, ...]:
    """The plant FMU's variables: the command in, the states and the encoder counters out, the true parameters.

    ``x1`` has one element per counter, ``x2`` and ``u`` may have another number (a quaternion and three rates).
    """
    ny, nv, nu = step.ny, model.n2, step.nu
    vr_u = 1
    vr_x = vr_u + nu
    vr_counts = vr_x + ny + nv
    vr_p = vr_counts + ny
    out = [
        Variable(_suffix("u", i, nu), vr_u + i, "Real", "input", "continuous",
                 "command, DAC counts (rounded, saturated and scaled by the DAC)", "u", 0.0)
        for i in range(nu)
    ]  # fmt: skip
    out += [
        Variable(_suffix(x, i, n), vr_x + offset + i, "Real", "output", "continuous", f"plant state {x}", "x")
        for x, offset, n in (("x1", 0, ny), ("x2", ny, nv))
        for i in range(n)
    ]
    out += [
        Variable(_suffix("counts", i, ny), vr_counts + i, "Integer", "output", "discrete",
                 "encoder counter: floor of the position in counts, 32 bits", "counts")
        for i in range(ny)
    ]  # fmt: skip
    out += [
        Variable(f"p_{n}", vr_p + k, "Real", "parameter", "fixed", f"plant parameter {n} (the spec's truth)", "p", v)
        for k, (n, v) in enumerate(zip(model.p_names, model.p_values, strict=True))
    ]
    return tuple(out)


def _start(v: Variable) -> str:
    return escape.xml_attr(repr(float(v.start)) if v.type == "Real" else str(int(v.start)))


def model_description(
    fmi: int, variables: tuple[Variable, ...], name: str, identifier: str, token: str, description: str, dt: float
) -> str:
    """``modelDescription.xml`` of an FMU in FMI ``fmi`` (2 or 3), from the templates of ``templates/fmu/``."""
    rows, outputs, initial = [], [], []
    index = {}  # FMI 2 refers to variables by their 1-based index
    if fmi == 3:
        rows.append(render("fmu/fmi3_independent.xml.tmpl", vr=0).rstrip("\n"))
    for k, v in enumerate(variables):
        index[v.vr] = k + 1
        typ = v.type if fmi == 2 else {"Real": "Float64", "Integer": "Int32"}[v.type]
        values = {"name": escape.xml_attr(v.name), "vr": v.vr, "type": typ, "variability": escape.xml_attr(
            v.variability), "description": escape.xml_attr(v.description)}  # fmt: skip
        if v.causality in ("input", "parameter"):
            values["start"] = _start(v)
        rows.append(render(f"fmu/fmi{fmi}_{v.causality}.xml.tmpl", **values).rstrip("\n"))
    for v in variables:
        if v.causality != "output":
            continue
        if fmi == 2:
            deps = escape.xml_attr(" ".join(str(index[d]) for d in v.depends))
            outputs.append(render("fmu/fmi2_unknown.xml.tmpl", index=index[v.vr], dependencies=deps).rstrip("\n"))
        else:
            deps = escape.xml_attr(" ".join(str(d) for d in v.depends))
            outputs.append(render("fmu/fmi3_output_unknown.xml.tmpl", vr=v.vr, dependencies=deps).rstrip("\n"))
            initial.append(render("fmu/fmi3_initial_unknown.xml.tmpl", vr=v.vr, dependencies=deps).rstrip("\n"))
    if fmi == 2:
        initial = outputs  # every output is calculated at initialisation, with the same dependencies
    return render(
        f"fmu/fmi{fmi}_model.xml.tmpl",
        name=escape.xml_attr(name),
        token=escape.xml_attr(token),
        description=escape.xml_attr(description),
        tool=escape.xml_attr(f"adaptive-of {__version__} (casadi {ca.__version__})"),
        identifier=escape.xml_attr(identifier),
        stop_time=escape.xml_attr("20.0"),
        step_size=escape.xml_attr(repr(float(dt))),
        variables="\n".join(rows),
        outputs="\n".join(outputs),
        initial_unknowns="\n".join(initial),
    )


def controller_binding(step: Step, spec: Spec, real: str, token: str, variables: tuple[Variable, ...]) -> str:
    """``aof_fmu_binding.h`` of a controller FMU: every generated name the glue uses, and the value references."""
    P, p = step.prefix.upper(), step.prefix
    first = _first_vr(variables)
    return render(
        "fmu/controller_binding.h.tmpl",
        banner=banner(spec, f"FMU binding, {real}"),
        p=p,
        P=P,
        NU=nu_macro(step),
        token=token,
        nest=len(step.est_names),
        rate_hz=c_literal(float(spec.target.rate_hz), "double"),
        counts0=", ".join(str(v) for v in step.position0),
        vr_counts=first["counts"],
        vr_u=first["u"],
        vr_est=first.get("est", first["xc"]),
        vr_xc=first["xc"],
        vr_fault=first["fault"],
    )


def plant_binding(step: Step, spec: Spec, model: PlantModel, token: str, variables: tuple[Variable, ...]) -> str:
    """``aof_fmu_binding.h`` of a plant FMU: the generated plant's names, the target's constants, value references."""
    first = _first_vr(variables)
    return render(
        "fmu/plant_binding.h.tmpl",
        banner=banner(spec, "FMU binding, plant"),
        p=step.prefix,
        P=step.prefix.upper(),
        nu=step.nu,
        nv=model.n2,
        token=token,
        vr_u=first["u"],
        vr_x=first["x"],
        vr_counts=first["counts"],
        vr_p=first.get("p", first["counts"] + step.ny),
    )


def _first_vr(variables: tuple[Variable, ...]) -> dict[str, int]:
    """The first value reference of each group of variables (``counts_2`` is in group ``counts``)."""
    out: dict[str, int] = {}
    for v in variables:
        out.setdefault(v.group, v.vr)
    return out


def platform_folder(fmi: int) -> str:
    """The FMU's binaries/ folder of this platform (FMI 2: ``linux64``; FMI 3: ``x86_64-linux``)."""
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(platform.system(), platform.system().lower())
    machine = platform.machine().lower()
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    if fmi == 2:
        bits = "64" if machine in ("x86_64", "aarch64") else "32"
        return f"{system}{bits}"
    return f"{machine}-{system}"


def _extension() -> str:
    return {"Darwin": ".dylib", "Windows": ".dll"}.get(platform.system(), ".so")


def fmi_headers(fmi: int) -> dict[str, bytes]:
    """The FMI standard's headers of version ``fmi``, from the FMPy installation (the ``fmu`` extra)."""
    fmpy = require("fmpy", "fmu")
    folder = Path(fmpy.__file__).parent / "c-code"
    return {name: (folder / name).read_bytes() for name in FMI_HEADERS[fmi]}


def _token(files: dict[str, str], description: str) -> str:
    h = hashlib.sha256(description.encode())
    for name, text in sorted(files.items()):
        h.update(f"{name}\0{text}\0".encode())
    return "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"


def compile_library(
    sources: dict[str, str], headers: dict[str, bytes], real: str, out: Path, cc: str | None = None
) -> None:
    """Compile the FMU's C into a shared library with the strict flags (the FMI headers as system headers).

    Raises
    ------
    BuildError
        No compiler, or the compiler refused the code (its last line).
    """
    cc = cc or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise BuildError("an FMU's binary needs a C compiler (gcc or cc)")
    with tempfile.TemporaryDirectory(prefix="aof-fmu-") as tmp:
        root = Path(tmp)
        (root / "fmi").mkdir()
        for name, data in headers.items():
            (root / "fmi" / name).write_bytes(data)
        for name, text in sources.items():
            (root / name).write_text(text, encoding="utf-8")
        units = sorted(n for n in sources if n.endswith(".c"))
        cmd = [cc, *strict(real), "-O2", "-fPIC", "-shared", "-isystem", "fmi", "-I.", "-o", "fmu" + _extension(),
               *units, "-lm"]  # fmt: skip
        res = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
        if res.returncode != 0:
            errors = [line for line in res.stderr.splitlines() if "error" in line] or res.stderr.strip().splitlines()
            raise BuildError(f"compiling the FMU failed: {(errors or ['(no output)'])[0].strip()}")
        out.write_bytes((root / ("fmu" + _extension())).read_bytes())


def zip_bytes(entries: dict[str, bytes]) -> bytes:
    """A deterministic zip: entries sorted by name, fixed timestamps and permissions, deflated."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            info.create_system = 3  # unix, whatever the host
            zf.writestr(info, entries[name])
    return buf.getvalue()


@dataclass(frozen=True)
class Fmu:
    """One built FMU: its file name and bytes."""

    name: str
    data: bytes
    identifier: str
    fmi: int
    kind: str

    def write(self, folder: str | Path) -> Path:
        """Write ``folder/<name>`` atomically (the folder is created; a link there is replaced, never followed)."""
        from ..core import made_folder, write_file_atomic

        with made_folder(folder) as where:
            return write_file_atomic(where / self.name, self.data)


def build_fmu(
    step: Step,
    spec: Spec,
    model: PlantModel,
    kind: str = "controller",
    real: str = "double",
    fmi: int = 2,
    provenance: str = "",
    cc: str | None = None,
) -> Fmu:
    """A co-simulation FMU of the generated controller (``kind="controller"``) or of the simulated plant.

    Parameters
    ----------
    step : Step
        The design's controller step (:func:`~adaptive_of.codegen.step.build_step`).
    spec : Spec
        Its spec (banner, target constants, provenance).
    model : PlantModel
        The plant's equations with the spec's true parameters (the plant FMU's content).
    kind : {"controller", "plant"}
        Which FMU.
    real : {"double", "float"}
        The controller's precision (the plant is double, as in the C loop).
    fmi : {2, 3}
        The FMI version.
    provenance : str
        Appended to the description (the proof's verdict).
    cc : str, optional
        The C compiler.

    Raises
    ------
    ValueError
        For an unknown kind, precision or version.
    BuildError
        When the binary cannot be compiled.
    MissingExtraError
        Without FMPy (the FMI headers come from it).
    """
    if kind not in KINDS or real not in ("double", "float") or fmi not in FMI_VERSIONS:
        raise ValueError(f"kind {kind!r}, real {real!r}, fmi {fmi!r}")
    gen = generate(step, spec, real, model)
    p = step.prefix
    if kind == "controller":
        identifier = f"{p}_controller" + ("_float" if real == "float" else "")
        files = {n: t for n, t in gen.files.items() if not n.startswith("sim/")}
        variables = controller_variables(step)
        what = f"adaptive output-feedback controller of {p}, one sample per step ({real})"
    else:
        identifier = f"{p}_plant"
        files = {n.removeprefix("sim/"): t for n, t in gen.files.items() if n.startswith("sim/") and "plant" in n}
        files |= {n.removeprefix("sim/"): t for n, t in gen.files.items() if n.endswith("_target.h")}
        variables = plant_variables(step, model)
        what = f"simulated plant of {p} (RK4, the spec's true parameters) with its DAC and encoder"
    description = (
        f"{what}; spec {escape.safe_name(spec.source)} SHA-256 {spec.sha256}; adaptive-of {__version__}, "
        f"casadi {ca.__version__}" + (f"; {provenance}" if provenance else "")
    )
    glue = {name: (FMU_TEMPLATES / name).read_text(encoding="utf-8") for name in (GLUE[fmi], MODELS[kind])}
    glue["aof_fmu_model.h"] = (FMU_TEMPLATES / "aof_fmu_model.h").read_text(encoding="utf-8")
    if kind == "plant":  # the DAC's rule, the one the target loop includes
        glue["aof_dac.h"] = (HARNESS / "aof_dac.h").read_text(encoding="utf-8")
    token = _token(files | glue | {"fmi": str(fmi), "variables": repr(variables)}, description)
    if kind == "controller":
        glue["aof_fmu_binding.h"] = controller_binding(step, spec, real, token, variables)
    else:
        glue["aof_fmu_binding.h"] = plant_binding(step, spec, model, token, variables)
    sources = files | glue
    xml = model_description(fmi, variables, identifier, identifier, token, description, step.dt)
    headers = fmi_headers(fmi)
    with tempfile.TemporaryDirectory(prefix="aof-fmu-lib-") as tmp:
        lib = Path(tmp) / "lib"
        compile_library(sources, headers, real if kind == "controller" else "double", lib, cc)
        binary = lib.read_bytes()
    entries = {"modelDescription.xml": xml.encode()}
    entries[f"binaries/{platform_folder(fmi)}/{identifier}{_extension()}"] = binary
    entries |= {f"sources/{n}": t.encode() for n, t in sources.items()}
    entries |= {f"sources/{n}": b for n, b in headers.items()}
    return Fmu(f"{identifier}.fmu", zip_bytes(entries), identifier, fmi, kind)
