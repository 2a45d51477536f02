"""The closed loop (speed-gradient law + plant) integrated by RK4 against an independent
tight-tolerance solve_ivp run, through a sample pickup and sloshing."""

from __future__ import annotations

import numpy as np

from auvtrack.control.speed_gradient import SpeedGradient
from auvtrack.dynamics.vehicle import load_vehicle
from auvtrack.guidance import load_mission
from auvtrack.sim.engine import simulate
from auvtrack.sim.integrators import RK4, ScipyReference

#: What the engine states for RK4 in closed loop at its default step of `auvtrack track`.
CLOSED_LOOP_POSITION_TOL = 1e-6


def test_closed_loop_rk4_matches_solve_ivp_through_events() -> None:
    mission = load_mission("sampling")
    sample = next(e for e in mission.events if e.kind == "sample")
    t0 = sample.time - 10.0
    kw = {"duration": 40.0, "t0": t0, "log_interval": 0.1}
    veh = load_vehicle("rexrov")
    ref = simulate(veh, mission, SpeedGradient(),
                   integrator=ScipyReference(method="DOP853", rtol=1e-10, atol=1e-10), **kw)
    r = simulate(veh, mission, SpeedGradient(), integrator=RK4(dt=0.005), **kw)
    assert ref.ok and r.ok
    assert r["mass"][-1] > r["mass"][0]  # the sample was taken inside the window
    pos = np.abs(r["eta_n"][:, :3] - ref["eta_n"][:, :3]).max()
    ang = np.abs(r["eta_n"][:, 3:] - ref["eta_n"][:, 3:]).max()
    du = np.abs(r["U"] - ref["U"]).max() / max(1e-12, np.abs(ref["U"]).max())
    assert pos < CLOSED_LOOP_POSITION_TOL
    assert ang < CLOSED_LOOP_POSITION_TOL
    assert du < 1e-6
