"""Against the paper: every number the paper reports (docs/model.md §12) beside ours, with a
verdict (agree, differ, n/a) and the reason."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

from tbmdyn.analysis.resonance import gear_frequency_table
from tbmdyn.analysis.response import ResponseResult
from tbmdyn.api import ModalReport
from tbmdyn.model.labels import body_group, direction_of, dof_label, is_rotation
from tbmdyn.model.tbm import TBMModel
from tbmdyn.report.html import Page, escape, html_table

__all__ = ["FREQUENCY_TOLERANCE", "RANGE_TOLERANCE", "VALUE_TOLERANCE", "center_axial_reason", "frequency_reasons",
           "paper_comparison", "paper_section"]

PAPER_FREQUENCIES_HZ = (8.8, 32.0, 36.0, 46.0, 48.0)
PAPER_FREQUENCY_KINDS = ("gears", "gears", "other", "other", "other")
"""The mode class of each Table 3 row (docs/model.md §12): low modes of gears and ring, other modes."""
PAPER_SPEED_RPM = 6.26
PAPER_MESH_HZ = 18.2
PAPER_PINION_RPM = 77.8
FREQUENCY_TOLERANCE = 0.10
"""A paper frequency agrees when our nearest elastic mode is within 10 %."""
VALUE_TOLERANCE = 0.25
"""A single displacement value agrees within 25 % (the paper's values are read off its plots)."""
RANGE_TOLERANCE = 0.10
"""A displacement range agrees when ours lies inside the paper's, its ends widened by 10 %."""

Column = Callable[[str], np.ndarray]
"""A DOF's displacement after the start-up transient, by label."""


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("agree" if ok else "differ")


def _global_xy(tbm: TBMModel, column: Column, body: str) -> tuple[np.ndarray, np.ndarray]:
    """X and Y displacement of a body's reference point from its translational DOFs."""
    x = y = 0.0
    for d in tbm.model.body(body).dofs:
        if d.kind != "translation":
            continue
        q = column(dof_label(body, d.name))
        x += q * d.direction[0]
        y += q * d.direction[1]
    return x, y


def paper_comparison(report: ModalReport, sim: ResponseResult | None = None, time_reason: str = ""
                     ) -> pd.DataFrame:
    """Every number of docs/model.md §12 beside ours: quantity, paper, ours, agreement, reason.

    The displacement rows need the time response ``sim``; without it they are ``n/a`` and say
    ``time_reason``. The displacements are taken after ``sim``'s default start-up transient.
    """
    modes, tbm = report.modes, report.tbm
    freqs = modes.frequencies_hz
    rows: list[dict[str, str]] = []

    def add(quantity, paper, ours, ok, reason):
        rows.append({"quantity": quantity, "paper": paper, "ours": ours,
                     "agreement": _verdict(ok), "reason": reason})

    n = len(modes.dofs)
    add("degrees of freedom", "64", str(n), n == 64,
        "same bodies and DOFs as the paper (docs/model.md §2)" if n == 64 else
        "this machine has a different number of splits, pinions or cylinders")
    add("ω₁ (first mode)", "0 Hz, rigid", f"{freqs[0]:.2f} Hz" + (", rigid" if modes.rigid[0]
                                                                    else ""),
        bool(modes.rigid[0]),
        "the torsional chain motors–pinions–ring–cutterhead is free (docs/model.md §7)")
    for row in frequency_reasons(report):
        add(row["quantity"], row["paper"], row["ours"], row["ok"], row["reason"])
    paper_gears = gear_frequency_table(tbm.machine, PAPER_SPEED_RPM)
    mesh = float(paper_gears.loc["ring gear", "mesh_frequency_hz"])
    pinion = float(paper_gears.loc["pinion", "speed_rpm"])
    z_g, z_p = int(paper_gears.loc["ring gear", "teeth"]), int(paper_gears.loc["pinion", "teeth"])
    add(f"mesh frequency at {PAPER_SPEED_RPM:g} rpm", f"{PAPER_MESH_HZ:g} Hz", f"{mesh:.2f} Hz",
        abs(mesh - PAPER_MESH_HZ) <= 0.05 + 1e-9,
        f"Z_g·n/60 with Z_g = {z_g} [T4]; the paper rounds to 0.1 Hz")
    add(f"pinion speed at {PAPER_SPEED_RPM:g} rpm", f"{PAPER_PINION_RPM:g} rpm",
        f"{pinion:.2f} rpm", abs(pinion - PAPER_PINION_RPM) <= 0.05 + 1e-9,
        f"n·Z_g/Z_p = n·{z_g}/{z_p} [T1, T4]")

    disp_rows = [
        ("center block axial displacement", "0.85 mm (the largest)"),
        ("largest displacement of all bodies", "center block axial"),
        ("center block Y / X (longitudinal / transverse)", "≈ 2–3"),
        ("ring gear axial / radial", "≈ 10 (an order of magnitude)"),
        ("pinion transverse (X)", "0.010–0.028 mm"),
        ("pinion longitudinal (Y)", "0.012–0.032 mm"),
        ("support shell axial", "0.006–0.014 mm"),
        ("main beam axial", "0.02–0.045 mm"),
    ]
    if sim is None:
        for q, p in disp_rows:
            add(q, p, "—", None, time_reason or "time response unavailable")
        return pd.DataFrame(rows)
    window = sim.window()

    def column(label: str) -> np.ndarray:
        return sim.displacement[window, sim.index(label)]

    skipped = float(sim.time[window][0] - sim.time[0])
    measure = f"max |x| (static + vibration) after the first {skipped:g} s"
    try:
        thrust = float(np.mean(sim.loads[window, 0]))
        _displacement_rows(add, tbm, column, disp_rows, measure, thrust)
    except (KeyError, ValueError) as exc:
        rows[:] = [r for r in rows if r["quantity"] not in dict(disp_rows)]
        for q, p in disp_rows:
            add(q, p, "—", None, f"cannot compare: {exc}")
    return pd.DataFrame(rows)


def frequency_reasons(report: ModalReport, top: int = 2) -> list[dict]:
    """The Table 3 rows, each with its mode and the computed reason (docs/model.md §12).

    Each paper frequency gets one mode of its class (gears and ring: most kinetic energy in the
    motors, pinions and ring gear; other: the rest), never one mode for two rows, by the smallest
    total ``|ln(f / f_paper)|``. The reason names the kinds of link holding most of the mode's
    strain energy and the parameters with the largest ``|d ln f / d ln p|`` (central differences,
    modes followed by MAC; kept between reports like the Table 3 fit,
    :func:`~tbmdyn.report.table3_cache.cached_sensitivity`). Each dict: quantity, paper, ours, ok,
    reason, mode (0-based), links (Series of shares), sensitivity (Series of d ln f / d ln p).
    """
    from tbmdyn.analysis.sensitivity import pair_rows, strain_energy_shares
    from tbmdyn.report.table3_cache import cached_sensitivity

    modes, tbm = report.modes, report.tbm
    freqs = modes.frequencies_hz
    targets = list(zip(PAPER_FREQUENCIES_HZ, PAPER_FREQUENCY_KINDS, strict=True))
    paired = pair_rows(modes, targets)
    shares = strain_energy_shares(modes, tbm.matrices)
    sens = cached_sensitivity(tbm.machine, len(freqs))
    out = []
    for (f_paper, kind), k in zip(targets, paired, strict=True):
        what = "gears and ring (low)" if kind == "gears" else "other modes"
        if k < 0:
            out.append({"quantity": f"natural frequency, {what}", "paper": f"{f_paper:g} Hz", "ours": "—",
                        "ok": None, "reason": "no elastic mode of this class left", "mode": k})
            continue
        rel = (freqs[k] - f_paper) / f_paper
        links = shares.iloc[k].sort_values(ascending=False)
        s_k = sens.iloc[k]
        s_k = s_k.reindex(s_k.abs().sort_values(ascending=False).index)
        link_text = ", ".join(f"{name} {v:.0%}" for name, v in links.head(top).items())
        par_text = ", ".join(f"{name} {v:+.2f}" for name, v in s_k.head(top).items())
        reason = (f"{rel:+.0%}; strain energy in {link_text}; largest d ln f/d ln p: {par_text}")
        if kind == "gears" and abs(f_paper - 8.8) < 1e-9:
            reason += "; drive.motor_inertia is calibrated to this frequency (docs/model.md §2)"
        out.append({"quantity": f"natural frequency, {what}", "paper": f"{f_paper:g} Hz",
                    "ours": f"{freqs[k]:.2f} Hz (mode {k + 1}: {modes.classes[k]})",
                    "ok": abs(rel) <= FREQUENCY_TOLERANCE, "reason": reason, "mode": k, "links": links,
                    "sensitivity": s_k})
    return out


def center_axial_reason(tbm: TBMModel, mean_thrust: float, target_m: float = 0.85e-3, top: int = 3) -> str:
    """Why the center block's axial displacement is what it is: the static compliance of
    ``center.z``, the links sharing it, and the thrust the paper's 0.85 mm would need."""
    from tbmdyn.analysis.response import speed_loop_matrices
    from tbmdyn.analysis.sensitivity import compliance_shares

    _, K = speed_loop_matrices(tbm)
    compliance, shares = compliance_shares(tbm.matrices, K, "center.z")
    parts = ", ".join(f"{name} {v:.0%}" for name, v in shares.head(top).items())
    return (f"static center.z = F_L x {compliance:.3g} m/N (compliance: {parts}); the paper's 0.85 mm needs "
            f"F_L = {target_m / compliance / 1e6:.1f} MN, the mean thrust here is {mean_thrust / 1e6:.1f} MN")


def _displacement_rows(add: Callable[..., None], tbm: TBMModel, column: Column,
                       disp_rows: Sequence[tuple[str, str]], measure: str, thrust: float) -> None:
    mm = 1e3

    def peak(label: str) -> float:
        return float(np.max(np.abs(column(label))))

    def amp(label: str) -> float:
        x = column(label)
        return 0.5 * float(np.max(x) - np.min(x))

    def both(label: str) -> str:
        return f"{peak(label) * mm:.4f} mm (vibration ½p2p {amp(label) * mm:.4f} mm)"

    def in_range(values: Sequence[float], lo: float, hi: float) -> bool:
        return (min(values) >= lo * (1 - RANGE_TOLERANCE)
                and max(values) <= hi * (1 + RANGE_TOLERANCE))

    cz = peak("center.z") * mm
    add(disp_rows[0][0], disp_rows[0][1], both("center.z"),
        abs(cz - 0.85) / 0.85 <= VALUE_TOLERANCE,
        f"{measure}; agree within {VALUE_TOLERANCE:.0%}; " + center_axial_reason(tbm, thrust))
    # split tangential DOFs carry the drive's rigid-rotation excursion a_L*rz: not vibration
    candidates = [d for d in tbm.dofs if not is_rotation(d) and direction_of(d) != "tau"]
    biggest = max(candidates, key=peak)
    add(disp_rows[1][0], disp_rows[1][1], f"{biggest} ({peak(biggest) * mm:.3f} mm)",
        biggest == "center.z",
        "largest max |x| over the translational DOFs (split tangential DOFs left out: they "
        "carry the drive rotation a_L·rz)")
    x, y = _global_xy(tbm, column, "center")
    ratio = float(np.max(np.abs(y)) / max(np.max(np.abs(x)), 1e-300))
    add(disp_rows[2][0], disp_rows[2][1], f"{ratio:.2f}",
        2.0 * (1 - RANGE_TOLERANCE) <= ratio <= 3.0 * (1 + RANGE_TOLERANCE),
        f"max |Y| / max |X| of the center block; agree inside 2–3 ±{RANGE_TOLERANCE:.0%}; "
        "depends on the [assumed] soft-over-hard face and cutter layout")
    rx, ry = _global_xy(tbm, column, "ring")
    radial = float(np.max(np.hypot(rx, ry)))
    ring_ratio = peak("ring.z") / max(radial, 1e-300)
    add(disp_rows[3][0], disp_rows[3][1], f"{ring_ratio:.1f}", 5.0 <= ring_ratio <= 20.0,
        "max |z| / max radial displacement of the ring gear; agree within 5–20")
    pinions = [b.name for b in tbm.model.bodies if body_group(b.name) == "pinion"]
    px = [float(np.max(np.abs(_global_xy(tbm, column, p)[0]))) * mm for p in pinions]
    py = [float(np.max(np.abs(_global_xy(tbm, column, p)[1]))) * mm for p in pinions]
    for row, values, (lo, hi) in ((disp_rows[4], px, (0.010, 0.028)),
                                  (disp_rows[5], py, (0.012, 0.032))):
        add(row[0], row[1],
            f"{min(values):.4f}–{max(values):.4f} mm" if values else "—",
            in_range(values, lo, hi) if values else None,
            f"range over the {len(values)} pinions of {measure}, h/v projected on X/Y; agree "
            f"when inside the paper's range ±{RANGE_TOLERANCE:.0%}; the mesh stiffness is "
            "[assumed]")
    for row, label, (lo, hi) in ((disp_rows[6], "shell.z", (0.006, 0.014)),
                                 (disp_rows[7], "beam.z", (0.02, 0.045))):
        v = peak(label) * mm
        add(row[0], row[1], both(label), in_range([v], lo, hi),
            f"{measure}; agree when inside the paper's range ±{RANGE_TOLERANCE:.0%}; mostly the "
            "static deflection under the thrust, set by the propulsion stiffnesses (partly "
            "[assumed])")


def paper_section(page: Page, frame: pd.DataFrame) -> str:
    """The comparison table of :func:`paper_comparison` ``frame``, with its CSV."""
    csv = page.csv(frame, "paper_comparison", index=False)
    rows = []
    for r in frame.itertuples(index=False):
        rows.append([escape(r.quantity), escape(r.paper), escape(r.ours),
                     f'<span class="{escape(r.agreement).replace("/", "")}">{escape(r.agreement)}</span>',
                     escape(r.reason)])
    n_agree = int((frame["agreement"] == "agree").sum())
    n_differ = int((frame["agreement"] == "differ").sum())
    return "\n".join([
        f"<p>Every result the paper reports (docs/model.md §12) beside ours: {n_agree} agree, "
        f"{n_differ} differ. The paper's parameters are incomplete, so this is a comparison with "
        "reasons, not a target the model was tuned to (only the motor inertia is calibrated, "
        f'to the 8.8 Hz modes). [<a href="{csv}">paper_comparison.csv</a>]</p>',
        html_table(["quantity", "paper", "ours", "agreement", "reason"], rows,
               table_id="paper-table", raw=True),
    ])
