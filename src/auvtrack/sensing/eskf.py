"""Error-state (indirect) Kalman filter: strapdown INS driven by the IMU, aided by the DVL,
depth, compass, USBL and GNSS, with exact handling of delayed readings (issue 19, item 2;
docs/estimation.md gives the equations, the frames and what is neglected).

Standalone: :func:`run_filter` runs the compiled kernel :func:`eskf_run` over generated
records of :mod:`auvtrack.sensing`; it is not wired into the simulation loop.

Nominal state x (``N_NOMINAL`` = 16), of the IMU's origin (the navigation point):
p_n (3) position, v_n (3) velocity, both NED [m, m/s]; q_nb (4) attitude of the body,
Hamilton, scalar first, body -> NED; b_a (3) accelerometer and b_g (3) gyro biases, IMU
sensor frame [m/s^2, rad/s]. Error state dx (``N_ERROR`` = 15): dp, dv, dtheta, db_a,
db_g with p_true = p + dp, v_true = v + dv, R_true = R Exp(dtheta) (attitude error in body
axes; Sola 2017, "Quaternion kinematics for the error-state Kalman filter", sec. 5 and 6),
b_true = b + db.

Mechanisation (flat, non-rotating NED with constant gravity g_n = (0, 0, g), as the
sensor models; Earth rate, transport rate and Coriolis neglected), from IMU instant t_k to
t_k + dt with the reading of t_k held:

    omega_b = R_bs (omega_s - b_g),  f_b = R_bs (f_s - b_a)
    a_n     = R(q Exp(omega_b dt / 2)) f_b + g_n
    p      += v dt + a_n dt^2 / 2,   v += a_n dt,   q = q Exp(omega_b dt)

Error dynamics d(dx)/dt = F dx + G w (Sola 2017, section 5, attitude error in body axes):

    d dp     = dv
    d dv     = -R [f_b]x dtheta - R R_bs db_a - R R_bs n_a
    d dtheta = -[omega_b]x dtheta - R_bs db_g - R_bs n_g
    d db_a   = w_a,   d db_g = w_g

discretised with F frozen at t_k to second order, Phi = I + F dt + (F dt)^2 / 2 and
Q_d = Q dt + (F Q + Q F^T) dt^2 / 2 (the Taylor series of Van Loan's method; the tests
compare it with scipy's expm). Updates are Joseph-form; after each, the error is injected
into the nominal state and P is reset, P <- G P G^T with G = I - [dtheta / 2]x on the
attitude block (Sola 2017, section 6, the reset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.stats import chi2

from auvtrack.dynamics.kinematics import rotation_from_quaternion, rotation_nb, skew3
from auvtrack.errors import ConfigError
from auvtrack.sensing.compass import CompassRecord
from auvtrack.sensing.dvl import DvlRecord, beam_matrix
from auvtrack.sensing.eskf_spec import EskfSpec
from auvtrack.sensing.gnss import GnssRecord
from auvtrack.sensing.imu import ImuRecord
from auvtrack.sensing.pressure import PressureRecord
from auvtrack.sensing.spec import (
    CompassSpec,
    DvlSpec,
    GnssSpec,
    ImuSpec,
    PressureSpec,
    UsblSpec,
)
from auvtrack.sensing.usbl import UsblRecord

N_NOMINAL = 16
N_ERROR = 15
NOMINAL_NAMES = (
    "p_n_x", "p_n_y", "p_n_z", "v_n_x", "v_n_y", "v_n_z", "q_w", "q_x", "q_y", "q_z",
    "b_a_x", "b_a_y", "b_a_z", "b_g_x", "b_g_y", "b_g_z",
)  # fmt: skip
ERROR_NAMES = tuple(
    f"d{block}_{axis}" for block in ("p", "v", "theta", "b_a", "b_g") for axis in "xyz"
)

#: Aiding kinds, in the order the filter applies readings stamped at one IMU instant.
KIND_DVL, KIND_DEPTH, KIND_HEADING, KIND_USBL, KIND_GNSS = 0, 1, 2, 3, 4
KINDS = ("dvl", "depth", "heading", "usbl", "gnss")
KIND_DIM = (3, 1, 1, 3, 3)

#: Status of each aiding reading after a run.
ACCEPTED, REJECTED, LATE, INVALID, OUTSIDE = 1, 2, 3, 4, 5
STATUS_NAMES = {
    ACCEPTED: "accepted",  # applied
    REJECTED: "rejected",  # NIS above the gate
    LATE: "late",  # delivered more than history_s after its stamp
    INVALID: "invalid",  # the sensor's valid flag is false (NaN reading)
    OUTSIDE: "outside",  # stamped or delivered outside the IMU record
}

# layout of the packed parameters
P_DT, P_G, P_RBS = 0, 1, 2  # dt, g, R_bs of the IMU (9, row-major)
P_NA2, P_NG2, P_QBA, P_QBG = 11, 12, 13, 14  # continuous PSDs (scaled)
P_L_DVL, P_RBS_DVL, P_R_DVL = 15, 18, 27  # lever arm from the IMU, R_bs (9), R (9)
P_L_P, P_R_DEPTH = 36, 39
P_R_HEADING = 40
P_L_USBL, P_USBL_A, P_USBL_B, P_R_SCALE = 41, 44, 45, 46
P_L_GNSS, P_R_GH, P_R_GV = 47, 50, 51
P_THR1, P_THR3 = 52, 53
N_PARAMS = 54


# ---------------------------------------------------------------------------- small algebra
@njit(cache=True, error_model="numpy")
def quat_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """Hamilton product out = a (x) b, scalar first (may not alias)."""
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]


@njit(cache=True, error_model="numpy")
def quat_exp(tx: float, ty: float, tz: float, out: np.ndarray) -> None:
    """Exp(theta): the unit quaternion of the rotation vector theta [rad]."""
    a = math.sqrt(tx * tx + ty * ty + tz * tz)
    if a < 1e-12:
        out[0] = 1.0
        out[1], out[2], out[3] = 0.5 * tx, 0.5 * ty, 0.5 * tz
    else:
        s = math.sin(0.5 * a) / a
        out[0] = math.cos(0.5 * a)
        out[1], out[2], out[3] = s * tx, s * ty, s * tz


@njit(cache=True, error_model="numpy")
def _sparse_left(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a @ b for square (n, n) arrays, skipping the zeros of a (F and Phi are sparse)."""
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
        for k in range(n):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(n):
                    out[i, j] += aik * b[k, j]


@njit(cache=True, error_model="numpy")
def _sandwich(a: np.ndarray, p: np.ndarray, tmp: np.ndarray, out: np.ndarray) -> None:
    """out = a p a^T for a symmetric p (out symmetric by construction): tmp = a p, then
    out_ij = sum_k a_jk tmp_ik over the nonzeros of row j of a (Phi is sparse)."""
    n = a.shape[0]
    idx = np.empty((n, n), dtype=np.int64)
    cnt = np.zeros(n, dtype=np.int64)
    for i in range(n):
        for k in range(n):
            if a[i, k] != 0.0:
                idx[i, cnt[i]] = k
                cnt[i] += 1
    for i in range(n):
        for j in range(n):
            tmp[i, j] = 0.0
        for c in range(cnt[i]):
            k = idx[i, c]
            aik = a[i, k]
            for j in range(n):
                tmp[i, j] += aik * p[k, j]
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for c in range(cnt[j]):
                k = idx[j, c]
                acc += a[j, k] * tmp[i, k]
            out[i, j] = acc
            out[j, i] = acc


@njit(cache=True, error_model="numpy")
def _symmetrise(p: np.ndarray) -> None:
    n = p.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            m = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = m
            p[j, i] = m


@njit(cache=True, error_model="numpy")
def _mat3(params: np.ndarray, off: int, out: np.ndarray) -> None:
    """out (3, 3) = params[off : off + 9] read row-major (explicit loops: slice assignment
    and reshape cost numba much more compile time)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = params[off + 3 * i + j]


@njit(cache=True, error_model="numpy")
def _zero2(a: np.ndarray) -> None:
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = 0.0


@njit(cache=True, error_model="numpy")
def _save(x: np.ndarray, p: np.ndarray, bx: np.ndarray, bp: np.ndarray, slot: int) -> None:
    """Ring-buffer slot <- (x, P)."""
    for i in range(N_NOMINAL):
        bx[slot, i] = x[i]
    for i in range(N_ERROR):
        for j in range(N_ERROR):
            bp[slot, i, j] = p[i, j]


@njit(cache=True, error_model="numpy")
def _load(x: np.ndarray, p: np.ndarray, bx: np.ndarray, bp: np.ndarray, slot: int) -> None:
    """(x, P) <- ring-buffer slot."""
    for i in range(N_NOMINAL):
        x[i] = bx[slot, i]
    for i in range(N_ERROR):
        for j in range(N_ERROR):
            p[i, j] = bp[slot, i, j]


# -------------------------------------------------------------------------------- predict
@njit(cache=True, error_model="numpy")
def error_dynamics(x: np.ndarray, u: np.ndarray, params: np.ndarray, f_mat: np.ndarray) -> None:
    """F (15, 15) of the error state at nominal state x (16,) and IMU reading u (6,):
    f_s [m/s^2] then omega_s [rad/s], sensor frame (module docstring)."""
    rbs = np.empty((3, 3))
    _mat3(params, P_RBS, rbs)
    r = np.empty((3, 3))
    rotation_from_quaternion(x[6:10], r)
    fb = np.zeros(3)
    wb = np.zeros(3)
    for i in range(3):
        for j in range(3):
            fb[i] += rbs[i, j] * (u[j] - x[10 + j])
            wb[i] += rbs[i, j] * (u[3 + j] - x[13 + j])
    _zero2(f_mat)
    for i in range(3):
        f_mat[i, 3 + i] = 1.0
    # -R [f_b]x : column j of [f_b]x is f_b x e_j
    sk = np.empty((3, 3))
    sk[0, 0], sk[0, 1], sk[0, 2] = 0.0, -fb[2], fb[1]
    sk[1, 0], sk[1, 1], sk[1, 2] = fb[2], 0.0, -fb[0]
    sk[2, 0], sk[2, 1], sk[2, 2] = -fb[1], fb[0], 0.0
    for i in range(3):
        for j in range(3):
            acc = 0.0
            rr = 0.0
            for k in range(3):
                acc += r[i, k] * sk[k, j]
                rr += r[i, k] * rbs[k, j]
            f_mat[3 + i, 6 + j] = -acc
            f_mat[3 + i, 9 + j] = -rr
            f_mat[6 + i, 12 + j] = -rbs[i, j]
    # -[omega_b]x
    f_mat[6, 7], f_mat[6, 8] = wb[2], -wb[1]
    f_mat[7, 6], f_mat[7, 8] = -wb[2], wb[0]
    f_mat[8, 6], f_mat[8, 7] = wb[1], -wb[0]


@njit(cache=True, error_model="numpy")
def discretise(
    f_mat: np.ndarray, q_diag: np.ndarray, dt: float, phi: np.ndarray, q_d: np.ndarray,
    work: np.ndarray,
) -> None:  # fmt: skip
    """Phi = I + F dt + (F dt)^2 / 2 and Q_d = Q dt + (F Q + Q F^T) dt^2 / 2, Q = diag(q_diag)
    the continuous noise of the error state (G Q_c G^T); work (n, n) scratch."""
    n = f_mat.shape[0]
    _sparse_left(f_mat, f_mat, work)
    h = 0.5 * dt * dt
    for i in range(n):
        for j in range(n):
            phi[i, j] = f_mat[i, j] * dt + work[i, j] * h
            q_d[i, j] = (f_mat[i, j] * q_diag[j] + q_diag[i] * f_mat[j, i]) * h
        phi[i, i] += 1.0
        q_d[i, i] += q_diag[i] * dt


@njit(cache=True, error_model="numpy")
def mechanise(x: np.ndarray, u: np.ndarray, params: np.ndarray) -> None:
    """The nominal state x (16,) at t + dt from x at t and the reading u (6,) of t, held
    (module docstring); in place."""
    dt, g = params[P_DT], params[P_G]
    rbs = np.empty((3, 3))
    _mat3(params, P_RBS, rbs)
    fb = np.zeros(3)
    wb = np.zeros(3)
    for i in range(3):
        for j in range(3):
            fb[i] += rbs[i, j] * (u[j] - x[10 + j])
            wb[i] += rbs[i, j] * (u[3 + j] - x[13 + j])
    dq = np.empty(4)
    qm = np.empty(4)
    quat_exp(0.5 * dt * wb[0], 0.5 * dt * wb[1], 0.5 * dt * wb[2], dq)
    quat_mul(x[6:10], dq, qm)
    r = np.empty((3, 3))
    rotation_from_quaternion(qm, r)
    for i in range(3):
        a = r[i, 0] * fb[0] + r[i, 1] * fb[1] + r[i, 2] * fb[2]
        if i == 2:
            a += g
        x[i] += x[3 + i] * dt + 0.5 * a * dt * dt
        x[3 + i] += a * dt
    quat_exp(dt * wb[0], dt * wb[1], dt * wb[2], dq)
    quat_mul(x[6:10], dq, qm)
    nq = math.sqrt(qm[0] ** 2 + qm[1] ** 2 + qm[2] ** 2 + qm[3] ** 2)
    for i in range(4):
        x[6 + i] = qm[i] / nq


@njit(cache=True, error_model="numpy")
def predict(
    x: np.ndarray, p: np.ndarray, u: np.ndarray, params: np.ndarray, q_diag: np.ndarray,
    w1: np.ndarray, w2: np.ndarray, w3: np.ndarray, w4: np.ndarray,
) -> None:  # fmt: skip
    """One IMU step: x (16,) and P (15, 15) from t to t + dt with the reading u (6,) of t;
    in place. w1..w4 (15, 15) scratch."""
    error_dynamics(x, u, params, w1)
    discretise(w1, q_diag, params[P_DT], w2, w3, w4)
    _sandwich(w2, p, w4, w1)
    for i in range(N_ERROR):
        for j in range(N_ERROR):
            p[i, j] = w1[i, j] + w3[i, j]
    _symmetrise(p)
    mechanise(x, u, params)


# ------------------------------------------------------------------------------- measure
@njit(cache=True, error_model="numpy")
def _rot_cross(r: np.ndarray, lv: np.ndarray, out: np.ndarray) -> None:
    """out = R S(l) (3, 3), S(l) the cross-product matrix of kinematics.skew3."""
    s = skew3(lv[0], lv[1], lv[2])
    for i in range(3):
        for j in range(3):
            out[i, j] = r[i, 0] * s[0][j] + r[i, 1] * s[1][j] + r[i, 2] * s[2][j]


@njit(cache=True, error_model="numpy")
def measure(
    kind: int, x: np.ndarray, u: np.ndarray, aux: np.ndarray, params: np.ndarray,
    z_hat: np.ndarray, h_mat: np.ndarray, r_mat: np.ndarray,
) -> int:  # fmt: skip
    """The predicted reading z_hat (m,), its Jacobian H (m, 15) with respect to the error
    state and its noise covariance R (m, m) for an aiding ``kind`` (``KINDS``) at nominal
    state x; u (6,) is the IMU reading of the instant (the DVL's lever arm needs the rate),
    aux (3,) the USBL transceiver's NED position. Returns m; z_hat (3,), H (3, 15) and
    R (3, 3) are written in their first m rows. docs/estimation.md gives each h and H."""
    r = np.empty((3, 3))
    rotation_from_quaternion(x[6:10], r)
    _zero2(h_mat)
    _zero2(r_mat)
    scale = params[P_R_SCALE]
    lv = np.empty(3)
    rl = np.empty((3, 3))
    if kind == KIND_DVL:
        # z = R_ds^T (R^T v + omega_b x l)
        rbs = np.empty((3, 3))
        rds = np.empty((3, 3))
        _mat3(params, P_RBS, rbs)
        _mat3(params, P_RBS_DVL, rds)
        for i in range(3):
            lv[i] = params[P_L_DVL + i]
        wb = np.zeros(3)
        vb = np.zeros(3)
        for i in range(3):
            for j in range(3):
                wb[i] += rbs[i, j] * (u[3 + j] - x[13 + j])
                vb[i] += r[j, i] * x[3 + j]
        vp = np.empty(3)
        vp[0] = vb[0] + wb[1] * lv[2] - wb[2] * lv[1]
        vp[1] = vb[1] + wb[2] * lv[0] - wb[0] * lv[2]
        vp[2] = vb[2] + wb[0] * lv[1] - wb[1] * lv[0]
        # body-frame blocks: dv -> R^T, dtheta -> [R^T v]x, db_g -> [l]x R_bs
        blk = np.zeros((3, 15))
        for i in range(3):
            for j in range(3):
                blk[i, 3 + j] = r[j, i]
        blk[0, 7], blk[0, 8] = -vb[2], vb[1]
        blk[1, 6], blk[1, 8] = vb[2], -vb[0]
        blk[2, 6], blk[2, 7] = -vb[1], vb[0]
        lx = np.empty((3, 3))
        lx[0, 0], lx[0, 1], lx[0, 2] = 0.0, -lv[2], lv[1]
        lx[1, 0], lx[1, 1], lx[1, 2] = lv[2], 0.0, -lv[0]
        lx[2, 0], lx[2, 1], lx[2, 2] = -lv[1], lv[0], 0.0
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += lx[i, k] * rbs[k, j]
                blk[i, 12 + j] = acc
        for i in range(3):
            z_hat[i] = rds[0, i] * vp[0] + rds[1, i] * vp[1] + rds[2, i] * vp[2]
            for c in range(15):
                h_mat[i, c] = rds[0, i] * blk[0, c] + rds[1, i] * blk[1, c] + rds[2, i] * blk[2, c]
            for j in range(3):
                r_mat[i, j] = scale * params[P_R_DVL + 3 * i + j]
        return 3
    if kind == KIND_DEPTH:
        # z = p_z + (R l)_z ; dtheta -> -(R [l]x)_z
        for i in range(3):
            lv[i] = params[P_L_P + i]
        _rot_cross(r, lv, rl)
        z_hat[0] = x[2] + r[2, 0] * lv[0] + r[2, 1] * lv[1] + r[2, 2] * lv[2]
        h_mat[0, 2] = 1.0
        for j in range(3):
            h_mat[0, 6 + j] = -rl[2, j]
        r_mat[0, 0] = scale * params[P_R_DEPTH]
        return 1
    if kind == KIND_HEADING:
        # z = atan2(R_10, R_00)
        n2 = r[0, 0] * r[0, 0] + r[1, 0] * r[1, 0]
        z_hat[0] = math.atan2(r[1, 0], r[0, 0])
        h_mat[0, 7] = (r[1, 0] * r[0, 2] - r[0, 0] * r[1, 2]) / n2
        h_mat[0, 8] = (r[0, 0] * r[1, 1] - r[1, 0] * r[0, 1]) / n2
        r_mat[0, 0] = scale * params[P_R_HEADING]
        return 1
    # USBL, GNSS: z = p + R l ; dtheta -> -R [l]x
    base = P_L_USBL if kind == KIND_USBL else P_L_GNSS
    for i in range(3):
        lv[i] = params[base + i]
    _rot_cross(r, lv, rl)
    d2 = 0.0
    for i in range(3):
        z_hat[i] = x[i] + r[i, 0] * lv[0] + r[i, 1] * lv[1] + r[i, 2] * lv[2]
        h_mat[i, i] = 1.0
        for j in range(3):
            h_mat[i, 6 + j] = -rl[i, j]
        d2 += (z_hat[i] - aux[i]) ** 2
    if kind == KIND_USBL:
        s = params[P_USBL_A] + params[P_USBL_B] * math.sqrt(d2)
        for i in range(3):
            r_mat[i, i] = scale * s * s
    else:
        r_mat[0, 0] = scale * params[P_R_GH]
        r_mat[1, 1] = scale * params[P_R_GH]
        r_mat[2, 2] = scale * params[P_R_GV]
    return 3


@njit(cache=True, error_model="numpy")
def _inverse_small(s: np.ndarray, m: int, out: np.ndarray) -> None:
    """out = s^-1 for m = 1 or 3 (adjugate)."""
    if m == 1:
        out[0, 0] = 1.0 / s[0, 0]
        return
    a, b, c = s[0, 0], s[0, 1], s[0, 2]
    d, e, f = s[1, 0], s[1, 1], s[1, 2]
    g, h, i = s[2, 0], s[2, 1], s[2, 2]
    c00 = e * i - f * h
    c01 = f * g - d * i
    c02 = d * h - e * g
    det = a * c00 + b * c01 + c * c02
    out[0, 0], out[1, 0], out[2, 0] = c00 / det, c01 / det, c02 / det
    out[0, 1] = (c * h - b * i) / det
    out[1, 1] = (a * i - c * g) / det
    out[2, 1] = (b * g - a * h) / det
    out[0, 2] = (b * f - c * e) / det
    out[1, 2] = (c * d - a * f) / det
    out[2, 2] = (a * e - b * d) / det


@njit(cache=True, error_model="numpy")
def kalman_update(
    p: np.ndarray, y: np.ndarray, h_mat: np.ndarray, r_mat: np.ndarray, m: int,
    threshold: float, dx: np.ndarray, w1: np.ndarray, w2: np.ndarray,
) -> tuple[bool, float]:  # fmt: skip
    """The Kalman update of the error state (prior dx = 0) for the innovation y (m,):
    S = H P H^T + R, NIS = y^T S^-1 y; when NIS <= threshold, K = P H^T S^-1, dx = K y and
    P <- (I - K H) P (I - K H)^T + K R K^T (Joseph form), symmetrised; otherwise P and dx
    are left (dx = 0). Returns (accepted, NIS). w1, w2 (15, 15) scratch."""
    n = p.shape[0]
    pht = np.empty((n, 3))
    kk = np.empty((n, 3))
    s = np.empty((3, 3))
    si = np.empty((3, 3))
    for i in range(n):
        for a in range(m):
            acc = 0.0
            for c in range(n):
                acc += p[i, c] * h_mat[a, c]
            pht[i, a] = acc
    for a in range(m):
        for b in range(m):
            acc = r_mat[a, b]
            for c in range(n):
                acc += h_mat[a, c] * pht[c, b]
            s[a, b] = acc
    _inverse_small(s, m, si)
    nis = 0.0
    for a in range(m):
        for b in range(m):
            nis += y[a] * si[a, b] * y[b]
    for i in range(n):
        dx[i] = 0.0
    if not nis <= threshold:
        return False, nis
    for i in range(n):
        for a in range(m):
            acc = 0.0
            for b in range(m):
                acc += pht[i, b] * si[b, a]
            kk[i, a] = acc
        for a in range(m):
            dx[i] += kk[i, a] * y[a]
    # Joseph form (I - K H) P (I - K H)^T + K R K^T, evaluated in factors: with
    # H P = (P H^T)^T, T = P - K (H P); T (I - K H)^T = T - (T H^T) K^T
    for i in range(n):
        for j in range(n):
            acc = p[i, j]
            for a in range(m):
                acc -= kk[i, a] * pht[j, a]
            w1[i, j] = acc
    th = pht  # P H^T is no longer needed
    for i in range(n):
        for a in range(m):
            acc = 0.0
            for c in range(n):
                hac = h_mat[a, c]
                if hac != 0.0:
                    acc += w1[i, c] * hac
            th[i, a] = acc
    for i in range(n):
        for a in range(m):
            acc = 0.0
            for b in range(m):
                acc += kk[i, b] * r_mat[b, a]
            w2[i, a] = acc
    for i in range(n):
        for j in range(n):
            acc = w1[i, j]
            for a in range(m):
                acc += (w2[i, a] - th[i, a]) * kk[j, a]
            p[i, j] = acc
    _symmetrise(p)
    return True, nis


@njit(cache=True, error_model="numpy")
def inject(x: np.ndarray, p: np.ndarray, dx: np.ndarray) -> None:
    """x <- x (+) dx and the reset P <- G P G^T, G = I - [dtheta / 2]x on the attitude block
    (Sola 2017, section 6: injection and reset); in place."""
    for i in range(6):
        x[i] += dx[i]
    for i in range(6):
        x[10 + i] += dx[9 + i]
    dq = np.empty(4)
    qn = np.empty(4)
    quat_exp(dx[6], dx[7], dx[8], dq)
    quat_mul(x[6:10], dq, qn)
    nq = math.sqrt(qn[0] ** 2 + qn[1] ** 2 + qn[2] ** 2 + qn[3] ** 2)
    for i in range(4):
        x[6 + i] = qn[i] / nq
    ax, ay, az = 0.5 * dx[6], 0.5 * dx[7], 0.5 * dx[8]
    g = np.empty((3, 3))
    g[0, 0], g[0, 1], g[0, 2] = 1.0, az, -ay
    g[1, 0], g[1, 1], g[1, 2] = -az, 1.0, ax
    g[2, 0], g[2, 1], g[2, 2] = ay, -ax, 1.0
    n = p.shape[0]
    rows = np.empty((3, n))
    for i in range(3):
        for j in range(n):
            rows[i, j] = g[i, 0] * p[6, j] + g[i, 1] * p[7, j] + g[i, 2] * p[8, j]
    for i in range(3):
        for j in range(n):
            p[6 + i, j] = rows[i, j]
    cols = np.empty((n, 3))
    for i in range(n):
        for j in range(3):
            cols[i, j] = p[i, 6] * g[j, 0] + p[i, 7] * g[j, 1] + p[i, 8] * g[j, 2]
    for i in range(n):
        for j in range(3):
            p[i, 6 + j] = cols[i, j]
    _symmetrise(p)


# ---------------------------------------------------------------------------------- run
@njit(cache=True, error_model="numpy")
def _updates_at(
    step: int, known: int, x: np.ndarray, p: np.ndarray, u: np.ndarray, params: np.ndarray,
    mz: np.ndarray, maux: np.ndarray, mkind: np.ndarray, mdeliver: np.ndarray,
    applicable: np.ndarray, first: np.ndarray, innov: np.ndarray, nis: np.ndarray,
    status: np.ndarray, z_hat: np.ndarray, h_mat: np.ndarray, r_mat: np.ndarray,
    y: np.ndarray, dx: np.ndarray, w1: np.ndarray, w2: np.ndarray,
) -> None:  # fmt: skip
    """Apply, in their canonical order, the readings stamped at ``step`` that are delivered
    by IMU instant ``known``."""
    for i in range(first[step], first[step + 1]):
        if not applicable[i] or mdeliver[i] > known:
            continue
        kind = mkind[i]
        m = measure(kind, x, u, maux[i], params, z_hat, h_mat, r_mat)
        for a in range(m):
            y[a] = mz[i, a] - z_hat[a]
        if kind == KIND_HEADING:
            two_pi = 2.0 * math.pi
            y[0] = (y[0] + math.pi) - two_pi * math.floor((y[0] + math.pi) / two_pi) - math.pi
        thr = params[P_THR1] if m == 1 else params[P_THR3]
        ok, e = kalman_update(p, y, h_mat, r_mat, m, thr, dx, w1, w2)
        for a in range(m):
            innov[i, a] = y[a]
        nis[i] = e
        if ok:
            status[i] = ACCEPTED
            inject(x, p, dx)
        else:
            status[i] = REJECTED


@njit(cache=True, error_model="numpy")
def eskf_block(
    params: np.ndarray, imu: np.ndarray, k0: int, k1: int, x: np.ndarray, p: np.ndarray,
    bx: np.ndarray, bp: np.ndarray, mz: np.ndarray, maux: np.ndarray, mkind: np.ndarray,
    mdeliver: np.ndarray, applicable: np.ndarray, first: np.ndarray, w0: int,
    rollback: np.ndarray, skip: int, out_x: np.ndarray, out_p: np.ndarray, out0: int,
    innov: np.ndarray, nis: np.ndarray, status: np.ndarray,
) -> None:  # fmt: skip
    """The filter over the IMU steps ``k0 <= k < k1``, its state (x, P) and its history
    (bx, bp: ``history`` rows, step k at row k % history) carried in place between calls:
    :func:`eskf_run` is one call over a whole record, the closed loop one call per sample
    period (:mod:`auvtrack.sim.sensing_loop`); the steps, and so the bits, are the same
    however the record is split.

    Steps are global (0 at the record's start). ``imu`` holds the reading of step m at row
    m % len(imu) for every step the call may replay; ``first`` is indexed by step - ``w0``
    (the first step the readings given may be stamped at), ``rollback`` by k - k0; the
    estimate after the updates of step k is written to row k // skip - ``out0`` of
    ``out_x``, ``out_p`` when k % skip == 0. The other arguments are those of
    :func:`eskf_run`."""
    history = bx.shape[0]
    n_imu = imu.shape[0]
    q_diag = np.zeros(N_ERROR)
    for i in range(3):
        q_diag[3 + i] = params[P_NA2]
        q_diag[6 + i] = params[P_NG2]
        q_diag[9 + i] = params[P_QBA]
        q_diag[12 + i] = params[P_QBG]
    w1 = np.empty((N_ERROR, N_ERROR))
    w2 = np.empty((N_ERROR, N_ERROR))
    w3 = np.empty((N_ERROR, N_ERROR))
    w4 = np.empty((N_ERROR, N_ERROR))
    z_hat = np.empty(3)
    h_mat = np.empty((3, N_ERROR))
    r_mat = np.empty((3, 3))
    y = np.empty(3)
    dx = np.empty(N_ERROR)
    for k in range(k0, k1):
        if k > 0:
            predict(x, p, imu[(k - 1) % n_imu], params, q_diag, w1, w2, w3, w4)
        _save(x, p, bx, bp, k % history)
        j = rollback[k - k0]
        if j < k:
            _load(x, p, bx, bp, j % history)
            for m in range(j, k):
                _updates_at(m - w0, k, x, p, imu[m % n_imu], params, mz, maux, mkind,
                            mdeliver, applicable, first, innov, nis, status, z_hat, h_mat,
                            r_mat, y, dx, w1, w2)  # fmt: skip
                predict(x, p, imu[m % n_imu], params, q_diag, w1, w2, w3, w4)
                _save(x, p, bx, bp, (m + 1) % history)
        _updates_at(k - w0, k, x, p, imu[k % n_imu], params, mz, maux, mkind, mdeliver,
                    applicable, first, innov, nis, status, z_hat, h_mat, r_mat, y, dx, w1,
                    w2)  # fmt: skip
        if k % skip == 0:
            _save(x, p, out_x, out_p, k // skip - out0)


@njit(cache=True, error_model="numpy")
def eskf_run(
    params: np.ndarray, imu: np.ndarray, x0: np.ndarray, p0: np.ndarray, mz: np.ndarray,
    maux: np.ndarray, mkind: np.ndarray, mdeliver: np.ndarray, applicable: np.ndarray,
    first: np.ndarray, rollback: np.ndarray, history: int, skip: int, out_x: np.ndarray,
    out_p: np.ndarray, innov: np.ndarray, nis: np.ndarray, status: np.ndarray,
) -> None:  # fmt: skip
    """The filter over an IMU record (:func:`eskf_block` over all its steps).

    Parameters
    ----------
    params : (N_PARAMS,) float
        Packed by :class:`Eskf`.
    imu : (n, 6) float
        f_s [m/s^2] and omega_s [rad/s], sensor frame, at t_k = t_0 + k dt.
    x0 : (16,) float
        Nominal state at t_0.
    p0 : (15, 15) float
        Its error covariance.
    mz, maux : (M, 3) float
        The aiding readings (first KIND_DIM[kind] columns) and the USBL transceiver's
        position, sorted by (stamp step, kind, record order): ``first[k]`` (n + 1,) is the
        first reading stamped at step k or later.
    mkind, mdeliver : (M,) int
        Kind of each reading and the first IMU step at or after its delivery.
    applicable : (M,) bool
        False for readings that are invalid, late or outside the record.
    rollback : (n,) int
        The earliest stamp step of the readings delivered at step k (k where none is
        delayed): the filter goes back there and replays the steps to k.
    history : int
        Steps kept for the replay (> every delivery step minus stamp step).
    skip : int
        Output every ``skip`` IMU steps.
    out_x, out_p : (n_out, 16), (n_out, 15, 15) float
        Receive the estimate after the updates of each output step.
    innov, nis, status : (M, 3) float, (M,) float, (M,) int
        Receive each applicable reading's innovation, NIS and status (ACCEPTED/REJECTED).
    """
    x = np.empty(N_NOMINAL)
    p = np.empty((N_ERROR, N_ERROR))
    for i in range(N_NOMINAL):
        x[i] = x0[i]
    for i in range(N_ERROR):
        for j in range(N_ERROR):
            p[i, j] = p0[i, j]
    bx = np.empty((history, N_NOMINAL))
    bp = np.empty((history, N_ERROR, N_ERROR))
    eskf_block(params, imu, 0, imu.shape[0], x, p, bx, bp, mz, maux, mkind, mdeliver,
               applicable, first, 0, rollback, skip, out_x, out_p, 0, innov, nis,
               status)  # fmt: skip


# ------------------------------------------------------------------------- python side
def quaternion_from_euler(rpy: np.ndarray) -> np.ndarray:
    """q_nb (..., 4), scalar first, of R_nb = Rz(psi) Ry(theta) Rx(phi); rpy (..., 3) [rad]."""
    rpy = np.asarray(rpy, dtype=np.float64)
    h = 0.5 * rpy
    cr, sr = np.cos(h[..., 0]), np.sin(h[..., 0])
    cp, sp = np.cos(h[..., 1]), np.sin(h[..., 1])
    cy, sy = np.cos(h[..., 2]), np.sin(h[..., 2])
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def euler_from_quaternion(q: np.ndarray) -> np.ndarray:
    """(phi, theta, psi) (..., 3) [rad] of q_nb (..., 4), scalar first."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = np.arcsin(np.clip(2.0 * (w * y - x * z), -1.0, 1.0))
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([phi, theta, psi], axis=-1)


def nominal_state(
    p_n: np.ndarray | tuple[float, float, float],
    v_n: np.ndarray | tuple[float, float, float],
    rpy: np.ndarray | tuple[float, float, float],
    b_a: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
    b_g: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """The nominal state (16,) from the IMU's NED position [m] and velocity [m/s], the body
    attitude (phi, theta, psi) [rad] and the biases (sensor frame)."""
    return np.concatenate(
        [np.asarray(a, dtype=np.float64).reshape(3) for a in (p_n, v_n)]
        + [quaternion_from_euler(np.asarray(rpy, dtype=np.float64).reshape(3))]
        + [np.asarray(a, dtype=np.float64).reshape(3) for a in (b_a, b_g)]
    )


def _rotation(rpy_deg: tuple[float, float, float]) -> np.ndarray:
    r = np.empty((3, 3))
    rotation_nb(*(math.radians(a) for a in rpy_deg), r)
    return r


def pack_params(
    spec: EskfSpec, imu: ImuSpec, dvl: DvlSpec | None = None,
    pressure: PressureSpec | None = None, compass: CompassSpec | None = None,
    usbl: UsblSpec | None = None, gnss: GnssSpec | None = None,
) -> np.ndarray:  # fmt: skip
    """The kernel's parameter vector (``N_PARAMS``,): Q from the IMU's file, each R from its
    sensor's file (docs/estimation.md, "Noise"), lever arms relative to the IMU's origin."""
    p = np.zeros(N_PARAMS)
    p[P_DT] = 1.0 / imu.rate_hz
    p[P_G] = spec.gravity
    p[P_RBS : P_RBS + 9] = _rotation(imu.mount.rpy_deg).ravel()
    qs = spec.process_noise_scale
    acc, gyr = imu.accelerometer, imu.gyroscope
    p[P_NA2] = qs * acc.noise_density**2
    p[P_NG2] = qs * gyr.noise_density**2
    p[P_QBA] = qs * (acc.random_walk**2 + 2.0 * acc.bias_sigma**2 / acc.bias_time)
    p[P_QBG] = qs * (gyr.random_walk**2 + 2.0 * gyr.bias_sigma**2 / gyr.bias_time)
    r_imu = np.asarray(imu.mount.lever_arm_b)
    p[P_R_SCALE] = spec.measurement_noise_scale
    if dvl is not None:
        p[P_L_DVL : P_L_DVL + 3] = np.asarray(dvl.mount.lever_arm_b) - r_imu
        p[P_RBS_DVL : P_RBS_DVL + 9] = _rotation(dvl.mount.rpy_deg).ravel()
        b = beam_matrix(dvl)
        p[P_R_DVL : P_R_DVL + 9] = (dvl.beam_noise**2 * np.linalg.inv(b.T @ b)).ravel()
    if pressure is not None:
        p[P_L_P : P_L_P + 3] = np.asarray(pressure.mount.lever_arm_b) - r_imu
        rho_g = pressure.water_density * spec.gravity
        p[P_R_DEPTH] = (pressure.noise**2 + pressure.resolution**2 / 12.0) / rho_g**2
    if compass is not None:
        p[P_R_HEADING] = math.radians(compass.noise_deg) ** 2 + (
            math.radians(compass.resolution_deg) ** 2 / 12.0
        )
    if usbl is not None:
        p[P_L_USBL : P_L_USBL + 3] = np.asarray(usbl.mount.lever_arm_b) - r_imu
        p[P_USBL_A] = usbl.sigma_floor
        p[P_USBL_B] = usbl.sigma_slant_fraction
    if gnss is not None:
        p[P_L_GNSS : P_L_GNSS + 3] = np.asarray(gnss.mount.lever_arm_b) - r_imu
        p[P_R_GH] = gnss.sigma_horizontal**2
        p[P_R_GV] = gnss.sigma_vertical**2
    prob = spec.gate_probability
    p[P_THR1] = math.inf if prob == 1.0 else float(chi2.ppf(prob, 1))
    p[P_THR3] = math.inf if prob == 1.0 else float(chi2.ppf(prob, 3))
    return p


@dataclass(frozen=True)
class UpdateRecord:
    """The filter's view of one aiding sensor's readings (one row per reading of its
    record): t, t_delivered (n,) [s]; innovation (n, m) (z - h(x), the heading's wrapped to
    [-pi, pi); NaN where not applied); nis (n,) (NaN where not applied); status (n,) int
    (``STATUS_NAMES``)."""

    t: np.ndarray
    t_delivered: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    status: np.ndarray

    def counts(self) -> dict[str, int]:
        """Readings by status name."""
        return {name: int(np.sum(self.status == s)) for s, name in STATUS_NAMES.items()}


@dataclass(frozen=True)
class FilterOutput:
    """The estimate at the output instants and every aiding reading's outcome.

    Attributes
    ----------
    t : (n_out,) float
        Output instants [s] (every ``skip``-th IMU instant).
    x : (n_out, 16) float
        Nominal state after the updates of the instant (``NOMINAL_NAMES``), of the IMU's
        origin: what the filter knew then (a fix delivered later does not change it).
    P : (n_out, 15, 15) float
        Error covariance (``ERROR_NAMES``).
    updates : dict[str, UpdateRecord]
        By aiding kind (``KINDS``), for the kinds given.
    lever_arm_imu_b : (3,) float
        The IMU's origin relative to the body origin O, body frame [m].
    """

    t: np.ndarray
    x: np.ndarray
    P: np.ndarray
    updates: dict[str, UpdateRecord]
    lever_arm_imu_b: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def p_n(self) -> np.ndarray:
        return self.x[:, 0:3]

    @property
    def v_n(self) -> np.ndarray:
        return self.x[:, 3:6]

    @property
    def q_nb(self) -> np.ndarray:
        return self.x[:, 6:10]

    @property
    def rpy(self) -> np.ndarray:
        """(phi, theta, psi) (n_out, 3) [rad]."""
        return euler_from_quaternion(self.q_nb)

    @property
    def b_a(self) -> np.ndarray:
        return self.x[:, 10:13]

    @property
    def b_g(self) -> np.ndarray:
        return self.x[:, 13:16]

    @property
    def sigma(self) -> np.ndarray:
        """Standard deviations of the error state (n_out, 15)."""
        return np.sqrt(np.diagonal(self.P, axis1=1, axis2=2))

    def position_of(self, r_b: np.ndarray | tuple[float, float, float]) -> np.ndarray:
        """NED position (n_out, 3) [m] of the body point at r_b (body frame, from O)."""
        lv = np.asarray(r_b, dtype=np.float64) - self.lever_arm_imu_b
        r = np.empty((3, 3))
        out = np.empty((self.x.shape[0], 3))
        for k in range(self.x.shape[0]):
            rotation_from_quaternion(self.x[k, 6:10], r)
            out[k] = self.x[k, 0:3] + r @ lv
        return out

    def counts(self) -> dict[str, dict[str, int]]:
        """Readings by aiding kind and status (gate rejections are ``"rejected"``)."""
        return {kind: rec.counts() for kind, rec in self.updates.items()}


def error_state(
    out: FilterOutput, p_n: np.ndarray, v_n: np.ndarray, rpy: np.ndarray, b_a: np.ndarray,
    b_g: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """The true error state (n_out, 15) of the estimate, truth (+) estimate^-1: dp, dv,
    dtheta = Log(R^T R_true) (body axes), db_a, db_g; the truth at the output instants
    (n_out, 3) each, of the IMU's origin (position, velocity), biases in the sensor
    frame."""
    q_true = quaternion_from_euler(rpy)
    q = out.q_nb
    # dq = q^-1 (x) q_true
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    w = (conj[:, 0] * q_true[:, 0] - conj[:, 1] * q_true[:, 1]
         - conj[:, 2] * q_true[:, 2] - conj[:, 3] * q_true[:, 3])  # fmt: skip
    v = (
        conj[:, 0:1] * q_true[:, 1:4]
        + q_true[:, 0:1] * conj[:, 1:4]
        + np.cross(conj[:, 1:4], q_true[:, 1:4])
    )
    sign = np.where(w < 0.0, -1.0, 1.0)
    w, v = w * sign, v * sign[:, None]
    s = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(s, w)
    factor = np.where(s > 1e-15, angle / np.where(s > 1e-15, s, 1.0), 2.0)
    dtheta = v * factor[:, None]
    return np.hstack([p_n - out.p_n, v_n - out.v_n, dtheta, b_a - out.b_a, b_g - out.b_g])


def nees(out: FilterOutput, err: np.ndarray) -> np.ndarray:
    """NEES e^T P^-1 e (n_out,) of the true error state ``err`` (n_out, 15)
    (:func:`error_state`)."""
    sol = np.linalg.solve(out.P, err[:, :, None])[:, :, 0]
    return np.einsum("ki,ki->k", err, sol)


_AidRecord = DvlRecord | PressureRecord | CompassRecord | UsblRecord | GnssRecord


@dataclass(frozen=True)
class Eskf:
    """The filter ready to run: its settings, the sensors' specs it models and the packed
    parameters (description, no state)."""

    spec: EskfSpec
    imu: ImuSpec
    dvl: DvlSpec | None
    pressure: PressureSpec | None
    compass: CompassSpec | None
    usbl: UsblSpec | None
    gnss: GnssSpec | None
    params: np.ndarray
    skip: int
    history: int

    @classmethod
    def from_specs(
        cls, spec: EskfSpec, imu: ImuSpec, *, dvl: DvlSpec | None = None,
        pressure: PressureSpec | None = None, compass: CompassSpec | None = None,
        usbl: UsblSpec | None = None, gnss: GnssSpec | None = None,
    ) -> Eskf:  # fmt: skip
        """Raises ConfigError (key ``rate_hz``) when the IMU's rate is not an integer
        multiple of the filter's output rate."""
        ratio = imu.rate_hz / spec.rate_hz
        skip = round(ratio)
        if skip < 1 or abs(ratio - skip) > 1e-9 * ratio:
            raise ConfigError(
                f"the IMU's rate ({imu.rate_hz} Hz) must be an integer multiple of the "
                "filter's output rate",
                key="rate_hz",
                value=spec.rate_hz,
            )
        history = math.ceil(spec.history_s * imu.rate_hz - 1e-9) + 1
        params = pack_params(spec, imu, dvl, pressure, compass, usbl, gnss)
        return cls(spec, imu, dvl, pressure, compass, usbl, gnss, params, skip, history)

    def initial_covariance(self) -> np.ndarray:
        """P0 (15, 15) of ``spec.initial``."""
        s = self.spec.initial
        rp, yaw = math.radians(s.roll_pitch_deg), math.radians(s.yaw_deg)
        sig = [s.position] * 3 + [s.velocity] * 3 + [rp, rp, yaw]
        sig += [s.accel_bias] * 3 + [s.gyro_bias] * 3
        return np.diag(np.square(sig))


def _vector(value: object, shape: tuple[int, ...], key: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("must be an array of numbers", key=key, value=value) from None
    if arr.shape != shape:
        raise ConfigError(f"must have shape {shape}, got {arr.shape}", key=key, value=value)
    if not np.all(np.isfinite(arr)):
        raise ConfigError("must be finite", key=key, value=value)
    return arr


def _aid_rows(kind: str, rec: _AidRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows (n, 3) with zeros where not valid, valid (n,), the raw readings) of a record."""
    if kind == "dvl" and isinstance(rec, DvlRecord):
        z, valid = rec.v_s, rec.valid
    elif kind == "depth" and isinstance(rec, PressureRecord):
        z, valid = rec.depth[:, None], np.isfinite(rec.depth)
    elif kind == "heading" and isinstance(rec, CompassRecord):
        z, valid = rec.heading[:, None], np.isfinite(rec.heading)
    elif kind in ("usbl", "gnss") and isinstance(rec, UsblRecord | GnssRecord):
        z, valid = rec.fix_n, rec.valid
    else:
        raise ConfigError(
            f"the {kind} aiding takes a {_RECORD_OF[kind]}, got {type(rec).__name__}", key=kind
        )
    rows = np.zeros((len(rec.t), 3))
    rows[:, : z.shape[1]] = np.where(np.asarray(valid)[:, None], z, 0.0)
    return rows, np.asarray(valid, dtype=bool), np.asarray(z)


_RECORD_OF = {
    "dvl": "DvlRecord",
    "depth": "PressureRecord",
    "heading": "CompassRecord",
    "usbl": "UsblRecord",
    "gnss": "GnssRecord",
}


def run_filter(
    eskf: Eskf,
    imu: ImuRecord,
    x0: np.ndarray,
    *,
    P0: np.ndarray | None = None,
    dvl: DvlRecord | None = None,
    depth: PressureRecord | None = None,
    heading: CompassRecord | None = None,
    usbl: UsblRecord | None = None,
    gnss: GnssRecord | None = None,
    transceiver_n: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> FilterOutput:
    """Run the filter over an IMU record and the aiding records.

    A reading stamped t is applied at the IMU instant at or before t (within 1e-6 of a
    step); one delivered later (t_delivered > t) is applied when delivered, by going back
    to its stamp and replaying the IMU steps since (exact, within ``history_s``).

    Parameters
    ----------
    eskf : Eskf
        The filter; it must model every sensor whose record is given.
    imu : ImuRecord
        At the rate of ``eskf.imu``; t (n,) [s].
    x0 : (16,) float
        Nominal state at imu.t[0] (:func:`nominal_state`); its quaternion is normalised.
    P0 : (15, 15) float, optional
        Symmetric positive definite; default ``eskf.initial_covariance()``.
    dvl, depth, heading, usbl, gnss : records, optional
        ``DvlRecord``, ``PressureRecord``, ``CompassRecord``, ``UsblRecord``, ``GnssRecord``.
    transceiver_n : (3,) or (n_usbl, 3) float
        NED position of the USBL transceiver [m] (its range sets the fix's noise).

    Raises
    ------
    ConfigError
        For a wrong shape or non-finite x0, P0, IMU reading or transceiver position, a P0
        that is not symmetric positive definite, an IMU record at another rate than the
        filter's IMU, or a record of a sensor the filter does not model (naming the key).
    """
    t = np.asarray(imu.t, dtype=np.float64)
    u = np.ascontiguousarray(np.hstack([imu.f_s, imu.omega_s]), dtype=np.float64)
    n = t.shape[0]
    if n == 0 or u.shape != (n, 6) or not np.all(np.isfinite(u)):
        raise ConfigError(
            "the IMU record must hold at least one finite reading of 6 values per instant",
            key="imu",
            value=u.shape,
        )
    dt = eskf.params[P_DT]
    if n > 1 and not np.allclose(np.diff(t), dt, rtol=1e-9, atol=0.0):
        raise ConfigError(
            f"the IMU record's spacing must be 1 / rate_hz = {dt} s of the filter's IMU",
            key="imu.t",
            value=float(np.diff(t)[0]),
        )
    x = _vector(x0, (N_NOMINAL,), "x0")
    qn = np.linalg.norm(x[6:10])
    if abs(qn - 1.0) > 1e-6:
        raise ConfigError("the quaternion x0[6:10] must have unit norm", key="x0", value=qn)
    x[6:10] /= qn
    p0 = eskf.initial_covariance() if P0 is None else _vector(P0, (N_ERROR, N_ERROR), "P0")
    if not np.allclose(p0, p0.T, rtol=0.0, atol=1e-12 * np.abs(p0).max()):
        raise ConfigError("P0 must be symmetric", key="P0")
    try:
        np.linalg.cholesky(p0)
    except np.linalg.LinAlgError:
        raise ConfigError("P0 must be positive definite", key="P0") from None

    given = {"dvl": dvl, "depth": depth, "heading": heading, "usbl": usbl, "gnss": gnss}
    models = {
        "dvl": eskf.dvl,
        "depth": eskf.pressure,
        "heading": eskf.compass,
        "usbl": eskf.usbl,
        "gnss": eskf.gnss,
    }
    parts = []
    for kind_id, kind in enumerate(KINDS):
        rec = given[kind]
        if rec is None:
            continue
        if models[kind] is None:
            raise ConfigError(
                f"a {kind} record was given but the filter models no {kind} sensor "
                "(Eskf.from_specs)",
                key=kind,
            )
        rows, valid, _ = _aid_rows(kind, rec)
        m = len(rec.t)
        aux = np.zeros((m, 3))
        if kind == "usbl":
            try:
                aux[:] = np.broadcast_to(np.asarray(transceiver_n, dtype=np.float64), (m, 3))
            except ValueError:
                raise ConfigError(
                    "the transceiver position is 3 NED coordinates [m], or one row per fix",
                    key="transceiver_n",
                    value=np.shape(transceiver_n),
                ) from None
            if not np.all(np.isfinite(aux)):
                raise ConfigError("must be finite", key="transceiver_n", value=transceiver_n)
        ts = np.asarray(rec.t, dtype=np.float64)
        td = np.asarray(rec.t_delivered, dtype=np.float64)
        stamp = np.floor((ts - t[0]) / dt + 1e-6).astype(np.int64)
        deliver = np.ceil((td - t[0]) / dt - 1e-6).astype(np.int64)
        deliver = np.maximum(deliver, stamp)
        status = np.zeros(m, dtype=np.int64)
        status[~valid] = INVALID
        status[valid & ((stamp < 0) | (deliver > n - 1))] = OUTSIDE
        status[(status == 0) & (deliver - stamp >= eskf.history)] = LATE
        parts.append((kind_id, kind, rows, aux, stamp, deliver, status, ts, td))

    if parts:
        mz = np.vstack([pt[2] for pt in parts])
        maux = np.vstack([pt[3] for pt in parts])
        mkind = np.concatenate([np.full(len(pt[4]), pt[0], dtype=np.int64) for pt in parts])
        mstamp = np.concatenate([pt[4] for pt in parts])
        mdeliver = np.concatenate([pt[5] for pt in parts])
        mstatus = np.concatenate([pt[6] for pt in parts])
    else:
        mz, maux = np.zeros((0, 3)), np.zeros((0, 3))
        mkind = mstamp = mdeliver = mstatus = np.zeros(0, dtype=np.int64)
    applicable = mstatus == 0
    key = np.where(applicable, mstamp, n)  # not applicable: sorted last, never reached
    order = np.lexsort((np.arange(len(key)), mkind, key))
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    s_mz, s_maux = np.ascontiguousarray(mz[order]), np.ascontiguousarray(maux[order])
    s_kind, s_del, s_app = mkind[order], mdeliver[order], applicable[order]
    first = np.searchsorted(key[order], np.arange(n + 1), side="left").astype(np.int64)
    rollback = np.arange(n, dtype=np.int64)
    np.minimum.at(rollback, mdeliver[applicable], mstamp[applicable])

    n_out = (n - 1) // eskf.skip + 1
    out_x = np.empty((n_out, N_NOMINAL))
    out_p = np.empty((n_out, N_ERROR, N_ERROR))
    innov = np.full((len(key), 3), np.nan)
    nis = np.full(len(key), np.nan)
    status_sorted = mstatus[order].copy()
    eskf_run(eskf.params, u, x, p0, s_mz, s_maux, s_kind, s_del, s_app, first, rollback,
             eskf.history, eskf.skip, out_x, out_p, innov, nis, status_sorted)  # fmt: skip

    updates: dict[str, UpdateRecord] = {}
    start = 0
    for kind_id, kind, _, _, stamp, _, _, ts, td in parts:
        m = len(stamp)
        idx = inv[start : start + m]
        start += m
        dim = KIND_DIM[kind_id]
        updates[kind] = UpdateRecord(ts, td, innov[idx, :dim], nis[idx], status_sorted[idx])
    return FilterOutput(
        t[:: eskf.skip].copy(),
        out_x,
        out_p,
        updates,
        np.asarray(eskf.imu.mount.lever_arm_b, dtype=np.float64),
    )
