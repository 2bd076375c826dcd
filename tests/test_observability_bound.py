"""The Cramér-Rao bound with the sensor shapes and the modal forces unknown (issue 16, docs/model.md §17).

Each check has its answer written here, independent of the module:

* a single mode seen by m channels with a real shape ``phi``, white force, equal white noise:
  ``S = S0 |h|^2 phi phi^T + sigma^2 I``. A change ``delta u`` of the shape along a unit
  ``u`` orthogonal to ``phi`` changes ``S`` by ``S0 (u phi^T x + phi u^T conj(x))`` (``x = g conj(h)``,
  ``g`` the transfer of the changed residue, ``h`` itself for a real change), and since
  ``S^-1 u = u / sigma^2``, ``S^-1 phi = phi / (sigma^2 + S0 |h|^2 |phi|^2)`` the Whittle
  information is ``T int 2 S0^2 |phi|^2 Re(x_a conj(x_b)) / (sigma^2 (sigma^2 + S0 |h|^2 |phi|^2)) df``,
  the same for each of the m - 1 directions and orthogonal to every other parameter (their changes
  of ``S`` are multiples of ``phi phi^T``): the expected MAC loss is ``(m - 1) tr(cov) / |phi|^2``;
* the expected MAC ``E[1 / (1 + z^T z)]`` against a seeded sampling of ``z``;
* the probability ``P(1 / (1 + z^T z) >= 0.9)`` against the closed forms of ``mu chi^2_1`` (an error
  function), ``mu chi^2_2`` (an exponential) and ``mu_1 chi^2_2 + mu_2 chi^2_2`` (the hypoexponential
  law), and against a seeded sampling of a 22-dimensional ``z``;
* a close pair (10.0 and 10.1 Hz, 6 % damping, three sensors: the record of
  tests/test_measured_close_ml.py), where the shapes cost frequency information, and an isolated
  mode with a real shape, where they cost none.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from tbmdyn.analysis.mac_statistics import coverage, expected_mac, mac_probability
from tbmdyn.analysis.observability import (
    fisher_bound,
    modal_system,
    observability_reason,
    shape_bound,
)


def single_mode(m_channels: int = 4, k: float = 4e3, zeta: float = 0.04):
    """One DOF (unit mass), displacement sensors with the real shape (1, 0.6, -0.3, ...)."""
    wn = math.sqrt(k)
    phi = np.array([1.0, 0.6, -0.3, 0.8, -0.5][:m_channels])
    system = modal_system(np.eye(1), np.array([[2 * zeta * wn]]), np.array([[k]]), phi[:, None], [0] * m_channels,
                          np.eye(1))
    return system, phi, wn, zeta


def test_the_shape_bound_of_a_single_mode_is_the_closed_form():
    """Expected MAC loss and expected MAC against the closed form integrated here (20001 points
    against the module's 4001-bin rectangle rule over the same +-6 half-widths: 1e-3)."""
    system, phi, wn, zeta = single_mode()
    S0, T = 1.0, 100.0
    sigma2 = S0 / (2 * zeta * wn**2) ** 2  # the peak's PSD per channel (SNR 1 there)
    fn = wn / (2 * math.pi)
    lam = wn * (-zeta + 1j * math.sqrt(1 - zeta**2))
    r = 1.0 / (lam - np.conj(lam))
    f = np.linspace(fn - 6 * zeta * fn, fn + 6 * zeta * fn, 20001)
    iw = 2j * np.pi * f
    h = r / (iw - lam) + np.conj(r) / (iw - np.conj(lam))
    g = (h, 1j * r / (iw - lam) - 1j * np.conj(r) / (iw - np.conj(lam)))  # real, imaginary residue change
    x = [ga * np.conj(h) for ga in g]
    n2 = float(phi @ phi)
    w = 2 * S0**2 * n2 / (sigma2 * (sigma2 + S0 * np.abs(h) ** 2 * n2))
    info = np.array([[T * np.trapezoid(w * np.real(a * np.conj(b)), f) for b in x] for a in x])
    cov = np.linalg.inv(info) / n2
    m = len(phi)
    loss = (m - 1) * np.trace(cov)
    mu = np.linalg.eigvalsh(cov)
    mac = quad(lambda t: math.exp(-t) * float(np.prod((1 + 2 * t * mu) ** (-(m - 1) / 2))), 0, np.inf)[0]
    got = shape_bound(system, 0, np.array([0.0, 10 * fn]), np.full((2, 1, 1), S0), np.full(m, sigma2), T,
                      bins=4001, noise_known=True)
    assert got.mac_loss[0] == pytest.approx(loss, rel=1e-3)
    assert 1 - got.expected_mac[0] == pytest.approx(1 - mac, rel=1e-3)
    assert 0.005 < loss < 0.5  # a case where the shape is neither exact nor lost
    # unknown noise levels can only cost information
    assert shape_bound(system, 0, np.array([0.0, 10 * fn]), np.full((2, 1, 1), S0), np.full(m, sigma2), T,
                       bins=4001).mac_loss[0] >= got.mac_loss[0] * (1 - 1e-9)


def test_an_isolated_real_mode_loses_no_frequency_information_to_its_unknown_shape():
    """The shape's changes are orthogonal to the frequency's (above): the bound is the same with
    the shape known (to the pseudo-inverse's rounding, 1e-6)."""
    system, phi, wn, _ = single_mode()
    fn = wn / (2 * math.pi)
    args = (system, 0, np.array([0.0, 10 * fn]), np.full((2, 1, 1), 1.0), np.full(len(phi), 1e-9), 300.0)
    assert shape_bound(*args).crb == pytest.approx(shape_bound(*args, shapes_known=True).crb, rel=1e-6)


def test_the_expected_mac_is_the_mean_of_one_over_one_plus_a_gaussian_quadratic_form():
    """Against 200000 seeded draws (their standard error ~1e-4 here; held to 5 of them)."""
    rng = np.random.default_rng(3)
    a = rng.standard_normal((6, 6)) * 0.15
    cov = a @ a.T
    z = rng.multivariate_normal(np.zeros(6), cov, size=200000)
    sample = 1.0 / (1.0 + np.sum(z**2, axis=1))
    se = sample.std() / math.sqrt(len(sample))
    assert abs(expected_mac(cov) - sample.mean()) < 5 * se
    assert expected_mac(np.zeros((4, 4))) == 1.0
    # first order: 1 - tr(cov) for a small covariance (second order: 3 sum mu^2 + 2 sum_{i<j} mu_i mu_j ...)
    small = cov * 1e-3
    assert 1 - expected_mac(small) == pytest.approx(np.trace(small), rel=2e-2)


def two_close_modes():
    """The pair of tests/test_measured_close_ml.py: 10.0 and 10.1 Hz, 6 % damping, shapes at 35
    degrees, sensors x1, x2, x1 + 0.5 x2, white forces 1.0 and 0.6, 5 % noise of the channels' RMS."""
    a = math.radians(35.0)
    phi = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    w = 2 * np.pi * np.array([10.0, 10.1])
    K = phi @ np.diag(w**2) @ phi.T
    C = phi @ np.diag(2 * 0.06 * w) @ phi.T
    obs = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.5]])
    system = modal_system(np.eye(2), C, K, obs, [0, 0, 0], np.eye(2))
    fs = 40.0
    f = np.linspace(0.0, fs / 2, 401)
    load = np.zeros((len(f), 2, 2))
    load[:, 0, 0], load[:, 1, 1] = 2 * 1.0**2 / fs, 2 * 0.6**2 / fs
    # the channels' RMS of that record without noise (measured there: 0.0223, 0.0164, 0.0253 m)
    rms = np.sqrt(np.real(np.einsum("kii->ki", system.total(f) @ load @ np.conj(np.swapaxes(system.total(f), 1, 2))))
                  .sum(axis=0) * (f[1] - f[0]))
    return system, f, load, (0.05 * rms) ** 2 / (0.5 * fs), obs @ phi


def test_in_a_close_pair_the_unknown_shapes_cost_frequency_information_and_the_weaker_shape_is_poorer():
    system, f, load, noise, _ = two_close_modes()
    for T in (600.0, 6000.0):
        known = [shape_bound(system, g, f, load, noise, T, shapes_known=True).crb for g in range(2)]
        got = [shape_bound(system, g, f, load, noise, T) for g in range(2)]
        old = [fisher_bound(system, g, f, load, noise, T)[0] for g in range(2)]
        for g in range(2):
            assert got[g].crb > 1.1 * known[g] and known[g] > old[g]  # measured 1.24 and 1.41 times
            assert got[g].near == [g, 1 - g]
        assert got[1].expected_mac[0] < got[0].expected_mac[0]  # the weaker-forced mode
    # the information grows as T: sigma_f and the MAC loss (small) scale as 1/sqrt(T) and 1/T
    short = shape_bound(system, 1, f, load, noise, 600.0)
    long = shape_bound(system, 1, f, load, noise, 6000.0)
    assert long.crb == pytest.approx(short.crb / math.sqrt(10), rel=1e-9)
    assert long.mac_loss[0] == pytest.approx(short.mac_loss[0] / 10, rel=1e-9)


def test_the_probability_of_reaching_mac_0_9_is_that_of_the_chi_square_laws():
    """MAC >= 0.9 when X = z^T z <= 1/9: written here from the laws, not from Imhof's integral."""
    x = 1.0 / 9.0
    for mu in (0.002, 0.02, 0.2):
        assert mac_probability(np.array([[mu]])) == pytest.approx(math.erf(math.sqrt(x / (2 * mu))), abs=1e-9)
        assert mac_probability(np.diag([mu, mu])) == pytest.approx(1 - math.exp(-x / (2 * mu)), abs=1e-9)
    m1, m2 = 0.004, 0.03  # X = 2 m1 Exp(1) + 2 m2 Exp(1): rates 1 / (2 m1), 1 / (2 m2)
    r1, r2 = 1 / (2 * m1), 1 / (2 * m2)
    cdf = 1 - (r2 * math.exp(-r1 * x) - r1 * math.exp(-r2 * x)) / (r2 - r1)
    assert mac_probability(np.diag([m1, m1, m2, m2])) == pytest.approx(cdf, abs=1e-9)
    # another required MAC moves x: 0.8 -> x = 1/4
    assert mac_probability(np.diag([m2, m2]), 0.8) == pytest.approx(1 - math.exp(-0.25 / (2 * m2)), abs=1e-9)
    assert mac_probability(np.zeros((6, 6))) == 1.0
    assert mac_probability(np.diag([m1, math.inf])) == 0.0
    assert mac_probability(np.diag([m1, m1]), 1.0) == 0.0
    with pytest.raises(ValueError, match="required"):
        mac_probability(np.eye(2), 0.0)


def test_the_probability_of_a_correlated_error_matches_sampling_and_falls_as_the_covariance_grows():
    """A 22-dimensional covariance (the size of the motor groups' shape blocks: 2 x 11 directions)
    against 400000 seeded draws, held to 5 standard errors; adding any positive semidefinite
    covariance can only lower the probability (Anderson's theorem, docs/model.md §17)."""
    rng = np.random.default_rng(11)
    a = rng.standard_normal((22, 22)) * 0.012
    cov = a @ a.T
    z = rng.multivariate_normal(np.zeros(22), cov, size=400000)
    hit = (1.0 / (1.0 + np.sum(z**2, axis=1))) >= 0.9
    p, se = hit.mean(), math.sqrt(hit.mean() * (1 - hit.mean()) / len(hit))
    assert 0.2 < p < 0.98  # neither certain nor hopeless: the test can tell
    assert abs(mac_probability(cov) - p) < 5 * se
    b = rng.standard_normal((22, 3)) * 0.01
    assert mac_probability(cov + b @ b.T) < mac_probability(cov)


def test_the_reason_names_the_bound_that_fails():
    assert coverage(3.0) == pytest.approx(0.99730020, abs=1e-8)
    assert observability_reason(True, 0.001, mac_probability=0.999) == ""
    assert observability_reason(False, math.nan, mac_probability=math.nan) == "not excited"
    assert observability_reason(True, 0.001, mac_probability=0.41, expected_mac=0.876) == (
        "shape not determined: MAC >= 0.9 with probability <= 0.41 < 0.997 (expected MAC <= 0.88)")
    # just below the coverage the printed value (rounded down) stays below it
    assert "probability <= 0.996 < 0.997" in observability_reason(True, 0.001, mac_probability=0.9969)
    assert "with probability < 0.001 < 0.997" in observability_reason(True, 0.001, mac_probability=2e-4)
    # a lower confidence asks a lower probability of both bounds
    assert observability_reason(True, 0.004, mac_probability=0.96, confidence=2.0) == ""
    assert observability_reason(True, math.inf, mac_probability=1.0).startswith("frequency not determined")
    assert "; shape not determined" in observability_reason(True, 0.004, mac_probability=0.5)


def pair_record(system_shapes, seconds: float, seed: int) -> np.ndarray:
    """The exact zero-order-hold record of :func:`two_close_modes` (forces 1.0 and 0.6, 5 % noise)."""
    import scipy.linalg as sla
    import scipy.signal as sig

    a = math.radians(35.0)
    phi = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    w = 2 * np.pi * np.array([10.0, 10.1])
    K, C = phi @ np.diag(w**2) @ phi.T, phi @ np.diag(2 * 0.06 * w) @ phi.T
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -C]])
    B = np.vstack([np.zeros((2, 2)), np.eye(2)])
    fs = 40.0
    E = sla.expm(np.block([[A, B], [np.zeros((2, 6))]]) / fs)
    obs = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.5]])
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((round(seconds * fs), 2)) * np.array([1.0, 0.6])
    _, y, _ = sig.dlsim((E[:4, :4], E[:4, 4:], np.hstack([obs, np.zeros((3, 2))]), np.zeros((3, 2)), 1 / fs), u)
    return y + 0.05 * y.std(axis=0) * rng.standard_normal(y.shape)


@pytest.mark.slow
def test_the_close_mode_fit_scatters_within_four_of_the_shape_bound_and_beyond_four_of_the_known_shape_bound():
    """Monte Carlo of :func:`tbmdyn.analysis.oma_close.fit_close_modes` on six seeded 600-s records
    of the pair (window 7.5-12.5 Hz, 0.1 Hz bins, 40 evaluations per fit: a small fit, for time).

    * No unbiased estimate scatters less than the bound: the RMS of the 12 relative frequency
      errors is at least 0.55 bounds (the 0.1 % quantile of chi^2_12 / 12 is 0.30 = 0.55^2).
    * The estimator is not efficient: over ten seeds it scattered 3.2 and 2.9 times the shape
      bound (docs/model.md §17); the stated factor is 4. The known-shape bound (amplitude, frequency,
      damping, shapes known), 1.74 times smaller, puts the same scatter beyond 4 (measured 5.5 and 5.0):
      it fails the test this bound passes.
    * The mean MAC of each shape stays below the bound's expected MAC (its upper bound) plus
      three standard errors of the six.
    """
    from tbmdyn.analysis.oma import shape_mac
    from tbmdyn.analysis.oma_close import fit_close_modes

    system, f, load, noise, shapes = two_close_modes()
    T = 600.0
    new = [shape_bound(system, g, f, load, noise, T) for g in range(2)]
    old = np.array([fisher_bound(system, g, f, load, noise, T)[0] for g in range(2)])
    err, mac = [], []
    for seed in range(1, 7):
        fit = fit_close_modes(pair_record(shapes, T, seed), 40.0, (7.5, 12.5), max_modes=2, resolution_hz=0.1,
                              max_evaluations=40)
        assert len(fit.poles) == 2, (seed, fit.bic)
        err.append([p.frequency_hz / fz - 1 for p, fz in zip(fit.poles, (10.0, 10.1), strict=True)])
        mac.append([shape_mac(p.shape, shapes[:, i]) for i, p in enumerate(fit.poles)])
    err, mac = np.array(err), np.array(mac)
    crb = np.array([b.crb for b in new])
    ratio_new = math.sqrt(np.mean((err / crb) ** 2))
    ratio_old = math.sqrt(np.mean((err / old) ** 2))
    assert 0.55 <= ratio_new <= 4.0, (ratio_new, err)
    assert ratio_old > 4.0, ratio_old  # the known-shape bound fails the same test
    bound_mac = np.array([b.expected_mac[0] for b in new])
    assert np.all(mac.mean(axis=0) <= bound_mac + 3 * mac.std(axis=0, ddof=1) / math.sqrt(len(mac))), mac
