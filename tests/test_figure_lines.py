"""``span_lines`` (analysis/figures/common.py): the reference lines of the frequency figures as one
collection, drawn where ``axvline``/``axhline`` draw them and leaving the axes' limits as they do."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tbmdyn.analysis.figures.common import span_lines


def _limits(axis: str, scale: str, positions, use_collection: bool):
    fig = Figure()
    ax = fig.subplots()
    ax.plot([1.0, 10.0, 100.0], [1e-3, 1.0, 1e-2])
    ax.set_xscale(scale)
    ax.set_yscale("log")
    if use_collection:
        lines = span_lines(ax, positions, axis=axis, color="0.45", ls=":", lw=0.7)
    else:
        draw = ax.axvline if axis == "x" else ax.axhline
        for p in positions:
            draw(p, color="0.45", ls=":", lw=0.7)
        lines = None
    FigureCanvasAgg(fig).draw()
    return ax.get_xlim(), ax.get_ylim(), lines, ax


@pytest.mark.parametrize("scale", ["linear", "log"])
@pytest.mark.parametrize(("axis", "positions"), [("x", [0.5, 30.0, 250.0]), ("y", [2e-4, 0.5, 3.0])])
def test_span_lines_are_the_axis_lines(axis, positions, scale):
    ref = _limits(axis, scale, positions, use_collection=False)
    got = _limits(axis, scale, positions, use_collection=True)
    # the same autoscaled limits (positions outside the data widen the axis along it only); the
    # limits come from the same margins of the same extremes, so they agree to rounding
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-12)
    np.testing.assert_allclose(got[1], ref[1], rtol=1e-12)
    lines, ax = got[2], got[3]
    segments = lines.get_segments()
    assert len(segments) == len(positions)
    k = 0 if axis == "x" else 1
    for seg, p in zip(segments, positions, strict=True):
        assert np.all(seg[:, k] == p) and sorted(seg[:, 1 - k]) == [0.0, 1.0]  # across the whole axes
    transform = ax.get_xaxis_transform() if axis == "x" else ax.get_yaxis_transform()
    assert lines.get_transform() == transform


def test_no_positions_no_lines():
    ax = Figure().subplots()
    assert span_lines(ax, []) is None and not ax.collections
