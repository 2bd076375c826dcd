"""``merge_log_minor_ticks`` and ``warm_up_drawing`` (style.py): the report's figures drawn for less CPU.

The minor ticks of a log axis become one marker line per side: the rendered figure must be the
one matplotlib draws with its own tick artists (Agg pixels compared), the marks at matplotlib's
minor tick positions, shared axes keeping their marks on every panel, and axes whose minor ticks
carry labels left as they are. Warming matplotlib's caches before figure children fork must not
change a byte of any figure.
"""

from __future__ import annotations

import subprocess
import sys

import matplotlib as mpl
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from tbmdyn.style import STYLE, merge_log_minor_ticks


def _bode_like(sharex: bool = True) -> Figure:
    """Two panels sharing a log x axis (the report's Bode plot): log |H| over 7 decades above,
    a linear phase below."""
    fig = Figure(figsize=(5.0, 4.0), dpi=100, layout="constrained")
    mag, phase = fig.subplots(2, 1, sharex=sharex)
    f = np.geomspace(0.4, 270.0, 400)
    mag.plot(f, 1e-9 / np.abs(1 - (f / 30.0) ** 2 + 0.05j * f / 30.0))
    phase.plot(f, np.degrees(np.angle(1 - (f / 30.0) ** 2 + 0.05j * f / 30.0)))
    mag.set_xscale("log")
    mag.set_yscale("log")
    phase.set_xscale("log")
    mag.set_title("|H|")
    phase.set_xlabel("frequency (Hz)")
    return fig


def _pixels(fig: Figure, merge: bool | None) -> np.ndarray:
    """Agg rendering in the tbmdyn style; ``merge``: True merged, False matplotlib's own ticks,
    None no minor ticks at all (the failure the test must see)."""
    with mpl.rc_context(STYLE):
        if merge:
            merge_log_minor_ticks(fig)
        elif merge is None:
            for ax in fig.axes:
                for axis in (ax.xaxis, ax.yaxis):
                    axis.set_minor_locator(NullLocator())
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba()).astype(int)


@pytest.mark.parametrize("sharex", [True, False])
def test_merged_minor_ticks_render_as_matplotlibs_own(sharex):
    ref = _pixels(_bode_like(sharex), merge=False)
    got = _pixels(_bode_like(sharex), merge=True)
    bare = _pixels(_bode_like(sharex), merge=None)
    # the same marks at the same positions; one path of markers and one path per tick differ
    # only in antialiasing rounding: at most 1 of 255 per channel (measured: 0 on these figures)
    assert np.abs(got - ref).max() <= 1
    # ... and the comparison can fail: without the marks, hundreds of pixels change
    missing = int((np.abs(bare - ref).max(axis=2) > 1).sum())
    assert missing > 100


def test_marks_are_at_matplotlibs_minor_tick_positions_on_every_shared_panel():
    fig = _bode_like(sharex=True)
    with mpl.rc_context(STYLE):
        FigureCanvasAgg(fig).draw()  # the final limits; matplotlib's own minor ticks are the reference
        expected = {id(ax): {a: getattr(ax, f"{a}axis").get_minorticklocs() for a in "xy"} for ax in fig.axes}
        assert merge_log_minor_ticks(fig) == 3  # the two shared x axes and the log y axis
        for ax in fig.axes:
            marks = [line for line in ax.lines if not line.get_clip_on()]  # the data lines are clipped
            # an x axis's marks sit at y = 0 of the axes (its tick side), a y axis's at x = 0
            along = {"x": [m.get_xdata() for m in marks if not np.any(m.get_ydata())],
                     "y": [m.get_ydata() for m in marks if not np.any(m.get_xdata())]}
            for a in "xy":
                axis = getattr(ax, f"{a}axis")
                if axis.get_scale() != "log":
                    assert not along[a]
                    continue
                (locs,) = along[a]  # one line: the bottom (left) side only, as the style draws ticks
                low, high = sorted(axis.get_view_interval())
                in_view = [v for v in expected[id(ax)][a] if low * (1 - 1e-9) <= v <= high * (1 + 1e-9)]
                np.testing.assert_allclose(locs, in_view, rtol=1e-15)  # the very locator values
                assert len(locs) > 10  # several decades of minor ticks, not an empty line
                assert isinstance(axis.get_minor_locator(), NullLocator)


def test_minor_ticks_with_labels_and_linear_axes_are_left_alone():
    fig = Figure()
    ax = fig.subplots()
    ax.plot([2.0, 8.0], [1.0, 2.0])
    ax.set_xscale("log")  # less than a decade: matplotlib labels some minor ticks (2, 3, 4, 6)
    ax.set_xlim(2.0, 8.0)
    with mpl.rc_context(STYLE):
        FigureCanvasAgg(fig).draw()
        assert any(t.get_text() for t in ax.xaxis.get_minorticklabels())
        locator = ax.xaxis.get_minor_locator()
        assert merge_log_minor_ticks(fig) == 0
    assert ax.xaxis.get_minor_locator() is locator and len(ax.lines) == 1


_SAVE = """
import sys, matplotlib
matplotlib.rcParams["svg.hashsalt"] = "fixed"
from tbmdyn.style import save_figure, warm_up_drawing
if sys.argv[2] == "warm":
    warm_up_drawing()
sys.path.insert(0, sys.argv[3])
from test_log_minor_ticks import _bode_like
save_figure(_bode_like(), sys.argv[1], "bode", ("svg",))
"""


def test_warming_the_caches_changes_no_byte_of_a_figure(tmp_path):
    from pathlib import Path

    here = str(Path(__file__).parent)
    files = {}
    for mode in ("cold", "warm"):
        out = tmp_path / mode
        out.mkdir()
        subprocess.run([sys.executable, "-c", _SAVE, str(out), mode, here], check=True)
        files[mode] = (out / "bode.svg").read_bytes()
    assert files["warm"] == files["cold"]
    assert files["cold"].count(b"<path") > 20  # a real figure was drawn
