"""Mapping body loads (center block, splits) onto the generalized force vector of a TBM model."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from tbmdyn.model.labels import CENTER_DOFS, SPLIT_DOFS, dof_label
from tbmdyn.model.tbm import TBMModel


class BodyLoadsLike(Protocol):
    center: np.ndarray  # (nt, 6) along x, y, z, rx, ry, rz
    splits: np.ndarray  # (nt, n_splits, 3) along tau, mu, z


def load_indices(tbm: TBMModel) -> tuple[np.ndarray, np.ndarray]:
    """DOF indices of the center block (6) and of the splits (n_splits x 3)."""
    center = np.array([tbm.matrices.index(dof_label("center", d)) for d in CENTER_DOFS])
    n_splits = tbm.machine.cutterhead.split_count
    splits = np.array([[tbm.matrices.index(dof_label(f"split{i}", d)) for d in SPLIT_DOFS]
                       for i in range(1, n_splits + 1)], dtype=int).reshape(n_splits, 3)
    return center, splits


def generalized_load(tbm: TBMModel, loads: BodyLoadsLike, out: np.ndarray | None = None) -> np.ndarray:
    """(nt, n) generalized force: the body loads placed on their DOFs, zeros elsewhere."""
    center = np.atleast_2d(loads.center)
    nt = center.shape[0]
    f = np.zeros((nt, len(tbm.dofs))) if out is None else out
    ci, si = load_indices(tbm)
    f[:, ci] = center
    if si.size:
        splits = np.asarray(loads.splits).reshape(nt, *si.shape)
        f[:, si.reshape(-1)] = splits.reshape(nt, -1)
    return f
