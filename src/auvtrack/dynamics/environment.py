"""Environment of the vehicle: ocean current v_c and cable force tau_c (paper eqs. (1)-(2)).

The current is given in NED and enters the kinematics as the body-frame v_c = [R^T V_c; 0]
(paper eq. (2); the state v is the velocity relative to the water, on which the
hydrodynamic terms act). A Gauss-Markov current (Fossen 2021, eq. 8.3,
V' = -V / T + w) is sampled from its seed once, exactly discretised on a grid, and
linearly interpolated, so the ODE stays deterministic and every integrator sees the same
current.

Both can change during a run (the "current changes, cable force changes" events of a
mission). A :class:`CurrentChange` sets the mean current to a new NED velocity at an
instant, reached linearly over a stated ramp; a :class:`WrenchLevel` sets the level of a
wrench (the cable force) to a new value at an instant, as a step or a linear ramp. Both
compile exactly to the piecewise-linear representations the numba kernels evaluate (the
knot table of :func:`current_at`, the terms of :mod:`auvtrack.dynamics.schedules`), and
their instants are breakpoints at which the integrators stop.

The numba kernels use ``error_model="numpy"``: a division by zero gives inf/nan instead of
raising, so the closed-loop kernels that inline them keep no exception branch
(:mod:`auvtrack.sim.loop`, "Cost").
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from auvtrack.dynamics.schedules import CONST, INF, RAMP, PackedSchedule, Term, pack
from auvtrack.dynamics.variations import VectorTarget, WrenchChange, schedule_terms
from auvtrack.io.config import Frozen, check_finite, validate

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Vec3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
Vec6 = tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat]

#: Width [s] of the linear transition that stands for a *step* of the current
#: (``ramp = 0``). :func:`current_at` is called without the integration segment (``side``)
#: that lets the parameter schedules jump exactly, so a discontinuity at a knot would be
#: seen from the wrong side by the last stage of the step that ends there. A transition over
#: [t, t + CURRENT_STEP_WINDOW], with both ends breakpoints, is integrated exactly instead;
#: the position it gives differs from that of an ideal step by at most
#: |Delta V_c| * CURRENT_STEP_WINDOW / 2 (0.15 um for a 0.3 m/s step).
CURRENT_STEP_WINDOW = 1e-6


class CurrentChange(Frozen):
    """From ``time`` [s] the mean current becomes ``velocity`` (NED [m/s]), linearly over
    ``ramp`` [s] (0: a step, realised over :data:`CURRENT_STEP_WINDOW`).

    The ramp starts at the value in force at ``time`` and is linear, so the current is
    continuous with slope (velocity - previous) / ramp on [time, time + ramp].
    """

    time: FiniteFloat
    velocity: Vec3
    ramp: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)

    @property
    def end(self) -> float:
        """Instant [s] at which the new velocity is reached."""
        return self.time + max(self.ramp, CURRENT_STEP_WINDOW)


class Current(Frozen):
    """Ocean current in NED.

    ``kind = "constant"``: ``velocity`` [m/s] (3). ``kind = "gauss_markov"``: mean
    ``velocity`` plus a first-order Gauss-Markov deviation per axis with stationary standard
    deviation ``sigma`` [m/s], correlation ``time_constant`` [s], sampled every
    ``sample_interval`` [s] and clipped to ``max_deviation`` [m/s] per axis (bounded).
    ``changes``: :class:`CurrentChange` entries in increasing time order, each ending
    (``time + ramp``) no later than the next one starts; they change the mean (the
    Gauss-Markov deviation, if any, adds on top).
    """

    kind: Literal["constant", "gauss_markov"] = "constant"
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_constant: float = Field(default=60.0, gt=0.0)
    sample_interval: float = Field(default=0.5, gt=0.0)
    max_deviation: float = Field(default=0.5, gt=0.0)
    changes: tuple[CurrentChange, ...] = ()

    @model_validator(mode="after")
    def _check(self) -> Current:
        check_finite([*self.velocity, *self.sigma], "current data")
        if any(s < 0 for s in self.sigma):
            raise ValueError("'sigma' must be >= 0")
        for i in range(1, len(self.changes)):
            prev, here = self.changes[i - 1], self.changes[i]
            if not here.time >= prev.end:
                raise ValueError(
                    f"changes[{i}] starts at {here.time:g} s, before changes[{i - 1}] ends at "
                    f"{prev.end:.9g} s (time + ramp, a step lasting {CURRENT_STEP_WINDOW:g} s): "
                    "changes must be in time order and must not overlap"
                )
        return self

    def with_changes(self, *changes: CurrentChange) -> Current:
        """A copy with ``changes`` appended to :attr:`changes` (kept in time order).

        Raises
        ------
        ConfigError
            If the changes overlap (key ``changes``).
        """
        merged = sorted((*self.changes, *changes), key=lambda c: c.time)
        data = self.model_dump(exclude={"changes"})
        data["changes"] = merged
        return validate(Current, data)

    def _mean_knots(self) -> tuple[np.ndarray, np.ndarray]:
        """Knots (m,) [s] and values (m, 3) [m/s] of the piecewise-linear mean (m >= 1)."""
        times: list[float] = []
        values: list[np.ndarray] = []
        prev = np.asarray(self.velocity, dtype=float)
        for ch in self.changes:
            new = np.asarray(ch.velocity, dtype=float)
            if not (times and times[-1] == ch.time):  # a touching previous end is this knot
                times.append(ch.time)
                values.append(prev)
            times.append(ch.end)
            values.append(new)
            prev = new
        if not times:
            return np.array([0.0]), prev[None, :].copy()
        return np.array(times), np.array(values)

    def breakpoints(self) -> np.ndarray:
        """Sorted instants [s] where the mean current kinks: each change's ``time`` and its
        end (``time + ramp``, or ``time + CURRENT_STEP_WINDOW`` for a step). The integrators
        stop there. (The Gauss-Markov grid is not included: it is continuous, as before.)"""
        if not self.changes:
            return np.empty(0)
        return np.unique(self._mean_knots()[0])

    def table(self, t0: float, t_end: float, seed: int) -> CurrentTable:
        """The sampled current over [t0, t_end] (seeded): knots and values for
        :func:`current_at`. Exact for the mean (it is piecewise linear); the Gauss-Markov
        deviation is sampled every ``sample_interval`` from ``t0`` and the sum is tabulated
        on the union of both sets of knots, so it is exact as well."""
        k_mean, v_mean = self._mean_knots()
        if self.kind == "constant":
            if not self.changes:
                return CurrentTable(np.array([t0]), v_mean)
            return CurrentTable(k_mean, v_mean)
        dt = self.sample_interval
        n = max(2, math.ceil((t_end - t0) / dt) + 2)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        a = math.exp(-dt / self.time_constant)
        sig = np.asarray(self.sigma, dtype=float)
        dev = np.empty((n, 3))
        dev[0] = rng.normal(size=3) * sig
        noise = rng.normal(size=(n - 1, 3)) * sig * math.sqrt(1.0 - a * a)
        for i in range(1, n):
            dev[i] = a * dev[i - 1] + noise[i - 1]
        dev = np.clip(dev, -self.max_deviation, self.max_deviation)
        nodes = t0 + dt * np.arange(n)
        if not self.changes:
            return CurrentTable(nodes, v_mean[0] + dev)
        knots = np.unique(np.concatenate([nodes, k_mean]))
        values = np.empty((knots.shape[0], 3))
        for i in range(3):
            values[:, i] = np.interp(knots, nodes, dev[:, i]) + np.interp(
                knots, k_mean, v_mean[:, i]
            )
        return CurrentTable(knots, values)


class CurrentTable:
    """The current as a piecewise-linear table: ``grid`` (n,) strictly increasing knot times
    [s] and ``values`` (n, 3) NED velocities [m/s] (n = 1: constant)."""

    def __init__(self, grid: np.ndarray, values: np.ndarray) -> None:
        self.grid = np.ascontiguousarray(grid, dtype=float)
        self.values = np.ascontiguousarray(values, dtype=float)
        if self.values.ndim != 2 or self.values.shape[1] != 3:
            raise ValueError(f"values must have shape (n, 3), got {self.values.shape}")
        if self.grid.shape != (self.values.shape[0],):
            raise ValueError(
                f"grid must have shape ({self.values.shape[0]},), got {self.grid.shape}"
            )
        if np.any(np.diff(self.grid) <= 0.0):
            raise ValueError("grid knots must be strictly increasing")

    def at(self, t: float) -> np.ndarray:
        """V_c(t), (3,) NED [m/s]."""
        out = np.empty(3)
        current_at(t, self.grid, self.values, out)
        return out


@njit(cache=True, error_model="numpy")
def current_at(t: float, grid: np.ndarray, values: np.ndarray, out: np.ndarray) -> None:
    """Linear interpolation of the current table at t, held beyond its ends.

    Parameters
    ----------
    t : float
        Time [s].
    grid : (n,) float
        Knot times [s], strictly increasing (any value when n = 1).
    values : (n, 3) float
        NED current at the knots [m/s].
    out : (3,) float
        Receives V_c(t) [m/s]. On [grid[k], grid[k+1]] it is
        (1 - w) values[k] + w values[k+1], w = (t - grid[k]) / (grid[k+1] - grid[k]),
        with k found by bisection.
    """
    n = values.shape[0]
    if n == 1 or t <= grid[0]:
        for i in range(3):
            out[i] = values[0, i]
        return
    if t >= grid[n - 1]:
        for i in range(3):
            out[i] = values[n - 1, i]
        return
    lo = _knot_interval(t, grid)
    hi = lo + 1
    w = (t - grid[lo]) / (grid[hi] - grid[lo])
    for i in range(3):
        out[i] = (1.0 - w) * values[lo, i] + w * values[hi, i]


@njit(cache=True, inline="always")
def _knot_interval(t: float, grid: np.ndarray) -> int:
    """The k with grid[k] <= t < grid[k+1], by bisection; grid[0] < t < grid[-1]."""
    lo, hi = 0, grid.shape[0] - 1  # grid[lo] < t < grid[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if grid[mid] <= t:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def current_rate(t: float, grid: np.ndarray, values: np.ndarray, out: np.ndarray) -> None:
    """dV_c/dt of :func:`current_at` at t into ``out`` (3,): the slope of the knot interval
    [grid[k], grid[k+1]) holding t (right-continuous at the knots); zero outside the table
    and for one knot."""
    for i in range(3):
        out[i] = 0.0
    n = values.shape[0]
    if n < 2 or t < grid[0] or t >= grid[n - 1]:
        return
    lo = _knot_interval(t, grid)
    h = grid[lo + 1] - grid[lo]
    for i in range(3):
        out[i] = (values[lo + 1, i] - values[lo, i]) / h


class WrenchLevel(Frozen):
    """From ``time`` [s] the level of a wrench becomes ``value`` (body frame [N, N m]),
    as a step (``ramp = 0``, exact at the instant: the schedule is right-continuous) or
    linearly over ``ramp`` [s] from the level in force at ``time``.

    A level replaces the wrench's ``base`` (and earlier levels); the
    :class:`~auvtrack.dynamics.variations.WrenchChange` entries of the same wrench add on
    top of it.
    """

    kind: Literal["level"] = "level"
    time: FiniteFloat
    value: Vec6
    ramp: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)

    @property
    def end(self) -> float:
        """Instant [s] at which ``value`` is reached."""
        return self.time + self.ramp


#: An entry of :attr:`Wrench.changes`; the ``kind`` key tells which.
WrenchEntry = Annotated[WrenchChange | WrenchLevel, Field(discriminator="kind")]


def _levels_in_order(changes: Iterable[WrenchChange | WrenchLevel]) -> list[WrenchLevel]:
    return sorted((c for c in changes if isinstance(c, WrenchLevel)), key=lambda c: c.time)


class Wrench(Frozen):
    """A body-frame wrench over time [N, N m]: ``base``, replaced by the :class:`WrenchLevel`
    entries of ``changes`` from their instants on, plus the
    :class:`~auvtrack.dynamics.variations.WrenchChange` entries (added)."""

    base: tuple[float, float, float, float, float, float] = (0.0,) * 6
    changes: tuple[WrenchEntry, ...] = ()

    @model_validator(mode="after")
    def _finite(self) -> Wrench:
        check_finite(list(self.base), "base")
        levels = _levels_in_order(self.changes)
        for prev, here in itertools.pairwise(levels):
            if not here.time > prev.time or here.time < prev.end:
                raise ValueError(
                    f"a level change at {here.time:g} s starts before the one at "
                    f"{prev.time:g} s has ended ({prev.end:g} s): level changes must not "
                    "overlap or share an instant"
                )
        return self

    def with_changes(self, *changes: WrenchChange | WrenchLevel) -> Wrench:
        """A copy with ``changes`` appended to :attr:`changes`.

        Raises
        ------
        ConfigError
            If level changes overlap (key ``changes``).
        """
        return validate(Wrench, {"base": self.base, "changes": (*self.changes, *changes)})

    def packed(self, seed: int = 0) -> PackedSchedule:
        """The wrench as a :class:`~auvtrack.dynamics.schedules.PackedSchedule` (6,).

        Levels compile to a CONST term (step) or a RAMP term of
        ``value - previous level``; random changes are seeded by spawning
        ``SeedSequence(seed)`` once per entry of ``changes``.
        """
        children = np.random.SeedSequence(seed).spawn(max(1, len(self.changes)))
        terms: list[Term] = []
        target = VectorTarget()
        for change, child in zip(self.changes, children, strict=False):
            if isinstance(change, WrenchChange):
                terms += schedule_terms(change, target, np.random.default_rng(child))
        prev = np.asarray(self.base, dtype=float)
        for lv in _levels_in_order(self.changes):
            new = np.asarray(lv.value, dtype=float)
            delta = {int(i): float(d) for i, d in enumerate(new - prev) if d != 0.0}
            if lv.ramp == 0.0:
                terms.append(Term(CONST, lv.time, INF, delta=delta))
            else:
                terms.append(Term(RAMP, -INF, INF, lv.time, lv.end, delta=delta))
            prev = new
        return pack(np.asarray(self.base, dtype=float), terms)
