"""The one explicit loop: the right-hand side of the whole simulated system.

``system_rhs(t, side, x, ctx, out)`` wires every signal of a run in one place:
reference ``eta_r`` (and its derivatives) -> controller (``tau_t``; the speed-gradient law
of paper Section 3 with its adaptive matrices U in the state) or the open-loop thrust
schedule -> vehicle (paper eqs. (1)-(2)) with cable force ``tau_c`` (body frame) and current
``vc_n`` (NED). Actuators are ideal in this release: the vehicle receives tau_t. The
integrators call these two functions as compiled globals (numba caches them on disk;
functions passed as arguments would defeat the cache).

``ctx`` is a tuple of arrays with a fixed layout (see :func:`make_context`):

=====  ====================================================================
index  content
=====  ====================================================================
0      flags (int64): [attitude (0 Euler, 1 quaternion)]
1      vehicle parameter schedule (PackedSchedule.arrays)
2      thrust wrench schedule
3      cable wrench schedule
4, 5   current grid [t0, dt] and values (n, 3)
6-9    workspaces p (N_P), tau_t (6), tau_c (6), vc_n (3)
10     limits (float): [cos of the pitch limit]
11     reference segment table (breaks, coef, sinp) (guidance.reference)
12     controller gains (K_p, K_v, Gamma (17, 6, 6), adapt (17,), sigma (17,))
13     controller workspaces: reference derivatives (4, 6), known current v_c (6,)
=====  ====================================================================

flags[1] selects the controller: 0 none (open-loop thrust schedule), 1 speed gradient.
State: x = [eta (6), v (6)] (Euler) or [p (3), q (4), v (6)] (quaternion); with the speed
gradient law x = [eta (6), v (6), U_1..U_17 (17 x 36, row-major)].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from auvtrack.control.speed_gradient import speed_gradient
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.environment import current_at
from auvtrack.dynamics.schedules import PackedSchedule, schedule_value
from auvtrack.guidance.reference import reference_eval

EULER = 0
QUATERNION = 1

OPEN_LOOP = 0
SPEED_GRADIENT = 1

#: Index of the first adaptive state in x for the speed-gradient closed loop.
U_OFFSET = 12
N_ADAPTIVE = 17 * 36

OK = 0
NONFINITE = 1
MODEL_FAILED = 2
SINGULAR_ATTITUDE = 3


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
    vc_known_b: np.ndarray | None = None,
) -> tuple[Any, ...]:
    """The ``ctx`` tuple of :func:`system_rhs` (layout in the module docstring)."""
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
    ref = tuple(np.ascontiguousarray(a, dtype=float).copy() for a in reference)
    return (
        np.array([attitude, controller], dtype=np.int64),
        vehicle.arrays,
        thrust.arrays,
        cable.arrays,
        current_grid,
        current_values,
        np.empty(mdl.N_P),
        np.empty(6),
        np.empty(6),
        np.empty(3),
        np.array([cos_pitch_limit]),
        ref,
        tuple(np.ascontiguousarray(a, dtype=float) for a in gains),
        (np.zeros((4, 6)), np.zeros(6) if vc_known_b is None else np.asarray(vc_known_b, float)),
    )


@njit(cache=True)
def system_rhs(t: float, side: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> bool:
    """x' of the whole system at (t, x); False when the model cannot be evaluated."""
    flags, vs, ts, cs, cgrid, cvals, ws_p, tau_t, tau_c, vc_n, _, rt, gn, cw = ctx
    schedule_value(t, side, cs[0], cs[1], cs[2], cs[3], cs[4], cs[5], cs[6], tau_c)
    current_at(t, cgrid, cvals, vc_n)
    if flags[1] == SPEED_GRADIENT:
        eta_r = cw[0]
        reference_eval(t, rt[0], rt[1], rt[2], eta_r)
        speed_gradient(
            x[0:6],
            x[6:12],
            eta_r,
            x[U_OFFSET:],
            gn[0],
            gn[1],
            gn[2],
            gn[3],
            gn[4],
            cw[1],
            tau_t,
            out[U_OFFSET:],
        )
        return mdl.plant_rhs_euler(t, side, x[0:12], tau_t, tau_c, vc_n, vs, ws_p, out[0:12])
    schedule_value(t, side, ts[0], ts[1], ts[2], ts[3], ts[4], ts[5], ts[6], tau_t)
    if flags[0] == EULER:
        return mdl.plant_rhs_euler(t, side, x, tau_t, tau_c, vc_n, vs, ws_p, out)
    return mdl.plant_rhs_quaternion(t, side, x, tau_t, tau_c, vc_n, vs, ws_p, out)


@njit(cache=True)
def system_check(x: np.ndarray, ctx: Any) -> int:
    """Called after every accepted step: a non-zero status stops the run."""
    if ctx[0][0] == EULER and abs(math.cos(x[4])) < ctx[10][0]:
        return SINGULAR_ATTITUDE
    return OK
