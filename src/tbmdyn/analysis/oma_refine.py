"""Closely spaced modes: the poles of SSI refined by a local fit of the measured spectral matrix.

Two modes closer than their half-power bands (the default machine's motor modes 1 % apart at
6 % damping, the lateral pair at 51 Hz) share every spectral line of the record. SSI-cov
estimates them from a few lags of the correlation functions, and with so much overlap its
estimates pull each other (docs/model.md §17). The refinement fits the cross-spectral matrix
``G(f)`` of the channels (Welch, Hann, half overlap) in a window about the cluster by the modal
form of an output spectrum: for poles ``lambda_r`` of the cluster,

    G_ij(w) = sum_r [a_rij / (i w - lambda_r) + b_rij / (i w - conj lambda_r)
                     + c_rij / (-i w - conj lambda_r) + d_rij / (-i w - lambda_r)]
              + e0_ij + e1_ij x + e2_ij x^2,      x = (w - w_c) / half-width,

the quadratic carrying the tails of the modes outside the window. For given poles the
coefficients are a linear least-squares fit, element by element, weighted by
``1 / sqrt(G_ii G_jj)`` (the scatter of a Welch estimate); the poles minimise what is left
(variable projection, :func:`scipy.optimize.least_squares`), starting from SSI's. The mode shape
is the first left singular vector of the residue matrix ``a_r`` (the residue of an output
spectrum at a pole is ``phi_r g_r^T``). The Welch window widens a line by about
``2 / T_segment``; the segments are long enough that this stays below a tenth of the narrowest
half-power band of the cluster.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["RefinedPole", "fit_spectrum", "refine_poles", "welch_csd"]


@dataclass(frozen=True)
class RefinedPole:
    """A refined pole: natural frequency (Hz), damping ratio, complex shape per channel."""

    frequency_hz: float
    damping_ratio: float
    shape: np.ndarray


def welch_csd(x: np.ndarray, fs: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided cross-spectral density matrix of the columns of ``x`` (samples, m): Welch with a
    Hann window and half overlap. Returns ``(frequency_hz, csd)`` with csd (bins, m, m),
    ``csd[k, i, j] = E[X_i X_j^*]`` scaled to units^2/Hz.

    Examples
    --------
    White noise of unit variance at 100 Hz has the one-sided density 2 / 100 = 0.02 per Hz:

    >>> import numpy as np
    >>> f, g = welch_csd(np.random.default_rng(0).standard_normal((100000, 1)), 100.0, 256)
    >>> bool(abs(np.real(g[1:-1, 0, 0]).mean() / 0.02 - 1) < 0.02)
    True
    """
    from scipy.signal import get_window

    x = np.asarray(x, float)
    x = x - np.mean(x, axis=0)
    nperseg = min(int(nperseg), len(x))
    win = get_window("hann", nperseg)
    step = max(nperseg // 2, 1)
    acc = np.zeros((nperseg // 2 + 1, x.shape[1], x.shape[1]), complex)
    count = 0
    for s in range(0, len(x) - nperseg + 1, step):
        X = np.fft.rfft(x[s:s + nperseg] * win[:, None], axis=0)
        acc += X[:, :, None] * np.conj(X[:, None, :])
        count += 1
    csd = acc / (count * fs * np.sum(win**2))
    csd[1:] *= 2.0
    if nperseg % 2 == 0:
        csd[-1] /= 2.0
    return np.fft.rfftfreq(nperseg, 1.0 / fs), csd


def _poles(theta: np.ndarray) -> np.ndarray:
    f, z = theta[0::2], theta[1::2]
    wn = 2 * math.pi * f
    return wn * (-z + 1j * np.sqrt(np.maximum(1 - z**2, 1e-12)))


def refine_poles(y: np.ndarray, fs: float, start: Sequence[tuple[float, float, np.ndarray]], *,
                 window_half_widths: float = 3.0, extra_dimensions: int = 2) -> list[RefinedPole]:
    """Refine the poles ``start`` [(frequency Hz, damping ratio, shape), ...] of one cluster of
    close modes by the local fit of the channels' spectral matrix (module docstring).

    Parameters
    ----------
    y : numpy.ndarray
        (samples, channels) evenly sampled at ``fs``, each channel scaled to a comparable level.
    fs : float
        Sample rate, Hz.
    start : sequence of (float, float, numpy.ndarray)
        The cluster's poles from SSI: natural frequency (Hz), damping ratio, complex shape in
        ``y``'s channels.
    window_half_widths : float
        The window spans this many half-power half-widths ``zeta f`` beyond the outer poles.
    extra_dimensions : int
        The fit runs in the span of the ``len(start) + extra_dimensions`` leading singular vectors
        of the window's summed spectral matrix (the modes' span and the largest of the tails of
        the others), the shapes are mapped back to all channels.

    Returns
    -------
    list of RefinedPole
        The refined poles in the order of ``start``; shapes in ``y``'s channel scaling.

    Examples
    --------
    Two modes 1 % apart at 5 % damping, seen by two channels with orthogonal shapes, each a
    resonator with its exact pole (``z = exp(lambda / fs)``); started 2 % off, the refinement
    brings both within 1 %:

    >>> import numpy as np, scipy.signal as sig
    >>> fs, rng = 50.0, np.random.default_rng(2)
    >>> def mode(f, z):
    ...     w = 2 * np.pi * f
    ...     r, th = np.exp(-z * w / fs), w * np.sqrt(1 - z * z) / fs
    ...     return sig.lfilter([1.0], [1.0, -2 * r * np.cos(th), r * r], rng.standard_normal(100000))
    >>> q1, q2 = mode(5.0, 0.05), mode(5.05, 0.05)
    >>> y = np.column_stack([q1 + q2, q1 - q2]) + 0.01 * rng.standard_normal((100000, 2))
    >>> got = refine_poles(y, fs, [(4.9, 0.05, np.array([1.0, 0.8])), (5.15, 0.05, np.array([0.8, -1.0]))])
    >>> [bool(abs(p.frequency_hz / f - 1) < 0.01) for p, f in zip(got, (5.0, 5.05))]
    [True, True]
    """
    f0 = np.array([float(p[0]) for p in start])
    z0 = np.clip([float(p[1]) for p in start], 1e-3, 0.5)
    f_lo = float(np.min(f0 * (1 - window_half_widths * z0)))
    f_hi = float(np.max(f0 * (1 + window_half_widths * z0)))
    narrow = float(np.min(f0 * z0))
    nperseg = int(2 ** math.ceil(math.log2(max(16.0, 10.0 * fs / max(narrow, 1e-6)))))
    nperseg = min(nperseg, max(len(y) // 8, 16))
    freq, G = welch_csd(y, fs, nperseg)
    keep = (freq >= max(f_lo, 0.0)) & (freq <= min(f_hi, 0.5 * fs))
    freq, G = freq[keep], G[keep]
    m = min(G.shape[1], len(start) + extra_dimensions)
    if m < G.shape[1]:  # the cluster's modes span few dimensions of the channels' space: fit there
        U = np.linalg.svd(G.sum(axis=0), hermitian=True)[0][:, :m]
        Gp = np.einsum("ia,kij,jb->kab", U.conj(), G, U)
        start_p = [(f, z, U.conj().T @ np.asarray(v, complex)) for f, z, v in start]
        return [RefinedPole(p.frequency_hz, p.damping_ratio, U @ p.shape) for p in fit_spectrum(freq, Gp, start_p)]
    return fit_spectrum(freq, G, start)


def fit_spectrum(freq: np.ndarray, G: np.ndarray, start: Sequence[tuple[float, float, np.ndarray]], *,
                 max_evaluations: int = 1500) -> list[RefinedPole]:
    """The fit of :func:`refine_poles` on a given spectral matrix ``G`` (bins, channels, channels)
    over ``freq`` (Hz, evenly spaced, the window about the cluster); at most ``max_evaluations``
    evaluations of the residual (the finite-difference Jacobian's included): the cost is bounded,
    the fit may stop short of convergence on a large cluster."""
    from scipy.optimize import least_squares

    n = len(start)
    f0 = np.array([float(p[0]) for p in start])
    z0 = np.clip([float(p[1]) for p in start], 1e-3, 0.5)
    V0 = np.column_stack([np.asarray(p[2], complex) / np.linalg.norm(p[2]) for p in start])
    nb, nch = len(freq), G.shape[1]
    w = 2 * math.pi * freq
    x = (w - w.mean()) / max(0.5 * (w[-1] - w[0]), 1e-12)
    X = np.column_stack([np.ones(nb), x, x**2])
    iu, ju = np.triu_indices(nch)  # the spectral matrix is Hermitian: its upper triangle holds it all
    auto = np.real(np.einsum("kii->ki", G))
    smooth = np.stack([np.convolve(np.pad(a, 2, mode="edge"), np.ones(5) / 5, mode="valid") for a in auto.T], 1)
    wt = 1.0 / np.sqrt(smooth[:, iu] * smooth[:, ju])  # (bins, elements): a Welch estimate's scatter
    Xw = wt.T[:, :, None] * X[None, :, :]  # (elements, bins, 3)
    P = np.eye(nb)[None] - Xw @ np.linalg.pinv(Xw)  # (elements, bins, bins): removes the smooth background
    data = np.einsum("ekb,be->ke", P, G[:, iu, ju] * wt)  # (bins, elements)
    target = np.concatenate([data.real.ravel(), data.imag.ravel()])
    basis = np.column_stack([np.ones(nb), x])  # the residue's right factor varies slowly across the window

    def unpack(theta):
        V = (theta[2 * n:2 * n + nch * n] + 1j * theta[2 * n + nch * n:]).reshape(nch, n)
        return _poles(theta[:2 * n]), V / np.linalg.norm(V, axis=0)

    def solve(theta):
        lam, V = unpack(theta)
        L = 1.0 / (1j * w[:, None] - lam[None, :])  # (bins, n)
        nk = basis.shape[1]
        # element (i, j): sum_r,k [V_ir x^k L_r conj(b_jrk) + conj(V_jr) x^k conj(L_r) b_irk]
        D1 = np.zeros((nb, len(iu), n, nk, nch), complex)  # coefficient of conj(b)
        D2 = np.zeros_like(D1)  # coefficient of b
        e = np.arange(len(iu))
        for r in range(n):
            for k in range(nk):
                D1[:, e, r, k, ju] = V[iu, r][None, :] * wt * (basis[:, k] * L[:, r])[:, None]
                D2[:, e, r, k, iu] += np.conj(V[ju, r])[None, :] * wt * (basis[:, k] * np.conj(L[:, r]))[:, None]
        D1 = D1.reshape(nb, len(iu), -1)
        D2 = D2.reshape(nb, len(iu), -1)
        cr = np.einsum("ekb,beu->keu", P, D1 + D2).reshape(nb * len(iu), -1)  # real part of b
        ci = np.einsum("ekb,beu->keu", P, 1j * (D2 - D1)).reshape(nb * len(iu), -1)  # imaginary part
        A = np.block([[cr.real, ci.real], [cr.imag, ci.imag]])
        coef = np.linalg.lstsq(A, target, rcond=None)[0]
        return target - A @ coef

    def residual(theta):
        return solve(theta)

    theta0 = np.concatenate([np.ravel(np.column_stack([f0, z0])), V0.real.ravel(), V0.imag.ravel()])
    lo = np.concatenate([np.ravel([(freq[0], 1e-4)] * n), np.full(2 * nch * n, -np.inf)])
    hi = np.concatenate([np.ravel([(freq[-1], 0.5)] * n), np.full(2 * nch * n, np.inf)])
    scale = np.concatenate([np.ravel(np.column_stack([f0 * np.maximum(z0, 0.01), np.maximum(z0, 0.01)])),
                            np.full(2 * nch * n, 0.1)])
    fit = least_squares(residual, np.clip(theta0, lo + 1e-12, hi - 1e-12), bounds=(lo, hi), x_scale=scale,
                        diff_step=1e-5, max_nfev=max_evaluations)
    lam, _ = unpack(fit.x)
    V = residue_shapes(w, G, lam, X)
    return [RefinedPole(float(fit.x[2 * r]), float(fit.x[2 * r + 1]), V[:, r]) for r in range(n)]


def residue_shapes(w: np.ndarray, G: np.ndarray, lam: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Shapes (channels, poles) at given poles: every element of ``G`` fitted by free residues
    ``a_rij / (i w - lambda_r) + c_rij / (-i w - conj lambda_r)`` and the smooth ``background``
    columns (a linear least-squares fit, weighted by ``1 / sqrt(G_ii G_jj)``), each pole's shape
    the first left singular vector of its residue matrix ``a_r`` (``phi_r g_r^T``)."""
    nb, nch = G.shape[0], G.shape[1]
    L = 1.0 / (1j * w[:, None] - lam[None, :])
    Phi = np.concatenate([L, np.conj(L), background], axis=1)  # (bins, 2n + k)
    auto = np.real(np.einsum("kii->ki", G))
    wt = 1.0 / np.sqrt(auto[:, :, None] * auto[:, None, :])  # (bins, i, j)
    A = wt.reshape(nb, -1).T[:, :, None] * Phi[None]  # (elements, bins, p)
    coef = np.einsum("epk,ek->ep", np.linalg.pinv(A), (G * wt).reshape(nb, -1).T)
    out = np.empty((nch, len(lam)), complex)
    for r in range(len(lam)):
        out[:, r] = np.linalg.svd(coef[:, r].reshape(nch, nch))[0][:, 0]
    return out
