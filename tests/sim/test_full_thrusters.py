"""The closed loop with full thruster dynamics (paper Sections 4-6): the multirate engine
against solve_ivp, the observer's property on the sampling mission, the three actuator modes
on one run definition, and saturation."""

from __future__ import annotations

import numpy as np
import pytest

from auvtrack.actuators.motor import load_thruster_model
from auvtrack.actuators.observer import ObserverSpec
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import MultirateRK4, ScipyReference

PICKUP = 'variations=[{kind="sample_pickup", time=1.5, mass=60.0, position=[1.0, 0.0, 0.5]}]'


def _run(overrides: list[str], **changes: object) -> object:
    spec, _ = load_scenario("paper-case-study", overrides)
    parts = build(spec)
    kw = dict(parts["kwargs"])
    kw.update(changes)
    return simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)


def test_multirate_engine_matches_solve_ivp_through_a_mass_jump() -> None:
    """3 s from the start of the sampling mission with a 60 kg pickup at 1.5 s: the
    multirate RK4 (dt 0.005 s, 20 chain sub-steps) against DOP853 at rtol = atol = 1e-10 on
    the coupled system."""
    over = ["duration=3.0", PICKUP, "integrator.log_interval=0.01"]
    fast = _run(over, integrator=MultirateRK4(dt=0.005, substeps=20))
    ref = _run(over, integrator=ScipyReference(method="DOP853", rtol=1e-10, atol=1e-10))
    assert fast.status == ref.status == "completed"
    eta, eta_ref = fast.channels["eta_n"].data, ref.channels["eta_n"].data
    assert np.abs(eta[:, :3] - eta_ref[:, :3]).max() < 1e-6  # m
    assert np.abs(eta[:, 3:] - eta_ref[:, 3:]).max() < 1e-6  # rad
    # shaft rates (up to ~30 rad/s here): close everywhere except for the first
    # milliseconds after the jump, where the law swings the thrust within a few of the
    # 5 ms outer steps (measured 0.71 rad/s at 1.51 s; 0.10 rad/s with dt = 0.0025 s), and
    # the start, where the chain inputs have no history to extrapolate (0.10 rad/s)
    dn = np.abs(fast.channels["n_thr"].data - ref.channels["n_thr"].data)
    t = fast.time
    assert dn.max() < 1.0
    away = (t < 1.4) | (t > 1.6)
    assert dn[away & (t > 0.2)].max() < 0.01


@pytest.fixture(scope="module")
def three_modes() -> dict[str, object]:
    over = ["duration=30.0", "integrator.log_interval=0.01"]
    return {
        "observer": _run(over),
        "no observer": _run([*over, "actuators.full.observer.enabled=false"]),
        "static": _run([*over, "actuators.mode=static"]),
    }


def test_observer_makes_the_shaft_follow_g3_n_ideal(three_modes: dict[str, object]) -> None:
    err = {}
    for k in ("observer", "no observer"):
        ch = three_modes[k].channels  # type: ignore[attr-defined]
        err[k] = np.abs(ch["n_thr"].data - ch["n_ideal_g3"].data).max()
    # measured: 0.0018 and 0.72 rad/s over the first 30 s (descent, hold)
    assert err["observer"] < 0.01
    assert err["no observer"] > 50.0 * err["observer"]


def test_tracking_with_full_dynamics_is_as_good_as_static(three_modes: dict[str, object]) -> None:
    def rms(r: object) -> float:
        e = r.channels["eta_err"].data[:, :3]  # type: ignore[attr-defined]
        return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))

    r_obs, r_none, r_static = (rms(three_modes[k]) for k in ("observer", "no observer", "static"))
    assert r_obs <= r_none * (1.0 + 1e-6)
    assert r_obs == pytest.approx(r_static, rel=1e-3)
    # Delta f is the thrust the vehicle did not get; with the observer it is smaller
    df = {
        k: np.abs(three_modes[k].channels["delta_f_pct"].data).max()  # type: ignore[attr-defined]
        for k in ("observer", "no observer")
    }
    assert df["observer"] < df["no observer"]
    assert df["observer"] < 0.5  # the paper's claim, percent of saturation


def test_saturating_thrusters_do_not_diverge_and_record_their_saturation() -> None:
    """A thruster with 560 V instead of 600 V starting 1.5 m off the path: the voltage
    saturates, the anti-windup keeps the PID integral bounded, the run completes, recovers,
    and reports how long each thruster saturated."""
    spec, _ = load_scenario(
        "paper-case-study",
        [
            "duration=20.0",
            "integrator.log_interval=0.01",
            "initial.offset_eta=[1.5, 0.0, 0.0, 0.0, 0.0, 0.0]",
        ],
    )
    parts = build(spec)
    model = load_thruster_model("rexrov-2kn")
    weak = model.model_copy(
        update={"motor": model.motor.model_copy(update={"voltage_limit": 560.0})}
    )
    act = ActuatorSetup.build(parts["vehicle"], full=weak, observer=ObserverSpec())
    kw = dict(parts["kwargs"])
    kw["actuators"] = act
    kw["integrator"] = MultirateRK4(dt=0.005, substeps=20)
    r = simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)
    assert r.status == "completed"
    ch = r.channels
    sat = ch["saturation_time"].data[-1]
    assert sat.max() > 0.0
    assert np.all(np.diff(ch["saturation_time"].data, axis=0) >= 0.0)
    assert np.abs(ch["u_a"].data).max() <= 560.0
    # recovered: back on the path within a centimetre at the end
    assert np.linalg.norm(ch["eta_err"].data[-1, :3]) < 0.01
