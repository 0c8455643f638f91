"""MISRA C:2012 findings of the generated controller files (cppcheck's misra addon), with the written deviations."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core import MissingToolError

#: What the "before" of a report analyses: the generated files with the law as CasADi wrote it.
BEFORE = "CasADi's law file as CasADi writes it, beside the same step"
#: The written deviation of every rule the generated files keep (package data).
DEVIATIONS = Path(__file__).parent / "misra_deviations.toml"
DEBIAN_PACKAGE = "cppcheck"
_TEMPLATE = "{file}\t{line}\t{id}\t{message}"
_LINE = re.compile(r"^(.+?)\t(\d+)\t([\w.-]+)\t(.*)$")


class MisraToolError(MissingToolError):
    """cppcheck is missing or failed on the files (the machine's tool: exit 4)."""


@dataclass(frozen=True)
class Deviation:
    """Why the generated code keeps the findings of one rule."""

    rule: str
    category: str  # Mandatory, Required or Advisory
    summary: str  # the rule in our own words (MISRA's texts are not shipped)
    where: str
    reason: str


@dataclass(frozen=True)
class Finding:
    """One finding of the addon: file (relative to the checked folder), line, rule."""

    file: str
    line: int
    rule: str


@dataclass(frozen=True, eq=False)
class MisraReport:
    """The addon's findings on a set of files, counted per rule, each rule with its deviation or none.

    Attributes
    ----------
    tool : str
        ``cppcheck X.Y`` and the addon.
    files : tuple of str
        The checked translation units (the headers they include are checked with them).
    findings : tuple of Finding
        Every MISRA finding.
    counts : dict
        Findings per rule, rules in numeric order.
    deviations : dict
        The written deviation of each rule found that has one.
    undeviated : tuple of str
        Rules found with no written deviation: the report fails.
    other : dict
        cppcheck's own (non-MISRA) checks, by id: reported, not judged.
    seconds : float
        Wall time of the analysis.
    before : MisraReport, optional
        The same analysis before codegen's fixes (:data:`BEFORE`), folder by folder.
    """

    tool: str
    files: tuple[str, ...]
    findings: tuple[Finding, ...]
    counts: dict[str, int]
    deviations: dict[str, Deviation]
    undeviated: tuple[str, ...]
    other: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    before: MisraReport | None = None

    @property
    def passed(self) -> bool:
        """Every rule found has a written deviation."""
        return not self.undeviated

    def by_folder(self) -> dict[str, dict[str, int]]:
        """Findings per rule of each checked folder (a folder is one precision), rules in numeric order."""
        out: dict[str, dict[str, int]] = {str(Path(u).parent): {} for u in self.files}
        for f in self.findings:
            counts = out.setdefault(str(Path(f.file).parent), {})
            counts[f.rule] = counts.get(f.rule, 0) + 1
        return {k: dict(sorted(v.items(), key=lambda kv: _rule_key(kv[0]))) for k, v in out.items()}

    def _folder_dict(self, folder: str, counts: dict[str, int]) -> dict[str, Any]:
        out: dict[str, Any] = {
            "files": [u for u in self.files if str(Path(u).parent) == folder],
            "total": sum(counts.values()),
            "rules": counts,
        }
        if self.before is not None:
            was = self.before.by_folder().get(folder, {})
            out.update({"before_total": sum(was.values()), "before_rules": was})
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "tool": self.tool,
            "standard": "MISRA C:2012",
            "files": list(self.files),
            "total": len(self.findings),
            "rules": {
                r: {
                    "count": n,
                    "category": self.deviations[r].category if r in self.deviations else None,
                    "deviation": self.deviations[r].reason if r in self.deviations else None,
                    "where": self.deviations[r].where if r in self.deviations else None,
                }
                for r, n in self.counts.items()
            },
            "undeviated": list(self.undeviated),
            "findings": [{"file": f.file, "line": f.line, "rule": f.rule} for f in self.findings],
            "other_checks": self.other,
            "seconds": self.seconds,
            "precisions": {k: self._folder_dict(k, v) for k, v in self.by_folder().items()},
            "before": None
            if self.before is None
            else {"what": BEFORE, "total": len(self.before.findings), "seconds": self.before.seconds},
        }

    def text(self) -> str:
        """Findings per folder (precision) and rule, before -> after codegen's fixes, then each deviation."""
        was = self.before.by_folder() if self.before is not None else None
        lines = [f"MISRA C:2012 ({self.tool}): {len(self.findings)} findings"
                 + (f", before -> after codegen's fixes (before: {BEFORE})" if was is not None else "")]  # fmt: skip
        for folder, counts in self.by_folder().items():
            files = ", ".join(Path(u).name for u in self.files if str(Path(u).parent) == folder)
            old = was.get(folder, {}) if was is not None else None
            total = sum(counts.values())
            lines.append(f"  {folder} ({files}): " + (f"{sum(old.values())} -> " if old is not None else "")
                         + f"{total} findings")  # fmt: skip
            for rule in sorted(set(counts) | set(old or {}), key=_rule_key):
                n, dev = counts.get(rule, 0), self.deviations.get(rule)
                what = f" ({dev.category}, {dev.summary})" if dev is not None else ""
                flag = "  NO DEVIATION" if n and dev is None else ""
                lines.append(f"    rule {rule}{what}: " + (f"{old.get(rule, 0)} -> " if old is not None else "")
                             + f"{n}{flag}")  # fmt: skip
        for rule in self.counts:
            dev = self.deviations.get(rule)
            lines.append(f"  rule {rule}: NO DEVIATION" if dev is None else f"  rule {rule} deviation: {dev.reason}")
        if self.undeviated:
            lines.append(f"rules without a written deviation: {', '.join(self.undeviated)}")
        else:
            lines.append("every remaining rule has a written deviation")
        return "\n".join(lines)


def _rule_key(rule: str) -> tuple[int, ...]:
    return tuple(int(p) if p.isdigit() else 0 for p in re.split(r"[.]", rule.lstrip("D")))


def load_deviations(path: Path | None = None) -> dict[str, Deviation]:
    """The deviations table (default :data:`DEVIATIONS`): ``[rules."N.M"]`` with category, summary, where, reason.

    Raises
    ------
    ValueError
        When an entry lacks one of them or names no MISRA category.
    """
    path = DEVIATIONS if path is None else path
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    out = {}
    for rule, entry in data.get("rules", {}).items():
        values = {k: str(entry.get(k, "")).strip() for k in ("category", "summary", "where", "reason")}
        if not all(values.values()) or values["category"] not in ("Mandatory", "Required", "Advisory"):
            raise ValueError(f"{path}: the deviation of rule {rule} lacks a category, summary, where or reason")
        out[rule] = Deviation(rule, **values)
    return out


def cppcheck_version(exe: str) -> str:
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, check=False).stdout.strip()
    return out.split()[-1] if out else "unknown"


def check_files(files: dict[str, str], deviations: dict[str, Deviation] | None = None) -> MisraReport:
    """Run cppcheck's misra addon (C99) on the ``.c`` files of ``files`` (path -> text; headers alongside).

    The files are written to a temporary folder (the addon leaves dump files next to them);
    each folder is analysed as a program of its own.
    System headers are not analysed (cppcheck's ``missingIncludeSystem``): the findings are
    the generated code's own.

    Raises
    ------
    MisraToolError
        When cppcheck is not installed or fails.
    """
    exe = shutil.which("cppcheck")
    if exe is None:
        raise MisraToolError(f"the MISRA report needs cppcheck: apt-get install -y {DEBIAN_PACKAGE}")
    deviations = load_deviations() if deviations is None else deviations
    units = sorted(n for n in files if n.endswith(".c"))
    t0 = time.perf_counter()
    findings, other = [], {}
    with tempfile.TemporaryDirectory(prefix="adaptive-of-misra-") as tmp:
        for name, text in files.items():
            path = Path(tmp, name)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        # one run per folder: each is a program of its own (both precisions define the same symbols)
        for folder in sorted({str(Path(u).parent) for u in units}):
            group = [u for u in units if str(Path(u).parent) == folder]
            cmd = [exe, "--addon=misra", "--std=c99", "--enable=all", "-q", f"--template={_TEMPLATE}", *group]
            res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, check=False)
            if res.returncode != 0:
                last = (res.stderr.strip().splitlines() or ["(no output)"])[-1]
                raise MisraToolError(f"cppcheck failed: {last}")
            for line in res.stderr.splitlines():
                m = _LINE.match(line)
                if m is None:
                    continue
                file, lineno, ident, _ = m.groups()
                if ident.startswith("misra-c2012-"):
                    findings.append(Finding(file, int(lineno), ident.removeprefix("misra-c2012-")))
                else:
                    other[ident] = other.get(ident, 0) + 1
    seconds = time.perf_counter() - t0
    counts: dict[str, int] = {}
    for f in findings:
        counts[f.rule] = counts.get(f.rule, 0) + 1
    counts = dict(sorted(counts.items(), key=lambda kv: _rule_key(kv[0])))
    return MisraReport(
        tool=f"cppcheck {cppcheck_version(exe)}, misra addon",
        files=tuple(units),
        findings=tuple(sorted(findings, key=lambda f: (f.file, f.line, _rule_key(f.rule)))),
        counts=counts,
        deviations={r: deviations[r] for r in counts if r in deviations},
        undeviated=tuple(r for r in counts if r not in deviations),
        other=dict(sorted(other.items())),
        seconds=round(seconds, 3),
    )
