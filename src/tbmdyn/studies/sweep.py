"""General parameter sweeps: a grid (or list) of cases, run in parallel, stored so nothing is lost.

Grammar (``tbmdyn sweep``)
--------------------------
``--vary PATH=V1,V2,...``   the listed values of one parameter; each value is read as a TOML value
                            (``8.9e7``, ``"4 rpm"``, ``[0, 45, 90]`` - commas inside brackets or
                            quotes do not split).
``--vary PATH=START:STOP:N`` ``N`` evenly spaced values from START to STOP inclusive (numbers; integers
                            stay integers when every value is integral).
Several ``--vary`` make the Cartesian grid; ``--cases FILE.csv`` gives an explicit list instead (one
column per parameter path, one row per case, cells read like ``--vary`` values); both together
make the product. ``PATH`` is a machine-file path (``operation.speed_rpm``) or a pseudo-parameter:

* ``mass-fraction`` - the center block's share of the cutterhead mass (a fraction, 0.4 = 40 %),
  keeping the cutterhead total at 64 000 kg [T5]; the splits share the rest equally.

``--metric`` (repeatable) chooses what is kept per case:

======================  =========================================================================
``rms:LABEL``           RMS about the mean of DOF ``LABEL`` (``rms:center.z``), m or rad
``p2p:LABEL``           peak-to-peak of DOF ``LABEL``; ``max:LABEL`` its max ``|x|``; ``mean:LABEL``
``rms:A-B``             (any of the four) the difference of two DOFs, e.g. the shaft twist
                        ``rms:motor*.rz-pinion*.rz`` (patterns paired in natural order)
``radial-rms:BODY``     RMS of the body's radial vibration magnitude
                        ``rho(t) = |(x - mean x, y - mean y)|`` (``x``/``y`` DOFs; a pinion's ``h``,
                        ``v``; a split's ``mu``); also ``radial-p2p``, ``radial-max``, ``radial-mean``
``freq:K``              the K-th natural frequency in Hz (1-based, ascending, rigid modes included,
                        as ``tbmdyn modal``)
``summary:KEY:COLUMN``  a column (mean, rms, p2p, max_abs) of the time-response summary: KEY a DOF
                        label, or ``BODY.radial`` the per-body summary's radial row
                        ``sqrt(x^2 + y^2)`` of the total displacement (pinions ``h``, ``v``); SI
======================  =========================================================================

A ``*`` in LABEL/BODY/KEY matches several (``p2p:pinion*.v``): the metric is the largest value over
the matches. Time metrics are measured over the steady window after ``--transient S`` seconds of
machine time. A sweep whose metrics are all ``freq:`` never integrates in time (the fast path).

Execution
---------
Default: this machine's cores, in worker processes (:class:`concurrent.futures.ProcessPoolExecutor`,
``fork`` start method where available, ``--jobs N`` of them; ``--jobs 1`` runs in the calling
process, where up to 8 pending cases that differ only in what does not make the loads (masses,
stiffnesses, damping, drive) and share seed, duration and step - so only with ``seed_mode="common"``
- are integrated together by :func:`evaluate_cases` (should such a batch fail, its cases run one by
one). ``--workers N`` starts a local Dask cluster of N single-threaded worker processes;
``--scheduler ADDRESS`` (or a scheduler JSON file) uses an existing Dask cluster. Each case carries
its whole machine (SI values), so remote workers need no shared files.

Each case is seeded by :func:`case_seed`: 31 bits of SHA-256 of the base seed and the case's
sorted ``PATH=VALUE`` text, so a result does not depend on where or in which order it ran
(``seed_mode="common"`` gives every case its machine's ``loads.seed`` instead - the base seed
unless the case sets ``loads.seed``: common random numbers).

Store
-----
One NetCDF file (NetCDF-3 64-bit offset, written by xarray's ``scipy`` engine: about 10 ms a write
where h5netcdf takes about 100 ms), rewritten whole and atomically (temp file + rename) after every
finished case, so it is always complete and loses nothing but the cases in flight. Dimension
``case``; one coordinate per varied parameter along ``case`` (numbers, or canonical TOML text for
lists and strings); variables: one per metric (named by its text, e.g. ``rms:center.z``, NaN until
done), ``status`` ("done", "failed", "pending"), ``error`` (one line), ``seed``, ``case_key``
(the case's ``PATH=VALUE`` overrides), ``elapsed_s``, ``worker`` and ``run`` (the run that computed
it). Attributes: ``tbmdyn_sweep`` (format version), ``settings`` and ``metrics`` (JSON), ``grid``
(JSON ``[[name, size], ...]`` when the cases form a Cartesian grid; see :func:`as_grid`),
``config`` (the base machine as TOML) and ``runs``. Rerunning the same sweep on the same store skips
the done cases and recomputes the failed and pending ones; a store written with other settings is
refused (``overwrite=True`` / ``--overwrite`` starts afresh). A lock file beside the store keeps two
sweeps from writing it at once.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import csv
import difflib
import fnmatch
import hashlib
import itertools
import json
import math
import os
import re
import socket
import sys
import time
import tomllib
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tbmdyn.errors import InputError
from tbmdyn.machine.loader import parse_override
from tbmdyn.machine.schema import Machine

__all__ = [
    "CUTTERHEAD_TOTAL_MASS",
    "Case",
    "Metric",
    "SweepResult",
    "as_grid",
    "build_cases",
    "case_machine",
    "case_seed",
    "evaluate_case",
    "evaluate_cases",
    "grid_cases",
    "parse_metric",
    "parse_metrics",
    "parse_vary",
    "read_cases_csv",
    "run_sweep",
]

STORE_FORMAT = 1
CUTTERHEAD_TOTAL_MASS = 64_000.0
"""kg, the cutterhead of paper Table 5 (center block + four splits)."""

DEFAULT_METRICS = ("radial-rms:center", "rms:center.rz", "p2p:center.z")
DEFAULT_TRANSIENT = 1.0
BATCH_CASES = 8
"""With ``--jobs 1``, up to this many pending cases whose machines have the same loads (and seed,
duration and step) are integrated together (:func:`tbmdyn.analysis.response.simulate_models`)."""
EXIT_AFTER_ENV = "TBMDYN_SWEEP_EXIT_AFTER"
"""Testing hook: the sweep process ``os._exit(3)``-s right after storing this many cases (a crash)."""

STATS = {"mean": "mean", "rms": "rms", "p2p": "p2p", "max": "max_abs"}
DOF_SUMMARY_COLUMNS = ("mean", "rms", "p2p", "max_abs")


# ----------------------------------------------------------------------------------------------
# metrics
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Metric:
    """One quantity kept per case: ``kind`` is ``dof``, ``relative``, ``radial``, ``freq`` or ``summary``."""

    text: str
    kind: str
    target: str
    column: str = ""

    @property
    def modal(self) -> bool:
        return self.kind == "freq"

    @property
    def name(self) -> str:
        """Variable name in the store (the metric text itself)."""
        return self.text

    @property
    def units(self) -> str:
        if self.kind == "freq":
            return "Hz"
        if self.kind == "radial":
            return "m"
        if self.kind in ("dof", "relative"):
            return "rad" if self.target.rsplit(".", 1)[-1] in ("rx", "ry", "rz") else "m"
        return ""

    @property
    def mode(self) -> int:
        return int(self.target)


_METRIC_HELP = ("expected rms:LABEL, p2p:LABEL, max:LABEL, mean:LABEL, radial-rms:BODY, freq:K or "
                "summary:KEY:COLUMN")
_LABEL_RE = re.compile(r"^[A-Za-z0-9_*?\[\]]+(\.[A-Za-z0-9_*?\[\]]+)?$")


def parse_metric(text: str) -> Metric:
    """Read one ``--metric`` text (grammar in the module docstring); bad text -> InputError."""
    raw = text.strip()
    head, sep, rest = raw.partition(":")
    head = head.strip().lower()
    rest = rest.strip()

    def bad(reason: str) -> InputError:
        return InputError(f"{reason} in {text!r}", source="--metric")

    if not sep or not rest:
        raise bad(_METRIC_HELP)
    if head == "freq":
        try:
            k = int(rest)
        except ValueError:
            raise bad("freq:K needs a mode number K (an integer >= 1)") from None
        if k < 1:
            raise bad("freq:K needs K >= 1 (modes count from 1)")
        return Metric(f"freq:{k}", "freq", str(k))
    if head in STATS:
        parts = rest.split("-")
        if len(parts) > 2 or any(not _LABEL_RE.match(p) or "." not in p for p in parts):
            raise bad(f"{head}:LABEL needs a DOF label body.dof such as center.z (or LABEL-LABEL)")
        return Metric(f"{head}:{rest}", "relative" if len(parts) == 2 else "dof", rest, STATS[head])
    if head.startswith("radial-"):
        stat = head.removeprefix("radial-")
        if stat not in STATS:
            raise bad(f"unknown statistic {stat!r}; use radial-rms, radial-p2p, radial-max or radial-mean")
        if not _LABEL_RE.match(rest) or "." in rest:
            raise bad(f"{head}:BODY needs a body name such as center or pinion3")
        return Metric(f"{head}:{rest}", "radial", rest, STATS[stat])
    if head == "summary":
        key, sep2, column = rest.rpartition(":")
        if not sep2 or not key or not column:
            raise bad("summary:KEY:COLUMN needs a DOF label or body name and a column")
        if not _LABEL_RE.match(key) or "." not in key:
            raise bad(f"summary KEY is a DOF label (center.z) or BODY.radial, got {key!r}")
        return Metric(f"summary:{key}:{column}", "summary", key, column)
    close = difflib.get_close_matches(head, [*STATS, "radial-rms", "freq", "summary"], n=1, cutoff=0.5)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    raise bad(f"unknown metric kind {head!r}{hint} ({_METRIC_HELP})")


def parse_metrics(texts: Iterable[str | Metric] | None) -> tuple[Metric, ...]:
    """Parse and de-duplicate metrics (order kept); none given -> :data:`DEFAULT_METRICS`."""
    texts = list(texts or ())
    out: dict[str, Metric] = {}
    for t in texts or DEFAULT_METRICS:
        m = t if isinstance(t, Metric) else parse_metric(t)
        out.setdefault(m.text, m)
    return tuple(out.values())


def _matches(pattern: str, names: Sequence[str], what: str, metric: Metric) -> list[str]:
    found = [n for n in names if fnmatch.fnmatchcase(n, pattern)]
    if not found:
        close = difflib.get_close_matches(pattern, list(names), n=1, cutoff=0.5)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise InputError(f"no {what} matches {pattern!r}{hint}", source="--metric", key=metric.text)
    return found


def _bodies(dofs: Sequence[str]) -> list[str]:
    return list(dict.fromkeys(d.split(".", 1)[0] for d in dofs))


def _radial_dofs(body: str, dofs: Sequence[str]) -> list[str]:
    """The DOFs whose vector sum is the body's radial vibration: x and y; a pinion's h and v (its
    in-plane motion); a split's mu (its tau carries the drive's rigid rotation a_L * rz)."""
    have = {d.split(".", 1)[1] for d in dofs if d.split(".", 1)[0] == body}
    for group in (("x", "y"), ("h", "v"), ("mu",)):
        if set(group) <= have:
            return [f"{body}.{g}" for g in group]
    return []


def check_metrics(metrics: Sequence[Metric], dofs: Sequence[str]) -> None:
    """Check the metrics against a model's DOF labels (typos -> InputError with did-you-mean)."""
    bodies = _bodies(dofs)
    for m in metrics:
        if m.kind == "freq" and m.mode > len(dofs):
            raise InputError(f"mode {m.mode} does not exist (the model has {len(dofs)} modes)",
                             source="--metric", key=m.text)
        elif m.kind == "dof":
            _matches(m.target, dofs, "DOF", m)
        elif m.kind == "relative":
            _relative_pairs(m, dofs, InputError)
        elif m.kind == "radial":
            found = _matches(m.target, bodies, "body", m)
            if not any(_radial_dofs(b, dofs) for b in found):
                raise InputError(f"body {m.target!r} has no radial DOFs (x/y, h/v or mu)", source="--metric",
                                 key=m.text)
        elif m.kind == "summary":
            _matches(m.target, [*dofs, *_summary_radial_keys(dofs)], "DOF or BODY.radial", m)
            if m.column not in DOF_SUMMARY_COLUMNS:
                close = difflib.get_close_matches(m.column, DOF_SUMMARY_COLUMNS, n=1, cutoff=0.4)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                raise InputError(f"unknown summary column {m.column!r}{hint} (columns: "
                                 f"{', '.join(DOF_SUMMARY_COLUMNS)})", source="--metric", key=m.text)


# ----------------------------------------------------------------------------------------------
# evaluating one case
# ----------------------------------------------------------------------------------------------


class CaseError(RuntimeError):
    """A case could not be evaluated (recorded in the store, the sweep goes on)."""


def _largest(values: Iterable[float]) -> float:
    vals = [float(v) for v in values]
    return max(vals) if vals else math.nan


def _radial_stat(time_: np.ndarray, disp: np.ndarray, dofs: Sequence[str], body: str, column: str,
                 transient: float) -> float:
    cols = [list(dofs).index(d) for d in _radial_dofs(body, dofs)]
    if not cols:
        raise CaseError(f"body {body!r} has no radial DOFs")
    keep = np.asarray(time_) >= float(np.asarray(time_)[0]) + transient - 1e-12
    x = np.asarray(disp)[keep][:, cols]
    if x.shape[0] == 0:
        raise CaseError(f"the transient {transient:g} s leaves no steady window")
    rho = np.sqrt(((x - x.mean(axis=0)) ** 2).sum(axis=1))
    if column == "rms":
        return float(np.sqrt(np.mean(rho**2)))
    if column == "p2p":
        return float(rho.max() - rho.min())
    if column == "max_abs":
        return float(rho.max())
    return float(rho.mean())


def _natural(label: str) -> list[Any]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", label)]


def _relative_pairs(m: Metric, dofs: Sequence[str], error: type[Exception]) -> list[tuple[str, str]]:
    """``A-B``: the matches of A and of B, paired in natural order (``motor*.rz-pinion*.rz``)."""
    pa, pb = m.target.split("-")
    found = []
    for pattern in (pa, pb):
        hits = sorted((d for d in dofs if fnmatch.fnmatchcase(d, pattern)), key=_natural)
        if not hits:
            close = difflib.get_close_matches(pattern, list(dofs), n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            if error is InputError:
                raise InputError(f"no DOF matches {pattern!r}{hint}", source="--metric", key=m.text)
            raise error(f"{m.text}: no DOF matches {pattern!r}")
        found.append(hits)
    if len(found[0]) != len(found[1]):
        msg = f"{pa!r} matches {len(found[0])} DOFs but {pb!r} {len(found[1])}: they are paired in order"
        if error is InputError:
            raise InputError(msg, source="--metric", key=m.text)
        raise error(f"{m.text}: {msg}")
    return list(zip(found[0], found[1], strict=True))


def _relative_stat(response: Any, a: str, b: str, column: str, transient: float) -> float:
    dofs = list(response.dofs)
    t = np.asarray(response.time)
    keep = t >= t[0] + transient - 1e-12
    disp = np.asarray(response.displacement)
    x = disp[keep, dofs.index(a)] - disp[keep, dofs.index(b)]
    if x.size == 0:
        raise CaseError(f"the transient {transient:g} s leaves no steady window")
    if column == "rms":
        return float(np.sqrt(np.mean((x - x.mean()) ** 2)))
    if column == "p2p":
        return float(x.max() - x.min())
    if column == "max_abs":
        return float(np.abs(x).max())
    return float(x.mean())


def _summary_radial_keys(dofs: Sequence[str]) -> list[str]:
    """``BODY.radial`` rows of the per-body summary: bodies with x and y, or h and v."""
    have = set(dofs)
    out = []
    for body in _bodies(dofs):
        if {f"{body}.x", f"{body}.y"} <= have or {f"{body}.h", f"{body}.v"} <= have:
            out.append(f"{body}.radial")
    return out


def metrics_from_response(response: Any, metrics: Sequence[Metric], *, transient: float) -> dict[str, float]:
    """The time metrics of ``metrics`` from a :class:`ResponseResult` (see :func:`evaluate_case`)."""
    out: dict[str, float] = {}
    dofs = [str(d) for d in response.dofs]
    table = None
    body_table = None
    for m in metrics:
        if m.kind == "freq":
            continue
        if m.kind == "radial":
            bodies = [b for b in _bodies(dofs) if fnmatch.fnmatchcase(b, m.target) and _radial_dofs(b, dofs)]
            if not bodies:
                raise CaseError(f"{m.text}: no body with radial DOFs matches {m.target!r} in this model")
            out[m.text] = _largest(_radial_stat(np.asarray(response.time), np.asarray(response.displacement),
                                                dofs, b, m.column, transient) for b in bodies)
            continue
        if m.kind == "relative":
            out[m.text] = _largest(_relative_stat(response, a, b, m.column, transient)
                                   for a, b in _relative_pairs(m, dofs, CaseError))
            continue
        if table is None:
            table = response.summary(transient=transient)
        if m.column not in table.columns:
            raise CaseError(f"{m.text}: the summary has no column {m.column!r}")
        labels = [str(i) for i in table.index]
        found = [n for n in labels if fnmatch.fnmatchcase(n, m.target)]
        values = [float(v) for v in table.loc[found, m.column]] if found else []
        if m.kind == "summary":
            radial = [k for k in _summary_radial_keys(dofs) if fnmatch.fnmatchcase(k, m.target)]
            if radial:
                if body_table is None:
                    body_table = response.body_summary(transient=transient)
                # the per-body summary is in mm / mrad: back to SI
                values += [float(body_table.loc[(k.split(".")[0], "radial"), m.column]) * 1e-3 for k in radial]
        if not values:
            raise CaseError(f"{m.text}: nothing matches {m.target!r} in this model")
        out[m.text] = _largest(values)
    return out


def _modal_values(machine: Machine, metrics: Sequence[Metric]) -> dict[str, float]:
    """The ``freq:`` metrics of ``metrics`` from :func:`tbmdyn.api.modal`."""
    from tbmdyn import api

    out: dict[str, float] = {}
    modal_metrics = [m for m in metrics if m.modal]
    if modal_metrics:
        freqs = np.asarray(api.modal(machine).frequencies_hz)
        for m in modal_metrics:
            if m.mode > len(freqs):
                raise CaseError(f"{m.text}: mode {m.mode} does not exist (the model has {len(freqs)} modes)")
            out[m.text] = float(freqs[m.mode - 1])
    return out


def evaluate_case(machine: Machine, metrics: Sequence[Metric | str], *, transient: float = DEFAULT_TRANSIENT,
                  seed: int | None = None, duration: float | None = None,
                  dt: float | None = None) -> dict[str, float]:
    """Metric text -> value for one machine: the only place a sweep touches the analyses.

    ``freq:`` metrics come from :func:`tbmdyn.api.modal`; the others from one
    :func:`tbmdyn.api.simulate` run (``duration``/``dt``: None = the machine's solver settings,
    ``seed`` the load seed) measured after ``transient`` seconds.
    """
    from tbmdyn import api

    metrics = parse_metrics(metrics)
    out = _modal_values(machine, metrics)
    if len(out) < len(metrics):
        simulate = getattr(api, "simulate", None)
        if simulate is None:
            raise CaseError("time-response metrics need tbmdyn.api.simulate, which this build lacks")
        response = simulate(machine, duration=duration, dt=dt, seed=seed)
        out.update(metrics_from_response(response, metrics, transient=transient))
    return {m.text: out[m.text] for m in metrics}


def evaluate_cases(machines: Sequence[Machine], metrics: Sequence[Metric | str], *,
                   transient: float = DEFAULT_TRANSIENT, seed: int | None = None, duration: float | None = None,
                   dt: float | None = None, tbms: Sequence[Any] | None = None) -> list[dict[str, float]]:
    """:func:`evaluate_case` for each of ``machines``, their time responses integrated together.

    The machines must have the same loads (:func:`tbmdyn.analysis.response.load_signature`) and
    the same resolved duration, step and output decimation; ``tbms`` are their compiled models
    if already built. The values equal :func:`evaluate_case`'s. Raises what it raises, and
    ValueError for machines that cannot share a run.
    """
    from tbmdyn import api
    from tbmdyn.analysis.response import simulate_models

    metrics = parse_metrics(metrics)
    outs = [_modal_values(machine, metrics) for machine in machines]
    if any(not m.modal for m in metrics):
        runs = {(s.duration if duration is None else duration, s.dt if dt is None else dt, s.output_every)
                for s in (machine.solver for machine in machines)}
        if len(runs) != 1:
            raise ValueError(f"evaluate_cases: the machines differ in duration, dt or output_every: {sorted(runs)}")
        (run_duration, run_dt, output_every), = runs
        models = list(tbms) if tbms is not None else [api.build(machine) for machine in machines]
        responses = simulate_models(models, duration=run_duration, dt=run_dt, seed=seed, output_every=output_every)
        for out, response in zip(outs, responses, strict=True):
            out.update(metrics_from_response(response, metrics, transient=transient))
    return [{m.text: out[m.text] for m in metrics} for out in outs]


Evaluator = Callable[..., dict[str, float]]


# ----------------------------------------------------------------------------------------------
# parameters, values and cases
# ----------------------------------------------------------------------------------------------


def toml_value(value: Any) -> str:
    """Canonical TOML text of a value (floats by ``repr``: exact and platform independent)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise InputError(f"cannot use a value of type {type(value).__name__}", source="--vary")


def _read_value(raw: str) -> Any:
    raw = raw.strip()
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _split_top(raw: str, sep: str) -> list[str]:
    """Split at ``sep`` outside brackets, braces and quotes."""
    parts, depth, quote, buf = [], 0, "", []
    for ch in raw:
        if quote:
            buf.append(ch)
            if ch == quote:
                quote = ""
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == sep and depth == 0:
            parts.append("".join(buf))
            buf = []
            continue
        buf.append(ch)
    parts.append("".join(buf))
    return parts


@dataclass(frozen=True)
class PseudoParameter:
    """A named parameter that sets several machine values (e.g. ``mass-fraction``)."""

    name: str
    doc: str
    expand: Callable[[Any, Machine], list[tuple[str, Any]]]


def _mass_fraction(value: Any, base: Machine, total: float = CUTTERHEAD_TOTAL_MASS) -> list[tuple[str, Any]]:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"needs a number, got {value!r}", source="--vary", key="mass-fraction")
    f = float(value)
    if not 0.0 < f < 1.0:
        raise InputError(f"is the center block's share as a fraction in (0, 1) (0.4 = 40 %), got {f:g}",
                         source="--vary", key="mass-fraction")
    n = base.cutterhead.split_count
    if n < 1:
        raise InputError("needs at least one split (cutterhead.split_count)", source="--vary", key="mass-fraction")
    center = f * total
    split = (total - center) / n
    return [("cutterhead.center_mass", float(np.round(center, 9))),
            ("cutterhead.split_mass", float(np.round(split, 9)))]


PSEUDO_PARAMETERS = {
    "mass-fraction": PseudoParameter(
        "mass-fraction", "center block share of the 64 000 kg cutterhead [T5]; splits share the rest",
        _mass_fraction),
}


def _known_paths() -> list[str]:
    from pydantic import BaseModel

    out = []

    def walk(model: type[BaseModel], prefix: str) -> None:
        for key, fld in model.model_fields.items():
            path = f"{prefix}{key}"
            out.append(path)
            from tbmdyn.machine.loader import _model_of

            sub = _model_of(fld.annotation)
            if sub is not None:
                walk(sub, path + ".")

    walk(Machine, "")
    return out


def _check_path(path: str, source: str) -> None:
    """Unknown parameter paths -> InputError with a did-you-mean suggestion."""
    if path in PSEUDO_PARAMETERS:
        return
    known = _known_paths()
    if path in known:
        return
    close = difflib.get_close_matches(path, known + list(PSEUDO_PARAMETERS), n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    raise InputError(f"unknown parameter{hint}", source=source, key=path)


def parse_vary(text: str) -> tuple[str, list[Any]]:
    """``PATH=V1,V2,...`` or ``PATH=START:STOP:N`` -> (path, values); bad syntax -> InputError."""
    path, sep, raw = text.partition("=")
    path = path.strip()
    if not sep or not path:
        raise InputError(f"expected PATH=V1,V2,... or PATH=START:STOP:N, got {text!r}", source="--vary")
    raw = raw.strip()
    if not raw:
        raise InputError("empty grid: no values given", source="--vary", key=path)
    pieces = _split_top(raw, ":")
    if len(pieces) > 1 and not raw.startswith(("[", "{", '"', "'")):
        if len(pieces) != 3:
            raise InputError(f"a range is START:STOP:N, got {raw!r}", source="--vary", key=path)
        start, stop, num = (_read_value(p) for p in pieces)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (start, stop)):
            raise InputError(f"range START and STOP must be numbers, got {raw!r}", source="--vary", key=path)
        if isinstance(num, bool) or not isinstance(num, int):
            raise InputError(f"range N must be an integer, got {pieces[2].strip()!r}", source="--vary", key=path)
        if num < 1:
            raise InputError(f"empty grid: N = {num} values", source="--vary", key=path)
        if num == 1 and start != stop:
            raise InputError("a range of N = 1 needs START = STOP", source="--vary", key=path)
        values = np.linspace(float(start), float(stop), num)
        if isinstance(start, int) and isinstance(stop, int) and np.all(values == np.round(values)):
            out: list[Any] = [int(v) for v in np.round(values)]
        else:
            out = [float(v) for v in values]
    else:
        items = [p.strip() for p in _split_top(raw, ",")]
        if any(not p for p in items):
            raise InputError(f"empty value in {raw!r}", source="--vary", key=path)
        out = [_read_value(p) for p in items]
    canon = [toml_value(v) for v in out]
    if len(set(canon)) != len(canon):
        dup = next(c for c in canon if canon.count(c) > 1)
        raise InputError(f"value {dup} is listed twice", source="--vary", key=path)
    return path, out


@dataclass(frozen=True)
class Case:
    """One case: its coordinates (name -> value, in the sweep's parameter order) and overrides."""

    coords: tuple[tuple[str, Any], ...]
    overrides: tuple[str, ...]

    @property
    def key(self) -> str:
        """The case's identity: its sorted ``PATH=VALUE`` overrides."""
        return "; ".join(sorted(self.overrides))

    def coord(self, name: str) -> Any:
        return dict(self.coords)[name]


def make_case(params: Sequence[tuple[str, Any]], base: Machine) -> Case:
    """A case from (parameter, value) pairs; pseudo-parameters expand into machine values."""
    overrides: dict[str, str] = {}
    for name, value in params:
        pairs = PSEUDO_PARAMETERS[name].expand(value, base) if name in PSEUDO_PARAMETERS else [(name, value)]
        for path, v in pairs:
            overrides[path] = f"{path}={toml_value(v)}"
    return Case(coords=tuple((n, v) for n, v in params), overrides=tuple(overrides.values()))


def grid_cases(varies: Sequence[tuple[str, Sequence[Any]]], base: Machine) -> list[Case]:
    """The Cartesian product of ``(path, values)`` (first parameter slowest)."""
    names = [p for p, _ in varies]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise InputError("is varied twice", source="--vary", key=name)
        _check_path(name, "--vary")
        if len(varies[i][1]) == 0:
            raise InputError("empty grid: no values", source="--vary", key=name)
    return [make_case(list(zip(names, combo, strict=True)), base)
            for combo in itertools.product(*(v for _, v in varies))]


def read_cases_csv(path: str | Path) -> tuple[list[str], list[list[Any]]]:
    """Columns (parameter paths) and rows of values of a ``--cases`` CSV file."""
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if any(c.strip() for c in r)]
    except FileNotFoundError:
        raise InputError("file not found", source=str(p), key="--cases") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read ({exc.__class__.__name__})", source=str(p), key="--cases") from None
    if not rows:
        raise InputError("empty file: no header and no cases", source=str(p), key="--cases")
    header = [h.strip() for h in rows[0]]
    if any(not h for h in header) or len(set(header)) != len(header):
        raise InputError("the header needs one distinct parameter path per column", source=str(p))
    for h in header:
        _check_path(h, str(p))
    if len(rows) == 1:
        raise InputError("empty grid: the file lists no cases", source=str(p), key="--cases")
    values = []
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"line {i} has {len(row)} cells, the header {len(header)}", source=str(p))
        values.append([_read_value(c) for c in row])
    return header, values


def build_cases(base: Machine, vary: Sequence[str] = (), cases_file: str | Path | None = None) -> list[Case]:
    """Cases of ``--vary`` texts and/or a ``--cases`` CSV (their product when both are given)."""
    if not vary and cases_file is None:
        raise InputError("nothing to vary: give --vary PATH=VALUES or --cases FILE.csv", source="sweep")
    varies = [parse_vary(v) for v in vary]
    grid = grid_cases(varies, base) if varies else [Case((), ())]
    if cases_file is None:
        return grid
    header, rows = read_cases_csv(cases_file)
    clash = set(header) & {p for p, _ in varies}
    if clash:
        raise InputError("is both in --cases and --vary", source="sweep", key=sorted(clash)[0])
    out = []
    for row in rows:
        listed = make_case(list(zip(header, row, strict=True)), base)
        for g in grid:
            out.append(make_case([*listed.coords, *g.coords], base))
    keys = [c.key for c in out]
    if len(set(keys)) != len(keys):
        raise InputError("lists the same case twice", source=str(cases_file), key="--cases")
    return out


def machine_data(machine: Machine) -> dict[str, Any]:
    """The machine as plain data (SI values) that re-validates to the same machine."""
    return machine.model_dump(mode="python")


def case_machine(base: Machine | dict[str, Any], overrides: Sequence[str], *, source: str = "--vary") -> Machine:
    """The base machine with a case's ``PATH=VALUE`` overrides, validated (errors name ``source``)."""
    from pydantic import ValidationError

    from tbmdyn.machine.loader import _as_input_error

    data = copy.deepcopy(base if isinstance(base, dict) else machine_data(base))
    keys = []
    for text in overrides:
        key, value = parse_override(text)
        parts = key.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:  # an absent optional section (e.g. ring.bearing_rollers)
                child = node[part] = {}
            if not isinstance(child, dict):
                raise InputError(f"{'.'.join(parts[: i + 1])} is not a table", source=source, key=key)
            node = child
        node[parts[-1]] = value
        keys.append(key)
    try:
        return Machine.model_validate(data)
    except ValidationError as exc:
        err = _as_input_error(exc, source, keys)
        raise InputError(err.reason, source=source, key=err.key) from None
    except InputError as exc:
        raise InputError(exc.reason, source=source, key=exc.key) from None


def case_seed(base_seed: int, case: Case | Sequence[str]) -> int:
    """Seed of a case: 31 bits of SHA-256 of the base seed and the sorted overrides (0 .. 2**31-1)."""
    overrides = case.overrides if isinstance(case, Case) else tuple(case)
    text = f"{int(base_seed)}\n" + "\n".join(sorted(overrides))
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:4], "little") & 0x7FFFFFFF


# ----------------------------------------------------------------------------------------------
# worker side
# ----------------------------------------------------------------------------------------------


def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())
    return f"{exc.__class__.__name__}: {msg}" if msg else exc.__class__.__name__


def run_case_task(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate one case (runs in a worker); never raises: failures come back as ``failed``."""
    t0 = time.perf_counter()
    out = {"index": payload["index"], "key": payload["key"], "status": "failed", "values": {},
           "error": "", "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        machine = case_machine(payload["base"], payload["overrides"])
        evaluator = payload.get("evaluator") or evaluate_case
        metrics = parse_metrics(payload["metrics"])
        values = evaluator(machine, metrics, transient=payload["transient"], seed=payload["seed"],
                           duration=payload["duration"], dt=payload["dt"])
        out["values"] = {m.text: float(values[m.text]) for m in metrics}
        out["status"] = "done"
    except InputError as exc:
        out["error"] = exc.message
    except CaseError as exc:
        out["error"] = " ".join(str(exc).split())
    except Exception as exc:  # recorded per case, the sweep goes on
        out["error"] = _one_line(exc)
    out["elapsed_s"] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------------------------
# executors
# ----------------------------------------------------------------------------------------------

def _batches(payloads: Sequence[dict[str, Any]]) -> list[list[tuple[dict[str, Any], Any, Any]]]:
    """The payloads in groups of up to :data:`BATCH_CASES` that :func:`evaluate_cases` can run
    together (default evaluator, time metrics, same seed, duration, step and loads), each with its
    machine and compiled model; the others alone (machine and model None). In payload order of
    each group's first case."""
    from tbmdyn import api
    from tbmdyn.analysis.response import load_signature

    def batchable(p: dict[str, Any]) -> bool:
        return p.get("evaluator") is None and any(not parse_metric(m).modal for m in p["metrics"])

    runs = [(p["seed"], p["duration"], p["dt"]) for p in payloads]
    counts = collections.Counter(runs)
    order: list[list[tuple[dict[str, Any], Any, Any]]] = []
    open_groups: dict[str, list[tuple[dict[str, Any], Any, Any]]] = {}
    for p, run in zip(payloads, runs, strict=True):
        key = None
        if batchable(p) and counts[run] > 1:
            try:
                machine = case_machine(p["base"], p["overrides"])
                tbm = api.build(machine)
                solver = machine.solver
                key = json.dumps([load_signature(tbm, p["seed"]), solver.duration if run[1] is None else run[1],
                                  solver.dt if run[2] is None else run[2], solver.output_every],
                                 sort_keys=True, default=str)
            except Exception:  # reported by the case's own run
                key = None
        if key is None:
            order.append([(p, None, None)])
            continue
        group = open_groups.get(key)
        if group is None or len(group) == BATCH_CASES:
            group = open_groups[key] = []
            order.append(group)
        group.append((p, machine, tbm))
    return order


def _run_batch(group: list[tuple[dict[str, Any], Any, Any]]) -> Iterator[dict[str, Any]]:
    """Results of a group of :func:`_batches` evaluated together; should that fail, each case alone
    (so a failure is recorded against its own case). ``elapsed_s`` is the group's time shared out."""
    t0 = time.perf_counter()
    p0 = group[0][0]
    try:
        values = evaluate_cases([machine for _, machine, _ in group], p0["metrics"], transient=p0["transient"],
                                seed=p0["seed"], duration=p0["duration"], dt=p0["dt"],
                                tbms=[tbm for _, _, tbm in group])
    except Exception:
        for p, _, _ in group:
            yield run_case_task(p)
        return
    elapsed = (time.perf_counter() - t0) / len(group)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    for (p, _, _), vals in zip(group, values, strict=True):
        yield {"index": p["index"], "key": p["key"], "status": "done", "error": "", "worker": worker,
               "values": {k: float(v) for k, v in vals.items()}, "elapsed_s": elapsed}


def _iter_serial(payloads: Sequence[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """Run the cases in this process, batching those that share their loads (:func:`_batches`)."""
    for group in _batches(payloads):
        if len(group) == 1:
            yield run_case_task(group[0][0])
        else:
            yield from _run_batch(group)


def _mp_context():
    """``fork`` where the platform has it: workers start fast and a calling script needs no
    ``if __name__ == "__main__"`` guard (the pool is started before any thread of ours)."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _exit_with_parent(parent_pid: int) -> None:
    """Worker initializer: end this worker when the sweep process dies (killed, crashed).

    A pool worker blocked on its task queue would otherwise live on as an orphan. Linux:
    ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; everywhere: a thread that checks the parent's pid.
    """
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=watch, name="tbmdyn-parent-watch", daemon=True).start()


def _iter_processes(payloads: Sequence[dict[str, Any]], jobs: int) -> Iterator[dict[str, Any]]:
    """Submit every case to a process pool now; return an iterator over results as they finish."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context(), initializer=_exit_with_parent,
                               initargs=(os.getpid(),))
    futures = [pool.submit(run_case_task, p) for p in payloads]

    def results() -> Iterator[dict[str, Any]]:
        try:
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    raise RuntimeError("a worker process died; the finished cases are stored, run the same "
                                       "command again to resume") from None
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)  # interrupted: do not wait for cases in flight
            raise
        pool.shutdown(wait=True)  # every case is back: the workers exit now, before the sweep returns

    return results()


def _iter_dask(payloads: Sequence[dict[str, Any]], *, scheduler: str | None,
               workers: int | None) -> Iterator[dict[str, Any]]:
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        if Path(scheduler).is_file():
            client = Client(scheduler_file=scheduler, timeout="20s")
        else:
            try:
                client = Client(scheduler, timeout="20s")
            except OSError as exc:
                raise InputError(f"cannot reach the Dask scheduler ({_one_line(exc)})", source="--scheduler",
                                 key=scheduler) from None
    else:
        cluster = LocalCluster(n_workers=int(workers or 1), threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        futures = [client.submit(run_case_task, p, key=f"tbmdyn-case-{p['index']}-{p['seed']}-"
                                 f"{hashlib.sha1(p['key'].encode()).hexdigest()[:10]}", pure=False)
                   for p in payloads]
    except BaseException:
        client.close()
        if cluster is not None:
            cluster.close()
        raise

    def results() -> Iterator[dict[str, Any]]:
        try:
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except Exception as exc:  # e.g. a task whose workers kept dying
                    p = payloads[futures.index(fut)]
                    yield {"index": p["index"], "key": p["key"], "status": "failed", "values": {},
                           "error": f"dask: {_one_line(exc)}", "worker": "", "elapsed_s": math.nan}
        finally:
            for fut in futures:
                fut.cancel()
            client.close()
            if cluster is not None:
                cluster.close()

    return results()


# ----------------------------------------------------------------------------------------------
# the store
# ----------------------------------------------------------------------------------------------


def _coord_array(values: Sequence[Any]) -> np.ndarray:
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.float64)
    return np.array([v if isinstance(v, str) else toml_value(v) for v in values], dtype=str)


def _is_grid(cases: Sequence[Case]) -> list[tuple[str, int]] | None:
    if not cases or not cases[0].coords:
        return None
    names = [n for n, _ in cases[0].coords]
    levels = []
    for i in range(len(names)):
        levels.append(list(dict.fromkeys(toml_value(c.coords[i][1]) for c in cases)))
    if math.prod(len(lv) for lv in levels) != len(cases):
        return None
    expected = list(itertools.product(*levels))
    actual = [tuple(toml_value(v) for _, v in c.coords) for c in cases]
    return [(n, len(lv)) for n, lv in zip(names, levels, strict=True)] if expected == actual else None


@dataclass
class _Table:
    """In-memory state of the store, written whole after each finished case."""

    cases: list[Case]
    metrics: tuple[Metric, ...]
    seeds: list[int]
    attrs: dict[str, Any]
    status: list[str] = field(default_factory=list)
    error: list[str] = field(default_factory=list)
    worker: list[str] = field(default_factory=list)
    run: list[int] = field(default_factory=list)
    elapsed: list[float] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.cases)
        self.status = self.status or ["pending"] * n
        self.error = self.error or [""] * n
        self.worker = self.worker or [""] * n
        self.run = self.run or [0] * n
        self.elapsed = self.elapsed or [math.nan] * n
        self.values = self.values or {m.text: [math.nan] * n for m in self.metrics}

    def dataset(self):
        import xarray as xr

        n = len(self.cases)
        coords: dict[str, Any] = {"case": np.arange(n)}
        names = [name for name, _ in self.cases[0].coords] if n else []
        for i, name in enumerate(names):
            coords[name] = ("case", _coord_array([c.coords[i][1] for c in self.cases]),
                            {"long_name": name})
        data = {
            m.text: ("case", np.array(self.values[m.text], dtype=np.float64), {"metric": m.text, "units": m.units})
            for m in self.metrics
        }
        data["status"] = ("case", np.array(self.status, dtype=str))
        data["error"] = ("case", np.array(self.error, dtype=str))
        data["seed"] = ("case", np.array(self.seeds, dtype=np.int64))
        data["case_key"] = ("case", np.array([c.key for c in self.cases], dtype=str))
        data["elapsed_s"] = ("case", np.array(self.elapsed, dtype=np.float64), {"units": "s"})
        data["worker"] = ("case", np.array(self.worker, dtype=str))
        data["run"] = ("case", np.array(self.run, dtype=np.int64))
        return xr.Dataset(data, coords=coords, attrs=dict(self.attrs))

    def write(self, path: Path) -> None:
        from tbmdyn.files import atomic_path

        ds = self.dataset()
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="scipy", format="NETCDF3_64BIT")


def _open_store(path: Path):
    import xarray as xr

    try:
        ds = xr.load_dataset(path, engine="scipy")
    except Exception as exc:  # any unreadable file
        raise InputError(f"exists but is not a readable NetCDF store ({_one_line(exc)}); use --overwrite",
                         source=str(path)) from None
    if "tbmdyn_sweep" not in ds.attrs:
        raise InputError("exists and is not a tbmdyn sweep store; use another --output or --overwrite",
                         source=str(path))
    return ds


_HELD_LOCKS: set[str] = set()
"""Stores this process holds (a POSIX record lock does not exclude its own process)."""


@contextlib.contextmanager
def _store_lock(path: Path) -> Iterator[None]:
    """Hold the store's lock file for the whole sweep, or refuse at once.

    A POSIX record lock (``lockf``) belongs to this process alone: worker processes forked while
    it is held do not inherit it (an ``flock`` lock would be shared with them through the
    inherited descriptor and outlive the sweep while a worker exits). The lock file is named after
    the resolved store path, so a symlink to the store takes the same lock.
    """
    import fcntl

    target = path.resolve()
    lock = target.with_name(f".{target.name}.lock")
    if str(lock) in _HELD_LOCKS:
        raise InputError("another sweep is writing this store", source=str(path))
    try:
        fh = open(lock, "a")  # noqa: SIM115 - held for the whole sweep
    except OSError as exc:
        raise InputError(f"cannot create the lock file ({exc.strerror})", source=str(lock)) from None
    try:
        try:
            fcntl.lockf(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError("another sweep is writing this store", source=str(path)) from None
        _HELD_LOCKS.add(str(lock))
        try:
            yield
        finally:
            _HELD_LOCKS.discard(str(lock))
    finally:
        fh.close()


# ----------------------------------------------------------------------------------------------
# the sweep
# ----------------------------------------------------------------------------------------------


@dataclass
class SweepResult:
    """What a sweep left in its store: the dataset and this run's counts."""

    store: Path
    dataset: Any
    computed: int
    skipped: int
    failed: int
    elapsed_s: float
    executor: str

    @property
    def metrics(self) -> list[str]:
        return json.loads(self.dataset.attrs["metrics"])

    def frame(self):
        """One row per case: parameters, metrics, status, error, seed and overrides (pandas)."""
        ds = self.dataset
        names = json.loads(ds.attrs["parameters"])
        cols = {n: ds[n].values for n in names}
        cols.update({m: ds[m].values for m in self.metrics})
        cols.update({k: ds[k].values for k in ("status", "error", "seed", "case_key")})
        import pandas as pd

        return pd.DataFrame(cols, index=pd.Index(ds["case"].values, name="case"))


def as_grid(ds):
    """A store whose cases form a Cartesian grid, reshaped to one dimension per parameter."""
    grid = json.loads(ds.attrs.get("grid", "null"))
    if not grid:
        raise ValueError("the cases of this store do not form a grid")
    names = [n for n, _ in grid]
    return ds.set_index(case=names).unstack("case")


def _executor_name(jobs: int, workers: int | None, scheduler: str | None) -> str:
    if scheduler:
        return f"dask cluster at {scheduler}"
    if workers:
        return f"local dask cluster of {workers} workers"
    return "this process" if jobs == 1 else f"{jobs} local worker processes"


def _progress(enabled: bool, total: int, done: int, label: str = "sweep"):
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
                        TextColumn("left"), TimeRemainingColumn(), console=console,
                        disable=not (enabled and console.is_terminal), transient=False)
    task = progress.add_task(label, total=total, completed=done, failed=0)
    return progress, task


def run_sweep(machine: Machine, cases: Sequence[Case], metrics: Sequence[str | Metric] | None, store: str | Path,
              *, transient: float | None = None, duration: float | None = None, dt: float | None = None,
              seed: int | None = None, seed_mode: str = "case", jobs: int | None = None,
              workers: int | None = None, scheduler: str | None = None, progress: bool = True,
              overwrite: bool = False, evaluator: Evaluator | None = None,
              description: str = "sweep") -> SweepResult:
    """Run ``cases`` on ``machine`` and keep ``metrics`` per case in the NetCDF ``store``.

    Every case's machine is validated first (a bad value is an :class:`InputError` before any
    work). ``jobs``: local worker processes (None: all cores; 1: this process); ``workers``: a
    local Dask cluster of that many workers; ``scheduler``: an existing Dask cluster (address or
    scheduler file). ``evaluator`` replaces :func:`evaluate_case` (same signature; it must be
    importable by the workers). Finished cases already in ``store`` are kept, not recomputed.
    """
    t_start = time.perf_counter()
    store = Path(store)
    if store.suffix.lower() not in (".nc", ".h5", ".nc4"):
        raise InputError("the store is a NetCDF file: use a name ending in .nc", source=str(store), key="--output")
    if not cases:
        raise InputError("empty grid: no cases", source="sweep")
    metrics = parse_metrics(metrics)
    if seed_mode not in ("case", "common"):
        raise InputError(f"seed mode must be 'case' or 'common', got {seed_mode!r}", source="--seed-mode")
    timed = any(not m.modal for m in metrics)
    trans = float(DEFAULT_TRANSIENT if transient is None else transient)
    for name, v in (("--duration", duration), ("--dt", dt)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(f"must be positive, got {v:g}", source=name)
    if not (math.isfinite(trans) and trans >= 0):
        raise InputError(f"must be >= 0, got {trans:g}", source="--transient")
    if jobs is not None and jobs < 1:
        raise InputError(f"needs at least 1, got {jobs}", source="--jobs")
    if workers is not None and workers < 1:
        raise InputError(f"needs at least 1, got {workers}", source="--workers")
    keys = [c.key for c in cases]
    if len(set(keys)) != len(keys):
        raise InputError("the same case is listed twice", source="sweep")

    # validate everything before any work: each case's machine, and the metrics on the base model
    from tbmdyn import api

    if seed is not None:
        machine = machine.model_copy(deep=True)
        machine.loads.seed = int(seed)
    base = machine_data(machine)
    base_seed = int(machine.loads.seed)
    seeds = []
    for c in cases:
        m_case = case_machine(base, c.overrides)
        seeds.append(int(m_case.loads.seed) if seed_mode == "common" else case_seed(base_seed, c))
        dur = float(duration if duration is not None else m_case.solver.duration)
        if timed and not trans < dur:
            raise InputError(f"the transient {trans:g} s must be shorter than the duration {dur:g} s",
                             source="--transient")
    check_metrics(metrics, api.build(machine).dofs)

    ev_name = "" if evaluator is None else f"{evaluator.__module__}.{evaluator.__qualname__}"
    settings = {"metrics": [m.text for m in metrics], "seed": base_seed, "seed_mode": seed_mode,
                "machine": json.dumps(base, sort_keys=True, default=str), "evaluator": ev_name}
    if timed:
        settings.update(duration=duration, dt=dt, transient=trans)
    from tbmdyn import __version__
    from tbmdyn.machine.describe import commented_toml

    grid = _is_grid(cases)
    attrs = {"tbmdyn_sweep": STORE_FORMAT, "title": f"tbmdyn {description}",
             "settings": json.dumps(settings, sort_keys=True), "metrics": json.dumps([m.text for m in metrics]),
             "parameters": json.dumps([n for n, _ in cases[0].coords]), "grid": json.dumps(grid),
             "config": commented_toml(machine), "tbmdyn_version": __version__, "runs": 1}
    table = _Table(list(cases), metrics, seeds, attrs)

    from tbmdyn.files import ensure_writable_dir

    ensure_writable_dir(store.parent if str(store.parent) else Path("."))
    with _store_lock(store):
        skipped = 0
        if store.exists() and not overwrite:
            old = _open_store(store)
            old_settings = json.loads(old.attrs.get("settings", "{}"))
            differ = sorted(k for k in set(settings) | set(old_settings) if settings.get(k) != old_settings.get(k))
            if differ:
                raise InputError(f"was written by a sweep with other settings ({', '.join(differ)}); use another "
                                 "--output or --overwrite", source=str(store))
            table.attrs["runs"] = int(old.attrs.get("runs", 0)) + 1
            done = {str(k): i for i, k in enumerate(old["case_key"].values) if str(old["status"].values[i]) == "done"}
            for i, c in enumerate(cases):
                j = done.get(c.key)
                if j is None:
                    continue
                table.status[i] = "done"
                table.worker[i] = str(old["worker"].values[j])
                table.run[i] = int(old["run"].values[j])
                table.elapsed[i] = float(old["elapsed_s"].values[j])
                for m in metrics:
                    table.values[m.text][i] = float(old[m.text].values[j])
                skipped += 1
        run_id = int(table.attrs["runs"])
        table.write(store)

        todo = [i for i, s in enumerate(table.status) if s != "done"]
        payloads = [{"index": i, "key": cases[i].key, "base": base, "overrides": list(cases[i].overrides),
                     "metrics": [m.text for m in metrics], "transient": trans, "seed": seeds[i],
                     "duration": duration, "dt": dt, "evaluator": evaluator}
                    for i in todo]
        n_jobs = max(1, min(int(jobs) if jobs is not None else (os.cpu_count() or 1), len(todo) or 1))
        executor = _executor_name(n_jobs, workers, scheduler)
        if not payloads:
            results: Iterator[dict[str, Any]] = iter(())
        elif scheduler or workers:
            results = _iter_dask(payloads, scheduler=scheduler, workers=workers)
        elif n_jobs == 1:
            results = _iter_serial(payloads)
        else:
            results = _iter_processes(payloads, n_jobs)

        exit_after = int(os.environ.get(EXIT_AFTER_ENV, "0") or 0)
        computed = failed = 0
        bar, task = _progress(progress, len(cases), skipped, description)
        with bar:
            for res in results:
                i = res["index"]
                table.status[i] = res["status"]
                table.error[i] = res["error"]
                table.worker[i] = res.get("worker", "")
                table.elapsed[i] = float(res.get("elapsed_s", math.nan))
                table.run[i] = run_id
                for m in metrics:
                    table.values[m.text][i] = float(res["values"].get(m.text, math.nan))
                table.write(store)
                computed += 1
                failed += res["status"] != "done"
                bar.update(task, advance=1, failed=failed)
                if exit_after and computed >= exit_after:
                    os._exit(3)
    return SweepResult(store=store, dataset=table.dataset(), computed=computed, skipped=skipped, failed=failed,
                       elapsed_s=time.perf_counter() - t_start, executor=executor)
