"""How far an estimated shape lands from the true one: the MAC of a Gaussian shape error.

An estimate ``phi + delta`` of a shape ``phi`` has the MAC ``1 / (1 + |delta_perp|^2 / |phi|^2)``
(to first order in the part of ``delta`` along ``phi``), ``delta_perp`` its part off the span.
With ``z = delta_perp / |phi|`` Gaussian of covariance ``Sigma`` (a Cramér-Rao bound's, in
:mod:`tbmdyn.analysis.observability`), ``X = z^T z`` is a sum ``sum_j mu_j chi^2_1`` over the
eigenvalues ``mu_j`` of ``Sigma``; this module gives the expected MAC and the probability that
the MAC reaches a required value (docs/model.md §17, "Observable, with the shapes unknown").
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["coverage", "expected_mac", "mac_probability"]


def coverage(confidence: float) -> float:
    """``P(|z| <= confidence)`` for a standard normal ``z``: the probability with which the frequency
    rule's efficient estimate is inside the tolerance (0.9973 for 3), which the shape rule asks too.

    >>> round(coverage(3.0), 4)
    0.9973
    """
    return math.erf(confidence / math.sqrt(2.0))


def expected_mac(mac_covariance: np.ndarray) -> float:
    """``E[1 / (1 + z^T z)]`` for ``z ~ N(0, mac_covariance)``: the expected MAC of an estimate whose
    error off the true shape, in units of its norm, has that covariance.

    With ``mu_j`` the eigenvalues, ``z^T z = sum mu_j chi^2_1`` and
    ``E[1 / (1 + X)] = int_0^inf exp(-t) prod_j (1 + 2 t mu_j)^(-1/2) dt``.
    """
    from scipy.integrate import quad

    mu = np.clip(np.linalg.eigvalsh(0.5 * (mac_covariance + mac_covariance.T)), 0.0, None)
    if not len(mu) or float(mu.max()) == 0.0:
        return 1.0
    if not np.isfinite(mu).all():
        return 0.0
    value, _ = quad(lambda t: math.exp(-t - 0.5 * float(np.sum(np.log1p(2.0 * t * mu)))), 0.0, np.inf,
                    limit=200, epsabs=1e-10, epsrel=1e-8)
    return float(value)


def mac_probability(mac_covariance: np.ndarray, required: float = 0.9) -> float:
    """``P(1 / (1 + z^T z) >= required)`` for ``z ~ N(0, mac_covariance)``: the probability that an
    estimate whose error off the true shape, in units of its norm, has that covariance reaches the
    MAC ``required``.

    ``X = z^T z = sum mu_j chi^2_1`` (``mu_j`` the eigenvalues) and the MAC reaches ``required``
    when ``X <= x = 1 / required - 1``. Imhof's inversion of the characteristic function gives

        P(X > x) = 1/2 + (1/pi) int_0^inf sin(theta(u)) / (u rho(u)) du,
        theta(u) = sum_j arctan(mu_j u) / 2 - x u / 2,   rho(u) = prod_j (1 + mu_j^2 u^2)^(1/4),

    integrated directly over its first period of ``x u / 2`` and beyond it as two Fourier integrals
    (``sin(theta) = sin(A) cos(x u / 2) - cos(A) sin(x u / 2)``, ``A`` the smooth arctan sum; QUADPACK's
    QAWF), which converge however slowly ``1 / (u rho)`` decays with few directions.

    >>> round(mac_probability(np.diag([0.01, 0.01])), 6)  # chi^2_2 / 100 <= 1/9: 1 - exp(-50 / 9)
    0.996134
    """
    from scipy.integrate import quad

    if not 0.0 < required <= 1.0:
        raise ValueError("required must be in (0, 1]")
    mu = np.clip(np.linalg.eigvalsh(0.5 * (mac_covariance + mac_covariance.T)), 0.0, None)
    if not np.isfinite(mu).all():
        return 0.0
    x = 1.0 / required - 1.0
    mu = mu[mu > 1e-15 * max(x, 1e-300)]  # below that a direction moves X by less than rounding
    if not len(mu):
        return 1.0
    if x == 0.0:
        return 0.0

    w = 0.5 * x

    def amplitude(u: float) -> float:  # 1 / (u rho(u))
        return 1.0 / (u * math.exp(0.25 * float(np.sum(np.log1p((mu * u) ** 2)))))

    def phase(u: float) -> float:  # A(u); theta = A - w u
        return 0.5 * float(np.sum(np.arctan(mu * u)))

    def integrand(u: float) -> float:
        return 0.5 * (float(np.sum(mu)) - x) if u == 0.0 else math.sin(phase(u) - w * u) * amplitude(u)

    start = 2.0 * math.pi / w
    total = quad(integrand, 0.0, start, limit=400, epsabs=1e-13, epsrel=1e-12)[0]
    total += quad(lambda u: math.sin(phase(u)) * amplitude(u), start, np.inf, weight="cos", wvar=w,
                  limlst=200, epsabs=1e-13)[0]
    total -= quad(lambda u: math.cos(phase(u)) * amplitude(u), start, np.inf, weight="sin", wvar=w,
                  limlst=200, epsabs=1e-13)[0]
    return float(min(max(0.5 - total / math.pi, 0.0), 1.0))
