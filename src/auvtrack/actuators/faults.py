"""Physical thruster faults: what a thruster delivers when it is damaged (docs/faults.md).

A fault is a step, at an instant, of the gain k_i in [0, 1] and the offset c_i [N] between
the thrust thruster i produces (its static characteristic (4)/(39), or the output of its
full chain, paper Sections 4-6) and the thrust it delivers to the vehicle,
f_del,i = k_i f_prod,i + c_i. Each fault sets both of its thruster's (k_i, c_i):

* ``off``: (0, 0);
* ``efficiency``: (``efficiency``, 0), an absolute level, not a factor on the gain in
  force; it clears an offset in force (a new state of the thruster, not a second fault on
  top of the first);
* ``stuck``: (0, ``thrust``), a constant delivered thrust whatever is commanded (a jammed
  pitch or a frozen shaft rate at a given value); ``stuck`` with thrust 0 is ``off``;
* ``bias``: (k in force, ``thrust``), a thrust added to what the thruster delivers (a
  fouled or miscalibrated thruster); it keeps the gain in force;
* ``recover``: (1, 0).

k_i(t) and c_i(t) are piecewise constant and right-continuous: the new values hold from
the fault's instant on. The controller does not know of them; the allocation learns of
them only through a detector (:class:`FaultDetectorSpec`).

:func:`fault_table` compiles a run's faults into the table the loop reads
(:class:`auvtrack.sim.loop.FaultTable`): the distinct fault instants (m,), the gains and
the offsets (m + 1, n) in force before the first and after each; checking every fault
against the run (a thruster that exists, an offset within its thrust limit, an instant in
the run, no two faults of one thruster at one instant) with a
:class:`~auvtrack.errors.ConfigError` that names the key.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from auvtrack.errors import ConfigError
from auvtrack.io.config import Frozen

#: The fault kinds and the gain each sets (None: the fault's ``efficiency``; "keep": the
#: gain in force, for ``bias``).
FAULT_KINDS: dict[str, float | str | None] = {
    "off": 0.0,
    "efficiency": None,
    "stuck": 0.0,
    "bias": "keep",
    "recover": 1.0,
}
#: The kinds whose ``thrust`` [N] is the delivered-thrust offset c (required there).
OFFSET_KINDS = ("stuck", "bias")


class ThrusterFault(Frozen):
    """A step of one thruster's delivered-thrust gain k and offset c (module docstring).

    Attributes
    ----------
    time : float
        Instant [s] from which the new gain holds.
    thruster : int
        Thruster index, 0-based, in the order of the vehicle's thruster layout (the columns
        of B).
    kind : {"off", "efficiency", "stuck", "bias", "recover"}
        ``off``: (k, c) = (0, 0) (no thrust delivered); ``efficiency``: (``efficiency``, 0);
        ``stuck``: (0, ``thrust``); ``bias``: (k in force, ``thrust``); ``recover``: (1, 0).
    efficiency : float, optional
        The gain k in [0, 1] of an ``efficiency`` fault (required there, and only there).
    thrust : float, optional
        The offset c [N] of a ``stuck`` or ``bias`` fault (required there, and only there),
        |thrust| <= the thruster's limit f_max (checked against the run).
    ramp : float
        ``efficiency`` only: the gain goes linearly from the one in force at ``time`` to
        ``efficiency`` over ``ramp`` seconds (fouling), >= 0; 0 (the default): a step.
    """

    time: float = Field(allow_inf_nan=False)
    thruster: int = Field(ge=0)
    kind: Literal["off", "efficiency", "stuck", "bias", "recover"]
    efficiency: float | None = Field(default=None, ge=0.0, le=1.0, allow_inf_nan=False)
    thrust: float | None = Field(default=None, allow_inf_nan=False)
    ramp: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)

    def gain(self, k_prev: float = 1.0) -> float:
        """The gain k this fault sets, ``k_prev`` the one in force before it (kept by
        ``bias``)."""
        k = FAULT_KINDS[self.kind]
        if k is None:
            assert self.efficiency is not None
            return float(self.efficiency)
        if k == "keep":
            return float(k_prev)
        assert isinstance(k, float)
        return k

    def offset(self) -> float:
        """The offset c [N] this fault sets (0 for the kinds without ``thrust``)."""
        if self.kind in OFFSET_KINDS:
            assert self.thrust is not None
            return float(self.thrust)
        return 0.0

    @property
    def end(self) -> float:
        """The instant [s] from which the fault's new state holds in full: ``time`` for a
        step, ``time + ramp`` for a ramp."""
        return self.time + self.ramp

    def describe(self) -> str:
        """A short label: ``thruster 2 off``, ``thruster 0 at 50 % efficiency``,
        ``thruster 1 stuck at 150 N``, ``thruster 3 biased by -20 N``."""
        if self.kind == "efficiency":
            over = f" over {self.ramp:g} s" if self.ramp > 0.0 else ""
            return f"thruster {self.thruster} at {100.0 * self.gain():g} % efficiency{over}"
        if self.kind == "stuck":
            return f"thruster {self.thruster} stuck at {self.offset():g} N"
        if self.kind == "bias":
            return f"thruster {self.thruster} biased by {self.offset():g} N"
        return f"thruster {self.thruster} {'off' if self.kind == 'off' else 'recovered'}"


def check_fault(
    fault: ThrusterFault,
    key: str,
    file: str | None = None,
    n_thrusters: int | None = None,
    f_max: np.ndarray | None = None,
) -> None:
    """The checks of one fault alone: ``efficiency`` given with that kind only, ``thrust``
    with ``stuck`` and ``bias`` only, a thruster that exists (when ``n_thrusters`` is
    known) and |thrust| within its limit (when the limits ``f_max`` (n,) [N] are known).
    ``key``: where the fault is (``faults[2]``, ``events[4]``)."""
    if (fault.kind == "efficiency") != (fault.efficiency is not None):
        problem = (
            "an 'efficiency' fault needs the gain 'efficiency' in [0, 1]"
            if fault.kind == "efficiency"
            else f"'efficiency' applies only to kind 'efficiency', not {fault.kind!r}"
        )
        raise ConfigError(
            problem,
            file=file,
            key=f"{key}.efficiency",
            value=fault.efficiency,
            has_value=fault.efficiency is not None,
        )
    if (fault.kind in OFFSET_KINDS) != (fault.thrust is not None):
        problem = (
            f"a {fault.kind!r} fault needs the delivered-thrust offset 'thrust' [N]"
            if fault.kind in OFFSET_KINDS
            else f"'thrust' applies only to kinds 'stuck' and 'bias', not {fault.kind!r}"
        )
        raise ConfigError(
            problem,
            file=file,
            key=f"{key}.thrust",
            value=fault.thrust,
            has_value=fault.thrust is not None,
        )
    if fault.ramp != 0.0 and fault.kind != "efficiency":
        raise ConfigError(
            f"'ramp' applies only to kind 'efficiency' (a gain that fouls over time), not "
            f"{fault.kind!r}",
            file=file,
            key=f"{key}.ramp",
            value=fault.ramp,
        )
    if n_thrusters is not None and not fault.thruster < n_thrusters:
        where = (
            "the run has no thrusters (ideal actuators): faults need actuators 'allocated', "
            "'static' or 'full'"
            if n_thrusters == 0
            else f"the vehicle has {n_thrusters} thrusters (indices 0 to {n_thrusters - 1})"
        )
        raise ConfigError(
            f"thruster {fault.thruster} does not exist: {where}",
            file=file,
            key=f"{key}.thruster",
            value=fault.thruster,
        )
    if f_max is not None and fault.thrust is not None:
        limit = float(np.asarray(f_max, dtype=float)[fault.thruster])
        if not abs(fault.thrust) <= limit:
            raise ConfigError(
                f"|thrust| must not exceed thruster {fault.thruster}'s limit f_max = "
                f"{limit:g} N (the allocation's max_thrust): a thruster cannot deliver more",
                file=file,
                key=f"{key}.thrust",
                value=fault.thrust,
            )


def check_no_conflict(
    faults: Sequence[ThrusterFault], keys: Sequence[str], files: Sequence[str | None]
) -> None:
    """No two faults of one thruster at one instant (which gain would hold is undefined),
    nor a fault of a thruster while a ramp of that thruster runs (at an instant in
    [time, time + ramp) of the ramp); the second one's ``time`` key is named."""
    seen: dict[tuple[int, float], int] = {}
    for j, f in enumerate(faults):
        for i, g in enumerate(faults):
            # (its end to 1e-9: time + ramp is rounded, a fault written at the end is not
            # inside it)
            inside = g.time < f.time < g.end - 1e-9 * max(1.0, abs(g.end))
            if i != j and g.thruster == f.thruster and inside:
                raise ConfigError(
                    f"thruster {f.thruster} is ramping from t = {g.time:g} s to {g.end:g} s "
                    f"({keys[i]}{'' if files[i] is None else ' of ' + str(files[i])}): a "
                    "second fault of that thruster during its ramp contradicts it",
                    file=files[j],
                    key=f"{keys[j]}.time",
                    value=f.time,
                )
        at = (f.thruster, f.time)
        if at in seen:
            i = seen[at]
            raise ConfigError(
                f"thruster {f.thruster} already has a fault at t = {f.time:g} s ({keys[i]}"
                f"{'' if files[i] is None else ' of ' + str(files[i])}: {faults[i].kind}): "
                "two faults of one thruster at one instant contradict each other",
                file=files[j],
                key=f"{keys[j]}.time",
                value=f.time,
            )
        seen[at] = j


def fault_table(
    faults: Sequence[ThrusterFault],
    keys: Sequence[str],
    files: Sequence[str | None],
    n_thrusters: int,
    t0: float,
    t_end: float,
    f_max: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The gains k(t) and offsets c(t) of a run, checked (module docstring): piecewise
    constant, except on the segments of an ``efficiency`` ramp, where k is linear.

    Parameters
    ----------
    faults : sequence of ThrusterFault
    keys, files : sequences of str, str or None
        Where each fault comes from (its key, ``faults[1]`` or ``events[3]``, and file),
        for the errors.
    n_thrusters : int
    t0, t_end : float
        The run [s]; every fault instant must lie in [t0, t_end]. A ramp may end after
        t_end (the scenario and the mission check that it ends within the mission): the
        run takes its beginning, as it takes the beginning of a mission it is shorter than.
    f_max : (n_thrusters,) ndarray, optional
        The thrust limits [N] a ``stuck`` or ``bias`` thrust must keep within.

    Returns
    -------
    times : (m,) ndarray
        The distinct fault instants and ramp ends, increasing [s].
    gain : (m + 1, n_thrusters) ndarray
        Row 0: ones (before the first fault); row j: the gains at ``times[j - 1]``.
    offset : (m + 1, n_thrusters) ndarray
        The offsets c [N] likewise (row 0: zeros).
    slope : (m + 1, n_thrusters) ndarray
        dk/dt [1/s] on each segment (zero but on a ramp's segments): on segment j,
        k(t) = gain[j] + slope[j] (t - times[j - 1]), j = number of times <= t.
    """
    for f, key, file in zip(faults, keys, files, strict=True):
        check_fault(f, key, file, n_thrusters, f_max)
        if not t0 <= f.time <= t_end:
            raise ConfigError(
                f"the fault at t = {f.time:g} s lies outside the run [{t0:g}, {t_end:g}] s",
                file=file,
                key=f"{key}.time",
                value=f.time,
            )
    check_no_conflict(faults, keys, files)
    instants = [f.time for f in faults] + [f.end for f in faults if f.ramp > 0.0]
    times = np.unique(np.array(instants, dtype=float))
    gain = np.ones((times.shape[0] + 1, n_thrusters))
    offset = np.zeros((times.shape[0] + 1, n_thrusters))
    slope = np.zeros((times.shape[0] + 1, n_thrusters))
    order = sorted(range(len(faults)), key=lambda j: faults[j].time)
    for j in order:
        f = faults[j]
        row = int(np.searchsorted(times, f.time)) + 1
        # the gain in force at the instant, as the earlier faults left it (a ramp's end
        # value exactly, where a ramp of this thruster ended at or before it)
        k_prev = float(gain[row, f.thruster])
        k_new = f.gain(k_prev)
        gain[row:, f.thruster] = k_new
        slope[row:, f.thruster] = 0.0
        offset[row:, f.thruster] = f.offset()
        if f.ramp > 0.0:
            # the segments inside the ramp: k at each one's start, and the ramp's slope
            end = int(np.searchsorted(times, f.end)) + 1
            rate = (k_new - k_prev) / f.ramp
            for r in range(row, end):
                gain[r, f.thruster] = k_prev + (k_new - k_prev) * (times[r - 1] - f.time) / f.ramp
                slope[r, f.thruster] = rate
    return times, gain, offset, slope


class FaultDetectorSpec(Frozen):
    """What the allocation learns of the physical faults (docs/faults.md, "Detection").

    Attributes
    ----------
    kind : {"none", "ideal", "observer"}
        ``none``: nothing (the allocation keeps the healthy layout; the default, so that
        existing runs do not change). ``ideal``: an idealised detector that reports each
        true fault, its thruster, its gain and its offset exactly, ``delay`` seconds after
        it happens (a recovery too); the allocation then works with the known gains k_hat
        and offsets c_hat (docs/faults.md). ``observer``: a detector that knows nothing of
        the true faults: per thruster the residual r_i = f_i - f_ideal,i between the
        thrust delivered and the thrust the allocation commanded (saturated), whose
        healthy part is the full chain's thrust error Delta f (58) that the paper's
        observer keeps small; thruster i is declared failed when |r_i| > ``threshold``
        at every step end for ``persistence`` seconds, and from then on the allocation
        takes it as off (k_hat_i = 0). Full thruster chains and a fixed-step engine only.
    delay : float
        Detection delay [s], >= 0 (``ideal`` only).
    threshold : float or tuple of float
        ``observer``: the residual threshold [N], > 0: one for every thruster or one per
        thruster (as many as the vehicle has). Default 0.25 % of each thruster's limit
        f_max (5 N on the RexROV's 2 kN; chosen from the case study's measured residual,
        docs/faults.md).
    persistence : float
        ``observer``: how long [s] |r_i| must stay above the threshold, >= 0 (default
        0.2 s).
    """

    kind: Literal["none", "ideal", "observer"] = "none"
    delay: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    threshold: float | tuple[float, ...] | None = None
    persistence: float | None = Field(default=None, ge=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _keys_of_kind(self) -> FaultDetectorSpec:
        if self.kind == "observer" and self.delay != 0.0:
            raise ValueError(
                f"'delay' applies only to kind 'ideal' (got kind {self.kind!r}); the observer "
                "detector's delay is what it measures ('threshold', 'persistence')"
            )
        if self.kind != "observer":
            for name in ("threshold", "persistence"):
                if getattr(self, name) is not None:
                    raise ValueError(
                        f"'{name}' applies only to kind 'observer' (got kind {self.kind!r})"
                    )
        if self.threshold is not None:
            values = (self.threshold,) if isinstance(self.threshold, float) else self.threshold
            if len(values) == 0 or not all(math.isfinite(v) and v > 0.0 for v in values):
                raise ValueError(
                    f"'threshold' must be one finite value > 0 [N] or one per thruster, "
                    f"got {self.threshold!r}"
                )
        return self

    @property
    def active(self) -> bool:
        return self.kind != "none"

    @property
    def observer(self) -> bool:
        """Whether this is the observer-based detector (run-time detection in the loop)."""
        return self.kind == "observer"

    def thresholds(self, n_thrusters: int, f_max: np.ndarray | None = None) -> np.ndarray:
        """The per-thruster thresholds [N] (n,): the given ones, or DEFAULT_THRESHOLD_FRACTION
        of each limit ``f_max`` (n,) [N] (of 2 kN without it); ConfigError naming
        ``detector.threshold`` when a list does not have one per thruster."""
        t = self.threshold
        if t is None:
            lim = np.full(n_thrusters, 2000.0) if f_max is None else np.asarray(f_max, float)
            return DEFAULT_THRESHOLD_FRACTION * lim
        if isinstance(t, float):
            return np.full(n_thrusters, t)
        if len(t) != n_thrusters:
            raise ConfigError(
                f"give one threshold for every thruster or one per thruster: the vehicle "
                f"has {n_thrusters}, got {len(t)}",
                key="detector.threshold",
                value=list(t),
            )
        return np.array(t, dtype=float)

    @property
    def persistence_s(self) -> float:
        """The persistence [s] in force (the default when not given)."""
        return DEFAULT_PERSISTENCE if self.persistence is None else float(self.persistence)


#: The observer detector's defaults: threshold as a fraction of each thruster's limit
#: f_max, and persistence [s] (from scripts/detector_delays.py on the case study: no false
#: alarm down to 2 N with 0.05 s; docs/faults.md).
DEFAULT_THRESHOLD_FRACTION = 0.0025
DEFAULT_PERSISTENCE = 0.2


def detected_table(
    times: np.ndarray,
    gain: np.ndarray,
    delay: float,
    t_end: float,
    offset: np.ndarray | None = None,
) -> tuple[np.ndarray, ...]:
    """The gains k_hat(t) an idealised detector reports: the fault table (``times`` (m,),
    ``gain`` (m + 1, n)) delayed by ``delay``, k_hat(t) = k(t - delay), with the instants
    that fall after ``t_end`` dropped (not reached in the run); given the offsets
    ``offset`` (m + 1, n) [N], also c_hat(t) = c(t - delay), as a third array."""
    shifted = np.asarray(times, dtype=float) + float(delay)
    keep = int(np.searchsorted(shifted, t_end, side="right"))
    out = (shifted[:keep].copy(), np.asarray(gain, dtype=float)[: keep + 1].copy())
    if offset is None:
        return out
    return (*out, np.asarray(offset, dtype=float)[: keep + 1].copy())
