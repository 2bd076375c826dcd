"""Repeated natural frequencies get one basis whatever LAPACK returns (tbmdyn.model.eigen).

The default machine's symmetric layout repeats eigenvalues (five motor modes at 9.0 Hz, the splits'
in-plane motions at 120.7 Hz, ...). Any M-orthonormal basis of such an eigenspace is a valid set of
modes; another BLAS build or CPU returns another one. These tests play that other machine by
rotating each eigenspace with a random orthogonal matrix and require the same modes, energies and
class labels back, which fails if a cluster is missed or a tie is decided by rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import tbmdyn
from tbmdyn.analysis.modal import ModalResult, kinetic_energy_forms, modal_analysis
from tbmdyn.model.eigen import canonical_repeated_modes, repeated_clusters
from tbmdyn.model.rigid import rigid_flags


@pytest.fixture(scope="module")
def machine():
    m = tbmdyn.build(tbmdyn.load_machine()).matrices
    w2, phi = sla.eigh(m.K, m.M)
    rigid = rigid_flags(w2, m.G)
    return m, w2, phi, rigid


def rotated_within_clusters(phi, clusters, seed):
    """``phi`` with each cluster's columns mixed by a random orthogonal matrix: another valid basis."""
    rng = np.random.default_rng(seed)
    out = phi.copy()
    for a, b in clusters:
        Q, _ = np.linalg.qr(rng.normal(size=(b - a, b - a)))
        out[:, a:b] = phi[:, a:b] @ Q
    return out


def test_the_symmetric_machine_has_the_repeated_clusters_of_its_layout(machine):
    _, w2, _, rigid = machine
    clusters = repeated_clusters(w2, rigid_count=int(rigid.sum()))
    sizes = {round(float(np.sqrt(w2[a])) / (2 * np.pi), 2): b - a for a, b in clusters}
    # 8 motors on an even layout: the 5 motor modes of the non-symmetric circumferential orders share
    # one frequency; the 4 splits' tangential and radial motions give 5 modes at 120.66 Hz
    assert sizes[9.0] == 5 and sizes[120.66] == 5
    for a, b in clusters:  # a cluster is one eigenvalue to rounding, and its neighbours are not in it
        assert np.ptp(w2[a:b]) <= 1e-9 * w2[b - 1]
        assert b == len(w2) or w2[b] - w2[b - 1] > 1e-6 * w2[b]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_rotated_basis_gives_the_same_modes_energies_and_classes(machine, seed):
    m, w2, phi, rigid = machine
    clusters = repeated_clusters(w2, rigid_count=int(rigid.sum()))
    forms = kinetic_energy_forms(m.M, m.dofs)
    ref = modal_analysis(m)
    other = canonical_repeated_modes(w2, rotated_within_clusters(phi, clusters, seed), forms,
                                     rigid_count=int(rigid.sum()))
    # each column equal up to its sign (modal_analysis fixes the sign afterwards); 1e-9: the forms'
    # values are separated by at least their tie width 1e-6, so rounding moves a vector by ~eps/1e-6
    sign = np.sign(np.sum(other * (m.M @ ref.shapes), axis=0))
    assert np.abs(other * sign - ref.shapes).max() < 1e-9
    res = ModalResult(dofs=m.dofs, eigenvalues=w2, shapes=other * sign, rigid=rigid, mass=m.M)
    assert res.classes == ref.classes
    np.testing.assert_allclose(res.energy_by_dof.to_numpy(), ref.energy_by_dof.to_numpy(), atol=1e-9)


def test_canonical_vectors_stay_m_orthonormal_eigenvectors(machine):
    m, w2, _, _ = machine
    shapes = modal_analysis(m).shapes
    np.testing.assert_allclose(shapes.T @ m.M @ shapes, np.eye(len(w2)), atol=1e-10)
    residual = m.K @ shapes - (m.M @ shapes) * w2
    # the residual of eigh itself: rounding of K's largest entries times the vector norm
    scale = np.abs(m.K).max() * np.abs(shapes).max(axis=0)
    assert (np.abs(residual).max(axis=0) / scale).max() < 1e-9


def test_the_split_cluster_comes_out_as_pure_motions_first():
    """In the 120.66 Hz eigenspace the most torsional motion is pure torsion of the four splits in
    phase (energy 1/4 each), the two pure lateral motions come last, and the rest is half and half:
    the torsional form's eigenvalues on that space are 1, 1/2, 1/2, 0, 0."""
    modes = modal_analysis(tbmdyn.build(tbmdyn.load_machine()).matrices)
    f = modes.frequencies_hz
    idx = np.flatnonzero(np.isclose(f, 120.655, atol=1e-3))
    tors = modes.energy_by_class["torsional"].to_numpy()[idx]
    np.testing.assert_allclose(tors, [1.0, 0.5, 0.5, 0.0, 0.0], atol=1e-9)
    by_body = modes.energy_by_body.to_numpy()[idx[0]]
    splits = [modes.bodies.index(f"split{i}") for i in range(1, 5)]
    np.testing.assert_allclose(by_body[splits], 0.25, atol=1e-9)
