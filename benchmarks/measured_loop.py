"""The measured-vibration loop end to end (issue 16's closing note; not part of `make bench`'s timing).

Simulates the default machine with three stiffnesses changed (kept from the fit), samples it at
1 kHz on the 12 channels of `src/tbmdyn/data/example_sensors.toml` with 5 % noise, writes CSV and
UFF, reads both back, identifies the modes (SSI-cov; the motor band CLOSE by the maximum-likelihood
fit of the spectral matrix, `tbmdyn.analysis.oma_close`), pairs them with the model's by MAC and
updates the three stiffnesses from the identified frequencies. The same run records the 17
channels of the built-in drive sensor file
(`example_sensors_drive.toml`: the speed of all eight motors): its eight speed signals, identified
in 5-14 Hz with the refinement, show what a speed channel on every motor finds of the motor modes,
and all 17 channels are identified like the 12 (2-110 Hz, the close-mode fit in CLOSE).
Which model modes each set can show at all is the Cramér-Rao rule (`observability`, computed
from the model, docs/model.md §17), given beside each table. Prints one JSON document.

    PYTHONPATH=src python benchmarks/measured_loop.py [DURATION_S] [DT_S] [OUT_DIR] [SEED]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

import tbmdyn
from tbmdyn.analysis.calibrate import Bound, calibrate, measured_targets
from tbmdyn.analysis.compare import compare_modes, harmonics_of, model_modes
from tbmdyn.analysis.observability import observability
from tbmdyn.analysis.oma import OMASettings, identify
from tbmdyn.analysis.sensitivity import with_parameters
from tbmdyn.analysis.synthetic import newmark_frequency, simulated_record
from tbmdyn.measurement import SensorSet, load_sensors, read_record, write_csv, write_uff
from tbmdyn.measurement.records import Record

SENSORS = Path(__file__).resolve().parents[1] / "src" / "tbmdyn" / "data" / "example_sensors.toml"
DRIVE = SENSORS.with_name("example_sensors_drive.toml")
CHANGED = {"drive.motor_shaft_stiffness": 1.15, "ring.bearing_radial_stiffness": 0.85,
           "cutterhead.center_ring_axial_stiffness": 1.2}
BAND = (2.0, 100.0)
"""The model modes checked: every one below 100 Hz."""
ID_BAND = (2.0, 110.0)
"""The band identified: beyond 100 Hz, so that a mode just above it (the split axial pair at 100.6 Hz of
the changed machine) is not cut by the band-pass filter into a line at its edge."""
CLOSE = (7.5, 11.5)
"""The window of the motor groups (9.35 and 9.44 Hz, 6 % damping: +-3 half-power half-widths)."""


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 600.0
    dt = float(sys.argv[2]) if len(sys.argv) > 2 else 2.5e-4
    out = Path(sys.argv[3]) if len(sys.argv) > 3 else Path("measured-loop")
    seed = int(sys.argv[4]) if len(sys.argv) > 4 else 7
    out.mkdir(parents=True, exist_ok=True)
    base = tbmdyn.load_machine()
    truth = {p: float(getattr(getattr(base, p.split(".")[0]), p.split(".")[1])) * f for p, f in CHANGED.items()}
    secret = with_parameters(base, truth)
    sensors = load_sensors(SENSORS)
    every = load_sensors(DRIVE)
    assert every.sensors[:len(sensors.sensors)] == sensors.sensors
    t0 = time.perf_counter()
    full = simulated_record(tbmdyn.build(secret), every, duration=duration, dt=dt, noise=0.05, seed=seed)
    t_sim = time.perf_counter() - t0
    rec = Record(full.time, full.values[:, :len(sensors.sensors)], sensors, full.source, attrs=full.attrs)
    speeds = [i for i, s in enumerate(every.sensors) if s.quantity == "speed"]
    speed_set = SensorSet(tuple(every.sensors[i] for i in speeds), "<eight motor speeds>")
    drive_band = (5.0, 14.0)
    drive_ident = identify(full.values[:, speeds], full.sample_rate, speed_set.channels,
                           settings=OMASettings(band_hz=drive_band, max_order=40, refine_close=True),
                           harmonics=harmonics_of(secret, drive_band))
    drive_modes = model_modes(tbmdyn.build(secret), speed_set, drive_band)
    drive_hz = newmark_frequency([drive_modes.group_frequency(g) for g in range(len(drive_modes.groups))], dt)
    rms = full.values.std(axis=0) / np.sqrt(1 + 0.05**2)  # the signal's RMS (the noise adds 5 % in quadrature)
    obs_drive = observability(tbmdyn.build(secret), speed_set, duration_s=duration, sample_rate_hz=full.sample_rate,
                              channel_rms=rms[speeds], band_hz=drive_band)
    vs_drive = compare_modes(drive_ident, drive_modes, model_hz=drive_hz, observability=obs_drive)
    write_csv(rec, out / "record.csv")
    write_uff(rec, out / "record.uff")
    a, b = read_record(out / "record.csv", sensors), read_record(out / "record.uff", sensors)
    same = bool(np.array_equal(a.values, b.values) and np.array_equal(a.time, b.time))
    t0 = time.perf_counter()
    settings = OMASettings(band_hz=ID_BAND, close_modes=(CLOSE,))
    ident = identify(a.values, a.sample_rate, a.channels, settings=settings, harmonics=harmonics_of(secret, ID_BAND))
    t_id = time.perf_counter() - t0
    ident17 = identify(full.values, full.sample_rate, every.channels, settings=settings,
                       harmonics=harmonics_of(secret, ID_BAND))
    modes17 = model_modes(tbmdyn.build(secret), every, BAND)
    f17 = newmark_frequency([modes17.group_frequency(g) for g in range(len(modes17.groups))], dt)
    obs17 = observability(tbmdyn.build(secret), every, duration_s=duration, sample_rate_hz=full.sample_rate,
                          channel_rms=rms, band_hz=BAND)
    vs17 = compare_modes(ident17, modes17, model_hz=f17, observability=obs17)
    truth_modes = model_modes(tbmdyn.build(secret), sensors, BAND)
    f_true = newmark_frequency([truth_modes.group_frequency(g) for g in range(len(truth_modes.groups))], dt)
    obs12 = observability(tbmdyn.build(secret), sensors, duration_s=duration, sample_rate_hz=a.sample_rate,
                          channel_rms=rms[:len(sensors.sensors)], band_hz=BAND)
    vs_truth = compare_modes(ident, truth_modes, model_hz=f_true, observability=obs12)
    start = model_modes(tbmdyn.build(base), sensors, ID_BAND)
    vs_start = compare_modes(ident, start, frequency_window=0.15)
    targets = measured_targets(vs_start, base, step_dt=dt)
    bounds = [Bound(p, v / 3, v * 3) for p, v in
              ((p, float(getattr(getattr(base, p.split(".")[0]), p.split(".")[1]))) for p in CHANGED)]
    t0 = time.perf_counter()
    fit = calibrate(base, bounds, targets)
    t_fit = time.perf_counter() - t0
    doc = {
        "duration_s": duration, "dt_s": dt, "sample_rate_hz": a.sample_rate, "channels": len(a.channels),
        "noise": 0.05, "seed": seed, "csv_equals_uff": same, "seconds": {"simulate": t_sim, "identify": t_id,
                                                                       "calibrate": t_fit},
        "identified": ident.to_pandas().to_dict(orient="records"),
        "against_truth": vs_truth.to_pandas().assign(newmark_model_hz=f_true, crb=[
            float(obs12.crb[obs12.at(truth_modes.group_frequency(g))])
            for g in range(len(truth_modes.groups))]).to_dict(orient="records"),
        "observability_12": obs12.to_pandas().to_dict(orient="records"),
        "mac_matrix": vs_truth.mac.tolist(),
        "drive_file_17": vs17.to_pandas().assign(newmark_model_hz=f17, crb=[
            float(obs17.crb[obs17.at(modes17.group_frequency(g))]) for g in range(len(modes17.groups))]).to_dict(
            orient="records"),
        "observability_eight_motor_speeds": obs_drive.to_pandas().to_dict(orient="records"),
        "eight_motor_speeds_5_14_hz": vs_drive.to_pandas().assign(newmark_model_hz=drive_hz).to_dict(
            orient="records"),
        "unpaired_identified_hz": [ident.modes[j].frequency_hz for j in vs_truth.unpaired()],
        "harmonics_hz": [(h.harmonic, h.frequency_hz) for h in ident.harmonics],
        "targets": [(t.frequency_hz, t.mode) for t in targets],
        "recovered": {p: {"true": truth[p], "start": float(s), "fitted": float(v), "error": float(v / truth[p] - 1)}
                      for p, s, v in zip(fit.parameters, fit.start, fit.values, strict=True)},
        "singular_values": [float(s) for s in fit.singular_values],
    }
    (out / "result.json").write_text(json.dumps(doc, indent=1, default=float))
    print(json.dumps(doc, indent=1, default=float))


if __name__ == "__main__":
    main()
