"""``auvtrack compile``: after it, a fresh process loads every kernel of the simulation from
numba's disk cache, whatever the controller, actuators and engine of the run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from auvtrack.cli.main import app
from auvtrack.errors import ConfigError
from auvtrack.experiments.warmup import PARTS, compile_kernels

#: A fresh interpreter runs short variants of the case study and reports, per kernel of
#: the loop, how many of its specialisations numba compiled (cache misses) and loaded.
_PROBE = r"""
import json, sys
from auvtrack.experiments.scenario import load_scenario, run_scenario
from auvtrack.sensing import imu, online
from auvtrack.sim import integrators, loop, monitors, sampled, sensing_loop, solver_abi
variants = [
    ["duration=0.2"],
    ["duration=0.2", 'controller.kind="pid"'],
    ["duration=0.2", 'controller.kind="computed_torque"', 'actuators.mode="ideal"'],
    ["duration=0.2", 'integrator.kind="multirate_rk4"', "integrator.dt=0.005",
     "integrator.substeps=20"],
    ["duration=0.2", 'actuators.mode="static"', 'integrator.kind="rk4"',
     "integrator.dt=0.0002", "integrator.log_interval=0.1"],
    ["duration=0.005", 'integrator.kind="reference"', 'integrator.method="Radau"'],
    ["duration=0.2", "controller.rate_hz=50.0", "controller.delay=0.02"],
    ["duration=0.2", 'controller.kind="pid"', "controller.rate_hz=100.0",
     'actuators.mode="static"'],
    ["duration=0.2", 'actuators.allocation={ method = "constrained" }'],
    ["duration=0.2", 'actuators.allocation={ method = "constrained" }', "controller.rate_hz=50.0"],
    ["duration=0.2", "controller.rate_hz=25.0",
     'sensing={ sensors = ["stim300", "workhorse-600", "ms5837-30ba", "hmr3200", '
     '"evologics-s2cr-18-34", "neo-m8n"], seabed_depth = 60.0 }'],
]
for v in variants:
    spec, _ = load_scenario("paper-case-study", v)
    res = run_scenario(spec)
    assert res.ok, (v, res.status, res.message)
kernels = {
    "rk4_run": integrators.rk4_run,
    "system_rhs": loop.system_rhs,
    "control_signals": loop.control_signals,
    "system_check": loop.system_check,
    "_probe_pattern": integrators._probe_pattern,
    "_fd_jacobian": integrators._fd_jacobian,
    "_signals_kernel": monitors._signals_kernel,
    "_speed_gradient_monitor": monitors._speed_gradient_monitor,
    "segment": sampled.segment,
    "law_sample": sampled.law_sample,
    "run_segments": sampled.run_segments,
    "law_sample_at": sampled.law_sample_at,
    "truth_at": sensing_loop.truth_at,
    "imu_run": imu.imu_run,
    "advance_kernel": online.advance_kernel,
    "estimate_kernel": online.estimate_kernel,
}
out = {}
for name, k in kernels.items():
    st = k.stats
    out[name] = [sum(st.cache_misses.values()), sum(st.cache_hits.values())]
solver = solver_abi._COMPILED[0]  # the constrained allocator's C function
out["solver_abi"] = [1 - solver.cache_hits, solver.cache_hits]  # compiled once, or loaded
print(json.dumps(out))
"""


def test_after_compile_a_fresh_process_compiles_none_of_the_loop() -> None:
    compile_kernels(jobs=1)  # loads what is cached already, compiles the rest
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=1800, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    counts = json.loads(proc.stdout.strip().splitlines()[-1])
    for name, (misses, hits) in counts.items():
        assert misses == 0, (name, counts)  # compiled in the fresh process: not cached
        assert hits >= 1, (name, counts)  # and it was used


def test_compile_command_reports_each_part_and_rejects_a_bad_job_count() -> None:
    res = CliRunner().invoke(app, ["compile", "--jobs", "2"])  # two processes
    assert res.exit_code == 0, res.output
    for name in PARTS:
        assert f"{name}:" in res.output
    assert "compiled in" in res.output and "cache:" in res.output
    with pytest.raises(ConfigError, match="--jobs"):
        compile_kernels(jobs=0)
    res = CliRunner().invoke(app, ["compile", "--jobs", "0"])
    assert res.exit_code == 2
    assert "--jobs" in res.output
