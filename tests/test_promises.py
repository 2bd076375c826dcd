"""What the README and ``--help`` promise, each checked end to end through the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from typer.testing import CliRunner

from tbmdyn import api
from tbmdyn.cli import app
from tbmdyn.machine import load_machine

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_output_rate_sets_the_decimation(tmp_path):
    """--output-rate 1000 at dt = 1e-4 keeps every 10th step: 0.2 s -> 201 samples 1 ms apart."""
    r = run("simulate", "-o", tmp_path / "r.nc", "--duration", 0.2, "--output-rate", 1000)
    assert r.exit_code == 0, r.output
    with xr.open_dataset(tmp_path / "r.nc", engine="h5netcdf") as ds:
        assert ds.sizes["time"] == 201
        np.testing.assert_allclose(np.diff(ds.time.values), 1e-3, rtol=1e-9)
    bad = run("simulate", "-o", tmp_path / "b.nc", "--duration", 0.2, "--output-rate", 0)
    assert bad.exit_code == 2 and "--output-rate" in bad.stderr


def test_static_command_table_and_json():
    """`tbmdyn static`: the deflection under the mean loads; the thrust pushes the cutterhead back
    (center.z < 0) and the motor torque balances the load torque T_L r_p / (N_p r_g)."""
    doc = json.loads(run("static", "--json").stdout)
    res = api.static(load_machine())
    np.testing.assert_allclose(doc["displacement"], res.displacement, rtol=1e-12)
    z = doc["displacement"][doc["dofs"].index("center.z")]
    assert z < 0
    tbm = api.build(load_machine())
    torque = float(api.mean_load_vector(tbm) @ tbm.rigid_rotation_shape())  # the load's work on the drive
    ratio = tbm.derived.ring_pitch_radius / tbm.derived.pinion_pitch_radius
    assert doc["motor_torque_nm"] == pytest.approx(abs(torque) / (ratio * 8), rel=1e-9)
    table = run("static")
    assert table.exit_code == 0 and "center.z" in table.stdout and "mm, mrad" in table.stdout
    assert f"{z * 1e3:.4f}" in table.stdout


def test_human_readable_params_and_modal_tables():
    params = run("params")
    assert params.exit_code == 0
    line = next(ln for ln in params.stdout.splitlines() if "drive.motor_inertia" in ln)
    assert "1222.2" in line and "[calibrated" in line
    modal = run("modal", "-n", 12)
    assert modal.exit_code == 0
    f = api.modal(load_machine()).frequencies_hz
    rows = [ln for ln in modal.stdout.splitlines() if ln.strip().startswith("│")]
    assert any(f"{f[8]:.2f}" in ln and "torsional" in ln for ln in rows)  # the 17 Hz cutterhead torsion
    assert "Speeds to avoid" in modal.stdout and "Table 4" in modal.stdout


def test_overwrite_and_seed_modes(tmp_path):
    store = tmp_path / "s.nc"
    base = ["sweep", "-o", store, "--vary", "drive.motor_shaft_stiffness=8.9e7,4.09e6", "--metric", "rms:center.z",
            "--duration", 0.3, "--transient", 0.1, "-j", 1]
    assert run(*base).exit_code == 0
    with xr.open_dataset(store) as ds:
        case_seeds = list(ds["seed"].values)
    assert len(set(case_seeds)) == 2  # seed mode "case": one seed per case
    other = run(*base, "--seed-mode", "common")
    assert other.exit_code == 2 and "other settings" in other.stderr and "--overwrite" in other.stderr
    again = run(*base, "--seed-mode", "common", "--overwrite")
    assert again.exit_code == 0, again.output
    with xr.open_dataset(store) as ds:
        assert list(ds["seed"].values) == [load_machine().loads.seed] * 2  # common random numbers
        assert int(ds.attrs["runs"]) == 1 and json.loads(ds.attrs["settings"])["seed_mode"] == "common"


def test_local_dask_workers_and_a_failing_task(tmp_path):
    """--workers N starts a local Dask cluster; a case that fails there is recorded, the rest done."""
    store, cases = tmp_path / "d.nc", tmp_path / "cases.csv"
    # the two-pinion machine has 40 modes: its freq:60 fails in the worker, not at validation
    cases.write_text('drive.pinion_count,drive.pinion_azimuths_deg\n8,"[0, 45, 90, 135, 180, 225, 270, 315]"\n'
                     '2,"[0, 180]"\n', encoding="utf-8")
    r = run("sweep", "-o", store, "--cases", cases, "--metric", "freq:60", "--workers", 2)
    assert r.exit_code == 0, r.output
    assert "local dask cluster of 2 workers" in " ".join(r.stdout.split())
    with xr.open_dataset(store) as ds:
        assert list(ds["status"].values) == ["done", "failed"]
        assert "mode 60 does not exist (the model has 40 modes)" in str(ds["error"].values[1])
        assert math.isfinite(float(ds["freq_60"].values[0])) and ds["freq_60"].attrs["metric"] == "freq:60"


@pytest.mark.slow
def test_report_with_the_studies_end_to_end(shared_report):
    """`tbmdyn report --studies-quick --duration 2` (the suite's shared report, tests/conftest.py): the
    four studies' sections, figures and findings, each run with one load seed and 2 s per case (the
    full `--studies` run the same section with run_study's defaults: tests/test_report.py)."""
    out = shared_report
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "Quick studies:" in html
    for name in ("mass-ratio", "speed", "layout", "motor-shaft"):
        assert f'id="study-{name}"' in html
        findings = out / "studies" / name / f"{name}-findings.csv"
        assert findings.is_file()
        assert f'src="studies/{name}/{name}.svg"' in html
        # the quick settings reached the study: its own description says what it ran
        assert f"x 1 load seed(s), {2 / 3:g} s transient, 2 s per case" in html
        frame = pd.read_csv(out / "studies" / name / f"{name}.csv")
        assert (frame["status"] == "done").all() and len(frame) >= 3
