"""The honest comparison on the shipped sampling mission (40 kg and 30 kg pickups,
sloshing between them), U(0) = 0, every baseline at the paper's bandwidth
(docs/controller.md, "Baselines"). Each assertion is a statement docs/controller.md makes."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from auvtrack.control.computed_torque import ComputedTorque
from auvtrack.control.pid import PID, matched_pid_gains
from auvtrack.control.speed_gradient import SpeedGradient
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.errors import ConfigError
from auvtrack.experiments.compare import (
    CONTENDERS,
    compare,
    contender_table,
    scenario_with,
    settling_time,
)
from auvtrack.experiments.scenario import build, vehicle_gains

#: The comparison's base scenario: the RexROV on its sampling mission, allocation with
#: saturation, RK4 at 5 ms (what ``auvtrack compare`` runs by default).
BASE = {
    "vehicle": "rexrov",
    "mission": "sampling",
    "actuators": {"mode": "allocated"},
    "integrator": {"kind": "rk4", "dt": 0.005},
}


@pytest.fixture(scope="module")
def table():
    rows, results = compare(
        BASE,
        contenders=["adaptive", "adaptive-fast", "no-adaptation", "computed-torque", "pid"],
    )
    return {r.name: r for r in rows}, results


def test_every_run_completes(table) -> None:
    rows, _ = table
    assert all(r.status == "completed" for r in rows.values())
    assert all(len(r.peak_after_pickup_m) == 2 for r in rows.values())


def test_adaptation_lowers_the_error_of_the_same_law(table) -> None:
    """The paper's law against itself with adaptation off (measured 4.6 mm vs 6.0 mm RMS)."""
    rows, _ = table
    assert rows["adaptive"].rms_position_m < 0.85 * rows["no-adaptation"].rms_position_m


def test_fast_adaptation_settles_after_each_pickup_and_the_frozen_laws_do_not(table) -> None:
    rows, _ = table
    assert all(math.isfinite(s) and s < 10.0 for s in rows["adaptive-fast"].settling_after_pickup_s)
    for name in ("no-adaptation", "computed-torque"):
        assert all(math.isinf(s) for s in rows[name].settling_after_pickup_s), name


def test_an_exact_model_wins_until_the_first_mass_change(table) -> None:
    """Computed torque with the exact model has no error before the first pickup; after it,
    without adaptation or integral action, its offset stays (docs: where baselines win)."""
    _, results = table
    t_pick = 190.0
    before = {}
    for name, r in results.items():
        w = r.time < t_pick
        before[name] = np.linalg.norm(r["eta_err"][w, :3], axis=1).max()
    assert before["computed-torque"] < 1e-6
    assert all(before["computed-torque"] < 1e-3 * v for n, v in before.items()
               if n != "computed-torque")
    rows, _ = table
    assert rows["computed-torque"].rms_position_m > rows["adaptive-fast"].rms_position_m


def test_the_pid_beats_the_papers_gamma_and_loses_to_fast_adaptation(table) -> None:
    """With the paper's Gamma the law learns the net buoyancy (-263 N) and the samples
    (392 N, 294 N) over minutes; the PID's integral (T_i = 5 s) removes them in seconds
    (measured RMS 0.80 mm against 4.6 mm). With Gamma x 100 the law wins (0.34 mm)."""
    rows, _ = table
    assert rows["pid"].rms_position_m < 0.5 * rows["adaptive"].rms_position_m
    assert rows["adaptive-fast"].rms_position_m < 0.6 * rows["pid"].rms_position_m


def test_settling_time_definition() -> None:
    t = np.linspace(0.0, 10.0, 101)
    err = np.where(t < 3.0, 1.0, 0.0)
    assert settling_time(t, err, 1.0, 10.0, 0.5) == pytest.approx(2.0)
    assert settling_time(t, np.ones_like(t), 1.0, 10.0, 0.5) == math.inf
    assert settling_time(t, np.zeros_like(t), 1.0, 10.0, 0.5) == 0.0
    with pytest.raises(ConfigError, match="window"):
        settling_time(t, err, 20.0, 30.0, 0.5)


def test_unknown_contender_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="allowed: adaptive"):
        compare(BASE, contenders=["lqr"])
    with pytest.raises(ConfigError, match="each contender gives its own") as exc:
        compare({**BASE, "controller": {"kind": "pid"}}, contenders=["pid"])
    assert exc.value.key == "controller"


def _reference_controller(name: str, v: Any) -> Any:
    """Each contender as ``compare`` built it before it ran from scenarios (issue 4):
    the law constructed directly from the vehicle's gains (docs/controller.md,
    "Baselines")."""
    g = vehicle_gains(v)
    if name == "adaptive":
        return SpeedGradient(g)
    if name == "adaptive-fast":
        return SpeedGradient(
            g.model_copy(update={"gamma": [(np.asarray(x) * 100.0).tolist() for x in g.gamma]})
        )
    if name == "no-adaptation":
        return SpeedGradient(g.model_copy(update={"adapt": [False] * 17}))
    if name == "computed-torque":
        return ComputedTorque(v, g)
    if name == "computed-torque-30":
        return ComputedTorque(v, g, model_error=-0.3)
    assert name == "pid"
    return PID(matched_pid_gains(g, v.structure(0.0).M))


@pytest.mark.parametrize("vehicle", ["rexrov", "bluerov2-heavy"])
@pytest.mark.parametrize("name", list(CONTENDERS))
def test_a_contenders_table_builds_the_baseline_on_the_vehicles_own_gains(
    vehicle: str, name: str
) -> None:
    """The scenario each contender is (its controller table on the base) builds the law
    of docs/controller.md with the vehicle's own gains, on the vehicle's own mission: the
    same type, gains and initial matrices as the law constructed directly."""
    base = {"vehicle": vehicle, "actuators": {"mode": "allocated"}}
    parts = build(scenario_with(base, name, contender_table(name, base)))
    v = load_vehicle(vehicle)
    ref = _reference_controller(name, v)
    got = parts["controller"]
    assert type(got) is type(ref)
    assert got.gains.model_dump() == ref.gains.model_dump()
    if isinstance(ref, SpeedGradient | ComputedTorque):
        assert np.array_equal(got.u0, ref.u0)
    assert parts["mission"].name == (v.spec.defaults.mission or "sampling")
    # the check can fail: the nearest other table builds another law
    near = {
        "adaptive": contender_table("adaptive-fast", base),
        "adaptive-fast": contender_table("adaptive", base),
        "no-adaptation": contender_table("adaptive", base),
        "computed-torque": contender_table("computed-torque-30", base),
        "computed-torque-30": contender_table("computed-torque", base),
        "pid": {"kind": "pid", "integral_time": 4.0},
    }[name]
    wrong = build(scenario_with(base, "near", near))["controller"]
    assert wrong.gains.model_dump() != ref.gains.model_dump() or not np.array_equal(
        wrong.u0, ref.u0
    )
