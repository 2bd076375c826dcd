"""Disc cutter forces by the Colorado School of Mines (CSM) model of Rostami (docs/model.md §8).

For a disc of radius R, tip width T, spacing S and penetration p per revolution, in rock of
compressive strength sigma_c and tensile strength sigma_t (all SI: m, Pa, N)::

    phi = acos((R - p)/R)                                   contact angle
    P0  = 2.12 * (S*sigma_c**2*sigma_t / (phi*sqrt(R*T)))**(1/3)   base pressure in the crushed zone
    psi = clip(0.2 - 0.4*(T - 0.013)/0.011, -0.2, 0.2)       pressure distribution exponent
    F_t = P0*phi*R*T / (1 + psi)                            total force
    beta = phi/(2 + psi)                                    angle of the resultant from the normal
    F_n = F_t*cos(beta)                                     normal (thrust) force
    F_r = F_t*sin(beta)                                     rolling force

(The resultant acts at the centroid of the pressure distribution over the contact arc,
beta = phi/(2 + psi) from the disc's vertical; phi/2 holds only for the uniform psi = 0.)
The expression inside the cube root is a stress cubed, so the formula holds in any consistent
unit system (it is usually written in mm and MPa). The check of docs/model.md §8: 17-inch disc
(R = 0.2159 m), T = 0.02 m, S = 0.085 m, p = 6 mm, 150 / 12.5 MPa gives F_n = 262 kN,
F_r = 32 kN.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

CSM_CONSTANT = 2.12
"""Rostami's empirical constant C of the base pressure."""


class CutterForces(NamedTuple):
    """Normal and rolling force of a disc cutter (N), arrays of the broadcast input shape."""

    normal: np.ndarray
    rolling: np.ndarray


def pressure_exponent(tip_width: np.ndarray | float) -> np.ndarray:
    """psi = 0.2 - 0.4*(T - 0.013)/0.011 clipped to [-0.2, 0.2] (T in m)."""
    t = np.asarray(tip_width, dtype=float)
    return np.clip(0.2 - 0.4 * (t - 0.013) / 0.011, -0.2, 0.2)


def csm_forces(
    radius: np.ndarray | float,
    tip_width: np.ndarray | float,
    spacing: np.ndarray | float,
    penetration: np.ndarray | float,
    ucs: np.ndarray | float,
    uts: np.ndarray | float,
) -> CutterForces:
    """CSM normal and rolling forces (N); all arguments broadcast, SI units.

    Raises ``ValueError`` for non-positive (or non-finite) inputs and for ``penetration >=
    radius`` (the contact angle would reach 90 degrees).
    """
    args = {"radius": radius, "tip_width": tip_width, "spacing": spacing,
            "penetration": penetration, "ucs": ucs, "uts": uts}
    arrays = {}
    for name, value in args.items():
        arr = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(f"csm_forces: {name} must be positive and finite (got {value!r})")
        arrays[name] = arr
    r, t, s, p = (arrays[k] for k in ("radius", "tip_width", "spacing", "penetration"))
    sc, st = arrays["ucs"], arrays["uts"]
    if np.any(p >= r):
        raise ValueError("csm_forces: penetration must be smaller than the cutter radius")
    phi = np.arccos((r - p) / r)
    p0 = CSM_CONSTANT * np.cbrt(s * sc**2 * st / (phi * np.sqrt(r * t)))
    psi = pressure_exponent(t)
    total = p0 * phi * r * t / (1.0 + psi)
    beta = phi / (2.0 + psi)
    return CutterForces(total * np.cos(beta), total * np.sin(beta))
