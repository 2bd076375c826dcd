"""The roller main bearing in physical coordinates: for a system whose damping the modes do not
diagonalize (link damping, or a phase whose stiffness changed under a modal damping, as a
gripper slip does).

:func:`bearing_trial_step` and :func:`advance_bearing_physical` are
:func:`tbmdyn.analysis.nonlinear.kernel.trial_step` and ``advance_chunk`` on the ``m + 5`` rows
``[G; B]`` (mesh and bearing coordinates, :mod:`tbmdyn.analysis.nonlinear.bearing_kernel`): the
cached ``K_hat^-1``, ``U = K_hat^-1 [G; B]^T`` and ``S = [G; B] U`` of the full step, a sub-step
(a located contact change of a mesh) solving its own ``K_hat(h)``, Newton on all ``m + 5``
coordinates by :func:`~tbmdyn.analysis.nonlinear.bearing_kernel.newton_bearing`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tbmdyn.analysis.newmark.kernels import axpy_matvec
from tbmdyn.analysis.nonlinear.bearing_kernel import NB, newton_bearing
from tbmdyn.analysis.nonlinear.kernel import (
    BACK,
    DRIVE,
    FREE,
    accept,
    coefficients,
    fhat,
    first_crossing,
    gdot,
    mesh_terms,
    step_stiffness,
    transmission_error,
)


@njit(cache=True, nogil=True)
def bearing_trial_step(h, ta, fresh, y, v, a, phi_prev, fb, beta, gamma, sysm, kinv_t, U, S, Sinv, G, g_idx, g_val,
                       minv_g, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter, kbar, e_a, e_b, rate, y1, v1, a1, z1,
                       phi1, wk, mwk, nwk):
    """One Newmark step of length ``h`` from ``ta`` into ``y1, v1, a1, z1, phi1`` with the rows
    ``G`` = ``[G_mesh; B]`` (m + 5, n); ``fresh``: a sub-step with its own ``K_hat(h)``. Returns
    Newton's code."""
    m_diag, m_csr, c_t, K, Md, Cd = sysm
    freq, phase, duty, k_high, k_low, te_amp = mesh
    n = y.shape[0]
    m = p.shape[0]
    mb = m + NB
    c0, c1, c2, c3, c4, c5 = coefficients(beta, gamma, h)
    step_stiffness(ta, ta + h, False, freq, phase, duty, k_high, k_low, kbar)
    if te_amp != 0.0:
        transmission_error(ta, freq, phase, te_amp, e_a, rate)
        transmission_error(ta + h, freq, phase, te_amp, e_b, rate)
    za = mwk[0]
    dphi = mwk[1]
    slope = mwk[2]
    gdot(g_idx, g_val, y, za)
    mesh_terms(za[:m], p, e_a, kbar, kmean, bl, dphi[:m], slope)
    for j in range(NB):  # the bearing's terms do not depend on time: those the acceleration has
        dphi[m + j] = phi_prev[m + j]
    a_s = wk[0]
    for i in range(n):
        a_s[i] = a[i]
    for j in range(mb):
        dj = dphi[j] - phi_prev[j]
        if dj != 0.0:
            for i in range(n):
                a_s[i] -= dj * minv_g[j, i]
    fh = wk[1]
    fhat(y, v, a_s, fb, m_diag, m_csr, c_t, c0, c2, c3, c1, c4, c5, wk[2], wk[3], fh)
    xl = wk[4]
    if fresh:
        Kh = K + c0 * Md + c1 * Cd
        rhs = np.empty((n, mb + 1))
        for i in range(n):
            rhs[i, 0] = fh[i]
            for j in range(mb):
                rhs[i, j + 1] = G[j, i]
        X = np.linalg.solve(Kh, rhs)
        Uh = np.ascontiguousarray(X[:, 1:].T)
        Sh = np.empty((mb, mb))
        for q in range(mb):
            for j in range(mb):
                acc = 0.0
                for i in range(n):
                    acc += G[q, i] * Uh[j, i]
                Sh[q, j] = acc
        Shi = np.linalg.inv(Sh)
        for i in range(n):
            xl[i] = X[i, 0]
    else:
        Uh = U
        Sh = S
        Shi = Sinv
        for i in range(n):
            xl[i] = 0.0
        axpy_matvec(kinv_t, fh, xl)
    z0 = mwk[3]
    gdot(g_idx, g_val, xl, z0)
    ysc = 0.0
    for j in range(mb):
        acc = 0.0
        for q in range(g_idx.shape[1]):
            acc += abs(g_val[j, q] * xl[g_idx[j, q]])
        ysc = max(ysc, acc)
    for j in range(mb):  # start: one fixed-point step with the terms the step began with
        acc = z0[j]
        for q in range(mb):
            acc -= Sh[j, q] * dphi[q]
        z1[j] = acc
    tangent = nwk[0:NB]
    bwork = nwk[NB:NB + 2]
    jac = nwk[NB + 2:NB + 2 + mb]
    code = newton_bearing(z0, Sh, Shi, m, p, e_b, kbar, kmean, bl, brg, z1, max(tol, tol_rel * ysc), max_iter,
                          phi1, slope, tangent, bwork, jac, mwk[4], mwk[5], mwk[6], mwk[7])
    if code < 0:
        return code
    for i in range(n):
        y1[i] = xl[i]
    for j in range(mb):
        fj = phi1[j]
        for i in range(n):
            y1[i] -= fj * Uh[j, i]
    g1 = 1.0 - gamma
    for i in range(n):
        an = c0 * (y1[i] - y[i]) - c2 * v[i] - c3 * a_s[i]
        v1[i] = v[i] + h * (g1 * a_s[i] + gamma * an)
        a1[i] = an
    return code


@njit(cache=True, nogil=True)
def advance_bearing_physical(F, f_last, k_first, k_stop, step0, t0, dt, beta, gamma, sysm, kinv_t, U, S, Sinv, G,
                             g_idx, g_val, minv_g, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter, ev_tol, s_min,
                             max_sub, locate, y, v, a, phi_prev, out_every, out_y, out_v, out_f, out_s, out_b, peak,
                             ev_t, ev_j, ev_s, ev_n, status):
    """:func:`tbmdyn.analysis.nonlinear.kernel.advance_chunk` with the roller bearing (rows
    ``G`` = ``[G_mesh; B]``, ``phi_prev`` of length m + 5, ``out_b`` the bearing coordinates at
    the kept steps); the meshes' contact changes are located and split off as there."""
    n = y.shape[0]
    m = p.shape[0]
    mb = m + NB
    wk = np.empty((5, n))
    mwk = np.empty((8, mb))
    nwk = np.empty((NB + 2 + mb, max(NB, mb)))
    tr = np.empty((2, 3, n))
    z1 = np.empty((2, mb))
    ph = np.empty((2, mb))
    kbar = np.empty(m)
    e_a = np.zeros(m)
    e_b = np.zeros(m)
    rate = np.empty(m)
    zall = np.empty(mb)
    d0 = np.empty(m)
    r0 = np.empty(m)
    d1 = np.empty(m)
    r1 = np.empty(m)
    force = np.zeros(m)
    state = np.zeros(m, np.int8)
    fb = np.empty(n)
    zb = np.zeros(NB)
    cap = ev_t.shape[0]
    for k in range(k_first, k_stop):
        i = step0 + k
        tn = t0 + float(i - 1) * dt
        tn1 = t0 + float(i) * dt
        fprev = F[k - 1] if k > 0 else f_last
        ta = tn
        nsub = 0
        while True:
            h = tn1 - ta
            code = bearing_trial_step(h, ta, nsub > 0, y, v, a, phi_prev, F[k], beta, gamma, sysm, kinv_t, U, S, Sinv,
                                      G, g_idx, g_val, minv_g, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter, kbar,
                                      e_a, e_b, rate, tr[0, 0], tr[0, 1], tr[0, 2], z1[0], ph[0], wk, mwk, nwk)
            if code < 0:
                status[0] = k
                status[1] = code
                return
            best = 2.0
            bj = -1
            bthr = 0.0
            if locate and nsub < max_sub:
                gdot(g_idx, g_val, y, zall)
                for j in range(m):
                    d0[j] = zall[j] + p[j] - e_a[j]
                gdot(g_idx, g_val, v, zall)
                for j in range(m):
                    r0[j] = zall[j]
                gdot(g_idx, g_val, tr[0, 0], zall)
                for j in range(m):
                    d1[j] = zall[j] + p[j] - e_b[j]
                gdot(g_idx, g_val, tr[0, 1], zall)
                for j in range(m):
                    r1[j] = zall[j]
                for j in range(m):
                    if bl[j] <= 0.0:
                        continue
                    for thr in (0.0, -bl[j]):
                        if (d0[j] > thr) != (d1[j] > thr):
                            s = first_crossing(d0[j], r0[j], d1[j], r1[j], h, thr, s_min * dt / h)
                            if s < best:
                                best = s
                                bj = j
                                bthr = thr
            if bj < 0:
                good = True
                for q in range(n):
                    good &= abs(tr[0, 0, q]) < np.inf
                if not good:
                    status[0] = k
                    status[1] = -1000
                    return
                accept(y, v, a, phi_prev[:m], tr[0, 0], tr[0, 1], tr[0, 2], ph[0, :m], z1[0, :m], p, kmean, e_b, bl,
                       force, state, peak)
                for j in range(NB):
                    phi_prev[m + j] = ph[0, m + j]
                    zb[j] = z1[0, m + j]
                break
            lo = 0.0
            hi = 1.0
            glo = d0[bj] - bthr
            ghi = d1[bj] - bthr
            s = best
            hs = s * h
            for _ in range(6):
                hs = s * h
                frac = (ta + hs - tn) / dt
                for q in range(n):
                    fb[q] = fprev[q] + frac * (F[k, q] - fprev[q])
                code = bearing_trial_step(hs, ta, True, y, v, a, phi_prev, fb, beta, gamma, sysm, kinv_t, U, S, Sinv,
                                          G, g_idx, g_val, minv_g, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter,
                                          kbar, e_a, e_b, rate, tr[1, 0], tr[1, 1], tr[1, 2], z1[1], ph[1], wk, mwk,
                                          nwk)
                if code < 0:
                    status[0] = k
                    status[1] = code
                    return
                gc = p[bj] + z1[1, bj] - e_b[bj] - bthr
                if abs(gc) <= ev_tol:
                    break
                if (gc > 0.0) == (glo > 0.0):
                    lo = s
                    glo = gc
                else:
                    hi = s
                    ghi = gc
                s = lo + (hi - lo) * glo / (glo - ghi)
            accept(y, v, a, phi_prev[:m], tr[1, 0], tr[1, 1], tr[1, 2], ph[1, :m], z1[1, :m], p, kmean, e_b, bl,
                   force, state, peak)
            for j in range(NB):
                phi_prev[m + j] = ph[1, m + j]
                zb[j] = z1[1, m + j]
            q = ev_n[0]
            if q < cap:
                ev_t[q] = ta + hs
                ev_j[q] = bj
                if bthr == 0.0:
                    ev_s[q] = FREE if d0[bj] > 0.0 else DRIVE
                else:
                    ev_s[q] = FREE if d0[bj] < -bl[bj] else BACK
            ev_n[0] = q + 1
            ta = ta + hs
            nsub += 1
        if i % out_every == 0:
            r = i // out_every
            for q in range(n):
                out_y[r, q] = y[q]
                out_v[r, q] = v[q]
            for j in range(m):
                out_f[r, j] = force[j]
                out_s[r, j] = state[j]
            for j in range(NB):
                out_b[r, j] = zb[j]
    status[0] = -1
