"""The figure of one operating event (docs/model.md §16): mesh forces, motor-shaft torques and main
bearing loads over the run, and the flank state of every mesh."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from tbmdyn.analysis.figures.common import decimate
from tbmdyn.style import CYCLE, GREY, styled

if TYPE_CHECKING:
    from tbmdyn.analysis.nonlinear.scenario import EventResult

__all__ = ["plot_event"]


@styled
def plot_event(run: EventResult) -> Figure:
    """Four panels over time: every mesh force (kN, negative on the back flank), every motor-shaft
    torque (kN*m), the main bearing's radial (kN) and axial (MN) load, and each mesh's flank state
    (drive / free / back, one row per mesh); the static values dashed."""
    res = run.result
    t = res.time
    fig = Figure(figsize=(12.0, 9.0), layout="constrained")
    ax_m, ax_s, ax_b, ax_c = fig.subplots(4, 1, sharex=True, height_ratios=[3, 2, 2, 2])
    m = res.mesh_force.shape[1]
    for j in range(m):
        color = CYCLE[j % len(CYCLE)]
        ax_m.plot(*decimate(t, res.mesh_force[:, j] * 1e-3), lw=0.6, color=color, label=f"mesh{j + 1}")
        ax_m.axhline(run.static_mesh_force[j] * 1e-3, color=color, lw=0.6, ls="--")
    ax_m.axhline(0.0, color="black", lw=0.6)
    ax_m.set_ylabel("mesh force (kN)")
    ax_m.legend(ncols=min(m, 8), fontsize="small", loc="upper right")
    ax_m.set_title(run.label, loc="left", fontsize="medium")
    shaft = run.shaft_torque()
    for j in range(shaft.shape[1]):
        ax_s.plot(*decimate(t, shaft[:, j] * 1e-3), lw=0.6, color=CYCLE[j % len(CYCLE)])
    ax_s.axhline(float(np.abs(shaft[0]).max()) * 1e-3, color=GREY, lw=0.8, ls="--")
    ax_s.set_ylabel("shaft torque (kN*m)")
    radial, axial = run.bearing_loads()
    ax_b.plot(*decimate(t, radial * 1e-3), lw=0.7, color=CYCLE[0], label="radial (kN)")
    ax_b.set_ylabel("bearing radial (kN)", color=CYCLE[0])
    ax_a = ax_b.twinx()
    ax_a.plot(*decimate(t, np.abs(axial) * 1e-6), lw=0.7, color=CYCLE[1], label="axial (MN)")
    ax_a.set_ylabel("bearing axial (MN)", color=CYCLE[1])
    for j in range(m):  # the state as a step line per mesh: drive at j + 0.3, free at j, back at j - 0.3
        ax_c.step(t, j + 1 + 0.3 * res.contact[:, j], where="post", lw=0.7, color=CYCLE[j % len(CYCLE)])
    ax_c.set_yticks(np.arange(1, m + 1), [f"mesh{j + 1}" for j in range(m)], fontsize="small")
    ax_c.set_ylabel("flank (up: drive, mid: free, down: back)")
    ax_c.set_xlabel("time (s)")
    return fig
