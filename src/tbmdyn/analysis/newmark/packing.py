"""Systems in kernel form: validated dense matrices, M and C split for the per-step products
(CSR, SELL-4), the per-contact-state cache of effective-stiffness inverses, and the stacking of
several systems for one kernel call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from tbmdyn.analysis.newmark.kernels import contact_slots
from tbmdyn.analysis.newmark.problem import (
    DENSE_C_FRACTION,
    MeshVariation,
    as_float_array,
)


def dense_matrix(A: object, name: str) -> np.ndarray:
    if hasattr(A, "toarray"):  # scipy.sparse
        A = A.toarray()  # type: ignore[union-attr]
    arr = np.array(A, dtype=np.float64, copy=True)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ValueError(f"{name}: expected a square 2-D matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: entries must be finite")
    scale = float(np.max(np.abs(arr))) if arr.size else 0.0
    asym = float(np.max(np.abs(arr - arr.T))) if arr.size else 0.0
    if asym > 1e-10 * scale:
        i, j = np.unravel_index(int(np.argmax(np.abs(arr - arr.T))), arr.shape)
        raise ValueError(f"{name}: must be symmetric; |{name}[{i},{j}] - {name}[{j},{i}]| = "
                         f"{asym:.3g} (largest entry {scale:.3g})")
    return 0.5 * (arr + arr.T)


def csr_arrays(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = np.nonzero(A)
    ptr = np.zeros(A.shape[0] + 1, dtype=np.int64)
    np.add.at(ptr, rows + 1, 1)
    return np.cumsum(ptr), cols.astype(np.int64), np.ascontiguousarray(A[rows, cols])


def sell4_arrays(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sliced ELLPACK, slice height 4, rows sorted by length: (rows, ptr, idx, val).

    Slice ``s`` holds rows ``rows[s]``; its entries ``q in ptr[s]:ptr[s+1]`` have values
    ``val[q, r]`` at columns ``idx[q, r]`` of row ``rows[s, r]``. Padding has value 0 (and
    column 0; padding rows, when ``n`` is not a multiple of 4, are row 0 with no entries).
    """
    n = A.shape[0]
    lengths = np.count_nonzero(A, axis=1) if n else np.zeros(0, np.int64)
    order = np.argsort(-lengths, kind="stable")
    n_slices = (n + 3) // 4
    rows = np.zeros((n_slices, 4), np.int64)
    ptr = np.zeros(n_slices + 1, np.int64)
    vals, cols = [], []
    for sl in range(n_slices):
        members = order[4 * sl : 4 * sl + 4]
        rows[sl, : len(members)] = members
        width = int(lengths[members].max()) if len(members) else 0
        v = np.zeros((width, 4))
        c = np.zeros((width, 4), np.int64)
        for r, row in enumerate(members):
            nz = np.flatnonzero(A[row])
            v[: len(nz), r] = A[row, nz]
            c[: len(nz), r] = nz
        vals.append(v)
        cols.append(c)
        ptr[sl + 1] = ptr[sl] + width
    val = np.ascontiguousarray(np.concatenate(vals)) if vals else np.zeros((0, 4))
    idx = np.ascontiguousarray(np.concatenate(cols)) if cols else np.zeros((0, 4), np.int64)
    return rows, ptr, idx, val


def check_int(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def check_float(value: object, name: str) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return out


def check_force_rows(rows: np.ndarray, i_start: int, n: int, t0: float, dt: float,
                      n_systems: int = 0) -> np.ndarray:
    """Force rows as a writeable C array ``(1, rows, n)``; ``(n_systems, rows, n)`` is also taken
    when ``n_systems`` (per-system rows of a batch)."""
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    if not rows.flags.writeable:  # one numba specialization for all calls
        rows = rows.copy()
    if rows.ndim == 2 and rows.shape[1] == n:
        rows = rows[None]
    elif not (n_systems and rows.ndim == 3 and rows.shape[0] == n_systems and rows.shape[2] == n):
        expected = f"(rows, {n})" + (f" or ({n_systems}, rows, {n})" if n_systems else "")
        raise ValueError(f"force: rows {i_start}..: expected shape {expected}, got {rows.shape}")
    if not np.all(np.isfinite(rows)):
        r, b, c = np.argwhere(~np.isfinite(rows.transpose(1, 0, 2)))[0]
        where = f" of system {b}" if rows.shape[0] > 1 else ""
        raise ValueError(f"force: not finite at step {i_start + r} (t = {t0 + (i_start + r) * dt:.6g}"
                         f" s), DOF {c}{where}")
    return rows


def first_bad_dof(stages: list[list[np.ndarray]]) -> int:
    """Lowest DOF index that is infinite (else NaN) in the first stage with a non-finite value."""
    for stage in stages:
        inf = np.zeros(stage[0].shape, bool)
        nan = np.zeros(stage[0].shape, bool)
        for arr in stage:
            inf |= np.isinf(arr)
            nan |= np.isnan(arr)
        if inf.any():
            return int(np.flatnonzero(inf)[0])
        if nan.any():
            return int(np.flatnonzero(nan)[0])
    return 0


class StateCache:
    """Lazily built per-contact-state inverse of K_hat, parametric force, mesh stiffnesses and
    the Woodbury terms ``K_hat^-1 g_j`` and ``G K_hat^-1 G^T`` of the switching correction."""

    def __init__(self, K_hat_base: np.ndarray, mesh: MeshVariation | None, n: int):
        self.K_hat_base = K_hat_base
        self.mesh = mesh
        self.n = n
        self.m = 0 if mesh is None else mesh.n_meshes
        self.count = 0
        cap = 1 if mesh is None else 2 * mesh.n_meshes + 2
        m1 = max(self.m, 1)
        self.known = np.zeros(cap, np.int64)  # contact-state bitmask of each slot
        self.kinv_t = np.zeros((cap, n, n))  # transpose of K_hat^-1 of each slot
        self.fstate = np.zeros((cap, n))  # parametric force -sum_j dk_j p_j g_j of each slot
        self.kstate = np.zeros((cap, m1))  # each mesh's stiffness in the slot's state
        self.ug = np.zeros((cap, m1, n))  # K_hat^-1 g_j
        self.gug = np.zeros((cap, m1, m1))  # g_i^T K_hat^-1 g_j

    def add(self, code: int) -> int:
        """Invert K_hat of contact state ``code`` into a new slot; returns the slot."""
        slot = self.count
        if slot == self.kinv_t.shape[0]:
            grow = self.kinv_t.shape[0]
            for name in ("known", "kinv_t", "fstate", "kstate", "ug", "gug"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros((grow, *arr.shape[1:]), arr.dtype)]))
        K_hat = self.K_hat_base.copy()
        mesh = self.mesh
        if mesh is not None and mesh.n_meshes:
            bits = ((code >> np.arange(mesh.n_meshes)) & 1).astype(bool)
            k_state = np.where(bits, mesh.k_high, mesh.k_low)
            dk = k_state - mesh.k_mean
            g = mesh.vectors
            K_hat += g.T @ (dk[:, None] * g)
            self.fstate[slot] = -(dk * mesh.preload) @ g
            self.kstate[slot] = k_state
        try:
            inv = np.linalg.inv(K_hat)
        except np.linalg.LinAlgError:
            raise ValueError(f"K_hat = K + a0 M + a1 C is singular in contact state {code:#x}; "
                             "check K, M, C and dt") from None
        if not np.all(np.isfinite(inv)):
            raise ValueError(f"K_hat is numerically singular in contact state {code:#x}")
        self.kinv_t[slot] = inv.T
        if mesh is not None and mesh.n_meshes:
            self.ug[slot] = (inv @ mesh.vectors.T).T
            self.gug[slot] = mesh.vectors @ self.ug[slot].T
        self.known[slot] = code
        self.count += 1
        return slot


class SystemModel:
    """One system in kernel form: validated matrices, M and C split for the per-step products,
    the initial state and (after :meth:`start`) the per-contact-state cache."""

    def __init__(self, M: object, C: object, K_base: object, mesh: MeshVariation | None,
                 x0: np.ndarray | None, v0: np.ndarray | None, a0: np.ndarray | None,
                 k0: np.ndarray | None = None):
        Md = dense_matrix(M, "M")
        n = Md.shape[0]
        Cd = dense_matrix(C, "C")
        Kd = dense_matrix(K_base, "K_base")
        if Cd.shape != (n, n) or Kd.shape != (n, n):
            raise ValueError(f"M, C, K_base must have the same shape; got {Md.shape}, {Cd.shape}, "
                             f"{Kd.shape}")
        self.x = np.zeros(n) if x0 is None else as_float_array(x0, "x0", (n,))
        self.v = np.zeros(n) if v0 is None else as_float_array(v0, "v0", (n,))
        self.a0 = None if a0 is None else as_float_array(a0, "a0", (n,))
        if mesh is not None:
            if not isinstance(mesh, MeshVariation):
                raise ValueError(f"mesh: expected a MeshVariation or None, got {type(mesh).__name__}")
            if mesh.vectors.shape[1] != n:
                raise ValueError(f"mesh.vectors: expected {n} columns (DOFs), got "
                                 f"{mesh.vectors.shape[1]}")
            if mesh.n_meshes == 0:
                mesh = None
        m_diag = np.ascontiguousarray(np.diag(Md))
        self.m_is_diag = bool(np.count_nonzero(Md - np.diag(m_diag)) == 0)
        if self.m_is_diag:
            if np.any(m_diag <= 0.0):
                raise ValueError(f"M: must be positive definite; diagonal entry "
                                 f"{int(np.argmin(m_diag))} is {m_diag.min():.3g}")
        else:
            try:
                np.linalg.cholesky(Md)
            except np.linalg.LinAlgError:
                raise ValueError("M: must be symmetric positive definite") from None
        self.m_diag = m_diag
        self.m_ptr, self.m_idx, self.m_val = csr_arrays(Md - np.diag(m_diag))
        self.c_diag = np.ascontiguousarray(np.diag(Cd))
        c_offdiag = Cd - np.diag(self.c_diag)
        if np.count_nonzero(c_offdiag) > DENSE_C_FRACTION * n * n:
            self.c_dense = np.ascontiguousarray(c_offdiag.T)
            self.c_rows, self.c_ptr, self.c_idx, self.c_val = sell4_arrays(np.zeros((0, 0)))
        else:
            self.c_dense = np.zeros((0, n))
            self.c_rows, self.c_ptr, self.c_idx, self.c_val = sell4_arrays(c_offdiag)
        self.n, self.M, self.C, self.K, self.mesh = n, Md, Cd, Kd, mesh
        self.use_te = mesh is not None and mesh.te_amplitude != 0.0
        self.n_mesh = 0 if mesh is None else mesh.n_meshes
        self.gvec = np.zeros((0, n)) if mesh is None else np.array(mesh.vectors)
        self.no_te = np.zeros((0, max(self.n_mesh, 1)))
        self.minv_g = (np.zeros((0, n)) if mesh is None else
                       (mesh.vectors / m_diag if self.m_is_diag else np.linalg.solve(Md, mesh.vectors.T).T))
        self.preload = np.zeros(0) if mesh is None else np.array(mesh.preload)
        self.k0 = None if mesh is None or k0 is None else as_float_array(k0, "mesh_stiffness0", (mesh.n_meshes,))
        self.kprev = np.zeros(max(self.n_mesh, 1))  # the mesh stiffness the acceleration is consistent with
        self.eprev = np.zeros(max(self.n_mesh, 1))  # the TE at the last step
        self.cache: StateCache | None = None

    def start(self, c0: float, c1: float) -> None:
        """The contact-state cache of K_hat = K + c0 M + c1 C."""
        self.cache = StateCache(self.K + c0 * self.M + c1 * self.C, self.mesh, self.n)
        if self.mesh is None:
            self.cache.add(0)

    def chunk_terms(self, t0: float, dt: float, i_start: int, i_stop: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-step contact-state slots, step stiffnesses, switching counts and TE values for steps
        i_start..i_stop-1 (:func:`contact_slots`)."""
        mesh, cache = self.mesh, self.cache
        rows = i_stop - i_start
        if mesh is None:
            return (np.zeros(rows, np.int64), np.zeros((rows, 1)), np.zeros(rows, np.int64), self.no_te)
        slots = np.empty(rows, np.int64)
        kstep = np.empty((rows, self.n_mesh))
        nsw = np.empty(rows, np.int64)
        te = np.empty((rows, self.n_mesh)) if self.use_te else self.no_te
        k = 0
        while True:
            k, code = contact_slots(t0, dt, i_start, mesh.frequency_hz, mesh.phase, mesh.duty,
                                     mesh.k_high, mesh.k_low, mesh.te_amplitude, cache.known,
                                     cache.count, k, slots, kstep, nsw, te)
            if k < 0:
                return slots, kstep, nsw, te
            cache.add(code)

    def schedule_key(self) -> tuple | None:
        """What :meth:`chunk_terms` gives besides this cache's known states: the meshes' timing
        (frequency, phases, duties), their two stiffnesses and the TE amplitude, as plain data;
        None without meshes (nothing to share)."""
        mesh = self.mesh
        if mesh is None:
            return None
        return (mesh.frequency_hz, mesh.phase.tobytes(), mesh.duty.tobytes(), mesh.k_high.tobytes(),
                mesh.k_low.tobytes(), mesh.te_amplitude, self.use_te)

    def known_states(self) -> bytes:
        """The contact states of the cache's slots, in slot order (the slots :meth:`chunk_terms` gives)."""
        return self.cache.known[: self.cache.count].tobytes()

    def adopt_states(self, other: SystemModel) -> None:
        """Add to this cache the states ``other``'s has beyond it, in ``other``'s slot order (the
        caches had the same states): ``other``'s :meth:`chunk_terms` are then this model's too."""
        for code in other.cache.known[self.cache.count: other.cache.count]:
            self.cache.add(int(code))

    def initial_acceleration(self, f0: np.ndarray, slot: int, te: np.ndarray, t0: float) -> np.ndarray:
        """``a0`` if given, else ``M^-1 (f(t0) + f_mesh(t0) - C v0 - K(t0) x0)``.

        Sets the mesh stiffness the acceleration is consistent with (``kprev``): the state at
        ``t0``, or ``mesh_stiffness0`` when continuing a run.
        """
        mesh, x = self.mesh, self.x
        if mesh is not None:
            k_t0 = mesh.stiffness_at(np.array([t0]))[0]
            self.kprev[: self.n_mesh] = k_t0 if self.k0 is None else self.k0
            if self.use_te:
                self.eprev[: self.n_mesh] = te[0]
        if self.a0 is not None:
            return self.a0.copy()
        rhs = f0 + self.cache.fstate[slot] - self.C @ self.v - self.K @ x
        if mesh is not None:
            dk = k_t0 - mesh.k_mean
            rhs -= mesh.vectors.T @ (dk * (mesh.vectors @ x))
            if self.use_te:
                rhs += mesh.vectors.T @ (k_t0 * te[0])
        return np.linalg.solve(self.M, rhs) if not self.m_is_diag else rhs / self.m_diag

    def replay(self, x: np.ndarray, v: np.ndarray, a: np.ndarray, frow: np.ndarray, slot: int,
               te_row: np.ndarray, co: tuple[float, ...], dt: float, gamma: float) -> list[list[np.ndarray]]:
        """Recompute one step stage by stage (sparse products: no 0 * inf smearing)."""
        from scipy import sparse

        c0, c1, c2, c3, c4, c5 = co
        with np.errstate(all="ignore"):
            w = c0 * x + c2 * v + c3 * a
            u = c1 * x + c4 * v + c5 * a
            fh = frow + self.cache.fstate[slot] + sparse.csr_matrix(self.M) @ w + sparse.csr_matrix(self.C) @ u
            if self.use_te:
                fh = fh + sparse.csr_matrix(self.gvec.T) @ (self.cache.kstate[slot, : self.n_mesh] * te_row)
            xn = self.cache.kinv_t[slot].T @ fh
            an = c0 * (xn - x) - c2 * v - c3 * a
            vn = v + dt * ((1.0 - gamma) * a + gamma * an)
        return [[w, u], [fh], [xn, vn, an]]


class PackedSystems:
    """The per-system arrays of the models stacked (leading axis B) for :func:`newmark_chunk`.

    CSR and SELL-4 entries are concatenated, each system's pointers offset into them; mesh
    vectors are padded to the largest mesh count. The contact-state arrays are restacked (by
    :meth:`states`) whenever a cache has grown; a single model's are used in place.
    """

    def __init__(self, models: Sequence[SystemModel]):
        n = models[0].n
        self.models = models
        self.m_diag = np.stack([m.m_diag for m in models])
        self.m_off = np.array([not m.m_is_diag for m in models])
        self.m_ptr, self.m_idx, self.m_val = self._concat([(m.m_ptr, m.m_idx, m.m_val) for m in models])
        self.c_diag = np.stack([m.c_diag for m in models])
        self.use_c_dense = np.array([m.c_dense.shape[0] > 0 for m in models])
        self.c_dense = np.zeros((len(models), n if self.use_c_dense.any() else 0, n))
        slices = (n + 3) // 4
        self.c_rows = np.zeros((len(models), slices, 4), np.int64)
        sell = []
        for b, m in enumerate(models):
            if self.use_c_dense[b]:
                self.c_dense[b] = m.c_dense
                sell.append((np.zeros(slices + 1, np.int64), m.c_idx, m.c_val))
            else:
                self.c_rows[b] = m.c_rows
                sell.append((m.c_ptr, m.c_idx, m.c_val))
        self.c_ptr, self.c_idx, self.c_val = self._concat(sell)
        self.n_mesh = np.array([m.n_mesh for m in models], np.int64)
        self.m_max = max(1, int(self.n_mesh.max()))
        self.gvec = np.zeros((len(models), self.m_max, n))
        for b, m in enumerate(models):
            self.gvec[b, : m.n_mesh] = m.gvec
        self.use_te = np.array([m.use_te for m in models])
        self.minv_g = np.zeros((len(models), self.m_max, n))
        self.preload = np.zeros((len(models), self.m_max))
        for b, m in enumerate(models):
            self.minv_g[b, : m.n_mesh] = m.minv_g
            self.preload[b, : m.n_mesh] = m.preload
        self._counts: list[int] = []

    @staticmethod
    def _concat(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]):
        """Stack pointers (offset by the entries before) and concatenate index and value arrays."""
        offsets = np.cumsum([0] + [len(idx) for _, idx, _ in parts[:-1]])
        ptr = np.stack([p + off for (p, _, _), off in zip(parts, offsets, strict=True)])
        return (ptr, np.ascontiguousarray(np.concatenate([idx for _, idx, _ in parts])),
                np.ascontiguousarray(np.concatenate([val for _, _, val in parts])))

    def states(self) -> tuple[np.ndarray, ...]:
        """``kinv_t (B, cap, n, n)``, ``fstate (B, cap, n)``, ``kstate (B, cap, m)``,
        ``ug (B, cap, m, n)`` and ``gug (B, cap, m, m)`` of the caches as they are now."""
        names = ("kinv_t", "fstate", "kstate", "ug", "gug")
        if len(self.models) == 1:
            cache = self.models[0].cache
            return tuple(getattr(cache, name)[None] for name in names)
        counts = [m.cache.count for m in self.models]
        if counts != self._counts:
            cap = max(counts)
            n, mm = self.models[0].n, self.m_max
            shapes = {"kinv_t": (n, n), "fstate": (n,), "kstate": (mm,), "ug": (mm, n), "gug": (mm, mm)}
            self._states = {}
            for name in names:
                arr = np.zeros((len(self.models), cap, *shapes[name]))
                for b, m in enumerate(self.models):
                    part = getattr(m.cache, name)[: m.cache.count]
                    arr[b, : m.cache.count][(..., *(slice(0, d) for d in part.shape[1:]))] = part
                self._states[name] = arr
            self._counts = counts
        return tuple(self._states[name] for name in names)

    def terms(self, terms: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
        """Slots ``(B, rows)``, step stiffnesses ``(B, rows, m)``, switching counts ``(B, rows)``
        and TE values ``(B, rows | 0, m)`` of one chunk."""
        if len(terms) == 1:
            return tuple(part[None] for part in terms[0])
        slots = np.stack([t[0] for t in terms])
        rows = slots.shape[1]
        kstep = np.zeros((len(terms), rows, self.m_max))
        te = np.zeros((len(terms), rows if self.use_te.any() else 0, self.m_max))
        for b, t in enumerate(terms):
            kstep[b, :, : t[1].shape[1]] = t[1]
            if self.use_te[b]:
                te[b, :, : t[3].shape[1]] = t[3]
        return slots, kstep, np.stack([t[2] for t in terms]), te

    def carried(self) -> tuple[np.ndarray, np.ndarray]:
        """``kprev``, ``eprev`` (B, m): the mesh stiffness and TE each system's state is consistent with."""
        kprev = np.zeros((len(self.models), self.m_max))
        eprev = np.zeros((len(self.models), self.m_max))
        for b, m in enumerate(self.models):
            kprev[b, : m.n_mesh] = m.kprev[: m.n_mesh]
            eprev[b, : m.n_mesh] = m.eprev[: m.n_mesh]
        return kprev, eprev
