"""Environment of the vehicle: ocean current v_c and cable force tau_c (paper eqs. (1)-(2)).

The current is given in NED and enters the kinematics as the body-frame v_c = [R^T V_c; 0]
(paper eq. (2); the state v is the velocity relative to the water, on which the
hydrodynamic terms act). A Gauss-Markov current (Fossen 2021, eq. 8.3,
V' = -V / T + w) is sampled from its seed once, exactly discretised on a grid, and
linearly interpolated, so the ODE stays deterministic and every integrator sees the same
current.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from auvtrack.dynamics.schedules import PackedSchedule, pack
from auvtrack.dynamics.variations import VectorTarget, WrenchChange, schedule_terms
from auvtrack.io.config import Frozen, check_finite


class Current(Frozen):
    """Ocean current in NED.

    ``kind = "constant"``: ``velocity`` [m/s] (3). ``kind = "gauss_markov"``: mean
    ``velocity`` plus a first-order Gauss-Markov deviation per axis with stationary standard
    deviation ``sigma`` [m/s], correlation ``time_constant`` [s], sampled every
    ``sample_interval`` [s] and clipped to ``max_deviation`` [m/s] per axis (bounded).
    """

    kind: Literal["constant", "gauss_markov"] = "constant"
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_constant: float = Field(default=60.0, gt=0.0)
    sample_interval: float = Field(default=0.5, gt=0.0)
    max_deviation: float = Field(default=0.5, gt=0.0)

    @model_validator(mode="after")
    def _check(self) -> Current:
        check_finite([*self.velocity, *self.sigma], "current data")
        if any(s < 0 for s in self.sigma):
            raise ValueError("'sigma' must be >= 0")
        return self

    def table(self, t0: float, t_end: float, seed: int) -> CurrentTable:
        """The sampled current over [t0, t_end] (seeded)."""
        mean = np.asarray(self.velocity, dtype=float)
        if self.kind == "constant":
            return CurrentTable(np.array([t0, 1.0]), mean[None, :].copy())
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
        return CurrentTable(np.array([t0, dt]), mean + dev)


class CurrentTable:
    """Current samples on a uniform grid: ``grid = [t0, dt]``, ``values`` (n, 3) [m/s]."""

    def __init__(self, grid: np.ndarray, values: np.ndarray) -> None:
        self.grid = grid
        self.values = values

    def at(self, t: float) -> np.ndarray:
        out = np.empty(3)
        current_at(t, self.grid, self.values, out)
        return out


@njit(cache=True)
def current_at(t: float, grid: np.ndarray, values: np.ndarray, out: np.ndarray) -> None:
    """Linear interpolation of the current table at t (held beyond its ends)."""
    n = values.shape[0]
    if n == 1:
        for i in range(3):
            out[i] = values[0, i]
        return
    s = (t - grid[0]) / grid[1]
    if s <= 0.0:
        k, w = 0, 0.0
    elif s >= n - 1:
        k, w = n - 2, 1.0
    else:
        k = int(s)
        w = s - k
    for i in range(3):
        out[i] = (1.0 - w) * values[k, i] + w * values[k + 1, i]


class Wrench(Frozen):
    """A body-frame wrench over time [N, N m]: ``base`` plus ``changes``."""

    base: tuple[float, float, float, float, float, float] = (0.0,) * 6
    changes: tuple[WrenchChange, ...] = ()

    @model_validator(mode="after")
    def _finite(self) -> Wrench:
        check_finite(list(self.base), "base")
        return self

    def packed(self, seed: int = 0) -> PackedSchedule:
        children = np.random.SeedSequence(seed).spawn(max(1, len(self.changes)))
        terms = []
        target = VectorTarget()
        for change, child in zip(self.changes, children, strict=False):
            terms += schedule_terms(change, target, np.random.default_rng(child))
        return pack(np.asarray(self.base, dtype=float), terms)
