"""The sensors and the filter advanced block by block, as the closed loop runs (issue 19,
items 1-2 in the loop; docs/estimation.md, "In the closed loop").

A sensor's ``record`` samples a whole run at once; :class:`OnlineSensor` samples the same
instants a block at a time, drawing the same normals from the same stream in the same
order (a ``standard_normal`` draw of n rows then of m rows is the draw of n + m rows), and
carrying the IMU's bias state across blocks: the readings are those of ``record`` over the
same truth, bit for bit (tests/sensing/test_online.py). :class:`OnlineEskf` runs
:func:`~auvtrack.sensing.eskf.eskf_block` over each block of IMU steps with the aiding
readings known so far: the estimate is that of :func:`~auvtrack.sensing.eskf.run_filter`
over the whole record, bit for bit, at every instant (a reading is applied when it is
delivered, by going back to its stamp, as there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from auvtrack.dynamics.kinematics import rotation_nb
from auvtrack.errors import ConfigError
from auvtrack.sensing import compass as _compass
from auvtrack.sensing import dvl as _dvl
from auvtrack.sensing import eskf as ek
from auvtrack.sensing import gnss as _gnss
from auvtrack.sensing import imu as _imu
from auvtrack.sensing import pressure as _pressure
from auvtrack.sensing import usbl as _usbl
from auvtrack.sensing.compass import Compass, CompassRecord
from auvtrack.sensing.dvl import Dvl, DvlRecord
from auvtrack.sensing.gnss import Gnss, GnssRecord
from auvtrack.sensing.imu import Imu, ImuRecord
from auvtrack.sensing.load import AnySensor
from auvtrack.sensing.pressure import PressureRecord, PressureSensor
from auvtrack.sensing.streams import sensor_stream
from auvtrack.sensing.usbl import Usbl, UsblRecord

#: The aiding kind of the filter each sensor kind feeds (the IMU drives it).
AIDING_OF = {"dvl": "dvl", "pressure": "depth", "compass": "heading", "usbl": "usbl",
             "gnss": "gnss"}  # fmt: skip


def sensor_kind(sensor: AnySensor) -> str:
    """``imu``, ``dvl``, ``pressure``, ``compass``, ``usbl`` or ``gnss``."""
    return str(sensor.spec.kind)


def instants(sensor: AnySensor, t0: float, t_end: float) -> np.ndarray:
    """The sensor's sample instants t0 + k / rate_hz in [t0, t_end], as ``record`` stamps
    them (t0 + k dt, dt = 1 / rate_hz as packed)."""
    dt = float(sensor.params[0])
    n = math.floor((t_end - t0) / dt + 1e-9) + 1
    return t0 + np.arange(n) * dt


@dataclass
class OnlineSensor:
    """One sensor sampled block by block (module docstring).

    Parameters
    ----------
    sensor : AnySensor
    seed : int
        The run's seed; the stream is ``sensor_stream(seed, sensor.name)``.
    t0 : float
        Its first instant [s].
    seabed_depth : float
        The DVL's seabed depth [m] (NED down), flat.
    transceiver_n : (3,) float
        The USBL transceiver's NED position [m].
    """

    sensor: AnySensor
    seed: int
    t0: float
    seabed_depth: float = math.inf
    transceiver_n: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        self.kind = sensor_kind(self.sensor)
        self.rng = sensor_stream(self.seed, self.sensor.name)
        self.n = 0  # instants sampled so far
        self.dt = float(self.sensor.params[0])
        self.parts: list[dict[str, np.ndarray]] = []
        self.bias = None
        if isinstance(self.sensor, Imu):
            self.bias = self.sensor.initial_bias(self.rng)
            self.biases: list[np.ndarray] = [self.bias[None, :].copy()]

    def sample(self, truth: np.ndarray) -> dict[str, np.ndarray]:
        """The readings of the next ``len(truth)`` instants; ``truth`` (m, N_TRUTH) in the
        columns of the sensor's module (``TRUTH_NAMES``). Returns the block's fields (those
        of the sensor's record, ``t`` and ``t_delivered`` included) and keeps them."""
        s, m = self.sensor, truth.shape[0]
        t = self.t0 + (self.n + np.arange(m)) * self.dt
        out: dict[str, np.ndarray] = {"t": t}
        if isinstance(s, Imu):
            z = self.rng.standard_normal((m, _imu.N_NORMALS))
            read = np.empty((m, 6))
            bias = np.empty((m + 1, _imu.N_BIAS))
            _imu.imu_run(truth, s.params, self.bias, z, read, bias)
            self.bias = bias[m].copy()
            self.biases.append(bias[1:])
            out.update(f_s=read[:, :3], omega_s=read[:, 3:], t_delivered=t)
        elif isinstance(s, Dvl):
            z = self.rng.standard_normal((m, _dvl.N_NORMALS))
            depth = np.full(m, self.seabed_depth)
            beams, v_s = np.empty((m, _dvl.N_BEAMS)), np.empty((m, 3))
            valid, outlier = np.empty(m, dtype=np.bool_), np.empty(m, dtype=np.bool_)
            altitude = np.empty(m)
            _dvl.dvl_run(truth, depth, s.params, z, beams, v_s, valid, outlier, altitude)
            if m and altitude.min() < 0.0:
                k = int(np.argmin(altitude))
                raise ConfigError(
                    f"the seabed is above the DVL transducer at t = {t[k]:.6g} s (altitude "
                    f"{altitude[k]:.6g} m): it must be below the vehicle throughout",
                    key="sensing.seabed_depth",
                    value=self.seabed_depth,
                )
            out.update(t_delivered=t + s.spec.latency_s, v_s=v_s, beams=beams, valid=valid,
                       outlier=outlier, altitude=altitude)  # fmt: skip
        elif isinstance(s, PressureSensor):
            z = self.rng.standard_normal((m, _pressure.N_NORMALS))
            p_m, depth = np.empty(m), np.empty(m)
            _pressure.pressure_run(truth, s.params, z, p_m, depth)
            out.update(t_delivered=t + s.spec.latency_s, pressure=p_m, depth=depth)
        elif isinstance(s, Compass):
            z = self.rng.standard_normal((m, _compass.N_NORMALS))
            heading = np.empty(m)
            _compass.compass_run(truth, s.params, z, heading)
            out.update(t_delivered=t + s.spec.latency_s, heading=heading)
        elif isinstance(s, Usbl):
            z = self.rng.standard_normal((m, _usbl.N_NORMALS))
            tr = np.ascontiguousarray(np.broadcast_to(self.transceiver_n, (m, 3)))
            fix = np.empty((m, 3))
            valid, outlier = np.empty(m, dtype=np.bool_), np.empty(m, dtype=np.bool_)
            slant, delay = np.empty(m), np.empty(m)
            _usbl.usbl_run(truth, tr, s.params, z, fix, valid, outlier, slant, delay)
            out.update(t_delivered=t + delay, fix_n=fix, valid=valid, outlier=outlier,
                       slant_range=slant)  # fmt: skip
        elif isinstance(s, Gnss):
            z = self.rng.standard_normal((m, _gnss.N_NORMALS))
            fix = np.empty((m, 3))
            valid = np.empty(m, dtype=np.bool_)
            _gnss.gnss_run(truth, s.params, z, fix, valid)
            out.update(t_delivered=t + s.spec.latency_s, fix_n=fix, valid=valid)
        else:  # pragma: no cover - typed
            raise TypeError(f"not a sensor: {type(s).__name__}")
        self.n += m
        self.parts.append(out)
        return out

    def fields(self) -> dict[str, np.ndarray]:
        """Every field sampled so far, joined."""
        if not self.parts:
            return {}
        return {k: np.concatenate([p[k] for p in self.parts]) for k in self.parts[0]}

    def record(
        self,
    ) -> ImuRecord | DvlRecord | PressureRecord | CompassRecord | UsblRecord | GnssRecord:
        """The sensor's record of everything sampled so far (the type its ``record``
        returns)."""
        f = self.fields()
        if isinstance(self.sensor, Imu):
            return ImuRecord(f["t"], f["f_s"], f["omega_s"], np.concatenate(self.biases))
        if isinstance(self.sensor, Dvl):
            return DvlRecord(f["t"], f["t_delivered"], f["v_s"], f["beams"], f["valid"],
                             f["outlier"], f["altitude"])  # fmt: skip
        if isinstance(self.sensor, PressureSensor):
            return PressureRecord(f["t"], f["t_delivered"], f["pressure"], f["depth"])
        if isinstance(self.sensor, Compass):
            return CompassRecord(f["t"], f["t_delivered"], f["heading"])
        if isinstance(self.sensor, Usbl):
            return UsblRecord(f["t"], f["t_delivered"], f["fix_n"], f["valid"],
                              f["outlier"], f["slant_range"])  # fmt: skip
        return GnssRecord(f["t"], f["t_delivered"], f["fix_n"], f["valid"])


def aiding_rows(kind: str, block: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(readings (m, 3) with zeros where not valid, valid (m,)) of a sensor's block, as the
    filter takes them (the first KIND_DIM columns used)."""
    if kind == "dvl":
        z, valid = block["v_s"], block["valid"]
    elif kind == "pressure":
        z, valid = block["depth"][:, None], np.isfinite(block["depth"])
    elif kind == "compass":
        z, valid = block["heading"][:, None], np.isfinite(block["heading"])
    else:
        z, valid = block["fix_n"], block["valid"]
    rows = np.zeros((z.shape[0], 3))
    rows[:, : z.shape[1]] = np.where(np.asarray(valid)[:, None], z, 0.0)
    return rows, np.asarray(valid, dtype=bool)


@njit(cache=True)
def advance_kernel(
    params: np.ndarray, imu: np.ndarray, k0: int, k1: int, x: np.ndarray, p: np.ndarray,
    bx: np.ndarray, bp: np.ndarray, z: np.ndarray, aux: np.ndarray, kind: np.ndarray,
    order: np.ndarray, stamp: np.ndarray, deliver: np.ndarray, status: np.ndarray,
    innov: np.ndarray, nis: np.ndarray, lo: int, n: int, skip: int, out_x: np.ndarray,
    out_p: np.ndarray, o0: int,
) -> None:  # fmt: skip
    """:func:`~auvtrack.sensing.eskf.eskf_block` over the steps k0 <= k < k1 with the
    readings ``lo <= i < n`` that it may apply or re-apply (neither invalid, late nor
    outside, stamped in [k0 - history, k1)), sorted as ``run_filter`` sorts them (stamp,
    kind, order within the kind); their innovation, NIS and status written back."""
    history = bx.shape[0]
    w0 = max(0, k0 - history)
    m = 0
    sel = np.empty(n - lo, dtype=np.int64)
    for i in range(lo, n):
        st = status[i]
        if (st == 0 or st == ek.ACCEPTED or st == ek.REJECTED) and w0 <= stamp[i] < k1:
            # insertion by (stamp, kind, order)
            j = m
            while j > 0:
                q = sel[j - 1]
                if stamp[q] < stamp[i] or (
                    stamp[q] == stamp[i]
                    and (kind[q] < kind[i] or (kind[q] == kind[i] and order[q] <= order[i]))
                ):
                    break
                sel[j] = q
                j -= 1
            sel[j] = i
            m += 1
    wz = np.empty((m, 3))
    wa = np.empty((m, 3))
    wk = np.empty(m, dtype=np.int64)
    wd = np.empty(m, dtype=np.int64)
    wi = np.empty((m, 3))
    wn = np.empty(m)
    ws = np.empty(m, dtype=np.int64)
    app = np.ones(m, dtype=np.bool_)
    first = np.zeros(k1 - w0 + 1, dtype=np.int64)
    rollback = np.empty(k1 - k0, dtype=np.int64)
    for k in range(k1 - k0):
        rollback[k] = k0 + k
    c = 0
    for a in range(m):
        i = sel[a]
        for b in range(3):
            wz[a, b] = z[i, b]
            wa[a, b] = aux[i, b]
            wi[a, b] = innov[i, b]
        wk[a], wd[a], wn[a], ws[a] = kind[i], deliver[i], nis[i], status[i]
        if k0 <= deliver[i] < k1 and stamp[i] < rollback[deliver[i] - k0]:
            rollback[deliver[i] - k0] = stamp[i]
        # first[s - w0]: the first reading stamped at s or later
        while c <= stamp[i] - w0:
            first[c] = a
            c += 1
    while c <= k1 - w0:
        first[c] = m
        c += 1
    ek.eskf_block(params, imu, k0, k1, x, p, bx, bp, wz, wa, wk, wd, app, first, w0,
                  rollback, skip, out_x, out_p, o0, wi, wn, ws)  # fmt: skip
    for a in range(m):
        i = sel[a]
        for b in range(3):
            innov[i, b] = wi[a, b]
        nis[i], status[i] = wn[a], ws[a]


@njit(cache=True)
def estimate_kernel(
    x: np.ndarray, omega_s: np.ndarray, r_bs: np.ndarray, lever: np.ndarray,
    vc_n: np.ndarray, eta: np.ndarray, nu: np.ndarray,
) -> None:  # fmt: skip
    """The pose and body velocity of O from the filter's nominal state x (16,):
    phi, theta, psi of q; p_O = p - R l; omega_b = R_bs (omega_s - b_g);
    v_O = v - R (omega_b x l); nu = (R^T (v_O - V_c), omega_b)."""
    w, qx, qy, qz = x[6], x[7], x[8], x[9]
    phi = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (w * qy - qx * qz)
    theta = math.asin(min(1.0, max(-1.0, s)))
    psi = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    r = np.empty((3, 3))
    rotation_nb(phi, theta, psi, r)
    om = np.empty(3)
    for i in range(3):
        om[i] = (r_bs[i, 0] * (omega_s[0] - x[13]) + r_bs[i, 1] * (omega_s[1] - x[14])
                 + r_bs[i, 2] * (omega_s[2] - x[15]))  # fmt: skip
    cx = om[1] * lever[2] - om[2] * lever[1]
    cy = om[2] * lever[0] - om[0] * lever[2]
    cz = om[0] * lever[1] - om[1] * lever[0]
    v = np.empty(3)
    for i in range(3):
        eta[i] = x[i] - (r[i, 0] * lever[0] + r[i, 1] * lever[1] + r[i, 2] * lever[2])
        v[i] = x[3 + i] - (r[i, 0] * cx + r[i, 1] * cy + r[i, 2] * cz) - vc_n[i]
    eta[3], eta[4], eta[5] = phi, theta, psi
    for i in range(3):
        nu[i] = r[0, i] * v[0] + r[1, i] * v[1] + r[2, i] * v[2]
        nu[3 + i] = om[i]


class OnlineEskf:
    """The error-state filter advanced block by block (module docstring).

    Parameters
    ----------
    eskf : Eskf
    x0 : (16,) float
        Nominal state at ``t0`` (:func:`~auvtrack.sensing.eskf.nominal_state`).
    p0 : (15, 15) float
        Its covariance.
    t0 : float
        The first IMU instant [s].
    n_steps : int
        IMU steps in the run (a reading delivered after the last is ``outside``).
    max_block : int
        The most IMU steps one :meth:`advance` takes.
    capacity : int
        The aiding readings the run will bring (the arrays grow beyond it).
    """

    def __init__(
        self, eskf: ek.Eskf, x0: np.ndarray, p0: np.ndarray, t0: float, n_steps: int,
        max_block: int, capacity: int,
    ) -> None:  # fmt: skip
        self.eskf = eskf
        self.x = np.array(x0, dtype=np.float64)
        self.x[6:10] /= np.linalg.norm(self.x[6:10])  # as run_filter normalises it
        self.p = np.array(p0, dtype=np.float64)
        self.t0, self.n_steps = t0, n_steps
        self.dt = float(eskf.params[ek.P_DT])
        h = eskf.history
        self.bx = np.empty((h, ek.N_NOMINAL))
        self.bp = np.empty((h, ek.N_ERROR, ek.N_ERROR))
        self.imu = np.zeros((h + max_block + 1, 6))
        self.k = 0  # IMU steps taken
        # every aiding reading, in arrival order (preallocated: ``capacity`` readings)
        c = max(1, capacity)
        self.n = 0
        self.lo = 0  # readings before it are stamped before every step still replayable
        self.z = np.zeros((c, 3))
        self.aux = np.zeros((c, 3))
        self.kind = np.zeros(c, dtype=np.int64)
        self.order = np.zeros(c, dtype=np.int64)
        self.stamp = np.zeros(c, dtype=np.int64)
        self.deliver = np.zeros(c, dtype=np.int64)
        self.status = np.zeros(c, dtype=np.int64)
        self.innov = np.full((c, 3), np.nan)
        self.nis = np.full(c, np.nan)
        self.t = np.zeros(c)
        self.t_delivered = np.zeros(c)
        self.counts = dict.fromkeys(range(len(ek.KINDS)), 0)
        self.out_t: list[np.ndarray] = []
        self.out_x: list[np.ndarray] = []
        self.out_p: list[np.ndarray] = []

    def _grow(self, need: int) -> None:
        c = self.z.shape[0]
        if need <= c:
            return
        new = max(need, 2 * c)
        for name in ("z", "aux", "kind", "order", "stamp", "deliver", "status", "innov",
                     "nis", "t", "t_delivered"):  # fmt: skip
            a = getattr(self, name)
            b = np.full((new, *a.shape[1:]), np.nan if a.dtype.kind == "f" else 0, a.dtype)
            b[:c] = a
            setattr(self, name, b)

    def add(
        self, kind: str, t: np.ndarray, t_delivered: np.ndarray, rows: np.ndarray,
        valid: np.ndarray, aux: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        """Aiding readings of one kind (``KINDS``): stamped t, delivered t_delivered,
        ``rows`` (m, 3), ``valid`` (m,), the USBL transceiver's position ``aux`` (m, 3)."""
        code = ek.KINDS.index(kind)
        m = t.shape[0]
        if m == 0:
            return
        stamp = np.floor((t - self.t0) / self.dt + 1e-6).astype(np.int64)
        deliver = np.maximum(np.ceil((t_delivered - self.t0) / self.dt - 1e-6).astype(np.int64),
                             stamp)  # fmt: skip
        status = np.zeros(m, dtype=np.int64)
        status[~valid] = ek.INVALID
        status[valid & (stamp < 0)] = ek.OUTSIDE
        status[(status == 0) & (deliver - stamp >= self.eskf.history)] = ek.LATE
        a, b = self.n, self.n + m
        self._grow(b)
        n0 = self.counts[code]
        self.counts[code] = n0 + m
        self.z[a:b] = rows
        self.aux[a:b] = 0.0 if aux is None else aux
        self.kind[a:b] = code
        self.order[a:b] = n0 + np.arange(m)
        self.stamp[a:b], self.deliver[a:b], self.status[a:b] = stamp, deliver, status
        self.t[a:b], self.t_delivered[a:b] = t, t_delivered
        self.n = b

    def advance(self, imu_rows: np.ndarray) -> None:
        """The filter over the next ``len(imu_rows)`` IMU steps (readings (m, 6): f_s,
        omega_s), with every aiding reading added so far (:func:`advance_kernel`)."""
        m = imu_rows.shape[0]
        if m == 0:
            return
        k0, k1 = self.k, self.k + m
        n_ring = self.imu.shape[0]
        for i in range(m):
            self.imu[(k0 + i) % n_ring] = imu_rows[i]
        w0 = max(0, k0 - self.eskf.history)
        while self.lo < self.n and self.stamp[self.lo] < w0:
            self.lo += 1
        skip = self.eskf.skip
        o0 = -(-k0 // skip)  # first output step index in the block
        n_out = max(0, (k1 - 1) // skip - o0 + 1)
        out_x = np.empty((n_out, ek.N_NOMINAL))
        out_p = np.empty((n_out, ek.N_ERROR, ek.N_ERROR))
        advance_kernel(
            self.eskf.params, self.imu, k0, k1, self.x, self.p, self.bx, self.bp, self.z,
            self.aux, self.kind, self.order, self.stamp, self.deliver, self.status,
            self.innov, self.nis, self.lo, self.n, skip, out_x, out_p, o0,
        )  # fmt: skip
        self.k = k1
        if n_out:
            self.out_t.append(self.t0 + (o0 + np.arange(n_out)) * skip * self.dt)
            self.out_x.append(out_x)
            self.out_p.append(out_p)

    def finish(self) -> None:
        """Readings never applied by the end of the run: ``outside``."""
        st = self.status[: self.n]
        st[st == 0] = ek.OUTSIDE

    def output(self, lever_arm_imu_b: np.ndarray) -> ek.FilterOutput:
        """What :func:`~auvtrack.sensing.eskf.run_filter` returns, for the steps taken."""
        t = np.concatenate(self.out_t) if self.out_t else np.zeros(0)
        x = np.concatenate(self.out_x) if self.out_x else np.zeros((0, ek.N_NOMINAL))
        p = np.concatenate(self.out_p) if self.out_p else np.zeros((0, ek.N_ERROR, ek.N_ERROR))
        updates: dict[str, ek.UpdateRecord] = {}
        for code, kind in enumerate(ek.KINDS):
            mine = np.flatnonzero(self.kind[: self.n] == code)
            if mine.size == 0:
                continue
            mine = mine[np.argsort(self.order[mine])]
            dim = ek.KIND_DIM[code]
            updates[kind] = ek.UpdateRecord(
                self.t[mine],
                self.t_delivered[mine],
                self.innov[mine, :dim],
                self.nis[mine],
                self.status[mine],
            )
        return ek.FilterOutput(t, x, p, updates, np.asarray(lever_arm_imu_b, dtype=float))
