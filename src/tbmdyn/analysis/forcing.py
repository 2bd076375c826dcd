"""Mapping body loads (center block, splits) onto the generalized force vector of a TBM model."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numba import njit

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


@njit(cache=True, nogil=True, boundscheck=False)
def _place_rows(center, splits, ci, si, add, sub, out):  # pragma: no cover - compiled
    """``out[i] = (loads of step i on their DOFs, 0 elsewhere) + add - sub``, row by row."""
    n = out.shape[1]
    for i in range(out.shape[0]):
        row = out[i]
        for j in range(n):
            row[j] = 0.0
        for k in range(ci.shape[0]):
            row[ci[k]] = center[i, k]
        for q in range(si.shape[0]):
            for d in range(si.shape[1]):
                row[si[q, d]] = splits[i, q, d]
        for j in range(n):
            row[j] = (row[j] + add[j]) - sub[j]


def generalized_rows(tbm: TBMModel, loads: BodyLoadsLike, add: np.ndarray, sub: np.ndarray,
                     out: np.ndarray | None = None) -> np.ndarray:
    """``generalized_load(tbm, loads) + add - sub`` (``add``, ``sub``: (n,) constant terms) in one
    pass over the rows, with the same operations in the same order (the same numbers, bitwise):
    the force rows the integrator takes, e.g. plus the motors' mean torque, less the static load.
    ``out``: a C-contiguous float array of at least ``(nt, n)`` to write into (its first rows are
    returned; a reused buffer saves the fresh memory's page faults), else a new array."""
    center = np.ascontiguousarray(np.atleast_2d(loads.center), dtype=np.float64)
    nt = center.shape[0]
    ci, si = load_indices(tbm)
    splits = np.ascontiguousarray(np.asarray(loads.splits, dtype=np.float64).reshape(nt, *si.shape))
    n = len(tbm.dofs)
    if out is None or out.dtype != np.float64 or not out.flags.c_contiguous or out.ndim != 2 or \
            out.shape[0] < nt or out.shape[1] != n:
        out = np.empty((nt, n))
    out = out[:nt]
    _place_rows(center, splits, ci.astype(np.int64), si.astype(np.int64),
                np.ascontiguousarray(add, dtype=np.float64), np.ascontiguousarray(sub, dtype=np.float64), out)
    return out
