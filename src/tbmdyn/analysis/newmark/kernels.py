"""The numba kernels of the Newmark integration: contact slots, the per-step products, a chunk of steps.

Compiled once and cached on disk (``cache=True``); they release the GIL (``nogil=True``) so the
next load chunk can be generated in a thread while a chunk integrates.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False, nogil=True)
def contact_slots(t0, dt, i_start, freq, phase, duty, k_high, k_low, te_amp, known, n_known,
                   k_begin, slots, te):
    """Contact-state slot (and TE coefficient) of steps ``i_start + k``, ``k >= k_begin``.

    Mesh ``j`` is in double contact iff ``frac(freq t + phase_j) < duty_j``, ``t = t0 + i dt``
    (the same floating-point operations as :meth:`MeshVariation.contact`). The state's bitmask
    is looked up in ``known[:n_known]`` (slot = position). Returns ``(-1, 0)`` when every row is
    filled, else ``(k, code)`` for the first row whose state is not known yet.
    """
    nm = phase.shape[0]
    use_te = te.shape[0] > 0
    last = 0
    for k in range(k_begin, slots.shape[0]):
        t = t0 + float(i_start + k) * dt
        code = 0
        for j in range(nm):
            uj = t * freq + phase[j]
            fr = uj - math.floor(uj)
            high = fr < duty[j]
            if high:
                code |= 1 << j
            if use_te:
                kj = k_high[j] if high else k_low[j]
                te[k, j] = kj * (te_amp * math.sin(2.0 * math.pi * fr))
        if n_known > 0 and known[last] == code:
            slots[k] = last
            continue
        found = -1
        for q in range(n_known):
            if known[q] == code:
                found = q
                break
        if found < 0:
            return k, code
        last = found
        slots[k] = found
    return -1, 0


@njit(cache=True, fastmath=False, nogil=True, boundscheck=False, inline="always")
def axpy_matvec(At, y, out):
    """``out += At.T @ y`` as axpys over the contiguous rows of ``At``, eight at a time.

    The inner loops have no reduction, so they vectorize under strict IEEE semantics; the
    eightfold unrolling cuts the loads and stores of ``out``.
    """
    n = y.shape[0]
    m = out.shape[0]
    j = 0
    while j + 8 <= n:
        f0 = y[j]
        f1 = y[j + 1]
        f2 = y[j + 2]
        f3 = y[j + 3]
        f4 = y[j + 4]
        f5 = y[j + 5]
        f6 = y[j + 6]
        f7 = y[j + 7]
        r0 = At[j]
        r1 = At[j + 1]
        r2 = At[j + 2]
        r3 = At[j + 3]
        r4 = At[j + 4]
        r5 = At[j + 5]
        r6 = At[j + 6]
        r7 = At[j + 7]
        for i in range(m):
            out[i] += (((r0[i] * f0 + r1[i] * f1) + (r2[i] * f2 + r3[i] * f3))
                       + ((r4[i] * f4 + r5[i] * f5) + (r6[i] * f6 + r7[i] * f7)))
        j += 8
    while j < n:
        fj = y[j]
        rj = At[j]
        for i in range(m):
            out[i] += rj[i] * fj
        j += 1


@njit(cache=True, fastmath=False, nogil=True, boundscheck=False)
def newmark_chunk(X, V, A, F, k_first, step0, slots, kinv_t, fstate, te_coef, use_te, gvec, n_mesh,
                   m_diag, m_off, m_ptr, m_idx, m_val, c_diag, c_dense, use_c_dense, c_rows, c_ptr, c_idx, c_val,
                   c0, c1, c2, c3, c4, c5, dt, gamma, out_every, out_x, out_v, out_a, store_a, wk, failed,
                   steps_outer):
    """Advance the states (X, V, A) of ``B`` systems in place through rows ``k_first ..`` of a chunk.

    Every per-system array has a leading axis ``b`` (one system: a batch of one). Row ``k`` of
    ``F``/``slots``/``te_coef`` belongs to global step ``step0 + k``; ``F`` is ``(1, rows, n)``
    (one force for all systems, each row read once per step in the step-major order) or
    ``(B, rows, n)``. System ``b``'s M is ``diag(m_diag[b])`` plus (if ``m_off[b]``) the CSR
    off-diagonal part whose pointers ``m_ptr[b]`` index the concatenated ``m_idx``/``m_val``;
    its C is ``diag(c_diag[b])`` plus the dense ``c_dense[b]`` (if ``use_c_dense[b]``) or the
    SELL-4 off-diagonal part (see :func:`sell4_arrays`; pointers ``c_ptr[b]`` into the concatenated
    ``c_idx``/``c_val``). ``steps_outer``: loop over the systems inside the step loop, else over
    the steps inside the system loop; each system does the same operations either way.
    ``failed[b]`` (-1 on entry) receives the chunk row of system ``b``'s first step whose new
    state is not finite; that system then stops (holding the state of the step before), the
    others go on.
    """
    n_sys = X.shape[0]
    n = X.shape[1]
    f_per_system = F.shape[0] > 1
    n_rows = F.shape[1] - k_first
    w = wk[0]
    u = wk[1]
    fh = wk[2]
    xn = wk[3]
    g1 = 1.0 - gamma
    next_out = np.full(n_sys, (step0 + k_first + out_every - 1) // out_every * out_every)  # next kept step
    for p in range(n_rows if steps_outer else n_sys):
        for q in range(n_sys if steps_outer else n_rows):
            b = q if steps_outer else p
            k = k_first + (p if steps_outer else q)
            if failed[b] >= 0:
                continue
            s = slots[b, k]
            fb = b if f_per_system else 0
            # F_hat = F + f_state + M w + C u (+ TE force)
            for i in range(n):
                xi = X[b, i]
                vi = V[b, i]
                ai = A[b, i]
                wi = c0 * xi + c2 * vi + c3 * ai
                ui = c1 * xi + c4 * vi + c5 * ai
                w[i] = wi
                u[i] = ui
                fh[i] = (F[fb, k, i] + fstate[b, s, i]) + (m_diag[b, i] * wi + c_diag[b, i] * ui)
            if m_off[b]:
                for i in range(n):
                    acc = 0.0
                    for e in range(m_ptr[b, i], m_ptr[b, i + 1]):
                        acc += m_val[e] * w[m_idx[e]]
                    fh[i] += acc
            if use_c_dense[b]:
                axpy_matvec(c_dense[b], u, fh)
            else:  # SELL-4: slices of four rows (sorted by length), padded, interleaved
                for sl in range(c_rows.shape[1]):
                    a0 = 0.0
                    a1 = 0.0
                    a2 = 0.0
                    a3 = 0.0
                    for e in range(c_ptr[b, sl], c_ptr[b, sl + 1]):
                        ve = c_val[e]
                        ie = c_idx[e]
                        a0 += ve[0] * u[ie[0]]
                        a1 += ve[1] * u[ie[1]]
                        a2 += ve[2] * u[ie[2]]
                        a3 += ve[3] * u[ie[3]]
                    fh[c_rows[b, sl, 0]] += a0
                    fh[c_rows[b, sl, 1]] += a1
                    fh[c_rows[b, sl, 2]] += a2
                    fh[c_rows[b, sl, 3]] += a3
            if use_te[b]:
                for j in range(n_mesh[b]):
                    cj = te_coef[b, k, j]
                    for i in range(n):
                        fh[i] += cj * gvec[b, j, i]
            # x_{n+1} = K_hat^-1 F_hat
            for i in range(n):
                xn[i] = 0.0
            axpy_matvec(kinv_t[b, s], fh, xn)
            good = True
            for i in range(n):  # w, u are free now: they take the new a, v
                xi = xn[i]
                an = c0 * (xi - X[b, i]) - c2 * V[b, i] - c3 * A[b, i]
                vi = V[b, i] + dt * (g1 * A[b, i] + gamma * an)
                good &= (abs(xi) < np.inf) & (abs(vi) < np.inf) & (abs(an) < np.inf)
                w[i] = an
                u[i] = vi
            if not good:
                failed[b] = k
                continue
            for i in range(n):
                X[b, i] = xn[i]
                V[b, i] = u[i]
                A[b, i] = w[i]
            if step0 + k == next_out[b]:
                r = next_out[b] // out_every
                next_out[b] += out_every
                for i in range(n):
                    out_x[b, r, i] = X[b, i]
                    out_v[b, r, i] = V[b, i]
                if store_a:
                    for i in range(n):
                        out_a[b, r, i] = A[b, i]
