"""What a simulation's set-up derives from a model's matrices, kept while those matrices live.

The cases of a sweep that keep the base's bodies, links and damping (another speed, load seed or
geology) run on the base's compiled model: one :class:`~tbmdyn.model.system.Matrices` object
shared by all (:mod:`tbmdyn.studies.case_models`). Their time-domain C and K with the motors'
speed loops (:func:`tbmdyn.analysis.response.controlled_matrices`: with modal damping an ``eigh``
of the system, about 2 ms for the default machine) depend only on those matrices, the damping
model and the loops' gains, so :data:`CONTROLLED` keeps them per matrices object (weakly: they
go with it) and per those values. A compiled model's matrices are not changed after the build
(every module treats them as read-only), which is what makes the object's identity a key.
"""

from __future__ import annotations

import os
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any

__all__ = ["CONTROLLED", "PER_OBJECT", "PerObjectCache"]

PER_OBJECT = 4
"""Values kept per object (least recently used dropped first)."""


class PerObjectCache:
    """Values computed from an object, kept while the object lives, up to ``per_object`` keys each.

    :meth:`get` gives ``make()`` of ``(owner, key)`` once and the same value after, as long as
    ``owner`` (held weakly: it must support weak references) is alive. Thread-safe: two threads
    asking at once may both compute it; the value kept is the first.
    """

    def __init__(self, per_object: int = PER_OBJECT):
        self.per_object = int(per_object)
        self._owners: dict[int, tuple[weakref.ref, OrderedDict[Hashable, Any]]] = {}
        self._lock = threading.Lock()
        self.hits = 0
        """Values given from the cache so far."""

    def __len__(self) -> int:
        """Objects with values kept now."""
        return len(self._owners)

    def _forget(self, ident: int, ref: weakref.ref) -> None:
        with self._lock:
            entry = self._owners.get(ident)
            if entry is not None and entry[0] is ref:
                del self._owners[ident]

    def _values(self, owner: object) -> OrderedDict[Hashable, Any]:
        ident = id(owner)
        entry = self._owners.get(ident)
        if entry is None or entry[0]() is not owner:
            ref = weakref.ref(owner, lambda r, i=ident: self._forget(i, r))
            entry = self._owners[ident] = (ref, OrderedDict())
        return entry[1]

    def get(self, owner: object, key: Hashable, make: Callable[[], Any]) -> Any:
        """The value of ``(owner, key)``: kept, else ``make()`` (then kept)."""
        with self._lock:
            values = self._values(owner)
            if key in values:
                values.move_to_end(key)
                self.hits += 1
                return values[key]
        value = make()
        with self._lock:
            values = self._values(owner)
            value = values.setdefault(key, value)
            values.move_to_end(key)
            while len(values) > self.per_object:
                values.popitem(last=False)
        return value

    def renew_lock(self) -> None:
        """A new lock (in a forked child: another thread of the parent may have held the old one)."""
        self._lock = threading.Lock()

    def clear(self) -> None:
        """Drop every value (and reset :attr:`hits`)."""
        with self._lock:
            self._owners.clear()
            self.hits = 0


CONTROLLED = PerObjectCache()
"""The time-domain ``(C, K)`` with the speed loops, per model matrices, damping model and loop gains
(:func:`tbmdyn.analysis.response.controlled_matrices`), as read-only arrays."""
os.register_at_fork(after_in_child=CONTROLLED.renew_lock)
