"""The fast engine, exponential RK4 (issue 7): the chain's linear part it integrates
exactly, the phi-functions, its accuracy against DOP853 through a mass jump and through
voltage saturation, its observed order, jumps between grid points, and its scenario keys."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.linalg import expm

from auvtrack.actuators import motor
from auvtrack.actuators import observer as obs
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import build, load_scenario, run_scenario
from auvtrack.sim import engine
from auvtrack.sim import integrators as integ
from auvtrack.sim.integrators import ExponentialRK4

sys.path.insert(0, str(Path(__file__).parent))
from test_engine_verification import TIGHT, max_dev, pickup, run, self_orders

DEFAULT = ExponentialRK4(dt=integ.EXPONENTIAL_PRESETS["default"])


@pytest.fixture(scope="module")
def setup() -> Any:
    """The chains of the case study (8 RexROV 2 kN thrusters with the observer)."""
    spec, _ = load_scenario("paper-case-study", [])
    return build(spec)["kwargs"]["actuators"].chain


def test_chains_are_linear_plus_their_inputs_while_unsaturated(setup: Any) -> None:
    """z' = L z + B w with w = (n_ideal, f_ideal, Q): the identity the exponential step
    rests on, at random chain states (steady states under random thrust and inflow,
    perturbed by 0.01 % to 10 %) and random inputs, where the armature voltages are inside
    their limits (the full chain model, propeller load and limits included)."""
    chains = tuple(setup.arrays())
    lin, b = integ.chain_linear_part(chains)
    p = chains[0]
    n_thr = p.shape[0]
    rng = np.random.default_rng(7)
    out = np.zeros(n_thr * obs.N_CHAIN)
    y = np.zeros((obs.N_Y, n_thr))
    checked = 0
    for _ in range(60):
        f0, va = rng.uniform(-1500.0, 1500.0, n_thr), rng.uniform(-0.5, 0.5, n_thr)
        z0 = setup.initial_state(f0, va, va)
        spread = rng.choice([1e-6, 1e-4, 1e-2])
        z = z0 + spread * (1.0 + np.abs(z0)) * rng.standard_normal(z0.size)
        f = f0 * (1.0 + spread * rng.standard_normal(n_thr))
        obs.chain_rhs(z, f, va, va, chains, out, y)
        free = y[obs.Y_SAT] == 0.0  # the identity holds thruster by thruster
        zz = z.reshape(n_thr, obs.N_CHAIN)
        n = zz[:, obs.C_PLANT + motor.X_N]
        w = np.stack(
            [
                y[obs.Y_N_IDEAL],
                f,
                np.abs(n) * (p[:, motor.P_KQ1] * n - p[:, motor.P_KQ2] * va),
            ],
            axis=1,
        )
        expected = np.einsum("irc,ic->ir", lin, zz) + np.einsum("irk,ik->ir", b, w)
        got = out.reshape(n_thr, obs.N_CHAIN)
        # rounding of the products that cancel in each row
        terms = np.einsum("irc,ic->ir", np.abs(lin), np.abs(zz))
        terms += np.einsum("irk,ik->ir", np.abs(b), np.abs(w))
        err = np.abs(got - expected)[free]
        assert np.all(err <= 1e-12 * terms[free] + 1e-300), err.max()
        checked += int(free.sum())
    assert checked >= 200
    # the saturation clock is outside the linear part, the loops are fast and stable
    assert not lin[:, obs.C_SAT_TIME].any() and not b[:, obs.C_SAT_TIME].any()
    eig = np.linalg.eigvals(lin[0][: obs.C_SAT_TIME, : obs.C_SAT_TIME])
    assert eig.real.max() <= 1e-9 * np.abs(eig).max()  # the PID integrator: a pole at 0
    assert np.abs(eig).max() > 1000.0  # G3's 5000 rad/s pole: stiff for RK4 at 10 ms


def test_phi_functions_against_their_series_and_eigenvalues() -> None:
    """phi_k(A) from one augmented exponential equals V phi_k(Lambda) V^T with the scalar
    phi_k in closed form for a symmetric A with the chains' spread of eigenvalues (and one
    near 0), and 1/k! for A = 0."""
    rng = np.random.default_rng(3)
    lam = np.array([-5000.0, -1000.0, -30.0, -1.0, 0.5, -1e-7])
    v = np.linalg.qr(rng.standard_normal((6, 6)))[0]  # orthogonal: a well-conditioned basis
    a = v @ np.diag(lam) @ v.T * 0.01
    got = integ.phi_functions(a)

    def phi(k: int, z: np.ndarray) -> np.ndarray:
        # series near 0 (cancellation), closed form elsewhere
        series = sum(z**i / math.factorial(i + k) for i in range(25))
        closed = (np.exp(z) - sum(z**i / math.factorial(i) for i in range(k))) / z**k
        return np.where(np.abs(z) < 1.0, series, closed)

    z = lam * 0.01
    for k in range(4):
        expected = v @ np.diag(phi(k, z)) @ v.T
        np.testing.assert_allclose(got[k], expected, rtol=0.0, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_allclose(got[0], expm(a), rtol=0.0, atol=1e-12 * np.abs(got[0]).max())
    zero = integ.phi_functions(np.zeros((3, 3)))
    for k in range(4):
        np.testing.assert_allclose(zero[k], np.eye(3) / math.factorial(k), rtol=1e-15)


def test_fast_engine_matches_dop853_through_a_mass_jump() -> None:
    """3 s of the case study (full thrusters, observer) with a 60 kg pickup at 1.2345 s:
    exponential RK4 at its default step (10 ms) against DOP853 (rtol = atol = 1e-10).
    Measured: 3.8e-7 m, 4.1e-7 rad (3.6e-6 rad 30 ms after the jump before the steps
    recomputed for saturation were split into multirate steps of 5 ms), within issue 7's
    1e-4 m and 1e-5 rad."""
    over = ["duration=3.0", pickup(1.2345), "integrator.log_interval=0.01"]
    r = run(over, DEFAULT)
    ref = run(over, TIGHT)
    assert r.status == ref.status == "completed"
    pos, att = max_dev(r, ref)
    assert pos < 1e-6 and att < 1e-6
    assert r.solver["exponential_steps"] > 0.9 * r.solver["steps"]
    # the shaft rates, which the exponential step integrates: within 2.5 % of their range
    # in the 10 ms after the jump (measured 0.82 rad/s of 50, 1.7 %; 2.7 % with unsplit
    # multirate steps), within 5e-4 of it from 0.4 s after the start and after the jump
    # (measured < 0.01 rad/s)
    n, n_ref = r["n_thr"], ref["n_thr"]
    span = np.abs(n_ref).max()
    err = np.abs(n - n_ref).max(axis=1)
    assert err.max() < 0.025 * span
    settled = ((r.time > 0.4) & (r.time < 1.2345)) | (r.time > 1.2345 + 0.4)
    assert err[settled].max() < 5e-4 * span


def test_fast_engine_through_voltage_saturation() -> None:
    """2 s starting 1.5 m off the path: the allocation saturates and so do the armature
    voltages (0.3 ms per thruster in the reference). The steps that find a voltage near
    its limit are taken by two multirate steps of 5 ms each; against DOP853 (1e-10) the
    pose stays within issue 7's targets (measured 3.3e-6 m, 1.0e-6 rad; 3.2e-5 m, 5.4e-6
    rad with one multirate step of 10 ms)."""
    over = [
        "duration=2.0",
        "integrator.log_interval=0.01",
        "initial.offset_eta=[1.5, 0, 0, 0, 0, 0]",
    ]
    r = run(over, DEFAULT)
    ref = run(over, TIGHT)
    assert ref["saturation_time"][-1].max() > 0.0  # the reference saturates
    n_sat = r.solver["multirate_steps_saturation"]
    assert n_sat > 0
    # each recomputed 10 ms step is two multirate steps of 5 ms (no breakpoint inside 2 s)
    assert r.solver["fallback_split"] == 2
    assert r.solver["multirate_substeps"] == 2 * n_sat
    assert r.solver["nfev"] == 4 * r.solver["exponential_steps"] + 7 * 2 * n_sat
    pos, att = max_dev(r, ref)
    assert pos < 1e-4 and att < 1e-5


def test_exponential_rk4_observed_order() -> None:
    """Full thrusters, the first second (zero-thrust crossings near 0.25 s), dt = 0.02 to
    0.00125 s, every step one step of dt (a step recomputed for saturation by one
    multirate step of dt: ``fallback_step = dt``). Krogstad's scheme has stiff order 3 in
    general (Hochbruck and Ostermann 2010) and 4 on smooth problems; the zero crossings of
    n_ideal = sign(f) sqrt(|f|/K1) cost order at large steps (measured 2.4, 2.9, 3.8 as
    the step halves). With the engine's recomputed steps split at dt / 2 the orders come
    out 1.4, 2.6, 3.3: which steps are recomputed changes with dt (more at 20 ms, which is
    near the step's stability limit: docs/numerics.md), so that family does not converge
    smoothly, though each member is more accurate
    (test_fast_engine_through_voltage_saturation)."""
    steps = (0.02, 0.01, 0.005, 0.0025, 0.00125)
    results = [run(["duration=1.0"], ExponentialRK4(dt=dt, fallback_step=dt)) for dt in steps]
    assert all(r.ok for r in results)
    orders = self_orders(results)
    assert np.all((orders > 2.2) & (orders < 4.5)), orders
    assert orders[-1] > 3.3, orders


def test_fast_preset_is_inside_the_step_stability_limit() -> None:
    """docs/numerics.md, "The step's stability limit": the first 252 s of the case study
    (the 240-252 s leg is where 20 ms is past the limit). Against the accurate preset
    (2.5 ms): the fast preset (12.5 ms) is inside issue 7's targets and recomputes few
    steps; 20 ms recomputes about 10x as many (each one a parasitic mode reset by the
    voltage margin) and its shaft rates carry a sawtooth error of about 1 rad/s on that
    leg. Measured: fast 5.8e-7 m, 9.0e-7 rad, shaft rates 0.012 rad/s on the leg, 184
    multirate steps; 20 ms 3.4e-6 m, 1.4e-5 rad, 1.2 rad/s, 2,085."""
    over = ["duration=252.0"]
    ref = run(over, ExponentialRK4(dt=integ.EXPONENTIAL_PRESETS["accurate"]))
    fast = run(over, ExponentialRK4(dt=integ.EXPONENTIAL_PRESETS["fast"]))
    past = run(over, ExponentialRK4(dt=0.02))
    assert ref.ok and fast.ok and past.ok
    pos, att = max_dev(fast, ref)
    assert pos < 1e-4 and att < 1e-5
    assert past.solver["multirate_substeps"] > 5 * fast.solver["multirate_substeps"]
    leg = ref.time >= 240.0

    def shaft_dev(r: Any) -> float:
        return float(np.abs(r["n_thr"][leg] - ref["n_thr"][leg]).max())

    assert shaft_dev(past) > 0.5 > 10 * shaft_dev(fast)


def test_jump_between_grid_points_is_hit_exactly_by_the_fast_engine() -> None:
    """A 60 kg pickup at 1.2345 s, between the 10 ms grid points 1.23 and 1.24: the engine
    splits that step at the jump (one step more, both parts by multirate steps). Against a
    run whose 0.5 ms grid holds the jump it deviates by its ordinary step error (measured
    4.2e-7 m), the same run with the jump at the next grid point 5.5 ms late by 3.7e-5 m."""
    over = ["duration=2.0", "integrator.log_interval=0.01"]
    split = run([*over, pickup(1.2345)], DEFAULT)
    on_grid = run([*over, pickup(1.2345)], ExponentialRK4(dt=0.0005))
    late = run([*over, pickup(1.24)], DEFAULT)
    without = run(over, DEFAULT)
    assert split.solver["steps"] == without.solver["steps"] + 1
    assert split.solver["multirate_steps_shortened"] == 2
    assert without.solver["multirate_steps_shortened"] == 0
    dev = max_dev(split, on_grid)[0]
    assert dev < 1e-6
    assert max_dev(late, on_grid)[0] > 10.0 * dev


def test_fast_engine_chunks_give_the_same_run_bit_for_bit() -> None:
    """The progress bar takes a run in chunks; each chunk restarts the step's reuse of
    the last evaluation, which must not change a bit."""
    spec, _ = load_scenario("paper-case-study", ["duration=3.0", pickup(1.2345)])
    parts = build(spec)

    def go(every: float) -> Any:
        kw = dict(parts["kwargs"], progress=lambda t, t_end: None, progress_every=every)
        return engine.simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)

    a, b = go(0.5), go(100.0)
    np.testing.assert_array_equal(a["eta_n"], b["eta_n"])
    np.testing.assert_array_equal(a["n_thr"], b["n_thr"])


def test_fast_engine_without_chains_is_classical_rk4() -> None:
    over = ["duration=1.0", "actuators.mode=static"]
    a = run(over, DEFAULT)
    b = run(over, integ.RK4(dt=DEFAULT.dt))
    assert a.solver["name"] == "rk4"
    np.testing.assert_array_equal(a["eta_n"], b["eta_n"])


def test_non_finite_values_stop_the_fast_engine_with_a_status() -> None:
    """With full thrusters every input saturates (allocation, n_max, armature voltage), so
    no gain makes the model itself blow up (Gamma x 1e12 completes); a step far beyond the
    stability of the explicit vehicle part does: 5 s, where the quadratic drag's RK4
    stability ends, with the steps recomputed for saturation as one multirate step of 5 s
    (multirate steps of 5 ms, the default, rescue the run). The run stops at the first
    non-finite state, names it and keeps only finite log points."""
    spec, _ = load_scenario(
        "paper-case-study",
        [
            "integrator.dt=5.0",
            "integrator.fallback_step=5.0",
            "integrator.log_interval=5.0",
            "duration=100.0",
        ],
    )
    r = run_scenario(spec)
    assert r.status == "diverged" and not r.ok
    assert r.message.startswith("non-finite state '")
    t_bad = float(r.message.rsplit("t = ", 1)[1].split(" s")[0])
    assert 0.0 < t_bad < 100.0
    assert r.time[-1] <= t_bad
    assert np.all(np.isfinite(r["eta_n"])) and np.all(np.isfinite(r["n_thr"]))


# ---------------------------------------------------------------------- scenario keys


def test_presets_and_the_default_engine() -> None:
    spec, _ = load_scenario("paper-case-study", [])
    assert spec.integrator.kind == "exponential_rk4" and spec.integrator.preset is None
    assert build(spec)["kwargs"]["integrator"] == DEFAULT
    for name, dt in integ.EXPONENTIAL_PRESETS.items():
        spec, _ = load_scenario("paper-case-study", [f'integrator.preset="{name}"'])
        assert build(spec)["kwargs"]["integrator"].dt == dt
        assert build(spec)["kwargs"]["scenario"]["integrator"]["dt"] == dt  # recorded


def full_scenario(tmp_path: Path, integrator: str) -> Path:
    path = tmp_path / "full.toml"
    path.write_text(f'name = "full"\n[actuators]\nmode = "full"\n[integrator]\n{integrator}\n')
    return path


def test_default_engine_of_a_scenario_without_integrator_keys(tmp_path: Path) -> None:
    spec, _ = load_scenario(str(full_scenario(tmp_path, "")), [])
    assert build(spec)["kwargs"]["integrator"] == DEFAULT


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        (['integrator.preset="quick"'], "integrator.preset"),
        (['integrator.preset="fast"', "integrator.dt=0.005"], "give dt or preset, not both"),
        (['integrator.preset="fast"', 'integrator.kind="rk4"'], "preset is a step of kind"),
        (["integrator.saturation_margin=1.5"], "integrator.saturation_margin"),
        (["integrator.fallback_step=0"], "integrator.fallback_step"),
        (['integrator.fallback_step="nan"'], "integrator.fallback_step"),
    ],
)
def test_bad_integrator_keys_name_the_key(overrides: list[str], words: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario("paper-case-study", overrides)
    assert words in str(err.value)


@pytest.mark.parametrize("step", [0.0, -0.005, math.inf, math.nan])
def test_a_bad_fallback_step_is_refused_by_the_engine(step: float) -> None:
    """The same check for an ExponentialRK4 made in Python, not through a scenario."""
    spec, _ = load_scenario("paper-case-study", ["duration=0.1"])
    parts = build(spec)
    kw = dict(parts["kwargs"], integrator=ExponentialRK4(dt=0.01, fallback_step=step))
    with pytest.raises(ConfigError) as err:
        engine.simulate(parts["vehicle"], parts["mission"], parts["controller"], **kw)
    assert err.value.key == "fallback_step" and "finite number > 0" in str(err.value)


def test_plain_rk4_with_full_thrusters_at_a_large_step_is_refused(tmp_path: Path) -> None:
    """RK4 is unstable on the chains above 2.5e-4 s (docs/numerics.md): refused before
    any run, naming the key and the engines that can take it."""
    spec, _ = load_scenario(str(full_scenario(tmp_path, 'kind = "rk4"\ndt = 0.005')), [])
    with pytest.raises(ConfigError) as err:
        build(spec)
    assert "integrator.kind" in str(err.value) and "exponential_rk4" in str(err.value)
    spec, _ = load_scenario(str(full_scenario(tmp_path, 'kind = "rk4"\ndt = 2.5e-4')), [])
    assert build(spec)["kwargs"]["integrator"] == integ.RK4(dt=2.5e-4)
