"""Output: derivation reports (text, JSON, Markdown) and the files of runs, written atomically.

The interface other packages import (``from adaptive_of.output import NAME``; the architecture test forbids reaching
into a module from outside):

- ``made_folder``: Create ``folder`` (and its parents) for the block; on an error, remove what was made if still
  empty.
- ``MANIFEST``: The manifest of a folder the tool wrote: one ``<sha256> <path>`` line per file, sorted.
- ``manifest_text``: The manifest of ``files`` (relative path -> content): ``<sha256> <path>`` lines, sorted by
  path.
- ``OutputFolder``: A command's output folder, staged beside its place and swapped in whole by :meth:`commit`.
- ``replace_dir_atomic``: Make folder ``target`` hold exactly ``files`` (and the manifest): :func:`write_files`.
- ``report``: Render a derivation (an :class:`adaptive_of.Derivation`, read through its attributes) as text, JSON
  and Markdown.
- ``run_files``: Every output file of the runs, by path, and their summaries.
- ``write_text_atomic``: :func:`write_file_atomic` of a text (UTF-8).
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "MANIFEST": "fsio",
    "OutputFolder": "fsio",
    "made_folder": "fsio",
    "manifest_text": "fsio",
    "replace_dir_atomic": "fsio",
    "report": "=report",
    "run_files": "files",
    "write_text_atomic": "fsio",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "MANIFEST",
    "OutputFolder",
    "made_folder",
    "manifest_text",
    "replace_dir_atomic",
    "report",
    "run_files",
    "write_text_atomic",
]
