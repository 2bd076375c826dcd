"""Figures of the paper's four studies (the counterparts of its Figs. 11-15).

Each takes a study's per-value summary (the mean and spread over load seeds of each metric,
indexed by the varied value) and the base machine, and returns a matplotlib Figure: mm, mrad, rpm
and % on the axes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from tbmdyn.machine.schema import Machine
from tbmdyn.studies.tables import ENGINEERING_SPEEDS_RPM, LAYOUTS, TABLE5, TABLE6
from tbmdyn.style import OKABE_ITO

__all__ = ["layout_figure", "mass_figure", "shaft_figure", "speed_figure"]


def _mean_std(summary: pd.DataFrame, metric: str, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """A metric's mean and its spread over load seeds (0 with one seed), times ``scale``."""
    return (summary["mean"][metric].to_numpy(float) * scale,
            summary["std"][metric].fillna(0.0).to_numpy(float) * scale)


def _errorbar(ax, x, summary: pd.DataFrame, metric: str, scale: float, label: str, color: str,
              marker: str = "o", ls: str = "-") -> None:
    y, e = _mean_std(summary, metric, scale)
    ax.errorbar(x, y, yerr=e, color=color, marker=marker, ms=3.5, lw=1.1, ls=ls, capsize=2, label=label)


def _figure(nrows: int = 1, ncols: int = 2, size: tuple[float, float] = (10.0, 3.8)):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes.ravel()


def _mass_panel(ax, x: np.ndarray, rows: np.ndarray, summary: pd.DataFrame, body: str,
                colors: tuple[str, str], optimum: tuple[float, str, str]) -> None:
    """Amplitude (half p-p) and RMS of ``body``'s axial displacement against ``x``; Table 5 rows ringed."""
    _errorbar(ax, x, summary, f"p2p:{body}.z", 0.5e3, "amplitude (half p-p), axial", colors[0])
    _errorbar(ax, x, summary, f"rms:{body}.z", 1e3, "RMS, axial", colors[1], marker="s", ls="--")
    ax.plot(x[rows], summary["mean"][f"p2p:{body}.z"].to_numpy()[rows] * 0.5e3, "o", mfc="none",
            mec=OKABE_ITO["black"], ms=8, label="Table 5 rows")
    at, label, color = optimum
    ax.axvline(at, color=color, ls=":", lw=1.2, label=label)
    ax.legend(loc="best")


def mass_figure(summary: pd.DataFrame, machine: Machine) -> Figure:
    """The mass study's figure from its per-value summary (means and spreads over load seeds)."""
    c = OKABE_ITO
    fig, (ax1, ax2) = _figure()
    pct = np.asarray(summary.index, float)
    table5 = np.isin(pct, [r[0] for r in TABLE5])
    _mass_panel(ax1, (100.0 - pct) / 4, table5, summary, "split*", (c["blue"], c["sky"]),
                (13.0, "paper's optimum 13 %", c["vermillion"]))
    ax1.set(xlabel="mass of each split (% of the 64 000 kg cutterhead)", ylabel="split displacement (mm)",
            title="(a) splits (largest of four)")
    _mass_panel(ax2, pct, table5, summary, "center", (c["vermillion"], c["orange"]),
                (53.0, "paper's optimum 53 %", c["blue"]))
    ax2.set(xlabel="center block mass (% of the 64 000 kg cutterhead)", ylabel="center block displacement (mm)",
            title="(b) center block")
    fig.suptitle("Cutterhead mass ratio and vibration amplitude (counterpart of the paper's Fig. 11)")
    return fig


def speed_figure(summary: pd.DataFrame, machine: Machine) -> Figure:
    """The speed study's figure from its per-value summary (means and spreads over load seeds)."""
    c = OKABE_ITO
    fig, (ax1, ax2) = _figure()
    speed = np.asarray(summary.index, float)
    eng = np.isin(speed, ENGINEERING_SPEEDS_RPM)
    try:
        from tbmdyn import api

        avoid = api.modal(machine).campbell.speeds_to_avoid_rpm
    except Exception:  # the figure does without the resonance marks
        avoid = []
    for ax, metric, scale, label, color, unit in (
            (ax1, "radial-rms:center", 1e3, "radial RMS", c["blue"], "mm"),
            (ax2, "rms:center.rz", 1e3, "torsional RMS (rz)", c["vermillion"], "mrad")):
        _errorbar(ax, speed, summary, metric, scale, label, color)
        ax.plot(speed[eng], summary["mean"][metric].to_numpy()[eng] * scale, "D", mfc="none", mec=c["black"],
                ms=7, label="engineering speeds")
        for i, s in enumerate(avoid):
            ax.axvline(s, color="#999999", lw=0.7, ls="--", label="our speeds to avoid" if i == 0 else None)
        ax.set_xlabel("cutterhead speed (rpm)")
        ax.set_ylabel(f"center block {label} ({unit})")
    ax1.axvspan(3.0, 4.0, color=c["sky"], alpha=0.2, label="paper: radial peak 3-4 rpm")
    ax2.axvline(2.2, color=c["green"], lw=1.2, ls=":", label="paper: least torsional RMS 2.2 rpm")
    ax1.set_title("(a) radial vibration")
    ax2.set_title("(b) torsional vibration")
    for ax in (ax1, ax2):
        ax.legend(loc="best")
    fig.suptitle("Cutterhead speed and vibration RMS (counterpart of the paper's Fig. 12)")
    return fig


def _bars(ax, summary: pd.DataFrame, metrics: Sequence[tuple[str, str]], scale: float, colors: Sequence[str],
          labels: Sequence[str]) -> None:
    x = np.arange(len(summary.index))
    w = 0.8 / len(metrics)
    for i, (metric, name) in enumerate(metrics):
        y, e = _mean_std(summary, metric, scale)
        ax.bar(x + (i - (len(metrics) - 1) / 2) * w, y, w * 0.92, yerr=e, capsize=2, color=colors[i], label=name)
    ax.set_xticks(x, labels)


def layout_figure(summary: pd.DataFrame, machine: Machine) -> Figure:
    """The layout study's figure from its per-value summary (means and spreads over load seeds)."""
    c = OKABE_ITO
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12.0, 3.8), layout="constrained")
    gs = fig.add_gridspec(1, 3, width_ratios=[1.0, 1.4, 1.4])
    axp = fig.add_subplot(gs[0], projection="polar")
    colors = [c["blue"], c["vermillion"], c["green"]]
    for i, (name, az) in enumerate(LAYOUTS.items()):
        th = np.radians(az)
        axp.plot(th, np.full(len(th), 1.0 + 0.25 * i), "o", color=colors[i], ms=5, label=name)
    axp.set_rticks([])
    axp.set_title("pinion azimuths (deg)")
    axp.legend(loc="upper center", bbox_to_anchor=(0.5, -0.05), ncol=3)
    ax1 = fig.add_subplot(gs[1])
    ax2 = fig.add_subplot(gs[2])
    names = list(summary.index)
    _bars(ax1, summary, [("radial-rms:center", "center block RMS"), ("radial-max:center", "center block max"),
                         ("radial-rms:ring", "ring gear RMS")], 1e3, [c["blue"], c["sky"], c["orange"]], names)
    ax1.set_ylabel("radial vibration (mm)")
    ax1.set_title("(a) radial")
    _bars(ax2, summary, [("rms:center.rz", "center block RMS"), ("p2p:center.rz", "center block p-p")], 1e3,
          [c["vermillion"], c["purple"]], names)
    ax2.set_ylabel("torsional vibration (mrad)")
    ax2.set_title("(b) torsional")
    for ax in (ax1, ax2):
        ax.set_xlabel("gear layout")
        ax.legend(loc="best")
    fig.suptitle("Gear layout and cutterhead vibration (counterpart of the paper's Figs. 13-14)")
    return fig


def shaft_figure(summary: pd.DataFrame, machine: Machine) -> Figure:
    """The shaft study's figure from its per-value summary (means and spreads over load seeds)."""
    c = OKABE_ITO
    fig, (ax1, ax2) = _figure()
    names = [f"{n}\n{k:.3g} N·m/rad" for n, _, k in TABLE6]
    _bars(ax1, summary, [("radial-rms:pinion*", "radial vibration RMS"),
                         ("p2p:pinion*.[hv]", "radial vibration p-p (h, v)"),
                         ("summary:pinion*.radial:max_abs", "max radial displacement")], 1e3,
          [c["blue"], c["sky"], c["orange"]], names)
    ax1.axhline(0.035, color=c["vermillion"], ls=":", lw=1.2, label="paper: solid short <= 0.035 mm")
    ax1.set_ylabel("pinion displacement (mm, largest of 8)")
    ax1.set_title("(a) gear radial vibration")
    _bars(ax2, summary, [("rms:motor*.rz-pinion*.rz", "shaft twist RMS"),
                         ("p2p:motor*.rz-pinion*.rz", "shaft twist p-p")], 1e3, [c["purple"], c["vermillion"]], names)
    ax2.set_ylabel("motor - pinion twist (mrad, largest of 8)")
    ax2.set_title("(b) torsion across the motor shaft")
    for ax in (ax1, ax2):
        ax.set_xlabel("motor connection shaft (Table 6)")
        ax.legend(loc="best")
    fig.suptitle("Motor connection shaft and gear vibration (counterpart of the paper's Fig. 15)")
    return fig
