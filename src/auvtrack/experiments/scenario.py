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
from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator

from auvtrack.actuators.allocation import AllocationSpec
from auvtrack.actuators.faults import OFFSET_KINDS, FaultDetectorSpec, ThrusterFault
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
from auvtrack.sensing.setup import SensingSpec

Vec6 = tuple[float, float, float, float, float, float]

#: The gains "preset" that scales the paper's gains to the scenario's vehicle.
SIMILAR = "similar"


class _Digital(Frozen):
    """``rate_hz`` [Hz]: run the law digitally at this rate (zero-order hold, its state
    advanced by its continuous law over each period; docs/python-controllers.md, "Compiled
    laws, sampled"); none: in continuous time. ``delay`` [s]: from a sample to its command
    taking effect (a sampled law only)."""

    rate_hz: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    delay: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _delay_needs_rate(self) -> _Digital:
        if self.delay and self.rate_hz is None:
            raise ValueError("a delay needs a sample rate: give controller.rate_hz too")
        return self


class SpeedGradientController(_Digital):
    """The paper's law (Section 3). ``gains``: a preset name (``paper``), a gains file, the
    gains inline (K_p, K_v, gamma, adapt, leakage), or ``similar`` (the paper's gains scaled
    to the vehicle, :func:`auvtrack.control.presets.similar_gains`). Left out: the preset
    the vehicle file names (``defaults.gains``), else ``similar``."""

    kind: Literal["speed_gradient"] = "speed_gradient"
    gains: str | SpeedGradientGains = SIMILAR
    gamma_scale: float = Field(default=1.0, gt=0.0, allow_inf_nan=False)
    known_current: bool = False
    known_cable: bool = False
    # robust adaptation (docs/controller.md, "Robust adaptation"): left out, the gains' own
    # (off in every shipped preset); a number applies to all 17 groups
    e_modification: float | list[float] | None = None
    dead_zone: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)
    projection_radius: float | list[float] | None = None

    @field_validator("e_modification", "projection_radius")
    @classmethod
    def _per_group(
        cls, v: float | list[float] | None, info: ValidationInfo
    ) -> float | list[float] | None:
        if v is None:
            return v
        values = [v] * 17 if isinstance(v, int | float) else list(v)
        if len(values) != 17:
            raise ValueError(f"a number or 17 numbers (one per group U_1..U_17), got {len(values)}")
        if info.field_name == "e_modification":
            if any(not (x >= 0.0 and math.isfinite(x)) for x in values):
                raise ValueError("e-modification nu_k must be finite numbers >= 0 (0: off)")
        elif any(not (x > 0.0 and math.isfinite(x)) for x in values):
            raise ValueError("projection radii M_k must be finite numbers > 0")
        return v

    def robust_update(self) -> dict[str, Any]:
        """The gains fields these keys set (those given)."""
        out: dict[str, Any] = {}
        for key in ("e_modification", "projection_radius"):
            v = getattr(self, key)
            if v is not None:
                out[key] = [float(v)] * 17 if isinstance(v, int | float) else [float(x) for x in v]
        if self.dead_zone is not None:
            out["dead_zone"] = float(self.dead_zone)
        return out


class ComputedTorqueController(_Digital):
    """Computed torque with the vehicle's nominal model (K_p, K_v from ``gains``, as for
    the speed-gradient law)."""

    kind: Literal["computed_torque"] = "computed_torque"
    gains: str | SpeedGradientGains = SIMILAR
    model_error: float = Field(default=0.0, gt=-1.0, allow_inf_nan=False)
    known_current: bool = False
    known_cable: bool = False


class PIDController(_Digital):
    """The nonlinear PID. ``gains``: PID gains inline, or the name (or file) of a
    speed-gradient preset whose closed-loop bandwidth the PID is matched to
    (docs/controller.md, "Baselines"; by default the vehicle's preset, as for the
    speed-gradient law, so ``--set controller.kind=pid`` gives the matched PID)."""

    kind: Literal["pid"] = "pid"
    gains: str | PIDGains = SIMILAR
    integral_time: float = Field(default=5.0, gt=0.0, allow_inf_nan=False)
    known_current: bool = False
    known_cable: bool = False


class PythonControllerSpec(Frozen):
    """A controller written in plain Python (docs/python-controllers.md): ``object`` names
    its class as ``"path/to/file.py:ClassName"`` (a relative path is read from the scenario
    file's folder), constructed with ``parameters`` as keywords, called at ``rate_hz`` [Hz]
    (required) with its command held and applied ``delay`` [s] after each sample. Running
    the scenario runs that file's code (docs/scenarios.md, "Trust")."""

    kind: Literal["python"]
    object: str = Field(min_length=1)
    rate_hz: float = Field(gt=0.0, allow_inf_nan=False)
    delay: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    parameters: dict[str, Any] = Field(default_factory=dict)


ControllerSpec = Annotated[
    SpeedGradientController | ComputedTorqueController | PIDController | PythonControllerSpec,
    Field(discriminator="kind"),
]

#: The controller kinds whose gains a vehicle's ``defaults.gains`` provides.
_GAINED = ("speed_gradient", "computed_torque", "pid")


class StaticSpec(Frozen):
    """Static characteristic (4)/(39); K1 defaults to the vehicle's rotor constant."""

    k1: float | None = Field(default=None, gt=0.0)
    k2: float = Field(default=0.0, ge=0.0)
    inflow_known: bool = True


class FullSpec(Frozen):
    """Full thruster dynamics (paper Sections 4-6): the thruster model file (shipped name or
    path, :mod:`auvtrack.actuators.motor`; left out: the one the vehicle file names,
    ``defaults.thruster_model``), the observer settings, and whether the set-point uses the
    true inflow."""

    thruster_model: str | None = Field(default=None, min_length=1)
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
    #: what the allocation learns of the thruster faults (docs/faults.md, "Detection")
    detector: FaultDetectorSpec = FaultDetectorSpec()

    @model_validator(mode="after")
    def _detector_needs_thrusters(self) -> ActuatorsSpec:
        if self.detector.active and self.mode == "ideal":
            raise ValueError(
                "a fault detector needs thrusters: mode 'allocated', 'static' or 'full' "
                "(with 'ideal' the vehicle receives the commanded wrench)"
            )
        if self.detector.observer and self.mode != "full":
            raise ValueError(
                f"detector kind 'observer' needs the full thruster chains (mode 'full'), not "
                f"mode {self.mode!r}: its residual's healthy part is the chains' thrust error"
            )
        return self


class EnvironmentSpec(Frozen):
    current: Current = Current()
    cable: Wrench = Wrench()


class InitialSpec(Frozen):
    """The start of the run, one of two:

    * on the path (``eta`` and ``nu`` left out): the path's pose at the start, plus
      ``offset_eta``, with the path's velocity there (the virtual velocity of eq. (10)),
      plus ``offset_nu``;
    * explicit: the pose ``eta`` (NED [m, rad]) plus ``offset_eta``, with the body velocity
      ``nu`` ([m/s, rad/s]; rest when left out) plus ``offset_nu``.

    ``nu`` without ``eta`` is refused rather than dropped: a start on the path takes the
    path's velocity (change it with ``offset_nu``). Every entry must be finite.
    """

    eta: Vec6 | None = None
    nu: Vec6 | None = None
    offset_eta: Vec6 = (0.0,) * 6
    offset_nu: Vec6 = (0.0,) * 6

    @field_validator("eta", "nu", "offset_eta", "offset_nu")
    @classmethod
    def _finite(cls, v: Vec6 | None) -> Vec6 | None:
        for k, x in enumerate(v or ()):
            if not math.isfinite(x):
                raise ValueError(f"must be finite numbers (entry [{k}] is {x})")
        return v

    @field_validator("nu")
    @classmethod
    def _nu_needs_eta(cls, v: Vec6 | None, info: ValidationInfo) -> Vec6 | None:
        if v is not None and "eta" in info.data and info.data["eta"] is None:
            raise ValueError(
                "a velocity without a pose cannot take effect: a start on the path takes the "
                "path's velocity there (change it with initial.offset_nu); give initial.eta "
                "too for an explicit start with this velocity"
            )
        return v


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


class ChecksSpec(Frozen):
    """Limits that refuse a scenario that cannot be physical, and the limits beyond which a
    finished run is reported as meaningless for its mission (docs/scenarios.md, "Checks";
    :func:`auvtrack.experiments.outcome.run_outcome`).

    Attributes
    ----------
    max_payload_fraction : float
        The mass that sample pickups add over a run (the mission's and the scenario's, all
        together), and any sloshing liquid mass, at most this fraction of the vehicle's
        dry mass (default 0.25). Refused before the run.
    max_position_error : float
        Peak ||eta~[:3]|| above which the run warns [m] (default 0.5; ``inf``: never).
    max_position_error_fraction : float
        ... or above this fraction of the mission's longest leg (the largest distance
        between consecutive waypoints), whichever is smaller (default 0.1; ``inf``: never).
    max_saturated_fraction : float
        Fraction of the run's time with the thrust saturated (the allocation scaling the
        command down to f_max) above which the run warns (default 0.2; 1: never).
    max_gain_growth_per_minute : float
        Relative growth of any ||U_k||_F per minute over the last quarter of the run above
        which the run warns: the adaptive law has not settled (default 0.01, 1 %/min;
        ``inf``: never).
    max_unattainable_time : float
        After a thruster fault, the longest stretch of the run during which the commanded
        wrench lay outside what the remaining thrusters can deliver, above which the run
        warns [s] (default 1.0; ``inf``: never; docs/faults.md, "Attainable wrench").
    """

    max_payload_fraction: float = Field(default=0.25, gt=0.0, allow_inf_nan=False)
    # gt 0 also refuses nan; inf switches a warning off
    max_position_error: float = Field(default=0.5, gt=0.0)
    max_position_error_fraction: float = Field(default=0.1, gt=0.0)
    max_saturated_fraction: float = Field(default=0.2, ge=0.0, le=1.0)
    max_gain_growth_per_minute: float = Field(default=0.01, ge=0.0)
    max_unattainable_time: float = Field(default=1.0, ge=0.0)


class ScenarioSpec(Frozen):
    """A whole scenario file.

    What it leaves out of the mission, the controller's gains and the thruster model is
    taken from the vehicle file's ``[defaults]`` (:func:`_vehicle_defaults`), so a scenario
    on another vehicle runs that vehicle as itself.
    """

    name: PathSafeName  # a file without one takes its stem (load_scenario)
    description: str = ""
    seed: int = 0  # >= 0 (_seed_not_negative)
    vehicle: str = "rexrov"
    mission: str = "sampling"
    duration: float | None = Field(default=None, gt=0.0)
    variations: tuple[Variation, ...] = ()
    #: physical thruster faults ([[faults]] time, thruster, kind, efficiency, thrust;
    #: docs/faults.md), added to the mission's thruster_fault events
    faults: tuple[ThrusterFault, ...] = ()
    controller: ControllerSpec = SpeedGradientController()
    actuators: ActuatorsSpec = ActuatorsSpec()
    environment: EnvironmentSpec = EnvironmentSpec()
    initial: InitialSpec = InitialSpec()
    integrator: IntegratorSpec = IntegratorSpec()
    output: OutputSpec = OutputSpec()
    checks: ChecksSpec = ChecksSpec()
    #: sensors, the estimator and what the controller reads (docs/estimation.md, "In the
    #: closed loop"); none: the controller reads the exact state
    sensing: SensingSpec | None = None

    @model_validator(mode="before")
    @classmethod
    def _vehicle_defaults(cls, data: Any) -> Any:
        return _fill_vehicle_defaults(data)

    @field_validator("duration")
    @classmethod
    def _finite_duration(cls, v: float | None) -> float | None:
        if v is not None and not math.isfinite(v):
            raise ValueError("must be finite")
        return v

    @field_validator("seed")
    @classmethod
    def _seed_not_negative(cls, v: int) -> int:
        if v < 0:
            raise ValueError(
                "must be >= 0: a seed is the entropy of numpy.random.SeedSequence, a "
                "non-negative integer"
            )
        return v

    @model_validator(mode="after")
    def _fits_the_run(self) -> ScenarioSpec:
        """What can only be checked against the run, before it starts (docs/scenarios.md,
        "Checked before the run"):

        * every time the scenario's ``variations`` and ``environment`` changes name lies in
          the run [0, t_end] (t_end: the later of ``duration`` and the mission's end; a
          current or cable ramp ends by then, a sloshing stops by then once rounded to whole
          periods);
        * the mission's sample pickups and sloshing and the scenario's ``variations``
          together keep the vehicle physical over their whole range
          (:func:`auvtrack.dynamics.variations.range_problem`).

        A vehicle or mission that cannot be loaded is left to :func:`build`, which reports
        it. The mission's own events lie in the mission (it checks them). A ``duration``
        shorter than the mission runs its beginning (``--set duration=60``, a campaign's
        short trial runs): what the scenario or the mission sets later is not reached, which
        is not an error.
        """
        from pydantic_core import InitErrorDetails, PydanticCustomError

        from auvtrack.dynamics.environment import CurrentChange, WrenchLevel
        from auvtrack.dynamics.variations import (
            blamed_field,
            range_problem,
            time_problem,
            variation_times,
        )
        from auvtrack.dynamics.vehicle import load_vehicle_spec, pack_spec
        from auvtrack.guidance.mission import load_mission

        def refuse(loc: tuple[str | int, ...], value: Any, problem: str) -> None:
            error = PydanticCustomError("value_error", "{problem}", {"problem": problem})
            raise ValidationError.from_exception_data(
                type(self).__name__, [InitErrorDetails(type=error, loc=loc, input=value)]
            )

        try:
            mission = load_mission(self.mission)
        except (OSError, ValueError):
            mission = None
        t0 = 0.0  # the t0 of simulate: build passes none
        m_end = math.nan if mission is None else float(mission.t_end)
        if self.duration is not None and not t0 + self.duration < m_end:
            t_end, end = t0 + self.duration, f"the run lasts duration = {self.duration:g} s"
        elif mission is not None:
            t_end = m_end
            end = f"the run ends with mission '{mission.name}' at {t_end:g} s" + (
                " ('duration' sets another length)"
                if self.duration is None
                else f" (duration = {self.duration:g} s runs its beginning: what comes later "
                "is not reached, like the mission's own events)"
            )
        else:
            t_end = math.nan
        seen_faults: dict[tuple[int, float], int] = {}
        for i, fault in enumerate(self.faults):
            if (fault.kind == "efficiency") != (fault.efficiency is not None):
                refuse(
                    ("faults", i, "efficiency"),
                    fault.efficiency,
                    "an 'efficiency' fault needs the gain 'efficiency' in [0, 1]"
                    if fault.kind == "efficiency"
                    else f"'efficiency' applies only to kind 'efficiency', not {fault.kind!r}",
                )
            if (fault.kind in OFFSET_KINDS) != (fault.thrust is not None):
                refuse(
                    ("faults", i, "thrust"),
                    fault.thrust,
                    f"a {fault.kind!r} fault needs the delivered-thrust offset 'thrust' [N]"
                    if fault.kind in OFFSET_KINDS
                    else f"'thrust' applies only to kinds 'stuck' and 'bias', not {fault.kind!r}",
                )
            at = (fault.thruster, fault.time)
            if at in seen_faults:
                refuse(
                    ("faults", i, "time"),
                    fault.time,
                    f"thruster {fault.thruster} already has a fault at t = {fault.time:g} s "
                    f"(faults[{seen_faults[at]}]): two faults of one thruster at one instant "
                    "contradict each other",
                )
            seen_faults[at] = i
            if not math.isnan(t_end) and not t0 <= fault.time <= t_end:
                refuse(
                    ("faults", i, "time"),
                    fault.time,
                    f"t = {fault.time:g} s lies outside the run [{t0:g}, {t_end:g}] s: the "
                    f"fault could not take effect; {end}",
                )
            if fault.ramp != 0.0 and fault.kind != "efficiency":
                refuse(
                    ("faults", i, "ramp"),
                    fault.ramp,
                    f"'ramp' applies only to kind 'efficiency' (a gain that fouls over "
                    f"time), not {fault.kind!r}",
                )
            if not math.isnan(t_end) and fault.time <= t_end and not fault.end <= t_end:
                refuse(
                    ("faults", i, "ramp"),
                    fault.ramp,
                    f"the ramp ends at {fault.end:g} s (start {fault.time:g} s + ramp "
                    f"{fault.ramp:g} s), after the end of the run; {end}",
                )
        if not math.isnan(t_end):
            for i, var in enumerate(self.variations):
                found = time_problem(var, t0, t_end)
                if found is not None:
                    loc, value, problem = found
                    refuse(("variations", i, var.kind, *loc), value, f"{problem}; {end}")
            env = self.environment
            changes: list[tuple[tuple[str | int, ...], Any]] = [
                (("environment", "current", "changes", i), c)
                for i, c in enumerate(env.current.changes)
            ] + [
                (("environment", "cable", "changes", i, c.kind), c)
                for i, c in enumerate(env.cable.changes)
            ]
            for where, c in changes:
                times: list[tuple[tuple[str | int, ...], float]]
                if isinstance(c, CurrentChange | WrenchLevel):
                    times = [(("time",), c.time)]
                else:
                    times = variation_times(c)
                for loc, t in times:
                    if not t0 <= t <= t_end:
                        side = "before the start" if t < t0 else "after the end"
                        refuse(
                            (*where, *loc),
                            t,
                            f"t = {t:g} s lies {side} of the run [{t0:g}, {t_end:g}] s: it "
                            f"could not take effect; {end}",
                        )
                if isinstance(c, CurrentChange | WrenchLevel) and c.time + c.ramp > t_end:
                    refuse(
                        (*where, "ramp"),
                        c.ramp,
                        f"the ramp ends at {c.time + c.ramp:g} s (start {c.time:g} s + ramp "
                        f"{c.ramp:g} s), after the end of the run ({t_end:g} s); {end}",
                    )
        try:
            vspec, _ = load_vehicle_spec(self.vehicle)
        except (OSError, ValueError):
            return self
        m_vars = () if mission is None else mission.variations()
        key_of = {} if mission is None else {id(e.variation): e.key for e in mission.events}
        m_keys = [key_of.get(id(v), "events[?]") for v in m_vars]
        keys = [
            *(f"the mission's {k}" for k in m_keys),
            *(f"variations[{i}]" for i in range(len(self.variations))),
        ]
        found_range = range_problem(vspec, pack_spec(vspec), (*m_vars, *self.variations), keys)
        if found_range is not None:
            k, problem = found_range
            if k < len(m_vars):
                assert mission is not None
                refuse(
                    ("mission",),
                    self.mission,
                    f"{m_keys[k]}.{blamed_field(m_vars[k])} of mission file "
                    f"{mission.source_file} cannot run on vehicle '{vspec.name}': {problem}",
                )
            i = k - len(m_vars)
            var = self.variations[i]
            name = blamed_field(var)
            refuse(
                ("variations", i, var.kind, name),
                getattr(var, name),
                f"vehicle '{vspec.name}': {problem}",
            )
        return self


def _fill_vehicle_defaults(data: Any) -> Any:
    """The scenario data with the keys it leaves out taken from its vehicle file's
    ``[defaults]``: ``mission``, ``controller.gains`` (a speed-gradient ``controller`` table
    is filled in first when there is none, or it has no ``kind``) and, for full thrusters,
    ``actuators.full.thruster_model``. A path among the defaults is relative to the vehicle
    file. Data whose vehicle cannot be loaded is returned as it is: the vehicle's own error
    comes when the scenario is built."""
    if not isinstance(data, dict):
        return data
    from auvtrack.dynamics.vehicle import load_vehicle_spec

    vehicle = data.get("vehicle", "rexrov")
    try:
        vspec, vfile = load_vehicle_spec(vehicle)
    except (ConfigError, OSError, TypeError):
        return data
    d = vspec.defaults

    def located(value: str) -> str:
        p = Path(value)
        if p.suffix == ".toml" and not p.is_absolute():
            return str(Path(vfile).parent / p)
        return value

    out = dict(data)
    if "mission" not in out and d.mission is not None:
        out["mission"] = located(d.mission)
    ctrl = out.get("controller", {})
    if isinstance(ctrl, dict):
        ctrl = {"kind": "speed_gradient", **ctrl}
        if "gains" not in ctrl and ctrl["kind"] in _GAINED:
            ctrl["gains"] = SIMILAR if d.gains is None else located(d.gains)
        out["controller"] = ctrl
    act = out.get("actuators")
    if d.thruster_model is not None and isinstance(act, dict) and act.get("mode") == "full":
        full = act.get("full", {})
        if isinstance(full, dict) and "thruster_model" not in full:
            model = located(d.thruster_model)
            out["actuators"] = {**act, "full": {**full, "thruster_model": model}}
    return out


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
    data = apply_overrides(read_scenario_file(path), overrides or [])
    return validate(ScenarioSpec, data, file=path), str(path)


#: The keys of a scenario file that may name a file, with the folder of the shipped files a
#: name there is looked up in (:func:`auvtrack.io.config.resolve_file`).
FILE_KEYS: dict[tuple[str, ...], str] = {
    ("vehicle",): "vehicles",
    ("mission",): "missions",
    ("controller", "gains"): "controllers",
    ("actuators", "full", "thruster_model"): "thrusters",
}


def relative_to_file(value: str, file: str | Path, folder: str) -> str:
    """``value`` of a key naming a shipped file or a path, as the file ``file`` means it: a
    relative path is relative to the folder of ``file`` (made absolute, so that it reads
    the same from any working directory and on campaign workers elsewhere); a shipped name
    and an absolute path are unchanged. A value is taken for a path when it ends in
    ``.toml``, holds a path separator, or names an existing file beside ``file``; anything
    else stays as written, so that an unknown name is reported as written."""
    if not value or value == SIMILAR or value.replace("_", "-").lower() in shipped_files(folder):
        return value
    p = Path(value)
    if p.is_absolute():
        return value
    beside = Path(file).parent / p
    if p.suffix == ".toml" or "/" in value or "\\" in value or beside.exists():
        return str(beside.resolve())
    return value


def read_scenario_file(path: Path) -> dict[str, Any]:
    """A scenario file's data as a scenario reads it: ``name`` defaults to the file's stem,
    and the paths it holds are relative to its folder (made absolute here, so that campaign
    workers elsewhere read the same files): a Python controller's ``object`` and the files
    named at :data:`FILE_KEYS` (:func:`relative_to_file`). Paths given with ``--set`` are
    relative to the working directory, as on any command line."""
    data = read_toml(path)
    data.setdefault("name", path.stem)
    for keys, folder in FILE_KEYS.items():
        node: Any = data
        for k in keys[:-1]:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, dict) and isinstance(node.get(keys[-1]), str):
            node[keys[-1]] = relative_to_file(node[keys[-1]], path, folder)
    sensing = data.get("sensing")
    if isinstance(sensing, dict) and isinstance(sensing.get("sensors"), list):
        sensing["sensors"] = [
            relative_to_file(v, path, "sensors") if isinstance(v, str) else v
            for v in sensing["sensors"]
        ]
    ctrl = data.get("controller")
    if isinstance(ctrl, dict) and isinstance(ctrl.get("object"), str):
        file_part, sep, cls = ctrl["object"].rpartition(":")
        if sep and file_part and not Path(file_part).is_absolute():
            ctrl["object"] = f"{(Path(path).parent / file_part).resolve()}:{cls}"
    return data


def _sg_gains(ref: str | SpeedGradientGains, key: str, vehicle: Any) -> SpeedGradientGains:
    if isinstance(ref, SpeedGradientGains):
        return ref
    if ref == SIMILAR:
        from auvtrack.control.presets import similar_gains

        return similar_gains(vehicle)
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


def _speed_gradient(c: Any, vehicle: Any) -> Any:
    from auvtrack.control.speed_gradient import SpeedGradient

    g = _sg_gains(c.gains, "controller.gains", vehicle)
    if c.gamma_scale != 1.0:
        g = g.model_copy(
            update={"gamma": [(np.asarray(x, float) * c.gamma_scale).tolist() for x in g.gamma]}
        )
    robust = c.robust_update()
    if robust:  # validated as the scenario's keys
        g = g.model_copy(update=robust)
    return SpeedGradient(g, known_current=c.known_current, known_cable=c.known_cable)


def _computed_torque(c: Any, vehicle: Any) -> Any:
    from auvtrack.control.computed_torque import ComputedTorque

    return ComputedTorque(
        vehicle,
        _sg_gains(c.gains, "controller.gains", vehicle),
        model_error=c.model_error,
        known_current=c.known_current,
        known_cable=c.known_cable,
    )


def _pid(c: Any, vehicle: Any) -> Any:
    from auvtrack.control.pid import PID, matched_pid_gains

    if isinstance(c.gains, PIDGains):
        pid_gains = c.gains
    else:
        pid_gains = matched_pid_gains(
            _sg_gains(c.gains, "controller.gains", vehicle),
            vehicle.structure(0.0).M,
            integral_time=c.integral_time,
        )
    return PID(pid_gains, known_current=c.known_current, known_cable=c.known_cable)


def _python(c: Any, vehicle: Any) -> Any:
    from auvtrack.control.base import PythonController, load_controller_class

    cls = load_controller_class(c.object)
    try:
        obj = cls(**c.parameters)
    except Exception as exc:
        raise ConfigError(
            f"{c.object} could not be constructed with these parameters: "
            f"{type(exc).__name__}: {exc}",
            key="controller.parameters",
            value=c.parameters,
        ) from None
    return PythonController(obj, rate_hz=c.rate_hz, delay=c.delay, source=c.object)


#: The registry: a scenario's ``controller.kind`` -> the factory that builds its controller
#: from the validated table and the vehicle. A new kind is a model in :data:`ControllerSpec`
#: and an entry here.
CONTROLLER_FACTORIES: dict[str, Any] = {
    "speed_gradient": _speed_gradient,
    "computed_torque": _computed_torque,
    "pid": _pid,
    "python": _python,
}


def build_controller(c: Any, vehicle: Any) -> Any:
    """The controller a scenario's ``controller`` table describes, for ``vehicle`` (a
    compiled law with ``rate_hz`` sampled: :class:`auvtrack.control.base.Sampled`)."""
    law = CONTROLLER_FACTORIES[c.kind](c, vehicle)
    if c.kind != "python" and c.rate_hz is not None:
        from auvtrack.control.base import Sampled

        return Sampled(law, rate_hz=c.rate_hz, delay=c.delay)
    return law


def build(spec: ScenarioSpec) -> dict[str, Any]:
    """Vehicle, mission, controller and the keywords of :func:`auvtrack.simulate`."""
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
    check_payload(vehicle, mission, spec.variations, spec.checks.max_payload_fraction)
    controller = build_controller(spec.controller, vehicle)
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
        if a.full.thruster_model is None:
            raise ConfigError(
                f"vehicle '{vehicle.name}' names no thruster model (defaults.thruster_model in "
                "its file): give one whose max_thrust is the vehicle's "
                f"{_vehicle_limit(vehicle)}, or use actuators.mode = 'static' or 'allocated'",
                key="actuators.full.thruster_model",
            )
        model = load_thruster_model(a.full.thruster_model)
        check_thrust_limits(
            a,
            vehicle,
            np.full(vehicle.n_thrusters, float(model.max_thrust)),
            f"thruster model '{model.name}' (its max_thrust)",
        )
        actuators = ActuatorSetup.build(
            vehicle,
            a.allocation,
            inflow_known=a.full.inflow_known,
            full=model,
            observer=a.full.observer,
            detector=a.detector,
        )
    elif a.mode != "ideal":
        static: Any = False
        if a.mode == "static":
            from auvtrack.actuators.thruster import StaticThrusterSpec

            static = StaticThrusterSpec.from_vehicle(vehicle, k1=a.static.k1, k2=a.static.k2)
            check_thrust_limits(
                a,
                vehicle,
                static.bollard_max_thrust(vehicle.n_thrusters),
                "static characteristic (K1 n_max^2, n_max from the vehicle's thrusters.max_thrust)",
            )
        actuators = ActuatorSetup.build(
            vehicle,
            a.allocation,
            static=static,
            inflow_known=a.static.inflow_known,
            detector=a.detector,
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
    run_end = float(mission.t_end) if spec.duration is None else spec.duration  # t0 = 0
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
            # a duration shorter than the mission runs its beginning: a fault after it is
            # not reached (not an error, like the mission's own events)
            "faults": tuple(f for f in spec.faults if f.time <= run_end),
            # sensor files named relative to the scenario are absolute already
            # (read_scenario_file)
            "sensing": spec.sensing,
        },
    }


def check_thrust_limits(
    a: ActuatorsSpec, vehicle: Any, chain_limit: np.ndarray, chain: str
) -> None:
    """Refuse an allocation that can command thrusts above what the thruster chain itself
    can give (hardening issue, item 9): with ``static`` or ``full`` thrusters the chain
    clips each thruster at its own limit, one by one, so a command above it is not the
    wrench the controller asked for, and nothing says so.

    Two ways the command can exceed the chain's limit: ``actuators.allocation.saturation =
    "none"`` (no limit applied to the command; method ``constrained`` keeps within its
    limits itself), or allocation limits (``actuators.allocation.max_thrust``) above the
    chain's (the vehicle's ``thrusters.max_thrust`` is the static chain's by construction,
    and a thruster model with another limit is refused by
    :meth:`auvtrack.sim.actuation.ActuatorSetup.build`). An unsaturated allocation is a
    legitimate study with ``actuators.mode = "allocated"`` (no chain); it is refused here
    only where a chain would clip it.

    Parameters
    ----------
    a : ActuatorsSpec
    vehicle : Vehicle
    chain_limit : (n,) float
        The largest thrust of each thruster's chain [N].
    chain : str
        What the limit is, for the message.

    Raises
    ------
    ConfigError
        Naming ``actuators.allocation.saturation`` or ``actuators.allocation.max_thrust``,
        the value and the chain's limit.
    """
    alloc = a.allocation
    top = float(np.max(chain_limit))
    if alloc.method != "constrained" and alloc.saturation == "none" and math.isfinite(top):
        raise ConfigError(
            f"with actuators.mode = '{a.mode}' the command must stay within the thruster "
            f"chain's limit ({top:g} N, the {chain}): saturation 'none' lets the allocation "
            "command any thrust, which the chain then clips thruster by thruster, silently "
            "changing the wrench; use 'scale' or 'clip', or actuators.mode = 'allocated' "
            "for a study without thrust limits",
            key="actuators.allocation.saturation",
            value=alloc.saturation,
        )
    if alloc.max_thrust is None:
        # the vehicle's thrusters.max_thrust: the static characteristic's n_max is made from
        # it, and a thruster model with another limit is refused by ActuatorSetup.build
        return
    f_max = np.asarray(alloc.max_thrust, dtype=float)
    if f_max.ndim and f_max.shape != chain_limit.shape:
        return  # one entry per thruster: the allocation refuses another count itself
    f_max = np.broadcast_to(f_max, chain_limit.shape)
    over = np.flatnonzero(f_max > chain_limit * (1.0 + 1e-9))
    if over.size:
        k = int(over[0])
        raise ConfigError(
            f"the allocation's thrust limit {f_max[k]:g} N (thruster {k}) is above the "
            f"thruster chain's limit {chain_limit[k]:g} N (the {chain}): the command would "
            "exceed what the chain can give; give limits at most the chain's",
            key="actuators.allocation.max_thrust",
            value=alloc.max_thrust,
        )


def _vehicle_limit(vehicle: Any) -> str:
    thr = vehicle.spec.thrusters
    limit = None if thr is None else thr.max_thrust
    return "thrust limit (none stated)" if limit is None else f"{limit:g} N"


def vehicle_gains(vehicle: Any) -> SpeedGradientGains:
    """The speed-gradient gains tuned for ``vehicle``: the preset its file names
    (``defaults.gains``), else the paper's gains scaled to it (``similar``)."""
    return _sg_gains(vehicle.spec.defaults.gains or SIMILAR, "defaults.gains", vehicle)


def vehicle_mission(vehicle: Any, name: str | None = None) -> Any:
    """The mission ``name`` (shipped name or path), or the vehicle's own (its file's
    ``defaults.mission``, else ``sampling``, as a scenario resolves it), loaded and checked
    against the vehicle's payload limit (:func:`check_payload`)."""
    from auvtrack.guidance.mission import load_mission

    mission = load_mission(name or vehicle.spec.defaults.mission or "sampling")
    check_payload(vehicle, mission)
    return mission


def check_payload(
    vehicle: Any,
    mission: Any,
    variations: tuple[Any, ...] = (),
    max_fraction: float = ChecksSpec().max_payload_fraction,
) -> None:
    """Refuse payloads the vehicle cannot carry: the sample pickups of the mission and of the
    scenario's ``variations`` together, and each sloshing liquid mass, at most
    ``max_fraction`` (``checks.max_payload_fraction``) of the vehicle's dry mass.

    Raises
    ------
    ConfigError
        Naming the mission file (or the scenario key) of the largest offending mass.
    """
    from auvtrack.dynamics.variations import SamplePickup, Sloshing

    dry = float(vehicle.spec.rigid_body.mass)
    frac = max_fraction
    allowed = frac * dry
    mfile = getattr(mission, "source_file", None)
    # (mass, file, key) of every pickup and every sloshing mass
    pickups: list[tuple[float, str | None, str]] = []
    slosh: list[tuple[float, str | None, str]] = []
    for i, e in enumerate(getattr(getattr(mission, "spec", None), "events", ())):
        if e.kind == "sample":
            pickups.append((float(e.mass), mfile, f"events[{i}].mass"))
        elif e.kind == "slosh":
            slosh.append((float(e.mass), mfile, f"events[{i}].mass"))
    for i, v in enumerate(variations):
        if isinstance(v, SamplePickup):
            pickups.append((float(v.mass), None, f"variations[{i}].mass"))
        elif isinstance(v, Sloshing):
            slosh.append((float(v.mass), None, f"variations[{i}].mass"))
    designed = getattr(getattr(mission, "spec", None), "vehicle", None)
    hint = (
        f"; mission '{mission.name}' was designed for vehicle '{designed}' (its 'vehicle' key)"
        if designed is not None and designed != vehicle.name
        else ""
    )
    advice = (
        f"{hint}; use a mission scaled to this vehicle (scenario key 'mission'; the vehicle's "
        f"own: {vehicle.spec.defaults.mission or 'none named'}) or raise "
        "checks.max_payload_fraction"
    )
    total = sum(m for m, _, _ in pickups)
    if total > allowed:
        m, file, key = max(pickups)
        raise ConfigError(
            f"the sample pickups add {total:g} kg to vehicle '{vehicle.name}' of {dry:g} kg dry "
            f"mass ({100 * total / dry:.3g} %), more than the {100 * frac:g} % allowed by "
            f"checks.max_payload_fraction{advice}",
            file=file,
            key=key,
            value=m,
        )
    for m, file, key in slosh:
        if m > allowed:
            raise ConfigError(
                f"a sloshing liquid mass of {m:g} kg aboard vehicle '{vehicle.name}' of {dry:g} "
                f"kg dry mass ({100 * m / dry:.3g} %) is more than the {100 * frac:g} % allowed "
                f"by checks.max_payload_fraction{advice}",
                file=file,
                key=key,
                value=m,
            )


def _record(spec: ScenarioSpec, controller: Any, mission: Any) -> dict[str, Any]:
    """The scenario as resolved, for the result and the manifest: the file's fields, the
    gains the controller actually uses (a preset name resolved), and the variations the
    mission's events induce (``mission_variations``, applied by the mission, not again)."""
    rec = spec.model_dump(mode="json")
    rec["integrator"]["dt"] = spec.integrator.step
    gains = getattr(getattr(controller, "law", controller), "gains", None)  # Sampled(law)
    if gains is not None and hasattr(gains, "model_dump"):
        rec["controller"]["gains_source"] = rec["controller"].get("gains")
        rec["controller"]["gains"] = gains.model_dump(mode="json")
    variations = mission.variations() if callable(getattr(mission, "variations", None)) else ()
    rec["mission_variations"] = [v.model_dump(mode="json") for v in variations]
    geodetic = getattr(mission, "geodetic_record", None)
    if callable(geodetic) and (geo := geodetic()) is not None:
        # a geodetic mission's origin and start time: the result file's time units, its
        # latitude/longitude channels and the ROS export's stamps read them
        rec["geodetic"] = geo
    return rec


def run_scenario(spec: ScenarioSpec, progress: Any = None, stream: Path | None = None) -> Any:
    """Simulate a scenario; ``progress(t, t_end)`` is called as the run advances; with
    ``stream`` the channels are written to that file as the run goes (``stream`` of
    :func:`auvtrack.sim.engine.simulate`). A geodetic mission's run carries the vehicle's
    latitude, longitude and height (:func:`with_geodetic`)."""
    from auvtrack.sim.engine import simulate

    parts = build(spec)
    result = simulate(
        parts["vehicle"],
        parts["mission"],
        parts["controller"],
        progress=progress,
        stream=stream,
        **parts["kwargs"],
    )
    return with_geodetic(result, parts["mission"])


def with_geodetic(result: Any, mission: Any) -> Any:
    """``result`` with the channels ``latitude``, ``longitude`` and ``height`` (WGS84; from
    ``eta_n`` through :func:`auvtrack.guidance.geodetic.ned_to_geodetic`) when ``mission``
    has an origin; as it is otherwise."""
    from auvtrack.guidance.geodetic import GEODETIC_CHANNELS, geodetic_channels
    from auvtrack.sim.result import Channel

    origin = getattr(mission, "origin", None)
    if origin is None or "eta_n" not in result.channels:
        return result
    data = geodetic_channels(result["eta_n"], origin)
    extra = {
        name: Channel(data[name], units, (), description)
        for name, (units, description) in GEODETIC_CHANNELS.items()
    }
    return result.with_channels(extra)
