"""Path primitives: hold, straight legs, transitions, waypoint splines, helix, lawnmower.

Every primitive returns a :class:`~auvtrack.guidance.reference.Reference` (a segment table of
polynomials in local time plus at most one sinusoid per segment and DOF), so any of them can
be evaluated by the compiled :func:`~auvtrack.guidance.reference.reference_eval`. All poses
are eta = [x, y, z, phi, theta, psi]: NED position [m], Euler angles zyx [rad]; yaw is never
wrapped inside a path.

Smoothness. Theorem 1 of the paper asks for bounded, continuous eta_r and v_r; the
controller (eq. (10) and d = v_virt', controller-derivation note) also uses eta_r''. Every
primitive is therefore at least C2 (position, velocity and acceleration continuous); the
ones meant to start or end a path do so at rest (zero velocity and acceleration), so that
they can be joined with :func:`~auvtrack.guidance.reference.concatenate`.

=================  ==========================================================  ========
primitive          shape                                                       degree
=================  ==========================================================  ========
:func:`hold`       constant pose                                               0
:func:`straight`   rest-to-rest line in 6 DOF: minimum-jerk quintic, or        5 / 6
                   smooth speed ramp, cruise, smooth ramp down
:func:`transition` Hermite from one (pose, rate, acc, jerk) to another         7
:func:`waypoint_spline`  C4 quintic spline through waypoints, v = a = 0 at       5
                   the ends and at stops
:func:`helix`      constant-rate helix (sinusoids) with Hermite lead-in/out    7 + sin
:func:`lawnmower`  survey lanes (cruise profile) joined by rest-to-rest turns  6
=================  ==========================================================  ========

References: minimum-jerk profile, Flash & Hogan (1985), J. Neurosci. 5(7), eq. (2);
quintic interpolating splines, de Boor (2001), *A Practical Guide to Splines*, ch. XIII
(the C4 spline of degree 5 with knots at the data sites; its clamped end conditions here
are v = a = 0).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.polynomial import Polynomial

from auvtrack.guidance.reference import N_COEF, N_DOF, Reference, concatenate, segment_state

ArrayLike = Sequence[float] | np.ndarray


def _pose(pose: ArrayLike, what: str = "pose") -> np.ndarray:
    p = np.asarray(pose, dtype=float).reshape(-1)
    if p.shape != (N_DOF,):
        raise ValueError(f"{what} must have 6 entries [x, y, z, phi, theta, psi], got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} must be finite")
    return p


def _positive(value: float, what: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{what} must be a positive finite number, got {value!r}")
    return v


def _one_segment(
    t0: float, duration: float, coef: np.ndarray, sinp: np.ndarray | None = None
) -> Reference:
    c = np.zeros((1, N_DOF, N_COEF))
    c[0, :, : coef.shape[1]] = coef
    s = np.zeros((1, N_DOF, 3)) if sinp is None else sinp.reshape(1, N_DOF, 3)
    return Reference(np.array([t0, t0 + duration]), c, s)


# --------------------------------------------------------------------------------------
# Hermite interpolation (the building block of straight legs, transitions and splines)
# --------------------------------------------------------------------------------------


def hermite_coefficients(h: float, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Coefficients of the polynomial of degree 2m - 1 matching m derivatives at both ends.

    Parameters
    ----------
    h : float
        Segment duration [s], > 0.
    left, right : (m, n) float
        Derivatives 0..m-1 (value, rate, ...) of n channels at tau = 0 and tau = h, in the
        channel's unit per s**r.

    Returns
    -------
    (n, 2m) float
        c[:, j] multiplies tau**j (local time [s]).

    Notes
    -----
    Solved in the normalised time s = tau / h, where the system matrix depends only on m
    (well conditioned for any h), then scaled back: c_j = b_j / h**j.
    """
    left = np.atleast_2d(np.asarray(left, dtype=float))
    right = np.atleast_2d(np.asarray(right, dtype=float))
    m, n = left.shape
    fact = np.array([math.factorial(r) for r in range(m)], dtype=float)
    hr = h ** np.arange(m, dtype=float)
    b = np.zeros((2 * m, n))
    b[:m] = (left * hr[:, None]) / fact[:, None]
    # rows: derivative r at s = 1; columns: unknown b_m .. b_{2m-1}
    a = np.zeros((m, m))
    rhs = right * hr[:, None]
    for r in range(m):
        for j in range(2 * m):
            if j < r:
                continue
            c = math.factorial(j) / math.factorial(j - r)
            if j < m:
                rhs[r] -= c * b[j]
            else:
                a[r, j - m] = c
    b[m:] = np.linalg.solve(a, rhs)
    return (b / (h ** np.arange(2 * m, dtype=float))[:, None]).T


def _quintic_map(h: float) -> np.ndarray:
    """(6, 6) matrix taking [p0, v0, a0, p1, v1, a1] to quintic coefficients c0..c5."""
    eye = np.eye(6)
    return hermite_coefficients(h, eye[:3], eye[3:]).T


# --------------------------------------------------------------------------------------
# Primitives
# --------------------------------------------------------------------------------------


def hold(pose: ArrayLike, duration: float, *, t_start: float = 0.0) -> Reference:
    """Hover: hold ``pose`` for ``duration`` seconds.

    Parameters
    ----------
    pose : (6,) float
        [x, y, z] NED [m], [phi, theta, psi] [rad].
    duration : float
        [s], > 0.
    t_start : float
        Start time [s].
    """
    p = _pose(pose)
    return _one_segment(float(t_start), _positive(duration, "duration"), p[:, None])


def minimum_jerk_profile(duration: float) -> np.ndarray:
    """Coefficients (6,) of s(tau) = 10 x^3 - 15 x^4 + 6 x^5, x = tau / T, from 0 to 1.

    The rest-to-rest profile that minimises the integral of the squared jerk (Flash &
    Hogan 1985, eq. (2)); peak rate 1.875 / T at the midpoint, peak acceleration
    10 / sqrt(3) / T**2 (about 5.774 / T**2) at x = 1/2 -+ sqrt(3)/6.
    """
    t = _positive(duration, "duration")
    return np.array([0.0, 0.0, 0.0, 10.0 / t**3, -15.0 / t**4, 6.0 / t**5])


def _ramp_up(ramp: float, v_c: float) -> Polynomial:
    """s(tau) on [0, Ta] with s' = v_c (10 x^3 - 15 x^4 + 6 x^5), x = tau / Ta, s(0) = 0."""
    return Polynomial([0, 0, 0, 0, 2.5 * v_c / ramp**3, -3.0 * v_c / ramp**4, v_c / ramp**5])


def straight(
    start: ArrayLike,
    end: ArrayLike,
    duration: float,
    *,
    ramp_time: float | None = None,
    t_start: float = 0.0,
) -> Reference:
    """A rest-to-rest straight leg in all six DOF: eta_r = start + (end - start) s(t).

    Parameters
    ----------
    start, end : (6,) float
        Poses [m, m, m, rad, rad, rad] at rest; the yaw is used as given (no wrapping).
    duration : float
        Leg duration T [s], > 0.
    ramp_time : float, optional
        None: s is the minimum-jerk quintic (:func:`minimum_jerk_profile`; peak speed
        1.875 L / T for a leg of length L). Otherwise the speed ramps up smoothly over
        ``ramp_time`` Ta (speed profile 10 x^3 - 15 x^4 + 6 x^5, i.e. minimum jerk in speed),
        cruises, and ramps down symmetrically: cruise speed L / (T - Ta), peak acceleration
        1.875 L / ((T - Ta) Ta); needs 0 < Ta <= T / 2. C3 everywhere inside the leg.
    t_start : float
        Start time [s].
    """
    a = _pose(start, "start")
    b = _pose(end, "end")
    t = _positive(duration, "duration")
    delta = b - a
    if ramp_time is None:
        prof = minimum_jerk_profile(t)
        return _one_segment(float(t_start), t, a[:, None] * np.eye(1, 6) + delta[:, None] * prof)
    ta = _positive(ramp_time, "ramp_time")
    if ta > 0.5 * t * (1.0 + 1e-12):
        raise ValueError(f"ramp_time ({ta!r} s) must be at most half the duration ({t!r} s)")
    ta = min(ta, 0.5 * t)
    v_c = 1.0 / (t - ta)
    up = _ramp_up(ta, v_c)
    s_half = 0.5 * v_c * ta
    pieces: list[tuple[float, Polynomial]] = [(ta, up)]
    t_cruise = t - 2.0 * ta
    if t_cruise > 1e-12 * t:
        pieces.append((t_cruise, Polynomial([s_half, v_c])))
    else:
        t_cruise = 0.0
    # ramp down: s(T - u) = 1 - s_up(u), with u = Ta - tau on the last piece
    down = Polynomial([1.0]) - up(Polynomial([ta, -1.0]))
    pieces.append((ta, down))
    breaks = [float(t_start)]
    coef = np.zeros((len(pieces), N_DOF, N_COEF))
    for k, (h, poly) in enumerate(pieces):
        c = np.zeros(N_COEF)
        c[: poly.coef.shape[0]] = poly.coef
        coef[k] = np.outer(delta, c)
        coef[k, :, 0] += a
        breaks.append(breaks[-1] + h)
    breaks[-1] = float(t_start) + t
    return Reference(np.array(breaks), coef, np.zeros((len(pieces), N_DOF, 3)))


def _state(state: ArrayLike | np.ndarray, what: str) -> np.ndarray:
    s = np.atleast_2d(np.asarray(state, dtype=float))
    if s.ndim != 2 or s.shape[1] != N_DOF or not 1 <= s.shape[0] <= 4:
        raise ValueError(f"{what} must have shape (m, 6) with 1 <= m <= 4, got {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{what} must be finite")
    out = np.zeros((4, N_DOF))
    out[: s.shape[0]] = s
    return out


def transition(
    state_from: ArrayLike | np.ndarray,
    state_to: ArrayLike | np.ndarray,
    duration: float,
    *,
    t_start: float = 0.0,
) -> Reference:
    """A degree-7 Hermite segment from one kinematic state to another (C3 at both ends).

    Parameters
    ----------
    state_from, state_to : (m, 6) float, 1 <= m <= 4
        Rows: pose [m, rad], rate [/s], acceleration [/s^2], jerk [/s^3]; missing rows are 0
        (a single pose row means "at rest").
    duration : float
        [s], > 0.
    t_start : float
        Start time [s].
    """
    left = _state(state_from, "state_from")
    right = _state(state_to, "state_to")
    t = _positive(duration, "duration")
    return _one_segment(float(t_start), t, hermite_coefficients(t, left, right))


def _spline_chain(times: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knot rates and accelerations (n+1, 6) of the C4 quintic spline, v = a = 0 at the ends.

    Unknowns are (v_i, a_i) at the interior knots; the conditions are continuity of jerk and
    snap there (the quintic Hermite on each segment already matches p, v, a).
    """
    n = times.shape[0] - 1
    vel = np.zeros_like(poses)
    acc = np.zeros_like(poses)
    if n < 2:
        return vel, acc
    h = np.diff(times)
    maps = [_quintic_map(hk) for hk in h]
    # rows (6,) mapping the end data e = [p0, v0, a0, p1, v1, a1] to jerk / snap
    jerk0 = [6.0 * mk[3] for mk in maps]
    snap0 = [24.0 * mk[4] for mk in maps]
    jerk1 = [
        6.0 * mk[3] + 24.0 * mk[4] * hk + 60.0 * mk[5] * hk**2
        for mk, hk in zip(maps, h, strict=True)
    ]
    snap1 = [24.0 * mk[4] + 120.0 * mk[5] * hk for mk, hk in zip(maps, h, strict=True)]
    n_u = 2 * (n - 1)
    a_mat = np.zeros((n_u, n_u))
    rhs = np.zeros((n_u, N_DOF))

    def col(knot: int, which: int) -> int | None:
        return 2 * (knot - 1) + which if 1 <= knot <= n - 1 else None

    for i in range(1, n):
        for row_off, (left_row, right_row) in enumerate(((jerk1, jerk0), (snap1, snap0))):
            r = 2 * (i - 1) + row_off
            lrow = left_row[i - 1]
            rrow = right_row[i]
            # left segment i-1 uses knots (i-1, i); right segment i uses knots (i, i+1)
            for seg_row, sign, k0 in ((lrow, 1.0, i - 1), (rrow, -1.0, i)):
                for local, (knot, which) in enumerate(
                    ((k0, 0), (k0, 1), (k0, 2), (k0 + 1, 0), (k0 + 1, 1), (k0 + 1, 2))
                ):
                    coeff = sign * seg_row[local]
                    if which == 0:
                        rhs[r] -= coeff * poses[knot]
                        continue
                    c = col(knot, which - 1)
                    if c is not None:
                        a_mat[r, c] += coeff
    # equilibrate rows and columns before solving (entries scale like h**-1 ... h**-5)
    dr = 1.0 / np.max(np.abs(a_mat), axis=1)
    a_r = a_mat * dr[:, None]
    dc = 1.0 / np.max(np.abs(a_r), axis=0)
    sol = np.linalg.solve(a_r * dc[None, :], rhs * dr[:, None]) * dc[:, None]
    vel[1:n] = sol[0::2]
    acc[1:n] = sol[1::2]
    return vel, acc


def waypoint_spline(
    times: ArrayLike, poses: Sequence[ArrayLike] | np.ndarray, *, stops: Sequence[int] = ()
) -> Reference:
    """A C2 (C4 between stops) quintic spline through waypoints in all six DOF.

    Parameters
    ----------
    times : (n,) float
        Times [s] at which the waypoints are passed, strictly increasing, n >= 2.
    poses : (n, 6) float
        Waypoint poses [m, m, m, rad, rad, rad]; the yaw column is used as given (pass an
        unwrapped sequence, e.g. ``numpy.unwrap``).
    stops : sequence of int
        Indices of interior waypoints where the path comes to rest (v = a = 0). The first and
        last waypoints are always stops.

    Returns
    -------
    Reference
        Between consecutive stops, the C4 quintic spline with knots at the waypoint times
        and v = a = 0 at its two ends (de Boor 2001, ch. XIII); with no pass-through
        waypoint in between, this is the minimum-jerk quintic. C2 at stops (jerk may jump).

    Raises
    ------
    ValueError
        On a shape mismatch, non-finite data, times that do not increase or a stop index out
        of range.
    """
    ts = np.asarray(times, dtype=float).reshape(-1)
    ps = np.asarray(poses, dtype=float)
    if ts.shape[0] < 2:
        raise ValueError(f"a spline needs at least 2 waypoints, got {ts.shape[0]}")
    if ps.shape != (ts.shape[0], N_DOF):
        raise ValueError(f"poses must have shape ({ts.shape[0]}, 6), got {ps.shape}")
    if not (np.all(np.isfinite(ts)) and np.all(np.isfinite(ps))):
        raise ValueError("times and poses must be finite")
    steps = np.diff(ts)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise ValueError(
            f"times must increase strictly: times[{k}] = {float(ts[k])!r} <= times[{k - 1}]"
        )
    n = ts.shape[0]
    stop_set = {0, n - 1}
    for s in stops:
        if not 0 <= int(s) < n:
            raise ValueError(f"stop index {s} out of range 0..{n - 1}")
        stop_set.add(int(s))
    stop_idx = sorted(stop_set)
    vel = np.zeros_like(ps)
    acc = np.zeros_like(ps)
    for a, b in itertools.pairwise(stop_idx):
        v_c, a_c = _spline_chain(ts[a : b + 1], ps[a : b + 1])
        vel[a : b + 1] = v_c
        acc[a : b + 1] = a_c
    coef = np.zeros((n - 1, N_DOF, N_COEF))
    for k in range(n - 1):
        left = np.stack([ps[k], vel[k], acc[k]])
        right = np.stack([ps[k + 1], vel[k + 1], acc[k + 1]])
        coef[k, :, :6] = hermite_coefficients(float(steps[k]), left, right)
    return Reference(ts, coef, np.zeros((n - 1, N_DOF, 3)))


def helix(
    center: ArrayLike,
    radius: float,
    z_start: float,
    depth_rate: float,
    angular_rate: float,
    duration: float,
    *,
    start_angle: float = 0.0,
    yaw: float | None = None,
    roll: float = 0.0,
    pitch: float = 0.0,
    lead_time: float = 0.0,
    t_start: float = 0.0,
) -> Reference:
    """A helix about a vertical axis, at constant rates, optionally led in and out from rest.

    On the helical part (local time tau from its start)

        x = x_c + R cos(alpha),  y = y_c + R sin(alpha),  alpha = alpha_0 + omega tau,
        z = z_start + w tau,     psi = alpha + sign(omega) pi / 2   (facing travel)

    stored as sinusoids (x: phase alpha_0 + pi/2; y: phase alpha_0) and polynomials.

    Parameters
    ----------
    center : (2,) float
        (x_c, y_c) of the axis, NED [m].
    radius : float
        R [m], > 0.
    z_start : float
        Depth z at the start of the helical part, NED [m].
    depth_rate : float
        w = dz/dt [m/s]; positive descends (NED).
    angular_rate : float
        omega [rad/s], non-zero; positive turns clockwise seen from above (positive yaw).
    duration : float
        Duration of the helical part [s], > 0.
    start_angle : float
        alpha_0 [rad], polar angle of the entry point measured from north towards east.
    yaw : float, optional
        Fixed yaw [rad]; None faces the horizontal direction of travel.
    roll, pitch : float
        Constant roll and pitch [rad].
    lead_time : float
        If > 0, a degree-7 :func:`transition` of this duration [s] leads in from rest
        (starting at entry - v_entry * lead_time / 2) and one leads out to rest, so the path
        starts and ends at rest, C3 at the joints. 0: the path starts and ends moving.
    t_start : float
        Start time of the returned path [s].
    """
    c = np.asarray(center, dtype=float).reshape(-1)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center must be 2 finite numbers (x_c, y_c), got {center!r}")
    r = _positive(radius, "radius")
    t = _positive(duration, "duration")
    w = float(angular_rate)
    if not math.isfinite(w) or w == 0.0:
        raise ValueError(f"angular_rate must be a non-zero finite number, got {angular_rate!r}")
    a0 = float(start_angle)
    coef = np.zeros((N_DOF, 2))
    sinp = np.zeros((N_DOF, 3))
    coef[0, 0], coef[1, 0] = c
    sinp[0] = (r, w, a0 + 0.5 * math.pi)
    sinp[1] = (r, w, a0)
    coef[2] = (float(z_start), float(depth_rate))
    coef[3, 0] = float(roll)
    coef[4, 0] = float(pitch)
    if yaw is None:
        psi0 = math.remainder(a0 + math.copysign(0.5 * math.pi, w), 2.0 * math.pi)
        coef[5] = (psi0, w)
    else:
        coef[5, 0] = float(yaw)
    lead = float(lead_time)
    if not (math.isfinite(lead) and lead >= 0.0):
        raise ValueError(f"lead_time must be >= 0, got {lead_time!r}")
    core = _one_segment(float(t_start) + lead, t, coef, sinp)
    if lead == 0.0:
        return core
    entry = segment_state(core.coef[0], core.sinp[0], 0.0)
    exit_ = segment_state(core.coef[0], core.sinp[0], t)
    lead_in = transition(entry[0] - 0.5 * lead * entry[1], entry, lead, t_start=float(t_start))
    lead_out = transition(exit_, exit_[0] + 0.5 * lead * exit_[1], lead)
    return concatenate([lead_in, core, lead_out])


def lawnmower(
    origin: ArrayLike,
    heading: float,
    lane_length: float,
    lane_spacing: float,
    n_lanes: int,
    speed: float,
    *,
    ramp_time: float,
    turn_time: float | None = None,
    face_travel: bool = True,
    t_start: float = 0.0,
) -> Reference:
    """A lawnmower survey at constant depth: parallel lanes joined by rest-to-rest turns.

    Lane i (0-based) runs along ``heading`` (even i) or against it (odd i), each at cruise
    speed with smooth speed ramps (:func:`straight` with ``ramp_time``); lane i + 1 lies
    ``lane_spacing`` to starboard of lane i (positive spacing, relative to ``heading``).
    Consecutive lanes are joined by a minimum-jerk :func:`straight` leg that moves sideways
    and, with ``face_travel``, turns the yaw by pi (alternately +pi and -pi, so the yaw stays
    bounded). Every joint is at rest, so the path is C2.

    Parameters
    ----------
    origin : (3,) float
        Start of the first lane, NED [m].
    heading : float
        Direction of the first lane [rad] (0 = north, pi/2 = east).
    lane_length : float
        [m], > 0.
    lane_spacing : float
        [m], non-zero; negative puts the next lanes to port.
    n_lanes : int
        >= 1.
    speed : float
        Cruise speed on the lanes [m/s], > 0.
    ramp_time : float
        Duration of each speed ramp [s] (peak acceleration 1.875 speed / ramp_time).
    turn_time : float, optional
        Duration of each lane change [s]; default 2 ramp_time + |spacing| / speed.
    face_travel : bool
        True: yaw follows each lane's direction; False: yaw stays ``heading`` (crabbing).
    t_start : float
        Start time [s].
    """
    o = np.asarray(origin, dtype=float).reshape(-1)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise ValueError(f"origin must be 3 finite numbers (x, y, z), got {origin!r}")
    length = _positive(lane_length, "lane_length")
    spacing = float(lane_spacing)
    if not math.isfinite(spacing) or spacing == 0.0:
        raise ValueError(f"lane_spacing must be non-zero and finite, got {lane_spacing!r}")
    if int(n_lanes) < 1:
        raise ValueError(f"n_lanes must be >= 1, got {n_lanes!r}")
    v = _positive(speed, "speed")
    ta = _positive(ramp_time, "ramp_time")
    t_lane = max(length / v + ta, 2.0 * ta)
    t_turn = 2.0 * ta + abs(spacing) / v if turn_time is None else _positive(turn_time, "turn_time")
    along = np.array([math.cos(heading), math.sin(heading), 0.0])
    side = np.array([-math.sin(heading), math.cos(heading), 0.0])
    pieces: list[Reference] = []
    pos = o.copy()
    psi = float(heading)
    for i in range(int(n_lanes)):
        direction = 1.0 if i % 2 == 0 else -1.0
        end = pos + direction * length * along
        a = np.concatenate([pos, [0.0, 0.0, psi]])
        b = np.concatenate([end, [0.0, 0.0, psi]])
        pieces.append(straight(a, b, t_lane, ramp_time=ta))
        pos = end
        if i + 1 < int(n_lanes):
            nxt = pos + spacing * side
            turn = math.pi * direction * math.copysign(1.0, spacing)
            psi_next = psi + (turn if face_travel else 0.0)
            pieces.append(
                straight(
                    np.concatenate([pos, [0.0, 0.0, psi]]),
                    np.concatenate([nxt, [0.0, 0.0, psi_next]]),
                    t_turn,
                )
            )
            pos = nxt
            psi = psi_next
    return concatenate(pieces).shifted(float(t_start))
