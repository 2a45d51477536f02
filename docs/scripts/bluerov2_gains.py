"""Writes the gains preset of the BlueROV2 Heavy (src/auvtrack/data/controllers/bluerov2-heavy.toml)
from the tuning rule auvtrack.control.presets.similar_gains, to standard output:

    python docs/scripts/bluerov2_gains.py > src/auvtrack/data/controllers/bluerov2-heavy.toml

The header states the rule and the numbers behind it; the gains are rounded to 4 significant
digits (tests/control/test_presets.py checks the file against the rule). docs/bluerov2.md
explains the rule.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from auvtrack.actuators.allocation import Allocator
from auvtrack.actuators.motor import bandwidth, load_thruster_model
from auvtrack.control.presets import SIMILARITY_BASE_VEHICLE, similar_gains, similarity_ratios
from auvtrack.control.speed_gradient import paper_gains
from auvtrack.dynamics.vehicle import load_vehicle

VEHICLE = "bluerov2-heavy"
THRUSTER = "t200"
DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")
GROUPS = (
    [f"C_{i}" for i in range(1, 7)]
    + ["D_l"]
    + [f"D_q{i}" for i in range(1, 7)]
    + ["B_1 (restoring)", "B_2 (restoring)", "M", "M'/2"]
)


def sig4(x: float) -> str:
    """x to 4 significant digits as a TOML float."""
    text = f"{x:.4g}"
    return text if any(c in text for c in ".e") else text + ".0"


def vec(values: list[float]) -> str:
    return "[" + ", ".join(sig4(v) for v in values) + "]"


def main() -> None:
    veh, base_veh = load_vehicle(VEHICLE), load_vehicle(SIMILARITY_BASE_VEHICLE)
    base = paper_gains()
    g = similar_gains(veh)
    s = similarity_ratios(veh)
    m, m0 = np.diag(veh.structure(0.0).M), np.diag(base_veh.structure(0.0).M)
    kp, kv, _, _, _ = g.arrays()
    kv0 = base.arrays()[1]
    rates = np.diag(kv) / m
    gen_base = np.sort(scipy.linalg.eigh(kv0, base_veh.structure(0.0).M, eigvals_only=True))
    gen = np.sort(scipy.linalg.eigh(kv, veh.structure(0.0).M, eigvals_only=True))
    alloc = Allocator.build(veh)
    ask = [np.abs(alloc.b_pinv @ (0.1 * kv[:, i])).max() for i in range(6)]
    spec = load_thruster_model(THRUSTER)
    n_max = spec.n_max
    bw = bandwidth(spec, n0=n_max)
    dl = np.diag(veh.structure(0.0).D_l)

    def row(values: np.ndarray, fmt: str = "{:.4g}") -> str:
        return ", ".join(fmt.format(v) for v in values)

    print(f"""\
# "bluerov2-heavy": the paper's Section 7 gains carried over to the BlueROV2 Heavy
# (13.5 kg, 8 x T200) by dynamic similarity of the inertia. GENERATED, do not edit by hand:
#     python docs/scripts/bluerov2_gains.py > src/auvtrack/data/controllers/bluerov2-heavy.toml
# The rule is auvtrack.control.presets.similar_gains (docs/bluerov2.md gives the derivation);
# the values below are its output rounded to 4 significant digits
# (tests/control/test_presets.py checks that).
#
# Rule, with s_i = M_ii / M_ii,rexrov per DOF (M = M_RB + M_A at t = 0) and S = diag(s):
#   K_p = the paper's, unchanged [1/s] (a rate: the position loop keeps its time scale);
#   K_v = S^(1/2) K_v,paper S^(1/2), i.e. K_v,i = s_i K_v,i,paper: the velocity-loop rates
#         K_v,i / M_ii equal the paper's on the RexROV, DOF by DOF;
#   Gamma_k = S^(1/2) Gamma_k,paper S^(1/2) = diag(gamma_k,paper s_i): row i of U_k* is a
#         force or moment of DOF i, so the relative adaptation rates U_k' / U_k* and the ratio
#         of the V terms 1/2 v~^T M v~ and 1/2 tr(W^T Gamma^-1 W) are kept where U_k* scales
#         with M_ii.
#   Linear damping is not in the rule: with U_7 -> D_l the law cancels it, and the rate it
#   guarantees (V' = -v~^T K_v v~ - ...) is K_v's. While U_7 = 0 the vehicle's own D_l adds
#   {row(100 * dl / np.diag(kv), "{:.2g}")} % to K_v (RexROV: 0.14-1 %).
#
# Numbers (surge, sway, heave, roll, pitch, yaw):
#   M_ii bluerov2-heavy   = {row(m)}  [kg, kg m^2]
#   M_ii rexrov           = {row(m0)}
#   s_i                   = {row(s)}
#   K_v,i / M_ii          = {row(rates, "{:.3g}")} 1/s (both vehicles)
#   generalized eigenvalues of (K_v, M), sorted: this vehicle {row(gen, "{:.3g}")} 1/s
#       (its M is diagonal: the rates above); the paper's gains on the RexROV
#       {row(gen_base, "{:.3g}")} 1/s (its M couples sway-roll and heave-pitch)
#   T200 speed loop at 35 N (n = {n_max:.1f} rad/s): -3 dB bandwidth {bw:.1f} rad/s,
#       {bw / rates.max():.1f} x the fastest velocity-loop rate
#   largest thrust one T200 is asked for by K_v at a velocity error of 0.1 m/s or 0.1 rad/s
#       in one DOF (allocation B^+): {row(np.asarray(ask), "{:.3g}")} N of 35 N
#
# Units: K_p [1/s]; K_v [N s/m] (surge, sway, heave), [N m s/rad] (roll, pitch, yaw); Gamma_k
# per row as the paper's (eq. (12)).

name = "bluerov2-heavy"
description = "Paper gains scaled to the BlueROV2 Heavy by inertia similarity (docs/bluerov2.md)"
source = "auvtrack similar_gains on the Section 7 gains of Jordan & Bustamante, IFAC 2007"

K_p = {vec(list(np.diag(kp)))}
K_v = {vec(list(np.diag(kv)))}
gamma = [""")
    for k, gk in enumerate(g.gamma):
        print(f"    {vec(list(np.asarray(gk, dtype=float)))},  # Gamma_{k + 1}  {GROUPS[k]}")
    print("]")


if __name__ == "__main__":
    main()
