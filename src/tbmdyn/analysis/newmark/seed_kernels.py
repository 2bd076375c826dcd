"""The numba kernel of many load realisations of one system: every step one matrix-matrix product.

B realisations (seeds) of one system share its contact-state sequence (a function of time alone),
so they share every cached inverse, the step stiffnesses and the switching corrections; only the
force rows and the states differ. :func:`seeds_chunk` advances all B states through a chunk of
steps, step by step, doing for every realisation exactly the floating-point operations of
:func:`tbmdyn.analysis.newmark.kernels.newmark_chunk` on a single system, in the same order: the
dense products are blocked over the realisations (a block of eight rows of the matrix is loaded
once and applied to two realisations at a time, :func:`axpy_matmat`) but every entry of the result
is summed in the order of :func:`~tbmdyn.analysis.newmark.kernels.axpy_matvec`, so the results are
bitwise those of separate runs. With ``blas`` the two dense products (the damping's and the
inverse's) are BLAS-3 matrix products (``np.dot``, which numba hands to the BLAS of SciPy): faster
from about eight realisations on, with the BLAS's own summation order and fused multiply-adds, so
the results differ from separate runs by rounding only (about the machine epsilon per step,
accumulating slowly through the lightly damped modes).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tbmdyn.analysis.newmark.kernels import accumulate, solve_small


def axpy_matmat(At, Y, out):
    """``out[b] += At.T @ Y[b]`` for every row ``b``: :func:`axpy_matvec`'s sums, two rows at a time.

    Each ``out[b, i]`` receives the same partial sums in the same order as
    ``axpy_matvec(At, Y[b], out[b])``; pairing the rows only shares the loads of ``At``.
    """
    n = Y.shape[1]
    m = out.shape[1]
    nb = Y.shape[0]
    j = 0
    while j + 8 <= n:
        r0 = At[j]
        r1 = At[j + 1]
        r2 = At[j + 2]
        r3 = At[j + 3]
        r4 = At[j + 4]
        r5 = At[j + 5]
        r6 = At[j + 6]
        r7 = At[j + 7]
        b = 0
        while b + 2 <= nb:
            y = Y[b]
            z = Y[b + 1]
            f0, f1, f2, f3, f4, f5, f6, f7 = y[j], y[j + 1], y[j + 2], y[j + 3], y[j + 4], y[j + 5], y[j + 6], y[j + 7]
            h0, h1, h2, h3, h4, h5, h6, h7 = z[j], z[j + 1], z[j + 2], z[j + 3], z[j + 4], z[j + 5], z[j + 6], z[j + 7]
            o = out[b]
            p = out[b + 1]
            for i in range(m):
                a0 = r0[i]
                a1 = r1[i]
                a2 = r2[i]
                a3 = r3[i]
                a4 = r4[i]
                a5 = r5[i]
                a6 = r6[i]
                a7 = r7[i]
                o[i] += (((a0 * f0 + a1 * f1) + (a2 * f2 + a3 * f3)) + ((a4 * f4 + a5 * f5) + (a6 * f6 + a7 * f7)))
                p[i] += (((a0 * h0 + a1 * h1) + (a2 * h2 + a3 * h3)) + ((a4 * h4 + a5 * h5) + (a6 * h6 + a7 * h7)))
            b += 2
        if b < nb:
            y = Y[b]
            f0, f1, f2, f3, f4, f5, f6, f7 = y[j], y[j + 1], y[j + 2], y[j + 3], y[j + 4], y[j + 5], y[j + 6], y[j + 7]
            o = out[b]
            for i in range(m):
                o[i] += (((r0[i] * f0 + r1[i] * f1) + (r2[i] * f2 + r3[i] * f3))
                         + ((r4[i] * f4 + r5[i] * f5) + (r6[i] * f6 + r7[i] * f7)))
        j += 8
    while j < n:
        rj = At[j]
        for b in range(nb):
            fj = Y[b, j]
            o = out[b]
            for i in range(m):
                o[i] += rj[i] * fj
        j += 1


def _seeds_chunk(X, V, A, F, k_first, k_stop, step0, slots, kstep, nsw, te_e, use_te, nm, kinv_t, fstate, kstate,
                 ug, gug, gvec, minv_g, preload, m_diag, m_off, m_ptr, m_idx, m_val, c_diag, c_dense, use_c_dense,
                 c_rows, c_ptr, c_idx, c_val, c0, c1, c2, c3, c4, c5, dt, gamma, out_every, out_x, out_v, out_a,
                 store_a, W, U, FH, XN, blas, failed, kprev, eprev, write_full, full_off, full_x, full_v, full_a,
                 stats):
    """Advance the B states ``X, V, A`` (rows: realisations) of one system through rows
    ``k_first .. k_stop - 1`` of a chunk (step ``step0 + k``).

    The arguments are those of :func:`~tbmdyn.analysis.newmark.kernels.newmark_chunk` for one
    system, without its leading system axis, except the per-realisation ones: ``F`` ``(B, rows,
    n)``, ``X, V, A`` and the work arrays ``W, U, FH, XN`` ``(B, n)``, the outputs ``out_*``,
    ``full_*`` ``(B, ., n)`` and ``stats`` ``(B, n_out, n, 4)``. The contact terms (``slots``,
    ``kstep``, ``nsw``, ``te_e``) and ``kprev``/``eprev`` are shared; ``nm`` is the mesh count.
    ``blas``: the dense products by ``np.dot`` (module docstring). Returns the chunk row of the
    first step whose new state is not finite in some realisation (``failed[b]`` marks which),
    else -1.
    """
    nb = X.shape[0]
    n = X.shape[1]
    g1 = 1.0 - gamma
    m_cap = max(nm, 1)
    sw = np.empty(m_cap, np.int64)
    swd = np.empty(m_cap)
    smat = np.empty((m_cap, m_cap))
    srhs = np.empty(m_cap)
    next_out = (step0 + k_first + out_every - 1) // out_every * out_every
    for k in range(k_first, k_stop):
        s = slots[k]
        # the start accelerations consistent with this step's mesh stiffness
        for j in range(nm):
            dk = kstep[k, j] - kprev[j]
            if dk != 0.0:
                for b in range(nb):
                    acc = preload[j] - eprev[j]
                    for i in range(n):
                        acc += gvec[j, i] * X[b, i]
                    acc *= dk
                    for i in range(n):
                        A[b, i] -= acc * minv_g[j, i]
                kprev[j] = kstep[k, j]
        fs = fstate[s]
        for b in range(nb):
            fb = F[b, k]
            for i in range(n):
                xi = X[b, i]
                vi = V[b, i]
                ai = A[b, i]
                wi = c0 * xi + c2 * vi + c3 * ai
                ui = c1 * xi + c4 * vi + c5 * ai
                W[b, i] = wi
                U[b, i] = ui
                FH[b, i] = (fb[i] + fs[i]) + (m_diag[i] * wi + c_diag[i] * ui)
        if m_off:
            for b in range(nb):
                for i in range(n):
                    acc = 0.0
                    for e in range(m_ptr[i], m_ptr[i + 1]):
                        acc += m_val[e] * W[b, m_idx[e]]
                    FH[b, i] += acc
        if use_c_dense and blas:
            np.dot(U, c_dense, XN)
            for b in range(nb):
                for i in range(n):
                    FH[b, i] += XN[b, i]
        elif use_c_dense:
            axpy_matmat(c_dense, U, FH)
        else:  # SELL-4 (kernels.newmark_chunk)
            for b in range(nb):
                u = U[b]
                fh = FH[b]
                for sl in range(c_rows.shape[0]):
                    a0 = 0.0
                    a1 = 0.0
                    a2 = 0.0
                    a3 = 0.0
                    for e in range(c_ptr[sl], c_ptr[sl + 1]):
                        ve = c_val[e]
                        ie = c_idx[e]
                        a0 += ve[0] * u[ie[0]]
                        a1 += ve[1] * u[ie[1]]
                        a2 += ve[2] * u[ie[2]]
                        a3 += ve[3] * u[ie[3]]
                    fh[c_rows[sl, 0]] += a0
                    fh[c_rows[sl, 1]] += a1
                    fh[c_rows[sl, 2]] += a2
                    fh[c_rows[sl, 3]] += a3
        if use_te:
            for j in range(nm):
                cj = kstep[k, j] * te_e[k, j]
                for b in range(nb):
                    for i in range(n):
                        FH[b, i] += cj * gvec[j, i]
        r = 0
        if nsw[k] > 0:  # meshes switching inside the step: parametric force of the average
            for j in range(nm):
                dk = kstep[k, j] - kstate[s, j]
                if dk != 0.0:
                    sw[r] = j
                    swd[r] = dk
                    r += 1
                    cj = dk * preload[j]
                    for b in range(nb):
                        for i in range(n):
                            FH[b, i] -= cj * gvec[j, i]
        if blas:
            np.dot(FH, kinv_t[s], XN)
        else:
            XN[:, :] = 0.0
            axpy_matmat(kinv_t[s], FH, XN)
        if r > 0:  # Woodbury, realisation by realisation (solve_small works in place)
            for b in range(nb):
                for p1 in range(r):
                    ja = sw[p1]
                    acc = 0.0
                    for i in range(n):
                        acc += gvec[ja, i] * XN[b, i]
                    srhs[p1] = swd[p1] * acc
                    for p2 in range(r):
                        smat[p1, p2] = swd[p1] * gug[s, ja, sw[p2]]
                    smat[p1, p1] += 1.0
                solve_small(smat, r, srhs)
                for p1 in range(r):
                    cj = srhs[p1]
                    ja = sw[p1]
                    for i in range(n):
                        XN[b, i] -= cj * ug[s, ja, i]
        bad = False
        for b in range(nb):
            good = True
            for i in range(n):
                xi = XN[b, i]
                an = c0 * (xi - X[b, i]) - c2 * V[b, i] - c3 * A[b, i]
                vi = V[b, i] + dt * (g1 * A[b, i] + gamma * an)
                good &= (abs(xi) < np.inf) & (abs(vi) < np.inf) & (abs(an) < np.inf)
                W[b, i] = an
                U[b, i] = vi
            if not good:
                failed[b] = k
                bad = True
        if bad:
            return k
        rr = (step0 + k) // out_every
        for b in range(nb):
            for i in range(n):
                X[b, i] = XN[b, i]
                V[b, i] = U[b, i]
                A[b, i] = W[b, i]
            accumulate(XN[b], stats[b, rr])
        if use_te:
            for j in range(nm):
                eprev[j] = te_e[k, j]
        if write_full:
            kf = k - full_off
            for b in range(nb):
                for i in range(n):
                    full_x[b, kf, i] = X[b, i]
                    full_v[b, kf, i] = V[b, i]
                if store_a:
                    for i in range(n):
                        full_a[b, kf, i] = A[b, i]
        elif step0 + k == next_out:
            ro = next_out // out_every
            next_out += out_every
            for b in range(nb):
                for i in range(n):
                    out_x[b, ro, i] = X[b, i]
                    out_v[b, ro, i] = V[b, i]
                if store_a:
                    for i in range(n):
                        out_a[b, ro, i] = A[b, i]
    return -1


_OPTS = {"cache": True, "nogil": True, "boundscheck": False}
axpy_matmat = njit(fastmath=False, inline="always", **_OPTS)(axpy_matmat)
seeds_chunk = njit(fastmath=False, **_OPTS)(_seeds_chunk)
