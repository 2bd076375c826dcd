"""Time response of a machine (docs/model.md §7-§9): loads, drive control, mesh, Newmark, summary.

The motion is integrated about the static equilibrium ``x_s`` under the mean loads, so the large
static offset costs no digits: ``x = x_s + y``. The speed controller of each motor,
``T_m = T_m0 - c_e dtheta_m/dt - k_e theta_m`` (docs/model.md §7), is linear in the state and enters
exactly as a spring ``k_e`` and dashpot ``c_e`` from each motor to ground; ``T_m0`` balances the
mean load torque, so the rigid rotation does not drift. Rotational DOFs are vibration angles
relative to the rigid rotation at the set speed.

Results hold the total displacement ``x_s + y`` (m, rad) at the output steps. Machines with the
same loads (:func:`load_signature`: e.g. the points of a sweep over masses or stiffnesses) can be
integrated together by :func:`simulate_models`: the loads are generated once, the motions advance
in one batched kernel, and the results equal separate :func:`simulate_model` runs bitwise.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from tbmdyn.analysis.forcing import generalized_load
from tbmdyn.analysis.newmark import BlockStats, MeshVariation, NonFiniteResponse, integrate, integrate_batch
from tbmdyn.errors import InputError
from tbmdyn.model.labels import LOAD_NAMES, bodies_of, display_unit, dofs_of, motor_dofs, parse_label, radial_dofs
from tbmdyn.model.system import strain_energy_damping
from tbmdyn.model.tbm import TBMModel

if TYPE_CHECKING:
    from matplotlib.figure import Figure

STEPS_PER_MESH_PERIOD = 20
"""The coarsest step accepted without ``force_dt``: 20 steps per mesh period resolve the
rectangular stiffness wave's switching (its shortest plateau is (2 - contact ratio) periods)."""

IN_MEMORY_NETCDF_BYTES = 256 * 1024**2
"""A NetCDF file up to this size is built in memory and written in one go (a full disk is then a
clean error, never a crash inside HDF5); larger ones are written by HDF5 after a free-space check."""
MAX_OUTPUT_BYTES = 4 * 1024**3
"""Largest output kept in memory; beyond it, decimate with ``output_every``."""


@dataclass(frozen=True)
class DriveControl:
    """Per-motor speed-loop gains (N*m/rad, N*m*s/rad) and the balancing mean torque (N*m)."""

    stiffness: float
    damping: float
    mean_torque: float
    motor_dofs: tuple[int, ...]


def motor_indices(tbm: TBMModel) -> tuple[int, ...]:
    """Matrix indices of the motors' rotation DOFs (where the speed loop acts)."""
    return tuple(tbm.dofs.index(label) for label in motor_dofs(tbm.dofs))


def controlled_matrices(tbm: TBMModel, control: DriveControl) -> tuple[np.ndarray, np.ndarray]:
    """(C, K) with each motor's speed loop added as a spring and a dashpot to ground.

    With modal damping (docs/model.md §6) the damping is rebuilt on the undamped modes of the
    time-domain stiffness: each loop is a link to ground whose spring adds to the modes' strain
    energy and whose dashpot damps each mode by its modal projection, so the time-domain system
    stays classically damped. With link or Rayleigh damping the dashpots are added as they are.
    """
    mats = tbm.matrices
    C = mats.C.copy()
    K = mats.K.copy()
    for i in control.motor_dofs:
        K[i, i] += control.stiffness
        C[i, i] += control.damping
    if tbm.machine.damping.model == "modal":
        n, motors = len(tbm.dofs), list(control.motor_dofs)
        loops = np.zeros((len(motors), n))
        loops[np.arange(len(motors)), motors] = 1.0
        G = np.vstack([mats.G, loops])
        k = np.concatenate([mats.k, np.full(len(motors), control.stiffness)])
        ratio = np.concatenate([mats.ratio, np.zeros(len(motors))])
        c = np.concatenate([np.zeros(len(mats.k)), np.full(len(motors), control.damping)])
        C = strain_energy_damping(mats.M, K, G, k, ratio, c).C
    return C, K


def speed_loop_matrices(tbm: TBMModel) -> tuple[np.ndarray, np.ndarray]:
    """(C, K) of the time-domain model: the machine's with the motors' speed loops."""
    d = tbm.derived
    return controlled_matrices(tbm, DriveControl(d.speed_loop_stiffness, d.speed_loop_damping, 0.0,
                                                 motor_indices(tbm)))


def balancing_torque(tbm: TBMModel, mean_load: np.ndarray) -> float:
    """Per-motor torque making the mean load do no work on the rigid drive rotation."""
    r = tbm.rigid_rotation_shape()
    motors = motor_indices(tbm)
    return -float(r @ mean_load) / float(sum(r[i] for i in motors))


@dataclass
class ResponseResult:
    """Time histories of every DOF, the loads behind them and their summary.

    ``displacement``/``velocity`` (n_out, n) in m, rad (and per s); ``loads`` (n_out, 6) the
    paper's F_L, T_L, M_X, M_Y, F_X, F_Y (N, N*m); ``force`` (n_out, n) the generalized force
    when saved. ``static`` is the equilibrium the motion was integrated about.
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
        if isinstance(labels, str):
            labels = [labels] if labels in self.dofs else dofs_of(labels, self.dofs)
        cols = [self.index(lb) for lb in labels]
        return pd.DataFrame(self.displacement[:, cols], index=pd.Index(self.time, name="time_s"),
                            columns=list(labels))

    def loads_frame(self) -> pd.DataFrame:
        """The cutting loads F_L, T_L, M_X, M_Y, F_X, F_Y (N, N*m) over time (s)."""
        return pd.DataFrame(self.loads, index=pd.Index(self.time, name="time_s"), columns=list(LOAD_NAMES))

    def summary(self, transient: float | None = None) -> pd.DataFrame:
        """Per DOF: mean, RMS about the mean, peak-to-peak, max |x| (SI: m or rad).

        From every integration step after the transient (the full-rate statistics the kernel
        accumulates, docs/model.md §9), not from the kept output samples; a result without them
        (e.g. read back from a file) uses the samples.
        """
        window = self.window(transient)
        if self.block_stats is None:
            return _stats(self.displacement[window], list(self.dofs))
        _, mean, rms, lo, hi = self.block_stats.window(window.start)
        lo, hi = self.static + lo, self.static + hi
        return pd.DataFrame({"mean": self.static + mean, "rms": rms, "p2p": hi - lo,
                             "max_abs": np.maximum(np.abs(lo), np.abs(hi))},
                            index=pd.Index(list(self.dofs), name="dof"))

    def body_summary(self, transient: float | None = None) -> pd.DataFrame:
        """Per body and component, in mm (translations) or mrad (rotations), with the radial
        magnitude of each body that has radial DOFs (:func:`tbmdyn.model.labels.radial_dofs`:
        ``sqrt(x^2 + y^2)``, a pinion's ``sqrt(h^2 + v^2)``, a split's ``|mu|``)."""
        x = self.displacement[self.window(transient)]
        cols, labels = [], []
        for body, idx in _radial_columns(self.dofs).items():
            cols.append(np.sqrt((x[:, idx] ** 2).sum(axis=1))[:, None])
            labels.append(f"{body}.radial")
        radial = _stats(np.hstack(cols), labels) if cols else None
        frame = pd.concat([self.summary(transient), radial]) if radial is not None else self.summary(transient)
        labels = list(frame.index)
        scales, units = zip(*(display_unit(lb) for lb in labels), strict=True)
        frame = frame.mul(np.array(scales), axis=0)
        frame["unit"] = list(units)
        parts = [parse_label(lb) for lb in labels]
        frame.index = pd.MultiIndex.from_arrays([[b for b, _ in parts], [c for _, c in parts]],
                                                names=["body", "component"])
        return frame

    def spectrum(self, label: str, transient: float | None = None, nperseg: int | None = None
                 ) -> pd.Series:
        """Welch power spectral density of a DOF's displacement (unit^2/Hz) over frequency (Hz)."""
        from scipy.signal import welch

        x = self.displacement[self.window(transient), self.index(label)]
        fs = 1.0 / self.sample_interval
        seg = nperseg or min(len(x), max(256, int(4 * fs)))
        f, p = welch(x - x.mean(), fs=fs, nperseg=seg)
        return pd.Series(p, index=pd.Index(f, name="frequency_hz"), name=label)

    def spectra_frame(self, transient: float | None = None) -> pd.DataFrame:
        """:meth:`spectrum` of every DOF: columns the DOF labels, index the frequency (Hz)."""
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

    def to_xarray(self):
        """The dataset ``tbmdyn simulate`` writes (docs/formats.md), as an :class:`xarray.Dataset`."""
        import xarray as xr

        data = {
            "displacement": (("time", "dof"), self.displacement, {"units": "m or rad"}),
            "velocity": (("time", "dof"), self.velocity, {"units": "m/s or rad/s"}),
            "loads": (("time", "load"), self.loads, {"units": "N or N*m",
                                                     "long_name": "cutting loads F_L T_L M_X M_Y F_X F_Y"}),
            "static": (("dof",), self.static, {"units": "m or rad"}),
        }
        if self.force is not None:
            data["force"] = (("time", "dof"), self.force, {"units": "N or N*m"})
        return xr.Dataset(data, coords={"time": ("time", self.time, {"units": "s"}),
                                        "dof": list(self.dofs), "load": list(LOAD_NAMES)},
                          attrs=dict(self.attrs))

    def to_netcdf(self, path) -> None:
        """Write the dataset of :meth:`to_xarray` as NetCDF4 (h5netcdf), atomically.

        Written with h5netcdf directly: the same file xarray writes, without paying xarray's
        import and duck-array detection (about a second) in every ``tbmdyn simulate``.
        """
        import io

        from tbmdyn.files import atomic_path, check_free_space, deferred_signals

        size = self.netcdf_bytes()
        check_free_space(path, size)
        with atomic_path(path) as tmp, deferred_signals():
            if size <= IN_MEMORY_NETCDF_BYTES:  # built in memory, then one plain write: a full disk is an OSError
                buffer = io.BytesIO()
                self._write_netcdf(buffer)
                with open(tmp, "wb") as fh:
                    fh.write(buffer.getbuffer())
                    fh.flush()
                    os.fsync(fh.fileno())
            else:
                self._write_netcdf(tmp)

    def netcdf_bytes(self) -> int:
        """About the size of the NetCDF file :meth:`to_netcdf` writes, bytes."""
        arrays = 3 if self.force is not None else 2
        return int(len(self.time) * (len(self.dofs) * arrays + len(LOAD_NAMES) + 1) * 8 + 64 * 1024)

    def _write_netcdf(self, target) -> None:
        import h5netcdf
        import h5py

        rows = max(1, min(len(self.time), 4096))
        n = len(self.dofs)
        with h5netcdf.File(target, "w") as f:
            f.dimensions = {"time": len(self.time), "dof": n, "load": len(LOAD_NAMES)}
            for name, values, units in (("time", self.time, "s"),):
                var = f.create_variable(name, (name,), data=values)
                var.attrs["units"] = units
            f.create_variable("dof", ("dof",), dtype=h5py.string_dtype(), data=np.array(self.dofs, dtype=object))
            f.create_variable("load", ("load",), dtype=h5py.string_dtype(),
                              data=np.array(LOAD_NAMES, dtype=object))
            arrays = [("displacement", self.displacement, "m or rad"), ("velocity", self.velocity, "m/s or rad/s")]
            if self.force is not None:
                arrays.append(("force", self.force, "N or N*m"))
            for name, values, units in arrays:
                var = f.create_variable(name, ("time", "dof"), data=values, chunks=(rows, n))
                var.attrs["units"] = units
            var = f.create_variable("loads", ("time", "load"), data=self.loads, chunks=(rows, len(LOAD_NAMES)))
            var.attrs["units"] = "N or N*m"
            var.attrs["long_name"] = "cutting loads F_L T_L M_X M_Y F_X F_Y"
            var = f.create_variable("static", ("dof",), data=self.static)
            var.attrs["units"] = "m or rad"
            for key, value in self.attrs.items():
                f.attrs[key] = value


def _stats(x: np.ndarray, labels: list[str]) -> pd.DataFrame:
    mean = x.mean(axis=0)
    return pd.DataFrame({"mean": mean, "rms": np.sqrt(((x - mean) ** 2).mean(axis=0)),
                         "p2p": x.max(axis=0) - x.min(axis=0), "max_abs": np.abs(x).max(axis=0)},
                        index=pd.Index(labels, name="dof"))


def _radial_columns(dofs: Sequence[str]) -> dict[str, list[int]]:
    """Matrix columns of each body's radial DOFs, for the bodies that have them."""
    out = {}
    for body in bodies_of(dofs):
        radial = radial_dofs(body, dofs)
        if radial:
            out[body] = [dofs.index(label) for label in radial]
    return out


def check_meshes_in_compression(tbm: TBMModel, x: np.ndarray) -> None:
    """Refuse a static state in which a gear mesh is pulled (its deflection ``g_j . x`` <= 0).

    The teeth can only push: a mesh in tension means the line of action points against the
    drive direction (``drive.line_of_action``) for the load's torque (docs/model.md §4).
    """
    p = tbm.mesh_vectors @ x
    if len(p) and np.any(p <= 0.0):
        j = int(np.argmin(p))
        raise InputError(f"the gear meshes are in tension under the mean load (mesh {j + 1}: {p[j] * 1e6:.1f} um): "
                         f"the line of action points against the drive; use the other sign", key="drive.line_of_action")


def check_step(tbm: TBMModel, dt: float, *, force_dt: bool = False) -> None:
    """Refuse a dt that cannot resolve the mesh period (unless forced)."""
    if not dt > 0:
        raise InputError(f"dt must be > 0, got {dt:g}", key="solver.dt")
    f_m = tbm.derived.mesh_frequency_hz
    limit = 1.0 / (STEPS_PER_MESH_PERIOD * f_m)
    if dt > limit and not force_dt and tbm.machine.drive.mesh_model == "time-varying":
        raise InputError(f"dt = {dt:g} s does not resolve the mesh period {1 / f_m:.4g} s: use dt <= {limit:.3g} s "
                         f"({STEPS_PER_MESH_PERIOD} steps per period) or --force-dt", key="solver.dt")


LOAD_CUTTERHEAD_FIELDS = ("diameter", "split_count", "split_azimuths_deg", "split_radius")
"""The cutterhead fields the load generator (:mod:`tbmdyn.excitation`) reads: the cutter layout,
the face zones' extent and the split sectors. The masses and link stiffnesses do not enter."""


def load_signature(tbm: TBMModel, seed: int | None = None) -> dict[str, Any]:
    """What the time-domain loads of ``tbm`` and a shared integration depend on, as plain data
    (JSON-serializable; ``seed``, if given, replaces the machine's load seed).

    Two machines with equal signatures have bitwise the same cutting loads on the same DOFs, so
    :func:`simulate_models` can integrate them together: the ``loads`` section (the seed
    included), the ``operation`` section, the cutterhead fields of :data:`LOAD_CUTTERHEAD_FIELDS`,
    the DOF labels, and the solver's Newmark ``beta`` and ``gamma`` (one set of integration
    constants per batch). Everything else (masses, stiffnesses, damping, the drive and its
    meshes, ``solver.start``) may differ.
    """
    machine = _with_seed(tbm, seed).machine
    sig: dict[str, Any] = {"loads": machine.loads.model_dump(mode="json"),
                           "operation": machine.operation.model_dump(mode="json")}
    sig.update({f"cutterhead.{f}": getattr(machine.cutterhead, f) for f in LOAD_CUTTERHEAD_FIELDS})
    sig.update({"dofs": list(tbm.dofs), "solver.beta": machine.solver.beta, "solver.gamma": machine.solver.gamma,
                "solver.output_filter": machine.solver.output_filter})
    return sig


def _with_seed(tbm: TBMModel, seed: int | None) -> TBMModel:
    if seed is None:
        return tbm
    machine = tbm.machine.model_copy(deep=True)
    machine.loads.seed = int(seed)
    return dataclasses.replace(tbm, machine=machine)


def simulate_model(tbm: TBMModel, *, duration: float, dt: float, seed: int | None = None,
                   output_every: int = 1, save_forces: bool = False, force_dt: bool = False,
                   on_progress: Callable[[int, int], None] | None = None,
                   chunk_steps: int = 65536) -> ResponseResult:
    """Integrate the compiled machine ``tbm`` through its loads for ``duration`` seconds."""
    return _simulate([tbm], duration=duration, dt=dt, seed=seed, output_every=output_every,
                     save_forces=save_forces, force_dt=force_dt, on_progress=on_progress,
                     chunk_steps=chunk_steps)[0]


def simulate_models(tbms: Sequence[TBMModel], *, duration: float, dt: float, seed: int | None = None,
                    output_every: int = 1, save_forces: bool = False, force_dt: bool = False,
                    on_progress: Callable[[int, int], None] | None = None,
                    chunk_steps: int = 65536) -> list[ResponseResult]:
    """:func:`simulate_model` for several machines with the same loads, integrated together.

    The machines must have equal :func:`load_signature` (after ``seed``, if given, replaces each
    machine's load seed): they may differ in masses, stiffnesses, damping and drive, not in what
    makes the loads. The loads are generated once, every machine's motion is integrated in one
    batched kernel (:func:`tbmdyn.analysis.newmark.integrate_batch`), and the results equal
    separate :func:`simulate_model` calls bitwise. A failure of one machine (non-finite
    response) fails the call, naming the machine by its index.

    Raises:
        ValueError: no machines, or machines whose loads differ (the differing items named).
        InputError: as :func:`simulate_model`.
    """
    tbms = list(tbms)
    if not tbms:
        raise ValueError("simulate_models: needs at least one machine")
    ref = load_signature(tbms[0], seed)
    for i, t in enumerate(tbms[1:], start=1):
        sig = load_signature(t, seed)
        differ = [k for k in ref if sig[k] != ref[k]]
        if differ:
            raise ValueError(f"simulate_models: machine {i} does not have the loads of machine 0 (differs in "
                             f"{', '.join(differ)}); run it with simulate_model")
    return _simulate(tbms, duration=duration, dt=dt, seed=seed, output_every=output_every,
                     save_forces=save_forces, force_dt=force_dt, on_progress=on_progress,
                     chunk_steps=chunk_steps)


@dataclass
class _Run:
    """One machine's part of a simulation: its speed loops, static state and mesh variation."""

    tbm: TBMModel
    control: DriveControl
    motor_u: np.ndarray
    C: np.ndarray
    K: np.ndarray
    f_static: np.ndarray
    x_s: np.ndarray
    mesh: MeshVariation | None
    y0: np.ndarray

    @classmethod
    def setup(cls, tbm: TBMModel, mean_loads: Any) -> _Run:
        machine = tbm.machine
        n = len(tbm.dofs)
        mean_f = generalized_load(tbm, mean_loads)[0]
        motors = motor_indices(tbm)
        d = tbm.derived
        control = DriveControl(d.speed_loop_stiffness, d.speed_loop_damping, balancing_torque(tbm, mean_f), motors)
        motor_u = np.zeros(n)
        motor_u[list(motors)] = control.mean_torque
        C, K = controlled_matrices(tbm, control)
        f_static = mean_f + motor_u
        x_s = np.linalg.solve(K, f_static)
        check_meshes_in_compression(tbm, x_s)
        mesh = None
        if machine.drive.mesh_model == "time-varying" and len(tbm.mesh_links):
            mesh = MeshVariation.rectangular(
                tbm.mesh_vectors, tbm.mesh_stiffness, frequency_hz=d.mesh_frequency_hz,
                contact_ratio=d.contact_ratio, ratio_low_high=machine.drive.mesh_stiffness_ratio,
                phase=tbm.mesh_phases, preload=tbm.mesh_vectors @ x_s,
                te_amplitude=machine.drive.transmission_error)
        y0 = np.zeros(n) if machine.solver.start == "static" else -x_s
        return cls(tbm, control, motor_u, C, K, f_static, x_s, mesh, y0)


class _Prefetched:
    """A chunked force callable that computes the next chunk in a thread while the caller works.

    The integrator asks for rows ``[a, b)`` in order; after serving them, the rows ``[b, 2b - a)``
    are computed in the background (load generation and the numba Newmark kernel both release the
    GIL, so they overlap on two cores). The calls reach ``force`` in the same order as without
    prefetching, so the numbers are identical.
    """

    def __init__(self, force: Callable[[int, int], np.ndarray], total_rows: int):
        from concurrent.futures import ThreadPoolExecutor

        self._force = force
        self._total = total_rows
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tbmdyn-loads")
        self._pending: tuple[int, int, Any] | None = None

    def __call__(self, i_start: int, i_stop: int) -> np.ndarray:
        pending, self._pending = self._pending, None
        if pending is not None and pending[:2] == (i_start, i_stop):
            rows = pending[2].result()
        else:
            if pending is not None:
                pending[2].result()  # keep the call order of the wrapped force
            rows = self._force(i_start, i_stop)
        if i_stop < self._total:
            nxt = (i_stop, min(self._total, i_stop + (i_stop - i_start)))
            self._pending = (*nxt, self._pool.submit(self._force, *nxt))
        return rows

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def check_output_size(n_dofs: int, duration: float, dt: float, output_every: int, save_forces: bool = False) -> None:
    """Refuse a run whose output would exceed :data:`MAX_OUTPUT_BYTES` (before any work)."""
    n_steps = round(duration / dt)
    n_out = n_steps // output_every + 1
    arrays = (3 if save_forces else 2) + 4  # + the full-rate statistics per output block
    need = n_out * n_dofs * 8 * arrays
    if need > MAX_OUTPUT_BYTES:
        raise InputError(f"the output would take {need / 1024**3:.1f} GiB "
                         f"(limit {MAX_OUTPUT_BYTES / 1024**3:.0f} GiB): keep every N-th step, "
                         f"N >= {math.ceil(need / MAX_OUTPUT_BYTES) * output_every}",
                         key="output_every")


def _simulate(tbms: Sequence[TBMModel], *, duration: float, dt: float, seed: int | None, output_every: int,
              save_forces: bool, force_dt: bool, on_progress: Callable[[int, int], None] | None,
              chunk_steps: int) -> list[ResponseResult]:
    """Simulate machines whose loads are the same (checked by the callers): one load stream."""
    from tbmdyn.excitation.loads import make_loads

    for tbm in tbms:
        check_step(tbm, dt, force_dt=force_dt)
    if not duration > 0:
        raise InputError(f"duration must be > 0, got {duration:g}", key="solver.duration")
    if output_every < 1:
        raise InputError("must be >= 1", key="output_every")
    n_steps = round(duration / dt)
    n = len(tbms[0].dofs)
    check_output_size(n, duration, dt, output_every, save_forces)
    n_out = n_steps // output_every + 1
    tbms = [_with_seed(t, seed) for t in tbms]
    loads = make_loads(tbms[0].machine)
    mean_loads = loads.mean_loads()
    runs = [_Run.setup(t, mean_loads) for t in tbms]
    # one force for all when the per-machine constant terms agree, else one set of rows each
    shared = all(np.array_equal(r.motor_u, runs[0].motor_u) and np.array_equal(r.f_static, runs[0].f_static)
                 for r in runs)

    keep_loads = np.empty((n_out, 6))
    keep_force = [np.empty((n_out, n)) for _ in runs] if save_forces else None

    def force(i_start: int, i_stop: int) -> np.ndarray:
        t = np.arange(i_start, i_stop) * dt
        bl = loads.body_loads(t)
        g = generalized_load(tbms[0], bl)
        rows = np.arange(i_start, i_stop)
        kept = rows % output_every == 0
        out_rows = rows[kept] // output_every
        keep_loads[out_rows] = bl.resultants[kept]
        if shared:
            g += runs[0].motor_u
            rows_of = [g] * len(runs)
        else:
            rows_of = [g + r.motor_u for r in runs]
        if keep_force is not None:
            for b, f in enumerate(rows_of):
                keep_force[b][out_rows] = f[kept]
        if shared:
            g -= runs[0].f_static
            return g
        for f, r in zip(rows_of, runs, strict=True):
            f -= r.f_static
        return np.stack(rows_of)

    mach = [r.tbm.machine for r in runs]
    solver = mach[0].solver
    force = _Prefetched(force, n_steps + 1)
    try:
        if len(runs) == 1:
            r = runs[0]
            res = [integrate(r.tbm.matrices.M, r.C, r.K, force, dt, n_steps, mesh=r.mesh, beta=solver.beta,
                             gamma=solver.gamma, x0=r.y0, v0=np.zeros(n), output_every=output_every,
                             chunk_steps=chunk_steps, on_chunk=on_progress, output_filter=solver.output_filter)]
        else:
            res = integrate_batch([(r.tbm.matrices.M, r.C, r.K, r.mesh, r.y0, np.zeros(n)) for r in runs], force,
                                  dt, n_steps, beta=solver.beta, gamma=solver.gamma, output_every=output_every,
                                  chunk_steps=chunk_steps, on_chunk=on_progress,
                                  output_filter=solver.output_filter)
    except NonFiniteResponse as exc:
        which = "" if exc.system is None else f"machine {exc.system}: "
        dofs = tbms[exc.system or 0].dofs
        raise InputError(f"{which}the response became non-finite at {dofs[exc.dof_index]} at t = {exc.time:.6g} s "
                         "(unstable parameters or step)", key="solver") from None
    except ValueError as exc:
        raise InputError(str(exc), key="solver") from None
    finally:
        force.close()
    from tbmdyn import __version__
    from tbmdyn.machine.describe import commented_toml

    out = []
    for b, (r, rb) in enumerate(zip(runs, res, strict=True)):
        machine = r.tbm.machine
        attrs = {"config_toml": commented_toml(machine), "seed": int(machine.loads.seed),
                 "tbmdyn_version": __version__, "dt": dt, "output_every": output_every,
                 "beta": solver.beta, "gamma": solver.gamma, "start": machine.solver.start,
                 "mesh_model": machine.drive.mesh_model, "speed_rpm": machine.operation.speed_rpm,
                 "motor_mean_torque_nm": r.control.mean_torque, "factorizations": rb.factorizations,
                 "summary": "full-rate: every step after the transient", **rb.filter_attrs}
        if not rb.filter_attrs:
            attrs["output_filter"] = "none: every N-th step kept as it is" if output_every > 1 else "none"
        out.append(ResponseResult(time=rb.time, dofs=tuple(r.tbm.dofs), displacement=rb.displacement + r.x_s,
                                  velocity=rb.velocity, loads=keep_loads if b == 0 else keep_loads.copy(),
                                  static=r.x_s, force=None if keep_force is None else keep_force[b], attrs=attrs,
                                  block_stats=rb.block_stats))
    return out
