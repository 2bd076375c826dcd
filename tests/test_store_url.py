"""The sweep store at an fsspec URL (issue 15): object storage has no append, no rename and no lock,
so the store there is the NetCDF object, one case-log object per batch of finished cases and a
lock object (tbmdyn.studies.store_url). A sweep stopped part way keeps every finished case, a
rerun computes only the rest, and a second sweep on the same URL is refused."""

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import fsspec
import numpy as np
import pytest
import xarray as xr

from tbmdyn.errors import InputError
from tbmdyn.machine.loader import load_machine
from tbmdyn.studies import Execution, build_cases, run_sweep
from tbmdyn.studies.store import open_store
from tbmdyn.studies.store_url import LOCK_STALE_S, UrlStore, is_url, local_path

STOP_AFTER: list[int] = []
"""When set, :func:`stiffness_metric` raises KeyboardInterrupt on its call number ``STOP_AFTER[0]``."""
CALLS: list[int] = [0]


def stiffness_metric(machine, metrics, **_):
    """A cheap, exact evaluator: ``freq:2`` := motor shaft stiffness / 1e6 (known per case)."""
    CALLS[0] += 1
    if STOP_AFTER and CALLS[0] == STOP_AFTER[0]:
        raise KeyboardInterrupt  # an interrupt between cases: the sweep stops, nothing consolidated
    return {"freq:2": machine.drive.motor_shaft_stiffness / 1e6}


@pytest.fixture(scope="module")
def machine():
    return load_machine()


@pytest.fixture()
def url():
    fs = fsspec.filesystem("memory")
    name = f"memory://bucket{time.monotonic_ns()}/run/s.nc"
    yield name
    fs.rm(name.split("://", 1)[1].split("/run")[0], recursive=True)


def test_urls_and_paths():
    assert is_url("s3://b/s.nc") and is_url("memory://b/s.nc")
    assert not is_url("file:///tmp/s.nc") and not is_url("/tmp/s.nc") and not is_url(Path("/tmp/s.nc"))
    assert local_path("file:///tmp/a/s.nc") == Path("/tmp/a/s.nc")


def test_an_interrupted_sweep_at_a_memory_url_keeps_its_cases_and_resumes(machine, url):
    cases = build_cases(machine, ["drive.motor_shaft_stiffness=2e6:9e6:8"])
    CALLS[0], STOP_AFTER[:] = 0, [4]
    with pytest.raises(KeyboardInterrupt):
        run_sweep(machine, cases, ["freq:2"], url, execution=Execution(jobs=1), evaluator=stiffness_metric)
    fs = fsspec.filesystem("memory")
    store = UrlStore(url)
    assert not fs.exists(store.lock_path)  # the stopped sweep let go of its lock
    whole = store.read()
    assert list(whole["status"].values) == ["pending"] * 8  # the NetCDF object alone: written at the start
    ds = open_store(url)  # with its case-log objects: the three finished cases
    assert list(ds["status"].values) == ["done"] * 3 + ["pending"] * 5
    expected = np.array([c.coord("drive.motor_shaft_stiffness") / 1e6 for c in cases])
    np.testing.assert_array_equal(ds["freq_2"].values[:3], expected[:3])

    STOP_AFTER[:] = []
    res = run_sweep(machine, cases, ["freq:2"], url, execution=Execution(jobs=1), evaluator=stiffness_metric)
    assert (res.computed, res.skipped, res.failed) == (5, 3, 0)
    final = store.read()  # consolidated: everything in the NetCDF object, no log left
    assert list(final["status"].values) == ["done"] * 8
    assert list(final["run"].values) == [1] * 3 + [2] * 5  # the first three kept, not recomputed
    np.testing.assert_array_equal(final["freq_2"].values, expected)
    assert not fs.exists(store.log_dir) or not fs.ls(store.log_dir)
    assert not fs.exists(store.lock_path)


def test_a_live_lock_is_refused_and_a_stale_one_taken_over(machine, url):
    cases = build_cases(machine, ["drive.motor_shaft_stiffness=2e6,3e6"])
    fs = fsspec.filesystem("memory")
    lock = UrlStore(url).lock_path
    fresh = {"owner": "x", "host": "elsewhere", "pid": 1, "time": time.time()}
    fs.pipe_file(lock, json.dumps(fresh).encode())
    with pytest.raises(InputError, match="another sweep is writing this store"):
        run_sweep(machine, cases, ["freq:2"], url, execution=Execution(jobs=1), evaluator=stiffness_metric)
    assert not fs.exists(UrlStore(url).path)  # refused before any write
    stale = dict(fresh, time=time.time() - LOCK_STALE_S - 1)  # its sweep stopped refreshing it
    fs.pipe_file(lock, json.dumps(stale).encode())
    res = run_sweep(machine, cases, ["freq:2"], url, execution=Execution(jobs=1), evaluator=stiffness_metric)
    assert res.computed == 2
    dead = {"owner": "y", "host": socket.gethostname(), "pid": 2**22 + 12345, "time": time.time()}
    fs.pipe_file(lock, json.dumps(dead).encode())  # this host, a pid that does not run: taken over at once
    res = run_sweep(machine, cases, ["freq:2"], url, execution=Execution(jobs=1), evaluator=stiffness_metric,
                    overwrite=True)
    assert res.computed == 2


def test_a_sweep_killed_on_the_object_path_loses_only_the_cases_in_flight(tmp_path):
    """``local://`` is the object path (no append, no rename, no POSIX lock) on this disk: a sweep
    process that dies after three cases leaves them in its log objects and its lock behind; the rerun
    takes the dead sweep's lock over and computes only the rest."""
    store = f"local://{tmp_path}/k.nc"
    args = [sys.executable, "-m", "tbmdyn.cli", "sweep", "--vary", "drive.motor_shaft_stiffness=4e6:9e7:6",
            "--metric", "freq:2", "--metric", "freq:9", "-j", "1", "-o", store]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"), TBMDYN_SWEEP_EXIT_AFTER="3")
    crashed = subprocess.run(args, env=env, capture_output=True, text=True, timeout=180)
    assert crashed.returncode == 3, crashed.stderr  # os._exit: no cleanup, as a kill
    assert (tmp_path / ".k.nc.lock").exists()
    ds = open_store(store)
    assert list(ds["status"].values) == ["done"] * 3 + ["pending"] * 3
    before = ds["freq_9"].values[:3].copy()
    from tbmdyn.studies.cases import build_cases as bc

    machine = load_machine()
    res = run_sweep(machine, bc(machine, ["drive.motor_shaft_stiffness=4e6:9e7:6"]), ["freq:2", "freq:9"], store,
                    execution=Execution(jobs=1))
    assert (res.computed, res.skipped) == (3, 3)
    after = xr.load_dataset(tmp_path / "k.nc", engine="scipy")
    assert list(after["status"].values) == ["done"] * 6
    np.testing.assert_array_equal(after["freq_9"].values[:3], before)
    assert not (tmp_path / ".k.nc.lock").exists()


@pytest.mark.parametrize("url, needle", [
    ("foo://x/s.nc", "cannot open this URL (ValueError: Protocol not known: foo)"),
    ("memory://x/s.txt", "use a name ending in .nc"),
])
def test_a_bad_url_is_one_line_and_exit_2(url, needle):
    from typer.testing import CliRunner

    from tbmdyn.cli import app

    r = CliRunner().invoke(app, ["sweep", "--vary", "operation.speed_rpm=4", "--metric", "freq:2", "-o", url])
    assert r.exit_code == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and url in lines[0]
