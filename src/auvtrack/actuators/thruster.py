"""Static thruster characteristic of paper eq. (4)/(39), its exact inverse, the axial inflow
at each thruster, and the saturation the shaft-rate limit implies (paper Section 2 and the
start of Section 4).

Per thruster, with n the shaft rate [rad/s] and v_a the axial inflow speed [m/s]:

    f = K1 |n| n - K2 |n| v_a                                      (eq. (4)/(39))

(the form the paper takes from Fossen 1994; K1 [N/(rad/s)^2] > 0, K2 [N/((rad/s)(m/s))]
>= 0). The inflow is the component along the thruster's positive-thrust axis d_i of the
velocity of the thruster's centre relative to the water, v_a,i = d_i . (v + omega x r_i),
with nu_b = [v; omega] the body velocity relative to the water: a thruster advancing along
its own axis sees v_a > 0 and loses thrust. A wake fraction (v_a = (1 - w) u) is not
modelled; it can be folded into K2.

Inverse. For f != 0 the real solution of (4) of smallest |n| is the one with the sign of f,

    n(f, v_a) = (K2 v_a + sign(f) sqrt(K2^2 v_a^2 + 4 K1 |f|)) / (2 K1),

evaluated without cancellation (:func:`static_inverse`). For f = 0 the solutions are n = 0
and n = K2 v_a / K1; we return n = 0. So n(f, v_a) jumps by K2 |v_a| / K1 where f crosses 0
with v_a != 0: for v_a > 0 from 0 (f <= 0) to K2 v_a / K1 (f -> 0+), for v_a < 0 from
K2 v_a / K1 (f -> 0-) to 0 (f >= 0). This is the finite discontinuity the paper notes after
(39) ("quasiconvex for v_a != 0") and the reason its Section 4 filters n with G3. Nothing is
smoothed here: the inverse is exact on both sides of the jump.

Saturation. A shaft-rate limit |n| <= n_max (default the bollard value n_max =
sqrt(f_max / K1)) limits the thrust to [f_lo(v_a), f_hi(v_a)] with
f_hi = max(0, K1 n_max^2 - K2 n_max v_a) and f_lo = min(0, -K1 n_max^2 - K2 n_max v_a)
(:func:`thrust_limits`); f in that range has |n(f, v_a)| <= n_max.

The numba kernels use ``error_model="numpy"``: a division by zero gives inf/nan instead of
raising, so the closed-loop kernels that inline them keep no exception branch
(:mod:`auvtrack.sim.loop`, "Cost").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydantic import field_validator

from auvtrack.dynamics.spec import VehicleSpec
from auvtrack.dynamics.vehicle import Vehicle
from auvtrack.errors import ConfigError
from auvtrack.io.config import Frozen, check_finite

PerThruster = float | tuple[float, ...]


def _entries(v: PerThruster | None, what: str, *, zero_ok: bool) -> None:
    if v is None:
        return
    check_finite(v, what)
    vals = (v,) if isinstance(v, (int, float)) else v
    if len(vals) == 0:
        raise ValueError(f"{what} must be a number or a non-empty list of numbers")
    for x in vals:
        if (x < 0.0) if zero_ok else (x <= 0.0):
            raise ValueError(
                f"every entry of {what} must be {'>=' if zero_ok else '>'} 0, got {x!r}"
            )


class StaticThrusterSpec(Frozen):
    """Static characteristic (4)/(39) of the thruster set.

    Attributes
    ----------
    k1 : float or list of n float, > 0
        K1 [N/(rad/s)^2] per thruster (one number: the same for all).
    k2 : float or list of n float, >= 0
        K2 [N/((rad/s)(m/s))] per thruster, the thrust lost per unit axial inflow.
    n_max : float or list of n float, > 0, optional
        Shaft-rate limit |n| <= n_max [rad/s]; none: unlimited.
    """

    k1: PerThruster
    k2: PerThruster = 0.0
    n_max: PerThruster | None = None

    @field_validator("k1", "n_max")
    @classmethod
    def _positive(cls, v: PerThruster | None) -> PerThruster | None:
        _entries(v, "the value", zero_ok=False)
        return v

    @field_validator("k2")
    @classmethod
    def _non_negative(cls, v: PerThruster) -> PerThruster:
        _entries(v, "k2", zero_ok=True)
        return v

    @classmethod
    def from_vehicle(
        cls,
        vehicle: Vehicle | VehicleSpec,
        *,
        k1: PerThruster | None = None,
        k2: PerThruster = 0.0,
        n_max: PerThruster | None = None,
    ) -> StaticThrusterSpec:
        """The characteristic of a vehicle's thrusters.

        Parameters
        ----------
        vehicle : Vehicle or VehicleSpec
        k1 : float or (n,), optional
            Default ``thrusters.rotor_constant`` of the vehicle file.
        k2 : float or (n,)
            Default 0 (the shipped vehicle files give no inflow term).
        n_max : float or (n,), optional
            Default the bollard value sqrt(thrusters.max_thrust / K1) where the file gives
            ``max_thrust``; otherwise unlimited.

        Raises
        ------
        ConfigError
            If the vehicle has no thrusters, if K1 is neither given nor in the file, or if
            a list does not have one entry per thruster.
        """
        spec = vehicle.spec if isinstance(vehicle, Vehicle) else vehicle
        vfile = vehicle.source_file if isinstance(vehicle, Vehicle) else None
        thr = spec.thrusters
        if thr is None:
            raise ConfigError(
                f"vehicle '{spec.name}' has no thrusters", file=vfile, key="thrusters"
            )
        if k1 is None:
            if thr.rotor_constant is None:
                raise ConfigError(
                    f"vehicle '{spec.name}' gives no rotor constant: pass k1 (K1 "
                    "[N/(rad/s)^2]) or set thrusters.rotor_constant",
                    file=vfile,
                    key="thrusters.rotor_constant",
                )
            k1 = thr.rotor_constant
        n = len(thr.layout)
        k1_arr = _broadcast(k1, n, "k1")
        _broadcast(k2, n, "k2")
        if n_max is None and thr.max_thrust is not None:
            n_max = tuple(float(x) for x in np.sqrt(thr.max_thrust / k1_arr))
        out = cls(k1=k1, k2=k2, n_max=n_max)
        out.arrays(n)
        return out

    def arrays(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K1 (n,), K2 (n,), n_max (n,), ``inf`` where unlimited) for n thrusters.

        Raises
        ------
        ConfigError
            If a list does not have n entries.
        """
        n_max = math.inf if self.n_max is None else self.n_max
        return (
            _broadcast(self.k1, n, "k1"),
            _broadcast(self.k2, n, "k2"),
            _broadcast(n_max, n, "n_max"),
        )

    def bollard_max_thrust(self, n: int) -> np.ndarray:
        """Thrust at |n| = n_max with no inflow, K1 n_max^2 [N] (n,)."""
        k1, _, n_max = self.arrays(n)
        return k1 * n_max**2


def _broadcast(value: PerThruster, n: int, key: str) -> np.ndarray:
    if isinstance(value, (int, float)):
        return np.full(n, float(value))
    if len(value) != n:
        raise ConfigError(
            f"needs one entry per thruster ({n}), got {len(value)}", key=key, value=value
        )
    return np.asarray(value, dtype=float)


@njit(cache=True, error_model="numpy", inline="always")
def axial_inflow(
    nu_b: np.ndarray, positions: np.ndarray, directions: np.ndarray, out: np.ndarray
) -> None:
    """Axial inflow speed v_a,i = d_i . (v + omega x r_i) at each thruster.

    Parameters
    ----------
    nu_b : (6,) float
        Body velocity relative to the water [v (m/s); omega (rad/s)], body frame (the paper's
        v; with a current v_c the absolute velocity minus [R_nb^T v_c; 0]).
    positions : (n, 3) float
        Thruster centres r_i, body frame [m].
    directions : (n, 3) float
        Unit positive-thrust axes d_i, body frame.
    out : (n,) float
        Receives v_a [m/s].
    """
    u, v, w, p, q, r = nu_b[0], nu_b[1], nu_b[2], nu_b[3], nu_b[4], nu_b[5]
    for i in range(positions.shape[0]):
        x, y, z = positions[i, 0], positions[i, 1], positions[i, 2]
        vx = u + q * z - r * y
        vy = v + r * x - p * z
        vz = w + p * y - q * x
        out[i] = directions[i, 0] * vx + directions[i, 1] * vy + directions[i, 2] * vz


@njit(cache=True, error_model="numpy", inline="always")
def static_thrust(n: float, v_a: float, k1: float, k2: float) -> float:
    """Thrust f = K1 |n| n - K2 |n| v_a of one thruster [N] (eq. (4)/(39)).

    Parameters
    ----------
    n : float
        Shaft rate [rad/s].
    v_a : float
        Axial inflow speed [m/s] (:func:`axial_inflow`).
    k1 : float
        K1 [N/(rad/s)^2].
    k2 : float
        K2 [N/((rad/s)(m/s))].
    """
    return abs(n) * (k1 * n - k2 * v_a)


@njit(cache=True, error_model="numpy", inline="always")
def static_inverse(f: float, v_a: float, k1: float, k2: float) -> float:
    """Shaft rate n [rad/s] with static_thrust(n, v_a, k1, k2) = f: the exact inverse of
    eq. (39), the solution of smallest |n| (sign of f; n = 0 at f = 0).

    With h = K2 v_a / (2 K1) [rad/s] and q = |f| / K1 [(rad/s)^2] this is
    n = sign(f) (|h| + sqrt(h^2 + q)) when sign(f) h >= 0, and the equal form
    n = sign(f) q / (|h| + sqrt(h^2 + q)) otherwise (no cancellation, no underflow of small
    thrusts). It jumps by K2 |v_a| / K1 where f crosses 0 with v_a != 0 (module docstring).

    Parameters
    ----------
    f : float
        Thrust [N].
    v_a : float
        Axial inflow speed [m/s].
    k1 : float
        K1 > 0 [N/(rad/s)^2].
    k2 : float
        K2 >= 0 [N/((rad/s)(m/s))].
    """
    if f == 0.0:
        return 0.0
    h = k2 * v_a / (2.0 * k1)
    q = abs(f) / k1
    root = math.sqrt(h * h + q)
    sgn = 1.0 if f > 0.0 else -1.0
    if sgn * h >= 0.0:
        return sgn * (abs(h) + root)
    return sgn * q / (abs(h) + root)


@njit(cache=True, error_model="numpy")
def static_thrust_all(
    n: np.ndarray, v_a: np.ndarray, k1: np.ndarray, k2: np.ndarray, f_out: np.ndarray
) -> None:
    """:func:`static_thrust` per thruster: f_out (n,) [N] from n (n,) [rad/s], v_a (n,)
    [m/s], K1 (n,), K2 (n,)."""
    for i in range(n.shape[0]):
        f_out[i] = static_thrust(n[i], v_a[i], k1[i], k2[i])


@njit(cache=True, error_model="numpy")
def static_inverse_all(
    f: np.ndarray, v_a: np.ndarray, k1: np.ndarray, k2: np.ndarray, n_out: np.ndarray
) -> None:
    """:func:`static_inverse` per thruster: n_out (n,) [rad/s] from f (n,) [N], v_a (n,)
    [m/s], K1 (n,), K2 (n,)."""
    for i in range(f.shape[0]):
        n_out[i] = static_inverse(f[i], v_a[i], k1[i], k2[i])


@njit(cache=True, error_model="numpy")
def thrust_limits(
    v_a: np.ndarray,
    k1: np.ndarray,
    k2: np.ndarray,
    n_max: np.ndarray,
    f_lo_out: np.ndarray,
    f_hi_out: np.ndarray,
) -> None:
    """Range of thrust reachable with |n| <= n_max at inflow v_a, per thruster.

    f(n) = |n| (K1 n - K2 v_a) is continuous on [-n_max, n_max] and its extremes there are
    at n = +-n_max or at n = 0 (its interior stationary points are a minimum on the side of
    sign(v_a) and a maximum below f(+-n_max) on the other), so
    f_hi = max(0, K1 n_max^2 - K2 n_max v_a), f_lo = min(0, -K1 n_max^2 - K2 n_max v_a).

    Parameters
    ----------
    v_a : (n,) float
        Axial inflow [m/s].
    k1, k2 : (n,) float
        K1 [N/(rad/s)^2], K2 [N/((rad/s)(m/s))].
    n_max : (n,) float
        Shaft-rate limits [rad/s] (``inf``: unlimited, giving -inf, inf).
    f_lo_out, f_hi_out : (n,) float
        Receive the bounds [N].
    """
    for i in range(v_a.shape[0]):
        if math.isinf(n_max[i]):
            f_lo_out[i] = -math.inf
            f_hi_out[i] = math.inf
            continue
        m = n_max[i]
        f_hi_out[i] = max(0.0, m * (k1[i] * m - k2[i] * v_a[i]))
        f_lo_out[i] = min(0.0, -m * (k1[i] * m + k2[i] * v_a[i]))


@njit(cache=True, error_model="numpy")
def saturated_inverse(f: float, v_a: float, k1: float, k2: float, n_max: float) -> float:
    """Shaft rate for thrust f with |n| <= n_max: the inverse of f clamped to
    [f_lo(v_a), f_hi(v_a)] (:func:`thrust_limits`), so static_thrust of the result is the
    reachable thrust nearest to f [rad/s]."""
    if math.isinf(n_max):
        return static_inverse(f, v_a, k1, k2)
    hi = max(0.0, n_max * (k1 * n_max - k2 * v_a))
    lo = min(0.0, -n_max * (k1 * n_max + k2 * v_a))
    fc = min(max(f, lo), hi)
    n = static_inverse(fc, v_a, k1, k2)
    # at the bound itself the formula returns n_max up to rounding: keep it within the limit
    return min(max(n, -n_max), n_max)
