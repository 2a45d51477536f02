"""Controllers side by side on one plant and mission (issue 4: "baselines to beat").

Every contender runs on the same vehicle, mission (with its events), actuators, integrator
and seed; each is tuned from the vehicle's own gains (the preset its file names: for the
RexROV the paper's Section 7 gains; :func:`auvtrack.experiments.scenario.vehicle_gains`) to
the same closed-loop bandwidth, as documented in docs/controller.md ("Baselines"):

==================  ======================================================================
name                controller
==================  ======================================================================
adaptive            the paper's law (eqs. (9)-(12)) with the vehicle's gains, U(0) = 0
adaptive-fast       the same law with every Gamma_k 100 x the vehicle's
no-adaptation       the same law with adaptation off (U = 0 throughout)
computed-torque     law (11) with U_k frozen at the nominal U_k* (exact constant model)
computed-torque-30  the same with every nominal matrix 30 % low (a model error)
pid                 nonlinear PID, K_d = K_v + diag(M) K_p, K_p' = K_v K_p + I, T_i = 5 s
==================  ======================================================================

Metrics per run (:class:`ComparisonRow`): RMS and peak of ||eta~[:3]|| and ||eta~[3:]||,
peak error and settling time after each sample pickup, peak thrust, and the mechanical work
of the thrust, integral of |tau_t^T nu| dt.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from auvtrack.control.computed_torque import ComputedTorque
from auvtrack.control.pid import PID, matched_pid_gains
from auvtrack.control.speed_gradient import SpeedGradient
from auvtrack.dynamics.vehicle import Vehicle
from auvtrack.errors import ConfigError
from auvtrack.experiments.metrics import (
    attitude_error_norm,
    position_error_norm,
    rms,
    window_peak,
)
from auvtrack.experiments.scenario import vehicle_gains
from auvtrack.sim.result import SimulationResult

#: Band the position error must return to, and stay in, for a pickup to count as settled [m].
SETTLING_BAND = 1e-3

ControllerFactory = Callable[[Vehicle], Any]


def _adaptive(scale: float) -> ControllerFactory:
    def make(vehicle: Vehicle) -> SpeedGradient:
        g = vehicle_gains(vehicle)
        gamma = [(np.asarray(x, dtype=float) * scale).tolist() for x in g.gamma]
        return SpeedGradient(g.model_copy(update={"gamma": gamma}))

    return make


def _no_adaptation(vehicle: Vehicle) -> SpeedGradient:
    return SpeedGradient(vehicle_gains(vehicle).model_copy(update={"adapt": [False] * 17}))


def _pid(vehicle: Vehicle) -> PID:
    return PID(matched_pid_gains(vehicle_gains(vehicle), vehicle.structure(0.0).M))


#: The contenders of ``auvtrack compare``, in table order.
CONTENDERS: dict[str, tuple[str, ControllerFactory]] = {
    "adaptive": ("the paper's law, the vehicle's gains, U(0) = 0", _adaptive(1.0)),
    "adaptive-fast": ("the paper's law, Gamma x 100", _adaptive(100.0)),
    "no-adaptation": ("the paper's law, adaptation off", _no_adaptation),
    "computed-torque": (
        "computed torque, exact nominal model",
        lambda v: ComputedTorque(v, vehicle_gains(v)),
    ),
    "computed-torque-30": (
        "computed torque, nominal model 30 % low",
        lambda v: ComputedTorque(v, vehicle_gains(v), model_error=-0.3),
    ),
    "pid": ("nonlinear PID at the same bandwidth, T_i = 5 s", _pid),
}


@dataclass(frozen=True)
class ComparisonRow:
    """One controller's metrics on the mission (SI units; angles in degrees where named)."""

    name: str
    description: str
    status: str
    rms_position_m: float
    peak_position_m: float
    rms_attitude_deg: float
    peak_attitude_deg: float
    peak_after_pickup_m: tuple[float, ...]
    settling_after_pickup_s: tuple[float, ...]
    peak_thrust_n: float
    thrust_work_j: float


def settling_time(t: np.ndarray, err: np.ndarray, start: float, stop: float, band: float) -> float:
    """Time after ``start`` from which ``err`` stays below ``band`` until ``stop`` [s];
    ``inf`` if it is still outside the band at the end of the window."""
    w = (t >= start) & (t <= stop)
    tw, ew = t[w], err[w]
    if tw.size == 0:
        raise ConfigError("the window holds no logged instant", key="window", value=(start, stop))
    outside = np.flatnonzero(ew >= band)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == tw.size - 1:
        return float("inf")
    return float(tw[last + 1] - start)


def pickup_times(mission: Any) -> list[float]:
    return [float(e.time) for e in getattr(mission, "events", ()) if e.kind == "sample"]


def row(
    name: str, description: str, result: SimulationResult, pickups: Sequence[float]
) -> ComparisonRow:
    """The metrics of one run."""
    t = result.time
    e = result["eta_err"]
    pos = position_error_norm(e)
    att = np.degrees(attitude_error_norm(e))
    ends = [*pickups[1:], float(t[-1])]
    peaks = tuple(float(window_peak(t, pos, a, b)) for a, b in zip(pickups, ends, strict=True))
    settle = tuple(
        settling_time(t, pos, a, b, SETTLING_BAND) for a, b in zip(pickups, ends, strict=True)
    )
    if "f_thr" in result.channels:
        peak_thrust = float(np.abs(result["f_thr"]).max())
    else:
        peak_thrust = float(np.linalg.norm(result["tau_t_b"][:, :3], axis=1).max())
    power = np.abs(np.einsum("ti,ti->t", result["tau_t_b"], result["nu_b"]))
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    return ComparisonRow(
        name=name,
        description=description,
        status=result.status,
        rms_position_m=float(rms(t, pos)),
        peak_position_m=float(pos.max()),
        rms_attitude_deg=float(rms(t, att)),
        peak_attitude_deg=float(att.max()),
        peak_after_pickup_m=peaks,
        settling_after_pickup_s=settle,
        peak_thrust_n=peak_thrust,
        thrust_work_j=work,
    )


def compare(
    vehicle: Vehicle,
    mission: Any,
    *,
    contenders: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
    extra: dict[str, tuple[str, Any]] | None = None,
    **simulate_kw: Any,
) -> tuple[list[ComparisonRow], dict[str, SimulationResult]]:
    """Run each contender on (vehicle, mission) with the same ``simulate`` keywords;
    ``extra``: more contenders, name -> (description, controller), after them (e.g. a
    scenario's plain-Python controller).

    Returns the rows (in order) and the results by name.
    """
    from auvtrack.sim.engine import simulate

    names = list(CONTENDERS) if contenders is None else list(contenders)
    unknown = [n for n in names if n not in CONTENDERS]
    if unknown:
        raise ConfigError(
            f"unknown controller(s); allowed: {', '.join(CONTENDERS)}",
            key="controllers",
            value=unknown,
        )
    clash = sorted(set(extra or {}) & set(names))
    if clash:
        raise ConfigError(
            "a contender of that name runs already; give the scenario another name",
            key="name",
            value=clash,
        )
    pickups = pickup_times(mission)
    rows, results = [], {}
    runs = [(n, CONTENDERS[n][0], CONTENDERS[n][1](vehicle)) for n in names]
    runs += [(n, d, c) for n, (d, c) in (extra or {}).items()]
    for name, desc, controller in runs:
        if progress is not None:
            progress(name)
        r = simulate(vehicle, mission, controller, **simulate_kw)
        results[name] = r
        rows.append(row(name, desc, r, pickups))
    return rows, results


def rows_as_records(rows: Sequence[ComparisonRow]) -> list[dict[str, Any]]:
    return [asdict(r) for r in rows]
