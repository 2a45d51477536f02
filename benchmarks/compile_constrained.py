"""First compile of the loop with and without the constrained allocation, from an empty
numba cache: the case study for 0.05 s (the default), then with ``actuators.allocation =
{ method = "constrained" }``, then that sampled at 100 Hz, in one process; prints the
seconds of each as JSON.

Run two trees side by side on one machine (each in its own empty cache), e.g.:

    git worktree add /tmp/before <commit>
    (cd /tmp/before && NUMBA_CACHE_DIR=$(mktemp -d) PYTHONPATH=src \\
        /work/main/.venv/bin/python /work/main/benchmarks/compile_constrained.py) &
    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python benchmarks/compile_constrained.py

(docs/constrained-allocation.md, "How it is compiled", has one such sitting.)
"""

from __future__ import annotations

import json
import os
import time


def main() -> None:
    if not os.environ.get("NUMBA_CACHE_DIR"):
        raise SystemExit("set NUMBA_CACHE_DIR to an empty directory (a cold compile)")
    t0 = time.perf_counter()
    from auvtrack.experiments.scenario import load_scenario, run_scenario

    out = {"import_s": round(time.perf_counter() - t0, 1)}
    constrained = 'actuators.allocation={ method = "constrained" }'
    for name, over in [
        ("default", ["duration=0.05"]),
        ("constrained", ["duration=0.05", constrained]),
        ("constrained_sampled", ["duration=0.05", constrained, "controller.rate_hz=100.0"]),
    ]:
        t = time.perf_counter()
        spec, _ = load_scenario("paper-case-study", over)
        result = run_scenario(spec)
        out[name + "_s"] = round(time.perf_counter() - t, 1)
        if not result.ok:
            raise SystemExit(f"{name}: {result.status}: {result.message}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
