"""The time-response dataset as a file: its variables, their CF metadata, writing and reading.

One table, :data:`VARIABLES`, says what the dataset ``tbmdyn simulate`` writes holds; adding a
variable is adding one :class:`Variable` to it (docs/formats.md, section 7.1). The file follows
the CF conventions (``Conventions = "CF-1.10"``): every variable has a ``long_name`` and one
UDUNITS unit. Translations and rotations therefore live in separate variables on the common
``dof`` dimension, each defined on its own kind of DOF and missing (``_FillValue`` NaN, no
storage: those chunks are never written) on the others. ``body`` and ``direction`` are
coordinates along ``dof``.

The internal link loads (``--save-links``) share a ``link`` dimension, forces (N) in
``link_force`` and moments (N m: shaft torques, tilting moments) in ``link_moment``, each missing
on the other kind; ``link_units`` names each load's unit.

The time series are stored as 32-bit floats by default (7 significant digits) with deflate
(zlib) compression at level 1 and byte shuffling in chunks of one DOF over at most
:data:`CHUNK_ROWS` samples; ``precision="double"`` keeps every bit. The static state and the time
are always 64-bit. The chunks are shuffled and deflated here (by ISA-L's deflate, :mod:`isal`,
when it is installed: about a tenth of zlib's time for a chunk a few per cent larger; else by
:mod:`zlib`), several at once, and stored as HDF5 would store them: standard zlib streams that
any HDF5 or netCDF-4 reader inflates.
"""

from __future__ import annotations

import os
import tomllib
import zlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tbmdyn.errors import InputError
from tbmdyn.model.labels import LOAD_NAMES, LOAD_UNITS, body_of, direction_of, is_rotation, link_load_unit

__all__ = ["CF_CONVENTIONS", "CHUNK_ROWS", "DATASET_VERSION", "VARIABLES", "Variable", "dataset_of",
           "open_dataset", "read_arrays", "read_response", "write_netcdf"]

CF_CONVENTIONS = "CF-1.10"
DATASET_VERSION = 2
"""``tbmdyn_dataset`` attribute: 2 since the CF layout (version 1 had mixed-unit variables)."""
CHUNK_ROWS = 16384
"""Samples per chunk along time (one DOF per chunk)."""
COMPRESSION = {"compression": "gzip", "compression_opts": 1, "shuffle": True}
"""HDF5 filters of the time series: byte shuffle, then deflate level 1 (the fastest level; the
samples' low mantissa bytes are noise, so higher levels save only a per cent or two)."""
PRECISIONS = {"single": np.float32, "double": np.float64}


@dataclass(frozen=True)
class Variable:
    """One variable of the dataset.

    ``source`` is the :class:`~tbmdyn.analysis.response_data.ResponseResult` attribute it is
    read from (``None`` there: the variable is left out; ``"links"``: the link loads' forces);
    ``dims`` its dimensions; ``kind`` ``"translation"``/``"rotation"`` restricts it to those
    DOFs (``"force"``/``"moment"`` to those cutterhead loads or link loads), ``None`` keeps every
    column; ``compress`` stores it compressed in the
    chosen precision (time series), else as 64-bit floats.
    """

    name: str
    source: str
    dims: tuple[str, ...]
    units: str
    long_name: str
    kind: str | None = None
    standard_name: str | None = None
    compress: bool = True


VARIABLES: tuple[Variable, ...] = (
    Variable("translation", "displacement", ("time", "dof"), "m",
             "total displacement (static + vibration) of the translational DOFs", "translation"),
    Variable("rotation", "displacement", ("time", "dof"), "rad",
             "total angle (static + vibration) of the rotational DOFs, relative to the rigid rotation at the "
             "set speed", "rotation"),
    Variable("translational_velocity", "velocity", ("time", "dof"), "m s-1",
             "velocity of the translational DOFs", "translation"),
    Variable("angular_velocity", "velocity", ("time", "dof"), "rad s-1",
             "angular velocity of the rotational DOFs, relative to the set speed", "rotation"),
    Variable("translational_acceleration", "acceleration", ("time", "dof"), "m s-2",
             "acceleration of the translational DOFs", "translation"),
    Variable("angular_acceleration", "acceleration", ("time", "dof"), "rad s-2",
             "angular acceleration of the rotational DOFs", "rotation"),
    Variable("static_translation", "static", ("dof",), "m",
             "static displacement the motion was integrated about (translational DOFs)", "translation",
             compress=False),
    Variable("static_rotation", "static", ("dof",), "rad",
             "static angle the motion was integrated about (rotational DOFs)", "rotation", compress=False),
    Variable("generalized_force", "force", ("time", "dof"), "N",
             "generalized force on the translational DOFs", "translation"),
    Variable("generalized_moment", "force", ("time", "dof"), "N m",
             "generalized moment on the rotational DOFs", "rotation"),
    Variable("cutting_force", "loads", ("time", "load"), "N",
             "resultant cutting forces on the cutterhead (F_L thrust, F_X, F_Y radial)", "force"),
    Variable("cutting_moment", "loads", ("time", "load"), "N m",
             "resultant cutting moments on the cutterhead (T_L load torque, M_X, M_Y overturning)", "moment"),
    Variable("link_force", "links", ("time", "link"), "N",
             "internal load of the links that carry a force (meshes, bearings, joints, cylinders, grippers)",
             "force"),
    Variable("link_moment", "links", ("time", "link"), "N m",
             "internal load of the links that carry a moment (motor shafts, tilting moments)", "moment"),
)
"""Every data variable of the dataset, in file order (docs/formats.md, section 7.1)."""

LEGACY_VARIABLES = (("displacement", "displacement", ("time", "dof"), "m or rad"),
                    ("velocity", "velocity", ("time", "dof"), "m/s or rad/s"),
                    ("static", "static", ("dof",), "m or rad"),
                    ("loads", "loads", ("time", "load"), "N or N*m"),
                    ("force", "force", ("time", "dof"), "N or N*m"))
"""The version-1 variables (mixed units, not CF), written only with ``legacy=True`` (deprecated)."""

COORDINATES = {
    "time": {"units": "s", "standard_name": "time", "long_name": "machine time", "axis": "T"},
    "dof": {"long_name": "degree of freedom (BODY.DIRECTION)"},
    "body": {"long_name": "body of the degree of freedom"},
    "direction": {"long_name": "direction of the degree of freedom (x y z rx ry rz tau mu h v)"},
    "load": {"long_name": "cutterhead load (F_L T_L M_X M_Y F_X F_Y)"},
    "link": {"long_name": "internal link load (mesh3, shaft5, bearing.axial, ...)"},
    "link_units": {"long_name": "unit of each internal link load (N or N m)"},
}


COORDINATE_DIMS = {"time": ("time",), "load": ("load",), "link": ("link",), "link_units": ("link",)}
"""The dimension of each coordinate variable that is not along ``dof``."""


def _mask(kind: str | None, labels: tuple[str, ...] | list[str], dim: str) -> np.ndarray | None:
    """Columns a variable of ``kind`` along ``dim`` is defined on (``None``: all)."""
    if kind is None:
        return None
    if kind in ("translation", "rotation"):
        return np.array([is_rotation(lb) == (kind == "rotation") for lb in labels])
    unit = (lambda name: link_load_unit(name)) if dim == "link" else (lambda name: LOAD_UNITS[name])
    return np.array([(unit(name) == "N") == (kind == "force") for name in labels])


def _columns(result, var: Variable) -> tuple[np.ndarray, np.ndarray | None] | None:
    dim = var.dims[-1]
    if var.source == "links":
        links = getattr(result, "links", None)
        if links is None:
            return None
        values, labels = links.forces, links.names
    else:
        values = getattr(result, var.source, None)
        if values is None:
            return None
        labels = result.dofs if dim == "dof" else LOAD_NAMES
    return np.asarray(values), _mask(var.kind, labels, dim)


def _link_names(result) -> list[str] | None:
    links = getattr(result, "links", None)
    return None if links is None else list(links.names)


def global_attrs(result) -> dict[str, Any]:
    """The dataset's global attributes: the CF ones, then the run's own (``result.attrs``)."""
    from tbmdyn import __version__

    return {"Conventions": CF_CONVENTIONS, "title": "tbmdyn time response",
            "source": f"tbmdyn {__version__} (Newmark time response)", "tbmdyn_dataset": DATASET_VERSION,
            **dict(result.attrs)}


def _attrs(var: Variable) -> dict[str, str]:
    out = {"units": var.units, "long_name": var.long_name}
    if var.standard_name:
        out["standard_name"] = var.standard_name
    if "dof" in var.dims:
        out["coordinates"] = "body direction"
    return out


def dataset_of(result, *, legacy: bool = False):
    """The dataset of ``result`` as an :class:`xarray.Dataset` (64-bit), with ``body`` and
    ``direction`` indexed so ``ds.sel(body="center")`` works; ``legacy`` adds the version-1
    mixed-unit variables."""
    import xarray as xr

    data = {}
    for var in VARIABLES:
        cols = _columns(result, var)
        if cols is None:
            continue
        values, mask = cols
        if mask is not None:
            values = np.where(mask, values, np.nan)
        attrs = _attrs(var)
        attrs.pop("coordinates", None)
        data[var.name] = (var.dims, values, attrs)
    if legacy:
        for name, source, dims, units in LEGACY_VARIABLES:
            if getattr(result, source) is not None:
                data[name] = (dims, getattr(result, source), {"units": units, "comment": "deprecated"})
    labels = list(result.dofs)
    coords = {"time": ("time", result.time, COORDINATES["time"]),
              "dof": ("dof", labels, COORDINATES["dof"]),
              "body": ("dof", [body_of(lb) for lb in labels], COORDINATES["body"]),
              "direction": ("dof", [direction_of(lb) for lb in labels], COORDINATES["direction"]),
              "load": ("load", list(LOAD_NAMES), COORDINATES["load"])}
    names = _link_names(result)
    if names is not None:
        coords["link"] = ("link", names, COORDINATES["link"])
        coords["link_units"] = ("link", [link_load_unit(n) for n in names], COORDINATES["link_units"])
    ds = xr.Dataset(data, coords=coords, attrs=global_attrs(result))
    return with_indexes(ds)


def with_indexes(ds):
    """``ds`` with ``body`` and ``direction`` indexed (select one per call: ``ds.sel(body=...)``,
    then ``.sel(direction=...)``)."""
    for name in ("body", "direction"):
        if name in ds.coords and name not in ds.xindexes:
            ds = ds.set_xindex(name)
    return ds


def write_netcdf(result, target, *, precision: str = "single", legacy: bool = False) -> None:
    """Write the dataset of ``result`` to ``target`` (a path or a binary file object) with h5netcdf.

    Written with h5netcdf directly: the same file xarray would write, without paying xarray's
    import (about a second) in every ``tbmdyn simulate``.
    """
    import h5netcdf
    import h5py

    if precision not in PRECISIONS:
        raise InputError(f"must be 'single' or 'double', got {precision!r}", key="precision")
    dtype = PRECISIONS[precision]
    n_time, labels = len(result.time), list(result.dofs)
    rows = max(1, min(n_time, CHUNK_ROWS))
    strings = h5py.string_dtype()
    workers = max(1, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))
    with h5netcdf.File(target, "w") as f, ThreadPoolExecutor(max_workers=workers) as pool:
        f.dimensions = {"time": n_time, "dof": len(labels), "load": len(LOAD_NAMES)}
        coordinates = [("time", np.asarray(result.time, dtype=np.float64)),
                       ("dof", labels), ("body", [body_of(lb) for lb in labels]),
                       ("direction", [direction_of(lb) for lb in labels]), ("load", list(LOAD_NAMES))]
        names = _link_names(result)
        if names is not None:
            f.dimensions["link"] = len(names)
            coordinates += [("link", names), ("link_units", [link_load_unit(n) for n in names])]
        for name, values in coordinates:
            dims = COORDINATE_DIMS.get(name, ("dof",))
            if name == "time":
                v = f.create_variable(name, dims, data=values)
            else:
                v = f.create_variable(name, dims, dtype=strings, data=np.array(values, dtype=object))
            v.attrs.update(COORDINATES[name])
        for var in VARIABLES:
            cols = _columns(result, var)
            if cols is None:
                continue
            values, mask = cols
            _write_masked(f, var.name, var.dims, values, mask, dtype if var.compress else np.float64,
                          rows if var.compress else None, _attrs(var), pool)
        if legacy:
            for name, source, dims, units in LEGACY_VARIABLES:
                values = getattr(result, source)
                if values is not None:
                    _write_masked(f, name, dims, np.asarray(values), None, np.float64,
                                  rows if len(dims) == 2 else None, {"units": units, "comment": "deprecated"}, pool)
        for key, value in global_attrs(result).items():
            f.attrs[key] = value


def _write_masked(f, name: str, dims: tuple[str, ...], values: np.ndarray, mask: np.ndarray | None, dtype,
                  rows: int | None, attrs: dict[str, str], pool: ThreadPoolExecutor) -> None:
    """One variable; the columns outside ``mask`` are never written (missing, no storage)."""
    kw: dict[str, Any] = {}
    if rows is not None and len(dims) == 2:
        kw = {"chunks": (rows, 1), **COMPRESSION}
    v = f.create_variable(name, dims, dtype=dtype, fillvalue=dtype(np.nan), **kw)
    cols = np.arange(values.shape[-1]) if mask is None else np.flatnonzero(mask)
    if kw:
        _write_chunks(v._h5ds, values, cols, dtype, rows, pool)
    elif len(dims) == 1:
        if len(cols):  # the defined elements in one selection (the others keep the fill value)
            v._h5ds[cols.tolist()] = np.asarray(values, dtype=dtype)[cols]
    else:
        for j in cols:
            v[:, j] = values[:, j].astype(dtype)
    v.attrs.update(attrs)


def deflate_function() -> Callable[[bytes, int], bytes]:
    """The zlib-format deflate the chunks are compressed with: ISA-L's (:func:`isal.isal_zlib.compress`)
    when :mod:`isal` is installed, else :func:`zlib.compress`. Both write standard zlib streams
    (any inflate reads them back to the same bytes); only the compressed sizes differ."""
    try:
        from isal import isal_zlib
    except ImportError:  # a platform without isal's wheels: the standard library's deflate
        return zlib.compress
    return isal_zlib.compress


COLUMN_BATCH = 8
"""Columns converted and compressed together (memory stays bounded: two batches at a time)."""


def _shuffled_chunks(values: np.ndarray, cols: np.ndarray, dtype, rows: int) -> np.ndarray:
    """``values[:, cols]`` in ``dtype``, cut into chunks of ``rows`` samples per column (the last
    padded with the fill value NaN, as HDF5 pads it) and byte-shuffled as HDF5's shuffle filter
    does: ``(len(cols), n_chunks, itemsize, rows)`` bytes, each ``[k, c]`` one chunk's filter
    input. The columns are gathered by blocks of rows (a strided read per column is several
    times slower) and the bytes of all chunks shuffled in one transposing copy."""
    n = values.shape[0]
    n_chunks = -(-n // rows)
    block = np.empty((len(cols), n_chunks * rows), dtype)
    block[:, n:] = np.nan
    for r0 in range(0, n, 1024):
        r1 = min(n, r0 + 1024)
        block[:, r0:r1] = values[r0:r1, cols].T
    size = block.itemsize
    return block.view(np.uint8).reshape(len(cols), n_chunks, rows, size).transpose(0, 1, 3, 2).copy()


def _write_chunks(dataset, values: np.ndarray, cols: np.ndarray, dtype, rows: int, pool: ThreadPoolExecutor) -> None:
    """Columns ``cols`` of ``values`` into the chunked, compressed ``dataset`` (chunks of ``rows``
    samples of one column): the chunks shuffled here (:func:`_shuffled_chunks`) and deflated
    several at once in the threads of ``pool`` (the next batch of columns is prepared while this
    one is stored), and stored as they are (``write_direct_chunk``): the chunks HDF5 would have
    written with the same deflate."""
    dsid = dataset.id
    deflate = deflate_function()
    level = COMPRESSION["compression_opts"]

    def submit(batch: np.ndarray) -> list:
        shuffled = _shuffled_chunks(values, batch, dtype, rows)
        return [((c * rows, int(j)), pool.submit(deflate, shuffled[k, c], level))
                for k, j in enumerate(batch) for c in range(shuffled.shape[1])]

    batches = [cols[i:i + COLUMN_BATCH] for i in range(0, len(cols), COLUMN_BATCH)]
    ahead = submit(batches[0]) if batches else []
    for k in range(len(batches)):
        jobs, ahead = ahead, (submit(batches[k + 1]) if k + 1 < len(batches) else [])
        for offset, job in jobs:
            dsid.write_direct_chunk(offset, job.result(), filter_mask=0)


def open_dataset(path):
    """Read a dataset ``tbmdyn simulate`` wrote as an :class:`xarray.Dataset`, with ``body`` and
    ``direction`` indexed so ``ds.sel(body="center")`` works.

    Parameters
    ----------
    path : str or path-like
        A NetCDF file written by ``tbmdyn simulate`` (or :meth:`ResponseResult.to_netcdf`).

    Returns
    -------
    xarray.Dataset
        Loaded into memory (the file is closed).

    Examples
    --------
    >>> import tbmdyn
    >>> res = tbmdyn.simulate(tbmdyn.load_machine(), duration=0.05)
    >>> path = getfixture("tmp_path") / "run.nc"
    >>> res.to_netcdf(path)
    >>> ds = tbmdyn.open_dataset(path)
    >>> ds.attrs["Conventions"], ds.translation.attrs["units"], ds.rotation.attrs["units"]
    ('CF-1.10', 'm', 'rad')
    >>> [str(d) for d in ds.sel(body="center").dof.values]
    ['center.x', 'center.y', 'center.z', 'center.rx', 'center.ry', 'center.rz']
    """
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return with_indexes(ds.load())


def read_arrays(ds) -> dict[str, Any]:
    """The arrays of a :class:`~tbmdyn.analysis.response_data.ResponseResult` from a dataset of
    either version (2: the CF variables merged again; 1: the mixed-unit ones)."""
    dofs = tuple(str(d) for d in ds["dof"].values)
    out: dict[str, Any] = {"time": np.asarray(ds["time"].values, dtype=np.float64), "dofs": dofs}

    def merged(names: tuple[str, str]) -> np.ndarray | None:
        present = [ds[n].values for n in names if n in ds]
        if not present:
            return None
        total = np.zeros_like(present[0], dtype=np.float64)
        for values in present:
            total = np.where(np.isnan(values), total, values)
        return total

    pairs: dict[str, Callable[[], np.ndarray | None]] = {
        "displacement": lambda: merged(("translation", "rotation")),
        "velocity": lambda: merged(("translational_velocity", "angular_velocity")),
        "static": lambda: merged(("static_translation", "static_rotation")),
        "loads": lambda: merged(("cutting_force", "cutting_moment")),
        "force": lambda: merged(("generalized_force", "generalized_moment")),
        "acceleration": lambda: merged(("translational_acceleration", "angular_acceleration")),
    }
    for key, compute in pairs.items():
        value = compute()
        if value is None and key in ds:  # version 1
            value = np.asarray(ds[key].values, dtype=np.float64)
        if value is None and key not in ("force", "acceleration"):
            raise InputError(f"not a tbmdyn time-response dataset (no {key})", key="path")
        out[key] = value
    drop = {"Conventions", "title", "source", "tbmdyn_dataset"}
    out["attrs"] = {k: v for k, v in ds.attrs.items() if k not in drop}
    return out


def read_links(ds):
    """The link loads of a dataset (:class:`~tbmdyn.analysis.link_data.LinkHistory`, without
    full-rate statistics), or None when none were saved."""
    from tbmdyn.analysis.link_data import LinkHistory

    if "link" not in ds.coords:
        return None
    names = tuple(str(n) for n in ds["link"].values)
    present = [ds[n].values for n in ("link_force", "link_moment") if n in ds]
    forces = np.zeros((ds.sizes["time"], len(names)))
    for values in present:
        forces = np.where(np.isnan(values), forces, values)
    return LinkHistory(names, tuple(link_load_unit(n) for n in names), forces, np.zeros(len(names)))


def read_response(path: str | Path, *, key: str = "response"):
    """The response in the dataset at ``path`` (either dataset version) and the machine that made
    it (its ``config_toml`` attribute), for analyses of saved runs (``tbmdyn life``). The link
    loads, if saved, come without full-rate statistics: their summaries use the output samples.

    Raises InputError (``key``) for a file that is missing or not a simulate dataset.
    """
    from tbmdyn.analysis.response_data import ResponseResult
    from tbmdyn.machine.loader import validate_machine

    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", source=str(path), key=key)
    try:
        ds = open_dataset(path)
        res = ResponseResult(**read_arrays(ds))
        res.links = read_links(ds)
    except InputError as exc:
        raise InputError(f"not a tbmdyn simulate dataset ({exc.reason})",
                         source=str(path), key=key) from None
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"not a tbmdyn simulate dataset ({exc})", source=str(path), key=key) from None
    text = res.attrs.get("config_toml")
    if not isinstance(text, str):
        raise InputError("the dataset does not record its machine (config_toml)", source=str(path), key=key)
    return res, validate_machine(tomllib.loads(text), source=str(path))
