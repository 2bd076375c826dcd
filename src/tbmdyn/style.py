"""The one style of every tbmdyn figure: palette, colours by group and class, rcParams, saving.

Figures are built without :mod:`matplotlib.pyplot` (no GUI backend, no global figure state).
The palette is Okabe & Ito's, safe for the common colour-vision deficiencies; heat maps use
``cividis``. :func:`save_figure` writes a figure as SVG and PNG.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
from cycler import cycler
from matplotlib.figure import Figure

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


def save_figure(fig: Figure, directory: str | Path, stem: str,
                formats: Sequence[str] = ("svg", "png")) -> dict[str, Path]:
    """Write ``fig`` as ``directory/stem.svg`` and ``.png``; return the paths by format."""
    directory = Path(directory)
    out = {}
    with mpl.rc_context(STYLE):
        for i, fmt in enumerate(formats):
            path = directory / f"{stem}.{fmt}"
            fig.savefig(path, format=fmt, dpi=PNG_DPI, facecolor="white",
                        metadata={"Date": None} if fmt == "svg" else None)
            out[fmt] = path
            if i == 0 and fig.get_layout_engine() is not None:
                fig.set_layout_engine("none")  # keep the layout just computed: no second solve
    return out
