"""Static (matplotlib) versions of the per-body response figures of the report: the elastic motion
over time and the spectra, one panel per body group and unit
(:func:`~tbmdyn.analysis.figures.panels.body_panels`), the same panels as the interactive figures of
:mod:`~tbmdyn.analysis.figures.web_response`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from tbmdyn.analysis.figures.common import decimate, grid_shape, span_lines
from tbmdyn.analysis.figures.panels import body_panels
from tbmdyn.model.labels import body_of
from tbmdyn.style import CYCLE, GREY, styled

__all__ = ["plot_body_spectra", "plot_elastic_histories"]

STATIC_POINTS = 2000
"""Points per trace in the static time histories (min/max per bucket)."""


def _colors(labels: Sequence[str]) -> list[str]:
    bodies = list(dict.fromkeys(body_of(x) for x in labels))
    return [CYCLE[(bodies.index(body_of(x)) * 2 + i) % len(CYCLE)] for i, x in enumerate(labels)]


def _grid(n: int) -> tuple[Figure, np.ndarray]:
    """A figure of ``n`` panels in two columns, laid out once by hand (a layout engine costs as much
    as drawing the traces of so many panels)."""
    rows, cols = grid_shape(n, 2)
    height = 1.9 * rows + 0.9
    fig = Figure(figsize=(13.0, height))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).ravel()
    fig.subplots_adjust(left=0.06, right=0.99, top=1 - 0.55 / height, bottom=0.45 / height, wspace=0.16,
                        hspace=0.42)
    return fig, axes


@styled
def plot_elastic_histories(time: np.ndarray, elastic: np.ndarray, dofs: Sequence[str],
                           cutoff_hz: float) -> Figure:
    """The elastic motion (SI, samples x DOFs) over ``time``: a panel per body group and unit."""
    panels = body_panels(dofs)
    index = {label: i for i, label in enumerate(dofs)}
    fig, axes = _grid(len(panels))
    for ax, p in zip(axes, panels, strict=False):
        for label, color in zip(p.dofs, _colors(p.dofs), strict=True):
            tt, yy = decimate(time, elastic[:, index[label]] * p.scale, STATIC_POINTS)
            ax.plot(tt, yy, lw=0.6, color=color, label=label)
        names = ", ".join(p.dofs[:6]) + (" …" if len(p.dofs) > 6 else "")
        ax.set_title(f"{p.title} ({p.unit}): {names}", loc="left", fontsize=8)
        ax.set_ylabel(p.unit)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax in axes[max(0, len(panels) - 2): len(panels)]:
        ax.set_xlabel("time (s)")
        ax.xaxis.set_tick_params(labelbottom=True)
    fig.suptitle("Elastic motion by body: the rigid drive rotation and the speed loop's slow drift "
                 f"(below {cutoff_hz:.2f} Hz) removed; mm, rotations mrad", fontweight="bold", x=0.01,
                 ha="left", fontsize=10)
    return fig


@styled
def plot_body_spectra(spectra: pd.DataFrame, natural_hz: Sequence[float], mesh_hz: float | None,
                      f_max: float = 120.0) -> Figure:
    """The Welch PSD (SI; index Hz): a panel per body group and unit, natural frequencies (grey)
    and mesh harmonics (black, dotted) marked."""
    f = spectra.index.to_numpy(float)
    keep = (f > 0) & (f <= f_max)
    panels = body_panels(list(spectra.columns))
    fig, axes = _grid(len(panels))
    for ax, p in zip(axes, panels, strict=False):
        peak = 0.0
        for label, color in zip(p.dofs, _colors(p.dofs), strict=True):
            y = spectra[label].to_numpy(float)[keep] * p.scale**2
            y = np.where(y > 0, y, np.nan)
            ax.semilogy(f[keep], y, lw=0.7, color=color)
            if np.isfinite(y).any():
                peak = max(peak, float(np.nanmax(y)))
        if peak > 0:
            ax.set_ylim(peak * 1e-10, peak * 3)
        span_lines(ax, [fn for fn in natural_hz if 0 < fn <= f_max], color=GREY, lw=0.6, alpha=0.7)
        if mesh_hz:
            harmonics = mesh_hz * np.arange(1, int(f_max / mesh_hz) + 2)
            span_lines(ax, harmonics[harmonics <= f_max], color="black", lw=0.7, ls=":")
        names = ", ".join(p.dofs[:6]) + (" …" if len(p.dofs) > 6 else "")
        ax.set_title(f"{p.title} ({p.unit}²/Hz): {names}", loc="left", fontsize=8)
        ax.set_ylabel(f"{p.unit}²/Hz")
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax in axes[max(0, len(panels) - 2): len(panels)]:
        ax.set_xlabel("frequency (Hz)")
        ax.xaxis.set_tick_params(labelbottom=True)
    mesh = f"; black dotted: gear mesh {mesh_hz:.2f} Hz and harmonics" if mesh_hz else ""
    fig.suptitle(f"Spectra (Welch PSD) by body; grey: natural frequencies{mesh}", fontweight="bold",
                 x=0.01, ha="left", fontsize=10)
    return fig
