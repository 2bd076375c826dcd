"""Operational modal analysis: modes from operating vibration (``tbmdyn compare``).

Covariance-driven stochastic subspace identification (SSI-cov/ref, Peeters and De Roeck 1999)
with :mod:`strid`, a stabilisation diagram and an automatic choice of the physical poles:

1. The channels (SI) lose their mean, are band-passed to ``band_hz`` (4th-order Butterworth,
   zero phase), decimated to about 2.5 times the band's upper limit, and scaled to unit variance
   (so accelerations and drive speeds weigh alike); shapes are scaled back to SI at the end.
2. SSI-cov at the model orders ``min_order, min_order + 2, ..., max_order`` with
   ``block_rows`` block rows; poles inside the band with a damping ratio below ``max_damping``
   are kept (and above ``-harmonic_damping``: a sine's pole lies on the unit circle, its estimated
   damping is zero give or take the estimate's scatter).
3. A pole is *stable* when the next lower order has a pole within ``frequency_tolerance``
   (relative) in frequency, ``damping_tolerance`` (relative, at least 0.002 absolute) in damping
   and with MAC of at least ``mac_tolerance``.
4. The stable poles are grouped (frequency within ``frequency_tolerance`` and MAC of at least
   ``group_mac`` with the group's first pole, one pole per order); a group seen at
   ``min_stable_fraction`` of the orders or more is an identified mode: median frequency and
   damping, the mean of its poles' shapes (each scaled onto the highest order's).
   ``group_mac`` is below ``mac_tolerance`` because closely spaced modes (the motor modes, 2 %
   apart at 6 % damping) mix differently at each order.
5. Harmonics: a mode within a harmonic's ``width_hz`` of its frequency (the mesh and rotation
   orders at the recorded speed with their sidebands, :func:`tbmdyn.analysis.compare.harmonics_of`)
   and with a damping ratio below ``harmonic_damping`` is a forced response at that order,
   reported as a harmonic, not as a mode (a periodic force gives a pole of almost zero damping;
   the machine's modes have 1.5 % and more). A mode with a damping ratio below ``line_damping``
   that matches no declared harmonic is reported as a harmonic too, ``"unexplained periodic
   line"``: an undamped pole is a forced line (a combination tone of the mesh, the rotation and
   the parametric excitation), not a structural mode.
6. With ``refine_close``, each run of modes whose half-power bands overlap is refined by a local
   fit of the channels' spectral matrix (:func:`tbmdyn.analysis.oma_refine.refine_poles`).
   ``noise_levels`` scales each channel by its noise instead of its in-band standard deviation.
7. With ``close_modes`` windows, the modes inside each window are the poles of the
   maximum-likelihood fit of the channels' spectral matrix there
   (:func:`tbmdyn.analysis.oma_close.fit_close_modes`: Whittle likelihood, rank-one modal
   terms, the order chosen by BIC), started from SSI's poles in the window if any; such a mode
   has ``poles = 0`` (it is not a group of the stabilisation diagram).
8. Cross-check by frequency-domain decomposition (:mod:`tbmdyn.analysis.oma_fdd`): the
   singular values of the prepared channels' Welch spectral matrix; for each mode, the peak of the
   first singular value within its half-power band and the MAC of the first singular vector there
   with the mode's shape (``fdd_frequency_hz``, ``fdd_mac``; NaN when no peak lies inside).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from tbmdyn.analysis.oma_fdd import SingularValueSpectrum, fdd_peak, singular_value_spectrum
from tbmdyn.errors import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Harmonic", "Identification", "IdentifiedMode", "OMASettings", "close_clusters", "identify", "shape_mac"]


@dataclass(frozen=True)
class OMASettings:
    """Settings of :func:`identify` (see the module docstring for what each does)."""

    band_hz: tuple[float, float] = (2.0, 100.0)
    min_order: int = 8
    max_order: int = 80
    block_rows: int | None = None
    """None: ``max(ceil(max_order / channels) + 1, fs_id / 6)`` (a sixth of a second of lags)."""
    max_damping: float = 0.2
    frequency_tolerance: float = 0.01
    damping_tolerance: float = 0.3
    mac_tolerance: float = 0.95
    group_mac: float = 0.8
    min_stable_fraction: float = 0.3
    harmonic_damping: float = 0.01
    line_damping: float = 0.003
    refine_close: bool = False
    """Refine clusters of modes whose half-power bands overlap by the local fit of the spectral
    matrix (:func:`tbmdyn.analysis.oma_refine.refine_poles`; tens of seconds per cluster)."""
    close_modes: tuple[tuple[float, float], ...] = ()
    """Windows (Hz) whose modes come from the maximum-likelihood fit of the spectral matrix
    (:func:`tbmdyn.analysis.oma_close.fit_close_modes`) instead of SSI: a window about closely
    spaced modes, a few half-power bandwidths wide."""
    close_max_modes: int = 2
    """Largest number of poles fitted in each ``close_modes`` window (the order is chosen by BIC)."""

    def check(self) -> OMASettings:
        lo, hi = self.band_hz
        if not (0 <= lo < hi and math.isfinite(hi)):
            raise InputError(f"the band must be LOW:HIGH Hz with 0 <= LOW < HIGH, got {lo:g}:{hi:g}", key="band")
        if not (2 <= self.min_order <= self.max_order):
            raise InputError("needs 2 <= min_order <= max_order", key="max_order")
        for a, b in self.close_modes:
            if not (lo <= a < b <= hi):
                raise InputError(f"a close-mode window must be LOW:HIGH Hz inside the band {lo:g}:{hi:g}, "
                                 f"got {a:g}:{b:g}", key="close-modes")
        if self.close_max_modes < 1:
            raise InputError(f"close_max_modes must be >= 1, got {self.close_max_modes}", key="close-modes")
        return self


@dataclass(frozen=True)
class Harmonic:
    """A forced frequency: ``name`` (``gear mesh x2``), ``frequency_hz`` and the half-width
    ``width_hz`` of the band around it that belongs to it (its sidebands)."""

    name: str
    frequency_hz: float
    width_hz: float = 0.0


@dataclass(frozen=True)
class IdentifiedMode:
    """An identified mode (or a harmonic when ``harmonic`` names it).

    ``shape`` is complex, one value per channel in the channel's SI unit (relative scale).
    ``fdd_frequency_hz`` and ``fdd_mac``: the frequency-domain decomposition's peak within the
    mode's half-power band and the MAC of its shape with ``shape`` (NaN: no peak there).
    """

    frequency_hz: float
    damping_ratio: float
    shape: np.ndarray
    poles: int
    frequency_spread: float
    harmonic: str | None = None
    fdd_frequency_hz: float = math.nan
    fdd_mac: float = math.nan


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`: modes, harmonics, the stabilisation diagram's poles, the PSD,
    and the singular values of the spectral matrix (:mod:`tbmdyn.analysis.oma_fdd`)."""

    modes: tuple[IdentifiedMode, ...]
    harmonics: tuple[IdentifiedMode, ...]
    poles: pd.DataFrame
    psd_frequency_hz: np.ndarray
    psd_trace: np.ndarray
    channels: tuple[str, ...]
    sample_rate_hz: float
    settings: OMASettings = field(default_factory=OMASettings)
    singular_values: SingularValueSpectrum | None = None

    @property
    def frequencies_hz(self) -> np.ndarray:
        return np.array([m.frequency_hz for m in self.modes])

    @property
    def shapes(self) -> np.ndarray:
        """(channels, modes) complex shapes."""
        return np.array([m.shape for m in self.modes]).T.reshape(len(self.channels), len(self.modes))

    def to_pandas(self) -> pd.DataFrame:
        """One row per identified mode and harmonic: frequency, damping ratio, poles, kind, and the
        FDD cross-check (``fdd_frequency_hz``, ``fdd_mac``)."""
        rows = [{"frequency_hz": m.frequency_hz, "damping_ratio": m.damping_ratio, "poles": m.poles,
                 "frequency_spread": m.frequency_spread, "kind": "mode" if m.harmonic is None else "harmonic",
                 "harmonic": m.harmonic or "", "fdd_frequency_hz": m.fdd_frequency_hz, "fdd_mac": m.fdd_mac}
                for m in (*self.modes, *self.harmonics)]
        frame = pd.DataFrame(rows, columns=["frequency_hz", "damping_ratio", "poles", "frequency_spread", "kind",
                                            "harmonic", "fdd_frequency_hz", "fdd_mac"])
        return frame.sort_values("frequency_hz", ignore_index=True)

    def plot(self, model_hz: Sequence[float] = ()) -> Figure:
        """The stabilisation diagram over the channels' summed PSD; ``model_hz`` marked."""
        from tbmdyn.analysis.figures.oma import stabilisation_figure

        return stabilisation_figure(self, model_hz)


def shape_mac(a: np.ndarray, b: np.ndarray) -> float:
    """MAC of two (complex) shapes: ``|a^H b|^2 / ((a^H a)(b^H b))``."""
    a = np.asarray(a)
    b = np.asarray(b)
    den = float(np.real(np.vdot(a, a) * np.vdot(b, b)))
    return float(abs(np.vdot(a, b)) ** 2 / den) if den > 0 else 0.0


def _prepare(values: np.ndarray, fs: float, band: tuple[float, float],
             noise_levels: Sequence[float] | None = None) -> tuple[np.ndarray, float, np.ndarray]:
    from scipy import signal

    y = np.asarray(values, float)
    y = y - y.mean(axis=0)
    lo, hi = band
    q = max(1, int(fs // (2.5 * hi)))
    nyq = 0.5 * fs
    if lo > 0:
        sos = signal.butter(4, [lo / nyq, min(hi / nyq, 0.99)], btype="band", output="sos")
    else:
        sos = signal.butter(4, min(hi / nyq, 0.99), btype="low", output="sos")
    y = signal.sosfiltfilt(sos, y, axis=0)
    if q > 1:
        y = y[::q]  # the band-pass above is the anti-alias filter: hi < fs / (2.5 q)
    scale = y.std(axis=0) if noise_levels is None else np.asarray(noise_levels, float).copy()
    if np.any(scale <= 0) or not np.all(np.isfinite(scale)):
        raise InputError("a channel is constant or not finite in the band", key="measured")
    return y / scale, fs / q, scale


def _group(poles: list[tuple[int, float, float, np.ndarray]], s: OMASettings) -> list[list]:
    """Stable poles grouped by average linkage on ``|f_i - f_j| / f + (1 - MAC_ij)``, cut at
    ``frequency_tolerance + (1 - group_mac)``; a group keeps one pole per order (nearest its median)."""
    if len(poles) < 2:
        return [list(poles)] if poles else []
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    f = np.array([p[1] for p in poles])
    V = np.array([p[3] / np.linalg.norm(p[3]) for p in poles])
    mac = np.abs(V.conj() @ V.T) ** 2
    dist = np.abs(f[:, None] - f[None, :]) / np.maximum(f[:, None], f[None, :]) + (1.0 - mac)
    np.fill_diagonal(dist, 0.0)
    labels = fcluster(linkage(squareform(np.clip((dist + dist.T) / 2, 0, None), checks=False), "average"),
                      s.frequency_tolerance + (1.0 - s.group_mac), criterion="distance")
    groups = []
    for lab in np.unique(labels):
        members = [poles[i] for i in np.flatnonzero(labels == lab)]
        f_med = float(np.median([p[1] for p in members]))
        best: dict[int, tuple] = {}
        for p in members:
            if p[0] not in best or abs(p[1] - f_med) < abs(best[p[0]][1] - f_med):
                best[p[0]] = p
        groups.append(sorted(best.values(), key=lambda p: p[0]))
    return groups


def _mean_shape(shapes: Sequence[np.ndarray]) -> np.ndarray:
    """The mean of a group's shapes, each first turned and scaled onto the highest order's shape
    (modal scale factor ``v^H ref / v^H v``): averaging over the orders lowers the scatter."""
    ref = shapes[-1] / np.linalg.norm(shapes[-1])
    return np.mean([v * (np.vdot(v, ref) / np.vdot(v, v)) for v in shapes], axis=0)


def close_clusters(modes: Sequence[IdentifiedMode]) -> list[list[int]]:
    """Indices of runs of modes (ascending frequency) whose half-power bands overlap:
    ``f_b - f_a <= zeta_a f_a + zeta_b f_b`` for neighbours; runs of one are left out."""
    runs: list[list[int]] = []
    for i, m in enumerate(modes):
        prev = modes[i - 1]
        if i and m.frequency_hz - prev.frequency_hz <= (m.damping_ratio * m.frequency_hz
                                                        + prev.damping_ratio * prev.frequency_hz):
            runs[-1].append(i)
        else:
            runs.append([i])
    return [r for r in runs if len(r) > 1]


def _refine_clusters(modes: list[IdentifiedMode], y: np.ndarray, fs: float, scale: np.ndarray) -> list[IdentifiedMode]:
    from tbmdyn.analysis.oma_refine import refine_poles

    out = list(modes)
    for run in close_clusters(modes):
        got = refine_poles(y, fs, [(modes[i].frequency_hz, modes[i].damping_ratio, modes[i].shape / scale)
                                   for i in run])
        for i, p in zip(run, got, strict=True):
            shape = p.shape * scale
            out[i] = IdentifiedMode(p.frequency_hz, p.damping_ratio, shape / shape[np.argmax(np.abs(shape))],
                                    modes[i].poles, modes[i].frequency_spread, modes[i].harmonic)
    return out


def _close_mode_windows(modes: list[IdentifiedMode], harm: list[IdentifiedMode], y: np.ndarray, fs: float,
                        scale: np.ndarray, s: OMASettings) -> tuple[list[IdentifiedMode], list[IdentifiedMode]]:
    """SSI's modes inside each ``s.close_modes`` window replaced by the maximum-likelihood fit's."""
    from tbmdyn.analysis.oma_close import fit_close_modes

    for lo, hi in s.close_modes:
        inside = [m for m in modes if lo <= m.frequency_hz <= hi]
        modes = [m for m in modes if not lo <= m.frequency_hz <= hi]
        fit = fit_close_modes(y, fs, (lo, hi), max_modes=s.close_max_modes,
                              start=[(m.frequency_hz, m.damping_ratio) for m in inside])
        for p in fit.poles:
            shape = p.shape * scale
            mode = IdentifiedMode(p.frequency_hz, p.damping_ratio, shape / shape[np.argmax(np.abs(shape))], 0, 0.0,
                                  "unexplained periodic line" if p.damping_ratio < s.line_damping else None)
            (modes if mode.harmonic is None else harm).append(mode)
    return modes, harm


def identify(values: np.ndarray, sample_rate_hz: float, channels: Sequence[str], *,
             settings: OMASettings | None = None, harmonics: Sequence[Harmonic] = (),
             noise_levels: Sequence[float] | None = None) -> Identification:
    """Identify modes from output-only records (SSI-cov, stabilisation, harmonics set apart).

    Parameters
    ----------
    values : numpy.ndarray
        (samples, channels), SI units, evenly sampled, no gaps.
    sample_rate_hz : float
        Samples per second.
    channels : sequence of str
        Channel names, in column order.
    settings : OMASettings, optional
        Band, orders, stability criteria (defaults: 2-100 Hz, orders 8-80).
    harmonics : sequence of Harmonic
        Forced frequencies to recognise (:func:`tbmdyn.analysis.compare.harmonics_of`).

    Returns
    -------
    Identification
        Modes (frequency Hz, damping ratio, complex shape per channel), harmonics, the poles of
        the stabilisation diagram, the PSD trace.

    Examples
    --------
    Two channels of a 2-DOF chain driven by white noise (modes 1.0 and 2.62 Hz, 2 % damping):

    >>> import numpy as np, scipy.signal as sig
    >>> M, K = np.eye(2), (2 * np.pi) ** 2 * np.array([[2.0, -1.0], [-1.0, 1.0]]) / 0.382
    >>> w = np.sqrt(np.linalg.eigvalsh(K)); C = 0.04 * K / w.mean()
    >>> A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -C]]); B = np.vstack([np.zeros((2, 2)), np.eye(2)])
    >>> fs = 50.0; u = np.random.default_rng(1).standard_normal((30000, 2))
    >>> sysd = sig.cont2discrete((A, B, np.hstack([np.eye(2), np.zeros((2, 2))]), np.zeros((2, 2))), 1 / fs)
    >>> _, y, _ = sig.dlsim(sysd[:4] + (1 / fs,), u)
    >>> res = identify(y, fs, ["a", "b"], settings=OMASettings(band_hz=(0.3, 5.0), max_order=20))
    >>> np.round(res.frequencies_hz, 2).tolist() == np.round(w / (2 * np.pi), 2).tolist()
    True
    """
    import strid

    s = (settings or OMASettings()).check()
    y, fs_id, scale = _prepare(values, sample_rate_hz, s.band_hz, noise_levels)
    n_ch = y.shape[1]
    rows = s.block_rows or max(math.ceil(s.max_order / n_ch) + 1, round(fs_id / 6))
    if y.shape[0] < 20 * rows:
        raise InputError(f"the record is too short for the identification ({y.shape[0]} samples at "
                         f"{fs_id:g} Hz, needs {20 * rows})", key="measured")
    ssi = strid.CovarianceDrivenStochasticSID(y.T, fs_id)
    orders = list(range(s.min_order, s.max_order + 1, 2))
    lo, hi = s.band_hz
    per_order: list[list[tuple[float, float, np.ndarray]]] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for order in orders:
            A, C, _, _ = ssi.perform(order, rows)
            kept = []
            for m in strid.Mode.find_modes_from_ss(A, C, fs_id):
                lam = m.eigenvalue
                if not (lam.imag > 0 and np.isfinite(lam)):
                    continue
                f, xi = abs(lam) / (2 * math.pi), -lam.real / abs(lam)
                if lo <= f <= hi and -s.harmonic_damping < xi < s.max_damping:  # a sine: xi about 0
                    kept.append((f, xi, np.asarray(m.eigenvector)))
            per_order.append(kept)
    records = []
    stable_poles = []
    for k, (order, poles) in enumerate(zip(orders, per_order, strict=True)):
        for f, xi, v in poles:
            stable = k > 0 and any(abs(f2 - f) <= s.frequency_tolerance * f
                                   and abs(x2 - xi) <= max(s.damping_tolerance * abs(xi), 0.002)
                                   and shape_mac(v, v2) >= s.mac_tolerance for f2, x2, v2 in per_order[k - 1])
            records.append({"order": order, "frequency_hz": f, "damping_ratio": xi, "stable": stable})
            if stable:
                stable_poles.append((order, f, xi, v))
    groups = _group(stable_poles, s)
    need = max(2, math.ceil(s.min_stable_fraction * len(orders)))
    modes, harm = [], []
    for g in groups:
        if len(g) < need:
            continue
        f = np.array([p[1] for p in g])
        f_med = float(np.median(f))
        shape = _mean_shape([p[3] for p in g]) * scale
        shape = shape / shape[np.argmax(np.abs(shape))]
        name = None
        xi_med = float(np.median([p[2] for p in g]))
        for h in harmonics:
            if abs(f_med - h.frequency_hz) <= max(h.width_hz, 1e-3 * h.frequency_hz) and xi_med < s.harmonic_damping:
                name = h.name
                break
        if name is None and xi_med < s.line_damping:
            name = "unexplained periodic line"
        mode = IdentifiedMode(f_med, xi_med, shape, len(g), float(np.ptp(f) / f_med), name)
        (modes if name is None else harm).append(mode)
    if s.refine_close:
        modes = _refine_clusters(sorted(modes, key=lambda m: m.frequency_hz), y, fs_id, scale)
    if s.close_modes:
        modes, harm = _close_mode_windows(modes, harm, y, fs_id, scale, s)
    from scipy import signal

    fpsd, pxx = signal.welch(y, fs_id, nperseg=min(len(y), 2048), axis=0)
    sv = singular_value_spectrum(y, fs_id)
    modes = [_with_fdd(m, sv, scale) for m in modes]
    return Identification(modes=tuple(sorted(modes, key=lambda m: m.frequency_hz)),
                          harmonics=tuple(sorted(harm, key=lambda m: m.frequency_hz)),
                          poles=pd.DataFrame(records, columns=["order", "frequency_hz", "damping_ratio", "stable"]),
                          psd_frequency_hz=fpsd, psd_trace=pxx.sum(axis=1), channels=tuple(channels),
                          sample_rate_hz=float(sample_rate_hz), settings=s, singular_values=sv)


def _with_fdd(mode: IdentifiedMode, sv: SingularValueSpectrum, scale: np.ndarray) -> IdentifiedMode:
    """``mode`` with its FDD cross-check: the peak of the first singular value in its half-power
    band, and the MAC of the singular vector there (scaled back to SI) with its shape."""
    peak = fdd_peak(sv, mode.frequency_hz, mode.damping_ratio * mode.frequency_hz)
    if peak is None:
        return mode
    return replace(mode, fdd_frequency_hz=peak.frequency_hz, fdd_mac=shape_mac(peak.shape * scale, mode.shape))
