"""What the analysis figures share: panel grids, reference lines across an axes and
peak-preserving decimation of long traces."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection

__all__ = ["MAX_PLOT_POINTS", "decimate", "grid_shape", "span_lines"]

MAX_PLOT_POINTS = 4000
"""Time series are reduced to at most this many points per trace (min/max per bucket, so peaks
survive) before plotting; the CSV data keep every sample."""


def grid_shape(n: int, ncols: int) -> tuple[int, int]:
    """Rows and columns of a grid of ``n`` panels at most ``ncols`` wide."""
    ncols = max(1, min(ncols, n))
    return math.ceil(n / ncols), ncols


def span_lines(ax: Axes, positions, axis: str = "x", **style) -> LineCollection | None:
    """Lines across the whole of ``ax`` at each of ``positions`` (data units): vertical for
    ``axis="x"`` (as :meth:`~matplotlib.axes.Axes.axvline` draws them), horizontal for ``"y"``.

    One :class:`~matplotlib.collections.LineCollection` instead of one line artist per position:
    the same lines, and the same data limits along ``axis`` (the other axis untouched), at a
    fraction of the cost of drawing tens of separate artists. ``style``: collection properties
    (``color``, ``lw``, ``ls``, ``alpha``, ``zorder``...). None when ``positions`` is empty.
    """
    values = np.asarray(positions, float).ravel()
    if values.size == 0:
        return None
    span = np.array([0.0, 1.0])
    if axis == "x":
        segments = np.stack([np.column_stack([np.full(2, v), span]) for v in values])
        transform = ax.get_xaxis_transform()
    else:
        segments = np.stack([np.column_stack([span, np.full(2, v)]) for v in values])
        transform = ax.get_yaxis_transform()
    lines = LineCollection(segments, transform=transform, **style)
    ax.add_collection(lines, autolim=False)
    ends = np.array([[values.min()] * 2, [values.max()] * 2])
    ax.update_datalim(ends, updatex=axis == "x", updatey=axis != "x")
    ax.autoscale_view(scalex=axis == "x", scaley=axis != "x")
    return lines


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Reduce ``(t, y)`` to at most ``max_points`` by keeping each bucket's min and max.

    The rule: the ``n`` samples are cut into ``max_points // 2`` consecutive buckets of
    ``n // buckets`` or one more samples (edges ``linspace(0, n, buckets + 1)`` rounded down);
    each bucket gives its smallest and its largest sample (the first of equal ones), in time
    order, at their own times. Every peak and trough of the trace is therefore drawn at its true
    height and time, and so is the envelope of every bucket: a screen a few thousand pixels wide
    shows no more. Traces of at most ``max_points`` samples are returned unchanged.

    Examples
    --------
    >>> t = np.arange(10_000) * 1e-3
    >>> y = np.sin(t); y[1234] = 5.0
    >>> tt, yy = decimate(t, y, 100)
    >>> len(tt), float(yy.max()), float(tt[yy.argmax()])
    (100, 5.0, 1.234)
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(int)
    start, stop = edges[:-1], edges[1:]
    keep = stop > start
    start, stop = start[keep], stop[keep]
    width = int(np.max(stop - start))
    # each bucket's samples as a row, short rows padded with their own last sample (which changes
    # neither the min nor the max, nor which sample is the first of equal ones)
    index = np.minimum(start[:, None] + np.arange(width)[None, :], (stop - 1)[:, None])
    rows = y[index]
    lo = start + np.argmin(rows, axis=1)
    hi = start + np.argmax(rows, axis=1)
    picked = np.column_stack([np.minimum(lo, hi), np.maximum(lo, hi)]).ravel()
    return t[picked], y[picked]
