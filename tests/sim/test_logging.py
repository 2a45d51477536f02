"""Logging: the adaptive matrices U at their own, coarser rate when the log is fast (the
memory of a 100 Hz run), the monitors computed chunk by chunk, and both through a save and
load."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim import engine
from auvtrack.sim.result import load_result

OVER = ["duration=2.0", "actuators.mode=static"]


def simulate(overrides: list[str], **changes: Any) -> Any:
    spec, _ = load_scenario("paper-case-study", [*OVER, *overrides])
    parts = build(spec)
    kw = {**parts["kwargs"], **changes}
    return engine.simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)


def test_a_fast_log_keeps_u_at_its_own_coarser_instants(tmp_path: Path) -> None:
    fast = simulate(["integrator.log_interval=0.01"])
    slow = simulate(["integrator.log_interval=0.1"])
    assert fast.time.size == 201 and slow.time.size == 21
    # U every 0.1 s (ADAPTIVE_LOG_INTERVAL), at the same instants as the 0.1 s log, the
    # same numbers (one integration grid)
    np.testing.assert_allclose(fast.time_of("U"), slow.time, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast["U"], slow["U"])
    assert slow.channels["U"].time is None  # at the result's own log rate
    # every other channel at the fast rate, equal where the instants coincide
    for name in ("eta_n", "V", "u_error", "f_thr"):
        np.testing.assert_array_equal(fast[name][::10], slow[name])
    back = load_result(fast.save(tmp_path / "r.nc"))
    np.testing.assert_array_equal(back.time_of("U"), fast.time_of("U"))
    np.testing.assert_array_equal(back["U"], fast["U"])
    assert back.channels["eta_n"].time is None


def test_adaptive_log_interval_can_be_set_and_is_checked() -> None:
    every = simulate(["integrator.log_interval=0.01", "integrator.adaptive_log_interval=0.01"])
    assert every.channels["U"].time is None and every["U"].shape[0] == every.time.size
    with pytest.raises(ConfigError, match="adaptive_log_interval"):
        simulate(["integrator.log_interval=0.02", "integrator.adaptive_log_interval=0.03"])


def test_monitors_chunk_by_chunk_equal_one_pass() -> None:
    """The monitors run on chunks of log points as the run goes (the full state is not
    kept): chunks of 0.1 s and one chunk give the same channels, bit for bit."""
    a = simulate([], progress=lambda t, t_end: None, progress_every=0.1)
    b = simulate([], progress_every=1e9)
    assert a.channels.keys() == b.channels.keys()
    for name in a.channels:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    np.testing.assert_array_equal(a.time, b.time)


def test_a_run_that_stops_early_keeps_only_its_logged_points() -> None:
    """The channels are written into arrays of the whole run's length as the chunks come;
    a run that stops early returns them cut to the points it logged, in arrays of their
    own (not views that would keep the whole buffer alive)."""
    over = ["integrator.log_interval=0.01", "actuators.mode=ideal", "integrator.kind=rk4"]
    bad = simulate([*over, "controller.gamma_scale=1e6"], progress_every=0.1)
    assert bad.status == "diverged"
    n = bad.time.size
    assert 1 < n < 201
    for name, ch in bad.channels.items():
        if ch.time is None:
            assert ch.data.shape[0] == n, name
            assert ch.data.base is None, name  # its own memory, not a view of the buffer
        else:
            assert ch.time[-1] <= bad.time[-1] + 1e-12, name
    # the instants are the run's grid: 0, 0.01, ... up to the last before the failure
    np.testing.assert_allclose(bad.time, 0.01 * np.arange(n), rtol=0, atol=1e-12)
