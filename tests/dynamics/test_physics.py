"""Physical behaviour of the simulated plant against closed forms: energy conservation,
dissipation, the restoring roll mode, and the mass-jump convention of paper eq. (1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvtrack.dynamics.environment import Wrench
from auvtrack.dynamics.variations import SamplePickup, WrenchChange
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.sim.engine import InitialState, simulate
from auvtrack.sim.integrators import RK4
from tests.support import coriolis_force_kirchhoff, restoring_fossen, simple_vehicle

ZERO_DAMPING = {"linear": [0.0] * 6, "quadratic": [0.0] * 6}


def kinetic_energy(m: np.ndarray, nu: np.ndarray) -> np.ndarray:
    return 0.5 * np.einsum("ti,ij,tj->t", nu, m, nu)


def test_kinetic_energy_is_conserved_without_damping_and_restoring() -> None:
    """D = 0, g = 0 (W = B, r_b = r_g) and no input: the Coriolis force does no work, so
    1/2 v^T M v is constant (to the RK4 error, which shrinks as dt^4)."""
    veh = simple_vehicle(
        damping=ZERO_DAMPING,
        hydrostatics={"buoyancy": 981.0, "gravity": 9.81, "r_b": [0.0, 0.0, 0.0]},
        added_mass={"matrix": [[20, 0, 0, 0, 1, 0], [0, 30, 0, -1, 0, 0], [0, 0, 40, 0, 0, 0],
                               [0, -1, 0, 2, 0, 0], [1, 0, 0, 0, 3, 0], [0, 0, 0, 0, 0, 2.5]]},
    )
    m = veh.structure(0.0).M
    init = InitialState(nu=(0.5, -0.3, 0.2, 0.4, -0.6, 0.8))
    errs = []
    for dt in (0.02, 0.01):
        r = simulate(veh, duration=60.0, initial_state=init, integrator=RK4(dt=dt))
        e = kinetic_energy(m, r["nu_b"])
        errs.append(np.abs(e - e[0]).max() / e[0])
    assert errs[1] < 1e-7
    assert errs[0] / errs[1] > 10.0  # fourth order: ideally 16


def test_damping_never_increases_energy() -> None:
    veh = simple_vehicle(hydrostatics={"buoyancy": 981.0, "gravity": 9.81,
                                       "r_b": [0.0, 0.0, 0.0]})
    m = veh.structure(0.0).M
    r = simulate(veh, duration=30.0, initial_state=InitialState(nu=(1.0, 0.5, -0.5, 1, 1, 1)))
    e = kinetic_energy(m, r["nu_b"])
    assert np.all(np.diff(e) <= 1e-12 * e[0])
    assert e[-1] < 0.05 * e[0]


def test_neutral_vehicle_rights_itself_with_the_closed_form_roll_frequency() -> None:
    """B = W, CoB a distance BG above the CoG: small roll oscillates at
    omega = sqrt(W BG / (I_x + A_44)) (linearised restoring moment -W BG phi) and decays."""
    bg = 0.05
    light = {"linear": [20.0, 25.0, 30.0, 0.5, 5.0, 3.0], "quadratic": [0.0] * 6}
    veh = simple_vehicle(
        hydrostatics={"buoyancy": 981.0, "gravity": 9.81, "r_b": [0.0, 0.0, -bg]}, damping=light
    )
    phi0 = math.radians(2.0)
    r = simulate(veh, duration=120.0, initial_state=InitialState(eta=(0, 0, 0, phi0, 0, 0)),
                 log_interval=0.01)
    phi = r["eta_n"][:, 3]
    t = r.time
    # linear reference: I phi'' + d phi' + W BG phi = 0
    inertia = 10.0 + 2.0
    k = 981.0 * bg
    d = 0.5
    wn = math.sqrt(k / inertia)
    zeta = d / (2 * math.sqrt(k * inertia))
    wd = wn * math.sqrt(1 - zeta**2)
    ref = phi0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                           * np.sin(wd * t))
    assert np.abs(phi - ref).max() < 2e-3 * phi0
    assert abs(phi[-1]) < 0.1 * phi0
    assert np.abs(r["eta_n"][:, 4]).max() < 1e-9


def test_mass_jump_keeps_state_continuous_and_changes_acceleration_as_predicted() -> None:
    """Paper eq. (1): M v' = F, so eta and v are continuous through a jump of M and
    the acceleration jumps from M_-^-1 F_- to M_+^-1 F_+ (F_+ with the new weight)."""
    veh0 = load_vehicle("rexrov")
    r_s = np.array([1.0, 0.2, 0.5])
    t_jump = 2.0037  # deliberately between two grid points
    veh = veh0.with_variations(SamplePickup(time=t_jump, mass=150.0, position=tuple(r_s)))
    thrust = (300.0, -100.0, 400.0, 50.0, -80.0, 60.0)
    init = InitialState(eta=(0, 0, 5, 0.05, -0.03, 0.2), nu=(0.3, 0.1, -0.1, 0.02, 0.01, 0.05))
    dt = 1e-4
    r = simulate(veh, duration=4.0, initial_state=init, thrust=thrust, integrator=RK4(dt=dt),
                 log_interval=dt)
    k = int(t_jump / dt)
    t = r.time
    assert t[k] < t_jump < t[k + 1]
    nu, eta = r["nu_b"], r["eta_n"]
    # continuity: the change over the step that contains the jump is of the order dt
    assert np.abs(nu[k + 1] - nu[k]).max() < 10 * dt
    assert np.abs(eta[k + 1] - eta[k]).max() < 10 * dt

    def predicted(structure, x_eta: np.ndarray, x_nu: np.ndarray) -> np.ndarray:
        s = structure
        g = -restoring_fossen(s.weight, s.buoyancy, s.r_g, s.r_b, x_eta[3], x_eta[4])
        f = -coriolis_force_kirchhoff(s.M, x_nu) - s.damping(x_nu) @ x_nu + g + np.array(thrust)
        return np.linalg.solve(s.M, f)

    # one-sided second-order differences of the logged velocity at the jump
    a_left = (3 * nu[k] - 4 * nu[k - 1] + nu[k - 2]) / (2 * dt)
    a_right = (-3 * nu[k + 2] + 4 * nu[k + 3] - nu[k + 4]) / (2 * dt)
    eta_j = eta[k] + (t_jump - t[k]) / dt * (eta[k + 1] - eta[k])
    nu_j = nu[k] + (t_jump - t[k]) / dt * (nu[k + 1] - nu[k])
    pred_left = predicted(veh.structure(t_jump, side=t_jump - 1e-3), eta_j, nu_j)
    pred_right = predicted(veh.structure(t_jump), eta_j, nu_j)
    jump = pred_right - pred_left
    assert np.abs(jump).max() > 1e-3  # the jump is visible
    np.testing.assert_allclose(a_left, pred_left, atol=2e-3 * np.abs(pred_left).max())
    np.testing.assert_allclose(a_right, pred_right, atol=2e-3 * np.abs(pred_right).max())
    np.testing.assert_allclose(a_right - a_left, jump, atol=0.02 * np.abs(jump).max())
    assert r["mass"][k] == pytest.approx(veh0.spec.rigid_body.mass)
    assert r["mass"][k + 1] == pytest.approx(veh0.spec.rigid_body.mass + 150.0)


def test_euler_and_quaternion_plants_agree() -> None:
    veh = load_vehicle("rexrov")
    thrust = Wrench(
        base=(200.0, 0.0, 100.0, 0.0, 0.0, 0.0),
        changes=(
            WrenchChange(kind="periodic", delta=(300, 200, 300, 400, 500, 300),
                         frequency_hz=0.05),
            WrenchChange(kind="periodic", delta=(0, 150, 0, 300, 200, 200), frequency_hz=0.13,
                         phase=1.0),
        ),
    )
    init = InitialState(eta=(1.0, -2.0, 10.0, 0.1, -0.2, 2.5), nu=(0.2, 0, 0, 0, 0.01, 0.02))
    re = simulate(veh, duration=60.0, initial_state=init, thrust=thrust)
    rq = simulate(veh, duration=60.0, initial_state=init, thrust=thrust, attitude="quaternion")
    assert re.ok and rq.ok
    assert np.abs(re["eta_n"][:, 4]).max() > 0.2  # a real 3-D manoeuvre
    np.testing.assert_allclose(rq["eta_n"][:, :3], re["eta_n"][:, :3], atol=1e-7)
    d_ang = (rq["eta_n"][:, 3:] - re["eta_n"][:, 3:] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d_ang).max() < 1e-8
    np.testing.assert_allclose(rq["nu_b"], re["nu_b"], atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(rq["q_nb"], axis=1), 1.0, atol=1e-9)
