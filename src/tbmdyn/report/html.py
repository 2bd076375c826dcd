"""The page of the report: HTML escaping, tables, figures, the CSS and the self-check script.

The tables and the static figures need no script (the interactive figures, :mod:`.interactive`,
do); one small inline script fills the hidden
``<pre id="selfcheck">`` (images loaded, headings, first frequencies, errors) so a headless browser
can verify it; with interactive figures it is written again, ``plots.complete`` true, once all
have been drawn. :class:`Page` writes figures (SVG shown; PNG beside it, linked, only on request:
drawing a figure a second time for its PNG was a third of a report's CPU) and CSV data into the
report folder and returns the HTML that shows them.
"""

from __future__ import annotations

import html
import math
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from tbmdyn.files import deferred_signals
from tbmdyn.report.figure_jobs import FigureJobs, HeldFigures
from tbmdyn.report.interactive import RENDER, figure_html, plotly_script
from tbmdyn.style import save_figure

__all__ = ["CSS", "SECTION_IDS", "SELFCHECK", "Page", "escape", "fast_csv", "fmt", "frame_table", "html_table",
           "render_page", "unavailable"]

SECTION_IDS = {
    "machine": "Machine",
    "modal-analysis": "Modal analysis",
    "resonance": "Resonance",
    "frequency-response": "Frequency response",
    "time-response": "Time response",
    "loads-and-life": "Loads and life",
    "events": "Events",
    "parameter-studies": "Parameter studies",
    "against-the-paper": "Against the paper",
    "measured-vs-model": "Measured against the model",
    "files": "Data and files",
}
"""Stable ``id`` of every ``<h2>`` and its title (``parameter-studies`` only with studies, ``events``
only with events)."""


def escape(value: Any) -> str:
    """``str(value)`` escaped for HTML text and attribute values."""
    return html.escape(str(value), quote=True)


def fmt(value: Any) -> str:
    """A table cell: 6 significant digits, yes/no, lists comma-separated, None as a dash."""
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if not math.isfinite(v):
            return str(v)
        return f"{v:.6g}"
    if isinstance(value, list | tuple):
        return ", ".join(fmt(v) for v in value)
    if value is None:
        return "—"
    return str(value)


def html_table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, table_id: str | None = None,
           row_attrs: Sequence[dict[str, str]] | None = None, numeric: Sequence[int] = (),
           raw: bool = False, caption: str | None = None) -> str:
    """An HTML table; cells are escaped unless ``raw``."""
    out = [f'<table{f" id={chr(34)}{escape(table_id)}{chr(34)}" if table_id else ""}>']
    if caption:
        out.append(f"<caption>{caption}</caption>")
    out.append("<thead><tr>" + "".join(f"<th>{escape(h)}</th>" for h in header) + "</tr></thead>")
    out.append("<tbody>")
    for i, row in enumerate(rows):
        attrs = row_attrs[i] if row_attrs else {}
        attr_text = "".join(f' {k}="{escape(v)}"' for k, v in attrs.items())
        cells = []
        for j, cell in enumerate(row):
            text = cell if raw else escape(cell)
            cls = ' class="num"' if j in numeric else ""
            cells.append(f"<td{cls}>{text}</td>")
        out.append(f"<tr{attr_text}>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def frame_table(frame: pd.DataFrame, table_id: str | None = None, index_name: str | None = None,
                 scale: float = 1.0) -> str:
    """``frame`` as an HTML table, the index as the first column, numbers by :func:`fmt`."""
    header = [index_name or (frame.index.name or ""), *[str(c) for c in frame.columns]]
    if isinstance(frame.index, pd.MultiIndex):
        header[0] = index_name or ".".join(str(n) for n in frame.index.names if n)
    rows = []
    for idx, row in frame.iterrows():
        cells = [".".join(str(i) for i in idx) if isinstance(idx, tuple) else idx]
        for v in row.to_numpy():
            if isinstance(v, float | np.floating) and scale != 1.0:
                v = float(v) * scale
            cells.append(fmt(v))
        rows.append(cells)
    return html_table(header, rows, table_id=table_id, numeric=range(1, len(header)))


@dataclass
class Page:
    """The report being written in the staging folder."""

    root: Path
    figure_time: float = 0.0
    interactive_ids: list[str] = field(default_factory=list)
    """The ``id`` of every interactive figure on the page, in order."""
    jobs: FigureJobs | HeldFigures | None = None
    """Saves the figures' files in child processes (:mod:`tbmdyn.report.figure_jobs`); None: in
    place. With jobs, the files exist once :meth:`wait` returns; with held figures, once the
    process that takes them saved them."""
    png: bool = False
    """Also write every figure as ``figures/STEM.png`` (:data:`tbmdyn.style.PNG_DPI`), linked beside
    its SVG; by default only the SVG (vector: it prints and zooms sharp) is written."""
    make_folders: bool = True
    """Create ``figures/`` and ``data/`` (False: another page of the same folder made them)."""

    def wait(self) -> None:
        """Wait until every figure's files are written."""
        if self.jobs is not None:
            self.jobs.wait()

    @property
    def formats(self) -> tuple[str, ...]:
        """The files written per figure: ``("svg",)``, or ``("svg", "png")`` with :attr:`png`."""
        return ("svg", "png") if self.png else ("svg",)

    def _save(self, fig: Figure, stem: str) -> None:
        if self.jobs is not None:
            self.jobs.save(fig, self.root / "figures", stem, self.formats)
        else:
            save_figure(fig, self.root / "figures", stem, self.formats)

    def _file_links(self, stem: str) -> list[str]:
        return [f'<a href="figures/{stem}.{ext}">{ext.upper()}</a>' for ext in self.formats]

    def __post_init__(self) -> None:
        if self.make_folders:
            (self.root / "figures").mkdir()
            (self.root / "data").mkdir()

    def csv(self, frame: pd.DataFrame, name: str, *, index: bool = True,
            float_format: str | None = None) -> str:
        """Write ``frame`` as ``data/NAME.csv``; its path relative to the page."""
        rel = f"data/{name}.csv"
        text = fast_csv(frame, index=index, float_format=float_format)
        if text is None:
            frame.to_csv(self.root / rel, index=index, float_format=float_format)
        else:
            (self.root / rel).write_text(text, encoding="utf-8")
        return rel

    def figure(self, fig: Figure, stem: str, caption: str, alt: str, data: Sequence[str] = ()) -> str:
        """Save ``fig`` as ``figures/STEM.svg`` (and ``.png``, :attr:`png`); the ``<figure>`` showing
        it, linking ``data``."""
        t0 = time.perf_counter()
        with deferred_signals():  # an interrupt inside matplotlib's C code would be swallowed: raise it after
            self._save(fig, stem)
        self.figure_time += time.perf_counter() - t0
        width, height = (round(v * 96) for v in fig.get_size_inches())
        links = self._file_links(stem)
        links += [f'<a href="{escape(d)}">{escape(Path(d).name)}</a>' for d in data]
        return (f'<figure id="fig-{stem}"><a href="figures/{stem}.{self.formats[-1]}">'
                f'<img src="figures/{stem}.svg" alt="{escape(alt)}" width="{width}" '
                f'height="{height}"></a><figcaption>{caption} '
                f'<span class="links">[{" · ".join(links)}]</span></figcaption></figure>')

    def static_figure(self, fig: Figure, stem: str, alt: str) -> tuple[str, list[str]]:
        """Save ``fig`` as ``figures/STEM.svg`` (and ``.png``, :attr:`png`): the collapsed
        ``<details>`` showing it (for print and papers) and its links."""
        t0 = time.perf_counter()
        with deferred_signals():
            self._save(fig, stem)
        self.figure_time += time.perf_counter() - t0
        width, height = (round(v * 96) for v in fig.get_size_inches())
        kinds = ", ".join(ext.upper() for ext in self.formats)
        return (f'<details class="static"><summary>static figure ({kinds}, for print and papers)</summary>'
                f'<img src="figures/{stem}.svg" alt="{escape(alt)}" width="{width}" height="{height}">'
                "</details>"), self._file_links(stem)

    def plot(self, web: dict[str, Any], div_id: str) -> str:
        """The ``<div>`` of the interactive (Plotly) figure ``web``; its height from its layout."""
        t0 = time.perf_counter()
        self.interactive_ids.append(div_id)
        text = figure_html(web, div_id, int(web.get("layout", {}).get("height", 520)))
        self.figure_time += time.perf_counter() - t0
        return text

    def interactive(self, web: dict[str, Any], fig: Figure, stem: str, caption: str, alt: str,
                    data: Sequence[str] = ()) -> str:
        """An interactive figure (zoom, hover) with its static version ``fig`` saved beside it as
        ``figures/STEM.svg`` (and ``.png``, :attr:`png`); the ``<figure>`` showing both, linking ``data``."""
        static, links = self.static_figure(fig, stem, alt)
        links += [f'<a href="{escape(d)}">{escape(Path(d).name)}</a>' for d in data]
        return (f'<figure id="fig-{stem}" class="interactive">{self.plot(web, f"plot-{stem}")}'
                f'<figcaption>{caption} <span class="links">[{" · ".join(links)}]</span></figcaption>'
                f"{static}</figure>")


_PLAIN_NAME = re.compile(r"^[^,\"\r\n]*$")


def fast_csv(frame: pd.DataFrame, *, index: bool = True, float_format: str | None = None) -> str | None:
    """The text ``frame.to_csv(index=index, float_format=float_format)`` writes, made one row per
    ``%`` operation (pandas formats every value by a Python call: seconds for the long time
    series of a report); None for a frame this does not cover (values or index not all 64-bit
    floats, missing values, names that need quoting, no ``float_format``): use pandas.

    Examples
    --------
    >>> frame = pd.DataFrame({"a": [1.5, -2e-7]}, index=pd.Index([0.0, 0.1], name="time_s"))
    >>> fast_csv(frame, float_format="%.3e") == frame.to_csv(float_format="%.3e")
    True
    """
    names = [str(c) for c in frame.columns]
    head = ([str(frame.index.name or "")] if index else []) + names
    if (float_format is None or isinstance(frame.columns, pd.MultiIndex) or isinstance(frame.index, pd.MultiIndex)
            or not all(dt == np.float64 for dt in frame.dtypes) or not all(_PLAIN_NAME.match(h) for h in head)
            or (index and frame.index.dtype != np.float64)):
        return None
    values = frame.to_numpy()
    if index:
        values = np.column_stack([frame.index.to_numpy(), values])
    if values.size and not np.all(np.isfinite(values)):
        return None
    row = ",".join([float_format] * values.shape[1])
    lines = [",".join(head), *(row % tuple(r) for r in values.tolist())]
    return "\n".join(lines) + "\n"


def unavailable(reason: str) -> str:
    """The paragraph that stands for a section (or part) that could not be made."""
    return f'<p class="unavailable">{escape(reason)}</p>'


CSS = """
:root { --ink:#1b1b1b; --muted:#5b5b5b; --rule:#d0d0d0; --flag:#fff1c2; --flag-edge:#E69F00; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", "DejaVu Sans", sans-serif;
       color: var(--ink); margin: 0 auto; max-width: 1320px; padding: 1.2rem 1.6rem 4rem; }
h1 { font-size: 1.7rem; margin: .2rem 0 .3rem; }
h2 { font-size: 1.35rem; margin: 2.4rem 0 .6rem; padding-top: .4rem;
     border-top: 2px solid var(--ink); }
h3 { font-size: 1.08rem; margin: 1.6rem 0 .4rem; }
.meta, figcaption, .links { color: var(--muted); font-size: .88rem; }
nav ol { columns: 2; margin: .4rem 0; }
figure { margin: .8rem 0 1.4rem; }
figure img { max-width: 100%; height: auto; display: block; border: 1px solid #eee; }
table { border-collapse: collapse; font-size: .86rem; margin: .4rem 0 1rem; }
th, td { border-bottom: 1px solid var(--rule); padding: .22rem .55rem; text-align: left;
         vertical-align: top; }
th { background: #f3f3f3; position: sticky; top: 0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr.flagged td { background: var(--flag); }
tr.flagged td:first-child { box-shadow: inset 4px 0 0 var(--flag-edge); }
span.flagged { background: var(--flag); padding: 0 .25rem; }
tr.rigid td { color: var(--muted); font-style: italic; }
.scroll { overflow-x: auto; }
.scroll.tall { max-height: none; }
.agree { color: #00674f; font-weight: 600; }
.differ { color: #a63d00; font-weight: 600; }
.na { color: var(--muted); }
.unavailable { padding: .6rem .9rem; background: #f3f3f3; border-left: 4px solid #888; }
.warning { padding: .5rem .9rem; background: #fde3d4; border-left: 4px solid #D55E00; }
ul.inline { display: flex; flex-wrap: wrap; gap: .35rem .6rem; padding-left: 0;
            list-style: none; }
ul.inline li { background: #eef3f8; border: 1px solid #c9d6e3; border-radius: 3px;
               padding: .05rem .5rem; font-variant-numeric: tabular-nums; }
code { font-size: .92em; }
.plotly-figure { width: 100%; border: 1px solid #eee; }
details.static summary, details.long summary { cursor: pointer; color: var(--muted); font-size: .88rem; }
details.long > summary { font-size: .95rem; color: var(--ink); margin: .3rem 0; }
.mode-row { display: flex; flex-wrap: wrap; gap: .4rem 1.2rem; align-items: flex-start; margin: .6rem 0 1.2rem; }
.mode-row .plotly-figure { flex: 1 1 760px; min-width: 0; }
.mode-row table { flex: 0 0 auto; }
#selfcheck { display: none; }
@media print {
  body { max-width: none; padding: 0; font-size: 10pt; }
  h2 { break-before: page; }
  figure, table { break-inside: avoid; }
  th { position: static; }
  .links { display: none; }
  details.static > img { display: block; }
}
"""

SELFCHECK = """
(function () {
  var errors = [];
  window.addEventListener("error", function (e) {
    var t = e.target;
    if (t && t !== window && (t.src || t.href)) { errors.push("failed to load " + (t.src || t.href)); }
    else { errors.push(String(e.message || e)); }
  }, true);
  window.addEventListener("load", function () {
    write(window.tbmdynPlots || {rendered: [], failed: [], done: null}, false);  // at once, again when
    setTimeout(function () {                                                // every figure is drawn
      var plots = window.tbmdynPlots || {rendered: [], failed: [], done: null};
      Promise.resolve(plots.done).then(function () { write(plots, true); });
    }, 0);
  });
  function write(plots, complete) {
    var images = Array.prototype.map.call(document.images, function (i) {
      return {src: i.getAttribute("src"), ok: i.complete && i.naturalWidth > 0,
              width: i.naturalWidth, height: i.naturalHeight};
    });
    var headings = Array.prototype.map.call(document.querySelectorAll("h2[id]"), function (h) {
      return {id: h.id, text: h.textContent};
    });
    var rows = Array.prototype.map.call(
      document.querySelectorAll("#frequency-table tbody tr"), function (r) {
        return {mode: Number(r.getAttribute("data-mode")), hz: Number(r.getAttribute("data-hz")),
                shown: r.cells[1].textContent};
      });
    document.getElementById("selfcheck").textContent = JSON.stringify({
      errors: errors, images: images, headings: headings, frequency_rows: rows,
      plots: {complete: complete, rendered: plots.rendered, failed: plots.failed,
              divs: document.querySelectorAll(".plotly-figure").length,
              boxes: Array.prototype.map.call(document.querySelectorAll(".plotly-figure"), function (d) {
                var r = d.getBoundingClientRect();
                return {id: d.id, x: r.left + window.scrollX, y: r.top + window.scrollY,
                        width: r.width, height: r.height};
              })},
      height: document.documentElement.scrollHeight});
  }
})();
"""


def render_page(title: str, meta: str, warnings: Sequence[str], sections: Sequence[tuple[str, str]],
                interactive: bool = False) -> str:
    """The whole ``index.html``: head (CSS, self-check), header with warnings and contents, sections.

    ``interactive``: the page has Plotly figures; ``plotly.min.js`` is embedded once, with the
    script that draws them (:mod:`tbmdyn.report.interactive`).

    ``meta`` is HTML (escaped by the caller); ``sections`` are ``(id, html)`` with ids of
    :data:`SECTION_IDS`.
    """
    nav = "".join(f'<li><a href="#{sid}">{escape(SECTION_IDS[sid])}</a></li>' for sid, _ in sections)
    warn = ""
    if warnings:
        warn = '<div class="warning"><b>Warnings</b><ul>' + "".join(
            f"<li>{escape(w)}</li>" for w in warnings) + "</ul></div>"
    body = "\n".join(f'<section>\n<h2 id="{sid}">{escape(SECTION_IDS[sid])}</h2>\n{content}\n'
                     "</section>" for sid, content in sections)
    scripts = f"<script>{plotly_script()}</script>\n<script>{RENDER}</script>" if interactive else ""
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="tbmdyn">
<title>{escape(title)}</title>
<style>{CSS}</style>
<script>{SELFCHECK}</script>
{scripts}
</head>
<body>
<header>
<h1>{escape(title)}</h1>
<p class="meta">{meta}</p>
{warn}
<nav><b>Contents</b><ol>{nav}</ol></nav>
</header>
<main>
{body}
</main>
<pre id="selfcheck"></pre>
</body>
</html>
"""
