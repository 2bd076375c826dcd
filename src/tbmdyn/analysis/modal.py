"""Modal analysis (docs/model.md §10): all modes, rigid flags, energy distribution, class labels.

Solves the dense generalized symmetric eigenproblem ``K phi = w^2 M phi`` (LAPACK via
:func:`scipy.linalg.eigh`), modes mass-normalized (``phi^T M phi = 1``). The kinetic-energy
fraction of DOF i in mode k is ``phi_ik (M phi_k)_i``; they sum to one over the DOFs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import scipy.linalg as sla

from tbmdyn.display import ResultDisplay, fmt
from tbmdyn.model.eigen import canonical_repeated_modes, generic_form
from tbmdyn.model.labels import (
    GROUP_NAMES,
    MOTION_CLASSES,
    bodies_of,
    body_group,
    body_of,
    motion_class,
    tbm_vocabulary,
)
from tbmdyn.model.rigid import RigidStructure, rigid_flags
from tbmdyn.model.system import RIGID_TOLERANCE, Matrices

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from tbmdyn.analysis.damped import ModeDamping

__all__ = ["RIGID_TOLERANCE", "ModalResult", "modal_analysis", "stiffness_sensitivity", "with_damping"]

@dataclass(frozen=True, repr=False)
class ModalResult(ResultDisplay):
    """Natural frequencies and mass-normalized modes with their energy distribution.

    ``shapes[:, k]`` is mode k (0-based here; 1-based ``index`` in tables and JSON).
    ``damping_ratio`` (when computed by :func:`with_damping`) is each mode's damping ratio in the
    damped time-domain system, from its complex eigenvalues, the complex mode paired by MAC.

    Examples
    --------
    >>> import tbmdyn
    >>> modes = tbmdyn.modal(tbmdyn.load_machine()).modes
    >>> round(float(modes.frequencies_hz[8]), 2), modes.n_modes
    (17.56, 64)
    """

    dofs: tuple[str, ...]
    eigenvalues: np.ndarray
    shapes: np.ndarray
    rigid: np.ndarray
    mass: np.ndarray = field(repr=False)
    damping_ratio: np.ndarray | None = None
    damping: ModeDamping | None = field(default=None, repr=False)
    """Damped natural and damped frequency, log decrement and MAC of each mode's complex mode."""

    def _display_items(self) -> list[tuple[str, str]]:
        elastic = [float(f) for f, r in zip(self.frequencies_hz, self.rigid, strict=True) if not r]
        return [("dofs", str(len(self.dofs))), ("rigid", str(int(np.sum(self.rigid)))),
                ("first_elastic_hz", fmt(elastic[:4]))]

    @property
    def n_modes(self) -> int:
        """Number of modes (= number of DOFs)."""
        return len(self.eigenvalues)

    @cached_property
    def frequencies_hz(self) -> np.ndarray:
        """Natural frequencies in Hz, ascending; rigid modes reported as exactly 0."""
        w2 = np.where(self.rigid, 0.0, np.clip(self.eigenvalues, 0.0, None))
        return np.sqrt(w2) / (2 * math.pi)

    @cached_property
    def bodies(self) -> tuple[str, ...]:
        """Body names in DOF order (:func:`tbmdyn.model.labels.bodies_of`)."""
        return tuple(bodies_of(self.dofs))

    @cached_property
    def energy_by_dof(self) -> pd.DataFrame:
        """Kinetic-energy fraction: rows = modes (index from 1), columns = DOF labels."""
        e = self.shapes * (self.mass @ self.shapes)
        e = e / e.sum(axis=0, keepdims=True)
        return pd.DataFrame(e.T, index=pd.RangeIndex(1, self.n_modes + 1, name="mode"),
                            columns=list(self.dofs))

    @cached_property
    def energy_by_body(self) -> pd.DataFrame:
        """Kinetic-energy fraction per body (rows = modes, columns = bodies)."""
        owners = [body_of(label) for label in self.dofs]
        return self.energy_by_dof.T.groupby(owners, sort=False).sum().T[list(self.bodies)]

    @cached_property
    def energy_by_group(self) -> pd.DataFrame:
        """Kinetic-energy fraction per body group (splits, pinions, motors, ... together)."""
        by_body = self.energy_by_body
        groups = [body_group(b) for b in by_body.columns]
        return by_body.T.groupby(groups, sort=False).sum().T

    @cached_property
    def energy_by_class(self) -> pd.DataFrame:
        """Kinetic-energy fraction per motion class (torsional, lateral, axial, overturning)."""
        classes = [motion_class(label) for label in self.dofs]
        out = self.energy_by_dof.T.groupby(classes).sum().T
        return out.reindex(columns=list(MOTION_CLASSES), fill_value=0.0)

    @cached_property
    def classes(self) -> tuple[str, ...]:
        """A label per mode, e.g. ``"torsional: motors"`` or ``"lateral: center block, ring gear"``."""
        labels = []
        tbm = tbm_vocabulary(self.bodies)
        by_class = self.energy_by_class.to_numpy()
        by_group = self.energy_by_group if tbm else self.energy_by_body
        names = list(by_group.columns)
        for k in range(self.n_modes):
            if self.rigid[k]:
                turning = "drive rotation" if tbm else "rotation"
                labels.append("rigid body: " + (turning if by_class[k, 0] > 0.5 else "free"))
                continue
            # rounded: a repeated mode can split its energy exactly in half, and rounding must not pick
            motion = MOTION_CLASSES[int(np.argmax(np.round(by_class[k], 9)))]
            row = by_group.iloc[k].to_numpy()
            order = np.argsort(-np.round(row, 9), kind="stable")
            main = [names[i] for i in order[:3] if row[i] >= 0.2] or [names[order[0]]]
            labels.append(f"{motion}: " + ", ".join(GROUP_NAMES.get(g, g) if tbm else g for g in main))
        return tuple(labels)

    def table(self, n: int | None = None) -> pd.DataFrame:
        """Frequency table: mode, Hz, rigid, class, dominant body and its energy fraction."""
        by_body = self.energy_by_body
        top = by_body.idxmax(axis=1)
        rows = {
            "frequency_hz": self.frequencies_hz,
            "rigid": self.rigid,
            "class": self.classes,
            "dominant_body": top.to_numpy(),
            "dominant_fraction": by_body.max(axis=1).to_numpy(),
        }
        if self.damping_ratio is not None:
            rows["damping_ratio"] = self.damping_ratio
        frame = pd.DataFrame(rows, index=pd.RangeIndex(1, self.n_modes + 1, name="mode"))
        return frame if n is None else frame.head(n)

    def plot(self, kind: str = "energy", *, n: int | None = None) -> Figure:
        """Draw the modes as a :class:`matplotlib.figure.Figure` (no pyplot, no GUI needed).

        Parameters
        ----------
        kind : {"energy", "shapes"}
            ``"energy"``: the kinetic-energy fraction of every body in every mode as a heat map
            (the paper's Fig. 10); ``"shapes"``: the lowest elastic modes as bar charts of each
            DOF's signed share of the mode's kinetic energy, coloured by motion class.
        n : int, optional
            ``"energy"``: show the lowest ``n`` modes (default all); ``"shapes"``: the lowest
            ``n`` elastic modes (default 6).

        Returns
        -------
        matplotlib.figure.Figure
            ``"energy"``: one heat-map axes (x: mode number, y: body) and its colour bar;
            ``"shapes"``: one axes per mode, the x axis labelled with the DOFs.

        Examples
        --------
        >>> from tbmdyn import api
        >>> modes = api.modal(api.load_machine(None)).modes
        >>> fig = modes.plot("shapes", n=3)
        >>> len(fig.axes)
        3
        >>> fig.savefig("modes.png")  # doctest: +SKIP
        """
        from tbmdyn.analysis.figures import modal as figures

        if kind == "energy":
            return figures.plot_energy_heatmap(self, n)
        if kind == "shapes":
            return figures.plot_mode_shapes(self, 6 if n is None else n)
        raise ValueError(f"kind must be 'energy' or 'shapes', got {kind!r}")

    def to_xarray(self):
        """An :class:`xarray.Dataset` with frequencies, shapes and energy fractions."""
        import xarray as xr

        modes = np.arange(1, self.n_modes + 1)
        return xr.Dataset(
            {
                "frequency": ("mode", self.frequencies_hz, {"units": "Hz"}),
                "rigid": ("mode", self.rigid),
                "shape": (("dof", "mode"), self.shapes, {"normalization": "mass"}),
                "energy": (("mode", "dof"), self.energy_by_dof.to_numpy()),
                "energy_body": (("mode", "body"), self.energy_by_body.to_numpy()),
            },
            coords={"mode": modes, "dof": list(self.dofs), "body": list(self.bodies),
                    "class": ("mode", list(self.classes))},
        )

    def mode_records(self, n: int | None = None) -> list[dict]:
        """JSON-ready records per mode (docs/formats.md ``modes``)."""
        count = self.n_modes if n is None else min(n, self.n_modes)
        by_body, by_dof, by_class = self.energy_by_body, self.energy_by_dof, self.energy_by_class
        out = []
        for k in range(count):
            out.append({
                "index": k + 1,
                "frequency_hz": float(self.frequencies_hz[k]),
                "rigid": bool(self.rigid[k]),
                "class": self.classes[k],
                "damping_ratio": None if self.damping_ratio is None else float(self.damping_ratio[k]),
                **({} if self.damping is None else {
                    "damped_frequency_hz": float(self.damping.damped_frequency_hz[k]),
                    "damped_natural_frequency_hz": float(self.damping.natural_frequency_hz[k]),
                    "log_decrement": float(self.damping.log_decrement[k]),
                    "damping_mac": float(self.damping.mac[k])}),
                "energy_by_class": {c: float(v) for c, v in by_class.iloc[k].items()},
                "energy_by_body": {b: float(v) for b, v in by_body.iloc[k].items()},
                "energy_by_dof": {d: float(v) for d, v in by_dof.iloc[k].items()},
            })
        return out


def kinetic_energy_forms(M: np.ndarray, dofs: tuple[str, ...]) -> list:
    """The forms that make repeated modes unique (:mod:`tbmdyn.model.eigen`): the kinetic energy of
    each motion class in :data:`MOTION_CLASSES` order, so a repeated pair of a torsional and a
    lateral motion comes out as the most torsional mode first, whatever basis LAPACK returned;
    then :func:`tbmdyn.model.eigen.generic_form` for what the classes leave tied."""
    def class_energy(weight: np.ndarray):
        S = 0.5 * (weight[:, None] * M + M * weight[None, :])
        return lambda V: V.T @ S @ V
    classes = np.array([motion_class(label) for label in dofs])
    return [*(class_energy((classes == c).astype(float)) for c in MOTION_CLASSES), generic_form(M)]


def modal_analysis(matrices: Matrices, *, structure: RigidStructure | None = None) -> ModalResult:
    """All natural frequencies and mass-normalized modes of ``matrices`` (M, K).

    ``structure``: the rigid structure of ``matrices.G`` if already known
    (:func:`tbmdyn.model.rigid.rigid_structure`).
    """
    M, K = matrices.M, matrices.K
    w2, phi = sla.eigh(K, M)
    rigid = rigid_flags(w2, matrices.G, structure=structure)  # from the null space of G, not the size of w2
    phi = canonical_repeated_modes(w2, phi, kinetic_energy_forms(M, matrices.dofs), rigid_count=int(rigid.sum()))
    # eigh returns M-orthonormal vectors; fix the sign so the largest component is positive
    big = np.argmax(np.abs(phi), axis=0)
    phi = phi * np.sign(phi[big, np.arange(phi.shape[1])])
    return ModalResult(dofs=matrices.dofs, eigenvalues=w2, shapes=phi, rigid=rigid, mass=M)


def with_damping(modes: ModalResult, C: np.ndarray, K: np.ndarray) -> ModalResult:
    """``modes`` with each mode's damping ratio in the damped system (``modes.mass``, C, K).

    The complex eigenvalues of the first-order system (:mod:`tbmdyn.analysis.damped`) give the
    ratios; each undamped mode takes the complex mode it matches by MAC, one to one. Pass the
    time-domain C, K (speed loops included: :func:`tbmdyn.analysis.response.speed_loop_matrices`).
    """
    from tbmdyn.analysis.damped import mode_damping

    damping = mode_damping(modes.shapes, modes.mass, C, K)
    return dataclasses.replace(modes, damping_ratio=damping.ratio, damping=damping)


def stiffness_sensitivity(modes: ModalResult, matrices: Matrices) -> pd.DataFrame:
    """Logarithmic sensitivity of each natural frequency to each link stiffness, ``d f / d ln k``.

    From ``d w / d p = phi^T (dK/dp - w^2 dM/dp) phi / (2 w)`` (docs/model.md §10) with
    ``dK/dk_l = g_l g_l^T``: ``d f_k / d ln k_l = f_k * k_l (g_l . phi_k)^2 / (2 w_k^2)``, i.e. half
    the frequency times the share of the mode's strain energy stored in link l (the shares of a
    mode sum to one). Rows: modes (from 1); columns: link names; rigid modes are zero. Units: Hz.
    """
    strain = matrices.k[:, None] * (matrices.G @ modes.shapes) ** 2  # (links, modes)
    w2 = np.where(modes.rigid, np.inf, modes.eigenvalues)
    sens = (modes.frequencies_hz / (2.0 * w2))[None, :] * strain
    return pd.DataFrame(sens.T, index=pd.RangeIndex(1, modes.n_modes + 1, name="mode"),
                        columns=list(matrices.link_names))
