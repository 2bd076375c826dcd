"""The numba kernel of the disc cutter loads (:class:`tbmdyn.excitation.loads.CutterLoads`).

For times ``t`` it sums, cutter by cutter in layout order, each cutter's CSM forces (times its
fluctuation factor) into the paper's resultants and the split loads, and then forms the center
block's load (the frames, signs and the moment transfer: :mod:`tbmdyn.excitation.loads`).

Times are processed in blocks of :data:`TIME_BLOCK`. Per block and cutter the zone and the
sector are resolved once when the block's rotation provably crosses no zone boundary (the
elevation range of the swept arc) and no sector edge, else per step. In the resolved case (almost
every block and cutter) the cutter's contribution is a branch-free loop over the block's times
that the compiler turns into SIMD instructions: the block's per-time values and sums live in one
work array at compile-time offsets (:data:`ROWS`), so no two of them can overlap. Every value is
computed by the same floating-point operations, in the same order, as one step at a time
(vectorizing across times does not reorder any sum: each time's sum over the cutters still runs
in layout order), so the loads are bitwise those of a scalar loop.

The kernel either writes the loads on the bodies (``center``, ``splits``) or, for the integrator,
the generalized force rows themselves (:meth:`tbmdyn.excitation.loads.CutterLoads.force_rows`):
a DOF ``j`` that carries a load ``value`` gets ``(value + add[j]) - sub[j]``, the others
``(0.0 + add[j]) - sub[j]`` (the center block's DOFs placed first, then the splits'), the same
operations as :func:`tbmdyn.analysis.forcing.generalized_rows` on the body loads, without
writing and reading the body loads in between.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tbmdyn.excitation.geology import grid_position

__all__ = ["MAX_BLOCK_ARC", "ROWS", "TIME_BLOCK", "cutter_kernel", "nearest_zone", "sector_arc", "sector_at",
           "zone_at"]

TIME_BLOCK = 128
"""Times processed together by the kernel (cutter-major within a block of times)."""
MAX_BLOCK_ARC = 0.25
"""rad; a cutter's zone and sector are resolved once per block when the block's rotation is
shorter than this and provably crosses no zone boundary or sector edge (else per step)."""

# rows of the work array (each TIME_BLOCK long): cos and sin of the rotation, the fluctuation
# grid weight and a cutter's factor, the six resultant sums (F_L T_L M_X M_Y F_X F_Y), the
# cutter's F_X, F_Y and axial force parts (for its split), then 3 rows (x y z sums) per split
_COS, _SIN, _WEIGHT, _FACTOR = 0, 1, 2, 3
_ACC = 4
_PART = 10
_SPLIT = 13
ROWS = _SPLIT
"""Rows of the work array before the splits' (3 per split)."""


@njit(cache=True, inline="always")
def zone_at(y, z_bot, z_top):  # pragma: no cover - compiled
    """First zone containing y; -1 if none."""
    for q in range(z_bot.shape[0]):
        if y >= z_bot[q] and y < z_top[q]:
            return q
    return -1


@njit(cache=True, nogil=True)
def nearest_zone(y, z_bot, z_top):  # pragma: no cover - compiled
    """The zone nearest to elevation y (first on ties)."""
    best = np.inf
    zi = 0
    for q in range(z_bot.shape[0]):
        d = max(z_bot[q] - y, y - z_top[q])
        if d < best:
            best = d
            zi = q
    return zi


@njit(cache=True, inline="always")
def sector_at(c, s, psi_c, psi_s):  # pragma: no cover - compiled
    """Index of the split of nearest azimuth (first on ties)."""
    best = -2.0
    iq = 0
    for q in range(psi_c.shape[0]):
        d = c * psi_c[q] + s * psi_s[q]
        if d > best:
            best = d
            iq = q
    return iq


def sector_arc(psi: np.ndarray) -> float:
    """Largest rotation (rad) over which a cutter starting and ending in one split's sector cannot
    have left it: 2*pi minus the widest sector (inf with a single distinct azimuth)."""
    u = np.unique(np.round(np.mod(psi, 2.0 * np.pi), 12))
    if u.size <= 1:
        return math.inf
    gaps = np.diff(np.concatenate([u, [u[0] + 2.0 * np.pi]]))
    widths = 0.5 * (gaps + np.roll(gaps, 1))
    return float(2.0 * np.pi - widths.max()) * (1.0 - 1e-9)


@njit(cache=True, nogil=True, inline="always")
def _factors(w, m, k, nodes, jj):  # pragma: no cover - compiled
    """Row _FACTOR: cutter k's fluctuation factor at the block's times."""
    nb = TIME_BLOCK
    for i in range(m):
        j = jj[i]
        wi = w[_WEIGHT * nb + i]
        w[_FACTOR * nb + i] = (1.0 - wi) * nodes[k, j] + wi * nodes[k, j + 1]


@njit(cache=True, nogil=True, inline="always")
def _resolved(w, m, ck, sk, cb, sb, r, fn0, fr0, fluctuate, part):  # pragma: no cover - compiled
    """A cutter of fixed zone (forces ``fn0``, ``fr0``) over the block: its resultant parts added
    to the sums; ``part``: its F_X, F_Y, axial parts also kept (rows _PART) for its split."""
    nb = TIME_BLOCK
    for i in range(m):
        cti = w[_COS * nb + i]
        sti = w[_SIN * nb + i]
        c = ck * cti - sk * sti
        s = sk * cti + ck * sti
        fn = fn0
        fr = fr0
        if fluctuate:
            g = w[_FACTOR * nb + i]
            fn *= g
            fr *= g
        fa = fn * cb
        frad = fn * sb
        fx = frad * c - fr * s  # resultant part = -(load x)
        fy = frad * s + fr * c  # resultant part = -(load y)
        w[(_ACC + 0) * nb + i] += fa
        w[(_ACC + 1) * nb + i] += fr * r
        w[(_ACC + 2) * nb + i] += fa * r * s
        w[(_ACC + 3) * nb + i] -= fa * r * c
        w[(_ACC + 4) * nb + i] += fx
        w[(_ACC + 5) * nb + i] += fy
        if part:
            w[(_PART + 0) * nb + i] = fx
            w[(_PART + 1) * nb + i] = fy
            w[(_PART + 2) * nb + i] = fa


@njit(cache=True, nogil=True, inline="always")
def _to_split(w, m, q):  # pragma: no cover - compiled
    """The parts of rows _PART taken from split q's sums (``sacc -= part``)."""
    nb = TIME_BLOCK
    base = (_SPLIT + 3 * q) * nb
    for a in range(3):
        for i in range(m):
            w[base + a * nb + i] -= w[(_PART + a) * nb + i]


@njit(cache=True, nogil=True)
def cutter_kernel(t, omega, radius, c0, s0, cos_tilt, sin_tilt, on_split, fn_tab, fr_tab,
                  z_bot, z_top, bounds, psi_c, psi_s, arc_limit, a_l, nodes, first_node, h,
                  fluctuate, center, splits, res, place, ci, si, add, sub, rows):  # pragma: no cover - compiled
    """Loads at times t: the resultants into ``res`` (nt, 6) and, with ``place`` False, the
    center block's and splits' loads into ``center`` (nt, 6) and ``splits`` (nt, ns, 3); with
    ``place`` True, instead, the force rows into ``rows`` (nt, n) (``ci`` (6,) and ``si``
    (ns, 3) the loaded DOFs, ``add``, ``sub`` (n,) the constant terms: the module docstring). See the
    module docstring. ``nodes`` is (n_cutters, n_nodes), ``arc_limit`` :func:`sector_arc`."""
    nt = t.shape[0]
    nc = radius.shape[0]
    ns = psi_c.shape[0]
    last = nodes.shape[1] - 1
    nb = TIME_BLOCK
    w = np.empty((ROWS + 3 * ns) * nb)
    jj = np.zeros(nb, dtype=np.int64)
    base_row = np.empty(add.shape[0] if place else 0)
    for j in range(base_row.shape[0]):  # the row of a DOF without cutter loads
        base_row[j] = (0.0 + add[j]) - sub[j]
    for i0 in range(0, nt, nb):
        m = min(nb, nt - i0)
        i_lo = 0
        i_hi = 0
        for i in range(m):
            ti = t[i0 + i]
            if ti < t[i0 + i_lo]:
                i_lo = i
            if ti > t[i0 + i_hi]:
                i_hi = i
            ang = omega * ti
            w[_COS * nb + i] = math.cos(ang)
            w[_SIN * nb + i] = math.sin(ang)
            if fluctuate:
                jj[i], w[_WEIGHT * nb + i] = grid_position(ti, h, first_node, last)
        for row in range(_ACC, _ACC + 6):
            for i in range(m):
                w[row * nb + i] = 0.0
        for row in range(_SPLIT, _SPLIT + 3 * ns):
            for i in range(m):
                w[row * nb + i] = 0.0
        arc = omega * (t[i0 + i_hi] - t[i0 + i_lo])
        ct_lo = w[_COS * nb + i_lo]
        st_lo = w[_SIN * nb + i_lo]
        ct_hi = w[_COS * nb + i_hi]
        st_hi = w[_SIN * nb + i_hi]
        for k in range(nc):
            r = radius[k]
            ck = c0[k]
            sk = s0[k]
            cb = cos_tilt[k]
            sb = sin_tilt[k]
            split_cutter = on_split[k] and ns > 0
            # Resolve zone and sector once for the block when provably constant over it.
            zone_fixed = False
            sec_fixed = False
            zi = 0
            iq = 0
            if arc < MAX_BLOCK_ARC:
                c_lo = ck * ct_lo - sk * st_lo
                s_lo = sk * ct_lo + ck * st_lo
                c_hi = ck * ct_hi - sk * st_hi
                s_hi = sk * ct_hi + ck * st_hi
                y_min = min(r * s_lo, r * s_hi)
                y_max = max(r * s_lo, r * s_hi)
                if c_lo >= 0.0 and c_hi <= 0.0 and s_lo > 0.0:   # sweeps over the top
                    y_max = r
                if c_lo <= 0.0 and c_hi >= 0.0 and s_lo < 0.0:   # sweeps under the bottom
                    y_min = -r
                crossed = False
                for q in range(bounds.shape[0]):
                    if y_min < bounds[q] <= y_max:
                        crossed = True
                        break
                if not crossed:
                    zi = zone_at(y_min, z_bot, z_top)
                    zone_fixed = zi >= 0
                if split_cutter:
                    iq = sector_at(c_lo, s_lo, psi_c, psi_s)
                    sec_fixed = (iq == sector_at(c_hi, s_hi, psi_c, psi_s)
                                 and arc < arc_limit)
            if fluctuate:
                _factors(w, m, k, nodes, jj)
            fn0 = fn_tab[k, zi]
            fr0 = fr_tab[k, zi]
            if zone_fixed and (sec_fixed or not split_cutter):
                # literal flags: each variant is its own loop, without branches
                if split_cutter:
                    if fluctuate:
                        _resolved(w, m, ck, sk, cb, sb, r, fn0, fr0, True, True)
                    else:
                        _resolved(w, m, ck, sk, cb, sb, r, fn0, fr0, False, True)
                    _to_split(w, m, iq)
                elif fluctuate:
                    _resolved(w, m, ck, sk, cb, sb, r, fn0, fr0, True, False)
                else:
                    _resolved(w, m, ck, sk, cb, sb, r, fn0, fr0, False, False)
                continue
            for i in range(m):  # a zone or a sector that may change within the block: step by step
                c = ck * w[_COS * nb + i] - sk * w[_SIN * nb + i]
                s = sk * w[_COS * nb + i] + ck * w[_SIN * nb + i]
                if zone_fixed:
                    fn = fn0
                    fr = fr0
                else:
                    z = zone_at(r * s, z_bot, z_top)
                    if z < 0:  # only at the very edge of a covered face
                        z = nearest_zone(r * s, z_bot, z_top)
                    fn = fn_tab[k, z]
                    fr = fr_tab[k, z]
                if fluctuate:
                    g = w[_FACTOR * nb + i]
                    fn *= g
                    fr *= g
                fa = fn * cb
                frad = fn * sb
                fx = frad * c - fr * s
                fy = frad * s + fr * c
                w[(_ACC + 0) * nb + i] += fa
                w[(_ACC + 1) * nb + i] += fr * r
                w[(_ACC + 2) * nb + i] += fa * r * s
                w[(_ACC + 3) * nb + i] -= fa * r * c
                w[(_ACC + 4) * nb + i] += fx
                w[(_ACC + 5) * nb + i] += fy
                if split_cutter:
                    q = iq if sec_fixed else sector_at(c, s, psi_c, psi_s)
                    base = (_SPLIT + 3 * q) * nb + i
                    w[base] -= fx
                    w[base + nb] -= fy
                    w[base + 2 * nb] -= fa
        for i in range(m):
            ii = i0 + i
            for a in range(6):
                res[ii, a] = w[(_ACC + a) * nb + i]
            if place:
                _body_values(w, i, ns, psi_c, psi_s, a_l, rows[ii], True, ci, si, add, sub, base_row)
            else:
                _body_values(w, i, ns, psi_c, psi_s, a_l, center[ii], False, ci, si, add, sub, splits[ii])


@njit(cache=True, nogil=True, inline="always")
def _body_values(w, i, ns, psi_c, psi_s, a_l, out, place, ci, si, add, sub, more):  # pragma: no cover - compiled
    """Time ``i`` of the block: the splits' loads (tau mu z) and the center block's (its own
    cutters' loads, less the splits', plus the moments of the split forces it carries). With
    ``place`` False: the center's into ``out`` (6,), the splits' into ``more`` (ns, 3); with
    ``place`` True: the force row into ``out`` (n,) from the constant row ``more`` (n,), the loaded
    DOFs as the module docstring says."""
    nb = TIME_BLOCK
    cx = -w[(_ACC + 4) * nb + i]
    cy = -w[(_ACC + 5) * nb + i]
    cz = -w[(_ACC + 0) * nb + i]
    mx = -w[(_ACC + 2) * nb + i]
    my = -w[(_ACC + 3) * nb + i]
    mz = -w[(_ACC + 1) * nb + i]
    if place:
        for j in range(out.shape[0]):
            out[j] = more[j]
    for q in range(ns):
        base = (_SPLIT + 3 * q) * nb + i
        sx = w[base]
        sy = w[base + nb]
        sz = w[base + 2 * nb]
        tau = -psi_s[q] * sx + psi_c[q] * sy
        mu = psi_c[q] * sx + psi_s[q] * sy
        if place:  # kept for the row, in the place of the split's sums (read above)
            w[base] = tau
            w[base + nb] = mu
        else:
            more[q, 0] = tau
            more[q, 1] = mu
            more[q, 2] = sz
        cx -= sx
        cy -= sy
        cz -= sz
        # minus the moment about the origin of the split force at a_q = a_L*e_r(psi_q)
        mx -= a_l * psi_s[q] * sz
        my += a_l * psi_c[q] * sz
        mz -= a_l * tau
    if place:  # as tbmdyn.analysis.forcing's placement: the center's DOFs first, then the splits'
        _put(out, ci[0], cx, add, sub)
        _put(out, ci[1], cy, add, sub)
        _put(out, ci[2], cz, add, sub)
        _put(out, ci[3], mx, add, sub)
        _put(out, ci[4], my, add, sub)
        _put(out, ci[5], mz, add, sub)
        for q in range(ns):
            for d in range(3):
                _put(out, si[q, d], w[(_SPLIT + 3 * q + d) * nb + i], add, sub)
    else:
        out[0] = cx
        out[1] = cy
        out[2] = cz
        out[3] = mx
        out[4] = my
        out[5] = mz


@njit(cache=True, inline="always")
def _put(row, j, value, add, sub):  # pragma: no cover - compiled
    """A loaded DOF ``j`` of a force row: ``(value + add[j]) - sub[j]``."""
    row[j] = (value + add[j]) - sub[j]
