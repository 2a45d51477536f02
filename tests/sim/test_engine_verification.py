"""Verification of the engines on the closed loop (issue 7): the reference backend (Radau
with the structural Jacobian sparsity pattern) against DOP853, the pattern against
dependencies found independently along a saturating run, observed convergence orders by
step halving, exact handling of a jump between grid points, and runs stopped by
non-finite values."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from auvtrack.cli.main import app
from auvtrack.experiments.scenario import build, load_scenario, run_scenario
from auvtrack.sim import engine
from auvtrack.sim import integrators as integ
from auvtrack.sim.integrators import RK4, MultirateRK4, ScipyReference
from auvtrack.sim.loop import B_SAT, SIG_F, system_rhs
from auvtrack.sim.result import SimulationResult, load_result

TIGHT = ScipyReference(method="DOP853", rtol=1e-10, atol=1e-10)


def pickup(time: float) -> str:
    return (
        f'variations=[{{kind="sample_pickup", time={time}, mass=60.0, position=[1.0, 0.0, 0.5]}}]'
    )


def run(overrides: list[str], integrator: Any) -> SimulationResult:
    """The paper case study (full thrusters, observer) with overrides and an integrator."""
    spec, _ = load_scenario("paper-case-study", overrides)
    parts = build(spec)
    kw = dict(parts["kwargs"])
    kw["integrator"] = integrator
    return simulate_parts(parts, kw)


def simulate_parts(parts: dict[str, Any], kw: dict[str, Any]) -> SimulationResult:
    return engine.simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)


def max_dev(a: SimulationResult, b: SimulationResult) -> tuple[float, float]:
    d = np.abs(a["eta_n"] - b["eta_n"])
    return float(d[:, :3].max()), float(d[:, 3:].max())


# ------------------------------------------------------------------- reference backend


def test_radau_with_sparsity_pattern_matches_dop853_through_a_mass_jump() -> None:
    """1 s of the case study with full thrusters and a 60 kg pickup at 0.5 s: Radau with the
    structural Jacobian (rtol = atol = 1e-8) against DOP853 (rtol = atol = 1e-10). Measured:
    2.4e-12 m, 1.5e-12 rad, shaft rates 3.3e-7 rad/s (1e-8 of their range)."""
    over = ["duration=1.0", pickup(0.5), "integrator.log_interval=0.01"]
    radau = ScipyReference(method="Radau", rtol=1e-8, atol=1e-8)
    assert "sparsity pattern" in radau.describe()
    r = run(over, radau)
    ref = run(over, TIGHT)
    assert r.status == ref.status == "completed"
    assert r.solver["njev"] > 0  # the implicit method did use its Jacobian
    pos, ang = max_dev(r, ref)
    assert pos < 1e-9 and ang < 1e-9
    n, n_ref = r["n_thr"], ref["n_thr"]
    assert np.abs(n - n_ref).max() < 100 * radau.rtol * np.abs(n_ref).max()


@pytest.fixture(scope="module")
def saturating_run() -> dict[str, Any]:
    """5 s starting 1.5 m off the path (the allocation saturates), multirate RK4; the
    engine's context and logged full states taken from the kernel call."""
    spec, _ = load_scenario(
        "paper-case-study",
        ["duration=5.0", "integrator.log_interval=0.1", "initial.offset_eta=[1.5, 0, 0, 0, 0, 0]"],
    )
    parts = build(spec)
    seen: dict[str, Any] = {}

    def spy(*args: Any) -> Any:
        if "ctx" not in seen:
            seen["ctx"], seen["x_log"] = args[9], args[11]
        return integ.rk4_run(*args)

    mp = pytest.MonkeyPatch()
    mp.setattr(engine, "rk4_run", spy)
    try:
        result = simulate_parts(parts, dict(parts["kwargs"]))
    finally:
        mp.undo()
    assert result.ok
    assert result["alloc_scale"].min() < 0.5  # the allocation saturated
    return {"ctx": seen["ctx"], "x": seen["x_log"][: result.time.size].copy(), "result": result}


def central_jacobian(t: float, x: np.ndarray, ctx: Any) -> np.ndarray:
    """d(x')/dx by central differences, one column at a time: plain numpy around the
    compiled right-hand side (independent of the pattern and of the grouped kernel)."""
    n = x.shape[0]
    fp, fm = np.zeros(n), np.zeros(n)
    jac = np.zeros((n, n))
    for j in range(n):
        h = 1e-6 * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        assert system_rhs(t, t, xp, ctx, fp)
        assert system_rhs(t, t, xm, ctx, fm)
        jac[:, j] = (fp - fm) / (xp[j] - xm[j])
    return jac


def test_sparsity_pattern_holds_every_dependency_along_a_saturating_run(
    saturating_run: dict[str, Any],
) -> None:
    """The pattern (probes around x0) holds every entry of the Jacobian at states of a run
    where the allocation saturates, and at those states with the PID integrals of the
    motor loops pushed until the armature voltages saturate: what lies outside it is at
    the level of rounding (scaled by the state, relative to its row; measured <= 1e-12,
    from cancellations such as R^T K_p R = K_p)."""
    ctx, xs, r = saturating_run["ctx"], saturating_run["x"], saturating_run["result"]
    pattern = integ.jacobian_sparsity(xs[0], 0.0, 5.0, ctx).toarray() != 0
    n = xs.shape[0]
    n_thr = r["n_thr"].shape[1]
    c0 = ctx.flags[integ.F_CHAIN]
    assert pattern.shape == (xs.shape[1], xs.shape[1])
    # the structure the model has: the chains read the controller (allocation), the
    # vehicle reads the chains (thrust), each chain reads only itself among the chains
    assert pattern[c0:, 12:c0].any() and pattern[6:12, c0:].any()
    blocks = pattern[c0:, c0:].reshape(n_thr, 14, n_thr, 14).any(axis=(1, 3))
    np.testing.assert_array_equal(blocks, np.eye(n_thr, dtype=bool))
    sig = ctx.signals
    saturated = unsaturated = 0
    for k in np.linspace(0, n - 1, 4).astype(int):
        for boost in (0.0, 50.0):
            x = xs[k].copy()
            x[c0 + 2 :: 14] += boost * (1.0 + np.abs(x[c0 + 2 :: 14]))  # x_I of each loop
            t = float(r.time[k])
            assert system_rhs(t, t, x, ctx, np.zeros(x.shape[0]))
            sat = sig[SIG_F + B_SAT * n_thr : SIG_F + (B_SAT + 1) * n_thr]
            saturated += int(sat.sum())
            unsaturated += int((sat == 0).sum())
            scaled = np.abs(central_jacobian(t, x, ctx)) * np.maximum(1.0, np.abs(x))
            outside = np.where(pattern, 0.0, scaled) / (scaled.max(axis=1, keepdims=True) + 1e-300)
            assert outside.max() < 1e-10, np.argwhere(outside >= 1e-10)[:10]
    assert saturated > 0 and unsaturated > 0  # both sides of the voltage saturation


def test_grouped_jacobian_equals_one_column_at_a_time(saturating_run: dict[str, Any]) -> None:
    """The compiled Jacobian perturbs a whole group of structurally orthogonal columns per
    evaluation; it equals forward differences taken one column at a time with the same
    steps (plain numpy), to rounding."""
    ctx, xs, r = saturating_run["ctx"], saturating_run["x"], saturating_run["result"]
    pattern = integ.jacobian_sparsity(xs[0], 0.0, 5.0, ctx)
    assert integ.jacobian_sparsity(xs[0], 0.0, 5.0, ctx) is pattern  # cached per context
    k = xs.shape[0] // 2
    t, x = float(r.time[k]), xs[k]
    jac = integ.sparse_jacobian(t, t, x, ctx, pattern).toarray()
    n = x.shape[0]
    f0, f1 = np.zeros(n), np.zeros(n)
    assert system_rhs(t, t, x, ctx, f0)
    ref = np.zeros((n, n))
    for j in range(n):
        xp = x.copy()
        xp[j] += np.sqrt(np.finfo(float).eps) * max(1.0, abs(x[j]))
        assert system_rhs(t, t, xp, ctx, f1)
        ref[:, j] = (f1 - f0) / (xp[j] - x[j])
    scaled = np.maximum(1.0, np.abs(x))
    err = np.abs(jac - ref) * scaled
    assert (err / ((np.abs(ref) * scaled).max(axis=1, keepdims=True) + 1e-300)).max() < 1e-9
    groups = integ.column_groups(pattern)
    assert groups.max() + 1 < n  # fewer evaluations than columns
    # structurally orthogonal: no two columns of a group share a row
    p = pattern.toarray() != 0
    for g in range(groups.max() + 1):
        assert p[:, groups == g].sum(axis=1).max() <= 1


# ------------------------------------------------------------------ convergence orders


def test_rk4_order_on_the_closed_loop_with_static_thrusters_is_four() -> None:
    """Speed-gradient law, allocation and the static characteristic (Theorem 1's setting),
    10 s, RK4 against DOP853 at 1e-12: the right-hand side is smooth along this run and RK4
    shows order 4 (measured 4.19 and 4.09)."""
    over = ["duration=10.0", "actuators.mode=static", "integrator.kind=rk4"]
    ref = run(over, ScipyReference(method="DOP853", rtol=1e-12, atol=1e-12))
    errs = np.array([max(max_dev(run(over, RK4(dt=dt)), ref)) for dt in (0.02, 0.01, 0.005)])
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all((orders > 3.8) & (orders < 4.3)), orders


def self_orders(results: list[SimulationResult]) -> np.ndarray:
    """Observed orders from successive differences of runs at halved steps (Richardson):
    p = log2(|y_h - y_h/2| / |y_h/2 - y_h/4|), on the pose."""
    d = np.array([np.abs(a["eta_n"] - b["eta_n"]).max() for a, b in itertools.pairwise(results)])
    return np.log2(d[:-1] / d[1:])


def test_rk4_order_with_full_thrusters_is_one_and_a_half() -> None:
    """Full thrusters, 1 s from the start, RK4 at 2.5e-4, 1.25e-4, 6.25e-5 s. The ideal shaft
    rate that drives each chain is the inverse of the thrust characteristic,
    n_ideal = sign(f) sqrt(|f| / K1) (eq. (39)), not Lipschitz at f = 0: the run starts at
    f = 0 (U(0) = 0, on the path) and thrusters 5-8 cross zero thrust near 0.25 s. Each such
    step leaves a local error O(h^1.5), so the observed global order is 1.5 (measured 1.46;
    the error jumps at those instants), a property of the model that bounds every
    integrator stepping over the crossings."""
    over = ["duration=1.0", "integrator.kind=rk4", "integrator.dt=2.5e-4"]
    results = [run(over, RK4(dt=dt)) for dt in (2.5e-4, 1.25e-4, 6.25e-5)]
    assert all(r.ok for r in results)
    orders = self_orders(results)
    assert np.all((orders > 1.3) & (orders < 1.7)), orders


def test_multirate_rk4_order_is_about_three() -> None:
    """Full thrusters, 1 s, multirate RK4 at dt = 0.01 .. 0.00125 s with 40 chain sub-steps
    (the sub-step halves with dt). The chain inputs are the quadratic through the stage
    values (error O(dt^3)), so the coupling makes the scheme order 3 in dt (measured 3.8 and
    2.9); the order-1.5 error of the chains' sub-steps at the zero-thrust crossings is
    smaller over this range (it is 1.7e-11 m at a sub-step of 6.25e-5 s)."""
    over = ["duration=1.0"]
    results = [run(over, MultirateRK4(dt=dt, substeps=40)) for dt in (0.01, 0.005, 0.0025, 0.00125)]
    assert all(r.ok for r in results)
    orders = self_orders(results)
    assert np.all((orders > 2.5) & (orders < 4.2)), orders


# ------------------------------------------------------------------------------- jumps


def test_jump_between_grid_points_is_hit_exactly_by_the_multirate_engine() -> None:
    """A 60 kg pickup at 1.2345 s, between the 5 ms grid points 1.230 and 1.235: the engine
    splits that step at the jump (one step more than without it). Against a run whose grid
    (0.5 ms) contains the jump, it deviates by its ordinary step error (measured 6.8e-8 m),
    while the same run with the jump moved to the next grid point, 0.5 ms late, deviates by
    3.3e-6 m."""
    over = ["duration=2.0", "integrator.log_interval=0.005"]
    engine_step = MultirateRK4(dt=0.005, substeps=20)
    split = run([*over, pickup(1.2345)], engine_step)
    on_grid = run([*over, pickup(1.2345)], MultirateRK4(dt=0.0005, substeps=4))
    late = run([*over, pickup(1.235)], engine_step)
    without = run(over, engine_step)
    assert split.solver["steps"] == without.solver["steps"] + 1
    assert split.solver["breakpoints"] == without.solver["breakpoints"] + 1
    dev = max(max_dev(split, on_grid))
    assert dev < 1e-6
    assert max(max_dev(late, on_grid)) > 10.0 * dev


# --------------------------------------------------------------------------- non-finite

UNSTABLE = {
    # Gamma 1e6 x the paper's, ideal actuators: the adaptive loop is far faster than the
    # 5 ms RK4 step can follow
    "rk4, Gamma x 1e6": [
        "actuators.mode=ideal",
        "integrator.kind=rk4",
        "controller.gamma_scale=1e6",
    ],
    # chain sub-step 1.25 ms, beyond RK4's stability limit for the motor loops' poles
    "multirate, 4 sub-steps": [
        "integrator.kind=multirate_rk4",
        "integrator.dt=0.005",
        "integrator.substeps=4",
    ],
}


@pytest.mark.parametrize("overrides", list(UNSTABLE.values()), ids=list(UNSTABLE))
def test_non_finite_values_stop_the_run_with_a_status(overrides: list[str]) -> None:
    spec, _ = load_scenario("paper-case-study", [*overrides, "duration=5.0"])
    r = run_scenario(spec)
    assert r.status == "diverged" and not r.ok
    assert r.message.startswith("non-finite state '")
    t_bad = float(r.message.rsplit("t = ", 1)[1].split(" s")[0])
    assert 0.0 < t_bad < 5.0
    assert r.time[-1] <= t_bad  # nothing logged after the failure, no finished series
    assert np.all(np.isfinite(r["eta_n"])) and np.all(np.isfinite(r["nu_b"]))


def test_diverging_scenario_run_exits_1_without_a_finished_result(tmp_path: Path) -> None:
    out = tmp_path / "run"
    sets = [*UNSTABLE["rk4, Gamma x 1e6"], "duration=2.0"]
    args = ["run", "--no-report", "-o", str(out)] + [a for s in sets for a in ("--set", s)]
    result = CliRunner().invoke(app, args, env={"COLUMNS": "250", "NO_COLOR": "1"})
    assert result.exit_code == 1, result.output
    assert "diverged" in result.output
    assert not (out / "result.nc").exists()
    saved = load_result(out / "result-diverged.nc")
    assert saved.status == "diverged"
    assert json.loads((out / "manifest.json").read_text())["status"] == "diverged"
