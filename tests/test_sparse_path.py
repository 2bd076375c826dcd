"""The sparse path of the Newmark integration (issue 15): cached sparse LU factors per contact
state instead of dense inverses, chosen by itself for large sparse machines. It must give the
dense path's result to rounding, mesh switching, preload and transmission error included."""

import numpy as np
import pytest

from tbmdyn.analysis.newmark import MeshVariation, integrate
from tbmdyn.analysis.newmark.sparse import SPARSE_MIN_DOF, integrate_sparse, lu_solve, use_sparse


def chain(n: int, n_mesh: int = 3, te: float = 0.0):
    """A torsional chain of ``n`` inertias (kg m^2) on shafts (N m/rad), the first one held by a
    spring to the ground, with ``n_mesh`` gear meshes (base radii 0.1 and 0.3 m) in place of some
    shafts; Rayleigh damping. Returns M, C, K_base (mean mesh stiffness included), mesh."""
    rng = np.random.default_rng(7)
    J = rng.uniform(0.5, 2.0, n)
    K = np.zeros((n, n))
    K[0, 0] = 2e6
    at = set(np.linspace(n // 4, 3 * n // 4, n_mesh).astype(int))
    vectors = []
    for i in range(n - 1):
        if i in at:  # mesh deflection r1 th_i + r2 th_{i+1}
            g = np.zeros(n)
            g[i], g[i + 1] = 0.1, 0.3
            vectors.append(g)
        else:
            k = rng.uniform(1e6, 5e6)
            K[np.ix_([i, i + 1], [i, i + 1])] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
    G = np.array(vectors)
    k_mean = np.full(len(vectors), 4e8)
    mesh = MeshVariation.rectangular(G, k_mean, frequency_hz=37.3, contact_ratio=1.55, ratio_low_high=0.6,
                                     phase=np.linspace(0.0, 0.7, len(vectors)), preload=np.full(len(vectors), 2e-5),
                                     te_amplitude=te)
    K += G.T @ (k_mean[:, None] * G)
    M = np.diag(J)
    C = 0.5 * M + 2e-5 * K
    return M, C, K, mesh


def loads(n: int, n_steps: int, dt: float) -> np.ndarray:
    t = np.arange(n_steps + 1)[:, None] * dt
    f = np.zeros((n_steps + 1, n))
    f[:, 0] = 500.0 * np.sin(2 * np.pi * 11.0 * t[:, 0])
    f[:, -1] = -300.0 * (1.0 + np.cos(2 * np.pi * 23.0 * t[:, 0]))
    return f


def test_sparse_path_equals_the_dense_path_on_a_300_dof_chain():
    n, dt, n_steps = 300, 2e-4, 1500  # 0.3 s: about 11 mesh periods, switches inside steps
    M, C, K, mesh = chain(n, te=3e-6)  # with preload and transmission error: every force term
    f = loads(n, n_steps, dt)
    dense = integrate(M, C, K, f, dt, n_steps, mesh=mesh, output_every=3, store_acceleration=True,
                      solver="dense", chunk_steps=700)
    sparse = integrate(M, C, K, f, dt, n_steps, mesh=mesh, output_every=3, store_acceleration=True,
                       solver="sparse", chunk_steps=500)
    # A solve with LU factors instead of a product with the inverse: rounding differences of
    # relative order cond(K_hat) * eps ~ 1e-13 per step, not amplified by the stable scheme;
    # 1e-10 of each history's largest value is the bound the issue asks for.
    for name in ("displacement", "velocity", "acceleration"):
        a, b = getattr(dense, name), getattr(sparse, name)
        scale = np.abs(a).max(axis=0)
        assert scale.min() > 0
        assert np.max(np.abs(a - b) / scale) < 1e-10, name
    assert np.abs(dense.displacement).max() > 1e-6  # a response of the loads, not of rounding
    assert sparse.factorizations == dense.factorizations >= 4  # every contact state met, once each
    np.testing.assert_array_equal(sparse.time, dense.time)
    np.testing.assert_array_equal(sparse.mesh_stiffness_final, dense.mesh_stiffness_final)
    scale = np.abs(dense.block_stats.max).max(axis=0)
    for stat in ("sum", "min", "max"):
        d = getattr(dense.block_stats, stat) - getattr(sparse.block_stats, stat)
        assert np.max(np.abs(d) / scale) < 1e-10 * 3, stat  # sums of 3 steps


def test_two_halves_continue_into_the_whole_run_on_the_sparse_path():
    n, dt, n_steps = 240, 2e-4, 600
    M, C, K, mesh = chain(n)
    f = loads(n, n_steps, dt)
    whole = integrate_sparse(M, C, K, f, dt, n_steps, mesh=mesh)
    first = integrate_sparse(M, C, K, f[:301], dt, 300, mesh=mesh)
    second = integrate_sparse(M, C, K, f[300:], dt, 300, mesh=mesh, **first.continuation())
    # the same operations, but the step times t0 + i dt of the second half round otherwise than
    # (300 + i) dt: the switch shares inside steps differ by ~1e-16, the states by ~1e-14 relative
    scale = np.abs(whole.displacement).max()
    assert np.max(np.abs(second.displacement - whole.displacement[300:])) < 1e-12 * scale
    assert np.max(np.abs(second.x_final - whole.x_final)) < 1e-12 * scale


def test_the_lu_solve_matches_a_dense_solve_of_a_nonsymmetric_matrix():
    from scipy import sparse
    from scipy.sparse.linalg import splu

    rng = np.random.default_rng(3)
    n = 120
    A = sparse.random(n, n, density=0.03, random_state=4) + sparse.diags(rng.uniform(1.0, 2.0, n))
    A = A.tocsc()
    lu = splu(A, permc_spec="COLAMD")  # a column order that permutes: perm_c is not the identity
    assert not np.array_equal(lu.perm_c, np.arange(n))
    L, U = lu.L.tocsc(), lu.U.tocsc()
    b = rng.normal(size=n)
    out = np.empty(n)
    lu_solve(L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data, U.indptr.astype(np.int64),
             U.indices.astype(np.int64), U.data, lu.perm_r.astype(np.int64), lu.perm_c.astype(np.int64), b,
             np.empty(n), out)
    ref = np.linalg.solve(A.toarray(), b)
    assert np.max(np.abs(out - ref)) < 1e-12 * np.abs(ref).max() * np.linalg.cond(A.toarray())


def test_the_automatic_choice():
    M, C, K, mesh = chain(300)
    assert use_sparse(M, C, K, mesh)  # large and banded
    dense_c = C + 1e-3 * np.ones_like(C)  # a full damping matrix: K_hat is dense
    assert not use_sparse(M, dense_c, K, mesh)
    Ms, Cs, Ks, ms = chain(SPARSE_MIN_DOF - 1)
    assert not use_sparse(Ms, Cs, Ks, ms)  # small: the dense kernel (the 64-DOF machine's)
    f = loads(300, 40, 2e-4)
    auto = integrate(M, C, K, f, 2e-4, 40, mesh=mesh)
    np.testing.assert_array_equal(auto.displacement, integrate_sparse(M, C, K, f, 2e-4, 40, mesh=mesh).displacement)
    with pytest.raises(ValueError, match="solver"):
        integrate(M, C, K, f, 2e-4, 40, mesh=mesh, solver="lu")


@pytest.mark.parametrize("n, chosen", [(SPARSE_MIN_DOF - 1, "dense"), (SPARSE_MIN_DOF, "sparse")])
def test_the_automatic_choice_on_either_side_of_the_crossover_gives_the_same_response(n, chosen):
    """Just below SPARSE_MIN_DOF ``solver="auto"`` is the dense path, from it on the sparse one
    (bitwise: the same code runs); either way the other path gives the same response to rounding."""
    dt, n_steps = 2e-4, 400  # 0.08 s: three mesh periods, every contact state met
    M, C, K, mesh = chain(n, te=2e-6)
    f = loads(n, n_steps, dt)
    assert use_sparse(M, C, K, mesh) == (chosen == "sparse")
    auto = integrate(M, C, K, f, dt, n_steps, mesh=mesh, output_every=4)
    same = integrate(M, C, K, f, dt, n_steps, mesh=mesh, output_every=4, solver=chosen)
    other = integrate(M, C, K, f, dt, n_steps, mesh=mesh, output_every=4,
                      solver="dense" if chosen == "sparse" else "sparse")
    np.testing.assert_array_equal(auto.displacement, same.displacement)
    # a solve by LU factors against a product with the inverse: rounding of order cond(K_hat) eps
    # per step, not amplified by the stable scheme; 1e-10 of each DOF's largest value, as above
    for name in ("displacement", "velocity"):
        a, b = getattr(auto, name), getattr(other, name)
        scale = np.abs(a).max(axis=0)
        assert scale.min() > 0 and np.abs(a).max() > 1e-7  # a response of the loads, not of rounding
        assert np.max(np.abs(a - b) / scale) < 1e-10, name


def test_the_sparse_path_filters_and_records_link_forces_as_the_dense_path():
    """``output_filter="fir"`` and ``links`` on the sparse path (every step through the FIR
    decimator and the link recorder, in blocks): the dense path's output rows, link forces and
    statistics to rounding; ``auto`` takes the sparse path with them on a large chain."""
    from tbmdyn.analysis.newmark.links import LinkProbe

    n, dt, n_steps = 200, 2e-4, 9000  # more steps than the filter's block of 4096: three blocks
    M, C, K, mesh = chain(n, te=2e-6)
    f = loads(n, n_steps, dt)
    G = mesh.vectors
    shaft = np.zeros((2, n))
    shaft[0, 10], shaft[0, 11] = 3e6, -3e6  # a shaft's torque from its two ends
    shaft[1, -2], shaft[1, -1] = 1e6, -1e6
    probe = LinkProbe(stiffness=np.vstack([shaft, 4e8 * G[:1]]), damping=np.vstack([np.zeros((2, n)), 1e3 * G[:1]]),
                      offset=np.array([1.0, -2.0, 5.0]), mesh_weights=np.array([[0.0] * len(G), [0.0] * len(G),
                                                                                [1.0] + [0.0] * (len(G) - 1)]))
    kw = dict(mesh=mesh, output_every=10, output_filter="fir", links=probe, store_acceleration=True)
    dense = integrate(M, C, K, f, dt, n_steps, solver="dense", **kw)
    sparse = integrate(M, C, K, f, dt, n_steps, solver="sparse", chunk_steps=5000, **kw)
    assert use_sparse(M, C, K, mesh)
    auto = integrate(M, C, K, f, dt, n_steps, chunk_steps=5000, **kw)
    np.testing.assert_array_equal(auto.displacement, sparse.displacement)
    assert sparse.filter_attrs == dense.filter_attrs and dense.filter_attrs
    # the filter is linear and the same for both: the states' rounding difference (1e-10 of each
    # history's range, as above) carries over to the filtered rows and the link forces
    pairs = [(dense.displacement, sparse.displacement), (dense.velocity, sparse.velocity),
             (dense.acceleration, sparse.acceleration), (dense.link_forces, sparse.link_forces),
             (dense.link_stats.max, sparse.link_stats.max), (dense.block_stats.sum, sparse.block_stats.sum)]
    for a, b in pairs:
        assert a.shape == b.shape
        scale = np.abs(a).max(axis=0)
        assert scale.min() > 0
        assert np.max(np.abs(a - b) / scale) < 1e-10
    assert np.ptp(dense.link_forces[:, 2]) > 1.0  # the mesh force varies: a real record, not the offset
    plain = integrate(M, C, K, f, dt, n_steps, mesh=mesh, output_every=10, solver="sparse")  # thinned, not filtered
    assert np.max(np.abs(plain.displacement - sparse.displacement)) > 1e-6 * np.abs(plain.displacement).max()
