"""Controllers side by side on one plant and mission (issue 4: "baselines to beat").

Every contender is a scenario's ``controller`` table (issue 18: ``compare`` runs from
scenarios): the comparison's base scenario (vehicle, mission with its events, actuators,
integrator, duration, seed) with that table is validated and run by
:func:`auvtrack.experiments.scenario.run_scenario`, the path of ``auvtrack run``, so a row
is exactly what ``auvtrack run`` gives for that scenario, on any vehicle, thruster model and
engine. Each built-in contender is tuned from the vehicle's own gains (the preset its file
names, ``defaults.gains``: for the RexROV the paper's Section 7 gains; else the paper's
gains scaled to it), which a scenario's controller table takes when it names none, to the
same closed-loop bandwidth, as documented in docs/controller.md ("Baselines"):

==================  ======================================================================
name                controller table
==================  ======================================================================
adaptive            ``kind = "speed_gradient"``: the paper's law (eqs. (9)-(12)), U(0) = 0
adaptive-fast       ``gamma_scale = 100``: the same law with every Gamma_k 100 x the
                    vehicle's
no-adaptation       the same law with the vehicle's gains inline and ``adapt`` all false
                    (U = 0 throughout)
computed-torque     ``kind = "computed_torque"``: law (11) with U_k frozen at the nominal
                    U_k* (exact constant model)
computed-torque-30  ``model_error = -0.3``: the same with every nominal matrix 30 % low
pid                 ``kind = "pid"``: nonlinear PID, K_d = K_v + diag(M) K_p,
                    K_p' = K_v K_p + I, T_i = 5 s
==================  ======================================================================

Metrics per run (:class:`ComparisonRow`): RMS and peak of ||eta~[:3]|| and ||eta~[3:]||,
peak error and settling time after each sample pickup, peak thrust, and the mechanical work
of the thrust, integral of |tau_t^T nu| dt.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from auvtrack.errors import ConfigError
from auvtrack.experiments.metrics import (
    attitude_error_norm,
    position_error_norm,
    rms,
    window_peak,
)
from auvtrack.sim.result import SimulationResult

#: Band the position error must return to, and stay in, for a pickup to count as settled [m].
SETTLING_BAND = 1e-3

#: The contenders of ``auvtrack compare``, in table order: name -> (description, the
#: scenario controller table). ``no-adaptation``'s table is made per base scenario
#: (:func:`contender_table`: the gains the ``adaptive`` contender resolves, inline).
CONTENDERS: dict[str, tuple[str, dict[str, Any]]] = {
    "adaptive": (
        "the paper's law, the vehicle's gains, U(0) = 0",
        {"kind": "speed_gradient"},
    ),
    "adaptive-fast": (
        "the paper's law, Gamma x 100",
        {"kind": "speed_gradient", "gamma_scale": 100.0},
    ),
    "no-adaptation": ("the paper's law, adaptation off", {"kind": "speed_gradient"}),
    "computed-torque": ("computed torque, exact nominal model", {"kind": "computed_torque"}),
    "computed-torque-30": (
        "computed torque, nominal model 30 % low",
        {"kind": "computed_torque", "model_error": -0.3},
    ),
    "pid": ("nonlinear PID at the same bandwidth, T_i = 5 s", {"kind": "pid"}),
}


def scenario_with(base: Mapping[str, Any], name: str, table: Mapping[str, Any]) -> Any:
    """The validated scenario that ``base`` (scenario data without a controller table, as
    a scenario file holds it) with the controller ``table`` describes, named ``name``."""
    from auvtrack.experiments.scenario import ScenarioSpec
    from auvtrack.io.config import validate

    if "controller" in base:
        raise ConfigError(
            "the base scenario of a comparison gives no controller: each contender gives "
            "its own",
            key="controller",
            value=base["controller"],
        )
    return validate(ScenarioSpec, {**base, "name": name, "controller": dict(table)})


def contender_table(name: str, base: Mapping[str, Any]) -> dict[str, Any]:
    """The controller table of the built-in contender ``name`` on the ``base`` scenario.

    ``no-adaptation`` is the speed-gradient law with the gains that ``adaptive`` resolves
    on this base (the vehicle's preset, with the scenario's variations applied for a
    ``similar`` scaling) written inline, with ``adapt`` false for all 17 groups."""
    if name not in CONTENDERS:
        raise ConfigError(
            f"unknown controller; allowed: {', '.join(CONTENDERS)}", key="controllers", value=name
        )
    table = dict(CONTENDERS[name][1])
    if name == "no-adaptation":
        from auvtrack.experiments.scenario import build

        law = build(scenario_with(base, "adaptive", table))["controller"]
        gains = law.gains.model_dump(mode="json")
        table["gains"] = {**gains, "adapt": [False] * len(gains["adapt"])}
    return table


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
    """The metrics of one run; ``pickups``: the instants of the mission's sample pickups
    [s], of which those the run reached (a short ``duration``, a run stopped early) count.
    """
    t = result.time
    pickups = [p for p in pickups if t[0] <= p <= t[-1]]
    e = result["eta_err"]
    pos = position_error_norm(e)
    att = np.degrees(attitude_error_norm(e))
    ends = [*pickups[1:], float(t[-1])][: len(pickups)]  # each pickup's window ends at the next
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
    base: Mapping[str, Any],
    *,
    contenders: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
    extra: Mapping[str, tuple[str, Mapping[str, Any]]] | None = None,
) -> tuple[list[ComparisonRow], dict[str, SimulationResult]]:
    """Run each contender on the ``base`` scenario (scenario data without a controller
    table: ``vehicle``, ``mission``, ``actuators``, ``integrator``, ``duration``,
    ``seed``, ...; what it leaves out is the vehicle's or the scenario default, as in a
    scenario file) through :func:`auvtrack.experiments.scenario.run_scenario`.

    ``contenders``: names of :data:`CONTENDERS` (default all); ``extra``: more contenders,
    name -> (description, controller table), after them (e.g. the controller of a scenario
    file, a plain-Python one). ``progress(name)`` is called as each contender starts.

    Returns the rows (in order) and the results by name; each result's ``scenario`` is the
    resolved scenario that made it.

    Raises
    ------
    ConfigError
        An unknown contender, a name given twice, or a scenario that does not validate
        (naming the key, as ``auvtrack run`` would).
    """
    from auvtrack.experiments.scenario import run_scenario
    from auvtrack.guidance.mission import load_mission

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
    runs = [(n, CONTENDERS[n][0], contender_table(n, base)) for n in names]
    runs += [(n, d, dict(t)) for n, (d, t) in (extra or {}).items()]
    specs = [(n, d, scenario_with(base, n, t)) for n, d, t in runs]  # all checked first
    rows, results = [], {}
    for name, desc, spec in specs:
        if progress is not None:
            progress(name)
        r = run_scenario(spec)
        results[name] = r
        rows.append(row(name, desc, r, pickup_times(load_mission(spec.mission))))
    return rows, results


def rows_as_records(rows: Sequence[ComparisonRow]) -> list[dict[str, Any]]:
    return [asdict(r) for r in rows]
