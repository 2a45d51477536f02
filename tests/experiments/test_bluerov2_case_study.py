"""The BlueROV2 Heavy case study (scenario "bluerov2-case-study", docs/bluerov2.md): its
mission scaled from the RexROV's, and the first 45 s of the run (hold and descent, the fastest
heave of the mission) checked against the thrust limit, the T200 model and the quasi-static
drag offset of the law in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from auvtrack.actuators.motor import load_thruster_model
from auvtrack.control.presets import load_gains
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.experiments.scenario import load_scenario, run_scenario
from auvtrack.guidance import load_mission

#: Simulated time of the short run [s]: the 10 s hold and the descent up to past its peak
#: speed at 40 s.
DURATION = 45.0


@pytest.fixture(scope="module")
def run():
    spec, _ = load_scenario("bluerov2-case-study", [f"duration={DURATION}"])
    return spec, run_scenario(spec)


def test_the_scenario_names_the_bluerov2_its_mission_gains_and_thruster() -> None:
    spec, _ = load_scenario("bluerov2-case-study")
    assert (spec.vehicle, spec.mission) == ("bluerov2-heavy", "bluerov2-sampling")
    assert spec.controller.kind == "speed_gradient"
    assert spec.controller.gains == "bluerov2-heavy"
    assert spec.actuators.mode == "full"
    assert spec.actuators.full.thruster_model == "t200"
    assert load_mission(spec.mission).spec.vehicle == spec.vehicle


def test_the_samples_are_the_rexrov_missions_fractions_of_the_dry_mass() -> None:
    """Each pickup of bluerov2-sampling is, as a fraction of the BlueROV2's dry mass, within
    10 % of the corresponding pickup of sampling on the RexROV; each is stowed forward of
    the bow thrusters' station and below the CoG, inside half a hull length of it."""
    pairs = []
    for mission, vehicle in (("sampling", "rexrov"), ("bluerov2-sampling", "bluerov2-heavy")):
        mass = load_vehicle(vehicle).structure(0.0).mass
        picks = [v for v in load_mission(mission).variations() if v.kind == "sample_pickup"]
        pairs.append([(p.mass / mass, np.asarray(p.position)) for p in picks])
    rex, blue = pairs
    assert len(rex) == len(blue) == 2
    x_bow = max(t.position[0] for t in load_vehicle("bluerov2-heavy").spec.thrusters.layout)
    for (f_rex, _), (f_blue, pos) in zip(rex, blue, strict=True):
        assert f_blue == pytest.approx(f_rex, rel=0.1)
        assert x_bow < pos[0] < 2.0 * x_bow and pos[2] > 0.0


def test_the_short_run_stays_within_the_t200s_rating(run) -> None:
    """No divergence; f_max is the t200 model's 35 N (the vehicle's limit too); no thruster
    is asked for more (allocation with scaling saturation), and the shaft follows G3 n_ideal
    to within 1 % of the rated shaft rate."""
    _, r = run
    assert r.status == "completed"
    model = load_thruster_model("t200")
    veh = load_vehicle("bluerov2-heavy")
    assert veh.spec.thrusters is not None
    assert veh.spec.thrusters.max_thrust == model.max_thrust
    np.testing.assert_array_equal(r["f_max"], model.max_thrust)
    assert np.all(np.isfinite(r["eta_n"])) and np.all(np.isfinite(r["n_thr"]))
    assert np.abs(r["f_ideal"]).max() <= model.max_thrust * (1.0 + 1e-12)
    assert np.abs(r["f_thr"]).max() < model.max_thrust
    assert np.abs(r["n_thr"] - r["n_ideal_g3"]).max() < 0.01 * model.n_max


def test_the_descent_lags_by_the_drag_offset_in_closed_form(run) -> None:
    """At the descent's peak speed w (40 s), with U_k still near 0 (the paper's Gamma learn
    over minutes), the law holds the heave error near the quasi-static offset of a constant
    force F: z~ = -F / (K_v,z K_p,z + 1) (from M v~' = F - K_v v~ - J^T eta~ and
    eta~' = J v~ - K_p eta~ at rest), with F the hull's drag D_l w + D_q w |w| less its net
    weight W - B. Measured within 15 % (what the law has learnt, and the path's slow
    acceleration, make up the rest); the error stays below 10 % of the 0.312 m between the
    fore and aft thrusters."""
    spec, r = run
    veh = load_vehicle(spec.vehicle)
    s = veh.structure(0.0)
    kp, kv = load_gains("bluerov2-heavy").arrays()[:2]
    t = r.time
    w_r = np.gradient(r["eta_r_n"][:, 2], t)  # heave rate of the reference (NED, down)
    i = int(np.argmax(w_r))
    assert t[i] == pytest.approx(40.0, abs=0.2)
    w = float(w_r[i])
    drag = s.D_l[2, 2] * w + s.D_q[2][2, 2] * w * abs(w)
    offset = -(drag - (s.weight - s.buoyancy)) / (kv[2, 2] * kp[2, 2] + 1.0)
    assert offset < 0.0  # behind, i.e. shallower than the reference
    assert r["eta_err"][i, 2] == pytest.approx(offset, rel=0.15)
    assert np.linalg.norm(r["eta_err"][:, :3], axis=1).max() < 0.1 * 0.312
