"""The fluctuation blocks a process has drawn, kept for the next load stream with the same seed.

A :class:`~tbmdyn.excitation.geology.Fluctuation` draws its factors in fixed blocks of grid
nodes from one ``numpy.random.default_rng(seed)`` stream, always in order from block 0 (docs/model.md
§8). Block ``b`` is therefore a function of the stream's parameters and ``b`` alone: the number of
cutters, the coefficient of variation, the correlation time, the grid nodes per correlation time,
the block size and the seed. Runs that share them (the cases of a sweep on one seed at other
speeds, stiffnesses or layouts of the same cutter count; the same seed run again) get the same
blocks: :data:`FLUCTUATION_BLOCKS` keeps each drawn block with the generator's state and the last
log-space value after it, so a later stream takes the block instead of drawing it, and can go on
drawing from exactly where the first stream was. The numbers are bitwise those drawn afresh.

Memory is bounded: the least recently used blocks are dropped once the blocks held exceed
:data:`CACHE_BYTES` (a 4-s run of the default machine uses one block of 4096 nodes x 52 cutters,
1.7 MB). The blocks are read-only (shared by every stream that took them). Thread-safe.
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["CACHE_BYTES", "FLUCTUATION_BLOCKS", "BlockCache", "DrawnBlock"]

CACHE_BYTES = 32 * 1024**2
"""Most bytes of fluctuation factors kept per process (about 19 blocks of the default machine)."""


@dataclass(frozen=True, eq=False)
class DrawnBlock:
    """One drawn block of a fluctuation stream and the stream's state after it.

    ``factors`` (nodes, n_cutters) the force factors (read-only); ``rng_state`` the bit
    generator's state after drawing the block (``numpy.random.BitGenerator.state``); ``x_last``
    (n_cutters,) the log-space value of the block's last node, where the next block starts.
    """

    factors: np.ndarray
    rng_state: dict[str, Any]
    x_last: np.ndarray

    @property
    def nbytes(self) -> int:
        return int(self.factors.nbytes + self.x_last.nbytes)


class BlockCache:
    """A least-recently-used map ``(stream key, block index) -> DrawnBlock`` of at most
    ``max_bytes`` bytes of arrays (a single block larger than that is not kept)."""

    def __init__(self, max_bytes: int = CACHE_BYTES):
        self.max_bytes = int(max_bytes)
        self._items: OrderedDict[tuple[Hashable, int], DrawnBlock] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = 0
        """Blocks taken from the cache so far (instead of drawn)."""

    @property
    def nbytes(self) -> int:
        """Bytes of the blocks held now."""
        return self._bytes

    def __len__(self) -> int:
        return len(self._items)

    def get(self, stream: Hashable, block: int) -> DrawnBlock | None:
        """The block ``block`` of stream ``stream`` if kept (then the most recently used), else None."""
        key = (stream, int(block))
        with self._lock:
            found = self._items.get(key)
            if found is not None:
                self._items.move_to_end(key)
                self.hits += 1
            return found

    def put(self, stream: Hashable, block: int, drawn: DrawnBlock) -> None:
        """Keep ``drawn`` as block ``block`` of ``stream``, dropping the least recently used
        blocks beyond :attr:`max_bytes`."""
        key = (stream, int(block))
        size = drawn.nbytes
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self._bytes -= old.nbytes
            if size > self.max_bytes:
                return
            self._items[key] = drawn
            self._bytes += size
            while self._bytes > self.max_bytes:
                _, dropped = self._items.popitem(last=False)
                self._bytes -= dropped.nbytes

    def renew_lock(self) -> None:
        """A new lock (in a forked child: another thread of the parent may have held the old one)."""
        self._lock = threading.Lock()

    def clear(self) -> None:
        """Drop every block (and reset :attr:`hits`)."""
        with self._lock:
            self._items.clear()
            self._bytes = 0
            self.hits = 0


FLUCTUATION_BLOCKS = BlockCache()
"""The process's cache of drawn fluctuation blocks (:class:`~tbmdyn.excitation.geology.Fluctuation`)."""
os.register_at_fork(after_in_child=FLUCTUATION_BLOCKS.renew_lock)
