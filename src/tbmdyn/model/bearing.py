"""Main bearing stiffness from roller geometry, linearized at the static load (docs/model.md §5).

Roller load-deflection ``Q = K_n delta^n`` with ``K_n = 2.89e4 l_e^0.82 D_w^0.11`` in N and mm
(paper Eq. 12), n = 10/9. Axial row (Eqs. 11, 13): ``F_a = K_n Z sin(a)^(n+1) delta_a^n``;
radial row (Eqs. 14-16): ``F_r = K_n Z J_r delta_r^n`` with ``J_r = (1/Z) sum cos(phi_i)^(n+1)``
over the loaded rollers (|phi_i| <= 90 deg). Linearized stiffness ``K = dF/d(delta) = n F / delta``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def roller_constant_si(roller_length_m: float, roller_diameter_m: float, exponent: float) -> float:
    """K_n of Eq. 12 converted from N/mm^n to N/m^n."""
    k_n_mm = 2.89e4 * (roller_length_m * 1e3) ** 0.82 * (roller_diameter_m * 1e3) ** 0.11
    return k_n_mm * 1000.0**exponent


def radial_load_factor(rollers: int, exponent: float) -> float:
    """J_r of Eq. 15 for ``rollers`` equally spaced, one at the load line (phi = 0)."""
    phi = 2 * math.pi * np.arange(rollers) / rollers
    phi = np.where(phi > math.pi, phi - 2 * math.pi, phi)
    loaded = np.abs(phi) <= math.pi / 2 + 1e-12
    return float(np.sum(np.cos(phi[loaded]) ** (exponent + 1)) / rollers)


@dataclass(frozen=True)
class BearingStiffness:
    """Linearized main bearing: stiffness (N/m) and the static deflection (m) it was taken at."""

    axial: float
    radial: float
    axial_deflection: float
    radial_deflection: float


def linearized_bearing(*, axial_load: float, radial_load: float, axial_rollers: int,
                       radial_rollers: int, roller_length: float, roller_diameter: float,
                       contact_angle_deg: float = 90.0, exponent: float = 10.0 / 9.0) -> BearingStiffness:
    """Solve Eqs. 13 and 16 for the static deflections and return ``K = n F / delta``."""
    if axial_load <= 0 or radial_load <= 0:
        raise ValueError("bearing linearization needs positive axial and radial loads")
    k_n = roller_constant_si(roller_length, roller_diameter, exponent)
    s = math.sin(math.radians(contact_angle_deg)) ** (exponent + 1)
    d_a = (axial_load / (k_n * axial_rollers * s)) ** (1.0 / exponent)
    j_r = radial_load_factor(radial_rollers, exponent)
    d_r = (radial_load / (k_n * radial_rollers * j_r)) ** (1.0 / exponent)
    return BearingStiffness(axial=exponent * axial_load / d_a, radial=exponent * radial_load / d_r,
                            axial_deflection=d_a, radial_deflection=d_r)
