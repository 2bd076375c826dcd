"""Closely spaced modes: a frequency-domain maximum-likelihood fit of the output spectral matrix.

Two modes closer than their half-power bands (the default machine's motor groups at 9.35 and
9.44 Hz, 1 % apart at 6 % damping: their half-power bands are 12 times wider than their spacing)
share every spectral line of the record, and SSI-cov, which sees them through a few lags of the
correlation functions, misses or biases them (docs/model.md §17). Here they are fitted where
they are resolved, in the line shape of the channels' cross-spectral matrix over a window
about them:

1. **Data.** The Welch estimate ``G_k`` (Hann, half overlap, ``n`` segments) at the bins of the
   window. Its scatter is known: for a Gaussian record ``G_k`` is (nearly) complex Wishart about
   the true ``S_k`` with ``n`` degrees of freedom, ``cov(vec G) = S^T (x) S / n``. Bins holding a
   periodic line (a harmonic of the speed, a combination tone of the mesh: a bin whose auto
   spectrum stands ``line_factor`` above the running median of its neighbours) are left out with
   their Hann neighbours.
2. **Model.** The positive-power-spectrum (pLSCF) form of an output spectrum, each pole with a
   rank-one residue ``phi_r g_r^T`` (``phi_r`` the mode shape, ``g_r`` its operational reference
   vector), and a Hermitian quadratic for everything outside the window (the tails of the other
   modes, the speed loops' overdamped poles, the noise floor)::

       S(w) = sum_r [phi_r g_r^T / (i w - lambda_r) + conj(phi_r) g_r^H / (i w - conj lambda_r)] + h.c.
              + E_0 + E_1 x + E_2 x^2,        x = (w - w_c) / half-width of the window.

3. **Criterion.** The Whittle negative log-likelihood ``n sum_k [log det S_k + tr(S_k^-1 G_k)]``
   is, to second order about its minimum, the generalised least squares
   ``(n / 2) sum_k || W_k (G_k - S_k) W_k^H ||_F^2`` with ``W_k W_k^H = S_k^-1``: each bin's
   residual whitened by the noise model. It is minimised with the weight first from the data
   (``W`` from ``G_k``, smoothed over three bins) and then, once, from the fitted model: the
   second pass is the asymptotically efficient estimate (Gauss-Newton on the Whittle likelihood
   with the weight of the converged model).
4. **Variable projection.** For given poles and shapes the model is linear in ``g_r`` and the
   ``E_p``: they are solved by linear least squares inside every evaluation, and only the poles
   and the shapes are optimised (:func:`scipy.optimize.least_squares`). The fit runs in the span
   of the leading singular vectors of the window's summed spectral matrix (``n_modes + extra``
   of them); the shapes on all channels are then a linear fit per channel of its cross-spectra
   with those coordinates at the fitted poles (:func:`full_shapes`).
5. **Order.** The fit is made for ``1 .. max_modes`` poles (each start: the previous order's
   poles and one more, and a spread of the poles over the window's peak), and the order with
   the lowest Bayesian information criterion ``2 * n * cost + p ln(N)`` is kept (``p`` real
   parameters, ``N`` real data).

:func:`fit_close_modes` returns the poles (natural frequency, damping ratio), the shapes, the
Whittle deviance per order and the chosen order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tbmdyn.analysis.oma_refine import welch_csd
from tbmdyn.runtime import one_blas_thread

__all__ = ["CloseModeFit", "CloseModePole", "fit_close_modes", "full_shapes", "line_bins"]


@dataclass(frozen=True)
class CloseModePole:
    """A fitted pole: natural frequency (Hz), damping ratio, complex shape per channel."""

    frequency_hz: float
    damping_ratio: float
    shape: np.ndarray


@dataclass(frozen=True)
class CloseModeFit:
    """The result of :func:`fit_close_modes`: the chosen order's poles and how each order fitted.

    ``bic`` and ``cost`` are per order ``1 .. max_modes`` (``cost`` the half sum of squares of the
    whitened residuals, the Whittle deviance over ``averages``); ``window_hz`` the bins used;
    ``averages`` the Welch segments; ``excluded_bins`` the line bins left out.
    """

    poles: tuple[CloseModePole, ...]
    orders: tuple[int, ...]
    cost: tuple[float, ...]
    bic: tuple[float, ...]
    window_hz: tuple[float, float]
    averages: int
    excluded_bins: int


def line_bins(G: np.ndarray, factor: float, half: int = 5) -> np.ndarray:
    """Bins of ``G`` (bins, m, m) holding a periodic line: some channel's auto spectrum above
    ``factor`` times the median of the ``2 half + 1`` bins about it; each with its two neighbours
    (a Hann window spreads a line over three bins)."""
    auto = np.real(np.einsum("kii->ki", G))
    nb = len(auto)
    med = np.empty_like(auto)
    for k in range(nb):
        med[k] = np.median(auto[max(0, k - half):k + half + 1], axis=0)
    hit = np.any(auto > factor * med, axis=1)
    out = hit.copy()
    out[1:] |= hit[:-1]
    out[:-1] |= hit[1:]
    return out


def _poles(f: np.ndarray, z: np.ndarray) -> np.ndarray:
    wn = 2 * math.pi * f
    return wn * (-z + 1j * np.sqrt(np.maximum(1 - z**2, 1e-12)))


def _hermitian_basis(m: int) -> np.ndarray:
    """(m*m, m, m) a real basis of the Hermitian m x m matrices."""
    out = []
    for i in range(m):
        for j in range(i, m):
            e = np.zeros((m, m), complex)
            e[i, j] = e[j, i] = 1.0
            out.append(e)
            if j > i:
                e = np.zeros((m, m), complex)
                e[i, j], e[j, i] = 1j, -1j
                out.append(e)
    return np.array(out)


class _Problem:
    """The whitened least-squares problem of one window in an m-dimensional channel space."""

    def __init__(self, w: np.ndarray, G: np.ndarray, weight: np.ndarray, degree: int):
        self.w, self.G = w, G
        self.nb, self.m = G.shape[0], G.shape[1]
        x = (w - w.mean()) / max(0.5 * (w[-1] - w[0]), 1e-12)
        herm = _hermitian_basis(self.m)
        self.background = np.concatenate([x[None, :, None, None] ** p * herm[:, None] for p in range(degree + 1)])
        self.set_weight(weight)

    def set_weight(self, S: np.ndarray) -> None:
        """Whitening ``W_k = L_k^-1`` with ``L_k L_k^H = S_k``."""
        self.W = np.linalg.inv(np.linalg.cholesky(S))
        self.Gw = self._white(self.G[None])[0]
        Bw = self._white(self.background).reshape(len(self.background), -1).T
        # variable projection of the background, which does not depend on the poles: one QR
        self.Qb = np.linalg.qr(np.concatenate([Bw.real, Bw.imag]))[0]
        b = self.Gw.ravel()
        self.b = self._out(np.concatenate([b.real, b.imag]))

    def _white(self, B: np.ndarray) -> np.ndarray:
        return np.einsum("kab,qkbc,kdc->qkad", self.W, B, np.conj(self.W), optimize=True)

    def mode_basis(self, lam: np.ndarray, V: np.ndarray) -> np.ndarray:
        """(q, bins, m, m) the modal terms: ``c_a c_b^H`` (real and imaginary parts of a Hermitian
        ``Q``) over the columns ``c_a = psi_a / (i w - lambda_a)`` of the poles and their conjugates,
        and ``u c_r^H + c_r u^H`` for unit real and imaginary ``u`` (the cross terms with the
        modes outside the window)."""
        iw = 1j * self.w
        lam_all = np.concatenate([lam, np.conj(lam)])
        V_all = np.concatenate([V, np.conj(V)], axis=1)
        c = V_all[None, :, :] / (iw[:, None, None] - lam_all[None, None, :])  # (bins, m, 2n)
        out = []
        na = c.shape[2]
        for a in range(na):
            for b in range(a, na):
                outer = c[:, :, a, None] * np.conj(c[:, None, :, b])
                if a == b:
                    out.append(outer)
                else:
                    out.append(outer + np.conj(np.swapaxes(outer, 1, 2)))
                    out.append(1j * (outer - np.conj(np.swapaxes(outer, 1, 2))))
        eye = np.eye(self.m)
        for r in range(len(lam)):
            for j in range(self.m):
                for unit in (1.0, 1j):
                    T = unit * eye[None, :, j, None] * np.conj(c[:, None, :, r])
                    out.append(T + np.conj(np.swapaxes(T, 1, 2)))
        return np.array(out)

    def n_linear(self, n: int) -> int:
        return (2 * n) ** 2 + 2 * n * self.m + len(self.background)

    def _out(self, a: np.ndarray) -> np.ndarray:
        """``a`` without its part in the span of the whitened background."""
        return a - self.Qb @ (self.Qb.T @ a)

    def solve(self, lam: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whitened residual (real vector, the background projected out) and the modal
        coefficients at poles ``lam``, shapes ``V``."""
        if not len(lam):
            return self.b, np.zeros(0)
        Mw = self._white(self.mode_basis(lam, V)).reshape(-1, self.nb * self.m * self.m).T
        A = self._out(np.concatenate([Mw.real, Mw.imag]))
        coef = np.linalg.lstsq(A, self.b, rcond=None)[0]
        return self.b - A @ coef, coef

    def model(self, lam: np.ndarray, V: np.ndarray, coef: np.ndarray) -> np.ndarray:
        """The fitted spectral matrix (bins, m, m): modal terms ``coef`` and the background's
        least-squares fit to what they leave."""
        S = np.einsum("q,qkab->kab", coef, self.mode_basis(lam, V)) if len(lam) else np.zeros_like(self.G)
        Bw = self._white(self.background).reshape(len(self.background), -1).T
        Bw = np.concatenate([Bw.real, Bw.imag])
        rest = self._white((self.G - S)[None])[0].ravel()
        e = np.linalg.lstsq(Bw, np.concatenate([rest.real, rest.imag]), rcond=None)[0]
        return S + np.einsum("q,qkab->kab", e, self.background)


def _modal_matrices(n: int, m: int, coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Hermitian ``Q`` (2n, 2n) and the cross-term vectors ``u`` (m, n) of the coefficients of
    :meth:`_Problem.mode_basis`, in its order."""
    na = 2 * n
    Q = np.zeros((na, na), complex)
    k = 0
    for a in range(na):
        for b in range(a, na):
            if a == b:
                Q[a, a] = coef[k]
                k += 1
            else:
                Q[a, b] = coef[k] + 1j * coef[k + 1]
                Q[b, a] = np.conj(Q[a, b])
                k += 2
    u = (coef[k:k + 2 * m * n:2] + 1j * coef[k + 1:k + 2 * m * n:2]).reshape(n, m).T
    return Q, u


def full_shapes(w: np.ndarray, G_cross: np.ndarray, auto: np.ndarray, weight: np.ndarray, lam: np.ndarray,
                V: np.ndarray, coef: np.ndarray, degree: int) -> np.ndarray:
    """Shapes on all channels (channels, n) at fitted poles ``lam`` from the cross-spectra
    ``G_cross`` (bins, channels, m) of every channel with the fit's m coordinates.

    The fitted modal part of the m-dimensional spectrum is ``sum_a psi_a R_a(w) + sum_r u_r c_r^H``
    (columns ``c_a = psi_a / (i w - lambda_a)`` over the poles and their conjugates, rows
    ``R_a = (Q C^H)_a / (i w - lambda_a)`` and the cross terms); a channel's row of cross-spectra
    is the same with that channel's shape entries: ``sum_r [psi_r R_r + conj(psi_r) R_{r+n}]
    + sum_r v_r c_r^H + e(x)``, linear in the channel's ``psi``, ``v`` and the polynomial ``e``,
    a least-squares fit per channel (its columns whitened by ``weight``, the rows by the
    channel's auto spectrum)."""
    n, m = len(lam), V.shape[0]
    Q, u = _modal_matrices(n, m, coef)
    iw = 1j * w
    lam_all = np.concatenate([lam, np.conj(lam)])
    h = 1.0 / (iw[:, None] - lam_all[None, :])  # (bins, 2n)
    C = np.concatenate([V, np.conj(V)], axis=1)[None] * h[:, None, :]  # (bins, m, 2n)
    QC = np.einsum("ab,kmb->kam", Q, np.conj(C))  # (bins, 2n, m): (Q C^H)
    R = h[:, :, None] * QC
    R[:, :n] += h[:, :n, None] * np.conj(u.T)[None]
    x = (w - w.mean()) / max(0.5 * (w[-1] - w[0]), 1e-12)
    rows = [R[:, r] + R[:, r + n] for r in range(n)] + [1j * (R[:, r] - R[:, r + n]) for r in range(n)]
    rows += [np.conj(C[:, :, r]) for r in range(n)] + [1j * np.conj(C[:, :, r]) for r in range(n)]
    for p in range(degree + 1):
        for j in range(m):
            e = np.zeros((len(w), m), complex)
            e[:, j] = x**p
            rows += [e, 1j * e]
    Wc = np.linalg.inv(np.linalg.cholesky(weight))  # (bins, m, m)
    basis = np.einsum("qkm,knm->qkn", np.array(rows), np.conj(Wc))  # rows whitened on the right
    out = np.empty((G_cross.shape[1], n), complex)
    for a in range(G_cross.shape[1]):
        sc = 1.0 / np.sqrt(np.maximum(auto[:, a], 1e-300))[None, :, None]
        A = (basis * sc).reshape(len(rows), -1).T
        b = (np.einsum("km,knm->kn", G_cross[:, a], np.conj(Wc)) * sc[0]).ravel()
        z = np.linalg.lstsq(np.concatenate([A.real, A.imag]), np.concatenate([b.real, b.imag]), rcond=None)[0]
        out[a] = z[:n] + 1j * z[n:2 * n]
    return out


def _fit(problem: _Problem, f0: np.ndarray, z0: np.ndarray, V0: np.ndarray, f_range: tuple[float, float],
         max_evaluations: int):
    """Least squares over the poles and the shapes (each shape's largest starting entry held at 1)."""
    from scipy.optimize import least_squares

    n, m = len(f0), problem.m
    pivot = np.argmax(np.abs(V0), axis=0)
    V0 = V0 / V0[pivot, np.arange(n)]
    free = np.ones((m, n), bool)
    free[pivot, np.arange(n)] = False
    nf = int(free.sum())

    def unpack(theta):
        lam = _poles(theta[0:2 * n:2], theta[1:2 * n:2])
        V = np.ones((m, n), complex)
        V[free] = theta[2 * n:2 * n + nf] + 1j * theta[2 * n + nf:]
        return lam, V

    def residual(theta):
        return problem.solve(*unpack(theta))[0]

    theta0 = np.concatenate([np.ravel(np.column_stack([f0, z0])), V0[free].real, V0[free].imag])
    lo = np.concatenate([np.ravel([(f_range[0], 2e-3)] * n), np.full(2 * nf, -np.inf)])
    hi = np.concatenate([np.ravel([(f_range[1], 0.3)] * n), np.full(2 * nf, np.inf)])
    scale = np.concatenate([np.ravel(np.column_stack([f0 * np.maximum(z0, 0.01), np.maximum(z0, 0.01)])),
                            np.full(2 * nf, 0.1)])
    fit = least_squares(residual, np.clip(theta0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), x_scale=scale,
                        diff_step=1e-6, max_nfev=max_evaluations)
    lam, V = unpack(fit.x)
    return fit.x[:2 * n].reshape(n, 2), lam, V / np.linalg.norm(V, axis=0), float(fit.cost)


def fit_close_modes(y: np.ndarray, fs: float, window_hz: tuple[float, float], *, max_modes: int = 3,
                    start: Sequence[tuple[float, float]] = (), resolution_hz: float | None = None,
                    extra_dimensions: int = 3, degree: int = 2, line_factor: float = 3.0,
                    max_evaluations: int = 100) -> CloseModeFit:
    """Fit the modes inside ``window_hz`` by the Whittle likelihood of the channels' spectral matrix.

    Parameters
    ----------
    y : numpy.ndarray
        (samples, channels) evenly sampled at ``fs``, each channel scaled to a comparable level.
    fs : float
        Sample rate, Hz.
    window_hz : (float, float)
        The window, Hz: it should span a few half-power bandwidths about the close modes.
    max_modes : int
        Orders ``1 .. max_modes`` are fitted; the lowest BIC is kept.
    start : sequence of (float, float)
        Known poles (natural frequency Hz, damping ratio) to start from (e.g. SSI's), if any.
    resolution_hz : float, optional
        Welch bin width, Hz (default: the window's width over 70, at most record length / 40).
    extra_dimensions : int
        The fit runs in the span of ``max_modes + extra_dimensions`` leading singular vectors.
    degree : int
        Degree of the Hermitian polynomial for the out-of-window part.
    line_factor : float
        An auto spectrum this far above its running median marks a periodic line (left out).
    max_evaluations : int
        Bound on residual evaluations per fit (finite-difference Jacobian included).

    Returns
    -------
    CloseModeFit
        Poles of the chosen order (ascending frequency), shapes in ``y``'s channels, the
        per-order cost and BIC.

    Examples
    --------
    Two modes 1 % apart at 6 % damping, seen by two channels with non-orthogonal shapes, each a
    resonator with its exact pole (``z = exp(lambda / fs)``), equal white inputs:

    >>> import numpy as np, scipy.signal as sig
    >>> fs, rng = 40.0, np.random.default_rng(2)
    >>> def mode(f, z):
    ...     w = 2 * np.pi * f
    ...     r, th = np.exp(-z * w / fs), w * np.sqrt(1 - z * z) / fs
    ...     return sig.lfilter([1.0], [1.0, -2 * r * np.cos(th), r * r], rng.standard_normal(24000))
    >>> q1, q2 = mode(10.0, 0.06), mode(10.1, 0.06)
    >>> y = np.column_stack([q1 + 0.3 * q2, -0.4 * q1 + q2]) + 0.02 * rng.standard_normal((24000, 2))
    >>> fit = fit_close_modes(y, fs, (7.0, 13.0), max_modes=2)
    >>> len(fit.poles)
    2
    """
    with one_blas_thread():  # small dense problems: a pool of BLAS threads only adds overhead
        return _fit_window(np.asarray(y, float), fs, window_hz, max_modes, start, resolution_hz, extra_dimensions,
                           degree, line_factor, max_evaluations)


def _fit_window(y, fs, window_hz, max_modes, start, resolution_hz, extra_dimensions, degree, line_factor,
                max_evaluations) -> CloseModeFit:
    lo, hi = window_hz
    if resolution_hz is None:
        resolution_hz = max((hi - lo) / 70.0, 40.0 * fs / len(y))
    nperseg = round(fs / resolution_hz)
    freq, G = welch_csd(y, fs, nperseg)
    averages = max(1, (len(y) - nperseg) // (nperseg // 2) + 1)
    keep = (freq >= lo) & (freq <= hi)
    freq, G = freq[keep], G[keep]
    lines = line_bins(G, line_factor)
    freq, G = freq[~lines], G[~lines]
    auto = np.real(np.einsum("kii->ki", G))
    m = min(G.shape[1], max_modes + extra_dimensions)
    U = np.linalg.svd(G.sum(axis=0), hermitian=True)[0][:, :m]
    Gp = np.einsum("ia,kij,jb->kab", U.conj(), G, U)
    smooth = Gp.copy()
    smooth[1:-1] = (Gp[:-2] + Gp[1:-1] + Gp[2:]) / 3.0
    w = 2 * math.pi * freq
    problem = _Problem(w, Gp, smooth, degree)
    f_range = (float(freq[0]), float(freq[-1]))
    centre = float(np.sum(freq * np.real(np.einsum("kii->k", Gp))) / np.sum(np.real(np.einsum("kii->k", Gp))))
    n_data = 2 * Gp.size
    results, costs, bics = [], [], []
    prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    for n in range(1, max_modes + 1):
        best = None
        for f0, z0, V0 in _starts(n, prev, start, centre, f_range, Gp, freq):
            got = _fit(problem, f0, z0, V0, f_range, max_evaluations)
            if best is None or got[3] < best[3]:
                best = got
        fz, lam, V, _ = best
        # second pass: the weight of the fitted model (the efficient estimate)
        _, coef = problem.solve(lam, V)
        Smod = problem.model(lam, V, coef)
        Smod = 0.5 * (Smod + np.conj(np.swapaxes(Smod, 1, 2)))
        ok = bool(np.all(np.linalg.eigvalsh(Smod)[:, 0] > 0))
        sub = _Problem(w, Gp, Smod if ok else smooth, degree)
        fz, lam, V, cost = _fit(sub, fz[:, 0], fz[:, 1], V, f_range, max_evaluations)
        n_par = 2 * n + 2 * (m - 1) * n + sub.n_linear(n)
        results.append((fz, V, lam, sub, sub.solve(lam, V)[1]))
        costs.append(cost)
        bics.append(2.0 * averages * cost + n_par * math.log(n_data))
        prev = (fz[:, 0], fz[:, 1], V)
    k = int(np.argmin(bics))
    fz, V, lam, sub, coef = results[k]
    S_w = np.linalg.inv(sub.W) @ np.conj(np.swapaxes(np.linalg.inv(sub.W), 1, 2))  # the weight the fit used
    shapes = full_shapes(w, G @ U[None], auto, S_w, lam, V, coef, degree)
    order = np.argsort(fz[:, 0])
    poles = tuple(CloseModePole(float(fz[r, 0]), float(fz[r, 1]), shapes[:, r]) for r in order)
    return CloseModeFit(poles=poles, orders=tuple(range(1, max_modes + 1)), cost=tuple(costs), bic=tuple(bics),
                        window_hz=f_range, averages=averages, excluded_bins=int(lines.sum()))


def _starts(n: int, prev, start: Sequence[tuple[float, float]], centre: float, f_range: tuple[float, float],
            Gp: np.ndarray, freq: np.ndarray):
    """Starting (frequencies, damping ratios, shapes) for an order-n fit."""
    m = Gp.shape[1]
    width = f_range[1] - f_range[0]

    def shapes_at(fs_):
        out = []
        for i, f in enumerate(fs_):
            k = int(np.argmin(np.abs(freq - f)))
            u = np.linalg.svd(Gp[k], hermitian=True)[0]
            out.append(u[:, min(i, m - 1)])
        return np.column_stack(out)

    z = 0.25 * width / (2 * centre)
    cands = []
    if len(start) >= n:
        f0 = np.array([s[0] for s in start[:n]])
        cands.append((f0, np.array([s[1] for s in start[:n]]), shapes_at(f0)))
    if prev is not None:
        for f_new in (centre - 0.1 * width, centre + 0.1 * width):
            f0 = np.append(prev[0], f_new)
            V0 = np.column_stack([prev[2], shapes_at([f_new])[:, 0]])
            cands.append((f0, np.append(prev[1], z), V0))
    for spread in (0.02, 0.08):
        f0 = centre + spread * width * (np.arange(n) - (n - 1) / 2)
        cands.append((f0, np.full(n, z), shapes_at(f0)))
    return cands
