"""The report's time-response part computed in a forked child (report/forked.py, report/time_part.py).

References: the same work computed in the calling process (``parallel=False``, one core), and
the report written with the part computed in place.
"""

from __future__ import annotations

import os
import time

import pytest

from tbmdyn.report import forked
from tbmdyn.report.forked import Forked

pytestmark = pytest.mark.skipif(not hasattr(os, "fork") or forked.usable_cores() < 2,
                                reason="no fork, or one core: the part is always computed in place")


def test_the_value_is_computed_by_a_child():
    parent = os.getpid()
    part = Forked(lambda: {"pid": os.getpid(), "values": list(range(5))})
    assert part.forked
    value = part.result()
    assert value["pid"] != parent and value["values"] == [0, 1, 2, 3, 4]
    assert not part.forked  # collected


def test_without_parallel_it_is_computed_here():
    part = Forked(os.getpid, parallel=False)
    assert not part.forked and part.result() == os.getpid()


def test_a_failing_child_leaves_the_work_to_the_parent():
    parent = os.getpid()

    def work() -> int:
        if os.getpid() != parent:
            raise RuntimeError("only in the child")
        return os.getpid()

    part = Forked(work)
    assert part.forked
    assert part.result() == parent  # the child's failure is not the answer: the parent computed it


def test_an_error_of_the_work_itself_is_raised_in_the_parent():
    def work() -> int:
        raise ValueError("bad input")

    part = Forked(work)
    with pytest.raises(ValueError, match="bad input"):
        part.result()


def test_abandon_ends_the_child():
    part = Forked(lambda: time.sleep(60))
    pid = part._pid
    part.abandon()
    assert not part.forked
    with pytest.raises(ChildProcessError):  # killed and already collected: no such child left
        os.waitpid(pid, os.WNOHANG)


def test_an_interrupt_while_waiting_leaves_the_child_to_abandon():
    import signal

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    part = Forked(lambda: time.sleep(60))
    pid = part._pid
    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        with pytest.raises(KeyboardInterrupt):
            part.result()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert part.forked  # still known, so the report's cleanup can stop it
    part.abandon()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def _files(root) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_the_time_part_from_a_child_is_the_part_computed_here(tmp_path, monkeypatch):
    import matplotlib as mpl
    import pandas as pd

    from tbmdyn import api
    from tbmdyn.report.time_part import time_part

    monkeypatch.setitem(mpl.rcParams, "svg.hashsalt", "fixed")  # SVG ids are random per save otherwise
    machine = api.load_machine(None)
    report = api.modal(machine)
    folders = {}
    for name in ("child", "here"):
        folders[name] = tmp_path / name
        (folders[name] / "figures").mkdir(parents=True)
        (folders[name] / "data").mkdir()
    part = Forked(lambda: time_part(folders["child"], False, report, machine, 0.3))
    assert part.forked
    child = part.result()
    here = time_part(folders["here"], False, report, machine, 0.3)
    assert child.reason == here.reason == "" and child.warnings == here.warnings == []
    assert child.time_html == here.time_html and child.loads_html == here.loads_html
    assert child.interactive_ids == here.interactive_ids == ["plot-time_histories", "plot-spectra"]
    pd.testing.assert_frame_equal(child.paper, here.paper)
    assert child.sim is None and here.sim is None  # the response is sent back only for the export
    a, b = _files(folders["child"]), _files(folders["here"])
    assert len(a) >= 14 and a.keys() == b.keys()  # 7 figures, 7 CSVs
    assert [k for k in a if a[k] != b[k]] == []


def test_while_waiting_is_called_until_the_childs_value_comes():
    calls = []
    part = Forked(lambda: time.sleep(0.5) or "done")
    assert part.result(while_waiting=lambda: calls.append(time.perf_counter())) == "done"
    # 0.5 s of the child's work polled every WAIT_POLL_S = 0.05 s: about 10 calls; at least 3 on
    # a loaded machine (a poll may return late, never early), none once the value is there
    assert len(calls) >= 3
    assert not part.forked


HAND_OVER = """
import json, sys
from pathlib import Path
import matplotlib as mpl
from tbmdyn import api
from tbmdyn.report.figure_jobs import FigureJobs
from tbmdyn.report.forked import Forked
from tbmdyn.report.time_part import time_part

mpl.rcParams["svg.hashsalt"] = "fixed"  # SVG ids are random per save otherwise
root = Path(sys.argv[1])
machine = api.load_machine(None)
report = api.modal(machine)
folders = {}
for name in ("handed", "here"):
    folders[name] = root / name
    (folders[name] / "figures").mkdir(parents=True)
    (folders[name] / "data").mkdir()
part = Forked(lambda: time_part(folders["handed"], False, report, machine, 0.3, hand_over=True))
forked = part.forked
handed = part.result()
drawn_in_child = [p.name for p in (folders["handed"] / "figures").iterdir()]
jobs = FigureJobs(workers=2)
for job in handed.figures:
    jobs.save(*job)
jobs.wait()
here = time_part(folders["here"], False, report, machine, 0.3)
print(json.dumps({"forked": forked, "drawn_in_child": drawn_in_child,
                  "stems": [stem for _, _, stem, _ in handed.figures], "here_figures": len(here.figures),
                  "same_html": handed.time_html == here.time_html and handed.loads_html == here.loads_html}))
"""


def test_figures_handed_over_by_the_child_save_the_files_the_child_would_write(tmp_path):
    """The report's time part hands its figures, pickled with its value, to the report's figure
    children (``hand_over``): their files are the bytes of the part's figures saved in place.

    Run in a fresh interpreter, as ``tbmdyn report`` runs: in a test worker that other tests have
    used, matplotlib's process-wide state (a backend chosen, pyplot imported) made one label of an
    unpickled figure land 19 pt away from the same figure drawn in place (about one full run in 30);
    the report's process never has that state, and the property is the report's."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src)}
    proc = subprocess.run([sys.executable, "-c", HAND_OVER, str(tmp_path)], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["forked"] and got["drawn_in_child"] == []  # nothing drawn in the child
    assert got["stems"] == [
        "loads", "time_histories", "spectra", "mesh_forces", "load_sharing", "bearing_locus", "part_lives"]
    assert got["here_figures"] == 0 and got["same_html"]
    a, b = _files(tmp_path / "handed"), _files(tmp_path / "here")
    assert len(a) >= 14 and a.keys() == b.keys()  # 7 figures, 7 CSVs
    assert [k for k in a if a[k] != b[k]] == []
