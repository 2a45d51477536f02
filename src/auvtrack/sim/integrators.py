"""Integrators: a compiled fixed-step classical Runge-Kutta 4 and an adapter to
``scipy.integrate.solve_ivp`` for reference solutions.

Both integrate the same right-hand side, :func:`auvtrack.sim.loop.system_rhs`
``(t, side, x, ctx, out) -> bool`` (False: the model cannot be evaluated, e.g. M(t) not
positive definite). ``side`` is an instant inside the segment being integrated: parameter
jumps are only at breakpoints, each integrator stops exactly at every breakpoint and
restarts, and within a segment every evaluation uses the same side of each jump.

Status codes returned by the kernels (see :data:`STATUS`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numba import njit
from scipy.linalg import expm

if TYPE_CHECKING:
    from scipy import sparse

# scipy.sparse and scipy.integrate are imported where the reference backend uses them: the
# engine does not, and they are a third of a second of every process's start

from auvtrack.actuators import motor
from auvtrack.actuators import observer as obs
from auvtrack.errors import ConfigError
from auvtrack.sim.borrow import borrow
from auvtrack.sim.loop import (
    B_F_IDEAL,
    B_N_IDEAL,
    B_SAT,
    B_U_A,
    B_VA,
    F_CHAIN,
    F_INFLOW,
    F_PEAK,
    MODEL_FAILED,
    NONFINITE,
    OK,
    PK_ABS,
    PK_SAVED_ABS,
    SIG_F,
    SINGULAR_ATTITUDE,
    detector_step,
    system_check,
    system_rhs,
    thrust_peak_here,
    update_thrust_peak,
)

STATUS = {
    OK: "completed",
    NONFINITE: "diverged",
    MODEL_FAILED: "failed",
    SINGULAR_ATTITUDE: "failed",
}


def _check_step(dt: float) -> None:
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ConfigError("RK4 step must be a finite number > 0", key="dt", value=dt)


def _check_substeps(n: int) -> None:
    if n < 2 or n % 2:
        raise ConfigError("must be an even number >= 2", key="substeps", value=n)


@dataclass(frozen=True)
class RK4:
    """Classical fixed-step Runge-Kutta 4 (order 4), compiled.

    Attributes
    ----------
    dt : float
        Step [s]. Steps are shortened only to land exactly on breakpoints.
    """

    dt: float = 0.01
    name: Literal["rk4"] = "rk4"

    def check(self) -> None:
        """Its fields, before a run: ConfigError naming the key."""
        _check_step(self.dt)

    def describe(self) -> str:
        return f"classical Runge-Kutta 4, fixed step {self.dt:g} s, stops at every breakpoint"


@dataclass(frozen=True)
class MultirateRK4:
    """RK4 for the vehicle and controller at step ``dt`` with the thruster chains
    (full thrusters) sub-cycled by RK4 at ``dt / substeps`` inside each step
    (docs/numerics.md, "Multirate RK4").

    Per step: RK4 stage 1 gives the chain inputs u0 (ideal thrust and inflow); the chains
    are predicted over the step with u extrapolated linearly from the previous step; RK4
    stages 2-4 take the predicted chain states at the stage times and give the inputs
    there; the chains are integrated again from the step start with u interpolated by the
    quadratic through the stage values, and stages 2-4 are repeated with the corrected
    chain states. Seven evaluations of the whole right-hand side and 8 x ``substeps``
    evaluations of the chains per step.

    Attributes
    ----------
    dt : float
        Outer step [s].
    substeps : int
        Chain sub-steps per outer step (even, >= 2).
    """

    dt: float = 0.005
    substeps: int = 40
    name: Literal["multirate_rk4"] = "multirate_rk4"

    def check(self) -> None:
        """Its fields, before a run: ConfigError naming the key."""
        _check_step(self.dt)
        _check_substeps(self.substeps)

    def describe(self) -> str:
        return (
            f"multirate RK4: vehicle and controller fixed step {self.dt:g} s, thruster "
            f"chains sub-cycled at {self.dt / self.substeps:g} s, stops at every breakpoint"
        )


#: solve_ivp methods that use a Jacobian (and take ``jac`` / ``jac_sparsity``); LSODA takes
#: only a band (``lband``/``uband``), which this system does not have.
IMPLICIT_METHODS = ("Radau", "BDF")


@dataclass(frozen=True)
class ScipyReference:
    """``scipy.integrate.solve_ivp`` with tight tolerances, segment by segment between
    breakpoints (a reference, not a fast engine).

    Attributes
    ----------
    method : str
        A solve_ivp method ("DOP853", "RK45", "Radau", "BDF", "LSODA", ...).
    rtol, atol : float
        Tolerances of the local error control.
    max_step : float
        Largest step [s].
    jacobian : {"structural", "scipy", "dense"}
        Jacobian of the implicit methods (:data:`IMPLICIT_METHODS`; ignored by the others),
        all from the structural sparsity pattern of :func:`jacobian_sparsity` but the last:
        ``"structural"``: forward differences over groups of structurally independent
        columns, computed in the compiled kernel with a fixed step (:func:`sparse_jacobian`)
        and passed as ``jac``; ``"scipy"``: the pattern passed as ``jac_sparsity`` to
        scipy's own finite differences (its adaptive step factors grow without bound on
        columns that are locally zero, such as the adaptive states U at rest with U(0) = 0,
        and overflow: "Factor is exactly singular" on the case study, scipy 1.17); ``"dense"``:
        scipy's dense finite differences.
    """

    method: str = "DOP853"
    rtol: float = 1e-10
    atol: float = 1e-10
    max_step: float = math.inf
    jacobian: Literal["structural", "scipy", "dense"] = "structural"
    name: Literal["solve_ivp"] = "solve_ivp"

    @property
    def implicit(self) -> bool:
        return self.method in IMPLICIT_METHODS

    def check(self) -> None:
        """Its fields, before a run: ConfigError naming the key (the method itself is
        checked by solve_ivp)."""
        for key in ("rtol", "atol"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ConfigError("must be a finite number > 0", key=key, value=v)
        if not (isinstance(self.max_step, int | float) and self.max_step > 0.0):
            raise ConfigError(
                "must be a number > 0 (inf: no limit)", key="max_step", value=self.max_step
            )

    def describe(self) -> str:
        extra = ""
        if self.implicit:
            extra = {
                "structural": ", Jacobian by compiled finite differences over its sparsity pattern",
                "scipy": ", scipy's finite-difference Jacobian with the sparsity pattern",
                "dense": ", scipy's dense finite-difference Jacobian",
            }[self.jacobian]
        return (
            f"scipy solve_ivp {self.method}, rtol {self.rtol:g}, atol {self.atol:g}{extra}, "
            "restarted at every breakpoint"
        )


#: Largest chain sub-step of the multirate RK4 steps inside :class:`ExponentialRK4` [s]
#: (RK4 is stable on the chains up to about 2.5e-4 s: docs/numerics.md).
CHAIN_STEP = 2.5e-4

#: Largest step of the multirate RK4 steps that replace an exponential step [s]: a step
#: recomputed for saturation (or shortened to a breakpoint) is taken as ceil(h /
#: FALLBACK_STEP) multirate steps, the setting of :class:`MultirateRK4` that is verified
#: (5 ms with 20 chain sub-steps; docs/numerics.md, "Exponential RK4").
FALLBACK_STEP = 0.005

#: Steps of :class:`ExponentialRK4` by name (``integrator.preset`` of a scenario): the
#: accuracy each gives on the case study is in docs/numerics.md. ``fast`` is 12.5 ms, not
#: 20 ms: at 20 ms the case study's closed loop is past the explicit part's stability
#: limit (docs/numerics.md, "The step's stability limit").
EXPONENTIAL_PRESETS = {"accurate": 0.0025, "default": 0.01, "fast": 0.0125}


@dataclass(frozen=True)
class ExponentialRK4:
    """Exponential Runge-Kutta of order 4 (Krogstad's ETDRK4) with the linear part of the
    thruster chains integrated exactly; the fast engine (docs/numerics.md, "Exponential
    RK4").

    The whole state is x' = L x + N(t, x): L is the linear part of the thruster chains with
    unsaturated armature voltage (motor, PID shaft-speed loop, G3 filter, load path,
    observer; block diagonal, one 14 x 14 block per thruster, zero on the vehicle and
    controller states); N is everything else, the vehicle, the adaptive law, the
    allocation, the thrust and, for the chains, their inputs (ideal shaft rate, ideal
    thrust) and the propeller load torque. Per step four evaluations of the whole
    right-hand side; the chains' part of each stage is e^{cLh} z plus phi-function
    matrices (precomputed once per run with ``scipy.linalg.expm``) times the chain inputs
    at the stages. On the vehicle and controller states (L = 0) the scheme is classical
    RK4.

    Voltage saturation makes the chain nonlinear and stiff in N (the back-calculation
    anti-windup term), which an explicit N cannot take at a step of milliseconds: a step
    in which any stage, or the step's end, finds an armature voltage above
    ``saturation_margin`` of its limit is recomputed by multirate RK4 steps
    (:class:`MultirateRK4`, chains sub-cycled ``substeps`` times) of at most
    ``fallback_step``, as are steps shortened to land on a breakpoint (a parameter jump,
    the final instant). Without full thrusters (no chains) the scheme is classical RK4 at
    ``dt``.

    Attributes
    ----------
    dt : float
        Step [s] (:data:`EXPONENTIAL_PRESETS` names three).
    substeps : int
        Chain sub-steps of each multirate RK4 step that replaces (a part of) a saturated or
        shortened step (even, >= 2); 0: chain steps of at most :data:`CHAIN_STEP`.
    saturation_margin : float
        Fraction of the armature voltage limit above which a step is recomputed (0, 1].
    fallback_step : float
        Largest step of the multirate RK4 steps that recompute a step [s]
        (:data:`FALLBACK_STEP`).
    """

    dt: float = 0.01
    substeps: int = 0
    saturation_margin: float = 0.9
    fallback_step: float = FALLBACK_STEP
    name: Literal["exponential_rk4"] = "exponential_rk4"

    def check(self) -> None:
        """Its fields, before a run: ConfigError naming the key (the fallback step first:
        :meth:`describe` and :attr:`chain_substeps` divide by it)."""
        if not (self.fallback_step > 0.0 and math.isfinite(self.fallback_step)):
            raise ConfigError(
                "must be a finite number > 0", key="fallback_step", value=self.fallback_step
            )
        _check_step(self.dt)
        _check_substeps(self.chain_substeps)
        if not 0.0 < self.saturation_margin <= 1.0:
            raise ConfigError(
                "must be in (0, 1]", key="saturation_margin", value=self.saturation_margin
            )

    @property
    def fallback_split(self) -> int:
        """Multirate RK4 steps per recomputed step of ``dt``: the fewest of at most
        ``fallback_step`` each."""
        return max(1, math.ceil(self.dt / self.fallback_step - 1e-9))

    @property
    def chain_substeps(self) -> int:
        """Chain sub-steps per multirate step: ``substeps``, or (0) the fewest even number
        with chain steps <= 0.25 ms."""
        if self.substeps:
            return self.substeps
        m = math.ceil(self.dt / self.fallback_split / CHAIN_STEP - 1e-9)
        return max(2, m + (m % 2))

    def describe(self) -> str:
        h = self.dt / self.fallback_split
        return (
            f"exponential RK4 (Krogstad), fixed step {self.dt:g} s, thruster chains' linear "
            "part exact; steps with an armature voltage above "
            f"{self.saturation_margin:g} of its limit, and steps shortened to a breakpoint, "
            f"by multirate RK4 steps of at most {h:g} s with chains sub-cycled at "
            f"{h / self.chain_substeps:g} s"
        )


Integrator = RK4 | MultirateRK4 | ExponentialRK4 | ScipyReference


@njit(cache=True)
def _finite_index(x: np.ndarray) -> int:
    """The first non-finite entry of x, or -1.

    Checked after every step, so first in one pass without an early exit that the
    compiler turns into SIMD (x - x is 0 for a finite x, nan for inf and nan; an or of
    booleans needs no reassociation of floating-point sums, which numba does not do
    without fastmath). The search for the index runs only when something is not finite."""
    bad = False
    for i in range(x.shape[0]):
        bad |= x[i] - x[i] != 0.0
    if not bad:
        return -1
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return i
    return -1


@njit(cache=True)
def _rk4_step(
    t: float,
    h: float,
    side: float,
    x: np.ndarray,
    ctx: Any,
    k: np.ndarray,
    xt: np.ndarray,
    out: np.ndarray,
) -> bool:
    """One RK4 step from (t, x) of size h into ``out``; k (4, n) and xt (n,) are workspace."""
    n = x.shape[0]
    if not system_rhs(t, side, x, ctx, k[0]):
        return False
    thrust_peak_here(t, ctx)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k[0, i]
    if not system_rhs(t + 0.5 * h, side, xt, ctx, k[1]):
        return False
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k[1, i]
    if not system_rhs(t + 0.5 * h, side, xt, ctx, k[2]):
        return False
    for i in range(n):
        xt[i] = x[i] + h * k[2, i]
    if not system_rhs(t + h, side, xt, ctx, k[3]):
        return False
    for i in range(n):
        out[i] = x[i] + h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    return True


@njit(cache=True)
def _chain_inputs(ctx: Any, u: np.ndarray) -> None:
    """Copy the chain inputs of the last right-hand-side evaluation: u (3, n) = ideal
    thrust, modelled inflow, true inflow."""
    sig = ctx.signals
    n_thr = u.shape[1]
    inflow_known = ctx.flags[F_INFLOW] == 1
    for i in range(n_thr):
        u[0, i] = sig[SIG_F + B_F_IDEAL * n_thr + i]
        va = sig[SIG_F + B_VA * n_thr + i]
        u[1, i] = va if inflow_known else 0.0
        u[2, i] = va


@njit(cache=True)
def _chain_sweep(
    t: float,
    z0: np.ndarray,
    h: float,
    m: int,
    u0: np.ndarray,
    um: np.ndarray,
    u1: np.ndarray,
    quadratic: bool,
    ctx: Any,
    z: np.ndarray,
    z_mid: np.ndarray,
    ws: np.ndarray,
    ut: np.ndarray,
) -> None:
    """Integrate the chains from z0 over one outer step of size h with m RK4 sub-steps,
    inputs u(theta) on theta in [0, 1]: the quadratic through (0, u0), (1/2, um), (1, u1)
    or (``quadratic`` False) linear u0 + theta um (um a slope per step). z: the end state;
    z_mid: the state at theta = 1/2; ws (5, nz) and ut (3, n_thr): workspace. The step
    starts at t: the quadratic sweep is the one the step keeps (the corrector), and its
    sub-steps' starts update the thrust-error running maximum when it is tracked."""
    ch, y, peak = ctx.chain.arrays, ctx.chain.y, ctx.chain.peak
    track = quadratic and ctx.flags[F_PEAK] == 1
    nz = z0.shape[0]
    n_thr = u0.shape[1]
    k = ws[0:4]
    zt = ws[4]
    for i in range(nz):
        z[i] = z0[i]
    hs = h / m
    for step in range(m):
        for stage in range(4):
            th = (step + (0.0 if stage == 0 else (0.5 if stage < 3 else 1.0))) / m
            if quadratic:
                l0 = 2.0 * (th - 0.5) * (th - 1.0)
                l1 = -4.0 * th * (th - 1.0)
                l2 = 2.0 * th * (th - 0.5)
                for a in range(3):
                    for i in range(n_thr):
                        ut[a, i] = l0 * u0[a, i] + l1 * um[a, i] + l2 * u1[a, i]
            else:
                for a in range(3):
                    for i in range(n_thr):
                        ut[a, i] = u0[a, i] + th * um[a, i]
            if stage == 0:
                src = z
            else:
                c = 0.5 * hs if stage < 3 else hs
                for i in range(nz):
                    zt[i] = z[i] + c * k[stage - 1, i]
                src = zt
            obs.chain_rhs(src, ut[0], ut[1], ut[2], ch, k[stage], y)
            if track and stage == 0:
                # the sub-step's start: a point of the chain's trajectory
                update_thrust_peak(t + th * h, n_thr, y[obs.Y_F], ut[0], peak)
        for i in range(nz):
            z[i] += hs / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
        if 2 * (step + 1) == m:
            for i in range(nz):
                z_mid[i] = z[i]


@njit(cache=True, inline="always")
def _peak_copy(peak: np.ndarray, src: int, dst: int) -> None:
    """Copy the rows (src, src + 1) of the thrust-error running maximum to (dst, dst + 1)."""
    for i in range(peak.shape[1]):
        peak[dst, i] = peak[src, i]
        peak[dst + 1, i] = peak[src + 1, i]


@njit(cache=True)
def _mr_step(
    t: float,
    h: float,
    side: float,
    x: np.ndarray,
    ctx: Any,
    m: int,
    hist: np.ndarray,
    k: np.ndarray,
    xt: np.ndarray,
    out: np.ndarray,
    ws: np.ndarray,
) -> bool:
    """One multirate RK4 step (:class:`MultirateRK4`). ``hist`` (3, 3, n): u at the previous
    step start, the current u0, and [0, 0, 0] = 1 when the previous one is valid, [0, 1, 0]
    its step. ``ws``: the multirate workspace of :func:`rk4_workspace` (every array of the
    step is a view into it: nothing is allocated)."""
    n = x.shape[0]
    c0 = ctx.flags[F_CHAIN]
    nz = n - c0
    n_thr = nz // obs.N_CHAIN
    z0 = x[c0:]
    cw = ws[0 : 5 * nz].reshape(5, nz)
    z_end = ws[5 * nz : 6 * nz]
    z_mid = ws[6 * nz : 7 * nz]
    q = 3 * n_thr
    o = 7 * nz
    u0 = ws[o : o + q].reshape(3, n_thr)
    um = ws[o + q : o + 2 * q].reshape(3, n_thr)
    u1 = ws[o + 2 * q : o + 3 * q].reshape(3, n_thr)
    slope = ws[o + 3 * q : o + 4 * q].reshape(3, n_thr)
    ut = ws[o + 4 * q : o + 5 * q].reshape(3, n_thr)
    if not system_rhs(t, side, x, ctx, k[0]):
        return False
    thrust_peak_here(t, ctx)
    _chain_inputs(ctx, u0)
    # predictor: u extrapolated linearly from the previous step
    for a in range(3):
        for i in range(n_thr):
            slope[a, i] = 0.0
    if hist[2, 0, 0] == 1.0:
        for a in range(3):
            for i in range(n_thr):
                slope[a, i] = (u0[a, i] - hist[0, a, i]) * h / hist[2, 1, 0]
    for a in range(3):
        for i in range(n_thr):
            hist[0, a, i] = u0[a, i]
    hist[2, 0, 0] = 1.0
    hist[2, 1, 0] = h
    # the flags as plain bools, not the literals False/True: one compiled _chain_sweep
    # instead of one per literal value
    linear = m < 0
    _chain_sweep(t, z0, h, m, u0, slope, u0, linear, ctx, z_end, z_mid, cw, ut)
    for it in range(2):
        for i in range(c0):
            xt[i] = x[i] + 0.5 * h * k[0, i]
        for i in range(nz):
            xt[c0 + i] = z_mid[i]
        if not system_rhs(t + 0.5 * h, side, xt, ctx, k[1]):
            return False
        _chain_inputs(ctx, um)
        for i in range(c0):
            xt[i] = x[i] + 0.5 * h * k[1, i]
        if not system_rhs(t + 0.5 * h, side, xt, ctx, k[2]):
            return False
        _chain_inputs(ctx, u1)
        for a in range(3):
            for i in range(n_thr):
                um[a, i] = 0.5 * (um[a, i] + u1[a, i])
        for i in range(c0):
            xt[i] = x[i] + h * k[2, i]
        for i in range(nz):
            xt[c0 + i] = z_end[i]
        if not system_rhs(t + h, side, xt, ctx, k[3]):
            return False
        if it == 1:
            break
        _chain_inputs(ctx, u1)
        # corrector: the chains again, inputs through the stage values
        _chain_sweep(t, z0, h, m, u0, um, u1, not linear, ctx, z_end, z_mid, cw, ut)
    for i in range(c0):
        out[i] = x[i] + h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    for i in range(nz):
        out[c0 + i] = z_end[i]
    return True


#: Chain inputs of the exponential step per thruster (rows of w): ideal shaft rate
#: n_ideal (the G3 filter's input), ideal thrust f_ideal (the load path's input) and the
#: propeller load torque Q (nonlinear in the shaft rate).
W_N_IDEAL, W_F_IDEAL, W_Q = range(3)
N_W = 3
#: The phi-function input matrices of :func:`exponential_arrays` (index into G).
G_A, G_B, G_C1, G_C2, G_W1, G_W23, G_W4 = range(7)


def chain_linear_part(ch: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The thruster chains as z' = L z + B w while no armature voltage saturates.

    Found by probing :func:`auvtrack.actuators.observer.chain_rhs` (so it is the model
    the engine integrates, not a second copy of it) with the propeller load removed
    (K_Q1 = K_Q2 = 0) and the voltage limit removed, where the chain is linear and
    homogeneous in (z, n_ideal, f_ideal): column j of L is the derivative at z = e_j with
    zero inputs; the n_ideal and f_ideal columns of B follow from two ideal thrusts (1 and
    4 N: n_ideal = sqrt(f / K_1) separates them); the load torque enters the shaft-rate
    equation alone, as -Q / J. tests/sim/test_exponential.py checks the identity
    chain_rhs = L z + B w on random unsaturated states.

    Returns
    -------
    L : (n, N_CHAIN, N_CHAIN) array
    B : (n, N_CHAIN, N_W) array
        Columns in the order of :data:`W_N_IDEAL`, :data:`W_F_IDEAL`, :data:`W_Q`.
    """
    p = ch[0].copy()
    p[:, motor.P_KQ1] = 0.0
    p[:, motor.P_KQ2] = 0.0
    p[:, motor.P_UMAX] = math.inf
    linear = (p, *ch[1:])
    n_thr = p.shape[0]
    nz = n_thr * obs.N_CHAIN
    out = np.zeros(nz)
    y = np.zeros((obs.N_Y, n_thr))
    zero = np.zeros(n_thr)
    lin = np.zeros((n_thr, obs.N_CHAIN, obs.N_CHAIN))
    for j in range(obs.N_CHAIN):
        z = np.zeros(nz)
        z[j :: obs.N_CHAIN] = 1.0
        obs.chain_rhs(z, zero, zero, zero, linear, out, y)
        lin[:, :, j] = out.reshape(n_thr, obs.N_CHAIN)
    probes = []
    for f in (1.0, 4.0):
        obs.chain_rhs(np.zeros(nz), np.full(n_thr, f), zero, zero, linear, out, y)
        probes.append((out.reshape(n_thr, obs.N_CHAIN).copy(), y[obs.Y_N_IDEAL].copy()))
    (o1, n1), (o4, n4) = probes
    det = (4.0 * n1 - n4)[:, None]
    b = np.zeros((n_thr, obs.N_CHAIN, N_W))
    b[:, :, W_N_IDEAL] = (4.0 * o1 - o4) / det
    b[:, :, W_F_IDEAL] = (n1[:, None] * o4 - n4[:, None] * o1) / det
    b[:, obs.C_PLANT + motor.X_N, W_Q] = -1.0 / p[:, motor.P_J]
    return lin, b


def phi_functions(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """phi_0(A) = e^A, phi_1(A), phi_2(A), phi_3(A), phi_k(z) = sum_i z^i / (i + k)!, from
    one matrix exponential: the first block row of exp([[A, I, 0, 0], [0, 0, I, 0],
    [0, 0, 0, I], [0, 0, 0, 0]]) is [phi_0(A), phi_1(A), phi_2(A), phi_3(A)] (Higham,
    Functions of Matrices, SIAM 2008, Theorem 10.11; A may be singular)."""
    m = a.shape[0]
    big = np.zeros((4 * m, 4 * m))
    big[:m, :m] = a
    for k in range(3):
        big[k * m : (k + 1) * m, (k + 1) * m : (k + 2) * m] = np.eye(m)
    e = expm(big)
    return e[:m, :m], e[:m, m : 2 * m], e[:m, 2 * m : 3 * m], e[:m, 3 * m :]


def exponential_arrays(
    ctx: Any, h: float, saturation_margin: float, fallback_split: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arrays of the exponential step of size h (:class:`ExponentialRK4`) for the
    chains of ``ctx`` (empty without full thrusters).

    With x' = L x + B w(t) on the chains, Krogstad's ETDRK4 (Krogstad, J. Comput. Phys.
    203, 2005; coefficients as in Hochbruck and Ostermann, Acta Numerica 19, 2010, Sec. 2.3)
    reads, for stages at 0, h/2, h/2, h with chain inputs w_1..w_4:

        z_2 = e^{Lh/2} z + h/2 phi_1(Lh/2) B w_1
        z_3 = z_2 + h phi_2(Lh/2) B (w_2 - w_1)
        z_4 = e^{Lh} z + h phi_1(Lh) B w_1 + 2h phi_2(Lh) B (w_3 - w_1)
        z+  = e^{Lh} z + h [(phi_1 - 3 phi_2 + 4 phi_3) B w_1
                            + (2 phi_2 - 4 phi_3) B (w_2 + w_3) + (4 phi_3 - phi_2) B w_4]

    (phi_k at Lh unless written). With L = 0 it is classical RK4.

    Returns
    -------
    (e^{Lh/2} (n, 14, 14), e^{Lh} (n, 14, 14), G (n, 7, 14, N_W),
    [saturation_margin, fallback_split])
        G holds the products with B in the order of :data:`G_A` .. :data:`G_W4`;
        ``fallback_split``: multirate steps per recomputed step of h
        (:attr:`ExponentialRK4.fallback_split`).
    """
    ch = ctx.chain.arrays
    n_thr = ch[0].shape[0]
    nc = obs.N_CHAIN
    e_half = np.zeros((n_thr, nc, nc))
    e_full = np.zeros((n_thr, nc, nc))
    g = np.zeros((n_thr, 7, nc, N_W))
    if n_thr:
        lin, b = chain_linear_part(ch)
        for i in range(n_thr):
            e_half[i], e_full[i], g[i] = _exponential_block(lin[i], b[i], h)
    return e_half, e_full, g, np.array([float(saturation_margin), float(fallback_split)])


_BLOCK_CACHE: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_BLOCK_CACHE_SIZE = 64


def _exponential_block(
    lin: np.ndarray, b: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """e^{Lh/2}, e^{Lh} and the seven input matrices of one chain, cached on (L, B, h):
    identical thrusters, and the runs of a campaign, share them."""
    key = lin.tobytes() + b.tobytes() + np.float64(h).tobytes()
    hit = _BLOCK_CACHE.get(key)
    if hit is not None:
        return hit
    q0, q1, q2, _ = phi_functions(0.5 * h * lin)
    f0, f1, f2, f3 = phi_functions(h * lin)
    mats = (
        0.5 * h * q1,
        h * q2,
        h * f1,
        2.0 * h * f2,
        h * (f1 - 3.0 * f2 + 4.0 * f3),
        h * (2.0 * f2 - 4.0 * f3),
        h * (4.0 * f3 - f2),
    )
    out = (q0, f0, np.stack([m @ b for m in mats]))
    if len(_BLOCK_CACHE) >= _BLOCK_CACHE_SIZE:
        _BLOCK_CACHE.pop(next(iter(_BLOCK_CACHE)))
    _BLOCK_CACHE[key] = out
    return out


def no_exponential() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``etd`` argument of :func:`rk4_run` for the other fixed-step integrators."""
    nc = obs.N_CHAIN
    return np.zeros((0, nc, nc)), np.zeros((0, nc, nc)), np.zeros((0, 7, nc, N_W)), np.ones(2)


@njit(cache=True)
def _etd_inputs(x: np.ndarray, ctx: Any, margin: float, w: np.ndarray) -> bool:
    """The chain inputs w (N_W, n) of the last right-hand-side evaluation, at x; True when
    an armature voltage is above ``margin`` of its limit there."""
    sig = ctx.signals
    p = ctx.chain.arrays[0]
    c0 = ctx.flags[F_CHAIN]
    n_thr = w.shape[1]
    near = False
    for i in range(n_thr):
        w[W_N_IDEAL, i] = sig[SIG_F + B_N_IDEAL * n_thr + i]
        w[W_F_IDEAL, i] = sig[SIG_F + B_F_IDEAL * n_thr + i]
        n = x[c0 + i * obs.N_CHAIN + obs.C_PLANT + motor.X_N]
        va = sig[SIG_F + B_VA * n_thr + i]
        w[W_Q, i] = motor.load_torque(n, va, p[i])
        u_a = sig[SIG_F + B_U_A * n_thr + i]
        if sig[SIG_F + B_SAT * n_thr + i] != 0.0 or abs(u_a) > margin * p[i, motor.P_UMAX]:
            near = True
    return near


@njit(cache=True, inline="always")
def _etd_chain(
    base: np.ndarray,
    g: np.ndarray,
    terms: int,
    i0: int,
    v0: np.ndarray,
    i1: int,
    v1: np.ndarray,
    i2: int,
    v2: np.ndarray,
    c0: int,
    out: np.ndarray,
) -> None:
    """out[c0:] = base + G[:, i0] v0 (+ G[:, i1] v1 (+ G[:, i2] v2)), ``terms`` of them.

    Inlined: its four call sites pass different literal ints, each of which would otherwise
    be compiled as a specialization of its own."""
    n_thr = g.shape[0]
    nc = obs.N_CHAIN
    for i in range(n_thr):
        for r in range(nc):
            s = base[i * nc + r]
            for j in range(N_W):
                s += g[i, i0, r, j] * v0[j, i]
                if terms > 1:
                    s += g[i, i1, r, j] * v1[j, i]
                if terms > 2:
                    s += g[i, i2, r, j] * v2[j, i]
            out[c0 + i * nc + r] = s


@njit(cache=True)
def _etd_step(
    t: float,
    h: float,
    side: float,
    x: np.ndarray,
    ctx: Any,
    etd: Any,
    have_k1: bool,
    k: np.ndarray,
    w: np.ndarray,
    xt: np.ndarray,
    ez: np.ndarray,
    out: np.ndarray,
) -> int:
    """One step of :class:`ExponentialRK4` from (t, x) into ``out``.

    ``have_k1``: k[0] and w[0] already hold the evaluation at (t, x) (the previous step's
    end). Workspaces: k (4, n), w (5, N_W, n_thr) (the last two rows for differences of
    inputs), xt (n,), ez (2, n_thr N_CHAIN). Returns 0 (done), 1 (the model cannot be
    evaluated) or 2 (an armature voltage is near or at its limit at a stage: nothing done,
    the caller takes a multirate step instead).
    """
    e_half, e_full, g, margin = etd
    c0 = ctx.flags[F_CHAIN]
    nc = obs.N_CHAIN
    n_thr = g.shape[0]
    mg = margin[0]
    if not have_k1:
        if not system_rhs(t, side, x, ctx, k[0]):
            return 1
        thrust_peak_here(t, ctx)
        if _etd_inputs(x, ctx, mg, w[0]):
            return 2
    # e^{Lh/2} z and e^{Lh} z
    for i in range(n_thr):
        o = c0 + i * nc
        for r in range(nc):
            s_half = 0.0
            s_full = 0.0
            for c in range(nc):
                s_half += e_half[i, r, c] * x[o + c]
                s_full += e_full[i, r, c] * x[o + c]
            ez[0, i * nc + r] = s_half
            ez[1, i * nc + r] = s_full
    dv = w[4]
    # stage 2 at t + h/2
    for i in range(c0):
        xt[i] = x[i] + 0.5 * h * k[0, i]
    _etd_chain(ez[0], g, 1, G_A, w[0], 0, w[0], 0, w[0], c0, xt)
    if not system_rhs(t + 0.5 * h, side, xt, ctx, k[1]):
        return 1
    if _etd_inputs(xt, ctx, mg, w[1]):
        return 2
    # stage 3 at t + h/2
    for i in range(c0):
        xt[i] = x[i] + 0.5 * h * k[1, i]
    for a in range(N_W):
        for i in range(n_thr):
            dv[a, i] = w[1, a, i] - w[0, a, i]
    _etd_chain(ez[0], g, 2, G_A, w[0], G_B, dv, 0, dv, c0, xt)
    if not system_rhs(t + 0.5 * h, side, xt, ctx, k[2]):
        return 1
    if _etd_inputs(xt, ctx, mg, w[2]):
        return 2
    # stage 4 at t + h
    for i in range(c0):
        xt[i] = x[i] + h * k[2, i]
    for a in range(N_W):
        for i in range(n_thr):
            dv[a, i] = w[2, a, i] - w[0, a, i]
    _etd_chain(ez[1], g, 2, G_C1, w[0], G_C2, dv, 0, dv, c0, xt)
    if not system_rhs(t + h, side, xt, ctx, k[3]):
        return 1
    if _etd_inputs(xt, ctx, mg, w[3]):
        return 2
    for i in range(c0):
        out[i] = x[i] + h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    for a in range(N_W):
        for i in range(n_thr):
            dv[a, i] = w[1, a, i] + w[2, a, i]
    _etd_chain(ez[1], g, 3, G_W1, w[0], G_W23, dv, G_W4, w[3], c0, out)
    return 0


def rk4_workspace(n: int, n_thrusters: int) -> tuple[np.ndarray, ...]:
    """The work arrays of :func:`rk4_run` for n states and ``n_thrusters`` thruster chains:
    x, x_next (n,), k (4, n), x_stage (n,), the multirate step's workspace (7 nz + 15
    n_thrusters, nz = N_CHAIN n_thrusters: chain stages, end and midpoint states, five
    (3, n_thrusters) input tables), chain inputs w (5, N_W, n_thrusters) and e^{Lh} z (2,
    n_thrusters N_CHAIN) (at least one thruster's worth, so that the arrays exist without
    chains too)."""
    m = max(1, n_thrusters)
    return (
        np.empty(n),
        np.empty(n),
        np.empty((4, n)),
        np.empty(n),
        np.empty(7 * m * obs.N_CHAIN + 15 * m),
        np.zeros((5, N_W, m)),
        np.zeros((2, m * obs.N_CHAIN)),
    )


@njit(cache=True)
def rk4_run(
    x0: np.ndarray,
    t0: float,
    dt: float,
    step_begin: int,
    step_end: int,
    n_steps: int,
    t_final: float,
    breaks: np.ndarray,
    log_every: int,
    ctx: Any,
    t_log: np.ndarray,
    x_log: np.ndarray,
    chain_substeps: int,
    hist: np.ndarray,
    etd: Any,
    counts: np.ndarray,
    work: Any,
) -> tuple[int, int, float, int, int]:
    """Integrate on the grid t0 + k dt (k = 0..n_steps, the last point moved to t_final),
    splitting a grid step at every breakpoint strictly inside it; log x at every
    ``log_every``-th grid point and at the end.

    Only the steps ``step_begin <= k < step_end`` are taken, starting from ``x0`` at the
    grid point ``step_begin`` (so a run can be taken in chunks, e.g. for a progress bar,
    with the same result bit for bit). x0 is logged first when ``step_begin == 0``.
    :func:`~auvtrack.sim.loop.system_check` is called after every step.

    ``chain_substeps`` > 0: the multirate step of :class:`MultirateRK4` with that many chain
    sub-steps (``hist`` (3, 3, n_thrusters) carries the chain inputs between calls). With
    ``etd`` non-empty (:func:`exponential_arrays` for the step ``dt``): the step of
    :class:`ExponentialRK4`, falling back to multirate steps where a voltage saturates and
    on steps shortened to a breakpoint: a step of h is then taken as ceil(h / dt
    fallback_split) multirate steps (``etd[3][1]``). ``counts`` (4,) int64 receives the
    number of exponential steps, of steps recomputed for saturation, of shortened steps,
    and of the multirate steps these took. ``work``: :func:`rk4_workspace`.

    Every array argument is borrowed (:func:`auvtrack.sim.borrow.borrow`) at the top: the
    caller owns them for the call, and the step functions and the right-hand side below
    then update no reference counts.

    Returns
    -------
    status, n_logged, t_stop, bad_index, n_substeps
        ``bad_index`` is the first non-finite state component (or -1).
    """
    x0, breaks, ctx, t_log, x_log, hist, etd, counts = borrow(
        (x0, breaks, ctx, t_log, x_log, hist, etd, counts)
    )
    x, xn, k, xt, ws, w, ez = borrow(work)
    peak = ctx.chain.peak
    n = x0.shape[0]
    for i in range(n):
        x[i] = x0[i]
    use_etd = etd[1].shape[0] > 0
    # False, typed as a plain bool: a literal False argument would make numba compile a
    # second specialization of _etd_step (numba compiles a callee once per literal value)
    have_k1 = n_steps < 0
    t = t0 + step_begin * dt if step_begin > 0 else t0
    n_log = 0
    if step_begin == 0:
        t_log[0] = t0
        for i in range(n):
            x_log[0, i] = x[i]
        n_log = 1
    nb = breaks.shape[0]
    b = 0
    while b < nb and breaks[b] <= t + 1e-12 * max(1.0, abs(t)):
        b += 1
    substeps = 0
    for step in range(step_begin, step_end):
        t_next = t0 + (step + 1) * dt
        if step == n_steps - 1:
            t_next = t_final
        while True:
            t_end = t_next
            if b < nb and breaks[b] < t_next - 1e-12 * max(1.0, abs(t_next)):
                t_end = breaks[b]
            h = t_end - t
            if h > 0.0:
                side = t + 0.5 * h
                if use_etd:
                    code = 2
                    # what an exponential step redone in multirate steps evaluated does
                    # not count for the thrust-error running maximum: kept to restore
                    _peak_copy(peak, PK_ABS, PK_SAVED_ABS)
                    if abs(h - dt) <= 1e-9 * dt:
                        code = _etd_step(t, h, side, x, ctx, etd, have_k1, k, w, xt, ez, xn)
                        if code == 0:
                            # the end, evaluated once for the check and the next step's k1
                            # (valid there unless a breakpoint changes the side)
                            have_k1 = system_rhs(t_end, side, xn, ctx, k[0])
                            if have_k1:
                                thrust_peak_here(t_end, ctx)
                            if have_k1 and _etd_inputs(xn, ctx, etd[3][0], w[0]):
                                code = 2
                            have_k1 = have_k1 and code == 0 and t_end == t_next
                    if code == 2:
                        _peak_copy(peak, PK_SAVED_ABS, PK_ABS)
                        counts[1 if abs(h - dt) <= 1e-9 * dt else 2] += 1
                        hist[2, 0, 0] = 0.0
                        # in multirate steps of at most dt / fallback_split, all on this
                        # step's side of any breakpoint
                        n_mr = max(1, math.ceil(etd[3][1] * h / dt - 1e-9))
                        h_mr = h / n_mr
                        for j in range(n_mr):
                            t_j = t + j * h_mr
                            h_j = h_mr if j < n_mr - 1 else t_end - t_j
                            ok = _mr_step(
                                t_j, h_j, side, x, ctx, chain_substeps, hist, k, xt, xn, ws
                            )
                            if not ok or j == n_mr - 1:
                                break
                            for i in range(n):
                                x[i] = xn[i]
                        counts[3] += n_mr
                        have_k1 = False
                    else:
                        counts[0] += 1
                        ok = code == 0
                elif chain_substeps > 0:
                    ok = _mr_step(t, h, side, x, ctx, chain_substeps, hist, k, xt, xn, ws)
                else:
                    ok = _rk4_step(t, h, side, x, ctx, k, xt, xn)
                substeps += 1
                if not ok:
                    return MODEL_FAILED, n_log, t, -1, substeps
                bad = _finite_index(xn)
                if bad >= 0:
                    return NONFINITE, n_log, t_end, bad, substeps
                for i in range(n):
                    x[i] = xn[i]
                st = system_check(x, ctx)
                if st != OK:
                    return st, n_log, t_end, -1, substeps
                # the observer-based fault detector (off: nothing); a report changes the
                # allocation at t_end, which the next step then sees as a breakpoint
                if detector_step(t_end, x, ctx):
                    have_k1 = False
                    hist[2, 0, 0] = 0.0
            t = t_end
            if t_end == t_next:
                break
            b += 1
            # the chain inputs' slope changes at a jump: no extrapolation across it
            hist[2, 0, 0] = 0.0
        # snap onto the grid to avoid drift
        t = t_next
        while b < nb and breaks[b] <= t + 1e-12 * max(1.0, abs(t)):
            b += 1
            have_k1 = False  # a jump at the grid point: the next step sees its other side
        if (step + 1) % log_every == 0 or step == n_steps - 1:
            t_log[n_log] = t
            # element by element: a slice assignment compiles numba's broadcast checks and
            # their error messages (about 4 s of the first compile)
            for i in range(n):
                x_log[n_log, i] = x[i]
            n_log += 1
    return OK, n_log, t, -1, substeps


@njit(cache=True)
def _probe_pattern(
    t: float, side: float, x: np.ndarray, ctx: Any, rel_step: float, pattern: np.ndarray
) -> bool:
    """Mark in ``pattern`` (n, n) every (i, j) where perturbing x_j by
    ``rel_step * max(1, |x_j|)`` changes x'_i at (t, x) by anything (compared bit for bit);
    False when the model cannot be evaluated there."""
    n = x.shape[0]
    f0 = np.zeros(n)
    f1 = np.zeros(n)
    xp = x.copy()
    if not system_rhs(t, side, x, ctx, f0):
        return False
    for j in range(n):
        xp[j] = x[j] + rel_step * max(1.0, abs(x[j]))
        f1[:] = 0.0
        if not system_rhs(t, side, xp, ctx, f1):
            return False
        for i in range(n):
            if f1[i] != f0[i]:
                pattern[i, j] = True
        xp[j] = x[j]
    return True


#: Relative spreads of the random probe states of :func:`jacobian_sparsity` around the run's
#: initial state: (vehicle and controller states, thruster chain states). The run starts
#: consistent (chains in steady state); small spreads keep the armature voltages in their
#: linear range, large ones saturate them and the allocation, so both sides of every
#: saturation are visited.
PROBE_SCALES = tuple((s_vc, s_ch) for s_vc in (1e-3, 1e-1, 1.0) for s_ch in (0.0, 1e-3, 1.0))

_SPARSITY_CACHE: dict[int, tuple[Any, sparse.csc_matrix, np.ndarray]] = {}
_SPARSITY_CACHE_SIZE = 8


def jacobian_sparsity(
    x0: np.ndarray, t0: float, t_end: float, ctx: Any, seed: int = 0
) -> sparse.csc_matrix:
    """Sparsity pattern of the Jacobian d(x')/dx of the whole closed loop, as found by
    probing the compiled right-hand side, cached per context.

    The pattern is that of the model's structure (which state enters which derivative):
    vehicle (12), controller (adaptive law 612 or PID 6) and, with full thrusters, the
    chains (:data:`~auvtrack.actuators.observer.N_CHAIN` per thruster). It is found
    without symbolic differentiation:

    1. at each probe state every state is perturbed in turn by 1e-6 relative and every
       derivative that changes at all (bit for bit) marks an entry; the pattern is the
       union over the probe states: x0, and x0 + s (1 + |x0|) w with w standard normal
       (fixed seed) and the spreads s of :data:`PROBE_SCALES`, chosen apart for the chains
       and for the other states, at times spread over [t0, t_end];
    2. the thrusters share one structure (the same chain, fed by their row of the
       allocation and their inflow), so the rows of every chain are made the union over
       the thrusters: a thruster whose thrust the allocation pins at its limit at a probe
       (it then reads nothing) still gets the entries the others show.

    Dependencies that exist only on one side of a saturation (armature voltage,
    allocation, PID anti-windup) are found at the probes on that side. Entries missed at
    every probe are at the level of rounding (cancellations such as R^T K_p R = K_p for
    a scalar K_p), and tests/sim/test_engine_verification.py checks that along a
    saturating run. A superset is harmless for the implicit methods (a finite-difference
    Jacobian with more entries); a missing entry only slows their Newton iterations and
    cannot move the accepted solution beyond the tolerances.

    Parameters
    ----------
    x0 : (n,) array
        The run's initial state.
    t0, t_end : float
        The interval of the run [s].
    ctx : tuple
        The run's context (:func:`auvtrack.sim.loop.make_context`).
    seed : int
        Seed of the probe states.

    Returns
    -------
    scipy.sparse.csc_matrix
        (n, n), int8, 1 where x'_i depends on x_j.
    """
    from scipy import sparse

    hit = _SPARSITY_CACHE.get(id(ctx))
    if hit is not None and hit[0] is ctx and hit[1].shape[0] == x0.shape[0]:
        return hit[1]
    n = x0.shape[0]
    x0 = np.asarray(x0, dtype=float)
    c0 = int(ctx.flags[F_CHAIN])
    rng = np.random.default_rng(seed)
    pattern = np.zeros((n, n), dtype=np.bool_)
    times = np.linspace(t0, t_end, len(PROBE_SCALES) + 3)[1:-1]
    spreads = [(0.0, 0.0), *PROBE_SCALES]
    for (s_vc, s_ch), t in zip(spreads, times, strict=True):
        scale = np.full(n, s_vc)
        scale[c0:] = s_ch
        x = x0 + scale * (1.0 + np.abs(x0)) * rng.standard_normal(n)
        x[4] = min(max(x[4], -1.0), 1.0)  # pitch off the Euler singularity [rad]
        # (the workspaces in ctx are overwritten by every evaluation: no state is left)
        if not _probe_pattern(float(t), float(t), x, ctx, 1e-3, pattern):
            raise ValueError(f"the model cannot be evaluated at the probe state at t = {t:g} s")
    n_thr = (n - c0) // obs.N_CHAIN
    if n_thr > 0:
        rows = pattern[c0:].reshape(n_thr, obs.N_CHAIN, n)
        outside = rows[:, :, :c0].any(axis=0)
        own = np.stack(
            [rows[i, :, c0 + i * obs.N_CHAIN : c0 + (i + 1) * obs.N_CHAIN] for i in range(n_thr)]
        ).any(axis=0)
        for i in range(n_thr):
            r = slice(c0 + i * obs.N_CHAIN, c0 + (i + 1) * obs.N_CHAIN)
            pattern[r, :c0] |= outside
            pattern[r, r] |= own
    result = sparse.csc_matrix(pattern.astype(np.int8))
    result.sort_indices()
    if len(_SPARSITY_CACHE) >= _SPARSITY_CACHE_SIZE:
        _SPARSITY_CACHE.pop(next(iter(_SPARSITY_CACHE)))
    _SPARSITY_CACHE[id(ctx)] = (ctx, result, column_groups(result))
    return result


def sparse_jacobian(
    t: float, side: float, x: np.ndarray, ctx: Any, pattern: sparse.csc_matrix
) -> sparse.csc_matrix:
    """d(x')/dx at (t, x) by forward differences over the columns groups of ``pattern``
    (:func:`jacobian_sparsity` of the same ``ctx``), computed in the compiled kernel.

    The step of column j is sqrt(eps) max(1, |x_j|), fixed: unlike scipy's adaptive
    finite differences it cannot run away on columns that are locally zero.
    """
    from scipy import sparse

    hit = _SPARSITY_CACHE.get(id(ctx))
    if hit is not None and hit[0] is ctx and hit[1] is pattern:
        groups = hit[2]
    else:
        groups = column_groups(pattern)
    data = np.zeros(pattern.nnz)
    x = np.ascontiguousarray(x, dtype=float)
    indptr = pattern.indptr.astype(np.int64)
    indices = pattern.indices.astype(np.int64)
    if not _fd_jacobian(t, side, x, ctx, indptr, indices, groups, int(groups.max()) + 1, data):
        data[:] = np.nan
    return sparse.csc_matrix((data, indices, indptr), shape=pattern.shape)


def column_groups(pattern: sparse.csc_matrix) -> np.ndarray:
    """Groups of structurally orthogonal columns (no two share a row), greedily in column
    order (Curtis, Powell and Reid, J. Inst. Maths Applics 13, 1974): columns of one group
    are perturbed together in one evaluation of a finite-difference Jacobian.

    Returns
    -------
    (n,) int array
        The group of each column, 0 .. n_groups - 1.
    """
    n_rows, n = pattern.shape
    indptr, indices = pattern.indptr, pattern.indices
    used = np.zeros((0, n_rows), dtype=np.bool_)
    groups = np.empty(n, dtype=np.int64)
    for j in range(n):
        rows = indices[indptr[j] : indptr[j + 1]]
        free = np.flatnonzero(~np.any(used[:, rows], axis=1)) if rows.size else np.arange(1)
        if free.size and free[0] < used.shape[0]:
            g = int(free[0])
        else:
            g = used.shape[0]
            used = np.vstack([used, np.zeros((1, n_rows), dtype=np.bool_)])
        used[g, rows] = True
        groups[j] = g
    return groups


@njit(cache=True)
def _fd_jacobian(
    t: float,
    side: float,
    x: np.ndarray,
    ctx: Any,
    indptr: np.ndarray,
    indices: np.ndarray,
    groups: np.ndarray,
    n_groups: int,
    data: np.ndarray,
) -> bool:
    """Forward-difference Jacobian on a sparsity pattern (CSC ``indptr``, ``indices``) into
    ``data``: one evaluation per column group, step sqrt(eps) max(1, |x_j|)."""
    n = x.shape[0]
    f0 = np.zeros(n)
    f1 = np.zeros(n)
    xp = x.copy()
    h = np.empty(n)
    if not system_rhs(t, side, x, ctx, f0):
        return False
    for j in range(n):
        h[j] = 1.4901161193847656e-08 * max(1.0, abs(x[j]))
        h[j] = (x[j] + h[j]) - x[j]  # exactly representable
    for g in range(n_groups):
        for j in range(n):
            xp[j] = x[j] + h[j] if groups[j] == g else x[j]
        f1[:] = 0.0
        if not system_rhs(t, side, xp, ctx, f1):
            return False
        for j in range(n):
            if groups[j] == g:
                for k in range(indptr[j], indptr[j + 1]):
                    i = indices[k]
                    data[k] = (f1[i] - f0[i]) / h[j]
    return True


@dataclass
class ScipyOutcome:
    status: int
    t: np.ndarray
    x: np.ndarray
    t_stop: float
    bad_index: int
    nfev: int
    njev: int
    nlu: int
    message: str


def solve_ivp_run(
    x0: np.ndarray,
    t0: float,
    t_end: float,
    breaks: np.ndarray,
    t_eval: np.ndarray,
    ctx: Any,
    method: ScipyReference,
) -> ScipyOutcome:
    """Integrate with ``solve_ivp`` segment by segment between breakpoints.

    The right-hand side is the same compiled function the RK4 kernel uses, called from
    Python. Outputs are the values at ``t_eval`` (from the dense output of the steps). The
    implicit methods get a Jacobian built on the structural sparsity pattern
    (:func:`jacobian_sparsity`, found once per context), as ``method.jacobian`` says.
    """
    from scipy.integrate import solve_ivp

    n = x0.shape[0]
    pattern = None
    if method.implicit and method.jacobian != "dense":
        pattern = jacobian_sparsity(x0, t0, t_end, ctx)
    edges = [t0, *[float(b) for b in breaks if t0 < b < t_end], t_end]
    x = np.asarray(x0, dtype=float).copy()
    xs = np.full((t_eval.shape[0], n), np.nan)
    nfev = njev = nlu = 0
    out = np.empty(n)
    failed: list[int] = []
    last_t = [t0]
    for a, b in itertools.pairwise(edges):
        side = 0.5 * (a + b)

        def fun(t: float, y: np.ndarray, side: float = side) -> np.ndarray:
            last_t[0] = t
            if not system_rhs(t, side, y, ctx, out):
                failed.append(1)
                return np.full(n, np.nan)
            return out.copy()

        options: dict[str, Any] = {}
        if pattern is not None and method.jacobian == "scipy":
            options["jac_sparsity"] = pattern
        elif pattern is not None:

            def jac(
                t: float,
                y: np.ndarray,
                side: float = side,
                pattern: sparse.csc_matrix = pattern,
            ) -> sparse.csc_matrix:
                return sparse_jacobian(t, side, y, ctx, pattern)

            options["jac"] = jac

        # the log points of this segment, and its end (the next segment's start): values
        # from each step's dense output as the solver passes them, nothing else is kept
        # (dense_output=True would hold every step's interpolant, gigabytes over a mission)
        idx = np.flatnonzero((t_eval >= a) & ((t_eval < b) | ((b == t_end) & (t_eval <= b))))
        t_seg = t_eval[idx]
        t_req = t_seg if t_seg.size and t_seg[-1] == b else np.append(t_seg, b)
        sol = solve_ivp(
            fun,
            (a, b),
            x,
            method=method.method,
            rtol=method.rtol,
            atol=method.atol,
            max_step=method.max_step,
            t_eval=t_req,
            **options,
        )
        nfev += sol.nfev
        njev += sol.njev
        nlu += sol.nlu
        reached = min(sol.t.shape[0], idx.size)
        xs[idx[:reached]] = sol.y[:, :reached].T
        if failed:
            return ScipyOutcome(
                MODEL_FAILED, t_eval, xs, a, -1, nfev, njev, nlu, "model could not be evaluated"
            )
        if sol.status != 0:
            t_fail = float(last_t[0])  # the last instant the solver evaluated
            return ScipyOutcome(NONFINITE, t_eval, xs, t_fail, -1, nfev, njev, nlu, sol.message)
        x = sol.y[:, -1].copy()
        bad = int(np.argmax(~np.isfinite(x))) if not np.all(np.isfinite(x)) else -1
        if bad >= 0:
            return ScipyOutcome(NONFINITE, t_eval, xs, b, bad, nfev, njev, nlu, "non-finite state")
        st = system_check(x, ctx)
        if st != OK:
            return ScipyOutcome(st, t_eval, xs, b, -1, nfev, njev, nlu, "check failed")
    return ScipyOutcome(OK, t_eval, xs, t_end, -1, nfev, njev, nlu, "")
