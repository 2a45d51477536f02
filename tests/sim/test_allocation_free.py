"""The step loop allocates nothing (issue 7): numba's own allocation counter
(``NUMBA_NRT_STATS``, read when numba is imported, hence a fresh interpreter) over two
calls of the fixed-step kernel ``rk4_run`` that differ only in how many steps they take.
A call allocates a fixed number of times (numba's handles for the arrays passed in);
what grows with the steps is allocation in the loop."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_PROBE = r"""
import json, sys
import numpy as np
from numba.core.runtime import rtsys
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim import engine

overrides = json.loads(sys.argv[1])
spec, _ = load_scenario("paper-case-study", overrides)
parts = build(spec)
seen = []
kernel = engine.rk4_run
engine.rk4_run = lambda *a: seen.append(a) or kernel(*a)
kw = dict(parts["kwargs"])
res = engine.simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)
engine.rk4_run = kernel
assert res.ok, res.message
args = list(seen[0])
n_steps, log_every, n = args[5], args[8], args[0].shape[0]
grown = []
for steps in (50, 50, n_steps):
    # the steps 0 .. steps - 1 from the start, into log buffers large enough for them
    args[4] = steps
    args[10] = np.empty(steps // log_every + 2)
    args[11] = np.empty((steps // log_every + 2, n))
    counts = args[15].copy()
    before = rtsys.get_allocation_stats()
    out = kernel(*args)
    after = rtsys.get_allocation_stats()
    assert out[0] == 0, out
    grown.append([after.alloc - before.alloc, after.free - before.free])
print(json.dumps({"allocs": grown, "steps": n_steps, "counts": (args[15] - counts).tolist()}))
"""

#: Each through the first 10 s of the case study, whose thrusters saturate twice there
#: (the exponential engine then takes multirate steps).
CASES = {
    "exponential RK4 (default)": [],
    "multirate RK4": ['integrator.kind="multirate_rk4"', "integrator.dt=0.005",
                      "integrator.substeps=20"],
    "RK4, static thrusters": ['actuators.mode="static"', 'integrator.kind="rk4"',
                              "integrator.dt=0.01"],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_step_loop_allocates_nothing(case: str) -> None:
    overrides = ["duration=10.0", *CASES[case]]
    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(overrides)],
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    (a50, f50), (b50, g50), (a_all, f_all) = report["allocs"]
    assert report["steps"] >= 1000, report
    # the counter works: a call allocates (its array handles) and frees what it allocates
    assert a50 > 0 and a50 == f50
    # the whole 10 s (1,000 steps or more) against 50 steps: the same allocations
    assert a_all == a50 == b50, report
    assert f_all == f50 == g50, report
    if case.startswith("exponential"):
        # the steps include multirate steps for saturation, which allocate nothing either
        assert report["counts"][1] > 0, report
