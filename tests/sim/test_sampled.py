"""Sampled plain-Python controllers (issue 18): zero-order hold and delay against the exact
discrete closed loop, convergence to continuous feedback as the rate grows, what the
controller is told, what the result records, bad controllers and bad settings."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from scipy.signal import cont2discrete

import auvtrack
from auvtrack.actuators.motor import load_thruster_model
from auvtrack.control.base import Command, PythonController, Sampled, load_controller_class
from auvtrack.errors import ConfigError
from auvtrack.sim.actuation import ActuatorSetup
from auvtrack.sim.engine import InitialState, simulate
from auvtrack.sim.integrators import RK4, ExponentialRK4, ScipyReference
from tests.support import simple_vehicle

#: A vehicle reduced to a double integrator in surge: no damping, neutrally buoyant with the
#: centres of gravity and buoyancy together, so that in pure surge (psi = 0) x'' = X / m11.
DOUBLE = {
    "hydrostatics": {"buoyancy": 100.0 * 9.81, "gravity": 9.81, "r_b": [0.0, 0.0, 0.0]},
    "damping": {"linear": [0.0] * 6, "quadratic": [0.0] * 6},
}
KP, KD = 40.0, 25.0  # N/m, N s/m


class SurgeFeedback:
    """tau_x = -(KP x + KD u): linear state feedback in surge, nothing else."""

    def reset(self, setup: Any) -> None:
        self.period = setup.period

    def update(self, t: float, m: Any) -> np.ndarray:
        return np.array([-(KP * m.eta_n[0] + KD * m.nu_b[0]), 0.0, 0.0, 0.0, 0.0, 0.0])


def _double_integrator() -> tuple[Any, float]:
    v = simple_vehicle(**DOUBLE)
    return v, float(v.structure(0.0).M[0, 0])


def _run(rate: float, delay: float, dt: float, duration: float, log: float) -> Any:
    v, _ = _double_integrator()
    return simulate(
        v,
        auvtrack.load_mission("sampling"),
        PythonController(SurgeFeedback(), rate_hz=rate, delay=delay),
        duration=duration,
        integrator=RK4(dt=dt),
        log_interval=log,
        initial_state=InitialState(eta=(1.0, 0, 0, 0, 0, 0), nu=(0.5, 0, 0, 0, 0, 0)),
    )


def _discrete_reference(m11: float, period: float, delay: float, n: int) -> np.ndarray:
    """x_k = [x, u] at the sample instants of the sampled loop, from scipy's exact ZOH
    discretisation: within a period the input is u_{k-1-j} until t_k + tau, then u_{k-j}
    (delay = j T + tau, 0 <= tau < T), zero before the first command takes effect."""
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0 / m11]])
    c, d = np.eye(2), np.zeros((2, 1))
    j = int(np.floor(delay / period + 1e-9))
    tau = delay - j * period
    tau = 0.0 if abs(tau) < 1e-12 else tau
    states = [np.array([1.0, 0.5])]
    cmds: list[float] = []

    def cmd(k: int) -> float:
        return cmds[k] if k >= 0 else 0.0

    for k in range(n):
        cmds.append(-(KP * states[k][0] + KD * states[k][1]))
        x = states[k]
        if tau > 0.0:
            ad1, bd1, *_ = cont2discrete((a, b, c, d), tau, method="zoh")
            x = ad1 @ x + bd1[:, 0] * cmd(k - j - 1)
            ad2, bd2, *_ = cont2discrete((a, b, c, d), period - tau, method="zoh")
            x = ad2 @ x + bd2[:, 0] * cmd(k - j)
        else:
            ad, bd, *_ = cont2discrete((a, b, c, d), period, method="zoh")
            x = ad @ x + bd[:, 0] * cmd(k - j)
        states.append(x)
    return np.array(states)


@pytest.mark.parametrize(
    ("rate", "delay"),
    [(10.0, 0.0), (10.0, 0.1), (10.0, 0.2), (10.0, 0.03), (20.0, 0.07)],
)
def test_hold_and_delay_reproduce_the_exact_discrete_loop(rate: float, delay: float) -> None:
    """A double integrator under sampled linear feedback with a delay of whole samples (and
    of a part of one): the simulated states at the sample instants equal the discrete closed
    loop that cont2discrete (ZOH) gives, to 1e-10 (RK4 is exact on a piecewise-constant
    input to a double integrator: the error is rounding)."""
    period, duration = 1.0 / rate, 6.0
    _, m11 = _double_integrator()
    r = _run(rate, delay, 0.01, duration, period)
    assert r.ok
    n = round(duration / period)
    ref = _discrete_reference(m11, period, delay, n)
    got = np.column_stack([r["eta_n"][:, 0], r["nu_b"][:, 0]])
    assert got.shape == ref.shape
    assert np.max(np.abs(got - ref)) < 1e-10
    # the check can fail: the same loop read without the delay is far off
    if delay > 0.0:
        assert np.max(np.abs(got - _discrete_reference(m11, period, 0.0, n))) > 1e-3


def test_the_sampled_loop_converges_to_continuous_feedback_at_order_one() -> None:
    """As the rate grows, the sampled loop tends to the continuous one (closed form
    expm(A_cl t) x0); the error of the hold is O(T): observed order 1 in 1 / rate."""
    _, m11 = _double_integrator()
    a_cl = np.array([[0.0, 1.0], [-KP / m11, -KD / m11]])
    t_end = 4.0
    exact = scipy.linalg.expm(a_cl * t_end) @ np.array([1.0, 0.5])
    errs = []
    rates = (50.0, 100.0, 200.0, 400.0)
    for rate in rates:
        r = _run(rate, 0.0, 1.0 / rate / 2, t_end, 1.0 / rate)
        errs.append(abs(r["eta_n"][-1, 0] - exact[0]))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 1.0) < 0.1), orders


class Recorder:
    """Keeps what it is told (copies), returns a constant wrench and two channels."""

    def __init__(self, tau: tuple[float, ...] = (50.0, 0, 0, 0, 0, 0)) -> None:
        self.tau = np.array(tau)

    def reset(self, setup: Any) -> None:
        self.setup = setup
        self.seen: list[dict[str, Any]] = []
        self.draws = setup.rng.normal(size=3)

    def update(self, t: float, m: Any) -> Command:
        self.seen.append(
            {
                "t": t,
                "eta": m.eta_n.copy(),
                "nu": m.nu_b.copy(),
                "eta_r": m.eta_r_n.copy(),
                "tau_cmd": m.tau_cmd_b.copy(),
                "tau_t": m.tau_t_b.copy(),
                "f": m.f_thr.copy(),
                "scale": m.alloc_scale,
            }
        )
        return Command(self.tau * (1 + len(self.seen) % 2), {"k": len(self.seen), "s": m.eta_n})


def test_the_measurement_is_the_state_and_reference_at_the_sample_instant() -> None:
    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    rec = Recorder()
    r = simulate(
        veh, mis, PythonController(rec, rate_hz=10.0), duration=2.0,
        integrator=RK4(dt=0.005), log_interval=0.1,
        actuators=ActuatorSetup.build(veh),
    )
    assert r.ok and len(rec.seen) == 20
    assert rec.setup.period == pytest.approx(0.1) and rec.setup.n_thrusters == 8
    for k, s in enumerate(rec.seen):
        assert s["t"] == pytest.approx(0.1 * k, abs=1e-12)
        assert np.array_equal(s["eta"], r["eta_n"][k]) and np.array_equal(s["nu"], r["nu_b"][k])
        assert np.allclose(s["eta_r"], mis.reference.evaluate(s["t"])[0], atol=1e-12)
        # what was in effect just before: the previous sample's command (zero at the start)
        prev = np.zeros(6) if k == 0 else rec.tau * (1 + k % 2)
        assert np.array_equal(s["tau_cmd"], prev)
        if k > 0:
            # the thrust the vehicle receives just before the sample: with allocated
            # actuators that of the previous command, as logged at the previous point (the
            # log is right-continuous: at k it has the new command already)
            assert np.array_equal(s["tau_t"], r["tau_t_b"][k - 1])
            assert np.array_equal(s["f"], r["f_thr"][k - 1])
            assert not np.array_equal(s["tau_t"], r["tau_t_b"][k])
    # the result records what was applied: the held command (right-continuous)
    held = np.array([rec.tau * (1 + (k + 1) % 2) for k in range(20)])
    assert np.array_equal(r["tau_cmd_b"][:20], held)
    assert np.array_equal(r["ctrl.k"][:20], np.arange(1, 21))
    assert np.array_equal(r["ctrl.s"][:20], r["eta_n"][:20])
    # the controller's own random numbers: reproducible from the seed, and seeded by it
    rec2 = Recorder()
    simulate(
        veh, mis, PythonController(rec2, rate_hz=10.0), duration=0.2, integrator=RK4(dt=0.005)
    )
    assert np.array_equal(rec.draws, rec2.draws)
    rec3 = Recorder()
    simulate(veh, mis, PythonController(rec3, rate_hz=10.0), duration=0.2,
             integrator=RK4(dt=0.005), seed=1)
    assert not np.array_equal(rec.draws, rec3.draws)


def test_a_run_is_the_same_bits_however_its_segments_are_split() -> None:
    """A constant command sampled at 100 Hz or 4 Hz: the engine integrates in 100 or 4
    segments a second (full thrusters, exponential RK4) and gives the same bits."""

    class Constant:
        def reset(self, setup: Any) -> None:
            pass

        def update(self, t: float, m: Any) -> np.ndarray:
            return np.array([800.0, 0.0, 400.0, 0.0, 100.0, 0.0])

    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    act = ActuatorSetup.build(veh, full=load_thruster_model("rexrov-2kn"))
    runs = [
        simulate(veh, mis, PythonController(Constant(), rate_hz=rate), duration=3.0,
                 actuators=act, integrator=ExponentialRK4(dt=0.01), log_interval=0.05)
        for rate in (100.0, 4.0)
    ]
    assert all(r.ok for r in runs)
    for name in ("eta_n", "nu_b", "f_thr", "n_thr"):
        assert np.array_equal(runs[0][name], runs[1][name]), name


class Raises:
    def reset(self, setup: Any) -> None:
        pass

    def update(self, t: float, m: Any) -> np.ndarray:
        if t > 0.25:
            raise ZeroDivisionError("my controller divided by zero")
        return np.zeros(6)


class BadShape:
    def reset(self, setup: Any) -> None:
        pass

    def update(self, t: float, m: Any) -> np.ndarray:
        return np.zeros(3) if t > 0.25 else np.zeros(6)


class NotFinite:
    def reset(self, setup: Any) -> None:
        pass

    def update(self, t: float, m: Any) -> np.ndarray:
        return np.array([np.nan, 0, 0, 0, 0, 0]) if t > 0.25 else np.zeros(6)


@pytest.mark.parametrize(
    ("obj", "pattern"),
    [
        (Raises(), r"controller Raises raised at t = 0\.3 s: ZeroDivisionError: my controller"),
        (BadShape(), r"controller BadShape at t = 0\.3 s returned a command of shape \(3,\)"),
        (NotFinite(), r"controller NotFinite at t = 0\.3 s returned a non-finite command"),
    ],
)
def test_a_failing_controller_stops_the_run_with_its_name_time_and_problem(
    obj: Any, pattern: str, tmp_path: Path
) -> None:
    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    r = simulate(veh, mis, PythonController(obj, rate_hz=10.0), duration=1.0,
                 integrator=RK4(dt=0.005))
    assert r.status == "controller_failed" and not r.ok
    assert re.search(pattern, r.message), r.message
    assert r.time[-1] == pytest.approx(0.3)  # logged up to the sample that failed
    if isinstance(obj, Raises):  # the user's own frame, not the engine's
        assert "test_sampled.py" in r.message and "raise ZeroDivisionError" in r.message
        assert "engine.py" not in r.message


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"rate_hz": 0.0}, "controller.rate_hz"),
        ({"rate_hz": float("inf")}, "controller.rate_hz"),
        ({"rate_hz": -5.0}, "controller.rate_hz"),
        ({"rate_hz": 10.0, "delay": -0.1}, "controller.delay"),
        ({"rate_hz": 10.0, "delay": float("nan")}, "controller.delay"),
    ],
)
def test_bad_rates_and_delays_name_the_key(kwargs: dict[str, float], key: str) -> None:
    with pytest.raises(ConfigError) as exc:
        PythonController(SurgeFeedback(), **kwargs)
    assert exc.value.key == key


def test_settings_the_engine_cannot_honour_are_refused_before_the_run() -> None:
    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")

    def run(ctrl: PythonController, **kw: Any) -> Any:
        return simulate(veh, mis, ctrl, duration=1.0, **kw)

    with pytest.raises(
        ConfigError, match=r"steps dt = 0\.005 s .*e\.g\. integrator\.dt = 0\.0047619"
    ) as exc:
        run(PythonController(SurgeFeedback(), rate_hz=30.0), integrator=RK4(dt=0.005))
    assert exc.value.key == "controller.rate_hz" and exc.value.value == 30.0
    with pytest.raises(ConfigError, match=r"the delay 0\.0123 s must be a whole number") as exc:
        run(PythonController(SurgeFeedback(), rate_hz=10.0, delay=0.0123),
            integrator=RK4(dt=0.005))
    assert exc.value.key == "controller.delay"
    with pytest.raises(ConfigError, match="longer than the run") as exc:
        run(PythonController(SurgeFeedback(), rate_hz=10.0, delay=1.0), integrator=RK4(dt=0.005))
    with pytest.raises(ConfigError, match="fixed-step engines"):
        run(PythonController(SurgeFeedback(), rate_hz=10.0), integrator=ScipyReference())
    with pytest.raises(ConfigError, match="needs a method 'reset'"):
        PythonController(object(), rate_hz=10.0)


def test_a_controller_class_is_loaded_from_a_file_with_clear_errors(tmp_path: Path) -> None:
    f = tmp_path / "mine.py"
    f.write_text(
        "import numpy as np\n"
        "class Hold:\n"
        "    def reset(self, setup):\n        pass\n"
        "    def update(self, t, m):\n        return np.zeros(6)\n"
    )
    cls = load_controller_class("mine.py:Hold", tmp_path)
    assert cls.__name__ == "Hold"
    with pytest.raises(ConfigError, match="defines no class 'Nope'; its classes: Hold"):
        load_controller_class("mine.py:Nope", tmp_path)
    with pytest.raises(ConfigError, match="no Python file"):
        load_controller_class("missing.py:Hold", tmp_path)
    with pytest.raises(ConfigError, match=r"must read .path/to/file\.py:ClassName."):
        load_controller_class("mine.py", tmp_path)
    bad = tmp_path / "broken.py"
    bad.write_text("x = 1\nraise RuntimeError('broken at import')\n")
    with pytest.raises(ConfigError, match=r"importing .* raised RuntimeError: broken at import"):
        load_controller_class("broken.py:X", tmp_path)


# ---------------------------------------------------------------------------------------
# the compiled laws, sampled (Sampled(law, rate_hz, delay))
# ---------------------------------------------------------------------------------------


def _offset(mis: Any) -> InitialState:
    from tests.control.test_speed_gradient import offset_start

    return offset_start(mis.reference, [0.05, -0.03, 0.02, 0.0, 0.01, 0.02], [0.0] * 6)


def test_the_sampled_paper_law_converges_to_the_continuous_law_at_order_one() -> None:
    """The speed-gradient law sampled at 125, 250, 500 and 1000 Hz (its U_k advanced by
    the held U_k' over each period) against the continuous law on the same RK4 grid
    (0.5 ms: every period a whole number of steps, two at 1 kHz): the deviation of the pose
    halves as the rate doubles (the hold is first order; measured orders 1.005, 1.002,
    1.001, deviation 1.4e-5 m at 125 Hz down to 1.8e-6 m at 1 kHz)."""
    from auvtrack.control.speed_gradient import SpeedGradient

    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    kw: dict[str, Any] = {"duration": 4.0, "integrator": RK4(dt=0.0005), "log_interval": 0.01,
                          "initial_state": _offset(mis)}
    cont = simulate(veh, mis, SpeedGradient(), **kw)
    errs = []
    for rate in (125.0, 250.0, 500.0, 1000.0):
        r = simulate(veh, mis, Sampled(SpeedGradient(), rate_hz=rate), **kw)
        assert r.ok and r.solver["controller_samples"] == round(4.0 * rate)
        errs.append(np.abs(r["eta_n"] - cont["eta_n"]).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 1.0) < 0.05), (errs, orders)
    assert errs[0] > 1e-6  # and sampling is seen at all


class PortPID:
    """The compiled PID (auvtrack.control.pid.pid_control_ws, clamping only) written again
    in numpy, its integral advanced as Sampled advances a law's state: z_{k+1} = z_k + T z'_k
    with z'_k and tau_k from z_k."""

    def __init__(self, gains: Any) -> None:
        self.kp, self.ki, self.kd, self.z_max = gains.arrays()[:4]

    def reset(self, setup: Any) -> None:
        self.z = np.zeros(6)
        self.period = setup.period

    def update(self, t: float, m: Any) -> np.ndarray:
        from auvtrack.dynamics.kinematics import jacobian

        eta = m.eta_n.copy()
        jm = np.empty((6, 6))
        jacobian(eta, jm)
        e = eta - m.eta_r_n
        e[5] = np.pi - (np.pi - e[5]) % (2.0 * np.pi)
        e_dot = jm @ m.nu_b - m.eta_r_dot_n
        tau = -jm.T @ (self.kp @ e + self.ki @ self.z + self.kd @ e_dot)
        grows = e * self.z > 0.0
        z_dot = np.where(grows & (np.abs(self.z) >= self.z_max), 0.0, e)
        self.z = self.z + self.period * z_dot
        return tau


@pytest.mark.parametrize("delay", [0.0, 0.005])
def test_a_python_port_of_the_pid_is_the_compiled_pid_at_the_same_rate(delay: float) -> None:
    from auvtrack.control.pid import PID, matched_pid_gains
    from auvtrack.control.speed_gradient import paper_gains

    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    gains = matched_pid_gains(paper_gains(), veh.structure(0.0).M)
    kw: dict[str, Any] = {"duration": 10.0, "integrator": RK4(dt=0.005), "log_interval": 0.02,
                          "initial_state": _offset(mis)}
    compiled = simulate(veh, mis, Sampled(PID(gains), rate_hz=50.0, delay=delay), **kw)
    port = simulate(veh, mis, PythonController(PortPID(gains), rate_hz=50.0, delay=delay), **kw)
    assert compiled.ok and port.ok
    scale = np.abs(compiled["eta_err"]).max()
    assert np.abs(compiled["eta_n"] - port["eta_n"]).max() < 1e-9
    assert np.abs(compiled["tau_cmd_b"] - port["tau_cmd_b"]).max() < 1e-9 * np.abs(
        compiled["tau_cmd_b"]).max()
    # and the comparison can fail: the continuous PID is visibly elsewhere
    cont = simulate(veh, mis, PID(gains), **kw)
    assert np.abs(cont["eta_n"] - compiled["eta_n"]).max() > 1e-3 * scale


def test_the_v_identity_of_a_sampled_law_has_its_sampling_term() -> None:
    """Between samples the U_k are constant, so V' = the dissipation + every group's
    mismatch term (frozen_groups) + the sampling term v~^T (tau_held - tau_law(x)); V jumps
    at each sample. Over each sample period, V(end) - V(start) equals the integral of the
    terms; without the sampling term it does not."""
    from scipy.integrate import simpson

    from auvtrack.control.speed_gradient import SpeedGradient
    from auvtrack.sim.monitors import VDOT_TERMS

    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    r = simulate(veh, mis, Sampled(SpeedGradient(), rate_hz=50.0), duration=2.0,
                 integrator=RK4(dt=0.001), log_interval=0.001, initial_state=_offset(mis))
    assert r.ok
    t, v, terms = r.time, r["V"], r["vdot_terms"]
    j_samp = VDOT_TERMS.index("sampling")
    miss, miss_without, size = [], [], []
    for k in range(100):
        sel = (t >= 0.02 * k - 1e-9) & (t < 0.02 * (k + 1) - 1e-9)  # [t_k, t_{k+1})
        tk, vk, terms_k = t[sel], v[sel], terms[sel]
        assert tk.shape[0] == 20
        total = simpson(terms_k.sum(axis=1), x=tk)
        miss.append(abs(vk[-1] - vk[0] - total))
        miss_without.append(abs(vk[-1] - vk[0] - total + simpson(terms_k[:, j_samp], x=tk)))
        size.append(simpson(np.abs(terms_k[:, j_samp]), x=tk))
    assert max(miss) < 1e-3 * max(size)
    assert min(np.array(miss_without) / np.maximum(np.array(miss), 1e-300)) > 100.0


def test_the_sampled_law_with_full_thrusters_does_not_depend_on_the_log_interval() -> None:
    """The paper's law at 100 Hz with one sample of delay on the full thruster chains
    (exponential RK4): the run completes and its states at common instants are the same
    bits whether it logs every 0.01 s or every 0.1 s (logging does not split segments)."""
    from auvtrack.control.speed_gradient import SpeedGradient

    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    act = ActuatorSetup.build(veh, full=load_thruster_model("rexrov-2kn"))
    runs = [
        simulate(veh, mis, Sampled(SpeedGradient(), rate_hz=100.0, delay=0.01), duration=2.0,
                 actuators=act, integrator=ExponentialRK4(dt=0.01), log_interval=log,
                 initial_state=_offset(mis))
        for log in (0.01, 0.1)
    ]
    assert all(r.ok for r in runs)
    fine, coarse = runs
    idx = np.searchsorted(fine.time, coarse.time)
    assert np.array_equal(fine.time[idx], coarse.time)
    for name in ("eta_n", "nu_b", "n_thr", "tau_cmd_b", "V"):
        assert np.array_equal(fine[name][idx], coarse[name]), name


def test_the_sampled_law_on_the_multirate_engine_agrees_with_rk4_at_a_fine_step() -> None:
    """The paper's law at 100 Hz with one sample of delay, full thruster chains, 1 s from an
    offset start: multirate RK4 (5 ms, chains at 0.25 ms) lands on the same sample and
    effect instants as classical RK4 at a fine step (0.125 ms) and agrees with it within
    the two engines' own errors, each estimated by halving its step.

    The tolerance, derived: an engine of order p at step h errs by
    e(h) = |x_h - x_{h/2}| / (1 - 2^-p) to leading order. Multirate RK4 is of order about
    3 in dt (tests/sim/test_engine_verification.py: measured 2.9-3.8, asserted > 2.5), so
    its factor is at most 1 / (1 - 2^-2.5) = 1.22; for the RK4 reference only order >= 1
    is assumed (factor 2). So, for the pose and the velocity at every log instant,
    |x_mr(5 ms) - x_rk4(0.125 ms)| <= 1.22 |x_mr(5 ms) - x_mr(2.5 ms)|
    + 2 |x_rk4(0.125 ms) - x_rk4(0.0625 ms)|. Measured (AMD EPYC, 2026-12-20): pose
    8.6e-6 against 1.1e-5, velocity 6.5e-4 against 8.3e-4; the error peaks at 0.16 s, in
    pitch, in the transient where the armature voltages saturate. The check can fail: the
    multirate run against the reference without the delay misses by 5.3e-5 (pose).
    (The exponential engine is not the reference here: its recomputed steps at the
    voltage limit make its error at 2.5 and 1.25 ms not shrink with the step.)"""
    from auvtrack.control.speed_gradient import SpeedGradient
    from auvtrack.sim.integrators import MultirateRK4

    veh, mis = auvtrack.load_vehicle("rexrov"), auvtrack.load_mission("sampling")
    act = ActuatorSetup.build(veh, full=load_thruster_model("rexrov-2kn"))

    def run(integrator: Any, delay: float = 0.01) -> Any:
        r = simulate(veh, mis, Sampled(SpeedGradient(), rate_hz=100.0, delay=delay),
                     duration=1.0, actuators=act, integrator=integrator, log_interval=0.01,
                     initial_state=_offset(mis))
        assert r.ok and r.solver["controller_samples"] == 100, r.message
        return r

    mr5, mr25 = (run(MultirateRK4(dt=dt, substeps=20)) for dt in (0.005, 0.0025))
    rk, rk_half = (run(RK4(dt=dt)) for dt in (1.25e-4, 6.25e-5))
    undelayed = run(RK4(dt=1.25e-4), delay=0.0)
    assert np.array_equal(mr5.time, rk.time)
    for name in ("eta_n", "nu_b"):
        gap = np.abs(mr5[name] - rk[name]).max()
        tol = 1.22 * np.abs(mr5[name] - mr25[name]).max() + 2.0 * np.abs(
            rk[name] - rk_half[name]).max()
        assert 0.0 < gap <= tol, (name, gap, tol)
        assert np.abs(mr5[name] - undelayed[name]).max() > tol, name
