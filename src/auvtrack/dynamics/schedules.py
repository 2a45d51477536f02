"""Time variation of physical parameters (paper Section 2 and Theorem 1's assumptions).

Every time-varying quantity of the plant is written as an affine sum of scalar profiles,

    p(t) = p0 + sum_j  delta_j * f_j(t) ** power_j,        power_j in {1, 2},

where ``p`` is a packed parameter vector (the vehicle's, see
:mod:`auvtrack.dynamics.vehicle`, or a 6-vector force), ``delta_j`` a sparse vector and
``f_j`` one of three windowed primitives:

=========  ===============================================  ==========================
kind       f(t) on its window [t_on, t_off), 0 elsewhere      parameters (a, b)
=========  ===============================================  ==========================
CONST      1                                                 -
SIN        sin(a (t - t_ref) + b), t_ref = t_on or 0        a = omega [rad/s], b = phase
RAMP       clip((t - a) / (b - a), 0, 1)                     a = t_start, b = t_end
=========  ===============================================  ==========================

Jumps are CONST terms that switch on at their instant. The window edges (and the kinks of
ramps) are *breakpoints*: the integrators stop exactly there and restart, and profile
activity is decided from the segment being integrated, never smeared over a step.

The user-facing schedules (constant, jumps, periodic, ramp, bounded random) and the physical
events (sample pickup, sloshing) all compile to such terms; the quadratic terms
(``power = 2``) make moving masses exact (inertia about the origin is quadratic in the
position of the mass).

The numba kernels use ``error_model="numpy"``: a division by zero gives inf/nan instead of
raising, so the closed-loop kernels that inline them keep no exception branch
(:mod:`auvtrack.sim.loop`, "Cost").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

CONST = 0
SIN = 1
RAMP = 2

INF = math.inf


@dataclass(frozen=True)
class Term:
    """One term delta * f(t)**power of a schedule.

    Attributes
    ----------
    kind : int
        CONST, SIN or RAMP.
    t_on, t_off : float
        Window [t_on, t_off) [s]; use -inf / inf for unbounded.
    a, b : float
        Primitive parameters (see module docstring).
    power : int
        1 or 2.
    delta : dict[int, float]
        Sparse change of the packed vector, index -> value (units of that entry).
    """

    kind: int
    t_on: float
    t_off: float
    a: float = 0.0
    b: float = 0.0
    power: int = 1
    delta: dict[int, float] = field(default_factory=dict)

    def breakpoints(self) -> list[float]:
        pts = [self.t_on, self.t_off]
        if self.kind == RAMP:
            pts += [self.a, self.b]
        return [p for p in pts if math.isfinite(p)]


@dataclass(frozen=True)
class PackedSchedule:
    """Numba-ready arrays of ``p(t) = p0 + sum_j delta_j f_j(t)**power_j``.

    Attributes
    ----------
    p0 : (n_p,) float
    kind : (n_terms,) int64
    par : (n_terms, 4) float — t_on, t_off, a, b
    power : (n_terms,) int64
    ptr : (n_terms + 1,) int64 — CSR row pointers into idx/val
    idx : (nnz,) int64
    val : (nnz,) float
    """

    p0: np.ndarray
    kind: np.ndarray
    par: np.ndarray
    power: np.ndarray
    ptr: np.ndarray
    idx: np.ndarray
    val: np.ndarray

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        return (self.p0, self.kind, self.par, self.power, self.ptr, self.idx, self.val)

    def breakpoints(self) -> np.ndarray:
        """Sorted unique instants where some term switches or kinks [s]."""
        pts: list[float] = []
        for j in range(self.kind.shape[0]):
            t_on, t_off, a, b = self.par[j]
            pts += [t_on, t_off]
            if self.kind[j] == RAMP:
                pts += [a, b]
        arr = np.array([p for p in pts if math.isfinite(p)], dtype=float)
        return np.unique(arr)

    def value(self, t: float, side: float | None = None) -> np.ndarray:
        """p(t) (right-continuous at breakpoints unless ``side`` names the segment)."""
        out = np.empty_like(self.p0)
        schedule_value(t, t if side is None else side, *self.arrays, out)
        return out

    def values(self, times: np.ndarray) -> np.ndarray:
        """p(t) at each of ``times`` (right-continuous), (n, len(p0)): :meth:`value` in one
        compiled loop (the monitors take p at every log point)."""
        ts = np.ascontiguousarray(times, dtype=float)
        out = np.empty((ts.shape[0], self.p0.shape[0]))
        schedule_values(ts, self.arrays, out)
        return out

    def rate(self, t: float, side: float | None = None) -> np.ndarray:
        """dp/dt of the smooth part (jumps excluded) [units of p per s]."""
        out = np.empty_like(self.p0)
        schedule_rate(t, t if side is None else side, *self.arrays, out)
        return out

    def accel(self, t: float, side: float | None = None) -> np.ndarray:
        """d2p/dt2 of the smooth part (jumps and ramp kinks excluded) [units of p per s^2]."""
        out = np.empty_like(self.p0)
        schedule_accel(t, t if side is None else side, *self.arrays, out)
        return out


def pack(p0: np.ndarray, terms: list[Term]) -> PackedSchedule:
    """Pack a nominal vector and its terms into :class:`PackedSchedule` arrays."""
    n = len(terms)
    kind = np.zeros(n, dtype=np.int64)
    par = np.zeros((n, 4))
    power = np.ones(n, dtype=np.int64)
    ptr = np.zeros(n + 1, dtype=np.int64)
    idx: list[int] = []
    val: list[float] = []
    for j, term in enumerate(terms):
        if term.power not in (1, 2):
            raise ValueError(f"term power must be 1 or 2, got {term.power}")
        if term.kind == RAMP and not term.b > term.a:
            raise ValueError("ramp end must be after its start")
        kind[j] = term.kind
        par[j] = (term.t_on, term.t_off, term.a, term.b)
        power[j] = term.power
        for i, v in sorted(term.delta.items()):
            if v != 0.0:
                idx.append(i)
                val.append(v)
        ptr[j + 1] = len(idx)
    return PackedSchedule(
        np.asarray(p0, dtype=float).copy(),
        kind,
        par,
        power,
        ptr,
        np.asarray(idx, dtype=np.int64),
        np.asarray(val, dtype=float),
    )


@njit(cache=True, error_model="numpy")
def _profile(kind: int, t: float, t_on: float, a: float, b: float) -> tuple[float, float, float]:
    """(f(t), f'(t), f''(t)) of an active primitive."""
    if kind == SIN:
        ref = t_on if t_on > -math.inf else 0.0
        arg = a * (t - ref) + b
        sn = math.sin(arg)
        return sn, a * math.cos(arg), -a * a * sn
    if kind == RAMP:
        if t <= a:
            return 0.0, 0.0, 0.0
        if t >= b:
            return 1.0, 0.0, 0.0
        return (t - a) / (b - a), 1.0 / (b - a), 0.0
    return 1.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def schedule_value(
    t: float,
    side: float,
    p0: np.ndarray,
    kind: np.ndarray,
    par: np.ndarray,
    power: np.ndarray,
    ptr: np.ndarray,
    idx: np.ndarray,
    val: np.ndarray,
    out: np.ndarray,
) -> None:
    """p(t) into ``out``. A term is active when t_on <= side < t_off: ``side`` is any instant
    inside the segment being integrated, so activity never changes within a step."""
    for i in range(p0.shape[0]):
        out[i] = p0[i]
    for j in range(kind.shape[0]):
        if not (par[j, 0] <= side < par[j, 1]):
            continue
        f, _, _ = _profile(kind[j], t, par[j, 0], par[j, 2], par[j, 3])
        if power[j] == 2:
            f = f * f
        for k in range(ptr[j], ptr[j + 1]):
            out[idx[k]] += val[k] * f


@njit(cache=True, error_model="numpy")
def schedule_values(ts: np.ndarray, arrays: tuple[np.ndarray, ...], out: np.ndarray) -> None:
    """p(t) at every t of ``ts`` (side = t: right-continuous) into the rows of ``out``;
    ``arrays``: :attr:`PackedSchedule.arrays`."""
    p0, kind, par, power, ptr, idx, val = arrays
    for i in range(ts.shape[0]):
        schedule_value(ts[i], ts[i], p0, kind, par, power, ptr, idx, val, out[i])


@njit(cache=True, error_model="numpy")
def schedule_rate(
    t: float,
    side: float,
    p0: np.ndarray,
    kind: np.ndarray,
    par: np.ndarray,
    power: np.ndarray,
    ptr: np.ndarray,
    idx: np.ndarray,
    val: np.ndarray,
    out: np.ndarray,
) -> None:
    """dp/dt of the smooth part (the jumps at window edges excluded) into ``out``."""
    for i in range(p0.shape[0]):
        out[i] = 0.0
    for j in range(kind.shape[0]):
        if not (par[j, 0] <= side < par[j, 1]):
            continue
        f, df, _ = _profile(kind[j], t, par[j, 0], par[j, 2], par[j, 3])
        if power[j] == 2:
            df = 2.0 * f * df
        if df == 0.0:
            continue
        for k in range(ptr[j], ptr[j + 1]):
            out[idx[k]] += val[k] * df


@njit(cache=True, error_model="numpy")
def schedule_accel(
    t: float,
    side: float,
    p0: np.ndarray,
    kind: np.ndarray,
    par: np.ndarray,
    power: np.ndarray,
    ptr: np.ndarray,
    idx: np.ndarray,
    val: np.ndarray,
    out: np.ndarray,
) -> None:
    """d2p/dt2 of the smooth part into ``out`` (ramps contribute 0 inside, their kinks are
    breakpoints; (f^2)'' = 2 f'^2 + 2 f f'')."""
    for i in range(p0.shape[0]):
        out[i] = 0.0
    for j in range(kind.shape[0]):
        if not (par[j, 0] <= side < par[j, 1]):
            continue
        f, df, ddf = _profile(kind[j], t, par[j, 0], par[j, 2], par[j, 3])
        if power[j] == 2:
            ddf = 2.0 * df * df + 2.0 * f * ddf
        if ddf == 0.0:
            continue
        for k in range(ptr[j], ptr[j + 1]):
            out[idx[k]] += val[k] * ddf


# --------------------------------------------------------------------------------------
# Seeded random profiles (drawn once when a schedule is compiled).
# --------------------------------------------------------------------------------------


def random_jump_levels(
    rng: np.random.Generator, t_start: float, t_end: float, interval: float
) -> tuple[np.ndarray, np.ndarray]:
    """Instants and levels in [-1, 1] of a seeded piecewise-constant random profile."""
    n = max(1, math.ceil((t_end - t_start) / interval))
    times = t_start + interval * np.arange(n)
    levels = rng.uniform(-1.0, 1.0, size=n)
    return times, levels


def random_smooth_modes(
    rng: np.random.Generator, bandwidth_hz: float, n_modes: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies [Hz], phases and weights (sum of |weights| = 1) of a seeded band-limited
    random profile sum_k w_k sin(2 pi f_k t + phi_k); bounded by 1 by construction."""
    freqs = rng.uniform(0.05 * bandwidth_hz, bandwidth_hz, size=n_modes)
    phases = rng.uniform(0.0, 2 * math.pi, size=n_modes)
    weights = rng.uniform(0.5, 1.0, size=n_modes)
    weights = weights / np.sum(np.abs(weights))
    return freqs, phases, weights
