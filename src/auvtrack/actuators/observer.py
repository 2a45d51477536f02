"""The paper's inverse-dynamics observer (Section 4, eqs. (40)-(57)) and the packed thruster
chain (plant thruster + G3 filter + load path + observer) the closed loop integrates.

Per thruster, from the ideal thrust f_ideal (allocation) and the modelled inflow v_a:

    n        = n_ideal = inverse of (39) (f_ideal, v_a)          ideal shaft rate
    y        = G3(s) n                                           filtered ideal rate (41)
    n1       = G1(s) F(s) f_ideal                                 load path (40)
    n2_bar   = y - n1                                             (41)
    x^'      = A x^ + b e_c + k_n2 (n2_bar - c^T x^)             (45)
    e_c      = sum_j k_j n2_bar^(j) + k_x^T x^                    (47)
    n_r      = e_c + y                                            (57)

(A, b, c) is the observer-form realisation (paper's word: "observer form") of
H = G2 G_PID (eq. (42)-(43)): A = [-a | I; 0], b = [b_{m-1} .. b_0], c = [1, 0, .., 0] for
H = (b_{m-1} s^{m-1} + .. + b_0) / (s^m + a_{m-1} s^{m-1} + .. + a_0).

Relative degree r of H (docs/observer.md):

- r = 1 (motor inductance L = 0): the paper's observer. With the paper's derivation done
  without its typos, the gain on n2_bar' is k_n' = 1 / (c^T b) = 1 / b_{m-1} (the paper's
  (51)-(52) write k_n there, which contradicts its own (53)); k_n (the paper's 5e-3) is
  free; k_x = -(k_n c + k_n' A^T c) (53); k_n2 = -k_n b (55). F = 1 (no load filter).
- r = 2 (L > 0, the shipped thrusters): c^T b = 0, so k_n' = 1 / b_{m-1} does not exist.
  The same construction one derivative higher: k_n'' = 1 / (c^T A b) on n2_bar'',
  k_n' = rate / (c^T A b) (``mismatch_rate``: the decay rate of a mismatch of n2_bar' and
  c^T A x^), k_x = -(k_n c + k_n' A^T c + k_n'' (A^T)^2 c), k_n2 = -k_n b. n2_bar'' needs
  the second derivative of n1; G1 has relative degree 1, so the load path is G1 F with
  F = 1 / (tau_f s + 1) (``load_filter``), relative degree 2.

In both cases c^T x^ follows n2_bar exactly (the mismatch n2_bar - c^T x^ keeps its initial
value, zero from a consistent start): the observer inverts H along n2_bar, with the zeros
of H (the PID zeros, which must lie in the left half plane: checked) as its internal
dynamics. G3 must have relative degree >= r so that y^(r) needs no derivative of n.

Chain state per thruster (:data:`N_CHAIN`, padded blocks): plant thruster [i_a, n, x_I, w]
(:mod:`auvtrack.actuators.motor`), G3 filter (2), load path (3), observer x^ (4), and the
time the thruster's armature voltage has been saturated (its derivative is 1 or 0) [s].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from pydantic import Field, field_validator

from auvtrack.actuators import motor
from auvtrack.actuators.thruster import static_inverse, static_thrust
from auvtrack.io.config import Frozen, check_finite

#: Chain state layout per thruster.
C_PLANT = 0
C_G3 = 4
C_LOAD = 6
C_OBS = 9
C_SAT_TIME = 13
N_CHAIN = 14
N_G3 = 2
N_LOAD = 3
N_OBS = 4

#: Per-thruster outputs of :func:`chain_rhs` (rows of ``y_out``).
Y_N_IDEAL = 0
Y_G3N = 1
Y_N_R = 2
Y_F = 3
Y_U_A = 4
Y_SAT = 5
N_Y = 6


class ObserverSpec(Frozen):
    """Observer settings (paper Section 4; its case study in Section 7).

    Attributes
    ----------
    enabled : bool
        True: set-point n_r from the observer (57), the paper's Theorem 2 setting. False:
        n_r = n_ideal (full thruster dynamics without the observer).
    k_n : float
        Gain k_n of (47) on n2_bar (paper: 5e-3), >= 0. It multiplies only the mismatch
        n2_bar - c^T x^ (zero from a consistent start).
    g3_poles : tuple of float
        Real poles of G3(s) = p1 p2 / ((s + p1)(s + p2)) [rad/s], > 0 (paper: 1000, 5000;
        unit static gain, as the paper's 5e6).
    mismatch_rate : float
        For relative degree 2: decay rate of the derivative mismatch [1/s], > 0.
    load_filter : float
        For relative degree 2: tau_f of the load-path filter F(s) [s], > 0 (default the
        inverse of the fast G3 pole).
    """

    enabled: bool = True
    k_n: float = Field(default=5e-3, ge=0.0)
    g3_poles: tuple[float, float] = (1000.0, 5000.0)
    mismatch_rate: float = Field(default=1000.0, gt=0.0)
    load_filter: float = Field(default=2e-4, gt=0.0)

    @field_validator("k_n", "mismatch_rate", "load_filter")
    @classmethod
    def _fin(cls, v: float) -> float:
        check_finite(v, "observer settings")
        return v

    @field_validator("g3_poles")
    @classmethod
    def _poles(cls, v: tuple[float, float]) -> tuple[float, float]:
        for p in v:
            check_finite(p, "g3_poles")
            if not p > 0.0:
                raise ValueError(f"G3 poles must be > 0 rad/s (stable filter), got {p!r}")
        return v

    def g3_tf(self) -> tuple[np.ndarray, np.ndarray]:
        """G3(s) as (num, den), highest power first."""
        p1, p2 = self.g3_poles
        return np.array([p1 * p2]), np.polymul([1.0, p1], [1.0, p2])


def observer_form(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observer-form realisation (A, b, c) of a strictly proper num/den (eq. (42)-(43))."""
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    m = den.shape[0] - 1
    if num.shape[0] > m:
        raise ValueError("the transfer function must be strictly proper")
    a = den[1:] / den[0]
    bn = np.zeros(m)
    bn[m - num.shape[0] :] = num / den[0]
    amat = np.zeros((m, m))
    amat[:, 0] = -a
    amat[: m - 1, 1:] = np.eye(m - 1)
    c = np.zeros(m)
    c[0] = 1.0
    return amat, bn, c


def relative_degree(a: np.ndarray, b: np.ndarray, c: np.ndarray, tol: float = 1e-12) -> int:
    """Smallest r with c^T A^(r-1) b != 0 (relative to the size of the terms)."""
    v = b.copy()
    scale = 1.0
    for r in range(1, a.shape[0] + 1):
        g = float(c @ v)
        scale = max(scale, float(np.abs(v).max()))
        if abs(g) > tol * scale:
            return r
        v = a @ v
    raise ValueError("c^T A^k b = 0 for all k: the system has no input-output path")


@dataclass(frozen=True)
class Block:
    """An LTI block x' = A x + B u with the output derivatives y^(j) = C[j] x + D[j] u
    (j = 0..2; valid up to the block's relative degree)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    rel_degree: int


def _block(num: np.ndarray, den: np.ndarray) -> Block:
    a, b, c = observer_form(num, den)
    r = relative_degree(a, b, c)
    rows = np.zeros((3, a.shape[0]))
    d = np.zeros(3)
    v = c.copy()
    for j in range(3):
        rows[j] = v
        if j >= 1:
            d[j] = float(c @ np.linalg.matrix_power(a, j - 1) @ b)
        v = a.T @ v
    return Block(A=a, B=b, C=rows, D=d, rel_degree=r)


@dataclass(frozen=True)
class ObserverDesign:
    """The observer of one thruster: realisation, gains and the blocks it runs.

    Attributes
    ----------
    A, b, c : arrays
        Observer-form realisation of H = G2 G_PID (order m).
    rel_degree : int
        r of H (1 for L = 0, 2 for L > 0).
    k : (3,) array
        Gains on n2_bar, n2_bar', n2_bar'' in e_c (47) (k[2] = 0 for r = 1).
    k_x, k_n2 : (m,) arrays
        (53) and (55).
    g3, load : Block
        G3(s) and the load path G1(s) F(s).
    zeros : array
        Zeros of H (internal dynamics of the observer).
    """

    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    rel_degree: int
    k: np.ndarray
    k_x: np.ndarray
    k_n2: np.ndarray
    g3: Block
    load: Block
    zeros: np.ndarray

    def error_matrix(self) -> np.ndarray:
        """Homogeneous dynamics of x^ along a consistent n2_bar, A + b (k_x + k_n c)^T
        (paper's (56) matrix (I - k_n' b c^T) A for r = 1)."""
        return self.A + np.outer(self.b, self.k_x + self.k[0] * self.c)


def design(spec: motor.ThrusterModelSpec, obs: ObserverSpec) -> ObserverDesign:
    """The observer of ``spec`` with settings ``obs``; raises ValueError when it cannot
    exist (relative degree above 2, unstable zeros of H, G3 of too low relative degree)."""
    num, den = motor.open_loop_tf(spec)
    a, b, c = observer_form(num, den)
    r = relative_degree(a, b, c)
    if r > 2:
        raise ValueError(f"G2 G_PID has relative degree {r}; the observer handles 1 and 2")
    zeros = np.roots(np.trim_zeros(num, "f"))
    if zeros.size and np.max(zeros.real) >= 0.0:
        raise ValueError(
            f"G2 G_PID has zeros {np.round(zeros, 3).tolist()} outside the left half plane: "
            "its inverse (the observer) would be unstable"
        )
    g3 = _block(*obs.g3_tf())
    if g3.rel_degree < r:
        raise ValueError(f"G3 needs relative degree >= {r}")
    g1n, g1d = motor.g1_tf(spec)
    if r == 2:
        g1n, g1d = g1n, np.polymul(g1d, [obs.load_filter, 1.0])
    load = _block(g1n, g1d)
    if load.rel_degree < r:  # pragma: no cover - by construction
        raise ValueError("load path of too low relative degree")
    cb = float(c @ b)
    cab = float(c @ a @ b)
    k = np.zeros(3)
    k[0] = obs.k_n
    if r == 1:
        k[1] = 1.0 / cb
        k_x = -(k[0] * c + k[1] * (a.T @ c))
    else:
        k[2] = 1.0 / cab
        k[1] = obs.mismatch_rate / cab
        k_x = -(k[0] * c + k[1] * (a.T @ c) + k[2] * (a.T @ a.T @ c))
    k_n2 = -obs.k_n * b
    return ObserverDesign(
        A=a, b=b, c=c, rel_degree=r, k=k, k_x=k_x, k_n2=k_n2, g3=g3, load=load, zeros=zeros
    )


def _pad(m: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    out = np.zeros(shape)
    out[tuple(slice(0, s) for s in m.shape)] = m
    return out


@dataclass(frozen=True)
class ChainSetup:
    """Packed arrays of the thruster chains of one vehicle (ctx slot of the loop)."""

    models: tuple[motor.ThrusterModelSpec, ...]
    observer: ObserverSpec
    designs: tuple[ObserverDesign, ...]

    @classmethod
    def build(
        cls,
        models: list[motor.ThrusterModelSpec] | tuple[motor.ThrusterModelSpec, ...],
        observer: ObserverSpec,
    ) -> ChainSetup:
        return cls(tuple(models), observer, tuple(design(m, observer) for m in models))

    @property
    def n(self) -> int:
        return len(self.models)

    @staticmethod
    def empty_arrays() -> tuple[np.ndarray, ...]:
        """The arrays of no thruster chain (other actuator modes)."""
        return (
            np.zeros((0, motor.N_PARAMS)),
            np.zeros(1),
            np.zeros((0, N_G3, N_G3)),
            np.zeros((0, N_G3)),
            np.zeros((0, 3, N_G3)),
            np.zeros((0, 3)),
            np.zeros((0, N_LOAD, N_LOAD)),
            np.zeros((0, N_LOAD)),
            np.zeros((0, 3, N_LOAD)),
            np.zeros((0, 3)),
            np.zeros((0, N_OBS, N_OBS)),
            np.zeros((0, N_OBS)),
            np.zeros((0, N_OBS)),
            np.zeros((0, 3)),
            np.zeros((0, N_OBS)),
            np.zeros((0, N_OBS)),
            np.zeros(0),
        )

    def arrays(self) -> tuple[np.ndarray, ...]:
        """(p (n, 17), flags (1,) [observer on], A3 (n,2,2), B3 (n,2), C3 (n,3,2),
        D3 (n,3), Al (n,3,3), Bl (n,3), Cl (n,3,3), Dl (n,3), Ao (n,4,4), bo (n,4),
        co (n,4), k (n,3), kx (n,4), kn2 (n,4), n_max (n,))."""
        n = self.n
        p = np.array([motor.pack(m) for m in self.models]).reshape(n, motor.N_PARAMS)
        d = self.designs
        return (
            p,
            np.array([1.0 if self.observer.enabled else 0.0]),
            np.array([_pad(x.g3.A, (N_G3, N_G3)) for x in d]).reshape(n, N_G3, N_G3),
            np.array([_pad(x.g3.B, (N_G3,)) for x in d]).reshape(n, N_G3),
            np.array([_pad(x.g3.C, (3, N_G3)) for x in d]).reshape(n, 3, N_G3),
            np.array([x.g3.D for x in d]).reshape(n, 3),
            np.array([_pad(x.load.A, (N_LOAD, N_LOAD)) for x in d]).reshape(n, N_LOAD, N_LOAD),
            np.array([_pad(x.load.B, (N_LOAD,)) for x in d]).reshape(n, N_LOAD),
            np.array([_pad(x.load.C, (3, N_LOAD)) for x in d]).reshape(n, 3, N_LOAD),
            np.array([x.load.D for x in d]).reshape(n, 3),
            np.array([_pad(x.A, (N_OBS, N_OBS)) for x in d]).reshape(n, N_OBS, N_OBS),
            np.array([_pad(x.b, (N_OBS,)) for x in d]).reshape(n, N_OBS),
            np.array([_pad(x.c, (N_OBS,)) for x in d]).reshape(n, N_OBS),
            np.array([x.k for x in d]).reshape(n, 3),
            np.array([_pad(x.k_x, (N_OBS,)) for x in d]).reshape(n, N_OBS),
            np.array([_pad(x.k_n2, (N_OBS,)) for x in d]).reshape(n, N_OBS),
            np.array([m.n_max for m in self.models]),
        )

    def initial_state(
        self, f_ideal: np.ndarray, v_a_model: np.ndarray, v_a_true: np.ndarray
    ) -> np.ndarray:
        """Chain state at rest under constant f_ideal and inflow (every block in steady
        state, x^ consistent with n2_bar, the thruster at n_r = n_ideal)."""
        z = np.zeros(self.n * N_CHAIN)
        for i, (m, d) in enumerate(zip(self.models, self.designs, strict=True)):
            n_id = static_inverse(
                float(f_ideal[i]), float(v_a_model[i]), m.propeller.k1, m.propeller.k2
            )
            n_id = min(max(n_id, -m.n_max), m.n_max)
            zi = z[i * N_CHAIN : (i + 1) * N_CHAIN]
            zi[C_PLANT : C_PLANT + motor.N_STATES] = motor.steady_state(m, n_id, float(v_a_true[i]))
            q3 = np.linalg.solve(d.g3.A, -d.g3.B * n_id)
            ql = np.linalg.solve(d.load.A, -d.load.B * float(f_ideal[i]))
            zi[C_G3 : C_G3 + d.g3.A.shape[0]] = q3
            zi[C_LOAD : C_LOAD + d.load.A.shape[0]] = ql
            n2bar = float(d.g3.C[0] @ q3 - d.load.C[0] @ ql)
            # x^ at rest with e_c = 0: A x^ = 0 and c^T x^ = n2_bar (H has the PID's pole at 0)
            _, s, vt = np.linalg.svd(d.A)
            v = vt[-1]
            if s[-1] > 1e-9 * s[0]:  # pragma: no cover - G_PID always integrates
                raise ValueError("G2 G_PID has no pole at 0")
            zi[C_OBS : C_OBS + d.A.shape[0]] = v * (n2bar / float(d.c @ v))
        return z


@njit(cache=True)
def _lti_block(
    z: np.ndarray,
    out: np.ndarray,
    off: int,
    n: int,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    u: float,
) -> tuple[float, float, float]:
    """One LTI block of :class:`Block` at z[off:off + n]: its derivative into out, and its
    output with the first two derivatives."""
    y0 = 0.0
    y1 = d[1] * u
    y2 = d[2] * u
    for j in range(n):
        s = b[j] * u
        for k in range(n):
            s += a[j, k] * z[off + k]
        out[off + j] = s
        y0 += c[0, j] * z[off + j]
        y1 += c[1, j] * z[off + j]
        y2 += c[2, j] * z[off + j]
    return y0, y1, y2


@njit(cache=True, error_model="numpy")
def chain_rhs(
    z: np.ndarray,
    f_ideal: np.ndarray,
    va_model: np.ndarray,
    va_true: np.ndarray,
    ch: Any,
    out: np.ndarray,
    y_out: np.ndarray,
) -> None:
    """z' of all thruster chains into ``out``; per-thruster outputs into ``y_out`` (N_Y, n):
    n_ideal, G3 n_ideal, n_r, true thrust f, armature voltage u_a, saturated (1/0).

    Two passes over the thrusters: the signal path (inverse (39), G3, load path, observer,
    n_r), then the motors with their speed loops (:func:`auvtrack.actuators.motor.thruster_rhs`)
    fed n_r from ``y_out``. A division by zero gives inf/nan (``error_model="numpy"``).
    """
    p, flags, a3, b3, c3, d3, al, bl, cl, dl, ao, bo, co, kk, kx, kn2, n_max = ch
    n_thr = p.shape[0]
    for i in range(n_thr):
        o = i * N_CHAIN
        pi = p[i]
        n_id = static_inverse(f_ideal[i], va_model[i], pi[motor.P_K1], pi[motor.P_K2])
        n_id = min(max(n_id, -n_max[i]), n_max[i])
        # G3 filter and load path, with output derivatives
        y0, y1, y2 = _lti_block(z, out, o + C_G3, N_G3, a3[i], b3[i], c3[i], d3[i], n_id)
        l0, l1, l2 = _lti_block(
            z, out, o + C_LOAD, N_LOAD, al[i], bl[i], cl[i], dl[i], f_ideal[i]
        )
        n2 = y0 - l0
        e_c = kk[i, 0] * n2 + kk[i, 1] * (y1 - l1) + kk[i, 2] * (y2 - l2)
        n2h = 0.0
        for j in range(N_OBS):
            e_c += kx[i, j] * z[o + C_OBS + j]
            n2h += co[i, j] * z[o + C_OBS + j]
        for j in range(N_OBS):
            s = bo[i, j] * e_c + kn2[i, j] * (n2 - n2h)
            for k in range(N_OBS):
                s += ao[i, j, k] * z[o + C_OBS + k]
            out[o + C_OBS + j] = s
        y_out[Y_N_IDEAL, i] = n_id
        y_out[Y_G3N, i] = y0
        y_out[Y_N_R, i] = e_c + y0 if flags[0] == 1.0 else n_id
    for i in range(n_thr):
        o = i * N_CHAIN
        pi = p[i]
        zp = z[o + C_PLANT : o + C_PLANT + motor.N_STATES]
        u_c = motor.shaft_loop_rhs(
            zp, y_out[Y_N_R, i], va_true[i], pi, out[o + C_PLANT : o + C_PLANT + motor.N_STATES]
        )
        u_max = pi[motor.P_UMAX]
        y_out[Y_F, i] = static_thrust(zp[motor.X_N], va_true[i], pi[motor.P_K1], pi[motor.P_K2])
        y_out[Y_U_A, i] = min(max(u_c, -u_max), u_max)
        y_out[Y_SAT, i] = 1.0 if abs(u_c) > u_max else 0.0
        out[o + C_SAT_TIME] = y_out[Y_SAT, i]


def l1_norm(num: np.ndarray, den: np.ndarray, t_end: float | None = None) -> float:
    """||g||_1 = integral of |impulse response| of a stable strictly proper num/den
    (``scipy.signal.impulse`` on a grid resolving the fastest pole; used for (60))."""
    from scipy import signal

    poles = np.roots(den)
    slow = float(np.min(np.abs(poles.real)))
    fast = float(np.max(np.abs(poles)))
    t_end = t_end if t_end is not None else 30.0 / slow
    t = np.linspace(0.0, t_end, max(20001, int(50.0 * fast * t_end)))
    _, h = signal.impulse((num, den), T=t)
    return float(np.trapezoid(np.abs(h), t))


def paper_bound_terms(spec: motor.ThrusterModelSpec) -> dict[str, Any]:
    """The transfer functions and L1 norms that the paper's (60) combines, with the return
    difference of (5)-(6) as written, 1 + G_PID G2 (the paper prints 1 - g_PID g2)."""
    t1 = l1_norm(*motor.closed_loop_tf(spec))
    s1 = l1_norm(*motor.closed_loop_g1_tf(spec))
    return {"T_l1": t1, "S1_l1": s1, "gain_nr": t1 / s1, "gain_n": 1.0 / s1}


__all__ = [
    "C_G3",
    "C_LOAD",
    "C_OBS",
    "C_PLANT",
    "C_SAT_TIME",
    "N_CHAIN",
    "ChainSetup",
    "ObserverDesign",
    "ObserverSpec",
    "chain_rhs",
    "design",
    "l1_norm",
    "observer_form",
    "paper_bound_terms",
    "relative_degree",
]
