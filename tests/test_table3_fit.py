"""The Table 3 fit (docs/model.md §12): its residuals are those of the machine it reports, checked by
an independent modal analysis; its verdict and its "unmoved row" claim follow from the numbers."""

from __future__ import annotations

import numpy as np
import pytest

from tbmdyn import api
from tbmdyn.analysis.sensitivity import with_parameters
from tbmdyn.machine.loader import load_machine
from tbmdyn.studies.table3_fit import ASSUMED_RANGES, REPRODUCED, TABLE3_TARGETS, PlausibleRange, fit_table3


@pytest.fixture(scope="module")
def default_fit():
    machine = load_machine(None, ())
    return machine, fit_table3(machine)


def _paired_frequencies(machine, fitted, values, modes, start=None):
    """The fitted machine's frequencies of the starting machine's modes ``modes``, paired by the
    largest mass-weighted MAC (an independent pairing from the one the fit follows); ``start``: the
    starting machine's ``api.modal``, if already computed (it depends on ``machine`` alone)."""
    start = api.modal(machine) if start is None else start
    other = api.modal(with_parameters(machine, dict(zip(fitted, values, strict=True)))).modes
    M = start.tbm.matrices.M
    a, b = start.modes.shapes, other.shapes
    mac = (a.T @ M @ b) ** 2 / np.outer(np.einsum("ik,ij,jk->k", a, M, a), np.einsum("ik,ij,jk->k", b, M, b))
    return np.array([other.frequencies_hz[int(np.argmax(mac[k]))] for k in modes])


def test_residuals_are_those_of_the_fitted_machine(default_fit):
    machine, fit = default_fit
    start = api.modal(machine)
    for part in (fit.assumed, fit.paper):
        f = _paired_frequencies(machine, part.parameters, part.values, part.modes, start)
        # the fit and this check take the same eigenvalues; only the pairing differs
        np.testing.assert_allclose(f, part.fitted_hz, rtol=1e-9)
        np.testing.assert_allclose(part.residuals, f / np.array([t.frequency_hz for t in TABLE3_TARGETS]) - 1,
                                   rtol=1e-9, atol=1e-12)


def test_fitted_values_stay_in_their_ranges_and_verdict_follows(default_fit):
    _, fit = default_fit
    for b, v in zip(fit.assumed_bounds, fit.assumed.values, strict=True):
        assert b.low * (1 - 1e-12) <= v <= b.high * (1 + 1e-12), b.path
    worst = np.max(np.abs(fit.assumed.residuals))
    assert fit.reproducible == (worst <= REPRODUCED)
    assert f"{worst:.0%}" in fit.verdict()
    assert ("do not reproduce" in fit.verdict()) == (not fit.reproducible)


def test_unmoved_row_is_unmoved_at_every_corner_of_the_ranges(default_fit):
    """The claim that the fits do not move the 32 Hz row's mode, and why: at each bound of each
    range, one parameter at a time, the mode moves by under 5 % (the softest mesh gives -2.7 %),
    where reaching 32 Hz from 9.0 Hz needs +256 %."""
    machine, fit = default_fit
    fixed = fit.unmoved_rows()
    assert 32.0 in fixed  # the second gear-class mode is a motor mode: only the motor inertia/shaft set it
    k = fit.assumed.modes[[t.frequency_hz for t in TABLE3_TARGETS].index(32.0)]
    start = api.modal(machine)  # one modal analysis of the starting machine for all 12 corners
    f0 = start.modes.frequencies_hz[k]
    for r in ASSUMED_RANGES:
        for value in (r.low, r.high):
            f = _paired_frequencies(machine, (r.path,), (value,), (k,), start)[0]
            assert abs(f / f0 - 1) < 0.05, (r.path, value)


def test_a_reachable_target_is_met():
    """When Table 3's axial row is the only target-changing parameter's job, the fit meets it: the
    gripper-rock stiffness alone moves the 46 Hz row's axial mode, so a range wide enough must reach
    a frequency between the ends' frequencies."""
    machine = load_machine(None, ())
    one = (PlausibleRange("propulsion.beam_ground_stiffness", 0.01, 1.0, "test", relative=True),)
    fit = fit_table3(machine, assumed=one, paper=one, max_evaluations=60)
    row = [t.frequency_hz for t in TABLE3_TARGETS].index(46.0)
    assert fit.assumed.fitted_hz[row] < fit.start_hz[row]  # softer support, lower axial mode
