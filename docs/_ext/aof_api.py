"""The API reference is generated from ``adaptive_of.__all__``: a public name can't be missed.

``api.rst`` groups the public names under headings with one directive per group::

    .. aof-api:: derive generate_c simulate

(an reStructuredText page: the autodoc directives it expands to, and the numpydoc docstrings,
are reStructuredText; inside a MyST page they would be read as Markdown).

The directive documents each name as what it is at build time (a class with autoclass, a
function with autofunction, a module with automodule, anything else with autodata), always as
``adaptive_of.<name>``, the public path, never an internal module's. At the end of reading the
sources, the names documented are compared with ``adaptive_of.__all__``: a public name missing
from the page, a name documented twice, or a name that is no longer public is a build error.
"""

from __future__ import annotations

import inspect

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.errors import SphinxError
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


class ApiIncompleteError(SphinxError):
    category = "API reference incomplete"


def _names(env: object) -> dict[str, str]:
    """Public name -> the document that documents it, kept in the build environment."""
    if not hasattr(env, "aof_api_names"):
        env.aof_api_names = {}
    return env.aof_api_names


def _directive_for(obj: object) -> tuple[str, list[str]]:
    if inspect.ismodule(obj):
        return "automodule", []
    if inspect.isclass(obj):
        return "autoclass", [":members:", ":show-inheritance:"]
    if callable(obj):
        return "autofunction", []
    return "autodata", []


class AofApi(SphinxDirective):
    """Document the given public names of ``adaptive_of``, each as what it is."""

    has_content = False
    required_arguments = 1
    optional_arguments = 1000

    def run(self) -> list[nodes.Node]:
        import adaptive_of as aof

        env = self.env
        seen = _names(env)
        lines = StringList()
        for name in self.arguments:
            if name in seen and seen[name] != env.docname:
                raise self.error(f"adaptive_of.{name} is documented twice (also in {seen[name]})")
            seen[name] = env.docname
            if name not in aof.__all__:
                raise self.error(f"adaptive_of.{name} is not in adaptive_of.__all__")
            obj = getattr(aof, name)
            directive, options = _directive_for(obj)
            source = self.get_source_info()[0]
            if directive == "autodata":  # a plain value: its type's docstring would say nothing
                what = "The package's version." if name == "__version__" else f"A ``{type(obj).__name__}``."
                for line in (f".. py:data:: adaptive_of.{name}", f"   :value: {obj!r}", "", f"   {what}", ""):
                    lines.append(line, source)
                continue
            lines.append(f".. {directive}:: adaptive_of.{name}", source)
            for option in options:
                lines.append(f"   {option}", source)
            lines.append("", source)
        node = nodes.container()
        nested_parse_with_titles(self.state, lines, node)
        return node.children


def _check_complete(app: Sphinx, env: object) -> None:
    import adaptive_of as aof

    documented = set(_names(env))
    missing = [n for n in aof.__all__ if n not in documented]
    if missing:
        raise ApiIncompleteError(
            f"docs/api.rst does not document these names of adaptive_of.__all__: {', '.join(missing)}"
        )


def _purge(app: Sphinx, env: object, docname: str) -> None:
    names = _names(env)
    for name in [n for n, d in names.items() if d == docname]:
        del names[name]


def _merge(app: Sphinx, env: object, docnames: set[str], other: object) -> None:
    _names(env).update(_names(other))


def setup(app: Sphinx) -> dict:
    app.add_directive("aof-api", AofApi)
    app.connect("env-purge-doc", _purge)
    app.connect("env-merge-info", _merge)
    app.connect("env-check-consistency", _check_complete)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True, "env_version": 1}
