"""Fixtures shared by several test files."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from tbmdyn.runtime import single_thread_blas, single_thread_blas_env

# --- one BLAS thread in every test process ------------------------------------------------------
# As the command line runs (tbmdyn.runtime). The environment reaches the xdist workers (started
# after this file is read) and the subprocesses of the tests before their BLAS loads; this process
# had numpy loaded by the plugins already, so its pools are limited directly. Measured on the
# 2-core machine at load 10: parameter_sensitivity (57 modal analyses of 64 DOF) 34 s with two
# OpenBLAS threads, 1.7 s with one (the threads wait for each other on the shared cores).
single_thread_blas_env()
single_thread_blas()

# --- the numba cache, compiled once while the xdist workers start ---------------------------------

WARM_UP_PROCESSES = 2
"""Processes that compile the kernels (tbmdyn.analysis.warm_up), the machine's two cores."""
WARM_UP_LOCK = "TBMDYN_TEST_WARM_UP_LOCK"
"""Environment variable naming the lock file the controller holds while the warm-up runs."""
_warm_up: dict[str, Any] = {}


def pytest_configure(config: pytest.Config) -> None:
    """In the controller of an xdist run (``make test``: ``-n 2``): compile every numba kernel into
    the on-disk cache in two processes that split them, instead of each worker compiling at first
    use the kernels of its files (the same kernel in both workers when both need it; test files
    waiting minutes on a fresh clone). The workers start and collect meanwhile (about 10 CPU s
    each), then wait on the lock before their first test. With a warm cache the warm-up only loads
    the kernels, hidden behind the collection. ``TBMDYN_TEST_WARM_UP=0`` skips it."""
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    if os.environ.get("TBMDYN_TEST_WARM_UP", "1") == "0":
        return
    from tbmdyn.analysis.warm_up import start_parts

    fd, path = tempfile.mkstemp(prefix="tbmdyn-warm-up-", suffix=".lock")
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.environ[WARM_UP_LOCK] = path  # inherited by the workers, started after this hook
    start, children = time.perf_counter(), start_parts(WARM_UP_PROCESSES)

    def wait() -> None:
        try:
            _warm_up["statuses"] = [child.wait(timeout=1800) for child in children]
        finally:
            _warm_up["seconds"] = time.perf_counter() - start
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    _warm_up.update(path=path, thread=threading.Thread(target=wait, daemon=True))
    _warm_up["thread"].start()


@pytest.hookimpl(tryfirst=True)
def pytest_runtestloop(session: pytest.Session) -> None:
    """In an xdist worker, before its first test: wait until the controller's warm-up is done."""
    path = os.environ.get(WARM_UP_LOCK)
    if path and hasattr(session.config, "workerinput"):
        with open(path) as lock:
            fcntl.flock(lock, fcntl.LOCK_SH)


def pytest_unconfigure(config: pytest.Config) -> None:
    if "thread" in _warm_up and not hasattr(config, "workerinput"):
        _warm_up["thread"].join(timeout=60)
        os.environ.pop(WARM_UP_LOCK, None)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(_warm_up["path"])


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """The random order's seed (to repeat a failing order), and one line: how long the warm-up
    took, and whether a part failed (its kernels then compile at first use; the tests that use
    them say what is wrong)."""
    seed = getattr(terminalreporter.config.option, "randomly_seed", None)
    if isinstance(seed, int):  # pytest-randomly's order: `-p randomly --randomly-seed=N` repeats it
        terminalreporter.write_line(f"random order: --randomly-seed={seed}")
    if "statuses" in _warm_up:
        statuses = _warm_up["statuses"]
        state = "ok" if not any(statuses) else f"exit statuses {statuses}"
        terminalreporter.write_line(f"numba warm-up: {WARM_UP_PROCESSES} processes, "
                                    f"{_warm_up['seconds']:.0f} s (during the workers' start), {state}")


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


# --- the order of the files in an xdist run: the longest first --------------------------------------

LONGEST_FIRST = (
    "tests/test_report.py",  # first: it builds the shared report while the other worker runs the next file
    "tests/test_measured_close_ml.py",
    "tests/test_faults.py",
    "tests/test_report_interactive.py",  # the shared report is built by now: no worker waits for it
    "tests/test_measured.py",
    "src/tbmdyn/report/build.py",
    "tests/test_loader_property.py",
    "tests/test_sweep.py",
    "tests/test_studies.py",
    "tests/test_issue13.py",
    "tests/test_docs_build.py",
    "tests/test_promises.py",
    "examples/01_first_steps.ipynb",
    "examples/02_design_study_motor_shaft.ipynb",
    "examples/03_results_in_xarray_and_pandas.ipynb",
)
"""Files of more than ~10 s of a worker's time, longest first (``--durations=0`` summed by file, full
run of 2026-12-22). ``make test`` distributes whole files (``--dist loadfile``) in collection order
(``--no-loadscope-reorder``; xdist's own order is by number of tests, which sent the 7 tests of
close-mode ML, the notebooks and ``write_report``'s example last, one worker running them while the
other had finished)."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """In an xdist worker: the files of ``LONGEST_FIRST`` first, in that order (longest processing
    time first balances the two workers); every other file after them, in pytest-randomly's shuffled
    order, and the tests inside each file in its shuffled order (a stable sort). Each worker sorts the
    same collection with the same seed, so the workers agree on it, as xdist requires."""
    if not hasattr(config, "workerinput"):
        return
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(LONGEST_FIRST)))


# --- mutation testing: no drawn block carried over from the stats run -----------------------------
# mutmut forks each mutant's test process from one that has run the whole selection once (its
# stats run), so the process's cache of drawn fluctuation blocks (excitation/block_cache.py) is
# already full: a mutant of the drawing code (geology.Fluctuation._generate) then never runs and
# survives. Only under mutation testing (``make mutation`` sets MUTANT_UNDER_TEST) does each test
# start with that cache empty; a normal run defines no such fixture.
if os.environ.get("MUTANT_UNDER_TEST"):

    @pytest.fixture(autouse=True)
    def _no_blocks_from_an_earlier_test():
        from tbmdyn.excitation.block_cache import FLUCTUATION_BLOCKS

        FLUCTUATION_BLOCKS.clear()
