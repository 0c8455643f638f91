"""Typed exceptions of adaptive-of, each carrying the offending value in its message."""

from __future__ import annotations


class AdaptiveOfError(Exception):
    """Base class of every error the tool reports to the user as one line."""


class SpecError(AdaptiveOfError):
    """A spec file is invalid: syntax, unknown or missing key, wrong type, bad value.

    Parameters
    ----------
    message : str
        What is wrong, naming the offending value.
    source : str, optional
        The file the spec came from.
    key : str, optional
        The dotted key inside the spec, e.g. ``design.gamma``.
    """

    def __init__(self, message: str, source: str | None = None, key: str | None = None):
        self.message = message
        self.source = source
        self.key = key
        super().__init__(self.one_line())

    def one_line(self) -> str:
        parts = [p for p in (self.source, self.key) if p]
        where = ": ".join(parts)
        return f"{where}: {self.message}" if where else self.message

    def located(self, source: str | None = None, key: str | None = None) -> SpecError:
        """Return a copy with the file and key filled in where they were unknown."""
        return SpecError(self.message, self.source or source, self.key or key)


class ExprError(SpecError):
    """An expression string does not parse, or names an unknown symbol or function."""


class DesignError(AdaptiveOfError):
    """The design procedure cannot be carried out for this plant (e.g. no I&I split exists)."""


class VerificationError(AdaptiveOfError):
    """The verifier met an expression it cannot reason about (an unsupported operation)."""


class MissingExtraError(AdaptiveOfError):
    """An optional dependency is not installed; the message names the extra to install (exit 2)."""


def require(module: str, extra: str) -> object:
    """Import an optional dependency, or raise MissingExtraError naming ``pip install 'adaptive-of[extra]'``.

    Raises
    ------
    MissingExtraError
        When ``module`` cannot be imported.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(
            f"{module} is not installed: pip install 'adaptive-of[{extra}]' (a checkout: pip install -e '.[{extra}]')"
        ) from None
