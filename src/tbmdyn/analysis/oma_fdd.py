"""Frequency-domain decomposition (FDD): the singular values of the channels' spectral matrix.

The second, independent method of :func:`tbmdyn.analysis.oma.identify` (Brincker, Zhang and
Andersen 2001). For output-only records of lightly damped modes, the spectral matrix of the
channels near a mode's frequency is dominated by one rank-one term, ``G(f) ~ |h(f)|^2 phi phi^H``
plus the other modes' tails and the noise. So:

1. ``G(f)`` is the Welch estimate over all channel pairs (Hann window, half overlap, one-sided),
   of the channels as the identification prepared them (band-passed, decimated, each scaled to
   unit variance, so that accelerations and drive speeds weigh alike);
2. at each frequency its singular value decomposition ``G = U diag(s) U^H``; a mode is a peak of
   the first singular value ``s_1(f)``, and the first singular vector there is its shape;
3. for each mode SSI found, the peak of ``s_1`` within its half-power band (at least two bins
   either side), refined by a parabola through the logarithms of the peak bin and its two
   neighbours, gives the FDD frequency; the shape is the first singular vector at the peak bin,
   and its MAC with SSI's shape says whether both methods see the same mode.

FDD cannot resolve modes whose half-power bands overlap (one peak of ``s_1``, the second mode
under ``s_2``) and its frequency is only as fine as the bins (a fraction of ``fs / nperseg`` after
the parabola); it is the cross-check, not the estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FDDPeak", "SingularValueSpectrum", "fdd_peak", "singular_value_spectrum"]

MAX_SEGMENT = 4096
"""Longest Welch segment (samples): 0.081 Hz bins for a 1 kHz record identified over 2-110 Hz
(decimated to 333 samples/s)."""


@dataclass(frozen=True)
class SingularValueSpectrum:
    """Singular values of the spectral matrix of the (normalised) channels by frequency.

    ``frequency_hz`` (bins,), ``values`` (bins, k) the k largest singular values, descending
    (unit^2/Hz of the normalised channels), ``vectors`` (bins, channels) the first singular vector
    at each bin (unit norm, complex), ``segments`` the number of Welch segments averaged.
    """

    frequency_hz: np.ndarray
    values: np.ndarray
    vectors: np.ndarray
    segments: int

    @property
    def resolution_hz(self) -> float:
        return float(self.frequency_hz[1] - self.frequency_hz[0])


@dataclass(frozen=True)
class FDDPeak:
    """The peak of the first singular value near a frequency: ``frequency_hz`` (parabola through
    the log of three bins), ``shape`` the first singular vector at the peak bin, ``bin`` its index."""

    frequency_hz: float
    shape: np.ndarray
    bin: int


def segment_length(samples: int) -> int:
    """Welch segment: the largest power of two of at most an eighth of the record, <= MAX_SEGMENT
    (at least 15 half-overlapping segments, and fine bins for long records)."""
    return int(min(MAX_SEGMENT, max(16, 2 ** math.floor(math.log2(max(samples // 8, 16))))))


def singular_value_spectrum(y: np.ndarray, fs: float, *, nperseg: int | None = None,
                            keep: int = 3) -> SingularValueSpectrum:
    """The Welch spectral matrix of the columns of ``y`` and its singular values at each bin.

    Parameters
    ----------
    y : numpy.ndarray
        (samples, channels), evenly sampled at ``fs``.
    fs : float
        Samples per second.
    nperseg : int, optional
        Welch segment length (default :func:`segment_length`).
    keep : int
        Singular values kept per bin.

    Examples
    --------
    Two independent white channels of variance 1 and 4: the spectral matrix is diagonal, its
    singular values the two one-sided PSDs, 2 / fs and 8 / fs:

    >>> import numpy as np
    >>> y = np.random.default_rng(0).standard_normal((200000, 2)) * [1.0, 2.0]
    >>> sv = singular_value_spectrum(y, 100.0, nperseg=256)
    >>> np.round(np.median(sv.values[5:-5], axis=0) * 100.0, 1).tolist()
    [8.0, 2.0]
    """
    from scipy import signal

    y = np.asarray(y, float)
    n = nperseg or segment_length(len(y))
    freq, _, Z = signal.stft(y.T, fs, window="hann", nperseg=n, noverlap=n // 2, detrend="constant",
                             return_onesided=True, boundary=None, padded=False, scaling="psd")
    # Z: (channels, bins, segments); scaling="psd" makes mean |Z|^2 the two-sided density per bin
    G = np.einsum("ikt,jkt->kij", Z, np.conj(Z)) / Z.shape[2]
    G[1:-1] *= 2.0  # one-sided
    U, s, _ = np.linalg.svd(G, hermitian=True)
    k = min(keep, s.shape[1])
    return SingularValueSpectrum(frequency_hz=freq, values=s[:, :k], vectors=U[:, :, 0], segments=int(Z.shape[2]))


def fdd_peak(sv: SingularValueSpectrum, frequency_hz: float, half_width_hz: float) -> FDDPeak | None:
    """The largest ``s_1`` within ``frequency_hz +- max(half_width_hz, 2 bins)``; None when the
    largest sits on the window's edge (a rising tail of another peak, not a peak here)."""
    f = sv.frequency_hz
    df = sv.resolution_hz
    width = max(half_width_hz, 2.0 * df)
    inside = np.flatnonzero((f >= frequency_hz - width) & (f <= frequency_hz + width))
    if len(inside) < 3:
        return None
    s1 = sv.values[:, 0]
    k = int(inside[np.argmax(s1[inside])])
    if k in (inside[0], inside[-1]) or k == 0 or k == len(f) - 1:
        return None
    a, b, c = np.log(np.maximum(s1[k - 1:k + 2], 1e-300))
    curve = a - 2.0 * b + c
    shift = 0.5 * (a - c) / curve if curve < 0 else 0.0
    return FDDPeak(frequency_hz=float(f[k] + shift * df), shape=sv.vectors[k].copy(), bin=k)
