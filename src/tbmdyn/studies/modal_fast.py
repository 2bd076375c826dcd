"""The fast path of modal-only sweeps: a case's natural frequencies without a full rebuild.

A sweep whose metrics are all ``freq:`` needs, per case, only the eigenvalues of ``(K, M)``. The
general path (:func:`tbmdyn.studies.cases.case_machine` then :func:`tbmdyn.api.modal`) validates
the whole machine again, builds every link's deflection vector, the damping matrices, the damped
complex modes and the Campbell table: ~30 times the cost of the one ``eigh``. Here:

* :func:`apply_case` applies a case's ``PATH=VALUE`` overrides to the validated base machine by
  assignment on copies of the sections on the path (pydantic validates the assigned field and
  re-runs the validators of every section on the way and of the machine); the other sections
  stay the base's objects. Any failure (an absent optional table on the path, a value pydantic
  refuses) returns None and the caller takes the general path, which raises the error it always
  raised.
* :class:`ModalFastPath` keeps the base model's bodies, links, mass blocks, link matrix ``G``,
  stiffnesses ``k`` and rigid structure, and, for each builder group of
  :data:`~tbmdyn.model.tbm.BODY_GROUPS` and :data:`~tbmdyn.model.tbm.LINK_GROUPS`, which machine
  values (and derived quantities) it reads (recorded once by building the base through a proxy;
  the builders are pure functions of what they read, branches included) and which of the base's
  bodies or links it makes. For a case, each read value is compared with the base's once (the
  paths of a section that is still the base's object skipped), and only the groups that read a
  changed value are rebuilt: a mesh-stiffness case rebuilds the 8 mesh links, a center-mass case
  the center body; a group already built for the same values (a grid repeats each value in many
  cases) is reused. Of the rebuilt objects, only what differs is recomputed: the mass block of a
  body whose mass or inertia changed, the ``k`` of a link whose stiffness changed, the ``G`` row
  of a link whose geometry changed (or that touches a body that moved), the rigid structure only
  when ``G`` changed. ``K = G^T diag(k) G`` is then formed the way
  :meth:`tbmdyn.model.Model.assemble` forms it (a 67 x 64 product, ~30 us: an update by the
  changed rows alone would save at most that and round differently) and solved by the same
  generalized ``eigh`` as :func:`tbmdyn.analysis.modal.modal_analysis`, with its rigid flags and
  frequency formula, so the frequencies are bitwise those of the general path. A case whose
  bodies or links differ in number, names or kinds, or whose main bearing is linearized from the
  loads (``ring.bearing_rollers``), returns None: general path.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
from pydantic import BaseModel

from tbmdyn import api
from tbmdyn.analysis.modal import ModalResult
from tbmdyn.machine.derived import derive
from tbmdyn.machine.loader import parse_override, validate_machine
from tbmdyn.machine.schema import Machine
from tbmdyn.model.rigid import rigid_flags, rigid_structure
from tbmdyn.model.system import Body, Link, Model
from tbmdyn.model.tbm import BODY_GROUPS, LINK_GROUPS

__all__ = ["STRUCTURE_SECTIONS", "ModalFastPath", "apply_case", "fast_frequencies", "fast_path_for"]

STRUCTURE_SECTIONS = ("cutterhead", "ring", "shell", "drive", "propulsion", "operation")
"""The machine sections the bodies and links are built from (with their derived quantities):
a case that changes none of them has the base machine's M and K."""

_DAMPING_FIELDS = frozenset({"name", "k", "c", "ratio", "group"})
"""Link fields that do not enter its deflection vector ``g``."""


def apply_case(base: Machine, overrides: Sequence[str]) -> Machine | None:
    """``base`` with ``PATH=VALUE`` overrides, validating only what they change; None if this
    cannot be done by assignment (then use :func:`tbmdyn.studies.cases.case_machine`).

    Examples
    --------
    >>> import tbmdyn
    >>> base = tbmdyn.load_machine()
    >>> case = apply_case(base, ["drive.mesh_stiffness=2e9", "operation.speed_rpm=4"])
    >>> case.drive.mesh_stiffness, case.operation.speed_rpm, case.ring is base.ring
    (2000000000.0, 4.0, True)
    >>> apply_case(base, ["drive.mesh_stiffness=-1"]) is None  # refused: the general path says why
    True
    """
    machine = base
    try:
        for text in overrides:
            key, value = _parse(text)
            parts = key.split(".")
            chain: list[BaseModel] = [machine]
            for part in parts[:-1]:
                child = getattr(chain[-1], part, None)
                if not isinstance(child, BaseModel) or part not in type(chain[-1]).model_fields:
                    return None
                chain.append(child)
            if parts[-1] not in type(chain[-1]).model_fields:
                return None
            new: Any = value
            for node, part in zip(reversed(chain), reversed(parts), strict=True):
                copy = node.model_copy()
                setattr(copy, part, new)  # validate_assignment: the field and the section's validators
                new = copy
            machine = new
    except Exception:  # refused values, unknown keys: the general path raises the proper error
        return None
    return machine


_PARSED: dict[str, tuple[str, Any]] = {}
"""Overrides already read (a grid repeats each value in many cases); scalars only, since a list
value is mutable."""


def _parse(text: str) -> tuple[str, Any]:
    """:func:`~tbmdyn.machine.loader.parse_override`, remembered for scalar values."""
    got = _PARSED.get(text)
    if got is None:
        got = parse_override(text)
        if isinstance(got[1], (str, int, float, bool)):
            if len(_PARSED) >= 10_000:
                _PARSED.clear()
            _PARSED[text] = got
    return got


class _Reads:
    """Records the attribute paths read through it (``drive.mesh_stiffness``, ``d.ring_inertia_z``)."""

    def __init__(self, obj: Any, prefix: str, log: set[str]):
        self._obj, self._prefix, self._log = obj, prefix, log

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._obj, name)
        path = self._prefix + name
        if isinstance(value, BaseModel):
            return _Reads(value, path + ".", self._log)
        self._log.add(path)
        return value


def _reads(build: Any, machine: Machine, d: Any) -> frozenset[str]:
    """The machine paths (and ``d.`` derived fields) ``build(machine, d)`` reads: the output is a
    function of these alone (the builders are pure), so equal values give an equal output."""
    log: set[str] = set()
    build(_Reads(machine, "", log), _Reads(d, "d.", log))
    return frozenset(log)


def _value(machine: Machine, d: Any, path: str) -> Any:
    obj: Any = d if path.startswith("d.") else machine
    for part in path.removeprefix("d.").split("."):
        obj = getattr(obj, part)
    return obj


_MEMO_SIZE = 4096
"""Built groups and mass blocks kept per fast path (then forgotten all at once)."""


def _hashable(value: Any) -> Any:
    """``value`` as a dictionary key: lists (azimuth lists) as tuples, with their type kept apart."""
    return ("list", tuple(_hashable(v) for v in value)) if isinstance(value, list) else value


def _kinds(body: Body) -> tuple[tuple[str, str], ...]:
    return tuple((d.name, d.kind) for d in body.dofs)


_GEOMETRY_FIELDS: dict[type, tuple[str, ...]] = {}


def _geometry(link: Link) -> tuple[Any, ...]:
    names = _GEOMETRY_FIELDS.get(type(link))
    if names is None:
        names = _GEOMETRY_FIELDS[type(link)] = tuple(f.name for f in dataclasses.fields(link)
                                                     if f.name not in _DAMPING_FIELDS)
    return (type(link), *(getattr(link, n) for n in names))


class ModalFastPath:
    """Natural frequencies of variants of one base machine, updating only what a variant changes.

    Parameters
    ----------
    base : Machine
        The validated base machine.

    Examples
    --------
    >>> import numpy as np, tbmdyn
    >>> base = tbmdyn.load_machine()
    >>> fast = ModalFastPath(base)
    >>> case = apply_case(base, ["drive.mesh_stiffness=2e9"])
    >>> slow = tbmdyn.modal(case).modes.frequencies_hz
    >>> bool(np.array_equal(fast.frequencies_hz(case), slow))
    True
    """

    def __init__(self, base: Machine):
        self.base = base
        self.usable = base.ring.bearing_rollers is None
        if not self.usable:
            return
        tbm = api.build(base)
        d = self._d = tbm.derived
        self._bodies: tuple[Body, ...] = tbm.model.bodies
        self._links: tuple[Link, ...] = tbm.model.links
        self._geometry = [_geometry(lk) for lk in self._links]
        self._dofs = tbm.matrices.dofs
        self._link_names = tbm.matrices.link_names
        self._link_groups = tbm.matrices.link_groups
        self._slices = {b.name: tbm.model.slice_of(b.name) for b in self._bodies}
        self._M = tbm.matrices.M
        self._G = tbm.matrices.G
        self._k = tbm.matrices.k
        self._structure = rigid_structure(self._G)
        body_index = {b.name: i for i, b in enumerate(self._bodies)}
        link_index = {lk.name: i for i, lk in enumerate(self._links)}
        self._touching: dict[str, list[int]] = {b.name: [] for b in self._bodies}
        for i, lk in enumerate(self._links):
            for end in {getattr(lk, "a", None), getattr(lk, "b", None)} - {None}:
                self._touching[end].append(i)
        # per group: (builder, the paths it reads, the indices of its outputs in the base model)
        self._body_groups = [(build, _reads(build, base, d), [body_index[b.name] for b in build(base, d)])
                             for build in BODY_GROUPS]
        self._link_groups_built = [
            (build, _reads(lambda m, dd, build=build: build(m, dd, None), base, d),
             [link_index[lk.name] for lk in build(base, d, None)])
            for build in LINK_GROUPS]
        self._memo: dict[Any, list[Any]] = {}
        self._blocks: dict[Any, np.ndarray] = {}
        self._paths_by_section: dict[str, list[tuple[str, Any]]] = {}
        for path in sorted(set().union(*(r for _, r, _ in self._body_groups + self._link_groups_built))):
            self._paths_by_section.setdefault(path.partition(".")[0], []).append((path, _value(base, d, path)))
        covered = (sorted(i for *_, idx in self._body_groups for i in idx) == list(range(len(self._bodies)))
                   and sorted(i for *_, idx in self._link_groups_built for i in idx) == list(range(len(self._links))))
        if not covered:  # the groups do not make up the model: every case takes the general path
            self.usable = False
            return
        freqs = self._solve(self._M, self._G, tbm.matrices.k, self._structure)
        if freqs is None:  # not finite: every case takes the general path, which says why
            self.usable = False
            return
        self._freqs = freqs

    def _solve(self, M: np.ndarray, G: np.ndarray, k: np.ndarray, structure: Any) -> np.ndarray | None:
        """The frequencies of (K, M) with ``K = G^T diag(k) G`` formed as :meth:`Model.assemble`
        forms it, by the generalized ``eigh`` :func:`~tbmdyn.analysis.modal.modal_analysis` calls
        and its rigid flags and frequency formula (:class:`ModalResult`): bitwise its numbers; the
        mode shapes' sign convention, which the frequencies do not need, is skipped."""
        K = G.T @ (k[:, None] * G)
        K = 0.5 * (K + K.T)
        if not np.isfinite(K).all() or not np.isfinite(M).all():
            return None  # the general path raises its error
        w2, phi = sla.eigh(K, M, check_finite=False)  # the same LAPACK call; the inputs are finite
        rigid = rigid_flags(w2, G, structure=structure)
        modes = ModalResult(dofs=self._dofs, eigenvalues=w2, shapes=phi, rigid=rigid, mass=M)
        return np.asarray(modes.frequencies_hz)

    def frequencies_hz(self, machine: Machine) -> np.ndarray | None:
        """The natural frequencies (Hz, ascending, rigid modes 0) of ``machine``, a variant of the
        base; equal to ``tbmdyn.modal(machine).modes.frequencies_hz``. None: this variant needs
        the general path (other bodies or links, a bearing linearized from the loads)."""
        if not self.usable or machine.ring.bearing_rollers is not None:
            return None
        if all(getattr(machine, s) is getattr(self.base, s) for s in STRUCTURE_SECTIONS):
            return self._freqs.copy()
        d = derive(machine)
        changed = self._changed(machine, d)
        new_bodies: dict[int, Body] = {}
        for build, reads, index in self._body_groups:
            if not reads.isdisjoint(changed):
                built = self._built(build, reads, machine, d)
                if len(built) != len(index):
                    return None
                new_bodies.update(zip(index, built, strict=True))
        new_links: dict[int, Link] = {}
        for build, reads, index in self._link_groups_built:
            if not reads.isdisjoint(changed):
                built = self._built(build, reads, machine, d, None)
                if len(built) != len(index):
                    return None
                new_links.update(zip(index, built, strict=True))
        if not new_bodies and not new_links:
            return self._freqs.copy()
        M, moved = self._M, set()
        for i, b in new_bodies.items():
            b0 = self._bodies[i]
            if b == b0:
                continue
            if b.name != b0.name or (b.dofs != b0.dofs and _kinds(b) != _kinds(b0)):
                return None  # other bodies: the general path
            if b.position != b0.position or b.dofs != b0.dofs:  # moved, or its DOFs turned
                moved.add(b.name)
            if (b.mass, b.inertia, b.extra_mass, b.dofs) != (b0.mass, b0.inertia, b0.extra_mass, b0.dofs):
                if M is self._M:
                    M = M.copy()
                s = self._slices[b.name]
                key = (b.name, b.mass, b.inertia, b.extra_mass, b.dofs)
                block = self._blocks.get(key)
                if block is None:
                    block = self._blocks[key] = b.mass_block()
                    if len(self._blocks) > _MEMO_SIZE:
                        self._blocks.clear()
                M[s, s] = block
        k = self._k
        rows = set()
        for i, lk in new_links.items():
            if lk.name != self._link_names[i]:
                return None
            if _geometry(lk) != self._geometry[i]:
                rows.add(i)
            if lk.k != k[i]:
                if k is self._k:
                    k = k.copy()
                k[i] = lk.k
        for name in moved:
            rows.update(self._touching[name])
        G, structure = self._G, self._structure
        if rows:
            bodies = [new_bodies.get(i, b) for i, b in enumerate(self._bodies)]
            links = [new_links.get(i, lk) for i, lk in enumerate(self._links)]
            model = Model(bodies, links)
            G = G.copy()
            for i in sorted(rows):
                G[i] = links[i].gvector(model)
            if not np.array_equal(G, self._G):
                structure = rigid_structure(G)
        if M is self._M and G is self._G and k is self._k:
            return self._freqs.copy()
        return self._solve(M, G, k, structure)

    def same_structure(self, machine: Machine, d: Any) -> bool:
        """Whether ``machine`` (with its derived quantities ``d``) is built into the base's bodies
        and links: no value that a body or link builder reads differs from the base's, and no main
        bearing is linearized from the loads. Then its mass and stiffness matrices and link
        geometry are the base's (with the base's ``damping`` section, its damping too)."""
        if not self.usable or machine.ring.bearing_rollers is not None:
            return False
        if all(getattr(machine, s) is getattr(self.base, s) for s in STRUCTURE_SECTIONS):
            return True
        return not self._changed(machine, d)

    def _built(self, build: Any, reads: frozenset[str], machine: Machine, d: Any, *extra: Any) -> list[Any]:
        """``build(machine, d, *extra)``, remembered by the values it reads (a grid repeats each
        value in many cases; the builders are pure functions of these values)."""
        values = tuple(_hashable(_value(machine, d, p)) for p in sorted(reads))
        key = (build, values)
        try:
            got = self._memo.get(key)
        except TypeError:  # a value that cannot be a key: build every time
            return build(machine, d, *extra)
        if got is None:
            got = self._memo[key] = build(machine, d, *extra)
            if len(self._memo) > _MEMO_SIZE:
                self._memo.clear()
        return got

    def _changed(self, machine: Machine, d: Any) -> set[str]:
        """The paths read by some builder whose value in ``machine`` (and ``d``) is not the base's;
        each path compared once, the paths of a section that is the base's object skipped."""
        changed = set()
        for section, paths in self._paths_by_section.items():
            if section != "d" and getattr(machine, section) is getattr(self.base, section):
                continue
            changed.update(p for p, base_value in paths if _value(machine, d, p) != base_value)
        return changed


_CACHE: list[tuple[dict[str, Any], str, ModalFastPath]] = []
"""The last base (its data, their JSON, its fast path): a sweep's cases share one base."""


def fast_path_for(base: dict[str, Any]) -> ModalFastPath:
    """The :class:`ModalFastPath` of a base machine given as its
    :func:`~tbmdyn.machine.loader.machine_data`, kept for the next case of the same base (the same
    object, or equal data: a worker receives a copy with every task)."""
    if _CACHE and _CACHE[0][0] is base:
        return _CACHE[0][2]
    key = json.dumps(base, sort_keys=True, default=str)
    same = bool(_CACHE) and _CACHE[0][1] == key
    fast = _CACHE[0][2] if same else ModalFastPath(validate_machine(copy.deepcopy(base)))
    _CACHE[:] = [(base, key, fast)]
    return fast


def fast_frequencies(base: dict[str, Any], overrides: Sequence[str]) -> np.ndarray | None:
    """The natural frequencies (Hz) of the base machine with a case's overrides by the fast
    path; None when the case needs the general path (which also reports its errors)."""
    fast = fast_path_for(base)
    if not fast.usable:
        return None
    machine = apply_case(fast.base, overrides)
    return None if machine is None else fast.frequencies_hz(machine)
