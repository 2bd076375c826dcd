"""Regression tests of issue 13 ("Nothing lost, nothing hangs"), one or more per numbered defect.

Each test reproduces the defect as reported (the command, the value) and checks the fixed
behaviour: exit 0, or exit 2 with one line on stderr, with the earlier output intact.
"""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from helpers import one_line_error
from tbmdyn.cli import app
from tbmdyn.errors import InputError, Interrupted, finite_json
from tbmdyn.files import atomic_path, check_free_space, clear_interrupt, deferred_signals, install_signal_handlers
from tbmdyn.machine.loader import load_machine
from tbmdyn.report.staging import check_target

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


HANG_S = 300
"""Bound of a real program's run: it tells a hang (a FIFO or /dev/zero read, an evaluated 10**10**10:
never returns) from a fresh interpreter's slow start on a loaded machine (more than 60 s at load 18)."""


def cli(*args, cwd=None, timeout=HANG_S, env=None):
    """The real ``tbmdyn`` program in a subprocess."""
    full_env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), **(env or {})}
    return subprocess.run([sys.executable, "-m", "tbmdyn", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=full_env)


def one_line(proc, code):
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    err = proc.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


# --- 1. finished sweep cases deleted without --overwrite -------------------------------------

def test_1_store_refuses_another_case_list_and_keeps_every_case(tmp_path):
    store = tmp_path / "s.nc"
    base = ["sweep", "-o", store, "--metric", "freq:2", "-j", "1"]
    assert run(*base, "--vary", "operation.speed_rpm=1:10:10").exit_code == 0
    before = xr.load_dataset(store, engine="scipy")
    assert list(before["status"].values) == ["done"] * 10
    for vary in ("operation.speed_rpm=1,2", "drive.pinion_teeth=14,15"):
        err = one_line_error(run(*base, "--vary", vary), "--overwrite", "different case list")
        assert "--output" in err
        after = xr.load_dataset(store, engine="scipy")
        assert list(after["case_key"].values) == list(before["case_key"].values)
        assert list(after["status"].values) == ["done"] * 10
    assert run(*base, "--vary", "operation.speed_rpm=1:10:10").exit_code == 0  # the same list resumes
    assert run(*base, "--vary", "operation.speed_rpm=1,2", "--overwrite").exit_code == 0
    assert xr.load_dataset(store, engine="scipy").sizes["case"] == 2


# --- 2. unit strings evaluated as arithmetic -------------------------------------------------

@pytest.mark.parametrize("value", ["10**10**10 kg", "1/0 kg", "2*3 kg", "(1e300)**9 kg", "1 kg**999999999"])
def test_2_unit_arithmetic_is_refused_at_once(value):
    # CPU time of this process, not wall time: an evaluated 10**10**10 burns CPU (the defect), while
    # other processes on a loaded machine only stretch the wall clock (a flaky bound)
    t0 = time.process_time()
    one_line_error(run("params", "--json", "--set", f'cutterhead.split_mass="{value}"'), "split_mass")
    assert time.process_time() - t0 < 5


def test_2_hang_value_in_a_machine_file_returns(tmp_path):
    cfg = tmp_path / "m.toml"
    cfg.write_text('[cutterhead]\nsplit_mass = "10**10**10 kg"\n', encoding="utf-8")
    err = one_line(cli("params", "--json", "-c", cfg), 2)
    assert "arithmetic is not evaluated" in err


# --- 3. disk full during simulate: see test_faults.py (tmpfs); the library side here ------------

def test_3_free_space_is_checked_before_writing(tmp_path):
    with pytest.raises(InputError, match="not enough free space"):
        check_free_space(tmp_path / "big.nc", 1e18)


def test_3_a_full_disk_while_writing_is_one_input_error_and_the_old_file_stays(tmp_path):
    target = tmp_path / "r.nc"
    target.write_text("old")
    with pytest.raises(InputError, match="disk full"), atomic_path(target) as tmp:
        tmp.write_text("partial")
        raise OSError(28, "No space left on device")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["r.nc"]


# --- 4. rich markup in user text -------------------------------------------------------------

def test_4_markup_in_a_machine_name_is_printed_literally():
    res = run("params", "--set", 'name="[/bold] [link=http://x]y[/link]"')
    assert res.exit_code == 0, res.output
    assert "[/bold] [link=http://x]y[/link]" in res.stdout


def test_4_markup_in_an_output_path_is_printed_literally(tmp_path):
    (tmp_path / "o" / "[").mkdir(parents=True)
    out = tmp_path / "o" / "[/y].nc"  # the issue's -o 'o/[/y].nc': folder "o/[", file "y].nc"
    res = run("simulate", "-o", out, "--duration", "0.2", "--transient", "0.1")
    assert res.exit_code == 0, res.output
    assert out.is_file() and "o/[/y].nc" in res.stdout


def test_4_markup_in_a_sweep_value_is_printed_literally(tmp_path):
    res = run("sweep", "-o", tmp_path / "s.nc", "--vary", 'name="[/]","[bold]x"', "--metric", "freq:2", "-j", "1")
    assert res.exit_code == 0, res.output
    assert "[/]" in res.stdout and "[bold]x" in res.stdout


# --- 5. Dask: see test_faults.py (workers and scheduler killed); address errors here ------------

def test_5_unreachable_scheduler_is_exit_2_one_line(tmp_path):
    proc = cli("sweep", "-o", tmp_path / "s.nc", "--vary", "operation.speed_rpm=4,5", "--metric", "freq:2",
               "--scheduler", "tcp://127.0.0.1:1", env={"TBMDYN_DASK_TIMEOUT": "3"})
    assert "--scheduler" in one_line(proc, 2)


@pytest.mark.parametrize(("name", "content"), [("not an address", None), ("missing.json", None),
                                               ("sched.json", "{not json"), ("sched.json", '{"address": 5}'),
                                               ("sched.json", "[]")])
def test_5_bad_scheduler_address_or_file_is_exit_2_one_line(tmp_path, monkeypatch, name, content):
    monkeypatch.chdir(tmp_path)
    if content is not None:
        Path(name).write_text(content)
    one_line_error(run("sweep", "-o", "s.nc", "--vary", "operation.speed_rpm=4,5", "--metric", "freq:2",
                       "--scheduler", name), "--scheduler")


def test_5_trusted_cluster_is_said_in_the_help():
    res = run("sweep", "--help")
    assert "trust" in " ".join(res.stdout.split())


# --- 6. Ctrl-C swallowed during the NetCDF write and the figures ----------------------------

def test_6_an_interrupt_inside_a_deferred_section_is_raised_after_it():
    install_signal_handlers()
    try:
        with pytest.raises(Interrupted) as info, deferred_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            reached = True
        assert reached and info.value.exit_code == 143
    finally:
        clear_interrupt()
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


# --- 7. unbounded memory and time ------------------------------------------------------------

def test_7_huge_grid_is_refused_at_once(tmp_path):
    t0 = time.process_time()  # CPU time: building 10**9 cases burns it, a loaded machine does not
    one_line_error(run("sweep", "-o", tmp_path / "s.nc", "--vary", "operation.speed_rpm=1:2:1000000000"),
                   "--vary", "100000")
    one_line_error(run("sweep", "-o", tmp_path / "s.nc", "--vary", "operation.speed_rpm=1:2:1000",
                       "--vary", "drive.pinion_mass=100:200:1000"), "100000")
    assert time.process_time() - t0 < 10


@pytest.mark.parametrize("spacing", ["1e-7", "1e-5"])
def test_7_tiny_cutter_spacing_is_refused(spacing):
    one_line_error(run("modal", "--json", "--set", f"loads.cutters.face_spacing={spacing}"), "face_spacing")


def test_7_devices_fifos_and_directories_are_refused_at_once(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path in ("/dev/zero", fifo, tmp_path):
        one_line(cli("params", "-c", path), 2)


# --- 8. exit 2 after replacing the output ----------------------------------------------------

@pytest.mark.parametrize("args", [("--duration", "2", "--transient", "5"), ("--output-every", "100000000"),
                                  ("--duration", "0.2", "--summary-json", "SAME")])
def test_8_bad_options_are_refused_before_the_output_is_replaced(tmp_path, args):
    keep = tmp_path / "keep.nc"
    keep.write_bytes(b"old content")
    args = [str(keep) if a == "SAME" else a for a in args]
    err = one_line_error(run("simulate", "-o", keep, *args))
    assert "--transient" not in err or "--transient" in args
    assert keep.read_bytes() == b"old content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.nc"]


# --- 9. seeds and extreme values -------------------------------------------------------------

@pytest.mark.parametrize("seed", [2**63, 2**64, 2**70])
def test_9_seed_out_of_range_is_refused_before_work(tmp_path, seed):
    one_line_error(run("simulate", "-o", tmp_path / "r.nc", "--seed", seed), "--seed")
    one_line_error(run("params", "--set", f"loads.seed={seed}"), "loads.seed")


@pytest.mark.parametrize("override", ["cutterhead.split_mass=1e308", "cutterhead.split_mass=1e-300",
                                      "drive.mesh_stiffness=1e300", "ring.bearing_radial_stiffness=1e-300",
                                      "drive.motor_inertia=1e200"])
def test_9_extreme_values_are_outside_the_plausibility_band(override):
    one_line_error(run("modal", "--json", "--set", override), "plausible range", "formats.md")
    one_line_error(run("modal", "--json", "--set", 'cutterhead.center_mass="1e400 kg"'), "not a finite number")


def test_9_json_outputs_are_strict():
    assert finite_json({"a": [math.nan, 1.0, math.inf], "b": np.float64("-inf")}) == {"a": [None, 1.0, None],
                                                                                       "b": None}
    res = run("static", "--json")
    assert res.exit_code == 0
    json.loads(res.stdout, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


# --- 10. smaller ones ------------------------------------------------------------------------

def test_10_documented_unit_strings_are_accepted():
    m = load_machine(overrides=['operation.speed_rpm="5.6 rpm"',
                                'drive.pinion_azimuths_deg=["26 deg", 52, 128, 154, 206, 232, 308, 334]',
                                'operation.advance_rate_m_per_h="3 m/h"', 'cutterhead.split_azimuths_deg='
                                '["0.5 pi*rad", 180, 0, 270]'])
    assert m.operation.speed_rpm == pytest.approx(5.6)
    assert m.drive.pinion_azimuths_deg[0] == pytest.approx(26.0)
    assert m.cutterhead.split_azimuths_deg[0] == pytest.approx(90.0)


def test_10_sweep_through_a_symlink_keeps_the_link_and_the_lock(tmp_path):
    real = tmp_path / "real.nc"
    link = tmp_path / "link.nc"
    assert run("sweep", "-o", real, "--vary", "operation.speed_rpm=4,5", "--metric", "freq:2", "-j", "1").exit_code == 0
    link.symlink_to(real)
    assert run("sweep", "-o", link, "--vary", "operation.speed_rpm=4,5", "--metric", "freq:2", "-j", "1").exit_code == 0
    assert link.is_symlink() and link.resolve() == real.resolve()
    assert not list(tmp_path.glob(".link.nc.lock"))


def test_10_bad_cases_cell_names_the_file_and_line(tmp_path):
    csv = tmp_path / "cases.csv"
    csv.write_text("operation.speed_rpm\n4\n-3\n", encoding="utf-8")
    err = one_line_error(run("sweep", "-o", tmp_path / "s.nc", "--cases", csv, "--metric", "freq:2"),
                         "cases.csv", "line 3", "operation.speed_rpm")
    assert "--vary" not in err


def test_10_report_duration_hint_names_an_option_report_has(tmp_path):
    err = one_line_error(run("report", "-o", tmp_path / "rep", "--duration", "1e6"), "--duration")
    assert "--output-every" not in err
    assert not (tmp_path / "rep").exists()


def test_10_sweep_whose_cases_all_fail_exits_nonzero(tmp_path):
    res = run("sweep", "-o", tmp_path / "s.nc", "--vary", "solver.dt=0.01,0.02", "--metric", "rms:center.z",
              "--duration", "0.5", "--transient", "0.1", "-j", "1")
    assert res.exit_code == 2, res.output  # each case's step does not resolve the mesh: bad input
    last = res.stderr.strip().splitlines()[-1]
    assert "every case failed" in last and "mesh" in last
    assert list(xr.load_dataset(tmp_path / "s.nc", engine="scipy")["status"].values) == ["failed", "failed"]


def test_10_stale_temporary_files_of_a_killed_run_are_removed(tmp_path):
    dead = 2**22 + 12345  # above the default pid_max: no such process
    stale_nc = tmp_path / f".r.nc.{dead}.abc123.part.nc"
    stale_nc.write_bytes(b"x" * 100)
    stale_rep = tmp_path / f".rep.{dead}.xyz.partial"
    stale_rep.mkdir()
    (stale_rep / "index.html").write_text("half")
    assert run("simulate", "-o", tmp_path / "r.nc", "--duration", "0.2", "--transient", "0.1").exit_code == 0
    assert not stale_nc.exists()
    check_target(tmp_path / "rep")  # the first step of a report, before any work
    assert not stale_rep.exists()


@pytest.mark.parametrize("override", ["drive.pinion_azimuths_deg=[26, 26, 128, 154, 206, 232, 308, 334]",
                                      "cutterhead.split_azimuths_deg=[90, 180, 360, 0]"])
def test_10_repeated_azimuths_are_refused(override):
    one_line_error(run("params", "--json", "--set", override), "repeats")


@pytest.mark.parametrize("vary", ["operation.speed_rpm=4,4.0", "operation.speed_rpm=4,\"4 rpm\"",
                                  "operation.speed_rpm=4:4:3"])
def test_10_repeated_sweep_values_are_refused(tmp_path, vary):
    one_line_error(run("sweep", "-o", tmp_path / "s.nc", "--vary", vary, "--metric", "freq:2", "-j", "1"))
    assert not (tmp_path / "s.nc").exists()


@pytest.mark.parametrize("args", [("simulate", "--bogus"), ("simulate",), ("modal", "-n", "abc"), ("nosuch",)])
def test_10_usage_errors_are_one_line(args):
    err = one_line_error(run(*args))
    assert "╭" not in err and "Usage" not in err


def test_10_usage_errors_of_the_program_are_one_line():
    one_line(cli("simulate", "--bogus"), 2)


def test_10_machine_file_with_a_bom_is_accepted(tmp_path):
    cfg = tmp_path / "bom.toml"
    cfg.write_bytes(b"\xef\xbb\xbf" + b'[operation]\nspeed_rpm = "5.6 rpm"\n')
    assert load_machine(cfg).operation.speed_rpm == pytest.approx(5.6)
