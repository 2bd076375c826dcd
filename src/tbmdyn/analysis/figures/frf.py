"""Figures of the frequency domain: Bode plots of FRFs and the speed-frequency waterfall."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from tbmdyn.analysis.figures.common import span_lines
from tbmdyn.style import CYCLE, OKABE_ITO, styled

if TYPE_CHECKING:
    from tbmdyn.analysis.frf_data import FRFResult
    from tbmdyn.analysis.harmonic import Waterfall

__all__ = ["plot_bode", "plot_bode_grid", "plot_waterfall"]


def _marks(ax, freqs, style: str, color: str) -> None:
    span_lines(ax, freqs, ls=style, lw=0.7, color=color, alpha=0.6)


@styled
def plot_bode(res: FRFResult, outputs: list[str], inputs: list[str]) -> Figure:
    """Magnitude and phase of ``H[output, input]`` over frequency; natural frequencies dotted,
    mesh harmonics at the operating speed dashed."""
    fig = Figure(figsize=(10.0, 7.0), layout="constrained")
    mag_ax, ph_ax = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    f = res.frequencies_hz
    k = 0
    for out in outputs:
        for inp in inputs:
            h = res.get(out, inp)
            color = CYCLE[k % len(CYCLE)]
            mag_ax.plot(f, np.abs(h), color=color, lw=1.2, label=f"{inp} → {out} ({res.unit(out, inp)})")
            ph_ax.plot(f, np.degrees(np.angle(h)), color=color, lw=0.9)
            k += 1
    for ax in (mag_ax, ph_ax):
        _marks(ax, res.natural_frequencies_hz, ":", "0.45")
        _marks(ax, res.mesh_harmonics_hz, "--", OKABE_ITO["vermillion"])
    if f[0] > 0:
        mag_ax.set_xscale("log")
    mag_ax.set_yscale("log")
    mag_ax.set_ylabel("|H| (SI per unit input)")
    ph_ax.set_ylabel("phase (deg)")
    ph_ax.set_yticks([-180, -90, 0, 90, 180])
    ph_ax.set_xlabel("frequency (Hz)   dotted: damped natural frequencies; dashed: mesh harmonics")
    mag_ax.legend(fontsize="small", loc="best")
    return fig


@styled
def plot_waterfall(wf: Waterfall) -> Figure:
    """Response amplitude at each mesh harmonic over speed and frequency: one offset trace per
    speed (the Campbell diagram with amplitudes); natural frequencies dotted."""
    fig = Figure(figsize=(10.0, 7.0), layout="constrained")
    ax = fig.subplots()
    amp = np.asarray(wf.amplitude)
    top = float(np.nanmax(amp)) if amp.size and np.nanmax(amp) > 0 else 1.0
    speeds = np.asarray(wf.speeds_rpm)
    step = (speeds[1] - speeds[0]) if speeds.size > 1 else 1.0
    for s, speed in enumerate(speeds):
        f = wf.frequencies_hz[s]
        ax.vlines(f, speed, speed + 0.9 * step * amp[s] / top, color=OKABE_ITO["blue"], lw=2.0)
        ax.plot(wf.band_hz, [speed, speed], color="0.8", lw=0.5)
    span_lines(ax, wf.natural_frequencies_hz, ls=":", lw=0.7, color="0.4")
    for h in range(wf.frequencies_hz.shape[1]):
        ax.plot(wf.frequencies_hz[:, h], speeds, lw=0.5, color=OKABE_ITO["vermillion"], alpha=0.5)
    ax.set_xlim(*wf.band_hz)
    ax.set_xlabel("frequency (Hz)   dotted: damped natural frequencies; thin lines: mesh harmonics")
    ax.set_ylabel("speed (rpm); bar height: response amplitude, largest = 0.9 speed step")
    ax.set_title(f"{wf.output} under the mesh stiffness fluctuation (largest {top:.3g} {wf.unit})")
    return fig


@styled
def plot_bode_grid(results: list[FRFResult], titles: list[str], ncols: int = 3) -> Figure:
    """Magnitudes of several FRF results, one panel each (all their pairs), natural frequencies
    dotted, mesh harmonics dashed."""
    from tbmdyn.analysis.figures.common import grid_shape

    rows, cols = grid_shape(len(results), ncols)
    fig = Figure(figsize=(4.2 * cols, 3.3 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, res, title in zip(axes, results, titles, strict=False):
        f = res.frequencies_hz
        for k, (o, out) in enumerate(enumerate(res.outputs)):
            for i, inp in enumerate(res.inputs):
                if res.coupled(out, inp):
                    ax.plot(f, np.abs(res.H[o, i]), color=CYCLE[k % len(CYCLE)], lw=1.1,
                            label=f"{out} ({res.unit(out, inp)})")
        _marks(ax, res.natural_frequencies_hz, ":", "0.45")
        _marks(ax, res.mesh_harmonics_hz, "--", OKABE_ITO["vermillion"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(title, fontsize="medium")
        ax.set_xlabel("frequency (Hz)")
        ax.legend(fontsize="x-small", loc="lower left")
    for ax in axes[len(results):]:
        ax.set_visible(False)
    return fig
