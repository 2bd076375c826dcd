"""The Campbell diagram of a resonance check (:class:`~tbmdyn.analysis.resonance.CampbellResult`)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from tbmdyn.analysis.figures.common import span_lines
from tbmdyn.style import CYCLE, OKABE_ITO, styled

if TYPE_CHECKING:
    from tbmdyn.analysis.resonance import CampbellResult

__all__ = ["campbell_top_hz", "merge_intervals", "order_color", "plot_campbell"]


@styled
def plot_campbell(campbell: CampbellResult, f_max: float | None = None) -> Figure:
    """Campbell diagram on linear axes: excitation orders as straight rays from the origin against
    the elastic natural frequencies (horizontal lines), crossings in their order's colour, the
    avoidance bands and the operating band (operating speed within the margin) shaded.

    ``f_max`` (Hz) is the top of the frequency axis (default: :func:`campbell_top_hz`, twice the
    top mesh frequency); every elastic mode below it is drawn.
    """
    lo, hi = campbell.speed_range_rpm
    x_max = hi * 1.04
    freqs = np.asarray(campbell.frequencies_hz, float)
    rigid = np.asarray(campbell.rigid, bool)
    f_max = f_max or campbell_top_hz(campbell)
    fig = Figure(figsize=(11.0, 6.5), layout="constrained")
    ax = fig.subplots()
    for a, b in merge_intervals([c.band_rpm for c in campbell.crossings]):
        ax.axvspan(a, b, color=OKABE_ITO["vermillion"], alpha=0.10, lw=0)
    for a, b in ((0.0, lo), (hi, x_max)):
        ax.axvspan(a, b, color="black", alpha=0.05, lw=0)
    n, m = campbell.operating_speed_rpm, campbell.margin
    ax.axvspan(n / (1 + m), n / (1 - m), color=OKABE_ITO["green"], alpha=0.15, lw=0,
               label=f"operating band (±{m:.0%})")
    shown = [(i, f) for i, f in enumerate(freqs) if not rigid[i] and f <= f_max]
    clusters: list[list[tuple[int, float]]] = []
    span_lines(ax, [f for _, f in shown], axis="y", color="#777777", lw=0.7, zorder=1)
    for i, f in shown:
        if clusters and f <= 1.03 * clusters[-1][0][1]:
            clusters[-1].append((i, f))
        else:
            clusters.append([(i, f)])
    for cl in clusters:
        (first, f_lo), (last, f_hi) = cl[0], cl[-1]
        label = (f"mode {first + 1}: {f_lo:.2f} Hz" if first == last
                 else f"modes {first + 1}–{last + 1}: {f_lo:.2f}–{f_hi:.2f} Hz")
        ax.text(x_max, f_hi + 0.005 * f_max, label + " ", va="bottom", ha="right", fontsize=7,
                color="#444444", zorder=4)
    for j, order in enumerate(campbell.orders):
        ax.plot([0.0, x_max], [0.0, order.multiple * x_max / 60.0], color=order_color(j), lw=1.8,
                label=order.name, zorder=2)
        cs = [c for c in campbell.crossings if c.order == order.name]
        if cs:
            ax.plot([c.speed_rpm for c in cs], [c.frequency_hz for c in cs], "o", ms=7, mfc="none",
                    mec=order_color(j), mew=1.8, zorder=3)
    ax.axvline(n, color="black", ls="--", lw=1.0, zorder=2, label=f"operating speed {n:g} rpm")
    ax.set_xlim(0.0, x_max)
    ax.set_ylim(0.0, f_max * 1.05)
    ax.set_xlabel("cutterhead speed (rpm)")
    ax.set_ylabel("frequency (Hz)")
    hidden = int(np.sum(~rigid & (freqs > f_max)))
    top = campbell_top_hz(campbell)
    reach = " (twice the top mesh frequency)" if f_max == top else ""
    if not hidden:
        note = ""
    elif f_max >= top:
        note = f"{hidden} higher modes lie above every order in the speed range; "
    else:
        note = f"{hidden} modes above {f_max:.0f} Hz not shown; "
    ax.set_title(f"Campbell diagram: {len(shown)} elastic modes up to {f_max:.1f} Hz{reach}\n{note}"
                 f"circles: crossings; ±{m:.0%} bands shaded", fontsize=9.5)
    ax.legend(loc="upper left", fontsize=7.5, frameon=True, framealpha=0.9)
    return fig


def campbell_top_hz(campbell: CampbellResult) -> float:
    """Top of the Campbell diagram, Hz: the highest order at the top speed of the range.

    With the orders of :func:`tbmdyn.analysis.resonance.excitation_orders` the highest is the
    second mesh harmonic, so this is twice the mesh frequency at the top speed.

    Examples
    --------
    >>> from tbmdyn import api
    >>> m = api.load_machine(None)
    >>> top = campbell_top_hz(api.modal(m).campbell)
    >>> bool(abs(top - 2 * m.ring.teeth * m.operation.speed_range_rpm[1] / 60) < 1e-9)
    True
    """
    return max(o.multiple for o in campbell.orders) * campbell.speed_range_rpm[1] / 60.0


def order_color(j: int) -> str:
    """The colour of the ``j``-th excitation order, the same in the static and the interactive figure."""
    return CYCLE[j % len(CYCLE)]


def merge_intervals(intervals: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    """Sorted, non-overlapping union of closed intervals ``(lo, hi)``."""
    out: list[list[float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(a, b) for a, b in out]
