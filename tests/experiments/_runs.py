"""A small synthetic saved run built from closed forms (no simulation), shared by the
tests of auvtrack.experiments and auvtrack.plots.

Time 0..20 s every 0.1 s; one sample pickup at 10 s (optionally sloshing 14-16 s).
Tracking errors (so every metric has a closed form on this grid):
    x~ = A sin(pi t / 2),   z~ = B for t >= 10 (0 before),   theta~ = C sin(pi t / 2),
    y~ = phi~ = psi~ = 0.
Thrust error delta_f[:, k] = DF_SCALE[k] * D sin(pi t / 2) [N], f_max = F_MAX: the peak is
on thruster 2, D / F_MAX * 100 %. Shaft rates: G3 n_ideal = 100 sin(pi t / 2 + k pi / 2),
n = G3 n_ideal + E[k] cos(pi t / 2).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from auvtrack.experiments.claims import PAPER_GAINS

A, B, C = 0.02, 0.01, 0.01  # m, m, rad
T_EVENT = 10.0
F_MAX = 100.0  # N
DF_SCALE = (0.1, 0.2, 1.0, 0.5)
E = (1.0, 2.0, 0.5, 4.0)  # rad/s
#: Thrust axes: thruster 0 vertical, 1 and 2 horizontal, 3 mixed.
DIRECTIONS = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.6, 0.8))
POSE = ["x", "y", "z", "phi", "theta", "psi"]
TWIST = ["u", "v", "w", "p", "q", "r"]


def times() -> np.ndarray:
    return np.round(np.linspace(0.0, 20.0, 201), 12)


def scenario(*, sloshing: bool = False, gains: dict[str, Any] | None = None) -> dict[str, Any]:
    variations: list[dict[str, Any]] = [
        {"kind": "sample_pickup", "time": T_EVENT, "mass": 5.0, "position": [0.5, 0.0, 0.2]}
    ]
    if sloshing:
        variations.append(
            {
                "kind": "sloshing",
                "start": 14.0,
                "stop": 16.0,
                "mass": 2.0,
                "position": [0.0, 0.0, 0.0],
                "direction": [1.0, 0.0, 0.0],
                "amplitude": 0.05,
                "frequency_hz": 0.5,
            }
        )
    return {
        "vehicle": "synthetic-test-vehicle",
        "vehicle_file": None,
        "mission": "synthetic",
        "variations": variations,
        "controller": {
            "kind": "speed_gradient",
            "gains": {
                k: list(v) if isinstance(v, tuple | list) else v
                for k, v in (gains or PAPER_GAINS).items()
            },
        },
    }


def synthetic_dataset(
    *,
    drop: Sequence[str] = (),
    delta_f_peak: float = 0.3,
    sloshing: bool = False,
    v_bump_at: float | None = None,
    status: str = "completed",
    message: str = "",
    gains: dict[str, Any] | None = None,
) -> xr.Dataset:
    """The synthetic result; ``drop`` removes channels, ``v_bump_at`` raises V by 5 % at
    that instant (one increase in the segment that holds it)."""
    t = times()
    n = t.shape[0]
    s = np.sin(np.pi * t / 2.0)
    err = np.zeros((n, 6))
    err[:, 0] = A * s
    err[:, 2] = np.where(t >= T_EVENT, B, 0.0)
    err[:, 4] = C * s
    ref = np.zeros((n, 6))
    ref[:, 0] = 0.5 * t
    ref[:, 2] = 5.0 + 0.1 * t
    ref[:, 4] = 0.1 * np.sin(0.5 * t)
    nu_err = np.zeros((n, 6))
    nu_err[:, 0] = 1e-3 * np.cos(0.3 * t)
    nu_err[:, 4] = 2e-3 * np.sin(0.3 * t)
    v = np.where(t < T_EVENT, 100.0 * np.exp(-0.1 * t), 150.0 * np.exp(-0.1 * (t - T_EVENT)))
    if v_bump_at is not None:
        v[int(np.argmin(np.abs(t - v_bump_at)))] *= 1.05
    q = 1.0 + 0.5 * np.sin(t)
    u = np.broadcast_to((1e-3 * t)[:, None, None, None], (n, 17, 6, 6)).copy()
    u_error = 10.0 * np.exp(-0.05 * t)[:, None] * (np.arange(17) + 1.0)[None, :]
    n_thr = len(DIRECTIONS)
    f_thr = 50.0 * np.sin(t[:, None] + np.arange(n_thr)[None, :])
    delta_f = delta_f_peak * np.asarray(DF_SCALE)[None, :] * s[:, None]
    phase = np.pi * t[:, None] / 2.0 + np.arange(n_thr)[None, :] * np.pi / 2.0
    n_ideal = 100.0 * np.sin(phase)
    n_true = n_ideal + np.asarray(E)[None, :] * np.cos(np.pi * t / 2.0)[:, None]
    terms = np.stack([-2.0 * np.exp(-0.1 * t), -np.exp(-0.1 * t), 0.1 * np.sin(t)], axis=1)
    pose_u = "m,m,m,rad,rad,rad"
    data = {
        "eta_n": (("time", "pose"), ref + err, {"units": pose_u}),
        "eta_r_n": (("time", "pose"), ref, {"units": pose_u}),
        "eta_err": (("time", "pose"), err, {"units": pose_u}),
        "nu_err": (("time", "twist"), nu_err, {"units": "m/s,m/s,m/s,rad/s,rad/s,rad/s"}),
        "V": (("time",), v, {"units": "J"}),
        "Q": (("time",), q, {"units": "J"}),
        "U": (("time", "group", "row", "col"), u, {"units": "SI"}),
        "u_error": (("time", "group"), u_error, {"units": "SI"}),
        "f_thr": (("time", "thruster"), f_thr, {"units": "N", "f_max": F_MAX}),
        "delta_f": (("time", "thruster"), delta_f, {"units": "N"}),
        "n_thr": (("time", "thruster"), n_true, {"units": "rad/s"}),
        "n_ideal_g3": (("time", "thruster"), n_ideal, {"units": "rad/s"}),
        "vdot_terms": (("time", "term"), terms, {"units": "W"}),
        "thruster_direction": (("thruster", "xyz"), np.asarray(DIRECTIONS), {"units": "1"}),
    }
    for name in drop:
        data.pop(name)
    coords: dict[str, Any] = {
        "time": ("time", t, {"units": "s"}),
        "pose": POSE,
        "twist": TWIST,
        "group": [f"G{k + 1}" for k in range(17)],
        "row": [str(i) for i in range(6)],
        "col": [str(i) for i in range(6)],
        "thruster": [f"T{k}" for k in range(n_thr)],
        "term": ["-e Kp e", "-v Kv v", "U* rate"],
        "xyz": ["x", "y", "z"],
    }
    attrs = {
        "title": "synthetic test result",
        "status": status,
        "message": message,
        "seed": 7,
        "scenario": json.dumps(scenario(sloshing=sloshing, gains=gains)),
        "solver": json.dumps(
            {
                "name": "rk4",
                "description": "synthetic integrator description",
                "verified_accuracy": "synthetic verified accuracy statement",
                "wall_time_s": 0.25,
            }
        ),
    }
    return xr.Dataset(data_vars=data, coords=coords, attrs=attrs)


def write_run(directory: Path, ds: xr.Dataset, manifest: dict[str, Any] | None = None) -> Path:
    """Write ``ds`` and a manifest the way ``auvtrack track`` does; returns the directory."""
    directory.mkdir(parents=True, exist_ok=True)
    status = str(ds.attrs["status"])
    name = "result.nc" if status == "completed" else f"result-{status}.nc"
    ds.to_netcdf(directory / name, engine="netcdf4")
    man = manifest or {
        "command": "track",
        "argv": ["auvtrack", "track"],
        "status": status,
        "message": ds.attrs["message"],
        "seed": 7,
        "scenario": json.loads(ds.attrs["scenario"]),
        "solver": json.loads(ds.attrs["solver"]),
        "auvtrack_version": "test",
        "git": "abc123",
    }
    (directory / "manifest.json").write_text(json.dumps(man))
    return directory
