"""Model against measurement at the sensor points: modes paired by MAC, the differences, harmonics.

* :func:`model_modes` : the complex modes of the machine as it runs (the time-domain stiffness and
  damping: speed loops included, mean mesh stiffness, docs/model.md §7, §10) inside a band, with
  their shapes at the sensors in the sensors' own quantity (``c . psi lambda^k`` for the k-th
  derivative). Modes whose frequencies agree to ``1e-4`` (relative) are one *group*: a repeated
  frequency (the default machine's motor modes at 9.02 Hz, the split modes at 94.7 Hz) whose
  shapes are any combination of the group's; an identified shape is compared with the group by
  the subspace MAC (the share of the shape inside the span of the group's sensor shapes), which
  is the ordinary MAC for a group of one.
* :func:`harmonics_of` : the forced frequencies at the recorded speed (ring and pinion rotation
  orders, the gear mesh and its multiples) inside the band.
* :func:`compare_modes` : each model group paired with one identified mode (one to one, the
  largest total MAC among those within ``frequency_window`` in frequency), the MAC matrix and the
  table of differences.

What operating vibration can show of a model group, its ``status`` in the table (docs/model.md §17):

* ``not excited``: the group's shapes are zero on the DOFs the cutting loads act on (the splits and
  the center block, :data:`tbmdyn.model.labels.LOADED_GROUPS`): the modal force ``psi^T f`` of any
  operating load is zero, so no record of operation holds it, whatever the sensors (the default
  machine's five repeated motor modes, in which the motors swing against each other and the ring
  stands still). ``load_share`` is ``|psi_loaded| / |psi|`` (below :data:`EXCITATION_FLOOR`: zero
  to rounding).
* ``not observable``: the sensors do not see it (``observed``): with an
  :class:`~tbmdyn.analysis.observability.Observability`, when no unbiased estimate from a record
  of that length, with those sensors and their noise, can pin its frequency within the tolerance
  or is expected to reach MAC 0.9 with its shape (the Cramér-Rao bound with the shapes and modal
  forces unknown, docs/model.md §17); without, when no channel's value of its shape reaches
  ``observe_threshold`` of the largest on that channel.
* ``not separable``: the sensors cannot tell it from its neighbours: ``neighbour_mac``, the subspace
  MAC of its sensor shapes with the span of the sensor shapes of the excited groups whose half-power
  bands overlap its own (``|f_g - f_h| <= zeta_g f_g + zeta_h f_h``), reaches :data:`MAC_FOUND`, so
  any identified shape that matches it as well as the issue asks matches a mixture of the others.
* ``identified``: paired with MAC >= :data:`MAC_FOUND`; otherwise ``missed``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from tbmdyn.analysis.damped import complex_modes
from tbmdyn.analysis.observability import Observability
from tbmdyn.analysis.oma import Harmonic, Identification, shape_mac
from tbmdyn.machine.schema import Machine
from tbmdyn.measurement.sensors import SensorSet, observation_matrix
from tbmdyn.model.labels import LOADED_GROUPS, body_group, body_of
from tbmdyn.model.tbm import TBMModel

__all__ = ["EXCITATION_FLOOR", "MAC_FOUND", "ModeComparison", "ModelModes", "compare_modes", "harmonics_of",
           "model_modes", "separability", "subspace_mac"]

GROUP_TOLERANCE = 1e-4
"""Relative frequency difference below which two model modes count as one repeated frequency."""
EXCITATION_FLOOR = 1e-6
"""``load_share`` below which a group counts as not excited (symmetry makes it zero to ~1e-14)."""
MAC_FOUND = 0.9
"""MAC from which a pair counts as identified (and a neighbour's span makes a group not separable)."""


@dataclass(frozen=True)
class ModelModes:
    """Model modes in a band: natural frequency (Hz), damping ratio, complex shapes at the sensors
    (sensors, modes), full shapes (DOFs, modes), the index of each mode in the full list (0-based,
    ascending frequency of the undamped modal analysis is *not* implied), and the groups."""

    frequencies_hz: np.ndarray
    damping_ratio: np.ndarray
    sensor_shapes: np.ndarray
    shapes: np.ndarray
    groups: tuple[tuple[int, ...], ...]
    channels: tuple[str, ...]
    load_share: np.ndarray | None = None
    """Per mode, ``|psi on the loaded DOFs| / |psi|`` (the module docstring: ``not excited``)."""

    def group_frequency(self, g: int) -> float:
        return float(np.mean(self.frequencies_hz[list(self.groups[g])]))

    def group_label(self, g: int) -> str:
        members = self.groups[g]
        return f"{members[0] + 1}" if len(members) == 1 else f"{members[0] + 1}-{members[-1] + 1}"


def model_modes(tbm: TBMModel, sensors: SensorSet, band_hz: tuple[float, float]) -> ModelModes:
    """The machine's modes inside ``band_hz`` as the time response sees them, at the sensors."""
    from tbmdyn.analysis.response import speed_loop_matrices

    C, K = speed_loop_matrices(tbm)
    modes = complex_modes(tbm.matrices.M, C, K)
    f = modes.natural_frequency_hz
    keep = np.flatnonzero((f >= band_hz[0]) & (f <= band_hz[1]) & ~modes.overdamped)
    motion = sensors.motion_sensors
    obs = observation_matrix(sensors, tbm)  # the whole set: errors name the file's entry numbers
    lam = modes.eigenvalues[keep]
    power = np.array([s.derivative for s in motion])[:, None]
    at = (obs @ modes.shapes[:, keep]) * lam[None, :] ** power
    groups: list[list[int]] = []
    for i in range(len(keep)):
        if groups and abs(f[keep[i]] / f[keep[groups[-1][0]]] - 1.0) <= GROUP_TOLERANCE:
            groups[-1].append(i)
        else:
            groups.append([i])
    loaded = [i for i, lb in enumerate(tbm.dofs) if body_group(body_of(lb)) in LOADED_GROUPS]
    full = modes.shapes[:, keep]
    share = np.linalg.norm(full[loaded], axis=0) / np.maximum(np.linalg.norm(full, axis=0), 1e-300)
    return ModelModes(frequencies_hz=f[keep], damping_ratio=modes.damping_ratio[keep], sensor_shapes=at,
                      shapes=full, groups=tuple(tuple(g) for g in groups),
                      channels=tuple(s.channel for s in motion), load_share=share)


def separability(model: ModelModes, excited: np.ndarray | None = None) -> np.ndarray:
    """Per group, the largest subspace MAC of one of its sensor shapes with the span of the sensor
    shapes of the other (excited) groups whose half-power bands overlap its own (0: none overlaps).

    Examples
    --------
    Two groups at the same frequency with the same shape at one sensor cannot be told apart;
    a third far away overlaps neither:

    >>> import numpy as np
    >>> m = ModelModes(np.array([10.0, 10.1, 50.0]), np.full(3, 0.02), np.array([[1.0, 2.0, 1.0]]),
    ...                np.eye(3), ((0,), (1,), (2,)), ("a",))
    >>> separability(m).tolist()
    [1.0, 1.0, 0.0]
    """
    ng = len(model.groups)
    f = np.array([model.group_frequency(g) for g in range(ng)])
    z = np.array([float(np.mean(model.damping_ratio[list(m)])) for m in model.groups])
    excited = np.ones(ng, bool) if excited is None else np.asarray(excited, bool)
    out = np.zeros(ng)
    for g, members in enumerate(model.groups):
        near = [i for h in range(ng) if h != g and excited[h] and abs(f[g] - f[h]) <= z[g] * f[g] + z[h] * f[h]
                for i in model.groups[h]]
        if near:
            basis = model.sensor_shapes[:, near]
            out[g] = max(subspace_mac(model.sensor_shapes[:, i], basis) for i in members)
    return out


def subspace_mac(shape: np.ndarray, basis: np.ndarray) -> float:
    """Share of ``shape`` inside the span of the columns of ``basis``: ``|P shape|^2 / |shape|^2``
    (the MAC when ``basis`` has one column)."""
    basis = np.asarray(basis).reshape(len(shape), -1)
    if basis.shape[1] == 1:
        return shape_mac(basis[:, 0], shape)
    q, r = np.linalg.qr(basis)
    rank = int(np.sum(np.abs(np.diag(r)) > 1e-9 * np.max(np.abs(np.diag(r)))))
    q = q[:, :rank]
    proj = q @ (q.conj().T @ shape)
    return float(np.real(np.vdot(proj, proj)) / np.real(np.vdot(shape, shape)))


def harmonics_of(machine: Machine, band_hz: tuple[float, float], *, ring_orders: int = 12,
                 pinion_orders: int = 12) -> list[Harmonic]:
    """Forced frequencies at the machine's speed inside the band: the gear mesh ``Z_g n / 60`` and
    its multiples, the first ``ring_orders`` orders of the cutterhead rotation ``n / 60`` (cutter
    passing, unbalance) and the first ``pinion_orders`` orders of the pinion rotation. Each owns
    the band of 1.5 cutterhead rotation frequencies about it: the loads turn with the cutterhead,
    so every forced line carries sidebands at +-n / 60."""
    n = machine.operation.speed_rpm / 60.0
    mesh = machine.ring.teeth * n
    pinion = mesh / machine.drive.pinion_teeth
    lo, hi = band_hz
    out = []
    for name, base, count in (("gear mesh", mesh, math.floor(hi / mesh) if mesh > 0 else 0),
                              ("cutterhead rotation", n, ring_orders), ("pinion rotation", pinion, pinion_orders)):
        for k in range(1, count + 1):
            f = k * base
            if lo <= f <= hi:
                out.append(Harmonic(f"{name} x{k}", f, 1.5 * n))
    return sorted(out, key=lambda h: h.frequency_hz)


@dataclass(frozen=True)
class ModeComparison:
    """Model groups against identified modes: the pairing, the MAC matrix, the differences."""

    model: ModelModes
    identification: Identification
    mac: np.ndarray
    """(identified modes, model groups) subspace MAC."""
    paired: tuple[int | None, ...]
    """For each model group, the identified mode paired with it (None: not found)."""
    observed: np.ndarray
    """For each model group, True when the sensors see it (its sensor shape is not negligible)."""
    excited: np.ndarray | None = None
    """For each model group, True when the cutting loads can excite it (module docstring)."""
    neighbour_mac: np.ndarray | None = None
    """For each model group, :func:`separability` among the excited groups."""

    def status(self, g: int) -> str:
        """``identified``, ``not excited``, ``not observable``, ``not separable`` or ``missed``."""
        j = self.paired[g]
        if j is not None and self.mac[j, g] >= MAC_FOUND:
            return "identified"
        if self.excited is not None and not self.excited[g]:
            return "not excited"
        if not self.observed[g]:
            return "not observable"
        if self.neighbour_mac is not None and self.neighbour_mac[g] >= MAC_FOUND:
            return "not separable"
        return "missed"

    def to_pandas(self) -> pd.DataFrame:
        """One row per model group: model and identified frequency and damping, difference, MAC."""
        rows = []
        for g, members in enumerate(self.model.groups):
            j = self.paired[g]
            fm = self.model.group_frequency(g)
            row = {"model_mode": self.model.group_label(g), "multiplicity": len(members), "model_hz": fm,
                   "model_damping": float(np.mean(self.model.damping_ratio[list(members)])),
                   "observed": bool(self.observed[g]), "identified_hz": math.nan, "identified_damping": math.nan,
                   "difference": math.nan, "mac": math.nan, "status": self.status(g),
                   "load_share": math.nan if self.model.load_share is None
                   else float(np.max(self.model.load_share[list(members)])),
                   "neighbour_mac": math.nan if self.neighbour_mac is None else float(self.neighbour_mac[g])}
            if j is not None:
                m = self.identification.modes[j]
                row.update(identified_hz=m.frequency_hz, identified_damping=m.damping_ratio,
                           difference=m.frequency_hz / fm - 1.0, mac=float(self.mac[j, g]))
            rows.append(row)
        return pd.DataFrame(rows)

    def unpaired(self) -> list[int]:
        """Identified modes paired with no model group."""
        used = {j for j in self.paired if j is not None}
        return [j for j in range(len(self.identification.modes)) if j not in used]

    def plot(self):
        """The MAC matrix (identified modes x model groups)."""
        from tbmdyn.analysis.figures.oma import mac_figure

        return mac_figure(self)


def compare_modes(identification: Identification, model: ModelModes, *, frequency_window: float = 0.05,
                  observe_threshold: float = 0.05, model_hz: Sequence[float] | None = None,
                  observability: Observability | None = None) -> ModeComparison:
    """Pair the model's mode groups with identified modes by MAC on the sensors.

    Parameters
    ----------
    identification : Identification
        :func:`tbmdyn.analysis.oma.identify` on the record's motion channels (same channel order as
        ``model``).
    model : ModelModes
        :func:`model_modes` for the same sensors.
    frequency_window : float
        A pair's frequencies differ by at most this fraction.
    observe_threshold : float
        A group is observed when some channel's value of its (sensor-scaled) shape reaches this
        fraction of the largest among all groups on that channel.
    model_hz : sequence of float, optional
        Frequencies to pair against instead of the model's (e.g. corrected for the integration
        step of a simulated record, :func:`tbmdyn.analysis.synthetic.newmark_frequency`).
    observability : Observability, optional
        :func:`tbmdyn.analysis.observability.observability` for the same sensors and band: a group
        is observed when that rule (the Cramér-Rao bound of its frequency from the record, the
        sensors and their noise) says so, instead of ``observe_threshold``.
    """
    if tuple(identification.channels) != model.channels:
        raise ValueError("the identification and the model modes must have the same channels")
    ng, ni = len(model.groups), len(identification.modes)
    fg = np.array([model.group_frequency(g) for g in range(ng)]) if model_hz is None else np.asarray(model_hz)
    mac = np.zeros((ni, ng))
    for j, m in enumerate(identification.modes):
        for g, members in enumerate(model.groups):
            mac[j, g] = subspace_mac(m.shape, model.sensor_shapes[:, list(members)])
    excited = None
    if model.load_share is not None:
        excited = np.array([np.max(model.load_share[list(m)]) >= EXCITATION_FLOOR for m in model.groups])
    near = np.abs(identification.frequencies_hz[:, None] / fg[None, :] - 1.0) <= frequency_window
    if excited is not None:  # a group the loads cannot excite is in no record: never paired
        near &= excited[None, :]
    cost = np.where(near, -mac, 10.0) if ni else np.zeros((0, ng))
    paired: list[int | None] = [None] * ng
    if ni:
        rows, cols = linear_sum_assignment(cost)
        for j, g in zip(rows, cols, strict=True):
            if cost[j, g] < 10.0:
                paired[g] = int(j)
    amp = np.array([np.max(np.abs(model.sensor_shapes[:, list(m)]), axis=1) for m in model.groups]).T
    # a channel's values per group, each mode scaled to unit modal mass: compare within a channel
    rel = amp / np.maximum(amp.max(axis=1, keepdims=True), 1e-300)
    observed = np.any(rel >= observe_threshold, axis=0)
    if observability is not None:
        for g in range(ng):
            k = observability.at(model.group_frequency(g))
            if k is None:
                raise ValueError(f"the observability has no group at {model.group_frequency(g):.4f} Hz: "
                                 f"another machine, sensor set or band")
            observed[g] = bool(observability.observable[k])
    return ModeComparison(model=model, identification=identification, mac=mac, paired=tuple(paired),
                          observed=observed, excited=excited, neighbour_mac=separability(model, excited))
