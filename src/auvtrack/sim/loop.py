"""The one explicit loop: the right-hand side of the whole simulated system.

``system_rhs(t, side, x, ctx, out)`` wires every signal of a run in one place. For the
open-loop plant of this release: thrust schedule ``tau_t`` and cable schedule ``tau_c``
(body frame), current ``vc_n`` (NED) -> vehicle (paper eqs. (1)-(2)). The integrators call
these two functions as compiled globals (numba caches them on disk; functions passed as
arguments would defeat the cache).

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
=====  ====================================================================
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.environment import current_at
from auvtrack.dynamics.schedules import PackedSchedule, schedule_value

EULER = 0
QUATERNION = 1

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
) -> tuple[Any, ...]:
    """The ``ctx`` tuple of :func:`system_rhs` (layout in the module docstring)."""
    return (
        np.array([attitude], dtype=np.int64),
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
    )


@njit(cache=True)
def system_rhs(t: float, side: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> bool:
    """x' of the whole system at (t, x); False when the model cannot be evaluated."""
    flags, vs, ts, cs, cgrid, cvals, ws_p, tau_t, tau_c, vc_n, _ = ctx
    schedule_value(t, side, ts[0], ts[1], ts[2], ts[3], ts[4], ts[5], ts[6], tau_t)
    schedule_value(t, side, cs[0], cs[1], cs[2], cs[3], cs[4], cs[5], cs[6], tau_c)
    current_at(t, cgrid, cvals, vc_n)
    if flags[0] == EULER:
        return mdl.plant_rhs_euler(t, side, x, tau_t, tau_c, vc_n, vs, ws_p, out)
    return mdl.plant_rhs_quaternion(t, side, x, tau_t, tau_c, vc_n, vs, ws_p, out)


@njit(cache=True)
def system_check(x: np.ndarray, ctx: Any) -> int:
    """Called after every accepted step: a non-zero status stops the run."""
    if ctx[0][0] == EULER and abs(math.cos(x[4])) < ctx[10][0]:
        return SINGULAR_ATTITUDE
    return OK
