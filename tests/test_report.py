"""The HTML report: generated once through the command line, then checked on disk and in a real
headless Chromium; bad input and interruption leave no half-written report behind."""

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

from tbmdyn import api
from tbmdyn.output import plots
from tbmdyn.output import report as rpt
from tbmdyn.style import save_figure

CHROMIUM = Path("/usr/bin/chromium")
REQUIRED_SECTIONS = ["machine", "modal-analysis", "resonance", "time-response",
                     "against-the-paper", "files"]
FIGURES = ["schematic", "energy_heatmap", "mode_shapes", "campbell", "loads", "time_histories",
           "spectra"]
DURATION_S = "2"


def tbmdyn(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """Run the command line (stdout/stderr are pipes, so it is not on a terminal)."""
    env = {**os.environ, "COLUMNS": "120"}
    env.pop("TBMDYN_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "tbmdyn.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def one_error_line(proc: subprocess.CompletedProcess) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("tbmdyn: error: "), lines[0]
    assert "Traceback" not in proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "out"
    proc = tbmdyn("report", "-o", str(out), "--duration", DURATION_S, "--export", "mat")
    assert proc.returncode == 0, proc.stderr
    # not a terminal: no progress output, only the final line
    assert proc.stderr.strip().splitlines()[-1].startswith("wrote "), proc.stderr
    assert "report:" not in proc.stderr
    return out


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
        for ext in ("svg", "png"):
            path = report_dir / "figures" / f"{stem}.{ext}"
            assert path.is_file() and path.stat().st_size > 1000, path
        assert f'src="figures/{stem}.svg"' in text
    for name in ("frequencies", "energy_by_body", "mode_shapes", "gears", "crossings",
                 "campbell_orders", "parameters", "links", "paper_comparison", "loads",
                 "displacement", "spectra", "body_summary", "dof_summary"):
        assert (report_dir / "data" / f"{name}.csv").is_file(), name
    for sid in REQUIRED_SECTIONS:
        assert f'<h2 id="{sid}">' in text
    # no network: nothing fetched from elsewhere, every local reference exists
    assert not re.search(r'(?:src|href)="(?:https?:)?//', text)
    for ref in re.findall(r'(?:src|href)="([^"#][^"]*)"', text):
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
    np.testing.assert_array_equal(mat["frequencies_hz"].ravel(), modal_json["frequencies_hz"])
    assert [str(d[0]) for d in mat["dofs"].ravel()] == modal_json["dofs"]
    assert mat["displacement"].shape == (mat["time"].size, n)
    assert mat["loads"].shape == (mat["load_time"].size, 6)


# --- in the browser -----------------------------------------------------------------------

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--hide-scrollbars"]


def chromium(profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(not CHROMIUM.exists(), reason="headless Chromium not installed at "
                    "/usr/bin/chromium (Debian: apt-get install chromium)")
def test_report_in_headless_chromium(report_dir: Path, modal_json: dict, tmp_path: Path) -> None:
    url = (report_dir / "index.html").resolve().as_uri()
    proc = chromium(tmp_path / "profile", "--enable-logging=stderr", "--v=0", "--dump-dom", url)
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
    rows = check["frequency_rows"]
    want = modal_json["frequencies_hz"]
    assert [r["mode"] for r in rows[:10]] == list(range(1, 11))
    assert [r["hz"] for r in rows[:10]] == want[:10]
    assert [r["shown"] for r in rows[:10]] == [f"{f:.2f}" for f in want[:10]]

    shot = tmp_path / "report-full-page.png"
    height = int(min(max(check["height"], 1000), 30000))
    proc = chromium(tmp_path / "profile", "--force-device-scale-factor=0.5",
                    f"--window-size=1400,{height}", f"--screenshot={shot}", url)
    assert proc.returncode == 0, proc.stderr[-2000:]
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size[0] == 700 and im.size[1] >= height // 2 - 1
        pixels = np.asarray(im.convert("L").resize((50, 400)))
        assert len(np.unique(pixels)) > 20  # not a blank page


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


def test_bad_options_exit_2(tmp_path: Path) -> None:
    proc = tbmdyn("report", "-o", str(tmp_path / "out"), "--export", "xlsx")
    assert proc.returncode == 2 and "--export" in one_error_line(proc)
    proc = tbmdyn("report", "-o", str(tmp_path / "out"), "--duration", "-1")
    assert proc.returncode == 2 and "--duration" in one_error_line(proc)
    assert not (tmp_path / "out").exists()


def test_foreign_folder_is_never_replaced(tmp_path: Path) -> None:
    folder = tmp_path / "documents"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious", encoding="utf-8")
    with pytest.raises(rpt.InputError, match="holds no tbmdyn report"):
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
        # midway: the schematic and the machine data are already in the staging folder
        staging = [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
        written.extend(f.name for s in staging for f in s.rglob("*") if f.is_file())
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "plot_energy_heatmap", interrupted)
    with pytest.raises(KeyboardInterrupt):
        rpt.write_report(None, out, duration=0.5)
    assert "schematic.svg" in written and "index.html" not in written
    after = {p.relative_to(out).as_posix(): p.read_text(encoding="utf-8")
             for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no staging left


def test_failed_first_run_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(plots, "plot_schematic", boom)
    with pytest.raises(RuntimeError, match="disk on fire"):
        rpt.write_report(None, tmp_path / "report")
    assert list(tmp_path.iterdir()) == []


def test_swap_replaces_an_earlier_report(tmp_path: Path) -> None:
    out = tmp_path / "report"
    _old_report(out)
    staging = rpt._staging_dir(out)
    (staging / "index.html").write_text("new", encoding="utf-8")
    rpt._swap_into_place(staging, out)
    assert os.listdir(out) == ["index.html"]
    assert (out / "index.html").read_text(encoding="utf-8") == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


# --- optional parts -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def modal_report():
    return api.modal(api.load_machine(None))


def test_time_response_unavailable_is_stated(tmp_path: Path, monkeypatch, modal_report) -> None:
    monkeypatch.delattr(api, "simulate", raising=False)
    warnings: list[str] = []
    td, reason = rpt._run_simulation(modal_report.tbm.machine, 1.0, warnings)
    assert td is None and reason.startswith("time response unavailable: ")
    page = rpt._Page(tmp_path)
    text = rpt._time_section(page, td, reason, modal_report, 1.0)
    assert "time response unavailable" in text
    frame = rpt.paper_comparison(modal_report, None, reason)
    disp = frame[frame["quantity"].str.contains("displacement|axial|pinion (?:trans|long)")]
    assert len(disp) >= 6 and (disp["agreement"] == "n/a").all()


def test_failing_simulation_becomes_a_warning(monkeypatch, modal_report) -> None:
    def broken(machine, **kwargs):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(api, "simulate", broken)
    warnings: list[str] = []
    td, reason = rpt._run_simulation(modal_report.tbm.machine, 1.0, warnings)
    assert td is None and "solver exploded" in reason and warnings == [reason]


def test_studies_section_embeds_what_a_study_wrote(tmp_path: Path, monkeypatch,
                                                    modal_report) -> None:
    import tbmdyn.studies as studies
    calls = []

    class Result:
        def __init__(self) -> None:
            self.title = "fake study"
            self.figure_ref = "Fig. 0"
            self.settings = {"description": "two cases"}
            self.findings = pd.DataFrame([{"quantity": "q", "ours": "1", "paper": "2",
                                           "note": ""}])

    def fake(name, machine, out_dir):
        calls.append(name)
        fig = plots.plot_campbell(modal_report.campbell, modal_report.modes)
        save_figure(fig, out_dir, name)
        (Path(out_dir) / f"{name}.csv").write_text("a,b\n1,2\n", encoding="utf-8")
        return Result()

    monkeypatch.setattr(studies, "run_study", fake)
    page = rpt._Page(tmp_path)
    text, status = rpt._studies_section(page, modal_report.tbm.machine, [])
    assert calls == list(studies.STUDIES) and status == "ok"
    for name in studies.STUDIES:
        assert f'src="studies/{name}/{name}.svg"' in text
        assert f'id="study-{name}-findings"' in text


# --- plot functions -----------------------------------------------------------------------

def test_plot_functions_return_figures(modal_report) -> None:
    from matplotlib.figure import Figure

    for fig in (plots.plot_schematic(modal_report.tbm),
                plots.plot_energy_heatmap(modal_report.modes),
                plots.plot_mode_shapes(modal_report.modes, 3),
                plots.plot_campbell(modal_report.campbell, modal_report.modes)):
        assert isinstance(fig, Figure)
    shapes = plots.plot_mode_shapes(modal_report.modes, 3)
    assert shapes.axes[-1].get_xlabel() == "degree of freedom"
    camp = plots.plot_campbell(modal_report.campbell, modal_report.modes).axes[0]
    assert camp.get_xlabel() == "cutterhead speed (rpm)" and "Hz" in camp.get_ylabel()


def test_decimate_keeps_the_peaks() -> None:
    t = np.linspace(0, 1, 100_001)
    y = np.sin(2 * np.pi * 50 * t)
    y[12_345] = 7.0
    tt, yy = plots.decimate(t, y, 1000)
    assert len(tt) <= 1000 and yy.max() == 7.0 and yy.min() == pytest.approx(-1.0, abs=1e-3)
    assert np.all(np.diff(tt) >= 0)


def test_copying_the_folder_keeps_it_working(report_dir: Path, tmp_path: Path) -> None:
    copy = tmp_path / "moved"
    shutil.copytree(report_dir, copy)
    text = (copy / "index.html").read_text(encoding="utf-8")
    for ref in re.findall(r'src="([^"]+)"', text):
        assert (copy / ref).is_file()


def test_a_study_that_does_not_apply_leaves_the_others(tmp_path: Path, monkeypatch, modal_report) -> None:
    # e.g. the mass-ratio study on a machine without four splits: it used to abort the whole report
    import tbmdyn.studies as studies
    from tbmdyn.errors import InputError

    def fake(name, machine, out_dir):
        if name == "mass-ratio":
            raise InputError("needs the four-split cutterhead", source="study", key="cutterhead.split_count")
        return pd.DataFrame({"a": [1.0]})

    monkeypatch.setattr(studies, "run_study", fake)
    warnings: list[str] = []
    text, status = rpt._studies_section(rpt._Page(tmp_path), modal_report.tbm.machine, warnings)
    assert status == "partial" and len(warnings) == 1 and "four-split" in warnings[0]
    assert "four-split" in text and text.count('class="scroll"') == len(studies.STUDIES) - 1
