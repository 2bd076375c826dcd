"""Fast Newmark-beta integration of a linear system with a time-varying low-rank mesh stiffness.

The equation of motion, written about a static equilibrium ``x_s`` (docs/model.md §4, §9), is::

    M y'' + C y' + K(t) y = f(t) - sum_j dk_j(t) p_j g_j + sum_j k_j(t) e_j(t) g_j

with ``K(t) = K_base + sum_j dk_j(t) g_j g_j^T``, ``dk_j(t) = k_j(t) - k_mean_j`` (``K_base``
already contains the mean mesh stiffness ``k_mean_j g_j g_j^T``), ``p_j = g_j^T x_s`` the static
mesh deflection (the "preload") and ``e_j(t)`` the optional static transmission error.

The mesh stiffness is a rectangular wave: mesh ``j`` is in double-tooth contact (``k_high_j``) when
``frac(f_m t + phase_j) < duty_j`` and in single contact (``k_low_j``) otherwise. The combined
contact state (a bitmask over the meshes) is a function of time alone and takes at most ``2 m``
distinct values, so the integrator caches one explicit inverse of the effective stiffness
``K_hat = K(t) + a0 M + a1 C`` per contact state that actually occurs (built lazily, between
chunks of steps) together with the state's constant parametric force. The time-varying stiffness
is therefore treated exactly: no lag, no per-step re-assembly, no per-step factorization.

Newmark in the standard form (the source paper's Eqs. 23-27 swap beta and gamma)::

    a0 = 1/(beta dt^2), a1 = gamma/(beta dt), a2 = 1/(beta dt), a3 = 1/(2 beta) - 1,
    a4 = gamma/beta - 1, a5 = dt (gamma/(2 beta) - 1)
    F_hat = F_{n+1} + M (a0 x + a2 v + a3 a) + C (a1 x + a4 v + a5 a)
    K_hat(t_{n+1}) x_{n+1} = F_hat
    a_{n+1} = a0 (x_{n+1} - x) - a2 v - a3 a
    v_{n+1} = v + dt ((1 - gamma) a + gamma a_{n+1})

The per-step work (numba, one core) is an O(n) update with the diagonal of M (plus a CSR product
when M is not diagonal), a sparse product with the off-diagonal part of C (sliced ELLPACK; dense
when C is more than ~12 % full) and one dense product with the cached inverse.

:func:`integrate_batch` runs several systems of the same size through one force (machines that
differ only in their matrices, e.g. the points of a parameter sweep) in one kernel, which
advances the systems in turn, chunk by chunk (or step by step), with the same per-system operations as
:func:`integrate`, so the results are bitwise those of separate runs; the force rows are produced
once per chunk for all systems. The kernel does the same work per model-step as :func:`integrate`
(its throughput is about the same); what a batch saves is the caller's shared work, e.g. the
cutting loads of :func:`tbmdyn.analysis.response.simulate_models`.

Units: SI throughout (s, m or rad, N or N*m, kg, N/m); rows of all arrays are time steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "BatchSystem",
    "MeshVariation",
    "NewmarkResult",
    "NonFiniteResponse",
    "integrate",
    "integrate_batch",
]

ForceCallable = Callable[[int, int], np.ndarray]
"""``force(i_start, i_stop)`` -> rows of the force at steps ``i_start .. i_stop - 1``."""

_MAX_MESHES = 62  # contact states are packed into an int64 bitmask
_DENSE_C_FRACTION = 0.12  # off-diagonal fill of C above which a dense product is faster


class NonFiniteResponse(FloatingPointError):  # noqa: N818 - name fixed by the interface
    """The response became NaN or infinite.

    Attributes: ``dof_index`` (the lowest DOF index whose displacement, velocity or acceleration
    is not finite at the first failing step), ``time`` (s), ``step`` (step index from ``t0``),
    ``partial`` (a :class:`NewmarkResult` holding the output rows before the failure) and ``system``
    (the index of the failing system in :func:`integrate_batch`, else None).
    """

    def __init__(self, message: str, *, dof_index: int, time: float, step: int,
                 partial: NewmarkResult | None = None, system: int | None = None):
        super().__init__(message)
        self.dof_index = dof_index
        self.time = time
        self.step = step
        self.partial = partial
        self.system = system


def _as_float_array(value: object, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    arr = np.array(value, dtype=np.float64, copy=True)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite")
    return arr


@dataclass(frozen=True, eq=False)
class MeshVariation:
    """The time-varying part of the gear-mesh stiffness: ``m`` rank-one terms ``k_j(t) g_j g_j^T``.

    Attributes (SI):
        vectors: ``(m, n)``, row ``j`` is mesh ``j``'s deflection vector ``g_j`` (``delta_j = g_j @ y``).
        k_mean: ``(m,)`` N/m, the mean stiffness already contained in ``K_base``.
        k_high: ``(m,)`` N/m, double-tooth-contact stiffness.
        k_low: ``(m,)`` N/m, single-tooth-contact stiffness.
        frequency_hz: mesh frequency ``f_m`` (Hz), common to all meshes (>= 0).
        duty: ``(m,)`` fraction of the mesh period in double contact (contact ratio - 1), in [0, 1].
        phase: ``(m,)`` phase offset in mesh periods, in [0, 1).
        preload: ``(m,)`` m, static mesh deflection ``p_j = g_j^T x_s`` of the equilibrium the
            motion is measured from (zeros when integrating about the unloaded state). It gives the
            parametric force ``-dk_j(t) p_j g_j``.
        te_amplitude: m, amplitude ``e0`` of the static transmission error
            ``e_j(t) = e0 sin(2 pi (f_m t + phase_j))``, which adds the force ``+k_j(t) e_j(t) g_j``.

    Mesh ``j`` is in double contact at time ``t`` iff ``frac(f_m t + phase_j) < duty_j``.
    """

    vectors: np.ndarray
    k_mean: np.ndarray
    k_high: np.ndarray
    k_low: np.ndarray
    frequency_hz: float
    duty: np.ndarray
    phase: np.ndarray
    preload: np.ndarray
    te_amplitude: float = 0.0

    def __post_init__(self) -> None:
        g = _as_float_array(self.vectors, "mesh.vectors")
        if g.ndim != 2:
            raise ValueError(f"mesh.vectors: expected a 2-D (m, n) array, got shape {g.shape}")
        m = g.shape[0]
        if m > _MAX_MESHES:
            raise ValueError(f"mesh.vectors: at most {_MAX_MESHES} meshes are supported, got {m}")
        object.__setattr__(self, "vectors", g)
        for name in ("k_mean", "k_high", "k_low", "duty", "phase", "preload"):
            object.__setattr__(self, name, _as_float_array(getattr(self, name), f"mesh.{name}", (m,)))
        f = float(self.frequency_hz)
        if not (math.isfinite(f) and f >= 0.0):
            raise ValueError(f"mesh.frequency_hz: must be finite and >= 0, got {self.frequency_hz}")
        object.__setattr__(self, "frequency_hz", f)
        e0 = float(self.te_amplitude)
        if not math.isfinite(e0):
            raise ValueError("mesh.te_amplitude: must be finite")
        object.__setattr__(self, "te_amplitude", e0)
        if np.any((self.duty < 0.0) | (self.duty > 1.0)):
            raise ValueError(f"mesh.duty: must lie in [0, 1], got {self.duty}")
        if np.any((self.phase < 0.0) | (self.phase >= 1.0)):
            raise ValueError(f"mesh.phase: must lie in [0, 1), got {self.phase}")
        for arr in (self.vectors, self.k_mean, self.k_high, self.k_low, self.duty, self.phase,
                    self.preload):
            arr.setflags(write=False)

    @classmethod
    def rectangular(cls, vectors: np.ndarray, k_mean: np.ndarray, *, frequency_hz: float,
                    contact_ratio: float | np.ndarray = 1.6, ratio_low_high: float = 0.6,
                    phase: np.ndarray | None = None, preload: np.ndarray | None = None,
                    te_amplitude: float = 0.0) -> MeshVariation:
        """Rectangular wave with the given mean: ``duty = contact_ratio - 1`` and
        ``k_low = ratio_low_high * k_high`` with ``duty k_high + (1 - duty) k_low = k_mean``.
        """
        g = np.atleast_2d(np.asarray(vectors, dtype=np.float64))
        m = g.shape[0]
        k_mean = np.broadcast_to(np.asarray(k_mean, dtype=np.float64), (m,))
        duty = np.broadcast_to(np.asarray(contact_ratio, dtype=np.float64) - 1.0, (m,))
        if not 0.0 < ratio_low_high <= 1.0:
            raise ValueError(f"ratio_low_high: must lie in (0, 1], got {ratio_low_high}")
        k_high = k_mean / (duty + (1.0 - duty) * ratio_low_high)
        if phase is None:
            phase = np.zeros(m)
        else:  # wrap into [0, 1) (np.mod can round up to exactly 1.0)
            phase = np.mod(np.asarray(phase, dtype=np.float64), 1.0)
            phase = np.where(phase >= 1.0, 0.0, phase)
        return cls(vectors=g, k_mean=k_mean, k_high=k_high, k_low=ratio_low_high * k_high,
                   frequency_hz=frequency_hz, duty=duty, phase=phase,
                   preload=np.zeros(m) if preload is None else preload, te_amplitude=te_amplitude)

    @property
    def n_meshes(self) -> int:
        return int(self.vectors.shape[0])

    def _cycle(self, t: np.ndarray) -> np.ndarray:
        """``frac(f_m t + phase_j)``, shape ``(len(t), m)``."""
        u = np.asarray(t, dtype=np.float64).reshape(-1, 1) * self.frequency_hz + self.phase
        return u - np.floor(u)

    def contact(self, t: np.ndarray) -> np.ndarray:
        """Boolean ``(len(t), m)``: True where mesh ``j`` is in double contact at ``t`` (s)."""
        return self._cycle(t) < self.duty

    def stiffness_at(self, t: np.ndarray) -> np.ndarray:
        """Mesh stiffness ``k_j(t)`` (N/m), shape ``(len(t), m)``, at times ``t`` (s)."""
        return np.where(self.contact(t), self.k_high, self.k_low)

    def transmission_error_at(self, t: np.ndarray) -> np.ndarray:
        """Static transmission error ``e_j(t)`` (m), shape ``(len(t), m)``."""
        return self.te_amplitude * np.sin(2.0 * np.pi * self._cycle(t))

    def mesh_force_at(self, t: np.ndarray) -> np.ndarray:
        """Scalar mesh forcing per mesh (N), ``-dk_j(t) p_j + k_j(t) e_j(t)``, ``(len(t), m)``.

        The generalized force is ``mesh_force_at(t) @ vectors``.
        """
        k = self.stiffness_at(t)
        out = -(k - self.k_mean) * self.preload
        if self.te_amplitude != 0.0:
            out = out + k * self.transmission_error_at(t)
        return out

    def stiffness_matrix_at(self, K_base: np.ndarray, t: float) -> np.ndarray:
        """``K(t) = K_base + sum_j dk_j(t) g_j g_j^T`` (dense), for checks and references."""
        dk = self.stiffness_at(np.array([t]))[0] - self.k_mean
        return np.asarray(K_base, dtype=np.float64) + self.vectors.T @ (dk[:, None] * self.vectors)


@dataclass
class NewmarkResult:
    """Output of :func:`integrate`.

    ``time`` (s), ``displacement``/``velocity``/``acceleration`` (rows per kept step, SI units of
    the DOFs) hold step 0 and every ``output_every``-th step. ``x_final``, ``v_final``,
    ``a_final`` are the state at ``t_final`` (the last step, kept or not); pass
    :meth:`continuation` to :func:`integrate` to go on. ``steps`` is the number of steps taken,
    ``factorizations`` the number of distinct contact states whose ``K_hat`` was inverted.
    """

    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None
    x_final: np.ndarray
    v_final: np.ndarray
    a_final: np.ndarray
    t_final: float
    steps: int
    factorizations: int
    step_indices: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, np.int64))

    def continuation(self) -> dict[str, object]:
        """Keyword arguments ``x0, v0, a0, t0`` that continue this run in :func:`integrate`."""
        return {"x0": self.x_final.copy(), "v0": self.v_final.copy(), "a0": self.a_final.copy(),
                "t0": self.t_final}


# --------------------------------------------------------------------------------------------
# numba kernel
# --------------------------------------------------------------------------------------------


@njit(cache=True, fastmath=False, nogil=True)
def _contact_slots(t0, dt, i_start, freq, phase, duty, k_high, k_low, te_amp, known, n_known,
                   k_begin, slots, te):
    """Contact-state slot (and TE coefficient) of steps ``i_start + k``, ``k >= k_begin``.

    Mesh ``j`` is in double contact iff ``frac(freq t + phase_j) < duty_j``, ``t = t0 + i dt``
    (the same floating-point operations as :meth:`MeshVariation.contact`). The state's bitmask
    is looked up in ``known[:n_known]`` (slot = position). Returns ``(-1, 0)`` when every row is
    filled, else ``(k, code)`` for the first row whose state is not known yet.
    """
    nm = phase.shape[0]
    use_te = te.shape[0] > 0
    last = 0
    for k in range(k_begin, slots.shape[0]):
        t = t0 + float(i_start + k) * dt
        code = 0
        for j in range(nm):
            uj = t * freq + phase[j]
            fr = uj - math.floor(uj)
            high = fr < duty[j]
            if high:
                code |= 1 << j
            if use_te:
                kj = k_high[j] if high else k_low[j]
                te[k, j] = kj * (te_amp * math.sin(2.0 * math.pi * fr))
        if n_known > 0 and known[last] == code:
            slots[k] = last
            continue
        found = -1
        for q in range(n_known):
            if known[q] == code:
                found = q
                break
        if found < 0:
            return k, code
        last = found
        slots[k] = found
    return -1, 0


@njit(cache=True, fastmath=False, nogil=True, boundscheck=False, inline="always")
def _axpy_matvec(At, y, out):
    """``out += At.T @ y`` as axpys over the contiguous rows of ``At``, eight at a time.

    The inner loops have no reduction, so they vectorize under strict IEEE semantics; the
    eightfold unrolling cuts the loads and stores of ``out``.
    """
    n = y.shape[0]
    m = out.shape[0]
    j = 0
    while j + 8 <= n:
        f0 = y[j]
        f1 = y[j + 1]
        f2 = y[j + 2]
        f3 = y[j + 3]
        f4 = y[j + 4]
        f5 = y[j + 5]
        f6 = y[j + 6]
        f7 = y[j + 7]
        r0 = At[j]
        r1 = At[j + 1]
        r2 = At[j + 2]
        r3 = At[j + 3]
        r4 = At[j + 4]
        r5 = At[j + 5]
        r6 = At[j + 6]
        r7 = At[j + 7]
        for i in range(m):
            out[i] += (((r0[i] * f0 + r1[i] * f1) + (r2[i] * f2 + r3[i] * f3))
                       + ((r4[i] * f4 + r5[i] * f5) + (r6[i] * f6 + r7[i] * f7)))
        j += 8
    while j < n:
        fj = y[j]
        rj = At[j]
        for i in range(m):
            out[i] += rj[i] * fj
        j += 1


@njit(cache=True, fastmath=False, nogil=True, boundscheck=False)
def _newmark_chunk(X, V, A, F, k_first, step0, slots, kinv_t, fstate, te_coef, use_te, gvec, n_mesh,
                   m_diag, m_off, m_ptr, m_idx, m_val, c_diag, c_dense, use_c_dense, c_rows, c_ptr, c_idx, c_val,
                   c0, c1, c2, c3, c4, c5, dt, gamma, out_every, out_x, out_v, out_a, store_a, wk, failed,
                   steps_outer):
    """Advance the states (X, V, A) of ``B`` systems in place through rows ``k_first ..`` of a chunk.

    Every per-system array has a leading axis ``b`` (one system: a batch of one). Row ``k`` of
    ``F``/``slots``/``te_coef`` belongs to global step ``step0 + k``; ``F`` is ``(1, rows, n)``
    (one force for all systems, each row read once per step in the step-major order) or
    ``(B, rows, n)``. System ``b``'s M is ``diag(m_diag[b])`` plus (if ``m_off[b]``) the CSR
    off-diagonal part whose pointers ``m_ptr[b]`` index the concatenated ``m_idx``/``m_val``;
    its C is ``diag(c_diag[b])`` plus the dense ``c_dense[b]`` (if ``use_c_dense[b]``) or the
    SELL-4 off-diagonal part (see :func:`_sell4`; pointers ``c_ptr[b]`` into the concatenated
    ``c_idx``/``c_val``). ``steps_outer``: loop over the systems inside the step loop, else over
    the steps inside the system loop; each system does the same operations either way.
    ``failed[b]`` (-1 on entry) receives the chunk row of system ``b``'s first step whose new
    state is not finite; that system then stops (holding the state of the step before), the
    others go on.
    """
    n_sys = X.shape[0]
    n = X.shape[1]
    f_per_system = F.shape[0] > 1
    n_rows = F.shape[1] - k_first
    w = wk[0]
    u = wk[1]
    fh = wk[2]
    xn = wk[3]
    g1 = 1.0 - gamma
    next_out = np.full(n_sys, (step0 + k_first + out_every - 1) // out_every * out_every)  # next kept step
    for p in range(n_rows if steps_outer else n_sys):
        for q in range(n_sys if steps_outer else n_rows):
            b = q if steps_outer else p
            k = k_first + (p if steps_outer else q)
            if failed[b] >= 0:
                continue
            s = slots[b, k]
            fb = b if f_per_system else 0
            # F_hat = F + f_state + M w + C u (+ TE force)
            for i in range(n):
                xi = X[b, i]
                vi = V[b, i]
                ai = A[b, i]
                wi = c0 * xi + c2 * vi + c3 * ai
                ui = c1 * xi + c4 * vi + c5 * ai
                w[i] = wi
                u[i] = ui
                fh[i] = (F[fb, k, i] + fstate[b, s, i]) + (m_diag[b, i] * wi + c_diag[b, i] * ui)
            if m_off[b]:
                for i in range(n):
                    acc = 0.0
                    for e in range(m_ptr[b, i], m_ptr[b, i + 1]):
                        acc += m_val[e] * w[m_idx[e]]
                    fh[i] += acc
            if use_c_dense[b]:
                _axpy_matvec(c_dense[b], u, fh)
            else:  # SELL-4: slices of four rows (sorted by length), padded, interleaved
                for sl in range(c_rows.shape[1]):
                    a0 = 0.0
                    a1 = 0.0
                    a2 = 0.0
                    a3 = 0.0
                    for e in range(c_ptr[b, sl], c_ptr[b, sl + 1]):
                        ve = c_val[e]
                        ie = c_idx[e]
                        a0 += ve[0] * u[ie[0]]
                        a1 += ve[1] * u[ie[1]]
                        a2 += ve[2] * u[ie[2]]
                        a3 += ve[3] * u[ie[3]]
                    fh[c_rows[b, sl, 0]] += a0
                    fh[c_rows[b, sl, 1]] += a1
                    fh[c_rows[b, sl, 2]] += a2
                    fh[c_rows[b, sl, 3]] += a3
            if use_te[b]:
                for j in range(n_mesh[b]):
                    cj = te_coef[b, k, j]
                    for i in range(n):
                        fh[i] += cj * gvec[b, j, i]
            # x_{n+1} = K_hat^-1 F_hat
            for i in range(n):
                xn[i] = 0.0
            _axpy_matvec(kinv_t[b, s], fh, xn)
            good = True
            for i in range(n):  # w, u are free now: they take the new a, v
                xi = xn[i]
                an = c0 * (xi - X[b, i]) - c2 * V[b, i] - c3 * A[b, i]
                vi = V[b, i] + dt * (g1 * A[b, i] + gamma * an)
                good &= (abs(xi) < np.inf) & (abs(vi) < np.inf) & (abs(an) < np.inf)
                w[i] = an
                u[i] = vi
            if not good:
                failed[b] = k
                continue
            for i in range(n):
                X[b, i] = xn[i]
                V[b, i] = u[i]
                A[b, i] = w[i]
            if step0 + k == next_out[b]:
                r = next_out[b] // out_every
                next_out[b] += out_every
                for i in range(n):
                    out_x[b, r, i] = X[b, i]
                    out_v[b, r, i] = V[b, i]
                if store_a:
                    for i in range(n):
                        out_a[b, r, i] = A[b, i]


# --------------------------------------------------------------------------------------------
# input handling
# --------------------------------------------------------------------------------------------


def _dense_matrix(A: object, name: str) -> np.ndarray:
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


def _csr(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = np.nonzero(A)
    ptr = np.zeros(A.shape[0] + 1, dtype=np.int64)
    np.add.at(ptr, rows + 1, 1)
    return np.cumsum(ptr), cols.astype(np.int64), np.ascontiguousarray(A[rows, cols])


def _sell4(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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


def _check_int(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def _check_float(value: object, name: str) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return out


def _check_force_rows(rows: np.ndarray, i_start: int, n: int, t0: float, dt: float,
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


def _first_bad_dof(stages: list[list[np.ndarray]]) -> int:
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


class _StateCache:
    """Lazily built per-contact-state inverse of K_hat and parametric force."""

    def __init__(self, K_hat_base: np.ndarray, mesh: MeshVariation | None, n: int):
        self.K_hat_base = K_hat_base
        self.mesh = mesh
        self.n = n
        self.count = 0
        cap = 1 if mesh is None else 2 * mesh.n_meshes + 2
        self.known = np.zeros(cap, np.int64)  # contact-state bitmask of each slot
        self.kinv_t = np.zeros((cap, n, n))  # transpose of K_hat^-1 of each slot
        self.fstate = np.zeros((cap, n))  # parametric force -sum_j dk_j p_j g_j of each slot

    def add(self, code: int) -> int:
        """Invert K_hat of contact state ``code`` into a new slot; returns the slot."""
        slot = self.count
        if slot == self.kinv_t.shape[0]:
            grow = self.kinv_t.shape[0]
            self.known = np.concatenate([self.known, np.zeros(grow, np.int64)])
            self.kinv_t = np.concatenate([self.kinv_t, np.zeros((grow, self.n, self.n))])
            self.fstate = np.concatenate([self.fstate, np.zeros((grow, self.n))])
        K_hat = self.K_hat_base.copy()
        mesh = self.mesh
        if mesh is not None and mesh.n_meshes:
            bits = ((code >> np.arange(mesh.n_meshes)) & 1).astype(bool)
            dk = np.where(bits, mesh.k_high, mesh.k_low) - mesh.k_mean
            g = mesh.vectors
            K_hat += g.T @ (dk[:, None] * g)
            self.fstate[slot] = -(dk * mesh.preload) @ g
        try:
            inv = np.linalg.inv(K_hat)
        except np.linalg.LinAlgError:
            raise ValueError(f"K_hat = K + a0 M + a1 C is singular in contact state {code:#x}; "
                             "check K, M, C and dt") from None
        if not np.all(np.isfinite(inv)):
            raise ValueError(f"K_hat is numerically singular in contact state {code:#x}")
        self.kinv_t[slot] = inv.T
        self.known[slot] = code
        self.count += 1
        return slot


class BatchSystem(NamedTuple):
    """One system of :func:`integrate_batch`: ``(M, C, K_base[, mesh, x0, v0, a0])``.

    The arguments of the same names of :func:`integrate` (None: no mesh variation, zero initial
    displacement/velocity, initial acceleration from the equation of motion).
    """

    M: object
    C: object
    K_base: object
    mesh: MeshVariation | None = None
    x0: np.ndarray | None = None
    v0: np.ndarray | None = None
    a0: np.ndarray | None = None


class _Model:
    """One system in kernel form: validated matrices, M and C split for the per-step products,
    the initial state and (after :meth:`start`) the per-contact-state cache."""

    def __init__(self, M: object, C: object, K_base: object, mesh: MeshVariation | None,
                 x0: np.ndarray | None, v0: np.ndarray | None, a0: np.ndarray | None):
        Md = _dense_matrix(M, "M")
        n = Md.shape[0]
        Cd = _dense_matrix(C, "C")
        Kd = _dense_matrix(K_base, "K_base")
        if Cd.shape != (n, n) or Kd.shape != (n, n):
            raise ValueError(f"M, C, K_base must have the same shape; got {Md.shape}, {Cd.shape}, "
                             f"{Kd.shape}")
        self.x = np.zeros(n) if x0 is None else _as_float_array(x0, "x0", (n,))
        self.v = np.zeros(n) if v0 is None else _as_float_array(v0, "v0", (n,))
        self.a0 = None if a0 is None else _as_float_array(a0, "a0", (n,))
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
        self.m_ptr, self.m_idx, self.m_val = _csr(Md - np.diag(m_diag))
        self.c_diag = np.ascontiguousarray(np.diag(Cd))
        c_offdiag = Cd - np.diag(self.c_diag)
        if np.count_nonzero(c_offdiag) > _DENSE_C_FRACTION * n * n:
            self.c_dense = np.ascontiguousarray(c_offdiag.T)
            self.c_rows, self.c_ptr, self.c_idx, self.c_val = _sell4(np.zeros((0, 0)))
        else:
            self.c_dense = np.zeros((0, n))
            self.c_rows, self.c_ptr, self.c_idx, self.c_val = _sell4(c_offdiag)
        self.n, self.M, self.C, self.K, self.mesh = n, Md, Cd, Kd, mesh
        self.use_te = mesh is not None and mesh.te_amplitude != 0.0
        self.n_mesh = 0 if mesh is None else mesh.n_meshes
        self.gvec = np.zeros((0, n)) if mesh is None else np.array(mesh.vectors)
        self.no_te = np.zeros((0, max(self.n_mesh, 1)))
        self.cache: _StateCache | None = None

    def start(self, c0: float, c1: float) -> None:
        """The contact-state cache of K_hat = K + c0 M + c1 C."""
        self.cache = _StateCache(self.K + c0 * self.M + c1 * self.C, self.mesh, self.n)
        if self.mesh is None:
            self.cache.add(0)

    def chunk_terms(self, t0: float, dt: float, i_start: int, i_stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Per-step contact-state slots and TE coefficients for steps i_start..i_stop-1."""
        mesh, cache = self.mesh, self.cache
        if mesh is None:
            return np.zeros(i_stop - i_start, np.int64), self.no_te
        slots = np.empty(i_stop - i_start, np.int64)
        te = np.empty((i_stop - i_start, self.n_mesh)) if self.use_te else self.no_te
        k = 0
        while True:
            k, code = _contact_slots(t0, dt, i_start, mesh.frequency_hz, mesh.phase, mesh.duty,
                                     mesh.k_high, mesh.k_low, mesh.te_amplitude, cache.known,
                                     cache.count, k, slots, te)
            if k < 0:
                return slots, te
            cache.add(code)

    def initial_acceleration(self, f0: np.ndarray, slot: int, te: np.ndarray, t0: float) -> np.ndarray:
        """``a0`` if given, else ``M^-1 (f(t0) + f_mesh(t0) - C v0 - K(t0) x0)``."""
        if self.a0 is not None:
            return self.a0.copy()
        mesh, x = self.mesh, self.x
        rhs = f0 + self.cache.fstate[slot] - self.C @ self.v - self.K @ x
        if mesh is not None:
            dk = mesh.stiffness_at(np.array([t0]))[0] - mesh.k_mean
            rhs -= mesh.vectors.T @ (dk * (mesh.vectors @ x))
            if self.use_te:
                rhs += mesh.vectors.T @ te[0]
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
                fh = fh + sparse.csr_matrix(self.gvec.T) @ te_row
            xn = self.cache.kinv_t[slot].T @ fh
            an = c0 * (xn - x) - c2 * v - c3 * a
            vn = v + dt * ((1.0 - gamma) * a + gamma * an)
        return [[w, u], [fh], [xn, vn, an]]


class _Packed:
    """The per-system arrays of the models stacked (leading axis B) for :func:`_newmark_chunk`.

    CSR and SELL-4 entries are concatenated, each system's pointers offset into them; mesh
    vectors are padded to the largest mesh count. The contact-state arrays are restacked (by
    :meth:`states`) whenever a cache has grown; a single model's are used in place.
    """

    def __init__(self, models: Sequence[_Model]):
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
        self._counts: list[int] = []

    @staticmethod
    def _concat(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]):
        """Stack pointers (offset by the entries before) and concatenate index and value arrays."""
        offsets = np.cumsum([0] + [len(idx) for _, idx, _ in parts[:-1]])
        ptr = np.stack([p + off for (p, _, _), off in zip(parts, offsets, strict=True)])
        return (ptr, np.ascontiguousarray(np.concatenate([idx for _, idx, _ in parts])),
                np.ascontiguousarray(np.concatenate([val for _, _, val in parts])))

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """``kinv_t (B, cap, n, n)`` and ``fstate (B, cap, n)`` of the caches as they are now."""
        if len(self.models) == 1:
            cache = self.models[0].cache
            return cache.kinv_t[None], cache.fstate[None]
        counts = [m.cache.count for m in self.models]
        if counts != self._counts:
            cap = max(counts)
            n = self.models[0].n
            self.kinv_t = np.zeros((len(self.models), cap, n, n))
            self.fstate = np.zeros((len(self.models), cap, n))
            for b, m in enumerate(self.models):
                self.kinv_t[b, : m.cache.count] = m.cache.kinv_t[: m.cache.count]
                self.fstate[b, : m.cache.count] = m.cache.fstate[: m.cache.count]
            self._counts = counts
        return self.kinv_t, self.fstate

    def terms(self, terms: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """Slots ``(B, rows)`` and TE coefficients ``(B, rows | 0, m)`` of one chunk."""
        if len(terms) == 1:
            return terms[0][0][None], terms[0][1][None]
        slots = np.stack([s for s, _ in terms])
        te = np.zeros((len(terms), slots.shape[1] if self.use_te.any() else 0, self.m_max))
        for b, (_, t) in enumerate(terms):
            if self.use_te[b]:
                te[b, :, : t.shape[1]] = t
        return slots, te


def _settings(dt: object, n_steps: object, output_every: object, chunk_steps: object, beta: object,
              gamma: object, t0: object) -> dict[str, object]:
    dt = _check_float(dt, "dt")
    if dt <= 0.0:
        raise ValueError(f"dt: must be > 0, got {dt}")
    n_steps = _check_int(n_steps, "n_steps", 0)
    output_every = _check_int(output_every, "output_every", 1)
    chunk_steps = _check_int(chunk_steps, "chunk_steps", 1)
    beta = _check_float(beta, "beta")
    gamma = _check_float(gamma, "gamma")
    if not 0.0 < beta <= 0.5:
        raise ValueError(f"beta: must lie in (0, 0.5], got {beta}")
    if not 0.5 <= gamma <= 1.0:
        raise ValueError(f"gamma: must lie in [0.5, 1], got {gamma}")
    return {"dt": dt, "n_steps": n_steps, "output_every": output_every, "chunk_steps": chunk_steps,
            "beta": beta, "gamma": gamma, "t0": _check_float(t0, "t0")}


def _integrate(models: Sequence[_Model], force: np.ndarray | ForceCallable, *, dt: float, n_steps: int,
               beta: float, gamma: float, t0: float, output_every: int, chunk_steps: int,
               store_acceleration: bool, on_chunk: Callable[[int, int], None] | None, batch: bool,
               steps_outer: bool = True) -> list[NewmarkResult]:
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
        rows = _check_force_rows(force_fn(i_start, i_stop), i_start, n, t0, dt, B if batch else 0)
        if rows.shape[1] != i_stop - i_start:
            raise ValueError(f"force({i_start}, {i_stop}): expected {i_stop - i_start} rows, got "
                             f"{rows.shape[1]}")
        return rows

    co = _coefficients(beta, gamma, dt)
    for m in models:
        m.start(co[0], co[1])
    n_out = n_steps // output_every + 1
    X = np.stack([m.x for m in models])
    V = np.stack([m.v for m in models])
    A = np.empty((B, n))
    out_x = np.empty((B, n_out, n))
    out_v = np.empty((B, n_out, n))
    out_a = np.empty((B, n_out if store_acceleration else 0, n))
    wk = np.empty((4, n))
    packed = _Packed(models)

    def fail(b: int, step: int, stages: list[list[np.ndarray]]) -> NonFiniteResponse:
        """The exception for a non-finite state of system ``b`` at ``step`` (its state: ``step - 1``)."""
        dof = _first_bad_dof(stages)
        t_bad = t0 + step * dt
        rows = (step - 1) // output_every + 1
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
    terms = [m.chunk_terms(t0, dt, i_start, i_stop) for m in models]
    for b, m in enumerate(models):
        A[b] = m.initial_acceleration(F[b if F.shape[0] > 1 else 0, 0], int(terms[b][0][0]), terms[b][1], t0)
    out_x[:, 0] = X
    out_v[:, 0] = V
    if store_acceleration:
        out_a[:, 0] = A
    for b in range(B):
        if not np.all(np.isfinite(A[b])):
            raise fail(b, 0, [[A[b]]])

    while True:
        k_first = 1 if i_start == 0 else 0
        slots, te = packed.terms(terms)
        kinv_t, fstate = packed.states()
        failed = np.full(B, -1, np.int64)
        p = packed
        _newmark_chunk(X, V, A, F, k_first, i_start, slots, kinv_t, fstate, te, p.use_te, p.gvec, p.n_mesh,
                       p.m_diag, p.m_off, p.m_ptr, p.m_idx, p.m_val, p.c_diag, p.c_dense, p.use_c_dense, p.c_rows,
                       p.c_ptr, p.c_idx, p.c_val, *co, dt, gamma, output_every, out_x, out_v, out_a,
                       store_acceleration, wk, failed, steps_outer)
        if np.any(failed >= 0):  # the earliest failure (lowest system index on a tie)
            b = int(np.argmin(np.where(failed >= 0, failed, np.iinfo(np.int64).max)))
            k = int(failed[b])
            slots_b, te_b = terms[b]
            raise fail(b, i_start + k, models[b].replay(
                X[b], V[b], A[b], F[b if F.shape[0] > 1 else 0, k], int(slots_b[k]),
                te_b[k] if models[b].use_te else te_b, co, dt, gamma))
        if on_chunk is not None and i_stop > 1:
            on_chunk(i_stop - 1, n_steps)
        if i_stop > n_steps:
            break
        i_start, i_stop = i_stop, min(i_stop + chunk_steps, n_steps + 1)
        F = force_rows(i_start, i_stop)
        terms = [m.chunk_terms(t0, dt, i_start, i_stop) for m in models]

    idx = np.arange(n_out, dtype=np.int64) * output_every
    return [NewmarkResult(
        time=t0 + idx * dt, displacement=out_x[b], velocity=out_v[b],
        acceleration=out_a[b] if store_acceleration else None, x_final=X[b].copy(), v_final=V[b].copy(),
        a_final=A[b].copy(), t_final=t0 + n_steps * dt, steps=n_steps, factorizations=models[b].cache.count,
        step_indices=idx) for b in range(B)]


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
              on_chunk: Callable[[int, int], None] | None = None) -> NewmarkResult:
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

    Returns:
        :class:`NewmarkResult`.

    Raises:
        ValueError: bad inputs (shapes, symmetry, dt, beta/gamma, non-finite force, singular K_hat).
        NonFiniteResponse: the state became NaN/inf; carries ``dof_index`` and ``time``.
    """
    model = _Model(M, C, K_base, mesh, x0, v0, a0)
    settings = _settings(dt, n_steps, output_every, chunk_steps, beta, gamma, t0)
    return _integrate([model], force, **settings, store_acceleration=store_acceleration, on_chunk=on_chunk,
                      batch=False)[0]


def integrate_batch(systems: Sequence[BatchSystem | tuple | Mapping[str, object]],
                    force: np.ndarray | ForceCallable, dt: float, n_steps: int, *, beta: float = 0.25,
                    gamma: float = 0.5, t0: float = 0.0, output_every: int = 1, chunk_steps: int = 65536,
                    store_acceleration: bool = False, on_chunk: Callable[[int, int], None] | None = None,
                    loop: str = "systems") -> list[NewmarkResult]:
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
            models.append(_Model(*spec))
        except ValueError as exc:
            raise ValueError(f"systems[{b}]: {exc}") from None
        if models[b].n != models[0].n:
            raise ValueError(f"systems[{b}]: has {models[b].n} DOFs, systems[0] has {models[0].n}; the "
                             "systems of a batch share one force, so they need the same size")
    settings = _settings(dt, n_steps, output_every, chunk_steps, beta, gamma, t0)
    return _integrate(models, force, **settings, store_acceleration=store_acceleration, on_chunk=on_chunk,
                      batch=True, steps_outer=loop == "steps")
