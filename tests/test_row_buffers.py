"""The force-row buffers a process keeps between runs (tbmdyn.analysis.setup_cache.ROW_BUFFERS):
a run on reused buffers equals one on fresh memory bitwise, a run of another shape gets its own
buffers, a failed run gives none back, and the pool stays within its bytes."""

from __future__ import annotations

import numpy as np
import pytest

from tbmdyn import api
from tbmdyn.analysis import response as rs
from tbmdyn.analysis.setup_cache import ROW_BUFFERS, BufferPool
from tbmdyn.errors import InputError
from tbmdyn.machine.loader import load_machine
from tbmdyn.studies import cases as sc


@pytest.fixture(scope="module")
def tbm():
    return api.build(load_machine())


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.uint64)


def test_a_run_on_reused_buffers_equals_one_on_fresh_memory(tbm):
    ROW_BUFFERS.clear()
    fresh = rs.simulate_model(tbm, duration=0.3, dt=1e-4, output_every=10)
    kept = ROW_BUFFERS.nbytes
    assert kept >= 3001 * len(tbm.dofs) * 8  # the rows (and resultants) of the run are kept
    for buf in ROW_BUFFERS.arrays():  # a buffer's old contents must not leak into the next run's rows
        buf.fill(np.nan)
    faster = rs.simulate_model(api.build(sc.case_machine(load_machine(), ["operation.speed_rpm=5.1"])),
                               duration=0.3, dt=1e-4, output_every=10)  # other loads on the same buffers
    reused = ROW_BUFFERS.reused
    again = rs.simulate_model(tbm, duration=0.3, dt=1e-4, output_every=10)
    assert ROW_BUFFERS.reused > reused  # it ran on kept buffers
    for name in ("displacement", "velocity", "loads"):
        assert np.array_equal(bits(getattr(again, name)), bits(getattr(fresh, name))), name
    assert not np.array_equal(faster.loads, fresh.loads)
    # a run of another length needs buffers of another shape: new ones, the same numbers as alone
    reused = ROW_BUFFERS.reused
    longer = rs.simulate_model(tbm, duration=0.35, dt=1e-4, output_every=10)
    assert ROW_BUFFERS.reused == reused
    ROW_BUFFERS.clear()
    alone = rs.simulate_model(tbm, duration=0.35, dt=1e-4, output_every=10)
    assert np.array_equal(bits(longer.displacement), bits(alone.displacement))


def test_a_failed_run_gives_no_buffer_back(tbm, monkeypatch):
    """After a failure a chunk may still be computed into a buffer: it must not be handed out."""
    ROW_BUFFERS.clear()
    monkeypatch.setattr(rs, "integrate", lambda *a, **k: (_ for _ in ()).throw(ValueError("boom")))
    with pytest.raises(InputError, match="boom"):
        rs.simulate_model(tbm, duration=0.05, dt=1e-4)
    assert ROW_BUFFERS.nbytes == 0


def test_the_pool_hands_out_only_its_shape_and_keeps_at_most_its_bytes():
    pool = BufferPool(max_bytes=3 * 800)
    a, b = pool.take((10, 10)), pool.take((10, 10))
    assert a is not b and a.shape == (10, 10) and a.dtype == np.float64
    pool.give([a, None, b[:5], np.zeros((10, 10), dtype=np.float32)])  # a view or another dtype: not kept
    assert pool.nbytes == 800
    assert pool.take((5, 20)) is not a and pool.take((10, 10)) is a and pool.reused == 1
    pool.give([np.empty((10, 10)) for _ in range(5)])
    assert pool.nbytes == 3 * 800  # the oldest dropped
    pool.give([np.empty((100, 10))])  # larger than the pool: not kept
    assert pool.nbytes <= 3 * 800 and all(x.shape == (10, 10) for x in pool.arrays())
