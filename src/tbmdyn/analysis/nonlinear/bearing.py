"""The roller main bearing in the nonlinear time response (docs/model.md §5, §16): its five
coordinates on the machine, its preload, its linear part and its force histories.

The kernel (:mod:`tbmdyn.analysis.nonlinear.bearing_kernel`) works in the coordinates
``z_b = B y`` (m): the ring against the shell radially (x, y), the compression of the thrust row
(``s (z_ring - z_shell)``, ``s`` the sign under which the mean thrust compresses it) and the tilts
times the thrust row's radius, ``s R rx``, ``s R ry``. The generalized force in them is
``(F_x, F_y, F_z, M_x / R, M_y / R)``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from tbmdyn.analysis.nonlinear.bearing_kernel import NB, roller_force, roller_forces
from tbmdyn.errors import InputError
from tbmdyn.model.bearing import roller_constant_si
from tbmdyn.model.labels import dof_label
from tbmdyn.model.tbm import TBMModel

BEARING_DOFS = ("x", "y", "z", "rx", "ry")
"""The ring DOFs that name the bearing coordinates in messages."""

PRELOAD_TOL = 1e-12
"""The preload solves ``F(delta_0) = F_0`` to this fraction of ``|F_0|`` (Newton on 5 coordinates)."""


@dataclass(frozen=True)
class RollerBearing:
    """The roller law on five coordinates of a system (kernel coordinates, SI).

    ``rows`` (5, n): ``z_b = rows @ y``; ``preload`` (5,) ``delta_0``; ``klin`` (5, 5) the linear
    bearing stiffness the system's K carries in these coordinates; ``k_n`` (N/m^n), ``exponent``,
    the roller azimuths of the radial and the thrust row (rad), ``contact_angle`` (rad) and
    ``radius`` (m) of the thrust row. The run's bearing force is
    ``F(delta_0 + z_b) - F(delta_0) - klin z_b`` on top of the linear one.
    """

    rows: np.ndarray
    preload: np.ndarray
    klin: np.ndarray
    k_n: float
    exponent: float
    radial_azimuths: np.ndarray
    axial_azimuths: np.ndarray
    contact_angle: float
    radius: float
    axial_sign: float = 1.0
    """``s``: the thrust row's compression is ``s (z_ring - z_shell)``."""

    @property
    def law(self) -> tuple:
        """The law's tuple for the kernel."""
        return (float(self.k_n), float(self.exponent), np.cos(self.radial_azimuths), np.sin(self.radial_azimuths),
                np.cos(self.axial_azimuths), np.sin(self.axial_azimuths), math.sin(self.contact_angle))

    def force(self, delta: np.ndarray) -> np.ndarray:
        """The law's generalized force (rows x 5) at deflections ``delta`` (rows x 5, kernel coordinates)."""
        return roller_forces(np.ascontiguousarray(np.atleast_2d(delta), dtype=np.float64), self.law)

    def tangent(self, delta: np.ndarray) -> np.ndarray:
        """The law's stiffness ``dF/d delta`` (5, 5) at ``delta``."""
        jac = np.empty((NB, NB))
        roller_force(np.ascontiguousarray(delta, dtype=np.float64), self.law, np.empty(NB), jac)
        return jac

    def energy(self, delta: np.ndarray) -> float:
        """The rollers' elastic energy (J) at ``delta``."""
        return float(roller_force(np.ascontiguousarray(delta, dtype=np.float64), self.law, np.empty(NB),
                                  np.empty((0, NB))))

    def kernel_terms(self) -> tuple:
        """``(delta_0, klin, F(delta_0), E(delta_0), law)`` for the kernel."""
        d0 = np.ascontiguousarray(self.preload, dtype=np.float64)
        return (d0, np.ascontiguousarray(self.klin, dtype=np.float64), self.force(d0)[0].copy(),
                self.energy(d0), self.law)

    def correction(self, y: np.ndarray) -> np.ndarray:
        """``phi_b`` (rows x 5) at states ``y`` (rows x n, about the static state)."""
        zb = np.atleast_2d(y) @ self.rows.T
        return self.force(self.preload + zb) - self.force(self.preload) - zb @ self.klin.T

    def loads(self, y: np.ndarray, x_s: np.ndarray) -> np.ndarray:
        """The bearing's generalized force (rows x 5, kernel coordinates) at states ``y`` about
        ``x_s``: the linear static force ``klin rows x_s`` plus ``F(delta_0 + z_b) - F(delta_0)``."""
        zb = np.atleast_2d(y) @ self.rows.T
        return self.klin @ (self.rows @ x_s) + self.force(self.preload + zb) - self.force(self.preload)

    def solve_preload(self, target: np.ndarray, start: np.ndarray) -> np.ndarray:
        """``delta`` with ``F(delta) = target`` (5,), by Newton from ``start`` with a halving line search."""
        d = np.array(start, dtype=np.float64)
        scale = max(float(np.abs(target).max()), 1.0)
        for _ in range(200):
            r = self.force(d)[0] - target
            if np.abs(r).max() <= PRELOAD_TOL * scale:
                return d
            step = np.linalg.lstsq(self.tangent(d), -r, rcond=None)[0]
            lam = 1.0
            while lam > 1e-6 and np.abs(self.force(d + lam * step)[0] - target).max() >= np.abs(r).max():
                lam *= 0.5
            d = d + lam * step
        raise InputError(f"the main bearing's preload did not converge (residual {np.abs(r).max():.3g} N)",
                         key="ring.bearing_rollers")


def coordinate_dof(index: int) -> str:
    """The ring DOF that names bearing coordinate ``index`` (0..4) in messages."""
    return dof_label("ring", BEARING_DOFS[index])


def machine_bearing(tbm: TBMModel, x_s: np.ndarray) -> RollerBearing:
    """The roller bearing of ``tbm`` about its static state ``x_s`` (docs/model.md §5).

    The rows come from the ring–shell links (``ring-shell.x``, ``.y`` and the four axial springs
    at ``r_br``); the preload solves the law under the static bearing force of the model (the mean
    thrust, the static radial and tilting loads) plus the weight of the supported mass
    (``bearing_radial_load``, downwards: gravity is not in the model, so the bearing carries it
    as a preload).

    Examples
    --------
    >>> import tbmdyn
    >>> from tbmdyn.analysis.forcing import generalized_load
    >>> from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem
    >>> from tbmdyn.excitation.loads import make_loads
    >>> tbm = tbmdyn.build(tbmdyn.load_machine(overrides=["ring.bearing_model=roller"]))
    >>> system = TimeDomainSystem.build(tbm, generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0])
    >>> b = system.bearing  # machine_bearing(tbm, system.x_s)
    >>> f = b.force(b.preload)[0]  # the law at the preload: the static bearing force and the weight
    >>> f"{f[2] / 1e6:.2f} MN thrust, {b.preload[2] * 1e6:.1f} um"
    '10.63 MN thrust, 28.9 um'
    """
    machine = tbm.machine
    rollers = machine.ring.bearing_rollers
    if rollers is None:
        raise InputError("the roller bearing needs the roller geometry [ring.bearing_rollers]",
                         key="ring.bearing_model")
    mats = tbm.matrices
    names = mats.link_names
    radius = machine.ring.bolt_radius
    axial = [i for i, nm in enumerate(names) if nm.startswith("ring-shell.axial")]
    if len(axial) != 4 or "ring-shell.x" not in names:
        raise InputError("the roller bearing needs the ring-shell links of docs/model.md §3", key="ring.bearing_model")
    g = {nm: mats.G[names.index(nm)] for nm in names if nm.startswith("ring-shell.")}
    w_z = sum(g[f"ring-shell.axial{a}"] for a in (0, 90, 180, 270)) / 4.0
    w_rx = (g["ring-shell.axial90"] - g["ring-shell.axial270"]) / 2.0  # R rx
    w_ry = (g["ring-shell.axial180"] - g["ring-shell.axial0"]) / 2.0  # R ry
    thrust = float(w_z @ x_s)
    if not thrust != 0.0:
        raise InputError("the roller bearing needs a mean thrust through the bearing", key="ring.bearing_model")
    s = -1.0 if thrust < 0 else 1.0  # the thrust row is compressed by s (z_ring - z_shell) > 0
    rows = np.array([g["ring-shell.x"], g["ring-shell.y"], s * w_z, s * w_rx, s * w_ry])
    K_links = sum(mats.k[i] * np.outer(mats.G[i], mats.G[i]) for i in range(len(names))
                  if names[i].startswith("ring-shell."))
    pinv = np.linalg.pinv(rows.T)  # rows^T klin rows = K_links
    klin = pinv @ K_links @ pinv.T
    klin = 0.5 * (klin + klin.T)
    if not np.allclose(rows.T @ klin @ rows, K_links, rtol=1e-9, atol=1e-9 * np.abs(K_links).max()):
        raise InputError("the ring-shell links are not a stiffness on the five bearing coordinates",
                         key="ring.bearing_model")
    k_n = roller_constant_si(rollers.roller_length, rollers.roller_diameter, rollers.exponent)
    bearing = RollerBearing(
        rows=np.ascontiguousarray(rows), preload=np.zeros(NB), klin=klin, k_n=k_n, exponent=rollers.exponent,
        radial_azimuths=2 * math.pi * np.arange(rollers.radial_rollers) / rollers.radial_rollers,
        axial_azimuths=2 * math.pi * np.arange(rollers.axial_rollers) / rollers.axial_rollers,
        contact_angle=math.radians(rollers.contact_angle_deg), radius=radius, axial_sign=s)
    static = klin @ (rows @ x_s)
    target = static + np.array([0.0, -tbm.derived.bearing_radial_load, 0.0, 0.0, 0.0])
    start = rollers.exponent * np.linalg.solve(klin, target)
    preload = bearing.solve_preload(target, start)
    return dataclasses.replace(bearing, preload=preload)
