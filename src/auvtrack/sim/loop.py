"""The one explicit loop: the right-hand side of the whole simulated system.

``system_rhs(t, side, x, ctx, out)`` wires every signal of a run in one place:
reference ``eta_r`` (and its derivatives) -> controller (``tau_cmd_b``: the speed-gradient
law of paper Section 3 with its adaptive matrices U in the state, the same law with frozen
nominal matrices = computed torque, or the PID baseline with its integral state) or the
open-loop thrust schedule -> actuators (ideal: ``tau_t_b = tau_cmd_b``; or allocation
``f = B^+ tau_cmd_b`` with saturation, eq. (3), and the static thruster characteristic
eq. (4)/(39) with axial inflow) -> vehicle (paper eqs. (1)-(2)) with cable force ``tau_c_b``
and current ``vc_n`` (NED). :func:`control_signals` evaluates the same wiring for its
signals (the derivative is left unread); the engine calls it at the log times to record
every signal. The integrators call these
functions as compiled globals (numba caches them on disk; functions passed as arguments
would defeat the cache).

``ctx`` is a :class:`LoopContext` (a NamedTuple, built by :func:`make_context`), read by
name everywhere:

=================  ==========================================================================
field              content
=================  ==========================================================================
flags              int64: [attitude (0 Euler, 1 quaternion), controller, known current,
                   known cable, actuator mode, saturation mode, controller knows the inflow,
                   first chain state, controller states, sampled (the law is evaluated at
                   sample instants only and its command held: :mod:`auvtrack.sim.sampled`),
                   thrust-error tracking (1: the engines update the running maximum
                   ``chain.peak``), per-thruster command (1: a sampled controller holds
                   thrusts ``ctrl.f_cmd`` that replace the allocation; tau_cmd is then
                   their wrench B f_cmd), allocation (0 the (weighted) pseudo-inverse
                   with saturation, 1 the constrained allocation)]
vehicle            vehicle parameter schedule (PackedSchedule.arrays)
thrust             thrust wrench schedule (the open-loop wrench; with a sampled controller
                   the held command, its constant)
cable              cable wrench schedule
current_grid,      current knot times (n,) and values (n, 3)
current_values
p, tau_t, tau_c,   workspaces p (N_P), tau_t (6), tau_c (6), vc_n (3)
vc_n
limits             [cos of the pitch limit]
reference          reference segment table (breaks, coef, sinp) (guidance.reference)
gains              speed-gradient gains (K_p, K_v, Gamma (17, 6, 6), adapt (17,), sigma (17,))
                   and the robust modifications (e-modification nu (17,), projection radii
                   (17,), [dead zone, e-mod on, projection on] (3,), projection centre
                   U(0) (612,): :func:`auvtrack.control.speed_gradient.robust_context`)
ctrl               :class:`ControllerWork`: reference derivatives (4, 6), known current v_c
                   (6,), and the (t, side) at which p, tau_c, vc_n and the reference were
                   last evaluated (2,) (nan: not yet)
actuators          :class:`ActuatorArrays`: B (6, n), B^+ (n, 6), f_max (n,), positions and
                   directions (n, 3), K1, K2, n_max (n,)
pid_gains          PID gains (K_p, K_i, K_d (6, 6), z_max (6,), K_i^+ (6, 6), [T_t])
signals            see SIG_*: tau_cmd (6), tau_t (6), scale, eta~ (6), saturation deficit
                   tau_cmd - B f_sat (6), then per thruster blocks (n each): f (applied
                   thrust), n (shaft rate), v_a (inflow), and with full thrusters f_ideal,
                   n_ideal, G3 n_ideal, n_r, u_a, saturated
chain              :class:`ChainContext`: the full thruster chains
                   (:meth:`auvtrack.actuators.observer.ChainSetup.arrays`) and their workspace
                   y (N_Y, n) (empty for the other actuator modes), and the running
                   maximum of the thrust error |f - f_ideal| with its instant (PK_* rows)
gamma_diag         per group k: 1.0 where Gamma_k is diagonal (the speed-gradient fast path,
                   :func:`auvtrack.control.speed_gradient.gamma_diagonal`)
vec_ws, mat_ws     controller workspaces: vectors (N_VEC_WS, 6) and matrices (N_MAT_WS, 6, 6)
                   (:func:`auvtrack.control.speed_gradient.workspaces`; the PID uses their
                   first rows)
plant_ws           plant workspace (N_PLANT_WS, 6, 6)
                   (:func:`auvtrack.dynamics.model.plant_workspace`)
va_zero            zeros (n,): the inflow the ideal shaft rate of the full thrusters assumes
                   when the inflow is not known to the controller
faults             :class:`FaultTable`: the physical thruster faults, the gain k_i(t) and the
                   offset c_i(t) between the thrust each thruster produces and the thrust
                   it delivers, k f + c (:mod:`auvtrack.actuators.faults`; no instants: no
                   faults, k = 1, c = 0)
alloc              :class:`AllocationWork`: what the allocation knows of the faults (the
                   detected gains k_hat(t) and the layouts B diag(k_hat) with their right
                   inverses) and, for the constrained allocation, its bounds, arrays, warm
                   start, counters and the solver's address (``flags[F_ALLOC]``: 0
                   pseudo-inverse, 1 constrained)
=================  ==========================================================================

Cost. The right-hand side runs millions of times per run, and its arithmetic is a few
thousand flops, so what would otherwise dominate is avoided: no allocation (every workspace
is in ``ctx``), no BLAS calls on 6-vectors, and no reference-count updates.
:func:`system_rhs` borrows its arrays (:mod:`auvtrack.sim.borrow`): numba would otherwise
increment and decrement the count of every array variable (an atomic instruction each,
10-20 ns on the 2-core x86 box; about 190 of them per call before they were borrowed, 20 %
of a call). The kernels (the control law, the plant, the thruster chains) call only small
functions that are inlined, and use ``error_model="numpy"`` (a callee that may raise
ZeroDivisionError keeps a status branch after it, which has the same cost as a call);
:func:`_wiring` takes every array out of ``ctx`` at its top and evaluates the functions of
time (schedules, current, reference) first, and keeps them from the previous call when that
was at the same (t, side) (two of every four calls in the RK4-type steps; about 0.26 us a
call saved, bench_rhs.py's two rows; tests/sim/test_wiring.py). benchmarks/bench_rhs.py
prints the cost per call and of its parts.

State: x = [eta (6), v (6)] (Euler) or [p (3), q (4), v (6)] (quaternion); with the speed
gradient law (and computed torque) x = [eta (6), v (6), U_1..U_17 (17 x 36, row-major)];
with the PID x = [eta (6), v (6), z (6)]. With full thrusters the chain states
(:data:`auvtrack.actuators.observer.N_CHAIN` per thruster) follow, from ``flags[F_CHAIN]``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from auvtrack.actuators import observer as obs
from auvtrack.actuators.allocation import ATTAINED_RTOL, SAT_CLIP, SAT_NONE, SAT_SCALE, saturate
from auvtrack.actuators.constrained import STATUS_MAX_ITER
from auvtrack.actuators.thruster import axial_inflow, static_inverse, static_thrust
from auvtrack.control import speed_gradient as sg
from auvtrack.control.base import EXTERNAL, OPEN_LOOP, PID, SPEED_GRADIENT
from auvtrack.control.pid import pid_back_calculation_ws, pid_control_ws
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.environment import current_at
from auvtrack.dynamics.kinematics import rotation_nb
from auvtrack.dynamics.schedules import PackedSchedule, schedule_value
from auvtrack.guidance.reference import reference_eval
from auvtrack.sim.borrow import borrow
from auvtrack.sim.solver_abi import call_solver

__all__ = ["EXTERNAL", "OPEN_LOOP", "PID", "SAT_CLIP", "SAT_NONE", "SAT_SCALE", "SPEED_GRADIENT"]

EULER = 0
QUATERNION = 1

# The controller codes (auvtrack.control.base, where the laws' contract is): OPEN_LOOP,
# SPEED_GRADIENT, PID, and EXTERNAL, a sampled controller outside the compiled loop (plain
# Python): tau_cmd is the value of the thrust schedule, a constant that the engine's driver
# sets at each instant a command takes effect (zero-order hold); the loop is closed (the
# thrusters' chains run) but no law is evaluated here.

#: Actuator modes: the vehicle receives tau_cmd; or B f with f allocated and saturated;
#: or B f with f through the static thruster characteristic (4)/(39); or B f with f from
#: the full thruster chains (motor, PID loop, G3 filter, observer; paper Sections 4-6).
IDEAL = 0
ALLOCATED = 1
STATIC = 2
FULL = 3

(
    F_ATTITUDE,
    F_CONTROLLER,
    F_KNOWN_CURRENT,
    F_KNOWN_CABLE,
    F_ACTUATOR,
    F_SATURATION,
    F_INFLOW,
    F_CHAIN,
    F_N_CTRL,
    F_SAMPLED,
    F_PEAK,
    F_THRUST_CMD,
    F_ALLOC,
) = range(13)

#: Allocation methods (``flags[F_ALLOC]``).
ALLOC_PINV = 0
ALLOC_CONSTRAINED = 1

#: Entries of ``AllocationWork.counts``: constrained solves, evaluations that reused the
#: previous solution (the same wrench on the same known layout), solves stopped at max_iter.
AC_SOLVES, AC_REUSED, AC_MAX_ITER = range(3)

#: Rows of the thrust-error running maximum (``ctx.chain.peak``): the largest |f - f_ideal|
#: so far [N], its instant [s], and their copies saved before a tentative step.
PK_ABS, PK_TIME, PK_SAVED_ABS, PK_SAVED_TIME = range(4)

#: Index of the first controller state in x (U for the speed gradient, z for the PID).
U_OFFSET = 12
N_ADAPTIVE = 17 * 36

#: Layout of the signals workspace (ctx.signals); per-thruster blocks follow SIG_F.
SIG_TAU_CMD = 0
SIG_TAU_T = 6
SIG_SCALE = 12
SIG_E_ETA = 13
SIG_DEFICIT = 19
SIG_F = 25
#: Per-thruster signal blocks after SIG_F (each n_thr long).
B_F, B_N, B_VA, B_F_IDEAL, B_N_IDEAL, B_G3N, B_N_R, B_U_A, B_SAT, B_ACTIVE = range(10)
N_BLOCKS = 10

OK = 0
NONFINITE = 1
MODEL_FAILED = 2
SINGULAR_ATTITUDE = 3


def n_signals(n_thrusters: int) -> int:
    """Length of the signals workspace for ``n_thrusters``."""
    return SIG_F + N_BLOCKS * n_thrusters


def empty_actuators() -> tuple[np.ndarray, ...]:
    """Actuator arrays for ideal actuators (no thrusters)."""
    return (
        np.zeros((6, 0)),
        np.zeros((0, 6)),
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros(0),
        np.zeros(0),
    )


class ControllerWork(NamedTuple):
    """The controller's workspaces in the context: the reference and its first three
    derivatives (4, 6) and the current known to the controller v_c (6,) at the (t, side) of
    ``t_key`` (2,) (nan: not yet evaluated); and the per-thruster thrusts (n,) a sampled
    controller holds when it commands the thrusters directly (``flags[F_THRUST_CMD]``)."""

    ref: np.ndarray
    vc_b: np.ndarray
    t_key: np.ndarray
    f_cmd: np.ndarray


class ActuatorArrays(NamedTuple):
    """The actuator stage in the context: B (6, n), B^+ (n, 6), f_max (n,), thruster
    positions and directions (n, 3), K1, K2 and n_max (n,) of the static characteristic."""

    b: np.ndarray
    b_pinv: np.ndarray
    f_max: np.ndarray
    positions: np.ndarray
    directions: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    n_max: np.ndarray


class ChainContext(NamedTuple):
    """The full thruster chains: their arrays (:meth:`ChainSetup.arrays`), their output
    workspace y (N_Y, n), and the running maximum of the thrust error (PK_* rows, (4, n)):
    |f - f_ideal| [N] and the instant it was reached [s], then a copy of both that a step
    restores when it is discarded (:func:`track_thrust_error`)."""

    arrays: tuple[np.ndarray, ...]
    y: np.ndarray
    peak: np.ndarray


class FaultTable(NamedTuple):
    """The physical thruster faults (:func:`auvtrack.actuators.faults.fault_table`): the
    distinct fault instants ``times`` (m,) [s], the gains ``gain`` (m + 1, n) in force
    before the first (ones) and from each on, and the offsets ``offset`` (m + 1, n) [N]
    likewise (zeros before the first; non-zero for ``stuck`` and ``bias``). k_i and c_i on
    the segment of ``side`` are row number-of-times-<=-side (right-continuous; the
    instants are breakpoints of the run, so a step never straddles one). The delivered
    thrust is k_i f_prod,i + c_i; the controller does not see k or c, the allocation only
    through a detector (docs/faults.md). ``slope`` (m + 1, n) [1/s]: dk_i/dt on each
    segment, zero but where an ``efficiency`` fault ramps (fouling): there the gain row is
    k_i at the segment's start and k_i(t) = gain + slope (t - the segment's start)."""

    times: np.ndarray
    gain: np.ndarray
    offset: np.ndarray
    slope: np.ndarray


def no_faults(n_thr: int) -> FaultTable:
    """The table of a run without faults: no instants, k = 1, c = 0."""
    return FaultTable(
        np.zeros(0), np.ones((1, n_thr)), np.zeros((1, n_thr)), np.zeros((1, n_thr))
    )


class DetectorWork(NamedTuple):
    """The observer-based fault detector's record (docs/faults.md, "The observer-based
    detector"; :func:`detector_step` runs it after every accepted step). Settings: ``on``
    (1,) int (0: no such detector, nothing is done), ``threshold`` (n,) [N],
    ``persistence`` (1,) [s]; the layouts it can report, one per set of thrusters
    declared off (bit i of the index: thruster i), ``b_all`` (2^n, 6, n) = B diag(k_hat)
    and ``pinv_all`` (2^n, n, 6) its right inverse, ``f_max`` (n,) [N] (the constrained
    allocation's bounds). State: ``since`` (n,) [s] the step end from which |r_i| has
    stayed above the threshold (nan: below), ``onset`` and ``declared`` (n,) [s] that
    instant and the one thruster i was declared off (nan: not declared), ``mask`` (1,)
    int the thrusters declared off, ``reports`` (1,) int the report instants written into
    the allocation's table."""

    on: np.ndarray
    threshold: np.ndarray
    persistence: np.ndarray
    b_all: np.ndarray
    pinv_all: np.ndarray
    f_max: np.ndarray
    since: np.ndarray
    onset: np.ndarray
    declared: np.ndarray
    mask: np.ndarray
    reports: np.ndarray


def no_detector() -> DetectorWork:
    """The record of a run without the observer-based detector (empty, off)."""
    return DetectorWork(
        on=np.zeros(1, dtype=np.int64),
        threshold=np.zeros(0),
        persistence=np.zeros(1),
        b_all=np.zeros((0, 6, 0)),
        pinv_all=np.zeros((0, 0, 6)),
        f_max=np.zeros(0),
        since=np.zeros(0),
        onset=np.zeros(0),
        declared=np.zeros(0),
        mask=np.zeros(1, dtype=np.int64),
        reports=np.zeros(1, dtype=np.int64),
    )


class AllocationWork(NamedTuple):
    """What the allocation knows of the faults, and the constrained allocator's problem
    (:func:`auvtrack.sim.actuation.allocation_work` builds it). One type for both methods
    (``flags[F_ALLOC]``), so that the loop is compiled once for every run: the constrained
    solver is called through its address (``solver``, :mod:`auvtrack.sim.solver_abi`),
    not compiled into the loop.

    ``times`` (m,) [s]: the instants at which the known gains k_hat change (a detector's
    reports; none: the healthy layout throughout); ``gain`` (m + 1, n): k_hat on each
    segment (right-continuous, as :class:`FaultTable`); ``b`` (m + 1, 6, n) = B diag(k_hat)
    and ``b_pinv`` (m + 1, n, 6) its (weighted) right inverse (row 0: the healthy B and
    B^+ exactly); ``offset`` (m + 1, n) [N] the known offsets c_hat of ``stuck`` and
    ``bias`` faults and ``offset_w`` (m + 1, 6) their wrench B c_hat, which the allocation
    subtracts from the commanded wrench before it allocates (f = B_hat^+ (tau - B c_hat));
    ``shift`` (m + 1,) int: 1 on a segment whose offset wrench is not zero (derived from
    ``offset_w`` once, at build); a segment without allocates tau itself (no arithmetic).

    The constrained allocation's (empty, and ``solver`` 0, for the pseudo-inverse):
    ``lo``, ``hi`` (m + 1, n): the bounds on each segment ([-f_max, f_max], [0, 0] for a
    thruster known to be off). ``wrench_w`` (6,), ``levels`` (6,) int, ``effort_w`` (n,),
    ``max_iter`` (1,) int: the problem
    (:func:`auvtrack.actuators.constrained.allocate_constrained`). Mutable: ``f_last`` (n,),
    ``state`` (n,) int and ``tau_last`` (6,) the last solution, its working set and wrench,
    ``key`` (1,) int the segment it was solved on (-1: none yet), ``counts`` (3,) int
    (AC_*), and the solver's workspaces ``fwork``, ``iwork``, ``info``; ``solver`` (1,) int:
    the address of the solver's C function in this process.

    ``detector``: the observer-based detector (:class:`DetectorWork`; off: empty). When it
    is on, the table has one report slot per thruster (``times`` inf until written, the
    rows the healthy layout), which :func:`detector_step` fills at run time."""

    times: np.ndarray
    gain: np.ndarray
    b: np.ndarray
    b_pinv: np.ndarray
    offset: np.ndarray
    offset_w: np.ndarray
    shift: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    wrench_w: np.ndarray
    levels: np.ndarray
    effort_w: np.ndarray
    max_iter: np.ndarray
    f_last: np.ndarray
    state: np.ndarray
    tau_last: np.ndarray
    key: np.ndarray
    counts: np.ndarray
    fwork: np.ndarray
    iwork: np.ndarray
    info: np.ndarray
    solver: np.ndarray
    detector: DetectorWork

    @property
    def constrained(self) -> bool:
        """Whether this is the constrained allocation's record (it has a solver)."""
        return bool(self.solver[0] != 0)

    def mutable(self) -> tuple[np.ndarray, ...]:
        """The arrays a call changes (to save and restore around a recording pass)."""
        return (self.f_last, self.state, self.tau_last, self.key, self.counts)


def pinv_allocation_work(
    times: np.ndarray,
    gain: np.ndarray,
    b: np.ndarray,
    b_pinv: np.ndarray,
    offset: np.ndarray | None = None,
    offset_w: np.ndarray | None = None,
) -> AllocationWork:
    """The record of the (weighted) pseudo-inverse on these known layouts (no ``offset``:
    none known, zeros): the constrained allocator's arrays empty and no solver."""
    m1 = gain.shape[0]
    w = np.zeros((m1, 6)) if offset_w is None else np.ascontiguousarray(offset_w)
    return AllocationWork(
        times=times,
        gain=gain,
        b=b,
        b_pinv=b_pinv,
        offset=np.zeros_like(gain) if offset is None else np.ascontiguousarray(offset),
        offset_w=w,
        shift=np.ascontiguousarray(np.any(w != 0.0, axis=1), dtype=np.int64),
        lo=np.zeros((m1, 0)),
        hi=np.zeros((m1, 0)),
        wrench_w=np.zeros(0),
        levels=np.zeros(0, dtype=np.int64),
        effort_w=np.zeros(0),
        max_iter=np.zeros(1, dtype=np.int64),
        f_last=np.zeros(0),
        state=np.zeros(0, dtype=np.int64),
        tau_last=np.zeros(0),
        key=np.array([-1], dtype=np.int64),
        counts=np.zeros(3, dtype=np.int64),
        fwork=np.zeros(0),
        iwork=np.zeros(0, dtype=np.int64),
        info=np.zeros(4, dtype=np.int64),
        solver=np.zeros(1, dtype=np.int64),
        detector=no_detector(),
    )


def no_allocation_work(b: np.ndarray, b_pinv: np.ndarray, f_max: np.ndarray) -> AllocationWork:
    """The allocation of a run that knows of no fault and allocates by the pseudo-inverse:
    one segment, the healthy B and B^+."""
    n = f_max.shape[0]
    return pinv_allocation_work(
        np.zeros(0),
        np.ones((1, n)),
        np.ascontiguousarray(b, dtype=float).reshape(1, 6, n).copy(),
        np.ascontiguousarray(b_pinv, dtype=float).reshape(1, n, 6).copy(),
    )


class LoopContext(NamedTuple):
    """The context of :func:`system_rhs`: every array the loop reads, by name (the table
    of the module docstring). numba compiles attribute access on it to the same code as a
    positional one; the kernels read it by name only."""

    flags: np.ndarray
    vehicle: tuple[np.ndarray, ...]
    thrust: tuple[np.ndarray, ...]
    cable: tuple[np.ndarray, ...]
    current_grid: np.ndarray
    current_values: np.ndarray
    p: np.ndarray
    tau_t: np.ndarray
    tau_c: np.ndarray
    vc_n: np.ndarray
    limits: np.ndarray
    reference: tuple[np.ndarray, ...]
    gains: tuple[np.ndarray, ...]
    ctrl: ControllerWork
    actuators: ActuatorArrays
    pid_gains: tuple[np.ndarray, ...]
    signals: np.ndarray
    chain: ChainContext
    gamma_diag: np.ndarray
    vec_ws: np.ndarray
    mat_ws: np.ndarray
    plant_ws: np.ndarray
    va_zero: np.ndarray
    faults: FaultTable
    alloc: AllocationWork


def _empty_peak(n_thr: int) -> np.ndarray:
    """The running maximum before any evaluation: -1 (below any |f - f_ideal|), at nan."""
    peak = np.full((4, n_thr), -1.0)
    peak[PK_TIME] = np.nan
    peak[PK_SAVED_TIME] = np.nan
    return peak


def track_thrust_error(ctx: LoopContext, on: bool) -> None:
    """Start (clearing what was kept) or stop the running maximum of the thrust error.

    While on, the fixed-step engines update ``ctx.chain.peak`` at every point of the
    trajectory they compute to their full order: each step's start (its first evaluation,
    at the state the previous step ended in) and, in multirate steps, each chain sub-step's
    start in the corrector sweep (the chain state there with the interpolated ideal thrust).
    So the maximum is that of every step and chain sub-step, not of the logged instants,
    and does not depend on the log interval. The inner stages of a step do not count: their
    states are predictions (the first-order x + h/2 k1 and so on), not points of the
    trajectory, and just after a mass jump they overshoot the thrust error (docs/numerics.md,
    "Where the thrust error peaks"). An exponential step redone in multirate steps does not
    count either (the maximum saved before it is restored)."""
    peak = ctx.chain.peak
    n_thr = peak.shape[1]
    peak[:] = _empty_peak(n_thr)
    ctx.flags[F_PEAK] = int(on)


def make_context(
    attitude: int,
    vehicle: PackedSchedule,
    thrust: PackedSchedule,
    cable: PackedSchedule,
    current_grid: np.ndarray,
    current_values: np.ndarray,
    cos_pitch_limit: float,
    controller: int = OPEN_LOOP,
    reference: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    gains: tuple[np.ndarray, ...] | None = None,
    pid_gains: tuple[np.ndarray, ...] | None = None,
    known_current: bool = False,
    known_cable: bool = False,
    actuator_mode: int = IDEAL,
    saturation: int = SAT_NONE,
    inflow_known: bool = True,
    actuators: tuple[np.ndarray, ...] | None = None,
    chain: tuple[np.ndarray, ...] | None = None,
    n_ctrl: int = 0,
    sampled: bool = False,
    faults: tuple[np.ndarray, ...] | None = None,
    alloc: AllocationWork | None = None,
    alloc_method: int = ALLOC_PINV,
) -> LoopContext:
    """The context of :func:`system_rhs` (:class:`LoopContext`; the module docstring).

    ``faults``: (times (m,), gain (m + 1, n)[, offset (m + 1, n)[, slope (m + 1, n)]]) of
    :class:`FaultTable` (None: no faults; no offset, no slope: zeros).
    ``alloc``: the allocation's :class:`AllocationWork` (None: it knows of no fault and
    uses B^+; ``alloc_method`` ALLOC_CONSTRAINED needs one).
    The thrust-error tracking starts off; :func:`track_thrust_error` starts it."""
    if reference is None:
        reference = (np.array([0.0, 1.0]), np.zeros((1, 6, 8)), np.zeros((1, 6, 3)))
    if gains is None:
        gains = (
            np.zeros((6, 6)),
            np.zeros((6, 6)),
            np.zeros((17, 6, 6)),
            np.zeros(17),
            np.zeros(17),
        )
    if len(gains) == 5:  # the robust modifications off
        gains = (
            *gains,
            np.zeros(17),
            np.full(17, math.inf),
            np.zeros(sg.N_ROBUST),
            np.zeros(17 * 36),
        )
    if pid_gains is None:
        pid_gains = (
            np.zeros((6, 6)),
            np.zeros((6, 6)),
            np.zeros((6, 6)),
            np.full(6, math.inf),
            np.zeros((6, 6)),
            np.array([math.inf]),
        )
    act = empty_actuators() if actuators is None else actuators
    act = tuple(np.ascontiguousarray(a, dtype=float) for a in act)
    n_thr = act[2].shape[0]
    if actuator_mode != IDEAL and n_thr == 0:
        raise ValueError("allocated or static actuators need thruster arrays")
    if (actuator_mode == FULL) != (chain is not None):
        raise ValueError("full thrusters need the chain arrays, and only they")
    if chain is None:
        chain = obs.ChainSetup.empty_arrays()
    if faults is None:
        fault_tab = no_faults(n_thr)
    else:
        f_gain = np.ascontiguousarray(faults[1], dtype=float)
        f_off = np.zeros_like(f_gain) if len(faults) < 3 else faults[2]
        f_slope = np.zeros_like(f_gain) if len(faults) < 4 else faults[3]
        fault_tab = FaultTable(
            np.ascontiguousarray(faults[0], dtype=float),
            f_gain,
            np.ascontiguousarray(f_off, dtype=float),
            np.ascontiguousarray(f_slope, dtype=float),
        )
        if fault_tab.gain.shape != (fault_tab.times.shape[0] + 1, n_thr):
            raise ValueError("the fault gains must be (number of instants + 1, thrusters)")
        if fault_tab.offset.shape != fault_tab.gain.shape:
            raise ValueError("the fault offsets must have the shape of the gains")
        if fault_tab.slope.shape != fault_tab.gain.shape:
            raise ValueError("the fault slopes must have the shape of the gains")
        if fault_tab.times.shape[0] and actuator_mode == IDEAL:
            raise ValueError("thruster faults need thrusters (not ideal actuators)")
    if alloc is None:
        alloc = no_allocation_work(act[0], act[1], act[2])
    if (alloc_method == ALLOC_CONSTRAINED) != alloc.constrained:
        raise ValueError("the constrained allocation needs its solver's record, and only it")
    if alloc.gain.shape != (alloc.times.shape[0] + 1, n_thr):
        raise ValueError("the known gains must be (number of instants + 1, thrusters)")
    if alloc.offset.shape != alloc.gain.shape or alloc.offset_w.shape != (alloc.gain.shape[0], 6):
        raise ValueError("the known offsets must be (segments, n), their wrench (segments, 6)")
    ref = tuple(np.ascontiguousarray(a, dtype=float).copy() for a in reference)
    gains = tuple(np.ascontiguousarray(a, dtype=float) for a in gains)
    flags = np.array(
        [
            attitude,
            controller,
            int(known_current),
            int(known_cable),
            actuator_mode,
            saturation,
            int(inflow_known),
            12 + n_ctrl,
            n_ctrl,
            int(sampled),
            0,
            0,
            alloc_method,
        ],
        dtype=np.int64,
    )
    vec_ws, mat_ws = sg.workspaces()
    return LoopContext(
        flags=flags,
        vehicle=vehicle.arrays,
        thrust=thrust.arrays,
        cable=cable.arrays,
        current_grid=current_grid,
        current_values=current_values,
        p=np.empty(mdl.N_P),
        tau_t=np.empty(6),
        tau_c=np.empty(6),
        vc_n=np.empty(3),
        limits=np.array([cos_pitch_limit]),
        reference=ref,
        gains=gains,
        ctrl=ControllerWork(np.zeros((4, 6)), np.zeros(6), np.full(2, np.nan), np.zeros(n_thr)),
        actuators=ActuatorArrays(*act),
        pid_gains=tuple(np.ascontiguousarray(a, dtype=float) for a in pid_gains),
        signals=np.zeros(n_signals(n_thr)),
        chain=ChainContext(
            tuple(np.ascontiguousarray(a, dtype=float) for a in chain),
            np.zeros((obs.N_Y, n_thr)),
            _empty_peak(n_thr),
        ),
        gamma_diag=sg.gamma_diagonal(gains[2]),
        vec_ws=vec_ws,
        mat_ws=mat_ws,
        plant_ws=mdl.plant_workspace(),
        va_zero=np.zeros(n_thr),
        faults=fault_tab,
        alloc=alloc,
    )


@njit(cache=True, inline="always")
def _allocation(
    sat_mode: int,
    b: np.ndarray,
    b_pinv: np.ndarray,
    f_max: np.ndarray,
    direct: bool,
    f_cmd: np.ndarray,
    shift: bool,
    w: np.ndarray,
    sig: np.ndarray,
) -> None:
    """f = B^+ tau_cmd (or, ``direct``, the thrusts f_cmd a controller commands) with
    saturation (eq. (3)) into the signals, with the scale factor and the wrench the
    saturation withholds (zero, not rounding noise, when unsaturated). ``shift``: the
    wrench allocated is tau_cmd - w, w (6,) the known offsets' wrench B c_hat (only then is
    w subtracted: a run without known offsets keeps its arithmetic)."""
    n_thr = f_max.shape[0]
    f = sig[SIG_F : SIG_F + n_thr]
    # f = B^+ tau_cmd (what allocate() computes before its saturation), or the commanded
    # thrusts; then the one saturation (inlined once, not once per branch)
    if direct:
        for i in range(n_thr):
            f[i] = f_cmd[i]
    elif shift:
        for i in range(n_thr):
            s = 0.0
            for j in range(6):
                s += b_pinv[i, j] * (sig[SIG_TAU_CMD + j] - w[j])
            f[i] = s
    else:
        for i in range(n_thr):
            s = 0.0
            for j in range(6):
                s += b_pinv[i, j] * sig[SIG_TAU_CMD + j]
            f[i] = s
    scale = saturate(f, f_max, sat_mode)
    sig[SIG_SCALE] = scale
    for i in range(6):
        s = 0.0
        if scale < 1.0:
            s = sig[SIG_TAU_CMD + i]
            if shift and not direct:
                s -= w[i]
            for j in range(n_thr):
                s -= b[i, j] * f[j]
        sig[SIG_DEFICIT + i] = s


@njit(cache=True, inline="always")
def _segment(side: float, times: np.ndarray) -> int:
    """The segment of ``side`` in a right-continuous table of instants ``times``: the
    number of instants <= side."""
    j = 0
    while j < times.shape[0] and times[j] <= side:
        j += 1
    return j


@njit(cache=True, error_model="numpy")
def _constrained(j: int, al: Any, shift: bool, sig: np.ndarray) -> None:
    """The constrained allocation of the commanded wrench (the signals' tau_cmd; ``shift``:
    tau_cmd - B c_hat, the known offsets' wrench ``al.offset_w[j]`` taken out) on the
    known layout of segment j (:class:`AllocationWork`) into the signals' f block, with
    the wrench it leaves out (that wrench - B_j f), its "scale" (1 where it delivers it to
    ATTAINED_RTOL, else ||B_j f|| / ||wrench||) and its working set (B_ACTIVE block:
    constrained.FREE, AT_LO, AT_HI, FIXED). The same wrench on the same segment as the
    call before reuses that solution (a held command: one solve per sample); a new segment
    starts cold, otherwise the solver starts from the previous solution."""
    f_last, state, tau_last, key, counts = al.f_last, al.state, al.tau_last, al.key, al.counts
    b = al.b[j]
    w = al.offset_w[j]
    n_thr = f_last.shape[0]
    same = key[0] == j
    if same:
        for a in range(6):
            t_a = sig[SIG_TAU_CMD + a]
            if shift:
                t_a -= w[a]
            if t_a != tau_last[a]:
                same = False
                break
    if same:
        counts[AC_REUSED] += 1
    else:
        for a in range(6):
            t_a = sig[SIG_TAU_CMD + a]
            if shift:
                t_a -= w[a]
            tau_last[a] = t_a
        status = call_solver(
            al.solver[0],
            tau_last.ctypes.data,
            b.ctypes.data,
            al.wrench_w.ctypes.data,
            al.levels.ctypes.data,
            al.effort_w.ctypes.data,
            al.lo[j].ctypes.data,
            al.hi[j].ctypes.data,
            np.int64(1 if key[0] == j else 0),
            al.max_iter[0],
            f_last.ctypes.data,
            state.ctypes.data,
            al.fwork.ctypes.data,
            al.iwork.ctypes.data,
            al.info.ctypes.data,
            np.int64(n_thr),
            np.int64(al.fwork.shape[0]),
            np.int64(al.iwork.shape[0]),
        )
        key[0] = j
        counts[AC_SOLVES] += 1
        if status == STATUS_MAX_ITER:
            counts[AC_MAX_ITER] += 1
    n_tau = 0.0
    n_err = 0.0
    n_del = 0.0
    for i in range(6):
        s = 0.0
        for k in range(n_thr):
            s += b[i, k] * f_last[k]
        t_i = sig[SIG_TAU_CMD + i]
        if shift:
            t_i -= w[i]
        d = t_i - s
        sig[SIG_DEFICIT + i] = d
        n_tau += t_i * t_i
        n_err += d * d
        n_del += s * s
    for k in range(n_thr):
        sig[SIG_F + k] = f_last[k]
        sig[SIG_F + B_ACTIVE * n_thr + k] = float(state[k])
    if math.sqrt(n_err) <= ATTAINED_RTOL * math.sqrt(n_tau):
        sig[SIG_SCALE] = 1.0
        for i in range(6):
            sig[SIG_DEFICIT + i] = 0.0
    else:
        sig[SIG_SCALE] = min(math.sqrt(n_del / n_tau), 1.0 - 1e-12)


@njit(cache=True, inline="always")
def _static_thrusters(
    inflow_known: bool,
    nu: np.ndarray,
    pos: np.ndarray,
    dirs: np.ndarray,
    k1: np.ndarray,
    k2: np.ndarray,
    n_max: np.ndarray,
    sig: np.ndarray,
) -> None:
    """The allocated thrust through the static characteristic (4)/(39) with the axial
    inflow at body velocity ``nu``: shaft rate (clipped to n_max) and delivered thrust."""
    n_thr = n_max.shape[0]
    f = sig[SIG_F : SIG_F + n_thr]
    n_sh = sig[SIG_F + n_thr : SIG_F + 2 * n_thr]
    v_a = sig[SIG_F + 2 * n_thr : SIG_F + 3 * n_thr]
    axial_inflow(nu, pos, dirs, v_a)
    for i in range(n_thr):
        va_model = v_a[i] if inflow_known else 0.0
        n_i = static_inverse(f[i], va_model, k1[i], k2[i])
        n_i = min(max(n_i, -n_max[i]), n_max[i])
        n_sh[i] = n_i
        f[i] = static_thrust(n_i, v_a[i], k1[i], k2[i])


@njit(cache=True, inline="always")
def _chain_signals(n_thr: int, z: np.ndarray, y: np.ndarray, sig: np.ndarray) -> None:
    """The outputs of the thruster chains (``y`` of :func:`observer.chain_rhs`, shaft rates
    from the chain states ``z``) into the signals; the delivered thrust is y[Y_F]."""
    for i in range(n_thr):
        sig[SIG_F + B_F * n_thr + i] = y[obs.Y_F, i]
        sig[SIG_F + B_N * n_thr + i] = z[i * obs.N_CHAIN + obs.C_PLANT + 1]
        sig[SIG_F + B_N_IDEAL * n_thr + i] = y[obs.Y_N_IDEAL, i]
        sig[SIG_F + B_G3N * n_thr + i] = y[obs.Y_G3N, i]
        sig[SIG_F + B_N_R * n_thr + i] = y[obs.Y_N_R, i]
        sig[SIG_F + B_U_A * n_thr + i] = y[obs.Y_U_A, i]
        sig[SIG_F + B_SAT * n_thr + i] = y[obs.Y_SAT, i]


@njit(cache=True, inline="always")
def update_thrust_peak(
    t: float, n_thr: int, f: np.ndarray, f_id: np.ndarray, peak: np.ndarray
) -> None:
    """The running maximum of |f - f_ideal| (``peak`` rows PK_ABS, PK_TIME) with the
    delivered thrust f and the ideal thrust f_id at t."""
    for i in range(n_thr):
        d = abs(f[i] - f_id[i])
        if d > peak[PK_ABS, i]:
            peak[PK_ABS, i] = d
            peak[PK_TIME, i] = t


@njit(cache=True)
def thrust_peak_here(t: float, ctx: Any) -> None:
    """Update the running maximum with the signals of the last evaluation (at t), when it
    is tracked (``flags[F_PEAK]``; full thrusters only). The thrust is the chains' own
    output y_F, before any fault gain (the same number as the signal without faults): the
    maximum is the chains' tracking error, as at the multirate sub-steps (docs/faults.md)."""
    if ctx.flags[F_PEAK] == 1:
        sig, peak, y = ctx.signals, ctx.chain.peak, ctx.chain.y
        n_thr = peak.shape[1]
        o = SIG_F + B_F_IDEAL * n_thr
        update_thrust_peak(t, n_thr, y[obs.Y_F], sig[o : o + n_thr], peak)


@njit(cache=True, inline="always")
def _thruster_faults(
    t: float,
    side: float,
    times: np.ndarray,
    gain: np.ndarray,
    offset: np.ndarray,
    slope: np.ndarray,
    sig: np.ndarray,
) -> None:
    """The delivered thrust k_i f_i + c_i in place of the produced f_i (the signals' f
    block), k and c from the fault table on the segment of ``side`` (:class:`FaultTable`);
    on a ramp's segment k_i = gain + slope (t - the segment's start). A zero offset is not
    added and a zero slope not evaluated (no arithmetic: a run with step gains only keeps
    its bits, and a produced -0.0 stays -0.0)."""
    n_thr = gain.shape[1]
    j = _segment(side, times)
    for i in range(n_thr):
        k = gain[j, i]
        r = slope[j, i]
        if r != 0.0:
            k += r * (t - times[j - 1])
        sig[SIG_F + i] *= k
        c = offset[j, i]
        if c != 0.0:
            sig[SIG_F + i] += c


@njit(cache=True, inline="always")
def _thrust_wrench(mode: int, b: np.ndarray, sig: np.ndarray, tau_t: np.ndarray) -> None:
    """tau_t = B f (thrusters) or tau_cmd (ideal actuators), into tau_t and the signals."""
    if mode == IDEAL:
        for i in range(6):
            tau_t[i] = sig[SIG_TAU_CMD + i]
            sig[SIG_DEFICIT + i] = 0.0
        sig[SIG_SCALE] = 1.0
    else:
        n_thr = b.shape[1]
        for i in range(6):
            s = 0.0
            for j in range(n_thr):
                s += b[i, j] * sig[SIG_F + j]
            tau_t[i] = s
    for i in range(6):
        sig[SIG_TAU_T + i] = tau_t[i]


@njit(cache=True, inline="always")
def _body_current(x: np.ndarray, vc_n: np.ndarray, r: np.ndarray, vc_b: np.ndarray) -> None:
    """v_c = [R_nb^T vc_n; 0], the current known to the controller (``r`` (3, 3) scratch)."""
    rotation_nb(x[3], x[4], x[5], r)
    for i in range(3):
        s = 0.0
        for j in range(3):
            s += r[j, i] * vc_n[j]
        vc_b[i] = s


@njit(cache=True, inline="always")
def _wiring(t: float, side: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> bool:
    """The loop at (t, x): environment, reference -> controller (its state derivative into
    ``out[U_OFFSET:]``) or the open-loop thrust -> actuators -> the vehicle (x'[0:12], or
    all of x' open loop). Fills the ctx workspaces tau_t, tau_c, vc_n and the signals.

    Every array is taken out of ctx first, in one block before the first call, and the
    compiled kernels are called from here, not from inlined helpers that take arrays; the
    inlined helpers below call nothing that is not inlined (module docstring, "Cost")."""
    flags = ctx.flags
    attitude, ctrl, mode = flags[F_ATTITUDE], flags[F_CONTROLLER], flags[F_ACTUATOR]
    known_current, known_cable = flags[F_KNOWN_CURRENT] == 1, flags[F_KNOWN_CABLE] == 1
    sat_mode, inflow_known = flags[F_SATURATION], flags[F_INFLOW] == 1
    c0, nc = flags[F_CHAIN], flags[F_N_CTRL]
    # a compiled law sampled at its rate: evaluated at the sample instants only (the driver
    # clears the flag for that call), tau_cmd held between them, its state constant
    sampled = flags[F_SAMPLED] == 1
    vs, ts, cs = ctx.vehicle, ctx.thrust, ctx.cable
    cgrid, cvals = ctx.current_grid, ctx.current_values
    ws_p, tau_t, tau_c, vc_n = ctx.p, ctx.tau_t, ctx.tau_c, ctx.vc_n
    br, coef, sinp = ctx.reference
    kp, kv, gamma, adapt, sigma, nu_e, radius, robust, centre = ctx.gains
    eta_r, vc_b, t_key, f_cmd = ctx.ctrl.ref, ctx.ctrl.vc_b, ctx.ctrl.t_key, ctx.ctrl.f_cmd
    direct = flags[F_THRUST_CMD] == 1
    act = ctx.actuators
    b, b_pinv, f_max, pos, dirs = act.b, act.b_pinv, act.f_max, act.positions, act.directions
    k1, k2, n_max = act.k1, act.k2, act.n_max
    pg = ctx.pid_gains
    sig = ctx.signals
    ch, y = ctx.chain.arrays, ctx.chain.y
    gamma_diag, vec, mat = ctx.gamma_diag, ctx.vec_ws, ctx.mat_ws
    pws, va_zero = ctx.plant_ws, ctx.va_zero
    f_times, f_gain, f_offset = ctx.faults.times, ctx.faults.gain, ctx.faults.offset
    f_slope = ctx.faults.slope
    al = ctx.alloc
    a_times = al.times
    constrained = flags[F_ALLOC] == ALLOC_CONSTRAINED
    n_thr = f_max.shape[0]

    # the functions of time first (inlined, no call), so that their tables are dead before
    # the first call: the thrust schedule (the open-loop tau_cmd; zero in closed loop, where
    # the controller overwrites it), cable wrench, current, vehicle parameters p(t),
    # reference (a dummy table open loop). All but the first depend on (t, side) alone and
    # nothing below writes them, so they are kept when the call before was at the same
    # (t, side): RK4-type stages come in pairs (two at t + h/2; the last stage and the
    # step's end at t + h), so half of these evaluations are saved
    tau_cmd = sig[SIG_TAU_CMD : SIG_TAU_CMD + 6]
    schedule_value(t, side, ts[0], ts[1], ts[2], ts[3], ts[4], ts[5], ts[6], tau_cmd)
    if not (t == t_key[0] and side == t_key[1]):
        schedule_value(t, side, cs[0], cs[1], cs[2], cs[3], cs[4], cs[5], cs[6], tau_c)
        current_at(t, cgrid, cvals, vc_n)
        schedule_value(t, side, vs[0], vs[1], vs[2], vs[3], vs[4], vs[5], vs[6], ws_p)
        reference_eval(t, br, coef, sinp, eta_r)
        t_key[0] = t
        t_key[1] = side
    if sampled:
        for i in range(nc):
            out[U_OFFSET + i] = 0.0
    elif ctrl != OPEN_LOOP:
        if known_current:
            _body_current(x, vc_n, mat[sg.WS_J, 0:3, 0:3], vc_b)
        if ctrl == SPEED_GRADIENT:
            sg.speed_gradient_ws(
                x[0:6],
                x[6:12],
                eta_r,
                x[U_OFFSET : U_OFFSET + nc],
                kp,
                kv,
                gamma,
                gamma_diag,
                adapt,
                sigma,
                nu_e,
                radius,
                robust,
                centre,
                vc_b,
                vec,
                mat,
                tau_cmd,
                out[U_OFFSET : U_OFFSET + nc],
            )
        elif ctrl == PID:
            pid_control_ws(
                x[0:6],
                x[6:12],
                eta_r,
                x[U_OFFSET : U_OFFSET + 6],
                pg[0],
                pg[1],
                pg[2],
                pg[3],
                vc_b,
                mat[sg.WS_J],
                vec[sg.WS_TMP : sg.WS_TMP + 2],
                sig[SIG_E_ETA : SIG_E_ETA + 6],
                tau_cmd,
                out[U_OFFSET : U_OFFSET + 6],
            )
        if known_cable:
            for i in range(6):
                tau_cmd[i] -= tau_c[i]
    # actuators: tau_t from tau_cmd
    if mode != IDEAL:
        # the layout the allocation knows: the healthy B and B^+ throughout when nothing is
        # detected (no arithmetic for it then), else the one of this segment
        # (and the wrench of the offsets it knows, taken out of tau_cmd where non-zero)
        b_k, b_kp = b, b_pinv
        j = 0
        shift = False
        if a_times.shape[0] > 0:
            j = _segment(side, a_times)
            b_k, b_kp = al.b[j], al.b_pinv[j]
            shift = al.shift[j] != 0
        if constrained and not direct:
            _constrained(j, al, shift, sig)
        else:
            _allocation(sat_mode, b_k, b_kp, f_max, direct, f_cmd, shift, al.offset_w[j], sig)
    nu = x[6:12] if attitude == EULER else x[7:13]
    if mode == STATIC:
        _static_thrusters(inflow_known, nu, pos, dirs, k1, k2, n_max, sig)
    elif mode == FULL:
        n_z = n_thr * obs.N_CHAIN
        v_a = sig[SIG_F + B_VA * n_thr : SIG_F + (B_VA + 1) * n_thr]
        f_id = sig[SIG_F + B_F_IDEAL * n_thr : SIG_F + (B_F_IDEAL + 1) * n_thr]
        axial_inflow(nu, pos, dirs, v_a)
        for i in range(n_thr):
            f_id[i] = sig[SIG_F + i]
        z = x[c0 : c0 + n_z]
        obs.chain_rhs(z, f_id, v_a if inflow_known else va_zero, v_a, ch, out[c0 : c0 + n_z], y)
        _chain_signals(n_thr, z, y, sig)
    # the physical faults: what the thrusters deliver, k f + c (the controller and the
    # allocation above know k only through a detector); no instants, no faults (and no
    # arithmetic: bit-identical runs)
    if f_times.shape[0] > 0:
        _thruster_faults(t, side, f_times, f_gain, f_offset, f_slope, sig)
    _thrust_wrench(mode, b, sig, tau_t)
    if ctrl == PID and sig[SIG_SCALE] < 1.0 and not sampled:
        pid_back_calculation_ws(
            x[0:6],
            sig[SIG_DEFICIT : SIG_DEFICIT + 6],
            pg[4],
            pg[5][0],
            mat[sg.WS_JINV],
            out[U_OFFSET : U_OFFSET + 6],
        )
    # the vehicle, paper eqs. (1)-(2), at the parameters p(t) in ws_p
    if attitude == EULER:
        n_p = 12 if ctrl != OPEN_LOOP else x.shape[0]
        return mdl.plant_rhs_euler_ws(x[0:n_p], tau_t, tau_c, vc_n, ws_p, pws, out[0:n_p])
    return mdl.plant_rhs_quaternion_ws(x, tau_t, tau_c, vc_n, ws_p, pws, out)


@njit(cache=True)
def control_signals(t: float, side: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> None:
    """The loop's signals at (t, x): environment, controller (its state derivative into
    ``out[U_OFFSET:]``), actuators; fills ctx workspaces tau_t, tau_c, vc_n and signals.

    It is :func:`system_rhs` with its result left unread (the vehicle's derivative is
    computed too, a few flops per call), so that the wiring is compiled once, not a second
    time without the plant (about 14 s of the first compile)."""
    system_rhs(t, side, x, ctx, out)


@njit(cache=True)
def system_rhs(t: float, side: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> bool:
    """x' of the whole system at (t, x); False when the model cannot be evaluated.

    Its arrays are borrowed (:func:`auvtrack.sim.borrow.borrow`): the wiring updates no
    reference counts, whoever the caller."""
    return _wiring(t, side, borrow(x), borrow(ctx), borrow(out))


@njit(cache=True)
def system_check(x: np.ndarray, ctx: Any) -> int:
    """Called after every accepted step: a non-zero status stops the run."""
    if ctx.flags[F_ATTITUDE] == EULER and abs(math.cos(x[4])) < ctx.limits[0]:
        return SINGULAR_ATTITUDE
    return OK


#: Relative tolerance of the detector's persistence test (of max(1, t)): grid instants
#: differ from whole multiples of the step by rounding.
PERSIST_RTOL = 1e-9


@njit(cache=True)
def detector_step(t: float, x: np.ndarray, ctx: Any) -> bool:
    """The observer-based fault detector (:class:`DetectorWork`), called by the fixed-step
    engines after every accepted step, at its end t and state x. Returns True when it
    declared a thruster off at t (the allocation's known layout changes there: the engine
    treats t as a breakpoint).

    The residual r_i = f_i - f_ideal,i (the delivered thrust minus the allocated,
    saturated one) is that of the wiring at (t, x), evaluated here once more (the signals
    of the step's last stage are those of a predicted state), right-continuous (side t:
    what the next step starts from, and what the recorded signals are at a log instant,
    so that the ``fault_residual`` channel logged at every step is the residual the
    detector saw). Thruster i is declared off at the first step end t with
    |r_i| > threshold_i at every step end from ``since_i`` on and t - since_i >=
    persistence (to PERSIST_RTOL of the clock); its report (k_hat_i = 0) is written into
    the allocation's table as a segment from t on. Declared thrusters are no longer
    checked."""
    dw = ctx.alloc.detector
    if dw.on[0] == 0:
        return False
    out = np.empty(x.shape[0])
    system_rhs(t, t, x, ctx, out)
    sig = ctx.signals
    thr = dw.threshold
    n_thr = thr.shape[0]
    o = SIG_F + B_F_IDEAL * n_thr
    mask = dw.mask[0]
    new = mask
    for i in range(n_thr):
        if (mask >> i) & 1:
            continue
        r = sig[SIG_F + i] - sig[o + i]
        if abs(r) > thr[i]:
            if math.isnan(dw.since[i]):
                dw.since[i] = t
            # (to 1e-9 of the clock: t and the onset are grid instants, whose difference
            # misses a persistence of whole steps by rounding)
            if t - dw.since[i] >= dw.persistence[0] - PERSIST_RTOL * max(1.0, abs(t)):
                new |= 1 << i
                dw.onset[i] = dw.since[i]
                dw.declared[i] = t
        else:
            dw.since[i] = np.nan
    if new == mask:
        return False
    al = ctx.alloc
    slot = dw.reports[0]
    al.times[slot] = t
    row = slot + 1
    for i in range(n_thr):
        off = (new >> i) & 1
        al.gain[row, i] = 0.0 if off else 1.0
        if al.lo.shape[1] > 0:
            al.lo[row, i] = 0.0 if off else -dw.f_max[i]
            al.hi[row, i] = 0.0 if off else dw.f_max[i]
        for a in range(6):
            al.b[row, a, i] = dw.b_all[new, a, i]
            al.b_pinv[row, i, a] = dw.pinv_all[new, i, a]
    dw.mask[0] = new
    dw.reports[0] = slot + 1
    return True
