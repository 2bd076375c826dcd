"""Frequency-domain decomposition, the identification's cross-check (issue 16, docs/model.md §17).

The record is a 2-DOF chain (unit masses, modes 1.0 and 2.62 Hz, 2 % damping) driven by white
forces and sampled exactly (zero-order hold, scipy's ``cont2discrete``), displacement sensors on
both masses: the shapes at the sensors are the eigenvectors of ``K``, and near each natural
frequency the spectral matrix is one rank-one term plus the other mode's tail, so the first
singular vector there is the mode's shape (MAC >= 0.99 here) and the peak of the first singular
value lies within a bin of the displacement resonance ``f_n sqrt(1 - 2 zeta^2)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as sig

from tbmdyn.analysis.oma import OMASettings, identify, shape_mac
from tbmdyn.analysis.oma_fdd import SingularValueSpectrum, fdd_peak, singular_value_spectrum

FS = 50.0
ZETA = 0.02


@pytest.fixture(scope="module")
def chain():
    K = (2 * np.pi) ** 2 * np.array([[2.0, -1.0], [-1.0, 1.0]]) / 0.382
    lam, phi = np.linalg.eigh(K)
    w = np.sqrt(lam)
    C = phi @ np.diag(2 * ZETA * w) @ phi.T
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -C]])
    B = np.vstack([np.zeros((2, 2)), np.eye(2)])
    sysd = sig.cont2discrete((A, B, np.hstack([np.eye(2), np.zeros((2, 2))]), np.zeros((2, 2))), 1 / FS)
    u = np.random.default_rng(5).standard_normal((120000, 2))
    _, y, _ = sig.dlsim((*sysd[:4], 1 / FS), u)
    return y, w / (2 * np.pi), phi


def test_the_first_singular_vector_at_each_peak_is_the_mode_shape(chain):
    y, fn, phi = chain
    sv = singular_value_spectrum(y, FS, nperseg=2048)
    assert sv.segments >= 100 and sv.resolution_hz == pytest.approx(FS / 2048)
    assert np.all(np.diff(sv.values, axis=1) <= 0)  # descending
    for k in range(2):
        peak = fdd_peak(sv, fn[k], ZETA * fn[k])
        assert peak is not None
        assert abs(peak.frequency_hz - fn[k] * math.sqrt(1 - 2 * ZETA**2)) < sv.resolution_hz
        assert shape_mac(peak.shape, phi[:, k]) > 0.99
        assert shape_mac(peak.shape, phi[:, 1 - k]) < 0.01


def test_a_window_whose_largest_value_is_on_its_edge_has_no_peak():
    f = np.linspace(0.0, 10.0, 101)
    rising = SingularValueSpectrum(f, np.exp(f)[:, None], np.ones((101, 1), complex), 1)
    assert fdd_peak(rising, 5.0, 0.5) is None
    bump = SingularValueSpectrum(f, (1.0 / (1.0 + (f - 5.03) ** 2))[:, None], np.ones((101, 1), complex), 1)
    got = fdd_peak(bump, 5.0, 0.5)
    assert got is not None and got.bin == 50 and abs(got.frequency_hz - 5.03) < 0.02  # the parabola's refinement


def test_identify_gives_each_mode_its_fdd_peak_and_the_two_methods_agree(chain):
    y, fn, _ = chain
    res = identify(y, FS, ["a", "b"], settings=OMASettings(band_hz=(0.3, 5.0), max_order=20))
    assert len(res.modes) == 2
    assert res.singular_values is not None
    for m, f in zip(res.modes, fn, strict=True):
        assert abs(m.frequency_hz / f - 1) < 0.01
        assert abs(m.fdd_frequency_hz / m.frequency_hz - 1) < 0.01
        assert m.fdd_mac > 0.99
    table = res.to_pandas()
    assert {"fdd_frequency_hz", "fdd_mac"} <= set(table.columns)
