"""What a simulation's set-up derives from a model's matrices, kept while those matrices live.

The cases of a sweep that keep the base's bodies, links and damping (another speed, load seed or
geology) run on the base's compiled model: one :class:`~tbmdyn.model.system.Matrices` object
shared by all (:mod:`tbmdyn.studies.case_models`). Their time-domain C and K with the motors'
speed loops (:func:`tbmdyn.analysis.response.controlled_matrices`: with modal damping an ``eigh``
of the system, about 2 ms for the default machine) depend only on those matrices, the damping
model and the loops' gains, so :data:`CONTROLLED` keeps them per matrices object (weakly: they
go with it) and per those values. A compiled model's matrices are not changed after the build
(every module treats them as read-only), which is what makes the object's identity a key.

:data:`ROW_BUFFERS` keeps the force-row buffers of a finished run for the next run of the same
shape (the cases of a sweep): their memory is then written again instead of freshly mapped, which
costs a page fault per page (on this project's 2-core VM about as much as the load kernel's
write of the rows). The numbers do not depend on which buffer the rows are written into.
"""

from __future__ import annotations

import os
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterable
from typing import Any

import numpy as np

__all__ = ["BUFFER_BYTES", "CONTROLLED", "PER_OBJECT", "ROW_BUFFERS", "BufferPool", "PerObjectCache"]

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


BUFFER_BYTES = 96 * 1024**2
"""Most bytes of buffers :data:`ROW_BUFFERS` keeps (two chunks of force rows of the default
machine at the default 65536 steps a chunk, with their resultants)."""


class BufferPool:
    """Float arrays handed back after use, handed out again for the same shape.

    :meth:`take` gives a kept array of the shape asked for (its contents are whatever was last
    written: the caller overwrites what it reads) or a new one; :meth:`give` keeps arrays for
    later, the most recently given first, up to ``max_bytes`` in all (the oldest dropped). An
    array is given back only when nothing else refers to its memory any more. Thread-safe.
    """

    def __init__(self, max_bytes: int = BUFFER_BYTES):
        self.max_bytes = int(max_bytes)
        self._kept: list[np.ndarray] = []
        self._lock = threading.Lock()
        self.reused = 0
        """Arrays handed out again so far."""

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays kept now."""
        return sum(a.nbytes for a in self._kept)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays kept now, the most recently given first."""
        with self._lock:
            return tuple(self._kept)

    def take(self, shape: tuple[int, ...]) -> np.ndarray:
        """A float64 C-contiguous array of ``shape``: a kept one, else a new ``np.empty``."""
        shape = tuple(int(d) for d in shape)
        with self._lock:
            for i, a in enumerate(self._kept):
                if a.shape == shape:
                    self.reused += 1
                    return self._kept.pop(i)
        return np.empty(shape)

    def give(self, arrays: Iterable[np.ndarray | None]) -> None:
        """Keep ``arrays`` (None skipped; each must own its memory, as :meth:`take` gives it)."""
        with self._lock:
            for a in arrays:
                if (a is not None and a.base is None and a.dtype == np.float64 and a.flags.c_contiguous
                        and a.nbytes <= self.max_bytes):
                    self._kept.insert(0, a)
            while self._kept and sum(a.nbytes for a in self._kept) > self.max_bytes:
                self._kept.pop()

    def renew_lock(self) -> None:
        """A new lock (in a forked child)."""
        self._lock = threading.Lock()

    def clear(self) -> None:
        """Drop every kept array (and reset :attr:`reused`)."""
        with self._lock:
            self._kept.clear()
            self.reused = 0


ROW_BUFFERS = BufferPool()
"""The process's buffers of force rows (:func:`tbmdyn.analysis.response.simulate_model`), kept
between runs."""
os.register_at_fork(after_in_child=ROW_BUFFERS.renew_lock)
