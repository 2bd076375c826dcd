"""An interrupt during a time response never waits for the background threads (issue 18).

``simulate`` computes the next chunk of cutter loads in one thread and filters the kernel's last
block in another. An interrupt can leave a lock held that the work in flight then waits for
(numba's compiler lock, a module's import lock: both are released in Python code that the
interrupt can skip), so waiting for that work on the way out can hang for ever. That was the hang
of ``tbmdyn simulate`` after a SIGINT during set-up (the loop of full runs, run 7).

These tests hold the work in flight on an event, raise the interrupt from the progress callback
(which runs in the caller's thread between two chunks), and require the interrupt to reach the
caller while the work is still held. A blocked thread is released after ``HOLD`` s in any case, so
a regression fails (the interrupt arrives only after the release) instead of hanging the suite.
"""

import threading

import pytest

import tbmdyn
from tbmdyn.analysis.newmark.decimate import FirDecimator
from tbmdyn.excitation.loads import CutterLoads

HOLD = 20.0  # s: far beyond the time the interrupt needs to unwind (milliseconds)


class Interrupt(KeyboardInterrupt):
    pass


@pytest.fixture(scope="module")
def tbm():
    return tbmdyn.build(tbmdyn.load_machine())


def hold_off_the_main_thread(monkeypatch, cls, name):
    """``cls.name`` blocks (up to HOLD s) when a background thread calls it; the event says when
    it was let go, and ``entered`` when a background call started."""
    released, entered = threading.Event(), threading.Event()
    original = getattr(cls, name)

    def held(self, *args, **kwargs):
        if threading.current_thread() is not threading.main_thread():
            entered.set()
            released.wait(HOLD)
            released.set()
        return original(self, *args, **kwargs)

    monkeypatch.setattr(cls, name, held)
    return released, entered


def interrupt_when(entered):
    def on_progress(done, total):
        assert entered.wait(HOLD), "no background call was made: the test would prove nothing"
        raise Interrupt

    return on_progress


def test_an_interrupt_does_not_wait_for_the_load_thread(tbm, monkeypatch):
    released, entered = hold_off_the_main_thread(monkeypatch, CutterLoads, "body_loads")
    with pytest.raises(Interrupt):  # 7 s: the loads come in chunks of 65,536 steps, a second one is needed
        tbmdyn.simulate(tbm, duration=7.0, output_every=100, on_progress=interrupt_when(entered))
    assert not released.is_set(), "the interrupt waited for the load thread's chunk in flight"
    released.set()


def test_an_interrupt_does_not_wait_for_the_filter_thread(tbm, monkeypatch):
    assert tbm.machine.solver.output_filter == "fir"  # the decimation filter runs in its own thread
    released, entered = hold_off_the_main_thread(monkeypatch, FirDecimator, "push")
    with pytest.raises(Interrupt):
        tbmdyn.simulate(tbm, duration=0.5, output_every=10, on_progress=interrupt_when(entered))
    assert not released.is_set(), "the interrupt waited for the filter thread's block in flight"
    released.set()

