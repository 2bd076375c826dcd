"""The sparse path of the Newmark integration, for large drive trains (hundreds to thousands of DOF).

The dense path (:mod:`tbmdyn.analysis.newmark.kernels`) multiplies by a cached explicit inverse of
``K_hat`` per contact state: ``n^2`` operations per step, the fastest there is for the 64-DOF
machine, but 4e6 operations a step at 2,000 DOF. Here each contact state's ``K_hat`` is factored
once by a sparse LU (``scipy.sparse.linalg.splu``, fill-reducing column order) and every step
does two sparse triangular solves with the cached factors, plus the sparse products with M and C:
work proportional to the factors' nonzeros, about ``n`` times a small band width for a drive
train. Everything else is the dense path's, operation for operation (docs/model.md §4): the same
contact states and step stiffness (:func:`~tbmdyn.analysis.newmark.kernels.contact_slots`), the
start acceleration made consistent with the step's mesh stiffness, the switching meshes'
averaged stiffness as a Woodbury correction of the end state's factor (with the cached
``K_hat^-1 g_j`` and ``G K_hat^-1 G^T``), the same output rows and full-rate statistics, the FIR
output filter and the link forces (every step into blocks of :data:`FILTER_BLOCK_STEPS`, through
the dense driver's decimators and link recorder). The two paths agree to rounding (a solve
instead of a product with the inverse: relative 1e-12 on a well-conditioned ``K_hat``).

:func:`integrate` (in :mod:`~tbmdyn.analysis.newmark.driver`) takes this path by itself for
``n >= SPARSE_MIN_DOF`` when ``K_hat`` is sparse (:func:`use_sparse`); the crossover is measured
by ``benchmarks/bench_dof_scaling.py``. ``integrate_batch`` and the seeds' product always take the dense
path (the same numbers at any size, at the dense cost).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tbmdyn.analysis.newmark.decimate import FirDecimator, design
from tbmdyn.analysis.newmark.kernels import accumulate, solve_small
from tbmdyn.analysis.newmark.links import LinkProbe, LinkRecorder, thin_rows
from tbmdyn.analysis.newmark.packing import (
    SystemModel,
    check_float,
    check_force_rows,
    check_int,
    dense_matrix,
    first_bad_dof,
)
from tbmdyn.analysis.newmark.problem import BlockStats, ForceCallable, MeshVariation, NewmarkResult, NonFiniteResponse

__all__ = ["SPARSE_MAX_DENSITY", "SPARSE_MIN_DOF", "SparseStateCache", "integrate_sparse", "lu_solve", "use_sparse"]

SPARSE_MIN_DOF = 192
"""Size from which :func:`integrate` uses the sparse path (the dense path wins below it): the
crossover measured by ``benchmarks/bench_dof_scaling.py`` on drive trains, 182-210 DOF over the
runs of benchmarks/README.md (the two paths within 10 % of each other from 160 to 225 DOF)."""
FILTER_BLOCK_STEPS = 4096
"""Steps per kernel call when every step is kept for the filter or the link forces (bounds the
buffers; the dense driver's block)."""
SPARSE_MAX_DENSITY = 0.05
"""Largest share of nonzeros of ``K + M + C`` (mesh vectors included) for the sparse path."""


def use_sparse(M: np.ndarray, C: np.ndarray, K: np.ndarray, mesh: MeshVariation | None) -> bool:
    """True when the sparse path is the faster: ``n >= SPARSE_MIN_DOF`` and a sparse ``K_hat``."""
    n = np.shape(M)[0]
    if n < SPARSE_MIN_DOF:
        return False
    pattern = (dense_matrix(M, "M") != 0) | (dense_matrix(C, "C") != 0) | (dense_matrix(K, "K_base") != 0)
    if mesh is not None and mesh.n_meshes:
        for g in mesh.vectors:
            idx = np.flatnonzero(g)
            pattern[np.ix_(idx, idx)] = True
    return int(pattern.sum()) <= SPARSE_MAX_DENSITY * n * n


@njit(cache=True, fastmath=False, nogil=True, boundscheck=False)
def lu_solve(l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c, rhs, y, out):
    """``out = K_hat^-1 rhs`` from the factors ``Pr K_hat Pc = L U`` (CSC, ``y`` a work vector).

    ``(Pr b)[perm_r[i]] = b[i]``; forward with L, backward with U, ``out[i] = y[perm_c[i]]``.
    """
    n = rhs.shape[0]
    for i in range(n):
        y[perm_r[i]] = rhs[i]
    for j in range(n):  # L y = Pr b (L's diagonal stored, one)
        yj = y[j]
        for e in range(l_ptr[j], l_ptr[j + 1]):
            i = l_idx[e]
            if i == j:
                yj /= l_val[e]
                y[j] = yj
        for e in range(l_ptr[j], l_ptr[j + 1]):
            i = l_idx[e]
            if i > j:
                y[i] -= l_val[e] * yj
    for j in range(n - 1, -1, -1):  # U z = y
        yj = y[j]
        for e in range(u_ptr[j], u_ptr[j + 1]):
            if u_idx[e] == j:
                yj /= u_val[e]
        y[j] = yj
        for e in range(u_ptr[j], u_ptr[j + 1]):
            i = u_idx[e]
            if i < j:
                y[i] -= u_val[e] * yj
    for i in range(n):
        out[i] = y[perm_c[i]]


@njit(cache=True, fastmath=False, nogil=True, boundscheck=False)
def sparse_chunk(X, V, A, F, k_first, k_stop, step0, slots, kstep, nsw, te_e, use_te, gvec, n_mesh,
                 m_ptr, m_idx, m_val, c_ptr, c_idx, c_val, c0, c1, c2, c3, c4, c5, dt, gamma,
                 fstate, kstate, ug, gug, minv_g, preload, kprev, eprev,
                 l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, perm_r, perm_c,
                 out_every, out_x, out_v, out_a, store_a, stats, write_full, full_off, full_x, full_v, full_a):
    """Advance one system through rows ``k_first .. k_stop - 1`` of a chunk (the operations of
    :func:`~tbmdyn.analysis.newmark.kernels.newmark_chunk`, the solve by the LU factors of slot
    ``s``: ``l_ptr[s]``, ``u_ptr[s]`` index the concatenated factors). With ``write_full`` every
    step's state goes to ``full_x/v/a[k - full_off]`` (the caller filters or thins it) instead of
    the kept rows. Returns the chunk row of the first non-finite step, or -1."""
    n = X.shape[0]
    g1 = 1.0 - gamma
    w = np.empty(n)
    u = np.empty(n)
    fh = np.empty(n)
    xn = np.empty(n)
    y = np.empty(n)
    m_cap = max(n_mesh, 1)
    sw = np.empty(m_cap, np.int64)
    swd = np.empty(m_cap)
    smat = np.empty((m_cap, m_cap))
    srhs = np.empty(m_cap)
    next_out = (step0 + k_first + out_every - 1) // out_every * out_every
    for k in range(k_first, k_stop):
        s = slots[k]
        for j in range(n_mesh):
            dk = kstep[k, j] - kprev[j]
            if dk != 0.0:
                acc = preload[j] - eprev[j]
                for i in range(n):
                    acc += gvec[j, i] * X[i]
                acc *= dk
                for i in range(n):
                    A[i] -= acc * minv_g[j, i]
                kprev[j] = kstep[k, j]
        for i in range(n):
            xi = X[i]
            vi = V[i]
            ai = A[i]
            w[i] = c0 * xi + c2 * vi + c3 * ai
            u[i] = c1 * xi + c4 * vi + c5 * ai
        for i in range(n):
            acc = 0.0
            for e in range(m_ptr[i], m_ptr[i + 1]):
                acc += m_val[e] * w[m_idx[e]]
            for e in range(c_ptr[i], c_ptr[i + 1]):
                acc += c_val[e] * u[c_idx[e]]
            fh[i] = (F[k, i] + fstate[s, i]) + acc
        if use_te:
            for j in range(n_mesh):
                cj = kstep[k, j] * te_e[k, j]
                for i in range(n):
                    fh[i] += cj * gvec[j, i]
        r = 0
        if nsw[k] > 0:
            for j in range(n_mesh):
                dk = kstep[k, j] - kstate[s, j]
                if dk != 0.0:
                    sw[r] = j
                    swd[r] = dk
                    r += 1
                    cj = dk * preload[j]
                    for i in range(n):
                        fh[i] -= cj * gvec[j, i]
        lu_solve(l_ptr[s], l_idx, l_val, u_ptr[s], u_idx, u_val, perm_r[s], perm_c[s], fh, y, xn)
        if r > 0:
            for p1 in range(r):
                ja = sw[p1]
                acc = 0.0
                for i in range(n):
                    acc += gvec[ja, i] * xn[i]
                srhs[p1] = swd[p1] * acc
                for p2 in range(r):
                    smat[p1, p2] = swd[p1] * gug[s, ja, sw[p2]]
                smat[p1, p1] += 1.0
            solve_small(smat, r, srhs)
            for p1 in range(r):
                cj = srhs[p1]
                ja = sw[p1]
                for i in range(n):
                    xn[i] -= cj * ug[s, ja, i]
        good = True
        for i in range(n):
            xi = xn[i]
            an = c0 * (xi - X[i]) - c2 * V[i] - c3 * A[i]
            vi = V[i] + dt * (g1 * A[i] + gamma * an)
            good &= (abs(xi) < np.inf) & (abs(vi) < np.inf) & (abs(an) < np.inf)
            w[i] = an
            u[i] = vi
        if not good:
            return k
        for i in range(n):
            X[i] = xn[i]
            V[i] = u[i]
            A[i] = w[i]
        accumulate(xn, stats[(step0 + k) // out_every])
        if use_te:
            for j in range(n_mesh):
                eprev[j] = te_e[k, j]
        if write_full:
            kf = k - full_off
            for i in range(n):
                full_x[kf, i] = X[i]
                full_v[kf, i] = V[i]
            if store_a:
                for i in range(n):
                    full_a[kf, i] = A[i]
        elif step0 + k == next_out:
            row = next_out // out_every
            next_out += out_every
            for i in range(n):
                out_x[row, i] = X[i]
                out_v[row, i] = V[i]
            if store_a:
                for i in range(n):
                    out_a[row, i] = A[i]
    return -1


class SparseStateCache:
    """Per contact state: the sparse LU factors of ``K_hat``, its parametric force, the meshes'
    stiffness and the Woodbury terms (the interface of the dense path's state cache)."""

    def __init__(self, K_hat_base: np.ndarray, mesh: MeshVariation | None, n: int):
        from scipy import sparse

        self.K_hat_base = sparse.csc_matrix(K_hat_base)
        self.mesh = mesh
        self.n = n
        self.m = 0 if mesh is None else mesh.n_meshes
        m1 = max(self.m, 1)
        self.count = 0
        self.known = np.zeros(0, np.int64)
        self.fstate = np.zeros((0, n))
        self.kstate = np.zeros((0, m1))
        self.ug = np.zeros((0, m1, n))
        self.gug = np.zeros((0, m1, m1))
        self.factors: list[tuple[np.ndarray, ...]] = []
        self._packed: tuple[np.ndarray, ...] | None = None

    def add(self, code: int) -> int:
        """Factor ``K_hat`` of contact state ``code`` into a new slot; returns the slot."""
        from scipy import sparse
        from scipy.sparse.linalg import splu

        n, m1, mesh = self.n, max(self.m, 1), self.mesh
        K_hat = self.K_hat_base
        fstate = np.zeros(n)
        kstate = np.zeros(m1)
        if mesh is not None and mesh.n_meshes:
            bits = ((code >> np.arange(mesh.n_meshes)) & 1).astype(bool)
            k_state = np.where(bits, mesh.k_high, mesh.k_low)
            dk = k_state - mesh.k_mean
            g = sparse.csr_matrix(mesh.vectors)
            K_hat = (K_hat + g.T @ sparse.diags(dk) @ g).tocsc()
            fstate = -(dk * mesh.preload) @ mesh.vectors
            kstate = k_state
        try:
            lu = splu(K_hat, permc_spec="MMD_AT_PLUS_A")
        except RuntimeError:
            raise ValueError(f"K_hat = K + a0 M + a1 C is singular in contact state {code:#x}; "
                             "check K, M, C and dt") from None
        L, U = lu.L.tocsc(), lu.U.tocsc()
        L.sort_indices()
        U.sort_indices()
        self.factors.append((L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data.copy(),
                             U.indptr.astype(np.int64), U.indices.astype(np.int64), U.data.copy(),
                             lu.perm_r.astype(np.int64), lu.perm_c.astype(np.int64)))
        ug = np.zeros((m1, n))
        gug = np.zeros((m1, m1))
        if mesh is not None and mesh.n_meshes:
            ug = np.ascontiguousarray(lu.solve(np.ascontiguousarray(mesh.vectors.T)).T)
            gug = mesh.vectors @ ug.T
        if not (np.all(np.isfinite(ug)) and np.all(np.isfinite(U.data))):
            raise ValueError(f"K_hat is numerically singular in contact state {code:#x}")
        self.known = np.append(self.known, np.int64(code))
        self.fstate = np.concatenate([self.fstate, fstate[None]])
        self.kstate = np.concatenate([self.kstate, kstate[None]])
        self.ug = np.concatenate([self.ug, ug[None]])
        self.gug = np.concatenate([self.gug, gug[None]])
        self.count += 1
        self._packed = None
        return self.count - 1

    def solve(self, slot: int, rhs: np.ndarray) -> np.ndarray:
        """``K_hat^-1 rhs`` of ``slot`` (the kernel's solve, for the replay of a failed step)."""
        lp, li, lv, up, ui, uv, pr, pc = self.factors[slot]
        out = np.empty(self.n)
        lu_solve(lp, li, lv, up, ui, uv, pr, pc, np.ascontiguousarray(rhs, dtype=np.float64), np.empty(self.n), out)
        return out

    def packed(self) -> tuple[np.ndarray, ...]:
        """The factors of every slot concatenated: ``l_ptr (S, n+1)``, ``l_idx``, ``l_val``,
        ``u_ptr``, ``u_idx``, ``u_val``, ``perm_r (S, n)``, ``perm_c (S, n)``."""
        if self._packed is None:
            out = []
            for part in (0, 3):
                offset = 0
                ptrs, idxs, vals = [], [], []
                for f in self.factors:
                    ptrs.append(f[part] + offset)
                    idxs.append(f[part + 1])
                    vals.append(f[part + 2])
                    offset += len(f[part + 1])
                out += [np.stack(ptrs), np.concatenate(idxs), np.concatenate(vals)]
            out += [np.stack([f[6] for f in self.factors]), np.stack([f[7] for f in self.factors])]
            self._packed = tuple(out)
        return self._packed


class SparseSystemModel(SystemModel):
    """A :class:`~tbmdyn.analysis.newmark.packing.SystemModel` whose contact states are sparse LU
    factors (:class:`SparseStateCache`), with M and C as CSR for the per-step products."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        from scipy import sparse

        self.m_csr = sparse.csr_matrix(self.M)
        self.c_csr = sparse.csr_matrix(self.C)
        self.k_sparse = sparse.csr_matrix(self.K)

    def start(self, c0: float, c1: float) -> None:
        K_hat = (self.k_sparse + c0 * self.m_csr + c1 * self.c_csr).toarray()
        self.cache = SparseStateCache(K_hat, self.mesh, self.n)
        if self.mesh is None:
            self.cache.add(0)


def _csr(A) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return A.indptr.astype(np.int64), A.indices.astype(np.int64), np.ascontiguousarray(A.data, dtype=np.float64)


def _emit_block(decimators: list, full: list[np.ndarray], out_x: np.ndarray, out_v: np.ndarray, out_a: np.ndarray,
                thin: bool, i_start: int, k_lo: int, k_hi: int, output_every: int, thinned: int) -> int:
    """Chunk rows ``k_lo .. k_hi - 1`` of the full-rate block to the filters, or thinned into the
    kept rows (``thin``: full blocks without a filter); the kept rows written so far."""
    rows = k_hi - k_lo
    if rows <= 0:
        return thinned
    for dec, buf in zip(decimators, full, strict=False):
        dec.push(buf[:rows])
    if thin:
        for out, buf in zip((out_x, out_v, out_a), full, strict=True):
            if out.shape[0] and buf.shape[0]:
                thin_rows(out, i_start + k_lo, buf[:rows], output_every)
        thinned = (i_start + k_hi - 1) // output_every + 1
    return thinned


def integrate_sparse(M: np.ndarray, C: np.ndarray, K_base: np.ndarray, force: np.ndarray | ForceCallable,
                     dt: float, n_steps: int, *, mesh: MeshVariation | None = None, beta: float = 0.25,
                     gamma: float = 0.5, x0: np.ndarray | None = None, v0: np.ndarray | None = None,
                     a0: np.ndarray | None = None, t0: float = 0.0, output_every: int = 1,
                     chunk_steps: int = 65536, store_acceleration: bool = False, on_chunk=None,
                     mesh_stiffness0: np.ndarray | None = None, output_filter: str = "none",
                     links: LinkProbe | None = None) -> NewmarkResult:
    """:func:`~tbmdyn.analysis.newmark.driver.integrate` by the sparse path (same arguments and
    result to rounding, the ``"fir"`` output filter and the link forces included; the
    ``"newmark"`` scheme only).

    Examples
    --------
    A chain of 200 unit masses and springs, fixed at one end, pulled at the other by a constant
    force: the static deflection of the free end is ``n F / k``, the dynamic response (no damping)
    swings about it and reaches at most twice it.

    >>> import numpy as np
    >>> from tbmdyn.analysis.newmark.sparse import integrate_sparse
    >>> n, k = 200, 1e4
    >>> K = 2 * k * np.eye(n) - k * np.eye(n, k=1) - k * np.eye(n, k=-1)
    >>> K[-1, -1] = k
    >>> f = np.zeros((2001, n)); f[:, -1] = 1.0
    >>> res = integrate_sparse(np.eye(n), np.zeros((n, n)), K, f, 1e-3, 2000)
    >>> bool(0 < res.displacement[:, -1].max() <= 2 * n / k * 1.0001)
    True
    """
    if output_filter not in ("none", "fir"):
        raise ValueError(f"output_filter: must be 'none' or 'fir', got {output_filter!r}")
    model = SparseSystemModel(M, C, K_base, mesh, x0, v0, a0, mesh_stiffness0)
    dt, t0, beta, gamma = (check_float(v, name) for v, name in ((dt, "dt"), (t0, "t0"), (beta, "beta"),
                                                                 (gamma, "gamma")))
    n_steps = check_int(n_steps, "n_steps", 0)
    output_every = check_int(output_every, "output_every", 1)
    chunk_steps = check_int(chunk_steps, "chunk_steps", 1)
    if dt <= 0.0 or not 0.0 < beta <= 0.5 or not 0.5 <= gamma <= 1.0:
        raise ValueError(f"dt > 0, 0 < beta <= 0.5, 0.5 <= gamma <= 1 required; got {dt}, {beta}, {gamma}")
    n = model.n
    if callable(force):
        force_fn = force
    else:
        force_arr = np.ascontiguousarray(force, dtype=np.float64)
        if force_arr.shape != (n_steps + 1, n):
            raise ValueError(f"force: expected shape (n_steps + 1, n) = {(n_steps + 1, n)}, got {force_arr.shape}")

        def force_fn(i_start: int, i_stop: int) -> np.ndarray:
            return force_arr[i_start:i_stop]

    def force_rows(i_start: int, i_stop: int) -> np.ndarray:
        rows = check_force_rows(force_fn(i_start, i_stop), i_start, n, t0, dt)[0]
        if rows.shape[0] != i_stop - i_start:
            raise ValueError(f"force({i_start}, {i_stop}): expected {i_stop - i_start} rows, got {rows.shape[0]}")
        return rows

    co = (1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt), 1.0 / (2.0 * beta) - 1.0,
          gamma / beta - 1.0, dt * (gamma / (2.0 * beta) - 1.0))  # Newmark's a0 .. a5 (package docstring)
    model.start(co[0], co[1])
    cache = model.cache
    n_out = n_steps // output_every + 1
    X, V = model.x.copy(), model.v.copy()
    out_x = np.empty((n_out, n))
    out_v = np.empty((n_out, n))
    out_a = np.empty((n_out if store_acceleration else 0, n))
    stats = np.zeros((n_out, n, 4))
    stats[..., 2] = np.inf
    stats[..., 3] = -np.inf
    m_ptr, m_idx, m_val = _csr(model.m_csr)
    c_ptr, c_idx, c_val = _csr(model.c_csr)
    gvec = model.gvec if model.n_mesh else np.zeros((1, n))
    minv_g = model.minv_g if model.n_mesh else np.zeros((1, n))
    preload = model.preload if model.n_mesh else np.zeros(1)

    fir = design(output_every) if output_filter == "fir" and output_every > 1 else None
    recorder = None if links is None else LinkRecorder(links, model.mesh, n_steps, output_every, fir)
    write_full = fir is not None or (recorder is not None and output_every > 1)  # every step kept, then filtered
    sub = FILTER_BLOCK_STEPS if write_full else chunk_steps
    full = [np.empty((sub if write_full else 0, n)) for _ in range(3)]
    if not write_full or not store_acceleration:
        full[2] = np.empty((0, n))
    decimators = [] if fir is None else [FirDecimator(fir, n_steps, out) for out in (out_x, out_v, out_a)
                                         if out.shape[0]]

    i_start, i_stop = 0, min(chunk_steps, n_steps + 1)
    F = force_rows(i_start, i_stop)
    terms = model.chunk_terms(t0, dt, i_start, i_stop)
    A = model.initial_acceleration(F[0], int(terms[0][0]), terms[3], t0)
    if not np.all(np.isfinite(A)):
        raise _failure(model, 0, [[A]], t0, dt, out_x, out_v, out_a, X, V, A, output_every, store_acceleration, 1)
    kprev, eprev = model.kprev, model.eprev
    out_x[0], out_v[0] = X, V
    if store_acceleration:
        out_a[0] = A
    stats[0] = np.stack([X, X * X, X, X], axis=-1)
    if recorder is not None:
        recorder.push(0, X[None], V[None], kprev[None], eprev[None])
    for dec, state in zip(decimators, (X, V, A), strict=False):
        dec.push(state[None])
    thinned = 1  # output rows written so far from full blocks (row 0: the initial state)
    while True:
        slots, kstep, nsw, te = terms
        if kstep.shape[1] == 0:
            kstep = np.zeros((len(slots), 1))
        te_e = te if model.use_te else np.zeros((0, 1))
        for k_lo in range(1 if i_start == 0 else 0, F.shape[0], sub):
            k_hi = min(F.shape[0], k_lo + sub)
            bad = sparse_chunk(X, V, A, F, k_lo, k_hi, i_start, slots, kstep, nsw, te_e, model.use_te,
                               gvec, model.n_mesh, m_ptr, m_idx, m_val, c_ptr, c_idx, c_val, *co, dt, gamma,
                               cache.fstate, cache.kstate, cache.ug, cache.gug, minv_g, preload, kprev, eprev,
                               *cache.packed(), output_every, out_x, out_v, out_a, store_acceleration, stats,
                               write_full, k_lo, *full)
            if bad >= 0:
                thinned = _emit_block(decimators, full, out_x, out_v, out_a, write_full and fir is None, i_start,
                                      k_lo, bad, output_every, thinned)  # the block's steps before the failure
                step = i_start + bad
                w, u = co[0] * X + co[2] * V + co[3] * A, co[1] * X + co[4] * V + co[5] * A
                with np.errstate(all="ignore"):
                    fh = F[bad] + cache.fstate[slots[bad]] + model.m_csr @ w + model.c_csr @ u
                    xn = cache.solve(int(slots[bad]), np.where(np.isfinite(fh), fh, 0.0))
                rows = decimators[0].next_row if decimators else thinned if write_full else None
                raise _failure(model, step, [[w, u], [fh], [xn]], t0, dt, out_x, out_v, out_a, X, V, A, output_every,
                               store_acceleration, rows)
            thinned = _emit_block(decimators, full, out_x, out_v, out_a, write_full and fir is None, i_start,
                                  k_lo, k_hi, output_every, thinned)
            rows = k_hi - k_lo
            if recorder is not None:
                src = (full[0][:rows], full[1][:rows]) if write_full else (
                    out_x[i_start + k_lo : i_start + k_hi], out_v[i_start + k_lo : i_start + k_hi])
                recorder.push(i_start + k_lo, *src, terms[1][k_lo:k_hi], te[k_lo:k_hi] if model.use_te else None)
        if on_chunk is not None and i_stop > 1:
            on_chunk(i_stop - 1, n_steps)
        if i_stop > n_steps:
            break
        i_start, i_stop = i_stop, min(i_stop + chunk_steps, n_steps + 1)
        F = force_rows(i_start, i_stop)
        terms = model.chunk_terms(t0, dt, i_start, i_stop)
    for dec in decimators:
        dec.finish()
    recorded = None if recorder is None else recorder.finish(out_x, out_v)
    idx = np.arange(n_out, dtype=np.int64) * output_every
    return NewmarkResult(
        time=t0 + idx * dt, displacement=out_x, velocity=out_v, acceleration=out_a if store_acceleration else None,
        x_final=X.copy(), v_final=V.copy(), a_final=A.copy(), t_final=t0 + n_steps * dt, steps=n_steps,
        factorizations=cache.count, step_indices=idx,
        mesh_stiffness_final=kprev[: model.n_mesh].copy() if model.n_mesh else None,
        block_stats=BlockStats(*(stats[:, :, c] for c in range(4)), output_every, n_steps),
        filter_attrs={} if fir is None else fir.describe(dt),
        link_forces=None if recorded is None else recorded[0], link_stats=None if recorded is None else recorded[1])


def _failure(model, step, stages, t0, dt, out_x, out_v, out_a, X, V, A, output_every, store_a,
             written: int | None) -> NonFiniteResponse:
    """The exception for a non-finite state at ``step``; its partial result holds the output rows
    before it (at most ``written``: the rows filtered or thinned so far, None: every kept row)."""
    dof = first_bad_dof(stages)
    t_bad = t0 + step * dt
    rows = (step - 1) // output_every + 1 if step > 0 else 1
    if written is not None:
        rows = min(rows, written)
    partial = NewmarkResult(
        time=t0 + np.arange(rows) * output_every * dt, displacement=out_x[:rows], velocity=out_v[:rows],
        acceleration=out_a[:rows] if store_a else None, x_final=X.copy(), v_final=V.copy(), a_final=A.copy(),
        t_final=t0 + max(step - 1, 0) * dt, steps=max(step - 1, 0), factorizations=model.cache.count,
        step_indices=np.arange(rows) * output_every)
    return NonFiniteResponse(
        f"the response became non-finite at DOF {dof} at t = {t_bad:.9g} s (step {step}); the system or the time "
        "step is unstable, or the loads are too large", dof_index=dof, time=t_bad, step=step, partial=partial,
        system=None)
