"""Scenario files: everything one run needs, as data (issue 6).

A scenario names a vehicle and a mission (shipped names or paths), the controller and its
gains, the actuator model, the environment (current, cable force), extra parameter
schedules, the initial state, the integrator and the outputs. It is validated as a whole
(unknown keys are errors with the nearest valid name), can be changed from the command line
with ``--set key=value`` (dotted keys, TOML values), and runs with :func:`run_scenario`.
A run depends only on (scenario, seed).

The shipped ``paper-case-study`` is what ``auvtrack run`` runs with no arguments.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from auvtrack.actuators.allocation import AllocationSpec
from auvtrack.actuators.observer import ObserverSpec
from auvtrack.control.pid import PIDGains
from auvtrack.control.speed_gradient import SpeedGradientGains
from auvtrack.dynamics.environment import Current, Wrench
from auvtrack.dynamics.variations import Variation
from auvtrack.errors import ConfigError
from auvtrack.io.config import (
    Frozen,
    PathSafeName,
    read_toml,
    resolve_file,
    shipped_files,
    validate,
)

Vec6 = tuple[float, float, float, float, float, float]


class SpeedGradientController(Frozen):
    """The paper's law (Section 3). ``gains``: a preset name (``paper``), a gains file, or
    the gains inline (K_p, K_v, gamma, adapt, leakage)."""

    kind: Literal["speed_gradient"] = "speed_gradient"
    gains: str | SpeedGradientGains = "paper"
    gamma_scale: float = Field(default=1.0, gt=0.0, allow_inf_nan=False)
    known_current: bool = False
    known_cable: bool = False


class ComputedTorqueController(Frozen):
    """Computed torque with the vehicle's nominal model (K_p, K_v from ``gains``)."""

    kind: Literal["computed_torque"] = "computed_torque"
    gains: str | SpeedGradientGains = "paper"
    model_error: float = Field(default=0.0, gt=-1.0, allow_inf_nan=False)
    known_current: bool = False
    known_cable: bool = False


class PIDController(Frozen):
    """The nonlinear PID. ``gains``: PID gains inline, or the name (or file) of a
    speed-gradient preset whose closed-loop bandwidth the PID is matched to
    (docs/controller.md, "Baselines"; ``"paper"`` by default, so ``--set
    controller.kind=pid`` gives the matched PID)."""

    kind: Literal["pid"] = "pid"
    gains: str | PIDGains = "paper"
    integral_time: float = Field(default=5.0, gt=0.0, allow_inf_nan=False)
    known_current: bool = False
    known_cable: bool = False


ControllerSpec = Annotated[
    SpeedGradientController | ComputedTorqueController | PIDController,
    Field(discriminator="kind"),
]


class StaticSpec(Frozen):
    """Static characteristic (4)/(39); K1 defaults to the vehicle's rotor constant."""

    k1: float | None = Field(default=None, gt=0.0)
    k2: float = Field(default=0.0, ge=0.0)
    inflow_known: bool = True


class FullSpec(Frozen):
    """Full thruster dynamics (paper Sections 4-6): the thruster model file (shipped name or
    path, :mod:`auvtrack.actuators.motor`), the observer settings, and whether the set-point
    uses the true inflow."""

    thruster_model: str = "rexrov-2kn"
    observer: ObserverSpec = ObserverSpec()
    inflow_known: bool = True


class ActuatorsSpec(Frozen):
    """``ideal`` (the vehicle receives the commanded wrench), ``allocated`` (eq. (3) with
    saturation), ``static`` (allocation and the static thruster characteristic, Theorem 1's
    setting) or ``full`` (allocation and the full thruster dynamics, with or without the
    observer: Theorem 2's setting)."""

    mode: Literal["ideal", "allocated", "static", "full"] = "ideal"
    allocation: AllocationSpec = AllocationSpec()
    static: StaticSpec = StaticSpec()
    full: FullSpec = FullSpec()


class EnvironmentSpec(Frozen):
    current: Current = Current()
    cable: Wrench = Wrench()


class InitialSpec(Frozen):
    """The start: on the path with its velocity (``eta``/``nu`` empty), plus an offset;
    or an explicit pose and velocity."""

    eta: Vec6 | None = None
    nu: Vec6 | None = None
    offset_eta: Vec6 = (0.0,) * 6
    offset_nu: Vec6 = (0.0,) * 6


class IntegratorSpec(Frozen):
    """``exponential_rk4`` (the fast engine: fixed step ``dt`` or a named ``preset``, the
    thruster chains' linear part exact; classical RK4 without full thrusters), ``rk4``
    (fixed step ``dt``), ``multirate_rk4`` (RK4 at ``dt`` with the thruster chains
    sub-cycled ``substeps`` times per step) or ``reference`` (solve_ivp ``method`` with
    rtol/atol)."""

    kind: Literal["exponential_rk4", "rk4", "multirate_rk4", "reference"] = "exponential_rk4"
    preset: Literal["accurate", "default", "fast"] | None = None
    dt: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    substeps: int | None = Field(default=None, ge=2, multiple_of=2)
    saturation_margin: float = Field(default=0.9, gt=0.0, le=1.0)
    fallback_step: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    method: Literal["DOP853", "RK45", "Radau", "LSODA", "BDF"] = "DOP853"
    rtol: float = Field(default=1e-10, gt=0.0)
    atol: float = Field(default=1e-10, gt=0.0)
    log_interval: float = Field(default=0.1, gt=0.0, allow_inf_nan=False)
    adaptive_log_interval: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _step_given_once(self) -> IntegratorSpec:
        if self.preset is not None and self.kind != "exponential_rk4":
            raise ValueError(
                f"preset is a step of kind 'exponential_rk4', not of kind {self.kind!r}"
            )
        if self.preset is not None and self.dt is not None:
            raise ValueError("give dt or preset, not both")
        return self

    @property
    def step(self) -> float:
        """The fixed step [s]: ``dt``, else the ``preset``'s, else the kind's default
        (0.01 s for exponential_rk4, the verified closed-loop 0.005 s for RK4)."""
        from auvtrack.sim.integrators import EXPONENTIAL_PRESETS

        if self.dt is not None:
            return self.dt
        if self.kind == "exponential_rk4":
            return EXPONENTIAL_PRESETS[self.preset or "default"]
        return 0.005


class OutputSpec(Frozen):
    figures: bool = True
    report: bool = True
    formats: tuple[Literal["png", "svg"], ...] = ("png", "svg")


class ScenarioSpec(Frozen):
    """A whole scenario file."""

    name: PathSafeName  # a file without one takes its stem (load_scenario)
    description: str = ""
    seed: int = 0
    vehicle: str = "rexrov"
    mission: str = "sampling"
    duration: float | None = Field(default=None, gt=0.0)
    variations: tuple[Variation, ...] = ()
    controller: ControllerSpec = SpeedGradientController()
    actuators: ActuatorsSpec = ActuatorsSpec()
    environment: EnvironmentSpec = EnvironmentSpec()
    initial: InitialSpec = InitialSpec()
    integrator: IntegratorSpec = IntegratorSpec()
    output: OutputSpec = OutputSpec()

    @field_validator("duration")
    @classmethod
    def _finite_duration(cls, v: float | None) -> float | None:
        if v is not None and not math.isfinite(v):
            raise ValueError("must be finite")
        return v


def shipped_scenarios() -> dict[str, Path]:
    """Names and files of the scenarios shipped with the package."""
    return shipped_files("scenarios")


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.c=value`` -> (["a", "b", "c"], value), the value read as a TOML value
    (numbers, booleans, arrays, inline tables, quoted strings) or else as a bare string."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(
            "an override must read key=value with a dotted key (e.g. integrator.dt=0.01)",
            key="--set",
            value=text,
        )
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A copy of ``data`` with each ``key=value`` override set (tables created as needed)."""
    out = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node: Any = out
        for i, part in enumerate(path[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = {}
                node[part] = nxt
            elif not isinstance(nxt, dict):
                raise ConfigError(
                    f"'{'.'.join(path[: i + 1])}' is a value, not a table",
                    key="--set",
                    value=text,
                )
            node = nxt
        node[path[-1]] = value
    return out


def load_scenario(
    name_or_path: str | Path = "paper-case-study", overrides: list[str] | None = None
) -> tuple[ScenarioSpec, str]:
    """Validated scenario (shipped name or path) with overrides applied, and its file.

    A file without ``name`` takes its file's stem, validated as the name would be (it
    becomes the run directory's name).
    """
    path = resolve_file(name_or_path, "scenarios", "scenario")
    data = read_toml(path)
    data.setdefault("name", path.stem)
    data = apply_overrides(data, overrides or [])
    return validate(ScenarioSpec, data, file=path), str(path)


def _sg_gains(ref: str | SpeedGradientGains, key: str) -> SpeedGradientGains:
    if isinstance(ref, SpeedGradientGains):
        return ref
    if ref == "paper":
        from auvtrack.control.speed_gradient import paper_gains

        return paper_gains()
    from auvtrack.control.presets import load_gains

    try:
        return load_gains(ref)
    except ConfigError as exc:
        if exc.file is None:  # the name itself is unknown: the scenario's key is at fault
            raise ConfigError(exc.problem, key=key, value=ref) from exc
        raise ConfigError(exc.problem, file=exc.file, key=exc.key or key, value=ref) from exc


def build(spec: ScenarioSpec) -> dict[str, Any]:
    """Vehicle, mission, controller and the keywords of :func:`auvtrack.simulate`."""
    from auvtrack.control.computed_torque import ComputedTorque
    from auvtrack.control.pid import PID, matched_pid_gains
    from auvtrack.control.speed_gradient import SpeedGradient
    from auvtrack.dynamics.vehicle import load_vehicle
    from auvtrack.guidance.mission import load_mission
    from auvtrack.sim.actuation import ActuatorSetup
    from auvtrack.sim.engine import InitialState
    from auvtrack.sim.integrators import (
        FALLBACK_STEP,
        RK4,
        ExponentialRK4,
        MultirateRK4,
        ScipyReference,
    )

    vehicle = load_vehicle(spec.vehicle)
    if spec.variations:
        vehicle = vehicle.with_variations(*spec.variations)
    mission = load_mission(spec.mission)
    c = spec.controller
    controller: Any
    if isinstance(c, SpeedGradientController):
        g = _sg_gains(c.gains, "controller.gains")
        if c.gamma_scale != 1.0:
            g = g.model_copy(
                update={"gamma": [(np.asarray(x, float) * c.gamma_scale).tolist() for x in g.gamma]}
            )
        controller = SpeedGradient(g, known_current=c.known_current, known_cable=c.known_cable)
    elif isinstance(c, ComputedTorqueController):
        controller = ComputedTorque(
            vehicle,
            _sg_gains(c.gains, "controller.gains"),
            model_error=c.model_error,
            known_current=c.known_current,
            known_cable=c.known_cable,
        )
    else:
        if isinstance(c.gains, PIDGains):
            pid_gains = c.gains
        else:
            pid_gains = matched_pid_gains(
                _sg_gains(c.gains, "controller.gains"),
                vehicle.structure(0.0).M,
                integral_time=c.integral_time,
            )
        controller = PID(pid_gains, known_current=c.known_current, known_cable=c.known_cable)
    a = spec.actuators
    actuators = None
    i = spec.integrator
    if a.mode == "full":
        from auvtrack.actuators.motor import load_thruster_model

        if i.kind == "rk4" and i.step > 2.5e-4:
            raise ConfigError(
                f"full thruster dynamics are stiff (poles up to {max(a.full.observer.g3_poles):g}"
                " rad/s): use integrator.kind = 'exponential_rk4' or 'multirate_rk4' (or rk4"
                " with dt <= 2.5e-4)",
                key="integrator.kind",
                value=i.kind,
            )
        model = load_thruster_model(a.full.thruster_model)
        actuators = ActuatorSetup.build(
            vehicle,
            a.allocation,
            inflow_known=a.full.inflow_known,
            full=model,
            observer=a.full.observer,
        )
    elif a.mode != "ideal":
        static: Any = False
        if a.mode == "static":
            from auvtrack.actuators.thruster import StaticThrusterSpec

            static = StaticThrusterSpec.from_vehicle(vehicle, k1=a.static.k1, k2=a.static.k2)
        actuators = ActuatorSetup.build(
            vehicle, a.allocation, static=static, inflow_known=a.static.inflow_known
        )
    integrator: Any
    if i.kind == "exponential_rk4":
        integrator = ExponentialRK4(
            dt=i.step,
            substeps=i.substeps or 0,
            saturation_margin=i.saturation_margin,
            fallback_step=FALLBACK_STEP if i.fallback_step is None else i.fallback_step,
        )
    elif i.kind == "rk4":
        integrator = RK4(dt=i.step)
    elif i.kind == "multirate_rk4":
        integrator = MultirateRK4(dt=i.step, substeps=i.substeps or 20)
    else:
        integrator = ScipyReference(method=i.method, rtol=i.rtol, atol=i.atol)
    t0 = float(mission.reference.t_start)
    ref = mission.reference.derivatives(t0)
    if spec.initial.eta is None:
        from auvtrack.control.speed_gradient import errors_at

        eta = ref[0] + np.asarray(spec.initial.offset_eta)
        v_path = errors_at(eta, np.zeros(6), ref, np.zeros((6, 6)))["v_virt"]
        nu = v_path + np.asarray(spec.initial.offset_nu)
    else:
        eta = np.asarray(spec.initial.eta) + np.asarray(spec.initial.offset_eta)
        nu = np.asarray(spec.initial.nu or (0.0,) * 6) + np.asarray(spec.initial.offset_nu)
    return {
        "vehicle": vehicle,
        "mission": mission,
        "controller": controller,
        "kwargs": {
            "actuators": actuators,
            "current": spec.environment.current,
            "cable": spec.environment.cable,
            "integrator": integrator,
            "log_interval": i.log_interval,
            "adaptive_log_interval": i.adaptive_log_interval,
            "duration": spec.duration,
            "seed": spec.seed,
            "initial_state": InitialState(eta=tuple(eta), nu=tuple(nu)),
            "scenario": _record(spec, controller, mission),
        },
    }


def _record(spec: ScenarioSpec, controller: Any, mission: Any) -> dict[str, Any]:
    """The scenario as resolved, for the result and the manifest: the file's fields, the
    gains the controller actually uses (a preset name resolved), and the variations the
    mission's events induce (``mission_variations``, applied by the mission, not again)."""
    rec = spec.model_dump(mode="json")
    rec["integrator"]["dt"] = spec.integrator.step
    gains = getattr(controller, "gains", None)
    if gains is not None and hasattr(gains, "model_dump"):
        rec["controller"]["gains_source"] = rec["controller"].get("gains")
        rec["controller"]["gains"] = gains.model_dump(mode="json")
    variations = mission.variations() if callable(getattr(mission, "variations", None)) else ()
    rec["mission_variations"] = [v.model_dump(mode="json") for v in variations]
    return rec


def run_scenario(spec: ScenarioSpec, progress: Any = None, stream: Path | None = None) -> Any:
    """Simulate a scenario; ``progress(t, t_end)`` is called as the run advances; with
    ``stream`` the channels are written to that file as the run goes (``stream`` of
    :func:`auvtrack.sim.engine.simulate`)."""
    from auvtrack.sim.engine import simulate

    parts = build(spec)
    return simulate(
        parts["vehicle"],
        parts["mission"],
        parts["controller"],
        progress=progress,
        stream=stream,
        **parts["kwargs"],
    )
