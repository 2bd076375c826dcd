"""Cutterhead loads on the model's bodies: from the cutters in a geology, or a measured series.

Conventions (docs/model.md §1, §8)
-----------------------------
Cutter k at radius ``r_k`` turns with the cutterhead (+Z spin, from +X towards +Y):
``theta_k(t) = phase_k + Omega*t``, ``Omega = 2*pi*speed_rpm/60``. Its tip is at
``p_k = r_k*e_r(theta_k)`` in the face plane z = 0; ``e_r = (cos, sin, 0)``, ``e_t = (-sin, cos, 0)``.
With ``F_n``, ``F_r`` its CSM normal and rolling force times its fluctuation factor, the rock's
reaction **on the cutter** (the load on the machine) is::

    f_k = -F_n*(cos(tilt)*e_z + sin(tilt)*e_r) - F_r*e_t         (side force 0)

i.e. the normal force pushes the cutterhead back (-Z) and, for a tilted gauge cutter, inwards;
the rolling force opposes the spin. The paper's resultants are the forces of the cutters on the
rock, so that the total load on the machine is exactly minus them::

    F_L = sum F_n*cos(tilt)                      T_L = sum F_r*r
    M_X = sum F_n*cos(tilt)*r*sin(theta)         M_Y = -sum F_n*cos(tilt)*r*cos(theta)
    F_X = sum(-F_r*sin(theta) + F_n*sin(tilt)*cos(theta))
    F_Y = sum( F_r*cos(theta) + F_n*sin(tilt)*sin(theta))

(for untilted cutters these are docs/model.md §8's formulas; tilted gauge cutters add their radial
component to F_X, F_Y and contribute only their axial component ``F_n*cos(tilt)`` to F_L and the
overturning moments).

Distribution over the bodies
----------------------------
A cutter is carried by the center block if ``r < a_L``, else by the split whose sector contains
its **current** azimuth (see :mod:`tbmdyn.excitation.cutters`), so the split loads change as
cutters pass between sectors. The splits have translational DOFs only, at their reference point
``a_i = a_L*e_r(psi_i)`` (where the model's split links act). A split cutter's force is therefore
applied to its split as a force (projected on the split's fixed ``tau = e_t(psi_i)``,
``mu = e_r(psi_i)``, ``z``), and the moment of that force about the split's reference point,
``(p_k - a_i) x f_k``, which a DOF-less split cannot carry, is passed to the center block (it is
bolted to it). The center block carries the forces and moments (about the origin) of its own
cutters plus these transferred moments. The generalized loads are then statically equivalent to
the cutter forces: with the split forces applied at ``a_i``, the total force *and* the total
moment about the origin, torque included, equal minus the resultants exactly. This matters: the
drive is a free torsional chain (docs/model.md §7), so the applied torque must be exactly the ``T_L``
the motors balance, or the static state would not exist. (Putting on the center block only the
moments of its own cutters would lose ``sum F_r*(r_k - a_L)`` of the split cutters' torque.)

Output layout: ``center`` (nt, 6) along ``x y z rx ry rz`` (N, N*m); ``splits`` (nt, n_splits, 3)
along ``tau mu z`` (N); ``resultants`` (nt, 6) as ``F_L T_L M_X M_Y F_X F_Y``.

Speed: the per-time, per-cutter loop is a numba kernel (:mod:`tbmdyn.excitation.cutter_kernel`);
the CSM forces of every (cutter, zone) pair are computed once, so a time step only looks up zones
and sectors and multiplies by the fluctuation factor. Times are processed in blocks; per block
and cutter, the zone and sector are resolved once when the block's rotation provably crosses no
zone boundary (elevation range of the swept arc) and no sector edge (then the block's times go
through a SIMD loop), else per step: the same numbers either way. About 2.3e8 cutter-steps/s on
one core: 6e5 steps x 52 cutters in ~0.13 s (``benchmarks/bench_loads.py``). For the integrator,
:meth:`CutterLoads.force_rows` writes the generalized force rows in the same pass.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tbmdyn.errors import InputError
from tbmdyn.excitation.csm import csm_forces
from tbmdyn.excitation.csvtable import read_csv_table
from tbmdyn.excitation.cutter_kernel import cutter_kernel, sector_arc
from tbmdyn.excitation.cutters import CutterLayout, layout_for, split_azimuths
from tbmdyn.excitation.geology import FaceZones, Fluctuation
from tbmdyn.machine.derived import derive
from tbmdyn.machine.schema import Machine
from tbmdyn.model.labels import CENTER_DOFS, LOAD_NAMES, SPLIT_DOFS, dof_label

MEAN_SAMPLES_PER_REV = 7200
"""Samples of one revolution averaged by :meth:`CutterLoads.mean_loads`."""


@dataclass(frozen=True, eq=False)
class BodyLoads:
    """Generalized loads at times ``t`` (see the module docstring for frames and signs).

    A time series has ``center`` (nt, 6), ``splits`` (nt, n_splits, 3), ``resultants`` (nt, 6).
    A single instant (``mean_loads()``) has the same arrays without the time axis: ``center``
    (6,), ``splits`` (n_splits, 3), ``resultants`` (6,), and ``t`` a 0-d array.
    """

    t: np.ndarray
    center: np.ndarray      # x y z rx ry rz, N and N*m, moments about the origin
    splits: np.ndarray      # tau mu z of each split, N
    resultants: np.ndarray  # F_L T_L M_X M_Y F_X F_Y (forces of the cutters on the rock)

    @property
    def instant(self) -> bool:
        """True for a single instant (arrays without the time axis)."""
        return self.center.ndim == 1

    @property
    def n_splits(self) -> int:
        return int(self.splits.shape[-2])

    def __len__(self) -> int:
        return 1 if self.instant else int(self.center.shape[0])

    def dof_labels(self) -> list[str]:
        """Labels of the loaded DOFs (docs/model.md §2): ``split{i}.{tau,mu,z}``, ``center.*``."""
        return [dof_label(f"split{i}", d) for i in range(1, self.n_splits + 1) for d in SPLIT_DOFS] + [
            dof_label("center", d) for d in CENTER_DOFS]

    def by_label(self) -> dict[str, np.ndarray]:
        """``{dof label: load}`` for every loaded DOF ((nt,) arrays, or 0-d for an instant)."""
        out = {dof_label("center", d): self.center[..., j] for j, d in enumerate(CENTER_DOFS)}
        for i in range(self.n_splits):
            for j, d in enumerate(SPLIT_DOFS):
                out[dof_label(f"split{i + 1}", d)] = self.splits[..., i, j]
        return out

    def generalized(self, labels: Sequence[str]) -> np.ndarray:
        """The generalized force in the order of ``labels``, (nt, n) or (n,) for an instant;
        zero for DOFs that carry no cutter load (e.g. ``ring.z``)."""
        cols = self.by_label()
        out = np.zeros((len(self), len(labels)))
        for j, label in enumerate(labels):
            col = cols.get(label)
            if col is not None:
                out[:, j] = col
        return out[0] if self.instant else out


def _kernel_times(t: np.ndarray) -> np.ndarray:
    """``t`` as the kernel takes it: a flat, C-contiguous, writable float array (one numba
    specialization of the kernel for all callers)."""
    t = np.ascontiguousarray(t, dtype=float).reshape(-1)
    return t.copy() if not t.flags.writeable else t


_NO_PLACEMENT = (np.zeros(6, dtype=np.int64), np.zeros((0, 3), dtype=np.int64), np.zeros(0), np.zeros(0),
                 np.zeros((0, 6)))
"""The kernel's placement arguments when it writes the body loads (unused, typed as when used)."""
_NO_SPLITS = np.zeros((0, 0, 3))


class CutterLoads:
    """Loads of the disc cutters of ``machine`` (layout: the machine's, or ``layout``).

    Call :meth:`body_loads` with arrays of times, chunk by chunk; increasing times are the cheap
    path (the fluctuation stream moves forward), any order gives the same numbers.
    """

    def __init__(self, machine: Machine, layout: CutterLayout | None = None, *,
                 source: str | None = None):
        self.machine = machine
        ch, cut = machine.cutterhead, machine.loads.cutters
        geo = machine.loads.geology
        try:
            base = layout if layout is not None else layout_for(ch, cut)
        except InputError as exc:
            raise exc.with_source(source) if source else exc from None
        self.layout = base.with_bodies(ch)
        self.zones = FaceZones.from_zones(geo.zones, ch.diameter / 2.0, source=source)
        self.omega = 2.0 * math.pi * machine.operation.speed_rpm / 60.0
        self.penetration = derive(machine).penetration_per_rev
        lay = self.layout
        # the profile under a tilted gauge cutter is inclined: its normal penetration is p*cos(tilt)
        self.cutter_penetration = self.penetration * np.cos(lay.tilt)
        try:
            forces = csm_forces(cut.disc_radius, cut.tip_width, cut.face_spacing,
                                self.cutter_penetration[:, None], self.zones.ucs[None, :],
                                self.zones.uts[None, :])
        except ValueError as exc:
            raise InputError(f"cannot compute the CSM cutter forces: {exc} (penetration per rev "
                             f"{self.penetration * 1e3:.2f} mm, disc radius "
                             f"{cut.disc_radius * 1e3:.1f} mm)", source=source,
                             key="loads.cutters") from None
        self.normal_table = np.ascontiguousarray(forces.normal)    # (n_cutters, n_zones), N
        self.rolling_table = np.ascontiguousarray(forces.rolling)  # (n_cutters, n_zones), N
        self.fluctuation = Fluctuation(len(lay), geo.fluctuation_cov, geo.correlation_time,
                                       machine.loads.seed)
        self.split_azimuths = split_azimuths(ch)
        self.split_radius = ch.split_radius
        self._c0 = np.cos(lay.phase)
        self._s0 = np.sin(lay.phase)
        self._cos_tilt = np.cos(lay.tilt)
        self._sin_tilt = np.sin(lay.tilt)
        self._on_split = np.ascontiguousarray(lay.radius >= ch.split_radius)
        self._psi_c = np.cos(self.split_azimuths)
        self._psi_s = np.sin(self.split_azimuths)
        self._sector_arc = sector_arc(self.split_azimuths)
        b = np.concatenate([self.zones.bottom, self.zones.top])
        self._bounds = np.unique(b[np.isfinite(b)])

    @property
    def n_splits(self) -> int:
        return int(self.split_azimuths.size)

    @property
    def split_points(self) -> np.ndarray:
        """(n_splits, 3) reference points ``a_L*e_r(psi_i)`` where split forces act."""
        return np.column_stack([self.split_radius * self._psi_c, self.split_radius * self._psi_s,
                                np.zeros(self.n_splits)])

    @property
    def revolution_period(self) -> float:
        return 2.0 * math.pi / self.omega

    def _kernel(self, t: np.ndarray, fluctuate: bool, res: np.ndarray, center: np.ndarray, splits: np.ndarray,
                place: tuple[np.ndarray, ...] | None = None) -> None:
        """Run :func:`~tbmdyn.excitation.cutter_kernel.cutter_kernel` at the times ``t`` (C-contiguous,
        writable) into ``res``, and ``center``, ``splits`` or, with ``place`` = (center DOFs, split
        DOFs, add, sub, rows), the force rows."""
        nt = t.size
        fluctuate = fluctuate and not self.fluctuation.constant and nt > 0
        if fluctuate:
            first, nodes = self.fluctuation.window(float(t.min()), float(t.max()))
            h = self.fluctuation.spacing
        else:
            first, nodes, h = 0, np.ones((2, len(self.layout))), 1.0
        ci, si, add, sub, rows = place if place is not None else _NO_PLACEMENT
        if nt:
            cutter_kernel(t, self.omega, self.layout.radius, self._c0, self._s0,
                          self._cos_tilt, self._sin_tilt, self._on_split, self.normal_table,
                          self.rolling_table, self.zones.bottom, self.zones.top, self._bounds,
                          self._psi_c, self._psi_s, self._sector_arc, self.split_radius,
                          np.array(nodes.T, order="C"), first, h, fluctuate,  # writable: one variant
                          center, splits, res, place is not None, ci, si, add, sub, rows)

    def _run(self, t: np.ndarray, fluctuate: bool) -> BodyLoads:
        t = _kernel_times(t)
        nt = t.size
        center = np.empty((nt, 6))
        splits = np.empty((nt, self.n_splits, 3))
        res = np.empty((nt, 6))
        self._kernel(t, fluctuate, res, center, splits)
        return BodyLoads(t, center, splits, res)

    def force_rows(self, t: np.ndarray, center_dofs: np.ndarray, split_dofs: np.ndarray, add: np.ndarray,
                   sub: np.ndarray, out: np.ndarray, resultants: np.ndarray) -> None:
        """The generalized force rows at the times ``t`` (s) with the random fluctuation, made
        without the body loads: row ``i`` of ``out`` (nt, n) is the loads of :meth:`body_loads`
        placed on their DOFs (``center_dofs`` (6,) the center block's ``x y z rx ry rz``,
        ``split_dofs`` (n_splits, 3) each split's ``tau mu z``; 0 on the others), plus ``add``
        less ``sub`` ((n,) constant terms, added in that order), and row ``i`` of ``resultants``
        (nt, 6) the resultants. Bitwise :func:`tbmdyn.analysis.forcing.generalized_rows` of
        ``body_loads(t)``. ``out`` and ``resultants``: C-contiguous float arrays of at least nt
        rows (their first nt rows are written)."""
        t = _kernel_times(t)
        nt = t.size
        ci = np.ascontiguousarray(center_dofs, dtype=np.int64).reshape(6)
        si = np.ascontiguousarray(split_dofs, dtype=np.int64).reshape(self.n_splits, 3)
        n = out.shape[1]
        for a in (out, resultants):
            if a.dtype != np.float64 or not a.flags.c_contiguous or a.ndim != 2 or a.shape[0] < nt:
                raise ValueError("force_rows: out and resultants must be C-contiguous float arrays of >= nt rows")
        if (ci.size and (ci.min() < 0 or ci.max() >= n)) or (si.size and (si.min() < 0 or si.max() >= n)):
            raise ValueError(f"force_rows: a DOF index outside the {n} columns of out")
        add = np.ascontiguousarray(add, dtype=np.float64).reshape(-1)
        sub = np.ascontiguousarray(sub, dtype=np.float64).reshape(-1)
        if add.size != n or sub.size != n or resultants.shape[1:] != (6,):
            raise ValueError(f"force_rows: add and sub need {n} values (the columns of out), resultants 6 columns")
        self._kernel(t, True, resultants[:nt], _NO_PLACEMENT[4], _NO_SPLITS, (ci, si, add, sub, out[:nt]))

    def body_loads(self, t: np.ndarray) -> BodyLoads:
        """Loads at the times ``t`` (s), with the random fluctuation."""
        return self._run(t, fluctuate=True)

    def deterministic_loads(self, t: np.ndarray) -> BodyLoads:
        """Loads at the times ``t`` with every fluctuation factor = 1."""
        return self._run(t, fluctuate=False)

    def mean_loads(self) -> BodyLoads:
        """The mean load over one revolution with fluctuation = 1 (the static load): a single
        instant, ``center`` (6,), ``splits`` (n_splits, 3), ``resultants`` (6,)."""
        n = MEAN_SAMPLES_PER_REV
        t = (np.arange(n) + 0.5) * self.revolution_period / n
        one = self._run(t, fluctuate=False)
        return BodyLoads(np.array(0.0), one.center.mean(axis=0), one.splits.mean(axis=0),
                         one.resultants.mean(axis=0))


# --- measured series -------------------------------------------------------------------------

SERIES_COLUMNS = ("t", *LOAD_NAMES)
_CENTER_FROM_RESULTANT = (4, 5, 0, 2, 3, 1)  # center x y z rx ry rz <- -F_X -F_Y -F_L -M_X -M_Y -T_L


def read_series_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``t,F_L,T_L,M_X,M_Y,F_X,F_Y`` (header required, any column order, SI units).

    Returns ``(t, values)`` with ``values`` (n, 6) in :data:`LOAD_NAMES` order. Blank lines
    and ``#`` lines are skipped; every problem raises :class:`InputError` naming the file and line.
    """
    table = read_csv_table(path, "load series", required=SERIES_COLUMNS)
    times: list[float] = []
    rows: list[list[float]] = []
    for row in table.rows:
        vals = [table.number(row, col) for col in SERIES_COLUMNS]
        if times and not vals[0] > times[-1]:
            raise table.error(f"t: {vals[0]:g} s does not increase (previous {times[-1]:g} s)", row)
        times.append(vals[0])
        rows.append(vals[1:])
    if not rows:
        raise table.error("no data rows after the header")
    return np.array(times), np.array(rows)


class SeriesLoads:
    """A measured load series applied to the center block; the splits get no load.

    Values are interpolated linearly in time and held constant outside the record. The center
    block's generalized load is minus the resultants: ``x = -F_X, y = -F_Y, z = -F_L,
    rx = -M_X, ry = -M_Y, rz = -T_L``.
    """

    def __init__(self, t: np.ndarray, values: np.ndarray, n_splits: int = 4,
                 source: str | None = None):
        self.t = np.asarray(t, float).reshape(-1)
        self.values = np.asarray(values, float).reshape(self.t.size, 6)
        if self.t.size > 1 and not np.all(np.diff(self.t) > 0):
            raise ValueError("SeriesLoads: times must increase strictly")
        self.n_splits = int(n_splits)
        self.source = source

    @classmethod
    def from_csv(cls, path: str | Path, n_splits: int = 4) -> SeriesLoads:
        t, values = read_series_csv(path)
        return cls(t, values, n_splits, source=str(path))

    @classmethod
    def from_machine(cls, machine: Machine) -> SeriesLoads:
        return cls.from_csv(machine.loads.series_file, machine.cutterhead.split_count)

    def _make(self, t: np.ndarray, res: np.ndarray) -> BodyLoads:
        center = -res[..., list(_CENTER_FROM_RESULTANT)]
        return BodyLoads(t, center, np.zeros((*res.shape[:-1], self.n_splits, 3)), res)

    def body_loads(self, t: np.ndarray) -> BodyLoads:
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        res = np.empty((t.size, 6))
        for j in range(6):
            res[:, j] = np.interp(t, self.t, self.values[:, j])
        return self._make(t, res)

    def mean_loads(self) -> BodyLoads:
        """The time average over the record (trapezoidal; a one-row record is its row), as a
        single instant like :meth:`CutterLoads.mean_loads`."""
        if self.t.size == 1:
            mean = self.values[0].copy()
        else:
            mean = np.trapezoid(self.values, self.t, axis=0) / (self.t[-1] - self.t[0])
        return self._make(np.array(0.0), mean)


def make_loads(machine: Machine, layout: CutterLayout | None = None) -> CutterLoads | SeriesLoads:
    """The load generator ``machine.loads.source`` asks for."""
    if machine.loads.source == "series":
        return SeriesLoads.from_machine(machine)
    return CutterLoads(machine, layout)
