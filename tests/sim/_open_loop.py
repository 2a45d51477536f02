"""The short open-loop run the fault tests share: a constant thrust wrench on the RexROV
at 10 m depth for 1 s, classical RK4 at 5 ms (one compiled configuration of the loop for
every such test), checked to complete."""

from __future__ import annotations

from typing import Any

from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import InitialState, simulate
from auvtrack.sim.integrators import RK4


def open_loop(veh: Any, thrust: Any, faults: Any = (), **act: Any) -> Any:
    """``simulate`` open loop under ``thrust`` (6,) [N, N m] with ``faults`` and the
    actuators ``ActuatorSetup.build(veh, **act)`` gives."""
    r = simulate(
        veh,
        None,
        None,
        thrust=thrust,
        duration=1.0,
        integrator=RK4(dt=0.005),
        log_interval=0.05,
        initial_state=InitialState(eta=(0, 0, 10, 0, 0, 0)),
        actuators=ActuatorSetup.build(veh, **act),
        faults=faults,
    )
    assert r.ok, r.message
    return r
