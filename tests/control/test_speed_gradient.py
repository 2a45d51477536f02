"""The speed-gradient law (paper eqs. (9)-(12)) against the identities of the derivation
note: Q' with the ideal matrices, V' with adaptation, the gradient of Q' and d = v_virt'."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from auvtrack.control.speed_gradient import (
    SpeedGradient,
    SpeedGradientGains,
    errors_at,
    ideal_matrices,
    paper_gains,
    speed_gradient,
)
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.guidance import load_mission
from auvtrack.sim.engine import InitialState, simulate
from auvtrack.sim.integrators import RK4


@pytest.fixture(scope="module")
def path():
    """The sampling mission's reference, without its events (constant parameters)."""
    return load_mission("sampling").reference


def offset_start(reference, d_eta, d_nu, t: float | None = None) -> InitialState:
    """Start off the path by d_eta, with velocity v_virt + d_nu (so v~(0) = d_nu)."""
    t = reference.t_start if t is None else t
    ref = reference.derivatives(t)
    eta = ref[0] + np.asarray(d_eta, dtype=float)
    v_virt = errors_at(eta, np.zeros(6), ref, paper_gains().arrays()[0])["v_virt"]
    return InitialState(eta=tuple(eta), nu=tuple(v_virt + np.asarray(d_nu, dtype=float)))


def dissipation(result, gains: SpeedGradientGains) -> np.ndarray:
    kp, kv = gains.arrays()[:2]
    e, ve = result["eta_err"], result["nu_err"]
    return -np.einsum("ti,ij,tj->t", e, kp, e) - np.einsum("ti,ij,tj->t", ve, kv, ve)


def test_ideal_matrices_make_q_dot_the_dissipation(path) -> None:
    """With U_k = U_k* (constant parameters, no current or cable force):
    Q' = -eta~^T K_p eta~ - v~^T K_v v~ along the closed loop. This pins every sign of (11)."""
    veh = load_vehicle("rexrov")
    gains = paper_gains().model_copy(update={"adapt": [False] * 17})
    ctrl = SpeedGradient(gains, u0=ideal_matrices(veh.structure(0.0)))
    r = simulate(veh, path, ctrl, duration=20.0, integrator=RK4(dt=0.001), log_interval=0.002,
                 initial_state=offset_start(path, [0.3, -0.2, 0.1, 0.05, -0.03, 0.1],
                                            [0.002, 0.0, -0.001, 0.0, 0.0005, 0.0]))
    assert r.ok
    w = dissipation(r, gains)
    q = r["Q"]
    integral = cumulative_simpson(w, x=r.time, initial=0.0)
    assert q[0] > 0.05 and q[-1] < 0.5 * q[0]
    np.testing.assert_allclose(q - q[0], integral, atol=1e-6 * q[0])


def test_paper_signs_of_u14_u15_break_the_identity(path) -> None:
    """The paper's (19)-(20), U14* = +B1 and U15* = +B2, leave 2 v~^T g in Q'
    (derivation note): the identity fails by exactly that amount."""
    veh = load_vehicle("rexrov")
    s = veh.structure(0.0)
    u_paper = ideal_matrices(s)
    u_paper[13], u_paper[14] = s.B1, s.B2
    gains = paper_gains().model_copy(update={"adapt": [False] * 17})
    r = simulate(veh, path, SpeedGradient(gains, u0=u_paper), duration=4.0,
                 integrator=RK4(dt=0.0005), log_interval=0.0005,
                 initial_state=offset_start(path, [0.2, 0.1, 0.1, 0.05, 0.05, 0.05], [0] * 6))
    w = dissipation(r, gains)
    g = np.empty((r.time.shape[0], 6))
    for i, eta in enumerate(r["eta_n"]):
        k = np.empty(3)
        from auvtrack.dynamics.kinematics import rotation_nb

        rm = np.empty((3, 3))
        rotation_nb(eta[3], eta[4], eta[5], rm)
        k = rm[2, :]
        mdl.restoring(veh.parameters(0.0), k, g[i])
    extra = 2.0 * np.einsum("ti,ti->t", r["nu_err"], g)
    q = r["Q"]
    miss_with = np.abs(q - q[0] - cumulative_simpson(w + extra, x=r.time, initial=0.0)).max()
    miss_without = np.abs(q - q[0] - cumulative_simpson(w, x=r.time, initial=0.0)).max()
    assert miss_without > 0.5 * q[0]  # the paper's signs visibly break Q' = dissipation
    assert miss_with < 1e-3 * miss_without  # and the defect is exactly 2 v~^T g


def test_lyapunov_function_decreases_with_adaptation(path) -> None:
    """Constant parameters, U(0) = 0, the paper's gains: V' = -eta~^T K_p eta~ - v~^T K_v v~
    (the V' identity of the derivation note with U_k*' = 0, no current, no cable force),
    so V never increases."""
    veh = load_vehicle("rexrov")
    gains = paper_gains()
    r = simulate(veh, path, SpeedGradient(gains), duration=30.0, integrator=RK4(dt=0.001),
                 log_interval=0.002,
                 initial_state=offset_start(path, [0.2, -0.1, 0.1, 0.02, 0.02, 0.05], [0] * 6))
    assert r.ok
    v = r["V"]
    w = dissipation(r, gains)
    np.testing.assert_allclose(v - v[0], cumulative_simpson(w, x=r.time, initial=0.0),
                               atol=1e-9 * v[0])
    assert np.all(np.diff(v) <= 1e-9 * v[0])
    assert np.abs(r["U"][-1]).max() > 0.0  # the law adapted


def q_dot(veh, eta, nu, ref, u, gains) -> float:
    """Q' at a state for given U, from the plant's acceleration (independent of the law's
    gradient): Q' = eta~^T eta~' + v~^T M (v' - d) + 1/2 v~^T M' v~."""
    kp, kv, gam, adapt, sigma = gains.arrays()
    tau = np.empty(6)
    speed_gradient(eta, nu, ref, u, kp, kv, gam, adapt, sigma, np.zeros(6), tau,
                   np.empty(17 * 36))
    err = errors_at(eta, nu, ref, kp)
    s = veh.structure(0.0)
    from auvtrack.dynamics.kinematics import rotation_nb

    rm = np.empty((3, 3))
    rotation_nb(eta[3], eta[4], eta[5], rm)
    acc = np.empty(6)
    assert mdl.acceleration(veh.parameters(0.0), np.ascontiguousarray(rm[2, :]), nu, tau, acc)
    e_dot = err["J"] @ nu - ref[1]
    return float(err["e_eta"] @ e_dot + err["v_err"] @ s.M @ (acc - err["d"])
                 + 0.5 * err["v_err"] @ s.M_dot @ err["v_err"])


def test_adaptive_law_is_the_gradient_of_q_dot(path) -> None:
    """dQ'/dU_k = v~ phi_k^T, so U_k' = -Gamma_k dQ'/dU_k: compare the law's U' (with
    Gamma = I) against central finite differences of Q' in every entry of every U_k."""
    veh = load_vehicle("rexrov")
    rng = np.random.default_rng(1)
    ref = path.derivatives(100.0)
    eta = ref[0] + rng.normal(scale=[0.1, 0.1, 0.1, 0.03, 0.03, 0.05])
    nu = rng.normal(scale=[0.2, 0.1, 0.1, 0.05, 0.05, 0.05])
    u = rng.normal(scale=50.0, size=17 * 36)
    gains = SpeedGradientGains(K_p=[1, 1, 1, 3, 3, 1], K_v=100.0, gamma=[1.0] * 17)
    kp, kv, gam, adapt, sigma = gains.arrays()
    u_dot = np.empty(17 * 36)
    speed_gradient(eta, nu, ref, u, kp, kv, gam, adapt, sigma, np.zeros(6), np.empty(6), u_dot)
    h = 1e-3
    fd = np.empty(17 * 36)
    for idx in range(17 * 36):
        up, um = u.copy(), u.copy()
        up[idx] += h
        um[idx] -= h
        fd[idx] = (q_dot(veh, eta, nu, ref, up, gains) - q_dot(veh, eta, nu, ref, um, gains)) / (
            2 * h
        )
    np.testing.assert_allclose(-u_dot, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())


def test_d_is_the_derivative_of_the_virtual_velocity(path) -> None:
    veh = load_vehicle("rexrov")
    gains = paper_gains()
    dt = 0.001
    r = simulate(veh, path, SpeedGradient(gains), duration=6.0, integrator=RK4(dt=dt),
                 log_interval=dt, t0=120.0,
                 initial_state=offset_start(path, [0.1, 0.05, -0.05, 0.02, 0.03, 0.04],
                                            [0.001] * 6, t=120.0))
    kp = gains.arrays()[0]
    v_virt = r["nu_b"] - r["nu_err"]
    # fourth-order central difference
    fd = (-v_virt[4:] + 8 * v_virt[3:-1] - 8 * v_virt[1:-3] + v_virt[:-4]) / (12 * dt)
    d = np.array([
        errors_at(r["eta_n"][i], r["nu_b"][i], path.derivatives(float(r.time[i])), kp)["d"]
        for i in range(2, r.time.shape[0] - 2)
    ])
    assert np.abs(d).max() > 1e-3
    np.testing.assert_allclose(fd, d, atol=1e-5 * np.abs(d).max() + 1e-9)
