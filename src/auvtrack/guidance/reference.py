"""Reference paths as segment tables: the eta_r(t) of the paper's tracking target (7)-(10).

The controller of paper Section 3 needs the reference pose eta_r, its rate eta_r' (eq. (10))
and its acceleration eta_r'' (through d = v_virt', controller-derivation note); the fast
engine evaluates them inside a numba-compiled step loop, where Python callbacks are not
allowed. Every path primitive of :mod:`auvtrack.guidance.primitives` therefore compiles to
one common *segment table*:

``breaks`` : (n_seg + 1,) float
    Strictly increasing breakpoints [s].
``coef`` : (n_seg, 6, 8) float
    Polynomial coefficients in the local time tau = t - breaks[k] [s]: on segment k,
    ``p_d(tau) = sum_j coef[k, d, j] * tau**j`` (degree <= 7) in the unit of DOF d per s**j.
``sinp`` : (n_seg, 6, 3) float
    One sinusoid per segment and DOF, (amplitude A, angular frequency omega [rad/s],
    phase [rad]), adding ``A sin(omega tau + phase)`` (the helix; zero elsewhere).

DOF order and units: eta = [x, y, z, phi, theta, psi], NED position [m] and Euler angles
zyx [rad] (Fossen 2021, ch. 2). Yaw is never wrapped: a table is a continuous function.

Outside [breaks[0], breaks[-1]] the reference holds: before the first break the start pose,
after the last break the end pose, with zero derivatives. Inside, segment k covers
[breaks[k], breaks[k+1]) (right-continuous); t = breaks[-1] belongs to the last segment.

The numba kernels use ``error_model="numpy"``: a division by zero gives inf/nan instead of
raising, so the closed-loop kernels that inline them keep no exception branch
(:mod:`auvtrack.sim.loop`, "Cost").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

#: Number of degrees of freedom of a pose eta = [x, y, z, phi, theta, psi].
N_DOF = 6
#: Number of polynomial coefficients per segment and DOF (degree <= 7).
N_COEF = 8
#: Number of derivative levels :func:`reference_eval` returns (eta_r, ', '', ''').
N_LEVELS = 4


@njit(cache=True, error_model="numpy")
def reference_eval(
    t: float, breaks: np.ndarray, coef: np.ndarray, sinp: np.ndarray, out: np.ndarray
) -> None:
    """Evaluate a segment table at time t: eta_r and its first three derivatives.

    Parameters
    ----------
    t : float
        Time [s].
    breaks : (n_seg + 1,) float
        Breakpoints [s], strictly increasing.
    coef : (n_seg, 6, 8) float
        Polynomial coefficients in the local time tau = t - breaks[k] (module docstring).
    sinp : (n_seg, 6, 3) float
        (amplitude, omega [rad/s], phase [rad]) of one sinusoid per segment and DOF.
    out : (4, 6) float
        Receives rows eta_r, eta_r' , eta_r'', eta_r''' (NED [m], Euler [rad]; per s, s^2,
        s^3). Before breaks[0] and after breaks[-1]: the start / end pose and zeros.

    Notes
    -----
    The segment is found by binary search (O(log n_seg)); each polynomial and its
    derivatives are evaluated together by Horner's scheme for derivatives (Press et al.,
    Numerical Recipes, 3rd ed., sec. 5.1, ``ddpoly``).
    """
    n_seg = coef.shape[0]
    hold = False
    if t < breaks[0]:
        k = 0
        tau = 0.0
        hold = True
    elif t >= breaks[n_seg]:
        k = n_seg - 1
        tau = breaks[n_seg] - breaks[n_seg - 1]
        hold = t > float(breaks[n_seg])
    else:
        lo = 0
        hi = n_seg
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if breaks[mid] <= t:
                lo = mid
            else:
                hi = mid
        k = lo
        tau = t - breaks[k]
    n_c = coef.shape[2]
    for d in range(coef.shape[1]):
        p = 0.0
        d1 = 0.0
        d2 = 0.0
        d3 = 0.0
        for j in range(n_c - 1, -1, -1):
            d3 = d3 * tau + d2
            d2 = d2 * tau + d1
            d1 = d1 * tau + p
            p = p * tau + coef[k, d, j]
        d2 *= 2.0
        d3 *= 6.0
        amp = sinp[k, d, 0]
        if amp != 0.0:
            w = sinp[k, d, 1]
            arg = w * tau + sinp[k, d, 2]
            s = math.sin(arg)
            c = math.cos(arg)
            p += amp * s
            d1 += amp * w * c
            d2 -= amp * w * w * s
            d3 -= amp * w * w * w * c
        out[0, d] = p
        if hold:
            out[1, d] = 0.0
            out[2, d] = 0.0
            out[3, d] = 0.0
        else:
            out[1, d] = d1
            out[2, d] = d2
            out[3, d] = d3


@njit(cache=True, error_model="numpy")
def reference_eval_many(
    times: np.ndarray, breaks: np.ndarray, coef: np.ndarray, sinp: np.ndarray, out: np.ndarray
) -> None:
    """:func:`reference_eval` at every time of ``times`` (n,) into ``out`` (n, 4, 6)."""
    for i in range(times.shape[0]):
        reference_eval(times[i], breaks, coef, sinp, out[i])


def _frozen_array(a: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64).copy()
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class Reference:
    """A reference path eta_r(t) in 6 DOF, stored as a segment table (module docstring).

    Attributes
    ----------
    breaks : (n_seg + 1,) float
        Breakpoints [s], strictly increasing.
    coef : (n_seg, 6, 8) float
        Polynomial coefficients in local time (coef[k, dof, j] multiplies tau**j).
    sinp : (n_seg, 6, 3) float
        (amplitude, omega [rad/s], phase [rad]) per segment and DOF.

    The arrays are copied and made read-only on construction; pass :attr:`arrays` to
    :func:`reference_eval` inside compiled code.

    Raises
    ------
    ValueError
        On inconsistent shapes, non-finite entries or breakpoints that do not increase.
    """

    breaks: np.ndarray
    coef: np.ndarray
    sinp: np.ndarray

    def __post_init__(self) -> None:
        breaks = _frozen_array(self.breaks)
        coef = _frozen_array(self.coef)
        sinp = _frozen_array(self.sinp)
        if breaks.ndim != 1 or breaks.shape[0] < 2:
            raise ValueError(
                f"breaks must have shape (n_seg + 1,) with n_seg >= 1, got {breaks.shape}"
            )
        n_seg = breaks.shape[0] - 1
        if coef.shape != (n_seg, N_DOF, N_COEF):
            raise ValueError(f"coef must have shape ({n_seg}, 6, 8), got {coef.shape}")
        if sinp.shape != (n_seg, N_DOF, 3):
            raise ValueError(f"sinp must have shape ({n_seg}, 6, 3), got {sinp.shape}")
        for name, arr in (("breaks", breaks), ("coef", coef), ("sinp", sinp)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite")
        steps = np.diff(breaks)
        if np.any(steps <= 0.0):
            k = int(np.flatnonzero(steps <= 0.0)[0])
            raise ValueError(
                f"breaks must increase strictly: breaks[{k + 1}] = {float(breaks[k + 1])!r} <= "
                f"breaks[{k}] = {float(breaks[k])!r}"
            )
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "coef", coef)
        object.__setattr__(self, "sinp", sinp)

    # ---------------------------------------------------------------- properties
    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(breaks, coef, sinp), the arguments of :func:`reference_eval` after t."""
        return (self.breaks, self.coef, self.sinp)

    @property
    def n_segments(self) -> int:
        """Number of segments n_seg."""
        return int(self.coef.shape[0])

    @property
    def t_start(self) -> float:
        """First breakpoint [s]."""
        return float(self.breaks[0])

    @property
    def t_end(self) -> float:
        """Last breakpoint [s]."""
        return float(self.breaks[-1])

    @property
    def duration(self) -> float:
        """t_end - t_start [s]."""
        return self.t_end - self.t_start

    @property
    def start_pose(self) -> np.ndarray:
        """eta_r(t_start), (6,): NED [m], Euler angles [rad]."""
        return self.derivatives(self.t_start)[0]

    @property
    def end_pose(self) -> np.ndarray:
        """eta_r(t_end), (6,): NED [m], Euler angles [rad]."""
        return self.derivatives(self.t_end)[0]

    # ---------------------------------------------------------------- evaluation
    def derivatives(self, t: float) -> np.ndarray:
        """eta_r, eta_r', eta_r'', eta_r''' at t as rows of a (4, 6) array.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        (4, 6) float
            NED position [m] and Euler angles [rad], and their 1st-3rd time derivatives.
        """
        out = np.empty((N_LEVELS, N_DOF))
        reference_eval(float(t), self.breaks, self.coef, self.sinp, out)
        return out

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eta_r, eta_r', eta_r'') at t, each (6,): [m, rad], per s, per s^2."""
        out = self.derivatives(t)
        return out[0], out[1], out[2]

    def derivatives_many(self, times: np.ndarray | Sequence[float]) -> np.ndarray:
        """:meth:`derivatives` at every time of ``times`` (n,), as an (n, 4, 6) array."""
        ts = np.ascontiguousarray(times, dtype=np.float64).reshape(-1)
        out = np.empty((ts.shape[0], N_LEVELS, N_DOF))
        reference_eval_many(ts, self.breaks, self.coef, self.sinp, out)
        return out

    def evaluate_many(
        self, times: np.ndarray | Sequence[float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eta_r, eta_r', eta_r'') at every time of ``times`` (n,), each (n, 6)."""
        out = self.derivatives_many(times)
        return out[:, 0, :], out[:, 1, :], out[:, 2, :]

    # ---------------------------------------------------------------- composition
    def shifted(self, dt: float) -> Reference:
        """The same path delayed by ``dt`` [s] (every breakpoint moved by dt)."""
        return Reference(self.breaks + float(dt), self.coef, self.sinp)

    def then(self, other: Reference, *, tol: float = 1e-9) -> Reference:
        """This path followed by ``other``, shifted so it starts at :attr:`t_end`.

        Parameters
        ----------
        other : Reference
            The next piece; its start must continue this path's end in position, velocity
            and acceleration.
        tol : float
            Allowed mismatch of each of eta_r, eta_r', eta_r'' at the junction, relative to
            max(1, |value|) per DOF.

        Raises
        ------
        ValueError
            If the junction is not C2 within ``tol`` (naming the level and DOF).
        """
        return concatenate([self, other], tol=tol)


def _state_at_end(ref: Reference) -> np.ndarray:
    """Left limit (4, 6) of the last segment at its end (derivatives not zeroed)."""
    h = float(ref.breaks[-1] - ref.breaks[-2])
    return segment_state(ref.coef[-1], ref.sinp[-1], h)


def segment_state(coef: np.ndarray, sinp: np.ndarray, tau: float) -> np.ndarray:
    """Value and first three derivatives of one segment at local time tau, (4, 6).

    Plain numpy (no hold logic): used for left limits at knots and for joining pieces.

    Parameters
    ----------
    coef : (6, 8) float
        Coefficients of one segment.
    sinp : (6, 3) float
        Its sinusoids (amplitude, omega [rad/s], phase [rad]).
    tau : float
        Local time [s].
    """
    out = np.zeros((N_LEVELS, N_DOF))
    j = np.arange(N_COEF)
    for level in range(N_LEVELS):
        fact = np.ones(N_COEF)
        for r in range(level):
            fact = fact * (j - r)
        powers = np.where(j >= level, float(tau) ** np.maximum(j - level, 0), 0.0)
        out[level] = coef @ (fact * powers)
    amp, w, ph = sinp[:, 0], sinp[:, 1], sinp[:, 2]
    arg = w * tau + ph
    out[0] += amp * np.sin(arg)
    out[1] += amp * w * np.cos(arg)
    out[2] -= amp * w**2 * np.sin(arg)
    out[3] -= amp * w**3 * np.cos(arg)
    return out


def concatenate(pieces: Sequence[Reference], *, tol: float = 1e-9) -> Reference:
    """Join references end to start, each shifted to begin where the previous one ends.

    Parameters
    ----------
    pieces : sequence of Reference
        At least one. The first keeps its own time axis.
    tol : float
        Allowed mismatch of eta_r, eta_r', eta_r'' at each junction, relative to
        max(1, |value|) per DOF (the joined path must stay C2, paper Theorem 1 asks for
        continuous eta_r and v_r; the controller also uses eta_r'').

    Raises
    ------
    ValueError
        If ``pieces`` is empty or a junction is not C2 within ``tol``.
    """
    if not pieces:
        raise ValueError("concatenate needs at least one reference")
    breaks = [pieces[0].breaks]
    coefs = [pieces[0].coef]
    sinps = [pieces[0].sinp]
    t_now = pieces[0].t_end
    prev = pieces[0]
    names = ("position", "velocity", "acceleration")
    for i, nxt in enumerate(pieces[1:], start=1):
        left = _state_at_end(prev)
        right = segment_state(nxt.coef[0], nxt.sinp[0], 0.0)
        for level in range(3):
            scale = np.maximum(1.0, np.abs(left[level]))
            bad = np.abs(left[level] - right[level]) > tol * scale
            if np.any(bad):
                d = int(np.flatnonzero(bad)[0])
                raise ValueError(
                    f"piece {i} does not continue piece {i - 1}: {names[level]} of DOF {d} "
                    f"jumps from {float(left[level, d])!r} to {float(right[level, d])!r}"
                )
        shifted = nxt.breaks - nxt.t_start + t_now
        breaks.append(shifted[1:])
        coefs.append(nxt.coef)
        sinps.append(nxt.sinp)
        t_now = float(shifted[-1])
        prev = nxt
    return Reference(np.concatenate(breaks), np.concatenate(coefs), np.concatenate(sinps))


def stack_segments(
    breaks: Sequence[float], coefs: Sequence[np.ndarray], sinps: Sequence[np.ndarray] | None = None
) -> Reference:
    """A :class:`Reference` from breakpoints and per-segment (6, m) coefficient arrays.

    Parameters
    ----------
    breaks : sequence of float, length n_seg + 1
        Breakpoints [s].
    coefs : sequence of (6, m) arrays, m <= 8
        Coefficients of each segment in local time, lowest power first (padded to 8).
    sinps : sequence of (6, 3) arrays, optional
        Sinusoids of each segment (default none).
    """
    n_seg = len(coefs)
    coef = np.zeros((n_seg, N_DOF, N_COEF))
    for k, c in enumerate(coefs):
        c = np.asarray(c, dtype=float)
        if c.ndim != 2 or c.shape[0] != N_DOF or c.shape[1] > N_COEF:
            raise ValueError(
                f"segment {k}: coefficients must have shape (6, m <= 8), got {c.shape}"
            )
        coef[k, :, : c.shape[1]] = c
    sinp = np.zeros((n_seg, N_DOF, 3))
    if sinps is not None:
        for k, s in enumerate(sinps):
            sinp[k] = np.asarray(s, dtype=float)
    return Reference(np.asarray(breaks, dtype=float), coef, sinp)
