"""Figures of a modal analysis (:class:`~tbmdyn.analysis.modal.ModalResult`): the kinetic-energy
heat map (the paper's Fig. 10) and the lowest elastic mode shapes."""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from tbmdyn.model.labels import body_group, body_of, motion_class
from tbmdyn.style import CLASS_COLORS, GREY, HEATMAP_CMAP, OKABE_ITO, styled

if TYPE_CHECKING:
    from tbmdyn.analysis.modal import ModalResult

__all__ = ["plot_energy_heatmap", "plot_mode_shapes"]


@styled
def plot_energy_heatmap(modes: ModalResult, max_modes: int | None = None) -> Figure:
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
    groups = [body_group(b) for b in bodies]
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
def plot_mode_shapes(modes: ModalResult, k: int = 6) -> Figure:
    """The lowest ``k`` elastic modes as bar charts over the DOFs.

    Bar height: the DOF's share of the mode's kinetic energy, signed by the direction of its
    motion in the (mass-normalized) shape; colour: motion class. This is unit-consistent, where
    a raw shape would mix metres and radians.
    """
    elastic = [i for i in range(modes.n_modes) if not modes.rigid[i]][:k]
    dofs = list(modes.dofs)
    energy = modes.energy_by_dof.to_numpy()
    colors = [CLASS_COLORS.get(motion_class(d), GREY) for d in dofs]
    n = max(len(elastic), 1)
    fig = Figure(figsize=(13.0, 1.75 * n + 1.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])
    x = np.arange(len(dofs))
    groups = [body_group(body_of(d)) for d in dofs]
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
