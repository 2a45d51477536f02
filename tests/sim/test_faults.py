"""Physical thruster faults (issue 20, item 1: off, efficiency, recover; docs/faults.md).

The references are exact where the arithmetic allows it: open loop with allocated
thrusters, the produced thrust f = sat(B^+ tau) depends on the constant commanded wrench
alone, so a fault-free run gives it bit for bit and a faulted run must deliver exactly k
times it (k = 0, 0.5, 1 are exact products); before the fault a faulted run is the
fault-free one, bit for bit. With the static characteristic the produced thrust is the
commanded one to rounding (its inverse is exact up to it), so efficiency is checked to
1e-12; with the full chains an ``off`` fault gives exactly zero thrust while the motor
keeps spinning under its loop."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import auvtrack
from auvtrack.actuators.faults import ThrusterFault, fault_table
from auvtrack.control.speed_gradient import SpeedGradient, paper_gains
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import ScenarioSpec
from auvtrack.guidance.mission import parse_mission, shipped_missions
from auvtrack.io.config import read_toml, validate
from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import InitialState, simulate
from auvtrack.sim.integrators import RK4, ExponentialRK4, ScipyReference

THRUST = (600.0, 100.0, 300.0, 0.0, 40.0, 20.0)  # a wrench well inside the limits
T_FAULT = 0.5


@pytest.fixture(scope="module")
def rexrov() -> Any:
    return auvtrack.load_vehicle("rexrov")


def _open_loop(veh: Any, static: bool = False, faults: Any = (), integrator: Any = None) -> Any:
    return simulate(
        veh,
        None,
        None,
        thrust=THRUST,
        duration=1.0,
        integrator=RK4(dt=0.005) if integrator is None else integrator,
        log_interval=0.05,
        initial_state=InitialState(eta=(0, 0, 10, 0, 0, 0)),
        actuators=ActuatorSetup.build(veh, static=static),
        faults=faults,
    )


@pytest.fixture(scope="module")
def healthy(rexrov: Any) -> Any:
    r = _open_loop(rexrov)
    assert r.ok
    return r


def test_no_faults_records_unit_gains(healthy: Any) -> None:
    k = np.asarray(healthy["fault_gain"])
    assert k.shape == np.asarray(healthy["f_thr"]).shape
    assert np.all(k == 1.0)


def test_off_gives_zero_thrust_from_its_instant_and_nothing_changes_before(
    rexrov: Any, healthy: Any
) -> None:
    r = _open_loop(rexrov, faults=[ThrusterFault(time=T_FAULT, thruster=2, kind="off")])
    assert r.ok
    t, f, f0 = r.time, np.asarray(r["f_thr"]), np.asarray(healthy["f_thr"])
    after, before = t >= T_FAULT, t < T_FAULT
    assert after.sum() > 5 and before.sum() > 5
    assert np.all(f[after, 2] == 0.0)
    assert np.all(f0[after, 2] != 0.0)
    # the other thrusters are commanded as before: the allocation does not know
    others = [i for i in range(f.shape[1]) if i != 2]
    assert np.array_equal(f[:, others], f0[:, others])
    assert np.array_equal(f[before], f0[before])
    assert np.array_equal(np.asarray(r["eta_n"])[before], np.asarray(healthy["eta_n"])[before])
    # the wrench delivered is B f with the lost thruster's column gone; commanded unchanged
    assert np.array_equal(np.asarray(r["tau_cmd_b"]), np.asarray(healthy["tau_cmd_b"]))
    b = ActuatorSetup.build(rexrov).allocator.B
    np.testing.assert_allclose(
        np.asarray(r["tau_t_b"])[after], f[after] @ b.T, rtol=0.0, atol=1e-9 * 600.0
    )
    k = np.asarray(r["fault_gain"])
    assert np.all(k[after, 2] == 0.0) and np.all(k[before, 2] == 1.0)
    assert np.all(k[:, others] == 1.0)
    assert r.time[np.argmax(after)] == T_FAULT  # the run landed on the instant


def test_the_reference_engine_integrates_up_to_the_fault_and_from_it(
    rexrov: Any, healthy: Any
) -> None:
    """solve_ivp integrates segment by segment between the breakpoints: the fault's instant
    is one, so the thrust is exactly zero from it on and the motion agrees with RK4."""
    faults = [ThrusterFault(time=T_FAULT, thruster=2, kind="off")]
    ref = _open_loop(
        rexrov, faults=faults, integrator=ScipyReference(method="DOP853", rtol=1e-10, atol=1e-10)
    )
    rk4 = _open_loop(rexrov, faults=faults)
    assert ref.ok and rk4.ok
    after = ref.time >= T_FAULT
    f = np.asarray(ref["f_thr"])
    assert np.all(f[after, 2] == 0.0) and np.all(f[~after, 2] != 0.0)
    np.testing.assert_allclose(
        np.asarray(ref["eta_n"]), np.asarray(rk4["eta_n"]), rtol=0.0, atol=1e-8
    )


def test_efficiency_scales_the_delivered_thrust_exactly_and_recovery_restores(
    rexrov: Any, healthy: Any
) -> None:
    faults = [
        ThrusterFault(time=0.3, thruster=0, kind="efficiency", efficiency=0.5),
        ThrusterFault(time=0.7, thruster=0, kind="recover"),
    ]
    r = _open_loop(rexrov, faults=faults)
    assert r.ok
    t, f, f0 = r.time, np.asarray(r["f_thr"]), np.asarray(healthy["f_thr"])
    assert np.all(f0 == f0[0])  # open loop, allocated: the produced thrust is constant
    mid, late = (t >= 0.3) & (t < 0.7), t >= 0.7
    assert np.all(f[mid, 0] == 0.5 * f0[0, 0])
    assert np.all(f[late, 0] == f0[0, 0])
    assert np.all(f[t < 0.3] == f0[0])
    k = np.asarray(r["fault_gain"])[:, 0]
    assert np.all(k[mid] == 0.5) and np.all(k[late] == 1.0) and np.all(k[t < 0.3] == 1.0)


def test_static_characteristic_efficiency_halves_the_commanded_thrust(
    rexrov: Any, healthy: Any
) -> None:
    faults = [ThrusterFault(time=T_FAULT, thruster=3, kind="efficiency", efficiency=0.5)]
    r = _open_loop(rexrov, static=True, faults=faults)
    assert r.ok
    after = r.time >= T_FAULT
    f_cmd = np.asarray(healthy["f_thr"])[0]  # sat(B^+ tau): what the allocation commands
    assert np.all(np.asarray(r["alloc_scale"]) == 1.0)  # unsaturated
    f = np.asarray(r["f_thr"])
    np.testing.assert_allclose(f[after, 3], 0.5 * f_cmd[3], rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(f[~after, 3], f_cmd[3], rtol=1e-12, atol=0.0)
    # the shaft rate is what the static inverse asks for: the propeller turns as before
    n = np.asarray(r["n_thr"])
    assert np.all(np.abs(n[after, 3]) > 0.0)


def test_full_chain_off_delivers_zero_thrust_while_the_motor_spins(rexrov: Any) -> None:
    from auvtrack.actuators.motor import load_thruster_model

    mis = auvtrack.load_mission("sampling")
    kw: dict[str, Any] = {
        "duration": 1.0,
        "integrator": ExponentialRK4(dt=0.01),
        "log_interval": 0.05,
        "actuators": ActuatorSetup.build(rexrov, full=load_thruster_model("rexrov-2kn")),
    }
    ctrl = SpeedGradient(paper_gains())
    base = simulate(rexrov, mis, ctrl, **kw)
    r = simulate(
        rexrov, mis, ctrl, faults=[ThrusterFault(time=T_FAULT, thruster=1, kind="off")], **kw
    )
    assert base.ok and r.ok
    after, before = r.time >= T_FAULT, r.time < T_FAULT
    f, f0 = np.asarray(r["f_thr"]), np.asarray(base["f_thr"])
    assert np.all(f[after, 1] == 0.0) and np.any(f0[after, 1] != 0.0)
    assert np.array_equal(f[before], f0[before])
    assert np.array_equal(np.asarray(r["eta_n"])[before], np.asarray(base["eta_n"])[before])
    # the motor still runs under its loop (the thrust is lost, not the drive)
    n = np.asarray(r["n_thr"])
    assert np.all(np.abs(n[after, 1]) > 0.0)
    assert np.all(np.asarray(r["fault_gain"])[after, 1] == 0.0)
    # delta_f (58) and its running maximum are the chain's own tracking error, before the
    # fault's gain: the lost thrust is not counted as the chain's error
    f_ideal, d_f = np.asarray(r["f_ideal"]), np.asarray(r["delta_f"])
    assert np.abs(d_f[after, 1]).max() < 0.1 * np.abs(f_ideal[after, 1]).max()
    assert np.array_equal(np.asarray(base["delta_f"])[before], d_f[before])
    peak = r.solver["thrust_error_peak"]["abs_N"]  # type: ignore[attr-defined]
    assert peak[1] < 0.1 * np.abs(f_ideal[:, 1]).max()


def _mission_data(*events: dict[str, Any]) -> dict[str, Any]:
    data = read_toml(shipped_missions()["sampling"])
    data["events"] = [*data.get("events", []), *events]
    return data


def test_a_mission_event_faults_the_thruster(rexrov: Any) -> None:
    data = _mission_data(
        {
            "kind": "thruster_fault",
            "time": 0.4,
            "thruster": 5,
            "fault": "efficiency",
            "efficiency": 0.25,
        }
    )
    data["events"].append({"kind": "thruster_fault", "time": 5.0, "thruster": 5, "fault": "off"})
    mis = parse_mission(data)
    fault, later = mis.thruster_faults()
    assert fault == ThrusterFault(time=0.4, thruster=5, kind="efficiency", efficiency=0.25)
    assert later.time == 5.0  # after the 1 s run below: not reached, not an error
    assert any(e.kind == "thruster_fault" and e.change == fault for e in mis.events)
    r = simulate(
        rexrov,
        mis,
        SpeedGradient(paper_gains()),
        duration=1.0,
        integrator=RK4(dt=0.005),
        log_interval=0.05,
        actuators=ActuatorSetup.build(rexrov),
    )
    assert r.ok
    assert mis.reference.t_start == 0.0
    k = np.asarray(r["fault_gain"])[:, 5]
    assert np.all(k[r.time >= 0.4] == 0.25) and np.all(k[r.time < 0.4] == 1.0)
    f = np.asarray(r["f_thr"])
    assert np.all(f[r.time >= 0.4, 5] != 0.0)  # a quarter of what is produced, not zero


def test_a_waypoint_fault_takes_the_arrival_time() -> None:
    mis = parse_mission(
        _mission_data(
            {"kind": "thruster_fault", "waypoint": 1, "delay": 2.0, "thruster": 0, "fault": "off"}
        )
    )
    (fault,) = mis.thruster_faults()
    assert fault.time == float(mis.arrival_times[1]) + 2.0
    assert mis.thruster_fault_keys() == (f"events[{len(mis.spec.events) - 1}]",)


# ---------------------------------------------------------------------------- bad input


def _key(exc: pytest.ExceptionInfo[ConfigError]) -> str | None:
    return exc.value.key


def test_a_thruster_that_does_not_exist(rexrov: Any) -> None:
    n = ActuatorSetup.build(rexrov).n_thrusters
    with pytest.raises(ConfigError, match=f"thruster {n} does not exist") as exc:
        _open_loop(rexrov, faults=[ThrusterFault(time=0.5, thruster=n, kind="off")])
    assert _key(exc) == "faults[0].thruster"
    mis = parse_mission(
        _mission_data({"kind": "thruster_fault", "time": 0.2, "thruster": n, "fault": "off"})
    )
    with pytest.raises(ConfigError, match=f"thruster {n} does not exist") as exc:
        simulate(
            rexrov,
            mis,
            SpeedGradient(paper_gains()),
            duration=1.0,
            integrator=RK4(dt=0.005),
            actuators=ActuatorSetup.build(rexrov),
        )
    assert _key(exc) == f"events[{len(mis.spec.events) - 1}].thruster"
    with pytest.raises(ConfigError, match="no thrusters") as exc:
        simulate(
            rexrov,
            None,
            None,
            thrust=THRUST,
            duration=1.0,
            faults=[ThrusterFault(time=0.5, thruster=0, kind="off")],
        )
    assert _key(exc) == "faults[0].thruster"


def test_a_fault_outside_the_run(rexrov: Any) -> None:
    with pytest.raises(ConfigError, match="outside the run") as exc:
        _open_loop(rexrov, faults=[ThrusterFault(time=1.5, thruster=0, kind="off")])
    assert _key(exc) == "faults[0].time"
    mis_end = parse_mission(_mission_data()).t_end
    with pytest.raises(ConfigError, match="outside the mission") as exc:
        parse_mission(
            _mission_data(
                {"kind": "thruster_fault", "time": mis_end + 1.0, "thruster": 0, "fault": "off"}
            )
        )
    assert str(_key(exc)).endswith(".time")


def test_contradictory_faults_at_one_instant(rexrov: Any) -> None:
    faults = [
        ThrusterFault(time=0.5, thruster=1, kind="off"),
        ThrusterFault(time=0.5, thruster=2, kind="off"),  # another thruster: fine
        ThrusterFault(time=0.5, thruster=1, kind="recover"),
    ]
    with pytest.raises(ConfigError, match="contradict") as exc:
        _open_loop(rexrov, faults=faults)
    assert _key(exc) == "faults[2].time"
    ev = {"kind": "thruster_fault", "time": 3.0, "thruster": 4, "fault": "off"}
    with pytest.raises(ConfigError, match="contradict") as exc:
        parse_mission(_mission_data(ev, {**ev, "fault": "recover"}))
    assert str(_key(exc)).endswith(".time")


def test_efficiency_outside_zero_one_or_misplaced() -> None:
    ev = {"kind": "thruster_fault", "time": 3.0, "thruster": 0, "fault": "efficiency"}
    n = len(read_toml(shipped_missions()["sampling"]).get("events", []))
    with pytest.raises(ConfigError) as exc:
        parse_mission(_mission_data({**ev, "efficiency": 1.5}))
    assert _key(exc) == f"events[{n}].efficiency"
    with pytest.raises(ConfigError, match="needs the gain") as exc:
        parse_mission(_mission_data(ev))
    assert _key(exc) == f"events[{n}].efficiency"
    with pytest.raises(ConfigError, match="applies only") as exc:
        parse_mission(_mission_data({**ev, "fault": "off", "efficiency": 0.5}))
    assert _key(exc) == f"events[{n}].efficiency"
    with pytest.raises(ConfigError, match="needs the gain") as exc:
        fault_table(
            [ThrusterFault(time=0.1, thruster=0, kind="efficiency")],
            ["faults[0]"],
            [None],
            4,
            0.0,
            1.0,
        )
    assert _key(exc) == "faults[0].efficiency"


def test_scenario_faults_are_checked_and_passed_on() -> None:
    from auvtrack.experiments.scenario import build

    spec = validate(
        ScenarioSpec,
        {
            "name": "faulty",
            "duration": 5.0,
            "actuators": {"mode": "allocated"},
            "faults": [{"time": 2.0, "thruster": 1, "kind": "off"}],
        },
    )
    assert spec.faults == (ThrusterFault(time=2.0, thruster=1, kind="off"),)
    assert build(spec)["kwargs"]["faults"] == spec.faults
    # a shorter duration runs the mission's beginning: a later fault is not reached
    short = validate(
        ScenarioSpec,
        {
            "name": "faulty",
            "duration": 1.0,
            "faults": [{"time": 2.0, "thruster": 1, "kind": "off"}],
        },
    )
    assert build(short)["kwargs"]["faults"] == ()
    bad = [
        (
            {"time": 2.0, "thruster": 1, "kind": "efficiency", "efficiency": -0.1},
            "faults[0].efficiency",
        ),
        ({"time": 1e6, "thruster": 1, "kind": "off"}, "faults[0].time"),
        ({"time": 2.0, "thruster": -1, "kind": "off"}, "faults[0].thruster"),
    ]
    for fault, key in bad:
        with pytest.raises(ConfigError) as exc:
            validate(ScenarioSpec, {"name": "faulty", "duration": 5.0, "faults": [fault]})
        assert _key(exc) == key, fault
    with pytest.raises(ConfigError, match="contradict") as exc:
        validate(
            ScenarioSpec,
            {
                "name": "faulty",
                "duration": 5.0,
                "faults": [
                    {"time": 2.0, "thruster": 1, "kind": "off"},
                    {"time": 2.0, "thruster": 1, "kind": "recover"},
                ],
            },
        )
    assert _key(exc) == "faults[1].time"


def test_fault_table_holds_each_gain_from_its_instant() -> None:
    faults = [
        ThrusterFault(time=0.5, thruster=1, kind="off"),
        ThrusterFault(time=0.2, thruster=0, kind="efficiency", efficiency=0.3),
        ThrusterFault(time=0.5, thruster=0, kind="recover"),
        ThrusterFault(time=0.8, thruster=1, kind="efficiency", efficiency=0.9),
    ]
    times, gain, offset, _ = fault_table(
        faults, [f"faults[{i}]" for i in range(4)], [None] * 4, 3, 0.0, 1.0
    )
    assert np.array_equal(times, [0.2, 0.5, 0.8])
    expected = [[1, 1, 1], [0.3, 1, 1], [1, 0, 1], [1, 0.9, 1]]
    assert np.array_equal(gain, np.array(expected, dtype=float))
    assert np.array_equal(offset, np.zeros((4, 3)))  # none of these kinds has an offset
