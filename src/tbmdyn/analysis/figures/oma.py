"""Figures of the measured side: the stabilisation diagram, the MAC matrix, measured against
simulated spectra at the sensors (:mod:`tbmdyn.analysis.oma`, :mod:`tbmdyn.analysis.compare`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from tbmdyn.analysis.figures.common import grid_shape
from tbmdyn.style import GREY, HEATMAP_CMAP, OKABE_ITO, styled

if TYPE_CHECKING:
    from tbmdyn.analysis.compare import ModeComparison
    from tbmdyn.analysis.oma import Identification

__all__ = ["mac_figure", "spectra_figure", "stabilisation_figure"]


@styled
def stabilisation_figure(ident: Identification, model_hz: Sequence[float] = ()) -> Figure:
    """Poles by model order over the summed PSD and the first two singular values of the spectral
    matrix (FDD): stable poles dark, others light; identified modes and harmonics as vertical
    lines, model frequencies as dashed lines."""
    fig = Figure(figsize=(9, 4.5))
    ax = fig.add_subplot()
    poles = ident.poles
    for stable, color, label in ((False, GREY, "pole"), (True, OKABE_ITO["blue"], "stable pole")):
        sel = poles[poles["stable"] == stable]
        ax.plot(sel["frequency_hz"], sel["order"], ".", ms=3, color=color, label=label)
    for m in ident.modes:
        ax.axvline(m.frequency_hz, color=OKABE_ITO["green"], lw=0.8)
    for m in ident.harmonics:
        ax.axvline(m.frequency_hz, color=OKABE_ITO["orange"], lw=0.8, ls=":")
    for f in model_hz:
        ax.axvline(f, color="k", lw=0.6, ls="--")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("model order")
    ax.set_xlim(*ident.settings.band_hz)
    twin = ax.twinx()
    lo, hi = ident.settings.band_hz
    inside = (ident.psd_frequency_hz >= lo) & (ident.psd_frequency_hz <= hi)  # the filter's skirts off the scale
    twin.semilogy(ident.psd_frequency_hz[inside], ident.psd_trace[inside], color="k", lw=0.7, alpha=0.6,
                  label="summed PSD")
    sv = ident.singular_values
    if sv is not None:
        band = (sv.frequency_hz >= lo) & (sv.frequency_hz <= hi)
        for k, style in zip(range(min(2, sv.values.shape[1])), ("-", ":"), strict=False):
            twin.semilogy(sv.frequency_hz[band], sv.values[band, k], color=OKABE_ITO["vermillion"], lw=0.7,
                          ls=style, alpha=0.8, label=f"singular value {k + 1} (FDD)")
        twin.legend(loc="lower right", fontsize=8, framealpha=0.9)
    twin.set_ylabel("PSD, singular values (normalised channels, 1/Hz)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Stabilisation diagram (green: modes, orange dotted: harmonics, dashed: model)")
    return fig


@styled
def mac_figure(comparison: ModeComparison) -> Figure:
    """MAC of each identified mode (rows) with each model mode group (columns), values written."""
    mac = comparison.mac
    fig = Figure(figsize=(max(5, 0.6 * mac.shape[1] + 2), max(3, 0.45 * mac.shape[0] + 1.5)))
    ax = fig.add_subplot()
    im = ax.imshow(mac, vmin=0, vmax=1, cmap=HEATMAP_CMAP, aspect="auto")
    model = comparison.model
    ax.set_xticks(range(mac.shape[1]), [f"{model.group_label(g)}\n{model.group_frequency(g):.2f}"
                                        for g in range(mac.shape[1])], fontsize=7)
    ax.set_yticks(range(mac.shape[0]), [f"{m.frequency_hz:.2f}" for m in comparison.identification.modes],
                  fontsize=7)
    for (i, j), v in np.ndenumerate(mac):
        if v >= 0.05:
            ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=6, color="w" if v > 0.5 else "k")
    ax.set_xlabel("model mode (Hz)")
    ax.set_ylabel("identified mode (Hz)")
    fig.colorbar(im, ax=ax, label="MAC")
    return fig


@styled
def spectra_figure(frequency_hz: np.ndarray, measured: np.ndarray, simulated: np.ndarray | None,
                   channels: Sequence[str], units: Sequence[str]) -> Figure:
    """Measured (and simulated) PSD of every channel, one panel each, log scale."""
    rows, cols = grid_shape(len(channels), 3)
    fig = Figure(figsize=(4 * cols, 2.4 * rows))
    for c, name in enumerate(channels):
        ax = fig.add_subplot(rows, cols, c + 1)
        ax.semilogy(frequency_hz, measured[:, c], color=OKABE_ITO["blue"], lw=0.8, label="measured")
        if simulated is not None:
            ax.semilogy(frequency_hz, simulated[:, c], color=OKABE_ITO["vermillion"], lw=0.8, label="model")
        ax.set_title(name, fontsize=8)
        ax.set_ylabel(f"PSD ({units[c]})²/Hz", fontsize=7)
        if c == 0:
            ax.legend(fontsize=7)
        if c >= len(channels) - cols:
            ax.set_xlabel("frequency (Hz)")
    return fig
