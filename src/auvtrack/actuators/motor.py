"""One thruster's full dynamics: DC motor, propeller load and PID shaft-speed loop (paper
eqs. (4)-(6), Section 2; the transfer functions G1, G2 and G_PID that Sections 4-5 use).

Model (per thruster; SI units, shaft rate n in rad/s, positive for positive thrust at rest)::

    L i_a' = u_a - R i_a - K_e n                         armature circuit
    J n'   = K_t i_a - b n - Q(n, v_a)                    rotor + propeller + entrained water
    Q      = Kq1 |n| n - Kq2 |n| v_a                      propeller load torque
    f      = K1 |n| n - K2 |n| v_a                        thrust, eq. (4)
    u_a    = sat(u_c),  |u_a| <= u_max                    armature-voltage saturation
    u_c    = K_p e + x_I + (K_d / tau_d) (e - w),  e = n_r - n      PID, eq. (6)
    w'     = (e - w) / tau_d                              derivative filter
    x_I'   = K_i e + (u_a - u_c) / T_t                    integral term with back-calculation

``Q`` has the form of the thrust (4): both follow from the open-water coefficients of the
propeller taken linear in the advance ratio J = v_a / (n_rps D), K_T = K_T0 - a_T J and
K_Q = K_Q0 - a_Q J (Fossen 2021, Section 9.2, the same form eq. (4) takes from Fossen 1994),
so K1 = rho D^4 K_T0 / (4 pi^2), K2 = rho D^3 a_T / (2 pi), Kq1 = rho D^5 K_Q0 / (4 pi^2),
Kq2 = rho D^4 a_Q / (2 pi).

The paper's linear structure (5)-(6). The paper writes n = n1 + n2 with n1 = G1(s) f and
n2 = G2(s) u_a: the input of G1 is the *thrust*. That is exact for a load torque
proportional to the thrust, Q = k_q f with k_q = Kq1 / K1 [m] (the propeller's bollard
torque/thrust ratio, D K_Q0 / K_T0); then, with Delta(s) = (L s + R)(J s + b) + K_t K_e,

    G2(s) = K_t / Delta(s),        G1(s) = -k_q (L s + R) / Delta(s),

both strictly proper as the paper states, and nothing is linearised: f enters a linear
system. Q = k_q f holds exactly at v_a = 0 and whenever K_Q / K_T does not depend on J
(Kq2 / Kq1 = K2 / K1); otherwise the structure errs by (k_q K2 - Kq2) |n| v_a in the torque.
The nonlinear kernel (:func:`thruster_rhs`) uses the full Q(n, v_a). With (6),
n = [G_PID G2 n_r + G1 f] / (1 + G_PID G2) (the paper's (59)-(60) write 1 - g_PID g2;
with (5)-(6) as written the return difference is 1 + G_PID G2).

G_PID(s) = K_p + K_i / s + K_d s / (tau_d s + 1). Relative degree: G2 has relative degree 2
for L > 0 (1 for L = 0) and the filtered G_PID 0, so G2 G_PID has relative degree 2 for
L > 0 and 1 for L = 0; the observer's k_n = 1 / b_{m-1} (eq. (52)) needs relative degree 1
(c^T b != 0). With L > 0, c^T b = 0 and the first nonzero Markov parameter is
c^T A b = K_t (K_p tau_d + K_d) / (L J tau_d) (w_n^2 for :func:`cancelling_speed_loop`).
L = 0 (inductance neglected, current algebraic) is accepted everywhere here.

Packed parameters ``p`` (:func:`pack`) and state ``x`` (:data:`N_STATES`) of one thruster:

=====  ==============================  ====  ==========================================
p      quantity                        x     quantity
=====  ==============================  ====  ==========================================
0-6    R, L, K_t, K_e, J, b, u_max     0     armature current i_a [A] (unused if L = 0)
7-12   K_p, K_i, K_d, tau_d, T_t, aw   1     shaft rate n [rad/s]
13-16  K1, K2, Kq1, Kq2                2     integral term x_I [V]
                                       3     derivative-filter state w [rad/s]
=====  ==============================  ====  ==========================================

Inputs ``u`` = [n_r (shaft-rate set-point, rad/s), v_a (axial inflow, m/s)].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field, field_validator, model_validator

from auvtrack.actuators.thruster import static_thrust
from auvtrack.io.config import Frozen, check_finite, read_toml, resolve_file, shipped_files
from auvtrack.io.config import validate as validate_config

# packed parameters
P_R = 0
P_L = 1
P_KT = 2
P_KE = 3
P_J = 4
P_B = 5
P_UMAX = 6
P_KP = 7
P_KI = 8
P_KD = 9
P_TD = 10
P_TT = 11
P_AW = 12
P_K1 = 13
P_K2 = 14
P_KQ1 = 15
P_KQ2 = 16
N_PARAMS = 17

# state
X_I = 0
X_N = 1
X_INT = 2
X_W = 3
N_STATES = 4

# inputs
U_NR = 0
U_VA = 1

# anti-windup codes (p[P_AW])
AW_NONE = 0
AW_BACK_CALCULATION = 1
_AW_CODES = {"none": AW_NONE, "back-calculation": AW_BACK_CALCULATION}


def _finite(v: float, what: str) -> float:
    check_finite(v, what)
    return v


class PropellerSpec(Frozen):
    """Open-water propeller: thrust (4) and load torque, linear in the advance ratio.

    Attributes
    ----------
    diameter : float
        Propeller diameter D [m], > 0 (documentation and derived K_T0, K_Q0 only).
    k1 : float
        K1 of f = K1 |n| n - K2 |n| v_a [N/(rad/s)^2], > 0 (eq. (4)).
    k2 : float
        K2 [N/((rad/s)(m/s))], >= 0: thrust lost per unit axial inflow.
    kq1 : float
        Kq1 of Q = Kq1 |n| n - Kq2 |n| v_a [N m/(rad/s)^2], >= 0.
    kq2 : float
        Kq2 [N m/((rad/s)(m/s))], >= 0.
    """

    diameter: float = Field(gt=0.0)
    k1: float = Field(gt=0.0)
    k2: float = Field(default=0.0, ge=0.0)
    kq1: float = Field(ge=0.0)
    kq2: float = Field(default=0.0, ge=0.0)

    @field_validator("diameter", "k1", "k2", "kq1", "kq2")
    @classmethod
    def _fin(cls, v: float) -> float:
        return _finite(v, "propeller coefficients")

    @property
    def torque_thrust_ratio(self) -> float:
        """k_q = Kq1 / K1 [m]: the load torque per unit thrust the paper's G1 presumes."""
        return self.kq1 / self.k1

    def open_water(self, rho: float) -> tuple[float, float, float, float]:
        """(K_T0, a_T, K_Q0, a_Q): the dimensionless open-water line K_T = K_T0 - a_T J,
        K_Q = K_Q0 - a_Q J these coefficients correspond to in water of density ``rho``
        [kg/m^3] (inverse of the relations in the module docstring)."""
        d = self.diameter
        return (
            self.k1 * 4.0 * math.pi**2 / (rho * d**4),
            self.k2 * 2.0 * math.pi / (rho * d**3),
            self.kq1 * 4.0 * math.pi**2 / (rho * d**5),
            self.kq2 * 2.0 * math.pi / (rho * d**4),
        )


class MotorSpec(Frozen):
    """Armature-controlled DC motor (a brushless motor as its DC equivalent).

    Attributes
    ----------
    resistance : float
        Armature resistance R [ohm], > 0.
    inductance : float
        Armature inductance L [H], >= 0 (0: neglected, the current is algebraic).
    torque_constant : float
        K_t [N m/A], > 0.
    back_emf_constant : float
        K_e [V s/rad], > 0 (equal to K_t in SI for an ideal machine).
    inertia : float
        J of rotor + propeller + entrained water about the shaft [kg m^2], > 0.
    viscous_friction : float
        b [N m s/rad], >= 0 (bearings, seals, flooded gap).
    voltage_limit : float
        |u_a| <= voltage_limit [V], > 0 (supply / drive limit).
    """

    resistance: float = Field(gt=0.0)
    inductance: float = Field(ge=0.0)
    torque_constant: float = Field(gt=0.0)
    back_emf_constant: float = Field(gt=0.0)
    inertia: float = Field(gt=0.0)
    viscous_friction: float = Field(default=0.0, ge=0.0)
    voltage_limit: float = Field(gt=0.0)

    @field_validator("*")
    @classmethod
    def _fin(cls, v: float) -> float:
        return _finite(v, "motor constants")

    def delta(self, extra_damping: float = 0.0) -> np.ndarray:
        """Delta(s) = (L s + R)(J s + b + extra_damping) + K_t K_e, highest power first
        (leading zero dropped when L = 0)."""
        b = self.viscous_friction + extra_damping
        poly = np.polyadd(
            np.polymul([self.inductance, self.resistance], [self.inertia, b]),
            [self.torque_constant * self.back_emf_constant],
        )
        return np.trim_zeros(poly, "f")


class SpeedLoopSpec(Frozen):
    """PID shaft-speed loop, eq. (6), with derivative filter and anti-windup.

    Attributes
    ----------
    kp : float
        K_p [V s/rad], >= 0.
    ki : float
        K_i [V/rad], > 0 (integral action: zero steady-state speed error under load).
    kd : float
        K_d [V s^2/rad], >= 0.
    derivative_filter : float
        tau_d of K_d s / (tau_d s + 1) [s], > 0.
    anti_windup : {"back-calculation", "none"}
        Back-calculation (Astrom & Hagglund 2006, Section 3.5): x_I' = K_i e + (u_a - u_c)/T_t,
        so while the voltage is saturated the integral term settles at a finite value
        instead of growing. "none": x_I' = K_i e (windup; for comparison). Clamping
        (conditional integration) is not offered: in continuous time it slides along
        u_c = u_max, a discontinuous right-hand side that adaptive integrators crawl over.
    tracking_time : float
        T_t of back-calculation [s], > 0 (ignored with "none").
    """

    kp: float = Field(ge=0.0)
    ki: float = Field(gt=0.0)
    kd: float = Field(ge=0.0)
    derivative_filter: float = Field(gt=0.0)
    anti_windup: Literal["back-calculation", "none"] = "back-calculation"
    tracking_time: float = Field(default=1.0, gt=0.0)

    @field_validator("kp", "ki", "kd", "derivative_filter", "tracking_time")
    @classmethod
    def _fin(cls, v: float) -> float:
        return _finite(v, "speed-loop gains")


class MeasuredBollard(Frozen):
    """A measured bollard curve (thrust and shaft rate against the drive command).

    Attributes
    ----------
    source : str
        Where the numbers come from.
    supply_voltage : float
        Supply voltage of the measurement [V], > 0.
    command : list of float
        Drive command per point (e.g. PWM pulse width [us]).
    command_neutral, command_full : float
        Command of zero and of full forward output; the armature voltage is taken as
        supply_voltage (command - neutral) / (full - neutral).
    thrust : list of float
        Measured thrust [N] (signed).
    shaft_rate : list of float
        Measured shaft rate [rad/s] (signed; 0 in the drive's dead band).
    """

    source: str
    supply_voltage: float = Field(gt=0.0)
    command: tuple[float, ...]
    command_neutral: float
    command_full: float
    thrust: tuple[float, ...]
    shaft_rate: tuple[float, ...]

    @model_validator(mode="after")
    def _lengths(self) -> MeasuredBollard:
        n = len(self.command)
        if n < 2 or len(self.thrust) != n or len(self.shaft_rate) != n:
            raise ValueError(
                "command, thrust and shaft_rate must have the same length (at least 2), got "
                f"{n}, {len(self.thrust)}, {len(self.shaft_rate)}"
            )
        if self.command_full == self.command_neutral:
            raise ValueError("command_full must differ from command_neutral")
        return self

    def armature_voltage(self) -> np.ndarray:
        """Armature voltage of each point [V] (linear drive map, see the attributes)."""
        c = np.asarray(self.command, dtype=float)
        return (
            self.supply_voltage
            * (c - self.command_neutral)
            / (self.command_full - self.command_neutral)
        )


class ThrusterModelSpec(Frozen):
    """Full thruster: propeller, motor, speed loop and the allocation's thrust limit.

    Attributes
    ----------
    name : str
    description, source : str
    max_thrust : float
        Thrust limit the allocation uses [N], > 0; the motor must reach it at v_a = 0
        within its voltage limit (checked).
    propeller : PropellerSpec
    motor : MotorSpec
    speed_loop : SpeedLoopSpec
    measured_bollard : MeasuredBollard, optional
        Published measurement the data were checked against.
    """

    name: str
    description: str = ""
    source: str = ""
    max_thrust: float = Field(gt=0.0)
    propeller: PropellerSpec
    motor: MotorSpec
    speed_loop: SpeedLoopSpec
    measured_bollard: MeasuredBollard | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ThrusterModelSpec:
        check_finite(self.max_thrust, "max_thrust")
        n_top = bollard_speed(self, self.motor.voltage_limit)
        f_top = self.propeller.k1 * n_top**2
        if f_top < self.max_thrust:
            raise ValueError(
                f"max_thrust {self.max_thrust:g} N is not reachable: at the voltage limit "
                f"{self.motor.voltage_limit:g} V the motor turns the propeller at "
                f"{n_top:.6g} rad/s in bollard, {f_top:.6g} N"
            )
        for n0 in (0.0, self.n_max):
            poles = np.roots(closed_loop_tf(self, n0=n0)[1])
            if np.max(poles.real) >= 0.0:
                raise ValueError(
                    f"the linear speed loop is unstable at n0 = {n0:.6g} rad/s (closed-loop "
                    f"poles {np.round(poles, 3).tolist()}); choose other speed_loop gains"
                )
        return self

    @property
    def n_max(self) -> float:
        """Bollard shaft rate of max_thrust, sqrt(max_thrust / K1) [rad/s]."""
        return math.sqrt(self.max_thrust / self.propeller.k1)


# ---------------------------------------------------------------------------------------
# loading


def shipped_thruster_models() -> dict[str, Path]:
    """Names and files of the thruster models shipped in ``auvtrack/data/thrusters``."""
    return shipped_files("thrusters")


def load_thruster_model(name_or_path: str | Path) -> ThrusterModelSpec:
    """A shipped thruster model by name (``rexrov-2kn``, ``t200``) or a TOML file by path.

    Raises
    ------
    ConfigError
        If the file is missing or not TOML, or a key is unknown or a value invalid
        (including an unreachable max_thrust or an unstable speed loop); the message names
        the file, the key, the value and what is allowed.
    """
    path = resolve_file(name_or_path, "thrusters", "thruster model")
    return validate_config(ThrusterModelSpec, read_toml(path), file=path)


# ---------------------------------------------------------------------------------------
# packing and steady states


def pack(spec: ThrusterModelSpec) -> np.ndarray:
    """The packed parameter vector ``p`` (:data:`N_PARAMS`,) of the kernels."""
    m, c, pr = spec.motor, spec.speed_loop, spec.propeller
    p = np.empty(N_PARAMS)
    p[P_R] = m.resistance
    p[P_L] = m.inductance
    p[P_KT] = m.torque_constant
    p[P_KE] = m.back_emf_constant
    p[P_J] = m.inertia
    p[P_B] = m.viscous_friction
    p[P_UMAX] = m.voltage_limit
    p[P_KP] = c.kp
    p[P_KI] = c.ki
    p[P_KD] = c.kd
    p[P_TD] = c.derivative_filter
    p[P_TT] = c.tracking_time
    p[P_AW] = _AW_CODES[c.anti_windup]
    p[P_K1] = pr.k1
    p[P_K2] = pr.k2
    p[P_KQ1] = pr.kq1
    p[P_KQ2] = pr.kq2
    return p


def bollard_speed(spec: ThrusterModelSpec, voltage: float) -> float:
    """Steady shaft rate at a constant armature voltage with v_a = 0 (open loop) [rad/s].

    Solves K_t (u - K_e n) / R = b n + Kq1 |n| n, i.e. Kq1 n^2 + (b + K_t K_e / R) n
    - K_t |u| / R = 0 for n with the sign of u (the root that does not cancel).

    Parameters
    ----------
    spec : ThrusterModelSpec
    voltage : float
        Armature voltage u [V].
    """
    return steady_speed(spec, voltage, 0.0)


def steady_speed(spec: ThrusterModelSpec, voltage: float, v_a: float = 0.0) -> float:
    """Steady shaft rate at a constant armature voltage and axial inflow (open loop) [rad/s].

    Solves K_t (u - K_e n) / R = b n + |n| (Kq1 n - Kq2 v_a) for n with the sign of u. With
    s = sign(u) and m = |n| this is Kq1 m^2 + (b + K_t K_e / R - s Kq2 v_a) m - K_t |u| / R
    = 0, whose positive root is unique (evaluated without cancellation).

    Parameters
    ----------
    spec : ThrusterModelSpec
    voltage : float
        Armature voltage u [V].
    v_a : float
        Axial inflow [m/s] (positive: the thruster advances along its thrust axis).
    """
    m, pr = spec.motor, spec.propeller
    if voltage == 0.0:
        return 0.0
    sgn = math.copysign(1.0, voltage)
    a = pr.kq1
    bb = (
        m.viscous_friction
        + m.torque_constant * m.back_emf_constant / m.resistance
        - sgn * pr.kq2 * v_a
    )
    c = m.torque_constant * abs(voltage) / m.resistance
    if a == 0.0:
        if bb <= 0.0:
            raise ValueError(
                f"no steady shaft rate at {voltage:g} V and v_a = {v_a:g} m/s: the inflow "
                "drives the unloaded propeller faster than the motor brakes it"
            )
        n = c / bb
    elif bb >= 0.0:
        n = 2.0 * c / (bb + math.sqrt(bb * bb + 4.0 * a * c))
    else:
        n = (-bb + math.sqrt(bb * bb + 4.0 * a * c)) / (2.0 * a)
    return sgn * n


def saturation_thrust(spec: ThrusterModelSpec, v_a: float = 0.0) -> tuple[float, float]:
    """Steady thrust (reverse, forward) at the armature-voltage limit -u_max, +u_max [N].

    The thrust the motor can hold with the voltage saturated: f = K1 |n| n - K2 |n| v_a at
    n = :func:`steady_speed` (spec, -+u_max, v_a). At v_a = 0 the two are -+K1 n_sat^2. The
    allocation's ``max_thrust`` is a separate, lower limit (checked reachable at v_a = 0).
    """
    u_max = spec.motor.voltage_limit
    pr = spec.propeller
    out = []
    for u in (-u_max, u_max):
        n = steady_speed(spec, u, v_a)
        out.append(abs(n) * (pr.k1 * n - pr.k2 * v_a))
    return out[0], out[1]


def steady_state(spec: ThrusterModelSpec, n_r: float, v_a: float = 0.0) -> np.ndarray:
    """Equilibrium state of the (unsaturated) loop at a constant set-point (N_STATES,).

    n = n_r (integral action), i_a = (b n + Q(n, v_a)) / K_t, x_I = u_a = R i_a + K_e n,
    w = 0.

    Parameters
    ----------
    spec : ThrusterModelSpec
    n_r : float
        Shaft-rate set-point [rad/s].
    v_a : float
        Axial inflow [m/s].

    Raises
    ------
    ValueError
        If the equilibrium needs more than the voltage limit (the loop would saturate).
    """
    m, pr = spec.motor, spec.propeller
    q = abs(n_r) * (pr.kq1 * n_r - pr.kq2 * v_a)
    i_a = (m.viscous_friction * n_r + q) / m.torque_constant
    u = m.resistance * i_a + m.back_emf_constant * n_r
    if abs(u) > m.voltage_limit:
        raise ValueError(
            f"set-point {n_r:g} rad/s at v_a = {v_a:g} m/s needs {u:.6g} V, beyond the "
            f"voltage limit {m.voltage_limit:g} V"
        )
    x = np.zeros(N_STATES)
    x[X_I] = i_a
    x[X_N] = n_r
    x[X_INT] = u
    return x


# ---------------------------------------------------------------------------------------
# linear models: transfer functions (num, den), highest power first (scipy.signal)

Tf = tuple[np.ndarray, np.ndarray]


def load_damping(spec: ThrusterModelSpec, n0: float = 0.0, v_a0: float = 0.0) -> float:
    """dQ/dn at (n0, v_a0) = 2 Kq1 |n0| - Kq2 sign(n0) v_a0 [N m s/rad] (0 at n0 = 0): the
    damping the propeller load adds to b when it is linearised about an operating point."""
    pr = spec.propeller
    sgn = 0.0 if n0 == 0.0 else math.copysign(1.0, n0)
    return 2.0 * pr.kq1 * abs(n0) - pr.kq2 * sgn * v_a0


def g1_tf(spec: ThrusterModelSpec) -> Tf:
    """G1(s) of eq. (5), n1 = G1(s) f: shaft rate per unit thrust through the load torque
    k_q f, G1 = -k_q (L s + R) / Delta(s) (module docstring) [rad/s per N]."""
    m = spec.motor
    kq = spec.propeller.torque_thrust_ratio
    num = np.trim_zeros(-kq * np.array([m.inductance, m.resistance]), "f")
    return (num if num.size else np.zeros(1)), m.delta()


def g2_tf(spec: ThrusterModelSpec, extra_damping: float = 0.0) -> Tf:
    """G2(s) of eq. (5), n2 = G2(s) u_a: G2 = K_t / Delta(s) [rad/s per V].

    ``extra_damping`` [N m s/rad] is added to b (e.g. :func:`load_damping`)."""
    m = spec.motor
    return np.array([m.torque_constant]), m.delta(extra_damping)


def pid_tf(spec: ThrusterModelSpec) -> Tf:
    """G_PID(s) of eq. (6), K_p + K_i / s + K_d s / (tau_d s + 1) [V per rad/s]:
    ((K_p tau_d + K_d) s^2 + (K_p + K_i tau_d) s + K_i) / (tau_d s^2 + s)."""
    c = spec.speed_loop
    tau = c.derivative_filter
    num = np.array([c.kp * tau + c.kd, c.kp + c.ki * tau, c.ki])
    return np.trim_zeros(num, "f"), np.array([tau, 1.0, 0.0])


def open_loop_tf(spec: ThrusterModelSpec, n0: float = 0.0, v_a0: float = 0.0) -> Tf:
    """G2(s) G_PID(s), the system (42)-(43) the observer realises (order m = deg den)."""
    gn, gd = g2_tf(spec, load_damping(spec, n0, v_a0))
    cn, cd = pid_tf(spec)
    return np.polymul(gn, cn), np.polymul(gd, cd)


def closed_loop_tf(spec: ThrusterModelSpec, n0: float = 0.0, v_a0: float = 0.0) -> Tf:
    """n / n_r = G_PID G2 / (1 + G_PID G2) of the unsaturated loop (5)-(6).

    With ``n0 = 0`` (default) this is the paper's structure with the thrust f a separate
    input (n1 = G1 f); with ``n0 != 0`` the propeller load is linearised about the
    operating point (n0, v_a0) and its damping :func:`load_damping` added to b.
    """
    on, od = open_loop_tf(spec, n0, v_a0)
    return on, np.polyadd(od, on)


def closed_loop_g1_tf(spec: ThrusterModelSpec) -> Tf:
    """n / f of the closed loop, G1 / (1 + G_PID G2) [rad/s per N]: how the thrust (through
    the load torque k_q f) moves the shaft against the speed loop, paper eqs. (59)-(60)
    (which write 1 - g_PID g2, module docstring). With :func:`closed_loop_tf` (n0 = 0) it
    gives the paper's structure n = T n_r + G1 S f exactly for Q = k_q f (v_a = 0).
    Numerator -k_q (L s + R) s (tau_d s + 1), denominator that of :func:`closed_loop_tf`."""
    gn = g1_tf(spec)[0]
    cd = pid_tf(spec)[1]
    on, od = open_loop_tf(spec)
    return np.trim_zeros(np.polymul(gn, cd), "f"), np.polyadd(od, on)


def load_tf(spec: ThrusterModelSpec, n0: float = 0.0, v_a0: float = 0.0) -> Tf:
    """n / Q_L of the closed loop: shaft rate per unit load torque added on the shaft,
    -(L s + R) S(s) / Delta(s) with S = 1 / (1 + G_PID G2) [rad/s per N m]."""
    m = spec.motor
    on, od = open_loop_tf(spec, n0, v_a0)
    cd = pid_tf(spec)[1]
    num = np.trim_zeros(-np.polymul([m.inductance, m.resistance], cd), "f")
    return num, np.polyadd(od, on)


def cancelling_speed_loop(
    spec: ThrusterModelSpec,
    w_n: float,
    zeta: float,
    n0: float | None = None,
    anti_windup: Literal["back-calculation", "none"] = "back-calculation",
) -> SpeedLoopSpec:
    """PID gains whose two zeros cancel the motor's poles at the operating point (n0, v_a = 0)
    (the design rule of the shipped thrusters, docs/thrusters.md).

    With Delta(s) = L J (s^2 + d1 s + d0) (propeller load linearised at n0, :func:`load_damping`)
    the PID numerator is made k (s^2 + d1 s + d0); then G_PID G2 = w_c / (s (tau_d s + 1)),
    w_c = k K_t / (L J), and the closed loop there is w_c / (tau_d s^2 + s + w_c), i.e.
    w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) with

        tau_d = 1 / (2 zeta w_n),  k = w_n^2 tau_d L J / K_t,
        K_i = k d0,  K_p = k d1 - K_i tau_d,  K_d = k - K_p tau_d,

    and T_t = sqrt(T_i T_d) = sqrt(K_d / K_i) (Astrom & Hagglund 2006, Section 3.5). Away
    from n0 the cancellation is inexact and the loop is no longer second order.

    Parameters
    ----------
    spec : ThrusterModelSpec
        Motor and propeller (its own speed_loop is ignored); needs L > 0.
    w_n : float
        Natural frequency of the designed closed loop [rad/s], > 0.
    zeta : float
        Its damping ratio, > 0 (> 1: two real poles).
    n0 : float, optional
        Shaft rate of the cancellation [rad/s]; default ``spec.n_max`` (rated bollard).
    anti_windup : {"back-calculation", "none"}

    Raises
    ------
    ValueError
        If L = 0, w_n or zeta is not positive, or the rule gives K_p < 0 or K_d < 0 (the
        derivative filter must be faster than the motor's fast pole).
    """
    m = spec.motor
    if m.inductance <= 0.0:
        raise ValueError("cancelling_speed_loop needs L > 0 (two motor poles to cancel)")
    if not (w_n > 0.0 and zeta > 0.0 and math.isfinite(w_n) and math.isfinite(zeta)):
        raise ValueError(f"w_n and zeta must be positive and finite, got {w_n!r}, {zeta!r}")
    n_op = spec.n_max if n0 is None else n0
    lj, d1lj, d0lj = m.delta(load_damping(spec, n_op))
    tau = 1.0 / (2.0 * zeta * w_n)
    k = w_n * w_n * tau * lj / m.torque_constant
    ki = k * d0lj / lj
    kp = k * d1lj / lj - ki * tau
    kd = k - kp * tau
    if kp < 0.0 or kd < 0.0:
        raise ValueError(
            f"w_n = {w_n:g} rad/s, zeta = {zeta:g} give K_p = {kp:.6g}, K_d = {kd:.6g}; "
            "both must be >= 0 (choose a larger 2 zeta w_n)"
        )
    tt = math.sqrt(kd / ki) if kd > 0.0 else kp / ki
    return SpeedLoopSpec(
        kp=kp,
        ki=ki,
        kd=kd,
        derivative_filter=tau,
        anti_windup=anti_windup,
        tracking_time=tt,
    )


@dataclass(frozen=True)
class LinearChain:
    """State-space realisation x' = A x + B u, y = C x + D u with named signals.

    For L > 0: states [i_a, n, x_I, w]; for L = 0: [n, x_I, w] (i_a algebraic).
    Inputs [n_r (rad/s), Q_L (N m load torque on the shaft)]; outputs
    [n (rad/s), u_c (V, the unsaturated controller voltage)].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...] = ("n_r", "Q_L")
    outputs: tuple[str, ...] = ("n", "u_c")


def state_space(spec: ThrusterModelSpec, n0: float = 0.0, v_a0: float = 0.0) -> LinearChain:
    """Linear motor + PID chain (unsaturated) for exact (matrix-exponential) integration.

    The same equations as :func:`thruster_rhs` with u_a = u_c and the propeller torque as
    the input Q_L (with ``n0 != 0`` the load is linearised: Q = Q_L + dQ/dn (n - n0) and
    Q_L is then the torque not explained by that slope, :func:`load_damping`).
    """
    m, c = spec.motor, spec.speed_loop
    r, ind, kt, ke, jj = (
        m.resistance,
        m.inductance,
        m.torque_constant,
        m.back_emf_constant,
        m.inertia,
    )
    b = m.viscous_friction + load_damping(spec, n0, v_a0)
    tau = c.derivative_filter
    g = c.kp + c.kd / tau  # u_c = g (n_r - n) + x_I - (K_d / tau) w
    h = c.kd / tau
    if ind > 0.0:
        a = np.array(
            [
                [-r / ind, -(g + ke) / ind, 1.0 / ind, -h / ind],
                [kt / jj, -b / jj, 0.0, 0.0],
                [0.0, -c.ki, 0.0, 0.0],
                [0.0, -1.0 / tau, 0.0, -1.0 / tau],
            ]
        )
        bm = np.array([[g / ind, 0.0], [0.0, -1.0 / jj], [c.ki, 0.0], [1.0 / tau, 0.0]])
        cm = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -g, 1.0, -h]])
        states: tuple[str, ...] = ("i_a", "n", "x_I", "w")
    else:
        k = kt / (r * jj)  # n' = k (u_c - K_e n) - b n / J - Q_L / J
        a = np.array(
            [
                [-k * (g + ke) - b / jj, k, -k * h],
                [-c.ki, 0.0, 0.0],
                [-1.0 / tau, 0.0, -1.0 / tau],
            ]
        )
        bm = np.array([[k * g, -1.0 / jj], [c.ki, 0.0], [1.0 / tau, 0.0]])
        cm = np.array([[1.0, 0.0, 0.0], [-g, 1.0, -h]])
        states = ("n", "x_I", "w")
    dm = np.array([[0.0, 0.0], [g, 0.0]])
    return LinearChain(A=a, B=bm, C=cm, D=dm, states=states)


@dataclass(frozen=True)
class StepMetrics:
    """Unit set-point step response of the linear closed loop.

    Attributes
    ----------
    rise_time : float
        10 % to 90 % of the final value [s].
    overshoot : float
        Peak above the final value, fraction of it.
    settling_time : float
        Last time the response is outside +-2 % of the final value [s].
    """

    rise_time: float
    overshoot: float
    settling_time: float


def bandwidth(spec: ThrusterModelSpec, n0: float = 0.0, v_a0: float = 0.0) -> float:
    """-3 dB bandwidth of the closed shaft-speed loop :func:`closed_loop_tf` [rad/s]:
    the lowest omega with |T(j omega)| = |T(0)| / sqrt(2) (grid from
    ``scipy.signal.freqresp``, refined by Brent's method)."""
    from scipy import optimize, signal  # here: scipy.signal costs a second at import

    num, den = closed_loop_tf(spec, n0, v_a0)
    dc = abs(np.polyval(num, 0.0) / np.polyval(den, 0.0))
    scale = float(np.max(np.abs(np.roots(den))))
    w = np.logspace(math.log10(scale) - 6.0, math.log10(scale) + 2.0, 4001)
    _, h = signal.freqresp((num, den), w)
    below = np.nonzero(np.abs(h) < dc / math.sqrt(2.0))[0]
    if below.size == 0 or below[0] == 0:
        raise ValueError("no -3 dB crossing found in the frequency grid")
    k = int(below[0])

    def gap(om: float) -> float:
        val = np.polyval(num, 1j * om) / np.polyval(den, 1j * om)
        return float(abs(val) - dc / math.sqrt(2.0))

    return float(optimize.brentq(gap, w[k - 1], w[k], xtol=1e-12, rtol=1e-12))


def step_metrics(spec: ThrusterModelSpec, n0: float = 0.0, v_a0: float = 0.0) -> StepMetrics:
    """Rise time, overshoot and settling time of :func:`closed_loop_tf` from
    ``scipy.signal.step`` on a grid fine enough for the fastest pole."""
    from scipy import signal

    num, den = closed_loop_tf(spec, n0, v_a0)
    poles = np.roots(den)
    slow = float(np.min(np.abs(poles.real)))
    fast = float(np.max(np.abs(poles)))
    t_end = 12.0 / slow
    t = np.linspace(0.0, t_end, max(20001, int(40.0 * fast * t_end)))
    _, y = signal.step((num, den), T=t)
    final = float(np.polyval(num, 0.0) / np.polyval(den, 0.0))
    yn = y / final
    i10 = int(np.argmax(yn >= 0.1))
    i90 = int(np.argmax(yn >= 0.9))

    def cross(i: int, level: float) -> float:
        return float(t[i - 1] + (level - yn[i - 1]) * (t[i] - t[i - 1]) / (yn[i] - yn[i - 1]))

    outside = np.nonzero(np.abs(yn - 1.0) > 0.02)[0]
    return StepMetrics(
        rise_time=cross(i90, 0.9) - cross(i10, 0.1),
        overshoot=max(0.0, float(yn.max()) - 1.0),
        settling_time=float(t[outside[-1] + 1]) if outside.size else 0.0,
    )


# ---------------------------------------------------------------------------------------
# nonlinear kernels


@njit(cache=True)
def thrust(n: float, v_a: float, p: np.ndarray) -> float:
    """Thrust f = K1 |n| n - K2 |n| v_a of eq. (4) [N] (shaft rate n [rad/s], inflow v_a
    [m/s], packed parameters p)."""
    return static_thrust(n, v_a, p[P_K1], p[P_K2])


@njit(cache=True)
def load_torque(n: float, v_a: float, p: np.ndarray) -> float:
    """Propeller torque Q = Kq1 |n| n - Kq2 |n| v_a on the shaft [N m]."""
    return abs(n) * (p[P_KQ1] * n - p[P_KQ2] * v_a)


@njit(cache=True)
def controller_voltage(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> float:
    """Unsaturated PID output u_c = K_p e + x_I + (K_d / tau_d)(e - w), e = n_r - n [V]."""
    e = u[U_NR] - x[X_N]
    return p[P_KP] * e + x[X_INT] + p[P_KD] / p[P_TD] * (e - x[X_W])


@njit(cache=True)
def armature_voltage(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> float:
    """Applied armature voltage u_a = sat(u_c) in [-u_max, u_max] [V]."""
    return min(max(controller_voltage(x, u, p), -p[P_UMAX]), p[P_UMAX])


@njit(cache=True)
def armature_current(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> float:
    """Armature current [A]: the state x[0] for L > 0, (u_a - K_e n) / R for L = 0."""
    if p[P_L] > 0.0:
        return x[X_I]
    return (armature_voltage(x, u, p) - p[P_KE] * x[X_N]) / p[P_R]


@njit(cache=True)
def thruster_rhs(t: float, x: np.ndarray, u: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """x' of one thruster's nonlinear chain into ``out`` (no allocation).

    Parameters
    ----------
    t : float
        Time [s] (unused: the chain is time-invariant).
    x : (4,) float
        [i_a (A), n (rad/s), x_I (V), w (rad/s)] (module docstring).
    u : (2,) float
        [n_r (rad/s), v_a (m/s)].
    p : (17,) float
        Packed parameters (:func:`pack`).
    out : (4,) float
        Receives x'. For L = 0, out[0] = 0 (the current is algebraic).
    """
    shaft_loop_rhs(x, u[U_NR], u[U_VA], p, out)


@njit(cache=True, inline="always")
def shaft_loop_rhs(x: np.ndarray, n_r: float, v_a: float, p: np.ndarray, out: np.ndarray) -> float:
    """:func:`thruster_rhs` with the inputs as numbers (the thruster chains call it with no
    input array to fill); returns the unsaturated PID output u_c [V]
    (:func:`controller_voltage`)."""
    e = n_r - x[X_N]
    u_c = p[P_KP] * e + x[X_INT] + p[P_KD] / p[P_TD] * (e - x[X_W])
    u_max = p[P_UMAX]
    u_a = min(max(u_c, -u_max), u_max)
    n = x[X_N]
    if p[P_L] > 0.0:
        i_a = x[X_I]
        out[X_I] = (u_a - p[P_R] * i_a - p[P_KE] * n) / p[P_L]
    else:
        i_a = (u_a - p[P_KE] * n) / p[P_R]
        out[X_I] = 0.0
    q = abs(n) * (p[P_KQ1] * n - p[P_KQ2] * v_a)
    out[X_N] = (p[P_KT] * i_a - p[P_B] * n - q) / p[P_J]
    di = p[P_KI] * e
    if p[P_AW] == AW_BACK_CALCULATION:
        di += (u_a - u_c) / p[P_TT]
    out[X_INT] = di
    out[X_W] = (e - x[X_W]) / p[P_TD]
    return u_c


@njit(cache=True)
def derivatives(t: float, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """x' = :func:`thruster_rhs` returned as a new array (the library's one dynamics
    signature ``derivatives(t, x, u, params) -> x_dot``; the engine calls the in-place
    form)."""
    out = np.empty(N_STATES)
    thruster_rhs(t, x, u, p, out)
    return out
