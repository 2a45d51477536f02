"""Independent reference implementations and small fixtures shared by the tests.

Nothing here calls the library's kernels: these are textbook formulas written again in
plain numpy, so a test comparing the library against them is a real cross-check.
"""

from __future__ import annotations

import numpy as np

from auvtrack.dynamics.spec import VehicleSpec
from auvtrack.dynamics.vehicle import Vehicle, vehicle_from_spec
from auvtrack.io.config import validate


def skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rot_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_nb = Rz Ry Rx from elementary rotations."""
    cx, sx = np.cos(phi), np.sin(phi)
    cy, sy = np.cos(theta), np.sin(theta)
    cz, sz = np.cos(psi), np.sin(psi)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def mass_matrix_ref(spec: VehicleSpec) -> np.ndarray:
    """M = M_RB + M_A with M_RB from Fossen 2021, eq. 3.44 (inertia about the origin by the
    parallel-axis theorem)."""
    rb = spec.rigid_body
    m = rb.mass
    rg = np.asarray(rb.r_g)
    s = skew(rg)
    i_o = np.asarray(rb.inertia) - m * s @ s
    m_rb = np.block([[m * np.eye(3), -m * s], [m * s, i_o]])
    return m_rb + spec.added_mass.as_array()


def coriolis_force_kirchhoff(mm: np.ndarray, v: np.ndarray) -> np.ndarray:
    """C(v) v from Kirchhoff's equations with momentum M v (Fossen 2021, eq. 3.52-3.53):
    [v2 x p1 ; v2 x p2 + v1 x p1], the force that moves to the right-hand side with a minus."""
    p = mm @ v
    v1, v2 = v[:3], v[3:]
    p1, p2 = p[:3], p[3:]
    return np.concatenate([np.cross(v2, p1), np.cross(v2, p2) + np.cross(v1, p1)])


def restoring_fossen(
    weight: float, buoyancy: float, r_g: np.ndarray, r_b: np.ndarray, phi: float, theta: float
) -> np.ndarray:
    """Fossen 2021, eq. 4.6: g(eta) on the LEFT-hand side (M v' + ... + g = tau)."""
    w, b = weight, buoyancy
    xg, yg, zg = r_g
    xb, yb, zb = r_b
    sth, cth = np.sin(theta), np.cos(theta)
    sph, cph = np.sin(phi), np.cos(phi)
    return np.array(
        [
            (w - b) * sth,
            -(w - b) * cth * sph,
            -(w - b) * cth * cph,
            -(yg * w - yb * b) * cth * cph + (zg * w - zb * b) * cth * sph,
            (zg * w - zb * b) * sth + (xg * w - xb * b) * cth * cph,
            -(xg * w - xb * b) * cth * sph - (yg * w - yb * b) * sth,
        ]
    )


def simple_spec(**overrides: object) -> VehicleSpec:
    """A diagonal, decoupled test vehicle (values of a 100 kg box); keys may be overridden
    by section, e.g. ``damping={"linear": [...], "quadratic": [...]}``."""
    data: dict[str, object] = {
        "name": "test-box",
        "rigid_body": {
            "mass": 100.0,
            "r_g": [0.0, 0.0, 0.0],
            "inertia": [[10.0, 0.0, 0.0], [0.0, 15.0, 0.0], [0.0, 0.0, 12.0]],
        },
        "hydrostatics": {
            "volume": 100.0 / 1025.0,
            "fluid_density": 1025.0,
            "gravity": 9.81,
            "r_b": [0.0, 0.0, -0.05],
        },
        "added_mass": {"diagonal": [20.0, 30.0, 40.0, 2.0, 3.0, 2.5]},
        "damping": {
            "linear": [20.0, 25.0, 30.0, 4.0, 5.0, 3.0],
            "quadratic": [40.0, 50.0, 60.0, 6.0, 7.0, 5.0],
        },
    }
    data.update(overrides)
    return validate(VehicleSpec, data)


def simple_vehicle(**overrides: object) -> Vehicle:
    return vehicle_from_spec(simple_spec(**overrides))
