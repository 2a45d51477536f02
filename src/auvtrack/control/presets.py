"""Gains of the speed-gradient law (paper eqs. (10)-(12)) as data files, and the measure of
what the adaptive law has learned along a mission.

Gains files live in ``auvtrack/data/controllers`` (one TOML file per preset) or anywhere on
disk. A file holds::

    name = "paper"
    description = "..."            # optional, one line
    source = "..."                 # optional: where the numbers come from
    K_p = [1, 1, 1, 3, 3, 1]       # scalar, 6 numbers (diagonal) or 6x6 [1/s]
    K_v = [5e4, 5e4, 7.5e4, 5e4, 1e5, 2.5e4]   # scalar, 6 or 6x6 [N s/m, N m s/rad]
    gamma = [4, 4, ..., 0.16]      # 17 entries Gamma_1..Gamma_17, each scalar, 6 or 6x6
    adapt = [true, ...]            # optional, 17 booleans (adaptation on/off per group)
    leakage = [0.0, ...]           # optional, 17 numbers sigma_k >= 0
    e_modification = [0.0, ...]    # optional, 17 numbers nu_k >= 0 (docs/controller.md,
    dead_zone = 0.0                # optional, d0 >= 0 [m/s, rad/s]    "Robust adaptation")
    projection_radius = [...]      # optional, 17 numbers M_k > 0

and is checked like every configuration file: unknown keys, a missing key and a gain that is
not symmetric positive (semi-)definite are :class:`~auvtrack.errors.ConfigError` naming the
file, the key and the value. Shipped presets: ``paper`` (the case study of paper Section 7),
``learning`` (docs/learning.md) and ``bluerov2-heavy`` (the paper's gains carried over to the
BlueROV2 Heavy by :func:`similar_gains`, docs/bluerov2.md).

:func:`similar_gains` is the tuning rule that carries the paper's gains, tuned for a work-class
ROV of about two tonnes, to another vehicle by dynamic similarity of its inertia: the same
closed-loop rates per degree of freedom, the same relative adaptation rates.

The adaptive law never uses the ideal matrices U_k*, but how far it has come towards them is
what a user of a "learning" preset wants to see. ``||U_k - U_k*||_F`` (the ``u_error``
channel) cannot show it: entries of U_14 and U_15 multiply regressor entries that are
identically zero (phi_14 = [k; 0], phi_15 = [0; k]), U_14[:, :3] and U_15[:, 3:] multiply the
same k (only their sum is identifiable), U_i[:, j] and U_j[:, i] multiply the same product
v_i v_j, and entries multiplying weakly excited regressors move slowly whatever the gain.
:func:`identifiable_errors` measures instead, per group G, the RMS along the mission of the
wrench that the group's error would produce::

    e_G(t) = sqrt( mean_s | sum_{k in G} (U_k(t) - U_k*) phi_k(s) |^2 ),

where phi_k(s) are the regressors of eq. (11) on the reference path tracked exactly
(v = J^-1 eta_r', d = v_virt', v~ = 0) at the samples s of the mission. This is
``|| (U - U*) R^(1/2) ||_F`` with R the regressors' second-moment matrix: the projection of
the error onto the subspace the mission excites, weighted by how strongly it is excited. It is
zero exactly when the group reproduces the plant's forces along the whole mission, and with
U(0) = 0 its initial value is the RMS force of the plant term the group models.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from auvtrack.control.speed_gradient import (
    N_U,
    Mat,
    SpeedGradientGains,
    ideal_matrices,
    paper_gains,
    regressors,
    tracking_errors,
)
from auvtrack.dynamics.kinematics import jacobian_inv
from auvtrack.dynamics.vehicle import Vehicle, load_vehicle
from auvtrack.io.config import Frozen, read_toml, resolve_file, shipped_files, validate

#: Keys of a gains file that are handed to :class:`SpeedGradientGains`.
_GAIN_KEYS = (
    "K_p",
    "K_v",
    "gamma",
    "adapt",
    "leakage",
    "e_modification",
    "dead_zone",
    "projection_radius",
)

#: Groups of :func:`identifiable_errors`: name -> indices (0-based) of U_1..U_17.
#: C: U_1..U_6 together (U_i[:, j] and U_j[:, i] both multiply v_i v_j); Dl: U_7;
#: Dq: U_8..U_13; restoring: U_14 and U_15 together (both multiply k); M: U_16;
#: all: U_1..U_17 (the mismatch sum_k (U_k - U_k*) phi_k along the mission).
#: U_17 alone is left out: its regressor -v~ is zero on the path.
IDENTIFIABLE_GROUPS: dict[str, tuple[int, ...]] = {
    "C": tuple(range(6)),
    "Dl": (6,),
    "Dq": tuple(range(7, 13)),
    "restoring": (13, 14),
    "M": (15,),
    "all": tuple(range(N_U)),
}


class GainsFile(Frozen):
    """A gains file (module docstring). The gain keys are checked by
    :class:`SpeedGradientGains`; this model checks the keys and the descriptive fields.

    Attributes
    ----------
    name : str
    description : str
    source : str
        Where the numbers come from (paper section, design note).
    K_p, K_v, gamma, adapt, leakage, e_modification, dead_zone, projection_radius
        As :class:`SpeedGradientGains` (all but K_p, K_v and gamma optional).
    """

    name: str = Field(min_length=1)
    description: str = ""
    source: str = ""
    K_p: Any
    K_v: Any
    gamma: Any
    adapt: Any = None
    leakage: Any = None
    e_modification: Any = None
    dead_zone: Any = None
    projection_radius: Any = None


@dataclass(frozen=True)
class GainsPreset:
    """A loaded gains file: its descriptive fields, the validated gains and the file."""

    name: str
    description: str
    source: str
    gains: SpeedGradientGains
    file: str


def shipped_gains() -> dict[str, Path]:
    """Names and files of the gains presets shipped in ``auvtrack/data/controllers``."""
    return shipped_files("controllers")


def load_preset(name_or_path: str | Path) -> GainsPreset:
    """A gains preset by shipped name (``paper``, ``learning``) or a gains file by path.

    Raises
    ------
    ConfigError
        If the name is unknown, the file is missing or not TOML, a key is unknown or missing,
        or a gain is not what :class:`SpeedGradientGains` allows (K_p, K_v symmetric positive
        semi-definite; each Gamma_k symmetric positive definite; 17 entries per list); the
        message names the file, the key and the value.
    """
    path = resolve_file(name_or_path, "controllers", "gains preset")
    data = read_toml(path)
    meta = validate(GainsFile, data, file=path)
    gains = validate(
        SpeedGradientGains,
        {k: data[k] for k in _GAIN_KEYS if data.get(k) is not None},
        file=path,
    )
    return GainsPreset(meta.name, meta.description, meta.source, gains, str(path))


def load_gains(name_or_path: str | Path) -> SpeedGradientGains:
    """The gains of a preset (shipped name or path); see :func:`load_preset`."""
    return load_preset(name_or_path).gains


#: The vehicle the paper's gains (:func:`~auvtrack.control.speed_gradient.paper_gains`) are
#: taken to be tuned for: a work-class ROV of about two tonnes (derivation note).
SIMILARITY_BASE_VEHICLE = "rexrov"


def similarity_ratios(
    vehicle: Vehicle | str | Path,
    base_vehicle: Vehicle | str | Path = SIMILARITY_BASE_VEHICLE,
    *,
    time: float = 0.0,
) -> np.ndarray:
    """The ratios s_i = M_ii / M_ii,base of the inertia diagonals (M = M_RB + M_A) at ``time``.

    Parameters
    ----------
    vehicle, base_vehicle : Vehicle, or a shipped name or path
        The vehicle to tune and the one the base gains were tuned for.
    time : float
        Instant of M [s] (its parameters before any later sample pickup).

    Returns
    -------
    (6,) float
        s_i, dimensionless per DOF [surge, sway, heave, roll, pitch, yaw], all > 0.
    """
    m = np.diag(_vehicle(vehicle).structure(time).M)
    m0 = np.diag(_vehicle(base_vehicle).structure(time).M)
    return np.asarray(m / m0, dtype=float)


def similar_gains(
    vehicle: Vehicle | str | Path,
    base: SpeedGradientGains | None = None,
    base_vehicle: Vehicle | str | Path = SIMILARITY_BASE_VEHICLE,
    *,
    time: float = 0.0,
) -> SpeedGradientGains:
    """Speed-gradient gains for ``vehicle`` by dynamic similarity with ``base`` on
    ``base_vehicle`` (the paper's Section 7 gains on the RexROV by default).

    With S = diag(s_i), s_i = M_ii / M_ii,base (:func:`similarity_ratios`; M = M_RB + M_A):

        K_p     = K_p,base                                  [1/s]
        K_v     = S^(1/2) K_v,base S^(1/2)      (diagonal: K_v,i = s_i K_v,i,base)
        Gamma_k = S^(1/2) Gamma_k,base S^(1/2)  (scalar gamma I: diag(gamma s_i))

    adaptation switches and leakage unchanged. Why (docs/bluerov2.md): the law's error
    dynamics with the plant compensated are eta~' = J v~ - K_p eta~ and M v~' = -K_v v~ -
    J^T eta~ (derivation note), so K_p is a rate and keeps its value, and diag(M)^-1 K_v
    holds the velocity-loop rates K_v,i / M_ii, which the rule keeps per DOF:
    diag(M)^(-1/2) K_v diag(M)^(-1/2) is the same matrix for both vehicles. Row i of every
    U_k* is a force or moment of DOF i; if it scales with M_ii, U_k' = -Gamma_k v~ phi_k^T
    keeps its relative rate (U_k' / U_k*) with Gamma_k scaled like K_v, and the two parts of
    V (eq. (14)), 1/2 v~^T M v~ and 1/2 tr((U_k - U_k*)^T Gamma_k^-1 (U_k - U_k*)), scale
    alike. Linear damping is left out on purpose: once U_7 -> D_l the law cancels it, and
    the rate it guarantees (V' = -v~^T K_v v~ - ...) is that of K_v alone.

    Applied to the base vehicle itself, s_i = 1 exactly and the base gains come back
    entry for entry.

    Parameters
    ----------
    vehicle : Vehicle, or a shipped name or path
        The vehicle to tune.
    base : SpeedGradientGains, optional
        Gains tuned for ``base_vehicle``; :func:`paper_gains` when None.
    base_vehicle : Vehicle, or a shipped name or path
        The vehicle ``base`` is tuned for (the RexROV).
    time : float
        Instant of both inertia matrices [s].

    Returns
    -------
    SpeedGradientGains
        K_v and Gamma_k as 6 numbers (diagonal) where the base entry is a scalar or
        diagonal, 6x6 where it is a full matrix.
    """
    base = paper_gains() if base is None else base
    s = similarity_ratios(vehicle, base_vehicle, time=time)
    return base.model_copy(
        update={
            "K_v": _similar(base.K_v, s),
            "gamma": [_similar(g, s) for g in base.gamma],
        }
    )


def _vehicle(v: Vehicle | str | Path) -> Vehicle:
    return v if isinstance(v, Vehicle) else load_vehicle(v)


def _similar(value: Mat, s: np.ndarray) -> Mat:
    """S^(1/2) A S^(1/2) for A given as a scalar (A = a I), 6 numbers (diagonal) or 6x6."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return [float(a) * float(x) for x in s]
    if a.ndim == 1:
        return [float(x) for x in a * s]
    r = np.sqrt(s)
    return (r[:, None] * a * r[None, :]).tolist()


def mission_regressors(reference: Any, interval: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The 17 regressors of eq. (11) along a reference tracked exactly.

    On the path eta = eta_r, v = J^-1(eta_r) eta_r', so eta~ = 0, v~ = 0 and
    d = v_virt' = -J^-1 J' J^-1 eta_r' + J^-1 eta_r'' (derivation note), independent of K_p.

    Parameters
    ----------
    reference : Reference or Mission
        The path (a Mission's ``reference`` is used).
    interval : float
        Sampling interval [s], > 0; samples from t_start to t_end inclusive.

    Returns
    -------
    t : (m,) float
        Sample times [s].
    phi : (m, 17, 6) float
        phi_1..phi_17 at each sample (phi_17 = -v~ = 0), SI units of eq. (11).
    """
    ref = getattr(reference, "reference", reference)
    if not interval > 0.0:
        raise ValueError(f"interval must be > 0, got {interval!r}")
    n = int(np.floor((ref.t_end - ref.t_start) / interval + 1e-9)) + 1
    t = ref.t_start + interval * np.arange(n)
    phi = np.empty((n, N_U, 6))
    jinv = np.empty((6, 6))
    kp = np.zeros((6, 6))
    e_eta, v_virt, v_err, d = (np.empty(6) for _ in range(4))
    jm = np.empty((6, 6))
    zeros = np.zeros(6)
    for i in range(n):
        rd = np.ascontiguousarray(ref.derivatives(float(t[i])))
        jacobian_inv(rd[0], jinv)
        nu = jinv @ rd[1]
        tracking_errors(rd[0], nu, rd, kp, zeros, e_eta, v_virt, v_err, d, jm)
        regressors(nu, np.ascontiguousarray(jm[2, :3]), d, v_err, phi[i])
    return t, phi


def identifiable_errors(
    result: Any,
    vehicle: Any,
    reference: Any,
    *,
    interval: float = 0.1,
    groups: dict[str, tuple[int, ...]] | None = None,
) -> dict[str, np.ndarray]:
    """Identifiable error e_G(t) of each group of the adaptive matrices (module docstring).

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run of :class:`~auvtrack.control.speed_gradient.SpeedGradient`
        (channel ``U``, (n, 17, 6, 6)).
    vehicle : Vehicle
        The plant of the run, for U_k* (derivation note); with varying parameters the
        measure at time t uses U_k*(t).
    reference : Reference or Mission
        The path whose regressors weight the error (:func:`mission_regressors`).
    interval : float
        Sampling interval of the regressors along the path [s].
    groups : dict, optional
        Name -> indices (0-based) of U_1..U_17; :data:`IDENTIFIABLE_GROUPS` by default.

    Returns
    -------
    dict of str -> (n,) float
        e_G at the log times of U (``result.time_of("U")``): RMS over the path of the
        norm of the wrench sum_{k in G} (U_k - U_k*) phi_k [N and N m combined, as in ||.||_F].
    """
    groups = IDENTIFIABLE_GROUPS if groups is None else groups
    _, phi = mission_regressors(reference, interval)
    u = np.asarray(result["U"], dtype=float)
    times = np.asarray(result.time_of("U"), dtype=float)
    if getattr(vehicle, "variations", ()):
        u_star = np.stack([ideal_matrices(vehicle.structure(float(t))) for t in times])
    else:
        u_star = ideal_matrices(vehicle.structure(float(times[0])))[None]
    w = u - u_star  # (n, 17, 6, 6)
    out: dict[str, np.ndarray] = {}
    for name, ks in groups.items():
        idx = list(ks)
        p = phi[:, idx, :].reshape(phi.shape[0], -1)  # (m, 6 g)
        r = p.T @ p / p.shape[0]  # second moments of the group's regressors
        x = w[:, idx].transpose(0, 2, 1, 3).reshape(w.shape[0], 6, -1)  # rows of [W_k ...]
        e2 = np.einsum("nia,ab,nib->n", x, r, x)
        out[name] = np.sqrt(np.maximum(e2, 0.0))
    return out
