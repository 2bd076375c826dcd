"""A child forked by the report ends when its parent is killed outright (SIGKILL), instead of going on
drawing into a folder nobody reads (a killed ``tbmdyn report`` left one drawing for more than 10 s
on a busy machine: tests/test_faults.py's "a process of the run was left behind").

Each case runs a parent script that starts a child whose work takes 60 s, waits until the child has
written its process id, and kills itself with SIGKILL (no clean-up of its own can run). The child
must be gone within 5 s: the watcher looks every 0.1 s, and 5 s leaves room for a busy machine
while staying far below the 60 s the work would take."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}

PARENTS = {
    "end_with_parent": """
        import os, time
        from tbmdyn.report.children import end_with_parent
        parent = os.getpid()
        if os.fork() == 0:
            end_with_parent(parent)
            PID.write_text(str(os.getpid()))
            time.sleep(60)
            os._exit(0)
    """,
    "Forked": """
        import os, time
        from tbmdyn.report.forked import Forked
        def work():
            PID.write_text(str(os.getpid()))
            time.sleep(60)
            return 1
        part = Forked(work)
        assert part.forked
    """,
    "FigureJobs": """
        import os, time
        from matplotlib.figure import Figure
        from tbmdyn.report.figure_jobs import FigureJobs
        class SlowFigure(Figure):
            def savefig(self, *args, **kwargs):
                PID.write_text(str(os.getpid()))
                time.sleep(60)
        jobs = FigureJobs(workers=2)
        assert jobs.parallel
        jobs.save(SlowFigure(), OUT, "slow", ("svg",))
    """,
}


def running(pid: int) -> bool:
    """The process exists and is not a zombie (an ended orphan its adopter has not collected yet)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


@pytest.mark.skipif(not hasattr(os, "fork") or not Path("/proc/self/stat").exists(), reason="POSIX fork and /proc")
@pytest.mark.parametrize("how", list(PARENTS))
def test_a_child_ends_when_its_parent_is_killed_outright(tmp_path, how):
    pid_file = tmp_path / "child.pid"
    script = "from pathlib import Path\n" + f"PID, OUT = Path({str(pid_file)!r}), Path({str(tmp_path)!r})\n"
    script += textwrap.dedent(PARENTS[how]) + textwrap.dedent("""
        deadline = time.monotonic() + 60
        while not PID.exists() or not PID.read_text():
            assert time.monotonic() < deadline, "the child did not start"
            time.sleep(0.02)
        os.kill(os.getpid(), 9)
    """)
    # two usable cores for the report's parallel paths, whatever this test process may use
    # stderr to a file, not a pipe: the child holds the pipe open, and reading to its end would wait
    # for the child instead of watching it
    with open(tmp_path / "stderr", "w+") as err:
        proc = subprocess.run([sys.executable, "-c", script], env=ENV, stdout=subprocess.DEVNULL, stderr=err,
                              timeout=120, preexec_fn=lambda: os.sched_setaffinity(0, range(os.cpu_count() or 2))
                              if hasattr(os, "sched_setaffinity") else None)
        err.seek(0)
        assert proc.returncode == -signal.SIGKILL, err.read()
    child = int(pid_file.read_text())
    deadline = time.monotonic() + 5.0
    while running(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    ended = not running(child)
    if not ended:
        os.kill(child, signal.SIGKILL)
    assert ended, f"the child {child} was still working 5 s after its parent was killed ({how})"
