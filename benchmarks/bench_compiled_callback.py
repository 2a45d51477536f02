"""Can a compiled control law written by a user run inside a compiled loop without a branch
in the project's dispatch (``auvtrack.sim.loop._wiring``), and what does each way cost
(issue 18)? Side by side in one run:

1. a compiled loop of N iterations that calls a PD-like law ``f(x, out)`` on a 12-vector
   (6 outputs, proportional, linear and quadratic damping, saturation: about 60 flops),
   with the law reached

   (a) as a compiled global (the project's way: the loop's laws are globals of
       ``system_rhs``), resolved and inlined when the loop is compiled;
   (b) as a numba dispatcher handed in as an argument (the loop is compiled again for each
       law: the dispatcher's type is the function);
   (c) as a first-class function, ``numba.core.types.FunctionType`` in the loop's explicit
       signature, given a law compiled with that signature (``@njit(sig)``; (c') a
       ``@cfunc(sig)``): an indirect call through a pointer, one compiled loop for every law;
       (c'') the lazily typed loop of (b) given the ``@cfunc`` (numba types it as a
       ``FunctionType``, so this too is one specialisation for every law); (c-ctx) the
       ``@cfunc`` carried in a context tuple ``(law, x)``, as the loop's ``ctx`` would carry
       it;
   (d) as a callback out of compiled code into plain Python (``with numba.objmode():``, the
       Python function found in a module-level slot at run time), the PD in Python and an
       empty function (the crossing alone);

   plus the loop alone (no law) and the Python law called from Python, for reference;
2. caching: each variant in a fresh interpreter, twice, with a new ``NUMBA_CACHE_DIR``: the
   compile time in the first, the loop's ``stats.cache_hits``/``cache_misses`` in the second,
   numba's warnings and the number of cache files;
3. entering a compiled function from Python: the same one-line kernel given a tuple of three
   arrays, a flat tuple of 78 small arrays and the loop's own context (the case study with
   full thrusters, ``auvtrack.sim.loop.make_context``, 78 arrays), through the dispatcher and
   through ``dispatcher.overloads[sig].entry_point``; and handing a law in as a
   ``FunctionType`` argument at entry (a cfunc, a dispatcher);
4. what a user's law meets, observed: an exception in an ``@njit(sig)`` law, in a
   ``@cfunc`` law and in an objmode callback; a law declared with other array layouts;
   numba's warnings for a first-class function in a tuple and as its own argument.

Run:  .venv/bin/python benchmarks/bench_compiled_callback.py [--calls N] [--repeat R]
(about a minute: mostly the 14 child interpreters of part 2)

Times are CPU time of the thread, the best of ``--repeat``, per call. The law's outputs are
fed back into x at each iteration so that no call can be hoisted out of the loop.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import cfunc, njit, objmode, types
from rich.console import Console
from rich.markup import escape
from rich.table import Table

#: Gains of the PD-like law (per degree of freedom): proportional, linear and quadratic
#: damping, and the saturation of the output.
KP = (40.0, 40.0, 40.0, 20.0, 20.0, 30.0)
KD = (60.0, 60.0, 60.0, 25.0, 25.0, 35.0)
KQ = (5.0, 5.0, 5.0, 2.0, 2.0, 3.0)
U_MAX = 500.0

#: The law's signature, and the first-class function type of a law.
LAW_SIG = types.void(types.float64[::1], types.float64[::1])
LAW_TYPE = types.FunctionType(LAW_SIG)
DRIVE_SIG = types.float64(LAW_TYPE, types.float64[::1], types.float64[::1], types.int64)

#: Compile (or cache load) time [s] of the kernels with explicit signatures, which numba
#: compiles when they are defined (at import).
EAGER_S: dict[str, float] = {}

_t = time.perf_counter()


@njit(types.void(types.float64[::1]))
def _startup(x: np.ndarray) -> None:
    """Compiled first, uncached, in every process: numba's one-time start-up (LLVM, typing
    registries) is paid here and kept out of every variant's compile time."""
    x[0] = 1.0


#: numba's start-up in this process [s] (the compile of :func:`_startup`).
STARTUP_S = time.perf_counter() - _t


@njit(cache=True, inline="always")
def _pd_core(x: np.ndarray, out: np.ndarray) -> None:
    """out_i = sat(-K_p,i x_i - (K_d,i + K_q,i |x_6+i|) x_6+i) for i < 6 (x = [eta, nu])."""
    for i in range(6):
        v = x[6 + i]
        u = -KP[i] * x[i] - (KD[i] + KQ[i] * abs(v)) * v
        out[i] = min(max(u, -U_MAX), U_MAX)


#: The law in plain Python (the same source, not compiled).
pd_python = _pd_core.py_func


def _empty_python(x: np.ndarray, out: np.ndarray) -> None:
    """A Python law that does nothing: the crossing out of compiled code alone."""


@njit(cache=True)
def pd_global(x: np.ndarray, out: np.ndarray) -> None:
    """(a), (b): the law, a lazily compiled dispatcher."""
    _pd_core(x, out)


_t = time.perf_counter()


@njit(LAW_SIG, cache=True)
def pd_sig(x: np.ndarray, out: np.ndarray) -> None:
    """(c): the law compiled with an explicit signature (a first-class function)."""
    _pd_core(x, out)


EAGER_S["pd_sig"] = time.perf_counter() - _t
_t = time.perf_counter()


@cfunc(LAW_SIG, cache=True)
def pd_cfunc(x: np.ndarray, out: np.ndarray) -> None:
    """(c'): the law as a C callback."""
    _pd_core(x, out)


EAGER_S["pd_cfunc"] = time.perf_counter() - _t

#: The Python function that the objmode loop calls (set before a run: a registry slot).
CALLBACK: list[Callable[[np.ndarray, np.ndarray], None]] = [pd_python]


@njit(cache=True, inline="always")
def _feedback(x: np.ndarray, out: np.ndarray, j: int) -> tuple[float, int]:
    """Feed one output back into the state (so the law's call is not loop-invariant); the
    output and the next index."""
    x[j] += 1e-9 * out[j]
    return out[j], (j + 1) % 6


@njit(cache=True)
def drive_none(x: np.ndarray, out: np.ndarray, n: int) -> float:
    """The loop alone, without a law."""
    acc, j = 0.0, 0
    for _ in range(n):
        a, j = _feedback(x, out, j)
        acc += a
    return acc


@njit(cache=True)
def drive_global(x: np.ndarray, out: np.ndarray, n: int) -> float:
    """(a): the law as a compiled global."""
    acc, j = 0.0, 0
    for _ in range(n):
        pd_global(x, out)
        a, j = _feedback(x, out, j)
        acc += a
    return acc


@njit(cache=True)
def drive_dispatcher(law: Any, x: np.ndarray, out: np.ndarray, n: int) -> float:
    """(b): the law as a dispatcher argument (one specialisation per law)."""
    acc, j = 0.0, 0
    for _ in range(n):
        law(x, out)
        a, j = _feedback(x, out, j)
        acc += a
    return acc


_t = time.perf_counter()


@njit(DRIVE_SIG, cache=True)
def drive_fnptr(law: Any, x: np.ndarray, out: np.ndarray, n: int) -> float:
    """(c), (c'): the law as a first-class function (an indirect call)."""
    acc, j = 0.0, 0
    for _ in range(n):
        law(x, out)
        a, j = _feedback(x, out, j)
        acc += a
    return acc


EAGER_S["drive_fnptr"] = time.perf_counter() - _t


@njit(cache=True)
def drive_in_context(ctx: Any, out: np.ndarray, n: int) -> float:
    """(c-ctx): the law as the first element of a context tuple ``(law, x)``."""
    law, x = ctx[0], ctx[1]
    acc, j = 0.0, 0
    for _ in range(n):
        law(x, out)
        a, j = _feedback(x, out, j)
        acc += a
    return acc


@njit(cache=True)
def drive_objmode(x: np.ndarray, out: np.ndarray, n: int) -> float:
    """(d): the law in plain Python, called back through objmode (CALLBACK[0])."""
    acc, j = 0.0, 0
    for _ in range(n):
        with objmode():
            CALLBACK[0](x, out)
        a, j = _feedback(x, out, j)
        acc += a
    return acc


@njit(cache=True)
def enter(ctx: Any, x: np.ndarray, out: np.ndarray) -> float:
    """A one-line kernel taking a context (part 3): its cost is the entry."""
    return ctx[0][0] + x[0] + out[0]


def _cpu_per_call(run: Callable[[], Any], n: int, repeat: int) -> float:
    """Best of ``repeat`` thread-CPU times of ``run()``, divided by ``n`` [s]."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.thread_time()
        run()
        best = min(best, time.thread_time() - t0)
    return best / n


def _state() -> tuple[np.ndarray, np.ndarray]:
    x = np.linspace(-0.3, 0.4, 12)
    return x, np.zeros(6)


def _python_loop(law: Callable[[np.ndarray, np.ndarray], None], n: int) -> None:
    x, out = _state()
    for _ in range(n):
        law(x, out)


def law_costs(n: int, repeat: int) -> list[tuple[str, str, float]]:
    """Part 1: (variant, how, seconds per iteration) of each way to reach the law."""
    x, out = _state()
    n_py = max(1, n // 50)

    def objmode_run(fn: Callable[[np.ndarray, np.ndarray], None]) -> Callable[[], float]:
        def run() -> float:
            CALLBACK[0] = fn
            return drive_objmode(x, out, n_py)

        return run

    for f in (
        lambda: drive_none(x, out, 10),
        lambda: drive_global(x, out, 10),
        lambda: drive_dispatcher(pd_global, x, out, 10),
        lambda: drive_fnptr(pd_sig, x, out, 10),
        lambda: drive_fnptr(pd_cfunc, x, out, 10),
        lambda: drive_dispatcher(pd_cfunc, x, out, 10),
        lambda: drive_in_context((pd_cfunc, x), out, 10),
        lambda: drive_objmode(x, out, 10),
    ):
        f()  # compile or load
    # the same arithmetic in each compiled variant
    ref, got = np.empty(6), np.empty(6)
    pd_global(x, ref)
    for law in (pd_sig, pd_cfunc, pd_python):
        got[:] = 0.0
        if law is pd_cfunc:
            drive_fnptr(pd_cfunc, x.copy(), got, 1)
        else:
            law(x, got)
        assert np.array_equal(got, ref), law
    return [
        ("loop alone", "no law", _cpu_per_call(lambda: drive_none(x, out, n), n, repeat)),
        ("(a) compiled global", "project's way; inlined",
         _cpu_per_call(lambda: drive_global(x, out, n), n, repeat)),
        ("(b) dispatcher argument", "loop specialised per law",
         _cpu_per_call(lambda: drive_dispatcher(pd_global, x, out, n), n, repeat)),
        ("(c) FunctionType, @njit(sig) law", "indirect call",
         _cpu_per_call(lambda: drive_fnptr(pd_sig, x, out, n), n, repeat)),
        ("(c') FunctionType, @cfunc law", "indirect call",
         _cpu_per_call(lambda: drive_fnptr(pd_cfunc, x, out, n), n, repeat)),
        ("(c'') lazy loop of (b), @cfunc law", "indirect call",
         _cpu_per_call(lambda: drive_dispatcher(pd_cfunc, x, out, n), n, repeat)),
        ("(c-ctx) @cfunc law in a context tuple", "indirect call",
         _cpu_per_call(lambda: drive_in_context((pd_cfunc, x), out, n), n, repeat)),
        ("(d) objmode -> Python PD", "callback, law in Python",
         _cpu_per_call(objmode_run(pd_python), n_py, repeat)),
        ("(d0) objmode -> empty Python", "the crossing alone",
         _cpu_per_call(objmode_run(_empty_python), n_py, repeat)),
        ("Python PD from Python", "reference, no compiled code",
         _cpu_per_call(lambda: _python_loop(pd_python, n_py), n_py, repeat)),
    ]


#: Part 2: variant -> (its first call, the dispatchers whose cache stats are reported, the
#: eager kernels whose definition time belongs to its compile time).
_CHILD: dict[str, tuple[Callable[[], Any], tuple[str, ...], tuple[str, ...]]] = {
    "a": (lambda: drive_global(*_state(), 10), ("drive_global", "pd_global"), ()),
    "b": (lambda: drive_dispatcher(pd_global, *_state(), 10),
          ("drive_dispatcher", "pd_global"), ()),
    "c": (lambda: drive_fnptr(pd_sig, *_state(), 10), ("drive_fnptr", "pd_sig"),
          ("drive_fnptr", "pd_sig")),
    "c'": (lambda: drive_fnptr(pd_cfunc, *_state(), 10), ("drive_fnptr",),
           ("drive_fnptr", "pd_cfunc")),
    "c''": (lambda: drive_dispatcher(pd_cfunc, *_state(), 10), ("drive_dispatcher",),
            ("pd_cfunc",)),
    "c-ctx": (lambda: drive_in_context((pd_cfunc, _state()[0]), np.zeros(6), 10),
              ("drive_in_context",), ("pd_cfunc",)),
    "d": (lambda: drive_objmode(*_state(), 10), ("drive_objmode",), ()),
}


def _child(variant: str) -> None:
    """One process of part 2: the variant's first call, then its stats as one JSON line."""
    first, names, eager = _CHILD[variant]
    t0 = time.perf_counter()
    first()
    first_s = time.perf_counter() - t0 + sum(EAGER_S[k] for k in eager)
    stats = {}
    for name in names:
        disp = globals()[name]
        stats[name] = [
            sum(disp.stats.cache_hits.values()),
            sum(disp.stats.cache_misses.values()),
        ]
    if variant in ("c'", "c''", "c-ctx"):
        stats["pd_cfunc"] = [int(pd_cfunc.cache_hits), -1]
    print(json.dumps({"first_s": first_s, "stats": stats, "startup_s": STARTUP_S}))


def _cache_files(d: Path) -> int:
    return sum(1 for p in d.rglob("*") if p.suffix in (".nbi", ".nbc"))


def caching() -> list[dict[str, Any]]:
    """Part 2: each variant in two fresh interpreters sharing a new cache directory."""
    rows = []
    for variant in _CHILD:
        with tempfile.TemporaryDirectory(prefix="nbcache-") as tmp:
            env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
            runs = []
            for _ in range(2):
                p = subprocess.run(
                    [sys.executable, "-W", "always", __file__, "--child", variant],
                    env=env, capture_output=True, text=True, check=False,
                )
                if p.returncode != 0:
                    raise SystemExit(f"child {variant}: {p.stderr}")
                rec = json.loads(p.stdout.strip().splitlines()[-1])
                found = re.findall(r"(\w+Warning): ", p.stderr)
                rec["warnings"] = [f"{found.count(w)} {w}" for w in sorted(set(found))]
                rec["files"] = _cache_files(Path(tmp))
                runs.append(rec)
            rows.append({"variant": variant, "runs": runs})
    return rows


def _loop_context() -> Any:
    """The loop's context of the case study (RexROV, sampling mission, allocation, full
    thruster chains), built by the engine's :func:`make_context` (the engine stops right
    after it: nothing is integrated)."""
    from auvtrack.actuators.motor import load_thruster_model
    from auvtrack.control.base import PythonController
    from auvtrack.dynamics.vehicle import load_vehicle
    from auvtrack.guidance import load_mission
    from auvtrack.sim import engine as eng
    from auvtrack.sim.actuation import ActuatorSetup
    from auvtrack.sim.integrators import ExponentialRK4

    class Built(Exception):
        pass

    class Zero:
        def reset(self, setup: Any) -> None:
            pass

        def update(self, t: float, m: Any) -> np.ndarray:
            return np.zeros(6)

    grab: dict[str, Any] = {}
    orig = eng.make_context

    def spy(*a: Any, **k: Any) -> Any:
        grab["ctx"] = orig(*a, **k)
        raise Built

    veh, mis = load_vehicle("rexrov"), load_mission("sampling")
    act = ActuatorSetup.build(veh, full=load_thruster_model("rexrov-2kn"))
    eng.make_context = spy  # type: ignore[assignment]
    try:
        eng.simulate(
            veh, mis, PythonController(Zero(), rate_hz=100.0), actuators=act,
            integrator=ExponentialRK4(dt=0.01), duration=0.1, log_interval=0.1,
        )
    except Built:
        pass
    finally:
        eng.make_context = orig  # type: ignore[assignment]
    return grab["ctx"]


def _leaves(t: Any) -> int:
    return sum(_leaves(e) for e in t) if isinstance(t, tuple) else 1


def _outcome(run: Callable[[], Any]) -> str:
    """What ``run()`` did: returned (with any exceptions numba printed as unraisable), or
    raised."""
    unraisable: list[str] = []
    hook = sys.unraisablehook
    sys.unraisablehook = lambda u: unraisable.append(type(u.exc_value).__name__)
    try:
        run()
    except Exception as e:
        msg = " ".join(str(e).split())
        return f"raised {type(e).__name__}: {msg if len(msg) < 70 else '...' + msg[-60:]}"
    finally:
        sys.unraisablehook = hook
    if unraisable:
        return f"returned; numba printed {', '.join(unraisable)} as 'Exception ignored'"
    return "returned"


def behaviour() -> list[tuple[str, str]]:
    """Part 4: what a user's law meets (errors, wrong signatures, warnings), observed."""
    x, out = _state()
    x[0] = 1.0

    @njit(LAW_SIG)
    def raises_njit(x: np.ndarray, out: np.ndarray) -> None:
        if x[0] > 0.0:
            raise ValueError("law failed")
        out[0] = 1.0

    @cfunc(LAW_SIG)
    def raises_cfunc(x: np.ndarray, out: np.ndarray) -> None:
        if x[0] > 0.0:
            raise ValueError("law failed")
        out[0] = 1.0

    @njit(types.void(types.float64[:], types.float64[:]))
    def any_layout(x: np.ndarray, out: np.ndarray) -> None:
        out[0] = 1.0

    def raises_python(x: np.ndarray, out: np.ndarray) -> None:
        raise RuntimeError("controller failed")

    def warned(run: Callable[[], Any], calls: int = 3) -> str:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            for _ in range(calls):
                run()
        return f"{len(seen)} warnings in {calls} calls"

    rows = [
        ("@njit(sig) law raises, called through FunctionType",
         _outcome(lambda: drive_fnptr(raises_njit, x, out, 1))),
    ]
    out[:] = -7.0
    cf = _outcome(lambda: drive_fnptr(raises_cfunc, x, out, 1))
    rows.append(("@cfunc law raises, called through FunctionType",
                 f"{cf}; out unchanged: {bool(out[0] == -7.0)}"))
    rows.append(("law declared with float64[:] (A layout) arrays",
                 _outcome(lambda: drive_fnptr(any_layout, x, out, 1))))
    CALLBACK[0] = raises_python
    try:
        rows.append(("Python callback raises inside objmode",
                     _outcome(lambda: drive_objmode(x, out, 1))))
    finally:
        CALLBACK[0] = pd_python
    ctx = (pd_cfunc, x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", numba.NumbaExperimentalFeatureWarning)
        drive_in_context(ctx, out, 1)  # compiled or loaded: only the call's own typing left
    ep = drive_in_context.overloads[drive_in_context.signatures[0]].entry_point
    rows += [
        ("cfunc in a context tuple, through the dispatcher (after compile)",
         warned(lambda: drive_in_context(ctx, out, 1))),
        ("cfunc in a context tuple, through the entry point",
         warned(lambda: ep(ctx, out, 1))),
        ("cfunc as its own FunctionType argument, through the dispatcher",
         warned(lambda: drive_fnptr(pd_cfunc, x, out, 1))),
    ]
    return rows


def entry_costs(n: int, repeat: int) -> list[tuple[str, int, float, float]]:
    """Part 3: (argument, arrays, dispatcher [s], entry point [s]) per call from Python."""
    x, out = _state()
    rng = np.random.default_rng(0)
    few = (np.zeros(10), np.zeros(6), np.zeros(3))
    flat = tuple(np.zeros(int(k)) for k in rng.integers(1, 40, 78))
    cases: list[tuple[str, Any]] = [("tuple of 3 arrays", few), ("flat tuple of 78 arrays", flat)]
    try:
        cases.append(("the loop's context (case study, full thrusters)", _loop_context()))
    except Exception as e:  # the engine's API moved: the standalone rows still stand
        print(f"loop context not built ({type(e).__name__}: {e}); its row is left out")
    rows = []
    for name, ctx in cases:
        enter(ctx, x, out)
        sig = tuple(numba.typeof(a) for a in (ctx, x, out))
        ep = enter.overloads[sig].entry_point
        rows.append((
            f"enter(ctx, x, out), ctx = {name}", _leaves(ctx) + 2,
            _cpu_per_call(lambda c=ctx: [enter(c, x, out) for _ in range(n)], n, repeat),
            _cpu_per_call(lambda c=ctx, e=ep: [e(c, x, out) for _ in range(n)], n, repeat),
        ))
    ep_fn = drive_fnptr.overloads[drive_fnptr.signatures[0]].entry_point
    for name, law in (("@cfunc law", pd_cfunc), ("@njit(sig) law", pd_sig)):
        rows.append((
            f"drive_fnptr(law, x, out, 0), law = {name} (FunctionType)", 2,
            _cpu_per_call(lambda f=law: [drive_fnptr(f, x, out, 0) for _ in range(n)], n,
                          repeat),
            _cpu_per_call(lambda f=law: [ep_fn(f, x, out, 0) for _ in range(n)], n, repeat),
        ))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--calls", type=int, default=2_000_000, help="iterations of part 1")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        _child(args.child)
        return
    console = Console(width=170)
    where = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba "
             f"{numba.__version__}, {time.strftime('%Y-%m-%d')}")

    with warnings.catch_warnings():  # part 2 counts them, in fresh processes
        warnings.simplefilter("ignore", numba.NumbaExperimentalFeatureWarning)
        rows = law_costs(args.calls, args.repeat)
    base = dict((r[0], r[2]) for r in rows)["(a) compiled global"]
    t1 = Table(title=f"1. a PD law on a 12-vector called from a compiled loop ({where})")
    for col in ("variant", "how", "per call [ns]", "vs (a)", "over (a) [ns]"):
        t1.add_column(escape(col), justify="left" if col in ("variant", "how") else "right")
    for name, how, s in rows:
        t1.add_row(name, how, f"{1e9 * s:.1f}", f"{s / base:.2f}x", f"{1e9 * (s - base):+.1f}")
    console.print(t1)

    t2 = Table(title="2. on-disk cache (cache=True): two fresh interpreters, one new "
               "NUMBA_CACHE_DIR per variant")
    for col in ("variant", "1st: compile [s]", "1st: files", "2nd: first call [s]",
                "2nd: hits/misses", "2nd: files", "warnings"):
        t2.add_column(escape(col), justify="left" if col in ("variant", "2nd: hits/misses",
                                                     "warnings") else "right")
    cache_rows = caching()
    for row in cache_rows:
        r1, r2 = row["runs"]
        hm = ", ".join(
            f"{k} {h}/{'-' if m < 0 else m}" for k, (h, m) in r2["stats"].items()
        )
        warns = "; ".join(
            f"{i}: {', '.join(r['warnings'])}" for i, r in (("1st", r1), ("2nd", r2))
            if r["warnings"]
        ) or "none"
        t2.add_row(row["variant"], f"{r1['first_s']:.2f}", str(r1["files"]),
                   f"{r2['first_s']:.3f}", hm, str(r2["files"]), escape(warns))
    console.print(t2)
    console.print(escape(
        "compile [s]: the variant's first call in a process with an empty cache, with the "
        "definition of its explicit-signature kernels (compiled at import); numba's own "
        f"start-up ({min(r['runs'][0]['startup_s'] for r in cache_rows):.2f} s in each "
        "process) is kept out. hits/misses: cache_hits/cache_misses of the loop and of the "
        "law in the second process (a cfunc reports hits only); files: .nbi/.nbc files in "
        "the cache directory after each process; warnings: how many numba printed, per "
        "process (python -W always)."
    ))

    n_entry = max(1000, args.calls // 100)
    entries = entry_costs(n_entry, args.repeat)
    few_d, few_e = entries[0][2], entries[0][3]
    t3 = Table(title="3. entering a compiled function from Python, per call")
    for col in ("call", "arrays", "dispatcher [us]", "entry point [us]", "vs 3 arrays (disp.)",
                "vs 3 arrays (entry)"):
        t3.add_column(escape(col), justify="left" if col == "call" else "right")
    for name, k, d, e in entries:
        t3.add_row(name, str(k), f"{1e6 * d:.2f}", f"{1e6 * e:.2f}", f"{d / few_d:.1f}x",
                   f"{e / few_e:.1f}x")
    console.print(t3)

    t4 = Table(title="4. what a user's law meets")
    t4.add_column("case")
    t4.add_column("observed")
    for case, seen in behaviour():
        t4.add_row(escape(case), escape(seen))
    console.print(t4)


if __name__ == "__main__":
    main()
