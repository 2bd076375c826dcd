"""The cutter-load kernel's fast paths (tbmdyn.excitation.cutter_kernel) give bitwise its step-by-step
numbers, and the force rows it writes directly are bitwise those placed from the body loads."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import shared_scope
from tbmdyn import api
from tbmdyn.analysis.forcing import generalized_rows, load_indices
from tbmdyn.excitation import CutterLoads
from tbmdyn.excitation.cutter_kernel import MAX_BLOCK_ARC, TIME_BLOCK
from tbmdyn.machine.schema import Cutterhead, Machine, Zone


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.uint64)


def layered() -> Machine:
    """Three zones whose boundaries cross many cutters' circles: blocks in which a zone changes."""
    m = Machine()
    m.loads.geology.zones = [Zone(name="low", bottom=-1e3, top=-0.8, ucs=150e6, uts=12.5e6),
                             Zone(name="mid", bottom=-0.8, top=1.1, ucs=60e6, uts=6e6),
                             Zone(name="top", bottom=1.1, top=1e3, ucs=110e6, uts=9e6)]
    return m


def no_splits() -> Machine:
    m = Machine()
    m.cutterhead = Cutterhead(split_count=0, split_azimuths_deg=[])
    return m


MACHINES = {"default": Machine, "layered": layered, "no splits": no_splits}


@pytest.fixture(scope=shared_scope)
def models():
    return {name: api.build(make()) for name, make in MACHINES.items()}


@pytest.mark.parametrize("name", list(MACHINES))
@pytest.mark.parametrize("cov", [0.2, 0.0])
def test_a_time_gets_the_same_loads_whichever_times_share_its_block(name, cov):
    """A block of times whose rotation is short takes the resolved (vectorized) loop; one that
    spans more than MAX_BLOCK_ARC resolves zone and sector step by step. Each time between two
    far-away times (every block then spans a long rotation) must get bitwise the loads it gets
    among its neighbours: the two paths do the same operations in the same order."""
    m = MACHINES[name]()
    m.loads.geology.fluctuation_cov = cov
    t = np.arange(20 * TIME_BLOCK + 37) * 1e-4 + 0.3
    far = t + 50.0  # 50 s later: the cutterhead has turned far more than MAX_BLOCK_ARC
    fresh = CutterLoads(m)
    assert fresh.omega * 50.0 > MAX_BLOCK_ARC and fresh.omega * (TIME_BLOCK - 1) * 1e-4 < MAX_BLOCK_ARC
    near = fresh.body_loads(t)
    mixed = CutterLoads(m).body_loads(np.column_stack([t, far]).reshape(-1))
    for part in ("center", "splits", "resultants"):
        assert np.array_equal(bits(getattr(mixed, part)[0::2]), bits(getattr(near, part))), part


@pytest.mark.parametrize("name", list(MACHINES))
def test_the_force_rows_from_the_kernel_equal_the_placed_body_loads(models, name):
    """``CutterLoads.force_rows`` (the rows the integrator takes, made inside the load kernel)
    against :func:`generalized_rows` of :meth:`CutterLoads.body_loads`: bitwise, with constant
    terms of both signs, into buffers longer than the chunk, and chunk by chunk."""
    tbm = models[name]
    n = len(tbm.dofs)
    rng = np.random.default_rng(3)
    add, sub = rng.normal(0, 1e4, n), rng.normal(0, 1e4, n)
    add[::7] = -0.0  # 0.0 + -0.0 is +0.0: the unloaded DOFs' rows keep that too
    t = np.arange(3 * TIME_BLOCK + 5) * 1e-4
    ref = generalized_rows(tbm, CutterLoads(tbm.machine).body_loads(t), add, sub)
    ref_res = CutterLoads(tbm.machine).body_loads(t).resultants
    gen = CutterLoads(tbm.machine)
    out, res = np.full((t.size + 9, n), np.nan), np.full((t.size + 9, 6), np.nan)
    for lo, hi in ((0, 200), (200, t.size)):
        gen.force_rows(t[lo:hi], *load_indices(tbm), add, sub, out=out[lo:], resultants=res[lo:])
    assert np.array_equal(bits(out[:t.size]), bits(ref))
    assert np.array_equal(bits(res[:t.size]), bits(ref_res))
    assert np.isnan(out[t.size:]).all() and np.isnan(res[t.size:]).all()  # nothing written past nt


def test_force_rows_refuses_buffers_it_cannot_fill(models):
    tbm = models["default"]
    n = len(tbm.dofs)
    gen, t = CutterLoads(tbm.machine), np.arange(10) * 1e-4
    ci, si = load_indices(tbm)
    with pytest.raises(ValueError, match="nt rows"):
        gen.force_rows(t, ci, si, np.zeros(n), np.zeros(n), out=np.empty((9, n)), resultants=np.empty((10, 6)))
    with pytest.raises(ValueError, match="outside"):
        gen.force_rows(t, ci, si, np.zeros(n), np.zeros(n), out=np.empty((10, 3)), resultants=np.empty((10, 6)))
