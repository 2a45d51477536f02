"""A sliding-mode path-tracking controller in plain Python, for auvtrack's sampled loop.

The textbook design for marine vehicles (Slotine and Li 1991, ch. 7; Fossen 2021, sec.
16.3): a virtual reference velocity nu_r = J^-1(eta) (eta_r' - Lambda e), e = eta - eta_r
(yaw error wrapped to (-pi, pi]), the sliding variable s = nu - nu_r (body frame), and

    tau = M nu_r' + C(nu) nu_r + D(nu) nu_r - g(eta) - K_d s - K sat(s / phi),

with the vehicle's nominal model (its parameters at the start, ``setup.vehicle``: the
controller is not told of the samples it picks up or of sloshing) and the boundary layer phi
that turns the switching term into a saturation, so that the sampled loop does not chatter.
On s = 0 the error obeys e' = -Lambda e (for the pose, in the earth frame). nu_r' is
J^-1 (eta_r'' - Lambda e' - J' nu_r), with e' = J nu - eta_r' from the measurement.

Run it with ``auvtrack run examples/sliding-mode.toml`` (docs/python-controllers.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auvtrack.control.base import Command
from auvtrack.dynamics.kinematics import jacobian, jacobian_dot, jacobian_inv


class SlidingMode:
    """Sliding-mode control with a boundary layer.

    Parameters
    ----------
    lam : 6 floats
        Lambda, the sliding surface's bandwidth per DOF [1/s].
    k_d : 6 floats
        Linear gain on s [N s/m, N m s/rad].
    k_switch : 6 floats
        Switching gain [N, N m]: the bound on the model error it rejects.
    phi : 6 floats
        Boundary-layer width [m/s, rad/s].
    """

    def __init__(
        self,
        lam: tuple[float, ...] = (1.0, 1.0, 1.0, 3.0, 3.0, 1.0),
        k_d: tuple[float, ...] = (2.5e4, 2.5e4, 3.75e4, 2.5e4, 5e4, 1.25e4),
        k_switch: tuple[float, ...] = (300.0, 300.0, 300.0, 100.0, 100.0, 100.0),
        phi: tuple[float, ...] = (0.02, 0.02, 0.02, 0.01, 0.01, 0.01),
    ) -> None:
        self.lam = np.asarray(lam, dtype=float)
        self.k_d = np.asarray(k_d, dtype=float)
        self.k_switch = np.asarray(k_switch, dtype=float)
        self.phi = np.asarray(phi, dtype=float)
        self.parameters = {"lam": lam, "k_d": k_d, "k_switch": k_switch, "phi": phi}

    def reset(self, setup: Any) -> None:
        self.model = setup.vehicle.structure(setup.t0)  # the nominal model, at the start
        self.j = np.empty((6, 6))
        self.j_inv = np.empty((6, 6))
        self.j_dot = np.empty((6, 6))

    def update(self, t: float, m: Any) -> Command:
        eta, nu = m.eta_n.copy(), m.nu_b.copy()  # the views are read-only
        e = eta - m.eta_r_n
        e[5] = np.pi - (np.pi - e[5]) % (2.0 * np.pi)  # yaw error in (-pi, pi]
        jacobian(eta, self.j)
        jacobian_inv(eta, self.j_inv)
        eta_dot = self.j @ nu
        jacobian_dot(eta, eta_dot, self.j_dot)
        nu_r = self.j_inv @ (m.eta_r_dot_n - self.lam * e)
        e_dot = eta_dot - m.eta_r_dot_n
        nu_r_dot = self.j_inv @ (m.eta_r_ddot_n - self.lam * e_dot - self.j_dot @ nu_r)
        s = nu - nu_r
        mod = self.model
        k = self.j[0:3, 0:3].T @ np.array([0.0, 0.0, 1.0])  # gravity's direction, body frame
        g = mod.B1 @ np.concatenate([k, np.zeros(3)]) + mod.B2 @ np.concatenate([np.zeros(3), k])
        tau = (
            mod.M @ nu_r_dot
            + mod.coriolis(nu) @ nu_r
            + mod.damping(nu) @ nu_r
            - g
            - self.k_d * s
            - self.k_switch * np.clip(s / self.phi, -1.0, 1.0)
        )
        return Command(tau, {"s": s})
