"""The machine drawn from its compiled model (a :class:`~tbmdyn.model.tbm.TBMModel`).

:func:`plot_schematic` draws the front view of the bodies and the connection graph of the links;
:func:`link_table` lists the links with the bodies they connect. Figures are built without
:mod:`matplotlib.pyplot`, in the style of :mod:`tbmdyn.style`; lengths in m.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from tbmdyn.model.labels import body_group, body_of
from tbmdyn.style import CYCLE, GROUP_COLORS, LINK_GROUP_COLORS, styled

if TYPE_CHECKING:
    from tbmdyn.model.tbm import TBMModel

__all__ = ["body_color", "link_table", "plot_schematic"]


def body_color(body: str) -> str:
    """The colour of a body's group (:data:`tbmdyn.style.GROUP_COLORS`), the same in every figure."""
    return GROUP_COLORS.get(body_group(body), CYCLE[0])


def link_group_color(group: str) -> str:
    """The colour of a link group: its own, or one of the cycle chosen by a checksum of the name
    (the same in every process, unlike ``hash``, which Python salts per process)."""
    return LINK_GROUP_COLORS.get(group, CYCLE[zlib.crc32(group.encode()) % len(CYCLE)])


def _link_endpoints(G_row: np.ndarray, dofs: Sequence[str]) -> list[str]:
    """Bodies touched by a link's deflection vector (one body: a link to ground)."""
    touched = [body_of(dofs[i]) for i in np.flatnonzero(np.abs(G_row) > 1e-12)]
    return list(dict.fromkeys(touched))


def link_table(tbm: TBMModel) -> pd.DataFrame:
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
    "reducer": (3.5, 1.55, 2.3),
    "shell": (3.0, -1.4, 0.0),
    "beam": (4.0, -1.4, 0.0),
    "cylinder": (5.0, -1.4, 0.8),
    "gripper": (6.0, -1.4, 0.8),
}


def _graph_positions(model) -> dict[str, tuple[float, float]]:
    groups: dict[str, list] = {}
    for body in model.bodies:
        groups.setdefault(body_group(body.name), []).append(body)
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
def plot_schematic(tbm: TBMModel) -> Figure:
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
        if body_group(body.name) in ("motor", "reducer"):  # coaxial with its pinion
            continue
        color = body_color(body.name)
        size = 9 if body_group(body.name) == "pinion" else 13
        ax_front.plot([x], [y], "o", ms=size, color=color, mec="black", mew=0.6, zorder=3)
        shown_groups.setdefault(body_group(body.name), color)
        az = math.atan2(y, x)
        off = 0.55 if body_group(body.name) == "pinion" else 0.75
        name = body.name.replace("pinion", "P") if body_group(body.name) == "pinion" else body.name
        ax_front.text(x + off * math.cos(az) * (0.7 if body_group(body.name) == "pinion" else 1.0),
                      y + off * math.sin(az) * (0.7 if body_group(body.name) == "pinion" else 1.0),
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
        color = link_group_color(row.group)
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
    for name in sorted(grounded):  # (a set's order changes from process to process)
        x, y = pos[name]
        _draw_ground(ax, x, y)
    for body in model.bodies:
        x, y = pos[body.name]
        ax.add_patch(Circle((x, y), 0.085, fc=body_color(body.name), ec="black", lw=0.6,
                            zorder=3))
        ax.text(x + 0.12, y + 0.06, body.name, fontsize=6.5, ha="left", va="bottom", zorder=4)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    ax.set_xlim(min(xs) - 0.4, max(xs) + 0.9)
    ax.set_ylim(min(ys) - 0.45, max(ys) + 0.3)
    ax.set_aspect("equal")
    counts = links["group"].value_counts()
    handles = [Line2D([], [], color=link_group_color(g), lw=2,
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
