r"""The core: errors, exact constants, the expression language, signal roles, the SymPy bridge, progress.

The interface other packages import (``from adaptive_of.core import NAME``; the architecture test forbids reaching
into a module from outside):

- ``__version__``: str of version
- ``AdaptiveOfError``: Base class of every error the tool reports to the user as one line.
- ``beyond``: Is an unsaturated command beyond the DAC's range (saturated)?
- ``BINARY``: The binary operators of the language, on any operands (CasADi SX, SymPy, numbers).
- ``BinOp``: BinOp(op: 'str', left: 'Node', right: 'Node')
- ``budget``: Run the block within ``seconds`` of CPU time, else raise SpecError ("too expensive: ...").
- ``Call``: Call(func: 'str', arg: 'Node')
- ``JSONObject``: A JSON object (``--json``, ``summary.json``): the only string-keyed mapping a result hands out.
- ``JSONValue``: A value JSON can write.
- ``plain``: A value as JSON data: results by their ``as_dict``, mappings with string keys, tuples as lists.
- ``Result``: What every typed result offers: ``as_dict()`` (its JSON), ``_repr_markdown_()``, ``to_pandas()``.
- ``lazy_names``: The module ``__getattr__`` and ``__dir__`` that offer ``table``'s names of ``package``.
- ``check``: Raise the SpecError of this thread's innermost budget if it is spent; nothing without one.
- ``Const``: A named constant of the syntax, such as ``pi``.
- ``constant``: An exact rational for a double: the decimal CasADi would print (shortest round trip).
- ``CONSTANTS``: Named constants of the syntax (exact).
- ``dac``: Round to the nearest count and saturate to [dac_min, dac_max] (dac_min None: -dac_max; a NaN gives 0), as
  aof_dac() (codegen/harness/aof_dac.h) in the C target loop and the plant FMU.
- ``DesignError``: The design procedure cannot be carried out for this plant (e.g.
- ``element_names``: Display names of a scalar (``n is None``) or of the 1-based elements of a vector.
- ``ensure_folder``: Create ``folder`` and its parents; a file in the way is named as such, any other refusal by the
  OS's reason.
- ``escape``: The one escaping layer: every text that leaves the tool (C, XML, Markdown, JSON, CSV, a terminal)
  passes here.
- ``exact``: A CasADi expression for an exact number: a plain constant where a double holds it exactly.
- ``ExprError``: An expression string does not parse, or names an unknown symbol or function.
- ``FUNCTIONS``: tuple of expr
- ``latex_name``: LaTeX for one symbol name such as ``theta_hat_1``, ``x1[2]``, ``zdot`` or ``Uf_1[3]``.
- ``limit``: The limit in force: the argument, else ``$ADAPTIVE_OF_MAX_SECONDS``, else 30 s; 0: none.
- ``lncosh``: SymPy's view of the stable :math:`\ln\cosh x` (report eq 4.41): even, derivative tanh.
- ``MachineError``: The machine cannot do what was asked, through no fault of the input or the tool (exit 4).
- ``made_folder``: Create ``folder`` (and its parents) for the block; on an error, remove what was made if still
  empty.
- ``map_positions``: Each axis's position as the sampled loop's map has it (the certificate's operating-point
  convention, in counts of the true position): ``x1 * cpu``, less ``r1 * cpu`` when the step tracks r1 in integer
  counts (``relative``: a velocity reference met only through e1).
- ``messages``: Solver and NumPy messages captured instead of printed, counted and summarised in one line of the
  verdict.
- ``missing_folders``: The ancestors of ``folder`` (itself included) that do not exist yet, deepest first.
- ``MissingExtraError``: An optional dependency is not installed; the message names the extra to install (exit 4).
- ``MissingToolError``: A program the command needs (a C compiler, make, Frama-C, QEMU) is not installed (exit 4).
- ``Name``: Name(name: 'str', index: 'int | None' = None)
- ``names_in``: All (name, index) pairs an AST refers to.
- ``nearest_double``: The nearest double of a finite real SymPy number (the one rounding of an exact constant).
- ``Neg``: Neg(operand: 'Node')
- ``Node``: UnionType of expr
- ``Num``: A numeric literal: its exact value (``0.3`` is 3/10) and its text.
- ``numeric``: ``expr`` with every exact-constant symbol replaced by its nearest double (the one rounding).
- ``os_operation``: Turn an OSError of the block into an MachineError naming ``operation``, ``path`` and the OS's
  reason.
- ``parse``: Parse an expression string into an AST and check its size limits.
- ``parse_casadi``: Parse ``text`` and build it in CasADi against ``table``.
- ``position_error_counts``: |position error| per sample in encoder counts, the largest over the axes: what the
  encoder reads in the loops (``counts - floor(r1 * cpu)``), the true error ``(x1 - r1) * cpu`` in the continuous
  run (r1 = 0 when regulating).
- ``positions``: Each position as the run knows it, a row per axis, and whether in counts: the encoder's counts in
  the quantised loops (what the controller reads), else the true position in x1's unit.
- ``postorder``: Every node, children before parents, without Python recursion (sums are deep left chains).
- ``Progress``: Progress of a stage on stderr: a bar on a terminal, else one line when the stage ends.
- ``reference``: The reference ``name`` (``r1``, ``r2``) of each of n axes, a row per axis: one ``r1`` for every
  axis, or ``r1_1 ..
- ``remove_empty``: function of fsops
- ``require``: Import an optional dependency, or raise MissingExtraError naming ``pip install 'adaptive-
  of[extra]'``.
- ``Role``: What the controller may know of a symbol.
- ``solver_output``: Capture what the block writes to file descriptor 2 (a C library's messages) into
  :data:`collected`.
- ``SpecError``: A spec file is invalid: syntax, unknown or missing key, wrong type, bad value.
- ``stacked``: The entries of a signal (``x1`` or ``x1_1 ..
- ``stale``: Is ``path`` a temporary sibling of ``owner`` (a file name) whose process is gone?
- ``symbol``: The real SymPy symbol standing for a CasADi symbol of this name.
- ``SymbolTable``: All base symbols of a design, scalar or vector, each element with a role.
- ``SYMPY_FUNCTIONS``: The same functions in SymPy: exact constants are folded with them (from the tree, never from
  text).
- ``sympy_to_casadi``: Convert a SymPy expression back to SX, looking symbols up by name in ``table``.
- ``temporary_name``: A hidden sibling of ``path`` owned by this process: ``.<name>.aof-<pid>-<8 hex
  digits><suffix>``.
- ``to_casadi``: Build the CasADi SX of an AST, resolving names through ``resolve(name, index)``.
- ``to_latex``: LaTeX of a SymPy expression with the design's symbol names typeset.
- ``to_sympy``: Convert SX expressions to SymPy, element by element (column-major), sharing work.
- ``to_sympy1``: Convert a scalar SX expression.
- ``to_text``: The spec-syntax text of a SymPy expression (parses back to the same value).
- ``true_position_error``: |x1 - r1| per sample in x1's unit (the plant's true position), the largest over the axes.
- ``value_of``: The exact value a constant symbol of this name stands for, or None if it is not one.
- ``velocity_error``: |x2 - r2| per sample (the true velocity, in x1's unit per second), the largest over the axes.
- ``VerificationError``: The verifier met an expression it cannot reason about (an unsupported operation).
- ``watchdog``: End the process (one line on stderr, exit 2) if the block is still running ``grace`` s of CPU past
  the limit.
- ``write_file_atomic``: Write one file so that readers see the old file or the whole new one; a link there is
  replaced, not followed.
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "AdaptiveOfError": "errors",
    "BINARY": "expr",
    "BinOp": "expr",
    "CONSTANTS": "expr",
    "Call": "expr",
    "Const": "expr",
    "DesignError": "errors",
    "ExprError": "errors",
    "FUNCTIONS": "expr",
    "JSONObject": "result",
    "JSONValue": "result",
    "MachineError": "errors",
    "MissingExtraError": "errors",
    "MissingToolError": "errors",
    "Name": "expr",
    "Neg": "expr",
    "Node": "expr",
    "Num": "expr",
    "Progress": "progress",
    "Result": "result",
    "Role": "roles",
    "SYMPY_FUNCTIONS": "expr",
    "SpecError": "errors",
    "SymbolTable": "roles",
    "VerificationError": "errors",
    "__version__": "version",
    "beyond": "quantize",
    "check": "budget",
    "constant": "sympy_bridge",
    "dac": "quantize",
    "element_names": "roles",
    "ensure_folder": "fsops",
    "escape": "=escape",
    "exact": "constants",
    "latex_name": "sympy_bridge",
    "limit": "budget",
    "lncosh": "sympy_bridge",
    "made_folder": "fsops",
    "map_positions": "signals",
    "messages": "=messages",
    "missing_folders": "fsops",
    "names_in": "expr",
    "nearest_double": "constants",
    "numeric": "constants",
    "os_operation": "fsops",
    "parse": "expr",
    "parse_casadi": "expr",
    "plain": "result",
    "position_error_counts": "signals",
    "positions": "signals",
    "postorder": "expr",
    "reference": "signals",
    "remove_empty": "fsops",
    "require": "errors",
    "solver_output": "messages",
    "stacked": "signals",
    "stale": "fsops",
    "symbol": "sympy_bridge",
    "sympy_to_casadi": "sympy_bridge:to_casadi",
    "temporary_name": "fsops",
    "to_casadi": "expr",
    "to_latex": "sympy_bridge",
    "to_sympy": "sympy_bridge",
    "to_sympy1": "sympy_bridge",
    "to_text": "sympy_bridge",
    "true_position_error": "signals",
    "value_of": "constants",
    "velocity_error": "signals",
    "watchdog": "budget",
    "write_file_atomic": "fsops",
}


from .interface import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


# names that are also a sub-module's name: bound now, since a loaded sub-module would shadow a lazy
# name (the module itself stays importable by its full path)
from .budget import budget  # noqa: E402

__all__ = [
    "lazy_names",
    "JSONObject",
    "JSONValue",
    "Result",
    "plain",
    "AdaptiveOfError",
    "BINARY",
    "BinOp",
    "CONSTANTS",
    "Call",
    "Const",
    "DesignError",
    "ExprError",
    "FUNCTIONS",
    "MachineError",
    "MissingExtraError",
    "MissingToolError",
    "Name",
    "Neg",
    "Node",
    "Num",
    "Progress",
    "Role",
    "SYMPY_FUNCTIONS",
    "SpecError",
    "SymbolTable",
    "VerificationError",
    "__version__",
    "beyond",
    "budget",
    "check",
    "constant",
    "dac",
    "element_names",
    "ensure_folder",
    "escape",
    "exact",
    "latex_name",
    "limit",
    "lncosh",
    "made_folder",
    "map_positions",
    "messages",
    "missing_folders",
    "names_in",
    "nearest_double",
    "numeric",
    "os_operation",
    "parse",
    "parse_casadi",
    "position_error_counts",
    "positions",
    "postorder",
    "reference",
    "remove_empty",
    "require",
    "solver_output",
    "stacked",
    "stale",
    "symbol",
    "sympy_to_casadi",
    "temporary_name",
    "to_casadi",
    "to_latex",
    "to_sympy",
    "to_sympy1",
    "to_text",
    "true_position_error",
    "value_of",
    "velocity_error",
    "watchdog",
    "write_file_atomic",
]
