"""The marginal horizon's measured upper bracket: errors in range that drive a slow estimate out of its box.

The proof's horizon (:func:`~adaptive_of.verify.certificate_proof.horizon_samples`) holds for every sequence of the
map's per-sample errors in their ranges (encoder [0, 1] count, DAC [-1/2, 1/2] code, the step's own errors), each
sample's free of the others. An adversary over the same inputs bounds what any such argument can prove: here the
one-period map the proof encloses (``LoopModel.function``, its plant the Taylor polynomial, the parameters at their
true values), rolled out from a state of the proven set with a free slow coordinate at the edge of its start range, the
errors chosen each sample by a policy, until a free slow coordinate leaves its box. The policies: ``constant`` (the
corner of the errors that moves the coordinate fastest at the centre, every sample) and ``greedy`` (the corner by the
sign of the next sample's gradient at the current state). The rest of the state is checked against the set at every
sample: a state that leaves it while the estimates are in their box contradicts the proof (``left_set``). Bounded
work: a sample count, not a clock.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..core import Result
from .certificate_check import set_measures

#: Samples per compiled roll-out call (a CasADi ``mapaccum``); the exit is found to the sample within a chunk.
CHUNK = 10_000
#: Samples a certificate's witness may roll out at most, over all its runs (the work bound): 1.1 h at 1 kHz for each of
#: the 12 runs of three free slow coordinates (3.96e6 a run; 40e6 had cut mass_spring_damper's runs to 3333 s).
MAX_SAMPLES = 48_000_000
POLICIES = ("constant", "greedy")
#: The set's coordinates are checked against 1 + this: the float map and its float modal inverse differ from the
#: proof's enclosures by rounding, far below it.
SET_SLACK = 1e-6
ADVERSARY_INPUTS = ("q_enc", "q_dac", "e_cmd", "e_state")  # the per-sample errors; parameters and R held


@dataclass(frozen=True)
class HorizonWitness(Result):
    """A sequence of per-sample errors within their ranges that drives ``estimate``'s slow coordinate out of its box
    past ``bound`` after ``samples`` samples (``seconds``), started in the proven set (measured); ``estimate`` ""
    (``seconds`` inf) when no run of ``searched_samples`` samples left."""

    estimate: str  # the estimate whose slow coordinate leaves its box ("": none did)
    bound: str  # "lower" or "upper"
    seconds: float
    samples: int
    policy: str  # a name of POLICIES
    driven: str  # the slow coordinate the policy drives and the way, e.g. "theta_hat_1 up"
    drift_per_sample: float  # the leaving coordinate's mean motion per sample to the exit
    room: float  # the leaving coordinate's distance from its start to the bound it crosses
    left_set: bool  # the rest of the state left the proven set first (a contradiction of the proof)
    searched_samples: int  # each run's length at most (the work bound)
    runs: int  # runs rolled out (free slow coordinates x 2 ways x POLICIES)
    #: the errors' names and the start (the map's ``xe``, ``th``): what a replay needs
    inputs: tuple[str, ...] = field(default=(), metadata={"json": False})
    start: np.ndarray = field(default_factory=lambda: np.zeros(0), metadata={"json": False}, repr=False)
    #: per sample, the corner of each error (True: its upper end); one row for ``constant``
    corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), bool), metadata={"json": False},
                                repr=False)  # fmt: skip


@dataclass(frozen=True, eq=False)
class _Frame:
    """The roll-out's view of the set about ``c`` in the coordinates ``W``: which slow coordinates are free (the
    horizon's) and which held, and the free ones' box."""

    c: np.ndarray
    W: np.ndarray
    m_e: int  # the modes' coordinates
    n_re: int  # real error modes
    n_disc: int
    th0: np.ndarray  # theta0 of the slow coordinates
    th_c: np.ndarray  # the slow coordinates' box centres
    free: np.ndarray  # positions in ``sel`` of the free slow coordinates
    held: np.ndarray
    lo: np.ndarray  # the free slow coordinates' box
    hi: np.ndarray

    def slow(self, x: np.ndarray) -> np.ndarray:
        """The slow coordinates (all, free and held) of the state ``x``."""
        return self.th0 + (self.W @ (x - self.c))[self.m_e :]


def _frame(pr: Any) -> _Frame:
    sel = np.asarray(pr.slow, dtype=int)
    inv = np.asarray(pr.theta_invariant, bool)[sel]
    free, held = np.flatnonzero(~inv), np.flatnonzero(inv)
    lo, hi = (np.asarray(v, float)[sel] for v in pr.theta_box)
    c = np.concatenate([pr.centre, pr.theta0])
    return _Frame(c, np.asarray(pr.W), pr.V.shape[1], pr.n_real - held.size, pr.n_disc,
                  np.asarray(pr.theta0, float)[sel], 0.5 * (lo + hi), free, held, lo[free], hi[free])  # fmt: skip


def _outside(dp: Any, fr: _Frame, X: ca.SX) -> ca.SX:
    """How far ``X`` is outside (positive: outside): the largest of the set's measures (modes, discs, held slow
    coordinates: :func:`~adaptive_of.verify.certificate_check.set_measures`, the C monitor's) less 1 + SET_SLACK, and
    of the free slow coordinates' less 1 (their box, the horizon's, is what the run is to leave)."""
    n_e = len(dp.lm.names)
    g, _ = set_measures(dp, dp.at_spec, X[:n_e], X[n_e:])
    base = fr.n_re + fr.n_disc  # the slow coordinates' measures follow, in the order of ``sel``
    inside = g[:base] + [g[base + int(q)] for q in fr.held]
    worst = ca.mmax(ca.vertcat(*inside)) - (1.0 + SET_SLACK) if inside else ca.SX(-1.0)
    for q in fr.free:
        worst = ca.fmax(worst, g[base + int(q)] - 1.0)
    return worst


def _step(dp: Any, fr: _Frame, adv: list[int], u_c: np.ndarray) -> tuple[ca.Function, ca.Function]:
    """One sample of a run, ``(X, row, greedy, fixed) -> (X_next, corners, outside)``: the errors at the corners
    ``fixed`` (constant), or (greedy) at those by the sign of the gradient of ``row @ X_next`` at the errors'
    middle, and :func:`_outside` of the next state; and that gradient as a function of ``(X, row)`` (the constant
    policy's corners, at the centre)."""
    lm, pr = dp.lm, dp.at_spec
    inp = lm.inputs
    n_e = len(lm.names)
    X, row = ca.SX.sym("X", fr.c.size), ca.SX.sym("row", fr.c.size)
    greedy, fixed = ca.SX.sym("greedy"), ca.SX.sym("fixed", len(adv))
    e = ca.SX.sym("e", len(adv))
    lo, hi = inp.lo[adv], inp.hi[adv]
    u = ca.vertcat(*[e[adv.index(i)] if i in adv else ca.SX(float(u_c[i])) for i in range(len(inp.names))])
    out = lm.function(pr.T)(X[:n_e], X[n_e:], u)
    Xn = ca.vertcat(out[0], out[1])
    g = ca.substitute(ca.gradient(ca.dot(row, Xn), e), e, ca.DM(0.5 * (lo + hi)))
    pick = ca.vertcat(*[ca.if_else(greedy > 0.5, ca.if_else(g[i] > 0.0, 1.0, 0.0), fixed[i]) for i in range(len(adv))])
    e_at = ca.DM(lo) + pick * ca.DM(hi - lo)
    Xn = ca.substitute(Xn, e, e_at)
    step = ca.Function("witness_step", [X, row, greedy, fixed], [Xn, pick, _outside(dp, fr, Xn)])
    return step, ca.Function("witness_gradient", [X, row], [g])


def _rolls(step: ca.Function, runs: int, n: int, n_adv: int, full: bool, jit_dir: str) -> ca.Function:
    """CHUNK samples of ``runs`` runs at once: ``(X, rows, greedy, fixed) -> (X_last, outside)`` (and, ``full``,
    every state and the corners chosen), compiled by the C compiler when there is one (the same IEEE arithmetic,
    contraction off: the VM's results, about seven times faster), else CasADi's VM. The compiler's source and
    objects go to ``jit_dir`` (CasADi's default is the working directory, the user's folder)."""
    acc = step.map(runs).mapaccum("witness_rolls", CHUNK)
    X, rows = ca.MX.sym("X", n, runs), ca.MX.sym("rows", n, runs)
    greedy, fixed = ca.MX.sym("greedy", 1, runs), ca.MX.sym("fixed", n_adv, runs)
    Xs, picks, bad = acc(X, rows, greedy, fixed)
    outs = [Xs[:, -runs:], bad] + ([Xs, picks] if full else [])
    try:
        return ca.Function("witness_chunk", [X, rows, greedy, fixed], outs,
                           {"jit": True, "compiler": "shell", "jit_cleanup": True,
                            "jit_options": {"flags": ["-O2", "-ffp-contract=off"], "verbose": False,
                                            "directory": jit_dir + os.sep}})  # fmt: skip
    except RuntimeError:  # no C compiler: the VM, slower
        return ca.Function("witness_chunk", [X, rows, greedy, fixed], outs)


def horizon_witness(dp: Any, horizon_s: float, max_samples: int = MAX_SAMPLES) -> HorizonWitness | None:
    """The fastest exit found of a free slow coordinate from its box (see the module), each run at most the larger of
    ``horizon_s`` and the proven horizon, times 1.1; None where there is nothing to drive (no proof, no free slow
    coordinate, a loop with a reference as an input: its values are not per-sample errors).

    Every run (per free slow coordinate, each way, each policy) is rolled out at once, CHUNK samples a call; the
    first state outside decides, and the winning run is rolled out again alone to record its corners.
    ``dp``: a :class:`~adaptive_of.verify.certificate_proof.DesignProof` whose ``at_spec`` is proven."""
    from .certificate_proof import _centre_inputs  # noqa: PLC0415 - the proof's own centre of the inputs

    pr, lm = dp.at_spec, dp.lm
    if not pr.proven or lm.kind == "expression" or not np.asarray(pr.slow).size:
        return None
    fr = _frame(pr)
    if not fr.free.size:
        return None
    sel = np.asarray(pr.slow, dtype=int)
    inp = lm.inputs
    adv = [i for i, nm in enumerate(inp.names) if nm.split("[")[0] in ADVERSARY_INPUTS and inp.hi[i] > inp.lo[i]]
    step, grad = _step(dp, fr, adv, _centre_inputs(lm))
    proven = dp.horizon_s if math.isfinite(dp.horizon_s) else 0.0
    runs = [(policy, int(j), side) for policy in POLICIES for j in fr.free for side in (1.0, -1.0)]
    limit = min(math.ceil(1.1 * max(float(horizon_s), proven) / pr.T), max_samples // len(runs))
    s_lo, s_hi = (np.asarray(v, float)[sel] for v in dp.theta_start)
    rows, flags, fixed, starts, ths = [], [], [], [], []
    for policy, j, side in runs:
        row = side * fr.W[fr.m_e + j]  # the slow coordinate j (a place among ``sel``), each way
        th = fr.th0.copy()
        th[j] = s_hi[j] if side > 0 else s_lo[j]  # the start range's edge the run drives away from
        rows.append(row)
        flags.append(1.0 if policy == "greedy" else 0.0)
        fixed.append((np.asarray(grad(fr.c, row)).ravel() > 0.0).astype(float))
        starts.append(fr.c + np.asarray(pr.V_th) @ (th - fr.th0))
        ths.append(th)
    n = fr.c.size
    args = (np.array(rows).T, np.array(flags)[None, :], np.array(fixed).T)
    names = tuple(inp.names[i] for i in adv)
    with tempfile.TemporaryDirectory(prefix="adaptive-of-witness-") as jit_dir:
        found = _roll(_rolls(step, len(runs), n, len(adv), False, jit_dir), np.array(starts).T, args, limit)
        if found is None:
            return HorizonWitness("", "", math.inf, 0, "", "", 0.0, 0.0, False, limit, len(runs), names)
        k, r = found
        policy, j, side = runs[r]
        one = tuple(a[:, r : r + 1] for a in args)
        final, corners = _record(_rolls(step, 1, n, len(adv), True, jit_dir), starts[r], one, k)
    th_all = fr.slow(final)
    t = th_all[fr.free]
    X = ca.SX.sym("X", n)
    # the batch and the single run are the same arithmetic: a difference is a bug here
    if float(ca.Function("outside", [X], [_outside(dp, fr, X)])(final)) <= 0.0:
        raise RuntimeError(f"horizon witness: the run alone is inside at sample {k}, where the batch left")
    f = int(np.argmax(np.maximum(fr.lo - t, t - fr.hi)))
    q = int(fr.free[f])
    bound = fr.hi[f] if t[f] > fr.th_c[q] else fr.lo[f]
    left = bool(np.all((t >= fr.lo) & (t <= fr.hi)))
    return HorizonWitness(lm.est_names[int(sel[q])], "upper" if t[f] > fr.th_c[q] else "lower", k * pr.T, k,
                          policy, f"{lm.est_names[int(sel[j])]} {'up' if side > 0 else 'down'}",
                          float((th_all[q] - ths[r][q]) / k), float(abs(bound - ths[r][q])), left, limit, len(runs),
                          names, starts[r],
                          one[2].T.astype(bool) if policy == "constant" else corners)  # fmt: skip


def _roll(roll: ca.Function, X0: np.ndarray, args: tuple, limit: int) -> tuple[int, int] | None:
    """Roll the runs (columns of ``X0``) out at most ``limit`` samples: (samples, run) at the first sample at which a
    run's state is outside (:func:`_outside`; the first run at it), None when none is."""
    R = X0.shape[1]
    x, done = X0, 0
    while done < limit:
        last, bad = (np.asarray(a) for a in roll(x, *args)[:2])
        m = min(CHUNK, limit - done)
        bad = bad.reshape(CHUNK, R)[:m] > 0.0  # columns: the run fastest
        if bad.any():
            i, r = (int(v) for v in np.argwhere(bad)[0])
            return done + i + 1, r
        done += m
        x = last
    return None


def _record(roll: ca.Function, x0: np.ndarray, args: tuple, k: int) -> tuple[np.ndarray, np.ndarray]:
    """One run's state after ``k`` samples and its corners (a row a sample)."""
    x, done, Ps = x0[:, None], 0, []
    while done < k:
        last, _, X, P = (np.asarray(a) for a in roll(x, *args))
        m = min(CHUNK, k - done)
        Ps.append(P[:, :m].T.astype(bool))
        done += m
        x, final = last, X[:, m - 1]
    return final, np.vstack(Ps)
