"""The numba kernel of the nonlinear Newmark integration with the roller main bearing (docs/model.md §5, §16).

Beside the m mesh coordinates ``G y`` of :mod:`tbmdyn.analysis.nonlinear.modal_kernel`, five bearing
coordinates ``z_b = B y`` (the ring against the shell: radial x, y, the axial compression of the
thrust row, and the two tilts times the thrust row's radius R, all in m) carry the roller law of
Eqs. 11-16 about its preload ``delta_0``::

    phi_b(z_b) = F(delta_0 + z_b) - F(delta_0) - K_lin z_b

``F`` the law's generalized force (:func:`roller_force`, the numba twin of
:func:`tbmdyn.model.bearing.roller_bearing_force`: ``F_x, F_y, F_z, M_x / R, M_y / R``), ``K_lin``
(5, 5) the linear bearing stiffness that ``K_base`` carries in these coordinates; a run at zero
amplitude is the linear one. Each step solves ``z + S phi(z) = z0`` on all ``m + 5`` coordinates
by Newton with the Jacobian ``I + S D`` (``D`` block diagonal: the meshes' slopes, the law's 5 x 5
tangent less ``K_lin``), ``S = Psi D^-1 Psi^T`` of the modal step as there (the cached Woodbury
form); a step that changes a mesh's flank state is line-searched on the convex potential, and
contact changes of the meshes are located inside the step exactly as there. The law is C1 where a
roller lifts off (``Q = K_n d^n``, n > 1), so no bearing event needs locating.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tbmdyn.analysis.newmark.kernels import axpy_matvec, solve_small
from tbmdyn.analysis.nonlinear.kernel import (
    BACK,
    DRIVE,
    FREE,
    accept,
    coefficients,
    first_crossing,
    flank_state,
    mesh_terms,
    step_stiffness,
)
from tbmdyn.analysis.nonlinear.modal_kernel import project, te_values

NB = 5
"""Bearing coordinates: radial x, y, axial compression, R * tilt x, R * tilt y (m)."""


@njit(cache=True, nogil=True)
def roller_force(delta, law, out, jac):
    """The law's generalized force ``out`` (5,) and, if ``jac`` has rows, its tangent ``jac``
    (5, 5) at ``delta`` (5,) (kernel coordinates, m). ``law = (k_n, n, cos, sin of the radial
    rollers, cos, sin of the thrust rollers, sin of the contact angle)``. Returns the rollers'
    elastic energy ``sum k_n d^(n+1) / (n + 1)`` (J)."""
    k_n, expo, rc, rs, ac, asn, sa = law
    want = jac.shape[0] > 0
    for i in range(NB):
        out[i] = 0.0
        if want:
            for j in range(NB):
                jac[i, j] = 0.0
    energy = 0.0
    for i in range(rc.shape[0]):
        d = delta[0] * rc[i] + delta[1] * rs[i]
        if d > 0.0:
            q = k_n * math.exp(expo * math.log(d))  # faster than pow here, ~1e-15 relative
            energy += q * d
            out[0] += q * rc[i]
            out[1] += q * rs[i]
            if want:
                dq = expo * q / d
                jac[0, 0] += dq * rc[i] * rc[i]
                jac[0, 1] += dq * rc[i] * rs[i]
                jac[1, 1] += dq * rs[i] * rs[i]
    for i in range(ac.shape[0]):
        g2 = sa
        g3 = sa * asn[i]
        g4 = -sa * ac[i]
        d = delta[2] * g2 + delta[3] * g3 + delta[4] * g4
        if d > 0.0:
            q = k_n * math.exp(expo * math.log(d))  # faster than pow here, ~1e-15 relative
            energy += q * d
            out[2] += q * g2
            out[3] += q * g3
            out[4] += q * g4
            if want:
                dq = expo * q / d
                jac[2, 2] += dq * g2 * g2
                jac[2, 3] += dq * g2 * g3
                jac[2, 4] += dq * g2 * g4
                jac[3, 3] += dq * g3 * g3
                jac[3, 4] += dq * g3 * g4
                jac[4, 4] += dq * g4 * g4
    if want:
        jac[1, 0] = jac[0, 1]
        jac[3, 2] = jac[2, 3]
        jac[4, 2] = jac[2, 4]
        jac[4, 3] = jac[3, 4]
    return energy / (expo + 1.0)


@njit(cache=True, nogil=True)
def roller_forces(deltas, law):
    """:func:`roller_force` of each row of ``deltas`` (rows x 5), (rows x 5)."""
    out = np.empty_like(deltas)
    none = np.empty((0, NB))
    for r in range(deltas.shape[0]):
        roller_force(deltas[r], law, out[r], none)
    return out


@njit(cache=True, nogil=True)
def bearing_terms(zb, brg, phi, tangent, work):
    """``phi_b`` (5,) and its slope ``tangent`` (5, 5) at the bearing coordinates ``zb``; returns
    the potential ``Phi_b`` with ``Phi_b' = phi_b`` (J). ``work`` (2, 5) scratch."""
    d0, klin, f0, e0, law = brg
    delta = work[0]
    for i in range(NB):
        delta[i] = d0[i] + zb[i]
    energy = roller_force(delta, law, phi, tangent)
    for i in range(NB):
        acc = 0.0
        for j in range(NB):
            acc += klin[i, j] * zb[j]
            tangent[i, j] -= klin[i, j]
        work[1, i] = acc
    pot = energy - e0
    for i in range(NB):
        phi[i] -= f0[i] + work[1, i]
        pot -= f0[i] * zb[i] + 0.5 * zb[i] * work[1, i]
    return pot


@njit(cache=True, nogil=True)
def combined_terms(z, m, p, e, kbar, kmean, bl, brg, phi, slope, tangent, work):
    """Mesh terms into ``phi[:m]``, ``slope``; the bearing's into ``phi[m:]``, ``tangent``; returns
    the potential of the nonlinear terms (J)."""
    mesh_terms(z[:m], p, e, kbar, kmean, bl, phi[:m], slope)
    pot = bearing_terms(z[m:], brg, phi[m:], tangent, work)
    for j in range(m):
        d = p[j] + z[j] - e[j]
        if d > 0.0:
            pot += 0.5 * kbar[j] * d * d
        elif d < -bl[j]:
            pot += 0.5 * kbar[j] * (d + bl[j]) * (d + bl[j])
        pot -= 0.5 * kmean[j] * (p[j] + z[j]) * (p[j] + z[j])
    return pot


@njit(cache=True, nogil=True)
def total_potential(z, z0, Sinv, m, p, e, kbar, kmean, bl, brg, phi, slope, tangent, work, wk):
    """``1/2 (z - z0)^T S^-1 (z - z0)`` plus the potential of the nonlinear terms (J)."""
    mb = z.shape[0]
    for i in range(mb):
        wk[i] = z[i] - z0[i]
    out = combined_terms(z, m, p, e, kbar, kmean, bl, brg, phi, slope, tangent, work)
    for i in range(mb):
        acc = 0.0
        for j in range(mb):
            acc += Sinv[i, j] * wk[j]
        out += 0.5 * wk[i] * acc
    return out


@njit(cache=True, nogil=True)
def newton_bearing(z0, S, Sinv, m, p, e, kbar, kmean, bl, brg, z, tol, max_iter, phi, slope, tangent, work,
                   jac, rhs, res, zt, wk):
    """Solve ``z + S phi(z) = z0`` on the ``m + 5`` coordinates (in place; start: ``z`` on entry).

    Converged when the residual is at most ``tol`` (m) in every coordinate. A Newton step that
    changes a mesh's flank state is line-searched on the convex potential (the roller energy is
    convex, so the potential stays convex with the bearing). Returns the iterations taken, or
    ``-(1 + j)`` with ``j`` the coordinate of the largest residual (``j >= m``: bearing ``j - m``).
    """
    mb = z.shape[0]
    worst = 0
    for it in range(1, max_iter + 2):
        combined_terms(z, m, p, e, kbar, kmean, bl, brg, phi, slope, tangent, work)
        rmax = 0.0
        for i in range(mb):
            r = z[i] - z0[i]
            for j in range(mb):
                r += S[i, j] * phi[j]
            res[i] = -r
            if abs(r) > rmax:
                rmax = abs(r)
                worst = i
        if rmax <= tol:
            return it - 1
        if it > max_iter:
            break
        for i in range(mb):
            for j in range(m):
                jac[i, j] = S[i, j] * slope[j]
            for j in range(NB):
                acc = 0.0
                for q in range(NB):
                    acc += S[i, m + q] * tangent[q, j]
                jac[i, m + j] = acc
            jac[i, i] += 1.0
            rhs[i] = res[i]
        solve_small(jac, mb, rhs)
        same = True
        for j in range(m):
            if flank_state(p[j] + z[j] - e[j], bl[j]) != flank_state(p[j] + z[j] + rhs[j] - e[j], bl[j]):
                same = False
                break
        if same:
            for i in range(mb):
                z[i] += rhs[i]
            continue
        pi0 = total_potential(z, z0, Sinv, m, p, e, kbar, kmean, bl, brg, phi, slope, tangent, work, wk)
        slope0 = 0.0
        for i in range(mb):
            gi = 0.0
            for j in range(mb):
                gi -= Sinv[i, j] * res[j]
            slope0 += gi * rhs[i]
        lam = 1.0
        for _ in range(40):
            for i in range(mb):
                zt[i] = z[i] + lam * rhs[i]
            pit = total_potential(zt, z0, Sinv, m, p, e, kbar, kmean, bl, brg, phi, slope, tangent, work, wk)
            if pit <= pi0 + 1e-4 * lam * slope0 or abs(pit - pi0) <= 1e-13 * abs(pi0):
                break
            lam *= 0.5
        for i in range(mb):
            z[i] = zt[i]
    return -(1 + worst)


@njit(cache=True, nogil=True)
def bearing_step(h, ta, fresh, eta, deta, ddeta, phi_prev, fm, beta, gamma, lam_k, lam_c, psi, psi_t, abs_psi_t,
                 S, Sinv, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter, kbar, e_a, e_b, dfull,
                 eta1, deta1, ddeta1, z1, phi1, wk, mwk, nwk):
    """:func:`tbmdyn.analysis.nonlinear.modal_kernel.modal_step` on the mesh and bearing
    coordinates (``psi`` = ``[G; B] Phi``, (m + 5, n); ``phi_prev``, ``z1``, ``phi1`` of length
    m + 5). Returns Newton's code."""
    freq, phase, duty, k_high, k_low, te_amp = mesh
    n = eta.shape[0]
    m = p.shape[0]
    mb = m + NB
    c0, c1, c2, c3, c4, c5 = coefficients(beta, gamma, h)
    step_stiffness(ta, ta + h, False, freq, phase, duty, k_high, k_low, kbar)
    if te_amp != 0.0:
        te_values(ta + h, freq, phase, te_amp, e_b)
    za = mwk[0]
    dphi = mwk[1]
    slope = mwk[2]
    tangent = nwk[0:NB]
    bwork = nwk[NB:NB + 2]
    project(psi_t, eta, za)
    # the meshes' terms at the start with this step's stiffness; the bearing's do not depend on
    # time, so they are the ones the start acceleration is consistent with (no evaluation)
    mesh_terms(za[:m], p, e_a, kbar, kmean, bl, dphi[:m], slope)
    for j in range(NB):
        dphi[m + j] = phi_prev[m + j]
    a_s = wk[0]
    for i in range(n):
        a_s[i] = ddeta[i]
    for j in range(mb):  # the start acceleration consistent with this step's mesh stiffness
        dj = dphi[j] - phi_prev[j]
        if dj != 0.0:
            for i in range(n):
                a_s[i] -= dj * psi[j, i]
    xi = wk[2]
    if fresh:
        dinv = wk[1]
        for i in range(n):
            lc = lam_c[i]
            dinv[i] = 1.0 / (lam_k[i] + c0 + c1 * lc)
            xi[i] = (fm[i] + (c0 + c1 * lc) * eta[i] + (c2 + c4 * lc) * deta[i] + (c3 + c5 * lc) * a_s[i]) * dinv[i]
        Sh = np.zeros((mb, mb))
        for i in range(n):
            for a in range(mb):
                pa = psi_t[i, a] * dinv[i]
                for b in range(mb):
                    Sh[a, b] += pa * psi_t[i, b]
        Shi = np.linalg.inv(Sh)
    else:
        dinv = dfull[0]
        for i in range(n):
            xi[i] = fm[i] * dinv[i] + dfull[1, i] * eta[i] + dfull[2, i] * deta[i] + dfull[3, i] * a_s[i]
        Sh = S
        Shi = Sinv
    z0 = mwk[3]
    project(psi_t, xi, z0)
    ax = wk[3]
    mag = mwk[4]  # Newton's rhs row, free until then
    for i in range(n):
        ax[i] = abs(xi[i])
    project(abs_psi_t, ax, mag)
    ysc = 0.0
    for j in range(mb):
        ysc = max(ysc, mag[j])
    # start: one fixed-point step with the terms the step began with (z0 - S phi_prev); the
    # bearing's correction is small beside its linear part, so this is close to the solution
    for j in range(mb):
        acc = z0[j]
        for q in range(mb):
            acc -= Sh[j, q] * dphi[q]
        z1[j] = acc
    jac = nwk[NB + 2:NB + 2 + mb]
    code = newton_bearing(z0, Sh, Shi, m, p, e_b, kbar, kmean, bl, brg, z1, max(tol, tol_rel * ysc), max_iter,
                          phi1, slope, tangent, bwork, jac, mwk[4], mwk[5], mwk[6], mwk[7])
    if code < 0:
        return code
    g1 = 1.0 - gamma
    back = wk[4]
    for i in range(n):
        back[i] = 0.0
    axpy_matvec(psi, phi1, back)
    for i in range(n):
        e1 = xi[i] - dinv[i] * back[i]
        an = c0 * (e1 - eta[i]) - c2 * deta[i] - c3 * a_s[i]
        eta1[i] = e1
        deta1[i] = deta[i] + h * (g1 * a_s[i] + gamma * an)
        ddeta1[i] = an
    return code


@njit(cache=True, nogil=True)
def advance_bearing(Fm, f_last, k_first, k_stop, step0, t0, dt, beta, gamma, lam_k, lam_c, psi, psi_t, abs_psi_t,
                    phi_t, S, Sinv, dfull, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter, ev_tol, s_min, max_sub,
                    locate, eta, deta, ddeta, phi_prev, out_every, out_y, out_v, out_f, out_s, out_b, peak, ev_t,
                    ev_j, ev_s, ev_n, status):
    """:func:`tbmdyn.analysis.nonlinear.modal_kernel.advance_modal` with the roller bearing:
    ``phi_prev`` has ``m + 5`` entries, ``out_b`` (n_out, 5) receives the bearing coordinates
    ``z_b`` at the kept steps; the meshes' contact changes are located and split off as there."""
    n = eta.shape[0]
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
    d0 = np.empty(m)
    r0 = np.empty(mb)
    d1 = np.empty(m)
    r1 = np.empty(mb)
    force = np.zeros(m)
    state = np.zeros(m, np.int8)
    fb = np.empty(n)
    cap = ev_t.shape[0]
    zb = np.zeros(NB)
    if mesh[5] != 0.0:
        te_values(t0 + float(step0 + k_first - 1) * dt, mesh[0], mesh[1], mesh[5], e_a)
    for k in range(k_first, k_stop):
        i = step0 + k
        tn = t0 + float(i - 1) * dt
        tn1 = t0 + float(i) * dt
        fprev = Fm[k - 1] if k > 0 else f_last
        ta = tn
        nsub = 0
        while True:
            h = tn1 - ta
            code = bearing_step(h, ta, nsub > 0, eta, deta, ddeta, phi_prev, Fm[k], beta, gamma, lam_k, lam_c, psi,
                                psi_t, abs_psi_t, S, Sinv, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter, kbar,
                                e_a, e_b, dfull, tr[0, 0], tr[0, 1], tr[0, 2], z1[0], ph[0], wk, mwk, nwk)
            if code < 0:
                status[0] = k
                status[1] = code
                return
            best = 2.0
            bj = -1
            bthr = 0.0
            if locate and nsub < max_sub:
                crossed = False
                for j in range(m):
                    d0[j] = p[j] + mwk[0, j] - e_a[j]
                    d1[j] = p[j] + z1[0, j] - e_b[j]
                    crossed |= bl[j] > 0.0 and ((d0[j] > 0.0) != (d1[j] > 0.0) or (d0[j] > -bl[j]) != (d1[j] > -bl[j]))
                if crossed:
                    project(psi_t, deta, r0)
                    project(psi_t, tr[0, 1], r1)
                for j in range(m):
                    if bl[j] <= 0.0 or not crossed:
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
                accept(eta, deta, ddeta, phi_prev[:m], tr[0, 0], tr[0, 1], tr[0, 2], ph[0, :m], z1[0, :m], p, kmean,
                       e_b, bl, force, state, peak)
                for j in range(NB):
                    phi_prev[m + j] = ph[0, m + j]
                    zb[j] = z1[0, m + j]
                for j in range(m):
                    e_a[j] = e_b[j]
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
                    fb[q] = fprev[q] + frac * (Fm[k, q] - fprev[q])
                code = bearing_step(hs, ta, True, eta, deta, ddeta, phi_prev, fb, beta, gamma, lam_k, lam_c, psi,
                                    psi_t, abs_psi_t, S, Sinv, mesh, p, kmean, bl, brg, tol, tol_rel, max_iter, kbar,
                                    e_a, e_b, dfull, tr[1, 0], tr[1, 1], tr[1, 2], z1[1], ph[1], wk, mwk, nwk)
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
            accept(eta, deta, ddeta, phi_prev[:m], tr[1, 0], tr[1, 1], tr[1, 2], ph[1, :m], z1[1, :m], p, kmean,
                   e_b, bl, force, state, peak)
            for j in range(NB):
                phi_prev[m + j] = ph[1, m + j]
                zb[j] = z1[1, m + j]
            for j in range(m):
                e_a[j] = e_b[j]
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
                out_y[r, q] = 0.0
                out_v[r, q] = 0.0
            axpy_matvec(phi_t, eta, out_y[r])
            axpy_matvec(phi_t, deta, out_v[r])
            for j in range(m):
                out_f[r, j] = force[j]
                out_s[r, j] = state[j]
            for j in range(NB):
                out_b[r, j] = zb[j]
    status[0] = -1
