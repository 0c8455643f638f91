"""What the library's steps return, as data: a Derivation, the GeneratedCode, a RunResult, and ProofError."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..codegen import Generated
from ..core import AdaptiveOfError, JSONObject, MachineError
from ..design import Design
from ..output import MANIFEST, manifest_text, replace_dir_atomic
from ..proof import CheckResult
from ..sim import RunSummary, Trajectory
from ..spec import Spec


class ProofError(AdaptiveOfError):
    """A design that fails a check was asked to be generated or simulated (exit 1).

    Parameters
    ----------
    failed : tuple of str
        The names of the failing checks.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> issubclass(aof.ProofError, aof.AdaptiveOfError)   # codegen of a design that fails a check
    True
    """

    def __init__(self, message: str, failed: tuple[str, ...]):
        self.failed = failed
        super().__init__(message)


@dataclass(frozen=True, eq=False)
class Derivation:
    """Everything derive reports: the design, its laws as text, the verdicts and the time taken.

    Attributes
    ----------
    spec : Spec
    design : Design
    laws : dict
        Each law in the spec's expression syntax (a list of strings for vector laws).
    checks : tuple of CheckResult
        The verdicts, in the order of :data:`adaptive_of.proof.prover.CHECKS`.
    seconds : float
        Time taken by build and proof.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> d = aof.derive("scalar_stabilization")
    >>> d
    <Derivation scalar_stabilization: 5 checks passed, ... laws>
    >>> d.passed, [c.name for c in d.checks if not c.passed]
    (True, [])
    """

    spec: Spec
    design: Design
    laws: dict[str, str | list[str]]
    checks: tuple[CheckResult, ...]
    seconds: float

    @property
    def passed(self) -> bool:
        """True when every check passed."""
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the failing checks."""
        return tuple(c.name for c in self.checks if not c.passed)

    def text(self) -> str:
        """The terminal report of ``adaptive-of derive``."""
        from ..output import report

        return report.text(self)

    def markdown(self) -> str:
        """The Markdown derivation report (laws in LaTeX, V, V-dot, verdicts, provenance)."""
        from ..output import report

        return report.markdown(self)

    def as_dict(self) -> JSONObject:
        """The JSON object of ``adaptive-of derive --json``."""
        from ..output import report

        return report.as_json(self)

    def _repr_markdown_(self) -> str:
        return self.markdown()

    def __repr__(self) -> str:
        verdict = "passed" if self.passed else f"FAILED {', '.join(self.failed)}"
        return f"<Derivation {self.spec.name}: {len(self.checks)} checks {verdict}, {len(self.laws)} laws>"


@dataclass(frozen=True)
class GeneratedCode:
    """The generated C of one design in one or more precisions, in memory.

    ``files`` maps ``<design>_<real>/<name>`` to the text; the embeddable controller is the four
    files at the top of each folder, the ``sim/`` files serve the simulated target loop only.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> code = aof.generate_c(aof.derive("pendulum"), real="double")
    >>> code
    <GeneratedCode pendulum: ... files in pendulum_double>
    """

    design: str
    folders: tuple[Generated, ...]
    unproven: bool = False

    @property
    def files(self) -> dict[str, str]:
        return {f"{g.folder}/{n}": t for g in self.folders for n, t in g.files.items()}

    @property
    def folder_names(self) -> tuple[str, ...]:
        """The folders' names (``cmg_rotor_double``, ``cmg_rotor_q31``, ...)."""
        return tuple(g.folder for g in self.folders)

    def write(self, folder: str | Path) -> list[Path]:
        """Write each ``<design>_<real>/`` folder under ``folder``, swapped in whole by a rename, with its manifest."""
        folder = Path(folder)
        if folder.exists() and not folder.is_dir():
            raise MachineError("create folder", folder, "a file is there, not a folder")
        out = []
        for g in self.folders:
            replace_dir_atomic(folder / g.folder, g.files)
            out.append(folder / g.folder)
        return out

    def check(self, folder: str | Path) -> list[tuple[str, str]]:
        """What differs from ``folder``, the manifest too: a list of (path, ``missing`` | ``stale`` | ``extra``)."""
        folder = Path(folder)
        problems = []
        for g in self.folders:
            where = folder / g.folder
            have = (
                {p.relative_to(where).as_posix() for p in where.rglob("*") if p.is_file()} if where.is_dir() else set()
            )
            expected = {**g.files, MANIFEST: manifest_text(g.files)}
            for name, text in sorted(expected.items()):
                path = where / name
                if name not in have:
                    problems.append((str(path), "missing"))
                elif path.read_text(encoding="utf-8") != text:
                    problems.append((str(path), "stale"))
            problems += [(str(where / n), "extra") for n in sorted(have - set(expected))]
        return problems

    def __repr__(self) -> str:
        return f"<GeneratedCode {self.design}: {len(self.files)} files in {', '.join(g.folder for g in self.folders)}>"


@dataclass(frozen=True)
class RunResult:
    """The main job's outputs: the derivation, the files to write, the runs and their summaries.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> run = aof.run_all("scalar_stabilization", t_end=1.0)
    >>> sorted(run.files)[:2]
    ['derivation.json', 'derivation.md']
    """

    derivation: Derivation
    files: dict[str, str | bytes]
    runs: list[Trajectory] = field(default_factory=list)
    summaries: list[RunSummary] = field(default_factory=list)
