"""Each vehicle runs as itself (issue 23, item 9): a scenario takes the mission, the gains
and the thruster model the vehicle file names (``[defaults]``) unless it names its own, and
combinations that cannot be physical are refused with the keys named: a payload heavier
than a stated fraction of the vehicle, a thruster model whose limit is not the vehicle's."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from auvtrack.actuators.motor import load_thruster_model
from auvtrack.control.presets import load_gains
from auvtrack.dynamics.variations import SamplePickup
from auvtrack.dynamics.vehicle import load_vehicle, shipped_vehicles
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import (
    ScenarioSpec,
    build,
    check_payload,
    load_scenario,
    vehicle_gains,
)
from auvtrack.guidance import load_mission

BLUE = ['vehicle="bluerov2-heavy"']


@pytest.mark.parametrize("name", sorted(shipped_vehicles()))
def test_every_shipped_vehicles_defaults_exist_and_fit_it(name: str) -> None:
    """The thruster model a vehicle names has the vehicle's own thrust limit; its mission
    passes the payload check on it; its gains preset loads."""
    v = load_vehicle(name)
    d = v.spec.defaults
    assert d.gains is not None and d.mission is not None
    load_gains(d.gains)
    check_payload(v, load_mission(d.mission))
    assert load_mission(d.mission).spec.vehicle in (None, name, "rexrov")
    if d.thruster_model is not None:
        assert v.spec.thrusters is not None and v.spec.thrusters.max_thrust is not None
        assert load_thruster_model(d.thruster_model).max_thrust == pytest.approx(
            v.spec.thrusters.max_thrust, rel=1e-12
        )


def test_a_scenario_on_another_vehicle_takes_that_vehicles_own_parts() -> None:
    """`--set vehicle=bluerov2-heavy` on the paper's case study: the BlueROV2's mission,
    gains and T200 chain, with the T200's 35 N as the allocation limit (not the RexROV's
    2 kN chain, the paper's K_v = 5e4 and 40 kg samples)."""
    rex, _ = load_scenario("paper-case-study")
    assert (rex.mission, rex.controller.gains, rex.actuators.full.thruster_model) == (
        "sampling", "paper", "rexrov-2kn")
    spec, _ = load_scenario("paper-case-study", BLUE)
    v = load_vehicle("bluerov2-heavy")
    assert spec.mission == v.spec.defaults.mission
    assert spec.controller.gains == v.spec.defaults.gains
    assert spec.actuators.full.thruster_model == "t200"
    parts = build(spec)
    act = parts["kwargs"]["actuators"]
    assert np.all(act.f_max == 35.0)
    assert act.chain is not None
    k_v = np.asarray(parts["controller"].gains.K_v, dtype=float)
    assert np.allclose(k_v, np.asarray(vehicle_gains(v).K_v, dtype=float))
    assert k_v.max() < 5e4 / 10.0  # not the paper's (RexROV) gains
    # what the scenario names itself wins over the vehicle's defaults
    own, _ = load_scenario("paper-case-study", [*BLUE, 'controller.gains="paper"'])
    assert own.controller.gains == "paper"


def test_a_thruster_model_with_another_limit_than_the_vehicle_is_refused() -> None:
    spec, _ = load_scenario(
        "paper-case-study", [*BLUE, 'actuators.full.thruster_model="rexrov-2kn"'])
    with pytest.raises(
        ConfigError, match=r"'rexrov-2kn' has max_thrust 2000 N.*states 35 N.*\('t200'\)"
    ) as exc:
        build(spec)
    assert exc.value.key == "thruster_model"
    # and the other way round: the T200 on the RexROV
    spec, _ = load_scenario("paper-case-study", ['actuators.full.thruster_model="t200"'])
    with pytest.raises(ConfigError, match=r"'t200' has max_thrust 35 N.*states 2000 N"):
        build(spec)


def test_a_vehicle_without_a_thruster_model_says_so_in_full_mode() -> None:
    spec, _ = load_scenario("paper-case-study", ['vehicle="rexrov2"'])
    with pytest.raises(ConfigError, match=r"'rexrov2' names no thruster model.*1540 N") as exc:
        build(spec)
    assert exc.value.key == "actuators.full.thruster_model"
    # without full thrusters it runs as itself
    spec, _ = load_scenario("paper-case-study", ['vehicle="rexrov2"', 'actuators.mode="static"'])
    assert build(spec)["kwargs"]["actuators"].f_max.max() == 1540.0


def test_the_rexrovs_samples_are_refused_on_the_bluerov2_with_the_event_named() -> None:
    """Two samples of 40 + 30 kg on a 13.5 kg vehicle: the error names the mission file,
    the event key, and that the mission was designed for another vehicle."""
    spec, _ = load_scenario("paper-case-study", [*BLUE, 'mission="sampling"'])
    with pytest.raises(ConfigError) as exc:
        build(spec)
    e = exc.value
    assert e.file is not None and e.file.endswith("sampling.toml")
    assert e.key is not None and re.fullmatch(r"events\[\d+\]\.mass", e.key)
    assert e.value == 40.0
    assert "70 kg" in e.problem and "designed for vehicle 'rexrov'" in e.problem
    assert "checks.max_payload_fraction" in e.problem
    # the limit is the stated one: raised, the same mission passes the check
    spec, _ = load_scenario(
        "paper-case-study", [*BLUE, 'mission="sampling"', "checks.max_payload_fraction=6.0"])
    check_payload(
        load_vehicle("bluerov2-heavy"), load_mission("sampling"), (),
        spec.checks.max_payload_fraction)


def test_the_payload_limit_is_the_stated_fraction_of_the_dry_mass() -> None:
    """A scenario pickup on top of the mission's: refused just above the fraction, accepted
    just below it (the check can fail, and where it fails is the documented number)."""
    v, m = load_vehicle("rexrov"), load_mission("sampling")
    carried = sum(e.mass for e in m.spec.events if e.kind == "sample")
    room = 0.25 * v.spec.rigid_body.mass - carried
    assert room > 0.0
    below = SamplePickup(time=50.0, mass=room * (1 - 1e-9), position=(0.0, 0.0, 0.0))
    above = SamplePickup(time=50.0, mass=room * (1 + 1e-9), position=(0.0, 0.0, 0.0))
    check_payload(v, m, (below,))
    with pytest.raises(ConfigError, match=r"more than the 25 % allowed") as exc:
        check_payload(v, m, (above,))
    assert exc.value.key == "variations[0].mass"
    check_payload(v, m, (above,), max_fraction=0.26)


def test_a_sloshing_mass_heavier_than_allowed_is_refused() -> None:
    spec, _ = load_scenario(
        "paper-case-study",
        [*BLUE, "variations=[{kind='sloshing', start=10.0, stop=20.0, mass=5.0, "
         "amplitude=0.01, frequency_hz=0.5}]"],
    )
    with pytest.raises(ConfigError, match=r"sloshing liquid mass of 5 kg") as exc:
        build(spec)
    assert exc.value.key == "variations[0].mass"


def test_a_scenario_without_a_controller_table_gets_the_default_controller_filled_in(
    tmp_path: Path,
) -> None:
    """`--set controller.gamma_scale=...` on a scenario with no [controller] table: the
    vehicle's speed-gradient law is filled in first, then scaled."""
    f = tmp_path / "bare.toml"
    f.write_text('name = "bare"\nvehicle = "rexrov"\n')
    spec, _ = load_scenario(f, ["controller.gamma_scale=2.0"])
    assert spec.controller.kind == "speed_gradient"
    assert spec.controller.gains == "paper"
    g = build(spec)["controller"].gains
    assert np.allclose(np.asarray(g.gamma[0], dtype=float), 8.0)


def test_defaults_given_as_paths_are_relative_to_the_vehicle_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = Path(load_vehicle("rexrov").source_file or "")
    text = src.read_text().replace('mission = "sampling"', 'mission = "my-mission.toml"')
    assert "my-mission.toml" in text
    (tmp_path / "v").mkdir()
    (tmp_path / "v" / "my-rov.toml").write_text(text)
    shutil.copy(load_mission("sampling").source_file or "", tmp_path / "v" / "my-mission.toml")
    monkeypatch.chdir(tmp_path)  # not the vehicle's folder
    spec = ScenarioSpec.model_validate({"name": "x", "vehicle": "v/my-rov.toml"})
    assert Path(spec.mission).resolve() == (tmp_path / "v" / "my-mission.toml").resolve()
    assert build(spec)["mission"].name == "sampling"


def test_a_vehicle_without_a_gains_preset_gets_the_paper_gains_scaled_to_it(
    tmp_path: Path,
) -> None:
    src = Path(load_vehicle("bluerov2-heavy").source_file or "")
    text = src.read_text().replace('gains = "bluerov2-heavy"', "")
    f = tmp_path / "my-blue.toml"
    f.write_text(text)
    v = load_vehicle(f)
    assert v.spec.defaults.gains is None
    spec = ScenarioSpec.model_validate({"name": "x", "vehicle": str(f)})
    assert spec.controller.gains == "similar"
    got = build(spec)["controller"].gains
    want = load_gains("bluerov2-heavy")  # the shipped preset is the same rule, rounded
    assert np.allclose(np.asarray(got.K_v, float), np.asarray(want.K_v, float), rtol=1e-3)
    for a, b in zip(got.gamma, want.gamma, strict=True):
        assert np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-3)

