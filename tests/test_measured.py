"""Measured vibration in, model out (issue 16): reading records, identifying modes from operation,
pairing them with the model's, updating the model, and the compare command.

The measurements are made by the model itself (:func:`tbmdyn.analysis.synthetic.simulated_record`):
the default machine with three stiffnesses changed (the fit never sees them), 90 s at 1 kHz on the
12 channels of ``example_sensors.toml`` with 5 % noise. The record is simulated with a Newmark step
of 0.5 ms (the closing note's 10-minute run uses 0.25 ms): the trapezoidal rule's period elongation
lowers a 100 Hz mode by (pi f dt)^2 / 3 = 0.8 %, so the test compares the identified frequencies
with the model's frequencies mapped through ``arctan(pi f dt) / (pi dt)`` (exact for an undamped
mode; the damping ratios here, <= 6 %, change it by less than 1e-4 relative).
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import tbmdyn
from helpers import one_line_error
from tbmdyn.analysis.calibrate import Bound, Calibration, calibrate, measured_targets
from tbmdyn.analysis.compare import compare_modes, harmonics_of, model_modes, subspace_mac
from tbmdyn.analysis.observability import observability
from tbmdyn.analysis.oma import Harmonic, OMASettings, close_clusters, identify
from tbmdyn.analysis.sensitivity import get_parameter, with_parameters
from tbmdyn.analysis.synthetic import newmark_frequency, simulated_record
from tbmdyn.cli import app
from tbmdyn.errors import InputError
from tbmdyn.measurement import load_sensors, read_record, write_csv, write_uff
from tbmdyn.measurement.records import Record
from tbmdyn.measurement.sensors import observation_matrix, sensors_from_dict

SENSORS = Path(tbmdyn.__file__).parent / "data" / "example_sensors.toml"
CHANGED = {"drive.motor_shaft_stiffness": 1.15, "ring.bearing_radial_stiffness": 0.85,
           "cutterhead.center_ring_axial_stiffness": 1.2}
DT = 5e-4
BAND = (2.0, 100.0)
ID_BAND = (2.0, 110.0)  # identified beyond 100 Hz: a mode just above (the changed machine's 100.6 Hz) stays whole
runner = CliRunner()


@pytest.fixture(scope="session")
def secret():
    base = tbmdyn.load_machine()
    return with_parameters(base, {p: get_parameter(base, p) * f for p, f in CHANGED.items()})


@pytest.fixture(scope="session")
def record(secret) -> Record:
    return simulated_record(tbmdyn.build(secret), load_sensors(SENSORS), duration=90.0, dt=DT, noise=0.05, seed=7)


@pytest.fixture(scope="session")
def identified(record, secret):
    return identify(record.values, record.sample_rate, record.channels, settings=OMASettings(band_hz=ID_BAND),
                    harmonics=harmonics_of(secret, ID_BAND))


def write_sensors(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# --- reading --------------------------------------------------------------------------------

def test_csv_and_uff_of_the_same_record_give_identical_arrays(record, tmp_path):
    short = Record(record.time[:3000], record.values[:3000], record.sensors)
    write_csv(short, tmp_path / "r.csv")
    write_uff(short, tmp_path / "r.uff")
    a = read_record(tmp_path / "r.csv", short.sensors)
    b = read_record(tmp_path / "r.uff", short.sensors)
    assert np.array_equal(a.values, b.values) and np.array_equal(a.time, b.time)
    # the files hold the values in the sensors' units (rpm for the speeds): back to SI within rounding
    assert np.allclose(a.values, short.values, rtol=4e-16 * 4, atol=0)
    assert a.sample_rate == pytest.approx(1000.0, rel=1e-12) and a.findings == []


def test_a_body_point_sensor_reads_the_rigid_body_motion():
    """A sensor at (0, 2, 0) m on the center block along X reads u_x = x + (theta x r)_x = x - 2 rz."""
    tbm = tbmdyn.build(tbmdyn.load_machine())
    s = sensors_from_dict({"sensor": [{"channel": "T", "quantity": "acceleration", "unit": "g", "body": "center",
                                       "point_m": [0.0, 2.0, 0.0], "direction": [2.0, 0.0, 0.0]}]})
    row = observation_matrix(s, tbm)[0]
    want = {"center.x": 1.0, "center.rz": -2.0}
    assert {lb: v for lb, v in zip(tbm.dofs, row, strict=True) if v} == pytest.approx(want, abs=1e-15)
    assert s.sensors[0].scale == pytest.approx(9.80665)


def test_gaps_and_clipping_are_reported_and_left_out(tmp_path):
    t = np.arange(1000) * 1e-3
    t[700:] += 0.05  # 50 samples missing after sample 699
    v = np.sin(2 * np.pi * 7 * t)
    v[100:110] = 1.5  # ten samples stuck at the channel's largest value
    s = sensors_from_dict({"sensor": [{"channel": "A", "quantity": "velocity", "unit": "m/s", "dof": "beam.z"}]})
    path = tmp_path / "g.csv"
    path.write_text("time_s,A\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, v, strict=True)))
    rec = read_record(path, s)
    assert any("gap of 0.051 s after t = 0.699 s" in f for f in rec.findings), rec.findings
    assert "channel A: 10 samples clipped at its extremes" in rec.findings, rec.findings
    # stretches: 0..99, (clipped 100..109), 110..699, (gap), 700..999: the longest is 110..699
    assert rec.longest_segment() == slice(110, 700)


def test_bad_measurement_inputs_exit_2_with_one_line(record, tmp_path):
    short = Record(record.time[:6000], record.values[:6000], record.sensors)
    good = tmp_path / "r.csv"
    write_csv(short, good)
    sensors = SENSORS.read_text(encoding="utf-8")
    # a channel's unit in the file that is not a unit of its quantity
    wrong_unit = tmp_path / "unit.csv"
    wrong_unit.write_text(good.read_text().replace("CH-X [m/s^2]", "CH-X [m/s]", 1))
    err = one_line_error(runner.invoke(app, ["compare", "--measured", wrong_unit, "--sensors", SENSORS]),
                         "unit.csv", "CH-X", "m/s")
    # a sensor on a body that has no such DOF (the main beam moves along z only)
    no_dof = write_sensors(tmp_path / "s.toml", sensors.replace('dof = "beam.z"', 'dof = "beam.x"'))
    err = one_line_error(runner.invoke(app, ["compare", "--measured", good, "--sensors", no_dof]),
                         "s.toml", "sensor[8].dof", "beam.x")
    assert "beam.z" in err
    # a time column that goes back
    lines = good.read_text().splitlines()
    lines[5], lines[6] = lines[6], lines[5]
    back = tmp_path / "back.csv"
    back.write_text("\n".join(lines) + "\n")
    one_line_error(runner.invoke(app, ["compare", "--measured", back, "--sensors", SENSORS]),
                   "back.csv", "time", "does not increase")
    # a sample rate too low for the band asked
    one_line_error(runner.invoke(app, ["compare", "--measured", good, "--sensors", SENSORS, "--band", "2:450"]),
                   "--band", "1000 Hz", "450 Hz")


def test_a_sensor_file_unit_of_the_wrong_quantity_is_refused(tmp_path):
    p = write_sensors(tmp_path / "u.toml", '[[sensor]]\nchannel = "A"\nquantity = "acceleration"\nunit = "mm/s"\n'
                                          'dof = "center.x"\n')
    with pytest.raises(InputError, match=r"u\.toml: sensor\[0\]\.unit: .*mm/s.* not a unit of acceleration"):
        load_sensors(p)


# --- identification -------------------------------------------------------------------------

def test_subspace_mac_is_the_share_inside_the_span():
    rng = np.random.default_rng(0)
    basis = rng.standard_normal((12, 2)) + 1j * rng.standard_normal((12, 2))
    inside = basis @ np.array([0.3 - 1j, 2.0])
    assert subspace_mac(inside, basis) == pytest.approx(1.0, abs=1e-12)
    q, _ = np.linalg.qr(np.column_stack([basis, rng.standard_normal(12)]))
    assert subspace_mac(q[:, 2], basis) == pytest.approx(0.0, abs=1e-12)
    assert subspace_mac(inside, basis[:, :1]) < 1.0


def test_a_periodic_force_is_a_harmonic_not_a_mode():
    """Two-DOF chain under white noise plus a sine at 3.3 Hz: the modes (1.0, 2.62 Hz) are modes, the
    sine is recognised as the harmonic it was declared as (its pole has almost no damping)."""
    import scipy.signal as sig

    K = (2 * np.pi) ** 2 * np.array([[2.0, -1.0], [-1.0, 1.0]]) / 0.382
    w = np.sqrt(np.linalg.eigvalsh(K))
    C = 0.04 * K / w.mean()
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -C]])
    B = np.vstack([np.zeros((2, 2)), np.eye(2)])
    fs = 50.0
    u = np.random.default_rng(1).standard_normal((30000, 2))
    sysd = sig.cont2discrete((A, B, np.hstack([np.eye(2), np.zeros((2, 2))]), np.zeros((2, 2))), 1 / fs)
    _, y, _ = sig.dlsim((*sysd[:4], 1 / fs), u)
    t = np.arange(len(y)) / fs
    y = y + 0.3 * y.std(axis=0) * np.sin(2 * np.pi * 3.3 * t)[:, None] * np.array([1.0, -0.5])
    res = identify(y, fs, ["a", "b"], settings=OMASettings(band_hz=(0.3, 5.0), max_order=20),
                   harmonics=[Harmonic("forcing x1", 3.3, 0.01)])
    assert np.allclose(res.frequencies_hz, w / (2 * np.pi), rtol=0.01)  # 30000 samples, 2 %: ~0.3 % scatter
    assert [h.harmonic for h in res.harmonics] == ["forcing x1"]
    assert res.harmonics[0].frequency_hz == pytest.approx(3.3, rel=1e-3)


def test_identification_finds_the_observed_modes_within_1_percent_and_mac_0_9(identified, secret, record):
    model = model_modes(tbmdyn.build(secret), load_sensors(SENSORS), BAND)
    f_run = newmark_frequency([model.group_frequency(g) for g in range(len(model.groups))], DT)
    rms = record.values.std(axis=0) / np.sqrt(1 + 0.05**2)  # the signal's RMS: the noise adds 5 % in quadrature
    def rule(seconds: float):
        return observability(tbmdyn.build(secret), load_sensors(SENSORS), duration_s=seconds,
                             sample_rate_hz=record.sample_rate, channel_rms=rms[:len(model.channels)], band_hz=BAND)

    seen = rule(float(record.time[-1] - record.time[0]))
    cmp_ = compare_modes(identified, model, model_hz=f_run, observability=seen)
    table = cmp_.to_pandas().assign(run_hz=f_run)
    # the criterion: every group the sensors observe is identified, none is missed
    assert set(table["status"]) <= {"identified", "not excited", "not observable"}, table
    # the independent method agrees: each mode paired with a model group whose half-power band overlaps
    # no other identified mode's
    # has its frequency-domain decomposition peak within 1 % and the same shape (the 51 Hz pair,
    # 0.7 % apart at 2 % damping, is one peak of the first singular value)
    crowded = {i for run in close_clusters(identified.modes) for i in run}
    found = {cmp_.paired[g] for g in range(len(model.groups)) if cmp_.status(g) == "identified"}
    alone = [identified.modes[j] for j in sorted(found - crowded)]
    assert len(alone) >= 2
    for m in alone:
        assert abs(m.fdd_frequency_hz / m.frequency_hz - 1) < 0.01 and m.fdd_mac >= 0.9, m
    structural = table[table["model_hz"] > 12.0]  # the modes of the cutterhead, ring and main beam
    assert len(structural) >= 4
    assert structural["observed"].all()
    assert (np.abs(structural["identified_hz"] / structural["run_hz"] - 1) < 0.01).all(), table
    assert (structural["mac"] >= 0.9).all(), table
    assert (structural["status"] == "identified").all(), table
    # the motor modes (three groups of 6 % damping within 3 %): the five repeated ones (3-7) get no
    # force from the cutting loads (tests/test_measured_observability.py), so they are "not excited";
    # the other two are excited weakly and their shapes are not determined by 90 s of these sensors
    # (an efficient estimate reaches MAC 0.9 with probability <= 0.03, docs/model.md §17); a mode is
    # found in their band all the same
    by_mode = table.set_index("model_mode")
    assert by_mode.loc["3-7", "status"] == "not excited"
    assert list(by_mode.loc[["1", "2"], "status"]) == ["not observable"] * 2, table
    assert (seen.mac_probability[:2] < 0.1).all() and (seen.mac_probability[3:] > 0.9973).all(), seen.to_pandas()
    # over the 10 minutes the expected MAC of both passes 0.9 (0.94, 0.93), but an efficient
    # estimate still misses it in one record of 12 and one of 5: not the 99.7 % the frequency is held to
    ten = rule(600.0)
    assert (ten.expected_mac[:2] > 0.9).all() and (ten.mac_probability[:2] < 0.95).all(), ten.to_pandas()
    assert not ten.observable[:2].any() and ten.observable[3:].all(), ten.to_pandas()
    motor_band = (0.97 * table["model_hz"].iloc[0], 1.03 * table[table["model_hz"] < 12.0]["model_hz"].max())
    assert any(motor_band[0] <= f <= motor_band[1] for f in identified.frequencies_hz)
    # the gear mesh lines are harmonics, never modes
    mesh = [h for h in harmonics_of(secret, BAND) if h.name.startswith("gear mesh")]
    for m in identified.modes:
        assert not any(abs(m.frequency_hz - h.frequency_hz) <= h.width_hz and m.damping_ratio < 0.01
                       for h in mesh), m
    assert any(h.harmonic == "gear mesh x1" for h in identified.harmonics)


def test_updating_recovers_the_three_changed_stiffnesses_within_5_percent(identified):
    base = tbmdyn.load_machine()
    start = compare_modes(identified, model_modes(tbmdyn.build(base), load_sensors(SENSORS), ID_BAND),
                          frequency_window=0.15)
    targets = measured_targets(start, base, step_dt=DT)
    fit = calibrate(base, [Bound(p, get_parameter(base, p) / 3, get_parameter(base, p) * 3) for p in CHANGED],
                    targets)
    truth = np.array([get_parameter(base, p) * f for p, f in CHANGED.items()])
    assert np.all(np.abs(fit.values / truth - 1) < 0.05), (fit.values / truth - 1, targets)
    assert np.all(np.isfinite(fit.parameter_spread()))


def test_parameter_spread_flags_what_the_targets_do_not_determine():
    def cal(J):
        J = np.asarray(J, float)
        return Calibration(("a", "b"), np.ones(2), np.ones(2), (0,) * len(J), np.ones(len(J)), np.ones(len(J)), J,
                           np.linalg.svd(J, compute_uv=False), True, "")
    assert cal([[0.5, 0.0], [0.0, 0.25]]).parameter_spread(1e-3) == pytest.approx([2e-3, 4e-3])
    assert np.all(np.isinf(cal([[0.5, 0.5]]).parameter_spread()))  # only the product a*b is seen


# --- the command ----------------------------------------------------------------------------

def test_compare_writes_its_section_checked_in_headless_chromium(record, tmp_path):
    from test_report import chromium, require_chromium

    short = Record(record.time[:20000], record.values[:20000], record.sensors)
    data = tmp_path / "r.uff"
    write_uff(short, data)
    out = tmp_path / "cmp"
    res = runner.invoke(app, ["compare", "--measured", data, "--sensors", SENSORS, "-o", out, "--simulate", "2",
                              "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert any(r["kind"] == "mode" for r in doc["identified"]) and len(doc["mac"]) >= 1
    index = out / "index.html"
    text = index.read_text(encoding="utf-8")
    for fig in ("stabilisation", "mac_matrix", "spectra_overlay"):
        assert (out / "figures" / f"{fig}.svg").stat().st_size > 1000
        assert f'id="fig-{fig}"' in text
    assert 'id="model-vs-measured"' in text and 'id="identified-modes"' in text
    require_chromium()
    proc = chromium(tmp_path / "profile", "--enable-logging=stderr", "--v=0", "--dump-dom", index.resolve().as_uri())
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert not [line for line in proc.stderr.splitlines() if ":CONSOLE" in line]
    found = re.search(r'<pre id="selfcheck">(.*?)</pre>', proc.stdout, re.S)
    check = json.loads(html.unescape(found.group(1)))
    assert check["errors"] == []
    assert len(check["images"]) >= 3 and all(i["ok"] and i["width"] > 0 for i in check["images"])
    assert [h["id"] for h in check["headings"]][:1] == ["measured-vs-model"]


def test_torque_channels_are_read_but_take_no_part_in_the_motion():
    s = sensors_from_dict({"sensor": [
        {"channel": "TQ", "quantity": "torque", "unit": "kN*m"},
        {"channel": "B", "quantity": "acceleration", "unit": "m/s^2", "dof": "beam.x"}]}, "s.toml")
    assert s.sensors[0].scale == 1000.0 and not s.sensors[0].motion
    tbm = tbmdyn.build(tbmdyn.load_machine())
    with pytest.raises(InputError, match=r"^s\.toml: sensor\[1\]\.dof: channel B: body 'beam' has no DOF 'beam\.x'"):
        observation_matrix(s, tbm)
    ok = sensors_from_dict({"sensor": [{"channel": "TQ", "quantity": "torque", "unit": "kN*m"},
                                       {"channel": "B", "quantity": "acceleration", "unit": "m/s^2", "dof": "beam.z"}]})
    assert observation_matrix(ok, tbm).shape == (1, 64)


def test_calibrate_measured_command_updates_the_stiffnesses(record, tmp_path):
    """``tbmdyn calibrate --measured DATA --sensors FILE``: the same loop from the command line, on the
    UFF file of the record (the simulated record's Newmark step is not known to the command, so the
    identified frequencies are taken as they are: the 0.5 ms step lowers them by 0.03-0.7 %, which
    moves the stiffnesses by less than 2 %; 5 % is the issue's tolerance)."""
    data = tmp_path / "r.uff"
    write_uff(record, data)
    base = tbmdyn.load_machine()
    args = ["calibrate", "--measured", data, "--sensors", SENSORS, "--band", f"{ID_BAND[0]:g}:{ID_BAND[1]:g}",
            "--json"]
    for p in CHANGED:
        args += ["--param", f"{p}={get_parameter(base, p) / 3:g}:{get_parameter(base, p) * 3:g}"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    for p, f in CHANGED.items():
        fitted = doc["parameters"][p]["fitted"]
        assert fitted == pytest.approx(get_parameter(base, p) * f, rel=0.05), (p, fitted)
        assert 0 < doc["parameters"][p]["spread_per_0.1%_frequency_error"] < 0.02
    err = one_line_error(runner.invoke(app, ["calibrate", "--param", "drive.motor_inertia=1:1e4", "--measured", data]),
                         "--sensors")
    assert "needs" in err
