"""Speed and accuracy of the integrators on the closed loop (speed-gradient law, paper
gains, ideal actuators) of the RexROV on the sampling mission.

Run:  .venv/bin/python benchmarks/bench_closed_loop.py [--duration S]

Prints, for each integrator, the wall time of the integration (compile excluded: each is
run once first on a short window) and of the whole call (integration plus the monitors
recomputed in Python at every log point), the real-time factor and ratio of the
integration, and the largest position / attitude deviation from a DOP853 rtol = 1e-10
reference.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from auvtrack.control.speed_gradient import SpeedGradient
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.guidance import load_mission
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4, ScipyReference


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=300.0)
    args = parser.parse_args()
    veh = load_vehicle("rexrov")
    mission = load_mission("sampling")
    cases = {
        "RK4 dt=0.005 (auvtrack track)": RK4(dt=0.005),
        "RK4 dt=0.01": RK4(dt=0.01),
        "solve_ivp RK45 rtol=1e-6": ScipyReference(method="RK45", rtol=1e-6, atol=1e-9),
        "solve_ivp DOP853 rtol=1e-8": ScipyReference(method="DOP853", rtol=1e-8, atol=1e-10),
    }
    kw = {"duration": args.duration, "log_interval": 0.1}
    for integ in cases.values():  # warm-up: compile and caches
        simulate(veh, mission, SpeedGradient(), integrator=integ, duration=1.0)
    ref = simulate(
        veh,
        mission,
        SpeedGradient(),
        integrator=ScipyReference(method="DOP853", rtol=1e-10, atol=1e-10),
        **kw,
    )
    rows = []
    for name, integ in cases.items():
        t0 = time.perf_counter()
        r = simulate(veh, mission, SpeedGradient(), integrator=integ, **kw)
        wall = time.perf_counter() - t0
        pos = np.abs(r["eta_n"][:, :3] - ref["eta_n"][:, :3]).max()
        ang = np.abs(r["eta_n"][:, 3:] - ref["eta_n"][:, 3:]).max()
        rows.append((name, r.solver["wall_time_s"], wall, r.solver.get("nfev", 0), pos, ang))
    base = rows[0][1]
    table = Table(
        title=f"closed loop, RexROV, sampling mission, {args.duration:g} s simulated "
        f"({platform.processor() or platform.machine()}, 1 process)"
    )
    for col in (
        "integrator",
        "integration [s]",
        "real-time factor",
        "ratio to first",
        "whole call [s]",
        "nfev",
        "max pos dev [m]",
        "max att dev [rad]",
    ):
        table.add_column(col)
    for name, integ_wall, wall, nfev, pos, ang in rows:
        table.add_row(
            name,
            f"{integ_wall:.3f}",
            f"{args.duration / integ_wall:.0f}x",
            f"{integ_wall / base:.2f}",
            f"{wall:.3f}",
            str(nfev),
            f"{pos:.2e}",
            f"{ang:.2e}",
        )
    Console().print(table)


if __name__ == "__main__":
    main()
