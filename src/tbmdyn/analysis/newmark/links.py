"""Link forces on the integrator's output path: every step's force in chosen links, their full-rate
statistics, and their output rows thinned or filtered like the states (docs/model.md §9).

A link force is linear in the state except for the gear meshes, whose stiffness changes with the
contact state. About the static equilibrium ``x = x_s + y``::

    F = offset + S y + D v + W_m [dk_j (g_j.y + p_j) - k_j e_j]

with ``S = W diag(k_mean) G``, ``D = W diag(c) G``, ``offset = S x_s``, ``dk_j = k_j - k_mean_j``
the step's mesh stiffness minus its mean (the stiffness the step's equilibrium holds with: the
state's value, or the average over the step when the mesh switches inside it), ``p_j = g_j.x_s``
and ``e_j`` the transmission error: ``F_mesh = k_j(t) (g_j.x - e_j)``. The forces are computed by a
numba kernel (:func:`link_block`) from the blocks of steps the Newmark kernel writes in full, with
the nonzeros of S, D and the meshes' g only; a run without links pays nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from tbmdyn.analysis.newmark.decimate import FirDecimator, FirDesign
from tbmdyn.analysis.newmark.problem import BlockStats, MeshVariation


def _csr(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row pointers, column indices and values of the nonzeros of the rows of ``a``."""
    a = np.asarray(a, dtype=np.float64)
    rows, cols = np.nonzero(a)
    ptr = np.zeros(a.shape[0] + 1, np.int64)
    np.add.at(ptr, rows + 1, 1)
    return np.cumsum(ptr), cols.astype(np.int64), np.ascontiguousarray(a[rows, cols])


@dataclass(frozen=True, eq=False)
class LinkProbe:
    """What makes the link forces of one system from its states (module docstring).

    Attributes (SI): ``stiffness`` and ``damping`` ``(L, n)`` (S and D), ``offset`` ``(L,)``
    (the forces at the static state with the mean mesh stiffness), ``mesh_weights`` ``(L, m)``
    (each load's weight of each mesh force; ``m`` as the system's :class:`MeshVariation`).
    The products use the nonzeros only: a link touches a few DOFs, so a step's forces cost a
    few hundred multiplications, not ``L n``.
    """

    stiffness: np.ndarray
    damping: np.ndarray
    offset: np.ndarray
    mesh_weights: np.ndarray

    @property
    def n_links(self) -> int:
        return int(self.stiffness.shape[0])

    def sparse(self, mesh: MeshVariation | None) -> tuple[np.ndarray, ...]:
        """The kernel's arrays: S, D (CSR), the meshes' g (CSR), k_mean, preload, W_m by mesh (CSR)."""
        m = 0 if mesh is None else mesh.n_meshes
        weights = np.asarray(self.mesh_weights, dtype=np.float64).reshape(self.n_links, -1)[:, :m]
        if m == 0 or not np.any(weights):
            m = 0
        g = mesh.vectors[:m] if m else np.zeros((0, self.stiffness.shape[1]))
        k_mean = mesh.k_mean[:m] if m else np.zeros(0)
        preload = mesh.preload[:m] if m else np.zeros(0)
        return (*_csr(self.stiffness), *_csr(self.damping), *_csr(g), _writeable(k_mean),
                _writeable(preload), *_csr(weights.T))


def _writeable(a: np.ndarray) -> np.ndarray:
    """``a`` as a writeable C array (a copy if it is read-only, as a mesh's arrays are): one numba
    specialization of :func:`link_block` for every caller (each one compiles anew on a cold cache)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


@njit(cache=True, nogil=True, boundscheck=False)
def link_block(y, v, s_ptr, s_idx, s_val, d_ptr, d_idx, d_val, g_ptr, g_idx, g_val, k_mean, preload,
               w_ptr, w_idx, w_val, kstep, te, use_te, first_step, out_every, f, mesh_part, stats):
    """Link forces about the offset ``f[k]`` of the states ``y[k], v[k]`` (steps ``first_step + k``),
    added to the full-rate statistics of their output blocks ``stats[r, l]`` (sum, sum of
    squares, min, max); ``mesh_part[k, j]`` (if it has rows) receives the scalar mesh term
    ``dk_j (g_j.y + p_j) - k_j e_j``."""
    n_links = f.shape[1]
    n_mesh = k_mean.shape[0]
    for k in range(y.shape[0]):
        yk = y[k]
        vk = v[k]
        fk = f[k]
        for li in range(n_links):
            acc = 0.0
            for e in range(s_ptr[li], s_ptr[li + 1]):
                acc += s_val[e] * yk[s_idx[e]]
            for e in range(d_ptr[li], d_ptr[li + 1]):
                acc += d_val[e] * vk[d_idx[e]]
            fk[li] = acc
        for j in range(n_mesh):
            dk = kstep[k, j] - k_mean[j]
            sc = 0.0
            if dk != 0.0:
                d = preload[j]
                for e in range(g_ptr[j], g_ptr[j + 1]):
                    d += g_val[e] * yk[g_idx[e]]
                sc = dk * d
            if use_te:
                sc -= kstep[k, j] * te[k, j]
            if mesh_part.shape[0]:
                mesh_part[k, j] = sc
            if sc != 0.0:
                for e in range(w_ptr[j], w_ptr[j + 1]):
                    fk[w_idx[e]] += w_val[e] * sc
        st = stats[(first_step + k) // out_every]
        for li in range(n_links):
            x = fk[li]
            row = st[li]
            row[0] += x
            row[1] += x * x
            row[2] = min(row[2], x)
            row[3] = max(row[3], x)


class LinkRecorder:
    """One system's link forces: full-rate statistics per output block and the output rows.

    Fed in step order (:meth:`push`); the output rows are every ``output_every``-th step, or the
    FIR-filtered forces (the filter of the states) when ``fir`` is given. The filter is linear, so
    the filtered forces are ``offset + S y_f + D v_f`` of the filtered states plus the filtered mesh
    term: only the ``m`` mesh scalars go through the filter (:meth:`finish` composes the rest).
    With every step kept (``output_every = 1``) the output rows are the full-rate record and no
    separate statistics are kept.
    """

    def __init__(self, probe: LinkProbe, mesh: MeshVariation | None, n_steps: int, output_every: int,
                 fir: FirDesign | None):
        self.probe = probe
        self.mesh = mesh
        self.n_steps = n_steps
        self.output_every = output_every
        n_out = n_steps // output_every + 1
        L = probe.n_links
        self.out = np.empty((n_out, L))
        self.every_step = output_every == 1 and fir is None
        self.stats = np.zeros((1 if self.every_step else n_out, L, 4))
        self.stats[..., 2] = np.inf
        self.stats[..., 3] = -np.inf
        self.arrays = probe.sparse(mesh)
        m = self.arrays[9].shape[0]  # the meshes with a weight
        self.mesh_out = np.zeros((n_out if fir is not None else 0, m))
        self.decimator = None if fir is None or m == 0 else FirDecimator(fir, n_steps, self.mesh_out)
        self.filtered = fir is not None

    def push(self, first_step: int, y: np.ndarray, v: np.ndarray, kstep: np.ndarray | None,
             te: np.ndarray | None) -> None:
        """Add the states of steps ``first_step ..`` (rows of ``y``, ``v``)."""
        rows = y.shape[0]
        if not rows:
            return
        m = self.arrays[9].shape[0]  # meshes with a weight (k_mean)
        ks = np.zeros((rows, 0)) if kstep is None or m == 0 else _writeable(kstep[:, :m])
        use_te = te is not None and te.shape[0] > 0 and m > 0
        te_rows = _writeable(te[:, :m]) if use_te else np.zeros((rows, 0))
        if self.every_step:  # the output rows are the record: straight into them
            f = self.out[first_step : first_step + rows]
            every = self.n_steps + 1  # (statistics into the one unused block)
        else:
            f = np.empty((rows, self.probe.n_links))
            every = self.output_every
        part = np.empty((rows, m)) if self.decimator is not None else np.zeros((0, m))
        link_block(np.ascontiguousarray(y), np.ascontiguousarray(v), *self.arrays, ks, te_rows, use_te,
                   first_step, every, f, part, self.stats)
        if self.decimator is not None:
            self.decimator.push(part)
        elif not self.every_step and not self.filtered:
            thin_rows(self.out, first_step, f, self.output_every)

    def finish(self, y_out: np.ndarray, v_out: np.ndarray) -> tuple[np.ndarray, BlockStats | None]:
        """The output rows (with the offset) and the full-rate statistics (about the offset; None
        when every step is in the output). ``y_out``, ``v_out``: the system's output states (the
        filtered ones when filtering)."""
        if self.filtered:
            if self.decimator is not None:
                self.decimator.finish()
            p = self.probe
            self.out[:] = y_out @ p.stiffness.T
            if np.any(p.damping):
                self.out += v_out @ p.damping.T
            if self.mesh_out.shape[1]:
                self.out += self.mesh_out @ np.asarray(p.mesh_weights)[:, : self.mesh_out.shape[1]].T
        self.out += self.probe.offset
        if self.every_step:
            return self.out, None
        st = self.stats
        return (self.out,
                BlockStats(st[..., 0], st[..., 1], st[..., 2], st[..., 3], self.output_every, self.n_steps))


def thin_rows(out: np.ndarray, first_step: int, rows: np.ndarray, output_every: int) -> None:
    """Copy the rows of ``rows`` (steps ``first_step ..``) that are output steps into ``out``."""
    k0 = (-first_step) % output_every
    kept = rows[k0::output_every]
    r0 = (first_step + k0) // output_every
    out[r0 : r0 + kept.shape[0]] = kept
