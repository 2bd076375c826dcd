"""What the analysis figures share: panel grids and peak-preserving decimation of long traces."""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["MAX_PLOT_POINTS", "decimate", "grid_shape"]

MAX_PLOT_POINTS = 4000
"""Time series are reduced to at most this many points per trace (min/max per bucket, so peaks
survive) before plotting; the CSV data keep every sample."""


def grid_shape(n: int, ncols: int) -> tuple[int, int]:
    """Rows and columns of a grid of ``n`` panels at most ``ncols`` wide."""
    ncols = max(1, min(ncols, n))
    return math.ceil(n / ncols), ncols


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Reduce ``(t, y)`` to at most ``max_points`` by keeping each bucket's min and max."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(int)
    tt, yy = [], []
    for a, b in itertools.pairwise(edges):
        if b <= a:
            continue
        seg = y[a:b]
        i, j = int(np.argmin(seg)), int(np.argmax(seg))
        for k in sorted((i, j)):
            tt.append(t[a + k])
            yy.append(seg[k])
    return np.asarray(tt), np.asarray(yy)
