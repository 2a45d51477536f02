"""A scenario is checked against its run when it is loaded (the hardening issue, item 3):
variation and environment times inside the run, the mission's and the scenario's variations
physical on the vehicle over their whole range, finite initial states, a seed >= 0, and an
initial velocity without an initial pose refused rather than dropped. Each rule raises
ConfigError naming the scenario key."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import build, load_scenario

#: The sampling mission (the case study's) ends at this time [s].
SAMPLING_END = 542.764

#: A mission of 100 s whose only event is 15 kg of water sloshing from 20 s to 40 s.
SLOSH_MISSION = """name = "slosh-test"
[[waypoints]]
x = 0.0
y = 0.0
z = 10.0
hold = 10.0
[[waypoints]]
x = 10.0
y = 0.0
z = 10.0
duration = 60.0
hold = 30.0
[[events]]
kind = "slosh"
time = 20.0
duration = 20.0
mass = {mass}
position = [{x}, 0.0, 0.55]
amplitude = {amplitude}
frequency_hz = 0.5
"""


def _key(key: str) -> str:
    return re.escape(f"key '{key}'")


def _refused(key: str, *overrides: str) -> ConfigError:
    """The error of the case study with ``overrides``, which must name ``key``."""
    with pytest.raises(ConfigError, match=_key(key)) as exc:
        load_scenario("paper-case-study", list(overrides))
    assert exc.value.key == key
    return exc.value


def _pickup(time: str) -> str:
    return f"variations=[{{kind='sample_pickup', time={time}, mass=10.0, position=[1,0,0]}}]"


# ------------------------------------------------------------------------------ seed


def test_a_negative_seed_is_refused() -> None:
    err = _refused("seed", "seed=-1")
    assert err.value == -1
    assert "must be >= 0" in str(err) and "SeedSequence" in str(err)
    assert load_scenario("paper-case-study", ["seed=0"])[0].seed == 0


# ------------------------------------------------------------------------------ initial


def test_an_initial_velocity_without_a_pose_is_refused() -> None:
    err = _refused("initial.nu", "initial.nu=[0.1, 0, 0, 0, 0, 0]")
    assert "a velocity without a pose cannot take effect" in str(err)
    assert "initial.offset_nu" in str(err) and "initial.eta" in str(err)


def test_an_explicit_start_and_an_offset_on_the_path_are_honoured() -> None:
    eta = [1.0, 2.0, 6.0, 0.0, 0.05, 0.3]
    nu = [0.1, 0.0, -0.05, 0.0, 0.0, 0.01]
    spec, _ = load_scenario(
        "paper-case-study",
        [f"initial.eta={eta}", f"initial.nu={nu}", "initial.offset_nu=[0.02, 0, 0, 0, 0, 0]"],
    )
    init = build(spec)["kwargs"]["initial_state"]
    np.testing.assert_array_equal(init.eta, eta)
    np.testing.assert_allclose(init.nu, np.add(nu, [0.02, 0, 0, 0, 0, 0]), rtol=0, atol=0)
    # on the path (the sampling mission starts at rest): the offset is the velocity
    spec, _ = load_scenario("paper-case-study", ["initial.offset_nu=[0.02, 0, 0, 0, 0, 0]"])
    init = build(spec)["kwargs"]["initial_state"]
    np.testing.assert_allclose(init.nu, [0.02, 0, 0, 0, 0, 0], atol=1e-15)


@pytest.mark.parametrize("field", ["eta", "nu", "offset_eta", "offset_nu"])
@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_initial_states_must_be_finite(field: str, bad: str) -> None:
    extra = ["initial.eta=[0, 0, 5, 0, 0, 0]"] if field == "nu" else []
    err = _refused(f"initial.{field}", *extra, f"initial.{field}=[0, 0, {bad}, 0, 0, 0]")
    assert f"must be finite numbers (entry [2] is {bad})" in str(err)


# ------------------------------------------------------------------------------ times


def test_a_variation_after_the_end_of_the_mission_is_refused() -> None:
    err = _refused("variations[0].time", _pickup("600.0"))
    assert err.value == 600.0
    assert (
        f"t = 600 s lies after the end of the run [0, {SAMPLING_END:g}] s: it could not take "
        f"effect; the run ends with mission 'sampling' at {SAMPLING_END:g} s"
    ) in str(err)
    load_scenario("paper-case-study", [_pickup("542.0")])


def test_a_variation_after_the_duration_and_the_mission_is_refused() -> None:
    err = _refused("variations[0].time", "duration=600", _pickup("610.0"))
    assert "after the end of the run [0, 600] s" in str(err)
    assert "the run lasts duration = 600 s" in str(err)
    load_scenario("paper-case-study", ["duration=600", _pickup("590.0")])


def test_a_shorter_duration_runs_the_beginning_of_the_scenario() -> None:
    """`--set duration=60` runs the first minute of the scenario (a campaign's trial runs
    too): its variations later on, like the mission's samples at 190 s and 320 s, are not
    reached, which is not an error; after the mission's end they are."""
    spec, _ = load_scenario("paper-case-study", ["duration=60", _pickup("100.0")])
    assert spec.duration == 60.0
    err = _refused("variations[0].time", "duration=60", _pickup("600.0"))
    assert (
        f"after the end of the run [0, {SAMPLING_END:g}] s: it could not take effect; the run "
        f"ends with mission 'sampling' at {SAMPLING_END:g} s (duration = 60 s runs its "
        "beginning: what comes later is not reached, like the mission's own events)"
    ) in str(err)


def test_a_variation_before_the_start_is_refused() -> None:
    err = _refused("variations[0].time", _pickup("-1.0"))
    assert "t = -1 s lies before the start of the run" in str(err)


def test_a_variation_time_that_is_not_finite_is_refused() -> None:
    err = _refused("variations[0].time", _pickup("nan"))
    assert "finite" in str(err)


@pytest.mark.parametrize(
    ("variation", "key", "value"),
    [
        (
            "{parameter='mass', kind='jumps', times=[10.0, 700.0], deltas=[1.0, 1.0]}",
            "variations[0].times[1]",
            700.0,
        ),
        (
            "{parameter='mass', kind='ramp', start=10.0, end=550.0, delta=1.0}",
            "variations[0].end",
            550.0,
        ),
        (
            "{parameter='mass', kind='periodic', delta=1.0, frequency_hz=0.1, start=-5.0}",
            "variations[0].start",
            -5.0,
        ),
        (
            "{parameter='mass', kind='random_jumps', delta=1.0, interval=5.0, start=0.0, "
            "stop=600.0}",
            "variations[0].stop",
            600.0,
        ),
        (
            "{kind='sloshing', start=500.0, stop=560.0, mass=1.0, amplitude=0.01, "
            "frequency_hz=0.5}",
            "variations[0].stop",
            560.0,
        ),
    ],
)
def test_each_time_of_a_schedule_is_checked(variation: str, key: str, value: float) -> None:
    err = _refused(key, f"variations=[{variation}]")
    assert err.value == value
    assert "lies" in str(err) and "of the run" in str(err)


def test_a_sloshing_that_stops_after_the_run_once_rounded_is_refused() -> None:
    """A stop at 600 s on a 600 s run, 3.6 periods of 10 s after the start: rounded to 4
    whole periods, 604 s, it would still slosh at the end."""
    slosh = (
        "variations=[{kind='sloshing', start=564.0, stop=600.0, mass=1.0, amplitude=0.01, "
        "frequency_hz=0.1}]"
    )
    err = _refused("variations[0].stop", "duration=600", slosh)
    assert err.value == 600.0
    assert (
        "the sloshing stops at 604 s (stop 600 s rounded to a whole number of periods of 10 s"
        in str(err)
    )
    assert "after the end of the run (600 s)" in str(err)
    load_scenario("paper-case-study", ["duration=600", slosh.replace("564.0", "570.0")])


@pytest.mark.parametrize(
    ("override", "key", "pattern"),
    [
        (
            "environment.current.changes=[{time=600.0, velocity=[0.1, 0, 0]}]",
            "environment.current.changes[0].time",
            r"t = 600 s lies after the end of the run",
        ),
        (
            "environment.current.changes=[{time=540.0, velocity=[0.1, 0, 0], ramp=10.0}]",
            "environment.current.changes[0].ramp",
            r"the ramp ends at 550 s \(start 540 s",
        ),
        (
            "environment.cable.changes=[{kind='level', time=-2.0, value=[1, 0, 0, 0, 0, 0]}]",
            "environment.cable.changes[0].time",
            r"t = -2 s lies before the start of the run",
        ),
        (
            "environment.cable.changes=[{kind='level', time=540.0, value=[1, 0, 0, 0, 0, 0], "
            "ramp=5.0}]",
            "environment.cable.changes[0].ramp",
            r"ramp ends at 545 s",
        ),
        (
            "environment.cable.changes=[{kind='jumps', times=[5.0, 700.0], "
            "deltas=[[1, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0]]}]",
            "environment.cable.changes[0].times[1]",
            r"t = 700 s lies after the end",
        ),
    ],
)
def test_environment_changes_must_lie_in_the_run(override: str, key: str, pattern: str) -> None:
    err = _refused(key, override)
    assert re.search(pattern, str(err))


# ------------------------------------------------------------------------------ ranges


def test_a_variation_the_vehicle_cannot_take_is_refused_with_its_key() -> None:
    err = _refused(
        "variations[0].delta", "variations=[{parameter='mass', kind='constant', delta=-1900.0}]"
    )
    assert err.value == -1900.0
    assert (
        "vehicle 'rexrov': the mass becomes -37.13 kg for t < 190 s, under variations[0] "
        "(nominal 1862.87 kg): it must stay > 0"
    ) in str(err)


def _inertia_down_to(eps: float, start: float) -> str:
    """A constant change from ``start`` that leaves the RexROV's inertia about the CoG
    ``eps`` [kg m^2] along its largest principal axis (about the yaw axis)."""
    inertia = np.asarray(load_vehicle("rexrov").spec.rigid_body.inertia)
    w, v = np.linalg.eigh(inertia)
    delta = -(w[2] - eps) * np.outer(v[:, 2], v[:, 2])
    return (
        f"variations=[{{parameter='inertia', kind='constant', delta={delta.tolist()}, "
        f"start={start}}}]"
    )


def test_a_variation_refused_together_with_the_missions_sloshing(tmp_path: Path) -> None:
    """0.5 kg m^2 of inertia left about the yaw axis is fine on its own, but the mission's
    15 kg of water sloshing 5 cm fore and aft, 1.1 m ahead, changes it by about 1.7 kg m^2."""
    mission = tmp_path / "slosh.toml"
    mission.write_text(SLOSH_MISSION.format(mass=15.0, x=1.1, amplitude=0.05))
    load_scenario("paper-case-study", [f"mission='{mission}'", _inertia_down_to(0.5, 45.0)])
    err = _refused("variations[0].delta", f"mission='{mission}'", _inertia_down_to(0.5, 25.0))
    msg = str(err)
    assert "the inertia about the centre of gravity can become indefinite" in msg
    assert "for t in [25, 40) s, under the mission's events[0] and variations[0]" in msg


def test_a_mission_event_the_vehicle_cannot_take_names_the_mission(tmp_path: Path) -> None:
    """465 kg of liquid (the 25 % payload limit of the RexROV) 3 m ahead of the CoG, sloshing
    3 m: where it passes the CoG the rest of the vehicle would have a negative inertia."""
    mission = tmp_path / "slosh.toml"
    mission.write_text(SLOSH_MISSION.format(mass=465.0, x=3.0, amplitude=3.0))
    err = _refused("mission", f"mission='{mission}'")
    msg = str(err)
    assert f"events[0].mass of mission file {mission} cannot run on vehicle 'rexrov'" in msg
    assert "the inertia about the centre of gravity can become indefinite" in msg
    assert "for t in [20, 40) s, under the mission's events[0]" in msg


def test_the_shipped_scenarios_and_vehicles_pass() -> None:
    for over in ([], ['vehicle="bluerov2-heavy"'], ['vehicle="rexrov2"']):
        spec, _ = load_scenario("paper-case-study", over)
        assert math.isfinite(spec.integrator.step)
    load_scenario("bluerov2-case-study")
