"""The prover: every claim of a design checked symbolically over exact numbers, with a numeric second path.

The interface other packages import (``from adaptive_of.proof import NAME``; the architecture test forbids reaching
into a module from outside):

- ``BallCheck``: The outcome of :func:`recheck`: how many boxes were re-checked, whether all are inside, the largest
  bound.
- ``Box``: Intervals ``[lo, hi]`` with float endpoints, elementwise over arrays of one shape (many boxes at once).
- ``box_extent``: The smallest radii of the set of intervals and balls ``blocks`` (row indices of the coordinates)
  invariant under the linear loop by the block-norm condition, and its half-extent along each row of ``c``; inf where
  that condition does not contract (see the module).
- ``CheckResult``: The verdict of one named check, with the reason.
- ``compile_sympy``: A Python function ``f(*arbs) -> [arb, ...]`` evaluating ``exprs`` in Arb at :data:`PRECISION`
  bits.
- ``enclose``: Enclosures of every output of ``program`` over the input boxes.
- ``enclose_boxes``: Bounds of ``m.G`` over boxes ``[lo, hi]`` (rows: s then u; one column per box); see the module.
- ``FloatModel``: IEEE binary arithmetic, round to nearest, no fused multiply-add, and a libm within stated ulps.
- ``Instruction``: One instruction of an SX Function.
- ``interval``: An enclosure ``[lo, hi]`` of ``expr`` over ``box`` by exact interval arithmetic; None if
  unsupported.
- ``inverse_error``: ``kappa`` with ``|V^-1 z - W z| <= kappa |W z|_inf`` for every ``z``, ``W`` a float inverse of
  ``V``.
- ``InvariantMap``: ``G`` and what the prover needs of it (see the module): the set's shape and the inputs' ranges.
- ``lemma_odd_nondecreasing``: ``g`` is odd and non-decreasing on the reals: the sector step of Ch.
- ``LIBM``: frozenset of roundoff
- ``minimal_extent``: The minimal invariant set's half-extent along each row of ``c`` (see the module): ``sum_j |c
  M^j D| half`` up to the step where the terms and ``M^j`` fall below :data:`TAIL` (or ``max_steps``).
- ``OPERATORS``: The operations any algebra with Python's arithmetic operators computes alike (Arb balls, SymPy,
  CasADi SX).
- ``modal_blocks``: See the module.
- ``StepModel``: One cell's linear model of the loop over a sample: ``x+ in A x + D e + f0 + [-rho, rho]``.
- ``PRECISION``: Working precision in bits (a double has 53): errors of 1e-30 relative are resolved.
- ``producers``: Per instruction, the index of the instruction that produced each argument slot.
- ``program_sympy``: The program's outputs as exact SymPy expressions: inputs as given, each ``const`` as
  ``constants[index]``.
- ``Program``: The instructions of one SX Function, with the sizes of its work vector, inputs and outputs.
- ``jacobian_function``: ``(inputs of f) -> d out / d [inputs wrt]``, dense, column-major, from the Clarke form.
- ``KStep``: The outcome of :func:`kstep_check`: whether ``Z_k`` is inside ``B`` in every cell, with the bound per
  coordinate.
- ``kstep_basis``: A basis ``P`` whose k-step union is small along a row (Nelder-Mead): a choice, not a proof.
- ``kstep_check``: ``Z_k`` inside ``B = {P e: |e_i| <= r_i}`` for every cell's linear model with its remainder.
- ``kstep_extent``: Upper bounds of ``max l x`` and ``max -l x`` over the union of ``Z_j`` (j < k) and the cells.
- ``kstep_radii``: The smallest radii with ``K r + d <= r`` in every cell (in floats: :func:`kstep_check` proves).
- ``Proof``: The outcome of :func:`prove`: proven or not, the radii, the boxes that cover the set.
- ``propagate``: Bound ``|computed - exact|`` of every output of ``program`` over the boxes.
- ``prove``: Prove the set of radii (at least ``r0``, at most ``r_max``) invariant under ``m``; see the module.
- ``prove_zero``: Decide ``expr == 0`` identically by expansion, then over a common denominator.
- ``ranges``: The enclosure of every computing instruction's value over the boxes, by instruction index.
- ``RemainderCheck``: The outcome of :func:`recheck_remainder`: the sub-boxes re-checked, whether every one's Arb
  bound is within the remainder the k-step proof used, the largest ratio of the two, and the sentence the certificate
  shows.
- ``remainder_bound``: Per output, an Arb bound of ``|f(s, v) - f0 - A s - B (v - v_c)|`` over the sub-box ``s in
  [lo, hi]``, ``v in [v_lo, v_hi]`` (``J0 = [A B]``, ``v_c`` the inputs' float middle): the mean-value form about
  ``(m, v_c)``, ``m`` the sub-box's float middle, ``|f(m, v_c) - f0 - A m| + |J(sub-box) - J0| w`` (``w`` the
  half-widths about that point), with ``f`` and ``J`` walked on endpoint intervals and every sum and product done in
  Arb.
- ``recheck``: Re-evaluate boxes ``[lo, hi]`` (rows: s then u, the inputs as the proof had them, remainders
  included) of the proof of ``m`` with radii ``r``, every operation in Arb; ``columns``: which boxes (default all).
- ``TaylorFlow``: The order-K Taylor flow of ``dx/dt = rhs(x, p)``; see the module.
- ``run_program``: The outputs of ``program`` over one algebra: the instruction stream interpreted once for every
  analysis.
- ``to_arb``: An exact SymPy number (rational, pi, log 2, products of them) or a double as an arb ball.
- ``up``: A float at or above every real whose round-to-nearest is ``x`` (NaN for x = -inf).
- ``verify``: Run every check on a design, in the order of :data:`CHECKS`, then :data:`BOUND_CHECK` if robust.
- ``WallClockCap``: An outer safety cap on the wall clock of a proof: the work budgets (counts) make every
  decision, this only stops a proof the machine's load slowed past it, and says so.
- ``walk``: The program's outputs in Arb at :data:`PRECISION` bits: inputs as arbs, ``constants`` by instruction
  index.
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "BallCheck": "second_evaluator",
    "Box": "enclosure",
    "CheckResult": "prover",
    "FloatModel": "roundoff",
    "Instruction": "program",
    "InvariantMap": "invariance",
    "jacobian_function": "derivatives",
    "KStep": "multistep",
    "kstep_basis": "multistep",
    "kstep_check": "multistep",
    "kstep_extent": "multistep",
    "kstep_radii": "multistep",
    "LIBM": "roundoff",
    "OPERATORS": "program",
    "PRECISION": "balls",
    "Program": "program",
    "program_sympy": "balls",
    "Proof": "invariance",
    "StepModel": "multistep",
    "TaylorFlow": "flow",
    "compile_sympy": "balls",
    "enclose": "enclosure",
    "enclose_boxes": "invariance",
    "lemma_odd_nondecreasing": "prover",
    "minimal_extent": "set_shapes",
    "box_extent": "set_shapes",
    "modal_blocks": "coordinates",
    "inverse_error": "coordinates",
    "producers": "roundoff",
    "propagate": "roundoff",
    "prove": "invariance",
    "prove_zero": "prover",
    "ranges": "enclosure",
    "recheck": "second_evaluator",
    "remainder_bound": "second_evaluator",
    "RemainderCheck": "second_evaluator",
    "run_program": "program",
    "to_arb": "balls",
    "up": "elementary",
    "verify": "prover",
    "WallClockCap": "invariance",
    "walk": "balls",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


# names that are also a sub-module's name: bound now, since a loaded sub-module would shadow a lazy
# name (the module itself stays importable by its full path)
from .interval import interval  # noqa: E402

__all__ = [
    "StepModel",
    "BallCheck",
    "Box",
    "box_extent",
    "CheckResult",
    "FloatModel",
    "Instruction",
    "InvariantMap",
    "jacobian_function",
    "KStep",
    "kstep_basis",
    "kstep_check",
    "kstep_extent",
    "kstep_radii",
    "LIBM",
    "OPERATORS",
    "PRECISION",
    "Program",
    "program_sympy",
    "Proof",
    "TaylorFlow",
    "compile_sympy",
    "enclose",
    "enclose_boxes",
    "interval",
    "inverse_error",
    "lemma_odd_nondecreasing",
    "minimal_extent",
    "modal_blocks",
    "producers",
    "propagate",
    "prove",
    "prove_zero",
    "ranges",
    "recheck",
    "remainder_bound",
    "RemainderCheck",
    "run_program",
    "to_arb",
    "up",
    "verify",
    "walk",
    "WallClockCap",
]
