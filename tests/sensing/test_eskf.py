"""The error-state Kalman filter (issue 19, item 2) against independent references: scipy's
expm (Van Loan) for the discretisation, a numerical linearisation of the nonlinear error
kinematics (scipy's rotations) for F, the noise-free sensor models of auvtrack.sensing for
each measurement function and its Jacobian, filterpy's textbook EKF update for the update,
chi-square bounds (scipy.stats.chi2) for the consistency over a Monte Carlo of 50 seeds, and
the same fix inserted at its true time for the delayed USBL.

The truth is closed-form motion generated here (a helix flown level at a constant yaw rate,
or a vehicle at rest), so no simulation runs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from scipy.linalg import expm
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from auvtrack.errors import ConfigError
from auvtrack.io.config import validate
from auvtrack.sensing import (
    Compass,
    Dvl,
    Gnss,
    Imu,
    PressureSensor,
    Usbl,
    load_compass_spec,
    load_dvl_spec,
    load_gnss_spec,
    load_imu_spec,
    load_pressure_spec,
    load_usbl_spec,
)
from auvtrack.sensing import eskf as ek
from auvtrack.sensing.eskf_spec import EskfSpec, eskf_spec, load_eskf_spec
from auvtrack.sensing.spec import DvlSpec, ImuSpec, PressureSpec, UsblSpec

G = 9.81
IMU_HZ = 50.0
DT = 1.0 / IMU_HZ
SEABED = 60.0
TRANSCEIVER = np.array([0.0, 0.0, 0.0])


# ------------------------------------------------------------------------ sensors and truth
def _upd(spec: Any, **kw: Any) -> Any:
    return type(spec).model_validate({**spec.model_dump(), **kw})


@cache
def sensor_specs() -> dict[str, Any]:
    """The shipped tactical set, made exactly Gaussian where the filter assumes it is: the
    STIM300 at 50 Hz with its Gauss-Markov bias off (the filter models a random walk), a
    turned mounting and a lever arm; the DVL without scale error or dropouts; no
    quantisation; the compass at 5 Hz; the USBL without dropouts (latency kept)."""
    imu = load_imu_spec("stim300")
    imu = _upd(
        imu,
        rate_hz=IMU_HZ,
        mount={"lever_arm_b": (0.2, -0.1, 0.1), "rpy_deg": (180.0, 0.0, 90.0)},
        accelerometer={**imu.accelerometer.model_dump(), "bias_sigma": 0.0},
        gyroscope={**imu.gyroscope.model_dump(), "bias_sigma": 0.0},
    )
    dvl = _upd(
        load_dvl_spec("workhorse-600"),
        scale_error=0.0,
        dropout_probability=0.0,
        mount={"lever_arm_b": (-0.3, 0.1, 0.25), "rpy_deg": (0.0, 0.0, 45.0)},
    )
    pressure = _upd(load_pressure_spec("ms5837-30ba"), resolution=0.0)
    compass = _upd(load_compass_spec("hmr3200"), rate_hz=5.0, resolution_deg=0.0)
    usbl = _upd(load_usbl_spec("evologics-s2cr-18-34"), dropout_probability=0.0)
    gnss = _upd(load_gnss_spec("neo-m8n"), mount={"lever_arm_b": (0.1, 0.05, -0.8)})
    return {
        "imu": imu,
        "dvl": dvl,
        "pressure": pressure,
        "compass": compass,
        "usbl": usbl,
        "gnss": gnss,
    }


def noise_free(specs: dict[str, Any]) -> dict[str, Any]:
    """The same sensors (mounts, rates) without any noise, bias or latency."""
    zero = {"noise_density": 0.0, "random_walk": 0.0, "bias_sigma": 0.0}
    return {
        "imu": _upd(specs["imu"], accelerometer=zero, gyroscope=zero),
        "dvl": _upd(specs["dvl"], beam_noise=0.0),
        "pressure": _upd(specs["pressure"], noise=0.0),
        "compass": _upd(specs["compass"], noise_deg=0.0),
        "gnss": _upd(specs["gnss"], sigma_horizontal=0.0, sigma_vertical=0.0),
        "usbl": _upd(
            specs["usbl"],
            sigma_floor=0.0,
            sigma_slant_fraction=0.0,
            latency_s=0.0,
            travel_time=False,
        ),
    }


def helix(
    t: np.ndarray, radius: float = 20.0, rate: float = 0.05, climb: float = 0.05, z0: float = 15.0
) -> dict[str, np.ndarray]:
    """A helix flown level, heading along the path: p_O = (r cos wt, r sin wt, z0 + c t),
    psi = wt + pi/2, omega_b = (0, 0, w); the body velocity (r w, 0, c) and specific force
    are constant in body axes."""
    t = np.asarray(t, dtype=np.float64)
    c, s = np.cos(rate * t), np.sin(rate * t)
    one = np.ones_like(t)
    zero = np.zeros_like(t)
    psi = np.angle(np.exp(1j * (rate * t + np.pi / 2)))
    return {
        "p": np.stack([radius * c, radius * s, z0 + climb * t], axis=1),
        "v": np.stack([-radius * rate * s, radius * rate * c, climb * one], axis=1),
        "a": np.stack([-radius * rate**2 * c, -radius * rate**2 * s, zero], axis=1),
        "rpy": np.stack([zero, zero, psi], axis=1),
        "w": np.stack([zero, zero, rate * one], axis=1),
    }


def at_rest(t: np.ndarray, depth: float = 10.0, psi: float = 0.5) -> dict[str, np.ndarray]:
    """A vehicle at rest, level, at heading psi."""
    n = len(t)
    z3 = np.zeros((n, 3))
    p = z3 + np.array([5.0, -3.0, depth])
    return {
        "p": p,
        "v": z3.copy(),
        "a": z3.copy(),
        "rpy": z3 + np.array([0.0, 0.0, psi]),
        "w": z3.copy(),
    }


def rot(rpy: np.ndarray) -> np.ndarray:
    """R_nb (n, 3, 3) by scipy: Rz(psi) Ry(theta) Rx(phi)."""
    return Rotation.from_euler("ZYX", np.asarray(rpy)[..., ::-1]).as_matrix()


def body_velocity(tr: dict[str, np.ndarray]) -> np.ndarray:
    return np.einsum("kji,kj->ki", rot(tr["rpy"]), tr["v"])


def imu_point(tr: dict[str, np.ndarray], r_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and NED velocity of the IMU's origin (the filter's navigation point)."""
    r = rot(tr["rpy"])
    return tr["p"] + r @ r_imu, tr["v"] + np.einsum("kij,kj->ki", r, np.cross(tr["w"], r_imu))


@dataclasses.dataclass
class Data:
    truth: dict[str, np.ndarray]  # at the IMU instants
    imu: Any
    bias: np.ndarray  # (n, 6): accel then gyro, sensor frame, at the IMU instants
    records: dict[str, Any]


def make_data(
    motion: Callable[[np.ndarray], dict[str, np.ndarray]],
    duration: float,
    seed: int,
    specs: dict[str, Any],
    b0: np.ndarray,
) -> Data:
    """Sensor records of the motion over [0, duration] with the constant biases b0 (6,)."""
    n = round(duration * IMU_HZ) + 1
    t = np.arange(n) * DT
    tr = motion(t)
    imu_spec = _upd(
        specs["imu"],
        accelerometer={**specs["imu"].accelerometer.model_dump(), "constant_bias": tuple(b0[:3])},
        gyroscope={**specs["imu"].gyroscope.model_dump(), "constant_bias": tuple(b0[3:])},
    )
    rows = np.hstack([tr["rpy"], tr["w"], np.zeros((n, 3)), tr["a"]])
    imu = Imu.from_spec(imu_spec, gravity=G).record(rows, seed=seed)
    bias = b0 + imu.bias[:n, 6:12]  # constant + random walk (Gauss-Markov off)

    def sub(rate: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        ts = np.arange(0.0, duration + 1e-9, 1.0 / rate)
        return ts, motion(ts)

    out: dict[str, Any] = {}
    _, m = sub(specs["dvl"].rate_hz)
    out["dvl"] = Dvl.from_spec(specs["dvl"]).record(
        np.hstack([m["rpy"], body_velocity(m), m["w"], m["p"][:, 2:]]), SEABED, seed=seed
    )
    _, m = sub(specs["pressure"].rate_hz)
    out["depth"] = PressureSensor.from_spec(specs["pressure"], gravity=G).record(
        np.hstack([m["rpy"], m["p"][:, 2:]]), seed=seed
    )
    _, m = sub(specs["compass"].rate_hz)
    out["heading"] = Compass.from_spec(specs["compass"]).record(m["rpy"][:, 2], seed=seed)
    _, m = sub(specs["usbl"].rate_hz)
    out["usbl"] = Usbl.from_spec(specs["usbl"]).record(
        np.hstack([m["rpy"], m["p"]]), seed=seed, transceiver_n=TRANSCEIVER
    )
    return Data(tr, imu, bias, out)


def filter_for(specs: dict[str, Any], **kw: Any) -> ek.Eskf:
    spec = EskfSpec.model_validate({"rate_hz": 5.0, **kw})
    return ek.Eskf.from_specs(
        spec,
        specs["imu"],
        dvl=specs["dvl"],
        pressure=specs["pressure"],
        compass=specs["compass"],
        usbl=specs["usbl"],
        gnss=specs["gnss"],
    )


def exp_q(q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """q (x) Exp(dtheta), scalar first, by scipy."""
    r = Rotation.from_quat(q[[1, 2, 3, 0]]) * Rotation.from_rotvec(dtheta)
    xyzw = r.as_quat()
    return xyzw[[3, 0, 1, 2]]


def boxplus(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    out = x.copy()
    out[0:6] += dx[0:6]
    out[6:10] = exp_q(x[6:10], dx[6:9])
    out[10:16] += dx[9:15]
    return out


def initial_state(data: Data, r_imu: np.ndarray, p0: np.ndarray, rng: Any) -> np.ndarray:
    """The truth at t = 0 (-) an error drawn from N(0, P0)."""
    p, v = imu_point(data.truth, r_imu)
    q = ek.quaternion_from_euler(data.truth["rpy"][0])
    x_true = np.concatenate([p[0], v[0], q, data.bias[0]])
    return boxplus(x_true, -rng.multivariate_normal(np.zeros(15), p0))


# ---------------------------------------------------------------- F and its discretisation
def _state_and_input(seed: int = 3) -> tuple[np.ndarray, np.ndarray, ek.Eskf]:
    rng = np.random.default_rng(seed)
    x = ek.nominal_state(
        rng.normal(size=3),
        rng.normal(size=3),
        rng.uniform(-1, 1, 3),
        0.01 * rng.normal(size=3),
        1e-3 * rng.normal(size=3),
    )
    u = np.concatenate([rng.normal(size=3) + np.array([0.0, 0.0, -G]), 0.3 * rng.normal(size=3)])
    return x, u, filter_for(sensor_specs())


def test_error_dynamics_is_the_linearisation_of_the_kinematics() -> None:
    """F against central differences of the nonlinear error kinematics written here:
    d dv = R Exp(dth) f_true - R f, d dth = J_r(dth)^-1 (w_true - Exp(dth)^T w)."""
    x, u, eskf = _state_and_input()
    r_bs = rot(np.radians(sensor_specs()["imu"].mount.rpy_deg)[None])[0]
    r = Rotation.from_quat(x[[7, 8, 9, 6]]).as_matrix()

    def g(dx: np.ndarray) -> np.ndarray:
        e = Rotation.from_rotvec(dx[6:9]).as_matrix()
        f_t = r_bs @ (u[:3] - x[10:13] - dx[9:12])
        f_n = r_bs @ (u[:3] - x[10:13])
        w_t = r_bs @ (u[3:] - x[13:16] - dx[12:15])
        w_n = r_bs @ (u[3:] - x[13:16])
        th = dx[6:9]
        a = np.linalg.norm(th)
        k = np.array([[0, -th[2], th[1]], [th[2], 0, -th[0]], [-th[1], th[0], 0]])
        jr_inv = np.eye(3) + 0.5 * k
        if a > 0:
            jr_inv += (1 / a**2 - (1 + np.cos(a)) / (2 * a * np.sin(a))) * k @ k
        return np.concatenate(
            [dx[3:6], r @ e @ f_t - r @ f_n, jr_inv @ (w_t - e.T @ w_n), np.zeros(6)]
        )

    eps = 1e-6
    num = np.column_stack([(g(eps * e) - g(-eps * e)) / (2 * eps) for e in np.eye(15)])
    f_mat = np.empty((15, 15))
    ek.error_dynamics(x, u, eskf.params, f_mat)
    np.testing.assert_allclose(f_mat, num, rtol=0, atol=1e-8)
    # the check can fail: the attitude block of F with the opposite sign is not the kinematics
    wrong = f_mat.copy()
    wrong[6:9, 6:9] *= -1.0
    assert np.abs(wrong - num).max() > 1e-3


def test_discretisation_against_van_loan_and_its_order() -> None:
    """Phi and Q_d against Van Loan's exact method (scipy expm): third-order local error
    (halving dt divides it by 8) and, at the filter's dt, below the first omitted term."""
    x, u, eskf = _state_and_input()
    f_mat = np.empty((15, 15))
    ek.error_dynamics(x, u, eskf.params, f_mat)
    q = np.concatenate(
        [np.zeros(3), np.full(3, 1e-6), np.full(3, 2e-9), np.full(3, 2e-10), np.full(3, 5e-15)]
    )

    def errors(dt: float) -> tuple[float, float]:
        big = np.zeros((30, 30))
        big[:15, :15] = -f_mat
        big[:15, 15:] = np.diag(q)
        big[15:, 15:] = f_mat.T
        e = expm(big * dt)
        phi_ref = e[15:, 15:].T
        qd_ref = phi_ref @ e[:15, 15:]
        phi, qd, work = np.empty((15, 15)), np.empty((15, 15)), np.empty((15, 15))
        ek.discretise(f_mat, q, dt, phi, qd, work)
        return np.abs(phi - phi_ref).max(), np.abs(qd - qd_ref).max()

    (ep1, eq1), (ep2, eq2) = errors(0.08), errors(0.04)
    assert 7.0 < ep1 / ep2 < 9.0
    assert 7.0 < eq1 / eq2 < 9.0
    ep, eq = errors(DT)
    f_norm = np.abs(f_mat).sum(axis=1).max()  # infinity norm
    assert ep <= f_norm**3 * DT**3 / 6 * math.exp(f_norm * DT)
    assert eq <= 4 * f_norm**2 * q.max() * DT**3 / 6 * math.exp(2 * f_norm * DT)


# ------------------------------------------------------------------------- measurements
def _sensor_reading(kind: str, x: np.ndarray, u: np.ndarray, nf: dict[str, Any]) -> np.ndarray:
    """The noise-free sensor model's reading at the truth the nominal state x describes."""
    r_imu = np.asarray(nf["imu"].mount.lever_arm_b)
    r_bs = rot(np.radians(nf["imu"].mount.rpy_deg)[None])[0]
    r = Rotation.from_quat(x[[7, 8, 9, 6]])
    rm = r.as_matrix()
    rpy = r.as_euler("ZYX")[::-1]
    w_b = r_bs @ (u[3:] - x[13:16])
    p_o = x[0:3] - rm @ r_imu
    v_o = x[3:6] - rm @ np.cross(w_b, r_imu)
    if kind == "dvl":
        row = np.concatenate([rpy, rm.T @ v_o, w_b, p_o[2:]])[None]
        return Dvl.from_spec(nf["dvl"]).record(row, p_o[2] + 20.0, seed=0).v_s[0]
    if kind == "depth":
        row = np.concatenate([rpy, p_o[2:]])[None]
        return PressureSensor.from_spec(nf["pressure"], gravity=G).record(row, seed=0).depth
    if kind == "heading":
        return Compass.from_spec(nf["compass"]).record(rpy[2:], seed=0).heading
    row = np.concatenate([rpy, p_o])[None]
    if kind == "gnss":
        return Gnss.from_spec(nf["gnss"]).record(row, seed=0).fix_n[0]
    return Usbl.from_spec(nf["usbl"]).record(row, seed=0).fix_n[0]


@pytest.mark.parametrize("kind", ["dvl", "depth", "heading", "usbl", "gnss"])
def test_measurement_model_and_jacobian_against_the_sensor_models(kind: str) -> None:
    """h(x) equals the noise-free sensor model's reading at the truth x describes (lever
    arms and mountings included), and H its central-difference derivative in the error
    state."""
    x, u, eskf = _state_and_input(seed=5)
    x[2] = -2.0 if kind == "gnss" else 20.0  # the antenna in the air, the others in water
    nf = noise_free(sensor_specs())
    kind_id = ek.KINDS.index(kind)
    z_hat, h_mat, r_mat = np.empty(3), np.empty((3, 15)), np.empty((3, 3))
    m = ek.measure(kind_id, x, u, TRANSCEIVER, eskf.params, z_hat, h_mat, r_mat)
    np.testing.assert_allclose(z_hat[:m], _sensor_reading(kind, x, u, nf), rtol=0, atol=1e-12)

    def h(dx: np.ndarray) -> np.ndarray:
        return _sensor_reading(kind, boxplus(x, dx), u, nf)

    eps = 1e-6
    num = np.empty((m, 15))
    for c in range(15):
        e = np.zeros(15)
        e[c] = eps
        num[:, c] = (h(e) - h(-e)) / (2 * eps)
    np.testing.assert_allclose(h_mat[:m], num, rtol=0, atol=1e-8)


@pytest.mark.parametrize("kind", ["dvl", "depth", "heading", "usbl", "gnss"])
def test_update_against_filterpy(kind: str) -> None:
    """The Joseph-form update, the error estimate and the NIS against filterpy's
    ExtendedKalmanFilter.update on the same P, H, R and reading, to 1e-9."""
    rng = np.random.default_rng(11 + ek.KINDS.index(kind))
    x, u, eskf = _state_and_input(seed=7)
    x[2] = -2.0 if kind == "gnss" else 20.0
    kind_id = ek.KINDS.index(kind)
    a = (
        rng.normal(size=(15, 15))
        * np.r_[
            np.full(3, 1.0), np.full(3, 0.1), np.full(3, 0.02), np.full(3, 0.01), np.full(3, 1e-4)
        ][:, None]
    )
    p = a @ a.T + np.diag(np.full(15, 1e-10))
    z_hat, h_mat, r_mat = np.empty(3), np.empty((3, 15)), np.empty((3, 3))
    m = ek.measure(kind_id, x, u, TRANSCEIVER, eskf.params, z_hat, h_mat, r_mat)
    s_true = h_mat[:m] @ p @ h_mat[:m].T + r_mat[:m, :m]
    z = z_hat[:m] + rng.multivariate_normal(np.zeros(m), s_true)
    y = z - z_hat[:m]
    if kind == "heading":
        z = np.angle(np.exp(1j * z))
        y = np.angle(np.exp(1j * (z - z_hat[:m])))

    kf = ExtendedKalmanFilter(dim_x=15, dim_z=m)
    kf.x = np.zeros((15, 1))
    kf.P = p.copy()
    kf.update(
        z.reshape(m, 1),
        lambda _x: h_mat[:m].copy(),
        lambda _x: z_hat[:m].reshape(m, 1),
        R=r_mat[:m, :m].copy(),
        residual=lambda a, b: np.angle(np.exp(1j * (a - b))) if kind == "heading" else a - b,
    )
    nis_ref = (kf.y.T @ np.linalg.inv(kf.S) @ kf.y).item()

    dx, pk = np.empty(15), p.copy()
    ok, nis = ek.kalman_update(
        pk,
        y,
        h_mat,
        r_mat,
        m,
        np.inf,
        dx,
        np.empty((15, 15)),
        np.empty((15, 15)),
    )
    assert ok
    np.testing.assert_allclose(dx, kf.x[:, 0], rtol=1e-9, atol=1e-9 * np.abs(kf.x).max())
    np.testing.assert_allclose(pk, kf.P, rtol=0, atol=1e-9 * np.abs(p).max())
    assert nis == pytest.approx(nis_ref, rel=1e-9)


# ----------------------------------------------------------------------- consistency
N_SEEDS = 50
MC_DURATION = 40.0
CASES = {
    "as the files say": {},
    "Q x 0.1": {"process_noise_scale": 0.1},
    "Q x 10": {"process_noise_scale": 10.0},
    "R x 0.1": {"measurement_noise_scale": 0.1},
    "R x 10": {"measurement_noise_scale": 10.0},
}


@dataclasses.dataclass
class McRun:
    data: Data
    x0: np.ndarray
    truth: tuple[np.ndarray, ...]  # p, v (IMU's origin), rpy, b_a, b_g at the output rows
    r_true: Rotation  # R_nb at the output rows


@cache
def mc_data() -> list[McRun]:
    """50 seeds of sensor records of the helix, constant biases and initial errors drawn
    from P0, and the truth at the filter's output rows."""
    specs = sensor_specs()
    p0 = filter_for(specs).initial_covariance()
    r_imu = np.asarray(specs["imu"].mount.lever_arm_b)
    out = []
    for seed in range(N_SEEDS):
        rng = np.random.default_rng([seed, 19])
        b0 = rng.normal(size=6) * np.sqrt(np.diag(p0)[9:])
        data = make_data(helix, MC_DURATION, seed, specs, b0)
        idx = np.arange(0, len(data.imu.t), round(IMU_HZ / 5.0))
        p, v = imu_point(data.truth, r_imu)
        b = data.bias[idx]
        truth = (p[idx], v[idx], data.truth["rpy"][idx], b[:, :3], b[:, 3:])
        r_true = Rotation.from_euler("ZYX", data.truth["rpy"][idx, ::-1])
        out.append(McRun(data, initial_state(data, r_imu, p0, rng), truth, r_true))
    return out


@cache
def mc_statistics(case: str) -> dict[str, float]:
    """Time averages of the 50-run average NEES and of each aiding kind's NIS."""
    specs = sensor_specs()
    eskf = filter_for(specs, **CASES[case])
    nees, nis = [], {k: [] for k in ("dvl", "depth", "heading", "usbl")}
    p0 = filter_for(specs).initial_covariance()  # the true P0: the data's initial errors
    for run in mc_data():
        out = ek.run_filter(
            eskf, run.data.imu, run.x0, P0=p0, transceiver_n=TRANSCEIVER, **run.data.records
        )
        p, v, _, b_a, b_g = run.truth
        dth = (Rotation.from_quat(out.q_nb[:, [1, 2, 3, 0]]).inv() * run.r_true).as_rotvec()
        err = np.hstack([p - out.p_n, v - out.v_n, dth, b_a - out.b_a, b_g - out.b_g])
        nees.append(np.einsum("ki,kij,kj->k", err, np.linalg.inv(out.P), err))
        if case == "as the files say":  # the library's NEES is the same
            np.testing.assert_allclose(
                ek.nees(out, ek.error_state(out, *run.truth)), nees[-1], rtol=1e-9
            )
        for k in nis:
            nis[k].append(out.updates[k].nis)
    stats = {"nees": float(np.mean(np.mean(nees, axis=0)))}
    for k, val in nis.items():
        a = np.array(val)
        applied = np.all(np.isfinite(a), axis=0)  # the last fix is delivered after the end
        assert applied.sum() >= a.shape[1] - 1
        stats[k] = float(np.mean(a[:, applied].mean(axis=0)))
    return stats


def chi2_bounds(dof: int) -> tuple[float, float]:
    """Two-sided 95 % bounds of the average of N_SEEDS chi-square(dof) values."""
    return (chi2.ppf(0.025, N_SEEDS * dof) / N_SEEDS, chi2.ppf(0.975, N_SEEDS * dof) / N_SEEDS)


def inside(stats: dict[str, float]) -> dict[str, bool]:
    dims = {"nees": 15, "dvl": 3, "depth": 1, "heading": 1, "usbl": 3}
    return {k: bool(chi2_bounds(d)[0] <= stats[k] <= chi2_bounds(d)[1]) for k, d in dims.items()}


@pytest.mark.parametrize("case", list(CASES))
def test_consistency_over_50_seeds(case: str) -> None:
    """Time-averaged NEES and NIS of 50 runs inside their chi-square 95 % bounds with the
    filter's Q and R as the sensor files give them; outside them (at least one) when the
    filter's Q or R is scaled by 0.1 or 10 while the data keep their noise."""
    stats = mc_statistics(case)
    ok = inside(stats)
    print(case, {k: round(v, 3) for k, v in stats.items()}, ok)
    if CASES[case]:
        assert not all(ok.values()), (stats, ok)
    else:
        assert all(ok.values()), (stats, ok)


# ------------------------------------------------------------------------ delayed USBL
def _short_data(seed: int = 4, duration: float = 30.0) -> tuple[Data, np.ndarray, ek.Eskf]:
    specs = sensor_specs()
    eskf = filter_for(specs)
    rng = np.random.default_rng(seed)
    b0 = rng.normal(size=6) * np.sqrt(np.diag(eskf.initial_covariance())[9:])
    data = make_data(helix, duration, seed, specs, b0)
    x0 = initial_state(
        data, np.asarray(specs["imu"].mount.lever_arm_b), eskf.initial_covariance(), rng
    )
    return data, x0, eskf


def test_delayed_usbl_fix_equals_the_fix_inserted_at_its_time() -> None:
    """USBL fixes delivered 0.3 s + R / c after their stamp give, once delivered, the same
    estimate, covariance, innovations and NIS as the same fixes applied at their stamps
    (latency 0), to 1e-9; applying them as if stamped at delivery does not."""
    data, x0, eskf = _short_data()
    usbl = data.records["usbl"]
    assert np.all(usbl.t_delivered - usbl.t > 0.3)
    on_time = dataclasses.replace(usbl, t_delivered=usbl.t.copy())
    at_delivery = dataclasses.replace(usbl, t=usbl.t_delivered.copy())
    rec = {k: v for k, v in data.records.items() if k != "usbl"}
    run = {
        name: ek.run_filter(eskf, data.imu, x0, usbl=u, transceiver_n=TRANSCEIVER, **rec)
        for name, u in (("delayed", usbl), ("on_time", on_time), ("at_delivery", at_delivery))
    }
    pending = np.zeros(len(run["delayed"].t), dtype=bool)
    for t, td in zip(usbl.t, usbl.t_delivered, strict=True):
        pending |= (run["delayed"].t >= t - 1e-9) & (run["delayed"].t < td)
    assert pending.any() and not pending.all()
    a, b = run["delayed"], run["on_time"]
    np.testing.assert_allclose(a.x[~pending], b.x[~pending], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.P[~pending], b.P[~pending], rtol=0, atol=1e-9)
    for k in a.updates:
        applied = np.isin(a.updates[k].status, [ek.ACCEPTED, ek.REJECTED])
        np.testing.assert_array_equal(a.updates[k].status[applied], b.updates[k].status[applied])
        np.testing.assert_allclose(
            a.updates[k].innovation[applied], b.updates[k].innovation[applied], rtol=0, atol=1e-9
        )
        np.testing.assert_allclose(a.updates[k].nis[applied], b.updates[k].nis[applied], rtol=1e-9)
    # every fix but the last (delivered after the record's end) was applied
    assert a.counts()["usbl"]["accepted"] == len(usbl.t) - 1
    assert a.updates["usbl"].status[-1] == ek.OUTSIDE
    # the rows before a delivery are what the filter knew then: they differ
    assert np.abs(a.x[pending, :3] - b.x[pending, :3]).max() > 1e-6
    c = run["at_delivery"]
    assert np.abs(c.x[~pending, :3] - b.x[~pending, :3]).max() > 1e-3


# ------------------------------------------------------------------------------ gating
def test_gate_rejects_an_outlier_and_counts_it() -> None:
    """A USBL fix moved 5 m is rejected and counted; the others, and that fix unmoved, are
    accepted; every reading is rejected exactly when its NIS exceeds chi2.ppf(p, m)."""
    data, x0, eskf = _short_data(seed=6)
    usbl = data.records["usbl"]
    k_out = 12
    fix = usbl.fix_n.copy()
    fix[k_out] += [5.0, 0.0, 0.0]
    bad = dataclasses.replace(usbl, fix_n=fix)
    rec = {k: v for k, v in data.records.items() if k != "usbl"}
    clean = ek.run_filter(eskf, data.imu, x0, usbl=usbl, transceiver_n=TRANSCEIVER, **rec)
    dirty = ek.run_filter(eskf, data.imu, x0, usbl=bad, transceiver_n=TRANSCEIVER, **rec)
    assert dirty.updates["usbl"].status[k_out] == ek.REJECTED
    assert clean.updates["usbl"].status[k_out] == ek.ACCEPTED
    assert dirty.counts()["usbl"]["rejected"] == 1
    for out in (clean, dirty):
        for kind, u in out.updates.items():
            applied = np.isin(u.status, [ek.ACCEPTED, ek.REJECTED])
            thr = chi2.ppf(eskf.spec.gate_probability, u.innovation.shape[1])
            np.testing.assert_array_equal(
                u.status[applied] == ek.REJECTED, u.nis[applied] > thr, err_msg=kind
            )
    # with the gate off the outlier is applied
    off = ek.Eskf.from_specs(
        eskf.spec.model_copy(update={"gate_probability": 1.0}),
        eskf.imu,
        dvl=eskf.dvl,
        pressure=eskf.pressure,
        compass=eskf.compass,
        usbl=eskf.usbl,
    )
    ungated = ek.run_filter(off, data.imu, x0, usbl=bad, transceiver_n=TRANSCEIVER, **rec)
    assert ungated.updates["usbl"].status[k_out] == ek.ACCEPTED


# ------------------------------------------------------------------------------ static
@pytest.mark.parametrize("told_bias_known", [False, True])
def test_static_biases_converge_within_three_sigma(told_bias_known: bool) -> None:
    """At rest and level, with constant biases of about one initial sigma, the bias
    estimates end within 3 sigma of the true biases (the heading and the vertical channel
    make a_z, g_x, g_y, g_z observable: their sigma falls; a_x, a_y are not, at rest);
    a filter told the biases are known (P0 1e-4 of the true uncertainty) ends outside."""
    specs = sensor_specs()
    b0 = np.array([4e-3, -6e-3, 8e-3, 6e-5, -8e-5, 5e-5])
    data = make_data(at_rest, 120.0, 9, specs, b0)
    eskf = filter_for(specs)
    p0 = eskf.initial_covariance()
    if told_bias_known:
        p0[9:, 9:] *= 1e-8
    r_imu = np.asarray(specs["imu"].mount.lever_arm_b)
    p, v = imu_point(data.truth, r_imu)
    x0 = ek.nominal_state(p[0], v[0], data.truth["rpy"][0])  # biases start at 0
    out = ek.run_filter(eskf, data.imu, x0, P0=p0, transceiver_n=TRANSCEIVER, **data.records)
    err = data.bias[-1] - np.r_[out.b_a[-1], out.b_g[-1]]
    sig = out.sigma[-1, 9:]
    if told_bias_known:
        assert np.any(np.abs(err) > 3 * sig)
        return
    np.testing.assert_array_less(np.abs(err), 3 * sig)
    sig0 = np.sqrt(np.diag(p0)[9:])
    observable = [2, 3, 4, 5]
    assert np.all(sig[observable] < 0.3 * sig0[observable])
    # a_x, a_y are not separable from pitch and roll at rest: their sigma stays near P0's
    assert np.all(sig[:2] > 0.9 * sig0[:2])


# -------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"rate_hz": -5.0}, "rate_hz"),
        ({"rate_hz": 5.0, "gate_probability": 0.0}, "gate_probability"),
        ({"rate_hz": 5.0, "gate_probability": 1.5}, "gate_probability"),
        ({"rate_hz": 5.0, "process_noise_scale": -1.0}, "process_noise_scale"),
        ({"rate_hz": 5.0, "measurement_noise_scale": 0.0}, "measurement_noise_scale"),
        ({"rate_hz": 5.0, "history_s": 0.0}, "history_s"),
        ({"rate_hz": 5.0, "initial": {"position": -1.0}}, "initial.position"),
        ({"rate_hz": 5.0, "initial": {"gyro_bias": float("nan")}}, "initial.gyro_bias"),
        ({"rate_hz": 5.0, "gating": 0.99}, "gating"),
    ],
)
def test_bad_spec_names_the_key(data: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError, match=f"key '{key}'") as info:
        eskf_spec(data, file="eskf.toml")
    assert info.value.key == key


def test_filter_file_loads_and_a_bad_one_names_file_and_key(tmp_path: Path) -> None:
    good = tmp_path / "eskf.toml"
    good.write_text("rate_hz = 10.0\ngate_probability = 0.999\n[initial]\nyaw_deg = 2.0\n")
    spec = load_eskf_spec(good)
    assert (spec.rate_hz, spec.gate_probability, spec.initial.yaw_deg) == (10.0, 0.999, 2.0)
    bad = tmp_path / "bad.toml"
    bad.write_text("rate_hz = 10.0\n[initial]\nyaw = 2.0\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*key 'initial\.yaw'"):
        load_eskf_spec(bad)


def test_bad_run_input_names_the_key() -> None:
    specs = sensor_specs()
    with pytest.raises(ConfigError, match="key 'rate_hz'"):
        filter_for(specs, rate_hz=15.0)  # 50 Hz is not a multiple of 15 Hz
    data, x0, eskf = _short_data(duration=2.0)
    cases: list[tuple[dict[str, Any], str]] = [
        ({"x0": x0[:15]}, "x0"),
        ({"x0": np.r_[x0[:6], 2 * x0[6:10], x0[10:]]}, "x0"),
        ({"P0": np.eye(14)}, "P0"),
        ({"P0": -np.eye(15)}, "P0"),
        ({"P0": np.triu(np.ones((15, 15)))}, "P0"),
        ({"transceiver_n": (0.0, 1.0)}, "transceiver_n"),
    ]
    for kw, key in cases:
        args = {"x0": x0, "transceiver_n": TRANSCEIVER, **data.records, **kw}
        with pytest.raises(ConfigError, match=f"key '{key}'"):
            ek.run_filter(eskf, data.imu, **args)
    imu_only = ek.Eskf.from_specs(eskf.spec, eskf.imu)
    with pytest.raises(ConfigError, match="key 'dvl'"):
        ek.run_filter(imu_only, data.imu, x0, dvl=data.records["dvl"])
    slow = dataclasses.replace(data.imu, t=data.imu.t * 2.0)
    with pytest.raises(ConfigError, match=r"key 'imu\.t'"):
        ek.run_filter(eskf, slow, x0)
    noisy = dataclasses.replace(data.imu, f_s=np.full_like(data.imu.f_s, np.nan))
    with pytest.raises(ConfigError, match="key 'imu'"):
        ek.run_filter(eskf, noisy, x0)


def test_negative_noise_in_a_sensor_file_is_refused_before_the_filter() -> None:
    """Q and R come from the sensor files, whose specs refuse negative noise."""
    for model, data, key in [
        (
            ImuSpec,
            {"name": "i", "rate_hz": 50.0, "gyroscope": {"noise_density": -1.0}},
            "gyroscope.noise_density",
        ),
        (
            DvlSpec,
            {
                "name": "d",
                "rate_hz": 5.0,
                "beam_angle_deg": 30.0,
                "max_altitude": 90.0,
                "beam_noise": -0.01,
            },
            "beam_noise",
        ),
        (PressureSpec, {"name": "p", "rate_hz": 10.0, "noise": -1.0}, "noise"),
        (
            UsblSpec,
            {"name": "u", "rate_hz": 1.0, "max_range": 100.0, "sigma_floor": -0.1},
            "sigma_floor",
        ),
    ]:
        with pytest.raises(ConfigError, match=f"key '{key}'"):
            validate(model, data)


# ------------------------------------------------------------------- GNSS and helpers
def test_gnss_fixes_apply_only_with_the_antenna_in_the_air() -> None:
    """A vehicle diving from the surface at 0.1 m/s: the GNSS fixes of an antenna at or
    above the surface are applied (and shrink a 10 m horizontal sigma), those of a submerged
    antenna are invalid and not applied."""
    specs = sensor_specs()
    gnss = _upd(specs["gnss"], rate_hz=5.0)
    eskf = ek.Eskf.from_specs(
        EskfSpec(rate_hz=5.0), specs["imu"], compass=specs["compass"], gnss=gnss
    )

    def dive(t: np.ndarray) -> dict[str, np.ndarray]:
        tr = at_rest(t, depth=0.0)
        tr["p"][:, 2] = -0.5 + 0.1 * t
        tr["v"][:, 2] = 0.1
        return tr

    data = make_data(dive, 20.0, 2, specs, np.zeros(6))
    ts = np.arange(0.0, 20.0 + 1e-9, 1.0 / gnss.rate_hz)
    m = dive(ts)
    fixes = Gnss.from_spec(gnss).record(np.hstack([m["rpy"], m["p"]]), seed=2)
    r_imu = np.asarray(specs["imu"].mount.lever_arm_b)
    p, v = imu_point(data.truth, r_imu)
    x0 = ek.nominal_state(p[0], v[0], data.truth["rpy"][0])
    p0 = eskf.initial_covariance()
    p0[:3, :3] *= 100.0  # 10 m: the fixes (2.1 m) dominate
    out = ek.run_filter(eskf, data.imu, x0, P0=p0, heading=data.records["heading"], gnss=fixes)
    antenna_depth = m["p"][:, 2] + gnss.mount.lever_arm_b[2]
    status = out.updates["gnss"].status
    np.testing.assert_array_equal(status[antenna_depth > 0.0], ek.INVALID)
    assert np.all(np.isin(status[antenna_depth <= 0.0], [ek.ACCEPTED, ek.REJECTED]))
    assert out.counts()["gnss"]["accepted"] >= 10
    k = np.searchsorted(out.t, 2.0)
    assert out.sigma[k, 0] < 0.2 * 10.0


def test_euler_quaternion_and_position_of_against_scipy() -> None:
    rng = np.random.default_rng(8)
    rpy = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], size=(40, 3))
    q = ek.quaternion_from_euler(rpy)
    ref = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat()[:, [3, 0, 1, 2]]
    np.testing.assert_allclose(q * np.sign(q[:, :1] * ref[:, :1]), ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ek.euler_from_quaternion(q), rpy, rtol=0, atol=1e-12)
    x = np.hstack([rng.normal(size=(40, 3)), rng.normal(size=(40, 3)), q, np.zeros((40, 6))])
    r_imu = np.array([0.2, -0.1, 0.1])
    out = ek.FilterOutput(np.arange(40.0), x, np.zeros((40, 15, 15)), {}, r_imu)
    r_b = np.array([-1.0, 0.5, 0.3])
    want = x[:, :3] + Rotation.from_euler("ZYX", rpy[:, ::-1]).apply(r_b - r_imu)
    np.testing.assert_allclose(out.position_of(r_b), want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out.position_of(r_imu), x[:, :3])
