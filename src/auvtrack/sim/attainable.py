"""After a thruster fault: what the remaining thrusters can still deliver, and when the
commanded wrench lay outside it (issue 20, item 3; docs/faults.md, "Attainable wrench").

For each segment of the physical fault table from the first fault on (the gains k_j and
offsets c_j in force there, :class:`auvtrack.sim.loop.FaultTable`), the delivered wrench is
tau = B diag(k_j) f + B c_j with -f_max <= f <= f_max (the produced thrust's limits), a
zonotope shifted by the offsets' wrench (zero but for ``stuck`` and ``bias`` faults).
:func:`attainable_report` gives, per segment,

* the rank of B diag(k_j) and its lost directions (an orthonormal basis of the wrenches no
  remaining thrust produces; :func:`auvtrack.actuators.constrained.wrench_rank`);
* per body axis the largest and the most negative component attainable with the other
  five zero (the linear program of :meth:`ConstrainedAllocator.attainable`), shifted by
  the offsets' wrench B c_j;

and, at every log instant from the first fault on, whether the commanded wrench tau_cmd
lies in that set: the bounded least-squares distance ||B diag(k_j) f* - (tau_cmd - B c_j)||
(f* the wrench stage of the constrained allocator, unit weights, for tau_cmd - B c_j) above
``OUTSIDE_RTOL`` ||tau_cmd|| is outside. A stretch outside runs from its first logged
instant outside to the first logged instant inside after it (the run's end if none): its
length is known to the log interval, which is stated with it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auvtrack.actuators.constrained import ConstrainedAllocator

#: Relative wrench distance above which a commanded wrench counts as unattainable.
OUTSIDE_RTOL = 1e-6
#: ... plus this absolute part [N, N m] (a zero command is attainable).
OUTSIDE_ATOL = 1e-9


def _problem(b: np.ndarray, f_max: np.ndarray, k: np.ndarray) -> ConstrainedAllocator:
    off = [int(i) for i in np.flatnonzero(k == 0.0)]
    return ConstrainedAllocator.build(b * k[None, :], f_max=f_max, off=off)


def attainable_report(
    b: np.ndarray,
    f_max: np.ndarray,
    fault_times: np.ndarray,
    fault_gain: np.ndarray,
    t_log: np.ndarray,
    tau_cmd: np.ndarray,
    fault_offset: np.ndarray | None = None,
) -> dict[str, Any]:
    """The attainable set after each fault and the stretches of the run whose command lay
    outside it (module docstring); {} without faults. ``fault_offset`` (m + 1, n) [N]: the
    offsets c of the fault table (None: zeros).

    Returns
    -------
    dict
        ``segments``: one per fault segment, {"from_s", "gain", "offset", "rank",
        "lost_directions", "max_wrench", "min_wrench"}; ``outside``: the stretches
        [[from_s, length_s], ...]; ``longest_outside_s`` (0 when none);
        ``log_interval_s``, the resolution of the stretches; ``outside_rtol``.
    """
    times = np.asarray(fault_times, dtype=float)
    if times.shape[0] == 0:
        return {}
    gain = np.asarray(fault_gain, dtype=float)
    t = np.asarray(t_log, dtype=float)
    tau = np.asarray(tau_cmd, dtype=float)
    if fault_offset is None:
        offset = np.zeros_like(gain)
    else:
        offset = np.asarray(fault_offset, dtype=float)
    segments = []
    problems = []
    shifts = []
    for j in range(1, times.shape[0] + 1):
        k = gain[j]
        prob = _problem(b, f_max, k)
        problems.append(prob)
        w = np.asarray(b, dtype=float) @ offset[j]  # the offsets' wrench B c (0: none)
        shifts.append(w)
        rank = prob.rank()  # B diag(k) with the thrusters at k = 0 fixed off
        s_max, s_min = prob.attainable()
        segments.append(
            {
                "from_s": float(times[j - 1]),
                "gain": k.tolist(),
                "offset": offset[j].tolist(),
                "rank": int(rank.rank),
                "lost_directions": np.asarray(rank.lost_directions).T.tolist(),
                "max_wrench": (s_max + w).tolist(),
                "min_wrench": (s_min + w).tolist(),
            }
        )
    rows = np.searchsorted(times, t, side="right")  # segment of each log instant
    outside = np.zeros(t.shape[0], dtype=bool)
    for row in np.flatnonzero(rows > 0):
        if not np.isfinite(tau[row]).all():
            continue
        prob = problems[rows[row] - 1]
        target = tau[row] - shifts[rows[row] - 1]  # what B diag(k) f must deliver
        f = prob(target).f
        dist = float(np.linalg.norm(prob.B @ f - target))
        outside[row] = dist > OUTSIDE_RTOL * float(np.linalg.norm(tau[row])) + OUTSIDE_ATOL
    stretches = []
    i = 0
    n = t.shape[0]
    while i < n:
        if not outside[i]:
            i += 1
            continue
        start = i
        while i < n and outside[i]:
            i += 1
        end = t[i] if i < n else t[-1]
        stretches.append([float(t[start]), float(end - t[start])])
    dt = float(np.median(np.diff(t))) if n > 1 else 0.0
    return {
        "segments": segments,
        "outside": stretches,
        "longest_outside_s": max((s[1] for s in stretches), default=0.0),
        "log_interval_s": dt,
        "outside_rtol": OUTSIDE_RTOL,
    }
