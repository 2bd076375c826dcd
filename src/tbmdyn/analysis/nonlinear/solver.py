"""The nonlinear Newmark driver: checks, the cached inverse and its low-rank terms, the chunk loop."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import eigh

from tbmdyn.analysis.newmark import MeshVariation, NonFiniteResponse
from tbmdyn.analysis.newmark.packing import check_float, check_int, csr_arrays, dense_matrix
from tbmdyn.analysis.nonlinear.bearing import RollerBearing
from tbmdyn.analysis.nonlinear.bearing_kernel import advance_bearing
from tbmdyn.analysis.nonlinear.bearing_physical import advance_bearing_physical
from tbmdyn.analysis.nonlinear.kernel import advance_chunk, coefficients, flank_force
from tbmdyn.analysis.nonlinear.modal_kernel import advance_modal
from tbmdyn.analysis.nonlinear.result import NewtonFailure, NonlinearResult

NEWTON_TOL = 1e-10
"""Newton's convergence tolerance on the mesh coordinates: the residual of ``z + S phi(z) = z0``
(m) relative to the larger of the deflection scale ``max(|p_j|, b_j)`` (with the roller bearing
also its preload deflections ``|delta_0|``, the same tolerance on its five coordinates) and the
size of the terms of ``g_j . y`` (a large rigid rotation of the drive costs digits in ``z``)."""

EVENT_TOL = 1e-6
"""A located contact change lies within this fraction of the deflection scale of its boundary
(1 nm for the default 1 mm backlash; an energy error of order k (EVENT_TOL b)^2 per change)."""

MIN_SUBSTEP = 1e-3
"""A contact change closer than this fraction of dt to either end of its (sub-)step is not split
off: a sub-step of length h recovers the acceleration as ``(y1 - y) / (beta h^2)``, whose rounding
error grows as 1/h^2 (a 1e-6 dt sub-step turned it into energy)."""

MAX_SUBSTEPS = 16
"""Located contact changes per step at most; further ones in the same step are integrated over."""


CLASSICAL_TOL = 1e-12
"""A system counts as classically damped when the modes of ``(K, M)`` diagonalize ``C`` to this
fraction of its largest modal entry; its sub-steps then invert ``K_hat(h)`` in the modes."""


def classical_modes(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(Phi, omega^2, c)`` with ``Phi^T M Phi = I``, ``Phi^T K Phi = diag(omega^2)`` and
    ``Phi^T C Phi = diag(c)`` if ``M, C, K`` are symmetric and the modes of ``(K, M)``
    diagonalize ``C`` to ``CLASSICAL_TOL`` (classical damping: modal, Rayleigh), else None."""
    if not all(np.allclose(A, A.T, rtol=0.0, atol=1e-14 * max(1.0, np.abs(A).max())) for A in (M, C, K)):
        return None
    lam, phi = eigh(K, M)
    cm = phi.T @ C @ phi
    c = np.diag(cm).copy()
    if np.abs(cm - np.diag(c)).max(initial=0.0) > CLASSICAL_TOL * max(np.abs(c).max(initial=0.0), 1e-300):
        return None
    return phi, lam, c


def _deflection_scale(mesh: MeshVariation, backlash: np.ndarray) -> float:
    scale = float(max(np.max(np.abs(mesh.preload), initial=0.0), np.max(backlash, initial=0.0)))
    return scale if scale > 0 else 1e-6


def integrate_nonlinear(M: np.ndarray, C: np.ndarray, K_base: np.ndarray,
                        force: np.ndarray | Callable[[int, int], np.ndarray], dt: float, n_steps: int, *,
                        mesh: MeshVariation, backlash: np.ndarray | float = 0.0, beta: float = 0.25,
                        gamma: float = 0.5, x0: np.ndarray | None = None, v0: np.ndarray | None = None,
                        t0: float = 0.0, output_every: int = 1, chunk_steps: int = 16384,
                        max_events: int = 100_000, newton_iterations: int = 30,
                        modal: bool | None = None, bearing: RollerBearing | None = None) -> NonlinearResult:
    """Integrate ``M y'' + C y' + K_base y + G^T phi(G y, t) = f(t)`` with gear backlash.

    The mesh law (docs/model.md §4, "Backlash"): mesh ``j`` with total deflection
    ``d_j = p_j + g_j . y - e_j(t)`` (``p_j`` the static deflection ``mesh.preload``, ``e_j`` the
    transmission error) carries ``k_j(t) d_j`` on the drive flank (``d_j > 0``), nothing inside the
    backlash (``-b_j <= d_j <= 0``) and ``k_j(t) (d_j + b_j)`` on the back flank; ``k_j(t)`` is the
    rectangular wave of ``mesh`` (step-averaged where it switches inside a step, as in
    :func:`tbmdyn.analysis.newmark.integrate`). ``K_base`` holds the mean mesh stiffness; with
    ``backlash = 0`` the law is linear and the result is that of the linear integrator.

    Each step solves Newmark's implicit equation by Newton on the ``m`` mesh coordinates only,
    with the cached inverse of ``K_hat = K_base + a0 M + a1 C`` (a rank-m Woodbury form). A step in
    which a deflection crosses a flank boundary is split at the crossing (Hermite-located,
    refined to ``EVENT_TOL`` of the deflection scale), so impacts are neither missed nor smeared.

    Args:
        M, C, K_base: ``(n, n)`` mass (M positive definite), damping and stiffness, SI.
        force: ``(n_steps + 1, n)`` rows of the force at ``t0 + i dt`` (N, N*m), or a callable
            ``force(i_start, i_stop)`` returning those rows chunk by chunk; between rows the force
            is interpolated linearly for sub-steps.
        dt: step (s), > 0. n_steps: number of steps.
        mesh: the meshes (vectors ``g_j``, stiffness wave, preload ``p_j``, TE).
        backlash: ``(m,)`` or a scalar, the dead zone width ``b_j`` (m), >= 0.
        beta, gamma: Newmark parameters (default average acceleration: energy-conserving for
            each linear piece).
        x0, v0: initial displacement and velocity about the static state (default 0).
        output_every: keep step 0 and every N-th step.
        max_events: located contact changes kept (all are counted).
        newton_iterations: Newton iterations per step at most.
        modal: integrate in the modal coordinates of a classically damped system
            (:mod:`tbmdyn.analysis.nonlinear.modal_kernel`: ``O(n m)`` per step, no factorization
            for a sub-step); None: when ``C`` is classical, False: in physical coordinates.
        bearing: the roller main bearing on five coordinates
            (:class:`~tbmdyn.analysis.nonlinear.bearing.RollerBearing`): its law replaces the
            linear bearing that ``K_base`` carries (docs/model.md §5); Newton then runs on the
            ``m + 5`` coordinates (:mod:`tbmdyn.analysis.nonlinear.bearing_kernel` in modal
            coordinates, :mod:`~tbmdyn.analysis.nonlinear.bearing_physical` otherwise). None: the
            linear bearing.

    Returns:
        :class:`NonlinearResult`.

    Raises:
        ValueError: bad input (negative backlash, shapes, beta/gamma).
        NewtonFailure: Newton did not converge (``mesh``, ``time``; ``mesh >= m``: bearing
            coordinate ``mesh - m``).
        NonFiniteResponse: the state became non-finite.

    Examples
    --------
    A single mesh between two 1 kg masses, loaded by 1 N against 1e6 N/m, 1 um backlash:

    >>> import numpy as np
    >>> from tbmdyn.analysis.newmark import MeshVariation
    >>> g = np.array([[1.0, -1.0]])
    >>> mesh = MeshVariation.rectangular(g, [1e6], frequency_hz=0.0, contact_ratio=1.0,
    ...                                  ratio_low_high=1.0, preload=[1e-6])
    >>> K = 1e6 * g.T @ g
    >>> f = np.zeros((201, 2)); f[:, 0] = -4.0; f[:, 1] = 4.0  # pulls the teeth apart
    >>> res = integrate_nonlinear(np.eye(2), np.zeros((2, 2)), K, f, 1e-5, 200, mesh=mesh,
    ...                           backlash=1e-6)
    >>> res.events()["kind"].iloc[0]
    'contact loss'
    """
    Md = dense_matrix(M, "M")
    n = Md.shape[0]
    Cd = dense_matrix(C, "C")
    Kd = dense_matrix(K_base, "K_base")
    if Cd.shape != (n, n) or Kd.shape != (n, n):
        raise ValueError(f"M, C, K_base must have the same shape; got {Md.shape}, {Cd.shape}, {Kd.shape}")
    if not isinstance(mesh, MeshVariation) or mesh.vectors.shape[1] != n:
        raise ValueError(f"mesh: expected a MeshVariation with {n} columns")
    m = mesh.n_meshes
    bl = np.broadcast_to(np.asarray(backlash, dtype=np.float64), (m,)).copy()
    if not np.all(np.isfinite(bl)) or np.any(bl < 0.0):
        raise ValueError(f"backlash: must be finite and >= 0 m, got {bl}")
    dt = check_float(dt, "dt")
    if dt <= 0.0:
        raise ValueError(f"dt: must be > 0, got {dt}")
    n_steps = check_int(n_steps, "n_steps", 0)
    output_every = check_int(output_every, "output_every", 1)
    chunk_steps = check_int(chunk_steps, "chunk_steps", 1)
    beta, gamma, t0 = check_float(beta, "beta"), check_float(gamma, "gamma"), check_float(t0, "t0")
    if not 0.0 < beta <= 0.5 or not 0.5 <= gamma <= 1.0:
        raise ValueError(f"beta, gamma: need 0 < beta <= 0.5 and 0.5 <= gamma <= 1, got {beta}, {gamma}")
    G = np.ascontiguousarray(mesh.vectors)
    p = np.ascontiguousarray(mesh.preload)
    kmean = np.ascontiguousarray(mesh.k_mean)
    c = coefficients(beta, gamma, dt)
    K_hat = Kd + c[0] * Md + c[1] * Cd
    kinv = np.linalg.inv(K_hat)
    kinv_t = np.ascontiguousarray(kinv.T)
    U = np.ascontiguousarray((kinv @ G.T).T)
    S = np.ascontiguousarray(G @ U.T)
    S_inv = np.ascontiguousarray(np.linalg.inv(S))
    nnz = max(1, int(np.max(np.count_nonzero(G, axis=1), initial=1)))
    g_idx = np.zeros((m, nnz), np.int64)
    g_val = np.zeros((m, nnz))
    for j in range(m):
        nz = np.flatnonzero(G[j])
        g_idx[j, : len(nz)] = nz
        g_val[j, : len(nz)] = G[j, nz]
    m_diag = np.ascontiguousarray(np.diag(Md))
    m_is_diag = bool(np.count_nonzero(Md - np.diag(m_diag)) == 0)
    minv_g = np.ascontiguousarray(G / m_diag if m_is_diag else np.linalg.solve(Md, G.T).T)
    sysm = (m_diag, csr_arrays(Md - np.diag(m_diag)), np.ascontiguousarray(Cd.T), Kd, Md, Cd)
    mesh_t = (float(mesh.frequency_hz), np.ascontiguousarray(mesh.phase), np.ascontiguousarray(mesh.duty),
              np.ascontiguousarray(mesh.k_high), np.ascontiguousarray(mesh.k_low), float(mesh.te_amplitude))
    scale = _deflection_scale(mesh, bl)
    if bearing is not None:
        if bearing.rows.shape != (5, n):
            raise ValueError(f"bearing: expected rows of shape (5, {n}), got {bearing.rows.shape}")
        brg = bearing.kernel_terms()
        scale = max(scale, float(np.abs(bearing.preload).max()))

    if callable(force):
        force_fn = force
    else:
        arr = np.ascontiguousarray(force, dtype=np.float64)
        if arr.shape != (n_steps + 1, n):
            raise ValueError(f"force: expected shape {(n_steps + 1, n)}, got {arr.shape}")

        def force_fn(i0: int, i1: int) -> np.ndarray:
            return arr[i0:i1]

    y = np.zeros(n) if x0 is None else np.array(x0, dtype=np.float64).reshape(n)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=np.float64).reshape(n)
    # initial acceleration from the equation of motion, with the state's stiffness at t0
    k0 = mesh.stiffness_at(np.array([t0]))[0]
    e0 = mesh.transmission_error_at(np.array([t0]))[0]
    z = G @ y
    phi = np.array([flank_force(p[j] + z[j] - e0[j], k0[j], bl[j])[0] for j in range(m)]) - kmean * (p + z)
    F = np.ascontiguousarray(force_fn(0, min(chunk_steps, n_steps + 1)), dtype=np.float64)
    rhs = F[0] - Cd @ v - Kd @ y - G.T @ phi
    if bearing is not None:
        phi_b = bearing.correction(y)[0]
        rhs = rhs - bearing.rows.T @ phi_b
        phi = np.concatenate([phi, phi_b])
        out_b = np.empty((n_steps // output_every + 1, 5))
        out_b[0] = bearing.rows @ y
    a = rhs / m_diag if m_is_diag else np.linalg.solve(Md, rhs)
    n_out = n_steps // output_every + 1
    out_y, out_v = np.empty((n_out, n)), np.empty((n_out, n))
    out_f, out_s = np.empty((n_out, m)), np.empty((n_out, m), np.int8)
    out_y[0], out_v[0] = y, v
    out_f[0] = phi[:m] + kmean * (p + z)
    out_s[0] = np.where(p + z - e0 > 0, 1, np.where(p + z - e0 >= -bl, 0, -1))
    peak = np.stack([out_f[0].copy(), out_f[0].copy()])
    ev_t, ev_j, ev_s = np.empty(max_events), np.empty(max_events, np.int64), np.empty(max_events, np.int8)
    ev_n = np.zeros(1, np.int64)
    status = np.full(2, -1, np.int64)
    locate = bool(np.any(bl > 0))
    modes = classical_modes(Md, Cd, Kd) if modal is None or modal else None
    if modal and modes is None:
        raise ValueError("modal: the damping is not classical (the modes of K, M do not diagonalize C)")
    if bearing is not None and modes is None:  # the physical path on the rows [G; B]
        Ga = np.ascontiguousarray(np.vstack([G, bearing.rows]))
        Ua = np.ascontiguousarray((kinv @ Ga.T).T)
        Sa = np.ascontiguousarray(Ga @ Ua.T)
        Sa_inv = np.ascontiguousarray(np.linalg.inv(Sa))
        nnz_a = max(1, int(np.max(np.count_nonzero(Ga, axis=1), initial=1)))
        ga_idx = np.zeros((m + 5, nnz_a), np.int64)
        ga_val = np.zeros((m + 5, nnz_a))
        for j in range(m + 5):
            nz = np.flatnonzero(Ga[j])
            ga_idx[j, : len(nz)] = nz
            ga_val[j, : len(nz)] = Ga[j, nz]
        minv_ga = np.ascontiguousarray(Ga / m_diag if m_is_diag else np.linalg.solve(Md, Ga.T).T)
    if modes is not None:
        Phi, lam_k, lam_c = modes
        proj = np.ascontiguousarray(Md @ Phi)  # eta = Phi^T M y; a force row projects as f @ Phi
        phi_t = np.ascontiguousarray(Phi.T)
        psi = np.ascontiguousarray((G if bearing is None else np.vstack([G, bearing.rows])) @ Phi)
        psi_t = np.ascontiguousarray(psi.T)
        d_full = lam_k + c[0] + c[1] * lam_c
        # the full step's D^-1 and D^-1 times the coefficients of eta, eta', eta'' in its right side
        dfull = np.ascontiguousarray(np.stack([np.ones(n), c[0] + c[1] * lam_c, c[2] + c[4] * lam_c,
                                               c[3] + c[5] * lam_c]) / d_full)
        S = np.ascontiguousarray((psi / d_full) @ psi.T)
        S_inv = np.ascontiguousarray(np.linalg.inv(S))
        y, v, a = y @ proj, v @ proj, a @ proj
        F = np.ascontiguousarray(F @ Phi)
    i_start, f_last = 0, F[0].copy()
    while True:
        k_first = 1 if i_start == 0 else 0
        if bearing is not None and modes is None:
            advance_bearing_physical(F, f_last, k_first, F.shape[0], i_start, t0, dt, beta, gamma, sysm, kinv_t, Ua,
                                     Sa, Sa_inv, Ga, ga_idx, ga_val, minv_ga, mesh_t, p, kmean, bl, brg,
                                     NEWTON_TOL * scale, NEWTON_TOL, newton_iterations, EVENT_TOL * scale, MIN_SUBSTEP,
                                     MAX_SUBSTEPS, locate, y, v, a, phi, output_every, out_y, out_v, out_f, out_s,
                                     out_b, peak, ev_t, ev_j, ev_s, ev_n, status)
        elif bearing is not None:
            advance_bearing(F, f_last, k_first, F.shape[0], i_start, t0, dt, beta, gamma, lam_k, lam_c, psi, psi_t,
                            np.abs(psi_t), phi_t, S, S_inv, dfull, mesh_t, p, kmean, bl, brg, NEWTON_TOL * scale,
                            NEWTON_TOL, newton_iterations, EVENT_TOL * scale, MIN_SUBSTEP, MAX_SUBSTEPS, locate,
                            y, v, a, phi, output_every, out_y, out_v, out_f, out_s, out_b, peak, ev_t, ev_j, ev_s,
                            ev_n, status)
        elif modes is None:
            advance_chunk(F, f_last, k_first, F.shape[0], i_start, t0, dt, beta, gamma, sysm, kinv_t, U, S, S_inv,
                          G, g_idx, g_val, minv_g, mesh_t, p, kmean, bl, NEWTON_TOL * scale, NEWTON_TOL,
                          newton_iterations, EVENT_TOL * scale, MIN_SUBSTEP, MAX_SUBSTEPS, locate, y, v, a, phi,
                          output_every, out_y, out_v, out_f, out_s, peak, ev_t, ev_j, ev_s, ev_n, status)
        else:
            advance_modal(F, f_last, k_first, F.shape[0], i_start, t0, dt, beta, gamma, lam_k, lam_c, psi, psi_t,
                          np.abs(psi_t), phi_t, S, S_inv, dfull, mesh_t, p, kmean, bl, NEWTON_TOL * scale,
                          NEWTON_TOL, newton_iterations, EVENT_TOL * scale, MIN_SUBSTEP, MAX_SUBSTEPS, locate,
                          y, v, a, phi, output_every, out_y, out_v, out_f, out_s, peak, ev_t, ev_j, ev_s, ev_n, status)
        if status[0] >= 0:
            step = i_start + int(status[0])
            t_bad = t0 + step * dt
            if status[1] == -1000:
                raise NonFiniteResponse(f"the response became non-finite at t = {t_bad:.9g} s (step {step})",
                                        dof_index=0, time=t_bad, step=step)
            j = -int(status[1]) - 1
            where = f"mesh {j + 1}" if j < m else f"bearing coordinate {j - m + 1}"
            raise NewtonFailure(f"Newton did not converge at {where} in the step ending at t = {t_bad:.9g} s "
                                f"(tolerance {NEWTON_TOL * scale:.3g} m, {newton_iterations} iterations)",
                                mesh=j, time=t_bad, step=step)
        i_stop = i_start + F.shape[0]
        if i_stop > n_steps:
            break
        f_last = F[-1].copy()
        i_start = i_stop
        F = np.ascontiguousarray(force_fn(i_start, min(i_start + chunk_steps, n_steps + 1)), dtype=np.float64)
        if modes is not None:
            F = np.ascontiguousarray(F @ Phi)
    if modes is not None:
        y, v, a = Phi @ y, Phi @ v, Phi @ a
    kept = int(min(ev_n[0], max_events))
    return NonlinearResult(
        time=t0 + np.arange(n_out) * output_every * dt, displacement=out_y, velocity=out_v, mesh_force=out_f,
        contact=out_s, peak_force=peak, event_time=ev_t[:kept].copy(), event_mesh=ev_j[:kept].copy(),
        event_state=ev_s[:kept].copy(), events_total=int(ev_n[0]), x_final=y.copy(), v_final=v.copy(),
        a_final=a.copy(), t_final=t0 + n_steps * dt, steps=n_steps,
        bearing_coordinates=None if bearing is None else out_b)
