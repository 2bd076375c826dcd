"""The numba kernel of many load realisations of one system, the realisations side by side.

The exact product's kernel for blocks of at least
:data:`tbmdyn.analysis.newmark.seeds.COLUMNS_FROM` realisations that do not keep every step for
the filter (otherwise, and for the BLAS product, :mod:`tbmdyn.analysis.newmark.seed_kernels`,
one realisation per row, is faster).

B realisations (seeds) of one system share its contact-state sequence (a function of time alone),
so they share every cached inverse, the step stiffnesses and the switching corrections; only the
force rows and the states differ. :func:`seed_columns_chunk` advances all B states through a chunk of
steps. The states are laid out ``(n, B)``: row ``i`` holds DOF ``i`` of every realisation, so each
realisation is a column and every loop of a step runs over the realisations innermost, in SIMD
lanes. A lane does, for its realisation, exactly the floating-point operations of
:func:`tbmdyn.analysis.newmark.kernels.newmark_chunk` on a single system, in the same order:
:func:`exact_product` sums every entry of a dense product in the order of
:func:`~tbmdyn.analysis.newmark.kernels.axpy_matvec` (blocks of eight terms, each block a fixed
tree) while one matrix entry is applied to all B columns; the reductions of the mesh updates and of
the switching correction become B-wide vector sums with each lane's order unchanged; the small
Woodbury system is factored once and its eliminations applied to every column. The results are
therefore bitwise those of separate runs. (The BLAS product runs the row kernel of
:mod:`tbmdyn.analysis.newmark.seed_kernels`: its BLAS-3 products are faster on rows.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

ROW_TILE = 32
"""Rows of the product's output kept in L1 while all of ``Y`` streams past them (32 rows of 64
columns: 16 KiB; 8, 16 and 64 measured no faster, on a busy machine)."""


def exact_product(At, Y, out, fresh):
    """``out += At.T @ Y`` over the columns of ``Y`` ``(n, B)``: :func:`axpy_matvec`'s sums per column.

    ``out[i, b]`` receives, for every column ``b``, the partial sums of ``axpy_matvec(At, Y[:, b],
    out[:, b])`` in the same order: per block of eight rows of ``At`` a fixed tree of eight
    products, the blocks added to ``out`` in ascending order. The output rows go in tiles of
    :data:`ROW_TILE` (held in L1 through all the blocks), each block's eight rows of ``Y`` serve
    every row of the tile, and the loop over the columns is innermost, so one matrix entry serves
    every column and a SIMD register's lanes hold different columns. ``fresh``: ``out`` is taken as
    zeros (the first block is added to 0.0 instead of read from ``out``: the same sums).
    """
    n = Y.shape[0]
    m = out.shape[0]
    nb = Y.shape[1]
    for i0 in range(0, m, ROW_TILE):
        i1 = min(m, i0 + ROW_TILE)
        j = 0
        while j + 8 <= n:
            first = fresh and j == 0
            for i in range(i0, i1):
                k0 = At[j, i]
                k1 = At[j + 1, i]
                k2 = At[j + 2, i]
                k3 = At[j + 3, i]
                k4 = At[j + 4, i]
                k5 = At[j + 5, i]
                k6 = At[j + 6, i]
                k7 = At[j + 7, i]
                if first:
                    for b in range(nb):
                        out[i, b] = 0.0 + (
                            ((k0 * Y[j, b] + k1 * Y[j + 1, b]) + (k2 * Y[j + 2, b] + k3 * Y[j + 3, b]))
                            + ((k4 * Y[j + 4, b] + k5 * Y[j + 5, b]) + (k6 * Y[j + 6, b] + k7 * Y[j + 7, b])))
                else:
                    for b in range(nb):
                        out[i, b] += (((k0 * Y[j, b] + k1 * Y[j + 1, b]) + (k2 * Y[j + 2, b] + k3 * Y[j + 3, b]))
                                      + ((k4 * Y[j + 4, b] + k5 * Y[j + 5, b]) + (k6 * Y[j + 6, b] + k7 * Y[j + 7, b])))
            j += 8
        while j < n:
            first = fresh and j == 0
            for i in range(i0, i1):
                kj = At[j, i]
                for b in range(nb):
                    out[i, b] = (0.0 if first else out[i, b]) + kj * Y[j, b]
            j += 1


def solve_small_columns(S, r, R):
    """Solve ``S[:r, :r] Y = R[:r]`` in place for every column of ``R``: :func:`solve_small`'s
    operations (its pivots, eliminations and back substitution) applied to each column."""
    nb = R.shape[1]
    for c in range(r):
        piv = c
        for q in range(c + 1, r):
            if abs(S[q, c]) > abs(S[piv, c]):
                piv = q
        if piv != c:
            for q in range(r):
                tmp = S[c, q]
                S[c, q] = S[piv, q]
                S[piv, q] = tmp
            for b in range(nb):
                tmp = R[c, b]
                R[c, b] = R[piv, b]
                R[piv, b] = tmp
        for q in range(c + 1, r):
            f = S[q, c] / S[c, c]
            for e in range(c, r):
                S[q, e] -= f * S[c, e]
            for b in range(nb):
                R[q, b] -= f * R[c, b]
    for c in range(r - 1, -1, -1):
        for b in range(nb):
            acc = R[c, b]
            for e in range(c + 1, r):
                acc -= S[c, e] * R[e, b]
            R[c, b] = acc / S[c, c]


def load_block_stats(ST, stats, r):
    """The running statistics of output block ``r`` of every realisation into ``ST[i, c, b]``."""
    for b in range(ST.shape[2]):
        for i in range(ST.shape[0]):
            for c in range(4):
                ST[i, c, b] = stats[b, r, i, c]


def start_block_stats(ST):
    """``ST`` set to an empty block's statistics: sums 0, minimum +inf, maximum -inf (as the driver
    initialises ``stats``)."""
    for i in range(ST.shape[0]):
        for b in range(ST.shape[2]):
            ST[i, 0, b] = 0.0
            ST[i, 1, b] = 0.0
            ST[i, 2, b] = np.inf
            ST[i, 3, b] = -np.inf


def store_block_stats(ST, stats, r):
    """``ST[i, c, b]`` back into ``stats[b, r, i, c]``."""
    for b in range(ST.shape[2]):
        for i in range(ST.shape[0]):
            for c in range(4):
                stats[b, r, i, c] = ST[i, c, b]


def _seed_columns_chunk(X, V, A, F, k_first, k_stop, step0, slots, kstep, nsw, te_e, use_te, nm, kinv_t, fstate, kstate,
                 ug, gug, gvec, minv_g, preload, m_diag, m_off, m_ptr, m_idx, m_val, c_diag, c_dense, use_c_dense,
                 c_rows, c_ptr, c_idx, c_val, c0, c1, c2, c3, c4, c5, dt, gamma, out_every, out_x, out_v, out_a,
                 store_a, W, U, FH, XN, T, ST, ok, blas, failed, kprev, eprev, write_full, full_off, full_x, full_v,
                 full_a, stats):
    """Advance the B states ``X, V, A`` ``(n, B)`` (columns: realisations) of one system through rows
    ``k_first .. k_stop - 1`` of a chunk (step ``step0 + k``).

    The arguments are those of :func:`~tbmdyn.analysis.newmark.kernels.newmark_chunk` for one
    system, without its leading system axis, except the per-realisation ones: ``F`` ``(B, rows,
    n)``; the states and the work arrays ``W, U, FH, XN`` ``(n, B)``; ``T`` ``(max(4, nm), B)``,
    ``ST`` ``(n, 4, B)`` (the current output block's statistics), ``ok`` ``(B,)`` bool; the
    outputs ``out_*``, ``full_*`` ``(B, ., n)`` and ``stats`` ``(B, n_out, n, 4)``. The contact
    terms (``slots``, ``kstep``, ``nsw``, ``te_e``) and ``kprev``/``eprev`` are shared; ``nm`` is
    the mesh count. ``blas`` is not read (the exact product only; the argument keeps the row
    kernel's argument list). Returns the chunk row of the first step whose new state is not finite
    in some realisation (``failed[b]`` marks which; the states hold the step before), else -1.

    Each realisation's operations are those of the single-system kernel in its order; only
    independent loops are merged (several meshes' terms in one pass, the new state computed into
    the work arrays, which then swap roles with the states instead of being copied).
    """
    n = X.shape[0]
    nb = X.shape[1]
    g1 = 1.0 - gamma
    m_cap = max(nm, 1)
    sw = np.empty(m_cap, np.int64)
    swd = np.empty(m_cap)
    smat = np.empty((m_cap, m_cap))
    upd = np.empty(m_cap, np.int64)
    coef = np.empty(2 * m_cap)
    gsel = np.empty(2 * m_cap, np.int64)
    next_out = (step0 + k_first + out_every - 1) // out_every * out_every
    cur = -1  # the output block whose statistics ST holds
    X0, V0, A0 = X, V, A
    swapped = False
    result = -1
    for k in range(k_first, k_stop):
        s = slots[k]
        # the start accelerations consistent with this step's mesh stiffness (all dots, then all updates)
        nu = 0
        for j in range(nm):
            dk = kstep[k, j] - kprev[j]
            if dk != 0.0:
                upd[nu] = j
                swd[nu] = dk
                nu += 1
                kprev[j] = kstep[k, j]
        if nu > 0:
            for p in range(nu):
                pj = preload[upd[p]] - eprev[upd[p]]
                for b in range(nb):
                    T[p, b] = pj
            for i in range(n):
                for p in range(nu):
                    gi = gvec[upd[p], i]
                    for b in range(nb):
                        T[p, b] += gi * X[i, b]
            for p in range(nu):
                d = swd[p]
                for b in range(nb):
                    T[p, b] *= d
            for i in range(n):
                for p in range(nu):
                    mg = minv_g[upd[p], i]
                    for b in range(nb):
                        A[i, b] -= T[p, b] * mg
        # F_hat = F + f_state + M w + C u (+ TE force)
        fs = fstate[s]
        for b in range(nb):  # the force rows, transposed into FH
            fb = F[b, k]
            for i in range(n):
                FH[i, b] = fb[i] + fs[i]
        for i in range(n):
            md = m_diag[i]
            cd = c_diag[i]
            for b in range(nb):
                xi = X[i, b]
                vi = V[i, b]
                ai = A[i, b]
                wi = c0 * xi + c2 * vi + c3 * ai
                ui = c1 * xi + c4 * vi + c5 * ai
                W[i, b] = wi
                U[i, b] = ui
                FH[i, b] = FH[i, b] + (md * wi + cd * ui)
        if m_off:
            acc = T[0]
            for i in range(n):
                for b in range(nb):
                    acc[b] = 0.0
                for e in range(m_ptr[i], m_ptr[i + 1]):
                    mv = m_val[e]
                    mi = m_idx[e]
                    for b in range(nb):
                        acc[b] += mv * W[mi, b]
                for b in range(nb):
                    FH[i, b] += acc[b]
        if use_c_dense:
            exact_product(c_dense, U, FH, False)
        else:  # SELL-4 (kernels.newmark_chunk)
            for sl in range(c_rows.shape[0]):
                for q in range(4):
                    for b in range(nb):
                        T[q, b] = 0.0
                for e in range(c_ptr[sl], c_ptr[sl + 1]):
                    for q in range(4):
                        ve = c_val[e, q]
                        ie = c_idx[e, q]
                        for b in range(nb):
                            T[q, b] += ve * U[ie, b]
                for q in range(4):
                    row = c_rows[sl, q]
                    for b in range(nb):
                        FH[row, b] += T[q, b]
        # the TE forces, then the parametric forces of the meshes switching inside the step
        nt = 0
        if use_te:
            for j in range(nm):
                coef[nt] = kstep[k, j] * te_e[k, j]
                gsel[nt] = j
                nt += 1
        r = 0
        if nsw[k] > 0:
            for j in range(nm):
                dk = kstep[k, j] - kstate[s, j]
                if dk != 0.0:
                    sw[r] = j
                    swd[r] = dk
                    r += 1
                    coef[nt] = -(dk * preload[j])  # fh -= c g is fh + (-c) g
                    gsel[nt] = j
                    nt += 1
        if nt > 0:
            for i in range(n):
                for p in range(nt):
                    cg = coef[p] * gvec[gsel[p], i]
                    for b in range(nb):
                        FH[i, b] += cg
        # x_{n+1} = K_hat^-1 F_hat
        exact_product(kinv_t[s], FH, XN, True)
        if r > 0:  # Woodbury, one small factorization for all the columns
            for p1 in range(r):
                for b in range(nb):
                    T[p1, b] = 0.0
            for i in range(n):
                for p1 in range(r):
                    gi = gvec[sw[p1], i]
                    for b in range(nb):
                        T[p1, b] += gi * XN[i, b]
            for p1 in range(r):
                d = swd[p1]
                for b in range(nb):
                    T[p1, b] = d * T[p1, b]
                for p2 in range(r):
                    smat[p1, p2] = d * gug[s, sw[p1], sw[p2]]
                smat[p1, p1] += 1.0
            solve_small_columns(smat, r, T)
            for i in range(n):
                for p1 in range(r):
                    ui = ug[s, sw[p1], i]
                    for b in range(nb):
                        XN[i, b] -= T[p1, b] * ui
        rr = (step0 + k) // out_every  # the full-rate statistics of the step's output block
        if rr != cur:
            if cur >= 0:
                store_block_stats(ST, stats, cur)
            if (step0 + k) % out_every == 0:  # the block's first step: the driver's initial values
                start_block_stats(ST)
            else:  # a block begun before this call (or block 0, which holds step 0)
                load_block_stats(ST, stats, rr)
            cur = rr
        for b in range(nb):
            ok[b] = True
        for i in range(n):  # W, U are free now: they take the new a, v
            for b in range(nb):
                xi = XN[i, b]
                an = c0 * (xi - X[i, b]) - c2 * V[i, b] - c3 * A[i, b]
                vi = V[i, b] + dt * (g1 * A[i, b] + gamma * an)
                ok[b] = ok[b] & (abs(xi) < np.inf) & (abs(vi) < np.inf) & (abs(an) < np.inf)
                W[i, b] = an
                U[i, b] = vi
                ST[i, 0, b] += xi
                ST[i, 1, b] += xi * xi
                ST[i, 2, b] = min(ST[i, 2, b], xi)
                ST[i, 3, b] = max(ST[i, 3, b], xi)
        bad = False
        for b in range(nb):
            if not ok[b]:
                failed[b] = k
                bad = True
        if bad:
            result = k
            break
        X, XN = XN, X  # the new state becomes the state
        V, U = U, V
        A, W = W, A
        swapped = not swapped
        if use_te:
            for j in range(nm):
                eprev[j] = te_e[k, j]
        if write_full:
            kf = k - full_off
            for b in range(nb):
                for i in range(n):
                    full_x[b, kf, i] = X[i, b]
                    full_v[b, kf, i] = V[i, b]
                if store_a:
                    for i in range(n):
                        full_a[b, kf, i] = A[i, b]
        elif step0 + k == next_out:
            ro = next_out // out_every
            next_out += out_every
            for b in range(nb):
                for i in range(n):
                    out_x[b, ro, i] = X[i, b]
                    out_v[b, ro, i] = V[i, b]
                if store_a:
                    for i in range(n):
                        out_a[b, ro, i] = A[i, b]
    if cur >= 0:
        store_block_stats(ST, stats, cur)
    if swapped:  # the states are in the work arrays: back into the caller's
        for i in range(n):
            for b in range(nb):
                X0[i, b] = X[i, b]
                V0[i, b] = V[i, b]
                A0[i, b] = A[i, b]
    return result


_OPTS = {"cache": True, "nogil": True, "boundscheck": False}
exact_product = njit(fastmath=False, inline="always", **_OPTS)(exact_product)
solve_small_columns = njit(fastmath=False, **_OPTS)(solve_small_columns)
load_block_stats = njit(fastmath=False, **_OPTS)(load_block_stats)
store_block_stats = njit(fastmath=False, **_OPTS)(store_block_stats)
start_block_stats = njit(fastmath=False, **_OPTS)(start_block_stats)
seed_columns_chunk = njit(fastmath=False, **_OPTS)(_seed_columns_chunk)
