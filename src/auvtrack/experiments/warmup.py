"""Fill numba's on-disk cache with the simulation kernels before the first run.

The first run on a machine compiles the kernel tree (two to three minutes on one core,
benchmarks/README.md); later runs, in any process, load it from the cache. ``auvtrack
compile`` does this ahead of time (a container image, a cluster's shared cache, before a
campaign) with two short runs of the paper's case study that between them reach every
kernel of the loop:

- ``reference``: the control signals (the full thrusters' initial state), the right-hand
  side, the ``solve_ivp`` backend's Jacobian pattern and finite differences, and the
  monitors, by a run of the reference engine;
- ``engine``: the fixed-step loop (``rk4_run``: classical, multirate and exponential RK4
  steps) around the right-hand side compiled by the first part;
- ``sampled``: the segment driver of digital control (:mod:`auvtrack.sim.sampled`: its
  compiled segment, the sampled law's evaluation and the compiled driver over the segments,
  ``run_segments``; plain-Python controllers use the same ones), by the case study's law
  sampled at 100 Hz (about 11 s once ``rk4_run`` is cached);
- ``constrained``: the constrained allocator's C function
  (:mod:`auvtrack.sim.solver_abi`; the loop calls it through its address, so the loop's
  kernels are the ones above), by the case study with that allocation;
- ``sensing``: the sensor kernels, the filter's block and the estimate
  (:mod:`auvtrack.sim.sensing_loop`), by the sampled case study on every shipped kind of
  sensor (every sensor samples at t0, so a short run reaches each).

Every kernel has one signature for all scenarios (the context's layout does not depend on
the controller, the actuators or the attitude), so the cache serves every run after it
(tests/sim/test_warmup.py checks it in a fresh process). With ``jobs`` = 2 the two parts
run in two processes at once; each compiles the shared right-hand side, but on the 2-core
machine the whole is still faster: 146-179 s, against 225 s for the two in turn in one
process (2026-12-17, benchmarks/README.md).
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

from auvtrack.errors import ConfigError

#: The scenario overrides of each part (on the paper's case study).
PARTS: dict[str, list[str]] = {
    "reference": [
        'integrator.kind="reference"',
        'integrator.method="Radau"',
        "integrator.rtol=1e-6",
        "integrator.atol=1e-6",
        "duration=0.01",
    ],
    "engine": ["duration=0.05"],
    "sampled": ["duration=0.05", "controller.rate_hz=100.0"],
    "constrained": ["duration=0.05", 'actuators.allocation={ method = "constrained" }'],
    "sensing": [
        "duration=0.05",
        "controller.rate_hz=100.0",
        'sensing={ sensors = ["stim300", "workhorse-600", "ms5837-30ba", "hmr3200", '
        '"evologics-s2cr-18-34", "neo-m8n"], seabed_depth = 60.0 }',
    ],
}


def warm_part(name: str) -> float:
    """Run part ``name`` of :data:`PARTS` in this process; its wall time [s]."""
    from auvtrack.experiments.scenario import load_scenario, run_scenario

    t0 = time.perf_counter()
    spec, _ = load_scenario("paper-case-study", PARTS[name])
    result = run_scenario(spec)
    if not result.ok:  # the case study's first instants: a failure here is a defect
        raise RuntimeError(f"compile run {name!r} ended {result.status}: {result.message}")
    return time.perf_counter() - t0


def compile_kernels(jobs: int = 2) -> dict[str, float]:
    """Compile (or load) every kernel of the loop, the parts of :data:`PARTS` in ``jobs``
    processes at a time (1: in turn, in this process); the wall time of each part [s]."""
    if jobs < 1:
        raise ConfigError("must be an integer >= 1", key="--jobs", value=jobs)
    if jobs == 1:
        return {name: warm_part(name) for name in PARTS}
    # fresh interpreters (spawn): numba's compiler state is not safe to fork
    ctx = multiprocessing.get_context("spawn")
    names = list(PARTS)
    with ProcessPoolExecutor(max_workers=min(jobs, len(names)), mp_context=ctx) as pool:
        times = list(pool.map(warm_part, names))
    return dict(zip(names, times, strict=True))
