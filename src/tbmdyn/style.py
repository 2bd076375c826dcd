"""The one style of every tbmdyn figure: palette, colours by group and class, rcParams, saving.

Figures are built without :mod:`matplotlib.pyplot` (no GUI backend, no global figure state).
The palette is Okabe & Ito's, safe for the common colour-vision deficiencies; heat maps use
``cividis``. :func:`save_figure` writes a figure as SVG and PNG; before it draws, the minor ticks
of every logarithmic axis become one marker line per axis (:func:`merge_log_minor_ticks`: the same
marks, a fraction of the drawing cost).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from cycler import cycler
from matplotlib.axis import Axis
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator

# -----------------------------------------------------------------------------

OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky": "#56B4E9",
    "green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "purple": "#CC79A7",
}
"""Okabe & Ito (2008), distinguishable with the common colour-vision deficiencies."""

GREY = "#888888"
CYCLE = [OKABE_ITO[c] for c in ("blue", "orange", "green", "vermillion", "purple", "sky", "black")]
HEATMAP_CMAP = "cividis"

GROUP_COLORS = {
    "split": OKABE_ITO["blue"],
    "center": OKABE_ITO["vermillion"],
    "ring": OKABE_ITO["orange"],
    "shell": OKABE_ITO["green"],
    "pinion": OKABE_ITO["purple"],
    "motor": OKABE_ITO["sky"],
    "beam": OKABE_ITO["black"],
    "cylinder": GREY,
    "gripper": OKABE_ITO["yellow"],
}
CLASS_COLORS = {
    "torsional": OKABE_ITO["blue"],
    "lateral": OKABE_ITO["orange"],
    "axial": OKABE_ITO["green"],
    "overturning": OKABE_ITO["purple"],
}
LINK_GROUP_COLORS = {
    "structural": "#555555",
    "mesh": OKABE_ITO["vermillion"],
    "shaft": OKABE_ITO["blue"],
}
DOF_COLORS = {  # one colour per DOF name, the same in every body's panel
    "x": OKABE_ITO["blue"], "y": OKABE_ITO["orange"], "z": OKABE_ITO["green"],
    "rx": OKABE_ITO["vermillion"], "ry": OKABE_ITO["purple"], "rz": OKABE_ITO["sky"],
    "tau": OKABE_ITO["sky"], "mu": OKABE_ITO["orange"], "h": OKABE_ITO["blue"],
    "v": OKABE_ITO["orange"],
}

STYLE: dict[str, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.titleweight": "bold",
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "legend.frameon": False,
    "axes.prop_cycle": cycler(color=CYCLE),
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.1,
    "image.cmap": HEATMAP_CMAP,
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "svg.fonttype": "path",
    "path.simplify": True,
    "agg.path.chunksize": 10000,
}
"""rcParams of every tbmdyn figure (9 pt text: readable when a 12 in wide figure is printed on A4)."""

PNG_DPI = 150
def styled(fn: Callable[..., Figure]) -> Callable[..., Figure]:
    """Run a plot function inside the tbmdyn style (:data:`STYLE`)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Figure:
        with mpl.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper


def _in_view(axis: Axis, locs: np.ndarray) -> np.ndarray:
    """The ``locs`` an axis draws ticks at: inside its view interval in the scale's coordinates,
    up to 1e-10 of the interval (the rule of :meth:`matplotlib.axis.Axis._update_ticks`)."""
    transform = axis.get_transform()
    low, high = sorted(transform.transform(np.asarray(axis.get_view_interval(), float)))
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = transform.transform(locs)
    slack = (high - low) * 1e-10
    return locs[np.isfinite(scaled) & (scaled >= low - slack) & (scaled <= high + slack)]


def _mark_minor_ticks(axis: Axis) -> bool:
    """Draw ``axis``'s minor tick marks as one marker line per side; True: its own minor ticks
    are now to be removed. False (nothing added) when they show more than marks (a label, a grid
    line) or the axis is not logarithmic."""
    ax = axis.axes
    if (axis.get_scale() != "log" or not axis.get_visible() or ax.get_aspect() != "auto"
            or isinstance(axis.get_minor_locator(), NullLocator)):
        return False
    locs = _in_view(axis, np.asarray(axis.get_minorticklocs(), float))
    labels = axis.get_minor_formatter().format_ticks(list(locs)) if locs.size else []
    sample = axis.get_minor_ticks(1)[0]  # one tick, for the marks' style as matplotlib sets it
    if any(labels) and (sample.label1.get_visible() or sample.label2.get_visible()):
        return False
    if sample.gridline.get_visible():
        return False
    x_axis = axis.axis_name == "x"
    for side, mark in ((0.0, sample.tick1line), (1.0, sample.tick2line)):
        if not (mark.get_visible() and locs.size):
            continue
        across = np.full(locs.size, side)
        which = "tick1" if side == 0.0 else "tick2"
        transform = ax.get_xaxis_transform(which) if x_axis else ax.get_yaxis_transform(which)
        line = Line2D(*((locs, across) if x_axis else (across, locs)), transform=transform,
                      linestyle="none", marker=mark.get_marker(), markersize=mark.get_markersize(),
                      markeredgewidth=mark.get_markeredgewidth(), markeredgecolor=mark.get_markeredgecolor(),
                      color=mark.get_color(), alpha=mark.get_alpha(), zorder=axis.get_zorder(),
                      clip_on=False)
        ax.add_artist(line)
    return True


def merge_log_minor_ticks(fig: Figure) -> int:
    """Draw the minor ticks of each logarithmic axis of ``fig`` as one marker line per side.

    Matplotlib draws every tick as its own artist (two marks, a grid line, two labels, made and
    laid out one by one): a log axis over 8 decades has about 60 minor ticks, and in the report's
    FRF grid they cost more than half of the figure's drawing time. Their marks are drawn instead
    at the same positions (the minor locator's, in the view interval), with the same marker, size,
    width, colour and side, by one :class:`~matplotlib.lines.Line2D` each; the axis then has no
    minor ticks of its own. Axes whose minor ticks have a visible label or grid line keep them.
    The view limits must be final (call it just before drawing); data limits are not touched.

    Returns
    -------
    int
        The number of axes changed.
    """
    # every axis's marks first: shared axes share one minor locator, which is emptied after
    merged = [axis for ax in fig.axes if ax.get_visible() for axis in (ax.xaxis, ax.yaxis)
              if _mark_minor_ticks(axis)]
    for axis in merged:
        axis.set_minor_locator(NullLocator())
    return len(merged)


@functools.cache
def warm_up_drawing() -> None:
    """Draw one small figure in the tbmdyn style to SVG in memory, once per process.

    It fills what matplotlib builds on first use: the fonts of the style (regular and bold) and
    their glyphs, the font look-ups, and the mathtext parser (its grammar is built on the first
    ``$...$`` label: the log axes' ``10^k`` tick labels) with the common tick labels. A process that
    forks figure children calls it before the first fork: each child then starts with the caches
    instead of building them again (about 0.15 s of CPU per child with log axes, measured).
    """
    import io

    with mpl.rc_context(STYLE):
        fig = Figure(figsize=(3.0, 2.0), layout="constrained")
        ax = fig.subplots()
        ax.loglog([1e-16, 1e16], [1e-16, 1e16], label="warm-up")
        ax.set_title("warm-up")
        ax.set_xlabel("x (Hz)")
        ax.legend()
        fig.savefig(io.BytesIO(), format="svg")


def save_figure(fig: Figure, directory: str | Path, stem: str,
                formats: Sequence[str] = ("svg", "png")) -> dict[str, Path]:
    """Write ``fig`` as ``directory/stem.svg`` and ``.png``; return the paths by format. The minor
    ticks of its log axes are merged first (:func:`merge_log_minor_ticks`)."""
    directory = Path(directory)
    out = {}
    with mpl.rc_context(STYLE):
        merge_log_minor_ticks(fig)
        for i, fmt in enumerate(formats):
            path = directory / f"{stem}.{fmt}"
            fig.savefig(path, format=fmt, dpi=PNG_DPI, facecolor="white",
                        metadata={"Date": None} if fmt == "svg" else None)
            out[fmt] = path
            if i == 0 and fig.get_layout_engine() is not None:
                fig.set_layout_engine("none")  # keep the layout just computed: no second solve
    return out
