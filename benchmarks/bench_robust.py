"""Robust adaptation (issue 19, item 3): the cost of each modification per evaluation of the
law and of the loop's right-hand side, and its effect on the noise-free case study.

Run:  .venv/bin/python benchmarks/bench_robust.py [--calls N] [--rounds R] [--duration S]
      [--skip-runs]                                       (about 2 minutes)

Cost: the state and context of benchmarks/bench_rhs.py (paper-case-study, static thrusters,
RK4, 2 s in), the law's kernel ``speed_gradient_ws`` and the whole ``system_rhs`` in a compiled
loop of N calls at that state, with the context's gains tuple carrying each setting (CPU time
of the thread, best of 5, us per call). The settings: the paper's law; e-modification
nu_k = 1 (all groups); a dead zone with ||v~|| beyond its ramp (s = 1: the paper's update
scaled by 1.0), in its ramp (s in (0, 1)) and inside (U' = 0 after it is computed); a
projection that does not act (M_k = 10 ||U_k||: one norm per group) and one that acts in
every group it can (M_k = ||U_k|| / 0.97, inside the layer: the correction is computed
where <W, Y> > 0; the count is printed); all three.

Effect: the case study as shipped (full thrusters, exponential RK4, the whole sampling
mission unless --duration), no noise, with the paper's gains and with the fast-adaptation
preset ``learning`` (docs/learning.md): RMS and peak of ||eta~[:3]|| (metrics.rms,
peak_abs), the final ||U - U*||_F summed over the groups (u_error), the largest sum of
||U_k||_F (u_norm) and the wall time of the run. Settings: none; leakage sigma_k = 0.01 and
0.001; e-modification nu_k = 1 and 0.1; dead zones d0 = 1e-3 and 1e-2; a projection with
M_k = 1.25 max_t ||U_k*(t)|| (U(0) = 0, so U_k* is inside the inner ball; 1.0 where U_k* = 0),
and a tight one, M_k = half the largest ||U_k|| of the run without modification (it acts;
U_k* may be outside).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import njit
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from auvtrack.control import speed_gradient as sg
from auvtrack.sim import loop
from auvtrack.sim.borrow import borrow
from benchmarks.bench_rhs import _system_rhs, capture, cost_us


@njit
def _law(n: int, t: float, x: np.ndarray, ctx: Any, out: np.ndarray) -> float:
    x, ctx, out = borrow((x, ctx, out))  # as in the loop: no reference counts
    kp, kv, gamma, adapt, sigma, nu_e, radius, robust, centre = ctx.gains
    eta_r, vc_b = ctx.ctrl.ref, ctx.ctrl.vc_b
    tau = ctx.signals[loop.SIG_TAU_CMD : loop.SIG_TAU_CMD + 6]
    nc = ctx.flags[loop.F_N_CTRL]
    u, u_dot = x[loop.U_OFFSET : loop.U_OFFSET + nc], out[loop.U_OFFSET : loop.U_OFFSET + nc]
    s = 0.0
    for _ in range(n):
        x[6] += 1e-15  # a new state each call
        sg.speed_gradient_ws(
            x[0:6], x[6:12], eta_r, u, kp, kv, gamma, ctx.gamma_diag, adapt, sigma, nu_e,
            radius, robust, centre, vc_b, ctx.vec_ws, ctx.mat_ws, tau, u_dot,
        )  # fmt: skip
        s += tau[0]
    return s


def _v_err_norm(x: np.ndarray, ctx: Any, t: float) -> float:
    out = np.zeros_like(x)
    loop.system_rhs(t, t, x, ctx, out)
    return float(np.linalg.norm(ctx.vec_ws[sg.WS_V_ERR]))


def settings(x: np.ndarray, ctx: Any, t: float) -> dict[str, tuple[Any, ...]]:
    """name -> the context's gains tuple with that setting."""
    base = ctx.gains[:5]
    n_u = sg.N_U
    u = x[loop.U_OFFSET : loop.U_OFFSET + 36 * n_u].reshape(n_u, 36)
    u_norm = np.maximum(np.linalg.norm(u, axis=1), 1e-3)
    ve = _v_err_norm(x, ctx, t)

    def with_(nu: float = 0.0, d0: float = 0.0, radius: np.ndarray | None = None) -> tuple:
        r = np.full(n_u, np.inf) if radius is None else radius
        flags = np.array([d0, 1.0 if nu else 0.0, 1.0 if radius is not None else 0.0])
        return (*base, np.full(n_u, nu), r, flags, np.zeros(36 * n_u))

    return {
        "paper's law": with_(),
        "e-modification nu = 1": with_(nu=1.0),
        "dead zone, beyond 2 d0 (s = 1)": with_(d0=0.25 * ve),
        "dead zone, in the ramp": with_(d0=0.7 * ve),
        "dead zone, inside (U' = 0)": with_(d0=2.0 * ve),
        "projection, not acting": with_(radius=10.0 * u_norm),
        "projection, acting": with_(radius=u_norm / 0.97),
        "all three (acting)": with_(nu=1.0, d0=0.7 * ve, radius=u_norm / 0.97),
    }


def acting_groups(x: np.ndarray, ctx: Any, t: float, gains: tuple) -> int:
    """Groups whose projection computes its correction at this state."""
    kp, kv, gamma, adapt, sigma, nu_e, radius, _, centre = gains
    out = np.empty(36 * sg.N_U)
    tau = np.empty(6)
    sg.speed_gradient_robust(
        x[0:6], x[6:12], ctx.ctrl.ref[:3], x[12 : 12 + 36 * sg.N_U], kp, kv, gamma, adapt, sigma,
        nu_e * 0.0, radius, np.array([0.0, 0.0, 1.0]), centre, np.zeros(6), tau, out,
    )  # fmt: skip
    free = np.empty_like(out)
    sg.speed_gradient(
        x[0:6], x[6:12], ctx.ctrl.ref[:3], x[12 : 12 + 36 * sg.N_U], kp, kv, gamma, adapt, sigma,
        np.zeros(6), tau, free,
    )  # fmt: skip
    return int(np.sum(np.any((out != free).reshape(sg.N_U, 36), axis=1)))


def cost_table(calls: int, rounds: int) -> None:
    x, ctx, t = capture("static")
    load0 = os.getloadavg()
    table = Table(title="robust adaptation: cost per call \\[us], paper-case-study, static")
    for col in ("setting", "speed_gradient_ws", "ratio", "system_rhs", "ratio"):
        table.add_column(col, justify="left" if col == "setting" else "right")
    rows = settings(x, ctx, t)
    best: dict[str, list[float]] = {name: [np.inf, np.inf] for name in rows}
    for _ in range(rounds):  # the settings interleaved, the best of every round kept
        for name, gains in rows.items():
            c = ctx._replace(gains=gains)
            best[name][0] = min(best[name][0], cost_us(_law, calls, t, x, c))
            best[name][1] = min(best[name][1], cost_us(_system_rhs, calls, t, x, c))
    law0, rhs0 = best["paper's law"]
    for name, (law, rhs) in best.items():
        table.add_row(name, f"{law:.3f}", f"{law / law0:.2f}", f"{rhs:.3f}", f"{rhs / rhs0:.2f}")
    load1 = os.getloadavg()
    console = Console(width=110)
    console.print(table)
    console.print(
        f"projection acting in {acting_groups(x, ctx, t, rows['projection, acting'])} of 17 "
        f"groups; ||v~|| = {_v_err_norm(x, ctx, t):.3g} at the state (t = {t:g} s)"
    )
    console.print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores "
        f"(one thread used), load {load0[0]:.1f} -> {load1[0]:.1f}; numba {numba.__version__}; "
        f"{calls} calls per repeat, best of 5 repeats in each of {rounds} interleaved rounds"
    )


def ideal_radius(vehicle: Any, t_end: float) -> list[float]:
    """1.25 max_t ||U_k*(t)||_F over the mission (1.0 where it is 0)."""
    ts = np.linspace(0.0, t_end, 200)
    star = np.stack([sg.ideal_matrices(vehicle.structure(float(t))) for t in ts])
    m = 1.25 * np.linalg.norm(star.reshape(ts.size, sg.N_U, 36), axis=2).max(axis=0)
    return [float(v) if v > 0.0 else 1.0 for v in m]


def effect_table(duration: float | None) -> None:
    from auvtrack.control.presets import load_gains
    from auvtrack.experiments.metrics import peak_abs, position_error_norm, rms
    from auvtrack.experiments.scenario import build, load_scenario, run_scenario

    base = [] if duration is None else [f"duration={duration}"]
    spec, _ = load_scenario("paper-case-study", base)
    parts = build(spec)
    t_end = float(parts["kwargs"].get("duration") or parts["mission"].reference.t_end)
    radius = ideal_radius(parts["vehicle"], t_end)
    table = Table(
        title="robust adaptation: noise-free case study (paper-case-study"
        + ("" if duration is None else f", {duration:g} s")
        + ")"
    )
    for col in (
        "gains",
        "setting",
        "RMS pos. error [m]",
        "peak pos. error [m]",
        "final sum u_error",
        "max sum u_norm",
        "run [s]",
    ):
        table.add_column(col, justify="left" if col in ("gains", "setting") else "right")
    for preset in ("paper", "learning"):
        gains = load_gains(preset)
        free_max: list[float] = []
        cases: dict[str, Any] = {
            "none (the law (12))": {},
            "leakage sigma = 0.01": {"leakage": [0.01] * 17},
            "leakage sigma = 0.001": {"leakage": [0.001] * 17},
            "e-modification nu = 1": {"e_modification": [1.0] * 17},
            "e-modification nu = 0.1": {"e_modification": [0.1] * 17},
            "dead zone d0 = 1e-3": {"dead_zone": 1e-3},
            "dead zone d0 = 1e-2": {"dead_zone": 1e-2},
            "projection M = 1.25 max norm(U*)": {"projection_radius": radius},
            "projection M = 0.5 max norm(U_k) (free run)": "tight",
        }
        for name, update in cases.items():
            if update == "tight":
                update = {"projection_radius": [max(0.5 * v, 1e-6) for v in free_max]}
            g = gains.model_copy(update=update)
            ctrl = spec.controller.model_copy(update={"gains": g})
            sp = spec.model_copy(update={"controller": ctrl})
            t0 = time.perf_counter()
            r = run_scenario(sp)
            wall = time.perf_counter() - t0
            if not free_max:
                free_max = [float(v) for v in r["u_norm"].max(axis=0)]
            e = position_error_norm(r["eta_err"])
            table.add_row(
                preset,
                name + ("" if r.ok else f" ({r.status})"),
                f"{float(rms(r.time, e)):.4g}",
                f"{float(peak_abs(e)):.4g}",
                f"{float(r['u_error'][-1].sum()):.5g}",
                f"{float(r['u_norm'].sum(axis=1).max()):.5g}",
                f"{wall:.1f}",
            )
    Console(width=130).print(table)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--calls", type=int, default=50_000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None, help="simulated s (whole mission)")
    parser.add_argument("--skip-runs", action="store_true", help="the cost table only")
    args = parser.parse_args()
    cost_table(args.calls, args.rounds)
    if not args.skip_runs:
        effect_table(args.duration)


if __name__ == "__main__":
    main()
