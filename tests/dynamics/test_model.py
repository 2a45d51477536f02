"""The vehicle model of paper eq. (1) against independent formulas and the identities of
the derivation note."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.vehicle import load_vehicle, shipped_vehicles
from tests.support import (
    coriolis_force_kirchhoff,
    mass_matrix_ref,
    restoring_fossen,
    rot_zyx,
)

VEHICLES = sorted(shipped_vehicles())
finite = st.floats(-3.0, 3.0, allow_nan=False)
vec6 = arrays(np.float64, 6, elements=finite)
angles = st.tuples(
    st.floats(-np.pi, np.pi), st.floats(-1.4, 1.4), st.floats(-np.pi, np.pi)
)


@pytest.fixture(scope="module", params=VEHICLES)
def vehicle(request: pytest.FixtureRequest):
    return load_vehicle(request.param)


def test_mass_matrix_symmetric_positive_definite_and_matches_fossen(vehicle) -> None:
    s = vehicle.structure(0.0)
    ref = mass_matrix_ref(vehicle.spec)
    np.testing.assert_allclose(s.M, ref, rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(s.M, s.M.T)
    assert np.linalg.eigvalsh(s.M).min() > 0.0


@settings(max_examples=60, deadline=None)
@given(v=vec6)
def test_coriolis_is_skew_and_decomposes(v: np.ndarray) -> None:
    for name in VEHICLES:
        veh = load_vehicle(name)
        s = veh.structure(0.0)
        c = s.coriolis(v)
        scale = 1.0 + np.abs(s.M).max() * (1.0 + np.abs(v).max()) ** 2
        # v^T C(v) v = 0 (C skew-symmetric)
        assert abs(v @ c @ v) <= 1e-12 * scale
        np.testing.assert_allclose(c, -c.T, atol=1e-12 * scale)
        # C(v) = sum_i v_i C_i and the kernel's C(v) v agree with Kirchhoff's equations
        p = veh.parameters(0.0)
        c_kernel = np.empty((6, 6))
        mdl.coriolis_matrix(p, v, c_kernel)
        np.testing.assert_allclose(c, c_kernel, atol=1e-12 * scale)
        cv = np.empty(6)
        mdl.coriolis_times(p, v, np.empty(6), cv)
        ref = coriolis_force_kirchhoff(mass_matrix_ref(veh.spec), v)
        np.testing.assert_allclose(cv, ref, atol=1e-10 * scale)
        np.testing.assert_allclose(c @ v, ref, atol=1e-10 * scale)


@settings(max_examples=60, deadline=None)
@given(v=vec6)
def test_damping_decomposition_and_dissipation(v: np.ndarray) -> None:
    for name in VEHICLES:
        veh = load_vehicle(name)
        s = veh.structure(0.0)
        d_l, d_q = veh.spec.damping.as_arrays()
        ref = d_l + sum(d_q[i] * abs(v[i]) for i in range(6))
        np.testing.assert_allclose(s.damping(v), ref, rtol=1e-14, atol=1e-12)
        dv = np.empty(6)
        mdl.damping_times(veh.parameters(0.0), v, dv)
        np.testing.assert_allclose(dv, ref @ v, rtol=1e-12, atol=1e-9)
        assert v @ dv >= 0.0


@settings(max_examples=60, deadline=None)
@given(a=angles)
def test_restoring_matches_fossen_and_splits_exactly(a: tuple[float, float, float]) -> None:
    phi, theta, psi = a
    for name in VEHICLES:
        veh = load_vehicle(name)
        s = veh.structure(0.0)
        k = rot_zyx(phi, theta, psi).T @ np.array([0.0, 0.0, 1.0])
        g = np.empty(6)
        mdl.restoring(veh.parameters(0.0), k, g)
        ref = -restoring_fossen(s.weight, s.buoyancy, s.r_g, s.r_b, phi, theta)
        np.testing.assert_allclose(g, ref, rtol=1e-12, atol=1e-9 * s.weight)
        g1 = np.concatenate([k, np.zeros(3)])
        g2 = np.concatenate([np.zeros(3), k])
        np.testing.assert_allclose(s.B1 @ g1 + s.B2 @ g2, g, rtol=1e-12, atol=1e-9 * s.weight)


def test_restoring_uses_published_hydrostatics(vehicle) -> None:
    s = vehicle.structure(0.0)
    hs = vehicle.spec.hydrostatics
    assert s.weight == pytest.approx(vehicle.spec.rigid_body.mass * hs.gravity, rel=1e-14)
    assert s.buoyancy == pytest.approx(
        hs.fluid_density * hs.gravity * hs.displaced_volume, rel=1e-14
    )
    np.testing.assert_allclose(s.r_b, hs.r_b, atol=1e-15)
    np.testing.assert_allclose(s.r_g, vehicle.spec.rigid_body.r_g, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(v=vec6, tau=arrays(np.float64, 6, elements=st.floats(-1e3, 1e3)), a=angles)
def test_acceleration_solves_equation_one(
    v: np.ndarray, tau: np.ndarray, a: tuple[float, float, float]
) -> None:
    """M v' = -C v - D v + g + tau, solved with numpy's solver on independent matrices."""
    veh = load_vehicle("rexrov")
    s = veh.structure(0.0)
    k = rot_zyx(*a).T @ np.array([0.0, 0.0, 1.0])
    g = -restoring_fossen(s.weight, s.buoyancy, s.r_g, s.r_b, a[0], a[1])
    rhs = -coriolis_force_kirchhoff(s.M, v) - s.damping(v) @ v + g + tau
    ref = np.linalg.solve(mass_matrix_ref(veh.spec), rhs)
    out = np.empty(6)
    assert mdl.acceleration(veh.parameters(0.0), k, v, tau, out)
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(ref).max()))


def test_cholesky_rejects_indefinite_matrix() -> None:
    a = np.diag([1.0, 2.0, -1.0, 1.0, 1.0, 1.0])
    assert not mdl.solve_spd6(a, np.ones(6), np.empty((6, 6)), np.empty(6))
    spd = np.eye(6) * 2.0 + 0.1
    out = np.empty(6)
    assert mdl.solve_spd6(spd, np.arange(6.0), np.empty((6, 6)), out)
    np.testing.assert_allclose(out, np.linalg.solve(spd, np.arange(6.0)), rtol=1e-13)
