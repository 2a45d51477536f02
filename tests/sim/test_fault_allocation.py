"""What the allocation does with a detected fault, and the constrained allocation in the
loop (issue 20, items 1 and 2; docs/faults.md, docs/constrained-allocation.md).

Open loop with allocated thrusters the commanded wrench is the constant of the thrust
schedule, so each logged thrust is a function of that wrench and of the layout the
allocation knows at that instant alone; the references are computed here from B with
numpy (the right inverse of B diag(k_hat), its range) and scipy (``lsq_linear``), not with
the loop's code."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import auvtrack
from auvtrack.actuators.allocation import AllocationSpec
from auvtrack.actuators.constrained import AT_HI, AT_LO, FIXED, FREE
from auvtrack.actuators.faults import FaultDetectorSpec, ThrusterFault, detected_table
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import ScenarioSpec, build, load_scenario
from auvtrack.io.config import validate
from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import InitialState, simulate
from auvtrack.sim.integrators import RK4
from auvtrack.sim.result import load_result
from tests.sim._cf import assert_same_channels, cf_check, pinned_table
from tests.sim._open_loop import open_loop

THRUST = (600.0, 100.0, 300.0, 0.0, 40.0, 20.0)  # inside the limits, also with one off
T_FAULT = 0.3
DELAY = 0.25
OFF = 2


@pytest.fixture(scope="module")
def rexrov() -> Any:
    return auvtrack.load_vehicle("rexrov")


def _run(veh: Any, thrust: Any = THRUST, faults: Any = (), **act: Any) -> Any:
    return open_loop(veh, thrust, faults, **act)


def _off(t: float = T_FAULT) -> list[ThrusterFault]:
    return [ThrusterFault(time=t, thruster=OFF, kind="off")]


def test_detected_table_is_the_fault_table_delayed() -> None:
    times = np.array([1.0, 2.0, 5.0])
    gain = np.array([[1.0, 1.0], [0.0, 1.0], [0.0, 0.5], [1.0, 0.5]])
    t_hat, g_hat = detected_table(times, gain, 0.5, 4.0)
    assert np.array_equal(t_hat, [1.5, 2.5])  # 5.5 is after the run
    assert np.array_equal(g_hat, gain[:3])


def test_ideal_detection_reallocates_and_the_wrench_is_delivered_again(rexrov: Any) -> None:
    """Rank 6 remains with one of the RexROV's eight thrusters off: once the fault is
    reported, B diag(k_hat) (B diag(k_hat))^+ = I and the delivered wrench is the command
    again, with no thrust asked of the lost thruster; before the report it is not."""
    det = FaultDetectorSpec(kind="ideal", delay=DELAY)
    r = _run(rexrov, faults=_off(), detector=det)
    t = r.time
    k_hat = np.asarray(r["fault_gain_known"])
    assert np.array_equal(k_hat[:, OFF], np.where(t >= T_FAULT + DELAY, 0.0, 1.0))
    tau_t = np.asarray(r["tau_t_b"])
    f = np.asarray(r["f_thr"])
    known = t >= T_FAULT + DELAY
    lost = (t >= T_FAULT) & ~known
    assert known.sum() > 5 and lost.sum() > 2
    tau = np.asarray(THRUST)
    err = np.abs(tau_t - tau).max(axis=1)
    assert err[known].max() <= 1e-9 * np.abs(tau).max()
    assert err[lost].min() > 1.0  # the lost thruster's share is missing until the report
    assert np.all(f[known, OFF] == 0.0)
    # the reference: the minimum-norm solution on the seven remaining thrusters
    b = rexrov.spec.thrusters.allocation_matrix()
    keep = [i for i in range(b.shape[1]) if i != OFF]
    f_ref = np.zeros(b.shape[1])
    f_ref[keep] = np.linalg.pinv(b[:, keep]) @ tau
    assert np.abs(f[known] - f_ref).max() <= 1e-9 * np.abs(f_ref).max()


def test_without_a_detector_nothing_is_reallocated(rexrov: Any) -> None:
    """The premise changed (no detector): the fault is never reported and the command is
    never delivered after it; and a detector that has nothing to detect changes nothing."""
    r = _run(rexrov, faults=_off())
    assert "fault_gain_known" not in r.channels
    after = r.time >= T_FAULT
    assert np.abs(np.asarray(r["tau_t_b"])[after] - np.asarray(THRUST)).max(axis=1).min() > 1.0
    plain = _run(rexrov)
    watched = _run(rexrov, detector=FaultDetectorSpec(kind="ideal", delay=DELAY))
    for name in ("f_thr", "tau_t_b", "eta_n", "nu_b"):
        assert np.array_equal(np.asarray(plain[name]), np.asarray(watched[name])), name


def test_efficiency_report_scales_up_the_command_of_that_thruster(rexrov: Any) -> None:
    """k = 0.5 reported: the allocation inverts B diag(k_hat); the delivered wrench is the
    command (to rounding) and the produced thrust of that thruster is 1/k times its share."""
    faults = [ThrusterFault(time=T_FAULT, thruster=OFF, kind="efficiency", efficiency=0.5)]
    r = _run(rexrov, faults=faults, detector=FaultDetectorSpec(kind="ideal", delay=0.0))
    known = r.time >= T_FAULT
    err = np.abs(np.asarray(r["tau_t_b"])[known] - np.asarray(THRUST)).max()
    assert err <= 1e-9 * max(THRUST)
    b = rexrov.spec.thrusters.allocation_matrix()
    bk = b.copy()
    bk[:, OFF] *= 0.5
    g = np.linalg.pinv(bk) @ np.asarray(THRUST)  # produced thrusts
    delivered = g * np.where(np.arange(8) == OFF, 0.5, 1.0)
    assert np.abs(np.asarray(r["f_thr"])[known] - delivered).max() <= 1e-9 * np.abs(g).max()


# ------------------------------------------------------------- the constrained allocation


def _bounds(veh: Any) -> tuple[np.ndarray, np.ndarray]:
    f_max = ActuatorSetup.build(veh).f_max
    return np.asarray(f_max), veh.spec.thrusters.allocation_matrix()


def test_constrained_in_the_loop_equals_pinv_inside_the_limits(rexrov: Any) -> None:
    """Unit weights, a wrench inside the limits: the effort stage's solution is the
    minimum-norm one, B^+ tau, and nothing is held."""
    con = _run(rexrov, allocation=AllocationSpec(method="constrained"))
    pinv = _run(rexrov)
    f_c, f_p = np.asarray(con["f_thr"]), np.asarray(pinv["f_thr"])
    assert np.abs(f_c - f_p).max() <= 1e-9 * np.abs(f_p).max()
    assert np.all(np.asarray(con["alloc_active"]) == FREE)
    assert np.all(np.asarray(con["alloc_scale"]) == 1.0)
    # a constant command is solved once and reused at every other evaluation
    counts = con.solver["constrained_allocation"]
    assert counts["solves"] == 1 and counts["reused"] > 100
    assert counts["stopped_at_max_iter"] == 0


def test_constrained_beyond_the_limits_matches_bounded_least_squares(rexrov: Any) -> None:
    """A wrench no thrust inside the box delivers: the wrench error is the one of
    scipy's BVLS, every thrust is within its bounds, the held ones exactly at them; the
    pseudo-inverse with scaling misses by more (direction kept, magnitude lost)."""
    big = tuple(20.0 * np.asarray(THRUST))
    f_max, b = _bounds(rexrov)
    con = _run(rexrov, thrust=big, allocation=AllocationSpec(method="constrained"))
    f = np.asarray(con["f_thr"])[-1]
    ref = lsq_linear(b, np.asarray(big), bounds=(-f_max, f_max), method="bvls", tol=1e-14)
    assert ref.cost > 1.0  # the premise: not attainable
    cost = 0.5 * np.sum((b @ f - np.asarray(big)) ** 2)
    assert cost == pytest.approx(ref.cost, rel=1e-9)
    assert np.all(np.abs(f) <= f_max)
    state = np.asarray(con["alloc_active"])[-1]
    assert np.all(f[state == AT_HI] == f_max[state == AT_HI])
    assert np.all(f[state == AT_LO] == -f_max[state == AT_LO])
    assert np.any(state != FREE)
    assert np.asarray(con["alloc_scale"])[-1] < 1.0
    pinv = _run(rexrov, thrust=big)
    f_p = np.asarray(pinv["f_thr"])[-1]
    assert 0.5 * np.sum((b @ f_p - np.asarray(big)) ** 2) > 1.01 * ref.cost


def test_constrained_with_a_detected_fault_fixes_the_lost_thruster(rexrov: Any) -> None:
    det = FaultDetectorSpec(kind="ideal", delay=DELAY)
    r = _run(rexrov, faults=_off(), detector=det, allocation=AllocationSpec(method="constrained"))
    known = r.time >= T_FAULT + DELAY
    state = np.asarray(r["alloc_active"])
    assert np.all(state[known, OFF] == FIXED) and np.all(state[~known, OFF] == FREE)
    assert np.all(np.asarray(r["f_thr"])[known, OFF] == 0.0)
    err = np.abs(np.asarray(r["tau_t_b"])[known] - np.asarray(THRUST)).max()
    assert err <= 1e-9 * max(THRUST)
    # one solve before the report and one after it
    assert r.solver["constrained_allocation"]["solves"] == 2


def test_the_recording_pass_leaves_the_run_alone(rexrov: Any) -> None:
    """The log interval is incidental: logging every step or every tenth gives the same
    trajectory bit for bit, also with the constrained allocation's warm start."""
    spec = {"allocation": AllocationSpec(method="constrained")}
    runs = []
    for log in (0.005, 0.05):
        runs.append(
            simulate(
                rexrov,
                None,
                None,
                thrust=tuple(20.0 * np.asarray(THRUST)),
                duration=0.5,
                integrator=RK4(dt=0.005),
                log_interval=log,
                initial_state=InitialState(eta=(0, 0, 10, 0, 0, 0)),
                actuators=ActuatorSetup.build(rexrov, **spec),
            )
        )
    fine, coarse = runs
    rows = np.searchsorted(fine.time, coarse.time)
    assert np.array_equal(np.asarray(fine["nu_b"])[rows], np.asarray(coarse["nu_b"]))
    c_f = fine.solver["constrained_allocation"]
    c_c = coarse.solver["constrained_allocation"]
    assert c_f == c_c


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("allocation", "key", "fragment"),
    [
        ({"method": "pseudo_inverse", "levels": [0, 0, 0, 1, 1, 1]}, "allocation", "levels"),
        ({"method": "constrained", "saturation": "clip"}, "allocation", "saturation"),
        (
            {"method": "constrained", "wrench_weights": [1, 1, 1, 1, 1, -1]},
            "wrench_weights",
            ">= 0",
        ),
        ({"method": "constrained", "levels": [0, 0, 0, 1, 1, 9]}, "levels", "0..5"),
    ],
)
def test_bad_allocation_keys_are_named(allocation: dict[str, Any], key: str, fragment: str) -> None:
    raw = {
        "vehicle": "rexrov",
        "mission": "sampling",
        "actuators": {"mode": "allocated", "allocation": allocation},
    }
    with pytest.raises(ConfigError) as err:
        validate(ScenarioSpec, raw, file="s.toml")
    msg = str(err.value)
    assert "actuators.allocation" in msg and key in msg and fragment in msg, msg


def test_a_detector_with_ideal_actuators_is_refused() -> None:
    raw = {
        "vehicle": "rexrov",
        "mission": "sampling",
        "actuators": {"mode": "ideal", "detector": {"kind": "ideal", "delay": 1.0}},
    }
    with pytest.raises(ConfigError, match="detector needs thrusters"):
        validate(ScenarioSpec, raw, file="s.toml")
    with pytest.raises(ConfigError, match="delay"):
        validate(
            ScenarioSpec,
            {**raw, "actuators": {"mode": "allocated", "detector": {"kind": "ideal", "delay": -1}}},
            file="s.toml",
        )


# ------------------------------------------------------------ the attainable wrench


def test_attainable_report_after_a_fault_is_the_svd_and_the_linear_program() -> None:
    """RexROV 2 (six thrusters), thruster 1 off: the report's rank and lost direction are
    the SVD of the reduced B; its per-axis extremes are scipy's linprog on it; a command
    with a component along the lost direction lies outside from the fault to the end and
    warns, one orthogonal to it and small does not (and no limit: no warning)."""
    from scipy.optimize import linprog

    from auvtrack.experiments.outcome import run_outcome
    from auvtrack.experiments.scenario import ChecksSpec

    veh = auvtrack.load_vehicle("rexrov2")
    b = veh.spec.thrusters.allocation_matrix()
    f_max = np.asarray(ActuatorSetup.build(veh).f_max)
    off = 1
    b_red = np.delete(b, off, axis=1)
    u, _, _ = np.linalg.svd(b_red)
    lost = u[:, 5]
    faults = [ThrusterFault(time=T_FAULT, thruster=off, kind="off")]
    along = tuple(200.0 * lost / np.abs(lost).max())
    r = _run(veh, thrust=along, faults=faults)
    att = r.solver["attainable"]
    (seg,) = att["segments"]
    assert seg["from_s"] == T_FAULT and seg["rank"] == 5
    got = np.asarray(seg["lost_directions"])
    assert got.shape == (1, 6)
    assert abs(abs(float(got[0] @ lost)) - 1.0) < 1e-12
    for axis in range(6):
        others = [a for a in range(6) if a != axis]
        bounds = [(-f_max[i], f_max[i]) for i in range(6) if i != off]
        for sign, key in ((-1.0, "max_wrench"), (1.0, "min_wrench")):
            lp = linprog(
                sign * b_red[axis],
                A_eq=b_red[others],
                b_eq=np.zeros(5),
                bounds=bounds,
                method="highs",
            )
            want = b_red[axis] @ lp.x if lp.status == 0 else np.nan
            assert seg[key][axis] == pytest.approx(want, rel=1e-9, abs=1e-6), (axis, key)
    # outside from the fault on, to the run's end
    (stretch,) = att["outside"]
    assert stretch[0] == pytest.approx(T_FAULT) and stretch[0] + stretch[1] == pytest.approx(1.0)
    ds = r.to_xarray()
    # 0.7 s outside: warns above a 0.5 s limit, not above the default 1 s
    out = run_outcome(ds, scenario={}, checks=ChecksSpec(max_unattainable_time=0.5))
    assert "unattainable" in out.warnings
    assert "unattainable" not in run_outcome(ds, scenario={}, checks=ChecksSpec()).warnings
    assert "checks.max_unattainable_time" in out.warnings["unattainable"]
    quiet = run_outcome(ds, scenario={}, checks=ChecksSpec(max_unattainable_time=float("inf")))
    assert "unattainable" not in quiet.warnings
    # a command orthogonal to the lost direction, well inside the limits: attainable
    inside = np.asarray(THRUST) - (np.asarray(THRUST) @ lost) * lost
    r2 = _run(veh, thrust=tuple(0.2 * inside), faults=faults)
    assert r2.solver["attainable"]["outside"] == []
    assert "unattainable" not in run_outcome(r2.to_xarray(), scenario={}).warnings


# ------------------------------------------- the channels in a CF-1.10 result file


@pytest.fixture(scope="module")
def packaged_table() -> Iterator[Path]:
    yield from pinned_table()


def test_a_faulted_run_with_detection_and_constrained_allocation_passes_and_round_trips(
    tmp_path: Path, packaged_table: Path
) -> None:
    """The channels of issue 20 (``fault_gain_known``, ``alloc_active``) and the
    ``solver["attainable"]`` record: streamed as ``auvtrack run`` writes them, the file
    fails no check, and it loads back to the run."""
    spec, _ = load_scenario(
        "paper-case-study",
        [
            "duration=1.0",
            'actuators.mode="static"',
            'actuators.allocation={ method = "constrained" }',
            'actuators.detector={ kind = "ideal", delay = 0.2 }',
            'faults=[{ time = 0.3, thruster = 2, kind = "off" }]',
        ],
    )
    parts = build(spec)
    path = tmp_path / ".result.nc.running"
    run = simulate(
        parts["vehicle"], parts["mission"], parts["controller"], **parts["kwargs"], stream=path
    )
    assert "fault_gain_known" in run.channels and "alloc_active" in run.channels
    assert run.solver["attainable"]["segments"][0]["from_s"] == 0.3
    final = run.save(tmp_path / "result.nc")
    assert cf_check(final) == []
    assert_same_channels(load_result(final), run)
