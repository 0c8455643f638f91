"""Typed exceptions of adaptive-of, each carrying the offending value in its message."""

from __future__ import annotations


class AdaptiveOfError(Exception):
    """Base class of every error the tool reports to the user as one line.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> try:
    ...     aof.load_spec("no_such_design")
    ... except aof.AdaptiveOfError as exc:   # every error the tool raises on purpose
    ...     print(type(exc).__name__)
    SpecError
    """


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

    Examples
    --------
    >>> import adaptive_of as aof
    >>> try:
    ...     aof.load_spec("no_such_design")
    ... except aof.SpecError as exc:
    ...     print(str(exc).split(";")[0])
    unknown design 'no_such_design'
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
    """An expression string does not parse, or names an unknown symbol or function.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> issubclass(aof.ExprError, aof.SpecError)   # an expression of a spec that does not parse
    True
    """


class DesignError(AdaptiveOfError):
    """The design procedure cannot be carried out for this plant (e.g. no I&I split exists).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> issubclass(aof.DesignError, aof.AdaptiveOfError)   # a plant the method does not cover
    True
    """


class VerificationError(AdaptiveOfError):
    """The verifier met an expression it cannot reason about (an unsupported operation).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> issubclass(aof.VerificationError, aof.AdaptiveOfError)
    True
    """


class MachineError(AdaptiveOfError):
    """The machine cannot do what was asked, through no fault of the input or the tool (exit 4).

    A file system operation the OS refused (permissions, a full or read-only disk, a path that is
    a file), a missing tool (a C compiler, make, Frama-C, QEMU) or a missing optional extra.

    Parameters
    ----------
    message : str
        One line naming the path, the operation and the OS's reason (or the missing tool).
    operation, path, reason : str, optional
        The parts of the message, for a caller that inspects them.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> issubclass(aof.MissingExtraError, aof.MachineError)   # the machine's fault: exit 4
    True
    """

    def __init__(self, operation: str, path: object = None, reason: str | None = None):
        if path is None and reason is None:  # a ready message (a missing tool)
            self.operation, self.path, self.reason = None, None, operation
            super().__init__(operation)
            return
        self.operation, self.path, self.reason = operation, str(path), reason
        super().__init__(f"{operation} '{path}': {reason}")

    @classmethod
    def from_os(cls, operation: str, path: object, exc: OSError) -> MachineError:
        """The failure of ``operation`` on ``path`` with the OS's error ``exc`` (its text and errno name)."""
        import errno

        name = errno.errorcode.get(exc.errno) if exc.errno is not None else None
        reason = exc.strerror or str(exc) or type(exc).__name__
        return cls(operation, path, f"{reason} ({name})" if name else reason)


class MissingToolError(MachineError):
    """A program the command needs (a C compiler, make, Frama-C, QEMU) is not installed (exit 4)."""


class MissingExtraError(MachineError):
    """An optional dependency is not installed; the message names the extra to install (exit 4).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> issubclass(aof.MissingExtraError, aof.MachineError)   # pip install 'adaptive-of[fmu]' and the like
    True
    """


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
