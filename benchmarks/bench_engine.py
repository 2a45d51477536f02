"""The engines side by side on the paper's case study (issue 7): speed, accuracy, how cost
grows with mission length, memory, and the whole ``auvtrack run`` process.

Run:  .venv/bin/python benchmarks/bench_engine.py [--duration S] [--skip SECTION ...]

One process, one model (``paper-case-study``: RexROV, sampling mission, the paper's
speed-gradient law, allocation with saturation, full thrusters with the observer), the
first ``--duration`` seconds of the mission (60 by default). Each integrator is first run
on a short window so that compilation and caches (numba, the Jacobian sparsity pattern)
stay out of the clock. BLAS and OpenMP are held to one thread: every number is one core.

Sections (``--skip`` any of them):

- ``full``: the engine, exponential RK4 (default of ``auvtrack run``) at its three
  presets, the multirate RK4 engine, RK4 at a step stable with the thruster chains
  (1.25e-4 s), solve_ivp RK45 and Radau (scipy's default
  tolerances and rtol = 1e-6; Radau with the structural Jacobian, and with scipy's own
  finite differences on the sparsity pattern) and BDF, against DOP853 at rtol = atol = 1e-8
  (:data:`REFERENCE` says why not tighter; the static variant against 1e-10).
  Printed: integration wall time, whole call (integration plus the monitors recomputed at
  every log point), real-time factor and ratio to the engine (both of the
  integration), right-hand-side evaluations, largest position / attitude deviation from
  the reference at the log points. A case still running after ``--budget`` wall seconds
  is stopped and reported as such.
- ``static``: the same with ``actuators.mode = static`` (no chains; the engine is RK4 at
  10 ms there).
- ``mission``: the engine's presets, the multirate engine, the fastest scipy
  configuration of ``full`` and the DOP853 reference over the whole mission (the accuracy
  targets hold "through saturation and mass jumps"; the first 60 s have neither), against
  RK4 at 1.25e-4 s
  (:func:`mission` says why).
- ``sweep``: the engine over growing windows of the mission: cost per simulated
  second must stay flat (linear growth).
- ``memory``: peak memory of a whole-mission run (542.8 s) at the default 0.1 s log
  interval and at 100 Hz, channels kept in memory and streamed to disk (as ``auvtrack
  run`` does), each in a fresh child process (its resident set sampled every 20 ms during
  the simulate call, and before it); then the peak resident set of whole ``auvtrack run
  --no-report`` processes.
- ``process``: the whole ``auvtrack run --no-report`` command with a warm numba cache, and
  with an empty one (first compile), as child processes.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402

from auvtrack.experiments.scenario import build, load_scenario  # noqa: E402
from auvtrack.sim.engine import simulate  # noqa: E402
from auvtrack.sim.integrators import (  # noqa: E402
    EXPONENTIAL_PRESETS,
    RK4,
    ExponentialRK4,
    MultirateRK4,
    ScipyReference,
)
from auvtrack.sim.result import SimulationResult  # noqa: E402

SECTIONS = ("full", "static", "mission", "sweep", "memory", "process")
#: The tight reference. DOP853 at rtol = atol = 1e-10 does not get through the mission: at
#: every zero crossing of a thruster's ideal thrust the chain input n_ideal =
#: sign(f) sqrt(|f| / K1) is not Lipschitz and the step control shrinks the steps without
#: end (5 s of the mission in 4.5 s, the next 5 s in more than 300 s). At 1e-8 it agrees
#: with RK4 at dt = 3.125e-5 s to 6e-12 m and 1.4e-12 rad over the first 12 s.
REFERENCE = ScipyReference(method="DOP853", rtol=1e-8, atol=1e-8)
#: Without the chains nothing is stiff and DOP853 takes long steps: 1e-8 leaves 4e-8 rad
#: of its own error there, so the static variant is measured against 1e-10.
STATIC_REFERENCE = ScipyReference(method="DOP853", rtol=1e-10, atol=1e-10)
MISSION_S = 542.8  # the sampling mission's duration [s]

#: Targets of issue 7 (benchmarks, not tests).
TARGET_RTF = 1000.0
TARGET_PROCESS_S = 2.0
TARGET_COMPILE_S = 15.0
TARGET_VS_SCIPY = 50.0
TARGET_MEMORY_MB = 200.0


@dataclass
class Row:
    name: str
    status: str
    integration_s: float
    call_s: float
    nfev: int
    pos: float
    att: float
    result: SimulationResult | None


#: The engine at its three presets; the first row (the default) is "the engine" of the
#: ratio column.
ENGINES = {
    f"exponential RK4 {name} dt={1e3 * dt:g} ms" + (" (engine)" if name == "default" else ""): (
        ExponentialRK4(dt)
    )
    for name, dt in sorted(EXPONENTIAL_PRESETS.items(), key=lambda kv: kv[0] != "default")
}


def parts_for(overrides: list[str]) -> dict[str, Any]:
    spec, _ = load_scenario("paper-case-study", overrides)
    return build(spec)


def run_case(parts: dict[str, Any], integrator: Any, duration: float) -> SimulationResult:
    kw = dict(parts["kwargs"])
    kw.update(integrator=integrator, duration=duration)
    return simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)


class OutOfTime(Exception):
    pass


def _out_of_time(signum: int, frame: Any) -> None:
    raise OutOfTime


def measure(
    name: str, parts: dict[str, Any], integrator: Any, duration: float, budget: float
) -> tuple[Row, SimulationResult | None]:
    """One case, compiled first; a case that raises or takes longer than ``budget`` wall
    seconds (SIGALRM, so scipy's Python loops stop; 0: no limit) is a row saying so."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's overflow warnings on the failing case
        try:
            run_case(parts, integrator, min(0.2, duration))  # compile, caches
        except Exception:  # a failing configuration is a row, not a crash
            pass
        previous = signal.signal(signal.SIGALRM, _out_of_time)
        signal.setitimer(signal.ITIMER_REAL, budget)
        t0 = time.perf_counter()
        try:
            r = run_case(parts, integrator, duration)
        except OutOfTime:
            wall = time.perf_counter() - t0
            print(f"  {name}: stopped after {wall:.0f} s", file=sys.stderr, flush=True)
            return Row(
                name, f"not done after {wall:.0f} s", wall, wall, 0, np.nan, np.nan, None
            ), None
        except Exception as exc:
            wall = time.perf_counter() - t0
            msg = f"failed after {wall:.1f} s: {type(exc).__name__}: {exc}"
            print(f"  {name}: {msg}", file=sys.stderr, flush=True)
            return Row(name, msg, wall, wall, 0, np.nan, np.nan, None), None
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, previous)
    call = time.perf_counter() - t0
    print(f"  {name}: {call:.1f} s", file=sys.stderr, flush=True)
    status = r.status if r.ok else f"{r.status}: {r.message}"
    row = Row(
        name,
        status,
        float(r.solver["wall_time_s"]),
        call,
        int(r.solver.get("nfev", 0)),
        np.nan,
        np.nan,
        r,
    )
    return row, r


def deviations(rows: list[Row], ref: SimulationResult) -> None:
    for row in rows:
        r = row.result
        if r is None or not r.ok or r.time.shape != ref.time.shape:
            continue
        d = np.abs(r["eta_n"] - ref["eta_n"])
        row.pos, row.att = float(d[:, :3].max()), float(d[:, 3:].max())


def fmt_dev(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.1e}"


def table(title: str, rows: list[Row], duration: float, base: Row) -> None:
    print(f"\n### {title}\n")
    print(
        "| integrator | integration [s] | whole call [s] | real-time factor | "
        "ratio to engine | nfev | max pos dev [m] | max att dev [rad] | status |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ok = r.result is not None and r.result.ok
        rtf = f"{duration / r.integration_s:.1f}x" if ok else "-"
        ratio = f"{r.integration_s / base.integration_s:.1f}" if ok else "-"
        print(
            f"| {r.name} | {r.integration_s:.2f} | {r.call_s:.2f} | {rtf} | {ratio} | "
            f"{r.nfev} | {fmt_dev(r.pos)} | {fmt_dev(r.att)} | {r.status} |"
        )


def compare(
    title: str,
    overrides: list[str],
    cases: dict[str, Any],
    duration: float,
    budget: float,
    reference: tuple[str, Any],
) -> list[Row]:
    parts = parts_for(overrides)
    rows = [measure(name, parts, integ, duration, budget)[0] for name, integ in cases.items()]
    ref_row, ref = measure(f"{reference[0]} (reference)", parts, reference[1], duration, 0.0)
    if ref is None or not ref.ok:
        raise SystemExit(f"the reference failed: {ref_row.status}")
    deviations(rows, ref)
    table(title, [*rows, ref_row], duration, rows[0])
    return rows


def full(duration: float, budget: float) -> list[Row]:
    cases = {
        **ENGINES,
        "multirate RK4 dt=5 ms, 20 chain sub-steps": MultirateRK4(0.005, 20),
        "RK4 dt=1.25e-4 s": RK4(dt=1.25e-4),
        "RK45 rtol=1e-3 atol=1e-6 (scipy defaults)": ScipyReference("RK45", 1e-3, 1e-6),
        "RK45 rtol=1e-6 atol=1e-9": ScipyReference("RK45", 1e-6, 1e-9),
        "Radau rtol=1e-3 atol=1e-6, structural Jacobian": ScipyReference("Radau", 1e-3, 1e-6),
        "Radau rtol=1e-6 atol=1e-9, structural Jacobian": ScipyReference("Radau", 1e-6, 1e-9),
        "Radau rtol=1e-6 atol=1e-9, scipy FD on jac_sparsity": ScipyReference(
            "Radau", 1e-6, 1e-9, jacobian="scipy"
        ),
        # scipy's other implicit method: 90.6 s for these 60 s on 2026-12-18 (11,628
        # Jacobians, 48,718 LU factorisations, against Radau's 130 and 1,400)
        "BDF rtol=1e-3 atol=1e-6, structural Jacobian": ScipyReference("BDF", 1e-3, 1e-6),
    }
    rows = compare(
        f"Full thrusters (Theorem 2 setting), first {duration:g} s of the mission",
        [],
        cases,
        duration,
        budget,
        ("DOP853 rtol=atol=1e-8", REFERENCE),
    )
    engine = rows[0]
    scipy_ok = [
        r
        for r in rows
        if r.name.startswith(("RK45", "Radau", "BDF")) and r.result is not None and r.result.ok
    ]
    if scipy_ok:
        best = min(scipy_ok, key=lambda r: r.integration_s)
        ratio = best.integration_s / engine.integration_s
        print(
            f"\nfastest scipy configuration: {best.name}, {best.integration_s:.2f} s; the "
            f"engine is {ratio:.1f}x faster (target {TARGET_VS_SCIPY:g}x: "
            f"{'met' if ratio >= TARGET_VS_SCIPY else f'short by {TARGET_VS_SCIPY / ratio:.1f}x'})"
        )
    rtf = duration / engine.integration_s
    print(
        f"engine real-time factor {rtf:.1f}x (target {TARGET_RTF:g}x: "
        f"{'met' if rtf >= TARGET_RTF else f'short by {TARGET_RTF / rtf:.0f}x'}); "
        f"its deviation {fmt_dev(engine.pos)} m, {fmt_dev(engine.att)} rad "
        "(targets 1e-4 m, 1e-5 rad)"
    )
    return rows


def static(duration: float, budget: float) -> None:
    cases = {
        "exponential RK4 dt=10 ms = RK4 without chains (engine)": ExponentialRK4(0.01),
        "RK4 dt=5 ms": RK4(dt=0.005),
        "RK45 rtol=1e-6 atol=1e-9": ScipyReference("RK45", 1e-6, 1e-9),
        "Radau rtol=1e-6 atol=1e-9, structural Jacobian": ScipyReference("Radau", 1e-6, 1e-9),
    }
    compare(
        f"Static thrusters (Theorem 1 setting), first {duration:g} s of the mission",
        ["actuators.mode=static"],
        cases,
        duration,
        budget,
        ("DOP853 rtol=atol=1e-10", STATIC_REFERENCE),
    )


def mission(budget: float) -> None:
    """The whole mission. The scipy methods do not get through it: near t = 123.1 s the
    ideal thrust of thruster 4 dithers around zero (13-15 sign changes in 0.7 s, with
    every integrator) and its armature voltage saturates for a few ms; there DOP853 stops
    ("required step size is less than spacing between numbers") and Radau crawls. The
    reference is therefore RK4 at 1.25e-4 s (the multirate engine at dt = 1 ms agrees with
    it to 2.5e-11 m before 123 s and to 3e-7 m after: the dithering is where integrators
    part, at that level)."""
    cases = {
        **ENGINES,
        "multirate RK4 dt=5 ms, 20 chain sub-steps": MultirateRK4(0.005, 20),
        "Radau rtol=1e-3 atol=1e-6, structural Jacobian": ScipyReference("Radau", 1e-3, 1e-6),
        "DOP853 rtol=atol=1e-8": REFERENCE,
    }
    compare(
        f"Whole mission ({MISSION_S:g} s: both sample pickups, sloshing), full thrusters",
        [],
        cases,
        MISSION_S,
        budget,
        ("RK4 dt=1.25e-4 s", RK4(dt=1.25e-4)),
    )


def sweep(durations: list[float]) -> None:
    parts = parts_for([])
    engine = ExponentialRK4(EXPONENTIAL_PRESETS["default"])
    run_case(parts, engine, 0.2)
    print("\n### Mission length, the engine (exponential RK4, 10 ms)\n")
    print("| simulated [s] | integration [s] | per simulated second [ms] | whole call [s] |")
    print("|---|---|---|---|")
    per = []
    for d in durations:
        t0 = time.perf_counter()
        r = run_case(parts, engine, d)
        call = time.perf_counter() - t0
        w = float(r.solver["wall_time_s"])
        per.append(w / d)
        print(f"| {d:g} | {w:.2f} | {1e3 * w / d:.1f} | {call:.2f} |")
    slope, icpt = np.polyfit(durations, [p * d for p, d in zip(per, durations, strict=True)], 1)
    print(
        f"\nlinear fit: {1e3 * slope:.1f} ms per simulated second + {icpt:.2f} s; per-second "
        f"cost varies by {100 * (max(per) / min(per) - 1):.0f} % over the windows"
    )


MEMORY_CHILD = """
import json, shutil, sys, tempfile, threading, time
from pathlib import Path
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim.engine import simulate

def status_mb():
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            key = line.split(":")[0]
            if key in ("VmRSS", "RssAnon", "RssFile"):
                out[key] = int(line.split()[1]) / 1024.0
    return out

log, where = float(sys.argv[1]), sys.argv[2]
spec, _ = load_scenario("paper-case-study", [f"integrator.log_interval={log}"])
p = build(spec)
kw = dict(p["kwargs"])
tmp = tempfile.mkdtemp()
simulate(p["vehicle"], p["mission"], p["controller"], **{**kw, "duration": 0.2})
base = status_mb()
peak = dict(base)
done = threading.Event()

def sample():
    while not done.is_set():
        for k, v in status_mb().items():
            peak[k] = max(peak[k], v)
        time.sleep(0.02)

if where == "stream":
    kw["stream"] = Path(tmp) / "run.nc"
th = threading.Thread(target=sample)
th.start()
t0 = time.perf_counter()
r = simulate(p["vehicle"], p["mission"], p["controller"], **kw)
wall = time.perf_counter() - t0
done.set()
th.join()
for k, v in status_mb().items():
    peak[k] = max(peak[k], v)
shutil.rmtree(tmp)  # the streamed file (112 MB at 100 Hz)
print(json.dumps({"status": r.status, "points": int(r.time.size), "wall": wall,
    "integration": r.solver["wall_time_s"], "base": base, "peak": peak}))
"""

#: Runs the command given after it and prints its peak resident set [KiB] (getrusage of
#: the waited-for child: the largest resident set it had).
PEAK_OF_CHILD = (
    "import resource, subprocess, sys; p = subprocess.run(sys.argv[1:], capture_output=True); "
    "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
)


def memory() -> None:
    print("\n### Memory, whole mission, full thrusters, the engine (exponential RK4, 10 ms)\n")
    print(
        "| log interval | channels | logged points | simulate call [s] | RSS before the "
        "call [MB] | peak RSS [MB] | added by the run [MB] | peak anonymous [MB] | "
        "peak file-backed [MB] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for log, where in ((0.1, "memory"), (0.01, "memory"), (0.01, "stream")):
        out = subprocess.run(
            [sys.executable, "-c", MEMORY_CHILD, str(log), where],
            capture_output=True,
            text=True,
            check=True,
        )
        m = json.loads(out.stdout.strip().splitlines()[-1])
        base, peak = m["base"], m["peak"]
        label = "in memory" if where == "memory" else "streamed to disk"
        print(
            f"| {log:g} s | {label} | {m['points']} | {m['wall']:.1f} | {base['VmRSS']:.0f} | "
            f"{peak['VmRSS']:.0f} | {peak['VmRSS'] - base['VmRSS']:.0f} | "
            f"{peak['RssAnon']:.0f} | {peak['RssFile']:.0f} |",
            flush=True,
        )
    print(
        "\n(resident set of a fresh process, sampled every 20 ms during the call and once "
        "before it, after a 0.2 s run that loaded the kernels; file-backed: mapped library "
        "code, most of it numba's LLVM; `auvtrack run` streams)"
    )
    exe = Path(sys.executable).with_name("auvtrack")
    print("\n| `auvtrack run --no-report` (warm cache) | peak RSS of the process [MB] | exit |")
    print("|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, sets) in enumerate(
            [
                ("1 s, log 0.1 s", ["--set", "duration=1.0"]),
                (f"whole mission ({MISSION_S:g} s), log 0.1 s", []),
                (f"whole mission ({MISSION_S:g} s), log 0.01 s (100 Hz)",
                 ["--set", "integrator.log_interval=0.01"]),
            ]
        ):
            cmd = [str(exe), "run", "--no-report", "-o", f"{tmp}/run{i}", *sets]
            out = subprocess.run(
                [sys.executable, "-c", PEAK_OF_CHILD, *cmd],
                capture_output=True,
                text=True,
                check=True,
            )
            rc, kib = out.stdout.split()
            print(f"| {label} | {int(kib) / 1024:.0f} | {rc} |", flush=True)
    print(
        f"\n(target: under {TARGET_MEMORY_MB:g} MB peak for a 600 s run logged at 100 Hz)"
    )


def process() -> None:
    exe = Path(sys.executable).with_name("auvtrack")
    print("\n### The whole `auvtrack run --no-report` process\n")
    print("| numba cache | duration | process wall [s] | exit |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ)
        runs = [
            ("empty (first compile)", ["--set", "duration=1.0"], {"NUMBA_CACHE_DIR": tmp}),
            ("warm (from the run above)", ["--set", "duration=1.0"], {"NUMBA_CACHE_DIR": tmp}),
            ("warm (package cache)", [], {}),
        ]
        for i, (label, sets, extra) in enumerate(runs):
            t0 = time.perf_counter()
            p = subprocess.run(
                [str(exe), "run", "--no-report", "-o", f"{tmp}/run{i}", *sets],
                env={**env, **extra},
                capture_output=True,
                text=True,
                check=False,
            )
            wall = time.perf_counter() - t0
            what = "1 s" if sets else f"whole mission ({MISSION_S:g} s)"
            print(f"| {label} | {what} | {wall:.1f} | {p.returncode} |")
    print(
        f"\n(targets: whole run under {TARGET_PROCESS_S:g} s with a warm cache, first compile "
        f"under {TARGET_COMPILE_S:g} s)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="window [s] (default 60)")
    parser.add_argument(
        "--sweep",
        type=float,
        nargs="+",
        default=[60.0, 120.0, 240.0, 480.0],
        help="windows of the length sweep [s]",
    )
    parser.add_argument("--skip", nargs="*", default=[], choices=SECTIONS)
    parser.add_argument(
        "--budget",
        type=float,
        default=180.0,
        help="wall seconds a compared case may take before it is stopped (default 180)",
    )
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores "
        f"(one used), Python {platform.python_version()}, numpy {np.__version__}, scipy "
        f"{scipy.__version__}, numba {numba.__version__}"
    )
    if "full" not in args.skip:
        full(args.duration, args.budget)
    if "static" not in args.skip:
        static(args.duration, args.budget)
    if "mission" not in args.skip:
        mission(args.budget)
    if "sweep" not in args.skip:
        sweep(args.sweep)
    if "memory" not in args.skip:
        memory()
    if "process" not in args.skip:
        process()


if __name__ == "__main__":
    main()
