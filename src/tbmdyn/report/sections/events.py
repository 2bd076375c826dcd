"""The "Events" section (``tbmdyn report --event SPEC``): the nonlinear response with backlash
through each operating event (docs/model.md §16), one figure per scenario run and the table of
their peak loads."""

from __future__ import annotations

from collections.abc import Sequence

from tbmdyn.analysis.nonlinear.scenario import EventResult
from tbmdyn.analysis.nonlinear.summary import event_table
from tbmdyn.report.html import Page, escape, frame_table

__all__ = ["events_section"]


def events_section(page: Page, runs: Sequence[EventResult]) -> str:
    """The section of ``runs`` (one :class:`EventResult` per scenario): the summary table (also
    ``data/events.csv``) and each run's figure with its histories (``data/event_N.csv``)."""
    table = event_table([r.summary() for r in runs])
    table_csv = page.csv(table, "events")
    parts = [
        "<p>The nonlinear time response with gear backlash (contact loss, back-flank impacts) through the "
        "steady cutting loads and each operating event (docs/model.md §16). Dynamic factor: the largest mesh "
        "force over the static mesh force. A start-up or an emergency stop changes the speed: the motion is "
        "measured from the reference rotation, the mesh wave and the cutting loads follow its angle.</p>",
        '<div class="scroll">', frame_table(table, "events-table", index_name="event"), "</div>",
        f'<p class="links">[<a href="{escape(table_csv)}">events.csv</a>]</p>',
    ]
    for k, run in enumerate(runs, start=1):
        data = page.csv(run.to_pandas(), f"event_{k}", float_format="%.6e")
        parts.append(f'<h3 id="event-{k}">{escape(run.label)}</h3>')
        parts.append(page.figure(run.plot(), f"event_{k}",
                                 f"{escape(run.label)}: mesh forces (static dashed), motor-shaft torques, main "
                                 "bearing loads and each mesh's flank state over the run "
                                 f"(dt {run.dt:g} s, backlash {run.backlash * 1e3:g} mm).",
                                 f"event {k} histories", [data]))
    return "\n".join(parts)
