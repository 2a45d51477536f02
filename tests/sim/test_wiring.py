"""The right-hand side keeps the functions of time (p(t), cable wrench, current, reference)
from its previous call when that was at the same (t, side): a call must give what a call
that evaluates them afresh gives, on both sides of a jump and after calls elsewhere."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim import engine
from auvtrack.sim.loop import system_rhs


@pytest.fixture(scope="module")
def captured() -> tuple[np.ndarray, Any]:
    """(x, ctx) of the case study 1 s into the mission (full thrusters), with a 60 kg
    pickup at 2 s: the ctx the engine's kernel was called with."""
    pickup = 'variations=[{kind="sample_pickup", time=2.0, mass=60.0, position=[1.0, 0.0, 0.5]}]'
    spec, _ = load_scenario("paper-case-study", ["duration=1.0", pickup])
    parts = build(spec)
    seen: list[tuple[Any, ...]] = []
    kernel = engine.rk4_run

    def spy(*args: Any) -> Any:
        out = kernel(*args)
        seen.append((args, out))
        return out

    engine.rk4_run = spy
    try:
        res = engine.simulate(parts["vehicle"], parts["mission"], parts["controller"],
                              **parts["kwargs"])
    finally:
        engine.rk4_run = kernel
    assert res.ok
    args, out = seen[-1]
    n_logged = out[1]  # x_buf (args[11]) holds the call's logged states in its first rows
    return np.ascontiguousarray(args[11][n_logged - 1]), args[9]


def fresh(t: float, side: float, x: np.ndarray, ctx: Any) -> np.ndarray:
    """x' with the kept functions of time forgotten first."""
    ctx.ctrl.t_key[:] = np.nan
    out = np.zeros_like(x)
    assert system_rhs(t, side, x, ctx, out)
    return out


def kept(t: float, side: float, x: np.ndarray, ctx: Any) -> np.ndarray:
    out = np.zeros_like(x)
    assert system_rhs(t, side, x, ctx, out)
    return out


def test_a_second_call_at_the_same_instant_equals_a_fresh_one(captured: Any) -> None:
    x, ctx = captured
    rng = np.random.default_rng(7)
    y = x + 1e-3 * rng.standard_normal(x.shape) * np.maximum(1.0, np.abs(x))
    a = fresh(1.5, 1.5, x, ctx)
    # the same instant, another state: only the state's part changes
    np.testing.assert_array_equal(kept(1.5, 1.5, y, ctx), fresh(1.5, 1.5, y, ctx))
    np.testing.assert_array_equal(kept(1.5, 1.5, x, ctx), a)
    # another instant in between, then back
    kept(1.7, 1.7, y, ctx)
    np.testing.assert_array_equal(kept(1.5, 1.5, x, ctx), a)


def test_the_two_sides_of_a_jump_are_not_confused(captured: Any) -> None:
    """At the pickup instant t = 2 s the step before sees side < 2 (without the sample),
    the step after side > 2 (with it): same t, different parameters."""
    x, ctx = captured
    before = fresh(2.0, 1.995, x, ctx)
    after = fresh(2.0, 2.005, x, ctx)
    assert not np.array_equal(before[6:12], after[6:12])  # the 60 kg changes v'
    np.testing.assert_array_equal(kept(2.0, 1.995, x, ctx), before)
    np.testing.assert_array_equal(kept(2.0, 2.005, x, ctx), after)
    np.testing.assert_array_equal(kept(2.0, 1.995, x, ctx), before)
