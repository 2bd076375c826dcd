"""The interactive report (issue 14): what the figures draw, checked against independent
computations, and the single-file report driven in a real headless Chromium (every figure
renders, a scripted drag zooms, the file opens alone); screenshots go to tests/artifacts/."""

from __future__ import annotations

import html
import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
from typer.testing import CliRunner

from tbmdyn import api
from tbmdyn.analysis.elastic import elastic_motion, separation_hz
from tbmdyn.analysis.figures.campbell import campbell_top_hz
from tbmdyn.analysis.figures.mode_views import DRAWN_FRACTION, MAX_DRAWN_ANGLE, mode_views, modes_that_matter
from tbmdyn.analysis.figures.panels import body_panels
from tbmdyn.analysis.figures.web_campbell import web_campbell
from tbmdyn.analysis.figures.web_modes import PHASES_DEG, web_mode_shape
from tbmdyn.analysis.figures.web_response import web_spectra, web_time_histories
from tbmdyn.cli import app
from tbmdyn.model.labels import display_unit
from tbmdyn.report import pack_report
from tbmdyn.report.interactive import to_json
from tbmdyn.report.sections.resonance import crossing_groups
from test_report import CHROMIUM, CHROMIUM_FLAGS, require_chromium

ARTIFACTS = Path(__file__).parent / "artifacts"
WIDTH = 1400  # CSS px: the same layout in the run that measures the figures and the one that shoots them
VIRTUAL_TIME = "--virtual-time-budget=20000"  # let the page's load handlers and Plotly finish


def chromium(profile: Path, *args: str) -> subprocess.CompletedProcess:
    """Headless Chromium as the report tests drive it, with time for a page of some 25 MB."""
    return subprocess.run([str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
                          capture_output=True, text=True, timeout=400)


@pytest.fixture(scope="module")
def report() -> api.ModalReport:
    return api.modal(api.load_machine(None))


# --- Campbell -------------------------------------------------------------------------------

def test_campbell_rays_are_straight_and_modes_are_every_one_below_twice_the_top_mesh(report) -> None:
    machine = report.tbm.machine
    fig = web_campbell(report.campbell, report.modes.classes)
    assert fig["layout"]["xaxis"]["type"] == fig["layout"]["yaxis"]["type"] == "linear"
    rays = [d for d in fig["data"] if d["meta"]["kind"] == "order"]
    assert len(rays) == 4
    for d in rays:  # a ray from the origin with slope multiple / 60 (Hz per rpm)
        assert d["x"][0] == d["y"][0] == 0.0
        assert d["y"][1] == pytest.approx(d["meta"]["multiple"] * d["x"][1] / 60.0, rel=1e-12)
    top = 2 * machine.ring.teeth * machine.operation.speed_range_rpm[1] / 60.0
    assert campbell_top_hz(report.campbell) == pytest.approx(top, rel=1e-12)
    # independent reference: the generalized eigenproblem of the assembled matrices (scipy)
    mats = report.tbm.matrices
    w2 = scipy.linalg.eigh(mats.K, mats.M, eigvals_only=True)
    f_ref = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
    want = [i + 1 for i, f in enumerate(f_ref) if 1e-3 < f <= top]
    modes = next(d for d in fig["data"] if d["meta"]["kind"] == "modes")
    assert modes["meta"]["modes"] == want
    drawn = sorted({y for y in modes["y"] if y is not None})
    np.testing.assert_allclose(drawn, sorted(set(np.round(f_ref[np.array(want) - 1], 12))), rtol=1e-6)
    # the figure reaches the 17.6 Hz cutterhead/drive mode, which the log axis used to crowd
    assert any(abs(y - 17.56) < 0.05 for y in drawn)


def test_campbell_crossings_sit_on_their_ray_at_a_natural_frequency_in_its_colour(report) -> None:
    fig = web_campbell(report.campbell)
    rays = {d["name"]: d for d in fig["data"] if d["meta"]["kind"] == "order"}
    f = report.modes.frequencies_hz
    n_marked = 0
    for d in (d for d in fig["data"] if d["meta"]["kind"] == "crossings"):
        ray = rays[d["meta"]["order"]]
        assert d["marker"]["color"] == ray["line"]["color"]
        for x, y, text in zip(d["x"], d["y"], d["text"], strict=True):
            mode = int(text.split()[1])
            assert y == pytest.approx(f[mode - 1], rel=1e-12)
            assert y == pytest.approx(ray["meta"]["multiple"] * x / 60.0, rel=1e-9)
            n_marked += 1
    assert n_marked == len(report.campbell.crossings)
    ax = report.campbell.plot().axes[0]
    assert ax.get_yscale() == "linear"
    assert ax.get_ylim()[0] == 0.0


def test_speed_table_lists_each_order_and_speed_once_with_all_its_modes(report) -> None:
    groups = crossing_groups(report.campbell.crossings)
    keys = [(round(g[0].speed_rpm, 2), g[0].order) for g in groups]
    assert len(keys) == len(set(keys))
    assert sum(len(g) for g in groups) == len(report.campbell.crossings)
    # the motors' five equal 9.00 Hz modes meet the 2x mesh at one speed: one row, modes 4-8
    row = next(g for g in groups if g[0].order.startswith("2x") and abs(g[0].frequency_hz - 9.0) < 0.01)
    assert [c.mode for c in row] == [4, 5, 6, 7, 8]
    speeds = report.campbell.speeds_to_avoid_rpm
    assert len(speeds) == len(set(speeds))


# --- mode shapes on the machine ------------------------------------------------------------

def _unit_shape(report, label: str) -> np.ndarray:
    shape = np.zeros(len(report.tbm.dofs))
    shape[report.tbm.dofs.index(label)] = 1.0
    return shape


def test_a_translation_moves_its_body_rigidly_by_the_drawn_fraction(report) -> None:
    bodies, scale = mode_views(report.tbm, _unit_shape(report, "center.x"))
    radius = report.tbm.machine.cutterhead.diameter / 2
    assert scale == pytest.approx(DRAWN_FRACTION * radius, rel=1e-12)  # unit shape, largest motion 1
    for b in bodies:
        moved = np.concatenate([b.dfx, b.dfy, b.dsz, b.dsy])
        moved = moved[np.isfinite(moved)]
        if b.name == "center":
            np.testing.assert_allclose(b.dfx[np.isfinite(b.dfx)], DRAWN_FRACTION * radius, rtol=1e-12)
            np.testing.assert_allclose(b.dfy[np.isfinite(b.dfy)], 0.0, atol=1e-15)
        else:
            np.testing.assert_allclose(moved, 0.0, atol=1e-15)


def test_a_rotation_turns_the_spoke_and_a_tilt_tilts_the_disc(report) -> None:
    center = next(b for b in mode_views(report.tbm, _unit_shape(report, "center.rz"))[0] if b.name == "center")
    # small rotation rz of a point (x, y) about the centre: (-rz y, rz x); the spoke tip sits at (r, 0)
    tip = len(center.fx0) - 1
    r = center.fx0[tip]
    assert center.dfx[tip] == pytest.approx(0.0, abs=1e-15)
    assert center.dfy[tip] > 0 and center.dfy[tip] == pytest.approx(
        np.nanmax(np.hypot(center.dfx, center.dfy)), rel=1e-12)
    ring = next(b for b in mode_views(report.tbm, _unit_shape(report, "ring.rx"))[0] if b.name == "ring")
    # rotation rx about X carries (0, y, 0) to (0, y, rx y): the disc's ends move axially, oppositely
    assert ring.sy0[0] < 0 < ring.sy0[1]
    assert ring.dsz[0] == pytest.approx(-ring.dsz[1], rel=1e-12) and ring.dsz[1] > 0
    np.testing.assert_allclose(ring.dsz / ring.sy0, ring.dsz[1] / ring.sy0[1], rtol=1e-12)
    assert r > 0
    # a small body's spin is drawn as a turn of at most MAX_DRAWN_ANGLE; its circle does not move
    motor = next(b for b in mode_views(report.tbm, _unit_shape(report, "motor1.rz"))[0] if b.name == "motor1")
    spoke = motor.fx0[-1] - motor.fx0[-2]
    assert motor.dfy[-1] == pytest.approx(MAX_DRAWN_ANGLE * spoke, rel=1e-12)
    np.testing.assert_allclose(motor.dfx[:-3], 0.0, atol=1e-15)
    np.testing.assert_allclose(motor.dfy[:-3], 0.0, atol=1e-15)


def test_phase_frames_are_the_shape_times_cos_phase(report) -> None:
    fig = web_mode_shape(report.tbm, report.modes, 9)
    assert [f["name"] for f in fig["frames"]] == [str(p) for p in PHASES_DEG]
    moving = [d for d in fig["data"] if d["meta"]["kind"] == "deformed"]
    frames = {int(f["name"]): f["data"] for f in fig["frames"]}
    bodies, _ = mode_views(report.tbm, report.modes.shapes[:, 9])
    fronts = [b for b in bodies if b.fx0.size]
    for k, b in enumerate(fronts):
        assert moving[k]["meta"]["body"] == b.name
        for p in (0, 90, 180, 240):
            c = math.cos(math.radians(p))
            np.testing.assert_allclose(frames[p][k]["x"], b.fx0 + c * b.dfx, rtol=0, atol=1e-12)
            np.testing.assert_allclose(frames[p][k]["y"], b.fy0 + c * b.dfy, rtol=0, atol=1e-12)


def test_the_modes_that_matter_are_each_class_lowest_and_the_ones_near_the_operating_speed(report) -> None:
    modes, camp = report.modes, report.campbell
    picked = modes_that_matter(modes, camp)
    cls = [c.split(":")[0] for c in modes.classes]
    for c in {cls[i] for i in range(modes.n_modes) if not modes.rigid[i]}:
        lowest = min((i for i in range(modes.n_modes) if cls[i] == c and not modes.rigid[i]),
                     key=lambda i: modes.frequencies_hz[i])
        assert lowest in picked, c
    n = camp.operating_speed_rpm
    near = {c.mode - 1 for c in camp.crossings if abs(c.speed_rpm - n) <= 0.2 * n}
    assert near and near <= set(picked)  # mode 9 (17.56 Hz) crosses the mesh at 6.05 rpm
    f = modes.frequencies_hz
    for a in picked:  # no repeated frequency of one class twice
        assert not any(b != a and cls[a] == cls[b] and abs(f[a] - f[b]) <= 0.005 * f[a] for b in picked)


# --- elastic motion, time histories and spectra -------------------------------------------

def test_elastic_motion_removes_the_drift_and_keeps_the_vibration() -> None:
    t = np.arange(0.0, 12.0, 1e-3)
    vib = 1e-4 * np.sin(2 * np.pi * 17.56 * t)
    drift = 2e-2 * t + 5e-3 * np.sin(2 * np.pi * 0.3 * t)  # rigid rotation and a slow loop wander
    cutoff = separation_hz(0.5, 8.8)
    y = elastic_motion(t, (vib + drift)[:, None], cutoff)[:, 0]
    inner = slice(2000, -2000)  # the zero-phase filter's ends (2 s, 4 cutoff periods) left out
    # 4th-order Butterworth forwards and backwards, low-pass |H|^2 = 1 / (1 + (f/fc)^8): at 17.56 Hz
    # 4e-8 of the vibration is lost; the 0.3 Hz wander is left at (0.3/2.1)^8 ~ 2e-7 of its 5 mm, 1e-9 m;
    # the ramp passes the low-pass exactly. 1e-7 m (0.1 % of the vibration) is ample for round-off.
    np.testing.assert_allclose(y[inner], vib[inner], rtol=0, atol=1e-7)


def test_panels_have_one_unit_each_and_spectra_mark_modes_and_mesh(report) -> None:
    dofs = report.tbm.dofs
    panels = body_panels(dofs)
    assert sorted(d for p in panels for d in p.dofs) == sorted(dofs)
    for p in panels:
        assert {display_unit(d)[1] for d in p.dofs} == {p.unit}
    f = np.linspace(0.0, 150.0, 301)
    spectra = pd.DataFrame({d: np.full(f.size, 1e-10) for d in dofs}, index=f)
    elastic = [float(x) for x, r in zip(report.modes.frequencies_hz, report.modes.rigid, strict=True) if not r]
    mesh = float(report.gears.loc["ring gear", "mesh_frequency_hz"])
    fig = web_spectra(spectra, elastic, mesh, f_max=120.0)
    n_panels = len(panels)
    natural = [s["x0"] for s in fig["layout"]["shapes"] if s["meta"] == "natural"]
    assert len(natural) == n_panels * sum(1 for x in elastic if x <= 120.0)
    meshes = sorted({round(s["x0"], 9) for s in fig["layout"]["shapes"] if s["meta"] == "mesh"})
    assert meshes == [round(h * mesh, 9) for h in range(1, int(120.0 // mesh) + 1)]
    for k, p in enumerate(panels):
        axis = fig["layout"]["yaxis" + ("" if k == 0 else str(k + 1))]
        assert axis["title"]["text"] == f"{p.unit}²/Hz" and axis["type"] == "log"
    # values in display units: 1e-10 m^2/Hz is 1e-4 mm^2/Hz
    assert fig["data"][0]["y"][0] == pytest.approx(1e-10 * 1e6)
    t = np.linspace(0, 1, 2001)
    th = web_time_histories(t, np.ones((t.size, len(dofs))) * 1e-3, dofs, 2.1)
    assert "drift below 2.10 Hz removed" in th["layout"]["title"]["text"]
    assert all(len(d["x"]) <= 1200 for d in th["data"])


def test_figure_json_is_strict() -> None:
    text = to_json({"data": [{"y": np.array([1.0, np.nan, np.inf])}], "layout": {"t": "</script>"}})

    def refuse(name: str) -> None:
        raise AssertionError(f"non-strict JSON constant {name}")

    assert json.loads(text, parse_constant=refuse) == {"data": [{"y": [1, None, None]}],
                                                        "layout": {"t": "</script>"}}
    assert "</" not in text


# --- the single-file report in headless Chromium -------------------------------------------

ZOOM_PROBE = """
<script>
window.addEventListener("load", function () { setTimeout(function () {
  window.tbmdynPlots.done.then(function () {
    var gd = document.getElementById("plot-campbell");
    var before = gd._fullLayout.xaxis.range.slice();
    var drag = gd.querySelector(".nsewdrag");
    var box = drag.getBoundingClientRect();
    var x0 = box.left + 0.25 * box.width, x1 = box.left + 0.5 * box.width;
    var y0 = box.top + 0.3 * box.height, y1 = box.top + 0.7 * box.height;
    function fire(target, type, x, y) {
      target.dispatchEvent(new MouseEvent(type, {bubbles: true, cancelable: true, clientX: x, clientY: y,
                                                 button: 0, buttons: type === "mouseup" ? 0 : 1, view: window}));
    }
    fire(drag, "mousedown", x0, y0);
    fire(document, "mousemove", (x0 + x1) / 2, (y0 + y1) / 2);
    fire(document, "mousemove", x1, y1);
    fire(document, "mouseup", x1, y1);
    setTimeout(function () {
      document.getElementById("zoomcheck").textContent = JSON.stringify({
        before: before, after: gd._fullLayout.xaxis.range.slice(),
        yafter: gd._fullLayout.yaxis.range.slice()});
    }, 500);
  });
}, 0); });
</script>
<pre id="zoomcheck"></pre>
"""


@pytest.fixture(scope="module")
def single_file(shared_report: Path, tmp_path_factory) -> Path:
    """The suite's one report folded into one file, as ``write_report(..., single_file=True)`` folds
    its folder (the same function; that path itself is run by ``write_report``'s example)."""
    out = tmp_path_factory.mktemp("single") / "report.html"
    res = pack_report(shared_report, out)
    assert res.index == out and res.single_file and res.size_bytes == out.stat().st_size
    assert not [p for p in out.parent.iterdir() if p != out], "staging or side files left behind"
    return out


def _selfcheck(dom: str) -> dict:
    found = re.search(r'<pre id="selfcheck">(.*?)</pre>', dom, re.S)
    assert found and found.group(1).strip(), "the page's self-check did not run"
    return json.loads(html.unescape(found.group(1)))


@pytest.fixture(scope="module")
def alone(single_file: Path, tmp_path_factory) -> Path:
    """The single file copied into an empty folder, as a mail attachment would be saved."""
    folder = tmp_path_factory.mktemp("alone")
    shutil.copy(single_file, folder / "mailed.html")
    return folder / "mailed.html"


@pytest.fixture(scope="module")
def opened(alone: Path, tmp_path_factory) -> subprocess.CompletedProcess:
    """The page opened alone in headless Chromium, with the zoom probe added (a drag on the Campbell
    diagram once every figure has rendered); its DOM dumped."""
    require_chromium()
    probe = alone.parent / "probe.html"
    probe.write_text(alone.read_text(encoding="utf-8").replace("</body>", ZOOM_PROBE + "</body>"), encoding="utf-8")
    proc = chromium(tmp_path_factory.mktemp("profile"), "--enable-logging=stderr", "--v=0", VIRTUAL_TIME,
                    f"--window-size={WIDTH},1000", "--dump-dom", probe.as_uri())
    probe.unlink()
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


def test_single_file_refers_to_no_other_file(alone: Path) -> None:
    assert [p.name for p in alone.parent.iterdir()] == ["mailed.html"]
    text = alone.read_text(encoding="utf-8")
    markup = re.sub(r"<script\b[^>]*>.*?</script>", "", text, flags=re.S)
    refs = re.findall(r'(?:src|href)="([^"]*)"', markup)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), [r[:40] for r in refs if
                                                                       not r.startswith(("data:", "#"))]
    assert "<script src" not in text  # Plotly's script is inline, once
    scripts = re.findall(r"<script>(.*?)</script>", text, flags=re.S)
    assert sum("plotly.js v" in sc[:200] for sc in scripts) == 1  # Plotly's library, embedded once


def test_every_interactive_figure_renders_with_no_console_error(opened: subprocess.CompletedProcess) -> None:
    console = [line for line in opened.stderr.splitlines() if ":CONSOLE" in line]
    assert not console, console
    check = _selfcheck(opened.stdout)
    assert check["errors"] == []
    assert check["images"] and all(i["ok"] and i["width"] > 0 for i in check["images"])
    plots = check["plots"]
    assert plots["complete"], "the figures had not all been drawn when the page was read"
    assert plots["failed"] == []
    assert sorted(plots["rendered"]) == sorted(b["id"] for b in plots["boxes"])
    assert plots["divs"] == len(plots["rendered"]) >= 4 + 1  # Campbell, time, spectra, >= 2 mode shapes
    assert {"plot-campbell", "plot-time_histories", "plot-spectra"} <= set(plots["rendered"])
    assert all(b["width"] > 300 and b["height"] > 200 for b in plots["boxes"])
    # every rendered div holds a drawn Plotly graph (its SVG with traces)
    assert opened.stdout.count('class="main-svg"') >= plots["divs"]


def test_a_scripted_drag_zooms_the_campbell_diagram(opened: subprocess.CompletedProcess) -> None:
    found = re.search(r'<pre id="zoomcheck">(.*?)</pre>', opened.stdout, re.S)
    assert found and found.group(1).strip(), "the zoom probe did not run"
    zoom = json.loads(html.unescape(found.group(1)))
    (a0, b0), (a1, b1) = zoom["before"], zoom["after"]
    # dragged over the second quarter of the width: the new range is that quarter of the old
    assert a1 == pytest.approx(a0 + 0.25 * (b0 - a0), rel=0.05)
    assert b1 == pytest.approx(a0 + 0.5 * (b0 - a0), rel=0.05)


def test_screenshots_of_the_new_figures(alone: Path, opened: subprocess.CompletedProcess, tmp_path: Path) -> None:
    """Cut from one full-page shot at the boxes the page reported; saved in tests/artifacts/."""
    from PIL import Image

    check = _selfcheck(opened.stdout)
    plots = check["plots"]
    height = int(min(check["height"] + 50, 16000))
    shot = tmp_path / "page.png"
    proc = chromium(tmp_path / "profile", VIRTUAL_TIME, f"--window-size={WIDTH},{height}", f"--screenshot={shot}",
                    alone.as_uri())
    assert proc.returncode == 0, proc.stderr[-2000:]
    ARTIFACTS.mkdir(exist_ok=True)
    boxes = {b["id"]: b for b in plots["boxes"]}
    first_mode = next(i for i in plots["rendered"] if i.startswith("plot-mode-"))
    with Image.open(shot) as im:
        for name, div in [("campbell", "plot-campbell"), ("mode_shape", first_mode),
                          ("time_histories", "plot-time_histories"), ("spectra", "plot-spectra")]:
            b = boxes[div]
            crop = im.crop((int(b["x"]), int(b["y"]), int(b["x"] + b["width"]),
                            int(min(b["y"] + b["height"], im.size[1]))))
            pixels = np.asarray(crop.convert("L"))
            assert len(np.unique(pixels)) > 20, f"{name}: a blank figure"
            crop.save(ARTIFACTS / f"report-{name}.png")


def test_single_file_needs_an_html_name(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["report", "--single-file", "-o", str(tmp_path / "not-a-page"),
                                      "--duration", "0.5"])
    assert result.exit_code == 2
    line = result.output.strip().splitlines()[-1]
    assert "--output" in line and ".html" in line and "Traceback" not in result.output
    assert not list(tmp_path.iterdir())
