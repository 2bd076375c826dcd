"""The "Loads and life" section: mesh forces and dynamic factors, load sharing over the pinions,
the main bearing's load locus, the parts' lives and the assumptions each depends on."""

from __future__ import annotations

from tbmdyn.analysis.drive_metrics import drive_metrics
from tbmdyn.analysis.figures.loads import plot_bearing_locus, plot_lives, plot_load_sharing, plot_mesh_forces
from tbmdyn.analysis.life.parts import part_lives
from tbmdyn.analysis.response_data import ResponseResult
from tbmdyn.machine.schema import Machine
from tbmdyn.report.html import Page, frame_table, unavailable
from tbmdyn.report.time_part import REPORT_LINKS

__all__ = ["REPORT_LINKS", "loads_section"]


def loads_section(page: Page, sim: ResponseResult | None, reason: str, machine: Machine) -> str:
    """The section of ``sim`` (a response with :data:`REPORT_LINKS`); ``None``: why it is missing."""
    if sim is None or sim.links is None:
        return unavailable(reason or "the time response saved no internal loads")
    drive = drive_metrics(sim, machine)
    lives = part_lives(sim, machine)
    links_csv = page.csv(sim.links.frame(sim.time), "link_loads", float_format="%.6e")
    drive_csv = page.csv(drive.to_pandas(), "drive_metrics")
    life_frame = lives.to_pandas()
    life_csv = page.csv(life_frame, "part_lives")
    warn = "".join(f"<li>{w}</li>" for w in drive.warnings)
    parts = [
        "<p>Internal loads of the time response (every link's force <code>k(t) g·x + c g·v</code>, "
        "docs/model.md §13), their dynamic factors, the load sharing over the pinions, and the fatigue "
        "life of the parts at this operation and geology (Miner's rule).</p>",
        '<h3 id="mesh-forces">Mesh forces and dynamic factors</h3>',
        page.figure(plot_mesh_forces(sim, drive), "mesh_forces",
                    "Mesh force of every pinion along its line of action (kN); dashed: mean. "
                    "K_v = max / mean over every step after the transient.", "mesh force histories",
                    [links_csv]),
        f'<ul class="warning">{warn}</ul>' if warn else "<p>No mesh loses contact (no force reaches zero).</p>",
        '<h3 id="load-sharing">Load sharing over the pinions</h3>',
        page.figure(plot_load_sharing(drive), "load_sharing",
                    "Mean share of each pinion against an even share, with the range of its force.",
                    "load sharing over the pinions", [drive_csv]),
        '<div class="scroll">', frame_table(drive.to_pandas(), "drive-table"), "</div>",
        '<h3 id="bearing-locus">Main bearing loads</h3>',
        page.figure(plot_bearing_locus(sim), "bearing_locus",
                    "Radial load locus of the main bearing (kN) and its axial load against the tilting "
                    "moment.", "main bearing load locus", [links_csv]),
        '<h3 id="part-lives">Lives of the parts</h3>',
        page.figure(plot_lives(lives), "part_lives", "Fatigue life of each part in hours of boring (grey: no "
                    "damage in this record).", "part lives", [life_csv]),
        "<p>Each life depends on the machine-file values in its <i>assumptions</i> column; the paper gives "
        "none of them (<code>tbmdyn params</code>, section <code>life</code>, shows their provenance).</p>",
        '<div class="scroll">', frame_table(life_frame, "life-table"), "</div>",
    ]
    return "\n".join(parts)
