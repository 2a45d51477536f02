"""Efficiency ramps (fouling) and the observer-based fault detector (issue 20, item 1;
docs/faults.md, "Efficiency ramps" and "The observer-based detector").

The ramp: open loop with allocated thrusters (tests/sim/_open_loop.py) the produced thrust
is sat(B^+ tau) of a constant wrench, so the fault-free run gives it and the faulted run
must deliver k(t) times it, k(t) the linear ramp written here in closed form from the
fault's numbers (to 1e-12; the loop evaluates it as gain + slope (t - start)).

The detector: a short closed-loop run on the RexROV with the full chains, logged at every
step of the fixed-step engine, so that the logged ``fault_residual`` (f_thr - f_ideal, the
recorder's own evaluation at each step end) is the residual the detector saw. The detection
instants are recomputed here from that channel by the rule of docs/faults.md (the first
step end at which |r| has stayed above the threshold for the persistence) and compared
with the run's report; a fault-free run declares nothing, and the same run with the
threshold below its own largest residual declares (the premise). Until the first
declaration a run with the detector is the detector-free run bit for bit."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import auvtrack
from auvtrack.actuators.faults import (
    DEFAULT_PERSISTENCE,
    DEFAULT_THRESHOLD_FRACTION,
    FaultDetectorSpec,
    ThrusterFault,
    fault_table,
)
from auvtrack.actuators.motor import load_thruster_model
from auvtrack.control.speed_gradient import SpeedGradient, paper_gains
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import ScenarioSpec
from auvtrack.guidance.mission import parse_mission, shipped_missions
from auvtrack.io.config import read_toml, validate
from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4, ExponentialRK4, MultirateRK4, ScipyReference
from tests.sim._open_loop import open_loop

THRUST = (600.0, 100.0, 300.0, 0.0, 40.0, 20.0)
TH = 3  # the ramping thruster
DT = 0.01  # the engine's step and the log interval of the detector runs
DURATION = 4.0
T_FAULT = 1.5
THRESHOLD = 5.0  # [N]
PERSISTENCE = 0.2  # [s]


@pytest.fixture(scope="module")
def rexrov() -> Any:
    return auvtrack.load_vehicle("rexrov")


def _k_ramp(t: np.ndarray, t0: float, ramp: float, k0: float, k1: float) -> np.ndarray:
    """The linear ramp from k0 at t0 to k1 at t0 + ramp, constant outside."""
    s = np.clip((t - t0) / ramp, 0.0, 1.0)
    return k0 + (k1 - k0) * s


# ------------------------------------------------------------------------------ the ramp


@pytest.mark.parametrize("static", [False, True])
def test_the_delivered_gain_is_the_linear_ramp(rexrov: Any, static: bool) -> None:
    healthy = open_loop(rexrov, THRUST, static=static)
    faults = [ThrusterFault(time=0.2, thruster=TH, kind="efficiency", efficiency=0.3, ramp=0.5)]
    r = open_loop(rexrov, THRUST, faults, static=static)
    t = r.time
    k = _k_ramp(t, 0.2, 0.5, 1.0, 0.3)
    f, f0 = np.asarray(r["f_thr"]), np.asarray(healthy["f_thr"])
    assert np.abs(f[:, TH] - k * f0[:, TH]).max() <= 1e-12 * np.abs(f0[:, TH]).max()
    assert np.abs(np.asarray(r["fault_gain"])[:, TH] - k).max() <= 1e-12
    # the other thrusters are untouched, and before the ramp nothing differs
    others = [i for i in range(f.shape[1]) if i != TH]
    assert np.array_equal(f[:, others], f0[:, others])
    assert np.array_equal(f[t < 0.2], f0[t < 0.2])
    # it is a ramp, not a step: halfway it delivers the halfway gain, not the target
    mid = np.isclose(t, 0.45)
    assert np.allclose(f[mid, TH], 0.65 * f0[mid, TH], rtol=1e-12)
    assert not np.allclose(f[mid, TH], 0.3 * f0[mid, TH], rtol=1e-3)


def test_a_ramp_starts_from_the_gain_in_force(rexrov: Any) -> None:
    healthy = open_loop(rexrov, THRUST)
    faults = [
        ThrusterFault(time=0.1, thruster=TH, kind="efficiency", efficiency=0.5),
        ThrusterFault(time=0.3, thruster=TH, kind="efficiency", efficiency=0.0, ramp=0.4),
        # another thruster's fault inside the ramp splits its segment
        ThrusterFault(time=0.5, thruster=0, kind="efficiency", efficiency=0.8),
        # a fault right at the ramp's end keeps its gain (bias keeps the gain in force)
        ThrusterFault(time=0.7, thruster=TH, kind="bias", thrust=10.0),
    ]
    r = open_loop(rexrov, THRUST, faults)
    t = r.time
    k = np.where(t < 0.1, 1.0, np.where(t < 0.3, 0.5, _k_ramp(t, 0.3, 0.4, 0.5, 0.0)))
    f, f0 = np.asarray(r["f_thr"])[:, TH], np.asarray(healthy["f_thr"])[:, TH]
    expect = k * f0 + np.where(t >= 0.7, 10.0, 0.0)
    assert np.abs(f - expect).max() <= 1e-12 * np.abs(f0).max()
    times, gain, _, slope = fault_table(faults, ["a", "b", "c", "d"], [None] * 4, 8, 0.0, 1.0)
    assert times.tolist() == [0.1, 0.3, 0.5, 0.7]
    assert slope[:, TH].tolist() == [0.0, 0.0, -1.25, -1.25, 0.0]
    assert gain[4, TH] == 0.0  # from the ramp's end on, its target exactly


def test_a_run_shorter_than_the_ramp_takes_its_beginning(rexrov: Any) -> None:
    healthy = open_loop(rexrov, THRUST)
    faults = [ThrusterFault(time=0.6, thruster=TH, kind="efficiency", efficiency=0.0, ramp=2.0)]
    r = open_loop(rexrov, THRUST, faults)  # 1 s: the ramp's first fifth
    k = _k_ramp(r.time, 0.6, 2.0, 1.0, 0.0)
    f, f0 = np.asarray(r["f_thr"])[:, TH], np.asarray(healthy["f_thr"])[:, TH]
    assert np.abs(f - k * f0).max() <= 1e-12 * np.abs(f0).max()
    assert k[-1] == pytest.approx(0.8)


def test_a_step_has_no_slope_and_its_gain_table_is_unchanged() -> None:
    faults = [ThrusterFault(time=0.2, thruster=1, kind="efficiency", efficiency=0.4)]
    times, gain, offset, slope = fault_table(faults, ["f"], [None], 4, 0.0, 1.0)
    assert times.tolist() == [0.2]
    assert gain[:, 1].tolist() == [1.0, 0.4]
    assert not np.any(slope) and not np.any(offset)


def _fkey(exc: pytest.ExceptionInfo[ConfigError]) -> str | None:
    return exc.value.key


def test_bad_ramps_are_refused_naming_the_key() -> None:
    base = {"time": 2.0, "thruster": 1, "kind": "efficiency", "efficiency": 0.5}
    cases: list[tuple[list[dict[str, Any]], str]] = [
        ([{**base, "ramp": -1.0}], "faults[0].ramp"),
        ([{**base, "ramp": float("nan")}], "faults[0].ramp"),
        ([{**base, "ramp": float("inf")}], "faults[0].ramp"),
        # ends after the mission (the scenario's default, the vehicle's 542.8 s sampling)
        ([{**base, "ramp": 1e4}], "faults[0].ramp"),
        ([{"time": 2.0, "thruster": 1, "kind": "off", "ramp": 1.0}], "faults[0].ramp"),
    ]
    for faults, key in cases:
        with pytest.raises(ConfigError) as exc:
            validate(ScenarioSpec, {"name": "ramps", "duration": 5.0, "faults": faults})
        assert _fkey(exc) == key, faults
    # within the mission it is accepted, also where a shorter run ends during it (the run
    # takes the ramp's beginning, as it takes the mission's beginning)
    for ramp in (3.0, 100.0):
        ok = validate(
            ScenarioSpec, {"name": "ramps", "duration": 5.0, "faults": [{**base, "ramp": ramp}]}
        )
        assert ok.faults[0].ramp == ramp
    # a second fault of the thruster during its ramp contradicts it; at its end it does not
    ramp = ThrusterFault(time=0.2, thruster=1, kind="efficiency", efficiency=0.5, ramp=0.4)
    with pytest.raises(ConfigError, match="ramping") as exc:
        fault_table(
            [ramp, ThrusterFault(time=0.5, thruster=1, kind="off")], ["a", "b"], [None] * 2, 4, 0, 1
        )
    assert _fkey(exc) == "b.time"
    after = ThrusterFault(time=0.6, thruster=1, kind="off")
    fault_table([ramp, after], ["a", "b"], [None] * 2, 4, 0.0, 1.0)
    other = ThrusterFault(time=0.5, thruster=2, kind="off")
    fault_table([ramp, other], ["a", "b"], [None] * 2, 4, 0.0, 1.0)
    # a mission event's ramp must end within the mission
    data = read_toml(shipped_missions()["sampling"])
    n = len(data.get("events", []))
    mis = parse_mission(data)
    late = {
        "kind": "thruster_fault",
        "time": float(mis.t_end) - 1.0,
        "thruster": 0,
        "fault": "efficiency",
        "efficiency": 0.5,
        "ramp": 2.0,
    }
    data["events"] = [*data.get("events", []), late]
    with pytest.raises(ConfigError, match="after the end of the mission") as exc:
        parse_mission(data)
    assert _fkey(exc) == f"events[{n}].ramp"
    data["events"][-1] = {**late, "ramp": 0.5}
    (fault,) = parse_mission(data).thruster_faults()
    assert fault.ramp == 0.5


# -------------------------------------------------------------------------- the detector


def _closed(veh: Any, faults: Any = (), detector: Any = None, duration: float = DURATION) -> Any:
    act = ActuatorSetup.build(veh, full=load_thruster_model("rexrov-2kn"), detector=detector)
    r = simulate(
        veh,
        auvtrack.load_mission("sampling"),
        SpeedGradient(paper_gains()),
        duration=duration,
        integrator=ExponentialRK4(dt=DT),
        log_interval=DT,
        actuators=act,
        faults=faults,
    )
    assert r.ok, r.message
    return r


def _observer(threshold: float = THRESHOLD, persistence: float = PERSISTENCE) -> Any:
    return FaultDetectorSpec(kind="observer", threshold=threshold, persistence=persistence)


def _declared_from_log(
    t: np.ndarray, r: np.ndarray, threshold: float, persistence: float
) -> dict[int, tuple[float, float]]:
    """The rule of docs/faults.md applied to the logged residual (n, thr): per thruster its
    (onset, declared) instants, the first declaration only (a declared thruster is no
    longer commanded, so its later residual is not the detector's any more); the persistence
    to 1e-9 of the clock, as the loop tests it (grid instants carry rounding)."""
    out: dict[int, tuple[float, float]] = {}
    for i in range(r.shape[1]):
        since = np.nan
        for tk, rk in zip(t, r[:, i], strict=True):
            if abs(rk) > threshold:
                if np.isnan(since):
                    since = tk
                if tk - since >= persistence - 1e-9 * max(1.0, tk):
                    out[i] = (float(since), float(tk))
                    break
            else:
                since = np.nan
    return out


@pytest.fixture(scope="module")
def free(rexrov: Any) -> Any:
    return _closed(rexrov)


@pytest.fixture(scope="module")
def off_run(rexrov: Any) -> Any:
    return _closed(rexrov, [ThrusterFault(time=T_FAULT, thruster=1, kind="off")], _observer())


def test_an_off_fault_is_declared_after_the_residual_persists(rexrov: Any, off_run: Any) -> None:
    rep = off_run.solver["detector"]
    assert [d["thruster"] for d in rep["declared"]] == [1]
    onset, declared = rep["declared"][0]["onset_s"], rep["declared"][0]["declared_s"]
    t = off_run.time
    res = np.asarray(off_run["fault_residual"])
    # the residual is delivered minus allocated thrust, as logged
    assert np.array_equal(res, np.asarray(off_run["f_thr"]) - np.asarray(off_run["f_ideal"]))
    before = t < declared
    # from the log: nothing would be declared before the instant, the residual is above
    # the threshold at every step end from the onset on, below at the one before it, and
    # the instant is the first step end at least the persistence after the onset (the log
    # at the instant itself records the new allocation: the thruster is no longer commanded)
    assert _declared_from_log(t[before], res[before], THRESHOLD, PERSISTENCE) == {}
    above = np.abs(res[:, 1]) > THRESHOLD
    k_on = int(np.flatnonzero(~above & before)[-1]) + 1
    assert t[k_on] == pytest.approx(onset, abs=1e-9)
    assert np.all(above[k_on:][before[k_on:]])
    assert declared == pytest.approx(t[t - onset >= PERSISTENCE - 1e-9 * t][0], abs=1e-9)
    # the onset is the first step end at or after the fault with the residual above it
    assert T_FAULT <= onset < T_FAULT + 2 * DT
    assert PERSISTENCE - 1e-9 <= declared - onset < PERSISTENCE + DT + 1e-9
    # until the declaration, the run is the detector-free one with the fault, bit for bit
    plain = _closed(rexrov, [ThrusterFault(time=T_FAULT, thruster=1, kind="off")])
    for name in ("eta_n", "nu_b", "f_thr", "f_ideal"):
        assert np.array_equal(np.asarray(off_run[name])[before], np.asarray(plain[name])[before])
    # from the declaration on the allocation knows the thruster off and commands it nothing
    after = t >= declared
    assert np.all(np.asarray(off_run["fault_gain_known"])[after, 1] == 0.0)
    assert np.all(np.asarray(off_run["fault_gain_known"])[before] == 1.0)
    # (its row of the right inverse is zero to the SVD's rounding)
    scale = np.abs(np.asarray(plain["f_ideal"])[after, 1]).max()
    assert scale > 10.0 * THRESHOLD
    assert np.abs(np.asarray(off_run["f_ideal"])[after, 1]).max() <= 1e-9 * scale


@pytest.mark.parametrize(
    "integ", [RK4(dt=2.5e-4), MultirateRK4(dt=0.005, substeps=20)], ids=["rk4", "multirate"]
)
def test_every_fixed_step_engine_runs_the_detector(rexrov: Any, integ: Any) -> None:
    act = ActuatorSetup.build(rexrov, full=load_thruster_model("rexrov-2kn"), detector=_observer())
    r = simulate(
        rexrov,
        auvtrack.load_mission("sampling"),
        SpeedGradient(paper_gains()),
        duration=2.0,
        integrator=integ,
        log_interval=0.005,
        actuators=act,
        faults=[ThrusterFault(time=T_FAULT, thruster=1, kind="off")],
    )
    assert r.ok, r.message
    (d,) = r.solver["detector"]["declared"]
    assert d["thruster"] == 1
    # an off fault: the residual is the whole command from the fault's instant on
    assert T_FAULT <= d["onset_s"] <= T_FAULT + integ.dt + 1e-9
    assert PERSISTENCE - 1e-9 <= d["declared_s"] - d["onset_s"] <= PERSISTENCE + integ.dt + 1e-9
    after = r.time >= d["declared_s"]
    assert np.all(np.asarray(r["fault_gain_known"])[after, 1] == 0.0)
    assert np.all(np.asarray(r["fault_gain_known"])[~after] == 1.0)


def test_no_declaration_on_the_fault_free_run_and_the_premise(rexrov: Any, free: Any) -> None:
    quiet = _closed(rexrov, detector=_observer())
    assert quiet.solver["detector"]["declared"] == []
    res = np.asarray(quiet["fault_residual"])
    # nothing declared: the run is the detector-free one bit for bit
    for name in ("eta_n", "f_thr", "f_ideal", "n_thr"):
        assert np.array_equal(np.asarray(quiet[name]), np.asarray(free[name]))
    assert _declared_from_log(quiet.time, res, THRESHOLD, PERSISTENCE) == {}
    # the premise: a threshold below the fault-free residual's own peak fires
    low = 0.5 * float(np.abs(res).max())
    assert low < THRESHOLD
    fired = _closed(rexrov, detector=_observer(threshold=low, persistence=0.0))
    rep = fired.solver["detector"]["declared"]
    assert rep, "a threshold below the healthy residual must fire"
    ref = _declared_from_log(quiet.time, res, low, 0.0)
    first = min(d["declared_s"] for d in rep)
    assert first == pytest.approx(min(v[1] for v in ref.values()), abs=1e-9)


def test_the_default_threshold_is_a_fraction_of_each_limit(rexrov: Any) -> None:
    r = _closed(rexrov, detector=FaultDetectorSpec(kind="observer"), duration=0.2)
    rep = r.solver["detector"]
    f_max = np.asarray(r["f_max"])[0]
    assert np.allclose(rep["threshold_n"], DEFAULT_THRESHOLD_FRACTION * f_max, rtol=1e-15)
    assert rep["persistence_s"] == DEFAULT_PERSISTENCE
    per = _closed(
        rexrov,
        detector=FaultDetectorSpec(kind="observer", threshold=tuple(range(1, 9))),
        duration=0.2,
    )
    assert per.solver["detector"]["threshold_n"] == [float(i) for i in range(1, 9)]


def test_bad_detector_settings_are_refused(rexrov: Any) -> None:
    full = load_thruster_model("rexrov-2kn")
    with pytest.raises(ConfigError, match="full thruster chains") as exc:
        ActuatorSetup.build(rexrov, static=True, detector=_observer())
    assert _fkey(exc) == "detector.kind"
    with pytest.raises(ConfigError, match="one per thruster") as exc:
        ActuatorSetup.build(
            rexrov, full=full, detector=FaultDetectorSpec(kind="observer", threshold=(1.0, 2.0))
        )
    assert _fkey(exc) == "detector.threshold"
    for data, what in [
        ({"kind": "observer", "threshold": 0.0}, "threshold"),
        ({"kind": "observer", "threshold": [5.0, -1.0]}, "threshold"),
        ({"kind": "observer", "threshold": float("nan")}, "threshold"),
        ({"kind": "observer", "persistence": -0.1}, "persistence"),
        ({"kind": "observer", "delay": 1.0}, "delay"),
        ({"kind": "ideal", "threshold": 5.0}, "threshold"),
        ({"kind": "none", "persistence": 1.0}, "persistence"),
        ({"kind": "observer", "window": 1.0}, "window"),
    ]:
        with pytest.raises(ConfigError) as exc:
            validate(FaultDetectorSpec, data)
        assert what in str(exc.value), data
    scen = {"name": "det", "duration": 5.0, "actuators": {"detector": {"kind": "observer"}}}
    for mode in ("allocated", "static"):
        with pytest.raises(ConfigError, match="needs the full thruster chains") as exc:
            validate(ScenarioSpec, {**scen, "actuators": {**scen["actuators"], "mode": mode}})
        assert "actuators" in str(_fkey(exc))
    with pytest.raises(ConfigError, match="fixed-step") as exc:
        simulate(
            rexrov,
            auvtrack.load_mission("sampling"),
            SpeedGradient(paper_gains()),
            duration=0.1,
            integrator=ScipyReference(),
            actuators=ActuatorSetup.build(rexrov, full=full, detector=_observer()),
        )
    assert _fkey(exc) == "integrator"
