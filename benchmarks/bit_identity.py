"""Bit-identity across a restructuring of the loop (issue 18): short runs over {open loop,
speed gradient, computed torque, PID} x {ideal, allocated, static, full} x {rk4, multirate,
exponential, solve_ivp}, every channel saved, and two such sets compared with
``np.array_equal``.

Run the "before" side in a git worktree of the commit before the change, the "after" side
here, on the same machine in one sitting (bit-identity holds on one CPU type):

    git worktree add /tmp/before <commit>
    (cd /tmp/before && PYTHONPATH=src /work/main/.venv/bin/python \\
        /work/main/benchmarks/bit_identity.py save /tmp/before.npz)
    .venv/bin/python benchmarks/bit_identity.py save /tmp/after.npz
    .venv/bin/python benchmarks/bit_identity.py compare /tmp/before.npz /tmp/after.npz

The script imports ``auvtrack`` from wherever Python finds it (PYTHONPATH=src in the
worktree) and uses only the public API (``simulate``, the controllers, ActuatorSetup), so the
same file runs against both trees. Combinations that do not exist are skipped and listed:
open loop with full thrusters (full thrusters need a controller) and classical RK4 with full
thrusters at its 5 ms step (stiff: RK4 runs them at 0.25 ms here instead).
"""

from __future__ import annotations

import argparse
import platform
import sys
from typing import Any

import numpy as np

CONTROLLERS = ("open_loop", "speed_gradient", "computed_torque", "pid")
ACTUATORS = ("ideal", "allocated", "static", "full")
ENGINES = ("rk4", "multirate", "exponential", "solve_ivp")


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _case(ctrl: str, act: str, eng: str) -> Any:
    import auvtrack
    from auvtrack.actuators.motor import load_thruster_model
    from auvtrack.control.computed_torque import ComputedTorque
    from auvtrack.control.pid import PID, matched_pid_gains
    from auvtrack.control.speed_gradient import SpeedGradient, paper_gains
    from auvtrack.sim.actuation import ActuatorSetup
    from auvtrack.sim.engine import InitialState
    from auvtrack.sim.integrators import RK4, ExponentialRK4, MultirateRK4, ScipyReference

    veh = auvtrack.load_vehicle("rexrov")
    mis = auvtrack.load_mission("sampling")
    actuators = None
    if act == "allocated":
        actuators = ActuatorSetup.build(veh)
    elif act == "static":
        actuators = ActuatorSetup.build(veh, static=True)
    elif act == "full":
        actuators = ActuatorSetup.build(veh, full=load_thruster_model("rexrov-2kn"))
    full = act == "full"
    integ: Any = {
        "rk4": RK4(dt=2.5e-4 if full else 0.005),
        "multirate": MultirateRK4(dt=0.005, substeps=20),
        "exponential": ExponentialRK4(dt=0.01),
        "solve_ivp": ScipyReference(method="Radau" if full else "DOP853", rtol=1e-8, atol=1e-8),
    }[eng]
    duration = 0.2 if (eng == "solve_ivp" and full) else 1.0
    kw: dict[str, Any] = {"duration": duration, "integrator": integ, "log_interval": 0.05,
                          "actuators": actuators}
    if ctrl == "open_loop":
        kw["thrust"] = (800.0, 0.0, 400.0, 0.0, 50.0, 0.0)
        kw["initial_state"] = InitialState(eta=(0, 0, 10, 0, 0, 0))
        return auvtrack.simulate(veh, None, None, **kw)
    law: Any = {
        "speed_gradient": lambda: SpeedGradient(paper_gains()),
        "computed_torque": lambda: ComputedTorque(veh, model_error=-0.3),
        "pid": lambda: PID(matched_pid_gains(paper_gains(), veh.structure(0.0).M)),
    }[ctrl]()
    ref = mis.reference.derivatives(mis.reference.t_start)
    eta0 = ref[0] + np.array([0.05, -0.03, 0.02, 0.0, 0.01, 0.02])
    kw["initial_state"] = InitialState(eta=tuple(eta0), nu=(0.02, 0.0, -0.01, 0.0, 0.0, 0.0))
    return auvtrack.simulate(veh, mis, law, **kw)


def save(path: str) -> None:
    import auvtrack

    out: dict[str, np.ndarray] = {}
    skipped = []
    for c in CONTROLLERS:
        for a in ACTUATORS:
            for e in ENGINES:
                name = f"{c}|{a}|{e}"
                if c == "open_loop" and a == "full":
                    skipped.append(name)
                    continue
                r = _case(c, a, e)
                out[f"{name}|time"] = np.asarray(r.time)
                out[f"{name}|status"] = np.array(r.status)
                for ch in r.channels:
                    out[f"{name}|{ch}"] = np.asarray(r[ch])
                print(f"{name}: {r.status}, {len(r.channels)} channels", file=sys.stderr)
    out["_meta"] = np.array(f"{_cpu()} | auvtrack from {auvtrack.__file__}")
    np.savez(path, **out)
    print(f"saved {path}: {len(out)} arrays; skipped {', '.join(skipped)}")


def _same(x: np.ndarray, y: np.ndarray) -> bool:
    """Equal bits; a channel whose last axis grew (a new term of ``vdot_terms``) is
    compared on the columns it had."""
    nan = x.dtype.kind == "f"
    if x.shape != y.shape and x.shape[:-1] == y.shape[:-1] and x.shape[-1] < y.shape[-1]:
        return np.array_equal(x, y[..., : x.shape[-1]], equal_nan=nan)
    return np.array_equal(x, y, equal_nan=nan)


#: The six combinations whose channels the test suite keeps (tests/sim/test_references.py):
#: fixed-step engines only (a scipy upgrade may change solve_ivp's rounding).
REFERENCES = (
    ("speed_gradient", "full", "exponential"),
    ("speed_gradient", "ideal", "rk4"),
    ("pid", "static", "multirate"),
    ("computed_torque", "allocated", "rk4"),
    ("open_loop", "allocated", "exponential"),
    ("speed_gradient", "static", "exponential"),
)
#: The channels kept of each.
REFERENCE_CHANNELS = ("eta_n", "nu_b", "tau_cmd_b", "tau_t_b", "f_thr", "n_thr")


def versions() -> str:
    """CPU model and the versions that make the compiled code (bit-identity needs all)."""
    import llvmlite
    import numba

    return f"{_cpu()} | numba {numba.__version__} | llvmlite {llvmlite.__version__} | " + (
        f"numpy {np.__version__}"
    )


def references(path: str) -> None:
    """Write the channels of :data:`REFERENCES` for the test suite."""
    out: dict[str, np.ndarray] = {"_versions": np.array(versions())}
    for c, a, e in REFERENCES:
        r = _case(c, a, e)
        assert r.ok, (c, a, e, r.status)
        out[f"{c}|{a}|{e}|time"] = np.asarray(r.time)
        for ch in REFERENCE_CHANNELS:
            if ch in r.channels:
                out[f"{c}|{a}|{e}|{ch}"] = np.asarray(r[ch])
    np.savez_compressed(path, **out)
    print(f"wrote {path} ({versions()})")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    print(f"before: {a['_meta']}\nafter:  {b['_meta']}")
    keys_a = {k for k in a.files if k != "_meta"}
    keys_b = {k for k in b.files if k != "_meta"}
    runs = sorted({k.rsplit("|", 1)[0] for k in keys_a})
    bad = 0
    for run in runs:
        ka = sorted(k for k in keys_a if k.startswith(run + "|"))
        diffs = [k.rsplit("|", 1)[1] for k in ka if k not in keys_b or not _same(a[k], b[k])]
        extra = sorted(k.rsplit("|", 1)[1] for k in keys_b if k.startswith(run + "|")
                       and k not in keys_a)
        verdict = "identical" if not diffs else f"DIFFER: {', '.join(diffs)}"
        if extra:
            verdict += f" (new channels after: {', '.join(extra)})"
        bad += bool(diffs)
        print(f"{run:45s} {len(ka) - 2:3d} channels  {verdict}")
    print(f"{len(runs) - bad} of {len(runs)} runs bit-identical in every channel they had")
    return 1 if bad else 0


def main() -> None:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("path")
    c = sub.add_parser("compare")
    c.add_argument("before")
    c.add_argument("after")
    ref = sub.add_parser("references")
    ref.add_argument("path")
    args = p.parse_args()
    if args.cmd == "save":
        save(args.path)
    elif args.cmd == "references":
        references(args.path)
    else:
        raise SystemExit(compare(args.before, args.after))


if __name__ == "__main__":
    main()
