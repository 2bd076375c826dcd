"""The integration drivers: :func:`integrate` (one system) and :func:`integrate_batch` (several
systems through one force), chunk by chunk through the kernel.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from tbmdyn.analysis.newmark.decimate import DecimationPipeline, FirDecimator, design
from tbmdyn.analysis.newmark.exponential import ExponentialCache, event_capacity, exponential_chunk
from tbmdyn.analysis.newmark.kernels import newmark_chunk
from tbmdyn.analysis.newmark.links import LinkProbe, LinkRecorder, thin_rows
from tbmdyn.analysis.newmark.packing import (
    PackedSystems,
    SystemModel,
    check_float,
    check_force_rows,
    check_int,
    first_bad_dof,
)
from tbmdyn.analysis.newmark.problem import (
    BatchSystem,
    BlockStats,
    ForceCallable,
    MeshVariation,
    NewmarkResult,
    NonFiniteResponse,
)
from tbmdyn.analysis.newmark.sparse import integrate_sparse, use_sparse

FILTER_BLOCK_STEPS = 4096
"""Steps per kernel call when every step is kept for the anti-alias filter (bounds the buffer)."""


def _settings(dt: object, n_steps: object, output_every: object, chunk_steps: object, beta: object,
              gamma: object, t0: object) -> dict[str, object]:
    dt = check_float(dt, "dt")
    if dt <= 0.0:
        raise ValueError(f"dt: must be > 0, got {dt}")
    n_steps = check_int(n_steps, "n_steps", 0)
    output_every = check_int(output_every, "output_every", 1)
    chunk_steps = check_int(chunk_steps, "chunk_steps", 1)
    beta = check_float(beta, "beta")
    gamma = check_float(gamma, "gamma")
    if not 0.0 < beta <= 0.5:
        raise ValueError(f"beta: must lie in (0, 0.5], got {beta}")
    if not 0.5 <= gamma <= 1.0:
        raise ValueError(f"gamma: must lie in [0.5, 1], got {gamma}")
    return {"dt": dt, "n_steps": n_steps, "output_every": output_every, "chunk_steps": chunk_steps,
            "beta": beta, "gamma": gamma, "t0": check_float(t0, "t0")}


def _integrate(models: Sequence[SystemModel], force: np.ndarray | ForceCallable, *, dt: float, n_steps: int,
               beta: float, gamma: float, t0: float, output_every: int, chunk_steps: int,
               store_acceleration: bool, on_chunk: Callable[[int, int], None] | None, batch: bool,
               steps_outer: bool = True, output_filter: str = "none",
               links: Sequence[LinkProbe | None] | None = None, scheme: str = "newmark") -> list[NewmarkResult]:
    """Integrate ``models`` (same n) through one force; the single-system kernel when there is one.

    ``batch``: the force may also give one set of rows per system (leading axis B), and errors
    name the system.
    """
    B = len(models)
    n = models[0].n
    if callable(force):
        force_fn: ForceCallable = force
    else:
        force_arr = np.ascontiguousarray(force, dtype=np.float64)
        shapes = [(n_steps + 1, n), (B, n_steps + 1, n)] if batch else [(n_steps + 1, n)]
        if force_arr.shape not in shapes:
            raise ValueError(f"force: expected shape (n_steps + 1, n) = {shapes[0]}"
                             + (f" or (B, n_steps + 1, n) = {shapes[1]}" if batch else "")
                             + f", got {force_arr.shape}")

        def force_fn(i_start: int, i_stop: int) -> np.ndarray:
            return force_arr[..., i_start:i_stop, :]

    def force_rows(i_start: int, i_stop: int) -> np.ndarray:
        rows = check_force_rows(force_fn(i_start, i_stop), i_start, n, t0, dt, B if batch else 0)
        if rows.shape[1] != i_stop - i_start:
            raise ValueError(f"force({i_start}, {i_stop}): expected {i_stop - i_start} rows, got "
                             f"{rows.shape[1]}")
        return rows

    co = _coefficients(beta, gamma, dt)
    exact = scheme == "exponential"
    for m in models:
        if exact:  # the propagators of every state of a mesh period, before any step
            m.cache = ExponentialCache(m.M, m.C, m.K, m.mesh, dt)
            m.cache.add_period_states()
            if m.mesh is None:
                m.cache.add(0)
        else:
            m.start(co[0], co[1])

    def chunk_terms(i_start: int, i_stop: int) -> list[tuple[np.ndarray, ...]]:
        terms = shared_chunk_terms(models, t0, dt, i_start, i_stop) if not exact else [
            m.chunk_terms(t0, dt, i_start, i_stop) for m in models]
        if exact:  # the exact scheme's step-end stiffness is the end state's (for the link forces)
            terms = [(t[0], m.cache.kstate[t[0], : max(m.n_mesh, 1)], *t[2:])
                     for m, t in zip(models, terms, strict=True)]
        return terms
    n_out = n_steps // output_every + 1
    X = np.stack([m.x for m in models])
    V = np.stack([m.v for m in models])
    A = np.empty((B, n))
    out_x = np.empty((B, n_out, n))
    out_v = np.empty((B, n_out, n))
    out_a = np.empty((B, n_out if store_acceleration else 0, n))
    wk = np.empty((4, n))
    packed = PackedSystems(models)
    stats = np.zeros((B, n_out, n, 4))  # per output block: sum, sum of squares, min, max
    stats[..., 2] = np.inf
    stats[..., 3] = -np.inf
    fir = design(output_every) if output_filter == "fir" and output_every > 1 else None
    probes = [None] * B if links is None else list(links)
    recorders = [None if p is None else LinkRecorder(p, m.mesh, n_steps, output_every, fir)
                 for p, m in zip(probes, models, strict=True)]
    record = any(r is not None for r in recorders)
    thinned = [1]  # output rows written when full blocks are thinned (row 0: the initial state)
    # the link forces are made from every step's state: in full blocks unless every step is kept anyway
    write_full = fir is not None or (record and output_every > 1)
    sub = FILTER_BLOCK_STEPS if write_full else chunk_steps
    full = [np.empty((B, sub if write_full else 0, n)) for _ in range(3)]
    if not write_full or not store_acceleration:
        full[2] = np.empty((B, 0, n))
    decimators = [] if fir is None else [
        [FirDecimator(fir, n_steps, out[b]) for out in (out_x, out_v, out_a) if out.shape[1]] for b in range(B)]
    pipeline = DecimationPipeline(decimators, full)  # the FIR of a block beside the kernel's next block

    def fail(b: int, step: int, stages: list[list[np.ndarray]]) -> NonFiniteResponse:
        """The exception for a non-finite state of system ``b`` at ``step`` (its state: ``step - 1``)."""
        dof = first_bad_dof(stages)
        t_bad = t0 + step * dt
        rows = (step - 1) // output_every + 1
        if decimators:  # the filtered rows written so far
            rows = min(rows, decimators[b][0].next_row)
        elif write_full:  # the rows thinned so far
            rows = min(rows, thinned[0])
        partial = NewmarkResult(
            time=t0 + np.arange(rows) * output_every * dt, displacement=out_x[b, :rows],
            velocity=out_v[b, :rows], acceleration=out_a[b, :rows] if store_acceleration else None,
            x_final=X[b].copy(), v_final=V[b].copy(), a_final=A[b].copy(), t_final=t0 + (step - 1) * dt,
            steps=max(step - 1, 0), factorizations=models[b].cache.count,
            step_indices=np.arange(rows) * output_every)
        where = f"system {b}: " if batch else ""
        return NonFiniteResponse(
            f"{where}the response became non-finite at DOF {dof} at t = {t_bad:.9g} s (step {step}); "
            "the system or the time step is unstable, or the loads are too large",
            dof_index=dof, time=t_bad, step=step, partial=partial, system=b if batch else None)

    # step 0: initial acceleration from the equation of motion
    i_start, i_stop = 0, min(chunk_steps, n_steps + 1)
    F = force_rows(i_start, i_stop)
    terms = chunk_terms(i_start, i_stop)
    for b, m in enumerate(models):
        A[b] = m.initial_acceleration(F[b if F.shape[0] > 1 else 0, 0], int(terms[b][0][0]), terms[b][3], t0)
    kprev, eprev = packed.carried()
    record_first_step(X, V, A, kprev, eprev, recorders=recorders, out_x=out_x, out_v=out_v,
                      out_a=out_a if store_acceleration else None, stats=stats, decimators=decimators, fail=fail)
    if exact:
        Z = np.concatenate([X, V], axis=1)
        X, V = Z[:, :n], Z[:, n:]
        fprev = np.array(F[:, 0] if F.shape[0] > 1 else np.repeat(F[:, 0], B, axis=0))
        bad = np.empty(2 * n)
        ev = [np.empty(event_capacity(m.mesh, dt)) for m in models]

    def emit_block(full: list[np.ndarray], k_lo: int, k_hi: int) -> None:
        """Hand chunk rows ``k_lo .. k_hi - 1`` of the full-rate block to the filter, or thin them
        into the kept rows (no filter); nothing to do when the kernel writes the kept rows itself."""
        if k_hi <= k_lo:
            return
        pipeline.submit(k_hi - k_lo)
        if write_full and fir is None:
            for b in range(B):
                for out, buf in zip((out_x, out_v, out_a), full, strict=True):
                    if out.shape[1] and buf.shape[1]:
                        thin_rows(out[b], i_start + k_lo, buf[b, : k_hi - k_lo], output_every)
            thinned[0] = (i_start + k_hi - 1) // output_every + 1

    try:
        while True:
            k_first = 1 if i_start == 0 else 0
            slots, kstep, nsw, te = packed.terms(terms)
            if not exact:
                kinv_t, fstate, kstate, ug, gug = packed.states()
            failed = np.full(B, -1, np.int64)
            p = packed
            rows = F.shape[1]
            for k_lo in range(k_first, rows, sub):
                k_hi = min(rows, k_lo + sub)
                full = pipeline.buffers()
                if exact:
                    for b, m in enumerate(models):
                        if failed[b] < 0:
                            _exponential_rows(m, b, Z[b], A[b], fprev[b], F[b if F.shape[0] > 1 else 0], k_lo, k_hi,
                                              i_start, t0, dt, slots[b], output_every, out_x[b], out_v[b], out_a[b],
                                              store_acceleration, stats[b], write_full, [buf[b] for buf in full],
                                              bad, ev[b], failed)
                else:
                    newmark_chunk(X, V, A, F, k_lo, i_start, slots, kinv_t, fstate, te, p.use_te, p.gvec, p.n_mesh,
                                   p.m_diag, p.m_off, p.m_ptr, p.m_idx, p.m_val, p.c_diag, p.c_dense, p.use_c_dense,
                                   p.c_rows, p.c_ptr, p.c_idx, p.c_val, *co, dt, gamma, output_every, out_x, out_v,
                                   out_a, store_acceleration, wk, failed, steps_outer, kstep, nsw, kstate, ug, gug,
                                   p.minv_g, p.preload, kprev, eprev, k_hi, write_full, k_lo, *full, stats)
                if np.any(failed >= 0):
                    # the block's steps before the first failure are real: filtered or thinned as any
                    # (the partial result then ends at the failure wherever the chunks end)
                    emit_block(full, k_lo, int(np.min(failed[failed >= 0])))
                    break
                emit_block(full, k_lo, k_hi)
                for b, rec in enumerate(recorders):
                    if rec is not None:
                        te_b = terms[b][3]
                        src = (full[0][b, : k_hi - k_lo], full[1][b, : k_hi - k_lo]) if write_full else (
                            out_x[b, i_start + k_lo : i_start + k_hi], out_v[b, i_start + k_lo : i_start + k_hi])
                        rec.push(i_start + k_lo, *src, terms[b][1][k_lo:k_hi],
                                 te_b[k_lo:k_hi] if models[b].use_te else None)
            if np.any(failed >= 0):  # the earliest failure (lowest system index on a tie)
                pipeline.drain()  # the rows filtered so far are the partial result's
                b = int(np.argmin(np.where(failed >= 0, failed, np.iinfo(np.int64).max)))
                k = int(failed[b])
                slots_b, _, _, te_b = terms[b]
                if exact:
                    raise fail(b, i_start + k, [[bad[:n], bad[n:]]])
                raise fail(b, i_start + k, models[b].replay(
                    X[b], V[b], A[b], F[b if F.shape[0] > 1 else 0, k], int(slots_b[k]),
                    te_b[k] if models[b].use_te else te_b, co, dt, gamma))
            if on_chunk is not None and i_stop > 1:
                on_chunk(i_stop - 1, n_steps)
            if i_stop > n_steps:
                break
            i_start, i_stop = i_stop, min(i_stop + chunk_steps, n_steps + 1)
            F = force_rows(i_start, i_stop)
            terms = chunk_terms(i_start, i_stop)
        pipeline.drain()
    except BaseException:
        pipeline.abandon()  # unwinding (an interrupt, a failure): not waited for
        raise
    pipeline.close()
    if exact:  # the mesh stiffness of the last state (the exact scheme has no step average)
        for b, m in enumerate(models):
            kprev[b, : m.n_mesh] = m.cache.kstate[int(terms[b][0][-1]), : m.n_mesh]
    for decs in decimators:
        for dec in decs:
            dec.finish()
    recorded = [None if rec is None else rec.finish(out_x[b], out_v[b]) for b, rec in enumerate(recorders)]
    idx = np.arange(n_out, dtype=np.int64) * output_every
    return [NewmarkResult(
        time=t0 + idx * dt, displacement=out_x[b], velocity=out_v[b],
        acceleration=out_a[b] if store_acceleration else None, x_final=X[b].copy(), v_final=V[b].copy(),
        a_final=A[b].copy(), t_final=t0 + n_steps * dt, steps=n_steps, factorizations=models[b].cache.count,
        step_indices=idx, mesh_stiffness_final=kprev[b, : models[b].n_mesh].copy() if models[b].n_mesh else None,
        block_stats=BlockStats(*(stats[b, :, :, c] for c in range(4)), output_every, n_steps),
        filter_attrs={} if fir is None else fir.describe(dt),
        link_forces=None if recorded[b] is None else recorded[b][0],
        link_stats=None if recorded[b] is None else recorded[b][1])
        for b in range(B)]


def shared_chunk_terms(models: Sequence[SystemModel], t0: float, dt: float, i_start: int,
                       i_stop: int) -> list[tuple[np.ndarray, ...]]:
    """Each model's :meth:`SystemModel.chunk_terms`, computed once for the models whose meshes switch
    alike (equal :meth:`~SystemModel.schedule_key`: a batch of machines that differ in a shaft
    stiffness or an inertia, not in speed or mesh) and whose caches know the same states: the later
    ones add the states the first one's chunk added, in its order, and take its terms, which are
    then theirs bitwise (the schedule reads nothing else)."""
    out: list[tuple[np.ndarray, ...]] = []
    first: dict[tuple, int] = {}
    for b, m in enumerate(models):
        key = m.schedule_key()
        j = None if key is None else first.get((key, m.known_states()))
        if j is None:
            if key is not None:
                first[(key, m.known_states())] = b
            out.append(m.chunk_terms(t0, dt, i_start, i_stop))
        else:
            m.adopt_states(models[j])
            out.append(out[j])
    return out


def record_first_step(X: np.ndarray, V: np.ndarray, A: np.ndarray, kprev: np.ndarray, eprev: np.ndarray, *,
                      recorders: Sequence[LinkRecorder | None], out_x: np.ndarray, out_v: np.ndarray,
                      out_a: np.ndarray | None, stats: np.ndarray, decimators: Sequence[Sequence[FirDecimator]],
                      fail: Callable[..., Exception]) -> None:
    """Step 0 of B systems (or realisations) ``(B, n)`` into every output: the link recorders (with
    each one's mesh stiffness ``kprev[b]`` and TE ``eprev[b]``), the kept rows, the full-rate
    statistics and the FIR decimators; a non-finite initial acceleration raises ``fail(b, 0, ...)``."""
    for b, rec in enumerate(recorders):
        if rec is not None:
            rec.push(0, X[b][None], V[b][None], kprev[b][None], eprev[b][None])
    out_x[:, 0] = X
    out_v[:, 0] = V
    if out_a is not None:
        out_a[:, 0] = A
    for b in range(X.shape[0]):
        if not np.all(np.isfinite(A[b])):
            raise fail(b, 0, [[A[b]]])
    stats[:, 0] = np.stack([X, X * X, X, X], axis=-1)
    for b, decs in enumerate(decimators):
        for dec, state in zip(decs, (X, V, A), strict=False):
            dec.push(state[b][None])


def _exponential_rows(m: SystemModel, b: int, z: np.ndarray, a: np.ndarray, fprev: np.ndarray, F: np.ndarray,
                      k_lo: int, k_hi: int, i_start: int, t0: float, dt: float, slots: np.ndarray, output_every: int,
                      out_x: np.ndarray, out_v: np.ndarray, out_a: np.ndarray, store_a: bool, stats: np.ndarray,
                      write_full: bool, full: list[np.ndarray], bad: np.ndarray, ev: np.ndarray,
                      failed: np.ndarray) -> None:
    """Rows ``k_lo .. k_hi - 1`` of system ``b`` by the exponential kernel; a state first met inside a
    step is cached and the kernel resumed; a non-finite state sets ``failed[b]`` (new state in ``bad``)."""
    cache, mesh = m.cache, m.mesh
    if mesh is None:
        g, phase, duty, freq, te_amp = np.zeros((0, m.n)), np.zeros(0), np.zeros(0), 0.0, 0.0
        for arr in (g, phase, duty):  # read-only as a mesh's arrays: one numba specialization of the kernel
            arr.setflags(write=False)
    else:
        g, phase, duty, freq, te_amp = mesh.vectors, mesh.phase, mesh.duty, mesh.frequency_hz, mesh.te_amplitude
    k = k_lo
    while True:
        kind, k, code = exponential_chunk(
            z, a, fprev, F, k, k_hi, i_start, t0, dt, slots, cache.levels, cache.rmat, cache.fstate,
            cache.kstate, cache.known, cache.count, g, m.n_mesh, m.use_te, te_amp, phase, duty, freq,
            output_every, out_x, out_v, out_a, store_a, stats, write_full, k_lo, *full, bad, ev)
        if kind == 1:
            cache.add(int(code))
            continue
        if kind == 2:
            failed[b] = k
        return


def _coefficients(beta: float, gamma: float, dt: float) -> tuple[float, ...]:
    """Newmark's a0 .. a5 (module docstring)."""
    return (1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt), 1.0 / (2.0 * beta) - 1.0,
            gamma / beta - 1.0, dt * (gamma / (2.0 * beta) - 1.0))


def integrate(M: np.ndarray, C: np.ndarray, K_base: np.ndarray,
              force: np.ndarray | ForceCallable, dt: float, n_steps: int, *,
              mesh: MeshVariation | None = None, beta: float = 0.25, gamma: float = 0.5,
              x0: np.ndarray | None = None, v0: np.ndarray | None = None,
              a0: np.ndarray | None = None, t0: float = 0.0, output_every: int = 1,
              chunk_steps: int = 65536, store_acceleration: bool = False,
              on_chunk: Callable[[int, int], None] | None = None,
              mesh_stiffness0: np.ndarray | None = None, output_filter: str = "none",
              links: LinkProbe | None = None, scheme: str = "newmark",
              solver: str = "auto") -> NewmarkResult:
    """Integrate ``M y'' + C y' + K(t) y = f(t) (+ mesh forcing)`` with Newmark-beta.

    Args:
        M, C, K_base: ``(n, n)`` symmetric mass (kg, kg*m^2), damping and stiffness matrices
            (dense arrays or scipy.sparse). M must be positive definite. ``K_base`` contains the
            mean mesh stiffness; ``mesh`` adds the variation about it.
        force: the external force (N, N*m): an ``(n_steps + 1, n)`` array whose row ``i`` is the
            force at ``t0 + i dt``, or a callable ``force(i_start, i_stop)`` returning the rows of
            steps ``i_start .. i_stop - 1`` (called in chunks of ``chunk_steps`` rows, in order).
        dt: time step (s), > 0. Step ``i`` is at ``t0 + i dt``.
        n_steps: number of steps (>= 0).
        mesh: time-varying mesh stiffness (and its parametric/TE forcing), or None for constant K.
        beta, gamma: Newmark parameters, ``0 < beta <= 1/2``, ``1/2 <= gamma <= 1``. The default
            average acceleration (1/4, 1/2) is unconditionally stable and non-dissipative;
            ``2 beta < gamma`` is only conditionally stable.
        x0, v0: initial displacement and velocity (default zero), about the static equilibrium.
        a0: initial acceleration; by default from the equation of motion at ``t0``,
            ``M^-1 (f(t0) + f_mesh(t0) - C v0 - K(t0) x0)``. Pass the previous ``a_final``
            (see :meth:`NewmarkResult.continuation`) to continue a run exactly.
        t0: initial time (s).
        output_every: keep step 0 and every ``output_every``-th step in the output arrays.
        chunk_steps: steps per kernel call (force rows requested at a time); does not change
            the result.
        store_acceleration: also keep the acceleration of the output steps.
        on_chunk: progress callback ``on_chunk(done_steps, n_steps)`` after each chunk.
        mesh_stiffness0: ``(m,)`` the mesh stiffness ``a0`` is consistent with (default: the
            contact state at ``t0``); :meth:`NewmarkResult.continuation` passes the last step's.
        output_filter: ``"none"`` keeps every ``output_every``-th step as it is; ``"fir"``
            low-pass filters every step (:mod:`tbmdyn.analysis.newmark.decimate`) before thinning.
            Either way :attr:`NewmarkResult.block_stats` holds the full-rate statistics.
        links: link forces to record (:class:`~tbmdyn.analysis.newmark.links.LinkProbe`):
            every step's force, its full-rate statistics and the output rows (thinned or
            filtered as the states) in :attr:`NewmarkResult.link_forces` and ``link_stats``.
        scheme: ``"newmark"`` (default) or ``"exponential"``: exact propagation of each linear
            piece between the mesh switch instants (:mod:`tbmdyn.analysis.newmark.exponential`),
            the force a first-order hold of its rows; ``beta``, ``gamma`` and ``a0`` are then
            unused (the acceleration follows from the state).
        solver: ``"dense"`` (cached inverses of K_hat, the kernel of the 64-DOF machine),
            ``"sparse"`` (cached sparse LU factors, :mod:`tbmdyn.analysis.newmark.sparse`), or
            ``"auto"``: with the ``"newmark"`` scheme, sparse from ``SPARSE_MIN_DOF`` DOFs on when
            K_hat is sparse (:func:`~tbmdyn.analysis.newmark.sparse.use_sparse`; the crossover
            measured by ``benchmarks/bench_dof_scaling.py``), the FIR filter and the link forces
            included. Both give the same result to rounding. :func:`integrate_batch` and the
            seeds' product (:func:`~tbmdyn.analysis.newmark.seeds.integrate_seeds`) always take
            the dense path: correct at any size, at the dense cost.

    Mesh switching: a mesh that switches inside a step uses its time average over the step
    (docs/model.md §4), which keeps the scheme second order.

    Returns:
        :class:`NewmarkResult`.

    Raises:
        ValueError: bad inputs (shapes, symmetry, dt, beta/gamma, non-finite force, singular K_hat).
        NonFiniteResponse: the state became NaN/inf; carries ``dof_index`` and ``time``.
    """
    if solver not in ("auto", "dense", "sparse"):
        raise ValueError(f"solver: expected 'auto', 'dense' or 'sparse', got {solver!r}")
    output_filter = _check_filter(output_filter)
    scheme = _check_scheme(scheme)
    if solver == "sparse" and scheme != "newmark":
        raise ValueError("solver='sparse' runs the 'newmark' scheme only")
    if solver == "sparse" or (solver == "auto" and scheme == "newmark" and use_sparse(M, C, K_base, mesh)):
        settings = _settings(dt, n_steps, output_every, chunk_steps, beta, gamma, t0)
        return integrate_sparse(M, C, K_base, force, **settings, mesh=mesh, x0=x0, v0=v0, a0=a0,
                                store_acceleration=store_acceleration, on_chunk=on_chunk,
                                mesh_stiffness0=mesh_stiffness0, output_filter=output_filter, links=links)
    model = SystemModel(M, C, K_base, mesh, x0, v0, a0, mesh_stiffness0)
    settings = _settings(dt, n_steps, output_every, chunk_steps, beta, gamma, t0)
    return _integrate([model], force, **settings, store_acceleration=store_acceleration, on_chunk=on_chunk,
                      batch=False, output_filter=_check_filter(output_filter),
                      links=None if links is None else [links], scheme=scheme)[0]


def integrate_batch(systems: Sequence[BatchSystem | tuple | Mapping[str, object]],
                    force: np.ndarray | ForceCallable, dt: float, n_steps: int, *, beta: float = 0.25,
                    gamma: float = 0.5, t0: float = 0.0, output_every: int = 1, chunk_steps: int = 65536,
                    store_acceleration: bool = False, on_chunk: Callable[[int, int], None] | None = None,
                    loop: str = "systems", output_filter: str = "none",
                    links: Sequence[LinkProbe | None] | None = None, scheme: str = "newmark") -> list[NewmarkResult]:
    """Integrate several systems through the same force in one kernel: :func:`integrate` for each.

    The result of system ``b`` is bitwise that of ``integrate(M_b, C_b, K_base_b, force, ...,
    mesh=mesh_b, x0=x0_b, v0=v0_b, a0=a0_b)``: every system does the same floating-point operations.
    The shared time grid (``dt``, ``n_steps``, ``t0``), Newmark parameters and output settings are
    those of :func:`integrate`.

    Args:
        systems: B systems with the same number of DOFs ``n``, each a :class:`BatchSystem` or a
            tuple ``(M, C, K_base[, mesh, x0, v0, a0])`` (or a mapping with those keys). Each keeps its
            own contact-state schedule and cache, so the meshes may differ in count, frequency,
            duty, phase and TE (or be None).
        force: as in :func:`integrate`, read once per chunk for all systems: ``(rows, n)`` rows
            are shared by every system; the callable (or the array, then ``(B, n_steps + 1, n)``)
            may instead give ``(B, rows, n)``, one set of rows per system.
        loop: ``"systems"`` (default) runs each system through the whole chunk in turn (its
            cached inverses stay in cache from step to step); ``"steps"`` runs the systems one
            after the other inside each step (a shared force row is read once per step). The
            result is the same; on the default machine (64 DOFs, B = 4, 8) the two are within a
            few per cent, ``"systems"`` ahead (``benchmarks/bench_batch.py``).
        links: one link probe (or None) per system, as in :func:`integrate`.
        scheme: as in :func:`integrate` (the exponential scheme runs the systems one after the other).

    Returns:
        One :class:`NewmarkResult` per system, in order.

    Raises:
        ValueError: bad inputs (messages of :func:`integrate`, prefixed ``systems[b]:`` for a
            system's own), or systems of different sizes.
        NonFiniteResponse: the earliest non-finite state (lowest system index on a tie); its
            ``system`` attribute is the index, ``partial`` that system's output before it.
    """
    if isinstance(systems, BatchSystem | Mapping) or not len(systems):
        raise ValueError("systems: expected a non-empty sequence of (M, C, K_base[, mesh, x0, v0, a0])")
    if loop not in ("steps", "systems"):
        raise ValueError(f"loop: must be 'steps' or 'systems', got {loop!r}")
    models = []
    for b, item in enumerate(systems):
        try:
            spec = BatchSystem(**item) if isinstance(item, Mapping) else BatchSystem(*item)
        except TypeError as exc:
            raise ValueError(f"systems[{b}]: expected (M, C, K_base[, mesh, x0, v0, a0]) ({exc})") from None
        try:
            models.append(SystemModel(*spec))
        except ValueError as exc:
            raise ValueError(f"systems[{b}]: {exc}") from None
        if models[b].n != models[0].n:
            raise ValueError(f"systems[{b}]: has {models[b].n} DOFs, systems[0] has {models[0].n}; the "
                             "systems of a batch share one force, so they need the same size")
    settings = _settings(dt, n_steps, output_every, chunk_steps, beta, gamma, t0)
    return _integrate(models, force, **settings, store_acceleration=store_acceleration, on_chunk=on_chunk,
                      batch=True, steps_outer=loop == "steps", output_filter=_check_filter(output_filter),
                      links=links, scheme=_check_scheme(scheme))


def _check_filter(output_filter: str) -> str:
    if output_filter not in ("none", "fir"):
        raise ValueError(f"output_filter: must be 'none' or 'fir', got {output_filter!r}")
    return output_filter


def _check_scheme(scheme: str) -> str:
    if scheme not in ("newmark", "exponential"):
        raise ValueError(f"scheme: must be 'newmark' or 'exponential', got {scheme!r}")
    return scheme
