"""A CasADi SX Function as data: its decoded instruction list, and the one interpreter of it over any algebra.

A :class:`Program` is the decoded instruction list of an SX Function: the very sequence of
operations CasADi's C generator writes, one statement per instruction, so an analysis of the
program is an analysis of the generated step (round-off, fixed-point formats, ranges) as well
as of the function. :func:`run_program` is its interpreter, written once: ``input``, ``const`` and
``output`` moved between the work vector and the caller's inputs and outputs, every other
instruction handed to the algebra's own ``apply`` (outward-rounded intervals, Arb balls, exact
SymPy, Arb-checked intervals, CasADi symbols): the analyses differ in their arithmetic only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca

T = TypeVar("T")

#: CasADi's operation codes by name (``OP_MUL`` -> 3), read once from the module.
OP_NAMES: dict[int, str] = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}


@dataclass(frozen=True)
class Instruction:
    """One instruction of an SX Function.

    ``op`` is CasADi's code and ``name`` its lower-case name (``mul``, ``expm1``). ``out`` is
    the work slot written (for ``output``: the pair (output, nonzero)); ``args`` are the work
    slots read (for ``input``: the pair (input, nonzero)); ``const`` is the value of a
    ``const`` instruction, the double the C writes.
    """

    index: int
    op: int
    name: str
    out: tuple[int, ...]
    args: tuple[int, ...]
    const: float | None = None


#: The operations the interval enclosure knows; any other makes :meth:`Program.of` refuse the function.
SUPPORTED = frozenset(
    "input output const add sub mul div neg sq twice fabs sign fmin fmax exp expm1 log log1p sqrt "
    "sin cos tan tanh atan asinh sinh cosh inv le lt eq ne not and or if_else_zero assign constpow".split()
)


#: The operations any algebra with Python's arithmetic operators computes alike (Arb balls, SymPy, CasADi SX):
#: one table, which each algebra's own operation table extends.
OPERATORS: dict[str, Callable] = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b,
    "neg": lambda a: -a,
    "twice": lambda a: 2 * a,
    "inv": lambda a: 1 / a,
    "assign": lambda a: a,
}


@dataclass(frozen=True)
class Program:
    """The instructions of one SX Function, with the sizes of its work vector, inputs and outputs."""

    name: str
    instructions: tuple[Instruction, ...]
    n_work: int
    input_sizes: tuple[int, ...]
    output_sizes: tuple[int, ...]

    @classmethod
    def of(cls, f: ca.Function) -> Program:
        """Decode ``f`` (an SX Function).

        Raises
        ------
        NotImplementedError
            If ``f`` holds an operation outside :data:`SUPPORTED` (named in the message).
        """
        if not f.is_a("SXFunction"):
            f = f.expand()
        code = []
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            name = OP_NAMES.get(op, str(op))
            if name not in SUPPORTED:
                raise NotImplementedError(f"operation {name} in {f.name()} has no interval enclosure")
            const = float(f.instruction_constant(k)) if name == "const" else None
            code.append(Instruction(k, op, name, tuple(f.instruction_output(k)), tuple(f.instruction_input(k)), const))
        return cls(f.name(), tuple(code), f.sz_w(), tuple(f.nnz_in(i) for i in range(f.n_in())),
                   tuple(f.nnz_out(i) for i in range(f.n_out())))  # fmt: skip

    def operations(self) -> list[Instruction]:
        """The instructions that compute (neither input, output, const nor assign)."""
        return [i for i in self.instructions if i.name not in ("input", "output", "const", "assign")]


def run_program(program: Program, inputs: Sequence[Sequence[T]], constant: Callable[[Instruction], T],
        apply: Callable[[Instruction, list[T]], T], zero: T) -> list[list[T]]:  # fmt: skip
    """The outputs of ``program`` over one algebra: the instruction stream interpreted once for every analysis.

    Parameters
    ----------
    program : Program
        The decoded function.
    inputs : sequence of sequence
        ``inputs[k][j]``: the value of nonzero ``j`` of input ``k``, in the algebra.
    constant : callable
        ``constant(instruction)``: the value of a ``const`` instruction (its double ``instruction.const``,
        or the exact number it stands for).
    apply : callable
        ``apply(instruction, args)``: the value of any other instruction from its arguments' values, in order
        (the algebra's operation table, looked up by ``instruction.name``).
    zero : object
        The value of an output's nonzero no instruction writes (a structural zero).

    Returns
    -------
    list of list
        One list per output, one value per nonzero.

    Examples
    --------
    Over floats, with an operation table:

    >>> import casadi as ca
    >>> x = ca.SX.sym("x")
    >>> p = Program.of(ca.Function("f", [x], [x * x - 2 * x]))
    >>> ops = {"mul": lambda a, b: a * b, "sub": lambda a, b: a - b, "twice": lambda a: 2 * a,
    ...        "sq": lambda a: a * a}
    >>> run_program(p, [[3.0]], lambda ins: ins.const, lambda ins, args: ops[ins.name](*args), 0.0)
    [[3.0]]
    """
    work: list = [None] * program.n_work
    outs = [[zero] * n for n in program.output_sizes]
    for ins in program.instructions:
        name = ins.name
        if name == "input":
            work[ins.out[0]] = inputs[ins.args[0]][ins.args[1]]
        elif name == "output":
            outs[ins.out[0]][ins.out[1]] = work[ins.args[0]]
        elif name == "const":
            work[ins.out[0]] = constant(ins)
        else:
            work[ins.out[0]] = apply(ins, [work[s] for s in ins.args])
    return outs


__all__ = ["OPERATORS", "OP_NAMES", "SUPPORTED", "Instruction", "Program", "run_program"]
