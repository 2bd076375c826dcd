"""The resonance section: the Campbell diagram and the speeds to avoid."""

from __future__ import annotations

from tbmdyn.api import ModalReport
from tbmdyn.report.html import Page, escape, html_table

__all__ = ["resonance_section"]


def resonance_section(page: Page, report: ModalReport) -> str:
    """The Campbell diagram, the speeds to avoid and the operating-point verdict."""
    camp = report.campbell
    lines_csv = page.csv(camp.order_lines(), "campbell_orders")
    cross_csv = page.csv(camp.to_frame(), "crossings", index=False)
    fig = page.figure(
        camp.plot(), "campbell",
        "Campbell diagram: excitation orders (1× rotation, cutter passing, gear mesh and its "
        "second harmonic) against the natural frequencies; circles mark crossings, shading the "
        f"speeds within ±{camp.margin:.0%} of a crossing, dashed the operating speed.",
        "Campbell diagram", [lines_csv, cross_csv])
    lo, hi = camp.speed_range_rpm
    speeds = camp.speeds_to_avoid_rpm
    items = "".join(f"<li>{s:.2f} rpm</li>" for s in speeds) or "<li>none</li>"
    warn = camp.operating_point_warnings()
    verdict = (f'<p class="warning">The operating speed {camp.operating_speed_rpm:g} rpm lies '
               "inside an avoidance band: " + ", ".join(
                   f"{escape(c.order)} near mode {c.mode} ({c.frequency_hz:.2f} Hz)" for c in warn)
               + ".</p>") if warn else (
        f"<p>The operating speed {camp.operating_speed_rpm:g} rpm is clear of all bands.</p>")
    rows = [[f"{c.speed_rpm:.2f}", c.order, str(c.mode), f"{c.frequency_hz:.2f}",
             f"{c.band_rpm[0]:.2f}–{c.band_rpm[1]:.2f}"] for c in camp.crossings]
    return "\n".join([
        fig,
        f"<h3 id=\"speeds-to-avoid\">Speeds to avoid in {lo:g}–{hi:g} rpm</h3>",
        f"<p>Where an excitation order comes within {camp.margin:.0%} of an elastic natural "
        "frequency (critical speed = 60 f / order):</p>",
        f'<ul id="speeds-to-avoid-list" class="inline">{items}</ul>', verdict,
        html_table(["speed (rpm)", "order", "mode", "f (Hz)", "avoid (rpm)"], rows,
               table_id="crossings-table", numeric=(0, 2, 3)) if rows else "",
    ])
