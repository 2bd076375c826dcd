"""The table of event runs (the closing-note figures, docs/model.md §16): one row per scenario run
from :meth:`tbmdyn.analysis.nonlinear.scenario.EventResult.summary`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pandas as pd

__all__ = ["EVENT_COLUMNS", "event_table"]

EVENT_COLUMNS = {
    "peak_mesh_force_kn": "peak mesh force (kN)",
    "dynamic_factor": "dynamic factor",
    "contact_lost": "contact lost",
    "first_contact_loss_s": "first contact loss (s)",
    "back_impacts": "back-flank impacts",
    "peak_bearing_radial_kn": "peak bearing radial (kN)",
    "peak_bearing_axial_mn": "peak bearing axial (MN)",
    "peak_shaft_torque_knm": "peak shaft torque (kN*m)",
    "static_shaft_torque_knm": "static shaft torque (kN*m)",
}
"""The table's columns and their headings."""


def event_table(summaries: Sequence[dict[str, Any]]) -> pd.DataFrame:
    """One row per run (indexed by the scenario as used): the largest mesh force and its dynamic
    factor (peak / static mesh force), whether and when a mesh first lost contact, the back-flank
    impacts over all meshes, and the peak main-bearing loads and motor-shaft torque.

    Examples
    --------
    >>> row = {"event": "steady", "peak_mesh_force_n": 3.0e5, "dynamic_factor": 1.25, "contact_lost": False,
    ...        "first_contact_loss_s": None, "meshes": [{"back_impacts": 0}], "peak_bearing_radial_n": 6e5,
    ...        "peak_bearing_axial_n": 1.1e7, "peak_shaft_torque_nm": 4.0e4, "static_shaft_torque_nm": 3.5e4}
    >>> float(event_table([row]).loc["steady", "peak mesh force (kN)"])
    300.0
    """
    rows = []
    for s in summaries:
        rows.append({
            "event": s["event"], "peak_mesh_force_kn": s["peak_mesh_force_n"] / 1e3,
            "dynamic_factor": s["dynamic_factor"], "contact_lost": s["contact_lost"],
            "first_contact_loss_s": s["first_contact_loss_s"],
            "back_impacts": sum(int(m["back_impacts"]) for m in s["meshes"]),
            "peak_bearing_radial_kn": s["peak_bearing_radial_n"] / 1e3,
            "peak_bearing_axial_mn": s["peak_bearing_axial_n"] / 1e6,
            "peak_shaft_torque_knm": s["peak_shaft_torque_nm"] / 1e3,
            "static_shaft_torque_knm": s["static_shaft_torque_nm"] / 1e3})
    frame = pd.DataFrame(rows, columns=["event", *EVENT_COLUMNS]).set_index("event")
    loss = frame["first_contact_loss_s"].astype(object)  # None (shown as a dash) where kept
    frame["first_contact_loss_s"] = loss.where(frame["contact_lost"].astype(bool), None)
    return frame.rename(columns=EVENT_COLUMNS)
