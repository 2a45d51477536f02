"""User-facing time variation of a vehicle's parameters: schedules and physical events.

A *schedule* changes one parameter group along a profile:

================  ===============================================  ==============
parameter         delta (the change, shape)                         notes
================  ===============================================  ==============
mass              kg (scalar)                                       point mass at
                                                                    ``position``
inertia           kg m^2: 3 (diagonal) or 3x3                      about the CoG
r_g               m: 3                                              CoG shift of the
                                                                    nominal mass
volume            m^3 (scalar)                                      at ``position``
r_b               m: 3                                              CoB shift
added_mass        6 (diagonal) or 6x6
damping_linear    6 (diagonal) or 6x6
damping_quadratic 6 (diagonal of D_qi) or 6 x 6x6
================  ===============================================  ==============

kinds: ``constant`` (from ``start``), ``jumps`` (``times`` and one ``deltas`` entry per
time, each adding to the previous), ``periodic`` (``delta`` is the amplitude, ``frequency_hz``,
``phase``, ``start``, ``stop``), ``ramp`` (from 0 at ``start`` to ``delta`` at ``end``),
``random_jumps`` (a new level uniform in [-1, 1] x delta every ``interval`` s between
``start`` and ``stop``), ``random_smooth`` (band-limited, |change| <= |delta| elementwise,
``bandwidth_hz``, ``n_modes``). Random kinds are seeded from the vehicle's seed.

*Events* are physically consistent changes: :class:`SamplePickup` (mass, weight, CoG and
inertia change together, exactly at an instant) and :class:`Sloshing` (a free liquid mass
oscillating in a tank: periodic CoG and inertia).

Every change compiles exactly to the terms of :mod:`auvtrack.dynamics.schedules`. Moving
masses are exact because inertia about the body origin, I_o = I_g - m S(r_g)^2, is
quadratic in the position of the moving mass: the quadratic part becomes ``power = 2``
terms (or, for sums of sines, products expanded into sines of sums and differences).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.schedules import (
    CONST,
    INF,
    RAMP,
    SIN,
    Term,
    random_jump_levels,
    random_smooth_modes,
)
from auvtrack.dynamics.spec import VehicleSpec
from auvtrack.io.config import Frozen, check_finite

Parameter = Literal[
    "mass",
    "inertia",
    "r_g",
    "volume",
    "r_b",
    "added_mass",
    "damping_linear",
    "damping_quadratic",
]

_SHAPES: dict[str, tuple[tuple[int, ...], ...]] = {
    "mass": ((),),
    "inertia": ((3,), (3, 3)),
    "r_g": ((3,),),
    "volume": ((),),
    "r_b": ((3,),),
    "added_mass": ((6,), (6, 6)),
    "damping_linear": ((6,), (6, 6)),
    "damping_quadratic": ((6,), (6, 6, 6)),
}

Number = float | list[float] | list[list[float]] | list[list[list[float]]]


def _check_shape(parameter: str, value: Number, what: str) -> None:
    check_finite(value, what)
    shape = np.shape(np.asarray(value, dtype=float))
    allowed = _SHAPES[parameter]
    if shape not in allowed:
        names = " or ".join("scalar" if s == () else "x".join(map(str, s)) for s in allowed)
        raise ValueError(
            f"{what} of parameter '{parameter}' must have shape {names}, got "
            f"{'scalar' if shape == () else 'x'.join(map(str, shape))}"
        )


class ParameterSchedule(Frozen):
    """A schedule of one parameter group (see the module docstring for fields)."""

    parameter: Parameter
    kind: Literal["constant", "jumps", "periodic", "ramp", "random_jumps", "random_smooth"]
    delta: Number | None = None
    times: list[float] | None = None
    deltas: list[Number] | None = None
    start: float | None = None
    stop: float | None = None
    end: float | None = None
    frequency_hz: float | None = Field(default=None, gt=0.0)
    phase: float = 0.0
    interval: float | None = Field(default=None, gt=0.0)
    bandwidth_hz: float | None = Field(default=None, gt=0.0)
    n_modes: int = Field(default=6, ge=1, le=32)
    position: tuple[float, float, float] | None = None

    @model_validator(mode="after")
    def _fields_for_kind(self) -> ParameterSchedule:
        need: dict[str, tuple[str, ...]] = {
            "constant": ("delta",),
            "jumps": ("times", "deltas"),
            "periodic": ("delta", "frequency_hz"),
            "ramp": ("delta", "start", "end"),
            "random_jumps": ("delta", "interval", "start", "stop"),
            "random_smooth": ("delta", "bandwidth_hz"),
        }
        for name in need[self.kind]:
            if getattr(self, name) is None:
                raise ValueError(f"kind '{self.kind}' needs '{name}'")
        used = set(need[self.kind]) | {"parameter", "kind", "position"}
        optional = {
            "constant": {"start"},
            "jumps": set(),
            "periodic": {"start", "stop", "phase"},
            "ramp": set(),
            "random_jumps": set(),
            "random_smooth": {"n_modes"},
        }[self.kind]
        for name in self.model_fields_set - used - optional:
            raise ValueError(f"kind '{self.kind}' does not take '{name}'")
        if self.position is not None and self.parameter not in ("mass", "volume"):
            raise ValueError("'position' applies only to parameters 'mass' and 'volume'")
        if self.delta is not None:
            _check_shape(self.parameter, self.delta, "delta")
        if self.kind == "jumps":
            assert self.times is not None and self.deltas is not None
            if len(self.times) != len(self.deltas):
                raise ValueError(
                    f"'times' ({len(self.times)}) and 'deltas' ({len(self.deltas)}) must have "
                    "the same length"
                )
            check_finite(self.times, "times")
            if any(b <= a for a, b in zip(self.times, self.times[1:], strict=False)):
                raise ValueError("'times' must be strictly increasing")
            for d in self.deltas:
                _check_shape(self.parameter, d, "each entry of deltas")
        if self.kind == "ramp":
            assert self.start is not None and self.end is not None
            if not self.end > self.start:
                raise ValueError(f"ramp 'end' ({self.end}) must be after 'start' ({self.start})")
        if self.kind in ("random_jumps",) or (self.start is not None and self.stop is not None):
            if self.start is not None and self.stop is not None and not self.stop > self.start:
                raise ValueError(f"'stop' ({self.stop}) must be after 'start' ({self.start})")
        return self


class WrenchChange(Frozen):
    """A change of a body-frame wrench (cable force, open-loop thrust) [N, N m]: the same
    kinds and keys as :class:`ParameterSchedule`, with 6-vector ``delta`` / ``deltas``."""

    kind: Literal["constant", "jumps", "periodic", "ramp", "random_jumps", "random_smooth"]
    delta: tuple[float, float, float, float, float, float] | None = None
    times: list[float] | None = None
    deltas: list[tuple[float, float, float, float, float, float]] | None = None
    start: float | None = None
    stop: float | None = None
    end: float | None = None
    frequency_hz: float | None = Field(default=None, gt=0.0)
    phase: float = 0.0
    interval: float | None = Field(default=None, gt=0.0)
    bandwidth_hz: float | None = Field(default=None, gt=0.0)
    n_modes: int = Field(default=6, ge=1, le=32)

    @model_validator(mode="after")
    def _fields_for_kind(self) -> WrenchChange:
        # Reuse the checks of ParameterSchedule on an equivalent 6-vector schedule.
        data = self.model_dump(exclude_unset=True)
        data["parameter"] = "added_mass"  # any 6-vector parameter: same shape rules
        ParameterSchedule.model_validate(
            {k: (list(v) if isinstance(v, tuple) else v) for k, v in data.items()}
        )
        return self


class SamplePickup(Frozen):
    """A sample of ``mass`` [kg] taken aboard at ``time`` [s] and stowed at ``position`` (body
    frame, m): mass, weight, CoG and inertia change together at that instant (point mass).
    ``volume`` [m^3] is the sample's own displaced volume if it stays wetted (0: it is held
    inside a sealed container or the hull)."""

    kind: Literal["sample_pickup"] = "sample_pickup"
    time: float
    mass: float = Field(gt=0.0)
    position: tuple[float, float, float]
    volume: float = Field(default=0.0, ge=0.0)

    @field_validator("position")
    @classmethod
    def _finite(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        check_finite(v, "position")
        return v


class Sloshing(Frozen):
    """A free liquid mass ``mass`` [kg] (part of the vehicle's mass) oscillating about
    ``position`` [m] along ``direction`` with ``amplitude`` [m] at ``frequency_hz``, from
    ``start`` to ``stop`` [s]. Its position is position + amplitude sin(2 pi f (t - start))
    direction. ``stop`` is moved to the nearest whole period after ``start`` so the liquid
    comes to rest at its mean position (CoG and inertia continuous)."""

    kind: Literal["sloshing"] = "sloshing"
    start: float
    stop: float
    mass: float = Field(gt=0.0)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    amplitude: float = Field(gt=0.0)
    frequency_hz: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _check(self) -> Sloshing:
        check_finite([self.start, self.stop, *self.position, *self.direction], "sloshing data")
        if not self.stop > self.start:
            raise ValueError(f"'stop' ({self.stop}) must be after 'start' ({self.start})")
        n = float(np.linalg.norm(self.direction))
        if abs(n - 1.0) > 1e-6:
            raise ValueError(f"'direction' must be a unit vector (norm {n:.6g})")
        return self

    @property
    def effective_stop(self) -> float:
        """``stop`` rounded to a whole number (at least 1) of periods after ``start``."""
        period = 1.0 / self.frequency_hz
        n = max(1, round((self.stop - self.start) / period))
        return self.start + n * period


#: Any variation; in files the ``kind`` key tells which.
Variation = Annotated[ParameterSchedule | SamplePickup | Sloshing, Field(discriminator="kind")]


# --------------------------------------------------------------------------------------
# Compilation to terms
# --------------------------------------------------------------------------------------


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _sparse(vec: np.ndarray) -> dict[int, float]:
    return {int(i): float(vec[i]) for i in np.flatnonzero(vec)}


def _point_mass_delta(m: float, r: np.ndarray) -> np.ndarray:
    """Packed change of adding a point mass m at r: (m, m r, -m S(r)^2)."""
    d = np.zeros(mdl.N_P)
    s = _skew(r)
    d[mdl.P_M] = m
    d[mdl.P_H : mdl.P_H + 3] = m * r
    d[mdl.P_IO : mdl.P_IO + 9] = (-m * s @ s).ravel()
    return d


def _moving_mass_parts(m: float, r0: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For a mass m moving from r0 to r0 + a f: packed change = lin * f + quad * f^2."""
    s0, sa = _skew(r0), _skew(a)
    lin = np.zeros(mdl.N_P)
    quad = np.zeros(mdl.N_P)
    lin[mdl.P_H : mdl.P_H + 3] = m * a
    lin[mdl.P_IO : mdl.P_IO + 9] = (-m * (s0 @ sa + sa @ s0)).ravel()
    quad[mdl.P_IO : mdl.P_IO + 9] = (-m * sa @ sa).ravel()
    return lin, quad


class _Target:
    """Maps an offset x of a parameter group to the exact packed change Delta p(x)."""

    def __init__(self, sched: ParameterSchedule, spec: VehicleSpec, p0: np.ndarray) -> None:
        self.param = sched.parameter
        self.p0 = p0
        hs = spec.hydrostatics
        self.rho_g = hs.fluid_density * hs.gravity
        self.m0 = float(p0[mdl.P_M])
        self.r_g0 = p0[mdl.P_H : mdl.P_H + 3] / self.m0
        self.b0 = float(p0[mdl.P_B])
        self.r_b0 = p0[mdl.P_BR : mdl.P_BR + 3] / self.b0
        if sched.position is not None:
            self.position = np.asarray(sched.position, dtype=float)
        else:
            self.position = self.r_b0 if self.param == "volume" else self.r_g0

    def linear(self, x: np.ndarray) -> np.ndarray:
        """Packed change, linear part (everything except the quadratic part of r_g)."""
        d = np.zeros(mdl.N_P)
        x = np.asarray(x, dtype=float)
        if self.param == "mass":
            return _point_mass_delta(float(x), self.position)
        if self.param == "inertia":
            mat = np.diag(x) if x.shape == (3,) else x
            d[mdl.P_IO : mdl.P_IO + 9] = mat.ravel()
        elif self.param == "r_g":
            lin, _ = _moving_mass_parts(self.m0, self.r_g0, x)
            return lin
        elif self.param == "volume":
            d[mdl.P_B] = self.rho_g * float(x)
            d[mdl.P_BR : mdl.P_BR + 3] = self.rho_g * float(x) * self.position
        elif self.param == "r_b":
            d[mdl.P_BR : mdl.P_BR + 3] = self.b0 * x
        elif self.param in ("added_mass", "damping_linear"):
            mat = np.diag(x) if x.shape == (6,) else x
            base = mdl.P_MA if self.param == "added_mass" else mdl.P_DL
            d[base : base + 36] = mat.ravel()
        elif self.param == "damping_quadratic":
            if x.shape == (6,):
                full = np.zeros((6, 6, 6))
                for i in range(6):
                    full[i, i, i] = x[i]
            else:
                full = x
            d[mdl.P_DQ : mdl.P_DQ + 216] = full.ravel()
        return d

    def quadratic(self, x: np.ndarray) -> np.ndarray | None:
        """Packed change multiplying f^2 for a profile x f(t), or None if linear."""
        if self.param != "r_g":
            return None
        _, quad = _moving_mass_parts(self.m0, self.r_g0, np.asarray(x, dtype=float))
        return quad

    def exact(self, x_from: np.ndarray, x_to: np.ndarray) -> np.ndarray:
        """Exact packed change when the offset goes from x_from to x_to."""
        x_from = np.asarray(x_from, dtype=float)
        x_to = np.asarray(x_to, dtype=float)
        d = self.linear(x_to) - self.linear(x_from)
        if self.param == "r_g":
            q_to = self.quadratic(x_to)
            q_from = self.quadratic(x_from)
            assert q_to is not None and q_from is not None
            d = d + q_to - q_from
        return d


def _sines_terms(
    lin: np.ndarray,
    quad: np.ndarray | None,
    omegas: np.ndarray,
    phases: np.ndarray,
    weights: np.ndarray,
    t_on: float,
    t_off: float,
) -> list[Term]:
    """Terms of lin f + quad f^2 for f = sum_k w_k sin(omega_k (t - t_ref) + phi_k)."""
    terms = [
        Term(SIN, t_on, t_off, float(w_), float(ph), delta=_sparse(lin * wk))
        for w_, ph, wk in zip(omegas, phases, weights, strict=True)
    ]
    if quad is not None:
        # sin x sin y = 1/2 [cos(x - y) - cos(x + y)],  cos z = sin(z + pi/2)
        n = len(omegas)
        const = 0.0
        for k in range(n):
            for l in range(n):
                c = 0.5 * weights[k] * weights[l]
                dw = omegas[k] - omegas[l]
                dp = phases[k] - phases[l]
                if dw == 0.0:
                    const += c * math.cos(dp)
                else:
                    terms.append(
                        Term(
                            SIN,
                            t_on,
                            t_off,
                            float(dw),
                            float(dp + math.pi / 2),
                            delta=_sparse(quad * c),
                        )
                    )
                terms.append(
                    Term(
                        SIN,
                        t_on,
                        t_off,
                        float(omegas[k] + omegas[l]),
                        float(phases[k] + phases[l] + math.pi / 2),
                        delta=_sparse(-quad * c),
                    )
                )
        if const != 0.0:
            terms.append(Term(CONST, t_on, t_off, delta=_sparse(quad * const)))
    return terms


class VectorTarget:
    """Target of a schedule on a plain vector (a wrench): Delta p(x) = x, linear."""

    def linear(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float).ravel().copy()

    def quadratic(self, x: np.ndarray) -> np.ndarray | None:
        return None

    def exact(self, x_from: np.ndarray, x_to: np.ndarray) -> np.ndarray:
        return self.linear(np.asarray(x_to, dtype=float) - np.asarray(x_from, dtype=float))


def schedule_terms(
    sched: ParameterSchedule | WrenchChange,
    target: _Target | VectorTarget,
    rng: np.random.Generator,
) -> list[Term]:
    """Terms of one schedule on ``target`` (a vehicle parameter group or a plain vector)."""
    first = sched.delta if sched.delta is not None else (sched.deltas or [0.0])[0]
    zero = np.zeros_like(np.asarray(first, dtype=float))
    if sched.kind in ("jumps", "random_jumps", "constant"):
        if sched.kind == "constant":
            times = [sched.start if sched.start is not None else -INF]
            offsets = [np.asarray(sched.delta, dtype=float)]
        elif sched.kind == "jumps":
            assert sched.times is not None and sched.deltas is not None
            times = list(sched.times)
            offsets = list(np.cumsum([np.asarray(d, dtype=float) for d in sched.deltas], axis=0))
        else:
            assert sched.start is not None and sched.stop is not None
            assert sched.interval is not None
            t_jump, levels = random_jump_levels(rng, sched.start, sched.stop, sched.interval)
            delta = np.asarray(sched.delta, dtype=float)
            times = [*t_jump.tolist(), sched.stop]
            offsets = [lv * delta for lv in levels] + [zero]
        terms = []
        prev = zero
        for t_k, off in zip(times, offsets, strict=True):
            terms.append(Term(CONST, float(t_k), INF, delta=_sparse(target.exact(prev, off))))
            prev = off
        return terms
    delta = np.asarray(sched.delta, dtype=float)
    lin = target.linear(delta)
    quad = target.quadratic(delta)
    if sched.kind == "ramp":
        assert sched.start is not None and sched.end is not None
        terms = [Term(RAMP, -INF, INF, sched.start, sched.end, delta=_sparse(lin))]
        if quad is not None:
            terms.append(Term(RAMP, -INF, INF, sched.start, sched.end, 2, _sparse(quad)))
        return terms
    t_on = sched.start if sched.start is not None else -INF
    t_off = sched.stop if sched.stop is not None else INF
    if sched.kind == "periodic":
        assert sched.frequency_hz is not None
        omegas = np.array([2 * math.pi * sched.frequency_hz])
        phases = np.array([sched.phase])
        weights = np.array([1.0])
    else:
        assert sched.bandwidth_hz is not None
        freqs, phases, weights = random_smooth_modes(rng, sched.bandwidth_hz, sched.n_modes)
        omegas = 2 * math.pi * freqs
    return _sines_terms(lin, quad, omegas, phases, weights, t_on, t_off)


def _sloshing_terms(ev: Sloshing) -> list[Term]:
    a = ev.amplitude * np.asarray(ev.direction, dtype=float)
    lin, quad = _moving_mass_parts(ev.mass, np.asarray(ev.position, dtype=float), a)
    omega = 2 * math.pi * ev.frequency_hz
    return _sines_terms(
        lin,
        quad,
        np.array([omega]),
        np.array([0.0]),
        np.array([1.0]),
        ev.start,
        ev.effective_stop,
    )


def _pickup_terms(ev: SamplePickup, spec: VehicleSpec) -> list[Term]:
    r = np.asarray(ev.position, dtype=float)
    d = _point_mass_delta(ev.mass, r)
    if ev.volume > 0.0:
        rho_g = spec.hydrostatics.fluid_density * spec.hydrostatics.gravity
        d[mdl.P_B] += rho_g * ev.volume
        d[mdl.P_BR : mdl.P_BR + 3] += rho_g * ev.volume * r
    return [Term(CONST, ev.time, INF, delta=_sparse(d))]


def compile_variations(
    spec: VehicleSpec,
    p0: np.ndarray,
    variations: tuple[ParameterSchedule | SamplePickup | Sloshing, ...],
    seed: int,
) -> list[Term]:
    """All terms of ``variations`` (in order), random ones seeded by spawning
    ``SeedSequence(seed)`` once per variation."""
    children = np.random.SeedSequence(seed).spawn(max(1, len(variations)))
    terms: list[Term] = []
    for var, child in zip(variations, children, strict=False):
        rng = np.random.default_rng(child)
        if isinstance(var, ParameterSchedule):
            terms += schedule_terms(var, _Target(var, spec, p0), rng)
        elif isinstance(var, SamplePickup):
            terms += _pickup_terms(var, spec)
        elif isinstance(var, Sloshing):
            terms += _sloshing_terms(var)
        else:  # pragma: no cover - guarded by the type
            raise TypeError(f"not a variation: {var!r}")
    return terms
