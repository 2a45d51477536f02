"""The compiled speed-gradient monitors against the same quantities computed in numpy,
point by point, from the library's Python-level pieces (errors_at, vehicle.structure,
ideal_matrices, ideal_matrix_rates), on runs with sloshing, a sample pickup, a known and
an unknown current and a cable force, and a frozen group."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from auvtrack.control.speed_gradient import (
    N_U,
    errors_at,
    ideal_matrices,
    ideal_matrix_rates,
    regressors,
)
from auvtrack.dynamics.kinematics import rotation_nb
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim import engine
from auvtrack.sim.monitors import speed_gradient_channels


def numpy_monitors(
    vehicle: Any,
    reference: Any,
    controller: Any,
    t_log: np.ndarray,
    x_log: np.ndarray,
    sig: Any,
    sampled: bool = False,
) -> dict[str, np.ndarray]:
    n = t_log.shape[0]
    kp, kv, gam, adapt, sigma = controller.gains.arrays()
    gam_inv = np.linalg.inv(gam)
    out = {
        k: []
        for k in ("eta_r_n", "eta_err", "nu_err", "Q", "V", "u_error", "mismatch_b", "vdot_terms")
    }
    phi = np.empty((N_U, 6))
    r_nb = np.empty((3, 3))
    # a sampled law's U_k are constant between samples: every group is "frozen" there
    frozen = (adapt == 0.0) | sampled
    for i in range(n):
        t = float(t_log[i])
        ref = reference.derivatives(t)
        eta, nu = x_log[i, :6], x_log[i, 6:12]
        u = x_log[i, 12 : 12 + 36 * N_U].reshape(N_U, 6, 6)
        vc_n = sig["vc_n"][i]
        rotation_nb(eta[3], eta[4], eta[5], r_nb)
        vc_true = np.concatenate([r_nb.T @ vc_n, np.zeros(3)])
        vc_known = vc_true if controller.known_current else np.zeros(6)
        err = errors_at(eta, nu, ref, kp, vc_known)
        d_true = errors_at(eta, nu, ref, kp, vc_true)["d"]
        e, ve = err["e_eta"], err["v_err"]
        regressors(np.ascontiguousarray(nu), err["J"][2, :3].copy(), err["d"], ve, phi)
        s = vehicle.structure(t)
        du = u - ideal_matrices(s)
        u_dot_star = ideal_matrix_rates(vehicle, t)
        q = 0.5 * e @ e + 0.5 * ve @ s.M @ ve
        du_phi = np.einsum("kij,kj->ki", du, phi)
        out["eta_r_n"].append(ref[0])
        out["eta_err"].append(e)
        out["nu_err"].append(ve)
        out["Q"].append(q)
        out["u_error"].append(np.sqrt(np.einsum("kij,kij->k", du, du)))
        out["V"].append(q + 0.5 * np.einsum("kji,kjl,kli->", du, gam_inv, du))
        out["mismatch_b"].append(du_phi.sum(axis=0))
        out["vdot_terms"].append(
            [
                -e @ kp @ e,
                -ve @ kv @ ve,
                e[:3] @ vc_n - ve @ s.M @ (d_true - err["d"]),
                ve @ sig["tau_c"][i],
                ve @ (sig["tau_t"][i] - sig["tau_cmd"][i]),
                float(np.sum(du_phi[frozen] @ ve)),
                -float(np.sum(sigma[~frozen] * np.einsum("kij,kij->k", du, u)[~frozen])),
                -float(np.einsum("kji,kjl,kli->", du, gam_inv, u_dot_star)),
                float(ve @ (sig["tau_cmd"][i] - sig["tau_law"][i])) if sampled else 0.0,
            ]
        )
    return {k: np.asarray(v) for k, v in out.items()}


CASES = {
    "case study, sloshing and a pickup": [
        "duration=6.0",
        "actuators.mode=static",
        'variations=[{kind="sample_pickup", time=2.0, mass=60.0, position=[1.0, 0.0, 0.5]}, '
        '{kind="sloshing", start=0.5, stop=5.0, mass=15.0, position=[-0.8, 0.0, 0.4], '
        "direction=[1.0, 0.0, 0.0], amplitude=0.1, frequency_hz=0.7}]",
    ],
    "known current, frozen groups, leakage": [
        "duration=4.0",
        "controller.known_current=true",
        'environment.current={ kind = "constant", velocity = [0.2, 0.15, 0.0] }',
        "environment.cable={ base = [40.0, -20.0, 10.0, 0.0, 5.0, 0.0] }",
        "controller.gamma_scale=100.0",
    ],
    "the law sampled at 50 Hz with a delay": [
        "duration=3.0",
        "actuators.mode=static",
        "controller.rate_hz=50.0",
        "controller.delay=0.02",
        "integrator.log_interval=0.01",
    ],
}


@pytest.mark.parametrize("overrides", list(CASES.values()), ids=list(CASES))
def test_compiled_monitors_equal_numpy_point_by_point(overrides: list[str]) -> None:
    """Every chunk the engine passes to the monitors is checked against the numpy version
    with the same arguments (the run's own vehicle, reference, controller and signals):
    equal to 1e-12 of each component's range."""
    spec, _ = load_scenario("paper-case-study", overrides)
    parts = build(spec)
    checked = []

    def both(
        vehicle: Any, reference: Any, controller: Any, t: Any, x: Any, sig: Any, *a: Any,
        **kw: Any,
    ) -> Any:
        got = speed_gradient_channels(vehicle, reference, controller, t, x, sig, *a, **kw)
        want = numpy_monitors(vehicle, reference, controller, t, x, sig, kw.get("sampled", False))
        for name, ref in want.items():
            scale = np.abs(ref).max(axis=0, keepdims=True) + 1e-300
            have = got[name].data
            np.testing.assert_allclose(have / scale, ref / scale, rtol=0, atol=1e-12, err_msg=name)
        checked.append(t.shape[0])
        return got

    mp = pytest.MonkeyPatch()
    mp.setattr(engine, "speed_gradient_channels", both)
    try:
        r = engine.simulate(
            parts["vehicle"], parts["mission"], parts["controller"], **parts["kwargs"]
        )
    finally:
        mp.undo()
    assert r.ok and sum(checked) == r.time.size
    if any(o.startswith("environment.current") for o in overrides):
        terms = r["vdot_terms"]  # the current and cable terms are exercised
        assert np.abs(terms[:, 2]).max() > 0.0 and np.abs(terms[:, 3]).max() > 0.0
