"""A unique basis for repeated natural frequencies (docs/model.md §10).

A symmetric machine has repeated eigenvalues: the rigid modes (all at zero) and pairs of modes of
equal frequency (here the splits' lateral and torsional motions at one frequency). Within such a
cluster any M-orthonormal basis is a correct set of modes, and LAPACK's choice depends on its
rounding, i.e. on the BLAS build and the CPU. Everything computed per mode (energy fractions, class
labels, modal damping of the strain energy) then changes from one machine to another.

:func:`canonical_repeated_modes` rotates each cluster's vectors into the basis that diagonalizes a
sequence of quadratic forms (e.g. the kinetic energy of each motion class), splitting ties by the
next form. The result depends only on the subspace, not on the basis LAPACK returned, and the
vectors stay M-orthonormal eigenvectors: the rotation is orthogonal within an eigenspace.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["QuadraticForm", "canonical_repeated_modes", "generic_form", "repeated_clusters"]

QuadraticForm = Callable[[np.ndarray], np.ndarray]
"""``V (n, m) -> V^T S V (m, m)``: a symmetric form evaluated on a set of vectors."""

REPEATED_RTOL = 1e-9
"""Eigenvalues closer than this, relative, are one repeated eigenvalue. Rounding separates the
members of a true pair by ~1e-13 (relative); a physical near-pair 1e-9 apart has eigenvectors that
rounding already rotates freely (their sensitivity is 1/gap), so treating it as repeated costs a
residual of at most 1e-9 of its eigenvalue."""

FORM_TIE = 1e-6
"""Two values of a form closer than this tie and go on to the next form. The forms are energy
fractions (of order one on M-orthonormal vectors): a split decided by a smaller difference would
leave the vectors at the mercy of rounding (their sensitivity is eps / difference), so such a near
tie is decided by the next form instead, which keeps the basis reproducible to ~1e-10."""


def repeated_clusters(w2: np.ndarray, *, rigid_count: int = 0,
                      rtol: float = REPEATED_RTOL) -> list[tuple[int, int]]:
    """``(start, stop)`` of every run of two or more equal eigenvalues of ascending ``w2``.

    The first ``rigid_count`` modes (rigid: all at zero up to rounding) form one run; elastic
    eigenvalues are equal when their difference is at most ``rtol`` times the larger.
    """
    w2 = np.asarray(w2, float)
    runs = [(0, rigid_count)] if rigid_count >= 2 else []
    start = rigid_count
    for j in range(rigid_count + 1, len(w2) + 1):
        if j == len(w2) or w2[j] - w2[j - 1] > rtol * max(abs(w2[j]), abs(w2[j - 1])):
            if j - start >= 2:
                runs.append((start, j))
            start = j
    return runs


def generic_form(M: np.ndarray, *, seed: int = 0) -> QuadraticForm:
    """A fixed form with no symmetry, to end a list of forms: ``u^T R u`` with ``u = L^T v``
    (``M = L L^T``, so ``|u| = 1`` for an M-normalized ``v``) and ``R`` a symmetric matrix with
    eigenvalues spread evenly over [-1, 1] along a seeded random orthogonal basis.

    Physical forms (energy per motion class, per body) tie on vectors that share their energy
    distribution, e.g. ``a + b`` and ``a - b`` for motions ``a``, ``b`` on different DOFs; this one
    separates them, identically on every machine (numpy's seeded generator is platform-independent).
    """
    n = M.shape[0]
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((n, n)))
    R = (Q * np.linspace(-1.0, 1.0, n)) @ Q.T
    L = np.linalg.cholesky(0.5 * (M + M.T))
    S = L @ R @ L.T
    return lambda V: V.T @ S @ V


def _split_by_forms(V: np.ndarray, forms: Sequence[QuadraticForm]) -> np.ndarray:
    """``V`` rotated so that each form in turn is diagonal, ties passed on to the next form."""
    if V.shape[1] < 2 or not forms:
        return V
    A = forms[0](V)
    values, Q = np.linalg.eigh(0.5 * (A + A.T))
    order = np.argsort(-values, kind="stable")
    values, W = values[order], V @ Q[:, order]
    out, start = [], 0
    for j in range(1, len(values) + 1):
        if j == len(values) or values[j - 1] - values[j] > FORM_TIE:
            out.append(_split_by_forms(W[:, start:j], forms[1:]) if j - start > 1 else W[:, start:j])
            start = j
    return np.hstack(out)


def canonical_repeated_modes(w2: np.ndarray, phi: np.ndarray, forms: Sequence[QuadraticForm], *,
                             rigid_count: int = 0, rtol: float = REPEATED_RTOL) -> np.ndarray:
    """``phi`` with every repeated eigenvalue's vectors in the basis the ``forms`` make unique.

    Parameters
    ----------
    w2 : (n,) ascending eigenvalues (rad²/s²).
    phi : (ndof, n) M-orthonormal eigenvectors, column k for ``w2[k]``.
    forms : quadratic forms of order one on M-orthonormal vectors (e.g. energy fractions), tried
        in order; within a cluster the vectors are ordered by the first form's value, largest
        first, ties by the next form. End with :func:`generic_form`, which has no repeated
        values, to make every basis unique.
    rigid_count : the rigid modes at the start of ``w2`` (one cluster).

    Returns
    -------
    A copy of ``phi``; columns outside repeated clusters are unchanged. The sign is left to the
    caller.

    Examples
    --------
    >>> import numpy as np
    >>> w2 = np.array([1.0, 1.0])
    >>> phi = np.array([[0.6, -0.8], [0.8, 0.6]])       # an arbitrary basis of the repeated pair
    >>> first_dof_energy = lambda V: V[:1].T @ V[:1]
    >>> np.round(np.abs(canonical_repeated_modes(w2, phi, [first_dof_energy])), 12)
    array([[1., 0.],
           [0., 1.]])
    """
    out = np.array(phi, float, copy=True)
    for start, stop in repeated_clusters(w2, rigid_count=rigid_count, rtol=rtol):
        out[:, start:stop] = _split_by_forms(out[:, start:stop], list(forms))
    return out
