"""A saved run as ROS 2 messages: a rosbag2 bag or an MCAP file (issue 21, item 3;
docs/ros2.md).

The messages are those of one ROS 2 distribution, :data:`DISTRO` (Jazzy Jalisco, the LTS
release of 2024), with the definitions and RIHS01 type hashes of rosbags' typestore
``Stores.ROS2_JAZZY``; no ROS 2 client is needed to write or read them. What is written
(topics, types, the channels they come from) is the table :data:`TOPICS` and the per-
thruster table :data:`THRUSTER_TOPICS`; docs/ros2.md has both as a table.

Frames. The run is in NED (earth) and FRD (body), as Fossen writes it; ROS uses ENU and
FLU (REP 103, REP 105). The conversion is done here only, by :func:`ned_frd_to_enu_flu`
(poses) and :func:`frd_to_flu` (body vectors: velocities, wrenches):

* position ``p_ENU = (y, x, -z)`` of ``p_NED = (x, y, z)``;
* a body vector ``v_FLU = (x, -y, -z)`` of ``v_FRD = (x, y, z)``;
* attitude ``q_ENU_FLU = q(ENU<-NED) * q_NED_FRD * q(FRD<-FLU)`` (Hamilton products), with
  ``q_NED_FRD`` of the zyx Euler angles ``(phi, theta, psi)`` of ``eta_n`` (Fossen 2021,
  eq. 2.18 for the rotation), ``q(ENU<-NED)`` the half turn about ``(1, 1, 0)/sqrt 2``
  and ``q(FRD<-FLU)`` the half turn about x.

The map frame ``map`` is ENU with its origin at the run's NED origin; ``base_link`` is the
vehicle's FLU body frame at the body origin of the model (its CO), and ``reference`` the
FLU frame of the reference pose. Odometry twists are in the child frame (FLU) and are the
velocity relative to the earth (``nu_b`` is relative to the water: the current ``vc_n`` is
added back, REP 105's odometry is earth-relative).

Time. ROS time counts nanoseconds from the Unix epoch (1970-01-01T00:00:00Z). A run whose
mission has a ``start_time`` (UTC; the instant of the mission clock's t = 0) is stamped from
it: a message at the run's ``t`` [s] carries ``start_ns + round(t * 1e9)`` ns, with
``start_ns`` the start time in ns since the epoch (exact: it has microseconds), in its
header and as the record's log time. A run without a start time is stamped from the epoch
itself (``start_ns = 0``).

Geodetic position. A run of a geodetic mission (an ``origin``: docs/missions.md) has the
channels ``latitude``, ``longitude`` and ``height`` (WGS84); they are written as
``sensor_msgs/msg/NavSatFix`` on ``/auvtrack/fix`` (frame ``base_link``), one a log point:
the vehicle's true position, so ``status.status = STATUS_FIX`` and ``status.service = 0``
(no satellite system: no receiver made it) and the covariance is known and zero
(``COVARIANCE_TYPE_KNOWN``); ``altitude`` is the height above the WGS84 ellipsoid
(NavSatFix's definition), minus the depth. A receiver would have no fix under water; the
GNSS sensor model (docs/sensors.md) is what gives fixes at the surface.

A failed or diverged run is exported with its status and message in the metadata
(:func:`metadata`), on the latched ``/auvtrack/metadata`` topic and as the last message
on ``/auvtrack/status``; it never looks complete. Output is written under a temporary
name and renamed when whole (:func:`export_run`).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from auvtrack.errors import ConfigError

if TYPE_CHECKING:
    from auvtrack.sim.result import SimulationResult

__all__ = [
    "DISTRO",
    "FORMATS",
    "THRUSTER_TOPICS",
    "TOPICS",
    "Export",
    "check_format",
    "default_output",
    "export_run",
    "frd_to_flu",
    "metadata",
    "ned_frd_to_enu_flu",
    "start_ns",
    "typestore",
]

#: The ROS 2 distribution whose message definitions are written.
DISTRO = "jazzy"
#: The output formats of :func:`export_run`: a rosbag2 bag (a directory with
#: ``metadata.yaml`` and one SQLite3 file, rosbag2 format version :data:`BAG_VERSION`) or
#: one MCAP file (ROS 2 profile, ``ros2msg`` schemas, CDR messages, zstd chunks).
FORMATS = ("rosbag2", "mcap")
#: The rosbag2 metadata version written (the latest rosbags writes, that of Jazzy).
BAG_VERSION: Literal[9] = 9
#: Frame ids: the earth-fixed ENU frame, the vehicle's FLU body frame, the reference's.
MAP, BASE_LINK, REFERENCE = "map", "base_link", "reference"
#: The version of this layout, in the metadata (a reader can tell what it reads).
LAYOUT = "auvtrack-ros2-export/1"

#: The time-series topics: (topic, message type, channels it is made of, what it is).
TOPICS: tuple[tuple[str, str, str, str], ...] = (
    (
        "/auvtrack/odometry",
        "nav_msgs/msg/Odometry",
        "eta_n, nu_b, vc_n",
        "the vehicle: pose of base_link in map, earth-relative twist in base_link",
    ),
    (
        "/auvtrack/reference/odometry",
        "nav_msgs/msg/Odometry",
        "eta_r_n",
        "the reference pose (frame reference); its twist is not in result.nc: zero, with "
        "covariance[0] = -1 (not provided)",
    ),
    ("/tf", "tf2_msgs/msg/TFMessage", "eta_n, eta_r_n", "map -> base_link and map -> reference"),
    (
        "/auvtrack/fix",
        "sensor_msgs/msg/NavSatFix",
        "latitude, longitude, height",
        "a geodetic mission's run only: the vehicle's true WGS84 position (status FIX, "
        "service 0, covariance known and zero; altitude = height above the ellipsoid)",
    ),
    (
        "/auvtrack/wrench/commanded",
        "geometry_msgs/msg/WrenchStamped",
        "tau_cmd_b",
        "wrench the controller commanded, in base_link",
    ),
    (
        "/auvtrack/wrench/applied",
        "geometry_msgs/msg/WrenchStamped",
        "tau_t_b",
        "wrench the thrusters applied, in base_link",
    ),
    (
        "/auvtrack/events",
        "std_msgs/msg/String",
        "the scenario's events, fault_gain",
        "one JSON object per event (time, kind, label) at its instant",
    ),
    (
        "/auvtrack/status",
        "std_msgs/msg/String",
        "status, message",
        "one JSON object (status, message) at the last logged instant",
    ),
    (
        "/auvtrack/metadata",
        "std_msgs/msg/String",
        "",
        "the metadata (metadata()) as JSON, once at the first instant; latched",
    ),
)
#: Per-thruster channels written as ``std_msgs/msg/Float64MultiArray`` when the result has
#: them: channel -> (topic, what). The layout has one dimension, labelled with a JSON object
#: ``{"name": "thruster", "labels": [...], "unit": ...}``; ``data[i]`` is thruster ``i``
#: (the column of the vehicle's B).
THRUSTER_TOPICS: dict[str, tuple[str, str]] = {
    "f_thr": ("/auvtrack/thrusters/thrust", "thrust delivered (after a fault's gain)"),
    "f_ideal": ("/auvtrack/thrusters/thrust_setpoint", "ideal thrust of the allocation"),
    "n_r": ("/auvtrack/thrusters/shaft_rate_setpoint", "shaft-rate set-point of the motor loop"),
    "n_thr": ("/auvtrack/thrusters/shaft_rate", "true shaft rate"),
}

_H = math.sqrt(0.5)
#: q(ENU<-NED), (w, x, y, z): the half turn about (1, 1, 0)/sqrt 2 (x <-> y, z -> -z).
Q_ENU_NED = np.array([0.0, _H, _H, 0.0])
#: q(FRD<-FLU), (w, x, y, z): the half turn about x (y -> -y, z -> -z).
Q_FRD_FLU = np.array([0.0, 1.0, 0.0, 0.0])
#: Signs taking a body vector of FRD to FLU (and back: the map is its own inverse).
_FLU = np.array([1.0, -1.0, -1.0])


# ----------------------------------------------------------------------------------------
# the frame conversion (module docstring, "Frames")
# ----------------------------------------------------------------------------------------


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (..., 4) as (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def ned_frd_to_enu_flu(eta_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses of NED/FRD as ROS poses of ENU/FLU (REP 103).

    Parameters
    ----------
    eta_n : (n, 6) float
        Position in NED [m] and zyx Euler angles (phi, theta, psi) of the body (FRD) in
        NED [rad].

    Returns
    -------
    p_enu : (n, 3) float
        Position in ENU [m]: ``(y, x, -z)``.
    q_enu_flu : (n, 4) float
        Unit quaternions of the FLU body frame in ENU, in ROS's order ``(x, y, z, w)``:
        ``q(ENU<-NED) * q_NED_FRD * q(FRD<-FLU)``, with ``q_NED_FRD = q_z(psi) q_y(theta)
        q_x(phi)`` (the rotation R_nb = Rz Ry Rx of Fossen 2021, eq. 2.18).
    """
    eta = np.asarray(eta_n, dtype=float).reshape(-1, 6)
    p_enu = eta[:, [1, 0, 2]] * np.array([1.0, 1.0, -1.0])
    half = 0.5 * eta[:, 3:6]
    c, s = np.cos(half), np.sin(half)
    zero = np.zeros(eta.shape[0])
    q_x = np.stack([c[:, 0], s[:, 0], zero, zero], axis=-1)
    q_y = np.stack([c[:, 1], zero, s[:, 1], zero], axis=-1)
    q_z = np.stack([c[:, 2], zero, zero, s[:, 2]], axis=-1)
    q_nb = _qmul(_qmul(q_z, q_y), q_x)
    q = _qmul(_qmul(np.broadcast_to(Q_ENU_NED, q_nb.shape), q_nb), Q_FRD_FLU)
    return p_enu, q[:, [1, 2, 3, 0]]


def frd_to_flu(v_frd: np.ndarray) -> np.ndarray:
    """Body vectors of FRD in FLU: ``(x, -y, -z)`` of each 3-vector.

    Parameters
    ----------
    v_frd : (..., 3k) float
        Consecutive 3-vectors in the FRD body frame (a twist ``(u, v, w, p, q, r)``, a
        wrench ``(X, Y, Z, K, M, N)``).

    Returns
    -------
    (..., 3k) float
        The same vectors in FLU.
    """
    v = np.asarray(v_frd, dtype=float)
    return (v.reshape(*v.shape[:-1], -1, 3) * _FLU).reshape(v.shape)


def _earth_relative_twist(
    eta_n: np.ndarray, nu_b: np.ndarray, vc_n: np.ndarray | None
) -> np.ndarray:
    """(n, 6) body twist relative to the earth, FRD: ``nu_b`` (relative to the water) with
    the current ``vc_n`` [m/s, NED] rotated into the body, ``R_nb^T vc_n`` (Fossen 2021,
    eq. 8.5: nu = nu_r + nu_c); an irrotational current leaves the angular rates."""
    nu = np.array(nu_b, dtype=float).reshape(-1, 6)
    if vc_n is None:
        return nu
    phi, theta, psi = np.asarray(eta_n, dtype=float).reshape(-1, 6)[:, 3:6].T
    cf, sf, ct, st, cp, sp = (
        np.cos(phi),
        np.sin(phi),
        np.cos(theta),
        np.sin(theta),
        np.cos(psi),
        np.sin(psi),
    )
    r_nb = np.empty((nu.shape[0], 3, 3))
    r_nb[:, 0] = np.stack([cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st], axis=-1)
    r_nb[:, 1] = np.stack([sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf], axis=-1)
    r_nb[:, 2] = np.stack([-st, ct * sf, ct * cf], axis=-1)
    nu[:, :3] += np.einsum("nji,nj->ni", r_nb, np.asarray(vc_n, dtype=float).reshape(-1, 3))
    return nu


# ----------------------------------------------------------------------------------------
# messages
# ----------------------------------------------------------------------------------------


def typestore() -> Any:
    """The rosbags typestore of :data:`DISTRO` (``Stores.ROS2_JAZZY``).

    Raises
    ------
    ConfigError
        When rosbags is not installed: the ``ros`` extra is needed.
    """
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ConfigError(
            "the ROS 2 export needs rosbags, mcap and mcap-ros2-support: "
            "pip install 'auvtrack[ros]'"
        ) from None
    return get_typestore(Stores.ROS2_JAZZY)


def start_ns(result: SimulationResult) -> int:
    """ROS time [ns since the Unix epoch] of the run's t = 0: its mission's ``start_time``
    (the scenario's ``geodetic`` entry), else 0 (module docstring, "Time")."""
    from auvtrack.guidance.geodetic import parse_start_time, unix_ns
    from auvtrack.sim.cf import start_time_of

    text = start_time_of(result.scenario)
    return 0 if text is None else unix_ns(parse_start_time(text))


def _stamps_ns(t: np.ndarray, start: int = 0) -> np.ndarray:
    """ROS time [ns] of the run's instants ``t`` [s]: ``start`` [ns since the epoch] plus
    ``round(t * 1e9)`` (module docstring)."""
    ns = np.rint(np.asarray(t, dtype=float) * 1e9)
    lo, hi = -start, 2**31 * 10**9 - start  # builtin_interfaces/Time: sec in [0, 2^31)
    if ns.size and (not np.all(np.isfinite(ns)) or ns.min() < lo or ns.max() >= hi):
        raise ConfigError(
            f"the run's instants (from its start {start * 1e-9:.9g} s after the epoch) are not "
            "finite times in [0, 2^31) s from the epoch: no ROS time stamps them",
            key="time",
        )
    return ns.astype(np.int64) + np.int64(start)


class _Messages:
    """Builders of the messages of :data:`DISTRO` from the typestore ``ts``."""

    def __init__(self, ts: Any) -> None:
        self.ts = ts
        self.T = ts.types

    def header(self, ns: int, frame: str) -> Any:
        time = self.T["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        return self.T["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def vector3(self, v: np.ndarray) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quaternion(self, q: np.ndarray) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
        )

    def odometry(
        self, ns: int, child: str, p: np.ndarray, q: np.ndarray, twist: np.ndarray | None
    ) -> Any:
        T = self.T
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=self.quaternion(q),
        )
        tw_cov = np.zeros(36)
        if twist is None:  # not provided (the convention of sensor_msgs: covariance[0] = -1)
            twist, tw_cov[0] = np.zeros(6), -1.0
        tw = T["geometry_msgs/msg/Twist"](
            linear=self.vector3(twist[:3]), angular=self.vector3(twist[3:])
        )
        return T["nav_msgs/msg/Odometry"](
            header=self.header(ns, MAP),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=tw_cov),
        )

    def transform(self, ns: int, child: str, p: np.ndarray, q: np.ndarray) -> Any:
        T = self.T
        return T["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, MAP),
            child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=self.vector3(p), rotation=self.quaternion(q)
            ),
        )

    def tf(self, transforms: list[Any]) -> Any:
        return self.T["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def wrench(self, ns: int, w: np.ndarray) -> Any:
        T = self.T
        return T["geometry_msgs/msg/WrenchStamped"](
            header=self.header(ns, BASE_LINK),
            wrench=T["geometry_msgs/msg/Wrench"](
                force=self.vector3(w[:3]), torque=self.vector3(w[3:])
            ),
        )

    def array(self, label: str, row: np.ndarray) -> Any:
        T = self.T
        n = int(row.shape[0])
        dim = T["std_msgs/msg/MultiArrayDimension"](label=label, size=n, stride=n)
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
        return T["std_msgs/msg/Float64MultiArray"](
            layout=layout, data=np.ascontiguousarray(row, dtype=np.float64)
        )

    def string(self, text: str) -> Any:
        return self.T["std_msgs/msg/String"](data=text)

    def fix(self, ns: int, lat: float, lon: float, h: float) -> Any:
        """The vehicle's true position as a NavSatFix (module docstring)."""
        T = self.T
        status_t = T["sensor_msgs/msg/NavSatStatus"]
        fix_t = T["sensor_msgs/msg/NavSatFix"]
        return fix_t(
            header=self.header(ns, BASE_LINK),
            status=status_t(status=status_t.STATUS_FIX, service=0),
            latitude=float(lat),
            longitude=float(lon),
            altitude=float(h),
            position_covariance=np.zeros(9),
            position_covariance_type=fix_t.COVARIANCE_TYPE_KNOWN,
        )


@dataclass(frozen=True)
class _Topic:
    """One topic: its name, type, whether it is latched, and its (ns, message) pairs."""

    name: str
    msgtype: str
    latched: bool
    records: Callable[[], Iterator[tuple[int, Any]]]
    count: int


def _events(result: SimulationResult, manifest: dict[str, Any]) -> list[dict[str, Any]]:
    """The run's events within its logged span, in time order, as JSON objects.

    Sample pickups, sloshing and parameter jumps as the reports read them from the
    scenario (:func:`auvtrack.experiments.runs.run_events`); thruster faults from the
    ``fault_gain`` channel: each logged instant at which a thruster's gain differs from
    the instant before (the fault's own instant lies in between: at most one log interval
    earlier), with the gain before and after. Events after the last logged instant (a
    shorter run than its mission, a run that stopped) did not happen and are left out."""
    from auvtrack.experiments.runs import run_events

    t = result.time
    if t.size == 0:
        return []
    t0, t1 = float(t[0]), float(t[-1])
    out: list[dict[str, Any]] = []
    scenario_only = {"scenario": result.scenario or manifest.get("scenario", {})}
    for ev in run_events(None, scenario_only):
        if t0 <= ev.time <= t1:
            out.append({"time": ev.time, "kind": ev.kind, "label": ev.label})
    if "fault_gain" in result.channels:
        k = np.asarray(result["fault_gain"], dtype=float)
        labels = result.coords.get("thruster", [str(i) for i in range(k.shape[1])])
        for row, col in zip(*np.nonzero(np.diff(k, axis=0) != 0.0), strict=True):
            before, after = float(k[row, col]), float(k[row + 1, col])
            out.append(
                {
                    "time": float(t[row + 1]),
                    "kind": "thruster_fault",
                    "label": f"thruster {labels[col]} gain {before:g} -> {after:g} "
                    f"(logged at {float(t[row + 1]):g} s)",
                    "thruster": int(col),
                    "gain_before": before,
                    "gain_after": after,
                }
            )
    return sorted(out, key=lambda e: e["time"])


def metadata(
    result: SimulationResult,
    source: Path,
    manifest: dict[str, Any],
    topics: list[tuple[str, str, int]],
) -> dict[str, Any]:
    """What an export states about itself: layout, distribution, frames, time, status,
    provenance and topics (the ``/auvtrack/metadata`` message, the MCAP metadata record
    ``auvtrack`` and the bag's ``custom_data``).

    Parameters
    ----------
    result : SimulationResult
        The run.
    source : Path
        The result file it was read from.
    manifest : dict
        The run's manifest (empty when the directory has none).
    topics : list of (str, str, int)
        The topics written: name, message type, message count.
    """
    from auvtrack import __version__
    from auvtrack.sim.cf import start_time_of

    said = {name: (chans, what) for name, _, chans, what in TOPICS}
    said.update({name: (chan, what) for chan, (name, what) in THRUSTER_TOPICS.items()})
    listed: dict[str, Any] = {}
    for name, typ, count in topics:
        chans, what = said[name]
        listed[name] = {"type": typ, "from": chans, "what": what, "messages": count}
        if name in (v[0] for v in THRUSTER_TOPICS.values()):
            listed[name]["unit"] = result.channels[chans].units
    return {
        "layout": LAYOUT,
        "ros_distro": DISTRO,
        "typestore": "rosbags Stores.ROS2_JAZZY",
        "status": result.status,
        "message": result.message,
        "complete": result.ok,
        "frames": {
            MAP: "ENU (x east, y north, z up), origin at the run's NED origin (REP 103, 105)",
            BASE_LINK: "the vehicle's body frame, FLU (x forward, y left, z up)",
            REFERENCE: "the reference pose's frame, FLU",
            "conversion": "p_ENU = (y, x, -z) of p_NED = (x, y, z); v_FLU = (x, -y, -z) of "
            "v_FRD; q_ENU_FLU = q(ENU<-NED) * q_NED_FRD * q(FRD<-FLU), q_NED_FRD of the zyx "
            "Euler angles of eta_n",
            "twist": "in the child frame (FLU), relative to the earth: nu_b + R_nb^T vc_n",
        },
        "time": {
            "epoch": "1970-01-01T00:00:00Z",
            "start_time": start_time_of(result.scenario),
            "stamp": (
                "ROS time = the run's t [s] from the epoch, round(t * 1e9) ns; the run has no "
                "absolute start time"
                if start_time_of(result.scenario) is None
                else "ROS time = start_time + the run's t [s]: start_time's ns since the "
                "epoch + round(t * 1e9) ns"
            ),
            "log_points": int(result.time.shape[0]),
            "t_start_s": float(result.time[0]) if result.time.size else None,
            "t_end_s": float(result.time[-1]) if result.time.size else None,
        },
        "thrusters": result.coords.get("thruster", []),
        "source": str(source),
        "scenario": (result.scenario or {}).get("name", manifest.get("command", "")),
        "seed": int(result.seed),
        "run_created": manifest.get("created", ""),
        "auvtrack_version": __version__,
        "topics": listed,
    }


def _string_map(meta: dict[str, Any]) -> dict[str, str]:
    """The metadata as a map of strings (MCAP metadata, rosbag2 custom_data): strings as
    they are, everything else as JSON."""
    return {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True) for k, v in meta.items()}


def _topics(result: SimulationResult, events: list[dict[str, Any]], ts: Any) -> list[_Topic]:
    """The topics of the export but ``/auvtrack/metadata``, with their records (built as
    they are written, in time order)."""
    m = _Messages(ts)
    t = result.time
    start = start_ns(result)
    ns = _stamps_ns(t, start)
    n = int(t.shape[0])
    ch = result.channels
    eta = np.asarray(result["eta_n"], dtype=float)
    p, q = ned_frd_to_enu_flu(eta)
    vc = np.asarray(result["vc_n"], dtype=float) if "vc_n" in ch else None
    twist = frd_to_flu(_earth_relative_twist(eta, result["nu_b"], vc))
    ref = None
    if "eta_r_n" in ch:
        ref = ned_frd_to_enu_flu(np.asarray(result["eta_r_n"], dtype=float))

    def odom() -> Iterator[tuple[int, Any]]:
        for i in range(n):
            yield int(ns[i]), m.odometry(int(ns[i]), BASE_LINK, p[i], q[i], twist[i])

    def ref_odom() -> Iterator[tuple[int, Any]]:
        assert ref is not None
        for i in range(n):
            yield int(ns[i]), m.odometry(int(ns[i]), REFERENCE, ref[0][i], ref[1][i], None)

    def tf() -> Iterator[tuple[int, Any]]:
        for i in range(n):
            frames = [m.transform(int(ns[i]), BASE_LINK, p[i], q[i])]
            if ref is not None:
                frames.append(m.transform(int(ns[i]), REFERENCE, ref[0][i], ref[1][i]))
            yield int(ns[i]), m.tf(frames)

    def wrench(name: str) -> Callable[[], Iterator[tuple[int, Any]]]:
        w = frd_to_flu(np.asarray(result[name], dtype=float))

        def records() -> Iterator[tuple[int, Any]]:
            for i in range(n):
                yield int(ns[i]), m.wrench(int(ns[i]), w[i])

        return records

    def array(name: str) -> Callable[[], Iterator[tuple[int, Any]]]:
        data = np.asarray(result[name], dtype=float)
        labels = result.coords.get("thruster", [str(i) for i in range(data.shape[1])])
        label = json.dumps({"name": "thruster", "labels": list(labels), "unit": ch[name].units})

        def records() -> Iterator[tuple[int, Any]]:
            for i in range(n):
                yield int(ns[i]), m.array(label, data[i])

        return records

    ev_ns = _stamps_ns(np.array([e["time"] for e in events]), start)

    geo = all(name in ch for name in ("latitude", "longitude", "height"))

    def fixes() -> Iterator[tuple[int, Any]]:
        lat, lon, h = (
            np.asarray(result[k], dtype=float) for k in ("latitude", "longitude", "height")
        )
        for i in range(n):
            yield int(ns[i]), m.fix(int(ns[i]), lat[i], lon[i], h[i])

    def event_records() -> Iterator[tuple[int, Any]]:
        for e, stamp in zip(events, ev_ns, strict=True):
            yield int(stamp), m.string(json.dumps(e, sort_keys=True))

    def status() -> Iterator[tuple[int, Any]]:
        text = json.dumps(
            {"status": result.status, "message": result.message, "complete": result.ok}
        )
        yield (int(ns[-1]) if n else 0), m.string(text)

    topics = [_Topic("/auvtrack/odometry", "nav_msgs/msg/Odometry", False, odom, n)]
    if ref is not None:
        topics.append(
            _Topic("/auvtrack/reference/odometry", "nav_msgs/msg/Odometry", False, ref_odom, n)
        )
    topics.append(_Topic("/tf", "tf2_msgs/msg/TFMessage", False, tf, n))
    if geo:
        topics.append(_Topic("/auvtrack/fix", "sensor_msgs/msg/NavSatFix", False, fixes, n))
    for name, topic in (
        ("tau_cmd_b", "/auvtrack/wrench/commanded"),
        ("tau_t_b", "/auvtrack/wrench/applied"),
    ):
        if name in ch:
            topics.append(_Topic(topic, "geometry_msgs/msg/WrenchStamped", False, wrench(name), n))
    for name, (topic, _) in THRUSTER_TOPICS.items():
        if name in ch:
            topics.append(_Topic(topic, "std_msgs/msg/Float64MultiArray", False, array(name), n))
    topics.append(
        _Topic("/auvtrack/events", "std_msgs/msg/String", False, event_records, len(events))
    )
    topics.append(_Topic("/auvtrack/status", "std_msgs/msg/String", True, status, 1))
    return topics


# ----------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Export:
    """What :func:`export_run` wrote.

    Attributes
    ----------
    path : Path
        The bag directory or the MCAP file.
    fmt : str
        One of :data:`FORMATS`.
    status, message : str
        The run's status (``completed``, ``diverged``, ``failed``) and why it did not
        complete.
    messages : dict of str to int
        Messages written per topic.
    """

    path: Path
    fmt: str
    status: str
    message: str
    messages: dict[str, int]

    @property
    def ok(self) -> bool:
        """The run completed."""
        return self.status == "completed"


def _merged(topics: list[_Topic]) -> Iterator[tuple[int, int, Any]]:
    """(ns, topic index, message) of every topic, in time order (ties in topic order)."""
    import heapq

    def tagged(k: int, tp: _Topic) -> Iterator[tuple[int, int, Any]]:
        for ns, msg in tp.records():
            yield ns, k, msg

    streams = [tagged(k, tp) for k, tp in enumerate(topics)]
    yield from heapq.merge(*streams, key=lambda r: (r[0], r[1]))


def _latched_qos() -> Any:
    """QoS of a latched topic (transient local, the last message kept) as rosbag2 records
    it; durations of 0 are the QoS defaults ("unspecified")."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        zero,
        zero,
        QosLiveliness.AUTOMATIC,
        zero,
        False,
    )


def _write_bag(path: Path, topics: list[_Topic], meta: dict[str, str], ts: Any) -> None:
    """A rosbag2 bag (SQLite3 storage, metadata version :data:`BAG_VERSION`) at ``path``,
    which must not exist; ``meta`` goes into the bag's ``custom_data``."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    try:
        conns = [
            writer.add_connection(
                tp.name,
                tp.msgtype,
                typestore=ts,
                offered_qos_profiles=[_latched_qos()] if tp.latched else [],
            )
            for tp in topics
        ]
        for key, value in meta.items():
            writer.set_custom_data(f"auvtrack.{key}", value)
        for ns, k, msg in _merged(topics):
            writer.write(conns[k], ns, ts.serialize_cdr(msg, topics[k].msgtype))
    except BaseException:
        writer.abort()
        raise
    writer.close()


def _write_mcap(path: Path, topics: list[_Topic], meta: dict[str, str], ts: Any) -> None:
    """One MCAP file (ROS 2 profile: ``ros2msg`` schemas named ``pkg/msg/Type``, CDR
    messages, zstd chunks) with ``meta`` as the metadata record ``auvtrack``."""
    from mcap.writer import Writer

    from auvtrack import __version__

    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2", library=f"auvtrack {__version__}")
        schemas: dict[str, int] = {}
        channels = []
        for tp in topics:
            if tp.msgtype not in schemas:
                msgdef, _ = ts.generate_msgdef(tp.msgtype, ros_version=2)
                schemas[tp.msgtype] = writer.register_schema(
                    name=tp.msgtype, encoding="ros2msg", data=msgdef.encode()
                )
            channels.append(
                writer.register_channel(
                    topic=tp.name, message_encoding="cdr", schema_id=schemas[tp.msgtype]
                )
            )
        writer.add_metadata("auvtrack", meta)
        sequence = [0] * len(topics)
        for ns, k, msg in _merged(topics):
            writer.add_message(
                channels[k],
                log_time=ns,
                data=bytes(ts.serialize_cdr(msg, topics[k].msgtype)),
                publish_time=ns,
                sequence=sequence[k],
            )
            sequence[k] += 1
        writer.finish()


def _load(run_dir: Path) -> tuple[SimulationResult, Path, dict[str, Any]]:
    """The result of a run directory (``result.nc``, else ``result-<status>.nc``), the
    file it came from and the manifest.

    Raises
    ------
    ConfigError
        At the directory: not found, or holding no result file.
    """
    from auvtrack.experiments.runs import load_run
    from auvtrack.sim.result import from_xarray

    if not run_dir.is_dir():
        raise ConfigError("run directory not found", file=str(run_dir))
    run = load_run(run_dir)
    if run.dataset is None or run.result_file is None:
        raise ConfigError(
            "holds no result file (result.nc or result-<status>.nc): nothing to export; give "
            "the directory of a run (auvtrack run -o DIR)",
            file=str(run_dir),
        )
    try:
        result = from_xarray(run.dataset)  # what load_result makes of the file
    except (KeyError, ValueError) as exc:
        raise ConfigError(
            f"not a result file of auvtrack ({exc})", file=str(run.result_file)
        ) from None
    missing = [name for name in ("eta_n", "nu_b") if name not in result.channels]
    if missing:
        raise ConfigError(
            f"has no channel {', '.join(missing)} (the vehicle's pose and velocity): not the "
            "result of a run that auvtrack can export",
            file=str(run.result_file),
        )
    return result, run.result_file, run.manifest


def default_output(run_dir: Path, fmt: str, status: str) -> Path:
    """Where :func:`export_run` writes without ``out``: ``DIR/rosbag2`` or ``DIR/run.mcap``;
    a run that did not complete has its status in the name (``DIR/rosbag2-diverged``,
    ``DIR/run-diverged.mcap``), as its result file has."""
    stem = "rosbag2" if fmt == "rosbag2" else "run"
    if status != "completed":
        stem += f"-{status}"
    return run_dir / (stem + (".mcap" if fmt == "mcap" else ""))


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`.

    Raises
    ------
    ConfigError
        At ``--format``, naming the formats.
    """
    if fmt not in FORMATS:
        raise ConfigError(
            f"unknown export format; one of {', '.join(FORMATS)}", key="--format", value=fmt
        )
    return fmt


def _check_target(out: Path, fmt: str, overwrite: bool) -> None:
    """Refuse an output that exists (without ``overwrite``) or is of the wrong kind."""
    if not (out.exists() or out.is_symlink()):
        if not out.parent.is_dir():
            raise ConfigError(
                "its folder does not exist: make it or give another -o", file=str(out)
            )
        return
    want_dir = fmt == "rosbag2"
    if out.is_dir() != want_dir:
        kind = "a directory" if out.is_dir() else "a file"
        need = "a bag directory" if want_dir else "an MCAP file"
        raise ConfigError(f"is {kind}, where {need} is written: give another -o", file=str(out))
    if not overwrite:
        raise ConfigError(
            "exists; pass --overwrite to replace it, or another output with -o", file=str(out)
        )
    if want_dir and not (out / "metadata.yaml").is_file():
        raise ConfigError(
            "is a directory but not a rosbag2 bag (no metadata.yaml): not replaced; give "
            "another -o",
            file=str(out),
        )


def export_run(
    run_dir: str | Path,
    out: str | Path | None = None,
    fmt: str = "mcap",
    *,
    overwrite: bool = False,
) -> Export:
    """Write a saved run as ROS 2 messages of :data:`DISTRO` (module docstring).

    The output is written under a temporary name beside it (``.NAME.partial``) and takes
    its name when whole: a failure leaves no file that looks finished, and an output being
    replaced stays as it was until then.

    Parameters
    ----------
    run_dir : str or Path
        A run directory (``auvtrack run -o DIR``): ``result.nc`` or ``result-<status>.nc``
        and ``manifest.json``.
    out : str or Path, optional
        The bag directory (``rosbag2``) or MCAP file (``mcap``); default
        :func:`default_output`.
    fmt : {"rosbag2", "mcap"}
    overwrite : bool
        Replace an existing output (a bag directory only if it holds ``metadata.yaml``).

    Returns
    -------
    Export

    Raises
    ------
    ConfigError
        An unknown format; a directory that is not a run directory or holds no result; an
        output that exists without ``overwrite``, is of the other kind, or whose folder
        does not exist; the ``ros`` extra not installed.
    """
    check_format(fmt)
    directory = Path(run_dir)
    ts = typestore()
    result, source, manifest = _load(directory)
    target = Path(out) if out is not None else default_output(directory, fmt, result.status)
    own = {source.resolve(), (directory / "manifest.json").resolve()}
    if target.resolve() in own:
        raise ConfigError("is a file of the run being exported: give another -o", file=str(target))
    _check_target(target, fmt, overwrite)
    events = _events(result, manifest)
    topics = _topics(result, events, ts)
    listed = [("/auvtrack/metadata", "std_msgs/msg/String", 1)]
    listed += [(tp.name, tp.msgtype, tp.count) for tp in topics]
    meta = metadata(result, source, manifest, listed)
    text = json.dumps(meta, sort_keys=True)
    start = start_ns(result)
    stamp = int(_stamps_ns(result.time[:1], start)[0]) if result.time.size else start

    def meta_records() -> Iterator[tuple[int, Any]]:
        yield stamp, _Messages(ts).string(text)

    topics.insert(0, _Topic("/auvtrack/metadata", "std_msgs/msg/String", True, meta_records, 1))
    tmp = target.with_name(f".{target.name}.partial")
    _remove(tmp)  # the leftover of an export that was killed
    try:
        if fmt == "rosbag2":
            tmp.mkdir()
            _write_bag(tmp / target.name, topics, _string_map(meta), ts)
            _replace_dir(tmp / target.name, target)
        else:
            _write_mcap(tmp, topics, _string_map(meta), ts)
            os.replace(tmp, target)
    finally:
        _remove(tmp)
    return Export(
        path=target,
        fmt=fmt,
        status=result.status,
        message=result.message,
        messages={tp.name: tp.count for tp in topics},
    )


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def _replace_dir(new: Path, target: Path) -> None:
    """Give the bag directory ``new`` the name ``target``; an earlier bag there goes only
    once ``new`` has its name (it is moved aside first: a directory cannot be renamed over
    one that is not empty)."""
    aside = target.with_name(f".{target.name}.replaced")
    _remove(aside)
    if target.exists():
        os.replace(target, aside)
    try:
        os.replace(new, target)
    except OSError:
        if aside.exists():
            os.replace(aside, target)
        raise
    _remove(aside)
