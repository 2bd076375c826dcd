"""Fixtures shared by several test files."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

# --- one report for every test that only reads it -----------------------------------------------

REPORT_DURATION_S = "2"
"""Simulated time of the shared report's time response, s."""


def _shared_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of this test run that every xdist worker of the run sees (the parent of the
    workers' own base folders); without xdist, this process's base folder."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def _build_report(root: Path) -> None:
    """``tbmdyn report`` through the real program with every option that adds to the page: the
    ``.mat`` export, the measured section (issue 16) and the quick studies. Its exit status and
    stderr are kept in ``root/build.json`` for the processes that did not run it."""
    from test_measured_report import BAND, measured_files

    out = root / "out"
    record, sensors = measured_files(root)
    env = {**os.environ, "COLUMNS": "120"}
    env.pop("TBMDYN_DEBUG", None)
    proc = subprocess.run([sys.executable, "-m", "tbmdyn.cli", "report", "-o", str(out), "--duration",
                           REPORT_DURATION_S, "--export", "mat", "--measured", str(record), "--sensors", str(sensors),
                           "--band", BAND, "--studies-quick"], capture_output=True, text=True, timeout=1800, env=env)
    (root / "build.json").write_text(json.dumps({"returncode": proc.returncode, "stderr": proc.stderr}),
                                     encoding="utf-8")


@pytest.fixture(scope="session")
def shared_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The report folder of ``tbmdyn report -o DIR --duration 2 --export mat --measured ... --studies-quick``,
    built once per test run (the first xdist worker that needs it builds it under a file lock, the
    other waits and reads it). Tests must not change it: copy it first."""
    root = _shared_root(tmp_path_factory) / "shared-report"
    root.mkdir(exist_ok=True)
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
        if not (root / "build.json").is_file():
            _build_report(root)
    build = json.loads((root / "build.json").read_text(encoding="utf-8"))
    stderr = build["stderr"]
    assert build["returncode"] == 0, stderr
    # not a terminal: no progress output, only the final line
    assert stderr.strip().splitlines()[-1].startswith("wrote "), stderr
    assert "report:" not in stderr
    return root / "out"
