"""The parameter-studies section: the paper's four studies (:data:`tbmdyn.studies.STUDIES`) run on
the machine, each with its findings beside the paper's and the figures and files it wrote."""

from __future__ import annotations

from pathlib import Path

import tbmdyn.studies as studies
from tbmdyn.errors import InputError
from tbmdyn.machine.schema import Machine
from tbmdyn.report.html import Page, escape, fmt, html_table, unavailable
from tbmdyn.studies import RunSettings, StudyResult
from tbmdyn.studies.settings import DEFAULT_TRANSIENT

__all__ = ["QUICK_REPLICATES", "quick_settings", "studies_section", "study_html"]


QUICK_REPLICATES = 1
"""Load seeds per case of the quick studies (``tbmdyn report --studies-quick``)."""


def quick_settings(duration: float) -> dict:
    """:func:`tbmdyn.studies.run_study`'s keywords of the quick studies: the fewer values of
    ``tbmdyn study --quick``, one load seed per case, ``duration`` s of machine time per case
    (also in the speed study) of which a third, at most the default 1 s, is the transient."""
    return {"quick": True, "replicates": QUICK_REPLICATES,
            "run": RunSettings(duration=duration, transient=min(DEFAULT_TRANSIENT, duration / 3.0))}


def studies_section(page: Page, machine: Machine, warnings: list[str], *,
                    quick_duration: float | None = None) -> tuple[str, str]:
    """The section and its status (``"ok"``, or ``"partial"`` when a study failed or does not
    apply to the machine: its part says why and ``warnings`` gets the reason). With
    ``quick_duration`` (s), the quick studies (:func:`quick_settings`), said so in the section."""
    parts = ["<p>The paper's four parameter studies (docs/model.md §11), each run on this machine.</p>"]
    kwargs = {} if quick_duration is None else quick_settings(quick_duration)
    if kwargs:
        parts.append(f"<p><b>Quick studies:</b> fewer parameter values, {QUICK_REPLICATES} load seed per case and "
                     f"{quick_duration:g} s of machine time per case, a preview: the seed spread of a finding "
                     "is not estimated (run <code>tbmdyn report --studies</code> or <code>tbmdyn study</code> "
                     "for the full studies).</p>")
    status = "ok"
    for name in studies.STUDIES:
        out = page.root / "studies" / name
        out.mkdir(parents=True)
        parts.append(f'<h3 id="study-{name}">Study: {name}</h3>')
        try:
            result = studies.run_study(name, machine, out, **kwargs)
        except Exception as exc:  # one failing study (or one not for this machine) does not sink the report
            reason = (f"study {name} does not apply: {exc}" if isinstance(exc, InputError)
                      else f"study {name} failed ({exc.__class__.__name__}: {exc})")
            warnings.append(reason)
            parts.append(unavailable(reason))
            status = "partial"
            continue
        parts.append(study_html(page, name, result, out))
    return "\n".join(parts), status


def study_html(page: Page, name: str, result: StudyResult, out: Path) -> str:
    """Title, description, findings table, and the figures and files the study wrote in ``out``."""
    ref = f" (paper {escape(result.figure_ref)})" if result.figure_ref else ""
    parts = [f"<p><b>{escape(result.title)}</b>{ref}</p>"]
    if result.settings.get("description"):
        parts.append(f"<p>{escape(result.settings['description'])}</p>")
    findings = result.findings
    if len(findings):
        page.csv(findings, f"study_{name}_findings", index=False)
        parts.append('<div class="scroll">' + html_table(
            [str(c) for c in findings.columns], [[fmt(v) for v in row] for row in findings.itertuples(index=False)],
            table_id=f"study-{name}-findings", caption="Our finding beside the paper's") + "</div>")
    files = sorted(p for p in out.rglob("*") if p.is_file() and not p.name.startswith("."))
    stems: dict[Path, list[Path]] = {}
    for p in files:
        if p.suffix.lower() in (".svg", ".png"):
            stems.setdefault(p.with_suffix(""), []).append(p)
    for stem, paths in stems.items():
        shown = next((p for p in paths if p.suffix.lower() == ".svg"), paths[0])
        rel = shown.relative_to(page.root).as_posix()
        parts.append(f'<figure><img src="{escape(rel)}" alt="{escape(name)} study figure '
                     f'{escape(stem.name)}"><figcaption>{escape(stem.name)}</figcaption></figure>')
    others = [p for p in files if p.suffix.lower() not in (".svg", ".png")]
    if others:
        parts.append("<p>Files: " + ", ".join(
            f'<a href="{escape(p.relative_to(page.root).as_posix())}">{escape(p.name)}</a>'
            for p in others) + "</p>")
    return "\n".join(parts)
