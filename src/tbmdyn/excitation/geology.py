"""The rock at the face: zones by elevation, and the random fluctuation of cutter forces.

Zones (docs/model.md §8)
-------------------
The face is divided into zones by elevation ``y`` (m, Y up from the tunnel axis, docs/model.md §1),
each ``[bottom, top)`` with its ``ucs``/``uts``. A cutter at radius ``r`` and current azimuth
``theta`` is at ``y = r*sin(theta)`` and takes the *first* listed zone containing ``y``; as the
cutterhead turns, each cutter passes through the zones. The zones must cover the whole face,
``-D/2 <= y < D/2`` (else :class:`InputError` with key ``loads.geology.zones``).

Fluctuation
-----------
Each cutter's forces are multiplied by a random factor ``f_k(t)``, log-normal with mean 1 and
coefficient of variation ``cov`` (``sigma**2 = ln(1 + cov**2)``, ``f = exp(X - sigma**2/2)``),
time-correlated: ``X`` is an Ornstein-Uhlenbeck process with stationary variance ``sigma**2``
and correlation time ``tau`` (``E[X(t)X(t+s)] = sigma**2*exp(-|s|/tau)``). It is generated
exactly (AR(1) with ``a = exp(-h/tau)``) on a **fixed time grid** ``t_n = n*h``,
``h = tau/GRID_PER_CORRELATION_TIME``, starting from the stationary distribution at t = 0, from
one ``numpy.random.default_rng(seed)`` stream drawn in fixed blocks of nodes, and the factor is
interpolated linearly between nodes. So the numbers depend only on the seed and the time, never
on the time step or on how the times are chunked; and a block once drawn in a process is kept for
the next stream with the same seed and parameters (:mod:`tbmdyn.excitation.block_cache`: the
same numbers, not drawn again). Linear interpolation keeps the mean at exactly
1 and lowers the variance by about 1.6 % of sigma**2 at h = tau/20 (the CoV by < 1 %).
``cov = 0`` gives exactly 1. Times before 0 hold the t = 0 value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from tbmdyn.errors import InputError
from tbmdyn.excitation.block_cache import FLUCTUATION_BLOCKS, BlockCache, DrawnBlock
from tbmdyn.machine.schema import Zone

ZONES_KEY = "loads.geology.zones"
GRID_PER_CORRELATION_TIME = 20
"""Fluctuation grid nodes per correlation time (grid spacing h = tau/20)."""
BLOCK_NODES = 4096
"""The fluctuation is drawn from the random stream in blocks of this many grid nodes."""


@dataclass(frozen=True, eq=False)
class FaceZones:
    """The face zones as arrays (in the order listed: the first zone containing y wins)."""

    names: tuple[str, ...]
    bottom: np.ndarray
    top: np.ndarray
    ucs: np.ndarray
    uts: np.ndarray

    @classmethod
    def from_zones(cls, zones: Sequence[Zone], face_radius: float,
                   source: str | None = None) -> FaceZones:
        """Zones of the schema, checked to cover ``-face_radius <= y < face_radius``."""
        if not zones:
            raise InputError("no rock zones given", source=source, key=ZONES_KEY)
        for i, z in enumerate(zones):
            if not z.top > z.bottom:
                raise InputError(f"zone {i} ({z.name!r}): top {z.top:g} m must be above bottom "
                                 f"{z.bottom:g} m", source=source, key=ZONES_KEY)
        out = cls(tuple(z.name for z in zones),
                  np.array([z.bottom for z in zones], float), np.array([z.top for z in zones], float),
                  np.array([z.ucs for z in zones], float), np.array([z.uts for z in zones], float))
        gap = out.first_gap(face_radius)
        if gap is not None:
            lo, hi = gap
            raise InputError(
                f"the zones do not cover the face (elevations {lo:+.3f} m to {hi:+.3f} m are in no "
                f"zone; the face spans {-face_radius:+.3f} m to {face_radius:+.3f} m)",
                source=source, key=ZONES_KEY)
        return out

    def __len__(self) -> int:
        return len(self.names)

    def first_gap(self, face_radius: float) -> tuple[float, float] | None:
        """The lowest elevation interval of ``[-R, R)`` in no zone, or ``None`` if covered."""
        y = -face_radius
        order = np.argsort(self.bottom, kind="stable")
        for i in order:
            if self.bottom[i] > y:
                return y, min(float(self.bottom[i]), face_radius)
            y = max(y, float(self.top[i]))
            if y >= face_radius:
                return None
        return (y, face_radius) if y < face_radius else None

    def zone_of(self, elevation: np.ndarray | float) -> np.ndarray:
        """Index of the first zone containing each elevation (-1 where none)."""
        y = np.asarray(elevation, float)[..., None]
        inside = (y >= self.bottom) & (y < self.top)
        idx = np.argmax(inside, axis=-1)
        return np.where(inside.any(axis=-1), idx, -1)


@njit(cache=True, nogil=True)
def _ou_block(xi, x_prev, a, s, sigma, start):  # pragma: no cover - compiled
    """Log-space OU nodes of one block: x[n] = a*x[n-1] + s*xi[n]; node 0 stationary."""
    n, m = xi.shape
    out = np.empty((n, m))
    for k in range(m):
        x = x_prev[k]
        for i in range(n):
            x = sigma * xi[0, k] if start and i == 0 else a * x + s * xi[i, k]
            out[i, k] = x
    return out


@njit(cache=True, inline="always")
def grid_position(t, h, first_node, last):  # pragma: no cover - compiled
    """Where time ``t`` falls on the fluctuation grid (spacing ``h``) of a window of nodes
    ``first_node ... first_node + last``: ``(j, w)`` with the factor ``(1 - w)*node[j] + w*node[j + 1]``
    (``j`` counted from the window's first node). Times before 0 hold node 0, times past the
    window its last node.

    Shared with the load kernel of :mod:`tbmdyn.excitation.cutter_kernel`. Numba's on-disk cache does
    not see changes to a function from another file: after editing this one, delete the
    ``__pycache__`` numba files (``*.nbi``, ``*.nbc``) of ``cutter_kernel.py``.
    """
    u = t / h
    if u < 0.0:
        u = 0.0
    j = int(u)  # u >= 0: truncation is floor
    w = u - j
    j -= first_node
    if j >= last:
        j = last - 1
        w = 1.0
    return j, w


@njit(cache=True, nogil=True)
def _interp_nodes(t, nodes, first_node, h):  # pragma: no cover - compiled
    nt = t.shape[0]
    m = nodes.shape[1]
    out = np.empty((nt, m))
    last = nodes.shape[0] - 1
    for i in range(nt):
        j, w = grid_position(t[i], h, first_node, last)
        for k in range(m):
            out[i, k] = (1.0 - w) * nodes[j, k] + w * nodes[j + 1, k]
    return out


class Fluctuation:
    """Per-cutter log-normal OU force factors on a fixed time grid (see module docstring).

    ``factors(t)`` returns an (nt, n_cutters) array; :meth:`window` the grid nodes that cover a
    time range (used by the load kernel, which interpolates itself). Requests in increasing time
    are cheap (the generator moves forward, old blocks are dropped); a request before the
    retained window regenerates the stream from the seed, with identical numbers.

    ``cache``: where drawn blocks are kept for other streams with the same parameters and seed
    (:data:`~tbmdyn.excitation.block_cache.FLUCTUATION_BLOCKS`, the process's; None: none kept,
    every block drawn).
    """

    def __init__(self, n_cutters: int, cov: float, correlation_time: float, seed: int,
                 grid_per_correlation_time: int = GRID_PER_CORRELATION_TIME,
                 block_nodes: int = BLOCK_NODES, cache: BlockCache | None = FLUCTUATION_BLOCKS):
        if cov < 0 or not math.isfinite(cov):
            raise ValueError(f"Fluctuation: cov must be >= 0 (got {cov!r})")
        if not correlation_time > 0:
            raise ValueError(f"Fluctuation: correlation_time must be > 0 (got {correlation_time!r})")
        self.n_cutters = int(n_cutters)
        self.cov = float(cov)
        self.correlation_time = float(correlation_time)
        self.seed = int(seed)
        self.spacing = self.correlation_time / grid_per_correlation_time
        self.sigma = math.sqrt(math.log1p(self.cov**2))
        self._a = math.exp(-self.spacing / self.correlation_time)
        self._s = self.sigma * math.sqrt(1.0 - self._a**2)
        self._block = int(block_nodes)
        self._cache = cache
        self._key = (self.n_cutters, self.cov, self.correlation_time, int(grid_per_correlation_time), self._block,
                     self.seed)
        self._reset()

    @property
    def constant(self) -> bool:
        """True when there is no fluctuation (cov = 0): every factor is exactly 1."""
        return self.cov == 0.0

    def _reset(self) -> None:
        self._rng: np.random.Generator | None = None  # made when a block is drawn (not taken from the cache)
        self._rng_state: dict | None = None  # the generator's state after the last block taken from the cache
        self._next_block = 0
        self._x_last = np.zeros(self.n_cutters)
        self._blocks: list[np.ndarray] = []  # factor values of retained blocks, in order
        self._first_block = 0

    def _generator(self) -> np.random.Generator:
        """The stream's generator where the next block starts: from the seed, or from the state
        after the last block taken from the cache."""
        if self._rng is None:
            self._rng = np.random.default_rng(self.seed)
            if self._rng_state is not None:
                self._rng.bit_generator.state = self._rng_state
        return self._rng

    def _generate(self) -> None:
        """The next block: taken from the process's cache when drawn before, else drawn (and kept)."""
        drawn = None if self._cache is None else self._cache.get(self._key, self._next_block)
        if drawn is None:
            rng = self._generator()
            xi = rng.standard_normal((self._block, self.n_cutters))
            x = _ou_block(xi, self._x_last, self._a, self._s, self.sigma, self._next_block == 0)
            drawn = DrawnBlock(np.exp(x - 0.5 * self.sigma**2), rng.bit_generator.state, x[-1].copy())
            drawn.factors.setflags(write=False)
            drawn.x_last.setflags(write=False)
            if self._cache is not None:
                self._cache.put(self._key, self._next_block, drawn)
        else:  # the generator goes on from the cached block's end when a block must be drawn
            self._rng, self._rng_state = None, drawn.rng_state
        self._x_last = drawn.x_last.copy()
        self._blocks.append(drawn.factors)
        self._next_block += 1

    def _drop_below(self, block: int) -> None:
        while self._first_block < block and self._blocks:
            del self._blocks[0]
            self._first_block += 1

    def window(self, t_min: float, t_max: float) -> tuple[int, np.ndarray]:
        """``(first_node, nodes)``: factor values at grid nodes ``first_node ...`` covering the
        interval (at least two nodes; node n is at time ``n*spacing``); read-only (a block may be
        shared with other streams of the same seed)."""
        if self.constant:
            return 0, np.ones((2, self.n_cutters))
        n_lo = math.floor(max(t_min, 0.0) / self.spacing)
        n_hi = math.floor(max(t_max, 0.0) / self.spacing) + 1
        b_lo, b_hi = n_lo // self._block, n_hi // self._block
        if b_lo < self._first_block:
            self._reset()
        while self._next_block <= b_hi:
            self._generate()
            self._drop_below(b_lo)  # keeps memory bounded when jumping far ahead
        self._drop_below(b_lo)
        keep = self._blocks[: b_hi - self._first_block + 1]
        nodes = keep[0] if len(keep) == 1 else np.concatenate(keep)
        return self._first_block * self._block, nodes

    def factors(self, t: np.ndarray) -> np.ndarray:
        """The factor of every cutter at times ``t``: array (nt, n_cutters)."""
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        if self.constant or t.size == 0:
            return np.ones((t.size, self.n_cutters))
        first, nodes = self.window(float(t.min()), float(t.max()))
        return _interp_nodes(t, np.array(nodes), first, self.spacing)  # a writable copy: one compiled variant
