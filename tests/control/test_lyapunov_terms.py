"""The V' identity of the derivation note term by term under time variation, current, cable
force, frozen groups and leakage; and the rates U_k*' it needs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from auvtrack.control.speed_gradient import (
    SpeedGradient,
    ideal_matrices,
    ideal_matrix_rates,
    paper_gains,
)
from auvtrack.dynamics.environment import Current
from auvtrack.dynamics.variations import ParameterSchedule, Sloshing
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.guidance import load_mission
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4
from auvtrack.sim.monitors import VDOT_TERMS
from tests.control.test_speed_gradient import offset_start


def varying_vehicle():
    """RexROV with smooth variations only (no jumps inside (1, 60) s): sloshing, a periodic
    added mass and a periodic CoG shift."""
    return load_vehicle("rexrov").with_variations(
        Sloshing(start=1.0, stop=60.0, mass=150.0, position=[0.3, 0.0, 0.2], direction=[1, 0, 0],
                 amplitude=0.25, frequency_hz=0.4),
        ParameterSchedule(parameter="added_mass", kind="periodic",
                          delta=[80.0, 0.0, 120.0, 0.0, 30.0, 0.0], frequency_hz=0.2),
        ParameterSchedule(parameter="r_g", kind="periodic", delta=[0.01, 0.0, 0.005],
                          frequency_hz=0.1),
    )


def test_schedule_accel_is_the_derivative_of_the_rate() -> None:
    veh = varying_vehicle()
    h = 1e-4
    for t in (3.3, 7.9, 12.25):
        fd = (veh.schedule.rate(t + h) - veh.schedule.rate(t - h)) / (2 * h)
        acc = veh.schedule.accel(t)
        scale = np.abs(acc).max()
        assert scale > 0.0
        np.testing.assert_allclose(acc, fd, atol=1e-6 * scale)


def test_ideal_matrix_rates_are_the_derivative_of_the_ideal_matrices() -> None:
    """U_k*' (linear in p', with M''/2 for U_17*) against central differences of U_k*(t)."""
    veh = varying_vehicle()
    h = 1e-4
    for t in (4.1, 9.7):
        fd = (ideal_matrices(veh.structure(t + h)) - ideal_matrices(veh.structure(t - h))) / (2 * h)
        rate = ideal_matrix_rates(veh, t)
        for k in range(17):
            scale = max(np.abs(fd[k]).max(), 1e-12)
            np.testing.assert_allclose(rate[k], fd[k], atol=1e-6 * scale, err_msg=f"group {k + 1}")
        assert np.abs(rate[15]).max() > 1.0  # M' is there (sloshing, added mass)
        assert np.abs(rate[16]).max() > 1.0  # and M''


def make_general_run():
    """Adaptive law from U(0) = 0 with two frozen groups and leakage on two, through
    smooth parameter variation, a constant current and a constant cable force."""
    path = load_mission("excitation").reference
    gains = paper_gains()
    adapt = [True] * 17
    adapt[0] = adapt[6] = False  # C1 and D_l frozen (at 0)
    leak = [0.0] * 17
    leak[13] = leak[15] = 0.05  # B1 and M with sigma-modification
    gains = gains.model_copy(update={"adapt": adapt, "leakage": leak})
    r = simulate(
        varying_vehicle(),
        path,
        SpeedGradient(gains),
        duration=30.0,
        t0=5.0,
        integrator=RK4(dt=0.001),
        log_interval=0.002,
        current=Current(kind="constant", velocity=[0.15, -0.1, 0.02]),
        cable=(120.0, -40.0, 60.0, 10.0, -25.0, 15.0),
        initial_state=offset_start(path, [0.2, -0.1, 0.1, 0.02, 0.02, 0.05],
                                   [0.01, 0.0, -0.01, 0.0, 0.002, 0.0], t=5.0),
    )
    assert r.ok
    return r


@pytest.fixture(scope="module")
def general_run():
    return make_general_run()


def test_v_dot_identity_holds_term_by_term(general_run) -> None:
    """V(t) - V(t0) equals the integral of the sum of the V' terms (docs/controller.md), to
    a thousandth of the smallest term's integral: every term is exercised, so each sign and
    factor is pinned (the time-variation term is by far the largest here: 2e7 J of
    oscillation against 1 J for the position term; measured miss 1e-5 J)."""
    r = general_run
    terms = r["vdot_terms"]
    assert terms.shape[1] == len(VDOT_TERMS)
    size = cumulative_simpson(np.abs(terms), x=r.time, axis=0, initial=0.0)[-1]
    named = dict(zip(VDOT_TERMS, size, strict=True))
    assert named["actuators"] == 0.0  # ideal actuators
    assert named["sampling"] == 0.0  # continuous time (tests/sim/test_sampled.py samples)
    exercised = [n for n in VDOT_TERMS if n not in ("actuators", "sampling")]
    smallest = min(named[n] for n in exercised)
    assert smallest > 0.5  # J: none of the terms is negligible in this run
    v = r["V"]
    integral = cumulative_simpson(terms.sum(axis=1), x=r.time, initial=0.0)
    np.testing.assert_allclose(v - v[0], integral, rtol=0.0, atol=1e-3 * smallest)


def test_each_term_is_needed(general_run) -> None:
    """Dropping any single exercised term breaks the identity by far more than its error."""
    r = general_run
    terms = r["vdot_terms"]
    v = r["V"]
    total = terms.sum(axis=1)
    miss = np.abs(v - v[0] - cumulative_simpson(total, x=r.time, initial=0.0)).max()
    for j, name in enumerate(VDOT_TERMS):
        if name in ("actuators", "sampling"):
            continue
        without = total - terms[:, j]
        miss_j = np.abs(v - v[0] - cumulative_simpson(without, x=r.time, initial=0.0)).max()
        assert miss_j > 100.0 * miss, name
