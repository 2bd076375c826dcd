"""Fault injection (issue 13): kills at random instants, lost Dask workers and scheduler, a full
disk, concurrent sweeps. Rerun with ``pytest tests/test_faults.py``; each kill's seed is in its test id
(``seed=N`` gives the signal's delay through ``random.Random(N)``).

After every fault: the target is the old one, absent, or a complete new one; no finished sweep case
is lost; the command exits with one line (130 SIGINT, 143 SIGTERM, 0 if it finished first) and no
traceback; no process of the run is left (each run is its own process group).
"""

import contextlib
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5netcdf
import numpy as np
import pytest

from tbmdyn.studies.store import open_store

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "TBMDYN_DASK_TIMEOUT": "6", "PYTHONFAULTHANDLER": "1"}
EXPECT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -9}
SIM = ["simulate", "--duration", "3", "--output-every", "1", "--transient", "0.5"]
SIM_SAMPLES = 30001
SWEEP = ["sweep", "--vary", "operation.speed_rpm=3:6:4", "--metric", "rms:center.z", "--duration", "0.5",
         "--transient", "0.1"]


def start(args, cwd, env=None, command=None, **kw):
    """``tbmdyn ARGS`` (or ``command``) in its own process group; its output goes to files (a pipe could
    fill and block it)."""
    out = tempfile.TemporaryFile("w+")  # noqa: SIM115 - closed by finish
    err = tempfile.TemporaryFile("w+")  # noqa: SIM115
    argv = command or [sys.executable, "-m", "tbmdyn", *map(str, args)]
    proc = subprocess.Popen(argv, cwd=cwd, env={**ENV, **(env or {})}, stdout=out, stderr=err, text=True,
                            start_new_session=True, **kw)
    proc.outputs = (out, err)
    return proc


def finish(proc, timeout=300):
    """Wait for ``proc`` (a hang fails the test); then no process of its group may be left.

    The bound tells a hang from a slow run: on the 2-core machine at load 18 the sweep resume took
    up to 60 s and once more than 120 s (the old bound), with nothing on its stderr."""
    out_f, err_f = proc.outputs
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        # SIGABRT first: faulthandler (PYTHONFAULTHANDLER in ENV) writes where every thread of the main
        # process was, so a hang names its line instead of leaving an empty message
        os.killpg(proc.pid, signal.SIGABRT)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=10)
        with contextlib.suppress(ProcessLookupError):  # the abort ended the group: its stacks are written
            os.killpg(proc.pid, signal.SIGKILL)
        err_f.seek(0)
        # the threads' stacks, not the list of extension modules faulthandler writes after them (a
        # hang of the report's second run at load 13 showed only that list)
        where = err_f.read().split("\nExtension modules:")[0]
        pytest.fail(f"the command hung for {timeout} s: {where[-4000:]}")
    out_f.seek(0)
    err_f.seek(0)
    out, err = out_f.read(), err_f.read()
    out_f.close()
    err_f.close()
    deadline = time.monotonic() + 10
    while True:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("a process of the run was left behind")
        time.sleep(0.2)
    return proc.returncode, out, err


def kill_after(proc, sig, delay):
    time.sleep(delay)
    if proc.poll() is None:
        os.kill(proc.pid, sig)


def started_before_tbmdyn(rc, err, sig):
    """The signal came while the interpreter itself started, before tbmdyn's first line ran (its
    handlers are the first thing ``python -m tbmdyn`` does): Python's own behaviour, killed by the
    signal, or its KeyboardInterrupt report from frozen start-up code with no tbmdyn frame in it."""
    if rc == -sig and err == "":
        return True
    return (sig == signal.SIGINT and rc in (-sig, 1) and err.rstrip().endswith("KeyboardInterrupt")
            and all(frame in BEFORE_HANDLERS for frame in tbmdyn_frames(err)))


# What runs before the first handler: the package's own import (``python -m`` imports it first) and
# the statement in ``__main__`` that fetches ``_signal``.
_MAIN_LINES = (ROOT / "src" / "tbmdyn" / "__main__.py").read_text().splitlines()
BEFORE_HANDLERS = {("__init__.py", None), ("errors.py", None),
                   ("__main__.py", 1 + next(i for i, t in enumerate(_MAIN_LINES) if t.startswith("import _signal")))}


def tbmdyn_frames(err: str) -> list[tuple[str, int | None]]:
    """The (file, line) of each tbmdyn frame in a traceback; the line only for ``__main__``."""
    frames = re.findall(r'File "[^"]*tbmdyn[/\\](\w+\.py)", line (\d+)', err)
    return [(name, int(line) if name == "__main__.py" else None) for name, line in frames]


def check_exit(rc, err, sig):
    if started_before_tbmdyn(rc, err, sig):
        return
    assert rc in (0, EXPECT[sig]), (rc, err)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    if sig != signal.SIGKILL:
        assert len(err.strip().splitlines()) <= 1, err
        if rc != 0:
            assert err.strip() == "tbmdyn: error: interrupted", err


def temp_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and not p.name.endswith(".lock"))


KILLS = [(signal.SIGINT, 1), (signal.SIGTERM, 2), (signal.SIGKILL, 4), (signal.SIGTERM, 5)]


@pytest.fixture(scope="module")
def old_nc(tmp_path_factory):
    folder = tmp_path_factory.mktemp("old")
    proc = start([*SIM[:1], "-o", folder / "old.nc", "--duration", "0.2", "--transient", "0.1"], folder)
    assert finish(proc)[0] == 0
    return (folder / "old.nc").read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "seed"), KILLS, ids=[f"{s.name}-seed={n}" for s, n in KILLS])
def test_kill_simulate_at_a_random_instant(tmp_path, old_nc, sig, seed):
    out = tmp_path / "r.nc"
    out.write_bytes(old_nc)
    proc = start([*SIM, "-o", out], tmp_path)
    kill_after(proc, sig, random.Random(seed).uniform(0.3, 6.0))
    rc, _, err = finish(proc)
    check_exit(rc, err, sig)
    if out.read_bytes() != old_nc:  # else: the old file, intact
        with h5netcdf.File(out, "r") as f:
            assert f.dimensions["time"].size == SIM_SAMPLES
    if sig != signal.SIGKILL:
        assert temp_files(tmp_path) == []
    else:  # a killed run's temporary file is removed by the next run on the same target
        proc = start(["simulate", "-o", out, "--duration", "0.2", "--transient", "0.1"], tmp_path)
        assert finish(proc)[0] == 0
        assert temp_files(tmp_path) == []


def store_cases(store: Path) -> dict[str, tuple[str, float, int]]:
    if not store.exists():
        return {}
    ds = open_store(store)  # the file and its case log (a killed sweep leaves the log)
    return {str(k): (str(s), float(v), int(r)) for k, s, v, r in
            zip(ds["case_key"].values, ds["status"].values, ds["rms_center_z"].values, ds["run"].values, strict=True)}


SWEEP_KILLS = [(signal.SIGINT, 11, "-j2"), (signal.SIGTERM, 13, "dask")]


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "seed", "where"), SWEEP_KILLS,
                         ids=[f"{s.name}-seed={n}-{w}" for s, n, w in SWEEP_KILLS])
def test_kill_sweep_at_random_instants_loses_no_finished_case(tmp_path, sig, seed, where):
    store = tmp_path / "s.nc"
    execution = ["-j", "2"] if where == "-j2" else ["--workers", "2"]
    rng = random.Random(seed)
    finished: dict[str, tuple[str, float, int]] = {}
    for _ in range(1):  # a kill at a random instant, then a run to the end (SIGKILL: test_sweep.py)
        proc = start([*SWEEP, "-o", store, *execution], tmp_path)
        kill_after(proc, sig, rng.uniform(1.0, 8.0))
        rc, _, err = finish(proc)
        check_exit(rc, err, sig)
        now = store_cases(store)
        for key, (status, value, run) in finished.items():
            if status == "done":
                assert now[key] == (status, value, run), key  # kept, not recomputed
        finished = now
    proc = start([*SWEEP, "-o", store, "-j", "2"], tmp_path)
    rc, _, err = finish(proc)
    assert rc == 0, err
    final = store_cases(store)
    assert all(s == "done" for s, _, _ in final.values()) and len(final) == 4
    for key, (status, value, run) in finished.items():
        if status == "done":
            assert final[key] == (status, value, run)
    assert temp_files(tmp_path) == []


REPORT_KILLS = [(signal.SIGTERM, 22), (signal.SIGKILL, 23)]


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "seed"), REPORT_KILLS, ids=[f"{s.name}-seed={n}" for s, n in REPORT_KILLS])
def test_kill_report_at_a_random_instant(tmp_path, sig, seed):
    rep = tmp_path / "rep"
    rep.mkdir()  # an earlier report: the marker and its page
    (rep / ".tbmdyn-report").write_text("{}\n")
    (rep / "index.html").write_text("old report")
    proc = start(["report", "-o", rep, "--duration", "0.3"], tmp_path)
    kill_after(proc, sig, random.Random(seed).uniform(1.0, 12.0))
    rc, _, err = finish(proc, timeout=180)
    check_exit(rc, err, sig)
    if (rep / "index.html").read_text(encoding="utf-8") != "old report":
        assert rc == 0 and (rep / "figures").is_dir()
    else:
        assert sorted(p.name for p in rep.iterdir()) == [".tbmdyn-report", "index.html"]
    if sig != signal.SIGKILL:
        assert temp_files(tmp_path) == []
    else:  # the next run removes the killed run's staging folder (and is itself interrupted then)
        stale = temp_files(tmp_path)
        proc = start(["report", "-o", rep, "--duration", "0.3"], tmp_path)
        assert wait_for(lambda: not set(stale) & set(temp_files(tmp_path)), 120)
        os.kill(proc.pid, signal.SIGINT)
        rc, _, err = finish(proc)  # the bound of a slow run (finish): 180 s failed once at load 13, cold cache
        check_exit(rc, err, signal.SIGINT)
        assert temp_files(tmp_path) == []


@pytest.mark.slow
def test_concurrent_sweeps_on_one_store(tmp_path):
    store = tmp_path / "s.nc"
    (tmp_path / "link.nc").symlink_to(store)
    first = start([*SWEEP, "-o", store, "-j", "1", "--duration", "15"], tmp_path)
    assert wait_for(store.exists, 60)  # the first holds the lock now (it wrote the store, it is integrating)
    # Frozen while it holds the lock, the first cannot finish before the second asks for it (it
    # did, once in 16 full runs, after the sweeps got faster: the second then resumed a finished
    # store and exited 0). The lock is the kernel's: a stopped process keeps it.
    os.killpg(first.pid, signal.SIGSTOP)
    try:
        assert first.poll() is None, "the first sweep ended before it could be held"
        second = start([*SWEEP, "-o", tmp_path / "link.nc", "-j", "1", "--duration", "15"], tmp_path)
        rc2, _, err2 = finish(second)
    finally:
        os.killpg(first.pid, signal.SIGCONT)
    rc1, _, err1 = finish(first)
    assert rc1 == 0, err1
    assert rc2 == 2 and "another sweep is writing this store" in err2 and len(err2.strip().splitlines()) == 1
    assert (tmp_path / "link.nc").is_symlink()
    assert all(s == "done" for s, _, _ in store_cases(store).values())


# --- Dask: workers and scheduler lost, task content, timeouts -------------------------------

def dask_cli(*args, cwd, **kw):
    dask = Path(sys.executable).with_name("dask")
    return subprocess.Popen([str(dask), *map(str, args)], cwd=cwd, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True, **kw)


def wait_for(predicate, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.3)
    return False


def stop(*procs):
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=30)


LOST_VARY = "drive.pinion_mass=160:170:6"
"""With SWEEP's 4 speeds, 24 cases for the sweeps that lose their worker, then their scheduler: each
loss comes after one more case is done, so cases must be left then. With 8 cases (the old
``160,170``) a quiet machine finished the first sweep's cases between two polls but one, and the
second sweep all of them before its scheduler was stopped: exit 0 (loop 3 of 5 at load 2.6)."""

SLOW_TASKS = """\
import time
from distributed.diagnostics.plugin import WorkerPlugin

class HoldEachTask(WorkerPlugin):
    def transition(self, key, start, finish, **kwargs):
        if finish == "executing":
            time.sleep(0.25)

async def dask_setup(worker):
    await worker.plugin_add(HoldEachTask(), name="hold-each-task")
"""
"""A worker preload that holds each task 0.25 s before it runs, for the worker and scheduler that
are lost mid-sweep: 24 such cases take at least 6 s, against the 0.3 s between the test's looks at
the store, so cases are certainly left when the loss comes. Without it the 24 cases of 1.5 s took
about 1 s with the per-case caches: the worker had computed them all, and the client held every
result, by the time the first was seen in the store (exit 0)."""


@pytest.mark.slow
def test_dask_cluster_faults(tmp_path):
    # distributed is a required dependency: its missing command fails the suite, it is not skipped
    assert shutil.which("dask", path=str(Path(sys.executable).parent)), "the dask command (distributed) is missing"
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir()
    elsewhere.mkdir()
    (work / "layout.csv").write_text(  # a relative CSV input: the worker runs in another folder
        "radius_m,phase_deg,tilt_deg\n" + "".join(f"{0.3 + 0.1 * i},{37 * i % 360},0\n" for i in range(36)))
    sched_file = tmp_path / "scheduler.json"
    scheduler = dask_cli("scheduler", "--scheduler-file", sched_file, "--no-dashboard", "--port", "0",
                         cwd=elsewhere)
    worker = None
    try:
        assert wait_for(sched_file.exists), "the scheduler did not start"
        # a cluster that never starts work (no worker): one line, exit 1, within the timeout
        proc = start([*SWEEP, "-o", work / "none.nc", "--scheduler", sched_file], work)
        rc, _, err = finish(proc, timeout=90)
        assert rc == 1 and "no worker" in err and len(err.strip().splitlines()) == 1, err
        worker = dask_cli("worker", "--scheduler-file", sched_file, "--nthreads", "1", "--no-nanny",
                          "--no-dashboard", cwd=elsewhere)
        # CSV content carried in each task: every case done although the worker cannot see layout.csv
        proc = start([*SWEEP, "-o", work / "a.nc", "--scheduler", sched_file, "--set",
                      "loads.cutters.layout=layout.csv"], work)
        rc, _, err = finish(proc, timeout=120)
        assert rc == 0, err
        assert all(s == "done" for s, _, _ in store_cases(work / "a.nc").values())
        # every worker lost mid-sweep: one line, exit 1, the finished cases kept
        stop(worker)
        (elsewhere / "hold_each_task.py").write_text(SLOW_TASKS)
        slow_worker = ["worker", "--scheduler-file", sched_file, "--nthreads", "1", "--no-nanny",
                       "--no-dashboard", "--preload", "hold_each_task.py"]
        worker = dask_cli(*slow_worker, cwd=elsewhere)
        store = work / "b.nc"
        proc = start([*SWEEP, "-o", store, "--scheduler", sched_file, "--vary", LOST_VARY, "--duration", "1.5"], work)
        assert wait_for(lambda: any(s == "done" for s, _, _ in store_cases(store).values()), 90)
        stop(worker)
        rc, _, err = finish(proc, timeout=90)
        assert rc == 1 and "no worker" in err and len(err.strip().splitlines()) == 1, err
        done = {k: v for k, v in store_cases(store).items() if v[0] == "done"}
        assert done
        # the scheduler lost mid-sweep: one line, exit 1, the finished cases kept
        worker = dask_cli(*slow_worker, cwd=elsewhere)
        proc = start([*SWEEP, "-o", store, "--scheduler", sched_file, "--vary", LOST_VARY, "--duration", "1.5"], work)
        assert wait_for(lambda: len([v for v in store_cases(store).values() if v[0] == "done"]) > len(done), 90)
        stop(scheduler)
        rc, _, err = finish(proc, timeout=90)
        assert rc == 1 and "Dask scheduler" in err and len(err.strip().splitlines()) == 1, err
        after = store_cases(store)
        assert all(after[k] == v for k, v in done.items())
    finally:
        stop(*(p for p in (worker, scheduler) if p is not None))


# --- a full disk ----------------------------------------------------------------------------

@pytest.fixture
def small_tmpfs(tmp_path):
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("needs root to mount a 1 MB tmpfs")
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({res.stderr.decode().strip()})")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("every", ["10", "1"])
def test_disk_full_during_simulate_is_one_line_and_keeps_the_old_file(small_tmpfs, every):
    out = small_tmpfs / "r.nc"
    out.write_bytes(b"old" * 1000)
    (small_tmpfs / "filler").write_bytes(b"\0" * 600_000)
    proc = start(["simulate", "-o", out, "--duration", "1", "--output-every", every], small_tmpfs.parent)
    rc, _, err = finish(proc)
    assert rc == 2, (rc, err)
    assert len(err.strip().splitlines()) == 1 and ("free space" in err or "disk full" in err), err
    assert out.read_bytes() == b"old" * 1000
    assert temp_files(small_tmpfs) == []


def test_disk_full_while_the_file_is_written(small_tmpfs, tmp_path):
    """The free-space check passes (the estimate fits), the disk fills meanwhile: still one line."""
    out = small_tmpfs / "r.nc"
    out.write_bytes(b"old")
    script = (
        "import shutil, sys\n"
        "import tbmdyn.files as f\n"
        "f.check_free_space = lambda *a, **k: None\n"  # as if another process filled the disk after the check
        "import tbmdyn.analysis.response as r\n"
        "r.check_free_space = f.check_free_space\n"
        "from tbmdyn.cli import main\n"
        f"sys.argv = ['tbmdyn', 'simulate', '-o', {str(out)!r}, '--duration', '1', '--output-every', '1', '--double']\n"
        "main()\n")
    proc = start([], tmp_path, command=[sys.executable, "-c", script])
    rc, _, err = finish(proc)
    assert rc == 2, (rc, err)
    assert len(err.strip().splitlines()) == 1 and "disk full" in err, err
    assert out.read_bytes() == b"old"
    assert temp_files(small_tmpfs) == []


def test_interrupt_while_starting_is_one_line(tmp_path):
    """SIGINT at instants spread over the start-up (imports, typer building the command, argument
    parsing, the first work): every run ends with one line and 130, or, for a signal before tbmdyn's
    first line, as the interpreter does. Found by the random-instant test under load: a signal while
    typer built the command gave a traceback, one while it parsed the arguments a silent 130."""
    for delay in np.linspace(0.05, 0.7, 12):
        proc = start(["simulate", "-o", tmp_path / "r.nc", "--duration", "2"], tmp_path)
        kill_after(proc, signal.SIGINT, float(delay))
        rc, _, err = finish(proc)
        check_exit(rc, err, signal.SIGINT)
        if not started_before_tbmdyn(rc, err, signal.SIGINT):
            assert rc in (0, 130) and (rc == 0 or err.strip() == "tbmdyn: error: interrupted"), (delay, rc, err)


# --- the store's case log: a SIGKILL at any instant, whole writes included ------------------

STORE_WRITER = """
import json, sys
from tbmdyn.studies import store
from tbmdyn.studies.cases import Case
from tbmdyn.studies.metrics import parse_metrics
store.CONSOLIDATE_S = 0.02  # whole writes every few cases: the kill lands in them too
n = int(sys.argv[2])
cases = [Case(coords=(("operation.speed_rpm", i),), overrides=(f"operation.speed_rpm={i}",)) for i in range(n)]
attrs = {"tbmdyn_sweep": store.STORE_FORMAT, "metrics": json.dumps(["freq:1"]), "parameters": "[]", "settings": "{}"}
table = store.StoreTable(cases, parse_metrics(["freq:1"]), list(range(n)), attrs)
table.write(store.Path(sys.argv[1]))
for i in range(n):
    table.record(store.Path(sys.argv[1]), i, status="done", error="", worker="", elapsed_s=0.0, run=1,
                 values={"freq:1": i / 3})
    print(i, flush=True)
"""


@pytest.mark.parametrize("seed", [31])
def test_sigkill_while_storing_cases_loses_only_the_case_in_flight(tmp_path, seed):
    path = tmp_path / "s.nc"
    n = 5000
    proc = subprocess.Popen([sys.executable, "-c", STORE_WRITER, str(path), str(n)], env=ENV, cwd=tmp_path,
                            stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == "0"  # started storing
        time.sleep(random.Random(seed).uniform(0.05, 1.0))
        os.killpg(proc.pid, signal.SIGKILL)
        acked = 1 + sum(1 for _ in proc.stdout)  # case i was acknowledged after its record returned
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL and acked < n, "the writer ended before the kill"
    ds = open_store(path)
    done = np.flatnonzero(ds["status"].values == "done")
    # every acknowledged case is kept, and at most the one in flight besides (cases run in order)
    assert acked <= len(done) <= acked + 1 and (done == np.arange(len(done))).all()
    np.testing.assert_array_equal(ds["freq_1"].values[done], done / 3)  # exact: JSON keeps float64
    assert (ds["status"].values[len(done):] == "pending").all()


def test_an_interrupt_wrapped_while_a_class_is_built_is_an_interrupt(capsys):
    """The failure `test_interrupt_while_starting_is_one_line` found in a fresh-clone run: a SIGINT
    that lands while pydantic builds the machine schema's class on first import reaches the command
    as Python 3.11's RuntimeError("Error calling __set_name__ …") with the interrupt as its cause. It
    must end as an interrupt (one line, 130), not as an internal error (1)."""
    import typer

    from tbmdyn.cli.frame import guarded

    class Trips:
        def __set_name__(self, owner, name):
            raise KeyboardInterrupt

    @guarded
    def command():
        type("Machine", (), {"field": Trips()})  # 3.11 wraps the interrupt; 3.12+ passes it through

    with pytest.raises(typer.Exit) as stop:
        command()
    assert stop.value.exit_code == 130
    assert capsys.readouterr().err == "tbmdyn: error: interrupted\n"


SWALLOWED = """
import os, signal, sys, time
import typer
from tbmdyn.cli.frame import guarded
from tbmdyn.files import install_signal_handlers

install_signal_handlers()


@guarded
def command():
    try:  # as numba's C module set-up: the interrupt printed by PyErr_Print (sys.excepthook), cleared
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(30)
    except KeyboardInterrupt:
        sys.excepthook(*sys.exc_info())
    raise ImportError("numba._devicearray failed to import")  # its own error, no link to the interrupt


try:
    command()
except typer.Exit as stop:
    sys.exit(stop.exit_code)
"""


def test_an_interrupt_that_c_code_swallows_is_an_interrupt():
    """Found by 4 loops of the fault tests (seed 104): a SIGINT during numba's first import in
    ``simulate`` printed its traceback from C (``PyErr_Print``) and ended as "internal error:
    ImportError: numba._devicearray failed to import", exit 1. The pending interrupt must win: one
    line, 130, and no traceback from the C code's print."""
    proc = subprocess.run([sys.executable, "-c", SWALLOWED], capture_output=True, text=True, timeout=120,
                          env={**ENV, "PYTHONFAULTHANDLER": ""})
    assert (proc.returncode, proc.stderr) == (130, "tbmdyn: error: interrupted\n")
