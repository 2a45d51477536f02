"""The speed-gradient adaptive controller of paper Section 3, eqs. (9)-(12), with the signs
of ``shared/design/controller-derivation.md``.

Errors (9)-(10):  eta~ = eta - eta_r (yaw wrapped to (-pi, pi]),
                  v_virt = J^-1(eta) (eta_r' - K_p eta~),   v~ = v - v_virt.
Control (11):     tau_t = sum_k U_k phi_k - K_v v~ - J^T eta~ with the 17 regressors
                  phi_i = v_i v (i = 1..6), phi_7 = v, phi_{7+i} = |v_i| v, phi_14 = g1,
                  phi_15 = g2, phi_16 = d, phi_17 = -v~ (derivation note),
                  d = v_virt' = -J^-1 J' J^-1 (eta_r' - K_p eta~) + J^-1 (eta_r'' - K_p eta~'),
                  from the measured eta, v and the reference (no measured acceleration).
Adaptation (12):  U_k' = -Gamma_k (v~ phi_k^T + sigma_k U_k), sigma_k = 0 (the paper) unless
                  leakage is asked for; groups can be frozen (adaptation off).
Robust adaptation (options, all off by default; docs/controller.md, "Robust adaptation"):
                  U_k' = Proj_k( -s(||v~||) Gamma_k (v~ phi_k^T + (sigma_k + nu_k ||v~||) U_k) )
                  with e-modification nu_k (Narendra & Annaswamy 1987), the smoothed dead zone
                  s (0 for ||v~|| <= d0, 1 for ||v~|| >= 2 d0, C1 between) and the smooth
                  projection Proj_k onto ||U_k - U_k(0)||_F <= M_k (:func:`_project`).

The ideal matrices of the Lyapunov analysis (derivation note; the paper's (16)-(22) with
its sign and factor errors corrected): U_i* = C_i, U_7* = D_l, U_{7+i}* = D_qi,
U_14* = -B1, U_15* = -B2, U_16* = M, U_17* = M'/2. They are never used by the law.

Kernels. :func:`speed_gradient_ws` is the law as the closed loop runs it: no allocation
(the caller passes the workspaces of :func:`workspaces`), J, J^-1 and J' from one
evaluation of the trigonometric functions, and Gamma_k v~ phi_k^T as a row scaling when
Gamma_k is diagonal (every shipped preset; :func:`gamma_diagonal` tells which groups are),
the full 6 x 6 product otherwise. :func:`speed_gradient` and :func:`tracking_errors` are the
same computations with their workspaces allocated per call, for use outside the loop.
``error_model="numpy"``: a division by zero gives inf/nan (reported by the engine as a
non-finite state) instead of raising.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit
from pydantic import Field, field_validator

from auvtrack.control.base import SPEED_GRADIENT, LoopLaw
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.kinematics import (
    euler_trig,
    jacobian_dot_trig,
    jacobian_inv_trig,
    jacobian_trig,
    wrap_angle,
)
from auvtrack.dynamics.vehicle import Structure
from auvtrack.io.config import Frozen, check_finite

N_U = 17

#: Names of the 17 groups U_1..U_17 (paper eq. (11)).
#: Names of the terms of the V' identity (the ``term`` coordinate of the
#: ``vdot_terms`` channel, :mod:`auvtrack.sim.monitors`).
VDOT_TERMS = (
    "position",
    "velocity",
    "current",
    "cable",
    "actuators",
    "frozen_groups",
    "leakage",
    "time_variation",
    "sampling",
)

GROUP_NAMES = (
    [f"C{i + 1}" for i in range(6)]
    + ["Dl"]
    + [f"Dq{i + 1}" for i in range(6)]
    + ["B1", "B2", "M", "Mdot"]
)

Mat = float | list[float] | list[list[float]]


def _matrix(value: Mat, what: str, *, definite: bool) -> np.ndarray:
    check_finite(value, what)
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = a * np.eye(6)
    elif a.shape == (6,):
        a = np.diag(a)
    elif a.shape != (6, 6):
        raise ValueError(f"{what} must be a scalar, 6 numbers (diagonal) or 6x6, got {a.shape}")
    if np.max(np.abs(a - a.T)) > 1e-12 * max(1.0, np.max(np.abs(a))):
        raise ValueError(f"{what} must be symmetric")
    lam = np.linalg.eigvalsh(a)
    if definite and lam.min() <= 0.0:
        raise ValueError(f"{what} must be positive definite (smallest eigenvalue {lam.min():g})")
    if not definite and lam.min() < -1e-12 * max(1.0, np.abs(lam).max()):
        raise ValueError(
            f"{what} must be positive semi-definite (smallest eigenvalue {lam.min():g})"
        )
    return a


class SpeedGradientGains(Frozen):
    """Gains of the speed-gradient law (paper eqs. (10)-(12)).

    Attributes
    ----------
    K_p : scalar, 6 or 6x6
        Position error gain, symmetric positive semi-definite [1/s].
    K_v : scalar, 6 or 6x6
        Velocity error gain, symmetric positive semi-definite [N s/m, N m s/rad].
    gamma : list of 17 (scalar, 6 or 6x6)
        Adaptation gains Gamma_1..Gamma_17, symmetric positive definite.
    adapt : list of 17 bool
        Adaptation on/off per group (off: U_k stays at its initial value).
    leakage : list of 17 float
        sigma-modification sigma_k >= 0 (0: the paper's law).
    e_modification : list of 17 float
        e-modification nu_k >= 0: U_k' gains -Gamma_k nu_k ||v~|| U_k (Narendra & Annaswamy
        1987) [units of sigma_k per m/s; ||v~|| is the Euclidean norm of the 6 entries of
        v~, m/s and rad/s together]; 0: off (the paper's law).
    dead_zone : float
        d0 >= 0 [m/s and rad/s, the Euclidean norm of v~]: adaptation stops (U' = 0) while
        ||v~|| <= d0, runs at the full rate from ||v~|| >= 2 d0, a C1 ramp between; 0: off.
    projection_radius : list of 17 float, or None
        M_k > 0: U_k is kept in the Frobenius ball ||U_k - U_k(0)||_F <= M_k (smooth
        projection, :func:`_project`); None: no projection (the paper's law).
    """

    K_p: Mat
    K_v: Mat
    gamma: Sequence[Mat] = Field(min_length=N_U, max_length=N_U)
    adapt: list[bool] = Field(default_factory=lambda: [True] * N_U, min_length=N_U, max_length=N_U)
    leakage: list[float] = Field(
        default_factory=lambda: [0.0] * N_U, min_length=N_U, max_length=N_U
    )
    e_modification: list[float] = Field(
        default_factory=lambda: [0.0] * N_U, min_length=N_U, max_length=N_U
    )
    dead_zone: float = 0.0
    projection_radius: list[float] | None = Field(default=None, min_length=N_U, max_length=N_U)

    @field_validator("K_p", "K_v")
    @classmethod
    def _psd(cls, v: Mat) -> Mat:
        _matrix(v, "gain", definite=False)
        return v

    @field_validator("gamma")
    @classmethod
    def _pd(cls, v: Sequence[Mat]) -> Sequence[Mat]:
        for k, g in enumerate(v):
            _matrix(g, f"gamma[{k}] (Gamma_{k + 1})", definite=True)
        return v

    @field_validator("leakage")
    @classmethod
    def _leak(cls, v: list[float]) -> list[float]:
        if any(not (s >= 0.0 and math.isfinite(s)) for s in v):
            raise ValueError("every leakage sigma_k must be a finite number >= 0")
        return v

    @field_validator("e_modification")
    @classmethod
    def _emod(cls, v: list[float]) -> list[float]:
        if any(not (s >= 0.0 and math.isfinite(s)) for s in v):
            raise ValueError("every e_modification nu_k must be a finite number >= 0")
        return v

    @field_validator("dead_zone")
    @classmethod
    def _dead_zone(cls, v: float) -> float:
        if not (v >= 0.0 and math.isfinite(v)):
            raise ValueError("dead_zone d0 must be a finite number >= 0 [m/s, rad/s] (0: off)")
        return v

    @field_validator("projection_radius")
    @classmethod
    def _radius(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and any(not (m > 0.0 and math.isfinite(m)) for m in v):
            raise ValueError(
                "every projection_radius M_k must be a finite number > 0 (leave the key out "
                "for no projection)"
            )
        return v

    @property
    def robust(self) -> bool:
        """True when any robust modification other than leakage is on."""
        return bool(any(self.e_modification) or self.dead_zone > 0.0) or (
            self.projection_radius is not None
        )

    def robust_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(nu (17,) e-modification, [d0] (1,) dead zone, M (17,) projection radii, inf
        where there is no projection): the arrays of the fields after ``leakage``."""
        radius = (
            np.full(N_U, math.inf)
            if self.projection_radius is None
            else np.asarray(self.projection_radius, dtype=float)
        )
        return (
            np.asarray(self.e_modification, dtype=float),
            np.array([float(self.dead_zone)]),
            radius,
        )

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(K_p (6,6), K_v (6,6), Gamma (17,6,6), adapt (17,) as 0/1, sigma (17,))."""
        kp = _matrix(self.K_p, "K_p", definite=False)
        kv = _matrix(self.K_v, "K_v", definite=False)
        gam = np.stack([_matrix(g, "gamma", definite=True) for g in self.gamma])
        return (
            np.ascontiguousarray(kp),
            np.ascontiguousarray(kv),
            np.ascontiguousarray(gam),
            np.array([1.0 if a else 0.0 for a in self.adapt]),
            np.asarray(self.leakage, dtype=float),
        )


def paper_gains() -> SpeedGradientGains:
    """The tuning of the paper's case study (Section 7)."""
    return SpeedGradientGains(
        K_p=[1.0, 1.0, 1.0, 3.0, 3.0, 1.0],
        K_v=[5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4],
        gamma=[*([4.0] * 13), 200.0, 200.0, 40.0, 0.16],
    )


#: Rows of the vector workspace (N_VEC_WS, 6) of :func:`speed_gradient_ws`.
WS_E_ETA, WS_V_VIRT, WS_V_ERR, WS_D = range(4)
WS_TMP = 4  # 5 rows of scratch for :func:`tracking_errors`
WS_PHI = 9  # the 17 regressors phi_k
WS_GRAD = WS_PHI + N_U  # 6 rows: v~ phi_k^T + sigma_k U_k (non-diagonal Gamma_k)
N_VEC_WS = WS_GRAD + 6
#: Matrices of the matrix workspace (N_MAT_WS, 6, 6): J, J^-1, J'.
WS_J, WS_JINV, WS_JDOT = range(3)
N_MAT_WS = 3


def workspaces() -> tuple[np.ndarray, np.ndarray]:
    """The workspaces of :func:`speed_gradient_ws`: vectors (N_VEC_WS, 6) and matrices
    (N_MAT_WS, 6, 6)."""
    return np.zeros((N_VEC_WS, 6)), np.zeros((N_MAT_WS, 6, 6))


def gamma_diagonal(gamma: np.ndarray) -> np.ndarray:
    """1.0 for each Gamma_k (17, 6, 6) that is diagonal, 0.0 otherwise (the ``gamma_diag``
    argument of :func:`speed_gradient_ws`)."""
    g = np.asarray(gamma, dtype=float)
    off = g * (1.0 - np.eye(6))
    return np.array([0.0 if np.any(off[k] != 0.0) else 1.0 for k in range(g.shape[0])])


@njit(cache=True, error_model="numpy", inline="always")
def _tracking_errors(
    eta: np.ndarray,
    v: np.ndarray,
    ref: np.ndarray,
    kp: np.ndarray,
    vc_b: np.ndarray,
    e_eta: np.ndarray,
    v_virt: np.ndarray,
    v_err: np.ndarray,
    d: np.ndarray,
    jm: np.ndarray,
    jinv: np.ndarray,
    jd: np.ndarray,
    tmp: np.ndarray,
) -> None:
    """:func:`tracking_errors` into caller workspaces: J^-1 and J' (6, 6) into ``jinv``,
    ``jd``; ``tmp`` (5, 6) scratch (w, eta', eta~', J' v_virt, eta_r'' - K_p eta~')."""
    for i in range(6):
        e_eta[i] = eta[i] - ref[0, i]
    e_eta[5] = wrap_angle(e_eta[5])
    trig = euler_trig(eta[3], eta[4], eta[5])
    jacobian_trig(trig, jm)
    jacobian_inv_trig(trig, jinv)
    w, eta_dot, e_eta_dot, jd_vv, acc = tmp[0], tmp[1], tmp[2], tmp[3], tmp[4]
    # w = eta_r' - K_p eta~,  v_virt = J^-1 w  (10)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += kp[i, j] * e_eta[j]
        w[i] = ref[1, i] - s
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += jinv[i, j] * w[j]
        v_virt[i] = s
    # eta' = J (v + v_c),  eta~' = eta' - eta_r'
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += jm[i, j] * (v[j] + vc_b[j])
        eta_dot[i] = s
        e_eta_dot[i] = s - ref[1, i]
    jacobian_dot_trig(trig, eta_dot, jd)
    # d = -J^-1 J' v_virt + J^-1 (eta_r'' - K_p eta~')
    for i in range(6):
        s = 0.0
        q = 0.0
        for j in range(6):
            s += jd[i, j] * v_virt[j]
            q += kp[i, j] * e_eta_dot[j]
        jd_vv[i] = s
        acc[i] = ref[2, i] - q
    for i in range(6):
        s = 0.0
        q = 0.0
        for j in range(6):
            s += jinv[i, j] * jd_vv[j]
            q += jinv[i, j] * acc[j]
        d[i] = -s + q
        v_err[i] = v[i] - v_virt[i]


@njit(cache=True, error_model="numpy")
def tracking_errors(
    eta: np.ndarray,
    v: np.ndarray,
    ref: np.ndarray,
    kp: np.ndarray,
    vc_b: np.ndarray,
    e_eta: np.ndarray,
    v_virt: np.ndarray,
    v_err: np.ndarray,
    d: np.ndarray,
    jm: np.ndarray,
) -> None:
    """eta~, v_virt, v~ (eqs. (9)-(10)), d = v_virt' and J(eta) into the output arrays.

    Parameters
    ----------
    eta, v : (6,)
        Measured pose (NED, Euler zyx) and body velocity relative to the water.
    ref : (>= 3, 6)
        Rows eta_r, eta_r', eta_r''.
    kp : (6, 6)
    vc_b : (6,)
        Body-frame current known to the controller (zeros: unknown); it enters only through
        eta' = J (v + v_c) in d.
    """
    mats = np.empty((2, 6, 6))
    tmp = np.empty((5, 6))
    _tracking_errors(eta, v, ref, kp, vc_b, e_eta, v_virt, v_err, d, jm, mats[0], mats[1], tmp)


@njit(cache=True, error_model="numpy", inline="always")
def _regressors(
    v: np.ndarray, k: np.ndarray, d: np.ndarray, v_err: np.ndarray, phi: np.ndarray
) -> None:
    """:func:`regressors`, inlined into :func:`speed_gradient_ws`."""
    for i in range(6):
        for j in range(6):
            phi[i, j] = v[i] * v[j]
            phi[7 + i, j] = abs(v[i]) * v[j]
        phi[6, i] = v[i]
        phi[15, i] = d[i]
        phi[16, i] = -v_err[i]
    for i in range(3):
        phi[13, i] = k[i]
        phi[13, 3 + i] = 0.0
        phi[14, i] = 0.0
        phi[14, 3 + i] = k[i]


@njit(cache=True, error_model="numpy")
def regressors(
    v: np.ndarray, k: np.ndarray, d: np.ndarray, v_err: np.ndarray, phi: np.ndarray
) -> None:
    """The 17 regressors phi_k of eq. (11) as rows of ``phi`` (17, 6); k = R_nb^T e_z."""
    _regressors(v, k, d, v_err, phi)


#: Entries of the ``robust`` array of :func:`speed_gradient_ws` (:func:`robust_context`).
R_DEAD_ZONE, R_E_MOD, R_PROJECTION = range(3)
N_ROBUST = 3
#: The smooth projection's layer: it starts at ||U_k - U_k(0)||_F = PROJECTION_INNER M_k and
#: is complete (U_k' tangent to the ball) at M_k (:func:`_project`).
PROJECTION_INNER = 0.95
#: The cap on the projection's factor chi outside the ball (:func:`_project`).
PROJECTION_CHI_MAX = 2.0


@njit(cache=True, error_model="numpy", inline="always")
def dead_zone_scale(v_norm: float, d0: float) -> float:
    """The smoothed dead zone's factor on U': 0 for ||v~|| <= d0, 1 for ||v~|| >= 2 d0,
    the C1 ramp 3 x^2 - 2 x^3 of x = (||v~|| - d0) / d0 between."""
    x = (v_norm - d0) / d0
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@njit(cache=True, error_model="numpy", inline="always")
def _project(
    u: np.ndarray,
    u_dot: np.ndarray,
    base: int,
    gam: np.ndarray,
    diag: bool,
    radius: float,
    centre: np.ndarray,
) -> None:
    """The smooth projection of U_k' (block ``base`` of ``u_dot``) onto the ball
    ||W||_F <= M, W = U_k - U_k(0) (Ioannou & Sun 1996, the projection operator of their
    ch. 4 and 8, with the boundary layer of Pomet & Praly 1992): with Y the unprojected
    U_k' and r = ||W||_F,

        U_k' = Y - chi(r) (<W, Y>_F / <W, Gamma_k W>_F) Gamma_k W   when r > r0, <W, Y> > 0,
        U_k' = Y                                                     otherwise,

    chi = (r^2 - r0^2) / (M^2 - r0^2), r0 = PROJECTION_INNER M, capped at PROJECTION_CHI_MAX.
    At r = M (chi = 1) the update is tangent to the sphere (<W, U_k'> = 0), so the ball is
    invariant; chi is not clipped at 1 beyond it, so a state that a numerical step put
    outside is pulled back (<W, U_k'> = (1 - chi) <W, Y> < 0 there) instead of kept there,
    at most as fast as Y pushes out (the cap: a stiffer pull-back made RK4 unstable where
    its step did not resolve the adaptation). The correction adds
    -chi <W, Y> <U_k - U_k*, W> / <W, Gamma_k W> <= 0 to V' when U_k* lies in the inner ball
    (docs/controller.md, "Robust adaptation")."""
    r2 = 0.0
    wy = 0.0
    for m in range(36):
        w = u[base + m] - centre[base + m]
        r2 += w * w
        wy += w * u_dot[base + m]
    m2 = radius * radius
    r02 = PROJECTION_INNER * PROJECTION_INNER * m2
    if r2 <= r02 or wy <= 0.0:
        return
    chi = (r2 - r02) / (m2 - r02)
    if chi > PROJECTION_CHI_MAX:
        chi = PROJECTION_CHI_MAX
    wgw = 0.0
    for i in range(6):
        for j in range(6):
            gw = 0.0
            if diag:
                gw = gam[i, i] * (u[base + 6 * i + j] - centre[base + 6 * i + j])
            else:
                for k in range(6):
                    gw += gam[i, k] * (u[base + 6 * k + j] - centre[base + 6 * k + j])
            wgw += (u[base + 6 * i + j] - centre[base + 6 * i + j]) * gw
    c = chi * wy / wgw
    for i in range(6):
        for j in range(6):
            gw = 0.0
            if diag:
                gw = gam[i, i] * (u[base + 6 * i + j] - centre[base + 6 * i + j])
            else:
                for k in range(6):
                    gw += gam[i, k] * (u[base + 6 * k + j] - centre[base + 6 * k + j])
            u_dot[base + 6 * i + j] -= c * gw


@njit(cache=True, error_model="numpy", inline="always")
def _robust_group(
    u: np.ndarray,
    u_dot: np.ndarray,
    base: int,
    gam: np.ndarray,
    diag: bool,
    s_dz: float,
    radius: float,
    centre: np.ndarray,
) -> None:
    """The dead zone's factor on U_k' (1.0: none), then the projection (M_k inf: none)."""
    if s_dz != 1.0:
        for m in range(36):
            u_dot[base + m] *= s_dz
    if radius < math.inf:
        _project(u, u_dot, base, gam, diag, radius, centre)


@njit(cache=True, error_model="numpy")
def project_matrices(u: np.ndarray, radius: np.ndarray, centre: np.ndarray) -> None:
    """Each U_k (17 x 36 in ``u``) outside its ball ||U_k - U_k(0)||_F <= M_k put back on the
    sphere along W = U_k - U_k(0) (the Frobenius-orthogonal projection onto the ball, in
    place): the discrete step of a sampled law, U_k+1 = P(U_k + T U_k'), whose rate alone
    cannot hold the bound over a step. Non-expansive: ||P(U) - U*||_F <= ||U - U*||_F for
    U* in the ball (with Gamma_k = gamma_k I also in V's Gamma_k^-1 metric)."""
    for g in range(radius.shape[0]):
        m = radius[g]
        if not m < math.inf:
            continue
        base = 36 * g
        r2 = 0.0
        for i in range(36):
            w = u[base + i] - centre[base + i]
            r2 += w * w
        if r2 > m * m:
            f = m / math.sqrt(r2)
            for i in range(36):
                u[base + i] = centre[base + i] + f * (u[base + i] - centre[base + i])


def robust_context(
    gains: SpeedGradientGains, u0: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The robust arrays of :func:`speed_gradient_ws`: nu (17,), M (17,) (inf: none),
    [d0, e-modification on, projection on] (3,), and the projection centre U(0) (17 * 36,)
    (zeros when ``u0`` is None)."""
    nu, dz, radius = gains.robust_arrays()
    flags = np.array(
        [
            float(dz[0]),
            1.0 if np.any(nu != 0.0) else 0.0,
            1.0 if np.any(np.isfinite(radius)) else 0.0,
        ]
    )
    centre = np.zeros(36 * N_U) if u0 is None else np.asarray(u0, dtype=float).ravel().copy()
    return nu, radius, flags, np.ascontiguousarray(centre)


@njit(cache=True, error_model="numpy")
def speed_gradient_ws(
    eta: np.ndarray,
    v: np.ndarray,
    ref: np.ndarray,
    u: np.ndarray,
    kp: np.ndarray,
    kv: np.ndarray,
    gamma: np.ndarray,
    gamma_diag: np.ndarray,
    adapt: np.ndarray,
    sigma: np.ndarray,
    nu_e: np.ndarray,
    radius: np.ndarray,
    robust: np.ndarray,
    centre: np.ndarray,
    vc_b: np.ndarray,
    vec: np.ndarray,
    mat: np.ndarray,
    tau: np.ndarray,
    u_dot: np.ndarray,
) -> None:
    """:func:`speed_gradient_robust` without allocation, with a fast path for diagonal
    Gamma_k.

    Parameters
    ----------
    gamma_diag : (17,)
        1.0 where Gamma_k is diagonal (:func:`gamma_diagonal`): then
        Gamma_k (v~ phi_k^T + sigma_k U_k) is row i scaled by Gamma_k[i, i] (the same
        numbers as the full product, whose other terms are exact zeros; with a non-finite
        v~ or U_k fewer entries of U_k' are nan, as 0 * inf is not formed, and they are
        still non-finite).
    vec, mat : (N_VEC_WS, 6), (N_MAT_WS, 6, 6)
        Workspaces (:func:`workspaces`); on return they hold eta~, v_virt, v~, d and the
        regressors (rows ``WS_*``), J, J^-1 and J' (``WS_J``, ``WS_JINV``, ``WS_JDOT``).
    Other parameters as :func:`speed_gradient_robust`; with the robust modifications off
    (``robust`` all zeros, ``radius`` inf) the arithmetic is the paper's law's, bit for bit.
    """
    e_eta, v_err, d = vec[WS_E_ETA], vec[WS_V_ERR], vec[WS_D]
    jm = mat[WS_J]
    phi = vec[WS_PHI : WS_PHI + N_U]
    _tracking_errors(
        eta,
        v,
        ref,
        kp,
        vc_b,
        e_eta,
        vec[WS_V_VIRT],
        v_err,
        d,
        jm,
        mat[WS_JINV],
        mat[WS_JDOT],
        vec[WS_TMP : WS_TMP + 5],
    )
    # k = R_nb^T e_z is the third row of R_nb (upper-left block of J)
    _regressors(v, jm[2, 0:3], d, v_err, phi)
    # tau = -K_v v~ - J^T eta~ + sum_k U_k phi_k  (11)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s -= kv[i, j] * v_err[j] + jm[j, i] * e_eta[j]
        tau[i] = s
    # the robust modifications (all off: none of this arithmetic, the paper's bits)
    d0 = robust[R_DEAD_ZONE]
    emod = robust[R_E_MOD] != 0.0
    proj = robust[R_PROJECTION] != 0.0
    v_norm = 0.0
    s_dz = 1.0
    if emod or d0 > 0.0:
        q = 0.0
        for i in range(6):
            q += v_err[i] * v_err[i]
        v_norm = math.sqrt(q)
        if d0 > 0.0:
            s_dz = dead_zone_scale(v_norm, d0)
    for g in range(N_U):
        base = 36 * g
        sg = sigma[g]
        if emod and nu_e[g] != 0.0:
            sg = sg + nu_e[g] * v_norm
        if adapt[g] != 0.0 and gamma_diag[g] != 0.0:
            # U_k phi_k and U_k' = -Gamma_k (v~ phi_k^T + sigma_k U_k)  (12) in one pass
            for i in range(6):
                gi = gamma[g, i, i]
                ei = v_err[i]
                s = 0.0
                for j in range(6):
                    m = base + 6 * i + j
                    um = u[m]
                    s += um * phi[g, j]
                    u_dot[m] = -(gi * (ei * phi[g, j] + sg * um))
                tau[i] += s
            if d0 > 0.0 or (proj and radius[g] < math.inf):
                _robust_group(u, u_dot, base, gamma[g], True, s_dz, radius[g], centre)
            continue
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += u[base + 6 * i + j] * phi[g, j]
            tau[i] += s
        if adapt[g] == 0.0:
            for i in range(36):
                u_dot[base + i] = 0.0
            continue
        grad = vec[WS_GRAD : WS_GRAD + 6]
        for i in range(6):
            for j in range(6):
                grad[i, j] = v_err[i] * phi[g, j] + sg * u[base + 6 * i + j]
        for i in range(6):
            for j in range(6):
                s = 0.0
                for m in range(6):
                    s += gamma[g, i, m] * grad[m, j]
                u_dot[base + 6 * i + j] = -s
        if d0 > 0.0 or (proj and radius[g] < math.inf):
            _robust_group(u, u_dot, base, gamma[g], False, s_dz, radius[g], centre)


@njit(cache=True, error_model="numpy")
def speed_gradient_robust(
    eta: np.ndarray,
    v: np.ndarray,
    ref: np.ndarray,
    u: np.ndarray,
    kp: np.ndarray,
    kv: np.ndarray,
    gamma: np.ndarray,
    adapt: np.ndarray,
    sigma: np.ndarray,
    nu_e: np.ndarray,
    radius: np.ndarray,
    robust: np.ndarray,
    centre: np.ndarray,
    vc_b: np.ndarray,
    tau: np.ndarray,
    u_dot: np.ndarray,
) -> None:
    """tau_t (eq. (11)) and U' (eq. (12) with the robust modifications) at one instant.

    Parameters
    ----------
    nu_e, radius : (17,)
        e-modification nu_k and projection radii M_k (inf: no projection of U_k).
    robust : (3,)
        [d0 (dead zone, 0: off), e-modification on (1.0/0.0), projection on (1.0/0.0)]
        (:func:`robust_context`).
    centre : (17 * 36,)
        U(0), the centre of the projection balls.
    Other parameters as :func:`speed_gradient`.
    """
    n_u = gamma.shape[0]
    gamma_diag = np.ones(n_u)
    for g in range(n_u):
        for i in range(6):
            for j in range(6):
                if i != j and gamma[g, i, j] != 0.0:
                    gamma_diag[g] = 0.0
    vec = np.empty((N_VEC_WS, 6))
    mat = np.empty((N_MAT_WS, 6, 6))
    speed_gradient_ws(
        eta,
        v,
        ref,
        u,
        kp,
        kv,
        gamma,
        gamma_diag,
        adapt,
        sigma,
        nu_e,
        radius,
        robust,
        centre,
        vc_b,
        vec,
        mat,
        tau,
        u_dot,
    )


@njit(cache=True, error_model="numpy")
def speed_gradient(
    eta: np.ndarray,
    v: np.ndarray,
    ref: np.ndarray,
    u: np.ndarray,
    kp: np.ndarray,
    kv: np.ndarray,
    gamma: np.ndarray,
    adapt: np.ndarray,
    sigma: np.ndarray,
    vc_b: np.ndarray,
    tau: np.ndarray,
    u_dot: np.ndarray,
) -> None:
    """tau_t (eq. (11)) and U' (eq. (12)) at one instant.

    Parameters
    ----------
    u : (17 * 36,)
        U_1..U_17 row-major, the adaptive state.
    gamma : (17, 6, 6); adapt, sigma : (17,)
    tau : (6,)
        Receives tau_t, body frame [N, N m].
    u_dot : (17 * 36,)
        Receives U'.
    """
    n_u = gamma.shape[0]
    speed_gradient_robust(
        eta,
        v,
        ref,
        u,
        kp,
        kv,
        gamma,
        adapt,
        sigma,
        np.zeros(n_u),
        np.full(n_u, np.inf),
        np.zeros(N_ROBUST),
        np.zeros(36 * n_u),
        vc_b,
        tau,
        u_dot,
    )


def ideal_matrices(s: Structure) -> np.ndarray:
    """U_1*..U_17* (17, 6, 6) from the plant's structural matrices (derivation note)."""
    u = np.empty((N_U, 6, 6))
    u[0:6] = s.C
    u[6] = s.D_l
    u[7:13] = s.D_q
    u[13] = -s.B1
    u[14] = -s.B2
    u[15] = s.M
    u[16] = 0.5 * s.M_dot
    return u


def errors_at(
    eta: np.ndarray,
    v: np.ndarray,
    ref: np.ndarray,
    kp: np.ndarray,
    vc_b: np.ndarray | None = None,
) -> dict[str, Any]:
    """eta~, v_virt, v~, d and J at one instant (a convenience over the kernel)."""
    out: dict[str, np.ndarray] = {name: np.empty(6) for name in ("e_eta", "v_virt", "v_err", "d")}
    jm = np.empty((6, 6))
    tracking_errors(
        np.asarray(eta, dtype=float),
        np.asarray(v, dtype=float),
        np.asarray(ref, dtype=float),
        np.asarray(kp, dtype=float),
        np.zeros(6) if vc_b is None else np.asarray(vc_b, float),
        out["e_eta"],
        out["v_virt"],
        out["v_err"],
        out["d"],
        jm,
    )
    out["J"] = jm
    return out


class SpeedGradient(LoopLaw):
    """The paper's adaptive path-tracking controller (Section 3), ready for
    :func:`auvtrack.simulate` (the :class:`~auvtrack.control.base.LoopLaw` contract).

    Parameters
    ----------
    gains : SpeedGradientGains, optional
        Defaults to the paper's case-study tuning (:func:`paper_gains`).
    u0 : (17, 6, 6) array, optional
        Initial controller matrices U_1..U_17; zeros ("all parameters unknown at the
        start", the paper's case study) by default.
    known_current, known_cable : bool
        Feedforward of a measured current (it enters d through eta' = J (v + v_c)) and of a
        measured cable wrench (subtracted from tau_t). Off by default: the paper's law
        knows neither.
    """

    kind = "speed_gradient"
    loop_code = SPEED_GRADIENT

    def __init__(
        self,
        gains: SpeedGradientGains | None = None,
        u0: np.ndarray | None = None,
        *,
        known_current: bool = False,
        known_cable: bool = False,
    ) -> None:
        self.known_current = bool(known_current)
        self.known_cable = bool(known_cable)
        self.gains = gains if gains is not None else paper_gains()
        if u0 is None:
            u = np.zeros((N_U, 6, 6))
        else:
            u = np.array(u0, dtype=float)
            if u.shape != (N_U, 6, 6) or not np.all(np.isfinite(u)):
                from auvtrack.errors import ConfigError

                raise ConfigError("must be 17 finite 6x6 matrices", key="u0", value=u.shape)
        u.flags.writeable = False
        self.u0 = u

    def initial_state(self) -> np.ndarray:
        """U_1..U_17 (17 x 36, row-major)."""
        return self.u0.ravel()

    def context_fields(self) -> dict[str, Any]:
        return {
            "gains": self.gains.arrays() + robust_context(self.gains, self.u0),
            "known_current": self.known_current,
            "known_cable": self.known_cable,
        }

    def state_names(self) -> list[str]:
        return [f"U{g + 1}[{i},{j}]" for g in range(N_U) for i in range(6) for j in range(6)]

    def coords(self) -> dict[str, list[str]]:
        return {
            "group": list(GROUP_NAMES),
            "row": [str(i) for i in range(6)],
            "col": [str(i) for i in range(6)],
            "term": list(VDOT_TERMS),
        }

    def describe(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "gains": self.gains.model_dump(mode="json"),
            "u0_zero": bool(not np.any(self.u0)),
            "known_current": self.known_current,
            "known_cable": self.known_cable,
        }


def ideal_matrix_rates(vehicle: Any, t: float, side: float | None = None) -> np.ndarray:
    """dU_k*/dt (17, 6, 6) of the smooth part of the plant's variation at time t.

    Every U_k* is linear in the packed parameters p (with the gravity entry as a fixed
    coefficient), so U_k*' = U_k*(p') for k = 1..16, and U_17*' = M''/2 = M(p'')/2 (M is
    linear in p without a constant term). Jumps are excluded: V jumps there instead.
    """
    sched = vehicle.schedule
    p = sched.value(t, side)
    u = np.empty((N_U, 6, 6))
    # B1, B2 hold m g and m r_g g: g is a coefficient
    ideal_matrices_into(sched.rate(t, side), p[mdl.P_G], u, sched.accel(t, side))
    return u


@njit(cache=True)
def ideal_matrices_into(p: np.ndarray, g_coef: float, u: np.ndarray, m_dot_p: np.ndarray) -> None:
    """U_1*..U_16* (17, 6, 6) of the packed parameters p into u (the derivation note's
    ideal matrices, as :func:`ideal_matrices` from a structure), with the gravity entry of
    p replaced by ``g_coef`` in B1, B2 (a coefficient: for the rates of U*, g does not
    vary), and U_17* = M(m_dot_p) / 2. Compiled: the monitors call it at every log point."""
    e = np.zeros(6)
    for i in range(6):
        e[:] = 0.0
        e[i] = 1.0
        mdl.coriolis_matrix(p, e, u[i])
    for i in range(6):
        for j in range(6):
            u[6, i, j] = p[mdl.P_DL + 6 * i + j]
            for k in range(6):
                u[7 + i, j, k] = p[mdl.P_DQ + 36 * i + 6 * j + k]
    pg = p.copy()
    pg[mdl.P_G] = g_coef
    mdl.restoring_split(pg, u[13], u[14])
    for i in range(6):
        for j in range(6):
            u[13, i, j] = -u[13, i, j]
            u[14, i, j] = -u[14, i, j]
    mdl.mass_matrix(p, u[15])
    mdl.mass_matrix(m_dot_p, u[16])
    for i in range(6):
        for j in range(6):
            u[16, i, j] *= 0.5
