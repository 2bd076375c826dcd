"""Figures of a time response (:class:`~tbmdyn.analysis.response.ResponseResult`): the cutterhead
loads, the time history of every DOF and the spectrum of every body."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, MaxNLocator, NullLocator

from tbmdyn.analysis.figures.common import decimate, grid_shape
from tbmdyn.model.labels import (
    LOAD_NAMES,
    LOAD_TITLES,
    bodies_of,
    body_of,
    direction_of,
    display_unit,
    dofs_of,
    is_rotation,
    load_display_unit,
)
from tbmdyn.model.schematic import body_color
from tbmdyn.style import CYCLE, DOF_COLORS, GREY, styled

if TYPE_CHECKING:
    from tbmdyn.analysis.response import ResponseResult

__all__ = ["PSD_DECADES", "plot_loads", "plot_spectra", "plot_time_histories"]

PSD_DECADES = 14
"""Spectra panels show at most this many decades below their peak."""


@styled
def plot_loads(sim: ResponseResult) -> Figure:
    """The cutterhead loads over time (thrust, torque, overturning moments, radial forces)."""
    frame = sim.loads_frame()
    rows, cols = grid_shape(len(LOAD_NAMES), 2)
    fig = Figure(figsize=(12.0, 2.1 * rows + 0.8), layout="constrained")
    axes = np.atleast_2d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    t = frame.index.to_numpy()
    for ax, name, color in zip(axes, LOAD_NAMES, CYCLE * 3, strict=False):
        scale, unit = load_display_unit(name)
        y = frame[name].to_numpy(float) * scale
        tt, yy = decimate(t, y)
        ax.plot(tt, yy, color=color, lw=0.8)
        ax.axhline(float(np.mean(y)), color="black", lw=0.6, ls="--")
        ax.set_title(f"{LOAD_TITLES[name]}  (mean {np.mean(y):,.0f} {unit})", loc="left", fontsize=9)
        ax.set_ylabel(unit)
    for ax in axes[len(LOAD_NAMES):]:
        ax.set_visible(False)
    for ax in axes[max(0, len(LOAD_NAMES) - cols): len(LOAD_NAMES)]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Cutterhead loads (resultants of all cutter forces)", fontweight="bold", x=0.01,
                 ha="left")
    return fig


@styled
def plot_time_histories(sim: ResponseResult, dofs: Sequence[str] | None = None, ncols: int = 8) -> Figure:
    """Displacement of every DOF (or of ``dofs``) over time, one panel per DOF grouped by body (mm;
    rotations in mrad), each panel scaled to its own trace so small motions stay visible."""
    t = np.asarray(sim.time, float)
    chosen = list(sim.dofs) if dofs is None else list(dofs)
    rows, cols = grid_shape(len(chosen), ncols)
    fig = Figure(figsize=(13.0, 1.25 * rows + 0.9))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).ravel()
    fig.subplots_adjust(left=0.045, right=0.995, top=1 - 0.55 / (1.25 * rows + 0.9),
                        bottom=0.5 / (1.25 * rows + 0.9), wspace=0.42, hspace=0.55)
    for ax, label in zip(axes, chosen, strict=False):
        scale, unit = display_unit(label)
        tt, yy = decimate(t, sim.displacement[:, sim.index(label)] * scale)
        ax.plot(tt, yy, lw=0.6, color=body_color(body_of(label)), ls="-")
        ax.set_title(f"{label} ({unit})", loc="left", fontsize=7, pad=2,
                     fontweight="bold" if is_rotation(label) else "normal")
        ax.tick_params(labelsize=6, pad=1)
        ax.yaxis.set_major_locator(MaxNLocator(nbins=3))
        ax.yaxis.get_offset_text().set_fontsize(6)
    for ax in axes[len(chosen):]:
        ax.set_visible(False)
    for ax in axes[max(0, len(chosen) - cols): len(chosen)]:
        ax.set_xlabel("time (s)", fontsize=7)
        ax.xaxis.set_tick_params(labelbottom=True)
    fig.suptitle("Time histories of every DOF (total displacement: static + vibration; mm, "
                 "rotations in mrad; colour = body group)", fontweight="bold", x=0.01, ha="left",
                 fontsize=10)
    return fig


@styled
def plot_spectra(sim: ResponseResult, mesh_frequency_hz: float | None = None, f_max: float = 120.0,
                 ncols: int = 4, spectra: pd.DataFrame | None = None) -> Figure:
    """Welch power spectral density of every DOF, one panel per body (mm²/Hz, mrad²/Hz).

    ``spectra`` is :meth:`ResponseResult.spectra_frame` when already computed (it is by default).
    """
    spectra = sim.spectra_frame() if spectra is None else spectra
    f = spectra.index.to_numpy(float)
    keep = (f > 0) & (f <= f_max)
    dofs = list(spectra.columns)
    bodies = bodies_of(dofs)
    rows, cols = grid_shape(len(bodies), ncols)
    height = 1.75 * rows + 0.9
    fig = Figure(figsize=(13.0, height))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).ravel()
    fig.subplots_adjust(left=0.06, right=0.995, top=1 - 0.6 / height, bottom=0.5 / height,
                        wspace=0.22, hspace=0.42)
    for ax, body in zip(axes, bodies, strict=False):
        peak, floor = 0.0, math.inf
        for label in dofs_of(body, dofs):
            scale, unit = display_unit(label)
            p = spectra[label].to_numpy(float)[keep] * scale**2
            p = np.where(p > 0, p, np.nan)
            dof = direction_of(label)
            ax.semilogy(f[keep], p, lw=0.7, color=DOF_COLORS.get(dof, GREY),
                        ls="--" if is_rotation(label) else "-", label=f"{dof} ({unit})")
            good = p[np.isfinite(p)]
            if len(good):
                peak = max(peak, float(np.max(good)))
                floor = min(floor, float(np.percentile(good, 5)) / 3)
        if peak > 0:
            ax.set_ylim(max(floor, peak * 10.0**-PSD_DECADES), peak * 3)
        ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0,), numticks=5))
        ax.yaxis.set_minor_locator(NullLocator())
        if mesh_frequency_hz:
            for h in (1, 2, 3):
                if h * mesh_frequency_hz <= f_max:
                    ax.axvline(h * mesh_frequency_hz, color="black", lw=0.5, ls=":")
        ax.set_title(body, loc="left", fontsize=8.5)
        ax.legend(fontsize=6, loc="upper right", ncols=3, handlelength=1.2, columnspacing=0.8,
                  frameon=True, framealpha=0.75, edgecolor="none")
        ax.tick_params(labelsize=7)
    for ax in axes[len(bodies):]:
        ax.set_visible(False)
    for r in range(rows):
        axes[r * cols].set_ylabel("PSD (mm²/Hz; rotations mrad²/Hz)", fontsize=7.5)
    for ax in axes[max(0, len(bodies) - cols): len(bodies)]:
        ax.set_xlabel("frequency (Hz)")
        ax.xaxis.set_tick_params(labelbottom=True)
    note = (f"; dotted: gear mesh {mesh_frequency_hz:.2f} Hz and harmonics"
            if mesh_frequency_hz else "")
    fig.suptitle(f"Spectra (Welch PSD) of every body{note}", fontweight="bold", x=0.01, ha="left")
    return fig
