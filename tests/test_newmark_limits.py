"""The Newmark scheme at the edges of its parameter range, against a one-DOF recursion written here.

The recursion is the textbook Newmark step for ``m x'' + k x = 0`` solved for the new acceleration
(Hughes, The Finite Element Method, §9.1), independent of the kernel's effective-stiffness form; both
do the same arithmetic up to rounding, so they agree to 1e-12 relative over a few dozen steps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tbmdyn.analysis.newmark import integrate

M_, K_ = 2.0, 800.0  # kg, N/m: omega = 20 rad/s


def newmark_recursion(beta: float, gamma: float, dt: float, n: int, x0: float, v0: float) -> np.ndarray:
    """Displacements of the undamped one-DOF oscillator by the Newmark update equations."""
    w2 = K_ / M_
    x, v, a = x0, v0, -w2 * x0
    out = [x]
    for _ in range(n):
        # x1 = x + dt v + dt^2 ((1/2 - beta) a + beta a1), a1 = -w2 x1
        x1 = (x + dt * v + dt**2 * (0.5 - beta) * a) / (1.0 + beta * dt**2 * w2)
        a1 = -w2 * x1
        v = v + dt * ((1.0 - gamma) * a + gamma * a1)
        x, a = x1, a1
        out.append(x)
    return np.array(out)


def run(beta: float, gamma: float, dt: float, n: int, **kw):
    return integrate(np.array([[M_]]), np.zeros((1, 1)), np.array([[K_]]), np.zeros((n + 1, 1)), dt, n,
                     beta=beta, gamma=gamma, x0=np.array([0.01]), v0=np.array([0.3]), **kw)


@pytest.mark.parametrize(("beta", "gamma"), [(0.5, 1.0), (0.25, 0.5), (0.3025, 0.6), (0.5, 0.5)])
def test_the_edges_of_the_stable_range_step_as_newmark_defines(beta, gamma):
    """beta = 1/2 and gamma = 1 are inside the allowed range (0, 1/2] x [1/2, 1]; with a step of a
    third of the period the kernel follows the recursion to rounding."""
    dt, n = 0.1, 40  # omega dt = 2
    want = newmark_recursion(beta, gamma, dt, n, 0.01, 0.3)
    got = run(beta, gamma, dt, n).displacement[:, 0]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_gamma_above_one_half_dissipates_and_average_acceleration_does_not():
    """Undamped oscillator, omega dt = 2: the energy stays constant for (1/4, 1/2) (the scheme is
    energy-conserving for linear systems) and decays for (1/2, 1) (numerical damping, gamma > 1/2)."""
    def energy(res):
        x, v = res.displacement[:, 0], res.velocity[:, 0]
        return 0.5 * K_ * x**2 + 0.5 * M_ * v**2

    e_avg = energy(run(0.25, 0.5, 0.1, 40))
    np.testing.assert_allclose(e_avg, e_avg[0], rtol=1e-11)
    e_diss = energy(run(0.5, 1.0, 0.1, 40))
    assert e_diss[-1] < 0.5 * e_diss[0]
    assert np.all(np.diff(e_diss) <= 1e-12 * e_diss[0])


@pytest.mark.parametrize(("kw", "name"), [
    ({"beta": 0.5 + 1e-9}, "beta"), ({"beta": 0.0}, "beta"), ({"gamma": 1.0 + 1e-9}, "gamma"),
    ({"gamma": 0.5 - 1e-9}, "gamma"), ({"beta": "x"}, "beta"), ({"gamma": float("nan")}, "gamma"),
    ({"dt": 0.0}, "dt"), ({"dt": "0.1 s"}, "dt"), ({"n_steps": -1}, "n_steps"), ({"n_steps": 2.0}, "n_steps"),
    ({"output_every": 0}, "output_every"), ({"chunk_steps": 0}, "chunk_steps"), ({"t0": float("inf")}, "t0"),
    ({"output_filter": "FIR"}, "output_filter"),
])
def test_settings_outside_their_range_are_refused_by_name(kw, name):
    args = {"beta": 0.25, "gamma": 0.5, "dt": 0.1, "n_steps": 4, **kw}
    n = args["n_steps"] if isinstance(args["n_steps"], int) and args["n_steps"] >= 0 else 4
    with pytest.raises(ValueError, match=rf"^{name}: "):
        integrate(np.array([[M_]]), np.zeros((1, 1)), np.array([[K_]]), np.zeros((n + 1, 1)), **args)


def test_zero_steps_give_the_initial_state_and_chunks_do_not_change_the_result():
    res = run(0.25, 0.5, 0.1, 0)
    assert res.displacement.shape == (1, 1) and res.displacement[0, 0] == 0.01
    whole = run(0.25, 0.5, 0.01, 50).displacement
    np.testing.assert_array_equal(run(0.25, 0.5, 0.01, 50, chunk_steps=1).displacement, whole)
    np.testing.assert_array_equal(run(0.25, 0.5, 0.01, 50, chunk_steps=7).displacement, whole)
    fir = run(0.25, 0.5, 0.01, 64, output_every=4, output_filter="fir")
    assert fir.displacement.shape == (17, 1)



def newmark_overflow_step(dt: float, n: int) -> int:
    """First step at which the Newmark recursion of ``m x'' - |k| x = 0`` (average acceleration,
    written here in plain floats) gives a non-finite displacement, velocity or acceleration."""
    w2 = -K_ / M_  # a negative stiffness: the scheme's amplification per step is > 1
    x, v, a = 0.01, 0.3, -w2 * 0.01
    for i in range(1, n + 1):
        x1 = (x + dt * v + dt * dt * 0.25 * a) / (1.0 + 0.25 * dt * dt * w2)
        a1 = -w2 * x1
        v = v + dt * 0.5 * (a + a1)
        x, a = x1, a1
        if not all(np.isfinite((x, v, a))):
            return i
    raise AssertionError("no overflow")


def exact_overflow_step(dt: float) -> int:
    """First step at which the exact motion ``x = A e^(s t) + B e^(-s t)``, ``s = sqrt(|k| / m)``,
    has a velocity beyond the largest float (the exact scheme's state is x and v; v = s x grows
    past it before x does): ``s A e^(s t) > max`` with ``A = (x0 + v0 / s) / 2``."""
    s = math.sqrt(K_ / M_)
    amp = 0.5 * (0.01 + 0.3 / s)
    t = (math.log(np.finfo(float).max) - math.log(s * amp)) / s
    return math.floor(t / dt) + 1


@pytest.mark.parametrize("scheme", ["newmark", "exponential"])
def test_a_blow_up_is_reported_at_its_step_wherever_the_chunks_end(scheme):
    """An unstable oscillator (negative stiffness: e^(20 t), and at dt = 0.05 s the
    average-acceleration step multiplies the solution by 3) overflows after some 650-700 steps.
    The failing step is a property of the run, not of how it is chunked: with a chunk boundary just
    before it, at it (the failure is then row 0 of a chunk after the first, a real step) and just
    after it, the error names the same step, time and DOF as the run in one chunk."""
    from tbmdyn.analysis.newmark import NonFiniteResponse

    dt, n = 0.05, 1000

    def failure(chunk_steps: int) -> NonFiniteResponse:
        with pytest.raises(NonFiniteResponse) as info:
            integrate(np.array([[M_]]), np.zeros((1, 1)), np.array([[-K_]]), np.zeros((n + 1, 1)), dt, n,
                      x0=np.array([0.01]), v0=np.array([0.3]), chunk_steps=chunk_steps, scheme=scheme)
        return info.value

    whole = failure(n + 1)
    # within 2 steps of the step computed here: which intermediate of the kernel's arithmetic
    # overflows first (c0 x in the effective-stiffness form is 4 times a) is not the reference's
    expected = newmark_overflow_step(dt, n) if scheme == "newmark" else exact_overflow_step(dt)
    assert abs(whole.step - expected) <= 2 and whole.dof_index == 0, (whole.step, expected)
    for chunk in (whole.step - 1, whole.step, whole.step + 1):
        got = failure(chunk)
        assert (got.step, got.time, got.dof_index) == (whole.step, whole.time, whole.dof_index), chunk
        assert got.time == pytest.approx(whole.step * dt, rel=1e-12)


def test_in_a_batch_the_earliest_blow_up_is_named_when_it_falls_on_a_chunk_boundary():
    """Two unstable oscillators through one kernel: system 1 (stiffness -|k|) overflows at step S,
    system 0 (-|k| / 2, slower growth) later. With a chunk starting at S, system 1's failure is row 0
    of that chunk and system 0's a later row: the error names system 1 at step S, as the run in one
    chunk does (and as system 1 integrated alone does)."""
    from tbmdyn.analysis.newmark import BatchSystem, NonFiniteResponse, integrate_batch

    dt, n = 0.05, 1000
    x0, v0 = np.array([0.01]), np.array([0.3])
    systems = [BatchSystem(np.array([[M_]]), np.zeros((1, 1)), np.array([[-K_ / 2]]), None, x0, v0),
               BatchSystem(np.array([[M_]]), np.zeros((1, 1)), np.array([[-K_]]), None, x0, v0)]

    def failure(chunk_steps: int, which=None) -> NonFiniteResponse:
        with pytest.raises(NonFiniteResponse) as info:
            if which is None:
                integrate_batch(systems, np.zeros((n + 1, 1)), dt, n, chunk_steps=chunk_steps)
            else:
                integrate(*systems[which][:3], np.zeros((n + 1, 1)), dt, n, x0=x0, v0=v0, chunk_steps=chunk_steps)
        return info.value

    alone = failure(n + 1, which=1)
    assert failure(n + 1, which=0).step > alone.step + 50  # system 0 would fail much later
    for chunk in (n + 1, alone.step):
        got = failure(chunk)
        assert (got.system, got.step, got.time) == (1, alone.step, alone.time), chunk


@pytest.mark.parametrize("solver", ["dense", "sparse"])
@pytest.mark.parametrize("output_filter", ["fir", "none"])
def test_the_partial_result_of_a_filtered_run_does_not_depend_on_the_chunks(solver, output_filter):
    """With the FIR output (or link forces kept at a thinned rate) the steps are written in full-rate
    blocks, then filtered (or thinned); a blow-up inside a block must still hand on the block's
    steps before it: the partial result (the output rows before the failure) is that of the run in
    one chunk, row for row, for the dense and the sparse solvers. (Stiffness -|k| / 100: growth
    e^(2 t), an overflow after some 7,000 steps, beyond the first 4,096-step block, so that the
    partial result has rows from blocks.)"""
    from tbmdyn.analysis.newmark import NonFiniteResponse
    from tbmdyn.analysis.newmark.links import LinkProbe

    dt, n = 0.05, 10_000
    # without a filter the full-rate blocks are written (and thinned) only when link forces are kept
    probe = LinkProbe(np.ones((1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros((1, 0)))
    links = probe if output_filter == "none" else None

    def partial(chunk_steps: int):
        with pytest.raises(NonFiniteResponse) as info:
            integrate(np.array([[M_]]), np.zeros((1, 1)), np.array([[-K_ / 100]]), np.zeros((n + 1, 1)), dt, n,
                      x0=np.array([0.01]), v0=np.array([0.3]), chunk_steps=chunk_steps, output_every=4,
                      output_filter=output_filter, solver=solver, links=links)
        return info.value

    whole = partial(n + 1)
    assert whole.partial is not None and len(whole.partial.time) > 0
    for chunk in (whole.step, whole.step - 1):
        got = partial(chunk)
        assert got.step == whole.step
        np.testing.assert_array_equal(got.partial.time, whole.partial.time)
        np.testing.assert_array_equal(got.partial.displacement, whole.partial.displacement)
