"""Mesh switching inside steps (docs/model.md §4, §9) against an exact piecewise reference.

The reference is independent of the integrator: between consecutive switch instants of the
rectangular mesh-stiffness waves (computed from the phases and duty cycles) the system is linear
time-invariant with a constant parametric force, so its first-order form is propagated exactly by
matrix exponentials of the augmented matrix [[A_s, b_s], [0, 0]].
"""

import itertools
import math

import numpy as np
import pytest
import scipy.linalg as sla

from tbmdyn.analysis.newmark import MeshVariation, integrate
from tbmdyn.analysis.response import balancing_torque, motor_indices, speed_loop_matrices
from tbmdyn.api import mean_load_vector
from tbmdyn.machine.loader import load_machine
from tbmdyn.model.tbm import build_tbm

DURATION = 0.1


def switch_times(mesh, t_end):
    f = mesh.frequency_hz
    out = set()
    for j in range(mesh.n_meshes):
        for c in range(-1, math.ceil(t_end * f) + 2):
            for u in (c, c + mesh.duty[j]):
                t = (u - mesh.phase[j]) / f
                if 0.0 < t < t_end:
                    out.add(float(t))
    return np.array(sorted(out))


def exact_response(M, C, K, mesh, dt, n_steps):
    """Displacements at t_i = i dt from rest at y = 0, under the mesh's parametric force only."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    g = mesh.vectors
    cache = {}

    def propagator(t_mid, tau):
        k = mesh.stiffness_at(np.array([t_mid]))[0]
        key = (tuple(k), tau)
        if key not in cache:
            Ks = K + g.T @ np.diag(k - mesh.k_mean) @ g
            fs = -g.T @ ((k - mesh.k_mean) * mesh.preload)
            E = np.zeros((2 * n + 1, 2 * n + 1))
            E[:n, n : 2 * n] = np.eye(n)
            E[n : 2 * n, :n] = -Minv @ Ks
            E[n : 2 * n, n : 2 * n] = -Minv @ C
            E[n : 2 * n, 2 * n] = Minv @ fs
            cache[key] = sla.expm(E * tau)
        return cache[key]

    events = switch_times(mesh, n_steps * dt)
    z = np.zeros(2 * n + 1)
    z[-1] = 1.0
    out = np.empty((n_steps + 1, n))
    out[0] = 0.0
    for i in range(1, n_steps + 1):
        t_a, t_b = (i - 1) * dt, i * dt
        inner = events[(events > t_a) & (events < t_b)]
        marks = [t_a, *inner.tolist(), t_b]
        for lo, hi in itertools.pairwise(marks):
            tau = dt if len(marks) == 2 else hi - lo
            z = propagator(0.5 * (lo + hi), tau) @ z
        out[i] = z[:n]
    return out


class Run:
    """The default machine's time-domain system about its static state, as simulate builds it."""

    def __init__(self, tbm):
        machine, d = tbm.machine, tbm.derived
        self.C, self.K = speed_loop_matrices(tbm)
        f = mean_load_vector(tbm)
        f[list(motor_indices(tbm))] += balancing_torque(tbm, f)
        x_s = np.linalg.solve(self.K, f)
        self.mesh = MeshVariation.rectangular(
            tbm.mesh_vectors, tbm.mesh_stiffness, frequency_hz=d.mesh_frequency_hz,
            contact_ratio=d.contact_ratio, ratio_low_high=machine.drive.mesh_stiffness_ratio,
            phase=tbm.mesh_phases, preload=tbm.mesh_vectors @ x_s)
        self.M = tbm.matrices.M


@pytest.fixture(scope="module")
def machine_run():
    tbm = build_tbm(load_machine())
    return tbm, Run(tbm)


def newmark(run, dt):
    n_steps = round(DURATION / dt)
    res = integrate(run.M, run.C, run.K, np.zeros((n_steps + 1, run.M.shape[0])), dt, n_steps, mesh=run.mesh)
    return res.displacement


DTS = [1e-4, 5e-5, 2.5e-5, 1.25e-5, 6.25e-6]
"""Steps of the study; the reference runs on the finest. At 1e-4 s the 2.26 kHz pinion modes that
every switch excites have w dt = 1.42, far outside the asymptotic range of any Newmark scheme; the
second-order regime of the pinions starts at about 2.5e-5 s (docs/model.md §4)."""


@pytest.fixture(scope="module")
def errors(machine_run):
    tbm, run = machine_run
    ref = exact_response(run.M, run.C, run.K, run.mesh, DTS[-1], round(DURATION / DTS[-1]))
    common = round(DTS[0] / DTS[-1])
    amplitude = 0.5 * (ref.max(axis=0) - ref.min(axis=0))
    err = {}
    for dt in DTS:
        stride = round(dt / DTS[-1])
        err[dt] = np.max(np.abs(newmark(run, dt)[:: common // stride] - ref[::common]), axis=0)
    return tbm, err, amplitude, np.max(np.abs(ref), axis=0)


def pinion_columns(tbm):
    return [tbm.dofs.index(f"pinion{j}.{d}") for j in range(1, 9) for d in ("h", "v")]


def test_pinions_within_one_percent_of_their_amplitude(errors):
    tbm, err, amplitude, _ = errors
    cols = pinion_columns(tbm)
    rel = err[DTS[-1]][cols] / amplitude[cols]
    assert rel.max() < 0.01, rel.max()
    # at the default step the low-frequency DOFs are already within 1 %
    for label in ("center.rz", "split1.tau"):
        i = tbm.dofs.index(label)
        assert err[1e-4][i] < 0.01 * amplitude[i], label


def test_pinions_converge_at_second_order(errors):
    tbm, err, _, _ = errors
    cols = pinion_columns(tbm)
    for fine, finer in itertools.pairwise(DTS[2:]):
        ratio = err[fine][cols] / err[finer][cols]
        np.testing.assert_allclose(ratio, 4.0, atol=0.4, err_msg=f"dt {fine:g} -> {finer:g}")


def test_every_dof_converges_at_least_at_second_order(errors):
    tbm, err, _, peak = errors
    moving = peak > 1e-6 * peak.max()  # DOFs the parametric force moves at all
    ratio = err[DTS[-2]][moving] / err[DTS[-1]][moving]
    # the motors are already within 1e-5 of their amplitude (their errors come from the 3.6-7.2 kHz
    # ring modes, still pre-asymptotic); the snapped switching gave ratios near 2 for every DOF
    _, _, amplitude, _ = errors
    done = err[DTS[-1]][moving] < 1e-5 * amplitude[moving]
    slow = [(tbm.dofs[i], round(float(r), 2)) for i, r, d in zip(np.flatnonzero(moving), ratio, done, strict=True)
            if r < 3.6 and not d]
    assert not slow, slow
    assert np.median(ratio) > 3.6
def test_reference_agrees_with_itself_under_refinement(machine_run):
    """The exact reference does not depend on its own grid: 1e-4 vs the 5e-5 grid's even samples."""
    tbm, run = machine_run
    M = tbm.matrices.M
    a = exact_response(M, run.C, run.K, run.mesh, 1e-4, 200)
    b = exact_response(M, run.C, run.K, run.mesh, 5e-5, 400)[::2]
    assert np.max(np.abs(a - b)) < 1e-9 * np.max(np.abs(a))
