"""Thruster faults with an offset: ``stuck`` and ``bias`` (issue 20, item 1's leftovers;
docs/faults.md, "Stuck and biased thrusters").

Open loop with allocated thrusters, as in tests/sim/test_faults.py: the produced thrust is
sat(B^+ tau) of the constant commanded wrench, so a fault-free run gives it bit for bit and
a faulted run must deliver exactly k f_prod + c (one IEEE product and one sum, the same
operations numpy does here). With the ideal detector the allocation takes the known offsets'
wrench out of the command, f = (B diag(k_hat))^+ (tau - B c_hat), computed here with numpy;
the constrained allocation with a stuck thruster known is checked against scipy's bounded
least squares on the remaining thrusters. The references are built from B of the vehicle
file (``allocation_matrix``), not from the loop's arrays."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import auvtrack
from auvtrack.actuators.allocation import AllocationSpec
from auvtrack.actuators.constrained import FIXED
from auvtrack.actuators.faults import FaultDetectorSpec, ThrusterFault, fault_table
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import ScenarioSpec
from auvtrack.guidance.mission import parse_mission, shipped_missions
from auvtrack.io.config import read_toml, validate
from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4
from tests.sim._open_loop import open_loop

THRUST = (600.0, 100.0, 300.0, 0.0, 40.0, 20.0)  # inside the limits, also with one lost
T_FAULT = 0.3
DELAY = 0.25
TH = 2  # the faulted thruster
STUCK = 150.0  # [N]
BIAS = -40.0  # [N]


@pytest.fixture(scope="module")
def rexrov() -> Any:
    return auvtrack.load_vehicle("rexrov")


def _run(veh: Any, thrust: Any = THRUST, faults: Any = (), **act: Any) -> Any:
    return open_loop(veh, thrust, faults, **act)


@pytest.fixture(scope="module")
def healthy(rexrov: Any) -> Any:
    return _run(rexrov)


def _b(veh: Any) -> np.ndarray:
    return np.asarray(veh.spec.thrusters.allocation_matrix(), dtype=float)


def _stuck(t: float = T_FAULT, thrust: float = STUCK) -> ThrusterFault:
    return ThrusterFault(time=t, thruster=TH, kind="stuck", thrust=thrust)


def test_stuck_delivers_its_thrust_whatever_it_is_commanded(rexrov: Any, healthy: Any) -> None:
    r = _run(rexrov, faults=[_stuck()])
    t, f, f0 = r.time, np.asarray(r["f_thr"]), np.asarray(healthy["f_thr"])
    after, before = t >= T_FAULT, t < T_FAULT
    assert after.sum() > 5 and before.sum() > 5
    assert np.all(f[after, TH] == STUCK)
    assert np.all(f0[after, TH] != STUCK)  # the premise: not what it is commanded
    # before the instant the fault-free run, bit for bit; the others as commanded before
    assert np.array_equal(f[before], f0[before])
    for name in ("eta_n", "nu_b", "tau_t_b"):
        assert np.array_equal(np.asarray(r[name])[before], np.asarray(healthy[name])[before])
    others = [i for i in range(f.shape[1]) if i != TH]
    assert np.array_equal(f[:, others], f0[:, others])
    # the wrench the vehicle receives is B f_del
    tau_t = np.asarray(r["tau_t_b"])
    np.testing.assert_allclose(tau_t, f @ _b(rexrov).T, rtol=0.0, atol=1e-12 * max(THRUST))
    assert np.abs(tau_t[after] - np.asarray(healthy["tau_t_b"])[after]).max() > 1.0
    c = np.asarray(r["fault_offset"])
    assert np.all(c[after, TH] == STUCK) and np.all(c[before] == 0.0)
    assert np.all(np.asarray(r["fault_gain"])[after, TH] == 0.0)
    assert "fault_offset" not in healthy.channels
    # another command, the same delivered thrust
    other = _run(rexrov, thrust=tuple(-0.5 * np.asarray(THRUST)), faults=[_stuck()])
    assert np.all(np.asarray(other["f_thr"])[after, TH] == STUCK)


def test_stuck_at_zero_is_off_and_a_zero_bias_is_no_fault(rexrov: Any, healthy: Any) -> None:
    """The zero offset adds nothing (not even +0.0 to a -0.0): bit for bit the runs of the
    kinds it reduces to."""
    off = _run(rexrov, faults=[ThrusterFault(time=T_FAULT, thruster=TH, kind="off")])
    stuck0 = _run(rexrov, faults=[_stuck(thrust=0.0)])
    bias0 = _run(rexrov, faults=[ThrusterFault(time=T_FAULT, thruster=TH, kind="bias", thrust=0.0)])
    for name in ("f_thr", "tau_t_b", "eta_n", "nu_b"):
        assert np.array_equal(np.asarray(stuck0[name]), np.asarray(off[name])), name
        assert np.array_equal(np.asarray(bias0[name]), np.asarray(healthy[name])), name


def test_bias_adds_to_the_gain_in_force_and_efficiency_clears_it(rexrov: Any, healthy: Any) -> None:
    """efficiency 0.5 at 0.2 s, a bias at 0.4 s (k stays 0.5), efficiency 0.25 at 0.6 s
    (the documented rule: each fault sets both k and c of its thruster, so the bias is
    gone), a bias again at 0.75 s, recover at 0.85 s (k = 1, c = 0)."""
    faults = [
        ThrusterFault(time=0.2, thruster=TH, kind="efficiency", efficiency=0.5),
        ThrusterFault(time=0.4, thruster=TH, kind="bias", thrust=BIAS),
        ThrusterFault(time=0.6, thruster=TH, kind="efficiency", efficiency=0.25),
        ThrusterFault(time=0.75, thruster=TH, kind="bias", thrust=-BIAS),
        ThrusterFault(time=0.85, thruster=TH, kind="recover"),
    ]
    r = _run(rexrov, faults=faults)
    t, f, f0 = r.time, np.asarray(r["f_thr"])[:, TH], np.asarray(healthy["f_thr"])[:, TH]
    k = np.select([t < 0.2, t < 0.6, t < 0.85], [1.0, 0.5, 0.25], 1.0)
    c = np.select([t < 0.4, t < 0.6, t < 0.75, t < 0.85], [0.0, BIAS, 0.0, -BIAS], 0.0)
    assert np.array_equal(np.asarray(r["fault_gain"])[:, TH], k)
    assert np.array_equal(np.asarray(r["fault_offset"])[:, TH], c)
    # exactly k f_prod + c (the same two IEEE operations)
    assert np.array_equal(f, k * f0 + c)
    assert np.all(f[(t >= 0.4) & (t < 0.6)] != 0.5 * f0[(t >= 0.4) & (t < 0.6)])
    assert np.array_equal(f[t >= 0.85], f0[t >= 0.85])


def test_fault_table_holds_each_offset_from_its_instant() -> None:
    faults = [
        ThrusterFault(time=0.5, thruster=1, kind="stuck", thrust=12.0),
        ThrusterFault(time=0.2, thruster=0, kind="efficiency", efficiency=0.3),
        ThrusterFault(time=0.5, thruster=0, kind="bias", thrust=-5.0),
        ThrusterFault(time=0.8, thruster=1, kind="recover"),
        ThrusterFault(time=0.8, thruster=0, kind="stuck", thrust=7.0),
    ]
    times, gain, offset, _ = fault_table(
        faults, [f"faults[{i}]" for i in range(5)], [None] * 5, 2, 0.0, 1.0
    )
    assert np.array_equal(times, [0.2, 0.5, 0.8])
    assert np.array_equal(gain, np.array([[1, 1], [0.3, 1], [0.3, 0], [0, 1]], dtype=float))
    assert np.array_equal(offset, np.array([[0, 0], [0, 0], [-5, 12], [7, 0]], dtype=float))


def _known_reference(b: np.ndarray, k_hat: np.ndarray, c_hat: np.ndarray) -> np.ndarray:
    """f = (B diag(k_hat))^+ (tau - B c_hat): the produced thrust the allocation asks for."""
    return np.linalg.pinv(b * k_hat[None, :]) @ (np.asarray(THRUST) - b @ c_hat)


@pytest.mark.parametrize(
    ("fault", "k_hat_th"),
    [
        (ThrusterFault(time=T_FAULT, thruster=TH, kind="bias", thrust=80.0), 1.0),
        (_stuck(), 0.0),
    ],
    ids=["bias", "stuck"],
)
def test_ideal_detection_takes_the_offset_out_of_the_command(
    rexrov: Any, fault: ThrusterFault, k_hat_th: float
) -> None:
    det = FaultDetectorSpec(kind="ideal", delay=DELAY)
    r = _run(rexrov, faults=[fault], detector=det)
    t = r.time
    known = t >= T_FAULT + DELAY
    lost = (t >= T_FAULT) & ~known
    assert known.sum() > 5 and lost.sum() > 2
    c_known = np.asarray(r["fault_offset_known"])[:, TH]
    assert np.array_equal(c_known, np.where(known, fault.thrust, 0.0))
    b = _b(rexrov)
    tau = np.asarray(THRUST)
    err = np.abs(np.asarray(r["tau_t_b"]) - tau).max(axis=1)
    assert err[known].max() <= 1e-9 * np.abs(tau).max()
    assert err[lost].min() > 1.0  # the premise: until the report the offset is not known
    k_hat = np.ones(b.shape[1])
    k_hat[TH] = k_hat_th
    c_hat = np.zeros(b.shape[1])
    c_hat[TH] = float(fault.thrust or 0.0)
    f_ref = _known_reference(b, k_hat, c_hat) * k_hat + c_hat  # what is delivered
    f = np.asarray(r["f_thr"])
    assert np.abs(f[known] - f_ref).max() <= 1e-9 * np.abs(f_ref).max()
    # without the offset taken out, the allocation would have asked for another thrust
    f_wrong = _known_reference(b, k_hat, 0.0 * c_hat) * k_hat + c_hat
    assert np.abs(f[known] - f_wrong).max() > 1.0


def test_constrained_with_a_known_stuck_thruster_is_bounded_least_squares(rexrov: Any) -> None:
    """Beyond the limits: the cost is scipy's BVLS on the remaining thrusters with the
    stuck thruster's wrench B_i c taken out, every thrust within its bounds, the stuck
    one FIXED."""
    big = 20.0 * np.asarray(THRUST)
    det = FaultDetectorSpec(kind="ideal", delay=DELAY)
    r = _run(
        rexrov,
        thrust=tuple(big),
        faults=[_stuck()],
        detector=det,
        allocation=AllocationSpec(method="constrained"),
    )
    b = _b(rexrov)
    f_max = np.asarray(ActuatorSetup.build(rexrov).f_max)
    keep = [i for i in range(b.shape[1]) if i != TH]
    target = big - b[:, TH] * STUCK
    ref = lsq_linear(
        b[:, keep], target, bounds=(-f_max[keep], f_max[keep]), method="bvls", tol=1e-14
    )
    assert ref.cost > 1.0  # the premise: not attainable
    known = r.time >= T_FAULT + DELAY
    f = np.asarray(r["f_thr"])[known]
    assert np.all(f[:, TH] == STUCK)
    assert np.all(np.asarray(r["alloc_active"])[known, TH] == FIXED)
    assert np.all(np.abs(f[:, keep]) <= f_max[keep])
    cost = 0.5 * np.sum((f @ b.T - big) ** 2, axis=1)  # B f_del - tau = B_keep f - target
    np.testing.assert_allclose(cost, ref.cost, rtol=1e-9)
    # the premise changed: fitting tau itself (the offset ignored) asks for other thrusts,
    # and delivers a worse wrench once the stuck thrust is added
    wrong = lsq_linear(
        b[:, keep], big, bounds=(-f_max[keep], f_max[keep]), method="bvls", tol=1e-14
    )
    assert np.abs(f[:, keep] - wrong.x).max() > 1.0
    f_w = np.zeros(b.shape[1])
    f_w[keep] = wrong.x
    f_w[TH] = STUCK
    assert 0.5 * np.sum((b @ f_w - big) ** 2) > ref.cost * (1.0 + 1e-6)


# ---------------------------------------------------------------------------- bad input


def _key(exc: pytest.ExceptionInfo[ConfigError]) -> str | None:
    return exc.value.key


def _mission_data(*events: dict[str, Any]) -> dict[str, Any]:
    data = read_toml(shipped_missions()["sampling"])
    data["events"] = list(data.get("events", [])) + list(events)
    return data


@pytest.mark.parametrize(
    ("event", "fragment"),
    [
        ({"fault": "stuck"}, "needs the delivered-thrust offset"),
        ({"fault": "bias"}, "needs the delivered-thrust offset"),
        ({"fault": "off", "thrust": 10.0}, "applies only to kinds 'stuck' and 'bias'"),
        ({"fault": "efficiency", "efficiency": 0.5, "thrust": 1.0}, "applies only"),
        ({"fault": "stuck", "thrust": float("nan")}, "finite"),
        ({"fault": "bias", "thrust": float("inf")}, "finite"),
    ],
)
def test_bad_thrust_of_a_mission_event(event: dict[str, Any], fragment: str) -> None:
    ev = {"kind": "thruster_fault", "time": 3.0, "thruster": 0, **event}
    n = len(read_toml(shipped_missions()["sampling"]).get("events", []))
    with pytest.raises(ConfigError, match=fragment) as exc:
        parse_mission(_mission_data(ev))
    assert _key(exc) == f"events[{n}].thrust"


@pytest.mark.parametrize(
    ("fault", "fragment"),
    [
        ({"kind": "stuck"}, "needs the delivered-thrust offset"),
        ({"kind": "recover", "thrust": 5.0}, "applies only"),
        ({"kind": "bias", "thrust": float("nan")}, "finite"),
    ],
)
def test_bad_thrust_of_a_scenario_fault(fault: dict[str, Any], fragment: str) -> None:
    data = {
        "name": "faulty",
        "duration": 5.0,
        "actuators": {"mode": "allocated"},
        "faults": [{"time": 2.0, "thruster": 1, **fault}],
    }
    with pytest.raises(ConfigError, match=fragment) as exc:
        validate(ScenarioSpec, data)
    assert _key(exc) == "faults[0].thrust"


def test_a_scenario_stuck_fault_is_passed_on() -> None:
    from auvtrack.experiments.scenario import build

    spec = validate(
        ScenarioSpec,
        {
            "name": "faulty",
            "duration": 5.0,
            "actuators": {"mode": "allocated"},
            "faults": [{"time": 2.0, "thruster": 1, "kind": "stuck", "thrust": 150.0}],
        },
    )
    assert build(spec)["kwargs"]["faults"] == (
        ThrusterFault(time=2.0, thruster=1, kind="stuck", thrust=150.0),
    )


def test_a_thrust_beyond_the_thrusters_limit(rexrov: Any) -> None:
    f_max = float(np.asarray(ActuatorSetup.build(rexrov).f_max)[TH])
    for kind in ("stuck", "bias"):
        for sign in (1.0, -1.0):
            bad = ThrusterFault(time=0.5, thruster=TH, kind=kind, thrust=sign * f_max * 1.001)
            with pytest.raises(ConfigError, match="f_max") as exc:
                _run(rexrov, faults=[bad])
            assert _key(exc) == "faults[0].thrust"
    # at the limit itself it runs (the premise of the refusal is the excess)
    ok = _run(rexrov, faults=[_stuck(thrust=-f_max)])
    assert np.all(np.asarray(ok["f_thr"])[ok.time >= T_FAULT, TH] == -f_max)


def test_a_thrust_beyond_the_limit_in_a_scenario_or_a_mission_event(rexrov: Any) -> None:
    """The limit is known when the run is built: a scenario's fault and a mission event are
    refused there, each under its own key (the mission's with its file)."""
    from auvtrack.experiments.scenario import run_scenario

    f_max = float(np.asarray(ActuatorSetup.build(rexrov).f_max)[TH])
    fault = {"time": 0.5, "thruster": TH, "kind": "stuck", "thrust": 1.01 * f_max}
    spec = validate(
        ScenarioSpec,
        {"name": "stuck", "duration": 1.0, "actuators": {"mode": "allocated"}, "faults": [fault]},
    )
    with pytest.raises(ConfigError, match="f_max") as exc:
        run_scenario(spec)
    assert _key(exc) == "faults[0].thrust"
    ev = {"kind": "thruster_fault", "time": 0.5, "thruster": TH, "fault": "bias"}
    mis = parse_mission(_mission_data({**ev, "thrust": -1.01 * f_max}))
    n = len(mis.spec.events) - 1
    with pytest.raises(ConfigError, match="f_max") as exc:
        simulate(
            rexrov,
            mis,
            None,
            thrust=THRUST,
            duration=1.0,
            integrator=RK4(dt=0.005),
            actuators=ActuatorSetup.build(rexrov),
        )
    assert _key(exc) == f"events[{n}].thrust"


def test_the_attainable_set_of_a_stuck_thruster_is_shifted_by_its_wrench(rexrov: Any) -> None:
    """With thruster j stuck at c the delivered wrench is B diag(k) f + B c_j e_j: the
    healthy thrusters' x-maximising vertex v plus that wrench lies beyond every x the
    healthy thrusters reach (so it is outside {B diag(k) f}), yet it is delivered exactly
    (f the vertex, thruster j at c): the report judges tau - B c, not tau, and shifts the
    per-axis extremes by B c. Without the offsets (the premise removed) the same command
    reads as outside."""
    from auvtrack.sim.attainable import attainable_report

    b = _b(rexrov)
    f_max = np.asarray(ActuatorSetup.build(rexrov).f_max, dtype=float)
    j = int(np.argmax(np.abs(b[0])))  # the thruster with the largest surge component
    k = np.ones(b.shape[1])
    k[j] = 0.0
    c = np.zeros(b.shape[1])
    c[j] = 0.5 * f_max[j] * np.sign(b[0, j])
    f0 = k * f_max * np.sign(b[0])  # the healthy box's vertex of largest surge force
    tau = b @ (k * f0) + b @ c
    times = np.array([0.5])
    gain = np.vstack([np.ones(b.shape[1]), k])
    offset = np.vstack([np.zeros(b.shape[1]), c])
    t_log = np.linspace(0.0, 1.0, 5)
    cmd = np.tile(tau, (t_log.size, 1))
    shifted = attainable_report(b, f_max, times, gain, t_log, cmd, offset)
    plain = attainable_report(b, f_max, times, gain, t_log, cmd)
    assert shifted["outside"] == []
    assert plain["outside"] == [[0.5, 0.5]]
    seg, seg0 = shifted["segments"][0], plain["segments"][0]
    assert seg["offset"] == c.tolist() and seg0["offset"] == [0.0] * b.shape[1]
    np.testing.assert_allclose(
        np.subtract(seg["max_wrench"], seg0["max_wrench"]), b @ c, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        np.subtract(seg["min_wrench"], seg0["min_wrench"]), b @ c, rtol=0, atol=1e-9
    )
