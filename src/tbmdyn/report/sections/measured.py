"""The "Measured against the model" section (``tbmdyn compare``): the record's checks, the
stabilisation diagram, the identified modes beside the model's, the MAC matrix, the spectra
overlay and, after ``tbmdyn calibrate --measured``, the updated parameters."""

from __future__ import annotations

import math

import pandas as pd

from tbmdyn.analysis.calibrate import Calibration
from tbmdyn.analysis.figures.oma import spectra_figure
from tbmdyn.analysis.measured import MeasuredComparison
from tbmdyn.analysis.observability import status_with_reason
from tbmdyn.report.html import Page, escape, fmt, html_table

__all__ = ["measured_section"]


def _num(v: float, spec: str) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def measured_section(page: Page, mc: MeasuredComparison, calibration: Calibration | None = None) -> str:
    """The section's HTML; figures and CSV files go into ``page``."""
    rec, ident, cmp_ = mc.record, mc.identification, mc.comparison
    parts = [f"<p>Record <code>{escape(rec.source)}</code>: {len(rec.channels)} channels at "
             f"{rec.sample_rate:g} Hz, {rec.duration:.1f} s; identified on samples {mc.segment.start}–"
             f"{mc.segment.stop} in {ident.settings.band_hz[0]:g}–{ident.settings.band_hz[1]:g} Hz "
             "(SSI-cov, strid; cross-checked by frequency-domain decomposition).</p>"]
    findings = "".join(f"<li>{escape(f)}</li>" for f in rec.findings) or "<li>no gaps, no clipping</li>"
    parts.append(f'<ul id="record-findings">{findings}</ul>')
    modal_hz = [cmp_.model.group_frequency(g) for g in range(len(cmp_.model.groups))]
    poles_csv = page.csv(ident.poles, "stabilisation_poles", index=False)
    parts.append(page.figure(ident.plot(modal_hz), "stabilisation",
                             "Stabilisation diagram: poles by model order (blue: stable), identified modes "
                             "(green), harmonics of the speed (orange, dotted), model modes (dashed).",
                             "Stabilisation diagram", [poles_csv]))
    ident_csv = page.csv(ident.to_pandas(), "identified_modes", index=False)
    parts.append(html_table(["f (Hz)", "damping", "poles", "FDD f (Hz)", "FDD MAC", "kind"],
                            [[f"{r.frequency_hz:.3f}", f"{r.damping_ratio:.2%}", str(r.poles),
                              _num(r.fdd_frequency_hz, ".3f"), _num(r.fdd_mac, ".3f"),
                              r.kind if not r.harmonic else f"harmonic: {r.harmonic}"]
                             for r in ident.to_pandas().itertuples()],
                            table_id="identified-modes", caption="Identified modes and harmonics, with the "
                            "frequency-domain decomposition's peak and the MAC of its shape with SSI's",
                            numeric=(0, 1, 2, 3, 4)))
    table = cmp_.to_pandas()
    cmp_csv = page.csv(table, "model_vs_measured", index=False)
    parts.append(html_table(
        ["model mode", "model f (Hz)", "model damping", "identified f (Hz)", "identified damping",
         "difference", "MAC", "load share", "neighbour MAC", "status"],
        [[r.model_mode, f"{r.model_hz:.3f}", f"{r.model_damping:.2%}",
          _num(r.identified_hz, ".3f"), _num(r.identified_damping, ".2%"), _num(r.difference, "+.2%"),
          _num(r.mac, ".3f"), _num(r.load_share, ".1e"), _num(r.neighbour_mac, ".2f"),
          status_with_reason(r.status, r.model_hz, mc.observability)]
         for r in table.itertuples()],
        table_id="model-vs-measured", caption="Model modes in the band and the identified mode paired by MAC",
        numeric=(1, 2, 3, 4, 5, 6, 7, 8)))
    if mc.observability is not None:
        o = mc.observability
        seen = (f"<em>not observable</em>, no unbiased estimate from a record of this length with these "
                f"sensors and {o.noise:.0%} noise can pin its frequency within {o.tolerance:.0%} "
                f"({o.confidence:g}&nbsp;&sigma; Cram&eacute;r-Rao bound) or reach MAC {o.mac_required:g} with "
                f"its shape with the same probability (the shapes, modal forces and noise levels unknown; the "
                f"reason names the bound, table below); ")
    else:
        seen = "<em>not observable</em>, no channel's value of its shape reaches 5 % of the largest; "
    parts.append("<p>Status: <em>not excited</em>, the group has no motion where the cutting loads act, so "
                 "no operating record holds it; " + seen +
                 "<em>not separable</em>, its shape at the sensors lies (MAC &ge; 0.9) in the span of the "
                 "overlapping excited groups'; <em>missed</em>, none of these and still not identified.</p>")
    if mc.observability is not None:
        obs = mc.observability.to_pandas()
        obs_csv = page.csv(obs, "observability", index=False)
        asked = f"P(MAC ≥ {mc.observability.mac_required:g}) ≤"
        parts.append(html_table(["model mode", "model f (Hz)", "excited", "σ_f / f (Cramér-Rao)",
                                 "σ_f / f (shapes known)", "expected MAC ≤", asked, "SNR", "observable", "reason"],
                                [[r.model_mode, f"{r.model_hz:.3f}", "yes" if r.excited else "no",
                                  _num(r.crb, ".3%"), _num(r.crb_known_shapes, ".3%"), _num(r.expected_mac, ".3f"),
                                  _num(r.mac_probability, ".4f"), _num(r.snr, ".3g"), "yes" if r.observable else "no",
                                  r.reason or "-"]
                                 for r in obs.itertuples()],
                                table_id="observability", caption="What the record can show: the relative "
                                "1-σ Cramér-Rao bound of each model group's frequency, the expected MAC of its "
                                "shape and the probability that it reaches the MAC asked, with the shapes, the "
                                "modal forces and the noise levels unknown",
                                numeric=(1, 3, 4, 5, 6, 7)))
        parts.append(f'<p>Data: <a href="{escape(obs_csv)}">{escape(obs_csv)}</a> (docs/model.md §17).</p>')
    mac_csv = page.csv(pd.DataFrame(cmp_.mac), "mac_matrix")
    parts.append(page.figure(cmp_.plot(), "mac_matrix", "MAC of identified modes with the model's mode groups "
                             "(a repeated frequency counts as one group: the share of the shape in its span).",
                             "MAC matrix", [mac_csv, cmp_csv, ident_csv]))
    spec_csv = page.csv(mc.spectra, "measured_spectra")
    sim = mc.simulated_spectra
    data = [spec_csv] + ([page.csv(sim, "simulated_spectra")] if sim is not None else [])
    parts.append(page.figure(
        spectra_figure(mc.spectra.index.to_numpy(), mc.spectra.to_numpy(), None if sim is None else sim.to_numpy(),
                       list(mc.spectra.columns), mc.units()),
        "spectra_overlay", "Power spectral density of each channel, measured and simulated (the simulation "
        "sampled like the sensors).", "Spectra overlay", data))
    if calibration is not None:
        rows = [[p, fmt(a), fmt(b), f"{b / a - 1:+.1%}"] for p, a, b in
                zip(calibration.parameters, calibration.start, calibration.values, strict=True)]
        parts.append(html_table(["parameter", "start", "updated", "change"], rows, table_id="updated-parameters",
                                caption="Parameters updated to the identified frequencies (SI)"))
        sv = ", ".join(f"{v:.3g}" for v in calibration.singular_values)
        parts.append(f"<p>Singular values of d ln f / d ln p at the fit: {sv} (near zero: a combination the "
                     "identified frequencies do not determine).</p>")
    return "\n".join(parts)
