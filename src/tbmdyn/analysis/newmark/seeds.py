"""Many load realisations of one system in one kernel: :func:`integrate_seeds`.

The realisations share the system, its contact-state schedule and every cached inverse; each
step of the kernel is one matrix-matrix product over the B realisations instead of B
matrix-vector products: :mod:`tbmdyn.analysis.newmark.seed_column_kernels` (realisations side by
side in SIMD lanes) for the exact product of a block of at least :data:`COLUMNS_FROM`
realisations, :mod:`tbmdyn.analysis.newmark.seed_kernels` (one realisation per row) otherwise.
The decimation, the full-rate statistics and the link forces are those of
:func:`~tbmdyn.analysis.newmark.integrate`, per realisation.
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tbmdyn.analysis.newmark.decimate import FirDecimator, design
from tbmdyn.analysis.newmark.driver import FILTER_BLOCK_STEPS, integrate, record_first_step
from tbmdyn.analysis.newmark.links import LinkProbe, LinkRecorder, thin_rows
from tbmdyn.analysis.newmark.packing import (
    SystemModel,
    check_float,
    check_force_rows,
    check_int,
    first_bad_dof,
)
from tbmdyn.analysis.newmark.problem import (
    BlockStats,
    ForceCallable,
    MeshVariation,
    NewmarkResult,
    NonFiniteResponse,
    as_float_array,
)
from tbmdyn.analysis.newmark.seed_column_kernels import seed_columns_chunk
from tbmdyn.analysis.newmark.seed_kernels import seeds_chunk
from tbmdyn.runtime import one_blas_thread

PRODUCTS = ("exact", "blas")
SEED_BLOCK = 64
"""The realisations advance through each chunk in near-equal blocks of at most this many: one
block's ``(n, B)`` states and work arrays stay in the core's L2 cache (64 of 64 DOFs: 32 KiB
each), and the matrix entries loaded for a block serve all its realisations."""
COLUMNS_FROM = 48
"""The exact product of a block of at least this many realisations runs the column kernel. Measured
on the default machine (CPU time, one process, five interleaved rounds, the single kernel's steps/s
as the unit): 64 realisations 1.53x (column) against 1.38x (row), 32 realisations 1.32x against
1.40x, 8 realisations 0.79x against 1.48x (with few columns its loops are too short to pay for
their set-up). The BLAS product always runs the row kernel (its BLAS-3 products are faster on
``(B, n)`` rows: 64 realisations 2.29x against 1.77x)."""


@dataclass
class SeedBlock:
    """Realisations ``lo .. hi - 1`` laid out for their kernel: ``(n, B)`` states and work arrays for
    :func:`seed_columns_chunk` (``columns``), else views of the ``(count, n)`` states and ``(B, n)``
    work rows for :func:`seeds_chunk`."""

    lo: int
    hi: int
    columns: bool
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    work: tuple[np.ndarray, ...]

    @classmethod
    def of(cls, X: np.ndarray, V: np.ndarray, A: np.ndarray, lo: int, hi: int, n_mesh: int,
           columns: bool) -> SeedBlock:
        """The block of rows ``lo:hi`` of the ``(count, n)`` states (transposed for the column kernel)."""
        n, nb = X.shape[1], hi - lo
        if not columns:
            return cls(lo, hi, False, X[lo:hi], V[lo:hi], A[lo:hi], tuple(np.empty((nb, n)) for _ in range(4)))
        columns = tuple(np.empty((n, nb)) for _ in range(4))  # W, U, FH, XN
        work = (*columns, np.empty((max(4, n_mesh), nb)), np.empty((n, 4, nb)), np.empty(nb, np.bool_))
        return cls(lo, hi, True, *(np.ascontiguousarray(S[lo:hi].T) for S in (X, V, A)), work)

    def back(self, X: np.ndarray, V: np.ndarray, A: np.ndarray) -> None:
        """The block's states into rows ``lo:hi`` of the ``(count, n)`` states (the row kernel's are views)."""
        if self.columns:
            for S, own in zip((X, V, A), (self.x, self.v, self.a), strict=True):
                S[self.lo : self.hi] = own.T


FULL_BLOCK_REALISATION_STEPS = 8 * FILTER_BLOCK_STEPS
"""When every step is kept for the filter, a kernel call writes this many realisation-steps (the
single system's block of 4,096 steps for eight realisations): the full-rate buffers, 2-3 x 64 DOFs x
8 bytes per realisation-step (32 MiB here), stay near the cache instead of growing with the count
(64 realisations of 4,096 steps were 268 MiB: measured 0.64-0.85x the separate runs, written and
read back through memory)."""


def use_columns(width: int, blas: bool, write_full: bool) -> bool:
    """Whether a block of ``width`` realisations runs the column kernel: the exact product, at least
    :data:`COLUMNS_FROM` wide, and not writing every step for the filter (the column kernel
    transposes each step's state into the full-rate rows: measured 1.27x against the row kernel's
    1.35x the separate runs, 64 realisations, FIR output)."""
    return not blas and not write_full and width >= COLUMNS_FROM


def full_block_steps(count: int) -> int:
    """Steps per kernel call of ``count`` realisations when every step is kept for the filter."""
    return min(FILTER_BLOCK_STEPS, max(256, FULL_BLOCK_REALISATION_STEPS // count))


def blas_requested(product: str) -> bool:
    """Whether ``product`` asks for the BLAS-3 products."""
    return product == "blas"


def _states(value: object, name: str, count: int, n: int) -> np.ndarray:
    """``(count, n)`` initial states from None (zeros), one ``(n,)`` state or ``(count, n)``."""
    if value is None:
        return np.zeros((count, n))
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (n,):
        arr = np.broadcast_to(arr, (count, n))
    return as_float_array(arr, name, (count, n))


def integrate_seeds(M: np.ndarray, C: np.ndarray, K_base: np.ndarray,
                    force: np.ndarray | ForceCallable, dt: float, n_steps: int, *, count: int,
                    mesh: MeshVariation | None = None, beta: float = 0.25, gamma: float = 0.5,
                    x0: np.ndarray | None = None, v0: np.ndarray | None = None, t0: float = 0.0,
                    output_every: int = 1, chunk_steps: int = 65536, store_acceleration: bool = False,
                    on_chunk: Callable[[int, int], None] | None = None, output_filter: str = "none",
                    links: LinkProbe | None = None, product: str = "exact") -> list[NewmarkResult]:
    """Integrate ``count`` load realisations of one system together: :func:`integrate` for each.

    Parameters
    ----------
    M, C, K_base, dt, n_steps, mesh, beta, gamma, t0, output_every
        As in :func:`~tbmdyn.analysis.newmark.integrate` (SI units).
    chunk_steps, store_acceleration, on_chunk, output_filter
        As in :func:`~tbmdyn.analysis.newmark.integrate`.
    force : ndarray or callable
        The realisations' forces (N, N m): a ``(count, n_steps + 1, n)`` array, or a callable
        ``force(i_start, i_stop)`` returning ``(count, i_stop - i_start, n)`` rows.
    count : int
        Number of realisations B (>= 1); one realisation with the exact product runs
        :func:`~tbmdyn.analysis.newmark.integrate` itself (the single-system kernel is faster
        for one).
    x0, v0 : ndarray, optional
        Initial displacement and velocity about the static equilibrium: ``(n,)`` for all, or
        ``(count, n)`` one per realisation (default zero). The initial accelerations follow from
        the equation of motion.
    links : LinkProbe, optional
        Link forces to record, the same links in every realisation.
    product : {"exact", "blas"}
        ``"exact"`` (default): every realisation does the floating-point operations of its
        separate :func:`integrate` run in the same order, so the results are bitwise equal; the
        products are only blocked over the realisations (from :data:`COLUMNS_FROM` realisations
        side by side, one matrix entry for the whole block; below, a row block of the matrix
        applied to two realisations at a time). ``"blas"``: the two dense products of a step are
        BLAS-3 matrix products over the realisations (one BLAS thread), faster from about 32
        realisations on; the BLAS sums in its own order and with fused multiply-adds, so the
        results equal separate runs to rounding only: each step rounds differently by about the
        machine epsilon, amplified in the slow modes by the displacement form (measured: up to
        1.5e-12 of a record's largest value over 600 steps of small test systems, 2e-11 over
        4,000 steps of the default machine, 8e-12 already for one realisation).

    Returns
    -------
    list of NewmarkResult
        One per realisation, in order.

    Raises
    ------
    ValueError
        Bad inputs (the messages of :func:`integrate`), ``count < 1`` or an unknown ``product``.
    NonFiniteResponse
        A non-finite state; ``system`` is the index of the first failing realisation.

    Examples
    --------
    >>> import numpy as np
    >>> from tbmdyn.analysis import newmark as nm
    >>> M, K = np.eye(2), np.array([[2e4, -1e4], [-1e4, 1e4]])
    >>> F = np.random.default_rng(0).normal(size=(3, 101, 2))
    >>> res = nm.integrate_seeds(M, 1e-3 * K, K, F, 1e-3, 100, count=3)
    >>> one = nm.integrate(M, 1e-3 * K, K, F[1], 1e-3, 100)
    >>> bool(np.array_equal(res[1].displacement, one.displacement))
    True
    """
    count = check_int(count, "count", 1)
    if product not in PRODUCTS:
        raise ValueError(f"product: must be one of {', '.join(PRODUCTS)}, got {product!r}")
    if output_filter not in ("none", "fir"):
        raise ValueError(f"output_filter: must be 'none' or 'fir', got {output_filter!r}")
    # the checks of integrate() (and its messages): validate on a zero-step run of one realisation
    model = SystemModel(M, C, K_base, mesh, None, None, None)
    n = model.n
    X = _states(x0, "x0", count, n).copy()
    V = _states(v0, "v0", count, n).copy()
    dt = check_float(dt, "dt")
    n_steps = check_int(n_steps, "n_steps", 0)
    output_every = check_int(output_every, "output_every", 1)
    chunk_steps = check_int(chunk_steps, "chunk_steps", 1)
    integrate(model.M, model.C, model.K, np.zeros((1, n)), dt, 0, mesh=mesh, beta=beta, gamma=gamma, t0=t0)
    if callable(force):
        force_fn: ForceCallable = force
    else:
        force_arr = np.ascontiguousarray(force, dtype=np.float64)
        if force_arr.shape != (count, n_steps + 1, n):
            raise ValueError(f"force: expected shape (count, n_steps + 1, n) = {(count, n_steps + 1, n)}, "
                             f"got {force_arr.shape}")

        def force_fn(i_start: int, i_stop: int) -> np.ndarray:
            return force_arr[:, i_start:i_stop]

    def force_rows(i_start: int, i_stop: int) -> np.ndarray:
        rows = np.asarray(force_fn(i_start, i_stop))
        if rows.ndim != 3 or rows.shape[0] != count:
            raise ValueError(f"force: rows {i_start}..: expected shape ({count}, rows, {n}), got {rows.shape}")
        rows = check_force_rows(rows, i_start, n, t0, dt, count)
        if rows.shape[1] != i_stop - i_start:
            raise ValueError(f"force({i_start}, {i_stop}): expected {i_stop - i_start} rows, got {rows.shape[1]}")
        return rows

    if count == 1 and not blas_requested(product):  # one realisation: the single-system kernel itself
        return [integrate(model.M, model.C, model.K, lambda i0, i1: force_rows(i0, i1)[0], dt, n_steps, mesh=mesh,
                          beta=beta, gamma=gamma, x0=X[0], v0=V[0], t0=t0, output_every=output_every,
                          chunk_steps=chunk_steps, store_acceleration=store_acceleration, on_chunk=on_chunk,
                          output_filter=output_filter, links=links)]
    co = (1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt), 1.0 / (2.0 * beta) - 1.0,
          gamma / beta - 1.0, dt * (gamma / (2.0 * beta) - 1.0))
    model.start(co[0], co[1])
    blas = blas_requested(product)
    n_out = n_steps // output_every + 1
    A = np.empty((count, n))
    out_x = np.empty((count, n_out, n))
    out_v = np.empty((count, n_out, n))
    out_a = np.empty((count, n_out if store_acceleration else 0, n))
    stats = np.zeros((count, n_out, n, 4))
    stats[..., 2] = np.inf
    stats[..., 3] = -np.inf
    fir = design(output_every) if output_filter == "fir" and output_every > 1 else None
    recorders = [None if links is None else LinkRecorder(links, model.mesh, n_steps, output_every, fir)
                 for _ in range(count)]
    write_full = fir is not None or (links is not None and output_every > 1)
    sub = full_block_steps(count) if write_full else chunk_steps
    full = [np.empty((count, sub if write_full else 0, n)) for _ in range(3)]
    if not write_full or not store_acceleration:
        full[2] = np.empty((count, 0, n))
    decimators = [] if fir is None else [
        [FirDecimator(fir, n_steps, out[b]) for out in (out_x, out_v, out_a) if out.shape[1]] for b in range(count)]
    thinned = 1

    def fail(b: int, step: int, stages: list[list[np.ndarray]]) -> NonFiniteResponse:
        dof = first_bad_dof(stages)
        t_bad = t0 + step * dt
        rows = (step - 1) // output_every + 1
        if decimators:
            rows = min(rows, decimators[b][0].next_row)
        elif write_full:
            rows = min(rows, thinned)
        partial = NewmarkResult(
            time=t0 + np.arange(rows) * output_every * dt, displacement=out_x[b, :rows], velocity=out_v[b, :rows],
            acceleration=out_a[b, :rows] if store_acceleration else None, x_final=X[b].copy(),
            v_final=V[b].copy(), a_final=A[b].copy(), t_final=t0 + (step - 1) * dt, steps=max(step - 1, 0),
            factorizations=model.cache.count, step_indices=np.arange(rows) * output_every)
        return NonFiniteResponse(
            f"realisation {b}: the response became non-finite at DOF {dof} at t = {t_bad:.9g} s (step {step}); "
            "the system or the time step is unstable, or the loads are too large",
            dof_index=dof, time=t_bad, step=step, partial=partial, system=b)

    i_start, i_stop = 0, min(chunk_steps, n_steps + 1)
    F = force_rows(i_start, i_stop)
    terms = model.chunk_terms(t0, dt, i_start, i_stop)
    for b in range(count):  # initial_acceleration reads the model's own initial state
        model.x, model.v = X[b], V[b]
        A[b] = model.initial_acceleration(F[b, 0], int(terms[0][0]), terms[3], t0)
    kprev, eprev = model.kprev.copy(), model.eprev.copy()
    record_first_step(X, V, A, np.broadcast_to(kprev, (count, *kprev.shape)),  # one schedule for all
                      np.broadcast_to(eprev, (count, *eprev.shape)), recorders=recorders, out_x=out_x,
                      out_v=out_v, out_a=out_a if store_acceleration else None, stats=stats,
                      decimators=decimators, fail=fail)
    m = model
    use_c_dense = m.c_dense.shape[0] > 0
    c_dense = m.c_dense if use_c_dense else np.zeros((0, n))
    # C order throughout: one compiled signature of the kernel for every system
    gvec = np.ascontiguousarray(m.gvec) if m.n_mesh else np.zeros((1, n))
    minv_g = np.ascontiguousarray(m.minv_g) if m.n_mesh else np.zeros((1, n))
    preload = np.ascontiguousarray(m.preload) if m.n_mesh else np.zeros(1)
    failed = np.full(count, -1, np.int64)
    bounds = np.linspace(0, count, -(-count // SEED_BLOCK) + 1).round().astype(int)  # near-equal blocks
    blocks = [SeedBlock.of(X, V, A, int(b0), int(b1), m.n_mesh, use_columns(int(b1 - b0), blas, write_full))
              for b0, b1 in itertools.pairwise(bounds)]
    with one_blas_thread() if blas else contextlib.nullcontext():  # one core: the BLAS too
        while True:
            k_first = 1 if i_start == 0 else 0
            slots, kstep, nsw, te = terms
            cache = m.cache
            rows = F.shape[1]
            for k_lo in range(k_first, rows, sub):
                k_hi = min(rows, k_lo + sub)
                kp0, ep0 = kprev.copy(), eprev.copy()
                first_bad = []
                for blk in blocks:  # a block's states stay in cache through the chunk
                    kprev[:], eprev[:] = kp0, ep0  # every block starts from the chunk's mesh state
                    bb = slice(blk.lo, blk.hi)
                    kernel = seed_columns_chunk if blk.columns else seeds_chunk  # the same arguments but the work
                    bad = kernel(blk.x, blk.v, blk.a, F[bb], k_lo, k_hi, i_start, slots, kstep, nsw, te,
                                 m.use_te, m.n_mesh, cache.kinv_t, cache.fstate, cache.kstate, cache.ug,
                                 cache.gug, gvec, minv_g, preload, m.m_diag, not m.m_is_diag, m.m_ptr, m.m_idx,
                                 m.m_val, m.c_diag, c_dense, use_c_dense, m.c_rows, m.c_ptr, m.c_idx, m.c_val,
                                 *co, dt, gamma, output_every, out_x[bb], out_v[bb], out_a[bb],
                                 store_acceleration, *blk.work, blas, failed[bb], kprev, eprev,
                                 write_full, k_lo, *(f[bb] for f in full), stats[bb])
                    if bad >= 0:
                        first_bad.append((bad, blk.lo + int(np.flatnonzero(failed[bb] >= 0)[0])))
                if first_bad:  # the earliest failing step (lowest realisation on a tie)
                    for blk in blocks:
                        blk.back(X, V, A)
                    bad, b = min(first_bad)
                    raise fail(b, i_start + bad, m.replay(X[b], V[b], A[b], F[b, bad], int(slots[bad]),
                                                          te[bad] if m.use_te else te, co, dt, gamma))
                for b, decs in enumerate(decimators):
                    for dec, buf in zip(decs, full, strict=False):
                        dec.push(buf[b, : k_hi - k_lo])
                if write_full and fir is None:
                    for b in range(count):
                        for out, buf in zip((out_x, out_v, out_a), full, strict=True):
                            if out.shape[1] and buf.shape[1]:
                                thin_rows(out[b], i_start + k_lo, buf[b, : k_hi - k_lo], output_every)
                    thinned = (i_start + k_hi - 1) // output_every + 1
                for b, rec in enumerate(recorders):
                    if rec is not None:
                        src = (full[0][b, : k_hi - k_lo], full[1][b, : k_hi - k_lo]) if write_full else (
                            out_x[b, i_start + k_lo : i_start + k_hi], out_v[b, i_start + k_lo : i_start + k_hi])
                        rec.push(i_start + k_lo, *src, kstep[k_lo:k_hi], te[k_lo:k_hi] if m.use_te else None)
            if on_chunk is not None and i_stop > 1:
                on_chunk(i_stop - 1, n_steps)
            if i_stop > n_steps:
                break
            i_start, i_stop = i_stop, min(i_stop + chunk_steps, n_steps + 1)
            F = force_rows(i_start, i_stop)
            terms = m.chunk_terms(t0, dt, i_start, i_stop)

    for blk in blocks:
        blk.back(X, V, A)
    for decs in decimators:
        for dec in decs:
            dec.finish()
    recorded = [None if rec is None else rec.finish(out_x[b], out_v[b]) for b, rec in enumerate(recorders)]
    idx = np.arange(n_out, dtype=np.int64) * output_every
    return [NewmarkResult(
        time=t0 + idx * dt, displacement=out_x[b], velocity=out_v[b],
        acceleration=out_a[b] if store_acceleration else None, x_final=X[b].copy(), v_final=V[b].copy(),
        a_final=A[b].copy(), t_final=t0 + n_steps * dt, steps=n_steps, factorizations=m.cache.count,
        step_indices=idx, mesh_stiffness_final=kprev[: m.n_mesh].copy() if m.n_mesh else None,
        block_stats=BlockStats(*(stats[b, :, :, c] for c in range(4)), output_every, n_steps),
        filter_attrs={} if fir is None else fir.describe(dt),
        link_forces=None if recorded[b] is None else recorded[b][0],
        link_stats=None if recorded[b] is None else recorded[b][1])
        for b in range(count)]
