"""The Gymnasium environment ``auvtrack/TrackPath-v0`` (issue 21, item 1): the closed loop
opened at the controller, stepped from outside.

One episode is one mission of a scenario (:mod:`auvtrack.experiments.scenario`): the
vehicle, its actuators (ideal, allocated, static or full thruster chains), the environment
and the integrator of the scenario, with the agent in place of the scenario's controller.
The agent is a sampled controller (docs/closed-loop.md, docs/python-controllers.md) at
``rate_hz``: :meth:`TrackPathEnv.step` holds its action (zero-order hold, no delay) for one
controller period T = 1 / rate_hz and integrates the whole continuous system over it with the
compiled segment kernel of the engine (:func:`auvtrack.sim.sampled.segment`), through the same
:class:`~auvtrack.sim.sampled.SampledDriver` that :func:`auvtrack.simulate` drives a
:class:`~auvtrack.control.base.PythonController` with; so an episode under a policy is the
run of :func:`auvtrack.simulate` with :meth:`TrackPathEnv.as_controller` of that policy, step
for step (tests/gym/test_env.py). Spaces, scales, reward, termination, seeding and domain
randomisation: docs/gym.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal

import gymnasium
import numpy as np
from gymnasium import spaces
from numba import njit

from auvtrack.control.base import Command, ControllerSetup, Measurement, PythonController
from auvtrack.dynamics.variations import SamplePickup, Sloshing
from auvtrack.errors import ConfigError
from auvtrack.experiments.scenario import build, load_scenario
from auvtrack.sim.closed_loop import ClosedLoop, start_chains
from auvtrack.sim.integrators import (
    OK,
    STATUS,
    ExponentialRK4,
    MultirateRK4,
    exponential_arrays,
    no_exponential,
    rk4_workspace,
)
from auvtrack.sim.sampled import entry_point, segment

__all__ = ["OBS_SCALES", "PDPolicy", "Randomization", "RewardWeights", "TrackPathEnv"]

#: Observation scales (docs/gym.md, "Observation"): each entry of the observation is the
#: physical quantity divided by its scale, then clipped to +-``obs_clip``.
OBS_SCALES = {
    "position_m": 1.0,  # position error, body frame [m]
    "attitude_rad": 0.2,  # Euler-angle error [rad]
    "linear_velocity_m_s": 0.25,  # surge, sway, heave [m/s]
    "angular_velocity_rad_s": 0.1,  # roll, pitch, yaw rates [rad/s]
    "lookahead_m": 5.0,  # look-ahead points, body frame [m]
    "lookahead_yaw_rad": 1.0,  # their yaw relative to the vehicle's [rad]
}


@dataclass(frozen=True)
class RewardWeights:
    """reward = -(position ||e_p / s_p||^2 + attitude ||e_Theta / s_Theta||^2 + velocity
    ||e_nu / s_nu||^2 + effort ||a||^2), with the observation's scales s and the normalised
    action a (docs/gym.md, "Reward"); ``termination``: subtracted once when the episode
    terminates (the engine stopped, or the position error passed the limit)."""

    position: float = 1.0
    attitude: float = 1.0
    velocity: float = 0.1
    effort: float = 0.01
    termination: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ConfigError(
                    "must be a finite number >= 0", key=f"reward_weights.{f.name}", value=v
                )


@dataclass(frozen=True)
class Randomization:
    """Domain randomisation drawn at every :meth:`TrackPathEnv.reset` from its seed
    (docs/gym.md, "Domain randomisation"). Ranges are uniform, ``(low, high)``.

    Attributes
    ----------
    pickup_mass_factor : (2,) float
        Each sample pickup's mass times a factor from this range.
    pickup_position_m : float
        Each pickup's stowage position plus an offset from [-this, this] per axis, body
        frame [m].
    slosh_mass_factor, slosh_amplitude_factor : (2,) float
        Each sloshing's liquid mass and amplitude times a factor from these ranges.
    slosh_frequency_hz : (2,) float
        Each sloshing's frequency drawn from this range [Hz].
    current_speed_m_s : (2,) float
        A constant horizontal current added to the scenario's: speed from this range [m/s],
        direction uniform in [0, 2 pi) (NED, from north towards east).
    """

    pickup_mass_factor: tuple[float, float] = (0.5, 1.5)
    pickup_position_m: float = 0.1
    slosh_mass_factor: tuple[float, float] = (0.5, 1.5)
    slosh_amplitude_factor: tuple[float, float] = (0.5, 1.5)
    slosh_frequency_hz: tuple[float, float] = (0.3, 0.8)
    current_speed_m_s: tuple[float, float] = (0.0, 0.2)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            key = f"randomize.{f.name}"
            if f.name == "pickup_position_m":
                if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                    raise ConfigError("must be a finite number >= 0 [m]", key=key, value=v)
                continue
            ok = (
                isinstance(v, tuple | list)
                and len(v) == 2
                and all(isinstance(x, int | float) and math.isfinite(x) for x in v)
                and 0.0 <= v[0] <= v[1]
            )
            low_zero_ok = f.name == "current_speed_m_s"
            if not ok or (not low_zero_ok and v[0] <= 0.0):
                raise ConfigError(
                    "must be a range (low, high) of finite numbers with "
                    f"{'0 <=' if low_zero_ok else '0 <'} low <= high",
                    key=key,
                    value=v,
                )


# ---------------------------------------------------------------------------------------
# observation kernel
# ---------------------------------------------------------------------------------------

#: Layout of the observation (docs/gym.md): position error (3), attitude error (3),
#: velocity error (6), velocity (6), then 4 numbers per look-ahead point.
N_BASE = 18


@njit(cache=True)
def _wrap(a: float) -> float:
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def observe(
    meas: np.ndarray,
    ahead: np.ndarray,
    scale: np.ndarray,
    clip: float,
    out: np.ndarray,
    terms: np.ndarray,
) -> None:
    """The observation of a measurement (docs/gym.md, "Observation").

    Parameters
    ----------
    meas : (>= 24,) float
        eta_n (6), nu_b (6), eta_r_n (6), eta_r_dot_n (6): the layout ``M_*`` of
        :mod:`auvtrack.sim.sampled` (the segment's measurement buffer).
    ahead : (K, 6) float
        The reference pose at the look-ahead instants.
    scale : (18 + 4 K,) float
        The observation's scales.
    clip : float
        The observation is clipped to [-clip, clip].
    out : (18 + 4 K,) float
        The observation, written.
    terms : (3,) float
        ||e_p / s_p||^2, ||e_Theta / s_Theta||^2, ||e_nu / s_nu||^2 (unclipped), written.

    Notes
    -----
    R_nb is the zyx Euler rotation (Fossen 2021, eq. 2.18), T^-1 the inverse of the
    Euler-rate matrix (eq. 2.28): the reference's velocity in the body frame is
    nu_r = J^-1(eta) eta_r' (eq. 2.40 read backwards).
    """
    phi, th, psi = meas[3], meas[4], meas[5]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(psi), math.sin(psi)
    r00, r01, r02 = cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st
    r10, r11, r12 = sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf
    r20, r21, r22 = -st, ct * sf, ct * cf
    raw = np.empty(out.shape[0])
    # position error e_p = R_nb^T (p - p_r), body frame
    dx, dy, dz = meas[0] - meas[12], meas[1] - meas[13], meas[2] - meas[14]
    raw[0] = r00 * dx + r10 * dy + r20 * dz
    raw[1] = r01 * dx + r11 * dy + r21 * dz
    raw[2] = r02 * dx + r12 * dy + r22 * dz
    for i in range(3):
        raw[3 + i] = _wrap(meas[3 + i] - meas[15 + i])
    # velocity error nu - J^-1(eta) eta_r'
    vx, vy, vz = meas[18], meas[19], meas[20]
    raw[6] = meas[6] - (r00 * vx + r10 * vy + r20 * vz)
    raw[7] = meas[7] - (r01 * vx + r11 * vy + r21 * vz)
    raw[8] = meas[8] - (r02 * vx + r12 * vy + r22 * vz)
    dphi, dth, dpsi = meas[21], meas[22], meas[23]
    raw[9] = meas[9] - (dphi - st * dpsi)
    raw[10] = meas[10] - (cf * dth + ct * sf * dpsi)
    raw[11] = meas[11] - (-sf * dth + ct * cf * dpsi)
    for i in range(6):
        raw[12 + i] = meas[6 + i]
    # look-ahead: R_nb^T (p_r(t + h_j) - p), wrap(psi_r(t + h_j) - psi)
    for j in range(ahead.shape[0]):
        ax, ay, az = ahead[j, 0] - meas[0], ahead[j, 1] - meas[1], ahead[j, 2] - meas[2]
        b = N_BASE + 4 * j
        raw[b] = r00 * ax + r10 * ay + r20 * az
        raw[b + 1] = r01 * ax + r11 * ay + r21 * az
        raw[b + 2] = r02 * ax + r12 * ay + r22 * az
        raw[b + 3] = _wrap(ahead[j, 5] - psi)
    for i in range(3):
        terms[i] = 0.0
    for i in range(out.shape[0]):
        v = raw[i] / scale[i]
        if i < 3:
            terms[0] += v * v
        elif i < 6:
            terms[1] += v * v
        elif i < 12:
            terms[2] += v * v
        out[i] = min(clip, max(-clip, v))


def observation_scales(n_ahead: int) -> np.ndarray:
    """The scale of each entry of the observation (:data:`OBS_SCALES`), (18 + 4 K,)."""
    s = OBS_SCALES
    lin, ang = s["linear_velocity_m_s"], s["angular_velocity_rad_s"]
    base = [s["position_m"]] * 3 + [s["attitude_rad"]] * 3 + ([lin] * 3 + [ang] * 3) * 2
    per = [s["lookahead_m"]] * 3 + [s["lookahead_yaw_rad"]]
    return np.array(base + per * n_ahead, dtype=float)


def achievable_wrench(b_pinv: np.ndarray, f_max: np.ndarray) -> np.ndarray:
    """Per DOF i, the largest |tau_i| of a pure wrench tau = tau_i e_i that the
    pseudo-inverse allocation f = B^+ tau meets within the thrust limits (no scaling):
    min over thrusters j with B^+_ji != 0 of f_max_j / |B^+_ji| [N, N m], (6,)."""
    out = np.empty(6)
    for i in range(6):
        col = np.abs(b_pinv[:, i])
        used = col > 1e-12 * max(1.0, float(col.max()))
        out[i] = float(np.min(f_max[used] / col[used])) if used.any() else math.inf
    return out


class _Held:
    """The controller object the env's run is built with: at each sample the driver asks it
    for the command and it returns the env's action (set just before)."""

    def __init__(self) -> None:
        self.command: Any = np.zeros(6)

    def reset(self, setup: ControllerSetup) -> None:
        self.command = np.zeros(6)

    def update(self, t: float, m: Measurement) -> Any:
        return self.command


class TrackPathEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """Path tracking of an underwater vehicle along a scenario's mission (docs/gym.md).

    Parameters
    ----------
    scenario : str or Path
        A shipped scenario's name or a scenario file (default ``"paper-case-study"``).
    overrides : sequence of str
        ``key=value`` overrides of the scenario (as ``auvtrack run --set``), e.g.
        ``["duration=60", "actuators.mode='static'"]``.
    rate_hz : float
        Controller rate [Hz]: one step = one period 1 / rate_hz, a whole number of the
        engine's steps (ConfigError otherwise).
    action : {"wrench", "thrust"}
        The body wrench tau_b = a * ``wrench_scale`` (6 DOF), or the thrust of each thruster
        f = a * f_max (needs thrusters: ``actuators.mode`` not ``ideal``); a in [-1, 1].
    wrench_scale : (6,) float, optional
        [N, N, N, N m, N m, N m]; default: the allocation's achievable wrench per DOF
        (:func:`achievable_wrench`; with ideal actuators that of the vehicle file's
        thrusters with the default allocation).
    lookahead : sequence of float
        Look-ahead times h_j > 0 [s]: the reference at t + h_j, relative to the vehicle.
    obs_clip : float
        Observation entries are clipped to +-obs_clip (the Box's bounds).
    reward_weights : RewardWeights, optional
    max_position_error : float or None
        Terminate when ||p - p_r|| exceeds this [m] (None: never).
    randomize : bool or Randomization
        Domain randomisation at each reset (True: the default ranges); off by default.
    render_mode : {"rgb_array"}, optional
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        scenario: str | Path = "paper-case-study",
        overrides: Sequence[str] = (),
        *,
        rate_hz: float = 10.0,
        action: Literal["wrench", "thrust"] = "wrench",
        wrench_scale: Sequence[float] | np.ndarray | None = None,
        lookahead: Sequence[float] = (1.0, 2.0, 5.0),
        obs_clip: float = 10.0,
        reward_weights: RewardWeights | None = None,
        max_position_error: float | None = 10.0,
        randomize: bool | Randomization = False,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError("allowed: 'rgb_array' or None", key="render_mode", value=render_mode)
        self.render_mode = render_mode
        if isinstance(overrides, str):
            raise ConfigError(
                "must be a sequence of 'key=value' strings", key="overrides", value=overrides
            )
        spec, file = load_scenario(scenario, list(overrides))
        self.scenario_spec, self.scenario_file = spec, file
        parts = build(spec)
        self.vehicle, self.mission = parts["vehicle"], parts["mission"]
        kw = dict(parts["kwargs"])
        for k in ("log_interval", "adaptive_log_interval", "scenario", "seed"):
            kw.pop(k)
        self._build_kwargs = kw
        self.actuators = kw["actuators"]
        integ = kw["integrator"]
        if not hasattr(integ, "dt"):
            raise ConfigError(
                "the environment steps the fixed-step engines (exponential_rk4, rk4, "
                "multirate_rk4)",
                key="integrator.kind",
                value=spec.integrator.kind,
            )
        if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError("must be a finite number > 0 [Hz]", key="rate_hz", value=rate_hz)
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        if action not in ("wrench", "thrust"):
            raise ConfigError("allowed: 'wrench', 'thrust'", key="action", value=action)
        self.action_kind = action
        self.f_max = np.zeros(0) if self.actuators is None else np.array(self.actuators.f_max)
        if action == "thrust" and self.actuators is None:
            raise ConfigError(
                "per-thruster actions need thrusters; set actuators.mode to 'allocated', "
                "'static' or 'full'",
                key="action",
                value=action,
            )
        if wrench_scale is None:
            alloc = self.actuators
            if alloc is None:
                from auvtrack.sim.actuation import ActuatorSetup

                try:
                    alloc = ActuatorSetup.build(self.vehicle)
                except ConfigError as exc:
                    raise ConfigError(
                        f"ideal actuators and a vehicle without thrusters ({exc}): give "
                        "wrench_scale",
                        key="wrench_scale",
                    ) from None
            scale = achievable_wrench(alloc.allocator.b_pinv, alloc.f_max)
        else:
            scale = np.array(wrench_scale, dtype=float)
        if scale.shape != (6,) or not np.all(np.isfinite(scale)) or not np.all(scale > 0):
            raise ConfigError(
                "must be 6 finite numbers > 0 [N, N, N, N m, N m, N m]",
                key="wrench_scale",
                value=scale.tolist(),
            )
        self.wrench_scale = scale
        n_act = 6 if action == "wrench" else self.f_max.shape[0]
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        self._action_shape = (n_act,)
        ahead = np.array(lookahead, dtype=float).reshape(-1)
        if ahead.size == 0 or not np.all(np.isfinite(ahead)) or not np.all(ahead > 0):
            raise ConfigError(
                "must be one or more finite times > 0 [s]", key="lookahead", value=lookahead
            )
        self.lookahead = tuple(float(h) for h in ahead)
        if not (isinstance(obs_clip, int | float) and math.isfinite(obs_clip) and obs_clip > 0):
            raise ConfigError("must be a finite number > 0", key="obs_clip", value=obs_clip)
        self.obs_clip = float(obs_clip)
        self.obs_scale = observation_scales(ahead.size)
        n_obs = self.obs_scale.shape[0]
        self.observation_space = spaces.Box(
            -self.obs_clip, self.obs_clip, (n_obs,), dtype=np.float32
        )
        self.reward_weights = reward_weights or RewardWeights()
        if max_position_error is not None and not (
            isinstance(max_position_error, int | float) and max_position_error > 0
        ):
            raise ConfigError(
                "must be a number > 0 [m] or None", key="max_position_error",
                value=max_position_error,
            )
        self.max_position_error = (
            math.inf if max_position_error is None else float(max_position_error)
        )
        self.randomization: Randomization | None = (
            Randomization() if randomize is True else (randomize or None)
        )
        if self.randomization is not None and not isinstance(self.randomization, Randomization):
            raise ConfigError(
                "must be True, False or a Randomization", key="randomize", value=randomize
            )
        if self.randomization is not None:
            self._check_payload(self.randomization)

        # the sample grid: t_k = t0 + k T, and the reference at t_k + h_j (held at its end)
        self.t0 = 0.0  # as simulate() runs a scenario
        ref = self.mission.reference
        duration = spec.duration if spec.duration is not None else float(ref.t_end) - self.t0
        self.t_end = self.t0 + duration
        n_samples = max(1, math.ceil(duration * self.rate_hz - 1e-9))
        tk = self.t0 + self.period * np.arange(n_samples + 1)
        times = np.minimum(tk[:, None] + ahead[None, :], float(ref.t_end))
        eta_r, _, _ = ref.evaluate_many(times.reshape(-1))
        self._ahead = np.ascontiguousarray(eta_r.reshape(n_samples + 1, ahead.size, 6))
        self.n_samples = n_samples

        self._hold_obj = _Held()
        self._loop: ClosedLoop | None = None
        self._done = True
        self._fig: Any = None
        self._track = np.zeros((n_samples + 2, 4))
        self._obs = np.empty(n_obs)
        self._terms = np.empty(3)

    # ------------------------------------------------------------------------------------
    def _check_payload(self, r: Randomization) -> None:
        dry = float(self.vehicle.spec.rigid_body.mass)
        frac = self.scenario_spec.checks.max_payload_fraction
        picks = [v.mass for v in self.mission.variations() if isinstance(v, SamplePickup)]
        total = sum(picks) * r.pickup_mass_factor[1]
        if total > frac * dry:
            raise ConfigError(
                f"the randomised sample pickups may add {total:g} kg to a vehicle of {dry:g} kg "
                f"dry mass, more than checks.max_payload_fraction = {frac:g} allows",
                key="randomize.pickup_mass_factor",
                value=r.pickup_mass_factor,
            )
        for v in self.mission.variations():
            if isinstance(v, Sloshing) and v.mass * r.slosh_mass_factor[1] > frac * dry:
                raise ConfigError(
                    f"a randomised sloshing mass may reach {v.mass * r.slosh_mass_factor[1]:g} "
                    f"kg, more than checks.max_payload_fraction = {frac:g} of {dry:g} kg",
                    key="randomize.slosh_mass_factor",
                    value=r.slosh_mass_factor,
                )

    def _randomized(self) -> tuple[Any, Any, dict[str, Any]]:
        """The mission and current of this episode, drawn from ``np_random`` (in a fixed
        order: pickups, sloshings, current), and what was drawn."""
        mission, current = self.mission, self._build_kwargs["current"]
        r = self.randomization
        if r is None:
            return mission, current, {}
        rng = self.np_random
        new: list[Any] = []
        drawn: dict[str, Any] = {"pickups": [], "sloshing": []}
        for v in mission.variations():
            if isinstance(v, SamplePickup):
                f = float(rng.uniform(*r.pickup_mass_factor))
                off = rng.uniform(-r.pickup_position_m, r.pickup_position_m, 3)
                pos = tuple(float(p + o) for p, o in zip(v.position, off, strict=True))
                v = v.model_copy(update={"mass": v.mass * f, "position": pos})
                drawn["pickups"].append({"time": v.time, "mass": v.mass, "position": list(pos)})
            elif isinstance(v, Sloshing):
                fm = float(rng.uniform(*r.slosh_mass_factor))
                fa = float(rng.uniform(*r.slosh_amplitude_factor))
                hz = float(rng.uniform(*r.slosh_frequency_hz))
                v = v.model_copy(
                    update={"mass": v.mass * fm, "amplitude": v.amplitude * fa, "frequency_hz": hz}
                )
                drawn["sloshing"].append(
                    {"mass": v.mass, "amplitude": v.amplitude, "frequency_hz": hz}
                )
            new.append(v)
        speed = float(rng.uniform(*r.current_speed_m_s))
        heading = float(rng.uniform(0.0, 2.0 * math.pi))
        vc = (speed * math.cos(heading), speed * math.sin(heading), 0.0)
        base = current.velocity
        current = current.model_copy(
            update={"velocity": tuple(float(b + c) for b, c in zip(base, vc, strict=True))}
        )
        drawn["current_n"] = list(current.velocity)
        return replace(mission, _variations=tuple(new)), current, drawn

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: the scenario's run built afresh (its random parts seeded from
        ``np_random``, domain randomisation drawn from it), the vehicle at its initial state
        at t0. ``options`` takes no keys (yet)."""
        super().reset(seed=seed)
        if options:
            raise ConfigError("takes no keys", key="options", value=sorted(options))
        run_seed = int(self.np_random.integers(0, 2**31 - 1))
        mission, current, drawn = self._randomized()
        kw = dict(self._build_kwargs, current=current)
        ctrl = PythonController(self._hold_obj, rate_hz=self.rate_hz, name="agent")
        loop = ClosedLoop.build(self.vehicle, mission, ctrl, seed=run_seed, **kw)
        driver = loop.driver
        assert driver is not None
        integ = loop.integrator
        dt = integ.dt  # type: ignore[union-attr]
        n = loop.x0.shape[0]
        n_chain = 0 if loop.chain is None else loop.chain.n
        work = rk4_workspace(n, n_chain)
        work[0][:] = loop.x0
        self._work = work
        self._hist = np.zeros((3, 3, max(1, n_chain)))
        self._etd = no_exponential()
        self._chain_sub = 0
        if isinstance(integ, MultirateRK4):
            self._chain_sub = integ.substeps
        elif isinstance(integ, ExponentialRK4):
            self._chain_sub = integ.chain_substeps
            self._etd = exponential_arrays(
                loop.ctx, dt, integ.saturation_margin, integ.fallback_split
            )
        self._counts = np.zeros(4, dtype=np.int64)
        self._n_steps = driver.n_steps
        self._m = driver.m
        self._dt = dt
        self._t_buf = np.empty(4)
        self._x_buf = np.empty((4, n))
        # no sensors here: the segment's sensing arguments empty (the observation is the
        # true state's, docs/gym.md)
        self._sensing = driver.sensing_arrays(n)
        self._seg = entry_point(
            segment,
            (
                work[0], self.t0, dt, 0, 0, self._n_steps, loop.t_end, loop.breaks, self._m,
                loop.ctx, self._t_buf, self._x_buf, self._chain_sub, self._hist, self._etd,
                self._counts, work, True, driver.buf, 0.0, *self._sensing,
            ),
        )
        self._loop, self._driver = loop, driver
        self._k = 0
        self._t = self.t0
        self._done = False
        self._status = "running"
        self._track[:] = np.nan
        self._track[0, 0], self._track[0, 1:] = self.t0, loop.x0[0:3]
        obs = self._observation(0)
        info: dict[str, Any] = {"t": self.t0, "run_seed": run_seed}
        if drawn:
            info["randomized"] = drawn
        return obs, info

    def _observation(self, k: int) -> np.ndarray:
        observe(
            self._driver.buf, self._ahead[k], self.obs_scale, self.obs_clip, self._obs,
            self._terms,
        )
        return self._obs.astype(np.float32)

    def _command(self, action: Any) -> tuple[np.ndarray, Any]:
        """The action checked (shape, finite, in [-1, 1]) as float64, and the command it
        asks for (a wrench, or a Command with the thrusts)."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._action_shape:
            raise ValueError(
                f"action of shape {a.shape}; this environment's actions have shape "
                f"{self._action_shape} ({self._action_text()}, normalised to [-1, 1])"
            )
        v = a.tolist()
        # a nan makes the sum non-finite (min and max of a list with nan depend on its order)
        if not (min(v) >= -1.0 and max(v) <= 1.0 and math.isfinite(sum(v))):
            raise ValueError(
                f"action {v} is not in [-1, 1] (or not finite): actions are normalised "
                f"({self._action_text()}); clip them, e.g. np.clip(a, -1, 1)"
            )
        if self.action_kind == "wrench":
            return a, a * self.wrench_scale
        return a, Command(thrust=a * self.f_max)

    def _action_text(self) -> str:
        if self.action_kind == "wrench":
            return "the body wrench divided by wrench_scale"
        return f"the thrust of each of the {self.f_max.shape[0]} thrusters divided by f_max"

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the action for one controller period and integrate over it (module
        docstring); the observation at the period's end (docs/gym.md)."""
        if self._done:
            raise gymnasium.error.ResetNeeded(
                "step() called before reset()"
                if self._loop is None
                else f"the episode ended at t = {self._t:.6g} s ({self._status}); call reset()"
            )
        a, cmd = self._command(action)
        driver, loop = self._driver, self._loop
        assert loop is not None
        begin = self._k * self._m
        self._hold_obj.command = cmd
        if not driver.update(begin):  # pragma: no cover - the action was checked above
            raise ValueError(driver.failure)
        work = self._work
        x = work[0]
        if begin == 0:
            self._start_chains(loop, x)
        else:
            self._hist[2, 0, 0] = 0.0  # the chain inputs jump: no extrapolation across
        end = min(begin + self._m, self._n_steps)
        st, _, t_stop, bad, _ = self._seg(
            x, self.t0, self._dt, begin, end, self._n_steps, loop.t_end, loop.breaks, self._m,
            loop.ctx, self._t_buf, self._x_buf, self._chain_sub, self._hist, self._etd,
            self._counts, work, True, driver.buf, 0.0, *self._sensing,
        )
        self._k += 1
        obs = self._observation(self._k)
        w = self.reward_weights
        tp, ta, tv = self._terms.tolist()
        effort = float(a @ a)  # ||a||^2
        r_p, r_a, r_v = -w.position * tp, -w.attitude * ta, -w.velocity * tv
        r_u = -w.effort * effort
        info: dict[str, Any] = {
            "t": 0.0,
            "status": "running",
            "reward_position": r_p,
            "reward_attitude": r_a,
            "reward_velocity": r_v,
            "reward_effort": r_u,
            "reward_termination": 0.0,
        }
        terminated = truncated = False
        if st != OK:
            terminated = True
            self._t = t_stop
            self._status = STATUS[st]
            info["message"] = self._message(st, t_stop, bad)
        else:
            self._t = self.t0 + end * self._dt if end < self._n_steps else loop.t_end
            buf = driver.buf
            e_pos = math.sqrt(
                (buf[0] - buf[12]) ** 2 + (buf[1] - buf[13]) ** 2 + (buf[2] - buf[14]) ** 2
            )
            info["position_error_m"] = e_pos
            if e_pos > self.max_position_error:
                terminated = True
                self._status = "position_error"
                info["message"] = (
                    f"position error {e_pos:.4g} m at t = {self._t:.6g} s is beyond "
                    f"max_position_error = {self.max_position_error:g} m"
                )
            elif end == self._n_steps:
                truncated = True
                self._status = "completed"
            self._track[self._k, 0], self._track[self._k, 1:] = self._t, x[0:3]
        if terminated:
            info["reward_termination"] = -w.termination
        info["t"], info["status"] = self._t, self._status
        self._done = terminated or truncated
        reward = r_p + r_a + r_v + r_u + info["reward_termination"]
        return obs, reward, terminated, truncated, info

    def _start_chains(self, loop: ClosedLoop, x: np.ndarray) -> None:
        """The thruster chains start in steady state under the first command, as
        :meth:`ClosedLoop.build` starts them under a controller's first sample (which for
        the env is the first action, not known when the run was built)."""
        if loop.chain is not None:
            start_chains(
                loop.ctx, loop.chain, x, self.t0, bool(loop.actuators.inflow_known), True
            )

    def _message(self, st: int, t_stop: float, bad: int) -> str:
        assert self._loop is not None
        names = self._loop.state_names
        if STATUS[st] == "failed" and bad < 0:
            return (
                f"the engine stopped at t = {t_stop:.6g} s: pitch within the limit of +-90 deg "
                "(Euler-angle kinematics singular) or the model could not be evaluated"
            )
        where = f" (state '{names[bad]}')" if 0 <= bad < len(names) else ""
        return f"the engine stopped at t = {t_stop:.6g} s: {STATUS[st]}{where}"

    # ------------------------------------------------------------------------------------
    def truth(self) -> dict[str, Any]:
        """The instant t [s], the true state and what is applied now (copies): eta_n (6,)
        [m, rad], nu_b (6,) [m/s, rad/s], the held wrench tau_cmd_b (6,) [N, N m] and the
        held thrusts f_cmd (n_thrusters,) [N] (meaningful when the action commands the
        thrusters)."""
        if self._loop is None:
            raise gymnasium.error.ResetNeeded("call reset() first")
        x = self._work[0]
        return {
            "t": self._t,
            "eta_n": x[0:6].copy(),
            "nu_b": x[6:12].copy(),
            "tau_cmd_b": self._driver.held.copy(),
            "f_cmd": self._driver.held_f.copy(),
        }

    def as_controller(
        self, policy: Callable[[np.ndarray], Any], name: str = "policy"
    ) -> PythonController:
        """``policy`` (observation -> action) as a plain-Python controller at ``rate_hz`` for
        :func:`auvtrack.simulate` or a scenario: it sees this environment's observation
        (from the controller's measurement) and its action becomes the command as in
        :meth:`step` (no delay)."""
        return PythonController(_PolicyController(self, policy), rate_hz=self.rate_hz, name=name)

    # ------------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """The current frame (rgb_array): the plan view (east, north) of the reference path,
        the track so far, the vehicle and its heading and the look-ahead points; beside it
        the depth against time. An (H, W, 3) uint8 array."""
        if self.render_mode is None:
            return None
        if self._loop is None:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if self._fig is None:
            fig = Figure(figsize=(8, 4), dpi=80)
            FigureCanvasAgg(fig)
            ax_xy, ax_z = fig.subplots(1, 2)
            ref = self._ahead[:, 0, :]
            tk = self.t0 + self.period * np.arange(ref.shape[0])
            ax_xy.plot(ref[:, 1], ref[:, 0], color="0.6", lw=1, label="reference")
            ax_xy.set_xlabel("east y [m]")
            ax_xy.set_ylabel("north x [m]")
            ax_xy.set_aspect("equal", adjustable="datalim")
            ax_z.plot(tk, ref[:, 2], color="0.6", lw=1)
            ax_z.invert_yaxis()
            ax_z.set_xlabel("t [s]")
            ax_z.set_ylabel("depth z [m]")
            (self._l_xy,) = ax_xy.plot([], [], color="C0", lw=1.5, label="vehicle")
            (self._l_head,) = ax_xy.plot([], [], color="C3", lw=2)
            (self._l_ahead,) = ax_xy.plot([], [], "o", color="C2", ms=3, label="look-ahead")
            (self._l_z,) = ax_z.plot([], [], color="C0", lw=1.5)
            ax_xy.legend(loc="best", fontsize=7)
            fig.tight_layout()
            self._fig, self._ax_xy = fig, ax_xy
        tr = self._track[: self._k + 1]
        x = self._work[0]
        self._l_xy.set_data(tr[:, 2], tr[:, 1])
        self._l_z.set_data(tr[:, 0], tr[:, 3])
        psi = float(x[5])
        self._l_head.set_data([x[1], x[1] + 2 * math.sin(psi)], [x[0], x[0] + 2 * math.cos(psi)])
        ah = self._ahead[min(self._k, self._ahead.shape[0] - 1)]
        self._l_ahead.set_data(ah[:, 1], ah[:, 0])
        self._ax_xy.set_title(f"t = {self._t:.1f} s ({self._status})", fontsize=9)
        canvas = self._fig.canvas
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self._fig = None


class _PolicyController:
    """A policy on observations as a plain-Python controller (:meth:`TrackPathEnv.
    as_controller`): the measurement -> the env's observation -> the policy -> the env's
    command."""

    def __init__(self, env: TrackPathEnv, policy: Callable[[np.ndarray], Any]) -> None:
        self.env, self.policy = env, policy
        self.buf = np.zeros(24)
        self.obs = np.empty(env.obs_scale.shape[0])
        self.terms = np.empty(3)

    def reset(self, setup: ControllerSetup) -> None:
        if abs(setup.t0 - self.env.t0) > 1e-12 or abs(setup.period - self.env.period) > 1e-15:
            raise ConfigError(
                "the policy's environment runs from t0 = "
                f"{self.env.t0:g} s at {self.env.rate_hz:g} Hz",
                key="controller",
            )

    def update(self, t: float, m: Measurement) -> Any:
        env = self.env
        k = round((t - env.t0) / env.period)
        b = self.buf
        b[0:6], b[6:12], b[12:18], b[18:24] = m.eta_n, m.nu_b, m.eta_r_n, m.eta_r_dot_n
        observe(b, env._ahead[k], env.obs_scale, env.obs_clip, self.obs, self.terms)
        _, cmd = env._command(self.policy(self.obs.astype(np.float32)))
        return cmd if isinstance(cmd, Command) else Command(tau_b=cmd)


class PDPolicy:
    """The shipped reference policy: a PD law on the observation alone, a = clip(-(K_p e +
    K_d e_v), -1, 1) with e the pose error (observation entries 0-5) and e_v the velocity
    error (entries 6-11), gains in the observation's and the action's normalised units
    (docs/gym.md, "Reference policy"). For ``action="wrench"`` only.

    Parameters
    ----------
    kp, kd : (6,) float
        Per DOF (surge, sway, heave, roll, pitch, yaw).
    """

    def __init__(
        self,
        kp: Sequence[float] = (0.3, 0.3, 0.3, 0.2, 0.2, 0.2),
        kd: Sequence[float] = (0.4, 0.4, 0.4, 0.3, 0.3, 0.3),
    ) -> None:
        self.kp = np.array(kp, dtype=float)
        self.kd = np.array(kd, dtype=float)
        if self.kp.shape != (6,) or self.kd.shape != (6,):
            raise ConfigError("kp and kd must have 6 entries", key="kp")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        a = -(self.kp * o[0:6] + self.kd * o[6:12])
        return np.clip(a, -1.0, 1.0).astype(np.float32)
