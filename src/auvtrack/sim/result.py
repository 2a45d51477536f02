"""The labelled result of a run: named channels with units, status, provenance and solver
statistics; converts to ``xarray.Dataset`` and saves to / loads from netCDF.

A result file is written to a temporary name and renamed when complete, so a file with the
final name is always whole. It is written with netCDF4 directly, in the layout xarray's own
writer gives the dataset of :meth:`SimulationResult.to_xarray` (float variables with a NaN
``_FillValue``, labels as variable-length strings; tests/sim/test_result.py compares the
two files): importing xarray, pandas and dask.array would cost a process that only runs
and saves about 1.4 s, five times the netCDF4 import. Its ``status`` attribute says
whether the run completed; a failed or diverged run is saved with that status and the
reason in ``message``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import xarray as xr

#: Component labels of the standard dimensions.
DIMS: dict[str, list[str]] = {
    "pose": ["x", "y", "z", "phi", "theta", "psi"],
    "twist": ["u", "v", "w", "p", "q", "r"],
    "wrench": ["X", "Y", "Z", "K", "M", "N"],
    "xyz": ["x", "y", "z"],
    "quat": ["eta", "eps1", "eps2", "eps3"],
}


@dataclass(frozen=True)
class Channel:
    """One result channel.

    Attributes
    ----------
    data : (n_time, ...) float
    units : str
        Unit of the channel, or one unit per component separated by commas.
    dims : tuple of str
        Dimension names after ``time`` (each a key of :data:`DIMS` or a custom one).
    description : str
    time : (m,) float, optional
        The channel's own instants [s] when it is logged at a coarser rate than the
        result (the adaptive matrices U at high log rates); None: the result's ``time``.
        In the dataset its time dimension is ``time_<name>``.
    """

    data: np.ndarray
    units: str
    dims: tuple[str, ...] = ()
    description: str = ""
    time: np.ndarray | None = None


@dataclass(frozen=True)
class SimulationResult:
    """What a run returns.

    Attributes
    ----------
    time : (n,) float
        Logged instants [s].
    channels : dict[str, Channel]
    status : str
        ``completed``, ``diverged`` or ``failed``.
    message : str
        Why a run did not complete (empty when it did).
    scenario : dict
        The resolved description of the run (vehicle, inputs, variations, ...).
    seed : int
    solver : dict
        Integrator name and settings, step counts and evaluations, wall time, and the
        accuracy verified for that integrator.
    """

    time: np.ndarray
    channels: dict[str, Channel]
    status: str
    message: str
    scenario: dict[str, Any]
    seed: int
    solver: dict[str, Any]
    coords: dict[str, list[str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name].data

    def time_of(self, name: str) -> np.ndarray:
        """The instants of channel ``name`` (its own, or the result's)."""
        own = self.channels[name].time
        return self.time if own is None else own

    def _layout(
        self,
    ) -> tuple[dict[str, tuple[Any, ...]], dict[str, tuple[Any, ...]], dict[str, Any]]:
        """(coords, data_vars, attrs) of the dataset, as :class:`xarray.Dataset` takes them."""
        coords: dict[str, tuple[Any, ...]] = {"time": ("time", self.time, {"units": "s"})}
        for name, labels in {**DIMS, **self.coords}.items():
            if any(name in ch.dims for ch in self.channels.values()):
                coords[name] = (name, labels)
        data_vars: dict[str, tuple[Any, ...]] = {}
        for name, ch in self.channels.items():
            tdim = "time" if ch.time is None else f"time_{name}"
            if ch.time is not None:
                coords[tdim] = (tdim, ch.time, {"units": "s"})
            data_vars[name] = (
                (tdim, *ch.dims),
                ch.data,
                {"units": ch.units, "description": ch.description},
            )
        from auvtrack import __version__

        attrs = {
            "title": "auvtrack simulation result",
            "status": self.status,
            "message": self.message,
            "seed": int(self.seed),
            "scenario": json.dumps(self.scenario, sort_keys=True, default=_jsonable),
            "solver": json.dumps(self.solver, sort_keys=True, default=_jsonable),
            "integrator": str(self.solver.get("description", "")),
            "auvtrack_version": __version__,
        }
        return coords, data_vars, attrs

    def to_xarray(self) -> xr.Dataset:
        """A self-describing dataset: one variable per channel, units and descriptions as
        attributes, component labels as coordinates, provenance in the global attributes."""
        import xarray as xr

        coords, data_vars, attrs = self._layout()
        return xr.Dataset(data_vars=data_vars, coords=coords, attrs=attrs)

    def save(self, path: str | Path) -> Path:
        """Write the result to a netCDF file, atomically (temporary name, then rename)."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.partial")
        try:
            _write_netcdf(self, tmp)
            os.replace(tmp, target)
        finally:
            if tmp.exists():
                tmp.unlink()
        return target


def _write_netcdf(result: SimulationResult, path: Path) -> None:
    """``result.to_xarray().to_netcdf(path, engine="netcdf4")`` without importing xarray:
    the same dimensions, variables, attributes and encoding (module docstring). Channels
    that are not float or integer arrays go through xarray's writer."""
    coords, data_vars, attrs = result._layout()
    if any(np.asarray(v[1]).dtype.kind not in "fiu" for v in data_vars.values()):
        result.to_xarray().to_netcdf(path, engine="netcdf4")
        return
    import netCDF4

    with netCDF4.Dataset(path, "w", format="NETCDF4") as nc:
        nc.setncatts(attrs)
        for dim, values, *_ in coords.values():
            nc.createDimension(dim, len(values))
        for name, (dims, data, var_attrs) in data_vars.items():
            _variable(nc, name, dims, np.asarray(data), var_attrs)
        for name, (dim, values, *rest) in coords.items():
            arr = np.asarray(values)
            if arr.dtype.kind in "fiu":  # instants
                _variable(nc, name, (dim,), arr, rest[0] if rest else {})
            else:  # labels, a list or an array of str
                var = nc.createVariable(name, str, (dim,))
                var[:] = np.array([str(v) for v in values], dtype=object)


def _variable(
    nc: Any, name: str, dims: tuple[str, ...], data: np.ndarray, attrs: dict[str, Any]
) -> None:
    """One numeric variable as xarray encodes it: floats with _FillValue NaN."""
    fill = np.nan if data.dtype.kind == "f" else None
    var = nc.createVariable(name, data.dtype, dims, fill_value=fill)
    var.setncatts(attrs)
    var[...] = data


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if hasattr(obj, "model_dump"):
        return obj.model_dump(mode="json")
    return str(obj)


def from_xarray(ds: xr.Dataset) -> SimulationResult:
    """Rebuild a :class:`SimulationResult` from its dataset."""
    channels = {}
    custom: dict[str, list[str]] = {}
    for name, var in ds.data_vars.items():
        dims = tuple(str(d) for d in var.dims[1:])
        for d in dims:
            if d not in DIMS:
                custom[d] = [str(v) for v in ds[d].values]
        tdim = str(var.dims[0])
        channels[str(name)] = Channel(
            data=np.asarray(var.values),
            units=str(var.attrs.get("units", "")),
            dims=dims,
            description=str(var.attrs.get("description", "")),
            time=None if tdim == "time" else np.asarray(ds[tdim].values, dtype=float),
        )
    return SimulationResult(
        time=np.asarray(ds["time"].values, dtype=float),
        channels=channels,
        status=str(ds.attrs["status"]),
        message=str(ds.attrs.get("message", "")),
        scenario=json.loads(ds.attrs.get("scenario", "{}")),
        seed=int(ds.attrs.get("seed", 0)),
        solver=json.loads(ds.attrs.get("solver", "{}")),
        coords=custom,
    )


def load_result(path: str | Path) -> SimulationResult:
    """Load a result saved by :meth:`SimulationResult.save`."""
    import xarray as xr

    with xr.open_dataset(path, engine="netcdf4") as ds:
        ds.load()
        return from_xarray(ds)
