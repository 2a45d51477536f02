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

from dataclasses import dataclass, field

import numpy as np

from auvtrack.actuators.allocation import RANK_RTOL, AllocationSpec, Allocator
from auvtrack.actuators.constrained import ConstrainedAllocator, work_sizes
from auvtrack.actuators.faults import FaultDetectorSpec, detected_table
from auvtrack.actuators.motor import ThrusterModelSpec
from auvtrack.actuators.observer import ChainSetup, ObserverSpec
from auvtrack.actuators.thruster import StaticThrusterSpec
from auvtrack.dynamics.vehicle import Vehicle
from auvtrack.errors import ConfigError
from auvtrack.sim.loop import (
    ALLOC_CONSTRAINED,
    ALLOC_PINV,
    ALLOCATED,
    FULL,
    STATIC,
    AllocationWork,
    DetectorWork,
    pinv_allocation_work,
)
from auvtrack.sim.solver_abi import solver_address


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
    detector : FaultDetectorSpec
        What the allocation learns of the physical thruster faults (default: nothing).
    """

    allocator: Allocator
    thrusters: StaticThrusterSpec | None
    inflow_known: bool
    positions: np.ndarray
    directions: np.ndarray
    chain: ChainSetup | None = None
    detector: FaultDetectorSpec = field(default_factory=FaultDetectorSpec)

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
        detector: FaultDetectorSpec | None = None,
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
        detector : FaultDetectorSpec, optional
            The fault detector whose reports the allocation uses (default: none).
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
        detector = detector or FaultDetectorSpec()
        if detector.observer:
            if chain is None:
                raise ConfigError(
                    "the observer-based detector needs the full thruster chains (actuators "
                    "mode 'full'): its residual's healthy part is the chains' thrust error",
                    key="detector.kind",
                    value=detector.kind,
                )
            if len(layout) > MAX_DETECTOR_THRUSTERS:
                raise ConfigError(
                    f"the observer-based detector handles at most {MAX_DETECTOR_THRUSTERS} "
                    f"thrusters (it keeps the layout of every set of thrusters it can "
                    f"declare off), the vehicle has {len(layout)}",
                    key="detector.kind",
                    value=detector.kind,
                )
            detector.thresholds(len(layout))  # one per thruster, or one for all
        return cls(
            allocator=alloc,
            thrusters=thr,
            inflow_known=bool(inflow_known),
            positions=np.array([t.position for t in layout], dtype=float),
            directions=np.array([t.direction for t in layout], dtype=float),
            chain=chain,
            detector=detector,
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
    def constrained(self) -> bool:
        """Whether the allocation is the constrained one (method ``constrained``)."""
        return self.allocator.spec.method == "constrained"

    @property
    def allocation_code(self) -> int:
        return ALLOC_CONSTRAINED if self.constrained else ALLOC_PINV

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
            "detector": self.detector.model_dump(mode="json"),
            "full_thrusters": None
            if self.chain is None
            else {
                "model": self.chain.models[0].model_dump(mode="json"),
                "observer": self.chain.observer.model_dump(mode="json"),
            },
        }


def known_right_inverse(alloc: Allocator, gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B diag(k_hat), its right inverse) for known gains ``gain`` (n,): the allocation's
    own B and B^+ where every k_hat is 1 (so that a healthy segment is the run without a
    detector), else the minimum-norm (weighted) inverse W^-1/2 (B diag(k_hat) W^-1/2)^+
    with the rank tolerance of :meth:`Allocator.build` (a thruster known to be off gets a
    zero row: it is not commanded; a layout that lost a direction is inverted on the
    directions it keeps)."""
    if np.all(gain == 1.0):
        return alloc.B.copy(), alloc.b_pinv.copy()
    b_k = alloc.B * gain[None, :]
    w = (
        np.ones(alloc.n_thrusters)
        if alloc.spec.method != "weighted" or alloc.spec.weights is None
        else np.broadcast_to(np.asarray(alloc.spec.weights, dtype=float), gain.shape)
    )
    s = 1.0 / np.sqrt(w)
    pinv = np.linalg.pinv(b_k * s[None, :], rcond=RANK_RTOL)
    return b_k, np.ascontiguousarray(pinv * s[:, None])


#: The most thrusters the observer-based detector handles (it keeps 2^n layouts).
MAX_DETECTOR_THRUSTERS = 12


def detector_work(setup: ActuatorSetup) -> DetectorWork:
    """The observer-based detector's record (:class:`auvtrack.sim.loop.DetectorWork`):
    its thresholds and persistence, and the layout B diag(k_hat) with its right inverse
    (:func:`known_right_inverse`, the ideal detector's) for every set of thrusters it can
    declare off (2^n: bit i of the index is thruster i), so that a report in the loop
    copies a layout and computes none."""
    alloc = setup.allocator
    n = alloc.n_thrusters
    b_all = np.empty((2**n, 6, n))
    pinv_all = np.empty((2**n, n, 6))
    bits = (np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1
    for m in range(2**n):
        b_all[m], pinv_all[m] = known_right_inverse(alloc, 1.0 - bits[m].astype(float))
    return DetectorWork(
        on=np.ones(1, dtype=np.int64),
        threshold=np.ascontiguousarray(setup.detector.thresholds(n, alloc.f_max)),
        persistence=np.array([setup.detector.persistence_s]),
        b_all=b_all,
        pinv_all=pinv_all,
        f_max=np.ascontiguousarray(alloc.f_max, dtype=float),
        since=np.full(n, np.nan),
        onset=np.full(n, np.nan),
        declared=np.full(n, np.nan),
        mask=np.zeros(1, dtype=np.int64),
        reports=np.zeros(1, dtype=np.int64),
    )


def detection_report(work: AllocationWork) -> dict[str, object]:
    """What the observer-based detector declared in a run: per thruster declared off, the
    instant its residual rose above the threshold for good (``onset_s``) and the instant
    it was declared (``declared_s``), with the settings."""
    dw = work.detector
    return {
        "threshold_n": dw.threshold.tolist(),
        "persistence_s": float(dw.persistence[0]),
        "declared": [
            {
                "thruster": i,
                "onset_s": float(dw.onset[i]),
                "declared_s": float(dw.declared[i]),
            }
            for i in range(dw.threshold.shape[0])
            if np.isfinite(dw.declared[i])
        ],
    }


def allocation_work(
    setup: ActuatorSetup,
    faults: tuple[np.ndarray, ...] | None,
    t_end: float,
) -> AllocationWork:
    """The allocation's record in the loop context: the gains and offsets its detector
    reports (none without a detector or faults; ``faults`` is (times, gain[, offset]) of
    :func:`auvtrack.actuators.faults.fault_table`), the known layouts with their inverses
    and the known offsets' wrench B c_hat per segment (:class:`AllocationWork`); with
    method ``constrained`` also the bounds, the problem of the spec and the solver's
    address (:func:`auvtrack.sim.solver_abi.solver_address`: compiled on the first such
    run in a process)."""
    alloc = setup.allocator
    n = alloc.n_thrusters
    if setup.detector.observer:
        # one report slot per thruster, not yet reached (inf), every row the healthy layout:
        # bit for bit the run without a detector until detector_step writes a report
        times, gain, offset = np.full(n, np.inf), np.ones((n + 1, n)), np.zeros((n + 1, n))
    elif faults is not None and setup.detector.active:
        f_off = faults[2] if len(faults) > 2 else np.zeros_like(faults[1])
        times, gain, offset = detected_table(
            faults[0], faults[1], setup.detector.delay, t_end, f_off
        )
    else:
        times, gain, offset = np.zeros(0), np.ones((1, n)), np.zeros((1, n))
    m1 = gain.shape[0]
    b = np.empty((m1, 6, n))
    b_pinv = np.empty((m1, n, 6))
    offset_w = np.zeros((m1, 6))
    for j in range(m1):
        b[j], b_pinv[j] = known_right_inverse(alloc, gain[j])
        if np.any(offset[j] != 0.0):
            offset_w[j] = alloc.B @ offset[j]
    known = pinv_allocation_work(
        np.ascontiguousarray(times),
        np.ascontiguousarray(gain),
        b,
        b_pinv,
        np.ascontiguousarray(offset),
        offset_w,
    )
    if setup.detector.observer:
        known = known._replace(detector=detector_work(setup))
    if not setup.constrained:
        return known
    f_max = np.asarray(alloc.f_max, dtype=float)
    lo = np.where(gain == 0.0, 0.0, -f_max[None, :])
    hi = np.where(gain == 0.0, 0.0, f_max[None, :])
    problem = ConstrainedAllocator.from_allocator(alloc)
    nf, ni = work_sizes(n)
    return known._replace(
        lo=np.ascontiguousarray(lo),
        hi=np.ascontiguousarray(hi),
        wrench_w=np.ascontiguousarray(problem.wrench_weights, dtype=float),
        levels=np.ascontiguousarray(problem.levels, dtype=np.int64),
        effort_w=np.ascontiguousarray(problem.effort_weights, dtype=float),
        max_iter=np.array([problem.max_iter], dtype=np.int64),
        f_last=np.zeros(n),
        state=np.zeros(n, dtype=np.int64),
        tau_last=np.full(6, np.nan),
        key=np.array([-1], dtype=np.int64),
        counts=np.zeros(3, dtype=np.int64),
        fwork=np.zeros(nf),
        iwork=np.zeros(ni, dtype=np.int64),
        info=np.zeros(4, dtype=np.int64),
        solver=np.array([solver_address()], dtype=np.int64),
    )
