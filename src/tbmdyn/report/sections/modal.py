"""The modal-analysis section: natural frequencies, energy distribution, mode shapes, gear table."""

from __future__ import annotations

import numpy as np
import pandas as pd

from tbmdyn.api import ModalReport
from tbmdyn.report.html import Page, html_table

__all__ = ["N_MODE_SHAPES", "modal_section"]

N_MODE_SHAPES = 6
"""Elastic modes drawn in the mode-shape figure."""


def modal_section(page: Page, report: ModalReport) -> str:
    """Frequency table, energy heat map, mode shapes and the gear frequencies (paper Table 4)."""
    modes = report.modes
    table = modes.table()
    by_class = modes.energy_by_class
    freq_frame = table.join(by_class.add_prefix("energy_"))
    freq_csv = page.csv(freq_frame, "frequencies")
    body_csv = page.csv(modes.energy_by_body, "energy_by_body")
    page.csv(modes.energy_by_dof, "energy_by_dof")
    shapes = pd.DataFrame(modes.shapes, index=pd.Index(modes.dofs, name="dof"),
                          columns=pd.RangeIndex(1, modes.n_modes + 1, name="mode"))
    shapes_csv = page.csv(shapes, "mode_shapes")
    rows, attrs = [], []
    for mode, row in table.iterrows():
        cls = by_class.loc[mode]
        rows.append([str(mode), f"{row.frequency_hz:.2f}", "rigid" if row.rigid else "",
                     row["class"], f"{row.dominant_body} ({row.dominant_fraction:.0%})",
                     *(f"{cls[c]:.0%}" for c in by_class.columns)])
        attrs.append({"data-mode": str(mode), "data-hz": repr(float(row.frequency_hz)),
                      **({"class": "rigid"} if row.rigid else {})})
    n_rigid = int(np.sum(modes.rigid))
    elastic = [i for i in range(modes.n_modes) if not modes.rigid[i]]
    first = modes.frequencies_hz[elastic[0]] if elastic else float("nan")
    heat = page.figure(
        modes.plot("energy"), "energy_heatmap",
        "Kinetic-energy fraction of each body in each mode (each column sums to 1); the "
        "counterpart of the paper's Fig. 10.", "heat map of modal kinetic energy by body",
        [body_csv])
    shapes_fig = page.figure(
        modes.plot("shapes", n=N_MODE_SHAPES), "mode_shapes",
        f"The lowest {min(N_MODE_SHAPES, len(elastic))} elastic modes: each DOF's share of the "
        "mode's kinetic energy, signed by its direction of motion, coloured by motion class.",
        "bar charts of the lowest elastic mode shapes", [shapes_csv])
    gears = report.gears
    gear_csv = page.csv(gears, "gears")
    gear_rows = [[name, str(int(r.teeth)), f"{r.speed_rpm:.2f}", f"{r.rotation_frequency_hz:.3f}",
                  f"{r.mesh_frequency_hz:.2f}"] for name, r in gears.iterrows()]
    return "\n".join([
        f"<p>{modes.n_modes} modes of the {len(modes.dofs)}-DOF model (<code>K φ = ω² M φ</code>, "
        f"mass-normalized): {n_rigid} rigid-body mode{'s' if n_rigid != 1 else ''} at 0 Hz (the "
        f"free drive rotation), the lowest elastic mode at {first:.2f} Hz. The class names the "
        "dominant motion (torsional, lateral, axial, overturning) and the body groups holding "
        "at least 20 % of the kinetic energy.</p>",
        f'<h3 id="frequencies">Natural frequencies</h3><p>[<a href="{freq_csv}">frequencies.csv'
        "</a>; the same values as <code>tbmdyn modal --json</code>]</p>",
        '<div class="scroll tall">',
        html_table(["mode", "f (Hz)", "rigid", "class", "dominant body",
                *(f"{c} energy" for c in by_class.columns)], rows, table_id="frequency-table",
               row_attrs=attrs, numeric=(0, 1, 5, 6, 7, 8)),
        "</div>",
        '<h3 id="energy">Kinetic-energy distribution</h3>', heat,
        '<h3 id="mode-shapes">Mode shapes</h3>', shapes_fig,
        '<h3 id="gear-frequencies">Rotation and mesh frequencies (paper Table 4)</h3>',
        f"<p>At the operating speed {report.campbell.operating_speed_rpm:g} rpm. "
        f'[<a href="{gear_csv}">gears.csv</a>]</p>',
        html_table(["component", "teeth", "speed (rpm)", "rotation (Hz)", "mesh (Hz)"], gear_rows,
               table_id="gear-table", numeric=(1, 2, 3, 4)),
    ])
