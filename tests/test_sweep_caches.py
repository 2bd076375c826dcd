"""What a worker keeps between the cases of a time sweep, and that it changes no number.

* the fluctuation blocks a stream drew (:mod:`tbmdyn.excitation.block_cache`): a later stream of
  the same seed and parameters takes them, bitwise a fresh draw; a stream that differs in anything
  the draw reads gets its own; the cache is bounded;
* the time-domain C and K with the speed loops, per model matrices
  (:mod:`tbmdyn.analysis.setup_cache`): a case on the base's model reuses them; other matrices,
  gains or damping model get fresh ones; they go with the matrices;
* the contact schedule of batched systems whose meshes switch alike, computed once;
* a speed sweep on one seed (every cache hit) equals fresh ``api.simulate`` runs with every cache
  emptied before each, bitwise.
"""

from __future__ import annotations

import dataclasses
import gc

import numpy as np
import pytest

import tbmdyn.studies as sw
from tbmdyn import api
from tbmdyn.analysis import newmark as nm
from tbmdyn.analysis import response as rs
from tbmdyn.analysis.newmark.packing import SystemModel
from tbmdyn.analysis.setup_cache import CONTROLLED, PerObjectCache
from tbmdyn.excitation.block_cache import FLUCTUATION_BLOCKS, BlockCache
from tbmdyn.excitation.geology import BLOCK_NODES, Fluctuation
from tbmdyn.machine.loader import load_machine
from tbmdyn.studies import Execution, RunSettings
from tbmdyn.studies import cases as sc

TAU = 0.01  # s: grid spacing 0.5 ms, so 3 s of factors span two blocks of 4096 nodes
T = np.linspace(0.0, 3.0, 20_001)
STREAM = {"n_cutters": 7, "cov": 0.2, "correlation_time": TAU, "seed": 5}


@pytest.fixture(scope="module")
def base():
    return load_machine()


def _fresh(**kw) -> np.ndarray:
    return Fluctuation(**{**STREAM, **kw}, cache=None).factors(T)


def test_a_stream_from_the_cache_equals_a_fresh_draw():
    ref = _fresh()
    cache = BlockCache(10**9)
    first = Fluctuation(**STREAM, cache=cache).factors(T)
    assert cache.hits == 0 and len(cache) == 2  # both blocks drawn and kept
    second = Fluctuation(**STREAM, cache=cache)
    np.testing.assert_array_equal(first, ref)
    np.testing.assert_array_equal(second.factors(T), ref)
    assert cache.hits == 2
    chunked = Fluctuation(**STREAM, cache=cache)  # chunk by chunk, then back to the start
    parts = [chunked.factors(T[i:i + 3000]) for i in range(0, T.size, 3000)]
    np.testing.assert_array_equal(np.concatenate(parts), ref)
    np.testing.assert_array_equal(chunked.factors(T[:50]), ref[:50])
    _, nodes = Fluctuation(**STREAM, cache=cache).window(0.0, 0.1)
    assert not nodes.flags.writeable  # shared with the other streams: read-only


def test_a_stream_goes_on_drawing_where_the_cached_blocks_end():
    """Only block 0 kept (a short run first): the next stream takes it and draws block 1 from the
    generator's state and the OU value after block 0. Reference: the stream drawn as one block of
    16384 nodes (no block boundary at all: the blocks only cut one stream of normals and one AR(1)
    recursion, so the values do not depend on the block size)."""
    one_block = Fluctuation(**STREAM, block_nodes=4 * BLOCK_NODES, cache=None)
    ref = one_block.factors(T)
    assert one_block.window(0.0, T[-1])[0] == 0 and T[-1] / one_block.spacing < 4 * BLOCK_NODES
    np.testing.assert_array_equal(_fresh(), ref)
    cache = BlockCache(10**9)
    Fluctuation(**STREAM, cache=cache).factors(T[:100])
    assert len(cache) == 1
    np.testing.assert_array_equal(Fluctuation(**STREAM, cache=cache).factors(T), ref)
    assert cache.hits == 1 and len(cache) == 2


@pytest.mark.parametrize("change", [{"seed": 6}, {"cov": 0.3}, {"correlation_time": 1.5 * TAU}, {"n_cutters": 8},
                                    {"grid_per_correlation_time": 10}, {"block_nodes": BLOCK_NODES // 2}])
def test_a_stream_that_differs_in_what_the_draw_reads_gets_its_own_blocks(change):
    cache = BlockCache(10**9)
    Fluctuation(**STREAM, cache=cache).factors(T)
    other = Fluctuation(**{**STREAM, **change}, cache=cache).factors(T)
    assert cache.hits == 0
    np.testing.assert_array_equal(other, _fresh(**change))
    if "block_nodes" not in change:  # the block size only cuts the same stream elsewhere: same values
        assert other.shape != _fresh().shape or not np.array_equal(other, _fresh())


def test_the_cache_keeps_at_most_its_bytes_least_recently_used_first():
    block = Fluctuation(**STREAM, cache=None).window(0.0, 0.1)[1].nbytes + STREAM["n_cutters"] * 8
    cache = BlockCache(int(2.5 * block))  # room for two blocks
    for seed in (1, 2, 3):
        Fluctuation(**{**STREAM, "seed": seed}, cache=cache).factors(T[:10])
    assert len(cache) == 2 and cache.nbytes <= cache.max_bytes
    Fluctuation(**{**STREAM, "seed": 2}, cache=cache).factors(T[:10])  # seed 2 now the most recent
    assert cache.hits == 1
    Fluctuation(**{**STREAM, "seed": 4}, cache=cache).factors(T[:10])  # drops seed 3, keeps 2
    Fluctuation(**{**STREAM, "seed": 2}, cache=cache).factors(T[:10])
    assert cache.hits == 2
    np.testing.assert_array_equal(Fluctuation(**{**STREAM, "seed": 1}, cache=cache).factors(T), _fresh(seed=1))
    tiny = BlockCache(block // 2)  # a block larger than the cache is not kept
    np.testing.assert_array_equal(Fluctuation(**STREAM, cache=tiny).factors(T), _fresh())
    assert len(tiny) == 0 and tiny.nbytes == 0


def test_the_speed_loop_matrices_are_kept_per_model_matrices(base):
    tbm = api.build(base)
    cache = PerObjectCache()
    d = tbm.derived
    control = rs.DriveControl(d.speed_loop_stiffness, d.speed_loop_damping, 123.0, rs.motor_indices(tbm))
    ref_C, ref_K = rs.controlled_matrices(tbm, control)
    C, K = rs.kept_controlled_matrices(tbm, control)
    np.testing.assert_array_equal(C, ref_C)
    np.testing.assert_array_equal(K, ref_K)
    assert not C.flags.writeable and not K.flags.writeable
    faster = sc.case_machine(base, ["operation.speed_rpm=4.0"])  # the base's matrices, another machine
    again = rs.kept_controlled_matrices(dataclasses.replace(tbm, machine=faster),
                                        dataclasses.replace(control, mean_torque=-5.0))
    assert again[0] is C and again[1] is K  # the mean torque is not read
    # other gains, another damping model on the same matrices, other matrices: fresh values
    stiffer = dataclasses.replace(control, stiffness=2.0 * control.stiffness)
    link = dataclasses.replace(tbm, machine=sc.case_machine(base, ['damping.model="link"']))
    own = api.build(sc.case_machine(base, [f"drive.motor_shaft_stiffness={2 * base.drive.motor_shaft_stiffness!r}"]))
    for model, ctrl in ((tbm, stiffer), (link, control), (own, control)):
        got = rs.kept_controlled_matrices(model, ctrl)
        want = rs.controlled_matrices(model, ctrl)
        assert got[0] is not C
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
    assert not np.array_equal(rs.kept_controlled_matrices(link, control)[0], C)  # the damping model is read
    # the values go with their matrices (a cache of its own: the shared one also holds other tests'
    # models, which a collection may drop at the same time)
    held = PerObjectCache()
    held.get(own.matrices, "C, K", list)
    assert len(held) == 1
    del own, model, got, want  # the loop's last model is `own`
    gc.collect()
    assert len(held) == 0
    values = [cache.get(tbm.matrices, key, lambda k=key: [k]) for key in range(6)]  # bounded per object
    assert cache.get(tbm.matrices, 5, list) is values[5] and cache.get(tbm.matrices, 0, list) == []


def _mesh_system(seed: int, *, k_scale: float = 1.0, phase_shift: float = 0.0):
    """A 6-DOF system with two switching meshes; the mesh timing and stiffness are the same for
    every seed (only M, K, C, preload and the initial state differ), unless changed."""
    n = 6
    rng = np.random.default_rng(seed)
    M = np.diag(rng.uniform(1.0, 3.0, n))
    A = rng.normal(size=(n, n))
    K = 1e4 * (A @ A.T / n + np.eye(n))
    C = 0.5 * M + 2e-4 * K
    mesh = nm.MeshVariation.rectangular(
        rng.normal(size=(2, n)), k_scale * np.array([3e3, 5e3]), frequency_hz=37.0, contact_ratio=[1.4, 1.7],
        ratio_low_high=0.5, phase=np.array([0.1, 0.6]) + phase_shift, preload=rng.normal(scale=1e-3, size=2),
        te_amplitude=1e-5)
    return nm.BatchSystem(M, C, K, mesh, rng.normal(scale=1e-3, size=n))


def test_batched_systems_whose_meshes_switch_alike_share_the_contact_schedule(monkeypatch):
    systems = [_mesh_system(1), _mesh_system(2), _mesh_system(3, k_scale=1.5), _mesh_system(4, phase_shift=0.2),
               _mesh_system(5)]
    steps, kw = 600, {"output_every": 3, "chunk_steps": 97, "store_acceleration": True}
    F = np.random.default_rng(0).normal(size=(steps + 1, 6))
    refs = [nm.integrate(s.M, s.C, s.K_base, F, 1e-3, steps, mesh=s.mesh, x0=s.x0, **kw) for s in systems]
    calls = []
    chunk_terms = SystemModel.chunk_terms

    def counting(self, *args):
        calls.append(self.n)
        return chunk_terms(self, *args)

    monkeypatch.setattr(SystemModel, "chunk_terms", counting)
    out = nm.integrate_batch(systems, F, 1e-3, steps, **kw)
    chunks = -(-(steps + 1) // 97)
    assert len(calls) == 3 * chunks  # systems 0, 1 and 4 switch alike: one schedule for them
    for r, q in zip(out, refs, strict=True):
        for name in ("displacement", "velocity", "acceleration", "x_final"):
            np.testing.assert_array_equal(getattr(r, name), getattr(q, name), err_msg=name)
        assert r.factorizations == q.factorizations > 1


def test_a_speed_sweep_on_one_seed_equals_fresh_simulate_runs(base, tmp_path):
    """Three speeds on the base's model and one load seed: the second and third cases take the
    fluctuation blocks and the speed-loop matrices the first made. Each value equals an
    ``api.simulate`` of the case's machine run with every cache emptied first (a fresh draw, a
    fresh ``eigh``), bitwise; full-rate metrics, read from the documented ``summary()``."""
    cases = sw.build_cases(base, ["operation.speed_rpm=4.0,5.0,6.0"])
    FLUCTUATION_BLOCKS.clear()
    CONTROLLED.clear()
    res = sw.run_sweep(base, cases, ["rms:center.z", "p2p:split1.z"], tmp_path / "s.nc",
                       run=RunSettings(duration=0.2, transient=0.05), execution=Execution(jobs=1),
                       seed_mode="common")
    assert res.failed == 0
    assert FLUCTUATION_BLOCKS.hits >= 2 and CONTROLLED.hits >= 2  # the caches did serve the later cases
    frame = res.frame()
    for i, case in enumerate(cases):
        FLUCTUATION_BLOCKS.clear()
        CONTROLLED.clear()
        table = api.simulate(sc.case_machine(base, case.overrides), duration=0.2).summary(transient=0.05)
        assert frame["rms:center.z"].iloc[i] == float(table.loc["center.z", "rms"]), case.key
        assert frame["p2p:split1.z"].iloc[i] == float(table.loc["split1.z", "p2p"]), case.key
    assert frame["rms:center.z"].nunique() == len(cases)
