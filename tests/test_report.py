"""The HTML report: generated once through the command line (tests/conftest.py, shared with the other
report tests), then checked on disk and in a real headless Chromium; bad input and interruption leave
no half-written report behind."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import tbmdyn.report as rpt
from tbmdyn import api
from tbmdyn.analysis.figures.common import decimate
from tbmdyn.analysis.modal import ModalResult
from tbmdyn.cli import app
from tbmdyn.errors import InputError
from tbmdyn.model import schematic
from tbmdyn.model.labels import LOAD_NAMES, LOAD_TITLES, bodies_of, direction_of, display_unit, dofs_of
from tbmdyn.report.build import run_simulation
from tbmdyn.report.html import Page
from tbmdyn.report.sections.response import time_section
from tbmdyn.report.sections.studies import studies_section
from tbmdyn.report.staging import staging_dir, swap_into_place
from tbmdyn.studies import StudyResult
from tbmdyn.style import save_figure

CHROMIUM = Path("/usr/bin/chromium")
REQUIRED_SECTIONS = ["machine", "modal-analysis", "resonance", "time-response",
                     "against-the-paper", "files"]
FIGURES = ["schematic", "energy_heatmap", "mode_shapes", "campbell", "loads", "time_histories",
           "spectra"]
DURATION_S = "2"


def program(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    """Run the real program (stdout/stderr are pipes, so it is not on a terminal)."""
    env = {**os.environ, "COLUMNS": "120"}
    env.pop("TBMDYN_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "tbmdyn.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def tbmdyn(*args: str) -> subprocess.CompletedProcess:
    """Run the command line in this process (typer's runner; not a terminal either): the exit status and
    the error line come from the same ``guarded`` frame, without a new interpreter's imports."""
    r = CliRunner().invoke(app, list(args), env={"COLUMNS": "120", "TBMDYN_DEBUG": None})
    return subprocess.CompletedProcess(list(args), r.exit_code, r.stdout, r.stderr)


def one_error_line(proc: subprocess.CompletedProcess) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("tbmdyn: error: "), lines[0]
    assert "Traceback" not in proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def report_dir(shared_report: Path) -> Path:
    """The suite's one report (tests/conftest.py ``shared_report``: through the real program, with
    the measured section of issue 16, the ``.mat`` export and the quick studies)."""
    return shared_report


@pytest.fixture(scope="module")
def modal_json() -> dict:
    proc = tbmdyn("modal", "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


# --- on disk ------------------------------------------------------------------------------

def test_report_folder_is_complete_and_self_contained(report_dir: Path) -> None:
    index = report_dir / "index.html"
    text = index.read_text(encoding="utf-8")
    assert (report_dir / rpt.REPORT_MARKER).is_file()
    assert (report_dir / "machine.toml").is_file()
    for stem in FIGURES:
        path = report_dir / "figures" / f"{stem}.svg"
        assert path.is_file() and path.stat().st_size > 1000, path
        assert f'src="figures/{stem}.svg"' in text
    # one file per figure unless --png asked for the PNGs too (tests/test_report_speed.py)
    assert not list((report_dir / "figures").glob("*.png"))
    assert not re.search(r'"figures/[^"]*\.png"', text)
    for name in ("frequencies", "energy_by_body", "mode_shapes", "gears", "crossings",
                 "campbell_orders", "parameters", "links", "paper_comparison", "loads",
                 "displacement", "spectra", "body_summary", "dof_summary"):
        assert (report_dir / "data" / f"{name}.csv").is_file(), name
    for sid in REQUIRED_SECTIONS:
        assert f'<h2 id="{sid}">' in text
    # no network: nothing fetched from elsewhere, every local reference exists (the embedded
    # scripts, Plotly's library and the figures' JSON, are code and data, not references of the page)
    markup = re.sub(r"<script\b[^>]*>.*?</script>", "", text, flags=re.S)
    assert "<script src" not in text
    assert not re.search(r'(?:src|href)="(?:https?:)?//', markup)
    for ref in re.findall(r'(?:src|href)="([^"#][^"]*)"', markup):
        assert (report_dir / html.unescape(ref)).is_file(), ref
    assert not list(report_dir.parent.glob(".out.*")), "staging folder left behind"


def test_frequency_table_matches_modal_json(report_dir: Path, modal_json: dict) -> None:
    text = (report_dir / "index.html").read_text(encoding="utf-8")
    table = text[text.index('<table id="frequency-table">'):]
    table = table[: table.index("</table>")]
    rows = re.findall(r'<tr data-mode="(\d+)" data-hz="([^"]+)"', table)
    assert len(rows) == len(modal_json["frequencies_hz"]) == 64
    assert [float(hz) for _, hz in rows] == modal_json["frequencies_hz"]
    frame = pd.read_csv(report_dir / "data" / "frequencies.csv", index_col="mode")
    assert frame["frequency_hz"].tolist() == modal_json["frequencies_hz"]


def test_paper_comparison_rows(report_dir: Path) -> None:
    frame = pd.read_csv(report_dir / "data" / "paper_comparison.csv")
    assert set(frame["agreement"]) <= {"agree", "differ", "n/a"}
    assert frame["reason"].notna().all()
    text = " ".join(frame["paper"].astype(str))
    for number in ("8.8 Hz", "32 Hz", "36 Hz", "46 Hz", "48 Hz", "18.2 Hz", "77.8 rpm", "0.85 mm",
                   "0.010–0.028 mm", "0.012–0.032 mm", "0.006–0.014 mm", "0.02–0.045 mm"):
        assert number in text, number
    mesh = frame[frame["quantity"].str.startswith("mesh frequency")].iloc[0]
    assert mesh["ours"] == "18.15 Hz" and mesh["agreement"] == "agree"
    pinion = frame[frame["quantity"].str.startswith("pinion speed")].iloc[0]
    assert pinion["ours"] == "77.80 rpm" and pinion["agreement"] == "agree"
    # the time response ran, so the displacement rows carry numbers
    center = frame[frame["quantity"] == "center block axial displacement"].iloc[0]
    assert center["agreement"] in ("agree", "differ") and "mm" in center["ours"]


def test_mat_export(report_dir: Path, modal_json: dict) -> None:
    import scipy.io

    mat = scipy.io.loadmat(report_dir / "tbmdyn.mat")
    n = len(modal_json["dofs"])
    for key in ("M", "C", "K", "mode_shapes"):
        assert mat[key].shape == (n, n), key
    assert [str(d[0]) for d in mat["dofs"].ravel()] == modal_json["dofs"]
    # the exported matrices are the machine's: their own eigenproblem gives the exported
    # frequencies and mass-normalized shapes (solved here, not taken from tbmdyn)
    import scipy.linalg

    w2 = np.clip(scipy.linalg.eigh(mat["K"], mat["M"], eigvals_only=True), 0, None)
    f = np.sqrt(w2) / (2 * np.pi)
    np.testing.assert_allclose(mat["frequencies_hz"].ravel()[1:], f[1:], rtol=1e-9)
    assert mat["frequencies_hz"].ravel()[0] == 0 and f[0] < 1e-3
    phi = mat["mode_shapes"]
    np.testing.assert_allclose(phi.T @ mat["M"] @ phi, np.eye(n), atol=1e-9)
    np.testing.assert_allclose(np.diag(phi.T @ mat["K"] @ phi)[1:], w2[1:], rtol=1e-8)
    assert np.allclose(mat["C"], mat["C"].T) and not np.allclose(mat["C"], 0)
    assert mat["displacement"].shape == (mat["time"].size, n)
    assert mat["loads"].shape == (mat["load_time"].size, 6)


# --- in the browser -----------------------------------------------------------------------

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--hide-scrollbars"]


SHOT_HEIGHT = 30000
"""Height of the browser window that shoots the full page, CSS px (the default report is ~31,000 tall)."""


def chromium(profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
                          capture_output=True, text=True, timeout=120)


def require_chromium() -> None:
    """The browser check is part of the product's tests: no Chromium fails it (CI installs one),
    unless the run says explicitly that it goes without (TBMDYN_SKIP_BROWSER=1: reported as a skip)."""
    if CHROMIUM.exists():
        return
    if os.environ.get("TBMDYN_SKIP_BROWSER") == "1":
        pytest.skip("TBMDYN_SKIP_BROWSER=1: the report is not checked in a browser")
    pytest.fail("headless Chromium is not installed at /usr/bin/chromium (Debian: apt-get install chromium; "
                "or set TBMDYN_SKIP_BROWSER=1 to run without the browser check)", pytrace=False)


def test_report_in_headless_chromium(report_dir: Path, modal_json: dict, tmp_path: Path) -> None:
    require_chromium()
    url = (report_dir / "index.html").resolve().as_uri()
    # one run dumps the DOM and shoots the page (half scale, the first SHOT_HEIGHT CSS px): loading
    # this 7.5 MB page costs Chromium ~8 CPU s, once instead of twice
    shot = tmp_path / "report-full-page.png"
    proc = chromium(tmp_path / "profile", "--enable-logging=stderr", "--v=0", "--force-device-scale-factor=0.5",
                    f"--window-size=1400,{SHOT_HEIGHT}", f"--screenshot={shot}", "--dump-dom", url)
    assert proc.returncode == 0, proc.stderr[-2000:]
    # the page writes nothing to the console (errors, uncaught exceptions, logs)
    console = [line for line in proc.stderr.splitlines() if ":CONSOLE" in line]
    assert not console, console
    found = re.search(r'<pre id="selfcheck">(.*?)</pre>', proc.stdout, re.S)
    assert found and found.group(1).strip(), "the page's self-check did not run"
    check = json.loads(html.unescape(found.group(1)))
    assert check["errors"] == []
    assert len(check["images"]) >= len(FIGURES)
    bad = [img for img in check["images"] if not (img["ok"] and img["width"] > 0
                                                  and img["height"] > 0)]
    assert not bad, bad
    ids = [h["id"] for h in check["headings"]]
    assert ids == [s for s in rpt.SECTION_IDS if s in ids]  # in the documented order
    assert set(REQUIRED_SECTIONS) <= set(ids)
    assert {h["id"]: h["text"] for h in check["headings"]}["modal-analysis"] == "Modal analysis"
    assert {h["id"]: h["text"] for h in check["headings"]}["measured-vs-model"] == "Measured against the model"
    rows = check["frequency_rows"]
    want = modal_json["frequencies_hz"]
    assert [r["mode"] for r in rows[:10]] == list(range(1, 11))
    assert [r["hz"] for r in rows[:10]] == want[:10]
    assert [r["shown"] for r in rows[:10]] == [f"{f:.2f}" for f in want[:10]]

    height = int(min(max(check["height"], 1000), SHOT_HEIGHT))  # the part of the page in the shot
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size[0] == 700 and im.size[1] >= height // 2 - 1
        pixels = np.asarray(im.convert("L").resize((50, 400)))
        assert len(np.unique(pixels)) > 20  # not a blank page


def test_report_has_the_measured_section(report_dir: Path) -> None:
    """``--measured``/``--sensors``: the section of ``tbmdyn compare`` inside the default report, after
    the paper's (the record: tests/test_measured_report.py); the axial mode is identified within 1 %
    of where the record's 1 ms Newmark run puts it, with MAC >= 0.9."""
    from tbmdyn.analysis.synthetic import newmark_frequency
    from test_measured_report import DT

    text = (report_dir / "index.html").read_text(encoding="utf-8")
    assert text.index('<h2 id="against-the-paper">') < text.index('<h2 id="measured-vs-model">')
    for fig in ("stabilisation", "mac_matrix", "spectra_overlay"):
        assert (report_dir / "figures" / f"{fig}.svg").stat().st_size > 1000, fig
    pairs = pd.read_csv(report_dir / "data" / "model_vs_measured.csv")
    axial = pairs[pairs.model_mode == "3"].iloc[0]
    assert axial.status == "identified" and axial.mac >= 0.9
    assert abs(axial.identified_hz / float(newmark_frequency(axial.model_hz, DT)) - 1) < 0.01
    assert 'id="model-vs-measured"' in text and 'id="identified-modes"' in text


# --- bad input ----------------------------------------------------------------------------

def test_machine_file_with_error_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[cutterhead]\nsplit_mass = -5\n", encoding="utf-8")
    out = tmp_path / "out"
    proc = tbmdyn("report", "-c", str(bad), "-o", str(out))
    assert proc.returncode == 2
    line = one_error_line(proc)
    assert "bad.toml" in line and "split_mass" in line
    assert not out.exists()


def test_unwritable_output_exits_2(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory", encoding="utf-8")
    proc = tbmdyn("report", "-o", str(blocker / "sub" / "out"))
    assert proc.returncode == 2
    assert "--output" in one_error_line(proc)
    proc = tbmdyn("report", "-o", str(blocker))  # the output itself is a file
    assert proc.returncode == 2
    one_error_line(proc)
    assert blocker.read_text(encoding="utf-8") == "not a directory"
    # the library names its parameter; the command line names the flag
    for out in (blocker / "sub" / "out", blocker):
        with pytest.raises(InputError) as err:
            rpt.write_report(None, out)
        assert err.value.key == "out_dir"


def test_bad_options_exit_2(tmp_path: Path) -> None:
    proc = tbmdyn("report", "-o", str(tmp_path / "out"), "--export", "xlsx")
    assert proc.returncode == 2 and "--export" in one_error_line(proc)
    proc = tbmdyn("report", "-o", str(tmp_path / "out"), "--duration", "-1")
    assert proc.returncode == 2 and "--duration" in one_error_line(proc)
    assert not (tmp_path / "out").exists()
    for kwargs, key in (({"export": ["xlsx"]}, "export"), ({"duration": -1.0}, "duration")):
        with pytest.raises(InputError) as err:
            rpt.write_report(None, tmp_path / "out", **kwargs)
        assert err.value.key == key
    assert not (tmp_path / "out").exists()


def test_foreign_folder_is_never_replaced(tmp_path: Path) -> None:
    folder = tmp_path / "documents"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious", encoding="utf-8")
    with pytest.raises(InputError, match="holds no tbmdyn report"):
        rpt.write_report(None, folder)
    assert os.listdir(folder) == ["thesis.tex"]


def _old_report(path: Path) -> dict[str, str]:
    (path / "figures").mkdir(parents=True)
    (path / rpt.REPORT_MARKER).write_text("{}", encoding="utf-8")
    (path / "index.html").write_text("<html><body>old, complete report</body></html>",
                                     encoding="utf-8")
    (path / "figures" / "old.svg").write_text("<svg/>", encoding="utf-8")
    return {p.relative_to(path).as_posix(): p.read_text(encoding="utf-8")
            for p in path.rglob("*") if p.is_file()}


def test_interrupted_run_leaves_the_old_report_intact(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "report"
    before = _old_report(out)
    written = []

    def interrupted(*args, **kwargs):
        # midway: the frequency section's data (computed first) are already in the staging folder
        staging = [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
        written.extend(f.name for s in staging for f in s.rglob("*") if f.is_file())
        raise KeyboardInterrupt

    monkeypatch.setattr(ModalResult, "plot", interrupted)
    with pytest.raises(KeyboardInterrupt):
        rpt.write_report(None, out, duration=0.5)
    # figures' files are written by child processes (report/figure_jobs.py): at this instant the
    # first figures may still be in flight; the machine file and the first data files are there
    assert "machine.toml" in written and "frf_F_Y.csv" in written and "index.html" not in written
    after = {p.relative_to(out).as_posix(): p.read_text(encoding="utf-8")
             for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no staging left


def test_failed_first_run_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(schematic, "plot_schematic", boom)
    with pytest.raises(RuntimeError, match="disk on fire"):
        rpt.write_report(None, tmp_path / "report")
    assert list(tmp_path.iterdir()) == []


def test_swap_replaces_an_earlier_report(tmp_path: Path) -> None:
    out = tmp_path / "report"
    _old_report(out)
    staging = staging_dir(out)
    (staging / "index.html").write_text("new", encoding="utf-8")
    swap_into_place(staging, out)
    assert os.listdir(out) == ["index.html"]
    assert (out / "index.html").read_text(encoding="utf-8") == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


# --- optional parts -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def modal_report():
    return api.modal(api.load_machine(None))


def test_time_response_unavailable_is_stated(tmp_path: Path, monkeypatch, modal_report) -> None:
    def broken(machine, **kwargs):
        raise MemoryError("no room for the output")

    monkeypatch.setattr(api, "simulate", broken)
    warnings: list[str] = []
    sim, reason = run_simulation(modal_report.tbm.machine, 1.0, warnings)
    assert sim is None and reason.startswith("time response unavailable: ")
    page = Page(tmp_path)
    text = time_section(page, sim, reason, modal_report, 1.0)
    assert "time response unavailable" in text
    frame = rpt.paper_comparison(modal_report, None, reason)
    disp = frame[frame["quantity"].str.contains("displacement|axial|pinion (?:trans|long)")]
    assert len(disp) >= 6 and (disp["agreement"] == "n/a").all()


def test_failing_simulation_becomes_a_warning(monkeypatch, modal_report) -> None:
    def broken(machine, **kwargs):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(api, "simulate", broken)
    warnings: list[str] = []
    sim, reason = run_simulation(modal_report.tbm.machine, 1.0, warnings)
    assert sim is None and "solver exploded" in reason and warnings == [reason]


def test_studies_section_embeds_what_a_study_wrote(tmp_path: Path, monkeypatch,
                                                    modal_report) -> None:
    import tbmdyn.studies as studies
    calls = []

    def fake(name, machine, out_dir, **kwargs):
        calls.append((name, kwargs))
        if not kwargs:  # the quick call below checks only what reaches run_study: no figure to draw
            save_figure(modal_report.campbell.plot(), out_dir, name)
        (Path(out_dir) / f"{name}.csv").write_text("a,b\n1,2\n", encoding="utf-8")
        return fake_study(name)

    monkeypatch.setattr(studies, "run_study", fake)
    (tmp_path / "full").mkdir()
    (tmp_path / "quick").mkdir()
    page = Page(tmp_path / "full")
    text, status = studies_section(page, modal_report.tbm.machine, [])
    # --studies: the studies as run_study's defaults make them (every value, 3 seeds, 10 s per case)
    assert calls == [(n, {}) for n in studies.STUDIES] and status == "ok"
    assert "Quick studies" not in text
    calls.clear()
    quick_text, _ = studies_section(Page(tmp_path / "quick"), modal_report.tbm.machine, [], quick_duration=1.5)
    # --studies-quick: tbmdyn study --quick --replicates 1 --duration 1.5 --transient 0.5 (a third)
    assert [n for n, _ in calls] == list(studies.STUDIES)
    for _, kwargs in calls:
        assert kwargs["quick"] is True and kwargs["replicates"] == 1
        assert (kwargs["run"].duration, kwargs["run"].transient_s) == (1.5, 0.5)
    assert "Quick studies:" in quick_text and "1.5 s of machine time per case" in quick_text
    for name in studies.STUDIES:
        assert f'src="studies/{name}/{name}.svg"' in text
        assert f'id="study-{name}-findings"' in text
    assert text.count("<b>fake study</b> (paper Fig. 0)") == len(studies.STUDIES)
    assert text.count("<p>two cases</p>") == len(studies.STUDIES)


def fake_study(name: str) -> StudyResult:
    """A study result as :func:`tbmdyn.studies.run_study` returns it, with one finding."""
    findings = pd.DataFrame([{"quantity": "q", "ours": "1", "paper": "2", "note": ""}])
    return StudyResult(name=name, title="fake study", figure_ref="Fig. 0", data=pd.DataFrame({"a": [1.0]}),
                       summary=pd.DataFrame({"a": [1.0]}), findings=findings,
                       settings={"description": "two cases"})


# --- plot functions -----------------------------------------------------------------------

def test_plot_functions_return_figures(modal_report) -> None:
    from matplotlib.figure import Figure

    for fig in (schematic.plot_schematic(modal_report.tbm),
                modal_report.modes.plot("energy"),
                modal_report.modes.plot("shapes", n=3),
                modal_report.campbell.plot()):
        assert isinstance(fig, Figure)
    shapes = modal_report.modes.plot("shapes", n=3)
    assert shapes.axes[-1].get_xlabel() == "degree of freedom"
    camp = modal_report.campbell.plot().axes[0]
    assert camp.get_xlabel() == "cutterhead speed (rpm)" and "Hz" in camp.get_ylabel()


def test_modal_plot_energy_and_shapes(modal_report) -> None:
    modes = modal_report.modes
    heat = modes.plot("energy")
    ax, cbar = heat.axes  # the heat map and its colour bar
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("mode number", "body")
    assert [t.get_text() for t in ax.get_yticklabels()] == list(modes.bodies)
    assert ax.images[0].get_array().shape == (len(modes.bodies), modes.n_modes)
    assert "(−)" in cbar.get_ylabel()
    assert modes.plot("energy", n=10).axes[0].images[0].get_array().shape == (len(modes.bodies), 10)

    shapes = modes.plot("shapes", n=4)
    assert len(shapes.axes) == 4
    elastic = [k for k in range(modes.n_modes) if not modes.rigid[k]][:4]
    assert [a.get_title(loc="left") for a in shapes.axes] == [
        f"mode {k + 1}: {modes.frequencies_hz[k]:.2f} Hz, {modes.classes[k]}" for k in elastic]
    assert [t.get_text() for t in shapes.axes[-1].get_xticklabels()] == list(modes.dofs)
    assert len(modes.plot("shapes").axes) == 6
    with pytest.raises(ValueError, match="kind"):
        modes.plot("heat")


def test_campbell_plot_has_a_line_per_order(modal_report) -> None:
    camp = modal_report.campbell
    ax = camp.plot().axes[0]
    labels = [line.get_label() for line in ax.lines]
    assert [lb for lb in labels if lb in {o.name for o in camp.orders}] == [o.name for o in camp.orders]
    assert len(camp.orders) == 4
    assert ax.get_yscale() == "linear" and ax.get_ylim()[0] == 0.0
    # the orders are rays from the origin; each order's crossings are circles in its colour
    rays = {line.get_label(): line for line in ax.lines if line.get_label() in {o.name for o in camp.orders}}
    for o in camp.orders:
        x, y = rays[o.name].get_data()
        assert x[0] == y[0] == 0.0 and y[-1] == pytest.approx(o.multiple * x[-1] / 60.0)
    markers = [line for line in ax.lines if line.get_marker() == "o"]
    assert sum(len(m.get_xdata()) for m in markers) == len(camp.crossings)
    for m in markers:
        order = next(o for o in camp.orders if rays[o.name].get_color() == m.get_markeredgecolor())
        np.testing.assert_allclose(m.get_ydata(), order.multiple * np.asarray(m.get_xdata()) / 60.0, rtol=1e-9)
    assert any(lb == f"operating speed {camp.operating_speed_rpm:g} rpm" for lb in labels)
    assert ax.get_xlim() == pytest.approx((0.0, 1.04 * camp.speed_range_rpm[1]))
    # f_max cuts the elastic natural frequencies drawn and says how many are hidden
    low = camp.plot(f_max=30.0).axes[0]
    hidden = int(np.sum(~camp.rigid & (camp.frequencies_hz > 30.0)))
    assert f"{hidden} modes above 30 Hz not shown" in low.get_title()
    assert f"{int(np.sum(~camp.rigid & (camp.frequencies_hz > 2 * 174 * 7 / 60)))} higher modes lie above every " \
        "order" in ax.get_title()
    assert low.get_ylim()[1] == pytest.approx(30.0 * 1.05)


@pytest.fixture(scope="module")
def short_sim(modal_report):
    return api.simulate(modal_report.tbm.machine, duration=0.5)


def test_response_plot_time_loads_spectra(short_sim) -> None:
    sim = short_sim
    fig = sim.plot("time", dofs=["center.z", "center.rz", "pinion1.h"])
    shown = [a for a in fig.axes if a.get_visible()]
    assert [a.get_title(loc="left") for a in shown] == ["center.z (mm)", "center.rz (mrad)", "pinion1.h (mm)"]
    assert all(a.get_xlabel() == "time (s)" for a in shown)
    z = shown[0].lines[0].get_ydata()
    assert np.max(np.abs(z)) == pytest.approx(np.max(np.abs(sim.select("center.z").to_numpy())) * 1e3)
    assert sum(a.get_visible() for a in sim.plot("time").axes) == len(sim.dofs)

    loads = [a for a in sim.plot("loads").axes if a.get_visible()]
    assert len(loads) == len(LOAD_NAMES) == 6
    assert [a.get_ylabel() for a in loads] == ["kN", "kN·m", "kN·m", "kN·m", "kN", "kN"]
    assert [a.get_title(loc="left").split("  (")[0] for a in loads] == [LOAD_TITLES[n] for n in LOAD_NAMES]

    spectra = sim.plot("spectra", mesh_frequency_hz=18.15, f_max=60.0)
    panels = [a for a in spectra.axes if a.get_visible()]
    assert [a.get_title(loc="left") for a in panels] == bodies_of(sim.dofs)
    assert "Hz" in panels[0].get_ylabel() and panels[-1].get_xlabel() == "frequency (Hz)"
    for ax, body in zip(panels, bodies_of(sim.dofs), strict=True):  # the legend carries the units
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [
            f"{direction_of(d)} ({display_unit(d)[1]})" for d in dofs_of(body, sim.dofs)]
    center = panels[bodies_of(sim.dofs).index("center")]
    assert "rz (mrad)" in [t.get_text() for t in center.get_legend().get_texts()]
    assert all(line.get_xdata().max() <= 60.0 for line in panels[0].lines if line.get_label()[0] != "_")
    with pytest.raises(ValueError, match="kind"):
        sim.plot("psd")


def test_spectra_frame_is_the_spectrum_of_every_dof(short_sim) -> None:
    frame = short_sim.spectra_frame()
    assert list(frame.columns) == list(short_sim.dofs) and frame.index.name == "frequency_hz"
    one = short_sim.spectrum("ring.z")
    np.testing.assert_array_equal(frame["ring.z"].to_numpy(), one.to_numpy())
    np.testing.assert_array_equal(frame.index.to_numpy(), one.index.to_numpy())


def test_decimate_keeps_the_peaks() -> None:
    t = np.linspace(0, 1, 100_001)
    y = np.sin(2 * np.pi * 50 * t)
    y[12_345] = 7.0
    tt, yy = decimate(t, y, 1000)
    assert len(tt) <= 1000 and yy.max() == 7.0 and yy.min() == pytest.approx(-1.0, abs=1e-3)
    assert np.all(np.diff(tt) >= 0)


def test_copying_the_folder_keeps_it_working(report_dir: Path, tmp_path: Path) -> None:
    copy = tmp_path / "moved"
    shutil.copytree(report_dir, copy)
    text = (copy / "index.html").read_text(encoding="utf-8")
    markup = re.sub(r"<script\b[^>]*>.*?</script>", "", text, flags=re.S)  # the page's, not its scripts' strings
    for ref in re.findall(r'src="([^"]+)"', markup):
        assert (copy / ref).is_file()


def test_a_study_that_does_not_apply_leaves_the_others(tmp_path: Path, monkeypatch, modal_report) -> None:
    # e.g. the mass-ratio study on a machine without four splits: it used to abort the whole report
    import tbmdyn.studies as studies

    def fake(name, machine, out_dir):
        if name == "mass-ratio":
            raise InputError("needs the four-split cutterhead", source="study", key="cutterhead.split_count")
        return fake_study(name)

    monkeypatch.setattr(studies, "run_study", fake)
    warnings: list[str] = []
    text, status = studies_section(Page(tmp_path), modal_report.tbm.machine, warnings)
    assert status == "partial" and len(warnings) == 1 and "four-split" in warnings[0]
    assert "four-split" in text and text.count('class="scroll"') == len(studies.STUDIES) - 1
