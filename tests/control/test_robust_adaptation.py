"""Robust modifications of the speed-gradient adaptation (issue 19, item 3): e-modification,
the smoothed dead zone and the smooth projection (docs/controller.md, "Robust adaptation").

References: the modified U' against a numpy implementation of the formulas written here (the
regressors too), at random states; the dead zone's exact freeze and exact paper update; the
projection's bound over a run in which the unprojected law leaves the ball; the projection's
V' contribution against its closed form and its sign; the defaults bit for bit; bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvtrack.control.speed_gradient import (
    N_U,
    PROJECTION_CHI_MAX,
    PROJECTION_INNER,
    SpeedGradient,
    SpeedGradientGains,
    errors_at,
    paper_gains,
    robust_context,
    speed_gradient_robust,
)
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.errors import ConfigError
from auvtrack.guidance import load_mission
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4
from tests.control.test_speed_gradient import offset_start

RNG_SEED = 19


@pytest.fixture(scope="module")
def path():
    """The sampling mission's reference, without its events (constant parameters)."""
    return load_mission("sampling").reference


def mixed_gamma(rng: np.random.Generator) -> list:
    """Gamma_1..Gamma_17: scalars, diagonals and full symmetric positive definite matrices
    (the law's diagonal fast path and its full product are both exercised)."""
    out: list = []
    for k in range(N_U):
        if k % 3 == 0:
            out.append(float(rng.uniform(0.5, 5.0)))
        elif k % 3 == 1:
            out.append(rng.uniform(0.5, 5.0, size=6).tolist())
        else:
            a = rng.normal(size=(6, 6))
            g = a @ a.T + 6.0 * np.eye(6)
            out.append(((g + g.T) / 2.0).tolist())
    return out


def numpy_regressors(nu: np.ndarray, jm: np.ndarray, d: np.ndarray, ve: np.ndarray) -> np.ndarray:
    """phi_1..phi_17 of eq. (11) (docs/controller.md), written out again."""
    k = jm[2, :3]  # R_nb^T e_z: the third row of R_nb
    phi = np.empty((N_U, 6))
    for i in range(6):
        phi[i] = nu[i] * nu
        phi[7 + i] = abs(nu[i]) * nu
    phi[6] = nu
    phi[13] = np.r_[k, 0.0, 0.0, 0.0]
    phi[14] = np.r_[0.0, 0.0, 0.0, k]
    phi[15] = d
    phi[16] = -ve
    return phi


def numpy_dead_zone(x: float, d0: float) -> float:
    if d0 == 0.0:
        return 1.0
    r = min(max((x - d0) / d0, 0.0), 1.0)
    return r * r * (3.0 - 2.0 * r)


def numpy_rate(
    eta, nu, ref, u, gains: SpeedGradientGains, centre: np.ndarray, project: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """U' (17, 6, 6) of docs/controller.md, "Robust adaptation", in numpy, and the factor
    chi <W, Y> / <W, Gamma W> of each group's projection (0: none)."""
    kp, _, gam, adapt, sigma = gains.arrays()
    nu_e, dz, radius = gains.robust_arrays()
    err = errors_at(eta, nu, ref, kp)
    ve = err["v_err"]
    phi = numpy_regressors(nu, err["J"], err["d"], ve)
    n = float(np.linalg.norm(ve))
    s = numpy_dead_zone(n, float(dz[0]))
    out = np.zeros((N_U, 6, 6))
    factor = np.zeros(N_U)
    uu = u.reshape(N_U, 6, 6)
    cc = centre.reshape(N_U, 6, 6)
    for g in range(N_U):
        if not adapt[g]:
            continue
        y = -s * gam[g] @ (np.outer(ve, phi[g]) + (sigma[g] + nu_e[g] * n) * uu[g])
        w = uu[g] - cc[g]
        r2, wy, m = float(np.sum(w * w)), float(np.sum(w * y)), radius[g]
        r02 = (PROJECTION_INNER * m) ** 2
        if project and math.isfinite(m) and r2 > r02 and wy > 0.0:
            chi = min((r2 - r02) / (m * m - r02), PROJECTION_CHI_MAX)  # not clipped at 1
            factor[g] = chi * wy / float(np.sum(w * (gam[g] @ w)))
            y = y - factor[g] * (gam[g] @ w)
        out[g] = y
    return out, factor


def kernel_rate(eta, nu, ref, u, gains: SpeedGradientGains, centre: np.ndarray) -> np.ndarray:
    kp, kv, gam, adapt, sigma = gains.arrays()
    nu_e, radius, robust, c = robust_context(gains, centre.reshape(N_U, 6, 6))
    tau, u_dot = np.empty(6), np.empty(N_U * 36)
    speed_gradient_robust(
        eta, nu, ref, u, kp, kv, gam, adapt, sigma, nu_e, radius, robust, c, np.zeros(6),
        tau, u_dot,
    )  # fmt: skip
    return u_dot.reshape(N_U, 6, 6)


def random_state(path, rng, v_err_norm: float | None = None):
    """(eta, nu, ref) near the path at a random time; with ``v_err_norm`` the velocity error
    v~ has that norm (nu = v_virt + v~, v_virt does not depend on nu)."""
    ref = path.derivatives(float(rng.uniform(path.t_start, path.t_end)))
    eta = ref[0] + rng.normal(scale=[0.2, 0.2, 0.1, 0.03, 0.03, 0.1])
    ve = rng.normal(scale=[0.1, 0.1, 0.1, 0.03, 0.03, 0.03])
    if v_err_norm is not None:
        ve *= v_err_norm / np.linalg.norm(ve)
    v_virt = errors_at(eta, np.zeros(6), ref, paper_gains().arrays()[0])["v_virt"]
    return eta, v_virt + ve, ref


def near_ball(rng, centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """U with each ||U_k - U_k(0)||_F uniform in [0.9 M_k, 1.05 M_k] (inside the layer, at
    and beyond the sphere), random directions."""
    w = rng.normal(size=(N_U, 36))
    w *= (rng.uniform(0.9, 1.05, size=N_U) * radius / np.linalg.norm(w, axis=1))[:, None]
    return centre + w.ravel()


def robust_gains(rng, **update) -> SpeedGradientGains:
    g = SpeedGradientGains(
        K_p=[1.0, 1.0, 1.0, 3.0, 3.0, 1.0],
        K_v=[5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4],
        gamma=mixed_gamma(rng),
        leakage=rng.uniform(0.0, 0.02, size=N_U).tolist(),
        e_modification=rng.uniform(0.0, 0.1, size=N_U).tolist(),
        projection_radius=rng.uniform(0.05, 2.0, size=N_U).tolist(),
    )
    return g.model_copy(update=update)


@pytest.mark.parametrize("dead_zone", [0.0, 0.05])
def test_modified_rate_equals_the_numpy_formula(path, dead_zone: float) -> None:
    """e-modification, leakage, dead zone (off and on, v~ across its ramp) and projection
    (inside the layer, in it and beyond the sphere) together, Gamma_k scalar, diagonal and
    full: the law's U' equals the formula written in numpy to 1e-12 of its size."""
    rng = np.random.default_rng(RNG_SEED)
    gains = robust_gains(rng, dead_zone=dead_zone)
    radius = np.asarray(gains.projection_radius)
    projected = 0
    for _ in range(40):
        centre = rng.normal(scale=5.0, size=N_U * 36)
        eta, nu, ref = random_state(path, rng, float(rng.uniform(0.02, 0.15)))
        u = near_ball(rng, centre, radius)
        want, factor = numpy_rate(eta, nu, ref, u, gains, centre)
        have = kernel_rate(eta, nu, ref, u, gains, centre)
        for g in range(N_U):
            scale = np.abs(want[g]).max() + 1e-300
            np.testing.assert_allclose(have[g] / scale, want[g] / scale, rtol=0, atol=1e-12)
        projected += int(np.count_nonzero(factor))
    assert projected > 100  # the projection acted in many groups (40 x 17 tried)


def test_e_modification_is_leakage_scaled_by_the_error_norm(path) -> None:
    """nu_k ||v~|| U_k enters where sigma_k U_k does: the law with nu_k and no leakage equals
    the law with leakage sigma_k = nu_k ||v~|| (and no e-modification) at that state."""
    rng = np.random.default_rng(RNG_SEED + 1)
    nu_e = rng.uniform(0.1, 3.0, size=N_U)
    base = paper_gains()
    centre = np.zeros(N_U * 36)
    for _ in range(5):
        eta, nu, ref = random_state(path, rng)
        n = float(np.linalg.norm(errors_at(eta, nu, ref, base.arrays()[0])["v_err"]))
        u = rng.normal(scale=20.0, size=N_U * 36)
        with_emod = base.model_copy(update={"e_modification": nu_e.tolist()})
        with_leak = base.model_copy(update={"leakage": (nu_e * n).tolist()})
        emod = kernel_rate(eta, nu, ref, u, with_emod, centre)
        leak = kernel_rate(eta, nu, ref, u, with_leak, centre)
        np.testing.assert_allclose(emod, leak, rtol=1e-14, atol=0)
        paper = kernel_rate(eta, nu, ref, u, base, centre)
        assert np.abs(emod - paper).max() > 1e-3 * np.abs(paper).max()  # it acts


def test_dead_zone_freezes_inside_and_is_the_paper_law_outside(path) -> None:
    """||v~|| <= d0: U' = 0 exactly (leakage and e-modification stop too); ||v~|| >= 2 d0:
    U' is the unmodified law's bit for bit; between, s U' with s the C1 ramp (0 and 1 at the
    ends, zero slope there)."""
    rng = np.random.default_rng(RNG_SEED + 2)
    d0 = 0.04
    base = paper_gains().model_copy(
        update={"leakage": [0.1] * N_U, "e_modification": [0.5] * N_U}
    )
    zoned = base.model_copy(update={"dead_zone": d0})
    centre = np.zeros(N_U * 36)
    for norm, expect in ((0.5 * d0, 0.0), (0.999 * d0, 0.0), (2.0 * d0, 1.0), (5.0 * d0, 1.0),
                         (1.3 * d0, 0.3 * 0.3 * (3 - 0.6))):
        eta, nu, ref = random_state(path, rng, norm)
        u = rng.normal(scale=20.0, size=N_U * 36)
        have = kernel_rate(eta, nu, ref, u, zoned, centre)
        free = kernel_rate(eta, nu, ref, u, base, centre)
        assert np.abs(free).max() > 0.0
        if expect == 0.0:
            assert np.all(have == 0.0), norm
        elif expect == 1.0:
            assert np.array_equal(have, free), norm
        else:
            np.testing.assert_allclose(have, expect * free, rtol=1e-9, atol=0)
    h = 1e-7  # the ramp's slope vanishes at both ends (C1)
    assert numpy_dead_zone(d0 * (1 + h), d0) < 1e-12
    assert 1.0 - numpy_dead_zone(d0 * (2 - h), d0) < 1e-12


def test_projection_lowers_v_dot_by_its_closed_form(path) -> None:
    """The projection changes the adaptation's part of V', tr((U_k - U_k*)^T Gamma_k^-1 U_k'),
    by exactly -chi <W, Y> <U_k - U_k*, W> / <W, Gamma_k W> (W = U_k - U_k(0)), which is <= 0
    when U_k* lies in the inner ball ||U_k* - U_k(0)|| <= PROJECTION_INNER M_k."""
    rng = np.random.default_rng(RNG_SEED + 3)
    gains = robust_gains(rng, e_modification=[0.0] * N_U, leakage=[0.0] * N_U)
    free = gains.model_copy(update={"projection_radius": None})
    radius = np.asarray(gains.projection_radius)
    gam_inv = np.linalg.inv(gains.arrays()[2])
    acted = 0
    for _ in range(30):
        centre = rng.normal(scale=5.0, size=N_U * 36).reshape(N_U, 6, 6)
        # U_k* inside the inner ball, anywhere in it
        d = rng.normal(size=(N_U, 6, 6))
        d *= (rng.uniform(0.0, PROJECTION_INNER, size=N_U) * radius
              / np.linalg.norm(d.reshape(N_U, -1), axis=1))[:, None, None]
        u_star = centre + d
        eta, nu, ref = random_state(path, rng)
        u = near_ball(rng, centre.ravel(), radius)
        proj = kernel_rate(eta, nu, ref, u, gains, centre.ravel())
        unproj = kernel_rate(eta, nu, ref, u, free, centre.ravel())
        _, factor = numpy_rate(eta, nu, ref, u, gains, centre.ravel())
        du = u.reshape(N_U, 6, 6) - u_star
        w = u.reshape(N_U, 6, 6) - centre
        for g in range(N_U):
            c_proj = float(np.sum(du[g] * (gam_inv[g] @ proj[g])))
            c_free = float(np.sum(du[g] * (gam_inv[g] @ unproj[g])))
            closed = -factor[g] * float(np.sum(du[g] * w[g]))
            scale = abs(c_free) + abs(closed) + 1e-300
            assert abs((c_proj - c_free) - closed) <= 1e-9 * scale
            assert c_proj <= c_free + 1e-12 * scale
            acted += int(factor[g] > 0.0)
    assert acted > 50


def test_projection_can_raise_v_dot_when_the_ideal_matrices_are_outside(path) -> None:
    """The premise matters: with U_k* outside the ball the projection raises the
    adaptation's part of V' at some states (the check above can fail)."""
    rng = np.random.default_rng(RNG_SEED + 4)
    gains = robust_gains(rng, e_modification=[0.0] * N_U, leakage=[0.0] * N_U)
    free = gains.model_copy(update={"projection_radius": None})
    radius = np.asarray(gains.projection_radius)
    gam_inv = np.linalg.inv(gains.arrays()[2])
    raised = 0
    for _ in range(20):
        centre = np.zeros((N_U, 6, 6))
        d = rng.normal(size=(N_U, 6, 6))
        u_star = d * (3.0 * radius / np.linalg.norm(d.reshape(N_U, -1), axis=1))[:, None, None]
        eta, nu, ref = random_state(path, rng)
        u = near_ball(rng, centre.ravel(), radius)
        proj = kernel_rate(eta, nu, ref, u, gains, centre.ravel())
        unproj = kernel_rate(eta, nu, ref, u, free, centre.ravel())
        du = u.reshape(N_U, 6, 6) - u_star
        for g in range(N_U):
            c_proj = float(np.sum(du[g] * (gam_inv[g] @ proj[g])))
            c_free = float(np.sum(du[g] * (gam_inv[g] @ unproj[g])))
            raised += int(c_proj > c_free + 1e-9 * (abs(c_free) + 1.0))
    assert raised > 0


# --- closed loop -------------------------------------------------------------------------

OFFSET_ETA = [0.3, -0.2, 0.2, 0.03, 0.03, 0.08]
OFFSET_NU = [0.05, 0.0, -0.03, 0.0, 0.01, 0.0]


def aggressive() -> SpeedGradientGains:
    """The paper's gains with every Gamma_k 1000 times larger: the U_k race far from U(0)."""
    g = paper_gains()
    return g.model_copy(update={"gamma": [1000.0 * float(x) for x in g.gamma]})  # type: ignore[arg-type]


def run(path, law, duration: float = 3.0):
    r = simulate(load_vehicle("rexrov"), path, law, duration=duration, integrator=RK4(dt=0.005),
                 log_interval=0.01, initial_state=offset_start(path, OFFSET_ETA, OFFSET_NU))
    assert r.ok, r.status
    return r


@pytest.fixture(scope="module")
def free_run(path):
    return run(path, SpeedGradient(aggressive()))


def test_drift_monitor_is_the_norm_of_u(free_run) -> None:
    """u_norm is ||U_k||_F of the U channel, per group, at the instants U is kept."""
    u = free_run["U"]
    at = np.isin(free_run.time, free_run.time_of("U"))
    assert np.count_nonzero(at) == u.shape[0] > 10
    np.testing.assert_allclose(free_run["u_norm"][at],
                               np.linalg.norm(u.reshape(u.shape[0], N_U, -1), axis=2),
                               rtol=1e-13, atol=0)


def test_projection_keeps_u_in_its_ball_where_the_free_law_leaves_it(path, free_run) -> None:
    """M_k = half the largest ||U_k|| of the unprojected run (U(0) = 0): the projected run
    keeps every ||U_k|| <= M_k (the ball is invariant: the smooth projection makes U' tangent
    at the sphere; RK4's error only beyond), while the free run reaches 2 M_k."""
    m = 0.5 * free_run["u_norm"].max(axis=0)
    assert np.all(m > 0.0)
    r = run(path, SpeedGradient(aggressive().model_copy(update={"projection_radius": m.tolist()})))
    assert np.all(free_run["u_norm"].max(axis=0) > 1.9 * m)
    assert np.all(r["u_norm"] <= m * (1.0 + 1e-6))
    assert np.all(r["u_norm"].max(axis=0) > PROJECTION_INNER * m)  # the projection acted


def test_projection_is_centred_at_the_initial_matrices(path) -> None:
    """With U(0) != 0 the ball is ||U_k - U_k(0)||_F <= M_k (M_k half the free run's
    largest distance from U(0), as above)."""
    rng = np.random.default_rng(RNG_SEED + 5)
    u0 = rng.normal(scale=30.0, size=(N_U, 6, 6))

    def dist(r) -> np.ndarray:
        return np.linalg.norm((r["U"] - u0[None]).reshape(r["U"].shape[0], N_U, -1), axis=2)

    free = run(path, SpeedGradient(aggressive(), u0=u0), duration=2.0)
    m = 0.5 * dist(free).max(axis=0)
    r = run(path, SpeedGradient(aggressive().model_copy(update={"projection_radius": m.tolist()}),
                                u0=u0), duration=2.0)
    assert np.all(dist(r) <= m * (1.0 + 1e-6))
    assert np.all(dist(r).max(axis=0) > PROJECTION_INNER * m)
    # centred at 0 instead, these U_k would be outside: the centre is U(0)
    assert np.any(np.linalg.norm(r["U"].reshape(r["U"].shape[0], N_U, -1), axis=2) > 1.5 * m)


def test_v_identity_holds_with_the_modifications(path) -> None:
    """V(t) - V(0) equals the integral of the V' terms with e-modification, dead zone and
    projection on (their part is the 'leakage' term's general form)."""
    from scipy.integrate import cumulative_simpson

    g = aggressive()
    m = np.full(N_U, 50.0)
    gains = g.model_copy(update={"projection_radius": m.tolist(), "dead_zone": 0.005,
                                 "e_modification": [0.05] * N_U})
    r = simulate(load_vehicle("rexrov"), path, SpeedGradient(gains), duration=2.0,
                 integrator=RK4(dt=0.001), log_interval=0.002,
                 initial_state=offset_start(path, OFFSET_ETA, OFFSET_NU))
    assert r.ok
    terms, v = r["vdot_terms"], r["V"]
    integral = cumulative_simpson(terms.sum(axis=1), x=r.time, initial=0.0)
    leak = cumulative_simpson(np.abs(terms[:, 6]), x=r.time, initial=0.0)[-1]
    assert leak > 1.0  # J: the modifications' term is exercised
    miss = np.abs(v - v[0] - integral).max()
    assert miss < 1e-3 * leak
    without = np.abs(v - v[0] - integral + cumulative_simpson(terms[:, 6], x=r.time,
                                                              initial=0.0)).max()
    assert without > 100.0 * miss


def test_dead_zone_freezes_u_over_a_run(path) -> None:
    """A dead zone wider than any ||v~|| of the run: U stays U(0) bit for bit; the same run
    without it adapts."""
    g = aggressive()
    r = run(path, SpeedGradient(g.model_copy(update={"dead_zone": 100.0})), duration=1.0)
    assert np.linalg.norm(r["nu_err"], axis=1).max() < 100.0
    assert np.array_equal(r["U"], np.zeros_like(r["U"]))
    free = run(path, SpeedGradient(g), duration=1.0)
    assert np.abs(free["U"][-1]).max() > 0.0


def test_the_sampled_law_uses_the_modified_rate(path) -> None:
    """Run digitally (50 Hz, U_{k+1} = P(U_k + T U'_k)): the dead zone freezes U exactly, and
    the projection holds U within its ball (to rounding), where the unprojected sampled law
    leaves it. (Projecting the rate alone is not enough over a step: without P this run
    left the balls by up to 30 %.)"""
    from auvtrack.control.base import Sampled

    g = aggressive()
    frozen = run(path, Sampled(SpeedGradient(g.model_copy(update={"dead_zone": 100.0})),
                               rate_hz=50.0), duration=1.0)
    assert np.array_equal(frozen["U"], np.zeros_like(frozen["U"]))
    free = run(path, Sampled(SpeedGradient(g), rate_hz=50.0))
    m = 0.5 * free["u_norm"].max(axis=0)
    proj = run(path, Sampled(SpeedGradient(g.model_copy(update={"projection_radius": m.tolist()})),
                             rate_hz=50.0))
    assert np.all(free["u_norm"].max(axis=0) > 1.9 * m)
    assert np.all(proj["u_norm"] <= m * (1.0 + 1e-12))
    assert np.all(proj["u_norm"].max(axis=0) > 0.999 * m)  # on the sphere


def test_the_discrete_projection_is_the_nearest_point_of_the_ball() -> None:
    """P(U) = U inside; outside, U(0) + M W / ||W||, on the sphere and no farther from any
    U* of the ball than U was (non-expansive), against numpy."""
    from auvtrack.control.speed_gradient import project_matrices

    rng = np.random.default_rng(RNG_SEED + 6)
    centre = rng.normal(size=N_U * 36)
    radius = rng.uniform(1.0, 3.0, size=N_U)
    radius[4] = np.inf  # no ball for U_5
    u = centre + rng.normal(scale=2.0, size=N_U * 36)
    p = u.copy()
    project_matrices(p, radius, centre)
    w = (u - centre).reshape(N_U, 36)
    r = np.linalg.norm(w, axis=1)
    scale = np.where(r > radius, radius / r, 1.0)
    want = centre.reshape(N_U, 36) + scale[:, None] * w
    np.testing.assert_allclose(p.reshape(N_U, 36), want, rtol=1e-15, atol=1e-15)
    assert 0 < np.count_nonzero(r > radius) < N_U
    inside = np.linalg.norm(p.reshape(N_U, 36) - centre.reshape(N_U, 36), axis=1)
    assert np.all(inside <= np.minimum(radius, r) * (1 + 1e-15))
    for _ in range(20):
        d = rng.normal(size=(N_U, 36))
        star = centre.reshape(N_U, 36) + d * (
            np.minimum(radius, 10.0) * rng.uniform(0, 1, N_U) / np.linalg.norm(d, axis=1)
        )[:, None]
        assert np.all(np.linalg.norm(p.reshape(N_U, 36) - star, axis=1)
                      <= np.linalg.norm(u.reshape(N_U, 36) - star, axis=1) + 1e-12)


# --- defaults, scenario keys, bad input ----------------------------------------------------


def test_defaults_are_bit_identical_through_the_scenario() -> None:
    """The case study (2 s, static thrusters) with the new keys at their off values equals
    the run without them in every channel, bit for bit."""
    from auvtrack.experiments.scenario import load_scenario, run_scenario

    base = ["duration=2.0", "actuators.mode=static"]
    spec0, _ = load_scenario("paper-case-study", base)
    spec1, _ = load_scenario(
        "paper-case-study",
        [*base, "controller.e_modification=0.0", "controller.dead_zone=0.0"],
    )
    a, b = run_scenario(spec0), run_scenario(spec1)
    assert a.ok and set(a.channels) == set(b.channels)
    for ch in a.channels:
        assert np.array_equal(a[ch], b[ch], equal_nan=True), ch
    # and the comparison can fail: a dead zone on changes the run
    spec2, _ = load_scenario("paper-case-study", [*base, "controller.dead_zone=0.01"])
    c = run_scenario(spec2)
    assert not np.array_equal(a["U"], c["U"])


def test_scenario_keys_reach_the_law() -> None:
    from auvtrack.experiments.scenario import build, load_scenario

    spec, _ = load_scenario("paper-case-study", [
        "controller.e_modification=0.3", "controller.dead_zone=0.02",
        "controller.projection_radius=[" + ", ".join(["5e3"] * 17) + "]",
    ])
    g = build(spec)["controller"].gains
    assert g.e_modification == [0.3] * 17 and g.dead_zone == 0.02
    assert g.projection_radius == [5e3] * 17
    assert g.K_v == paper_gains().K_v  # the preset's other gains kept


@pytest.mark.parametrize(
    ("override", "key", "words"),
    [
        ("controller.dead_zone=-0.1", "dead_zone", "greater than or equal to 0"),
        ("controller.projection_radius=0.0", "projection_radius", "> 0"),
        ("controller.projection_radius=-3.0", "projection_radius", "> 0"),
        ("controller.e_modification=-1.0", "e_modification", ">= 0"),
        ("controller.e_modification=[1.0, 2.0]", "e_modification", "17 numbers"),
        ("controller.dead_band=0.1", "dead_band", "unknown key"),
    ],
)
def test_bad_scenario_keys_are_named(override: str, key: str, words: str) -> None:
    from auvtrack.experiments.scenario import load_scenario

    with pytest.raises(ConfigError, match=key) as info:
        load_scenario("paper-case-study", [override])
    assert words in str(info.value)
    assert "paper-case-study" in str(info.value)  # the file


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("dead_zone", -1e-3, "dead_zone d0 must be a finite number >= 0"),
        ("dead_zone", math.inf, "dead_zone d0 must be a finite number >= 0"),
        ("projection_radius", [1.0] * 16 + [0.0], "projection_radius M_k must be a finite"),
        ("projection_radius", [1.0] * 16, "at least 17"),
        ("e_modification", [0.0] * 16 + [math.nan], "e_modification nu_k must be a finite"),
    ],
)
def test_bad_gains_fields_are_refused(field: str, value, words: str) -> None:
    data = paper_gains().model_dump()
    data[field] = value
    with pytest.raises(ValueError, match=words):
        SpeedGradientGains.model_validate(data)


def test_gains_file_with_an_unknown_robust_key_names_file_and_key(tmp_path) -> None:
    from auvtrack.control.presets import load_preset

    text = (
        'name = "x"\nK_p = 1.0\nK_v = 1.0\ngamma = [' + ", ".join(["1.0"] * 17) + "]\n"
        "dead_zone = 0.01\nprojection_radius = [" + ", ".join(["10.0"] * 17) + "]\n"
    )
    good = tmp_path / "good.toml"
    good.write_text(text)
    g = load_preset(good).gains
    assert g.dead_zone == 0.01 and g.projection_radius == [10.0] * 17
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "projection_centre = 0.0\n")
    with pytest.raises(ConfigError, match="projection_centre") as info:
        load_preset(bad)
    assert "bad.toml" in str(info.value)
