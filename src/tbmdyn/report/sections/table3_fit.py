"""The Table 3 fit in the "Against the paper" section: can plausible values reproduce the paper's
frequencies (:func:`tbmdyn.studies.table3_fit.fit_table3`)? Read back from the cache of an earlier
report of the same machine when there is one (:mod:`tbmdyn.report.table3_cache`), and said so."""

from __future__ import annotations

from tbmdyn.machine.schema import Machine
from tbmdyn.report.html import Page, escape, fmt, html_table, unavailable
from tbmdyn.report.table3_cache import CachedFit, cached_table3_fit

__all__ = ["table3_fit_html"]


def table3_fit_html(page: Page, machine: Machine, warnings: list[str]) -> str:
    """The fit's verdict, the frequency table and the fitted parameters (also as CSV)."""
    try:
        cached = cached_table3_fit(machine)
    except Exception as exc:  # a machine whose modes cannot be paired with Table 3 keeps its report
        reason = f"Table 3 fit not computed ({exc.__class__.__name__}: {exc})"
        warnings.append(reason)
        return unavailable(reason)
    return _html(page, cached)


def _provenance(cached: CachedFit) -> str:
    where = f"<code>{escape(str(cached.path))}</code>"
    if cached.from_cache:
        return (f"<p>This fit was computed by an earlier report of the same machine and read back from {where} "
                "(the file is named by a hash of every machine value and of the fit's code: another machine "
                "or another version computes it afresh).</p>")
    return (f"<p>This fit was computed in this run and kept in {where}: the next report of the same machine "
            "reads it back instead of computing it again.</p>")


def _html(page: Page, cached: CachedFit) -> str:
    fit = cached.fit
    rows, params = fit.rows(), fit.parameters()
    page.csv(rows, "table3_fit_frequencies", index=False)
    page.csv(params, "table3_fit_parameters", index=False)
    freq_table = html_table(
        ["paper (Hz)", "mode", "model (Hz)", "[assumed] fit (Hz)", "residual", "paper-values fit (Hz)", "residual"],
        [[fmt(r.paper_hz), str(r.mode), fmt(r.model_hz), fmt(r.assumed_fit_hz), f"{r.assumed_residual:+.1%}",
          fmt(r.paper_fit_hz), f"{r.paper_residual:+.1%}"] for r in rows.itertuples(index=False)],
        table_id="table3-fit", caption="Table 3 frequencies after each fit")
    par_table = html_table(
        ["fit", "parameter", "start", "fitted", "range", "why this range"],
        [[r.fit, r.parameter, fmt(r.start), fmt(r.fitted), f"{fmt(r.low)} to {fmt(r.high)}", r.reason]
         for r in params.itertuples(index=False)],
        table_id="table3-fit-parameters", caption="Fitted parameters (SI)")
    return ('<h3 id="table3-fit">Can plausible values reproduce Table 3?</h3>'
            f"<p>{escape(fit.verdict())}</p>" + '<div class="scroll">' + freq_table + "</div>"
            + '<div class="scroll">' + par_table + "</div>" + _provenance(cached))
