"""The numba kernels of the Newmark integration: contact slots, the per-step products, a chunk of steps.

Compiled once and cached on disk (``cache=True``); they release the GIL (``nogil=True``) so the
next load chunk can be generated in a thread while a chunk integrates.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False, nogil=True)
def cycles_high(u, duty):
    """Mesh periods spent in double contact over ``[0, u]`` (u in periods): ``floor(u) d + min(frac u, d)``."""
    fl = math.floor(u)
    return fl * duty + min(u - fl, duty)


@njit(cache=True, fastmath=False, nogil=True)
def contact_slots(t0, dt, i_start, freq, phase, duty, k_high, k_low, te_amp, known, n_known,
                   k_begin, slots, kstep, nsw, te):
    """Contact-state slot, step stiffness and TE of steps ``i_start + k``, ``k >= k_begin``.

    Mesh ``j`` is in double contact iff ``frac(freq t + phase_j) < duty_j``, ``t = t0 + i dt``
    (the same floating-point operations as :meth:`MeshVariation.contact`). The state at the
    step's end ``t_i`` is looked up in ``known[:n_known]`` (slot = position). ``kstep[k, j]`` is
    mesh j's stiffness in step ``i - 1 -> i``: its time average over the step (the fraction of
    the step in double contact, from the exact switch instants) when the mesh switches inside
    the step, else the state's value exactly (step 0: the state at ``t0``). ``nsw[k]`` counts
    the meshes whose step stiffness differs from the end state's; ``te[k, j]`` is the
    transmission error ``e_j(t_i)`` (when ``te`` has columns). Returns ``(-1, 0)`` when every row
    is filled, else ``(k, code)`` for the first row whose state is not known yet.
    """
    nm = phase.shape[0]
    use_te = te.shape[0] > 0
    last = 0
    u_prev = np.empty(nm)  # u, floor(u), floor(u - d) of the previous row's time
    f_prev = np.empty(nm)
    fd_prev = np.empty(nm)
    for j in range(nm):
        up = (t0 + float(i_start + k_begin - 1) * dt) * freq + phase[j]
        u_prev[j] = up
        f_prev[j] = math.floor(up)
        fd_prev[j] = math.floor(up - duty[j])
    for k in range(k_begin, slots.shape[0]):
        i = i_start + k
        t = t0 + float(i) * dt
        code = 0
        count = 0
        for j in range(nm):
            uj = t * freq + phase[j]
            fl = math.floor(uj)
            fld = math.floor(uj - duty[j])
            fr = uj - fl
            high = fr < duty[j]
            if high:
                code |= 1 << j
            kj = k_high[j] if high else k_low[j]
            if i > 0 and (fl != f_prev[j] or fld != fd_prev[j]):
                up = u_prev[j]
                if uj > up:
                    share = (cycles_high(uj, duty[j]) - cycles_high(up, duty[j])) / (uj - up)
                    share = min(1.0, max(0.0, share))
                    kj = k_low[j] + share * (k_high[j] - k_low[j])
                if kj != (k_high[j] if high else k_low[j]):
                    count += 1
            u_prev[j] = uj
            f_prev[j] = fl
            fd_prev[j] = fld
            kstep[k, j] = kj
            if use_te:
                te[k, j] = te_amp * math.sin(2.0 * math.pi * fr)
        nsw[k] = count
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
def accumulate(x, st):
    """Add ``x`` to the running sum, sum of squares, minimum and maximum ``st[i, 0:4]`` (branch-free)."""
    for i in range(x.shape[0]):
        xi = x[i]
        row = st[i]
        row[0] += xi
        row[1] += xi * xi
        row[2] = min(row[2], xi)
        row[3] = max(row[3], xi)


@njit(cache=True, fastmath=False, nogil=True, boundscheck=False)
def solve_small(S, r, rhs):
    """Solve ``S[:r, :r] y = rhs[:r]`` in place (Gaussian elimination, partial pivoting)."""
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
            tmp = rhs[c]
            rhs[c] = rhs[piv]
            rhs[piv] = tmp
        for q in range(c + 1, r):
            f = S[q, c] / S[c, c]
            for e in range(c, r):
                S[q, e] -= f * S[c, e]
            rhs[q] -= f * rhs[c]
    for c in range(r - 1, -1, -1):
        acc = rhs[c]
        for e in range(c + 1, r):
            acc -= S[c, e] * rhs[e]
        rhs[c] = acc / S[c, c]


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
def newmark_chunk(X, V, A, F, k_first, step0, slots, kinv_t, fstate, te_e, use_te, gvec, n_mesh,
                   m_diag, m_off, m_ptr, m_idx, m_val, c_diag, c_dense, use_c_dense, c_rows, c_ptr, c_idx, c_val,
                   c0, c1, c2, c3, c4, c5, dt, gamma, out_every, out_x, out_v, out_a, store_a, wk, failed,
                   steps_outer, kstep, nsw, kstate, ug, gug, minv_g, preload, kprev, eprev,
                   k_stop, write_full, full_off, full_x, full_v, full_a, stats):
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

    Mesh switching (docs/model.md §4): step ``k`` uses the meshes' step stiffness ``kstep[b, k]``
    (time averages over the step where a mesh switches inside it). The acceleration the step
    starts from is first made consistent with it (a rank-one change per mesh whose stiffness
    differs from ``kprev``: ``a -= M^-1 g_j dk (g_j.x + p_j - e_j)``), and ``K_hat`` of the end
    state (the cached inverse of slot ``s``) is corrected for the ``nsw[b, k]`` switching meshes
    by the Woodbury identity with the cached ``ug[b, s, j] = K_hat_s^-1 g_j`` and
    ``gug[b, s] = G K_hat_s^-1 G^T``. ``kprev``/``eprev`` carry each mesh's stiffness and TE of the
    last step from chunk to chunk.

    Rows ``k_first .. k_stop - 1`` are advanced. Every step's displacement is added to the
    full-rate statistics of its output block ``r = step // out_every`` (``stats[b, r, i]`` =
    sum, sum of squares, minimum, maximum; shape ``(B, n_out, n, 4)``). With ``write_full`` every step's state goes
    to ``full_x/v/a[b, k - full_off]`` (the caller filters and thins it) instead of the kept
    rows of ``out_x/v/a``.
    """
    n_sys = X.shape[0]
    n = X.shape[1]
    f_per_system = F.shape[0] > 1
    n_rows = k_stop - k_first
    w = wk[0]
    u = wk[1]
    fh = wk[2]
    xn = wk[3]
    g1 = 1.0 - gamma
    m_cap = gvec.shape[1]
    sw = np.empty(m_cap, np.int64)
    swd = np.empty(m_cap)
    smat = np.empty((m_cap, m_cap))
    srhs = np.empty(m_cap)
    next_out = np.full(n_sys, (step0 + k_first + out_every - 1) // out_every * out_every)  # next kept step
    for p in range(n_rows if steps_outer else n_sys):
        for q in range(n_sys if steps_outer else n_rows):
            b = q if steps_outer else p
            k = k_first + (p if steps_outer else q)
            if failed[b] >= 0:
                continue
            s = slots[b, k]
            fb = b if f_per_system else 0
            nmb = n_mesh[b]
            # the start acceleration consistent with this step's mesh stiffness
            for j in range(nmb):
                dk = kstep[b, k, j] - kprev[b, j]
                if dk != 0.0:
                    acc = preload[b, j] - eprev[b, j]
                    for i in range(n):
                        acc += gvec[b, j, i] * X[b, i]
                    acc *= dk
                    for i in range(n):
                        A[b, i] -= acc * minv_g[b, j, i]
                    kprev[b, j] = kstep[b, k, j]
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
                for j in range(nmb):
                    cj = kstep[b, k, j] * te_e[b, k, j]
                    for i in range(n):
                        fh[i] += cj * gvec[b, j, i]
            r = 0
            if nsw[b, k] > 0:  # meshes switching inside the step: parametric force of the average
                for j in range(nmb):
                    dk = kstep[b, k, j] - kstate[b, s, j]
                    if dk != 0.0:
                        sw[r] = j
                        swd[r] = dk
                        r += 1
                        cj = dk * preload[b, j]
                        for i in range(n):
                            fh[i] -= cj * gvec[b, j, i]
            # x_{n+1} = K_hat^-1 F_hat
            for i in range(n):
                xn[i] = 0.0
            axpy_matvec(kinv_t[b, s], fh, xn)
            if r > 0:  # Woodbury: (K_hat_s + G_S D G_S^T)^-1 F_hat
                for p1 in range(r):
                    ja = sw[p1]
                    acc = 0.0
                    for i in range(n):
                        acc += gvec[b, ja, i] * xn[i]
                    srhs[p1] = swd[p1] * acc
                    for p2 in range(r):
                        smat[p1, p2] = swd[p1] * gug[b, s, ja, sw[p2]]
                    smat[p1, p1] += 1.0
                solve_small(smat, r, srhs)
                for p1 in range(r):
                    cj = srhs[p1]
                    ja = sw[p1]
                    for i in range(n):
                        xn[i] -= cj * ug[b, s, ja, i]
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
            r = (step0 + k) // out_every  # the full-rate statistics of the step's output block
            accumulate(xn, stats[b, r])
            if use_te[b]:
                for j in range(nmb):
                    eprev[b, j] = te_e[b, k, j]
            if write_full:
                kf = k - full_off
                for i in range(n):
                    full_x[b, kf, i] = X[b, i]
                    full_v[b, kf, i] = V[b, i]
                if store_a:
                    for i in range(n):
                        full_a[b, kf, i] = A[b, i]
            elif step0 + k == next_out[b]:
                r = next_out[b] // out_every
                next_out[b] += out_every
                for i in range(n):
                    out_x[b, r, i] = X[b, i]
                    out_v[b, r, i] = V[b, i]
                if store_a:
                    for i in range(n):
                        out_a[b, r, i] = A[b, i]
