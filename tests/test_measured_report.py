"""``tbmdyn report --measured DATA --sensors FILE`` (issue 16): the default report carries the section
"Measured against the model".

The report itself is made once, by the ``shared_report`` fixture of tests/conftest.py, with the record
of :func:`measured_files` (so that the suite makes no second report) and checked there on disk and
in headless Chromium (``test_report_has_the_measured_section``). The record is small: three axial
accelerometers on the cutterhead, 12 s at 1 kHz simulated with a 1 ms step (the example of
:func:`tbmdyn.analysis.measured.compare_measurement`), identified in :data:`BAND`, where the model's
axial mode (69.2 Hz) is found where the 1 ms Newmark run puts it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from helpers import one_line_error
from tbmdyn.cli import app

SENSORS = '\n'.join(f'[[sensor]]\nchannel = "{c}"\nquantity = "acceleration"\nunit = "m/s^2"\ndof = "{d}"\n'
                    for c, d in (("Z", "center.z"), ("S1", "split1.z"), ("S2", "split2.z")))
BAND = "40:100"
DT = 1e-3
runner = CliRunner()


def measured_files(folder: Path) -> tuple[Path, Path]:
    """A simulated TDMS record of the three sensors of :data:`SENSORS` in ``folder`` and its sensor file."""
    import tbmdyn
    from tbmdyn.analysis.synthetic import simulated_record
    from tbmdyn.measurement import load_sensors, write_tdms

    sensors = folder / "sensors.toml"
    sensors.write_text(SENSORS, encoding="utf-8")
    rec = simulated_record(tbmdyn.build(tbmdyn.load_machine()), load_sensors(sensors), duration=12.0, dt=DT,
                           seed=3)
    write_tdms(rec, folder / "record.tdms")
    return folder / "record.tdms", sensors


def test_report_measured_bad_input_exits_2_before_any_work(tmp_path):
    """A record without its sensor file (or the other way round) is refused before the report's
    imports (the record's own checks, unit, time, rate, are those of ``tbmdyn compare``, tested in
    tests/test_measured.py and tests/test_measured_tdms.py)."""
    sensors = tmp_path / "sensors.toml"
    sensors.write_text(SENSORS, encoding="utf-8")
    t = np.arange(2000) * 1e-3
    rows = "".join(f"{a:.17g},{np.sin(50 * a):.17g},{np.cos(70 * a):.17g},{np.sin(90 * a):.17g}\n" for a in t)
    record = tmp_path / "r.csv"
    record.write_text("time_s,Z,S1,S2\n" + rows, encoding="utf-8")
    out = tmp_path / "r"
    one_line_error(runner.invoke(app, ["report", "-o", out, "--measured", record]), "--sensors", "needs")
    one_line_error(runner.invoke(app, ["report", "-o", out, "--sensors", sensors]), "--measured", "needs")
    assert not out.exists()
