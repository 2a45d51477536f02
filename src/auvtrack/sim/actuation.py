"""The actuator stage of a closed-loop run: allocation with saturation (paper eq. (3)) and,
optionally, the static thruster characteristic (eq. (4)/(39), Theorem 1's setting).

In the loop (:func:`auvtrack.sim.loop.system_rhs`) the commanded wrench tau_cmd becomes
per-thruster thrusts f = B^+ tau_cmd, saturated as the allocation says. With the static
characteristic, each f_i is turned into a shaft-rate command n_i = n(f_i, v_a) through the
exact inverse, using the inflow the controller assumes (the true one by default, or none),
limited to |n_i| <= n_max; the thrust the vehicle receives is f_i = K1 |n_i| n_i -
K2 |n_i| v_a,i with the true inflow. The vehicle receives tau_t = B f.

With full thrusters (Theorem 2's setting) each allocated f_i is the ideal thrust of a
thruster chain (:mod:`auvtrack.actuators.observer`): the observer (or, without it, the
inverse characteristic alone) turns it into a shaft-rate set-point for the motor's PID
loop, and the vehicle receives the thrust of the true shaft rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvtrack.actuators.allocation import AllocationSpec, Allocator
from auvtrack.actuators.motor import ThrusterModelSpec
from auvtrack.actuators.observer import ChainSetup, ObserverSpec
from auvtrack.actuators.thruster import StaticThrusterSpec
from auvtrack.dynamics.vehicle import Vehicle
from auvtrack.errors import ConfigError
from auvtrack.sim.loop import ALLOCATED, FULL, STATIC


@dataclass(frozen=True)
class ActuatorSetup:
    """Allocation (and optionally static thrusters) for :func:`auvtrack.simulate`.

    Build with :meth:`build`.

    Attributes
    ----------
    allocator : Allocator
    thrusters : StaticThrusterSpec or None
        None: the allocated (saturated) thrust is applied as is.
    inflow_known : bool
        Whether the shaft-rate command uses the true axial inflow (True) or assumes none.
    positions, directions : (n, 3)
        Thruster centres [m] and unit axes, body frame.
    chain : ChainSetup or None
        Full thruster dynamics with (or without) the observer.
    """

    allocator: Allocator
    thrusters: StaticThrusterSpec | None
    inflow_known: bool
    positions: np.ndarray
    directions: np.ndarray
    chain: ChainSetup | None = None

    @classmethod
    def build(
        cls,
        vehicle: Vehicle,
        allocation: AllocationSpec | None = None,
        *,
        static: StaticThrusterSpec | bool = False,
        inflow_known: bool = True,
        full: ThrusterModelSpec | None = None,
        observer: ObserverSpec | None = None,
    ) -> ActuatorSetup:
        """The actuator stage of ``vehicle``.

        Parameters
        ----------
        vehicle : Vehicle
        allocation : AllocationSpec, optional
            Default: pseudo-inverse with direction-preserving scaling at the file's limits.
        static : StaticThrusterSpec or bool
            True: the vehicle file's characteristic (K1 = rotor constant, K2 = 0); a spec:
            that one; False: no thruster characteristic.
        inflow_known : bool
        full : ThrusterModelSpec, optional
            Full thruster dynamics: every thruster this model (``static`` must be False).
        observer : ObserverSpec, optional
            Observer settings of the full dynamics (default: the paper's).
        """
        alloc = Allocator.build(vehicle, allocation)
        if alloc.spec.null_space_iterations > 0:
            raise ConfigError(
                "the null-space minimax step is available in Allocator.allocate but not yet "
                "in the closed loop; use 0",
                key="allocation.null_space_iterations",
                value=alloc.spec.null_space_iterations,
            )
        thr: StaticThrusterSpec | None
        if static is True:
            thr = StaticThrusterSpec.from_vehicle(vehicle)
        elif static is False:
            thr = None
        else:
            thr = static
        assert vehicle.spec.thrusters is not None  # Allocator.build checked it
        layout = vehicle.spec.thrusters.layout
        chain = None
        if full is not None:
            if thr is not None:
                raise ConfigError("give either static or full thrusters", key="static")
            v_max = vehicle.spec.thrusters.max_thrust
            if v_max is not None and abs(full.max_thrust - v_max) > 1e-9 * v_max:
                # the chain would deliver other thrusts than the vehicle's own thrusters (a
                # 2 kN chain on a 35 N vehicle overshoots its limit in every transient)
                raise ConfigError(
                    f"thruster model '{full.name}' has max_thrust {full.max_thrust:g} N, but "
                    f"vehicle '{vehicle.name}' states {v_max:g} N per thruster "
                    "(thrusters.max_thrust of its file): give the vehicle's own thruster model"
                    + (
                        f" ('{vehicle.spec.defaults.thruster_model}')"
                        if vehicle.spec.defaults.thruster_model
                        else ""
                    )
                    + " or one with the same limit",
                    key="thruster_model",
                    value=full.name,
                )
            f_max = alloc.f_max
            if np.any(f_max > full.max_thrust * (1.0 + 1e-9)):
                raise ConfigError(
                    f"the allocation's thrust limit {float(f_max.max()):g} N exceeds the "
                    f"thruster model's max_thrust {full.max_thrust:g} N",
                    key="thruster_model",
                    value=full.name,
                )
            chain = ChainSetup.build([full] * len(layout), observer or ObserverSpec())
        return cls(
            allocator=alloc,
            thrusters=thr,
            inflow_known=bool(inflow_known),
            positions=np.array([t.position for t in layout], dtype=float),
            directions=np.array([t.direction for t in layout], dtype=float),
            chain=chain,
        )

    @property
    def static(self) -> bool:
        return self.thrusters is not None

    @property
    def mode_code(self) -> int:
        if self.chain is not None:
            return FULL
        return STATIC if self.thrusters is not None else ALLOCATED

    @property
    def saturation_code(self) -> int:
        return int(self.allocator.mode)

    @property
    def f_max(self) -> np.ndarray:
        return self.allocator.f_max

    @property
    def n_thrusters(self) -> int:
        return int(self.allocator.B.shape[1])

    def context_arrays(self) -> tuple[np.ndarray, ...]:
        """(B, B^+, f_max, positions, directions, K1, K2, n_max) for the loop context."""
        n = self.n_thrusters
        if self.thrusters is None:
            k1, k2, n_max = np.ones(n), np.zeros(n), np.full(n, np.inf)
        else:
            k1, k2, n_max = self.thrusters.arrays(n)
        return (
            self.allocator.B,
            self.allocator.b_pinv,
            self.allocator.f_max,
            self.positions,
            self.directions,
            k1,
            k2,
            n_max,
        )

    def describe(self) -> dict[str, object]:
        return {
            "allocation": self.allocator.spec.model_dump(mode="json"),
            "static_thrusters": None
            if self.thrusters is None
            else self.thrusters.model_dump(mode="json"),
            "inflow_known": self.inflow_known,
            "full_thrusters": None
            if self.chain is None
            else {
                "model": self.chain.models[0].model_dump(mode="json"),
                "observer": self.chain.observer.model_dump(mode="json"),
            },
        }
