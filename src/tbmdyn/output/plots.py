"""Figures of the report, usable on their own from Python.

Every ``plot_*`` function takes results objects and returns a :class:`matplotlib.figure.Figure`
(built without :mod:`matplotlib.pyplot`, so no GUI backend and no global figure state: PNG is
rendered by Agg, SVG by the SVG backend). One style for all figures is set here (:data:`STYLE`,
applied by :func:`styled`), with the colour-blind-safe Okabe-Ito palette (:data:`OKABE_ITO`) and
the ``cividis`` colour map for heat maps. :func:`save_figure` writes a figure as SVG and PNG.

Units on the axes: frequencies in Hz, speeds in rpm, displacements in mm, rotations in mrad,
forces in kN, moments in kN*m.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from matplotlib.ticker import LogLocator, MaxNLocator, NullLocator

from tbmdyn.style import (
    CLASS_COLORS,
    CYCLE,
    DOF_COLORS,
    GREY,
    GROUP_COLORS,
    HEATMAP_CMAP,
    LINK_GROUP_COLORS,
    OKABE_ITO,
    STYLE,
    save_figure,
    styled,
)

__all__ = [
    "OKABE_ITO",
    "STYLE",
    "plot_campbell",
    "plot_energy_heatmap",
    "plot_loads",
    "plot_mode_shapes",
    "plot_schematic",
    "plot_spectra",
    "plot_time_histories",
    "save_figure",
    "styled",
]

PSD_DECADES = 14
"""Spectra panels show at most this many decades below their peak."""
MAX_PLOT_POINTS = 4000
"""Time series are reduced to at most this many points per trace (min/max per bucket, so peaks
survive) before plotting; the CSV data keep every sample."""


# --- helpers --------------------------------------------------------------------------------

_TRAILING_NUMBER = re.compile(r"\d+$")
ROTATIONS = ("rx", "ry", "rz")


def _group(body: str) -> str:
    return _TRAILING_NUMBER.sub("", body) or body


def _group_color(body: str, fallback_index: int = 0) -> str:
    return GROUP_COLORS.get(_group(body), CYCLE[fallback_index % len(CYCLE)])


def _is_rotation(label: str) -> bool:
    return label.split(".", 1)[-1] in ROTATIONS


def _bodies_of(labels: Sequence[str]) -> list[str]:
    return list(dict.fromkeys(label.split(".", 1)[0] for label in labels))


def _grid(n: int, ncols: int) -> tuple[int, int]:
    ncols = max(1, min(ncols, n))
    return math.ceil(n / ncols), ncols


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> tuple[np.ndarray,
                                                                                          np.ndarray]:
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


def _link_endpoints(G_row: np.ndarray, dofs: Sequence[str]) -> list[str]:
    """Bodies touched by a link's deflection vector (one body: a link to ground)."""
    touched = [dofs[i].split(".", 1)[0] for i in np.flatnonzero(np.abs(G_row) > 1e-12)]
    return list(dict.fromkeys(touched))


def link_table(tbm) -> pd.DataFrame:
    """One row per link of the compiled model: name, group, k, the bodies it connects."""
    mats = tbm.matrices
    rows = []
    for i, name in enumerate(mats.link_names):
        ends = _link_endpoints(mats.G[i], mats.dofs)
        a = ends[0] if ends else ""
        b = ends[1] if len(ends) > 1 else "ground"
        rows.append({"link": name, "group": mats.link_groups[i], "k": float(mats.k[i]),
                     "c": float(mats.c[i]), "body_a": a, "body_b": b,
                     "bodies": "+".join(ends) if len(ends) > 2 else ""})
    return pd.DataFrame(rows)


# --- machine schematic ----------------------------------------------------------------------

# graph layout of the known body groups: (column, lane centre, lane span)
_LANES = {
    "split": (0.0, 0.0, 1.8),
    "center": (1.0, 0.0, 0.0),
    "ring": (2.0, 0.0, 0.0),
    "pinion": (3.0, 1.55, 2.3),
    "motor": (4.0, 1.55, 2.3),
    "shell": (3.0, -1.4, 0.0),
    "beam": (4.0, -1.4, 0.0),
    "cylinder": (5.0, -1.4, 0.8),
    "gripper": (6.0, -1.4, 0.8),
}


def _graph_positions(model) -> dict[str, tuple[float, float]]:
    groups: dict[str, list] = {}
    for body in model.bodies:
        groups.setdefault(_group(body.name), []).append(body)
    pos: dict[str, tuple[float, float]] = {}
    extra_col = 7.0
    for group, bodies in groups.items():
        if group in _LANES:
            col, centre, span = _LANES[group]
        else:  # an unknown group gets a column of its own at the end
            col, centre, span = extra_col, 0.0, 1.5
            extra_col += 1.0

        def azimuth(b):
            x, y = b.position[0], b.position[1]
            return math.atan2(y, x) % (2 * math.pi) if math.hypot(x, y) > 0 else 0.0

        ordered = sorted(bodies, key=azimuth) if any(
            math.hypot(*b.position[:2]) > 0 for b in bodies) else bodies
        n = len(ordered)
        ys = [centre] if n == 1 else list(np.linspace(centre + span / 2, centre - span / 2, n))
        for b, y in zip(ordered, ys, strict=True):
            pos[b.name] = (col, float(y))
    return pos


def _draw_ground(ax, x: float, y: float, color: str = "#333333") -> None:
    h = 0.13
    ax.plot([x, x], [y, y - h], color=color, lw=0.8, zorder=1)
    for i, w in enumerate((0.09, 0.06, 0.03)):
        yy = y - h - i * 0.03
        ax.plot([x - w, x + w], [yy, yy], color=color, lw=0.8, zorder=1)


@styled
def plot_schematic(tbm) -> Figure:
    """The machine drawn from its compiled model: (a) front view of the bodies at their
    positions, (b) every body as a node and every link as an edge coloured by its group.

    ``tbm`` is a :class:`tbmdyn.model.tbm.TBMModel` (``api.build(machine)``).
    """
    model, machine = tbm.model, tbm.machine
    fig = Figure(figsize=(13.0, 6.2), layout="constrained")
    ax_front, ax_graph = fig.subplots(1, 2, width_ratios=[1.0, 1.75])

    # (a) front view, looking at the face (X right, Y up)
    radius = machine.cutterhead.diameter / 2
    circles = [(radius, "cutterhead (boring diameter)", "-"),
               (machine.cutterhead.split_radius, "split attachment radius a_L", ":"),
               (tbm.derived.ring_pitch_radius, "ring gear pitch circle", "--")]
    circle_handles = []
    for r, label, ls in circles:
        ax_front.add_patch(Circle((0, 0), r, fill=False, ls=ls, lw=0.9, color="#444444"))
        circle_handles.append(Line2D([], [], ls=ls, lw=0.9, color="#444444",
                                     label=f"{label}, r = {r:.2f} m"))
    on_axis = []
    shown_groups = {}
    for body in model.bodies:
        x, y = body.position[0], body.position[1]
        if math.hypot(x, y) < 1e-9:
            on_axis.append(body.name)
            continue
        if _group(body.name) == "motor":  # coaxial with its pinion
            continue
        color = _group_color(body.name)
        size = 9 if _group(body.name) == "pinion" else 13
        ax_front.plot([x], [y], "o", ms=size, color=color, mec="black", mew=0.6, zorder=3)
        shown_groups.setdefault(_group(body.name), color)
        az = math.atan2(y, x)
        off = 0.55 if _group(body.name) == "pinion" else 0.75
        name = body.name.replace("pinion", "P") if _group(body.name) == "pinion" else body.name
        ax_front.text(x + off * math.cos(az) * (0.7 if _group(body.name) == "pinion" else 1.0),
                      y + off * math.sin(az) * (0.7 if _group(body.name) == "pinion" else 1.0),
                      name, ha="center", va="center", fontsize=7)
    ax_front.plot([0], [0], "+", ms=12, color="black", mew=1.2)
    if on_axis:
        text = "on the axis: " + ", ".join(on_axis)
        ax_front.text(0.02, 0.02, "\n".join(_wrap(text, 44)), ha="left", va="bottom",
                      fontsize=6.5, transform=ax_front.transAxes,
                      bbox={"boxstyle": "round", "fc": "white", "ec": "#999999", "alpha": 0.9})
    handles = [Line2D([], [], marker="o", ls="", color=c, mec="black",
                      label={"pinion": "pinion j = Pj (motor j on its axis)"}.get(g, g))
               for g, c in shown_groups.items()]
    ax_front.legend(handles=handles + circle_handles, loc="upper left", fontsize=6.5,
                    ncols=2, bbox_to_anchor=(0.0, 1.0))
    lim = radius * 1.12
    ax_front.set_xlim(-lim, lim)
    ax_front.set_ylim(-lim, lim * 1.3)
    ax_front.set_aspect("equal")
    ax_front.set_xlabel("X, transverse (m)")
    ax_front.set_ylabel("Y, vertical (m)")
    ax_front.set_title("(a) front view, looking at the face")

    # (b) connection graph
    pos = _graph_positions(model)
    links = link_table(tbm)
    ax = ax_graph
    ax.grid(False)
    ax.set_axis_off()
    pairs = links.groupby(["body_a", "body_b", "group"], sort=False).size().reset_index(name="n")
    grounded = set()
    group_offsets: dict[tuple[str, str], int] = {}
    for row in pairs.itertuples(index=False):
        color = LINK_GROUP_COLORS.get(row.group, CYCLE[hash(row.group) % len(CYCLE)])
        if row.body_b == "ground":
            grounded.add(row.body_a)
            continue
        if row.body_a not in pos or row.body_b not in pos:
            continue
        (x0, y0), (x1, y1) = pos[row.body_a], pos[row.body_b]
        key = tuple(sorted((row.body_a, row.body_b)))
        k = group_offsets.get(key, 0)
        group_offsets[key] = k + 1
        dy = 0.04 * k
        ax.plot([x0, x1], [y0 + dy, y1 + dy], color=color, lw=0.6 + 0.7 * min(int(row.n), 4),
                alpha=0.85, zorder=1, solid_capstyle="round")
    for name in grounded:
        x, y = pos[name]
        _draw_ground(ax, x, y)
    for body in model.bodies:
        x, y = pos[body.name]
        ax.add_patch(Circle((x, y), 0.085, fc=_group_color(body.name), ec="black", lw=0.6,
                            zorder=3))
        ax.text(x + 0.12, y + 0.06, body.name, fontsize=6.5, ha="left", va="bottom", zorder=4)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    ax.set_xlim(min(xs) - 0.4, max(xs) + 0.9)
    ax.set_ylim(min(ys) - 0.45, max(ys) + 0.3)
    ax.set_aspect("equal")
    counts = links["group"].value_counts()
    handles = [Line2D([], [], color=LINK_GROUP_COLORS.get(g, CYCLE[hash(g) % len(CYCLE)]), lw=2,
                      label=f"{g} links ({counts[g]})") for g in counts.index]
    handles.append(Line2D([], [], color="#333333", lw=0.8, marker="_", ms=8,
                          label="link to ground / rock"))
    ax.legend(handles=handles, loc="lower left", fontsize=7, ncols=2)
    ax.set_title(f"(b) {len(model.bodies)} bodies, {len(tbm.dofs)} DOFs, {len(links)} links "
                 "(line width: number of parallel links)")
    return fig


def _wrap(text: str, width: int) -> list[str]:
    out, line = [], ""
    for word in text.split(" "):
        if line and len(line) + 1 + len(word) > width:
            out.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return [*out, line]


# --- modal ----------------------------------------------------------------------------------

@styled
def plot_energy_heatmap(modes, max_modes: int | None = None) -> Figure:
    """Kinetic-energy fraction of every body in every mode (the paper's Fig. 10 as a heat map).

    ``modes`` is a :class:`tbmdyn.analysis.modal.ModalResult`.
    """
    energy = modes.energy_by_body
    if max_modes is not None:
        energy = energy.head(max_modes)
    data = energy.to_numpy().T  # bodies x modes
    bodies = list(energy.columns)
    n_modes = data.shape[1]
    freqs = modes.frequencies_hz[:n_modes]
    fig = Figure(figsize=(13.0, 0.22 * len(bodies) + 2.4), layout="constrained")
    ax = fig.subplots()
    ax.grid(False)
    im = ax.imshow(data, aspect="auto", cmap=HEATMAP_CMAP, vmin=0.0, vmax=1.0,
                   interpolation="nearest", extent=(0.5, n_modes + 0.5, len(bodies) - 0.5, -0.5))
    ax.set_yticks(range(len(bodies)), bodies, fontsize=7)
    step = 1 if n_modes <= 70 else math.ceil(n_modes / 70)
    ticks = list(range(1, n_modes + 1, step))
    ax.set_xticks(ticks, [str(t) for t in ticks], fontsize=6 if n_modes > 40 else 8,
                  rotation=90 if n_modes > 40 else 0)
    ax.set_xlabel("mode number")
    ax.set_ylabel("body")
    groups = [_group(b) for b in bodies]
    for i in range(1, len(bodies)):
        if groups[i] != groups[i - 1]:
            ax.axhline(i - 0.5, color="white", lw=1.0)
    top = ax.secondary_xaxis("top")
    top_step = max(1, math.ceil(n_modes / 32))
    top_ticks = list(range(1, n_modes + 1, top_step))
    top.set_xticks(top_ticks, [f"{freqs[t - 1]:.1f}" for t in top_ticks], fontsize=6, rotation=90)
    top.set_xlabel("natural frequency (Hz)")
    rigid = np.flatnonzero(modes.rigid[:n_modes]) + 1
    for r in rigid:
        ax.text(r, len(bodies) - 0.5, "R", ha="center", va="bottom", fontsize=6,
                color=OKABE_ITO["vermillion"], fontweight="bold")
    cbar = fig.colorbar(im, ax=ax, pad=0.01, fraction=0.03)
    cbar.set_label("kinetic-energy fraction of the mode (−)")
    ax.set_title("Kinetic-energy distribution by body and mode"
                 + (" (R: rigid-body mode)" if len(rigid) else ""))
    return fig


@styled
def plot_mode_shapes(modes, k: int = 6) -> Figure:
    """The lowest ``k`` elastic modes as bar charts over the DOFs.

    Bar height: the DOF's share of the mode's kinetic energy, signed by the direction of its
    motion in the (mass-normalized) shape; colour: motion class. This is unit-consistent, where
    a raw shape would mix metres and radians.
    """
    from tbmdyn.analysis.modal import motion_class

    elastic = [i for i in range(modes.n_modes) if not modes.rigid[i]][:k]
    dofs = list(modes.dofs)
    energy = modes.energy_by_dof.to_numpy()
    colors = [CLASS_COLORS.get(motion_class(d), GREY) for d in dofs]
    n = max(len(elastic), 1)
    fig = Figure(figsize=(13.0, 1.75 * n + 1.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])
    x = np.arange(len(dofs))
    bodies = [d.split(".", 1)[0] for d in dofs]
    groups = [_group(b) for b in bodies]
    bounds = [0] + [i for i in range(1, len(dofs)) if groups[i] != groups[i - 1]] + [len(dofs)]
    for ax, mode in zip(axes, elastic, strict=False):
        share = np.abs(energy[mode]) * np.sign(modes.shapes[:, mode])
        ax.bar(x, share, color=colors, width=0.8, edgecolor="none")
        ax.axhline(0, color="black", lw=0.6)
        for b in bounds[1:-1]:
            ax.axvline(b - 0.5, color="#999999", lw=0.6, ls=":")
        lim = max(0.05, float(np.max(np.abs(share))) * 1.15)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel("signed energy\nshare (−)", fontsize=7.5)
        ax.set_title(f"mode {mode + 1}: {modes.frequencies_hz[mode]:.2f} Hz, {modes.classes[mode]}",
                     loc="left", fontsize=9)
        ax.grid(axis="x", visible=False)
    top = axes[0]
    for a, b in itertools.pairwise(bounds):
        narrow = b - a < 4
        top.text((a + b - 1) / 2, 1.2, groups[a], transform=top.get_xaxis_transform(),
                 ha="left" if narrow else "center", va="bottom", fontsize=7, color="#333333",
                 rotation=40 if narrow else 0, rotation_mode="anchor")
    axes[-1].set_xticks(x, dofs, rotation=90, fontsize=5.5)
    axes[-1].set_xlim(-0.7, len(dofs) - 0.3)
    axes[-1].set_xlabel("degree of freedom")
    handles = [Patch(color=c, label=name) for name, c in CLASS_COLORS.items()]
    fig.legend(handles=handles, loc="outside upper right", ncols=4, title="motion class",
               fontsize=7.5)
    fig.suptitle(f"Lowest {len(elastic)} elastic modes", fontweight="bold", x=0.01,
                 ha="left")
    return fig


@styled
def plot_campbell(campbell, modes=None, f_max: float | None = None) -> Figure:
    """Campbell diagram: excitation orders (lines) against the natural frequencies (horizontal
    lines) over the speed range, crossings marked, operating speed dashed.

    ``campbell`` is a :class:`tbmdyn.analysis.resonance.CampbellResult`; ``modes`` (optional,
    a ``ModalResult``) supplies the rigid flags, else frequencies ~0 are treated as rigid.
    """
    lines = campbell.order_lines(300)
    speeds = lines.index.to_numpy()
    freqs = np.asarray(campbell.frequencies_hz, float)
    rigid = np.asarray(modes.rigid) if modes is not None else freqs < 1e-6
    top = float(lines.to_numpy().max())
    f_max = f_max or top * 1.25
    f_min = float(lines.to_numpy().min()) * 0.7
    fig = Figure(figsize=(11.0, 6.5), layout="constrained")
    ax = fig.subplots()
    ax.set_yscale("log")
    # avoidance bands on the speed axis (overlapping bands merged)
    for lo, hi in _merge_intervals([c.band_rpm for c in campbell.crossings]):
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


def _merge_intervals(intervals) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(a, b) for a, b in out]


# --- time response --------------------------------------------------------------------------

LOAD_NAMES = ("F_L", "T_L", "M_X", "M_Y", "F_X", "F_Y")
LOAD_UNITS = {"F_L": "kN", "T_L": "kN·m", "M_X": "kN·m", "M_Y": "kN·m", "F_X": "kN", "F_Y": "kN"}
LOAD_TITLES = {"F_L": "thrust F_L", "T_L": "load torque T_L", "M_X": "overturning moment M_X",
               "M_Y": "overturning moment M_Y", "F_X": "radial force F_X",
               "F_Y": "radial force F_Y"}


def loads_frame(sim) -> pd.DataFrame:
    """The cutterhead resultants of a simulation as a DataFrame indexed by time (s), SI units.

    Accepts ``sim.loads`` as a DataFrame (columns F_L ... F_Y; index = time, or rows matching
    ``sim.time``), a mapping, or an array (nt, 6).
    """
    time = np.asarray(getattr(sim, "time", []), float)
    loads = sim.loads
    if callable(getattr(sim, "loads_frame", None)):
        with contextlib.suppress(Exception):
            loads = sim.loads_frame()
    if isinstance(loads, pd.DataFrame):
        frame = loads.copy()
        if "time" in frame.columns:
            frame = frame.set_index("time")
        elif len(frame) == len(time) and not _numeric_increasing(frame.index):
            frame.index = time
    elif isinstance(loads, dict):
        frame = pd.DataFrame({k: np.asarray(v, float) for k, v in loads.items()})
        frame.index = _time_axis(time, len(frame))
    else:
        arr = np.asarray(loads, float)
        if arr.ndim != 2:
            raise ValueError(f"loads: expected a 2-D array, got shape {arr.shape}")
        if arr.shape[0] == len(LOAD_NAMES) and arr.shape[1] != len(LOAD_NAMES):
            arr = arr.T
        frame = pd.DataFrame(arr, columns=list(LOAD_NAMES)[: arr.shape[1]])
        frame.index = _time_axis(time, len(frame))
    if not _numeric_increasing(frame.index):
        frame.index = _time_axis(time, len(frame))
    frame.index = pd.Index(np.asarray(frame.index, float), name="time_s")
    return frame


def _numeric_increasing(index: pd.Index) -> bool:
    try:
        values = np.asarray(index, float)
    except (TypeError, ValueError):
        return False
    return len(values) > 1 and bool(np.all(np.diff(values) > 0)) and not isinstance(
        index, pd.RangeIndex)


def _time_axis(time: np.ndarray, n: int) -> np.ndarray:
    if len(time) == n:
        return time
    if len(time) >= 2:
        return np.linspace(time[0], time[-1], n)
    return np.arange(n, dtype=float)


@styled
def plot_loads(sim) -> Figure:
    """The cutterhead loads over time (thrust, torque, overturning moments, radial forces)."""
    frame = loads_frame(sim)
    names = [c for c in LOAD_NAMES if c in frame.columns] + [
        c for c in frame.columns if c not in LOAD_NAMES]
    rows, cols = _grid(len(names), 2)
    fig = Figure(figsize=(12.0, 2.1 * rows + 0.8), layout="constrained")
    axes = np.atleast_2d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    t = frame.index.to_numpy()
    for ax, name, color in zip(axes, names, CYCLE * 3, strict=False):
        y = frame[name].to_numpy(float) / 1e3
        tt, yy = decimate(t, y)
        ax.plot(tt, yy, color=color, lw=0.8)
        ax.axhline(float(np.mean(y)), color="black", lw=0.6, ls="--")
        ax.set_title(f"{LOAD_TITLES.get(name, name)}  (mean {np.mean(y):,.0f} {LOAD_UNITS.get(name, '')})",
                     loc="left", fontsize=9)
        ax.set_ylabel(LOAD_UNITS.get(name, "SI / 1000"))
    for ax in axes[len(names):]:
        ax.set_visible(False)
    for ax in axes[max(0, len(names) - cols): len(names)]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Cutterhead loads (resultants of all cutter forces)", fontweight="bold", x=0.01,
                 ha="left")
    return fig


def _scale(label: str) -> tuple[float, str]:
    return (1e3, "mrad") if _is_rotation(label) else (1e3, "mm")


@styled
def plot_time_histories(sim, dofs: Sequence[str] | None = None, ncols: int = 8) -> Figure:
    """Displacement of every DOF over time, one panel per DOF grouped by body (mm; rotations in
    mrad), each panel scaled to its own trace so small motions stay visible.

    ``sim`` has ``.time`` (nt,), ``.dofs`` (n labels) and ``.displacement`` (nt, n) in SI.
    """
    t = np.asarray(sim.time, float)
    labels = list(sim.dofs)
    disp = np.asarray(sim.displacement, float)
    chosen = list(dofs) if dofs is not None else labels
    rows, cols = _grid(len(chosen), ncols)
    fig = Figure(figsize=(13.0, 1.25 * rows + 0.9))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).ravel()
    fig.subplots_adjust(left=0.045, right=0.995, top=1 - 0.55 / (1.25 * rows + 0.9),
                        bottom=0.5 / (1.25 * rows + 0.9), wspace=0.42, hspace=0.55)
    for ax, label in zip(axes, chosen, strict=False):
        i = labels.index(label)
        scale, unit = _scale(label)
        tt, yy = decimate(t, disp[:, i] * scale)
        ax.plot(tt, yy, lw=0.6, color=_group_color(label.split(".", 1)[0]),
                ls="-")
        ax.set_title(f"{label} ({unit})", loc="left", fontsize=7, pad=2,
                     fontweight="bold" if _is_rotation(label) else "normal")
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


def spectrum_of(sim, label: str, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of one DOF: ``sim.spectrum(label)`` when it works, else scipy's Welch."""
    fn = getattr(sim, "spectrum", None)
    if callable(fn):
        try:
            out = fn(label)
            f, p = _as_spectrum(out)
            if len(f) == len(p) and len(f) > 1:
                return f, p
        except Exception:  # fall back to our own estimate below
            pass
    from scipy.signal import welch

    t = np.asarray(sim.time, float)
    x = np.asarray(sim.displacement, float)[:, index]
    fs = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    f, p = welch(x - x.mean(), fs=fs, nperseg=min(len(x), 4096))
    return np.asarray(f), np.asarray(p)


def _as_spectrum(out: Any) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(out, tuple | list) and len(out) == 2:
        return np.asarray(out[0], float), np.asarray(out[1], float)
    if isinstance(out, pd.Series):
        return np.asarray(out.index, float), out.to_numpy(float)
    if isinstance(out, pd.DataFrame):
        fcol = next((c for c in out.columns if str(c).lower().startswith(("freq", "f_", "f"))),
                    None)
        if fcol is not None and len(out.columns) > 1:
            pcol = next(c for c in out.columns if c != fcol)
            return out[fcol].to_numpy(float), out[pcol].to_numpy(float)
        return np.asarray(out.index, float), out.iloc[:, 0].to_numpy(float)
    if hasattr(out, "coords") and hasattr(out, "values"):  # xarray DataArray
        dim = out.dims[0]
        return np.asarray(out[dim].values, float), np.asarray(out.values, float)
    if hasattr(out, "frequency_hz") and hasattr(out, "psd"):
        return np.asarray(out.frequency_hz, float), np.asarray(out.psd, float)
    raise TypeError(f"unrecognised spectrum {type(out).__name__}")


def spectra_frame(sim) -> pd.DataFrame:
    """PSD of every DOF (columns) on a common frequency axis (index, Hz); SI units squared/Hz."""
    dofs = list(sim.dofs)
    cols = {}
    f_ref = None
    for i, label in enumerate(dofs):
        f, p = spectrum_of(sim, label, i)
        if f_ref is None:
            f_ref = f
        cols[label] = p if len(f) == len(f_ref) and np.allclose(f, f_ref) else np.interp(f_ref, f, p)
    return pd.DataFrame(cols, index=pd.Index(f_ref, name="frequency_hz"))


@styled
def plot_spectra(sim, mesh_frequency_hz: float | None = None, f_max: float = 120.0,
                 ncols: int = 4, spectra: pd.DataFrame | None = None) -> Figure:
    """Welch power spectral density of every DOF, one panel per body (mm²/Hz, mrad²/Hz)."""
    spectra = spectra if spectra is not None else spectra_frame(sim)
    f = spectra.index.to_numpy(float)
    keep = (f > 0) & (f <= f_max)
    dofs = list(spectra.columns)
    bodies = _bodies_of(dofs)
    rows, cols = _grid(len(bodies), ncols)
    height = 1.75 * rows + 0.9
    fig = Figure(figsize=(13.0, height))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).ravel()
    fig.subplots_adjust(left=0.06, right=0.995, top=1 - 0.6 / height, bottom=0.5 / height,
                        wspace=0.22, hspace=0.42)
    for ax, body in zip(axes, bodies, strict=False):
        peak, floor = 0.0, math.inf
        for label in dofs:
            if label.split(".", 1)[0] != body:
                continue
            scale, unit = _scale(label)
            p = spectra[label].to_numpy(float)[keep] * scale**2
            p = np.where(p > 0, p, np.nan)
            dof = label.split(".", 1)[1]
            ax.semilogy(f[keep], p, lw=0.7, color=DOF_COLORS.get(dof, GREY),
                        ls="--" if _is_rotation(label) else "-", label=f"{dof} ({unit})")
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
        axes[r * cols].set_ylabel("PSD (unit²/Hz)", fontsize=7.5)
    for ax in axes[max(0, len(bodies) - cols): len(bodies)]:
        ax.set_xlabel("frequency (Hz)")
        ax.xaxis.set_tick_params(labelbottom=True)
    note = (f"; dotted: gear mesh {mesh_frequency_hz:.2f} Hz and harmonics"
            if mesh_frequency_hz else "")
    fig.suptitle(f"Spectra (Welch PSD) of every body{note}", fontweight="bold", x=0.01, ha="left")
    return fig
