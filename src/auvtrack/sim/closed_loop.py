"""The closed-loop assembly: everything a run integrates, built once and named.

:meth:`ClosedLoop.build` takes (vehicle, mission, controller, actuators, environment, initial
state, attitude, seed) and the engine, and resolves them into one frozen record: the
vehicle with its variations (the mission's, re-seeded), the reference, the controller
through its contract (:class:`~auvtrack.control.base.LoopLaw`, or a plain-Python one and
its driver), the actuator stage, the loop's context (:class:`~auvtrack.sim.loop.LoopContext`,
read by name), the initial state x0 with its named slices and one name per state, and the
breakpoints the engine lands on. :func:`auvtrack.sim.engine.simulate` is this build, then
the drive (the integration and the monitors, chunk by chunk) and the record (the result).

The engine's step is part of the assembly only where the loop needs it: a sampled
controller's sample and effect instants are whole numbers of steps, and its first sample
(at t0) sets the thrusters' initial steady state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from auvtrack.actuators.faults import ThrusterFault, fault_table
from auvtrack.actuators.observer import N_CHAIN
from auvtrack.control.base import (
    EXTERNAL,
    OPEN_LOOP,
    LoopLaw,
    PythonController,
    Sampled,
)
from auvtrack.dynamics.environment import Current, Wrench, current_at
from auvtrack.dynamics.kinematics import jacobian_inv, quaternion_from_euler
from auvtrack.dynamics.vehicle import Vehicle
from auvtrack.errors import ConfigError
from auvtrack.sensing.setup import SensingSpec
from auvtrack.sim.actuation import allocation_work
from auvtrack.sim.integrators import (
    RK4,
    ExponentialRK4,
    Integrator,
    MultirateRK4,
    ScipyReference,
)
from auvtrack.sim.loop import (
    ALLOC_PINV,
    B_F_IDEAL,
    B_VA,
    EULER,
    IDEAL,
    QUATERNION,
    SAT_NONE,
    SIG_F,
    LoopContext,
    control_signals,
    make_context,
    track_thrust_error,
)
from auvtrack.sim.result import DIMS
from auvtrack.sim.sampled import SampledDriver
from auvtrack.sim.sensing_loop import SensingSuite

#: Default margin to theta = +-90 deg within which Euler-angle kinematics stop the run [rad].
PITCH_MARGIN = math.radians(5.0)


@dataclass(frozen=True)
class InitialState:
    """Initial pose eta_n = [x, y, z, phi, theta, psi] (NED [m], [rad]) and velocity
    nu_b = [u, v, w, p, q, r] relative to the water (body frame [m/s], [rad/s])."""

    eta: tuple[float, ...] = (0.0,) * 6
    nu: tuple[float, ...] = (0.0,) * 6


def as_wrench(
    value: Wrench | tuple[float, ...] | list[float] | np.ndarray | None, key: str
) -> Wrench:
    """A thrust or cable input as a :class:`Wrench` (None: zero; 6 numbers: constant)."""
    if value is None:
        return Wrench()
    if isinstance(value, Wrench):
        return value
    arr = np.asarray(value, dtype=float)
    if arr.shape != (6,):
        raise ConfigError("a wrench must have 6 components [N, N m]", key=key, value=value)
    return Wrench(base=tuple(float(a) for a in arr))  # type: ignore[arg-type]


def plant_state_names(attitude: str) -> list[str]:
    """Names of the plant's states (Euler: eta, nu; quaternion: p, q, nu)."""
    if attitude == "euler":
        return [f"eta_n.{c}" for c in DIMS["pose"]] + [f"nu_b.{c}" for c in DIMS["twist"]]
    return (
        [f"p_n.{c}" for c in DIMS["xyz"]]
        + [f"q_nb.{c}" for c in DIMS["quat"]]
        + [f"nu_b.{c}" for c in DIMS["twist"]]
    )


def start_chains(
    ctx: LoopContext, chain: Any, x: np.ndarray, t0: float, inflow_known: bool, track: bool
) -> None:
    """Put the thruster chains of state ``x`` (its last ``chain.n * N_CHAIN`` entries) in
    steady state under the thrust the loop asks for at t0 (the controller's command, or a
    sampled one's held first command), in place, and start the thrust error's running
    maximum from there (``track``; the evaluation here, at rest chains, does not count)."""
    n_thr = chain.n
    x[-n_thr * N_CHAIN :] = 0.0
    control_signals(t0, t0, x, ctx, np.zeros(x.shape[0]))
    sig = ctx.signals
    f0 = sig[SIG_F + B_F_IDEAL * n_thr : SIG_F + (B_F_IDEAL + 1) * n_thr].copy()
    va0 = sig[SIG_F + B_VA * n_thr : SIG_F + (B_VA + 1) * n_thr].copy()
    x[-n_thr * N_CHAIN :] = chain.initial_state(f0, va0 if inflow_known else 0.0 * va0, va0)
    track_thrust_error(ctx, track)


@dataclass(frozen=True)
class ClosedLoop:
    """One run's system, resolved (module docstring). Frozen: its fields are not
    reassigned; the context's workspaces (and a sampled controller's driver) are what a run
    writes into, so a ClosedLoop drives one run.

    Attributes
    ----------
    vehicle : Vehicle
        With its variations (the mission's events added, random ones re-seeded).
    mission : object or None
        As given (a Mission or a Reference).
    reference : Reference or None
    controller : object or None
        As given: a :class:`LoopLaw`, a :class:`Sampled` law or a :class:`PythonController`.
    law : LoopLaw or None
        The law the loop evaluates (``controller.compiled_law()``; that of a Sampled one).
    sampled : bool
        A compiled law run digitally (:class:`Sampled`).
    controller_code : int
        The loop's controller code (OPEN_LOOP, SPEED_GRADIENT, PID, EXTERNAL).
    context_fields : dict
        The law's record in the context (``LoopLaw.context_fields``).
    actuators : ActuatorSetup or None
    chain : ChainSetup or None
        The full thruster chains of ``actuators`` (None otherwise).
    ctx : LoopContext
    x0 : (n,) ndarray
        The initial state (plant, the law's state, the chains in steady state).
    slices : dict of str to slice
        Where each part is in x: ``eta`` and ``nu`` (Euler) or ``p``, ``q``, ``nu``
        (quaternion), ``controller`` (the law's state) and ``chains``.
    state_names : tuple of str
        One name per state.
    breaks : (m,) ndarray
        Instants strictly inside the run where an input or parameter jumps, or the
        reference's jerk does.
    t0, t_end : float
    attitude : {"euler", "quaternion"}
    pitch_margin, cos_pitch_limit : float
    seed : int
    initial : InitialState
    thrust, cable : Wrench
    current : Current
    integrator : Integrator
        The engine as it runs (multirate and exponential RK4 become classical RK4 without
        thruster chains: nothing is stiff then), its fields checked.
    driver : SampledDriver or None
        The sample-and-hold driver of a sampled controller (its first sample taken).
    faults : tuple of ThrusterFault
        The physical thruster faults of the run: the mission's ``thruster_fault`` events,
        then those given (``faults``); their instants are breakpoints (docs/faults.md).
    """

    vehicle: Vehicle
    mission: Any
    reference: Any
    controller: Any
    law: LoopLaw | None
    sampled: bool
    controller_code: int
    context_fields: dict[str, Any]
    actuators: Any
    chain: Any
    ctx: LoopContext
    x0: np.ndarray
    slices: dict[str, slice]
    state_names: tuple[str, ...]
    breaks: np.ndarray
    t0: float
    t_end: float
    attitude: Literal["euler", "quaternion"]
    pitch_margin: float
    cos_pitch_limit: float
    seed: int
    initial: InitialState
    thrust: Wrench
    cable: Wrench
    current: Current
    integrator: Integrator
    driver: SampledDriver | None
    faults: tuple[ThrusterFault, ...] = ()

    @property
    def duration(self) -> float:
        return self.t_end - self.t0

    def provenance(self) -> dict[str, Any]:
        """The run's description for its result when no scenario is given."""
        return {
            "vehicle": self.vehicle.name,
            "vehicle_file": self.vehicle.source_file,
            "variations": [v.model_dump(mode="json") for v in self.vehicle.variations],
            "thrust": self.thrust.model_dump(mode="json"),
            "cable": self.cable.model_dump(mode="json"),
            "current": self.current.model_dump(mode="json"),
            "initial_state": {"eta": list(self.initial.eta), "nu": list(self.initial.nu)},
            "duration": self.duration,
            "attitude": self.attitude,
            "mission": None
            if self.mission is None
            else getattr(self.mission, "name", "reference"),
            "controller": None if self.controller is None else self.controller.describe(),
            "actuators": "ideal" if self.actuators is None else self.actuators.describe(),
            "faults": [f.model_dump(mode="json") for f in self.faults],
        }

    @classmethod
    def build(
        cls,
        vehicle: Vehicle,
        mission: Any = None,
        controller: Any = None,
        *,
        actuators: Any = None,
        duration: float | None = None,
        initial_state: InitialState | None = None,
        thrust: Wrench | tuple[float, ...] | np.ndarray | None = None,
        cable: Wrench | tuple[float, ...] | np.ndarray | None = None,
        current: Current | None = None,
        integrator: Integrator | None = None,
        attitude: Literal["euler", "quaternion"] = "euler",
        pitch_margin: float = PITCH_MARGIN,
        seed: int = 0,
        t0: float = 0.0,
        faults: tuple[ThrusterFault, ...] | list[ThrusterFault] = (),
        sensing: SensingSpec | None = None,
        sensing_base: Path | None = None,
    ) -> ClosedLoop:
        """Resolve and check a run's parts (the parameters of
        :func:`auvtrack.sim.engine.simulate`); ConfigError naming the key otherwise.

        ``faults``: physical thruster faults (:class:`ThrusterFault`) added to the
        mission's ``thruster_fault`` events; each names an existing thruster and an instant
        in [t0, t_end], and no two of one thruster share an instant (ConfigError naming
        ``faults[i]`` or the mission's ``events[i]``).

        ``sensing``: the run's sensors and estimator (:class:`SensingSpec`; relative sensor
        paths against ``sensing_base``); they need a sampled controller (``rate_hz``) and
        Euler attitude."""
        digital = controller
        sampled_law = controller if isinstance(controller, Sampled) else None
        if sampled_law is not None:
            controller = sampled_law.law  # the law itself below; the driver samples it
        reference = None
        if mission is not None:
            reference = getattr(mission, "reference", mission)
            if not hasattr(reference, "arrays"):
                raise ConfigError(
                    "must be a Mission or a Reference", key="mission", value=mission
                )
            if hasattr(mission, "variations") and callable(mission.variations):
                vehicle = vehicle.with_variations(*mission.variations())
            if duration is None:
                duration = float(reference.t_end) - t0
        if controller is not None:
            if reference is None:
                raise ConfigError("a controller needs a mission (reference path)", key="mission")
            if thrust is not None:
                raise ConfigError(
                    "give either a controller or an open-loop thrust, not both",
                    key="thrust",
                    value=thrust,
                )
            if attitude != "euler":
                raise ConfigError(
                    "the controllers use Euler angles (eq. (9)-(10)); quaternion "
                    "attitude is for open-loop runs",
                    key="attitude",
                    value=attitude,
                )
        if duration is None:
            raise ConfigError("required for an open-loop run", key="duration")
        if not duration > 0.0 or not math.isfinite(duration):
            raise ConfigError("must be a finite number > 0", key="duration", value=duration)
        if attitude not in ("euler", "quaternion"):
            raise ConfigError("allowed: 'euler', 'quaternion'", key="attitude", value=attitude)
        integ: Integrator = integrator if integrator is not None else ExponentialRK4()
        if initial_state is None and reference is not None:
            # start on the path, with the velocity of the path (the paper's case study)
            eta_r, deta_r, _ = reference.evaluate(t0)
            jinv = np.empty((6, 6))
            jacobian_inv(eta_r, jinv)
            initial_state = InitialState(eta=tuple(eta_r), nu=tuple(jinv @ deta_r))
        init = initial_state or InitialState()
        eta0 = np.asarray(init.eta, dtype=float)
        nu0 = np.asarray(init.nu, dtype=float)
        if eta0.shape != (6,) or nu0.shape != (6,):
            raise ConfigError("eta and nu must have 6 components", key="initial_state")
        cos_limit = math.sin(pitch_margin)
        if attitude == "euler" and abs(math.cos(eta0[4])) < cos_limit:
            raise ConfigError(
                f"initial pitch within {math.degrees(pitch_margin):g} deg of +-90 deg, where "
                "the Euler-angle kinematics are singular; use attitude='quaternion'",
                key="initial_state.eta[4]",
                value=float(eta0[4]),
            )

        ss = np.random.SeedSequence(seed)
        v_seed, c_seed, t_seed, k_seed = (int(s.generate_state(1)[0]) for s in ss.spawn(4))
        if vehicle.variations:
            vehicle = vehicle.with_variations(seed=v_seed)
        thrust_w, cable_w = as_wrench(thrust, "thrust"), as_wrench(cable, "cable")
        cur = current or Current()
        if mission is not None and hasattr(mission, "current_changes"):
            # the mission's current and cable events (absolute values; docs/missions.md)
            cur = cur.with_changes(*mission.current_changes())
            cable_w = cable_w.with_changes(*mission.cable_changes())
        t_sched = thrust_w.packed(t_seed)
        c_sched = cable_w.packed(k_seed)
        t_end = t0 + duration
        ctable = cur.table(t0, t_end, c_seed)

        # parameter and input jumps, and the knots of the reference (its jerk jumps there)
        ref_breaks = np.asarray(reference.breaks) if reference is not None else np.empty(0)
        breaks = np.unique(
            np.concatenate(
                [
                    vehicle.breakpoints(),
                    t_sched.breakpoints(),
                    c_sched.breakpoints(),
                    cur.breakpoints(),
                    ref_breaks,
                ]
            )
        )
        breaks = breaks[(breaks > t0) & (breaks < t_end)]
        # the controller through its contract: a law the loop evaluates (LoopLaw: its loop
        # code, state, context record, names), a plain-Python one (EXTERNAL), or none
        law: LoopLaw | None = None
        law_fields: dict[str, Any] = {}
        if controller is None:
            ctrl_kind = OPEN_LOOP
        elif isinstance(controller, LoopLaw):
            law = controller.compiled_law()
            ctrl_kind = controller.loop_code
            law_fields = controller.context_fields()
        elif isinstance(controller, PythonController):
            ctrl_kind = EXTERNAL
        else:
            raise ConfigError(
                "must be a law of the compiled loop (auvtrack.control.base.LoopLaw: "
                "SpeedGradient, ComputedTorque, PID), a Sampled one, or a PythonController",
                key="controller",
                value=type(controller).__name__,
            )
        act_mode, act_sat, act_inflow, act_arrays = IDEAL, SAT_NONE, True, None
        chain = None
        if actuators is not None:
            act_mode, act_sat = actuators.mode_code, actuators.saturation_code
            act_inflow = actuators.inflow_known
            act_arrays = actuators.context_arrays()
            chain = getattr(actuators, "chain", None)
        # the physical thruster faults: the mission's events, then those given; their
        # instants are breakpoints, so that no step straddles a jump of the delivered thrust
        all_faults: list[ThrusterFault] = []
        f_keys: list[str] = []
        f_files: list[str | None] = []
        if mission is not None and hasattr(mission, "thruster_faults"):
            # the mission checked its instants against itself; one after the end of a
            # shorter run is not reached, like the mission's other events
            m_keys = mission.thruster_fault_keys()
            for f, key in zip(mission.thruster_faults(), m_keys, strict=True):
                if f.time <= t_end:
                    all_faults.append(f)
                    f_keys.append(key)
                    f_files.append(getattr(mission, "source_file", None))
        for i, f in enumerate(faults):
            if not isinstance(f, ThrusterFault):
                raise ConfigError(
                    "must be a ThrusterFault (auvtrack.actuators.faults)",
                    key=f"faults[{i}]",
                    value=f,
                )
            all_faults.append(f)
            f_keys.append(f"faults[{i}]")
            f_files.append(None)
        fault_arrays = None
        if all_faults:
            n_thr = 0 if act_arrays is None or act_mode == IDEAL else len(act_arrays[2])
            f_lim = None if act_arrays is None or act_mode == IDEAL else act_arrays[2]
            fault_arrays = fault_table(all_faults, f_keys, f_files, n_thr, t0, t_end, f_lim)
            # (times, gain, offset, slope): the slope is zero but on efficiency ramps
            f_breaks = fault_arrays[0]
            breaks = np.unique(
                np.concatenate([breaks, f_breaks[(f_breaks > t0) & (f_breaks < t_end)]])
            )
        alloc_work = None
        alloc_method = ALLOC_PINV
        if actuators is not None:
            alloc_method = actuators.allocation_code
            alloc_work = allocation_work(actuators, fault_arrays, t_end)
            a_breaks = alloc_work.times
            breaks = np.unique(
                np.concatenate([breaks, a_breaks[(a_breaks > t0) & (a_breaks < t_end)]])
            )
        if chain is not None and controller is None:
            raise ConfigError(
                "full thruster dynamics need a controller (closed loop)", key="actuators"
            )
        if isinstance(integ, MultirateRK4 | ExponentialRK4) and chain is None:
            integ = RK4(dt=integ.dt)  # no thruster chains: nothing stiff, classical RK4
        if isinstance(digital, PythonController | Sampled) and not isinstance(
            integ, RK4 | MultirateRK4 | ExponentialRK4
        ):
            raise ConfigError(
                "a sampled controller runs with the fixed-step engines "
                "(exponential_rk4, rk4, multirate_rk4)",
                key="integrator",
                value=integ.name,
            )
        if actuators is not None and actuators.detector.observer and isinstance(
            integ, ScipyReference
        ):
            raise ConfigError(
                "the observer-based fault detector runs after every step of the fixed-step "
                "engines (exponential_rk4, rk4, multirate_rk4)",
                key="integrator",
                value=integ.name,
            )
        integ.check()
        n_ctrl = 0 if law is None else law.n_states
        ctx = make_context(
            EULER if attitude == "euler" else QUATERNION,
            vehicle.schedule,
            t_sched,
            c_sched,
            ctable.grid,
            ctable.values,
            cos_limit,
            controller=ctrl_kind,
            reference=None if reference is None else reference.arrays,
            **law_fields,
            actuator_mode=act_mode,
            saturation=act_sat,
            inflow_known=act_inflow,
            actuators=act_arrays,
            chain=None if chain is None else chain.arrays(),
            n_ctrl=n_ctrl,
            sampled=sampled_law is not None,
            faults=fault_arrays,
            alloc=alloc_work,
            alloc_method=alloc_method,
        )
        driver: SampledDriver | None = None
        if isinstance(digital, PythonController | Sampled):
            assert reference is not None and not isinstance(integ, ScipyReference)
            driver = SampledDriver(
                digital,
                ctx,
                vehicle,
                reference,
                t0,
                integ.dt,
                max(1, math.ceil(duration / integ.dt - 1e-9)),
                seed,
                np.zeros(0) if actuators is None else actuators.f_max,
            )
        if sensing is not None:
            if driver is None:
                raise ConfigError(
                    "sensors and an estimator need a sampled controller: give controller.rate_hz"
                    " (the estimate is read at its sample instants)",
                    key="sensing",
                )
            if attitude != "euler":
                raise ConfigError(
                    "sensing is built for the Euler-angle plant; use attitude = 'euler'",
                    key="attitude",
                    value=attitude,
                )
            known = None
            if getattr(controller, "known_current", False):
                grid, values = ctx.current_grid, ctx.current_values

                def known(t: float) -> np.ndarray:
                    out = np.empty(3)
                    current_at(t, grid, values, out)
                    return out

            assert not isinstance(integ, ScipyReference)  # a sampled controller refuses it
            driver.attach(
                SensingSuite(sensing, t0, t_end, integ.dt, driver.m, seed, known, sensing_base)
            )
        if law is not None:
            x0 = np.concatenate([eta0, nu0, law.initial_state()])
        elif attitude == "euler":
            x0 = np.concatenate([eta0, nu0])
        else:
            q0 = np.empty(4)
            quaternion_from_euler(eta0[3], eta0[4], eta0[5], q0)
            x0 = np.concatenate([eta0[:3], q0, nu0])
        n_plant = 12 if attitude == "euler" else 13
        if chain is not None:
            x0 = np.concatenate([x0, np.zeros(chain.n * N_CHAIN)])  # set below
        if driver is not None:
            # the first sample, at t0: nothing applied yet (zeros); its command is held
            # from t0 (or queued), and the thrusters start in steady state under what is
            # held (a controller that fails here stops the run at t0: drive() logs x0 alone)
            driver.start(x0)
        if chain is not None:
            # the thrusters start in steady state under the thrust the controller asks for;
            # solve_ivp's evaluations include rejected steps and Jacobian probes, so the
            # thrust error's running maximum is measured at the log points there
            start_chains(ctx, chain, x0, t0, act_inflow, not isinstance(integ, ScipyReference))

        slices = (
            {"eta": slice(0, 6), "nu": slice(6, 12)}
            if attitude == "euler"
            else {"p": slice(0, 3), "q": slice(3, 7), "nu": slice(7, 13)}
        )
        names = plant_state_names(attitude)
        if law is not None:
            slices["controller"] = slice(n_plant, n_plant + n_ctrl)
            names += law.state_names()
        if chain is not None:
            c0 = n_plant + n_ctrl
            slices["chains"] = slice(c0, c0 + chain.n * N_CHAIN)
            names += [f"chain{i}.{j}" for i in range(chain.n) for j in range(N_CHAIN)]
        if len(names) != x0.shape[0]:
            raise ConfigError(
                f"the controller names {len(names) - x0.shape[0] + n_ctrl} states but has "
                f"{n_ctrl}",
                key="controller",
                value=type(controller).__name__,
            )
        return cls(
            vehicle=vehicle,
            mission=mission,
            reference=reference,
            controller=digital,
            law=law,
            sampled=sampled_law is not None,
            controller_code=ctrl_kind,
            context_fields=law_fields,
            actuators=actuators,
            chain=chain,
            ctx=ctx,
            x0=x0,
            slices=slices,
            state_names=tuple(names),
            breaks=breaks,
            t0=t0,
            t_end=t_end,
            attitude=attitude,
            pitch_margin=pitch_margin,
            cos_pitch_limit=cos_limit,
            seed=seed,
            initial=init,
            thrust=thrust_w,
            cable=cable_w,
            current=cur,
            integrator=integ,
            driver=driver,
            faults=tuple(all_faults),
        )
