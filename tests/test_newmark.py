"""Physics checks of the Newmark core (tbmdyn.analysis.newmark)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import signal

from tbmdyn.analysis import newmark
from tbmdyn.analysis.newmark import MeshVariation, NewmarkResult, NonFiniteResponse, integrate

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def sdof_exact(t, m, c, k, F0, W, x0, v0):
    """Closed-form response of m x'' + c x' + k x = F0 sin(W t): transient + steady state."""
    wn = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    wd = wn * math.sqrt(1.0 - zeta**2)
    den = (k - m * W**2) ** 2 + (c * W) ** 2
    P = F0 * (k - m * W**2) / den  # x_p = P sin(W t) + Q cos(W t)
    Q = -F0 * c * W / den
    A = x0 - Q
    B = (v0 + zeta * wn * A - P * W) / wd
    env = np.exp(-zeta * wn * t)
    return env * (A * np.cos(wd * t) + B * np.sin(wd * t)) + P * np.sin(W * t) + Q * np.cos(W * t)


SDOF = {"m": 2.0, "c": 4.0, "k": 800.0, "F0": 30.0, "W": 13.0, "x0": 0.01, "v0": 0.2}


def sdof_error(dt: float, duration: float = 2.0) -> float:
    p = SDOF
    n = round(duration / dt)
    t = np.arange(n + 1) * dt
    f = (p["F0"] * np.sin(p["W"] * t))[:, None]
    res = integrate(np.array([[p["m"]]]), np.array([[p["c"]]]), np.array([[p["k"]]]), f, dt, n,
                    x0=np.array([p["x0"]]), v0=np.array([p["v0"]]))
    exact = sdof_exact(res.time, p["m"], p["c"], p["k"], p["F0"], p["W"], p["x0"], p["v0"])
    return float(np.max(np.abs(res.displacement[:, 0] - exact)))


def random_system(n: int, seed: int, *, damped: bool = True, sparse: bool = False):
    """Seeded SPD system: M diagonal, K dense SPD (or a sparse chain with a few long links),
    C Rayleigh (so as dense or sparse as K)."""
    rng = np.random.default_rng(seed)
    M = np.diag(rng.uniform(1.0, 3.0, n))
    if sparse:
        K = np.zeros((n, n))
        pairs = [(i, i + 1) for i in range(n - 1)] + [tuple(rng.choice(n, 2, replace=False))
                                                      for _ in range(3)]
        for i, j in pairs:
            k = rng.uniform(0.5e4, 2e4)
            K[i, i] += k
            K[j, j] += k
            K[i, j] -= k
            K[j, i] -= k
        K += 1e3 * np.eye(n)
    else:
        A = rng.normal(size=(n, n))
        K = 1e4 * (A @ A.T / n + np.eye(n))
    C = (0.5 * M + 2e-4 * K) if damped else np.zeros((n, n))
    return M, C, K, rng


def random_mesh(n: int, m: int, rng: np.random.Generator, *, te: float = 0.0) -> MeshVariation:
    g = rng.normal(size=(m, n))
    k_mean = rng.uniform(2e3, 6e3, m)
    return MeshVariation.rectangular(g, k_mean, frequency_hz=37.0,
                                     contact_ratio=rng.uniform(1.3, 1.8, m), ratio_low_high=0.5,
                                     phase=rng.uniform(0.0, 1.0, m),
                                     preload=rng.normal(scale=1e-3, size=m), te_amplitude=te)


def step_average_stiffness(mesh, t_a, t_b):
    """Each mesh's stiffness averaged over [t_a, t_b] from its exact switch instants: double
    contact on [(c - phase)/f, (c + duty - phase)/f) for every integer c."""
    f = mesh.frequency_hz
    out = np.empty(mesh.n_meshes)
    for j in range(mesh.n_meshes):
        high = 0.0
        for c in range(math.floor(t_a * f + mesh.phase[j]) - 1, math.floor(t_b * f + mesh.phase[j]) + 2):
            lo, hi = (c - mesh.phase[j]) / f, (c + mesh.duty[j] - mesh.phase[j]) / f
            high += max(0.0, min(hi, t_b) - max(lo, t_a))
        share = high / (t_b - t_a)
        out[j] = mesh.k_low[j] + share * (mesh.k_high[j] - mesh.k_low[j])
    return out


def brute_force(M, C, K_base, F, dt, n_steps, mesh, x0, v0, beta=0.25, gamma=0.5):
    """Newmark re-assembling K and solving with numpy at every step; each step uses each mesh's
    stiffness averaged over the step (docs/model.md §4), the step's start acceleration from the
    equation of motion with that stiffness."""
    a0, a1, a2 = 1 / (beta * dt**2), gamma / (beta * dt), 1 / (beta * dt)
    a3, a4, a5 = 1 / (2 * beta) - 1, gamma / beta - 1, dt * (gamma / (2 * beta) - 1)
    g = mesh.vectors
    t = np.arange(n_steps + 1) * dt

    def K_of(k):
        return K_base + g.T @ np.diag(k - mesh.k_mean) @ g

    def f_of(i, k):
        e = mesh.te_amplitude * np.sin(2 * np.pi * (mesh.frequency_hz * t[i] + mesh.phase))
        return F[i] + g.T @ (-(k - mesh.k_mean) * mesh.preload + k * e)

    x, v = x0.copy(), v0.copy()
    states = {tuple(mesh.contact(t[:1])[0])}
    xs = [x.copy()]
    for i in range(1, n_steps + 1):
        states.add(tuple(mesh.contact(t[i : i + 1])[0]))
        k = step_average_stiffness(mesh, t[i - 1], t[i])
        a = np.linalg.solve(M, f_of(i - 1, k) - C @ v - K_of(k) @ x)
        K_hat = K_of(k) + a0 * M + a1 * C
        F_hat = f_of(i, k) + M @ (a0 * x + a2 * v + a3 * a) + C @ (a1 * x + a4 * v + a5 * a)
        xn = np.linalg.solve(K_hat, F_hat)
        an = a0 * (xn - x) - a2 * v - a3 * a
        v = v + dt * ((1 - gamma) * a + gamma * an)
        x, a = xn, an
        xs.append(x.copy())
    return np.array(xs), len(states)


# --------------------------------------------------------------------------------------------
# accuracy against closed forms and references
# --------------------------------------------------------------------------------------------


def test_sdof_harmonic_matches_closed_form():
    p = SDOF
    amplitude = np.max(np.abs(sdof_exact(np.linspace(0, 2, 4001), p["m"], p["c"], p["k"],
                                         p["F0"], p["W"], p["x0"], p["v0"])))
    # average acceleration: O((w dt)^2) phase error; w dt = 2e-3 here
    assert sdof_error(1e-4) < 2e-6 * amplitude


def test_second_order_convergence():
    e1, e2, e3 = sdof_error(4e-3), sdof_error(2e-3), sdof_error(1e-3)
    assert 3.5 < e1 / e2 < 4.5
    assert 3.5 < e2 / e3 < 4.5


def test_undamped_energy_conserved():
    n = 6
    M, C, K, rng = random_system(n, seed=3, damped=False)
    M = M + 0.1 * np.ones((n, n))  # non-diagonal mass: exercises the CSR mass path too
    x0, v0 = rng.normal(size=n) * 1e-2, rng.normal(size=n) * 1e-1
    dt = 2e-3
    res = integrate(M, C, K, np.zeros((4001, n)), dt, 4000, x0=x0, v0=v0)
    x, v = res.displacement, res.velocity
    energy = 0.5 * np.einsum("ti,ij,tj->t", v, M, v) + 0.5 * np.einsum("ti,ij,tj->t", x, K, x)
    assert np.max(np.abs(energy - energy[0])) / energy[0] < 1e-10
    assert np.ptp(x[:, 0]) > 1e-3  # it really vibrates


def test_damped_energy_decays():
    n = 6
    M, C, K, rng = random_system(n, seed=3)
    res = integrate(M, C, K, np.zeros((2001, n)), 2e-3, 2000, x0=rng.normal(size=n) * 1e-2)
    x, v = res.displacement, res.velocity
    energy = 0.5 * np.einsum("ti,ij,tj->t", v, M, v) + 0.5 * np.einsum("ti,ij,tj->t", x, K, x)
    assert np.all(np.diff(energy) <= 1e-15 * energy[0])
    assert energy[-1] < 0.5 * energy[0]


@pytest.mark.parametrize(("te", "sparse"), [(0.0, False), (2e-5, False), (2e-5, True)])
def test_time_varying_mesh_matches_brute_force(te, sparse):
    n, m, dt, n_steps = 22, 3, 2e-4, 1500
    M, C, K, rng = random_system(n, seed=11, sparse=sparse)
    # both products with C: dense, and sliced-ELL sparse (n = 22 also pads the last slice)
    fill = np.count_nonzero(C - np.diag(np.diag(C))) / n**2
    assert (fill < newmark.problem.DENSE_C_FRACTION) == sparse
    mesh = random_mesh(n, m, rng, te=te)
    K = K + mesh.vectors.T @ np.diag(mesh.k_mean) @ mesh.vectors
    t = np.arange(n_steps + 1) * dt
    F = np.outer(np.sin(2 * np.pi * 9.0 * t), rng.normal(size=n))
    x0, v0 = rng.normal(size=n) * 1e-3, rng.normal(size=n) * 1e-2
    ref, n_states = brute_force(M, C, K, F, dt, n_steps, mesh, x0, v0)
    res = integrate(M, C, K, F, dt, n_steps, mesh=mesh, x0=x0, v0=v0, chunk_steps=500)
    assert np.max(np.abs(res.displacement - ref)) < 1e-9 * np.max(np.abs(ref))
    assert res.factorizations == n_states
    assert 2 <= n_states <= 2 * m
    # the mesh variation matters: the constant-K answer differs at the 1e-3 level or more
    const = integrate(M, C, K, F, dt, n_steps, x0=x0, v0=v0)
    assert np.max(np.abs(const.displacement - ref)) > 1e-3 * np.max(np.abs(ref))


def test_matches_scipy_lsim_state_space():
    n, dt, n_steps = 3, 1e-3, 3000
    M = np.diag([2.0, 1.0, 1.5])
    K = np.array([[300.0, -100.0, 0.0], [-100.0, 250.0, -150.0], [0.0, -150.0, 150.0]])
    C = 0.02 * K + 0.1 * M
    t = np.arange(n_steps + 1) * dt
    F = np.column_stack([np.sin(5.0 * t), np.zeros_like(t), 0.5 * np.cos(3.0 * t)])
    res = integrate(M, C, K, F, dt, n_steps)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((n, n)), Minv])
    Cs = np.hstack([np.eye(n), np.zeros((n, n))])
    _, y, _ = signal.lsim((A, B, Cs, np.zeros((n, n))), F, t)
    assert np.max(np.abs(res.displacement - y)) < 1e-4 * np.max(np.abs(y))


# --------------------------------------------------------------------------------------------
# exact identities of the implementation
# --------------------------------------------------------------------------------------------


def test_zero_force_at_rest_stays_at_rest():
    n = 8
    M, C, K, rng = random_system(n, seed=5)
    mesh = random_mesh(n, 3, rng)
    mesh0 = MeshVariation(mesh.vectors, mesh.k_mean, mesh.k_high, mesh.k_low, mesh.frequency_hz,
                          mesh.duty, mesh.phase, preload=np.zeros(3))
    res = integrate(M, C, K, np.zeros((501, n)), 1e-3, 500, mesh=mesh0, store_acceleration=True)
    assert not np.any(res.displacement) and not np.any(res.velocity)
    assert not np.any(res.acceleration)
    # a static preload makes the varying stiffness a parametric force: then it moves
    moved = integrate(M, C, K, np.zeros((501, n)), 1e-3, 500, mesh=mesh)
    assert np.max(np.abs(moved.displacement)) > 0


def test_constant_mesh_equals_no_mesh():
    n, m = 10, 4
    M, C, K, rng = random_system(n, seed=6)
    mesh = random_mesh(n, m, rng)
    flat = MeshVariation(mesh.vectors, mesh.k_mean, mesh.k_mean, mesh.k_mean, mesh.frequency_hz,
                         mesh.duty, mesh.phase, mesh.preload)
    F = rng.normal(size=(801, n))
    x0 = rng.normal(size=n) * 1e-3
    a = integrate(M, C, K, F, 1e-3, 800, x0=x0)
    b = integrate(M, C, K, F, 1e-3, 800, x0=x0, mesh=flat)
    np.testing.assert_array_equal(a.displacement, b.displacement)
    np.testing.assert_array_equal(a.velocity, b.velocity)
    assert a.factorizations == 1


def test_decimation_and_chunking_are_exact():
    n, m, n_steps = 12, 3, 1000
    M, C, K, rng = random_system(n, seed=7)
    mesh = random_mesh(n, m, rng, te=1e-5)
    F = rng.normal(size=(n_steps + 1, n))
    kw = {"mesh": mesh, "x0": rng.normal(size=n) * 1e-3, "store_acceleration": True}
    full = integrate(M, C, K, F, 5e-4, n_steps, **kw)
    every = integrate(M, C, K, F, 5e-4, n_steps, output_every=7, **kw)
    np.testing.assert_array_equal(every.displacement, full.displacement[::7])
    np.testing.assert_array_equal(every.velocity, full.velocity[::7])
    np.testing.assert_array_equal(every.acceleration, full.acceleration[::7])
    np.testing.assert_array_equal(every.time, full.time[::7])
    np.testing.assert_array_equal(every.x_final, full.x_final)

    calls = []

    def force(i0, i1):
        calls.append((i0, i1))
        return F[i0:i1].copy()

    progress = []
    chunked = integrate(M, C, K, force, 5e-4, n_steps, chunk_steps=64,
                        on_chunk=lambda done, total: progress.append((done, total)), **kw)
    np.testing.assert_array_equal(chunked.displacement, full.displacement)
    np.testing.assert_array_equal(chunked.velocity, full.velocity)
    assert calls[0][0] == 0 and calls[-1][1] == n_steps + 1
    assert all(b - a <= 64 for a, b in calls)
    assert all(c1[1] == c2[0] for c1, c2 in itertools.pairwise(calls))
    assert progress[-1] == (n_steps, n_steps)
    assert [p[0] for p in progress] == sorted(p[0] for p in progress)


def test_continuation_is_exact():
    n = 6
    M, C, K, rng = random_system(n, seed=8)
    F = rng.normal(size=(401, n))
    whole = integrate(M, C, K, F, 1e-3, 400)
    first = integrate(M, C, K, F[:201], 1e-3, 200)
    assert isinstance(first, NewmarkResult)
    second = integrate(M, C, K, F[200:], 1e-3, 200, **first.continuation())
    np.testing.assert_array_equal(second.displacement, whole.displacement[200:])
    assert second.time[0] == pytest.approx(0.2) and second.t_final == pytest.approx(0.4)


def test_continuation_through_mesh_switches_is_exact():
    n, m = 10, 3
    M, C, K, rng = random_system(n, seed=12)
    mesh = random_mesh(n, m, rng, te=1e-5)
    F = rng.normal(size=(401, n))
    whole = integrate(M, C, K, F, 7e-4, 400, mesh=mesh)
    for split in range(180, 200):  # some of these end inside a switching step
        first = integrate(M, C, K, F[: split + 1], 7e-4, split, mesh=mesh)
        second = integrate(M, C, K, F[split:], 7e-4, 400 - split, mesh=mesh, **first.continuation())
        np.testing.assert_allclose(second.displacement[-1], whole.displacement[-1], rtol=1e-11,
                                   atol=1e-14 * np.abs(whole.displacement).max())


def test_initial_acceleration_two_dof_analytic():
    m1, m2, k1, k2, c1, c2 = 2.0, 3.0, 100.0, 50.0, 1.0, 0.5
    M = np.diag([m1, m2])
    K = np.array([[k1 + k2, -k2], [-k2, k2]])
    C = np.array([[c1 + c2, -c2], [-c2, c2]])
    x0, v0, f0 = np.array([0.01, -0.02]), np.array([0.3, 0.1]), np.array([5.0, -1.0])
    F = np.vstack([f0, np.zeros((10, 2))])
    res = integrate(M, C, K, F, 1e-3, 10, x0=x0, v0=v0, store_acceleration=True)
    a1 = (f0[0] - (k1 + k2) * x0[0] + k2 * x0[1] - (c1 + c2) * v0[0] + c2 * v0[1]) / m1
    a2 = (f0[1] + k2 * x0[0] - k2 * x0[1] + c2 * v0[0] - c2 * v0[1]) / m2
    np.testing.assert_allclose(res.acceleration[0], [a1, a2], rtol=1e-14)

    # with a mesh spring between the two DOFs, in double contact at t0 = 0
    km, kh, kl, p, e0 = 40.0, 50.0, 30.0, 1e-3, 2e-4
    mesh = MeshVariation(np.array([[1.0, -1.0]]), np.array([km]), np.array([kh]), np.array([kl]),
                         frequency_hz=10.0, duty=np.array([0.5]), phase=np.array([0.25]),
                         preload=np.array([p]), te_amplitude=e0)
    Km = K + km * np.array([[1.0, -1.0], [-1.0, 1.0]])
    res = integrate(M, C, Km, F, 1e-3, 10, x0=x0, v0=v0, mesh=mesh, store_acceleration=True)
    d = x0[0] - x0[1]
    mesh_force = -(kh - km) * d - (kh - km) * p + kh * e0 * math.sin(2 * math.pi * 0.25)
    np.testing.assert_allclose(res.acceleration[0], [a1 + (-km * d + mesh_force) / m1,
                                                     a2 - (-km * d + mesh_force) / m2], rtol=1e-13)


def test_factorizations_bounded_by_two_m():
    n, m = 16, 8
    M, C, K, rng = random_system(n, seed=9)
    mesh = random_mesh(n, m, rng)
    res = integrate(M, C, K, lambda i0, i1: np.zeros((i1 - i0, n)), 1e-4, 20000, mesh=mesh,
                    output_every=1000, chunk_steps=4096)
    assert res.factorizations == 2 * m  # distinct random phases: every state occurs
    assert res.displacement.shape == (21, n)


def test_stiffness_wave():
    mesh = MeshVariation(np.eye(2), np.array([1.0, 1.0]), np.array([2.0, 3.0]),
                         np.array([0.5, 0.25]), 10.0, np.array([0.6, 0.2]), np.array([0.0, 0.5]),
                         np.zeros(2))
    t = np.array([0.0, 0.05, 0.065, 0.099])  # cycle 0, 0.5, 0.65, 0.99 (+0.5 for mesh 2)
    np.testing.assert_array_equal(mesh.stiffness_at(t),
                                  [[2.0, 0.25], [2.0, 3.0], [0.5, 3.0], [0.5, 0.25]])
    rect = MeshVariation.rectangular(np.eye(2), [5.0, 5.0], frequency_hz=1.0, contact_ratio=1.6,
                                     ratio_low_high=0.6, phase=[0.0, 1.0])
    np.testing.assert_allclose(rect.duty * rect.k_high + (1 - rect.duty) * rect.k_low, 5.0)
    np.testing.assert_allclose(rect.k_low / rect.k_high, 0.6)
    assert rect.phase[1] == 0.0


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------


def test_bad_inputs_raise():
    M, C, K = np.eye(2), np.zeros((2, 2)), np.array([[2.0, -1.0], [-1.0, 2.0]])
    F = np.zeros((11, 2))
    with pytest.raises(ValueError, match="dt"):
        integrate(M, C, K, F, 0.0, 10)
    with pytest.raises(ValueError, match="dt"):
        integrate(M, C, K, F, -1e-3, 10)
    with pytest.raises(ValueError, match="force"):
        integrate(M, C, K, F[:5], 1e-3, 10)
    with pytest.raises(ValueError, match="force"):
        integrate(M, C, K, lambda i0, i1: np.zeros((i1 - i0, 3)), 1e-3, 10)
    with pytest.raises(ValueError, match="beta"):
        integrate(M, C, K, F, 1e-3, 10, beta=0.0)
    with pytest.raises(ValueError, match="gamma"):
        integrate(M, C, K, F, 1e-3, 10, gamma=0.4)
    with pytest.raises(ValueError, match="symmetric"):
        integrate(M, C, np.array([[2.0, -1.0], [0.0, 2.0]]), F, 1e-3, 10)
    with pytest.raises(ValueError, match="C"):
        integrate(M, np.zeros((3, 3)), K, F, 1e-3, 10)
    with pytest.raises(ValueError, match="positive definite"):
        integrate(np.diag([1.0, 0.0]), C, K, F, 1e-3, 10)
    with pytest.raises(ValueError, match="x0"):
        integrate(M, C, K, F, 1e-3, 10, x0=np.zeros(3))
    with pytest.raises(ValueError, match="output_every"):
        integrate(M, C, K, F, 1e-3, 10, output_every=0)
    with pytest.raises(ValueError, match="n_steps"):
        integrate(M, C, K, F, 1e-3, 2.5)
    bad_f = F.copy()
    bad_f[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"step 4 .*DOF 1"):
        integrate(M, C, K, bad_f, 1e-3, 10)
    g = np.array([[1.0, -1.0]])
    one = np.ones(1)
    with pytest.raises(ValueError, match="columns"):
        integrate(M, C, K, F, 1e-3, 10, mesh=MeshVariation(np.ones((1, 3)), one, one, one, 1.0,
                                                           0.5 * one, 0 * one, 0 * one))
    with pytest.raises(ValueError, match="phase"):
        MeshVariation(g, one, one, one, 1.0, 0.5 * one, one, 0 * one)
    with pytest.raises(ValueError, match="duty"):
        MeshVariation(g, one, one, one, 1.0, 1.5 * one, 0 * one, 0 * one)
    with pytest.raises(ValueError, match="k_high"):
        MeshVariation(g, one, np.ones(2), one, 1.0, 0.5 * one, 0 * one, 0 * one)


def test_non_finite_response_names_dof_and_time():
    # DOF 1 has a negative stiffness: it grows like exp(100 t) and overflows near t = 7.1 s
    M = np.eye(3)
    K = np.diag([1e4, -1e4, 4e4])
    dt = 1e-3
    with pytest.raises(NonFiniteResponse) as info:
        integrate(M, np.zeros((3, 3)), K, np.zeros((9001, 3)), dt, 9000, x0=np.array([0, 1e-3, 0]),
                  output_every=10)
    err = info.value
    assert isinstance(err, FloatingPointError)
    assert err.dof_index == 1
    assert 6.0 < err.time < 7.5
    assert "DOF 1" in str(err) and f"{err.time:.9g}" in str(err)
    assert err.partial is not None and np.isfinite(err.partial.displacement).all()
    assert err.partial.time[-1] < err.time
