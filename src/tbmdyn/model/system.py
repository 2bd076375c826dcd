"""The general layer: rigid bodies with labelled DOFs, links with a linear deflection, assembly.

Every body is rigid with a reference point ``c`` (its centre of mass); the displacement of a
point ``p`` of the body is ``u(p) = t + theta x (p - c)``, where ``t`` and ``theta`` collect the
body's translational and rotational DOFs along their direction vectors (DOFs the body lacks are
zero). Every link is a spring and dashpot on a scalar deflection ``delta = g^T q`` and contributes
``k g g^T`` to K and ``c g g^T`` to C (docs/model.md §3). Nothing here knows about TBMs: a different
drive train is modelled with the same classes.

Units: SI (m, kg, kg*m^2, N/m, N*m/rad, N*s/m). Labels are ``"body.dof"``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from tbmdyn.model.labels import dof_label
from tbmdyn.model.rigid import rigid_flags

Kind = Literal["translation", "rotation"]

_GLOBAL = {
    "x": ("translation", (1.0, 0.0, 0.0)),
    "y": ("translation", (0.0, 1.0, 0.0)),
    "z": ("translation", (0.0, 0.0, 1.0)),
    "rx": ("rotation", (1.0, 0.0, 0.0)),
    "ry": ("rotation", (0.0, 1.0, 0.0)),
    "rz": ("rotation", (0.0, 0.0, 1.0)),
}


def radial(azimuth: float) -> np.ndarray:
    """Unit radial vector e_r at ``azimuth`` (rad, from +X towards +Y)."""
    return np.array([math.cos(azimuth), math.sin(azimuth), 0.0])


def tangential(azimuth: float) -> np.ndarray:
    """Unit tangential vector e_t = z x e_r at ``azimuth`` (rad)."""
    return np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])


@dataclass(frozen=True)
class Dof:
    """One degree of freedom: a translation along, or a rotation about, a unit ``direction``."""

    name: str
    kind: Kind
    direction: tuple[float, float, float]


@dataclass(frozen=True)
class Body:
    """A rigid body: its DOFs, mass, principal inertias (about global axes at ``position``)."""

    name: str
    dofs: tuple[Dof, ...]
    mass: float = 0.0
    inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    extra_mass: tuple[float, ...] = ()
    """Optional added diagonal mass (or inertia) per DOF, e.g. a body's own rotational inertia
    referred to a translation it turns with; empty: none."""
    massless: bool = False
    """True: the body may have zero mass or inertia (a massless node, condensed statically by
    :func:`tbmdyn.model.constraints.reduce`); False: every DOF needs mass or inertia."""

    def __post_init__(self) -> None:
        if "." in self.name or not self.name:
            raise ValueError(f"body name {self.name!r} must be non-empty and contain no '.'")
        names = [d.name for d in self.dofs]
        if len(set(names)) != len(names):
            raise ValueError(f"body {self.name!r} has repeated DOF names {names}")
        if self.extra_mass and (len(self.extra_mass) != len(self.dofs) or min(self.extra_mass) < 0):
            raise ValueError(f"body {self.name!r}: extra_mass needs one value >= 0 per DOF")
        for d in self.dofs:
            if not math.isclose(math.hypot(*d.direction), 1.0, rel_tol=1e-12):
                raise ValueError(f"{self.name}.{d.name}: direction must be a unit vector")
            if self.massless:
                if self.mass < 0 or min(self.inertia) < 0:
                    raise ValueError(f"{self.name}: mass and inertia must be >= 0")
                continue
            if d.kind == "translation" and not self.mass > 0:
                raise ValueError(f"{self.name}.{d.name}: a translational DOF needs mass > 0")
            if d.kind == "rotation" and not sum(i * v * v for i, v in zip(self.inertia, d.direction, strict=True)) > 0:
                raise ValueError(f"{self.name}.{d.name}: a rotational DOF needs inertia > 0 about it")

    @classmethod
    def rigid(cls, name: str, mass: float = 0.0, inertia: Sequence[float] = (0.0, 0.0, 0.0),
              dofs: Iterable[str] = ("x", "y", "z", "rx", "ry", "rz"),
              position: Sequence[float] = (0.0, 0.0, 0.0), massless: bool = False) -> Body:
        """A body with DOFs along the global axes, chosen from ``x y z rx ry rz``."""
        made = []
        for d in dofs:
            if d not in _GLOBAL:
                raise ValueError(f"{name}: unknown global DOF {d!r} (use x, y, z, rx, ry, rz)")
            kind, direction = _GLOBAL[d]
            made.append(Dof(d, kind, direction))  # type: ignore[arg-type]
        return cls(name, tuple(made), float(mass), tuple(float(i) for i in inertia),
                   tuple(float(p) for p in position), massless=massless)

    @classmethod
    def polar(cls, name: str, azimuth: float, radius: float, mass: float = 0.0,
              dofs: Mapping[str, str] | None = None, spin_inertia: float = 0.0) -> Body:
        """A body at ``radius`` and ``azimuth`` (rad) with local DOFs.

        ``dofs`` maps each DOF name to ``tangential``, ``radial``, ``axial`` or ``spin`` (rotation
        about a Z axis through the body's own centre).
        """
        dofs = dofs or {"t": "tangential", "r": "radial", "z": "axial"}
        c, s = math.cos(azimuth), math.sin(azimuth)  # the values of radial() and tangential()
        directions = {"tangential": (-s, c, 0.0), "radial": (c, s, 0.0), "axial": (0.0, 0.0, 1.0)}
        made = []
        for dof_name, what in dofs.items():
            if what == "spin":
                made.append(Dof(dof_name, "rotation", (0.0, 0.0, 1.0)))
            elif what in directions:
                made.append(Dof(dof_name, "translation", directions[what]))
            else:
                raise ValueError(f"{name}.{dof_name}: unknown local direction {what!r}")
        position = (radius * c, radius * s, radius * 0.0)
        return cls(name, tuple(made), float(mass), (0.0, 0.0, float(spin_inertia)), position)

    def mass_block(self) -> np.ndarray:
        """The body's mass matrix over its own DOFs."""
        n = len(self.dofs)
        m = np.zeros((n, n))
        inertia = np.diag(self.inertia)
        for i, a in enumerate(self.dofs):
            for j, b in enumerate(self.dofs):
                if a.kind == b.kind == "translation":
                    m[i, j] = self.mass * float(np.dot(a.direction, b.direction))
                elif a.kind == b.kind == "rotation":
                    m[i, j] = float(np.asarray(a.direction) @ inertia @ np.asarray(b.direction))
        for i, extra in enumerate(self.extra_mass):
            m[i, i] += extra
        return m

    def point_jacobian(self, point: Sequence[float]) -> np.ndarray:
        """3 x ndof matrix mapping the body's DOFs to the displacement of ``point``."""
        rx, ry, rz = (float(p) - float(c) for p, c in zip(point, self.position, strict=True))
        cols = []
        for d in self.dofs:
            x, y, z = (float(v) for v in d.direction)
            # direction x arm, written out: the floats np.cross gives, without its per-call overhead
            cols.append((x, y, z) if d.kind == "translation" else (y * rz - z * ry, z * rx - x * rz, x * ry - y * rx))
        return np.array(cols, float).T.reshape(3, len(self.dofs))

    def rotation_jacobian(self) -> np.ndarray:
        """3 x ndof matrix mapping the body's DOFs to its small rotation vector."""
        cols = [np.asarray(d.direction) if d.kind == "rotation" else np.zeros(3) for d in self.dofs]
        return np.array(cols).T.reshape(3, len(self.dofs))


Group = str
"""A link's damping group: ``structural``, ``mesh``, ``shaft``, or any user label."""


@dataclass(frozen=True)
class Link:
    """A spring (and dashpot) on a deflection linear in the DOFs.

    Subclasses say how the deflection is formed. Damping is either an explicit coefficient
    ``c`` or a ratio ``ratio`` with ``c = 2 ratio sqrt(m_e k)``, ``m_e = 1 / (g^T M^-1 g)``
    (docs/model.md §6, Eqs. 17, 21, 22). With neither, the model's ratio for the link's ``group``
    applies.
    """

    name: str
    k: float
    group: Group = "structural"
    ratio: float | None = None
    c: float | None = None

    def __post_init__(self) -> None:
        if not (self.k > 0 and math.isfinite(self.k)):
            raise ValueError(f"link {self.name!r}: stiffness must be positive and finite, got {self.k}")
        if self.c is not None and self.c < 0:
            raise ValueError(f"link {self.name!r}: damping coefficient must be >= 0")

    def gvector(self, model: Model) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


def _check_unit(link: str, what: str, vector: Sequence[float]) -> None:
    if not math.isclose(math.hypot(*vector), 1.0, rel_tol=1e-9):
        raise ValueError(f"link {link!r}: {what} must be a unit vector, got {tuple(vector)}")


@dataclass(frozen=True)
class Spring(Link):
    """Translational spring at ``point`` along unit ``direction``: ``delta = n.(u_b(p) - u_a(p))``.

    ``a`` or ``b`` may be ``None`` for ground.
    """

    a: str | None = None
    b: str | None = None
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_unit(self.name, "direction", self.direction)

    def gvector(self, model: Model) -> np.ndarray:
        n = np.asarray(self.direction, float)
        g = np.zeros(model.ndof)
        for body_name, sign in ((self.b, 1.0), (self.a, -1.0)):
            if body_name is None:
                continue
            body = model.body(body_name)
            g[model.slice_of(body_name)] += sign * (body.point_jacobian(self.point).T @ n)
        return g


@dataclass(frozen=True)
class TorsionSpring(Link):
    """Torsional spring about unit ``axis``: ``delta = axis.(theta_b - theta_a)``."""

    a: str | None = None
    b: str | None = None
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_unit(self.name, "axis", self.axis)

    def gvector(self, model: Model) -> np.ndarray:
        n = np.asarray(self.axis, float)
        g = np.zeros(model.ndof)
        for body_name, sign in ((self.b, 1.0), (self.a, -1.0)):
            if body_name is not None:
                body = model.body(body_name)
                g[model.slice_of(body_name)] += sign * (body.rotation_jacobian().T @ n)
        return g


@dataclass(frozen=True)
class LinearLink(Link):
    """A link whose deflection is given directly: ``delta = sum(coef * q[label])``."""

    terms: Mapping[str, float] = field(default_factory=dict)

    def gvector(self, model: Model) -> np.ndarray:
        g = np.zeros(model.ndof)
        for label, coef in self.terms.items():
            g[model.index(label)] += coef
        return g


@dataclass(frozen=True)
class Matrices:
    """Assembled M, C, K with DOF labels and each link's deflection vector.

    ``G[l]`` is link ``l``'s ``g`` (``delta_l = G[l] @ q``); ``k[l]`` and ``c[l]`` its coefficients,
    so that ``K = G.T @ diag(k) @ G`` and, for link damping, ``C = G.T @ diag(c) @ G``.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    dofs: tuple[str, ...]
    G: np.ndarray
    k: np.ndarray
    c: np.ndarray
    link_names: tuple[str, ...]
    link_groups: tuple[str, ...]
    ratio: np.ndarray | None = None
    """Each link's damping ratio (0 for a link with an explicit ``c``); None: not recorded."""

    @property
    def ndof(self) -> int:
        return len(self.dofs)

    def index(self, label: str) -> int:
        """Position of DOF ``label`` in the matrices."""
        try:
            return self.dofs.index(label)
        except ValueError:
            raise KeyError(f"no DOF {label!r}") from None


class Model:
    """Bodies plus an explicit connection list; assembles M, C, K.

    ``damping_ratios`` maps a link group to the ratio of its links that give neither ``c`` nor
    ``ratio`` (a group not listed: undamped); naming a group no link belongs to is an error.
    """

    def __init__(self, bodies: Sequence[Body], links: Sequence[Link],
                 damping_ratios: Mapping[str, float] | None = None):
        names = [b.name for b in bodies]
        if len(set(names)) != len(names):
            raise ValueError("body names must be unique")
        link_names = [lk.name for lk in links]
        if len(set(link_names)) != len(link_names):
            raise ValueError("link names must be unique")
        self.bodies = tuple(bodies)
        self.links = tuple(links)
        self.damping_ratios = dict(damping_ratios or {})
        groups = sorted({lk.group for lk in self.links})
        unknown = sorted(set(self.damping_ratios) - set(groups))
        if unknown:
            raise ValueError(f"damping ratio for group {unknown[0]!r}, which no link belongs to "
                             f"(the links' groups: {', '.join(groups) or 'none'})")
        self._bodies = {b.name: b for b in bodies}
        self._slices: dict[str, slice] = {}
        start = 0
        for b in bodies:
            self._slices[b.name] = slice(start, start + len(b.dofs))
            start += len(b.dofs)
        self.dofs = tuple(dof_label(b.name, d.name) for b in bodies for d in b.dofs)
        self._index = {label: i for i, label in enumerate(self.dofs)}

    @property
    def ndof(self) -> int:
        return len(self.dofs)

    def body(self, name: str) -> Body:
        try:
            return self._bodies[name]
        except KeyError:
            raise KeyError(f"no body {name!r}") from None

    def slice_of(self, name: str) -> slice:
        self.body(name)
        return self._slices[name]

    def index(self, label: str) -> int:
        try:
            return self._index[label]
        except KeyError:
            raise KeyError(f"no DOF {label!r}") from None

    def mass_matrix(self) -> np.ndarray:
        m = np.zeros((self.ndof, self.ndof))
        for b in self.bodies:
            s = self._slices[b.name]
            m[s, s] = b.mass_block()
        return m

    def link_matrix(self) -> np.ndarray:
        """Rows: each link's deflection vector g."""
        if not self.links:
            return np.zeros((0, self.ndof))
        return np.array([lk.gvector(self) for lk in self.links])

    def link_ratios(self) -> np.ndarray:
        """Each link's damping ratio: its own ``ratio``, else its group's (0 with an explicit ``c``)."""
        return np.array([0.0 if lk.c is not None else
                         (lk.ratio if lk.ratio is not None else self.damping_ratios.get(lk.group, 0.0))
                         for lk in self.links], float)

    def damping_coefficients(self, G: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Each link's dashpot: explicit ``c``, or ``2 xi sqrt(m_e k)`` with ``m_e = 1/(g^T M^-1 g)``."""
        needs_flex = any(lk.c is None and (lk.ratio if lk.ratio is not None else
                                           self.damping_ratios.get(lk.group, 0.0)) for lk in self.links)
        minv_g = np.linalg.solve(M, G.T) if len(G) and needs_flex else np.zeros((self.ndof, len(G)))
        out = np.zeros(len(self.links))
        for i, lk in enumerate(self.links):
            if lk.c is not None:
                out[i] = lk.c
                continue
            ratio = lk.ratio if lk.ratio is not None else self.damping_ratios.get(lk.group, 0.0)
            if not ratio:
                continue
            flex = float(G[i] @ minv_g[:, i])
            if flex <= 0:
                raise ValueError(f"link {lk.name!r} deflection touches no DOF")
            out[i] = 2.0 * ratio * math.sqrt(lk.k / flex)
        return out

    def assemble(self) -> Matrices:
        """Dense M, C, K (symmetric) and the link table."""
        M = self.mass_matrix()
        G = self.link_matrix()
        k = np.array([lk.k for lk in self.links], float)
        c = self.damping_coefficients(G, M)
        K = G.T @ (k[:, None] * G)
        C = G.T @ (c[:, None] * G)
        return Matrices(M=M, C=0.5 * (C + C.T), K=0.5 * (K + K.T), dofs=self.dofs, G=G, k=k, c=c,
                        link_names=tuple(lk.name for lk in self.links),
                        link_groups=tuple(lk.group for lk in self.links), ratio=self.link_ratios())


def rayleigh_coefficients(ratio: float, f1_hz: float, f2_hz: float) -> tuple[float, float]:
    """(alpha, beta) of ``C = alpha M + beta K`` giving ``ratio`` at ``f1_hz`` and ``f2_hz``."""
    w1, w2 = 2 * math.pi * f1_hz, 2 * math.pi * f2_hz
    return 2 * ratio * w1 * w2 / (w1 + w2), 2 * ratio / (w1 + w2)


RIGID_TOLERANCE = 1e-9
"""Former rule ``w^2 <= RIGID_TOLERANCE * max(w^2)``, kept for callers; rigid modes now come from
the null space of the link matrix (:func:`tbmdyn.model.rigid.rigid_flags`, docs/model.md §10)."""


@dataclass(frozen=True)
class StrainEnergyDamping:
    """Modal damping by the modal strain energy method (docs/model.md §6).

    ``C = M Phi diag(2 xi_r w_r) Phi^T M`` over the mass-normalized undamped modes ``Phi`` of
    (K, M); ``ratios[r]`` is mode r's damping ratio (0 for rigid modes), ``omega`` its circular
    frequency (rad/s; 0 for rigid modes).
    """

    C: np.ndarray
    ratios: np.ndarray
    omega: np.ndarray
    shapes: np.ndarray
    rigid: np.ndarray


def strain_energy_damping(M: np.ndarray, K: np.ndarray, G: np.ndarray, k: np.ndarray,
                          ratio: np.ndarray, c: np.ndarray | None = None) -> StrainEnergyDamping:
    """Modal strain energy damping of the system ``K = G^T diag(k) G`` with mass ``M``.

    Each elastic mode r gets ``xi_r = sum_l ratio_l U_lr / sum_l U_lr + sum_l c_l (g_l.phi_r)^2 / (2 w_r)``
    with ``U_lr = k_l (g_l.phi_r)^2 / 2`` the strain energy of link l: a link with a ratio damps a
    mode by its share of the mode's strain energy, a link with an explicit dashpot ``c_l`` (e.g. a
    speed controller) by the dashpot's modal projection. Rigid modes stay undamped. The result is
    classically damped: its complex eigenvalues give back ``xi_r`` exactly.
    """
    import scipy.linalg as sla

    w2, phi = sla.eigh(K, M)
    rigid = rigid_flags(w2, G)
    omega = np.sqrt(np.where(rigid, 0.0, np.clip(w2, 0.0, None)))
    proj = (G @ phi) ** 2  # (links, modes)
    strain = k[:, None] * proj
    total = strain.sum(axis=0)
    xi = np.zeros(len(w2))
    el = ~rigid
    xi[el] = (ratio @ strain[:, el]) / total[el]
    if c is not None and np.any(c):
        xi[el] += (c @ proj[:, el]) / (2.0 * omega[el])
    Mphi = M @ phi
    C = Mphi @ ((2.0 * xi * omega)[:, None] * Mphi.T)
    return StrainEnergyDamping(C=0.5 * (C + C.T), ratios=xi, omega=omega, shapes=phi, rigid=rigid)
