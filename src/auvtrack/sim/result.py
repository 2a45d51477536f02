"""The labelled result of a run: named channels with units, status, provenance and solver
statistics; converts to ``xarray.Dataset`` and saves to / loads from netCDF.

A result file follows the CF conventions (CF-1.10; :mod:`auvtrack.sim.cf`,
docs/results.md): units in UDUNITS form, a time coordinate in seconds since an epoch,
long and standard names, and a channel whose components carry different units (a pose:
m and rad) stored as one variable per component. That file layout is the dataset of
:meth:`SimulationResult.to_cf`; :meth:`SimulationResult.to_xarray` is the channels as they
are in memory (one variable per channel, its units as auvtrack writes them), and
:func:`load_result` / :func:`read_dataset` give that back from a file of either layout:
this one, or that of the files written before it (one variable per channel).

A result file is written to a temporary name and renamed when complete, so a file with the
final name is always whole. It is written with netCDF4 directly, in the layout xarray's own
writer gives the dataset of :meth:`SimulationResult.to_cf` (float variables with a NaN
``_FillValue``, labels as variable-length strings; tests/sim/test_cf.py compares the
two): importing xarray, pandas and dask.array would cost a process that only runs
and saves about 1.4 s, five times the netCDF4 import. Its ``status`` attribute says
whether the run completed; a failed or diverged run is saved with that status and the
reason in ``message``.

A write that fails is an :class:`OSError` naming the file (:func:`write_failure`): the
netCDF library reports a disk that fills up as ``RuntimeError("NetCDF: HDF error")``, or,
when the file is created on a full disk, as a refused permission; the free space at that
moment tells a full disk (``ENOSPC``) from a file system that refuses the write (``EIO``).
The unfinished file is removed either way.
"""

from __future__ import annotations

import errno
import json
import math
import os
import shlex
import shutil
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from auvtrack.errors import ConfigError
from auvtrack.sim import cf

if TYPE_CHECKING:
    import xarray as xr

#: Free space [bytes] below which, beyond what the failing write needed, a write the netCDF
#: library refused is taken for a full disk (:func:`write_failure`). HDF5 allocates a
#: chunk and its index at a time; on a 2 MiB tmpfs that filled, 0 bytes were left.
FULL_DISK_MARGIN = 1 << 20


def _free_bytes(path: Path) -> int | None:
    """Free space of the disk ``path`` is on (the nearest of it and its parents that
    exists), or None when it cannot be measured."""
    there = path
    while not there.exists() and there.parent != there:
        there = there.parent
    try:
        return int(shutil.disk_usage(there).free)
    except OSError:
        return None


def _is_netcdf_error(exc: BaseException) -> bool:
    """An error of the netCDF-C / HDF5 library, as netCDF4-python raises it: a
    ``RuntimeError`` whose message is the library's (``NetCDF: HDF error``), an ``OSError``
    carrying the library's own (negative) error code or none."""
    if isinstance(exc, OSError):
        return True
    text = str(exc)
    return isinstance(exc, RuntimeError) and (text.startswith("NetCDF:") or "HDF" in text)


def write_failure(exc: BaseException, path: Path, need: int = 0) -> OSError:
    """The write error of a result file as the :class:`OSError` it is, naming ``path``.

    The netCDF library reports a disk that fills up as ``RuntimeError("NetCDF: HDF
    error")`` (HDF5 gives no errno) and a file created on a full disk as ``PermissionError
    (EACCES)``; the free space at this moment says which it was: less than ``need`` (the
    bytes the failing write held) and :data:`FULL_DISK_MARGIN` is a full disk (``ENOSPC``,
    the free space and the library's words in the message). Otherwise an ``OSError`` with
    an errno of the system (permissions, a read-only file system) is returned as it is,
    with ``path``; the library's own errors become ``EIO``: the file system refused the
    write though the disk has room.

    Parameters
    ----------
    exc : BaseException
        What the write raised.
    path : Path
        The file being written.
    need : int
        Bytes the failing write held [bytes].
    """
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        if exc.filename is None:
            exc.filename = str(path)
        return exc
    free = _free_bytes(path)
    said = f"the netCDF library said: {exc}" if str(exc) else type(exc).__name__
    if free is not None and free < need + FULL_DISK_MARGIN:
        return OSError(
            errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} ({free} bytes free; {said})", str(path)
        )
    if isinstance(exc, OSError) and isinstance(exc.errno, int) and exc.errno > 0:
        if exc.filename is None:
            exc.filename = str(path)
        return exc
    room = "" if free is None else f" with {free} bytes free (not a full disk)"
    return OSError(
        errno.EIO,
        f"the file system refused the write{room}; {said}: check the disk and its "
        "permissions, or write somewhere else (-o)",
        str(path),
    )


@contextmanager
def _writing(path: Path, need: int = 0) -> Iterator[None]:
    """Turn what the netCDF library raises while writing ``path`` into the
    :class:`OSError` of :func:`write_failure`; other errors (bugs) pass."""
    try:
        yield
    except (RuntimeError, OSError) as exc:
        if not _is_netcdf_error(exc):
            raise
        raise write_failure(exc, path, need) from exc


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
    channels : mapping of str to Channel
        In memory, or read from the result file on access when the run streamed its
        channels to disk (:attr:`file`).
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
    channels: Mapping[str, Channel]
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
        channels = {name: self.channels[name] for name in self.channels}
        for name, labels in {**DIMS, **self.coords}.items():
            if any(name in ch.dims for ch in channels.values()):
                coords[name] = (name, labels)
        data_vars: dict[str, tuple[Any, ...]] = {}
        for name, ch in channels.items():
            tdim = "time" if ch.time is None else f"time_{name}"
            if ch.time is not None:
                coords[tdim] = (tdim, ch.time, {"units": "s"})
            data_vars[name] = (
                (tdim, *ch.dims),
                ch.data,
                {"units": ch.units, "description": ch.description},
            )
        return coords, data_vars, self._attrs()

    def _attrs(self) -> dict[str, Any]:
        """The global attributes of the dataset: status, provenance, solver."""
        from auvtrack._version import __version__

        return {
            "title": "auvtrack simulation result",
            "status": self.status,
            "message": self.message,
            "seed": int(self.seed),
            "scenario": json.dumps(self.scenario, sort_keys=True, default=_jsonable),
            "solver": json.dumps(self.solver, sort_keys=True, default=_jsonable),
            "integrator": str(self.solver.get("description", "")),
            "auvtrack_version": __version__,
        }

    @property
    def file(self) -> Path | None:
        """The file the channels are read from when the run streamed them to disk (see
        ``stream`` of :func:`auvtrack.sim.engine.simulate`); None when they are in memory."""
        return self.channels.path if isinstance(self.channels, FileChannels) else None

    def to_xarray(self) -> xr.Dataset:
        """A self-describing dataset: one variable per channel, units and descriptions as
        attributes, component labels as coordinates, provenance in the global attributes."""
        import xarray as xr

        coords, data_vars, attrs = self._layout()
        return xr.Dataset(data_vars=data_vars, coords=coords, attrs=attrs)

    def _cf_layout(
        self, history: str
    ) -> tuple[dict[str, tuple[Any, ...]], dict[str, tuple[Any, ...]], dict[str, Any]]:
        """(coords, data_vars, attrs) of the file's dataset (CF-1.10, :mod:`auvtrack.sim.cf`),
        as :class:`xarray.Dataset` takes them; ``history``: the global attribute."""
        labels = {**DIMS, **self.coords}
        start = cf.start_time_of(self.scenario)
        coords: dict[str, tuple[Any, ...]] = {
            "time": ("time", self.time, cf.time_attributes(start_time=start))
        }
        channels = {name: self.channels[name] for name in self.channels}
        fvars = _file_variables(channels, labels)
        used = {d for fv in fvars for d in fv.dims}  # not a split channel's last one
        for dim, values in labels.items():
            if dim in used:
                coords[cf.label_name(dim)] = (dim, values, cf.label_attributes(dim))
        data_vars: dict[str, tuple[Any, ...]] = {}
        for fv in fvars:
            ch = channels[fv.channel]
            tdim = _time_dim(fv.channel, ch)
            if ch.time is not None:
                coords[tdim] = (tdim, ch.time, cf.time_attributes(fv.channel, start))
            data = ch.data if fv.component is None else ch.data[..., fv.component]
            data_vars[fv.name] = ((tdim, *fv.dims), data, fv.attrs)
        return coords, data_vars, _file_attrs(self._attrs(), history)

    def to_cf(self, history: str | None = None) -> xr.Dataset:
        """The dataset a result file holds (CF-1.10; module docstring): what ``xarray``
        reads from the file saved by :meth:`save`, with the times not decoded
        (``decode_times=False``). ``history``: default, now and the command that runs."""
        import xarray as xr

        coords, data_vars, attrs = self._cf_layout(_history() if history is None else history)
        return xr.Dataset(data_vars=data_vars, coords=coords, attrs=attrs)

    def with_channels(self, extra: Mapping[str, Channel]) -> SimulationResult:
        """This result with the channels ``extra`` added after its own (derived channels: the
        geodetic position of a geodetic mission's run). A streamed result's file gets them
        as variables (appended to it); an in-memory result is copied.

        Raises
        ------
        ValueError
            A channel that is already there, or whose instants are not the result's.
        """
        for name, ch in extra.items():
            if name in self.channels:
                raise ValueError(f"channel {name!r} is already in the result")
            if ch.time is not None or ch.data.shape[:1] != self.time.shape:
                raise ValueError(f"channel {name!r}: not one row per logged instant")
        if isinstance(self.channels, FileChannels):
            channels: Mapping[str, Channel] = self.channels.with_added(extra, self.coords)
        else:
            channels = {**self.channels, **extra}
        return replace(self, channels=channels)

    def save(self, path: str | Path) -> Path:
        """Write the result to a netCDF file, atomically (temporary name, then rename).

        A streamed result's file is moved there when it is the run's own unfinished file
        (its channels are then read from ``path``), copied otherwise; its status, solver
        and scenario attributes are those the run wrote when it ended."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(self.channels, FileChannels):
            return self.channels.move_or_copy(target)
        tmp = target.with_name(f".{target.name}.partial")
        need = int(self.time.nbytes) + sum(
            int(np.asarray(self.channels[n].data).nbytes) for n in self.channels
        )
        try:
            with _writing(tmp, need):
                _write_netcdf(self, tmp)
            os.replace(tmp, target)
        finally:
            if tmp.exists():
                tmp.unlink()
        return target


def _time_dim(name: str, ch: Channel) -> str:
    """The file's time dimension of a channel: ``time``, or ``time_<name>`` for a channel
    with its own instants."""
    return "time" if ch.time is None else f"time_{cf.variable_name(name)}"


def _file_variables(
    channels: Mapping[str, Channel | None], labels: Mapping[str, list[str]], *, skip: bool = False
) -> list[cf.FileVariable]:
    """The file variables of the channels, in their order (:func:`cf.channel_variables`);
    with ``skip``, those of the channels given as None are left out (they are in the file
    already; their names are not checked against the others').

    Raises
    ------
    ValueError
        Two channels whose file names (or a channel's and a coordinate's) are the same.
    """
    taken = {"time": "the time coordinate"}
    for d in labels:
        taken[d] = taken[cf.label_name(d)] = f"dimension {d!r} and its labels"
    out: list[cf.FileVariable] = []
    for name, ch in channels.items():
        if ch is None:
            if skip:
                continue
            raise ValueError(f"channel {name!r}: no data")
        if ch.time is not None:
            taken.setdefault(_time_dim(name, ch), f"the instants of channel {name!r}")
        for fv in cf.channel_variables(name, ch.units, ch.dims, ch.description, labels):
            if fv.name in taken:
                raise ValueError(
                    f"channel {name!r}: its file variable {fv.name!r} is already that of "
                    f"{taken[fv.name]}; rename the channel"
                )
            taken[fv.name] = f"channel {name!r}"
            out.append(fv)
    return out


def _history() -> str:
    """The ``history`` attribute of a file written now: the time (UTC) and the command."""
    from auvtrack._version import __version__

    argv = [a for a in sys.argv if a] or ["python"]
    now = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return f"{now} written by auvtrack {__version__}: {shlex.join(argv)}"


def _file_attrs(attrs: dict[str, Any], history: str) -> dict[str, Any]:
    """A result's global attributes (:meth:`SimulationResult._attrs`) with those of CF."""
    from auvtrack._version import __version__

    start = cf.start_time_of(json.loads(str(attrs.get("scenario", "{}"))))
    cf_attrs = cf.global_attributes(__version__, str(attrs.get("integrator", "")), history, start)
    return {**cf_attrs, **attrs}


def _write_netcdf(result: SimulationResult, path: Path) -> None:
    """``result.to_cf().to_netcdf(path, engine="netcdf4")`` without importing xarray:
    the same dimensions, variables, attributes and encoding (module docstring), except that
    the time coordinates have no ``_FillValue`` (CF: coordinates have no missing values).
    Channels that are not float or integer arrays go through xarray's writer."""
    coords, data_vars, attrs = result._cf_layout(_history())
    if any(np.asarray(v[1]).dtype.kind not in "fiu" for v in data_vars.values()):
        ds = result.to_cf(str(attrs["history"]))
        encoding = {k: {"_FillValue": None} for k, v in ds.coords.items() if v.dtype.kind == "f"}
        ds.to_netcdf(path, engine="netcdf4", encoding=encoding)
        return
    import netCDF4

    with netCDF4.Dataset(path, "w", format="NETCDF4") as nc:
        nc.setncatts(attrs)
        for dim, values, *_ in coords.values():
            nc.createDimension(dim, len(values))
        for name, (dims, data, var_attrs) in data_vars.items():
            _variable(nc, name, dims, np.asarray(data), {**var_attrs, **_coordinates(dims)})
        for name, (dim, values, coord_attrs) in coords.items():
            arr = np.asarray(values)
            if arr.dtype.kind in "fiu":  # instants
                _variable(nc, name, (dim,), arr, coord_attrs, fill=False)
            else:  # labels, a list or an array of str
                _labels(nc, name, dim, values, coord_attrs)


def _coordinates(dims: tuple[str, ...]) -> dict[str, str]:
    """The ``coordinates`` attribute of a variable on ``dims``: the label variables of its
    dimensions after time, as xarray writes it (none: no attribute)."""
    names = " ".join(cf.label_name(d) for d in dims[1:])
    return {"coordinates": names} if names else {}


def _variable(
    nc: Any,
    name: str,
    dims: tuple[str, ...],
    data: np.ndarray,
    attrs: dict[str, Any],
    chunksizes: tuple[int, ...] | None = None,
    *,
    fill: bool = True,
) -> None:
    """One numeric variable as xarray encodes it: floats with _FillValue NaN (``fill``;
    a coordinate has none)."""
    nan = np.nan if fill and data.dtype.kind == "f" else None
    var = nc.createVariable(
        name, data.dtype, dims, fill_value=nan if fill else False, chunksizes=chunksizes
    )
    var.setncatts(attrs)
    if data.size:
        var[...] = data


def _labels(nc: Any, name: str, dim: str, labels: Any, attrs: dict[str, Any]) -> None:
    """The variable ``name`` of strings that labels the components of dimension ``dim``
    (a list or an array of str), as xarray writes it."""
    var = nc.createVariable(name, str, (dim,))
    var.setncatts(attrs or {})
    var[:] = np.array([str(v) for v in labels], dtype=object)


class FileChannels(Mapping[str, Channel]):
    """The channels of a result file, each read from it when it is asked for (nothing is
    kept in memory): what :func:`auvtrack.sim.engine.simulate` returns when it streamed
    the run to disk."""

    def __init__(self, path: Path, names: list[str], *, owned: bool) -> None:
        self.path = path
        self.names = list(names)
        #: the file is the run's own unfinished one: save() moves it rather than copying
        self.owned = owned

    def __getitem__(self, name: str) -> Channel:
        if name not in self.names:
            raise KeyError(name)
        import netCDF4

        with netCDF4.Dataset(self.path) as nc:
            return _read_channel(nc, name)

    def __contains__(self, name: object) -> bool:
        return name in self.names  # without reading the channel (Mapping's default does)

    def with_added(
        self, extra: Mapping[str, Channel], coords: Mapping[str, list[str]]
    ) -> FileChannels:
        """The channels of this file and ``extra``, written into it after its own (on the
        result's time dimension, in the layout of :func:`_file_variables`)."""
        import netCDF4

        labels = {**DIMS, **coords}
        fvars = _file_variables({**{n: None for n in self.names}, **extra}, labels, skip=True)
        with _writing(self.path), netCDF4.Dataset(self.path, "a") as nc:
            n = int(nc.dimensions["time"].size)
            rows = max(1, min(n, ResultWriter.MAX_ROWS))
            for fv in fvars:
                if fv.name in nc.variables:
                    raise ValueError(f"channel {fv.channel!r}: the file has {fv.name!r} already")
                data = np.asarray(extra[fv.channel].data)
                if fv.component is not None:
                    data = data[..., fv.component]
                dims = ("time", *fv.dims)
                attrs = {**fv.attrs, **_coordinates(dims)}
                _variable(nc, fv.name, dims, data, attrs, (rows, *data.shape[1:]))
        return FileChannels(self.path, [*self.names, *extra], owned=self.owned)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def move_or_copy(self, target: Path) -> Path:
        """Give the file its final name: moved when it is the run's own unfinished file
        (the channels are then read from ``target``), copied atomically otherwise."""
        if target.resolve() == self.path.resolve():
            self.owned = False  # it has its final name: a later save copies it
            return target
        if self.owned:
            try:
                os.replace(self.path, target)
            except OSError:  # another file system: copy, then drop the unfinished file
                _copy_atomically(self.path, target)
                self.path.unlink()
            self.path, self.owned = target, False
        else:
            _copy_atomically(self.path, target)
        return target


def _copy_atomically(source: Path, target: Path) -> None:
    tmp = target.with_name(f".{target.name}.partial")
    try:
        shutil.copyfile(source, tmp)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def _read_channel(nc: Any, name: str) -> Channel:
    """Channel ``name`` of an open netCDF4 result file of either layout (module docstring)."""
    members = [
        v
        for v in nc.variables.values()
        if "auvtrack_channel" in v.ncattrs() and v.getncattr("auvtrack_channel") == name
    ]
    if not members:  # a file written before CF-1.10: one variable per channel
        var = nc.variables[name]
        var.set_auto_mask(False)
        tdim = var.dimensions[0]
        own = None if tdim == "time" else np.asarray(nc.variables[tdim][:], dtype=float)
        return Channel(
            data=np.asarray(var[...]),
            units=str(var.getncattr("units")),
            dims=tuple(var.dimensions[1:]),
            description=str(var.getncattr("description")),
            time=own,
        )
    for var in members:
        var.set_auto_mask(False)
    first = members[0]
    dims = tuple(str(first.getncattr("auvtrack_dims")).split())
    tdim = first.dimensions[0]
    parts = {
        str(v.getncattr("auvtrack_component"))
        if "auvtrack_component" in v.ncattrs()
        else None: np.asarray(v[...])
        for v in members
    }
    labels = [] if None in parts else _component_labels(dims[-1], parts)
    return Channel(
        data=_stacked(name, parts, labels),
        units=str(first.getncattr("auvtrack_units")),
        dims=dims,
        description=str(first.getncattr("description")),
        time=None if tdim == "time" else np.asarray(nc.variables[tdim][:], dtype=float),
    )


def _component_labels(dim: str, parts: Mapping[str | None, Any]) -> list[str]:
    """The labels of the dimension a channel was split along (no variable of the file has
    it): those of :data:`DIMS` for a standard dimension, else the components in the order
    of the file."""
    return list(DIMS[dim]) if dim in DIMS else [str(p) for p in parts if p is not None]


def _stacked(name: str, parts: dict[str | None, np.ndarray], labels: list[str]) -> np.ndarray:
    """A channel's data from its file variables: the whole (key None), or its components
    by label, stacked along the last dimension in the order of ``labels``."""
    if None in parts:
        return parts[None]
    missing = [lab for lab in labels if lab not in parts]
    if missing or len(parts) != len(labels):
        raise ValueError(
            f"channel {name!r}: the file has the components {sorted(map(str, parts))} of its "
            f"last dimension, whose labels are {labels}"
        )
    return np.stack([parts[lab] for lab in labels], axis=-1)


class ResultWriter:
    """Writes the channels of a run to a netCDF file as the run advances, so that a run's
    memory does not grow with its length or its log rate.

    The file has the layout of :meth:`SimulationResult.save` (xarray's), except that each
    time dimension is unlimited and stored in chunks (xarray reads it back as the same
    dataset; tests/sim/test_stream.py). Rows are gathered in one chunk's buffer per time
    dimension and written a whole chunk at a time, with no HDF5 chunk cache (its default,
    64 MiB a variable, held a 100 Hz case-study run in memory again: 113 MB). Until
    :meth:`close` writes the status and the solver statistics the file has no ``status``
    attribute, and it should carry a name that says it is unfinished: the caller gives it
    its final name with :meth:`SimulationResult.save`. :meth:`abort` deletes it.
    :meth:`sized` tells it the run's number of log points before the first :meth:`add`:
    no chunk is longer, and the chunks are evened out so that the last is not mostly
    empty (storage is allocated a whole chunk at a time).

    Parameters
    ----------
    path : Path
        File to write (created or overwritten).
    coords : dict of str to list of str
        Labels of the custom dimensions (as ``SimulationResult.coords``).
    """

    #: Bytes of one storage chunk (a chunk of a time dimension's widest variable), and
    #: the longest chunk [rows]. In the case-study run each write cost about 1 ms whatever
    #: its size (0.1 ms in a bare file of the same shapes; the cause was not found): with
    #: 0.5 MiB and 1,024 rows the whole mission took 0.35 s beyond its integration to
    #: stream, with these 0.18 s, as much as keeping it in memory and saving it after
    #: (buffers: about 20 MB for the case study).
    CHUNK_BYTES = 1 << 22
    MAX_ROWS = 8192

    def __init__(self, path: Path, coords: dict[str, list[str]]) -> None:
        self.path = Path(path)
        self.coords = dict(coords)
        self.capacity: int | None = None
        self.own_capacity: dict[str, int] = {}
        self.nc: Any = None
        self.order: list[str] = []
        self.tdim: dict[str, str] = {}  # time dimension of each variable
        self.written: dict[str, int] = {}  # rows on disk along each time dimension
        self.buffers: dict[str, dict[str, np.ndarray]] = {}  # per time dimension, per var
        self.filled: dict[str, int] = {}  # rows in the buffers of each time dimension
        self.times: list[np.ndarray] = []
        self.fvars: list[cf.FileVariable] = []  # the channels' file variables
        self.created = False
        if self.path.exists():
            # another result may read from it, or it is not a result at all
            raise ConfigError(
                "exists; the file a run streams into must be new (save() gives it its final name)",
                key="stream",
                value=str(self.path),
            )

    def _open(self, t_log: np.ndarray, channels: dict[str, Channel]) -> None:
        import netCDF4

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.created = True  # from here on the file is this writer's to delete
        # whole chunks are written: no chunk cache. A variable takes the library's cache
        # settings when it is created (set_var_chunk_cache afterwards does not shrink it,
        # netCDF-C 4.10), so they are set for this file's creation and restored.
        cache = netCDF4.get_chunk_cache()
        netCDF4.set_chunk_cache(0, 1, cache[2])
        try:
            with _writing(self.path):
                self.nc = netCDF4.Dataset(self.path, "w", format="NETCDF4")
                self._define(t_log, channels)
        finally:
            netCDF4.set_chunk_cache(*cache)

    def _define(self, t_log: np.ndarray, channels: dict[str, Channel]) -> None:
        nc = self.nc
        labels = {**DIMS, **self.coords}
        for dim in dict.fromkeys(d for ch in channels.values() for d in ch.dims):
            if dim not in labels:
                raise ValueError(f"dimension {dim!r} has no labels (coords)")
        self.fvars = _file_variables(channels, labels)
        for dim in dict.fromkeys(d for fv in self.fvars for d in fv.dims):
            nc.createDimension(dim, len(labels[dim]))
            _labels(nc, cf.label_name(dim), dim, labels[dim], cf.label_attributes(dim))
        # each time dimension with its instants, then the channels' variables in order:
        # (name, dims after time, shape after time, dtype, attrs)
        Member = tuple[str, tuple[str, ...], tuple[int, ...], np.dtype[Any], dict[str, Any]]
        f8 = np.dtype(float)
        groups: dict[str, list[Member]] = {"time": [("time", (), (), f8, cf.time_attributes())]}
        owner = {"time": ""}  # the channel whose instants each time dimension holds
        for name, ch in channels.items():
            tdim = _time_dim(name, ch)
            owner.setdefault(tdim, name)
            groups.setdefault(tdim, [(tdim, (), (), f8, cf.time_attributes(name))])
            self.tdim[name] = tdim
            self.order.append(name)
        for fv in self.fvars:
            ch = channels[fv.channel]
            shape = ch.data.shape[1:] if fv.component is None else ch.data.shape[1:-1]
            groups[self.tdim[fv.channel]].append((fv.name, fv.dims, shape, ch.data.dtype, fv.attrs))
        rows: dict[str, int] = {}
        for tdim, members in groups.items():
            widest = max(m[3].itemsize * math.prod(m[2]) for m in members)
            most = max(1, min(self.MAX_ROWS, self.CHUNK_BYTES // widest))
            cap = self.capacity if tdim == "time" else self.own_capacity.get(owner[tdim])
            if cap is not None and cap > 0:
                # the fewest chunks of at most `most` rows, evened out
                most = -(-cap // -(-cap // most))
            rows[tdim] = most
            nc.createDimension(tdim, None)
            self.written[tdim], self.filled[tdim] = 0, 0
            self.buffers[tdim] = {}
        # the instants of each time dimension first, then the channels in their order
        firsts = [(tdim, members[0]) for tdim, members in groups.items()]
        rest = [(tdim, m) for tdim, members in groups.items() for m in members[1:]]
        rank = {fv.name: i for i, fv in enumerate(self.fvars)}
        rest.sort(key=lambda tm: rank[tm[1][0]])
        for k, (tdim, (name, dims, shape, dtype, attrs)) in enumerate([*firsts, *rest]):
            empty = np.empty((0, *shape), dtype=dtype)
            chunks = (rows[tdim], *shape)
            dims = (tdim, *dims)
            attrs = {**attrs, **_coordinates(dims)}
            _variable(nc, name, dims, empty, attrs, chunks, fill=k >= len(firsts))
            self.buffers[tdim][name] = np.empty((rows[tdim], *shape), dtype=dtype)

    def sized(self, capacity: int, own_capacity: dict[str, int] | None = None) -> ResultWriter:
        """This writer, told the run's number of log points and those of the channels with
        their own instants (before the first :meth:`add`)."""
        self.capacity = capacity
        self.own_capacity = dict(own_capacity or {})
        return self

    def add(self, t_log: np.ndarray, channels: dict[str, Channel]) -> None:
        """Append the channels at the log instants ``t_log`` (each channel with its own
        instants appends at those)."""
        if self.nc is None:
            self._open(t_log, channels)
        if list(channels) != self.order:
            raise RuntimeError(f"channels {list(channels)} differ from the first {self.order}")
        self.times.append(np.array(t_log, dtype=float))
        rows: dict[str, dict[str, np.ndarray]] = {"time": {"time": t_log}}
        for name, ch in channels.items():
            tdim = self.tdim[name]
            if tdim != "time":
                rows.setdefault(tdim, {})[tdim] = np.asarray(ch.time)
        for fv in self.fvars:
            whole = channels[fv.channel].data
            rows[self.tdim[fv.channel]][fv.name] = (
                whole if fv.component is None else whole[..., fv.component]
            )
        for tdim, data in rows.items():
            self._append(tdim, data)

    def _append(self, tdim: str, data: dict[str, np.ndarray]) -> None:
        """Rows of every variable on ``tdim`` into its buffers; whole chunks to disk."""
        n = data[tdim].shape[0]
        buffers = self.buffers[tdim]
        size = next(iter(buffers.values())).shape[0]
        done = 0
        while done < n:
            f = self.filled[tdim]
            k = min(size - f, n - done)
            for name, buf in buffers.items():
                buf[f : f + k] = data[name][done : done + k]
            self.filled[tdim] = f + k
            done += k
            if self.filled[tdim] == size:
                self._flush(tdim)

    def _flush(self, tdim: str) -> None:
        f, w = self.filled[tdim], self.written[tdim]
        if f:
            need = sum(int(buf[:f].nbytes) for buf in self.buffers[tdim].values())
            with _writing(self.path, need):
                for name, buf in self.buffers[tdim].items():
                    self.nc.variables[name][w : w + f] = buf[:f]
        self.written[tdim], self.filled[tdim] = w + f, 0

    def result(self) -> tuple[FileChannels, np.ndarray]:
        """The channels (read from the file once it is closed) and the run's instants."""
        t = np.concatenate(self.times) if self.times else np.empty(0)
        return FileChannels(self.path, self.order, owned=True), t

    def close(self, attrs: dict[str, Any]) -> None:
        """Write what is buffered and the global attributes (status, provenance, solver),
        and close the file."""
        if self.nc is None:
            raise RuntimeError("nothing was logged")
        for tdim in self.buffers:
            self._flush(tdim)
        start = cf.start_time_of(json.loads(str(attrs.get("scenario", "{}"))))
        with _writing(self.path):  # HDF5 writes what it holds back when the file closes
            if start is not None:  # the mission's start time: known only now
                for tdim in self.buffers:
                    own = None if tdim == "time" else self._owner(tdim)
                    self.nc.variables[tdim].setncatts(cf.time_attributes(own, start))
            self.nc.setncatts(_file_attrs(attrs, _history()))
            self.nc.close()
        self.nc = None

    def _owner(self, tdim: str) -> str:
        """The channel whose own instants the time dimension ``tdim`` holds."""
        return next(name for name, t in self.tdim.items() if t == tdim)

    def abort(self) -> None:
        """Close and delete the file (the run raised), even when closing fails (a full
        disk); a file this writer did not create is left alone."""
        nc, self.nc = self.nc, None
        try:
            if nc is not None:
                nc.close()
        except Exception:  # the run's own exception is the one to report
            pass
        finally:
            if self.created:
                self.path.unlink(missing_ok=True)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if hasattr(obj, "model_dump"):
        return obj.model_dump(mode="json")
    return str(obj)


def channel_dataset(ds: xr.Dataset) -> xr.Dataset:
    """The dataset of a result file in the layout of :meth:`SimulationResult.to_xarray`
    (one variable per channel, its units as in memory, times in seconds): a file of CF-1.10
    (module docstring) is rebuilt; one written before it already is (returned as it is).
    The CF global attributes (:data:`cf.CF_GLOBALS`) are left out; the result's own are
    kept.

    Parameters
    ----------
    ds : xarray.Dataset
        A result file as xarray reads it, best with ``decode_times=False`` (decoded
        instants are turned back into seconds since :data:`cf.TIME_EPOCH`, to the
        nanosecond).

    Raises
    ------
    ValueError
        A channel whose components in the file are not those of its dimension.
    """
    import xarray as xr

    if not any("auvtrack_channel" in v.attrs for v in ds.data_vars.values()):
        return ds
    groups: dict[str, list[Any]] = {}
    for var in ds.data_vars.values():
        if "auvtrack_channel" in var.attrs:
            groups.setdefault(str(var.attrs["auvtrack_channel"]), []).append(var)
    coords: dict[str, tuple[Any, ...]] = {"time": ("time", _seconds(ds["time"]), {"units": "s"})}
    data_vars: dict[str, tuple[Any, ...]] = {}
    for name, members in groups.items():
        first = members[0]
        dims = tuple(str(first.attrs["auvtrack_dims"]).split())
        parts = {
            None
            if "auvtrack_component" not in v.attrs
            else str(v.attrs["auvtrack_component"]): np.asarray(v.values)
            for v in members
        }
        for dim in dims:
            if dim not in coords:
                # its label variable or, for a split channel's last dimension (which no
                # variable has in the file), its components in their order
                label_var = cf.label_name(dim)
                if label_var in ds.variables:
                    coords[dim] = (dim, [str(v) for v in ds[label_var].values])
                else:
                    coords[dim] = (dim, _component_labels(dim, parts))
        labels = [] if None in parts else list(coords[dims[-1]][1])
        tdim = str(first.dims[0])
        if tdim != "time":
            coords[f"time_{name}"] = (f"time_{name}", _seconds(ds[tdim]), {"units": "s"})
            tdim = f"time_{name}"
        data_vars[name] = (
            (tdim, *dims),
            _stacked(name, parts, labels),
            {
                "units": str(first.attrs["auvtrack_units"]),
                "description": str(first.attrs["description"]),
            },
        )
    attrs = {k: v for k, v in ds.attrs.items() if k not in cf.CF_GLOBALS}
    return xr.Dataset(data_vars=data_vars, coords=coords, attrs=attrs)


def _seconds(var: Any) -> np.ndarray:
    """Instants of a time coordinate [s since the run's start], decoded or not (decoded:
    from the epoch of its ``units``, the mission's start time or :data:`cf.TIME_EPOCH`)."""
    values = np.asarray(var.values)
    if values.dtype.kind == "M":
        units = str(var.encoding.get("units", var.attrs.get("units", cf.TIME_UNITS)))
        epoch = units.split(" since ", 1)[1].strip() if " since " in units else cf.TIME_EPOCH
        origin = np.datetime64(epoch.replace(" ", "T"), "ns")
        return (values - origin) / np.timedelta64(1, "s")
    return values.astype(float)


def from_xarray(ds: xr.Dataset) -> SimulationResult:
    """Rebuild a :class:`SimulationResult` from its dataset: that of
    :meth:`SimulationResult.to_xarray`, of :meth:`SimulationResult.to_cf`, or a result file
    as xarray reads it (either layout; :func:`channel_dataset`)."""
    ds = channel_dataset(ds)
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


def read_dataset(path: str | Path) -> xr.Dataset:
    """A result file (either layout, module docstring) as the dataset of
    :meth:`SimulationResult.to_xarray`, loaded into memory (:func:`channel_dataset`);
    what plots and reports read. A file without a ``status`` (unfinished) is read too."""
    import xarray as xr

    with xr.open_dataset(path, engine="netcdf4", decode_times=False) as ds:
        return channel_dataset(ds.load())


def load_result(path: str | Path) -> SimulationResult:
    """Load a result saved by :meth:`SimulationResult.save` (or by auvtrack before its
    files followed CF-1.10)."""
    import xarray as xr

    with xr.open_dataset(path, engine="netcdf4", decode_times=False) as ds:
        ds.load()
        return from_xarray(ds)
