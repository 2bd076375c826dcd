"""The report's "Events" section, rendered alone into a page (a full report build is not needed):
its table carries each run's summary, every run has its figure and its histories as CSV, and
``tbmdyn report --event`` refuses a bad scenario with one line before computing anything."""

from __future__ import annotations

import html
import re

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import tbmdyn
from helpers import one_line_error
from tbmdyn.analysis.nonlinear.events import event_span, parse_event
from tbmdyn.analysis.nonlinear.scenario import simulate_event
from tbmdyn.cli import app
from tbmdyn.report.html import Page
from tbmdyn.report.progress import stage_count
from tbmdyn.report.sections.events import events_section


@pytest.fixture(scope="module")
def runs():
    tbm = tbmdyn.build(tbmdyn.load_machine())
    return [simulate_event(tbm, parse_event("impact:time=0.02,duration=0.01"), duration=0.06, output_every=5),
            simulate_event(tbm, parse_event("motor-trip:time=0.02,motor=2"), duration=0.08, output_every=5)]


def test_the_events_section_shows_each_run_with_its_summary(tmp_path, runs):
    page = Page(tmp_path)
    text = events_section(page, runs)
    for k, run in enumerate(runs, start=1):
        path = tmp_path / "figures" / f"event_{k}.svg"
        assert path.is_file() and path.stat().st_size > 1000, path
        assert f'src="figures/event_{k}.svg"' in text and html.escape(run.label) in text
        back = pd.read_csv(tmp_path / "data" / f"event_{k}.csv", index_col=0)
        assert np.allclose(back.to_numpy(), run.to_pandas().to_numpy(), rtol=1e-6, atol=0.0)
    table = pd.read_csv(tmp_path / "data" / "events.csv", index_col=0)
    assert list(table.index) == [r.label for r in runs]
    for run in runs:
        s = run.summary()
        row = table.loc[run.label]
        assert row["peak mesh force (kN)"] == pytest.approx(s["peak_mesh_force_n"] / 1e3, rel=1e-12)
        assert row["dynamic factor"] == pytest.approx(s["dynamic_factor"], rel=1e-12)
        assert row["back-flank impacts"] == sum(m["back_impacts"] for m in s["meshes"])
        assert row["peak shaft torque (kN*m)"] == pytest.approx(s["peak_shaft_torque_nm"] / 1e3, rel=1e-12)
        # the HTML table shows the same figures (6 significant digits)
        cells = re.findall(r"<td[^>]*>([^<]*)</td>", text)
        assert f"{s['peak_mesh_force_n'] / 1e3:.6g}" in cells
    # the tripped motor's pinion loses contact (its drive torque is gone), the impact's meshes do not
    assert bool(table.loc[runs[1].label, "contact lost"]) and not bool(table.loc[runs[0].label, "contact lost"])


def test_the_event_span_covers_the_event():
    assert event_span(parse_event("impact:time=0.1,duration=0.01")) == pytest.approx(0.51)
    assert event_span(parse_event("start-up:time=0.5,ramp=2")) == pytest.approx(2.9)
    assert event_span(parse_event("emergency-stop:time=0.1")) == pytest.approx(1.1)


def test_the_events_stage_is_counted_only_with_events():
    assert stage_count(False, ()) == 8 and stage_count(False, (), events=True) == 9


def test_report_with_a_bad_event_exits_2_with_one_line(tmp_path):
    res = CliRunner().invoke(app, ["report", "-o", str(tmp_path / "r"), "--event", "boulder:time=1"])
    one_line_error(res, "unknown scenario 'boulder'")
    assert not (tmp_path / "r").exists()
