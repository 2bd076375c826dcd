"""The Campbell diagram of a resonance check (:class:`~tbmdyn.analysis.resonance.CampbellResult`)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from tbmdyn.style import CYCLE, OKABE_ITO, styled

if TYPE_CHECKING:
    from tbmdyn.analysis.resonance import CampbellResult

__all__ = ["merge_intervals", "plot_campbell"]


@styled
def plot_campbell(campbell: CampbellResult, f_max: float | None = None) -> Figure:
    """Campbell diagram: excitation orders (lines) against the elastic natural frequencies
    (horizontal lines) over the speed range, crossings marked, operating speed dashed.

    ``f_max`` (Hz) is the top of the frequency axis (default: 1.25 x the highest order line).
    """
    lines = campbell.order_lines(300)
    speeds = lines.index.to_numpy()
    freqs = np.asarray(campbell.frequencies_hz, float)
    rigid = np.asarray(campbell.rigid, bool)
    top = float(lines.to_numpy().max())
    f_max = f_max or top * 1.25
    f_min = float(lines.to_numpy().min()) * 0.7
    fig = Figure(figsize=(11.0, 6.5), layout="constrained")
    ax = fig.subplots()
    ax.set_yscale("log")
    # avoidance bands on the speed axis (overlapping bands merged)
    for lo, hi in merge_intervals([c.band_rpm for c in campbell.crossings]):
        ax.axvspan(lo, hi, color=OKABE_ITO["vermillion"], alpha=0.10, lw=0)
    # natural frequencies; modes within 3 % share one label
    shown = [(i, f) for i, f in enumerate(freqs) if not rigid[i] and f <= f_max]
    clusters: list[list[tuple[int, float]]] = []
    for i, f in shown:
        ax.axhline(f, color="#777777", lw=0.7, zorder=1)
        if clusters and f <= 1.03 * clusters[-1][0][1]:
            clusters[-1].append((i, f))
        else:
            clusters.append([(i, f)])
    for cl in clusters:
        (first, f_lo), (last, f_hi) = cl[0], cl[-1]
        label = (f"mode {first + 1}: {f_lo:.2f} Hz" if first == last
                 else f"modes {first + 1}–{last + 1}: {f_lo:.2f}–{f_hi:.2f} Hz")
        ax.text(speeds[-1], f_hi * 1.01, label + " ", va="bottom", ha="right", fontsize=7,
                color="#444444", zorder=4)
    for j, name in enumerate(lines.columns):
        ax.plot(speeds, lines[name].to_numpy(), color=CYCLE[j % len(CYCLE)], lw=1.8, label=name,
                zorder=2)
    if campbell.crossings:
        ax.plot([c.speed_rpm for c in campbell.crossings],
                [c.frequency_hz for c in campbell.crossings], "o", ms=6, mfc="none",
                mec=OKABE_ITO["vermillion"], mew=1.5, zorder=3,
                label=f"crossing (±{campbell.margin:.0%} band shaded)")
    n = campbell.operating_speed_rpm
    ax.axvline(n, color="black", ls="--", lw=1.0, zorder=2, label=f"operating speed {n:g} rpm")
    ax.set_xlim(speeds[0], speeds[-1])
    ax.set_ylim(f_min, f_max)
    ax.set_xlabel("cutterhead speed (rpm)")
    ax.set_ylabel("frequency (Hz, log scale)")
    hidden = int(np.sum(~rigid & (freqs > f_max)))
    ax.set_title("Campbell diagram" + (f" ({hidden} modes above {f_max:.0f} Hz not shown)"
                                       if hidden else ""))
    ax.legend(loc="lower right", fontsize=7.5, frameon=True, framealpha=0.9)
    return fig


def merge_intervals(intervals: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    """Sorted, non-overlapping union of closed intervals ``(lo, hi)``."""
    out: list[list[float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(a, b) for a, b in out]
