"""The inverse-dynamics observer (paper eqs. (40)-(57)): realisation, gains, equilibrium, and
the property it exists for, n_t = G3(s) n_ideal, against tight solve_ivp runs of the chain."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

from auvtrack.actuators import motor
from auvtrack.actuators import observer as ob


@pytest.fixture(scope="module")
def rexrov() -> motor.ThrusterModelSpec:
    return motor.load_thruster_model("rexrov-2kn")


@pytest.fixture(scope="module")
def no_inductance(rexrov: motor.ThrusterModelSpec) -> motor.ThrusterModelSpec:
    """The same thruster with L = 0 (relative degree 1: the paper's observer as printed)."""
    m = rexrov.motor.model_copy(update={"inductance": 0.0})
    return rexrov.model_copy(update={"motor": m})


@pytest.mark.parametrize("which", ["rexrov", "no_inductance"])
def test_realisation_reproduces_g2_gpid(which: str, request: pytest.FixtureRequest) -> None:
    spec = request.getfixturevalue(which)
    num, den = motor.open_loop_tf(spec)
    a, b, c = ob.observer_form(num, den)
    w = np.logspace(0, 5, 60)
    _, h_ref = signal.freqresp((num, den), w)
    h = np.array([c @ np.linalg.solve(1j * wk * np.eye(a.shape[0]) - a, b) for wk in w])
    np.testing.assert_allclose(h, h_ref, rtol=1e-9)
    # observer form: c = e1, A = [-a | I; 0]
    assert c[0] == 1.0 and not np.any(c[1:])
    np.testing.assert_array_equal(a[:-1, 1:], np.eye(a.shape[0] - 1))


def test_paper_gains_hold_exactly_for_relative_degree_one(
    no_inductance: motor.ThrusterModelSpec,
) -> None:
    d = ob.design(no_inductance, ob.ObserverSpec(k_n=5e-3))
    assert d.rel_degree == 1
    a, b, c = d.A, d.b, d.c
    k_n, k_dn = d.k[0], d.k[1]
    assert k_n == 5e-3
    # (51): 1 - k_n' c^T b = 0 (the paper writes k_n; see docs/observer.md)
    assert 1.0 - k_dn * (c @ b) == pytest.approx(0.0, abs=1e-15)
    assert k_dn == 1.0 / b[0]  # (52): 1 / b_{m-1}
    np.testing.assert_array_equal(d.k_x, -(k_n * c + k_dn * (a.T @ c)))
    # (53): k_x = -[-a_{m-1} / b_{m-1} + k_n, 1 / b_{m-1}, 0, ...]
    expected = np.zeros_like(d.k_x)
    expected[0] = a[0, 0] / b[0] + k_n
    expected[1] = 1.0 / b[0]
    np.testing.assert_allclose(d.k_x, -expected, rtol=1e-14)
    np.testing.assert_array_equal(d.k_n2, -k_n * b)  # (55)
    # (56): the error matrix is (I - k_n' b c^T) A; its eigenvalues are the zeros of H and 0
    em = d.error_matrix()
    np.testing.assert_allclose(em, (np.eye(a.shape[0]) - k_dn * np.outer(b, c)) @ a, atol=1e-6)
    eig = np.sort_complex(np.linalg.eigvals(em))
    want = np.sort_complex(np.append(d.zeros, 0.0))
    np.testing.assert_allclose(eig, want, atol=1e-6 * np.abs(want).max())


def test_relative_degree_two_generalisation(rexrov: motor.ThrusterModelSpec) -> None:
    spec = ob.ObserverSpec(mismatch_rate=800.0)
    d = ob.design(rexrov, spec)
    assert d.rel_degree == 2
    a, b, c = d.A, d.b, d.c
    assert c @ b == 0.0  # why the paper's k_n' = 1 / b_{m-1} does not exist with L > 0
    assert 1.0 - d.k[2] * (c @ a @ b) == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_array_equal(d.k_n2, -spec.k_n * b)
    eig = np.sort_complex(np.linalg.eigvals(d.error_matrix()))
    want = np.sort_complex(np.concatenate([d.zeros, [0.0, -800.0]]))
    np.testing.assert_allclose(eig, want, atol=1e-6 * np.abs(want).max())


def test_initial_state_is_an_equilibrium(rexrov: motor.ThrusterModelSpec) -> None:
    cs = ob.ChainSetup.build([rexrov, rexrov], ob.ObserverSpec())
    f, va = np.array([850.0, -400.0]), np.array([0.3, -0.6])
    z = cs.initial_state(f, va, va)
    out = np.empty_like(z)
    y = np.empty((ob.N_Y, 2))
    arr = cs.arrays()
    ob.chain_rhs(z, f, va, va, arr, out, y)
    blocks = out.reshape(2, ob.N_CHAIN)
    assert np.abs(blocks[:, : ob.C_OBS]).max() < 1e-6
    # x^ spans many orders of magnitude (observer form): zero to rounding of A x^
    zo = z.reshape(2, ob.N_CHAIN)[:, ob.C_OBS : ob.C_OBS + ob.N_OBS]
    scale = np.abs(arr[10]).max() * np.abs(zo).max()
    assert np.abs(blocks[:, ob.C_OBS : ob.C_OBS + ob.N_OBS]).max() < 1e-13 * scale
    np.testing.assert_allclose(y[ob.Y_F], f, rtol=1e-12)  # the thrust asked for
    np.testing.assert_allclose(y[ob.Y_N_R], y[ob.Y_N_IDEAL], rtol=1e-10)


def _run_chain(
    spec: motor.ThrusterModelSpec, obs: ob.ObserverSpec, v_a: float, t_end: float = 3.0
) -> dict[str, np.ndarray]:
    """One chain under a rich ideal thrust: a sinusoid through thrust reversals, a ramp, a
    kink, with the inflow v_a cos(1.3 t); tight LSODA (stiff; on these runs it agrees with
    Radau at the same tolerances to 2e-8 rad/s in n_t and 3e-7 N in the thrust, 10-18
    times faster: scipy's Radau steps in Python)."""
    cs = ob.ChainSetup.build([spec], obs)
    arr = cs.arrays()

    def f_id(t: float) -> np.ndarray:
        ramp = 600.0 * min(max(t - 1.2, 0.0), 0.5)
        return np.array([800.0 * np.sin(np.pi * t) + ramp])

    def va(t: float) -> np.ndarray:
        return np.array([v_a * np.cos(1.3 * t)])

    out = np.empty(ob.N_CHAIN)
    y = np.empty((ob.N_Y, 1))

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        ob.chain_rhs(z, f_id(t), va(t), va(t), arr, out, y)
        return out.copy()

    t = np.linspace(0.0, t_end, 3001)
    z0 = cs.initial_state(f_id(0.0), va(0.0), va(0.0))
    # the saturation clock has zero sensitivity: a finite-difference Jacobian may grow its
    # step for it until it overflows (harmless, silenced)
    with np.errstate(over="ignore"):
        sol = solve_ivp(
            rhs,
            (0.0, t_end),
            z0,
            method="LSODA",
            t_eval=t,
            rtol=1e-10,
            atol=1e-10,
            max_step=1e-3,
        )
    assert sol.success
    ys = np.empty((t.size, ob.N_Y))
    for k, tk in enumerate(t):
        ob.chain_rhs(sol.y[:, k], f_id(tk), va(tk), va(tk), arr, out, y)
        ys[k] = y[:, 0]
    return {
        "n_t": sol.y[ob.C_PLANT + motor.X_N],
        "g3n": ys[:, ob.Y_G3N],
        "delta_f": ys[:, ob.Y_F] - np.array([f_id(tk)[0] for tk in t]),
        "sat_time": sol.y[ob.C_SAT_TIME],
    }


def test_true_shaft_rate_follows_g3_n_ideal_without_inflow(
    rexrov: motor.ThrusterModelSpec,
) -> None:
    """The paper's G3 and k_n, v_a = 0, thrust reversals: n_t = G3 n_ideal within 0.2 rad/s
    (1.5 % of the 13 rad/s the reversals sweep through in a few ms), 30 times closer than
    with the set-point n_ideal alone; the voltage saturates only for about 0.1 ms in all
    (where the ramp starts: the kink in f_ideal is a step in n2_bar'')."""
    with_obs = _run_chain(rexrov, ob.ObserverSpec(), 0.0)
    without = _run_chain(rexrov, ob.ObserverSpec(enabled=False), 0.0)
    err = np.abs(with_obs["n_t"] - with_obs["g3n"]).max()
    err_none = np.abs(without["n_t"] - without["g3n"]).max()
    assert err < 0.2
    assert err_none > 30.0 * err
    assert with_obs["sat_time"][-1] < 2e-4
    # and the thrust error stays below the paper's 0.5 % of the 2 kN saturation thrust
    assert np.abs(with_obs["delta_f"]).max() < 0.005 * rexrov.max_thrust


def test_reversals_with_inflow_need_a_g3_the_voltage_can_follow(
    rexrov: motor.ThrusterModelSpec,
) -> None:
    """With inflow n_ideal jumps by K2 |v_a| / K1 at each reversal (13 rad/s at 0.8 m/s).
    Through G3 = (300, 1500) rad/s the observer keeps n_t on G3 n_ideal within 0.05 rad/s
    (50 times closer than without it); the paper's faster G3 asks this thruster for more
    than its 600 V, and the voltage saturates (recorded) -- docs/observer.md."""
    slow = ob.ObserverSpec(g3_poles=(300.0, 1500.0))
    with_obs = _run_chain(rexrov, slow, 0.8)
    without = _run_chain(rexrov, slow.model_copy(update={"enabled": False}), 0.8)
    err = np.abs(with_obs["n_t"] - with_obs["g3n"]).max()
    assert err < 0.05
    assert np.abs(without["n_t"] - without["g3n"]).max() > 50.0 * err
    assert with_obs["sat_time"][-1] == 0.0
    paper = _run_chain(rexrov, ob.ObserverSpec(), 0.8)
    assert paper["sat_time"][-1] > 0.0
    assert np.abs(paper["n_t"] - paper["g3n"]).max() > 10.0 * err


def test_design_rejects_what_cannot_be_inverted(rexrov: motor.ThrusterModelSpec) -> None:
    a, b, c = ob.observer_form(np.array([1.0]), np.array([1.0, 3.0, 2.0]))
    assert ob.relative_degree(a, b, c) == 2
    with pytest.raises(ValueError, match="strictly proper"):
        ob.observer_form(np.array([1.0, 0.0, 0.0]), np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match="G3 poles"):
        ob.ObserverSpec(g3_poles=(-1.0, 5000.0))
