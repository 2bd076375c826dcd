"""A signal after a command's work is done, while the interpreter unwinds and finalizes, still
ends ``tbmdyn`` with its one line and 128 + the signal, at once (issue 18).

The loop of SIGINTs at random instants found a ``simulate`` that died silently by the signal
(exit -2, nothing on stderr, its output complete): the interrupt landed after the command, on the
way out, where Python replaced the exit status with an uncaught KeyboardInterrupt. The window is
a few instructions wide in ``runpy``; the interpreter's finalization (``atexit``) is the same
window made wide here: a 30-s ``atexit`` callback, registered before ``tbmdyn`` starts, holds the
process in finalization after the command's JSON is written.
"""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HOLD = 30  # s: the atexit callback; the signal must end the process long before it returns
PROGRAM = ("import atexit, runpy, sys, time; atexit.register(time.sleep, {hold}); "
           "sys.argv = ['tbmdyn', 'params', '--json']; runpy.run_module('tbmdyn', run_name='__main__')")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_finalization_ends_with_one_line(tmp_path, sig):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-c", PROGRAM.format(hold=HOLD)], cwd=tmp_path, env=env,
                                stdout=out, stderr=err, text=True, start_new_session=True)
        try:
            deadline = time.monotonic() + 120
            while not Path(f"/proc/{proc.pid}/fd/1").exists() or os.path.getsize(f"/proc/{proc.pid}/fd/1") == 0:
                assert proc.poll() is None, "the command ended before its atexit hold"
                assert time.monotonic() < deadline, "params --json wrote nothing in 120 s"
                time.sleep(0.05)
            time.sleep(0.5)  # the JSON is written and flushed: the process is in its atexit hold
            assert proc.poll() is None
            sent = time.monotonic()
            os.kill(proc.pid, sig)
            rc = proc.wait(timeout=HOLD + 30)
            waited = time.monotonic() - sent
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    assert stdout.rstrip().endswith("]"), "the command's output (a JSON list) is complete"
    assert (rc, stderr.strip()) == (128 + sig, "tbmdyn: error: interrupted")
    assert waited < HOLD / 2, f"the signal waited for the finalization ({waited:.1f} s)"
