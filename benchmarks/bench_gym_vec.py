"""Throughput of the vector environment (issue 21, item 2): env-steps per second of
``gymnasium.make_vec("auvtrack/TrackPath-v0", num_envs=N, vectorization_mode="sync")``
(gymnasium's SyncVectorEnv: the batched engine does not exist yet) against a plain loop of
N single environments stepped one after the other, at N = 1, 8, 64, 256.

Run:  .venv/bin/python benchmarks/bench_gym_vec.py [--duration S] [--sizes 1 8 64 256]

Static thrusters, wrench actions, 10 Hz control, the first ``--duration`` seconds of the
case study's mission; every environment steps under the shipped reference policy
(auvtrack.gym.PDPolicy, applied row by row: its time is not counted). One episode per
environment after a warm-up episode; the time of the steps only (making the environments
is reported apart). Wall-clock times on these VMs wander by up to 2x within minutes:
compare the rows of one run.
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Any

import gymnasium
import numpy as np
from rich.console import Console
from rich.table import Table

from auvtrack.gym import ENV_ID, PDPolicy, TrackPathEnv

OVERRIDES = ["actuators.mode='static'"]


def vec_episode(envs: Any, policy: PDPolicy, steps: int) -> float:
    """Seconds in ``envs.step`` over ``steps`` steps (one episode of every environment)."""
    obs, _ = envs.reset(seed=0)
    total = 0.0
    for _ in range(steps):
        a = np.stack([policy(o) for o in obs])
        w0 = time.perf_counter()
        obs, *_ = envs.step(a)
        total += time.perf_counter() - w0
    return total


def loop_episode(envs: list[TrackPathEnv], policy: PDPolicy, steps: int) -> float:
    """The same with a Python loop over single environments."""
    obs = [e.reset(seed=i)[0] for i, e in enumerate(envs)]
    total = 0.0
    for _ in range(steps):
        acts = [policy(o) for o in obs]
        w0 = time.perf_counter()
        for i, e in enumerate(envs):
            obs[i], *_ = e.step(acts[i])
        total += time.perf_counter() - w0
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 8, 64, 256])
    args = ap.parse_args()
    overrides = [*OVERRIDES, f"duration={args.duration:g}"]
    steps = round(args.duration * 10.0)  # 10 Hz: the episode's steps
    policy = PDPolicy()
    table = Table(
        title=f"auvtrack/TrackPath-v0 vector env, static thrusters, {args.duration:g} s "
        f"episodes at 10 Hz ({platform.processor() or platform.machine()}, "
        f"{time.strftime('%Y-%m-%d')})"
    )
    for col in (
        "N",
        "make_vec env-steps/s",
        "loop of N envs env-steps/s",
        "make_vec / loop",
        "make N envs [s]",
    ):
        table.add_column(col, justify="right")
    for n in args.sizes:
        w0 = time.perf_counter()
        envs = gymnasium.make_vec(
            ENV_ID, num_envs=n, vectorization_mode="sync", overrides=overrides
        )
        made_s = time.perf_counter() - w0
        singles = [TrackPathEnv(overrides=overrides) for _ in range(n)]
        vec_episode(envs, policy, steps)  # warm-up (compile, caches)
        loop_episode(singles, policy, steps)
        t_vec = vec_episode(envs, policy, steps)
        t_loop = loop_episode(singles, policy, steps)
        rate_vec, rate_loop = n * steps / t_vec, n * steps / t_loop
        table.add_row(
            str(n),
            f"{rate_vec:,.0f}",
            f"{rate_loop:,.0f}",
            f"{rate_vec / rate_loop:.2f}",
            f"{made_s:.1f}",
        )
        envs.close()
        del singles
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
