"""Disc cutter layout of the cutterhead: the default generated layout and the CSV reader.

A layout is a list of cutters, each with its track radius ``r`` (m), its azimuth at t = 0
(``phase``, rad, from +X towards +Y, docs/model.md §1), its tilt (rad; gauge cutters lean outwards on
the curved periphery of the face profile, 0 for the others) and its kind (``center``, ``face``,
``gauge``). All cutter tips are taken in the face plane z = 0 (axial set-back of the gauge cutters
on the profile is not modelled, like the axial lever arms of the rest of the model).

Which body carries a cutter
---------------------------
A cutter at ``r < a_L`` (``cutterhead.split_radius``) sits on the center block. A cutter at
``r >= a_L`` sits on a split; in the machine model the splits are bodies at *fixed* azimuths
(docs/model.md §2: the model is a small-motion model about the rotating state, and "split i" is the
split currently at azimuth psi_i). We therefore assign a split cutter to the split whose sector
contains its **current** azimuth ``theta_k(t) = phase_k + Omega*t``; sectors are centred on
``split_azimuths_deg`` and bounded half-way between neighbouring splits (nearest split azimuth,
ties to the first split listed). The load on each split thus varies as cutters pass from one
sector into the next, which is the excitation the paper's split model sees. ``CutterLayout.body``
records the assignment at t = 0; :func:`assign_bodies` gives it for any azimuths. With no splits
every cutter is on the center block.

Default layout (:func:`default_layout`)
---------------------------------------
[assumed] generated from the schema's ``loads.cutters`` parameters:

* ``center_cutters`` center cutters at radii ``(i + 0.75)*S``, ``S = face_spacing``;
* face cutters evenly spaced (spacing within a few per cent of S) from the last center cutter to
  the start of the gauge zone;
* ``gauge_cutters`` gauge cutters on a circular profile arc whose tilt increases linearly to
  ``gauge_tilt_max_deg``; the arc radius is chosen so that the spacing *along the profile* is S,
  and the last gauge cutter is at ``diameter/2 - cutters.gauge_margin``;
* phasing: the cutters, ordered by radius, go round-robin onto ``arms`` spiral arms at
  ``2*pi*a/arms``; each round advances the arms by ``2*pi/n_rounds``, so that the arms make one
  full turn from the center to the gauge. Successive tracks are ``2*pi/arms`` apart and the
  small residual offsets of the rounds cancel round the turn: the unbalanced radial force and the
  overturning moment of a homogeneous face are small (tested).

For the default 8.53 m machine this gives 8 center + 36 face + 8 gauge = 52 cutters, face spacing
84 mm, last gauge cutter at 4.245 m (Robbins' 8.03 m Dahuofang TBM carried 8 + 43 = 51).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tbmdyn.errors import InputError
from tbmdyn.excitation.csvtable import read_csv_table
from tbmdyn.machine.schema import MAX_CUTTERS, Cutterhead, Cutters

if TYPE_CHECKING:  # imported by to_frame: a time response does not load pandas
    import pandas as pd

KINDS = ("center", "face", "gauge")

GAUGE_MARGIN = Cutters.model_fields["gauge_margin"].default
"""Default of ``loads.cutters.gauge_margin`` (m): the last gauge track is at ``diameter/2 - margin``."""

CENTER_KIND_FRACTION = 0.2
"""[assumed] a CSV cutter without ``kind`` and without tilt is a center cutter when
``r < CENTER_KIND_FRACTION * diameter/2``, else a face cutter (tilted ones are gauge cutters).
The kind is informative only; forces do not depend on it."""


@dataclass(frozen=True, eq=False)
class CutterLayout:
    """The cutters of a cutterhead (arrays of equal length, SI units).

    ``radius`` m; ``phase`` rad, azimuth at t = 0 from +X towards +Y; ``tilt`` rad (gauge
    cutters, 0 for others); ``kind`` one of :data:`KINDS`; ``body`` the carrying body at t = 0:
    0 = center block, i = split i (1-based).
    """

    radius: np.ndarray
    phase: np.ndarray
    tilt: np.ndarray
    kind: np.ndarray
    body: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.radius).shape[0]
        conv = {"radius": float, "phase": float, "tilt": float, "kind": object, "body": np.int64}
        for name, dtype in conv.items():
            arr = np.array(getattr(self, name), dtype=dtype).reshape(-1)
            if arr.shape[0] != n:
                raise ValueError(f"CutterLayout.{name}: {arr.shape[0]} values, expected {n}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        bad = [k for k in self.kind if k not in KINDS]
        if bad:
            raise ValueError(f"CutterLayout.kind: unknown kind {bad[0]!r} (expected one of {KINDS})")

    def __len__(self) -> int:
        return int(self.radius.shape[0])

    def to_frame(self) -> pd.DataFrame:
        """One row per cutter: radius_m, phase_deg, tilt_deg, kind, body (at t = 0)."""
        import pandas as pd

        return pd.DataFrame({
            "radius_m": self.radius,
            "phase_deg": np.degrees(self.phase),
            "tilt_deg": np.degrees(self.tilt),
            "kind": self.kind.astype(str),
            "body": self.body,
        })

    def write_csv(self, path: str | Path) -> None:
        """Write the layout in the format :func:`read_layout_csv` reads."""
        frame = self.to_frame().drop(columns="body")
        frame.to_csv(path, index=False, float_format="%.6f")

    def with_bodies(self, cutterhead: Cutterhead) -> CutterLayout:
        """The same cutters with ``body`` re-assigned for ``cutterhead``'s splits."""
        body = assign_bodies(self.radius, self.phase, cutterhead)
        return CutterLayout(self.radius, self.phase, self.tilt, self.kind, body)


def split_azimuths(cutterhead: Cutterhead) -> np.ndarray:
    """The split azimuths in rad, in split order (split i is element i-1)."""
    return np.radians(np.asarray(cutterhead.split_azimuths_deg, dtype=float))


def assign_bodies(radius: np.ndarray, azimuth: np.ndarray, cutterhead: Cutterhead) -> np.ndarray:
    """Body carrying each cutter at the given current azimuths (0 center, i split i).

    Center block if ``r < split_radius``, else the split of nearest azimuth (the sector centred
    on it); ties go to the split listed first. Broadcasts ``radius`` against ``azimuth``.
    """
    radius, azimuth = np.broadcast_arrays(np.asarray(radius, float), np.asarray(azimuth, float))
    psi = split_azimuths(cutterhead)
    body = np.zeros(radius.shape, dtype=np.int64)
    if psi.size == 0:
        return body
    closeness = np.cos(azimuth[..., None] - psi)  # argmax = nearest azimuth (first on ties)
    nearest = np.argmax(closeness, axis=-1) + 1
    on_split = radius >= cutterhead.split_radius
    body[on_split] = nearest[on_split]
    return body


def _spiral_phases(n: int, arms: int) -> np.ndarray:
    """Multi-arm spiral phasing of ``n`` cutters ordered by radius (see module docstring)."""
    j = np.arange(n)
    rounds = max(1, math.ceil(n / arms))
    return np.mod(2.0 * np.pi * (j % arms) / arms + 2.0 * np.pi * (j // arms) / rounds, 2.0 * np.pi)


def default_layout(cutterhead: Cutterhead | None = None, cutters: Cutters | None = None) -> CutterLayout:
    """The generated default layout for ``cutterhead`` and the ``cutters`` parameters."""
    cutterhead = cutterhead or Cutterhead()
    cutters = cutters or Cutters()
    s = cutters.face_spacing
    head_r = cutterhead.diameter / 2.0
    n_c, n_g = cutters.center_cutters, cutters.gauge_cutters
    beta_max = math.radians(cutters.gauge_tilt_max_deg)

    r_center = (np.arange(n_c) + 0.75) * s
    r_last = head_r - cutters.gauge_margin
    if n_g > 0 and beta_max > 0:
        beta = beta_max * np.arange(1, n_g + 1) / n_g
        rho = s * n_g / beta_max  # profile arc radius: spacing along the arc = rho*dbeta = S
        r_g0 = r_last - rho * math.sin(beta_max)
        r_gauge = r_g0 + rho * np.sin(beta)
    else:
        beta = np.zeros(n_g)
        r_g0 = r_last - n_g * s
        r_gauge = r_g0 + s * np.arange(1, n_g + 1)
    r_inner = r_center[-1] if n_c else 0.0
    span = r_g0 - r_inner
    if span < 0.5 * s:
        raise InputError(
            f"the default layout does not fit: {n_c} center and {n_g} gauge cutters at "
            f"{s * 1e3:.0f} mm spacing need more than the {head_r:.3f} m radius",
            key="loads.cutters")
    n_f = max(1, round(span / s))
    if n_c + n_f + n_g > MAX_CUTTERS:
        raise InputError(f"the default layout would have {n_c + n_f + n_g} cutters, more than {MAX_CUTTERS} "
                         f"(face_spacing {s:g} m is too small for the {head_r:.3f} m radius: use a larger "
                         "loads.cutters.face_spacing)", key="loads.cutters.face_spacing")
    r_face = r_inner + span * np.arange(1, n_f + 1) / n_f

    radius = np.concatenate([r_center, r_face, r_gauge])
    tilt = np.concatenate([np.zeros(n_c + r_face.size), beta])
    kind = np.array(["center"] * n_c + ["face"] * r_face.size + ["gauge"] * n_g, dtype=object)
    phase = _spiral_phases(radius.size, cutters.arms)
    return CutterLayout(radius, phase, tilt, kind, assign_bodies(radius, phase, cutterhead))


_REQUIRED = ("radius_m", "phase_deg", "tilt_deg")


def read_layout_csv(path: str | Path, cutterhead: Cutterhead | None = None) -> CutterLayout:
    """Read a cutter layout: CSV with header ``radius_m,phase_deg,tilt_deg[,kind]``.

    Blank lines and lines starting with ``#`` are skipped; column names are case-insensitive.
    Every problem raises :class:`InputError` naming the file and the line: missing, unknown or
    repeated columns, wrong field count, non-numeric or non-finite values, negative radius, radius
    beyond the cutterhead, tilt outside [0, 90) deg, unknown kind, or no cutters at all.
    """
    cutterhead = cutterhead or Cutterhead()
    head_r = cutterhead.diameter / 2.0
    table = read_csv_table(path, "cutter layout", required=_REQUIRED, optional=("kind",), lower=True)
    rows: list[tuple[float, float, float, str | None]] = []
    if len(table.rows) > MAX_CUTTERS:
        raise table.error(f"lists {len(table.rows)} cutters, more than {MAX_CUTTERS}")
    for row in table.rows:
        r, phase, tilt = (table.number(row, col) for col in _REQUIRED)
        if r < 0:
            raise table.error(f"radius_m: negative radius ({r:g} m)", row)
        if r > head_r:
            raise table.error(f"radius_m: {r:g} m is beyond the cutterhead radius {head_r:g} m", row)
        if not 0.0 <= tilt < 90.0:
            raise table.error(f"tilt_deg: {tilt:g} deg outside [0, 90)", row)
        kind = row.values.get("kind") or None
        if kind is not None and kind.lower() not in KINDS:
            raise table.error(f"kind: unknown kind {kind!r} (expected center, face or gauge)", row)
        rows.append((r, phase, tilt, kind.lower() if kind else None))
    if not rows:
        raise table.error("no cutters listed after the header")

    radius = np.array([r[0] for r in rows])
    phase = np.radians(np.array([r[1] for r in rows]))
    tilt = np.radians(np.array([r[2] for r in rows]))
    kind = np.array([
        k if k is not None else ("gauge" if t > 0 else
                                 "center" if rad < CENTER_KIND_FRACTION * head_r else "face")
        for rad, t, k in zip(radius, tilt, (r[3] for r in rows), strict=True)], dtype=object)
    return CutterLayout(radius, phase, tilt, kind, assign_bodies(radius, phase, cutterhead))


def layout_for(cutterhead: Cutterhead, cutters: Cutters) -> CutterLayout:
    """The layout the machine file asks for: generated (``'default'``) or read from its CSV."""
    if cutters.layout == "default":
        return default_layout(cutterhead, cutters)
    return read_layout_csv(cutters.layout, cutterhead)
