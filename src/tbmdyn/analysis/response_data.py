"""The result of a time response: time histories of every DOF, the loads behind them, their
summaries, spectra, figures and files (docs/formats.md, the simulate dataset).

pandas is imported where a frame is made: ``tbmdyn simulate`` prints its summary from
:class:`SummaryTable` (plain arrays) and never loads it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tbmdyn.analysis.link_data import LinkHistory
from tbmdyn.analysis.newmark import BlockStats
from tbmdyn.errors import InputError

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

from tbmdyn.display import ResultDisplay, fmt
from tbmdyn.model.labels import (
    LOAD_NAMES,
    bodies_of,
    display_unit,
    dofs_of,
    parse_label,
    radial_dofs,
    si_unit,
)

__all__ = ["IN_MEMORY_NETCDF_BYTES", "ResponseResult", "SummaryTable"]

IN_MEMORY_NETCDF_BYTES = 256 * 1024**2
"""A NetCDF file up to this size is built in memory and written in one go (a full disk is then a
clean error, never a crash inside HDF5); larger ones are written by HDF5 after a free-space check."""

STAT_COLUMNS = ("mean", "rms", "p2p", "max_abs")
"""The columns of a displacement summary: mean, RMS about the mean, peak-to-peak, max |x|."""


@dataclass(frozen=True)
class SummaryTable:
    """A per-body summary as plain arrays (what :meth:`ResponseResult.body_summary` shows as a frame).

    ``labels`` are ``BODY.COMPONENT`` (``center.z``, ``pinion3.radial``), ``columns`` the
    :data:`STAT_COLUMNS` arrays in the row order of ``labels``, ``units`` each row's unit
    (m, rad; mm, mrad with ``units="display"``).

    Examples
    --------
    >>> import tbmdyn
    >>> table = tbmdyn.simulate(tbmdyn.load_machine(), duration=0.2).body_summary_table(units="display")
    >>> body, component, values, unit = next(table.rows())
    >>> body, component, unit, sorted(values)
    ('split1', 'tau', 'mm', ['max_abs', 'mean', 'p2p', 'rms'])
    """

    labels: tuple[str, ...]
    columns: dict[str, np.ndarray]
    units: tuple[str, ...]

    def rows(self):
        """``(body, component, {column: value}, unit)`` per row, in order."""
        for i, label in enumerate(self.labels):
            body, component = parse_label(label)
            yield body, component, {c: float(self.columns[c][i]) for c in STAT_COLUMNS}, self.units[i]

    def to_pandas(self) -> pd.DataFrame:
        """The frame of :meth:`ResponseResult.body_summary`: index (body, component), the
        :data:`STAT_COLUMNS` and ``unit``."""
        import pandas as pd

        frame = pd.DataFrame({c: self.columns[c] for c in STAT_COLUMNS})
        frame["unit"] = list(self.units)
        parts = [parse_label(lb) for lb in self.labels]
        frame.index = pd.MultiIndex.from_arrays([[b for b, _ in parts], [c for _, c in parts]],
                                                names=["body", "component"])
        return frame


@dataclass(repr=False)
class ResponseResult(ResultDisplay):
    """Time histories of every DOF, the loads behind them and their summary.

    ``displacement``/``velocity`` (n_out, n) in m, rad (and per s); ``loads`` (n_out, 6) the
    paper's F_L, T_L, M_X, M_Y, F_X, F_Y (N, N*m); ``force`` (n_out, n) the generalized force
    when saved. ``static`` is the equilibrium the motion was integrated about.

    Examples
    --------
    >>> import tbmdyn
    >>> res = tbmdyn.simulate(tbmdyn.load_machine(), duration=0.05, seed=2)
    >>> res
    ResponseResult(duration_s=0.05, samples=51, dofs=64, seed=2, forces=False)
    >>> res.select("center").columns.tolist()[:3]
    ['center.x', 'center.y', 'center.z']
    """

    time: np.ndarray
    dofs: tuple[str, ...]
    displacement: np.ndarray
    velocity: np.ndarray
    loads: np.ndarray
    static: np.ndarray
    force: np.ndarray | None
    attrs: dict[str, Any] = field(default_factory=dict)
    block_stats: BlockStats | None = field(default=None, repr=False)
    acceleration: np.ndarray | None = field(default=None, repr=False)
    """(n_out, n) m/s^2 or rad/s^2 when saved (thinned or filtered as the displacement)."""
    links: LinkHistory | None = field(default=None, repr=False)
    """The named link loads when saved (:class:`~tbmdyn.analysis.link_data.LinkHistory`)."""

    def link_summary(self, transient: float | None = None) -> pd.DataFrame:
        """Per saved link load: mean, RMS about the mean, min, max (N, N*m) of every step after
        the transient (full rate); InputError when no link loads were saved."""
        if self.links is None:
            raise InputError("no link loads were saved: simulate with save_links", key="save_links")
        return self.links.summary(self.window(transient).start)

    def _display_items(self) -> list[tuple[str, str]]:
        span = float(self.time[-1] - self.time[0]) if len(self.time) else 0.0
        return [("duration_s", fmt(span)), ("samples", str(len(self.time))), ("dofs", str(len(self.dofs))),
                ("seed", str(self.attrs.get("seed", ""))), ("forces", str(self.force is not None))]

    @property
    def sample_interval(self) -> float:
        """Time between output samples, s (NaN with one sample)."""
        return float(self.time[1] - self.time[0]) if len(self.time) > 1 else math.nan

    def default_transient(self) -> float:
        """Window skipped by default: 10 % of the record, at most 1 s."""
        return min(1.0, 0.1 * float(self.time[-1] - self.time[0]))

    def window(self, transient: float | None = None) -> slice:
        """The output samples after ``transient`` seconds (default :meth:`default_transient`)."""
        skip = self.default_transient() if transient is None else transient
        start = int(np.searchsorted(self.time, self.time[0] + skip - 1e-12))
        if start >= len(self.time) - 1:
            raise InputError(f"transient {skip:g} s leaves no samples of the {self.time[-1]:g} s record",
                             key="transient")
        return slice(start, None)

    def index(self, label: str) -> int:
        """Column of DOF ``label`` in the arrays; KeyError for an unknown label."""
        try:
            return self.dofs.index(label)
        except ValueError:
            raise KeyError(f"no DOF {label!r}") from None

    def select(self, labels: str | Sequence[str]) -> pd.DataFrame:
        """Displacement time histories of ``labels`` (a label, a list, or a body name)."""
        import pandas as pd

        if isinstance(labels, str):
            labels = [labels] if labels in self.dofs else dofs_of(labels, self.dofs)
        cols = [self.index(lb) for lb in labels]
        return pd.DataFrame(self.displacement[:, cols], index=pd.Index(self.time, name="time_s"),
                            columns=list(labels))

    def loads_frame(self) -> pd.DataFrame:
        """The cutting loads F_L, T_L, M_X, M_Y, F_X, F_Y (N, N*m) over time (s)."""
        import pandas as pd

        return pd.DataFrame(self.loads, index=pd.Index(self.time, name="time_s"), columns=list(LOAD_NAMES))

    def summary(self, transient: float | None = None) -> pd.DataFrame:
        """Per DOF: mean, RMS about the mean, peak-to-peak, max |x| (SI: m or rad).

        From every integration step after the transient (the full-rate statistics the kernel
        accumulates, docs/model.md §9), not from the kept output samples; a result without them
        (e.g. read back from a file) uses the samples.
        """
        import pandas as pd

        return pd.DataFrame(self.summary_columns(transient), index=pd.Index(list(self.dofs), name="dof"))

    def summary_columns(self, transient: float | None = None) -> dict[str, np.ndarray]:
        """:meth:`summary`'s columns as arrays (no pandas): ``mean``, ``rms``, ``p2p``, ``max_abs``,
        each ``(n,)`` in the order of :attr:`dofs`, SI; the same numbers as :meth:`summary`."""
        window = self.window(transient)
        if self.block_stats is None:
            return _stat_columns(self.displacement[window])
        _, mean, rms, lo, hi = self.block_stats.window(window.start)
        lo, hi = self.static + lo, self.static + hi
        return {"mean": self.static + mean, "rms": rms, "p2p": hi - lo, "max_abs": np.maximum(np.abs(lo), np.abs(hi))}

    def body_summary(self, transient: float | None = None, *, units: str = "SI") -> pd.DataFrame:
        """Per body and component, with the radial magnitude of each body that has radial DOFs
        (:func:`tbmdyn.model.labels.radial_dofs`: ``sqrt(x^2 + y^2)``, a pinion's
        ``sqrt(h^2 + v^2)``, a split's ``|mu|``).

        Parameters
        ----------
        transient : float, optional
            Seconds skipped (default :meth:`default_transient`).
        units : {"SI", "display"}
            ``"SI"``: m and rad (the default, as everywhere in the API); ``"display"``: mm and
            mrad, as the printed tables show them. The ``unit`` column names each row's unit.

        Examples
        --------
        >>> import tbmdyn
        >>> res = tbmdyn.simulate(tbmdyn.load_machine(), duration=0.2)
        >>> si, shown = res.body_summary(), res.body_summary(units="display")
        >>> si.loc[("center", "rz"), "unit"], shown.loc[("center", "rz"), "unit"]
        ('rad', 'mrad')
        >>> bool(abs(shown.loc[("center", "z"), "rms"] - 1e3 * si.loc[("center", "z"), "rms"]) < 1e-12)
        True
        """
        return self.body_summary_table(transient, units=units).to_pandas()

    def body_summary_table(self, transient: float | None = None, *, units: str = "SI") -> SummaryTable:
        """:meth:`body_summary` as a :class:`SummaryTable` of plain arrays (no pandas): the same
        rows, numbers and units (``units``: ``"SI"``, m and rad, or ``"display"``, mm and mrad).

        Examples
        --------
        >>> import tbmdyn
        >>> res = tbmdyn.simulate(tbmdyn.load_machine(), duration=0.05)
        >>> table = res.body_summary_table()
        >>> i = table.labels.index("center.z")
        >>> bool(table.columns["rms"][i] == res.body_summary().loc[("center", "z"), "rms"]), table.units[i]
        (True, 'm')
        """
        if units not in ("SI", "display"):
            raise InputError(f"must be 'SI' or 'display', got {units!r}", key="units")
        x = self.displacement[self.window(transient)]
        cols, labels = [], list(self.dofs)
        for body, idx in _radial_columns(self.dofs).items():
            cols.append(np.sqrt((x[:, idx] ** 2).sum(axis=1))[:, None])
            labels.append(f"{body}.radial")
        columns = self.summary_columns(transient)
        if cols:
            radial = _stat_columns(np.hstack(cols))
            columns = {c: np.concatenate([columns[c], radial[c]]) for c in STAT_COLUMNS}
        if units == "display":
            scales, names = zip(*(display_unit(lb) for lb in labels), strict=True)
            columns = {c: columns[c] * np.array(scales) for c in STAT_COLUMNS}
        else:
            names = tuple(si_unit(lb) for lb in labels)
        return SummaryTable(tuple(labels), columns, tuple(names))

    def spectrum(self, label: str, transient: float | None = None, nperseg: int | None = None
                 ) -> pd.Series:
        """Welch power spectral density of a DOF's displacement over frequency (Hz): m^2/Hz for a
        translation, rad^2/Hz for a rotation (:func:`tbmdyn.model.labels.si_unit` of the label)."""
        import pandas as pd
        from scipy.signal import welch

        x = self.displacement[self.window(transient), self.index(label)]
        fs = 1.0 / self.sample_interval
        seg = nperseg or min(len(x), max(256, int(4 * fs)))
        f, p = welch(x - x.mean(), fs=fs, nperseg=seg)
        return pd.Series(p, index=pd.Index(f, name="frequency_hz"), name=label)

    def spectra_frame(self, transient: float | None = None) -> pd.DataFrame:
        """:meth:`spectrum` of every DOF: columns the DOF labels, index the frequency (Hz)."""
        import pandas as pd

        spectra = [self.spectrum(label, transient) for label in self.dofs]
        return pd.DataFrame({s.name: s.to_numpy() for s in spectra}, index=spectra[0].index)

    def plot(self, kind: str = "time", *, dofs: Sequence[str] | None = None,
             mesh_frequency_hz: float | None = None, f_max: float = 120.0) -> Figure:
        """Draw the response as a :class:`matplotlib.figure.Figure` (no pyplot, no GUI needed).

        Parameters
        ----------
        kind : {"time", "loads", "spectra"}
            ``"time"``: the displacement of every DOF over time, one panel per DOF (mm; rotations
            in mrad); ``"loads"``: the six cutterhead loads over time (kN, kN·m); ``"spectra"``:
            the Welch PSD of every DOF after the transient, one panel per body.
        dofs : sequence of str, optional
            ``"time"`` only: the DOF labels to draw (default all, in model order).
        mesh_frequency_hz : float, optional
            ``"spectra"`` only: mark the gear mesh frequency and its harmonics (dotted).
        f_max : float
            ``"spectra"`` only: the highest frequency shown, Hz.

        Returns
        -------
        matplotlib.figure.Figure
            One axes per DOF (``"time"``), per load (``"loads"``) or per body (``"spectra"``);
            unused panels of the grid are hidden.

        Examples
        --------
        >>> from tbmdyn import api
        >>> sim = api.simulate(api.load_machine(None), duration=0.5)
        >>> fig = sim.plot("time", dofs=["center.z", "center.rz"])
        >>> [ax.get_title(loc="left") for ax in fig.axes if ax.get_visible()]
        ['center.z (mm)', 'center.rz (mrad)']
        >>> fig = sim.plot("loads")
        >>> fig.axes[0].get_ylabel()
        'kN'
        """
        from tbmdyn.analysis.figures import response as figures

        if kind == "time":
            return figures.plot_time_histories(self, dofs)
        if kind == "loads":
            return figures.plot_loads(self)
        if kind == "spectra":
            return figures.plot_spectra(self, mesh_frequency_hz, f_max)
        raise ValueError(f"kind must be 'time', 'loads' or 'spectra', got {kind!r}")

    def to_xarray(self, *, legacy: bool = False):
        """The dataset ``tbmdyn simulate`` writes (docs/formats.md, section 7.1), as an
        :class:`xarray.Dataset` in 64-bit floats.

        CF-1.10: translations (m) and rotations (rad) in separate variables on the ``dof``
        dimension (``translation``, ``rotation``, their velocities, the static state), the loads
        as ``cutting_force`` (N) and ``cutting_moment`` (N m); ``body`` and ``direction`` are
        indexed coordinates along ``dof``. ``legacy=True`` adds the deprecated mixed-unit
        variables ``displacement``, ``velocity``, ``static``, ``loads`` (and ``force``).

        Examples
        --------
        >>> import tbmdyn
        >>> ds = tbmdyn.simulate(tbmdyn.load_machine(), duration=0.05).to_xarray()
        >>> ds.sel(body="center").sel(direction="z").translation.dims
        ('time',)
        >>> bool(ds.translation.sel(dof="center.rz").isnull().all())  # a rotation: in ``rotation``
        True
        """
        from tbmdyn.analysis.response_file import dataset_of

        return dataset_of(self, legacy=legacy)

    def to_netcdf(self, path, *, precision: str = "single", legacy: bool = False) -> None:
        """Write the dataset of :meth:`to_xarray` as NetCDF4 (h5netcdf, CF-1.10), atomically.

        Parameters
        ----------
        path : str or path-like
            The file to write (replaced atomically).
        precision : {"single", "double"}
            Floating-point width of the time series (32-bit: 7 significant digits, about a third
            of the size; the static state and time are always 64-bit).
        legacy : bool
            Also write the deprecated mixed-unit variables of dataset version 1.

        Examples
        --------
        >>> import tbmdyn
        >>> res = tbmdyn.simulate(tbmdyn.load_machine(), duration=0.05)
        >>> path = getfixture("tmp_path") / "run.nc"
        >>> res.to_netcdf(path, precision="double")
        >>> back = tbmdyn.ResponseResult.from_netcdf(path)
        >>> bool((back.displacement == res.displacement).all())
        True
        """
        import io

        from tbmdyn.analysis.response_file import write_netcdf
        from tbmdyn.files import atomic_path, check_free_space, deferred_signals

        size = self.netcdf_bytes()
        check_free_space(path, size)
        with atomic_path(path) as tmp, deferred_signals():
            if size <= IN_MEMORY_NETCDF_BYTES:  # built in memory, then one plain write: a full disk is an OSError
                buffer = io.BytesIO()
                write_netcdf(self, buffer, precision=precision, legacy=legacy)
                with open(tmp, "wb") as fh:
                    fh.write(buffer.getbuffer())
                    fh.flush()
                    os.fsync(fh.fileno())
            else:
                write_netcdf(self, tmp, precision=precision, legacy=legacy)

    @classmethod
    def from_netcdf(cls, path) -> ResponseResult:
        """Read a dataset ``tbmdyn simulate`` wrote (either dataset version) back as a result.

        The arrays are those of the file (64-bit; a single-precision file gives its 7 digits);
        the full-rate statistics are not in the file, so :meth:`summary` uses the samples.
        See :meth:`to_netcdf` for an example.
        """
        from tbmdyn.analysis.response_file import open_dataset, read_arrays, read_links

        ds = open_dataset(path)
        result = cls(**read_arrays(ds))
        result.links = read_links(ds)
        return result

    def netcdf_bytes(self) -> int:
        """At most the size of the NetCDF file :meth:`to_netcdf` writes (uncompressed, 64-bit), bytes."""
        arrays = 2 + (self.force is not None) + (self.acceleration is not None)
        n_links = 0 if self.links is None else len(self.links.names)
        return int(len(self.time) * (len(self.dofs) * arrays + n_links + len(LOAD_NAMES) + 1) * 8 + 64 * 1024)


def _stat_columns(x: np.ndarray) -> dict[str, np.ndarray]:
    """Mean, RMS about the mean, peak-to-peak and max |x| of each column of the samples ``x``."""
    mean = x.mean(axis=0)
    return {"mean": mean, "rms": np.sqrt(((x - mean) ** 2).mean(axis=0)),
            "p2p": x.max(axis=0) - x.min(axis=0), "max_abs": np.abs(x).max(axis=0)}


def _radial_columns(dofs: Sequence[str]) -> dict[str, list[int]]:
    """Matrix columns of each body's radial DOFs, for the bodies that have them."""
    out = {}
    for body in bodies_of(dofs):
        radial = radial_dofs(body, dofs)
        if radial:
            out[body] = [dofs.index(label) for label in radial]
    return out
