"""Force allocation: the sagittal wrench a template asks for -> toe forces the legs can give.

This is the only module in pedictl that talks to a QP solver (piqp, optionally through
qpsolvers); every quirk of those packages is handled here.

Conventions (DESIGN.md): sagittal plane, x forward, z up, pitch phi positive nose-up.

Decision variables ``f = (f_fx, f_fz, f_rx, f_rz)`` [N]: the ground-reaction force ON THE ROBOT
at the front and at the rear virtual toe, world frame. A virtual leg is a pair of physical legs
(left + right) that share its force equally, so each physical leg carries ``f_leg / 2``.

The QP (4 variables, 12 two-sided rows, fixed shape for every tick)::

    minimise   (A f - w*)^T W (A f - w*) + lam |f|^2
    subject to  0   <= f_x + mu f_z          (friction, per leg in contact; rows 0..3)
                      f_x - mu f_z <= 0
                tau_lo <= (Jt_leg / 2) f_leg <= tau_hi   (2 motors x 4 physical legs; rows 4..11)
                f_z >= f_min                 (legs in contact, variable bounds)
                f_leg = 0                    (legs in the air, x_l = x_u = 0)

with ``A f = (f_fx + f_rx, f_fz + f_rz, sum(px f_z - pz f_x))`` the wrench about the COM
(F_x, F_z, nose-up M) and toe positions p = (px, pz) relative to the COM. The shape never
changes, so one ``piqp.DenseSolver`` is set up once per trial and only ``update``d afterwards;
rows that do not apply this tick are switched off through their bounds (friction's open side
is +-inf; a leg in the air has its force fixed at 0 and its rows given the non-binding bounds
[-1, +inf], because piqp prints a warning for rows infinite on both sides).

The regularisation ``lam`` (small, relative to the force weights) makes the optimum unique: it
alone fixes the internal front/rear F_x split that the wrench leaves free, so the solver
tolerances must stay tight (loose settings moved forces 2-7 N along that direction in the
prototype), and the QP handed to piqp is centred on the unconstrained optimum (see ``_fill``).

Per tick: flight -> f = 0, no solver. Otherwise the regularised least squares is solved in
closed form; if it meets every constraint it IS the QP optimum (status "unconstrained", no
solver call). Otherwise piqp solves the QP. Solver trouble never raises and never yields NaN:
a feasible-as-possible fallback is returned with the status flagged.

Row order of G (fixed): 0,1 front friction; 2,3 rear friction; 4..11 motor rows
FL(m0, m1), FR(m0, m1), RL(m0, m1), RR(m0, m1).

Hot-path notes: this runs at 1 kHz with a p50 budget of ~40 us, so per-tick arithmetic is done
on Python floats (small numpy arrays cost ~1 us per operation) and the solver's arrays are
views into one preallocated buffer written with one struct.pack_into.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import struct
import time
from typing import Any, Sequence

import numpy as np
import piqp

__all__ = [
    "LEGS",
    "AllocationProblem",
    "AllocatorSettings",
    "AllocationStatus",
    "AllocationResult",
    "AllocationFailed",
    "QPMatrices",
    "Allocator",
    "build_qp",
    "wrench_matrix",
    "constraint_violation",
    "unconstrained_solution",
    "random_problem",
]

#: Physical legs in the order of ``jt``, ``tau_lo``, ``tau_hi`` (front pair, then rear pair).
LEGS: tuple[str, str, str, str] = ("FL", "FR", "RL", "RR")

_INF = math.inf
N_VARS = 4
N_ROWS = 12


class AllocationStatus(str, enum.Enum):
    """How an allocation tick ended.

    OPTIMAL: piqp solved the QP and the wrench was met within ``clip_tol``.
    UNCONSTRAINED: the closed-form regularised least squares met every constraint (fast path,
        no solver call); it is then exactly the QP optimum.
    CLIPPED: piqp solved the QP but active constraints cost more than ``clip_tol`` of weighted
        wrench error (e.g. more F_x than the friction cone allows). Worth logging.
    FLIGHT: no leg in contact; f = 0 without a solver call.
    MAX_ITER: piqp stopped at ``max_iter``; f is its iterate made feasible (see fallback).
    INFEASIBLE: piqp proved the constraints infeasible; f is the fallback.
    FAILED: piqp failed numerically, returned non-finite values, or raised; f is the fallback.
    """

    OPTIMAL = "optimal"
    UNCONSTRAINED = "unconstrained"
    CLIPPED = "clipped"
    FLIGHT = "flight"
    MAX_ITER = "max_iter"
    INFEASIBLE = "infeasible"
    FAILED = "failed"


_GOOD = frozenset(
    {
        AllocationStatus.OPTIMAL,
        AllocationStatus.UNCONSTRAINED,
        AllocationStatus.CLIPPED,
        AllocationStatus.FLIGHT,
    }
)


@dataclasses.dataclass(slots=True)
class AllocationProblem:
    """One tick's allocation request.

    wrench: (F_x, F_z, M) desired body wrench [N, N, N*m]; M nose-up about the COM.
    p_front, p_rear: (px, pz) virtual toe position relative to the COM, world frame [m].
    contact: (front, rear) contact flags.
    jt: (4, 2, 2) per physical leg (order ``LEGS``): tau = jt[k] @ (f_leg / 2) gives the leg's
        two motor torques [N*m] from the force on the robot at that toe [N]. The caller's
        matrix already contains the -J^T and the motor direction signs.
    tau_lo, tau_hi: (4, 2) available motor torque bounds [N*m] (velocity dependent); finite,
        and normally tau_lo <= 0 <= tau_hi (false only beyond the motors' no-load speed).
    mu: friction bound, one value or (front, rear). mu = 0 pins that leg's f_x to 0.
    f_min: minimum normal force of a leg in contact [N] (keeps the toe pinned), one value or
        (front, rear): a pre-grasp squeeze loads the front toes harder than the rear.
    weights: (w_Fx, w_Fz, w_M) > 0 on the squared wrench errors (F in N, M in N*m).
        The default weights M like a force at ~0.3 m lever (1/0.3^2 ~ 10): pitch is kept over
        F_x/F_z when the constraints force a choice.
    regularisation: lam / mean(w_Fx, w_Fz) for the lam |f|^2 term [-]; small (1e-4..1e-3).
    """

    wrench: Sequence[float] | np.ndarray
    p_front: Sequence[float] | np.ndarray
    p_rear: Sequence[float] | np.ndarray
    contact: tuple[bool, bool]
    jt: Sequence[Any] | np.ndarray
    tau_lo: Sequence[Any] | np.ndarray
    tau_hi: Sequence[Any] | np.ndarray
    mu: float | tuple[float, float] = 0.5
    f_min: float | tuple[float, float] = 2.0
    weights: tuple[float, float, float] = (1.0, 1.0, 10.0)
    regularisation: float = 1e-3


@dataclasses.dataclass
class AllocatorSettings:
    """Solver choice and tolerances.

    backend: "dense" (one piqp.DenseSolver, set up once, updated every tick; the fast one) or
        "qpsolvers" (qpsolvers.solve_problem(solver="piqp"), which sets up every call).
    eps_abs, eps_rel, max_iter: piqp's own defaults. Do not loosen them: the internal F_x split
        is held only by the regularisation and moves by newtons under loose tolerances.
    fast_path: try the closed-form unconstrained least squares first.
    clip_tol: weighted wrench error [N-equivalent, sqrt of the cost units] beyond what the
        unconstrained least squares achieves, above which a solved QP counts as CLIPPED.
    feas_tol: constraint violation [N or N*m] tolerated in a solver answer before it is
        treated as a failure and replaced by the fallback.
    """

    backend: str = "dense"
    eps_abs: float = 1e-8
    eps_rel: float = 1e-9
    max_iter: int = 250
    fast_path: bool = True
    clip_tol: float = 0.1
    feas_tol: float = 1e-6

    def __post_init__(self) -> None:
        if self.backend not in ("dense", "qpsolvers"):
            raise ValueError(f"backend must be 'dense' or 'qpsolvers', not {self.backend!r}")
        if self.max_iter < 1:
            raise ValueError("max_iter must be >= 1")


class AllocationResult:
    """Outcome of one allocation tick.

    f: (4,) (f_fx, f_fz, f_rx, f_rz) [N], always finite; ``forces``: the same as a tuple of
        Python floats (what the driver reads every tick).
    status: see ``AllocationStatus``.
    iterations: piqp iterations (0 on the fast path and in flight, -1 if unknown).
    solve_time_s: wall time of the whole ``Allocator.solve`` call [s].
    wrench_residual: (3,) A f - w* [N, N, N*m] (zeros if it cannot be computed: FAILED on a
        malformed or non-finite problem); ``residual``: the same as a tuple.
    clipped: the wrench was not met within ``clip_tol`` beyond the unconstrained optimum.

    The numpy arrays are made on first use: two small arrays cost ~1 us, every tick, and the
    control loop reads only the tuples.
    """

    __slots__ = ("forces", "status", "iterations", "solve_time_s", "residual", "clipped", "_f", "_r")

    def __init__(self, f: Sequence[float], status: AllocationStatus, iterations: int, solve_time_s: float,
                 wrench_residual: Sequence[float], clipped: bool) -> None:
        self.forces = tuple(f)
        self.status = status
        self.iterations = iterations
        self.solve_time_s = solve_time_s
        self.residual = tuple(wrench_residual)
        self.clipped = clipped
        self._f: np.ndarray | None = None
        self._r: np.ndarray | None = None

    @property
    def f(self) -> np.ndarray:
        if self._f is None:
            self._f = np.array(self.forces, dtype=float)
        return self._f

    @property
    def wrench_residual(self) -> np.ndarray:
        if self._r is None:
            self._r = np.array(self.residual, dtype=float)
        return self._r

    @property
    def ok(self) -> bool:
        """True when f is a solver-certified (or exact) optimum, not a fallback."""
        return self.status in _GOOD

    def __repr__(self) -> str:
        return (f"AllocationResult(f={self.forces}, status={self.status}, iterations={self.iterations}, "
                f"solve_time_s={self.solve_time_s}, wrench_residual={self.residual}, clipped={self.clipped})")


class AllocationFailed(RuntimeError):
    """For callers that want to raise outside the control loop; ``solve`` never raises it."""

    def __init__(self, problem: AllocationProblem, result: AllocationResult) -> None:
        super().__init__(
            f"force allocation {result.status.value} after {result.iterations} iterations; "
            f"fallback f = {np.round(result.f, 3).tolist()} N, "
            f"wrench residual = {np.round(result.wrench_residual, 3).tolist()}"
        )
        self.problem = problem
        self.result = result


@dataclasses.dataclass
class QPMatrices:
    """piqp form: minimise 1/2 f^T P f + c^T f s.t. h_l <= G f <= h_u, x_l <= f <= x_u.

    P = A^T W A + lam I and c = -A^T W w*: half the module docstring's cost less a constant,
    so the same minimiser. P (4, 4) and G (12, 4) are Fortran-ordered float64 as piqp's dense
    interface wants. Built with an offset o (``build_qp(problem, o)``) the variable is
    delta = f - o: c = P o - A^T W w*, row bounds less G o, variable bounds less o.
    """

    P: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h_l: np.ndarray
    h_u: np.ndarray
    x_l: np.ndarray
    x_u: np.ndarray


# --------------------------------------------------------------------------------------------
# Scalar unpacking and filling (shared by build_qp and the hot path, so they cannot diverge)


def _flat(x: Any) -> Sequence[float]:
    """Flatten a vector or nested list/tuple/array to Python floats (fast for the usual cases:
    an ndarray, or a list/tuple of numbers or of lists of numbers).

    A flat list or tuple of Python floats (what the driver passes every tick) is returned as
    it is, not copied: the allocation only reads it."""
    t = type(x)
    if (t is list or t is tuple) and x and type(x[0]) is float:
        return x
    if isinstance(x, np.ndarray):
        return x.ravel().tolist()
    try:  # elements used as they are: ints and numpy scalars compute like floats
        if isinstance(x[0], (list, tuple)):
            if isinstance(x[0][0], (list, tuple)):
                return [v for a in x for b in a for v in b]
            return [v for a in x for v in a]
        return list(x)
    except TypeError:  # ragged or exotic: let numpy decide
        return np.asarray(x, dtype=float).ravel().tolist()


#: The last converted (mu, its floats, f_min, its floats, weights, regularisation, their
#: floats) of :class:`_Scalars`, keyed by identity: the cache holds the object, so its id is
#: never reused while cached. Only immutable values are cached (:func:`_frozen`: a list or an
#: array could change under the same identity).
_CONST_CACHE: list[Any] = [object(), None, object(), None, object(), object(), None]
_NUMBER = (float, int)


def _frozen(x: Any) -> bool:
    """A float or int, or a tuple of them: a value that cannot change under its identity."""
    t = type(x)
    return t in _NUMBER or (t is tuple and all(type(v) in _NUMBER for v in x))


def _front_rear(x: Any) -> tuple[float, float]:
    """A per-pair value given as one number (both pairs) or as (front, rear), as two floats."""
    if isinstance(x, (int, float)):
        v = float(x)
        return v, v
    return float(x[0]), float(x[1])


class _Scalars:
    """The problem as plain Python floats (one conversion per tick).

    J: 16 floats, leg k's motor-m row (coefficients on (f_x, f_z) of its virtual leg) at
       J[4k + 2m], J[4k + 2m + 1], already halved (each physical leg carries f_leg / 2).
       Virtual leg v's four motor rows r = 0..3 are therefore at J[8v + 2r], J[8v + 2r + 1].
    lo, hi: 8 floats, motor-row bounds at index 2k + m = 4v + r [N*m].
    """

    __slots__ = (
        "Fx", "Fz", "M", "pxf", "pzf", "pxr", "pzr", "cf", "cr", "muf", "mur", "fminf", "fminr",
        "wx", "wz", "wm", "lam", "J", "lo", "hi",
    )

    def __init__(self, p: AllocationProblem, check: bool = True) -> None:
        # _flat's first case (a flat tuple or list of floats, the driver's every tick) tested
        # here, without the call.
        x = p.wrench
        self.Fx, self.Fz, self.M = x if (type(x) is tuple or type(x) is list) and type(x[0]) is float else _flat(x)
        x = p.p_front
        self.pxf, self.pzf = x if (type(x) is tuple or type(x) is list) and type(x[0]) is float else _flat(x)
        x = p.p_rear
        self.pxr, self.pzr = x if (type(x) is tuple or type(x) is list) and type(x[0]) is float else _flat(x)
        self.cf = bool(p.contact[0])
        self.cr = bool(p.contact[1])
        # mu, f_min, the weights and the regularisation are the same objects tick after tick
        # (a mode's constants): converted once and reused while they are (identity, so a
        # reused value is exactly what the conversion gave).
        cache = _CONST_CACHE
        mu, fm, w, reg = p.mu, p.f_min, p.weights, p.regularisation
        if mu is cache[0]:
            self.muf, self.mur = cache[1]
        else:
            self.muf, self.mur = _front_rear(mu)
            if _frozen(mu):
                cache[0], cache[1] = mu, (self.muf, self.mur)
        if fm is cache[2]:
            self.fminf, self.fminr = cache[3]
        elif type(fm) is tuple and len(fm) == 2 and type(fm[0]) is float and type(fm[1]) is float:
            self.fminf, self.fminr = fm  # a fresh (front, rear) of floats each tick (a ramp)
        else:
            self.fminf, self.fminr = _front_rear(fm)
            if _frozen(fm):
                cache[2], cache[3] = fm, (self.fminf, self.fminr)
        if w is cache[4] and reg is cache[5]:
            self.wx, self.wz, self.wm, self.lam = cache[6]
        else:
            self.wx, self.wz, self.wm = float(w[0]), float(w[1]), float(w[2])
            self.lam = float(reg) * 0.5 * (self.wx + self.wz)
            if _frozen(w) and _frozen(reg):
                cache[4], cache[5], cache[6] = w, reg, (self.wx, self.wz, self.wm, self.lam)
        x = p.jt
        self.J = [0.5 * v for v in (x if type(x) is list and type(x[0]) is float else _flat(x))]
        x = p.tau_lo
        self.lo = x if type(x) is list and type(x[0]) is float else _flat(x)
        x = p.tau_hi
        self.hi = x if type(x) is list and type(x[0]) is float else _flat(x)
        if len(self.J) != 16 or len(self.lo) != 8 or len(self.hi) != 8:
            raise ValueError("jt must be (4, 2, 2), tau_lo and tau_hi (4, 2)")
        # One sum catches any NaN/inf (they propagate), ~0.3 us instead of 40 isfinite calls.
        if check and not math.isfinite(
            self.Fx + self.Fz + self.M + self.pxf + self.pzf + self.pxr + self.pzr
            + self.wx + self.wz + self.wm + self.lam + self.constraint_sum()
        ):
            raise ValueError("non-finite allocation problem")

    def constraint_sum(self) -> float:
        """Finite iff every number the constraints use is finite."""
        return self.muf + self.mur + self.fminf + self.fminr + sum(self.J) + sum(self.lo) + sum(self.hi)


# Rows of a leg in the air. Its variables are fixed at 0 (x_l = x_u = 0), so G f = 0 on those
# rows and any bounds around 0 are non-binding. They are NOT set to (-inf, +inf): piqp 0.7
# printf()s a warning to stdout on every setup/update that has a row infinite on both sides.
# Huge finite margins (1e9) are no cure: piqp then ran into max_iter on every such tick.
_AIR_LO = -1.0


class _QPBuffers:
    """The QP's arrays as views into one float64 buffer, so a tick writes them with a single
    struct.pack_into (~0.7 us) instead of seven numpy slice assignments (~6 us).

    P (4, 4) and G (12, 4) are Fortran-ordered views, as piqp's dense interface wants.
    """

    __slots__ = ("buf", "mem", "P", "c", "G", "h_l", "h_u", "x_l", "x_u")

    def __init__(self) -> None:
        self.buf = np.zeros(_BUF_LEN)
        self.mem = memoryview(self.buf).cast("B")
        b = self.buf
        self.P = b[0:16].reshape((N_VARS, N_VARS), order="F")
        self.c = b[16:20]
        self.G = b[20:68].reshape((N_ROWS, N_VARS), order="F")
        self.h_l = b[68:80]
        self.h_u = b[80:92]
        self.x_l = b[92:96]
        self.x_u = b[96:100]
        assert self.P.flags.f_contiguous and self.G.flags.f_contiguous
        assert np.shares_memory(self.P, b) and np.shares_memory(self.G, b)


_BUF_LEN = 16 + 4 + 48 + 12 + 12 + 4 + 4
_PACK = struct.Struct(f"{_BUF_LEN}d")


def _pair_bounds(contact: bool, mu: float, f_min: float, ox: float, oz: float, J: Sequence[float],
                 lo: Sequence[float], hi: Sequence[float], m: int) -> tuple[tuple, tuple, tuple, tuple]:
    """One virtual leg's bounds in delta = f - (ox, oz): its six constraint rows' lower and upper
    bounds (two friction rows, its four motor rows from row ``m``: 0 front, 4 rear) and its
    (f_x, f_z) box. An air leg's force is fixed at 0 (o is 0 there too), so its rows read 0."""
    inf = _INF
    if not contact:
        x = (-ox, -oz)
        return (_AIR_LO,) * 6, (inf,) * 6, x, x
    a, b = ox + mu * oz, ox - mu * oz
    j = 2 * m
    g0, g1, g2, g3 = (J[j] * ox + J[j + 1] * oz, J[j + 2] * ox + J[j + 3] * oz,
                      J[j + 4] * ox + J[j + 5] * oz, J[j + 6] * ox + J[j + 7] * oz)
    rl = (-a, -inf, lo[m] - g0, lo[m + 1] - g1, lo[m + 2] - g2, lo[m + 3] - g3)
    ru = (inf, -b, hi[m] - g0, hi[m + 1] - g1, hi[m + 2] - g2, hi[m + 3] - g3)
    xl, xu = (-inf, f_min - oz), (inf, inf)
    if mu == 0.0:  # f_x pinned by its bounds: friction rows would be a degenerate equality
        rl, ru = (_AIR_LO, _AIR_LO) + rl[2:], (inf, inf) + ru[2:]
        xl, xu = (-ox, xl[1]), (-ox, xu[1])
    return rl, ru, xl, xu


def _fill(s: _Scalars, q: _QPBuffers, o: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
    """Write the QP of ``s`` into the buffers ``q``.

    With an offset ``o`` the QP is written in delta = f - o (f = o + delta): same P and G,
    c' = P o + c, bounds shifted by G o and o. The allocator centres it on the unconstrained
    optimum (c' ~ 0): piqp's duality-gap test is relative to the objective, and with the
    objective near 0 the weakly determined front/rear F_x split comes out ~100x more
    accurately (max 1.5e-3 N instead of 0.14 N vs a 1e-12 reference) at the same tolerances.
    """
    wx, wz, wm, lam = s.wx, s.wz, s.wm, s.lam
    pxf, pzf, pxr, pzr = s.pxf, s.pzf, s.pxr, s.pzr
    o0, o1, o2, o3 = o
    # P = A^T W A + lam I with A's columns (1,0,-pzf), (0,1,pxf), (1,0,-pzr), (0,1,pxr).
    p00 = wx + wm * pzf * pzf + lam
    p01 = -wm * pzf * pxf
    p02 = wx + wm * pzf * pzr
    p03 = -wm * pzf * pxr
    p11 = wz + wm * pxf * pxf + lam
    p12 = -wm * pxf * pzr
    p13 = wz + wm * pxf * pxr
    p22 = wx + wm * pzr * pzr + lam
    p23 = -wm * pzr * pxr
    p33 = wz + wm * pxr * pxr + lam
    # c = -A^T W w*  (+ P o)
    wFx, wFz, wM = wx * s.Fx, wz * s.Fz, wm * s.M
    J = s.J
    muf, mur = s.muf, s.mur
    lo, hi = s.lo, s.hi
    fl, fu, fxl, fxu = _pair_bounds(s.cf, muf, s.fminf, o0, o1, J, lo, hi, 0)
    rl, ru, rxl, rxu = _pair_bounds(s.cr, mur, s.fminr, o2, o3, J, lo, hi, 4)
    _PACK.pack_into(
        q.mem, 0,
        # P, column-major (symmetric)
        p00, p01, p02, p03, p01, p11, p12, p13, p02, p12, p22, p23, p03, p13, p23, p33,
        # c
        p00 * o0 + p01 * o1 + p02 * o2 + p03 * o3 - (wFx - pzf * wM),
        p01 * o0 + p11 * o1 + p12 * o2 + p13 * o3 - (wFz + pxf * wM),
        p02 * o0 + p12 * o1 + p22 * o2 + p23 * o3 - (wFx - pzr * wM),
        p03 * o0 + p13 * o1 + p23 * o2 + p33 * o3 - (wFz + pxr * wM),
        # G, column-major. Column f_fx: friction rows 0, 1; motor rows FL m0, FL m1, FR m0, FR m1
        1.0, 1.0, 0.0, 0.0, J[0], J[2], J[4], J[6], 0.0, 0.0, 0.0, 0.0,
        # column f_fz
        muf, -muf, 0.0, 0.0, J[1], J[3], J[5], J[7], 0.0, 0.0, 0.0, 0.0,
        # column f_rx: friction rows 2, 3; motor rows RL m0, RL m1, RR m0, RR m1
        0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, J[8], J[10], J[12], J[14],
        # column f_rz
        0.0, 0.0, mur, -mur, 0.0, 0.0, 0.0, 0.0, J[9], J[11], J[13], J[15],
        # h_l, h_u
        fl[0], fl[1], rl[0], rl[1], fl[2], fl[3], fl[4], fl[5], rl[2], rl[3], rl[4], rl[5],
        fu[0], fu[1], ru[0], ru[1], fu[2], fu[3], fu[4], fu[5], ru[2], ru[3], ru[4], ru[5],
        # x_l, x_u
        fxl[0], fxl[1], rxl[0], rxl[1], fxu[0], fxu[1], rxu[0], rxu[1],
    )


def _leg_rows(s: _Scalars, leg: int) -> list[tuple[float, float, float, float]]:
    """Constraint rows (gx, gz, lo, hi) on (f_x, f_z) of virtual leg 0 (front) or 1 (rear):
    two friction rows, f_z >= f_min, four motor rows."""
    mu = s.muf if leg == 0 else s.mur
    J, lo, hi = s.J, s.lo, s.hi
    rows = [(1.0, mu, 0.0, _INF), (1.0, -mu, -_INF, 0.0), (0.0, 1.0, s.fminf if leg == 0 else s.fminr, _INF)]
    for r in range(4):
        rows.append((J[8 * leg + 2 * r], J[8 * leg + 2 * r + 1], lo[4 * leg + r], hi[4 * leg + r]))
    return rows


def _leg_violation(s: _Scalars, leg: int, fx: float, fz: float) -> float:
    """Largest violation of one contact leg's rows [N or N*m]; may be <= 0; NaN if f is NaN.

    The four motor rows are written out (it runs on every stance tick's fast path); the rows
    are compared in the same order as :func:`_leg_rows` lists them."""
    if leg == 0:
        mu, v = s.muf, s.fminf - fz
    else:
        mu, v = s.mur, s.fminr - fz
    t = -fx - mu * fz
    if t > v:
        v = t
    t = fx - mu * fz
    if t > v:
        v = t
    J, lo, hi = s.J, s.lo, s.hi
    j, i = 8 * leg, 4 * leg
    t = J[j] * fx + J[j + 1] * fz
    if lo[i] - t > v:
        v = lo[i] - t
    if t - hi[i] > v:
        v = t - hi[i]
    t = J[j + 2] * fx + J[j + 3] * fz
    if lo[i + 1] - t > v:
        v = lo[i + 1] - t
    if t - hi[i + 1] > v:
        v = t - hi[i + 1]
    t = J[j + 4] * fx + J[j + 5] * fz
    if lo[i + 2] - t > v:
        v = lo[i + 2] - t
    if t - hi[i + 2] > v:
        v = t - hi[i + 2]
    t = J[j + 6] * fx + J[j + 7] * fz
    if lo[i + 3] - t > v:
        v = lo[i + 3] - t
    if t - hi[i + 3] > v:
        v = t - hi[i + 3]
    return v


def _max_violation(s: _Scalars, f0: float, f1: float, f2: float, f3: float) -> float:
    """Largest constraint violation of f [N or N*m] (0 if feasible); inf if anything is NaN."""
    v = _leg_violation(s, 0, f0, f1) if s.cf else abs(f0) + abs(f1)
    t = _leg_violation(s, 1, f2, f3) if s.cr else abs(f2) + abs(f3)
    if t > v:
        v = t
    if v != v:
        return _INF
    return v if v > 0.0 else 0.0


def _least_squares(s: _Scalars) -> tuple[float, float, float, float]:
    """Exact minimiser of |A f - w*|_W^2 + lam |f|^2 with air legs' f = 0 and the f_x of a
    contact leg with mu = 0 pinned to 0.

    Push-through identity: f = A^T y with (A A^T + lam W^-1) y = w*, a symmetric 3x3 system
    (A's fixed columns zeroed) whose (0,1) entry is 0; solved by cofactors in scalars.
    """
    zf = 1.0 if s.cf else 0.0
    zr = 1.0 if s.cr else 0.0
    xf = zf if s.muf > 0.0 else 0.0
    xr = zr if s.mur > 0.0 else 0.0
    pxf, pzf, pxr, pzr = s.pxf, s.pzf, s.pxr, s.pzr
    a = xf + xr + s.lam / s.wx
    b = zf + zr + s.lam / s.wz
    d = -(xf * pzf + xr * pzr)
    e = zf * pxf + zr * pxr
    c = xf * pzf * pzf + zf * pxf * pxf + xr * pzr * pzr + zr * pxr * pxr + s.lam / s.wm
    C00 = b * c - e * e
    C01 = e * d
    C02 = -b * d
    C11 = a * c - d * d
    C12 = -a * e
    C22 = a * b
    det = a * C00 + d * C02
    Fx, Fz, M = s.Fx, s.Fz, s.M
    y0 = (C00 * Fx + C01 * Fz + C02 * M) / det
    y1 = (C01 * Fx + C11 * Fz + C12 * M) / det
    y2 = (C02 * Fx + C12 * Fz + C22 * M) / det
    return (xf * (y0 - pzf * y2), zf * (y1 + pxf * y2), xr * (y0 - pzr * y2), zr * (y1 + pxr * y2))


def _residual(s: _Scalars, f0: float, f1: float, f2: float, f3: float) -> tuple[float, float, float]:
    return (
        f0 + f2 - s.Fx,
        f1 + f3 - s.Fz,
        s.pxf * f1 - s.pzf * f0 + s.pxr * f3 - s.pzr * f2 - s.M,
    )


def _wnorm(s: _Scalars, r: tuple[float, float, float]) -> float:
    return math.sqrt(s.wx * r[0] * r[0] + s.wz * r[1] * r[1] + s.wm * r[2] * r[2])


def _axis_point(s: _Scalars, leg: int) -> tuple[float, float]:
    """The point (0, z) with z as close to f_min as friction and torque rows allow; (0, 0)
    when no z >= 0 meets the torque rows. Satisfies friction; satisfies torques unless (0, 0)
    itself violates them (motor bounds not containing 0, i.e. beyond no-load speed)."""
    zlo, zhi = 0.0, _INF
    for gx, gz, lo, hi in _leg_rows(s, leg)[3:]:
        if gz > 0.0:
            zlo, zhi = max(zlo, lo / gz), min(zhi, hi / gz)
        elif gz < 0.0:
            zlo, zhi = max(zlo, hi / gz), min(zhi, lo / gz)
        elif not lo <= 0.0 <= hi:
            return (0.0, 0.0)
    if not zlo <= zhi:
        return (0.0, 0.0)
    return (0.0, min(max(s.fminf if leg == 0 else s.fminr, zlo), zhi))


def _fallback_leg(s: _Scalars, leg: int, cx: float, cz: float) -> tuple[float, float]:
    """Feasible-as-possible force for one contact leg near the candidate (cx, cz).

    Constraints decouple per leg. Start at the axis point (0, ~f_min); if it is feasible, move
    from it toward the candidate as far as every row allows (all rows are linear, so the
    feasible part of the segment is [0, t_max]). If even the axis point is infeasible the
    constraints cannot all hold; return it (friction and torques kept, f_z as high as the
    motors allow up to f_min).
    """
    ax, az = _axis_point(s, leg)
    rows = _leg_rows(s, leg)
    for gx, gz, lo, hi in rows:
        g = gx * ax + gz * az
        if g < lo - 1e-12 or g > hi + 1e-12:
            return ax, az
    if not (math.isfinite(cx) and math.isfinite(cz)):
        return ax, az
    t = 1.0
    for gx, gz, lo, hi in rows:
        v0 = gx * ax + gz * az
        v1 = gx * cx + gz * cz
        dv = v1 - v0
        if v1 > hi and dv > 0.0:
            t = min(t, (hi - v0) / dv)
        elif v1 < lo and dv < 0.0:
            t = min(t, (lo - v0) / dv)
    t = max(t, 0.0)
    return ax + t * (cx - ax), az + t * (cz - az)


def _fallback(s: _Scalars, cand: Sequence[float]) -> tuple[float, float, float, float]:
    f0 = f1 = f2 = f3 = 0.0
    if s.cf:
        f0, f1 = _fallback_leg(s, 0, cand[0], cand[1])
    if s.cr:
        f2, f3 = _fallback_leg(s, 1, cand[2], cand[3])
    return f0, f1, f2, f3


# --------------------------------------------------------------------------------------------
# Pure, testable pieces


def wrench_matrix(p_front: Sequence[float], p_rear: Sequence[float]) -> np.ndarray:
    """A (3, 4) with A @ f = (F_x, F_z, M) about the COM; M = sum(px f_z - pz f_x)."""
    pxf, pzf = _flat(p_front)
    pxr, pzr = _flat(p_rear)
    return np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], [-pzf, pxf, -pzr, pxr]])


def build_qp(problem: AllocationProblem,
             offset: Sequence[float] | np.ndarray | None = None) -> QPMatrices:
    """The allocation QP in piqp's form (pure function; the solver's arrays are filled by the
    same code every tick).

    offset: write the QP in delta = f - offset instead of f (the allocator passes the
    unconstrained optimum, see ``_fill``); None gives the plain QP in f.
    """
    q = _QPBuffers()
    _fill(_Scalars(problem), q, (0.0, 0.0, 0.0, 0.0) if offset is None else _flat(offset))
    # copies, so that the fields do not alias one buffer
    return QPMatrices(q.P.copy(order="F"), q.c.copy(), q.G.copy(order="F"), q.h_l.copy(),
                      q.h_u.copy(), q.x_l.copy(), q.x_u.copy())


def constraint_violation(problem: AllocationProblem, f: Sequence[float] | np.ndarray) -> float:
    """Largest violation of the QP's constraints by f [N or N*m], computed from build_qp
    (independent of the hot path's scalar checks)."""
    m = build_qp(problem)
    f = np.asarray(f, dtype=float)
    g = m.G @ f
    with np.errstate(invalid="ignore"):
        parts = [m.h_l - g, g - m.h_u, m.x_l - f, f - m.x_u, np.zeros(1)]
    v = np.concatenate(parts)
    return float(np.nanmax(v)) if np.all(np.isfinite(f)) else math.inf


def unconstrained_solution(problem: AllocationProblem) -> np.ndarray:
    """Closed-form regularised least squares (air legs' f = 0), ignoring inequalities."""
    return np.array(_least_squares(_Scalars(problem)))


# --------------------------------------------------------------------------------------------
# The solver wrapper


class Allocator:
    """Solves one AllocationProblem per control tick; never raises, never returns NaN.

    Create one per trial (or call ``reset``): the piqp solver is set up on the first tick that
    needs it and only updated afterwards; the last feasible answer seeds the fallback.
    """

    def __init__(self, settings: AllocatorSettings | None = None) -> None:
        self.settings = settings or AllocatorSettings()
        self._solver: Any = None
        self._q = _QPBuffers()
        self._last_f: tuple[float, float, float, float] | None = None

    def reset(self) -> None:
        """Forget the solver and the previous answer (start of a new trial)."""
        self._solver = None
        self._last_f = None

    # -- public -------------------------------------------------------------------------------

    def solve(self, problem: AllocationProblem) -> AllocationResult:
        """Allocate the forces for one tick. See the module docstring for the QP."""
        t0 = time.perf_counter()
        try:
            return self._solve(problem, t0)
        except Exception:  # never raise in the loop: bad input or a solver exception
            return self._last_resort(problem, t0)

    # -- internals ----------------------------------------------------------------------------

    def _result(self, s: _Scalars, f: tuple[float, float, float, float],
                status: AllocationStatus, iters: int, t0: float, r_ls_norm: float) -> AllocationResult:
        r = _residual(s, *f)
        clipped = _wnorm(s, r) > r_ls_norm + self.settings.clip_tol
        if status is AllocationStatus.OPTIMAL and clipped:
            status = AllocationStatus.CLIPPED
        if status in _GOOD:
            self._last_f = f
        return AllocationResult(f, status, iters, time.perf_counter() - t0, r, clipped)

    def _solve(self, problem: AllocationProblem, t0: float) -> AllocationResult:
        s = _Scalars(problem)
        if not (s.cf or s.cr):
            z = (0.0, 0.0, 0.0, 0.0)
            return AllocationResult(z, AllocationStatus.FLIGHT, 0, time.perf_counter() - t0, _residual(s, *z), False)
        ls = _least_squares(s)
        if self.settings.fast_path and _max_violation(s, *ls) <= 1e-9:
            # Feasible unconstrained minimiser of the same strictly convex cost = QP optimum.
            self._last_f = ls
            return AllocationResult(ls, AllocationStatus.UNCONSTRAINED, 0, time.perf_counter() - t0,
                                    _residual(s, *ls), False)
        r_ls = _wnorm(s, _residual(s, *ls))
        if r_ls != r_ls:  # NaN input (wrench, positions or weights)
            r_ls = 0.0

        # The QP is written in delta = f - ls (see _fill for why).
        _fill(s, self._q, ls)
        if self.settings.backend == "dense":
            dx, status, iters = self._solve_dense()
        else:
            dx, status, iters = self._solve_qpsolvers()
        x = None
        if dx is not None:  # fixed variables exactly 0 (piqp's iterate only approaches x_l = x_u)
            x = [ls[0] + dx[0], ls[1] + dx[1], ls[2] + dx[2], ls[3] + dx[3]]
            if not s.cf or s.muf == 0.0:
                x[0] = 0.0
            if not s.cf:
                x[1] = 0.0
            if not s.cr or s.mur == 0.0:
                x[2] = 0.0
            if not s.cr:
                x[3] = 0.0

        ok = x is not None and all(math.isfinite(v) for v in x)
        if not ok:
            status = AllocationStatus.FAILED
        if ok and status is AllocationStatus.OPTIMAL:
            if _max_violation(s, *x) <= self.settings.feas_tol:
                return self._result(s, tuple(x), status, iters, t0, r_ls)
            status = AllocationStatus.FAILED  # "solved" but not feasible: don't trust it
        # Fallback: the solver's iterate if finite, else last tick's answer, else least squares.
        if ok:
            cand = x
        elif self._last_f is not None:
            cand = self._last_f
        else:
            cand = ls
        f = _fallback(s, cand)
        return self._result(s, f, status, iters, t0, r_ls)

    def _solve_dense(self) -> tuple[list[float] | None, AllocationStatus, int]:
        st, q = self.settings, self._q
        if self._solver is None:
            solver = piqp.DenseSolver()
            solver.settings.eps_abs = st.eps_abs
            solver.settings.eps_rel = st.eps_rel
            solver.settings.max_iter = st.max_iter
            solver.setup(q.P, q.c, None, None, q.G, q.h_l, q.h_u, q.x_l, q.x_u)
            self._solver = solver
        else:
            self._solver.update(P=q.P, c=q.c, G=q.G, h_l=q.h_l, h_u=q.h_u, x_l=q.x_l, x_u=q.x_u)
        code = self._solver.solve()
        res = self._solver.result
        # result.x is a view into the solver's memory: copy it (tolist) before the next solve.
        return res.x.tolist(), _STATUS.get(code, AllocationStatus.FAILED), res.info.iter

    def _solve_qpsolvers(self) -> tuple[list[float] | None, AllocationStatus, int]:
        import qpsolvers  # lazily: it imports scipy (slow) and is only the slower alternative

        st, q = self.settings, self._q
        # qpsolvers only knows one-sided G f <= h: stack the finite sides (up to 20 rows).
        up = np.isfinite(q.h_u)
        dn = np.isfinite(q.h_l)
        G = np.vstack([q.G[up], -q.G[dn]])
        h = np.concatenate([q.h_u[up], -q.h_l[dn]])
        prob = qpsolvers.Problem(q.P.copy(), q.c.copy(), G, h, None, None, q.x_l.copy(),
                                 q.x_u.copy())
        sol = qpsolvers.solve_problem(prob, solver="piqp", backend="dense", eps_abs=st.eps_abs,
                                      eps_rel=st.eps_rel, max_iter=st.max_iter)
        info = sol.extras.get("info")
        iters = int(info.iter) if info is not None else -1
        status = _STATUS.get(info.status, AllocationStatus.FAILED) if info is not None \
            else AllocationStatus.FAILED
        x = None if sol.x is None else np.asarray(sol.x, dtype=float).tolist()
        return x, status, iters

    def _last_resort(self, problem: AllocationProblem, t0: float) -> AllocationResult:
        """Something raised: a malformed or non-finite problem, or a solver exception.

        If the constraint data can be read and are finite, return the fallback around the last
        answer; else hold the last answer (legs now in the air set to 0), else zeros. The
        residual is reported as zeros when it cannot be computed (the status says FAILED).
        """
        f: Sequence[float] = (0.0, 0.0, 0.0, 0.0)
        r: Sequence[float] = (0.0, 0.0, 0.0)
        try:
            s = _Scalars(problem, check=False)
            last = self._last_f
            if math.isfinite(s.constraint_sum()):
                f = _fallback(s, last if last is not None else (0.0, s.fminf, 0.0, s.fminr))
            elif last is not None:
                f = (last[0] * s.cf, last[1] * s.cf, last[2] * s.cr, last[3] * s.cr)
            if not all(math.isfinite(v) for v in f):
                f = (0.0, 0.0, 0.0, 0.0)
            r = _residual(s, *f)
            if not all(math.isfinite(v) for v in r):
                r = (0.0, 0.0, 0.0)
        except Exception:
            pass
        return AllocationResult([float(v) for v in f], AllocationStatus.FAILED, -1, time.perf_counter() - t0,
                                [float(v) for v in r], True)


# piqp's Status -> ours; anything else (PIQP_NUMERICS, PIQP_UNSOLVED, PIQP_INVALID_SETTINGS)
# is FAILED.
_STATUS = {
    piqp.PIQP_SOLVED: AllocationStatus.OPTIMAL,
    piqp.PIQP_MAX_ITER_REACHED: AllocationStatus.MAX_ITER,
    piqp.PIQP_PRIMAL_INFEASIBLE: AllocationStatus.INFEASIBLE,
    piqp.PIQP_DUAL_INFEASIBLE: AllocationStatus.INFEASIBLE,
}


# --------------------------------------------------------------------------------------------
# Realistic random problems (tests and benchmarks; not used by the controllers)


def random_problem(rng: np.random.Generator, *, contact: tuple[bool, bool] | None = None,
                   mu: float = 0.5, f_min: float = 2.0) -> AllocationProblem:
    """A plausible Minitaur stance tick: 6 kg body, hips at +-0.2 m, five-bar legs
    (l1 = 0.1 m, l2 = 0.2 m, mean motor angle 1.6..2.6 rad -> r ~ 0.17..0.29 m), leg angles
    +-0.4 rad, pitch +-0.25 rad, wrenches up to a DSG take-off (F_z ~ 6 * (9.81 + 15) N), and
    velocity-dependent torque bounds inside +-3.5 N*m. Jt = -J^T * motor direction signs.
    """
    if contact is None:
        contact = ((True, True), (True, True), (True, False), (False, True))[rng.integers(4)]
    phi = rng.uniform(-0.25, 0.25)
    d, l1, l2 = 0.2, 0.1, 0.2
    toes, jts = [], []
    for side in (1.0, -1.0):  # front, rear
        qm = rng.uniform(1.6, 2.6)
        theta = rng.uniform(-0.4, 0.4)  # absolute leg angle, toe ahead of hip for > 0
        root = math.sqrt(l2 * l2 - (l1 * math.sin(qm)) ** 2)
        r = -l1 * math.cos(qm) + root
        dr = l1 * math.sin(qm) + l1 * l1 * math.sin(qm) * math.cos(qm) / root
        toes.append((side * d * math.cos(phi) + r * math.sin(theta),
                     side * d * math.sin(phi) - r * math.cos(theta)))
        ur = (math.sin(theta), -math.cos(theta))  # d toe / d r
        ut = (r * math.cos(theta), r * math.sin(theta))  # d toe / d theta
        for _ in range(2):  # left, right
            # toe = f(qm, theta), qm = (a1 + a2)/2, theta = (a1 - a2)/2
            J = np.array([[0.5 * dr * ur[0] + 0.5 * ut[0], 0.5 * dr * ur[0] - 0.5 * ut[0]],
                          [0.5 * dr * ur[1] + 0.5 * ut[1], 0.5 * dr * ur[1] - 0.5 * ut[1]]])
            J *= 1.0 + rng.normal(0.0, 0.02, size=(2, 2))  # left/right not identical
            direction = rng.choice([-1.0, 1.0])
            jts.append(-direction * J.T)
    tau_hi = rng.uniform(0.8, 3.5, size=(4, 2))
    tau_lo = -rng.uniform(0.8, 3.5, size=(4, 2))
    m, g = 6.0, 9.81
    wrench = (rng.normal(0.0, 15.0), m * (g + rng.uniform(-5.0, 15.0)), rng.normal(0.0, 2.0))
    return AllocationProblem(wrench=np.array(wrench), p_front=np.array(toes[0]),
                             p_rear=np.array(toes[1]), contact=contact, jt=np.array(jts),
                             tau_lo=tau_lo, tau_hi=tau_hi, mu=mu, f_min=f_min)
