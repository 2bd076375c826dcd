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

import contextlib
import signal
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


def hold_off_the_main_thread(monkeypatch, cls, *names):
    """Each ``cls.name`` blocks (up to HOLD s) when a background thread calls it; the event says
    when it was let go, and ``entered`` when a background call started."""
    released, entered = threading.Event(), threading.Event()

    def holding(original):
        def held(self, *args, **kwargs):
            if threading.current_thread() is not threading.main_thread():
                entered.set()
                released.wait(HOLD)
                released.set()
            return original(self, *args, **kwargs)
        return held

    for name in names:
        monkeypatch.setattr(cls, name, holding(getattr(cls, name)))
    return released, entered


def interrupt_when(entered):
    def on_progress(done, total):
        assert entered.wait(HOLD), "no background call was made: the test would prove nothing"
        raise Interrupt

    return on_progress


def test_an_interrupt_does_not_wait_for_the_load_thread(tbm, monkeypatch):
    # the load thread writes the force rows with the load kernel (force_rows); body_loads is the
    # path of outputs that keep the body loads: either one held proves the point
    released, entered = hold_off_the_main_thread(monkeypatch, CutterLoads, "force_rows", "body_loads")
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



@pytest.fixture
def swallowed_interrupt():
    """tbmdyn's handlers, and a SIGINT already handled by them and then swallowed (as C code or a
    library's ``except Exception`` does): pending, but no longer raising by itself."""
    from tbmdyn.files import clear_interrupt, install_signal_handlers, interrupt_pending

    saved = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    install_signal_handlers()
    try:
        with contextlib.suppress(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
        assert interrupt_pending()
        yield
    finally:
        clear_interrupt()
        signal.signal(signal.SIGINT, saved[0])
        signal.signal(signal.SIGTERM, saved[1])


def waiting_on_a_lock_we_hold():
    """A thread that waits (up to HOLD s) for a lock this thread holds: the hang of run 9 of the
    SIGINT loop (the writer's import thread on the import lock the interrupt left held)."""
    lock = threading.Lock()
    lock.acquire()
    thread = threading.Thread(target=lambda: lock.acquire(timeout=HOLD), daemon=True)
    thread.start()
    return lock, thread


def test_a_swallowed_interrupt_ends_a_join(swallowed_interrupt):
    from tbmdyn.files import join_or_interrupt

    lock, thread = waiting_on_a_lock_we_hold()
    with pytest.raises(KeyboardInterrupt):
        join_or_interrupt(thread)
    assert thread.is_alive(), "the interrupt waited for the thread"
    lock.release()


def test_a_swallowed_interrupt_ends_a_wait_for_a_result(swallowed_interrupt):
    from concurrent.futures import ThreadPoolExecutor

    from tbmdyn.files import result_or_interrupt

    lock = threading.Lock()
    lock.acquire()
    pool = ThreadPoolExecutor(max_workers=1)
    job = pool.submit(lock.acquire, timeout=HOLD)
    with pytest.raises(KeyboardInterrupt):
        result_or_interrupt(job)
    assert not job.done(), "the interrupt waited for the job"
    lock.release()
    pool.shutdown(wait=True)


def test_without_an_interrupt_the_wait_returns_the_result():
    from concurrent.futures import ThreadPoolExecutor

    from tbmdyn.files import result_or_interrupt

    with ThreadPoolExecutor(max_workers=1) as pool:  # a result slower than the polling interval
        assert result_or_interrupt(pool.submit(lambda: threading.Event().wait(0.6) or 42), poll=0.1) == 42
