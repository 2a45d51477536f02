"""Runs without offsets, bit for bit across commits: the cases of docs/faults.md's check
that stuck and bias faults left the arithmetic of existing runs alone.

Run it once with each tree's sources and compare the two files::

    PYTHONPATH=<tree>/src python scripts/fault_bits.py save OUT.npz
    python scripts/fault_bits.py compare A.npz B.npz

Each case is a 1 s RK4 run on the RexROV (no faults; off and efficiency faults; an ideal
detector with the pseudo-inverse and with the constrained allocator; the paper's law in
closed loop with a fault), every channel saved; ``compare`` prints, per case and channel,
whether np.array_equal holds, and exits 1 if any does not.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

THRUST = (600.0, 100.0, 300.0, 0.0, 40.0, 20.0)


def _cases() -> dict[str, Any]:
    import auvtrack
    from auvtrack.actuators.allocation import AllocationSpec
    from auvtrack.actuators.faults import FaultDetectorSpec, ThrusterFault
    from auvtrack.control.speed_gradient import SpeedGradient, paper_gains
    from auvtrack.guidance.mission import load_mission
    from auvtrack.sim.actuation import ActuatorSetup
    from auvtrack.sim.engine import InitialState, simulate
    from auvtrack.sim.integrators import RK4

    veh = auvtrack.load_vehicle("rexrov")
    faults = [
        ThrusterFault(time=0.3, thruster=2, kind="off"),
        ThrusterFault(time=0.5, thruster=4, kind="efficiency", efficiency=0.3),
        ThrusterFault(time=0.7, thruster=2, kind="recover"),
    ]
    det = FaultDetectorSpec(kind="ideal", delay=0.1)
    con = AllocationSpec(method="constrained")

    def open_loop(thrust: Any = THRUST, f: Any = (), **act: Any) -> Any:
        return simulate(
            veh,
            None,
            None,
            thrust=thrust,
            duration=1.0,
            integrator=RK4(dt=0.005),
            log_interval=0.05,
            initial_state=InitialState(eta=(0, 0, 10, 0, 0, 0)),
            actuators=ActuatorSetup.build(veh, **act),
            faults=f,
        )

    big = tuple(20.0 * np.asarray(THRUST))
    runs = {
        "healthy": lambda: open_loop(),
        "faults": lambda: open_loop(f=faults),
        "faults_static": lambda: open_loop(f=faults, static=True),
        "detected_pinv": lambda: open_loop(f=faults, detector=det),
        "detected_pinv_saturated": lambda: open_loop(thrust=big, f=faults, detector=det),
        "detected_constrained": lambda: open_loop(
            thrust=big, f=faults, detector=det, allocation=con
        ),
        "closed_loop": lambda: simulate(
            veh,
            load_mission("sampling"),
            SpeedGradient(paper_gains()),
            duration=1.0,
            integrator=RK4(dt=0.005),
            log_interval=0.05,
            actuators=ActuatorSetup.build(veh, detector=det),
            faults=faults,
        ),
    }
    return runs


def save(path: str) -> None:
    out: dict[str, np.ndarray] = {}
    for name, make in _cases().items():
        r = make()
        assert r.ok, (name, r.message)
        out[f"{name}/time"] = np.asarray(r.time)
        for ch in r.channels:
            out[f"{name}/{ch}"] = np.asarray(r[ch])
    np.savez(path, **out)


def compare(a: str, b: str) -> int:
    da, db = np.load(a), np.load(b)
    bad = 0
    keys = sorted(set(da.files) | set(db.files))
    for k in keys:
        if k not in da.files or k not in db.files:
            print(f"{k}: only in {'B' if k not in da.files else 'A'}")
            bad += k in da.files  # a channel the old tree had and the new one lost
            continue
        same = np.array_equal(da[k], db[k], equal_nan=True)
        bad += not same
        if not same:
            print(f"{k}: DIFFERS")
    n_cases = len({k.split("/")[0] for k in keys})
    print(f"{len(keys)} arrays in {n_cases} cases compared, {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    if sys.argv[1] == "save":
        save(sys.argv[2])
    else:
        sys.exit(compare(sys.argv[2], sys.argv[3]))
