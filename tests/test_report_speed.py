"""What makes the report fast keeps its content (report/html.py, report/figure_jobs.py).

References: pandas' own ``to_csv`` for the CSV text, and the serial ``save_figure`` for the figure
files a forked child writes.
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from tbmdyn.report.figure_jobs import FigureJobs
from tbmdyn.report.html import Page, fast_csv
from tbmdyn.style import save_figure


def test_fast_csv_is_the_text_pandas_writes(tmp_path):
    rng = np.random.default_rng(7)
    t = np.arange(2001) * 1e-3
    frame = pd.DataFrame(rng.standard_normal((len(t), 5)) * 10.0 ** rng.integers(-9, 3, 5),
                         index=pd.Index(t, name="time_s"), columns=["center.x", "center.rz", "a", "b", "c"])
    frame.iloc[3, 1] = -0.0
    for kwargs in ({"float_format": "%.6e"}, {"float_format": "%.3f", "index": False}):
        assert fast_csv(frame, **kwargs) == frame.to_csv(**kwargs)
    spectra = frame.set_axis(pd.Index(np.linspace(0.0, 500.0, len(t)), name="frequency_hz"))
    assert fast_csv(spectra, float_format="%.6e") == spectra.to_csv(float_format="%.6e")
    # not covered: pandas writes these
    assert fast_csv(frame) is None  # no float_format
    assert fast_csv(frame.assign(a=np.nan), float_format="%.6e") is None  # missing values
    assert fast_csv(frame.rename(columns={"a": "x,y"}), float_format="%.6e") is None  # quoting
    assert fast_csv(frame.assign(n=1), float_format="%.6e") is None  # an integer column
    page = Page(tmp_path)
    rel = page.csv(frame, "displacement", float_format="%.6e")
    assert (tmp_path / rel).read_text() == frame.to_csv(float_format="%.6e")


def _figure() -> Figure:
    fig = Figure(figsize=(4, 3), layout="constrained")
    ax = fig.subplots()
    ax.plot(np.sin(np.linspace(0, 10, 500)))
    ax.set_title("a trace")
    return fig


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork")
def test_figures_saved_by_children_are_the_serial_files(tmp_path, monkeypatch):
    import matplotlib as mpl

    monkeypatch.setitem(mpl.rcParams, "svg.hashsalt", "fixed")  # SVG ids are random per save otherwise
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    serial.mkdir()
    parallel.mkdir()
    for k in range(3):
        save_figure(_figure(), serial, f"f{k}")
    jobs = FigureJobs(workers=2)
    assert jobs.parallel
    for k in range(3):
        jobs.save(_figure(), parallel, f"f{k}")
    jobs.wait()
    for k in range(3):
        for ext in ("svg", "png"):
            assert (parallel / f"f{k}.{ext}").read_bytes() == (serial / f"f{k}.{ext}").read_bytes()
    # a child that dies is redone in the parent
    (parallel / "f0.png").unlink()
    jobs.save(_figure(), parallel, "dead")
    os.kill(next(iter(jobs._running)), 9)
    jobs.wait()
    assert (parallel / "dead.png").read_bytes() == (serial / "f0.png").read_bytes()


def test_a_figure_is_one_svg_unless_png_is_asked_for(tmp_path, monkeypatch):
    """The default page writes and shows each figure once, as SVG (drawing it again for a PNG was a
    third of a report's CPU); ``png=True`` (``tbmdyn report --png``) adds the PNG, the bytes
    :func:`save_figure` writes for it, linked beside the SVG."""
    import matplotlib as mpl

    monkeypatch.setitem(mpl.rcParams, "svg.hashsalt", "fixed")
    reference = tmp_path / "reference"
    reference.mkdir()
    save_figure(_figure(), reference, "f")
    for png in (False, True):
        root = tmp_path / f"png-{png}"
        root.mkdir()
        page = Page(root, png=png)
        shown = page.figure(_figure(), "f", "a caption", "a trace")
        static, links = page.static_figure(_figure(), "g", "a trace")
        assert sorted(p.name for p in (root / "figures").iterdir()) == (
            ["f.png", "f.svg", "g.png", "g.svg"] if png else ["f.svg", "g.svg"])
        assert (root / "figures" / "f.svg").read_bytes() == (reference / "f.svg").read_bytes()
        assert 'src="figures/f.svg"' in shown and 'src="figures/g.svg"' in static
        assert ('href="figures/f.png"' in shown) is png
        assert any('href="figures/g.png"' in link for link in links) is png
        if png:
            assert (root / "figures" / "f.png").read_bytes() == (reference / "f.png").read_bytes()


def test_the_png_option_reaches_write_report(tmp_path, monkeypatch):
    """``tbmdyn report --png`` asks :func:`write_report` for the PNGs; without it, none."""
    from typer.testing import CliRunner

    import tbmdyn.report
    from tbmdyn.cli import app

    seen = []

    def recording(machine, out_dir, **options):
        seen.append(options["png"])
        raise SystemExit(0)

    monkeypatch.setattr(tbmdyn.report, "write_report", recording)
    for extra in ((), ("--png",)):
        result = CliRunner().invoke(app, ["report", "-o", str(tmp_path / "r"), *extra])
        assert result.exit_code == 0, result.output
    assert seen == [False, True]
