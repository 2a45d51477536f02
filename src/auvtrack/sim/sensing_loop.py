"""Sensors and the estimator inside the sampled closed loop (issue 19; docs/estimation.md,
"In the closed loop").

Sensors do not act on the plant, so they split no step (closed-loop.md, "Time"): the
compiled segment (:func:`auvtrack.sim.sampled.segment`) integrates exactly as without
them and then takes the truth at every sensor instant inside the segment from the step's
interpolant, :func:`sensed_segment`:

* the plant's state (eta_n, nu_b) at an instant s strictly inside a grid step
  [t_a, t_b] is the cubic Hermite interpolant of the step's two ends and their
  derivatives (local error O(h^4); a breakpoint inside the step, where x' jumps, makes it
  O(h^2) there);
* its derivative at s, and so the accelerations an IMU reads, is the linear interpolant
  of the derivatives at the step's two ends (the right-hand side evaluated there, exact:
  error O(h^2)). Not the right-hand side at the interpolated state: that needs the
  thruster chains' states between the steps, whose fast dynamics no interpolant of the
  step's ends follows (it gave accelerations ten times the true ones). A mass jump inside
  a step is spread over that step;
* an instant on the grid takes the state there (exactly the engine's) and the derivative's
  left limit (the command that was held until then: sensors are sampled before the
  controller's new command, closed-loop.md's order sensors, estimator, controller, hold).

Each truth row (``TR_*``, :data:`N_TR` columns) holds t, the pose, the velocity relative
to the water (the plant's nu_b), the velocity of O over ground in body axes, the
derivative of nu_b and the acceleration of O in NED (the current's rate included). At each
sample instant the driver hands the rows taken since the last one to :class:`SensingSuite`
(Python): each sensor samples its own rows (:class:`~auvtrack.sensing.online.OnlineSensor`),
the aiding readings go to the filter, the filter advances over the new IMU steps
(:class:`~auvtrack.sensing.online.OnlineEskf`), and the estimate is written where the
controller reads its measurement.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from auvtrack.dynamics.environment import current_rate
from auvtrack.dynamics.kinematics import rotation_nb
from auvtrack.errors import ConfigError
from auvtrack.sensing import eskf as ek
from auvtrack.sensing.compass import Compass
from auvtrack.sensing.dvl import Dvl
from auvtrack.sensing.gnss import Gnss
from auvtrack.sensing.imu import Imu
from auvtrack.sensing.load import AnySensor, sensor_from_spec
from auvtrack.sensing.online import (
    AIDING_OF,
    OnlineEskf,
    OnlineSensor,
    aiding_rows,
    estimate_kernel,
    instants,
    sensor_kind,
)
from auvtrack.sensing.pressure import PressureSensor
from auvtrack.sensing.setup import SensingSpec, scaled
from auvtrack.sensing.spec import load_sensor_spec
from auvtrack.sensing.usbl import Usbl
from auvtrack.sim.integrators import rk4_run
from auvtrack.sim.loop import system_rhs
from auvtrack.sim.result import Channel

#: Columns of a truth row: t; x, y, z, phi, theta, psi; u, v, w, p, q, r (relative to the
#: water); u, v, w of O over ground (body axes); the derivative of nu_b (6); a_n (3).
TR_T, TR_ETA, TR_NU, TR_VG, TR_NUDOT, TR_AN = 0, 1, 7, 13, 16, 22
N_TR = 25

#: The truth columns each sensor kind samples, in its module's ``TRUTH_NAMES`` order.
TRUTH_COLUMNS = {
    "imu": [4, 5, 6, 10, 11, 12, 19, 20, 21, 22, 23, 24],
    "dvl": [4, 5, 6, 13, 14, 15, 10, 11, 12, 3],
    "pressure": [4, 5, 6, 3],
    "compass": [6],
    "usbl": [4, 5, 6, 1, 2, 3],
    "gnss": [4, 5, 6, 1, 2, 3],
}

#: An instant within this fraction of the step of a grid point is that grid point.
_ON_GRID = 1e-9


@njit(cache=True)
def truth_row(t: float, x: np.ndarray, f: np.ndarray, ctx: Any, row: np.ndarray) -> None:
    """The truth row (``TR_*``) at t from the state x (Euler layout) and its derivative f
    there: a_n = R_nb (v_dot + omega x v) + dV_c/dt, the velocity over ground
    R_nb^T (R_nb v + V_c) from the kinematics' own position rate f[0:3]."""
    r = np.empty((3, 3))
    rotation_nb(x[3], x[4], x[5], r)
    vc_dot = np.empty(3)
    current_rate(t, ctx.current_grid, ctx.current_values, vc_dot)
    row[TR_T] = t
    for i in range(6):
        row[TR_ETA + i] = x[i]
        row[TR_NU + i] = x[6 + i]
        row[TR_NUDOT + i] = f[6 + i]
    u, v, w, p, q, rr = x[6], x[7], x[8], x[9], x[10], x[11]
    ab0 = f[6] + (q * w - rr * v)
    ab1 = f[7] + (rr * u - p * w)
    ab2 = f[8] + (p * v - q * u)
    for i in range(3):
        row[TR_VG + i] = r[0, i] * f[0] + r[1, i] * f[1] + r[2, i] * f[2]
        row[TR_AN + i] = r[i, 0] * ab0 + r[i, 1] * ab1 + r[i, 2] * ab2 + vc_dot[i]


@njit(cache=True)
def truth_at(t: float, x: np.ndarray, ctx: Any, f: np.ndarray, row: np.ndarray) -> None:
    """:func:`truth_row` at (t, x), the derivative evaluated there (side t)."""
    system_rhs(t, t, x, ctx, f)
    truth_row(t, x, f, ctx, row)


@njit(cache=True)
def sensed_segment(
    x0: np.ndarray, t0: float, dt: float, begin: int, end: int, n_steps: int,
    t_final: float, breaks: np.ndarray, log_every: int, ctx: Any, t_log: np.ndarray,
    x_log: np.ndarray, chain_substeps: int, hist: np.ndarray, etd: Any, counts: np.ndarray,
    work: Any, inst: np.ndarray, sp: np.ndarray, tbuf: np.ndarray, knots: np.ndarray,
    kt: np.ndarray, sw: np.ndarray,
) -> tuple[int, int, float, int, int]:  # fmt: skip
    """:func:`~auvtrack.sim.integrators.rk4_run` for the grid steps ``begin <= k < end``
    logging every grid point into ``knots`` / ``kt`` (the integration is the same: logging
    does not enter it), the log points of ``log_every`` copied from them into ``t_log`` /
    ``x_log`` (exactly those one call with ``log_every`` logs), then the truth rows of the
    sensor instants ``inst[sp[0]:]`` in (t_begin, t_end] appended to ``tbuf`` (``sp[1]``
    rows there; module docstring). ``sw`` (4, n) scratch."""
    n = x0.shape[0]
    xa, fa, xs, fs = sw[0], sw[1], sw[2], sw[3]
    fl = np.empty(12)
    for i in range(n):
        xa[i] = x0[i]
    st, n_k, t_stop, bad, sub = rk4_run(
        x0,
        t0,
        dt,
        begin,
        end,
        n_steps,
        t_final,
        breaks,
        1,
        ctx,
        kt,
        knots,
        chain_substeps,
        hist,
        etd,
        counts,
        work,
    )
    # the log points: x0 at the run's start, every log_every-th grid point, the end
    n_log = 0
    first = 0
    if begin == 0 and n_k > 0:
        t_log[0] = kt[0]
        for i in range(n):
            x_log[0, i] = knots[0, i]
        n_log = 1
        first = 1
    for j in range(first, n_k):
        g = begin + j - first + 1
        if g % log_every == 0 or g == n_steps:
            t_log[n_log] = kt[j]
            for i in range(n):
                x_log[n_log, i] = knots[j, i]
            n_log += 1
    # the truth rows of the instants inside the steps taken
    n_inst = inst.shape[0]
    ptr, rows = sp[0], sp[1]
    ta = t0 + begin * dt if begin > 0 else t0
    for j in range(first, n_k):
        tb = kt[j]
        h = tb - ta
        tol = _ON_GRID * dt
        if ptr < n_inst and inst[ptr] <= tb + tol:
            xb = knots[j]
            side_a, side_b = ta + 1e-6 * h, tb - 1e-6 * h
            system_rhs(ta, side_a, xa, ctx, fa)
            system_rhs(tb, side_b, xb, ctx, fs)
            while ptr < n_inst and inst[ptr] <= tb + tol:
                s = inst[ptr]
                if abs(s - tb) <= tol:
                    truth_row(s, xb, fs, ctx, tbuf[rows])
                else:
                    tau = (s - ta) / h
                    t2, t3 = tau * tau, tau * tau * tau
                    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
                    h10 = t3 - 2.0 * t2 + tau
                    h01 = -2.0 * t3 + 3.0 * t2
                    h11 = t3 - t2
                    for i in range(12):
                        xs[i] = h00 * xa[i] + h10 * h * fa[i] + h01 * xb[i] + h11 * h * fs[i]
                        fl[i] = (1.0 - tau) * fa[i] + tau * fs[i]
                    truth_row(s, xs, fl, ctx, tbuf[rows])
                rows += 1
                ptr += 1
        for i in range(n):
            xa[i] = knots[j, i]
        ta = tb
    sp[0], sp[1] = ptr, rows
    return st, n_log, t_stop, bad, sub


def channel_name(sensor: str, field: str) -> str:
    """``sensor_<name>_<field>``, the sensor's name with '-' as '_' (CF names are letters,
    digits and underscores)."""
    return f"sensor_{sensor.replace('-', '_')}_{field}"


@njit(cache=True)
def _imu_point_truth(rows: np.ndarray, lever: np.ndarray, p: np.ndarray, v: np.ndarray) -> None:
    """p (m, 3), v (m, 3) receive the IMU origin's NED position and velocity over ground
    of each truth row: p + R l and R (v_g + omega x l)."""
    r = np.empty((3, 3))
    for k in range(rows.shape[0]):
        rotation_nb(rows[k, 4], rows[k, 5], rows[k, 6], r)
        wx, wy, wz = rows[k, 10], rows[k, 11], rows[k, 12]
        c0 = rows[k, 13] + wy * lever[2] - wz * lever[1]
        c1 = rows[k, 14] + wz * lever[0] - wx * lever[2]
        c2 = rows[k, 15] + wx * lever[1] - wy * lever[0]
        for i in range(3):
            p[k, i] = rows[k, 1 + i] + r[i, 0] * lever[0] + r[i, 1] * lever[1] + r[i, 2] * lever[2]
            v[k, i] = r[i, 0] * c0 + r[i, 1] * c1 + r[i, 2] * c2


def _nominal_truth(rows: np.ndarray, lever_imu: np.ndarray) -> tuple[np.ndarray, ...]:
    """(p_imu_n, v_imu_n, rpy) (m, 3) each of truth rows (:func:`_imu_point_truth`)."""
    m = rows.shape[0]
    p, v = np.empty((m, 3)), np.empty((m, 3))
    _imu_point_truth(np.ascontiguousarray(rows), np.asarray(lever_imu, dtype=float), p, v)
    return p, v, rows[:, 4:7].copy()


class SensingSuite:
    """The sensors, the filter and the estimate of one run (module docstring).

    Parameters
    ----------
    spec : SensingSpec
    t0, t_end : float
        The run's span [s].
    dt : float
        The engine's step [s].
    sample_steps : int
        The controller's sample period in engine steps.
    seed : int
    known_current : callable or None
        ``known_current(t) -> (3,)`` the NED current the controller knows at t (subtracted
        from the velocity over ground to give the velocity relative to the water the law
        reads), None when it knows none.
    base : Path, optional
        Folder that relative sensor paths are read against (the scenario file's).
    """

    def __init__(
        self, spec: SensingSpec, t0: float, t_end: float, dt: float, sample_steps: int,
        seed: int, known_current: Any = None, base: Path | None = None,
    ) -> None:  # fmt: skip
        self.spec = spec
        self.t0, self.t_end, self.dt = t0, t_end, dt
        self.known_current = known_current
        sensors: list[AnySensor] = []
        kinds: dict[str, int] = {}
        for i, name in enumerate(spec.sensors):
            key = f"sensing.sensors[{i}]"
            path = Path(name)
            if (
                base is not None
                and (path.suffix == ".toml" or "/" in name)
                and not path.is_absolute()
            ):
                path = base / path
            try:
                raw = load_sensor_spec(path if path.suffix == ".toml" else name)
                s = sensor_from_spec(scaled(raw, spec.noise_scale))
            except ConfigError as exc:
                raise ConfigError(f"{exc}", key=key, value=name) from None
            kind = sensor_kind(s)
            if kind in kinds:
                raise ConfigError(
                    f"a second {kind} (the first is sensors[{kinds[kind]}]): a run takes at "
                    "most one sensor of each kind",
                    key=key,
                    value=name,
                )
            kinds[kind] = i
            sensors.append(s)
        names = [s.name for s in sensors]
        if len(set(names)) != len(names):
            raise ConfigError("two sensors share a name (each seeds its own stream from it)",
                              key="sensing.sensors", value=names)  # fmt: skip
        self.by_kind = {sensor_kind(s): s for s in sensors}
        if "dvl" in self.by_kind and spec.seabed_depth is None:
            raise ConfigError(
                "a DVL needs the seabed's depth for its bottom lock [m, NED down]",
                key="sensing.seabed_depth",
            )
        if spec.estimator == "none" and spec.controller_reads == "estimate":
            raise ConfigError(
                "without an estimator there is no estimate to read: set "
                "sensing.controller_reads = 'truth' or sensing.estimator = 'eskf'",
                key="sensing.controller_reads",
                value=spec.controller_reads,
            )
        self.online = {
            s.name: OnlineSensor(
                s, seed, t0,
                seabed_depth=math.inf if spec.seabed_depth is None else spec.seabed_depth,
                transceiver_n=np.asarray(spec.usbl_transceiver_n, dtype=float),
            )
            for s in sensors
        }  # fmt: skip
        # every sensor's instants, merged; each sensor's rows among them
        own = {s.name: instants(s, t0, t_end) for s in sensors}
        merged = np.unique(np.concatenate(list(own.values())))
        self.inst = merged
        self.index = {name: np.searchsorted(merged, t) for name, t in own.items()}
        self.taken = dict.fromkeys(own, 0)  # rows of each sensor sampled so far
        # the most rows one sample period can bring, and the buffer
        period = sample_steps * dt
        edges = t0 + period * np.arange(math.floor((t_end - t0) / period + 1e-9) + 2)
        per = np.diff(np.searchsorted(merged, edges + _ON_GRID * dt, side="right"))
        cap = int(per.max()) + 2 if per.size else 2
        self.tbuf = np.zeros((cap, N_TR))
        self.sp = np.zeros(2, dtype=np.int64)
        self.g0 = 0  # global index of tbuf's row 0
        # the filter
        self.eskf: ek.Eskf | None = None
        self.filter: OnlineEskf | None = None
        self.imu = self.by_kind.get("imu")
        self.lever_imu = np.zeros(3)
        self.r_bs = np.eye(3)
        if spec.estimator == "eskf":
            if self.imu is None:
                raise ConfigError(
                    "the filter is driven by an IMU: add one to sensing.sensors (e.g. "
                    "'stim300' or 'perfect-imu')",
                    key="sensing.sensors",
                    value=list(spec.sensors),
                )
            if not any(k in self.by_kind for k in ("usbl", "gnss")) and t_end - t0 > 60.0:
                warnings.warn(
                    f"sensing: no position aiding (USBL or GNSS) for a {t_end - t0:g} s run: "
                    "the estimated position is dead reckoning and drifts without bound "
                    f"({self._drift_text()})",
                    stacklevel=2,
                )
            assert isinstance(self.imu, Imu)
            espec = spec.eskf_spec(self.imu.spec.rate_hz)
            b = self.by_kind

            def spec_of(kind: str, cls: type) -> Any:
                return b[kind].spec if isinstance(b.get(kind), cls) else None

            self.eskf = ek.Eskf.from_specs(
                espec, self.imu.spec, dvl=spec_of("dvl", Dvl),
                pressure=spec_of("pressure", PressureSensor), compass=spec_of("compass", Compass),
                usbl=spec_of("usbl", Usbl), gnss=spec_of("gnss", Gnss),
            )  # fmt: skip
            self.lever_imu = np.asarray(self.imu.spec.mount.lever_arm_b, dtype=float)
            self.r_bs = self.eskf.params[ek.P_RBS : ek.P_RBS + 9].reshape(3, 3).copy()
        self.imu_t = own[self.imu.name] if self.imu is not None else np.zeros(0)
        # the estimate the controller reads, and what is recorded
        self.eta_hat = np.zeros(6)
        self.nu_hat = np.zeros(6)
        self.omega_last = np.zeros(3)
        self.truth_out: list[np.ndarray] = []  # truth at the filter's output instants
        self.bias_out: list[np.ndarray] = []
        self.last: dict[str, dict[str, np.ndarray]] = {}
        self.wall_s = 0.0
        self._view: Any = None
        self._no_current = np.zeros(3)
        self._flushed = False
        self._template: dict[str, Channel] | None = None
        self.finished = False

    def estimate_view(self) -> Any:
        """The :class:`~auvtrack.control.base.Estimate` of the measurement (read-only views
        of what :meth:`consume` refills), or None without a filter."""
        from auvtrack.control.base import Estimate

        if self.filter is None:
            return None

        def ro(a: np.ndarray) -> np.ndarray:
            v = a.view()
            v.flags.writeable = False
            return v

        est = Estimate(self.t0, ro(self.eta_hat), ro(self.nu_hat), ro(self.filter.x),
                       ro(self.filter.p))  # fmt: skip
        self._view = est
        return est

    def _drift_text(self) -> str:
        dvl = self.by_kind.get("dvl")
        if isinstance(dvl, Dvl):
            sigma_v = dvl.spec.beam_noise
            t = self.t_end - self.t0
            walk = sigma_v * math.sqrt(t / dvl.spec.rate_hz)
            return (
                f"with the DVL's {sigma_v:g} m/s beam noise alone about {walk:.2g} m (1 sigma) "
                "after the run, plus the heading error times the distance travelled"
            )
        return "without a DVL the velocity is the IMU's integral: tens of metres in minutes"

    # ------------------------------------------------------------------------------------
    def start(self, x0: np.ndarray, ctx: Any) -> None:
        """The rows at t0 (every sensor's first instant), taken from x0 with nothing
        applied yet, and the filter's initial state: the truth of the IMU's origin there,
        with the spec's P0."""
        f = np.empty(x0.shape[0])
        truth_at(self.t0, x0, ctx, f, self.tbuf[0])
        self.sp[0], self.sp[1] = 1, 1
        if self.eskf is not None:
            p, v, rpy = _nominal_truth(self.tbuf[:1], self.lever_imu)
            x_nom = ek.nominal_state(p[0], v[0], rpy[0])
            max_block = int(self.tbuf.shape[0])
            n_imu = self.imu_t.shape[0]
            capacity = sum(
                self.index[n].shape[0] for n, o in self.online.items() if o.kind != "imu"
            )
            self.filter = OnlineEskf(self.eskf, x_nom, self.eskf.initial_covariance(), self.t0,
                                     n_imu, max_block, capacity)  # fmt: skip

    def consume(self) -> None:
        """Sample every sensor at its rows taken since the last call, feed the filter, and
        update the estimate (``eta_hat``, ``nu_hat``)."""
        n = int(self.sp[1])
        if n == 0:
            return
        rows = self.tbuf[:n]
        upto = self.g0 + n
        imu_block = None
        for name, onl in self.online.items():
            idx = self.index[name]
            a = self.taken[name]
            b = a + int(np.searchsorted(idx[a:], upto))
            if b == a:
                continue
            sel = rows[idx[a:b] - self.g0]
            cols = TRUTH_COLUMNS[onl.kind]
            truth = np.ascontiguousarray(sel[:, cols])
            bias_start = None if onl.bias is None else onl.bias.copy()
            block = onl.sample(truth)
            self.taken[name] = b
            self.last[name] = block
            if onl.kind == "imu":
                # the bias state at each of the block's instants
                assert bias_start is not None
                after = onl.biases[-1]
                imu_block = (block, sel, np.vstack([bias_start[None, :], after[:-1]]))
            elif self.filter is not None:
                kind = AIDING_OF[onl.kind]
                z, valid = aiding_rows(onl.kind, block)
                aux = None
                if kind == "usbl":
                    aux = np.broadcast_to(onl.transceiver_n, (z.shape[0], 3)).copy()
                self.filter.add(kind, block["t"], block["t_delivered"], z, valid, aux)
        if self.filter is not None and imu_block is not None:
            block, sel, bias_at = imu_block
            u = np.ascontiguousarray(np.hstack([block["f_s"], block["omega_s"]]))
            k0 = self.filter.k
            n_out0 = len(self.filter.out_t)
            self.filter.advance(u)
            self.omega_last = u[-1, 3:6]
            # the truth at the output instants, for the estimate's error and NEES
            skip = self.filter.eskf.skip
            steps = k0 + np.arange(u.shape[0])
            at = np.flatnonzero(steps % skip == 0)
            if at.size and len(self.filter.out_t) > n_out0:
                self.truth_out.append(sel[at])
                self.bias_out.append(bias_at[at])
            self._estimate()
        self.g0 += n
        self.sp[1] = 0

    def _estimate(self) -> None:
        """eta_hat, nu_hat of the body origin O from the filter's state
        (:func:`~auvtrack.sensing.online.estimate_kernel`): the velocity relative to the
        water less the current the controller knows (none when it knows none)."""
        f = self.filter
        assert f is not None
        t = self.t0 + (f.k - 1) * f.dt
        vc = self._no_current if self.known_current is None else np.asarray(
            self.known_current(t), dtype=float)  # fmt: skip
        estimate_kernel(f.x, self.omega_last, self.r_bs, self.lever_imu, vc, self.eta_hat,
                        self.nu_hat)  # fmt: skip
        if self._view is not None:
            self._view.t = t

    def finish(self) -> None:
        """The rows after the last sample instant (to the run's end), then the filter's
        readings never applied become ``outside``."""
        self.consume()
        if self.filter is not None:
            self.filter.finish()
        self.finished = True

    # ------------------------------------------------------------------------------------
    def channels(self) -> dict[str, Channel]:
        """The readings of every sensor (:func:`channel_name`) and, with the filter,
        the estimate at its output rate (``est_*``), its 1-sigma bounds, its error against
        the truth and NEES, and each aiding kind's innovations, NIS and status (``nis_*``),
        each with its own instants."""
        out: dict[str, Channel] = {}
        for name, onl in self.online.items():
            f = onl.fields()
            if not f:
                continue
            t = f["t"]
            for field, data in f.items():
                if field in ("t",):
                    continue
                arr = np.asarray(data, dtype=float)
                dims = () if arr.ndim == 1 else ("xyz",) if arr.shape[1] == 3 else ("beam",)
                out[channel_name(name, field)] = Channel(
                    arr, _UNITS.get(field, "1"), dims, f"{name} {field}", time=t
                )
        if self.filter is None:
            return out
        res = self.filter.output(self.lever_imu)
        t = res.t
        n = t.shape[0]
        truth = np.concatenate(self.truth_out) if self.truth_out else np.zeros((0, N_TR))
        m = min(n, truth.shape[0])
        p_o = res.position_of(np.zeros(3)) if n else np.zeros((0, 3))
        out["est_p_n"] = Channel(p_o, "m", ("xyz",), "estimated position of O, NED", time=t)
        out["est_rpy"] = Channel(
            res.rpy, "rad", ("xyz",), "estimated attitude (phi, theta, psi)", time=t
        )
        out["est_v_n"] = Channel(
            res.v_n, "m/s", ("xyz",), "estimated velocity of the IMU over ground, NED", time=t
        )
        out["est_b_a"] = Channel(res.b_a, "m/s^2", ("xyz",), "estimated accelerometer bias", time=t)
        out["est_b_g"] = Channel(res.b_g, "rad/s", ("xyz",), "estimated gyro bias", time=t)
        with np.errstate(invalid="ignore"):  # a round-off negative variance reads NaN
            sigma = res.sigma
        out["est_sigma"] = Channel(
            sigma,
            "1",
            ("error_state",),
            "1-sigma of each error-state component (m, m/s, rad, m/s^2, rad/s)",
            time=t,
        )
        err = np.full((n, ek.N_ERROR), np.nan)
        if m:
            p, v, rpy = _nominal_truth(truth[:m], self.lever_imu)
            bias = np.concatenate(self.bias_out)[:m]
            b_a = self.imu.params[14 + 5 : 14 + 8] + bias[:, 0:3] + bias[:, 6:9]  # type: ignore[union-attr]
            b_g = self.imu.params[22 + 5 : 22 + 8] + bias[:, 3:6] + bias[:, 9:12]  # type: ignore[union-attr]
            sub = ek.FilterOutput(t[:m], res.x[:m], res.P[:m], {}, res.lever_arm_imu_b)
            err[:m] = ek.error_state(sub, p, v, rpy, b_a, b_g)
        out["est_error"] = Channel(
            err,
            "1",
            ("error_state",),
            "true minus estimated error state (m, m/s, rad, m/s^2, rad/s)",
            time=t,
        )
        nees = np.full(n, np.nan)
        if m:
            try:
                nees[:m] = ek.nees(ek.FilterOutput(t[:m], res.x[:m], res.P[:m], {}), err[:m])
            except np.linalg.LinAlgError:  # a singular P (noise-free sensors): row by row
                for k in range(m):
                    try:
                        nees[k] = float(err[k] @ np.linalg.solve(res.P[k], err[k]))
                    except np.linalg.LinAlgError:
                        nees[k] = np.nan
        out["est_nees"] = Channel(
            nees, "1", (), "normalised estimation error squared (15 dof)", time=t
        )
        for kind, up in res.updates.items():
            out[f"nis_{kind}"] = Channel(
                np.asarray(up.nis, dtype=float),
                "1",
                (),
                f"{kind} normalised innovation squared",
                time=up.t,
            )
            out[f"status_{kind}"] = Channel(
                np.asarray(up.status, dtype=float),
                "1",
                (),
                f"{kind} update status ({_STATUS_TEXT})",
                time=up.t,
            )
        return out

    def flush_channels(self) -> dict[str, Channel]:
        """The channels for one chunk of the result: every chunk holds the same channels
        (a streamed file defines its variables at the first), empty until the run has
        finished (:meth:`finish`), then all of them once."""
        if self.finished and not self._flushed:
            self._flushed = True
            return self.channels()
        if self._template is None:
            self._template = {
                k: Channel(c.data[:0], c.units, c.dims, c.description,
                           None if c.time is None else c.time[:0])
                for k, c in self.channels().items()
            }  # fmt: skip
        return dict(self._template)

    def coords(self) -> dict[str, list[str]]:
        """The labels of the sensing channels' own dimensions."""
        return {"beam": ["1", "2", "3", "4"], "error_state": list(ek.ERROR_NAMES)}

    def summary(self) -> dict[str, Any]:
        """The solver-attribute summary: sensors, the filter's counts per kind, mean NEES."""
        s: dict[str, Any] = {
            "sensors": {n: o.sensor.spec.kind for n, o in self.online.items()},
            "estimator": self.spec.estimator,
            "controller_reads": self.spec.controller_reads,
            "truth_interpolation": (
                "cubic Hermite state, linear derivative between the engine's steps"
            ),
            "wall_time_s": self.wall_s,
        }
        if self.filter is not None:
            res = self.filter.output(self.lever_imu)
            s["updates"] = {k: u.counts() for k, u in res.updates.items()}
            s["rate_hz"] = float(self.eskf.spec.rate_hz)  # type: ignore[union-attr]
        return s


_STATUS_TEXT = ", ".join(f"{k}: {v}" for k, v in ek.STATUS_NAMES.items())

_UNITS = {
    "f_s": "m/s^2", "omega_s": "rad/s", "t_delivered": "s", "v_s": "m/s", "beams": "m/s",
    "altitude": "m", "pressure": "Pa", "depth": "m", "heading": "rad", "fix_n": "m",
    "slant_range": "m",
}  # fmt: skip
