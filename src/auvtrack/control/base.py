"""Digital controllers written in plain Python: the contract (issue 18, items 3-4).

A controller of this kind is an ordinary Python object with two methods::

    class MyController:
        def reset(self, setup: ControllerSetup) -> None: ...
        def update(self, t: float, m: Measurement) -> Command | ArrayLike: ...

It is called at its sample rate ``rate_hz``: at each sample instant t_k = t0 + k T
(T = 1 / rate_hz) the engine hands it the :class:`Measurement` at t_k and holds the wrench it
returns (zero-order hold) from t_k + ``delay`` until the next command takes effect; the plant,
the thruster chains and the observer integrate in continuous time between these instants
(:func:`auvtrack.sim.engine.simulate`). It keeps its own state in its object: ``reset`` is
called once before the first ``update`` of every run, so one object can be run again and
give the same result.

At a sample instant the measurement is taken first (the signals as they arrive there, under
the command held until then), then a delayed command whose time has come takes effect, then
the controller's output is held (with no delay) or queued (with one)
(:mod:`auvtrack.sim.sampled`). Before the first command takes effect (a run with a delay)
the held wrench is zero.

Names carry frames, as everywhere in auvtrack: ``_n`` NED earth frame, ``_b`` body frame;
SI units and radians.
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import sys
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from auvtrack.errors import ConfigError

__all__ = [
    "Command",
    "ControllerSetup",
    "Measurement",
    "PythonController",
    "Sampled",
    "SampledController",
    "load_controller_class",
]


#: The compiled loop's controller codes (:mod:`auvtrack.sim.loop` reads them from here):
#: which law its one right-hand side evaluates. EXTERNAL: a controller outside the loop (a
#: plain-Python one), whose held command the loop applies.
OPEN_LOOP, SPEED_GRADIENT, PID, EXTERNAL = 0, 1, 2, 3


class LoopLaw(ABC):
    """The contract of a law the compiled loop evaluates in its right-hand side.

    The engine reads a law only through this contract: its loop code (the kernel branch of
    :func:`auvtrack.sim.loop.system_rhs` that evaluates it), its state (appended to the
    plant's, after eta and nu), the context record it fills (keyword arguments of
    :func:`auvtrack.sim.loop.make_context`), the names of its states and the extra result
    coordinates of its channels, and its description. A law that wraps another (computed
    torque holds a speed-gradient law with frozen matrices) returns the one the loop runs
    from :meth:`compiled_law`; the monitors read that one.
    """

    #: The scenario's ``controller.kind`` of this law.
    kind: ClassVar[str]
    #: The loop's code for it (SPEED_GRADIENT, PID).
    loop_code: ClassVar[int]
    known_current: bool = False
    known_cable: bool = False

    @abstractmethod
    def initial_state(self) -> np.ndarray:
        """The law's state at the start, flat (its part of x after eta and nu)."""

    @property
    def n_states(self) -> int:
        return int(self.initial_state().size)

    @abstractmethod
    def context_fields(self) -> dict[str, Any]:
        """Its record in the loop's context: keyword arguments of ``make_context`` (its
        gains' arrays, and the known current and cable flags)."""

    @abstractmethod
    def state_names(self) -> list[str]:
        """One name per state, in the order of :meth:`initial_state`."""

    def coords(self) -> dict[str, list[str]]:
        """Result coordinates its channels use beyond the plant's (none by default)."""
        return {}

    def compiled_law(self) -> LoopLaw:
        """The law the loop evaluates (itself, unless it wraps one)."""
        return self

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """Its settings, for the result's provenance (``kind`` first)."""


class HeldLaw(LoopLaw):
    """A law that runs another law's kernel: the held ``law`` gives the state, the context
    record, the names and the coordinates; a subclass sets ``law`` (with its own gains,
    matrices or limits), its ``kind`` and ``loop_code`` (the held law's), and ``describe``.
    :class:`~auvtrack.control.computed_torque.ComputedTorque` is one (a speed-gradient law
    with frozen matrices); a user's variant of an existing law is another, and touches
    nothing of the engine."""

    law: LoopLaw

    def initial_state(self) -> np.ndarray:
        return self.law.initial_state()

    def context_fields(self) -> dict[str, Any]:
        return self.law.context_fields()

    def state_names(self) -> list[str]:
        return self.law.state_names()

    def coords(self) -> dict[str, list[str]]:
        return self.law.coords()

    def compiled_law(self) -> LoopLaw:
        return self.law.compiled_law()


@dataclass(frozen=True)
class ControllerSetup:
    """What :meth:`SampledController.reset` receives.

    Attributes
    ----------
    vehicle : Vehicle
        The vehicle description (nominal data; its parameter variations are the plant's,
        which a controller is not told).
    period : float
        Sample period T = 1 / rate_hz [s].
    delay : float
        Delay from a sample to the instant its command takes effect [s].
    rng : numpy.random.Generator
        A generator seeded from the run's seed and the controller's name: the controller's
        own random numbers, reproducible from (scenario, seed).
    t0 : float
        The run's start [s].
    n_thrusters : int
        Thrusters of the actuator stage (0 with ideal actuators).
    f_max : (n_thrusters,) ndarray
        Their thrust limits [N].
    b_matrix : (6, n_thrusters) ndarray
        The thruster configuration matrix B (tau = B f, body frame), for a controller that
        commands the thrusters itself (:attr:`Command.thrust`).
    """

    vehicle: Any
    period: float
    delay: float
    rng: np.random.Generator
    t0: float
    n_thrusters: int
    f_max: np.ndarray
    b_matrix: np.ndarray = field(default_factory=lambda: np.zeros((6, 0)))


@dataclass
class Estimate:
    """The state estimator's output at a sample instant (a run with ``[sensing]`` and an
    estimator; docs/estimation.md, "In the closed loop"). Read-only views the engine
    refills: copy what you keep.

    Attributes
    ----------
    t : float
        The IMU instant the estimate is of (the last at or before the sample instant) [s].
    eta_n : (6,) ndarray
        Estimated pose of the body origin O [NED m, rad].
    nu_b : (6,) ndarray
        Estimated body velocity relative to the water (over ground less the current the
        controller knows) and angular rate [m/s, rad/s].
    nominal : (16,) ndarray
        The filter's nominal state of the IMU's origin (``auvtrack.sensing.eskf.NOMINAL_NAMES``).
    cov : (15, 15) ndarray
        Its error covariance (``ERROR_NAMES``: dp, dv, dtheta, db_a, db_g).
    """

    t: float
    eta_n: np.ndarray
    nu_b: np.ndarray
    nominal: np.ndarray
    cov: np.ndarray


@dataclass
class Measurement:
    """What a sampled controller may read at a sample instant. The arrays are read-only views
    on buffers the engine refills before each call: copy what you keep.

    Attributes
    ----------
    t : float
        Sample instant [s].
    eta_n : (6,) ndarray
        Pose [x, y, z (NED, m), phi, theta, psi (rad)].
    nu_b : (6,) ndarray
        Body velocity [u, v, w (m/s), p, q, r (rad/s)].
    eta_r_n, eta_r_dot_n, eta_r_ddot_n : (6,) ndarray
        Reference pose and its first two time derivatives (the mission's path).
    tau_cmd_b : (6,) ndarray
        The wrench in effect just before this sample's command (the last applied command)
        [N, N m].
    tau_t_b : (6,) ndarray
        The thrust wrench the vehicle receives at t (after allocation, saturation and the
        thrusters) [N, N m].
    f_thr : (n_thrusters,) ndarray
        Thrust per thruster [N] (empty with ideal actuators).
    alloc_scale : float
        Saturation scale of the allocation: 1 unsaturated, < 1 when the command was scaled
        down to the thrust limits.
    voltage_saturated : (n_thrusters,) ndarray
        1.0 where a thruster's armature voltage is saturated (full thruster dynamics), else 0.
    estimate : Estimate or None
        With ``[sensing]`` and an estimator: its output (and then, with
        ``controller_reads = "estimate"``, ``eta_n`` and ``nu_b`` above are its ``eta_n``
        and ``nu_b``, not the truth).
    readings : mapping
        With ``[sensing]``: by sensor name, its latest block of readings: those of the last
        sample period that brought any (the fields of its record, ``t`` and
        ``t_delivered`` included; a reading is for the controller once
        ``t_delivered`` <= t).
    """

    t: float
    eta_n: np.ndarray
    nu_b: np.ndarray
    eta_r_n: np.ndarray
    eta_r_dot_n: np.ndarray
    eta_r_ddot_n: np.ndarray
    tau_cmd_b: np.ndarray
    tau_t_b: np.ndarray
    f_thr: np.ndarray
    alloc_scale: float
    voltage_saturated: np.ndarray
    estimate: Estimate | None = None
    readings: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


@dataclass(frozen=True)
class Command:
    """A controller's output.

    Attributes
    ----------
    tau_b : (6,) array_like, optional
        The commanded wrench, body frame [N, N, N, N m, N m, N m], which the run's
        allocation distributes over the thrusters (ideal actuators: the vehicle receives it).
    channels : dict
        Values to record, by name: each a number or a 6-vector (recorded on the ``dof``
        dimension), the same shape at every call; recorded as ``ctrl.<name>`` at the log
        instants (the value of the last sample at or before each).
    thrust : (n_thrusters,) array_like, optional
        Instead of ``tau_b``: the thrust of each thruster [N], in the order of the vehicle
        file's thrusters (:attr:`ControllerSetup.n_thrusters`). It replaces the allocation:
        the thrusters are asked for exactly these (saturated per the scenario's
        ``actuators.allocation.saturation``, then through the static characteristic or the
        full chains), and the commanded wrench recorded is B f. Needs thrusters (not ideal
        actuators). Give one of ``tau_b`` and ``thrust``.
    """

    tau_b: Any = None
    channels: dict[str, Any] = field(default_factory=dict)
    thrust: Any = None


@runtime_checkable
class SampledController(Protocol):
    """The contract of a plain-Python controller (module docstring)."""

    def reset(self, setup: ControllerSetup) -> None: ...

    def update(self, t: float, m: Measurement) -> Any: ...


def _check_rate(rate_hz: float, delay: float) -> None:
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ConfigError(
            "must be a finite number > 0 [Hz]", key="controller.rate_hz", value=rate_hz
        )
    if not (isinstance(delay, (int, float)) and math.isfinite(delay) and delay >= 0.0):
        raise ConfigError(
            "must be a finite number >= 0 [s]", key="controller.delay", value=delay
        )


@dataclass(frozen=True)
class PythonController:
    """A plain-Python controller, sampled: the user's object with its rate and delay, for
    :func:`auvtrack.simulate` (``controller=``).

    Attributes
    ----------
    obj : SampledController
        The user's object (``reset``, ``update``).
    rate_hz : float
        Sample rate [Hz], > 0.
    delay : float
        Computation and transport delay [s], >= 0: a command computed at t_k takes effect
        at t_k + delay.
    name : str
        Its name in messages and results (default: the class name).
    source : str
        Where it came from (``file.py:ClassName``), for the record.
    """

    obj: Any
    rate_hz: float
    delay: float = 0.0
    name: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        _check_rate(self.rate_hz, self.delay)
        for method in ("reset", "update"):
            if not callable(getattr(self.obj, method, None)):
                raise ConfigError(
                    f"a Python controller needs a method '{method}' (reset(setup), "
                    "update(t, measurement)); see docs/python-controllers.md",
                    key="controller.object",
                    value=self.label,
                )
        if not self.name:
            object.__setattr__(self, "name", type(self.obj).__name__)

    @property
    def label(self) -> str:
        return self.source or type(self.obj).__name__

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def describe(self) -> dict[str, Any]:
        params = getattr(self.obj, "parameters", None)
        return {
            "kind": "python",
            "object": self.label,
            "name": self.name,
            "rate_hz": self.rate_hz,
            "delay": self.delay,
            "parameters": dict(params) if isinstance(params, dict) else None,
        }


@dataclass(frozen=True)
class Sampled:
    """One of the compiled laws (:class:`~auvtrack.control.speed_gradient.SpeedGradient`,
    :class:`~auvtrack.control.computed_torque.ComputedTorque`,
    :class:`~auvtrack.control.pid.PID`) run digitally: evaluated at ``rate_hz`` on the state
    at each sample instant, its command held (zero-order hold) and applied after ``delay``,
    as a :class:`PythonController` is. Its internal state (the matrices U_k, the PID's
    integral) advances by its continuous law with the sampled signals held over the period:
    U_{k+1} = U_k + T U'(t_k) (forward Euler on the held derivative; docs/python-controllers.md,
    "Compiled laws, sampled"), and is constant between samples.

    Attributes
    ----------
    law : SpeedGradient, ComputedTorque or PID
    rate_hz : float
        Sample rate [Hz], > 0.
    delay : float
        [s], >= 0.
    """

    law: Any
    rate_hz: float
    delay: float = 0.0

    def __post_init__(self) -> None:
        _check_rate(self.rate_hz, self.delay)
        if not isinstance(self.law, LoopLaw):
            raise ConfigError(
                "must be a SpeedGradient, ComputedTorque or PID",
                key="controller",
                value=type(self.law).__name__,
            )

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def name(self) -> str:
        return type(self.law).__name__

    @property
    def label(self) -> str:
        return f"{self.name} at {self.rate_hz:g} Hz"

    def describe(self) -> dict[str, Any]:
        return {
            **self.law.describe(),
            "rate_hz": self.rate_hz,
            "delay": self.delay,
            "sampled": "zero-order hold; internal state U_{k+1} = U_k + T U'(t_k)",
        }


def load_controller_class(spec: str, base_dir: str | Path | None = None) -> type:
    """The class named by ``"path/to/file.py:ClassName"``, the file read relative to
    ``base_dir`` (the scenario file's folder) when it is not absolute.

    The file is executed as a module (named after its path), as ``import`` would: a scenario
    naming a Python controller runs that code (docs/scenarios.md, "Trust").

    Raises
    ------
    ConfigError
        Key ``controller.object``: a spec without ``:``, a file that does not exist or
        cannot be imported (the error of the user's code in the message), or no class of
        that name in it.
    """
    key = "controller.object"
    file_part, sep, name = str(spec).rpartition(":")
    if not sep or not file_part or not name.isidentifier():
        raise ConfigError(
            "must read 'path/to/file.py:ClassName'", key=key, value=spec
        )
    path = Path(file_part)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if path.suffix != ".py" or not path.is_file():
        raise ConfigError(
            f"no Python file {str(path)!r} (a relative path is read from the scenario file's "
            "folder)",
            key=key,
            value=spec,
        )
    mod_name = f"auvtrack_user_{abs(hash(str(path.resolve())))}"
    module = sys.modules.get(mod_name)
    if module is None or getattr(module, "__file__", None) != str(path.resolve()):
        loader_spec = importlib.util.spec_from_file_location(mod_name, path.resolve())
        if loader_spec is None or loader_spec.loader is None:  # pragma: no cover
            raise ConfigError("cannot be imported", key=key, value=spec)
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[mod_name] = module
        try:
            loader_spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[mod_name]
            raise ConfigError(
                f"importing {str(path)!r} raised {type(exc).__name__}: {exc}\n"
                + user_traceback(exc, path),
                key=key,
                value=spec,
            ) from None
    cls = getattr(module, name, None)
    if not inspect.isclass(cls):
        found = [
            n for n, v in vars(module).items() if inspect.isclass(v) and v.__module__ == mod_name
        ]
        raise ConfigError(
            f"{str(path)!r} defines no class {name!r}; its classes: {', '.join(found) or 'none'}",
            key=key,
            value=spec,
        )
    return cls


def user_traceback(exc: BaseException, path: str | Path | None = None) -> str:
    """The frames of ``exc``'s traceback in the user's code (those of ``path``, or all that
    are not auvtrack's), formatted: what a user needs to find the error in their file."""
    import traceback

    frames = traceback.extract_tb(exc.__traceback__)
    ours = str(Path(__file__).resolve().parents[1])
    keep = [
        f
        for f in frames
        if (path is not None and Path(f.filename).resolve() == Path(path).resolve())
        or (path is None and not str(Path(f.filename).resolve()).startswith(ours))
    ]
    keep = [f for f in keep if "importlib" not in f.filename]
    if not keep:
        return ""
    return "".join(traceback.format_list(keep)).rstrip()
