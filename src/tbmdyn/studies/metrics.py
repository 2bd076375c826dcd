"""Sweep metrics: what is kept of each case, and how it is measured from a time response.

Grammar (``--metric``, repeatable; ``metrics=`` in Python)
---------------------------------------------------------
======================  =========================================================================
``rms:LABEL``           RMS about the mean of DOF ``LABEL`` (``rms:center.z``), m or rad
``p2p:LABEL``           peak-to-peak of DOF ``LABEL``; ``max:LABEL`` its max ``|x|``; ``mean:LABEL``
``rms:A-B``             (any of the four) the difference of two DOFs, e.g. the shaft twist
                        ``rms:motor*.rz-pinion*.rz`` (patterns paired in natural order)
``radial-rms:BODY``     RMS of the body's radial vibration magnitude
                        ``rho(t) = |r(t) - mean r|`` over its radial DOFs
                        (:func:`tbmdyn.model.labels.radial_dofs`: x and y; a pinion's h and v; a
                        split's mu); also ``radial-p2p``, ``radial-max``, ``radial-mean``
``freq:K``              the K-th natural frequency in Hz (1-based, ascending, rigid modes included,
                        as ``tbmdyn modal``)
``summary:KEY:COLUMN``  a column (mean, rms, p2p, max_abs) of the time-response summary: KEY a DOF
                        label, or ``BODY.radial`` the per-body summary's radial row (the magnitude
                        of the total displacement over the same radial DOFs); SI
``rms:link:NAME``       (any of the four) an internal load's full-rate statistic, N or N*m
                        (``rms:link:shaft*``, ``max:link:bearing.axial``; docs/model.md §13)
``kv:MESH``             a mesh's dynamic factor max/mean (``kv:mesh*``)
``share:PINION``        a pinion's mean share of the mesh load over an even share (``share:pinion*``)
``life:PART``           a part's fatigue life in hours (``life:bearing``, ``life:pinion*.root``,
                        ``life:split*.joint``, ``life:beam``)
======================  =========================================================================

A ``*`` in LABEL/BODY/KEY matches several (``p2p:pinion*.v``): the metric is the largest value over
the matches. Time metrics are measured over the steady window after the transient.
"""

from __future__ import annotations

import difflib
import fnmatch
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tbmdyn.errors import InputError
from tbmdyn.model.labels import (
    bodies_of,
    body_of,
    link_load_unit,
    natural_key,
    radial_bodies,
    radial_dofs,
    si_unit,
)

__all__ = ["DEFAULT_METRICS", "DOF_SUMMARY_COLUMNS", "CaseError", "Metric", "cf_name", "check_metrics",
           "full_rate_only", "links_needed", "metrics_from_response", "parse_metric", "parse_metrics"]

DEFAULT_METRICS = ("radial-rms:center", "rms:center.rz", "p2p:center.z")
STATS = {"mean": "mean", "rms": "rms", "p2p": "p2p", "max": "max_abs"}
DOF_SUMMARY_COLUMNS = ("mean", "rms", "p2p", "max_abs")
SOURCE = "metrics"
"""What a bad metric's error names (the ``metrics`` parameter; the CLI shows ``--metric``)."""

_CF_WORDS = (("*", "_any_"), ("-", "_minus_"))


def cf_name(text: str) -> str:
    """A metric text or parameter path as a CF-safe variable name: letters, digits and
    underscores, starting with a letter (``rms:center.z`` -> ``rms_center_z``,
    ``rms:motor*.rz-pinion*.rz`` -> ``rms_motor_any_rz_minus_pinion_any_rz``,
    ``radial-rms:center`` -> ``radial_rms_center``, ``operation.speed_rpm`` -> ``operation_speed_rpm``).

    Examples
    --------
    >>> cf_name("p2p:center.z"), cf_name("mass-fraction")
    ('p2p_center_z', 'mass_fraction')
    """
    head, sep, rest = text.partition(":")
    out = head.replace("-", "_") + ("_" if sep else "")
    for old, new in _CF_WORDS:
        rest = rest.replace(old, new)
    out = re.sub(r"[^A-Za-z0-9_]", "_", out + rest)
    out = re.sub(r"_+", "_", out).strip("_")
    return out if out[:1].isalpha() else "v_" + out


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
        """Variable name in the store: the text made CF-safe (:func:`cf_name`: ``rms:center.z`` ->
        ``rms_center_z``); the variable's ``metric`` attribute holds the text."""
        return cf_name(self.text)

    @property
    def units(self) -> str:
        """SI unit of the value (UDUNITS text): Hz, m, or the DOF's m or rad."""
        if self.kind == "freq":
            return "Hz"
        if self.kind == "radial":
            return "m"
        if self.kind == "link":
            return link_load_unit(self.target)
        if self.kind == "life":
            return "h"
        if self.kind in ("kv", "share"):
            return "1"
        return si_unit(self.target.split("-")[0])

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
        return InputError(f"{reason} in {text!r}", source=SOURCE)

    if not sep or not rest:
        raise bad(_METRIC_HELP)
    if head in STATS and rest.startswith("link:") and rest.removeprefix("link:"):
        return Metric(f"{head}:{rest}", "link", rest.removeprefix("link:"), STATS[head])
    if head in ("kv", "share", "life"):
        return Metric(f"{head}:{rest}", head, rest)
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
        raise InputError(f"no {what} matches {pattern!r}{hint}", source=SOURCE, key=metric.text)
    return found


def check_metrics(metrics: Sequence[Metric], dofs: Sequence[str]) -> None:
    """Check the metrics against a model's DOF labels (typos -> InputError with did-you-mean)."""
    bodies = bodies_of(dofs)
    for m in metrics:
        if m.kind == "freq" and m.mode > len(dofs):
            raise InputError(f"mode {m.mode} does not exist (the model has {len(dofs)} modes)",
                             source=SOURCE, key=m.text)
        elif m.kind == "dof":
            _matches(m.target, dofs, "DOF", m)
        elif m.kind == "relative":
            _relative_pairs(m, dofs, InputError)
        elif m.kind == "radial":
            found = _matches(m.target, bodies, "body", m)
            if not any(radial_dofs(b, dofs) for b in found):
                raise InputError(f"body {m.target!r} has no radial DOFs (x/y, h/v or mu)", source=SOURCE,
                                 key=m.text)
        elif m.kind == "summary":
            _matches(m.target, [*dofs, *summary_radial_keys(dofs)], "DOF or BODY.radial", m)
            if m.column not in DOF_SUMMARY_COLUMNS:
                close = difflib.get_close_matches(m.column, DOF_SUMMARY_COLUMNS, n=1, cutoff=0.4)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                raise InputError(f"unknown summary column {m.column!r}{hint} (columns: "
                                 f"{', '.join(DOF_SUMMARY_COLUMNS)})", source=SOURCE, key=m.text)




class CaseError(RuntimeError):
    """A case could not be evaluated (recorded in the store, the sweep goes on)."""


def _largest(values: Iterable[float]) -> float:
    vals = [float(v) for v in values]
    return max(vals) if vals else math.nan


def _radial_stat(time_: np.ndarray, disp: np.ndarray, dofs: Sequence[str], body: str, column: str,
                 transient: float) -> float:
    cols = [list(dofs).index(d) for d in radial_dofs(body, dofs)]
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


def _relative_pairs(m: Metric, dofs: Sequence[str], error: type[Exception]) -> list[tuple[str, str]]:
    """``A-B``: the matches of A and of B, paired in natural order (``motor*.rz-pinion*.rz``)."""
    pa, pb = m.target.split("-")
    found = []
    for pattern in (pa, pb):
        hits = sorted((d for d in dofs if fnmatch.fnmatchcase(d, pattern)), key=natural_key)
        if not hits:
            close = difflib.get_close_matches(pattern, list(dofs), n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            if error is InputError:
                raise InputError(f"no DOF matches {pattern!r}{hint}", source=SOURCE, key=m.text)
            raise error(f"{m.text}: no DOF matches {pattern!r}")
        found.append(hits)
    if len(found[0]) != len(found[1]):
        msg = f"{pa!r} matches {len(found[0])} DOFs but {pb!r} {len(found[1])}: they are paired in order"
        if error is InputError:
            raise InputError(msg, source=SOURCE, key=m.text)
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


def summary_radial_keys(dofs: Sequence[str]) -> list[str]:
    """``BODY.radial`` rows of the per-body summary: the bodies that have radial DOFs."""
    return [f"{body}.radial" for body in radial_bodies(dofs)]


def links_needed(metrics: Sequence[Metric]) -> list[str] | None:
    """The link-load patterns the metrics need saved (None: none)."""
    from tbmdyn.analysis.life.parts import LIFE_LINKS

    need: list[str] = []
    for m in metrics:
        if m.kind == "link":
            need.append(m.target)
        elif m.kind in ("kv", "share"):
            need += ["mesh*", "shaft*"]
        elif m.kind == "life":
            need += list(LIFE_LINKS)
    return list(dict.fromkeys(need)) or None


def _load_metric(response: Any, m: Metric, machine: Any, transient: float, cache: dict[str, Any]) -> float:
    """A link, drive or life metric (the largest over the matches)."""
    if m.kind == "link":
        if "links" not in cache:
            cache["links"] = response.link_summary(transient)
        table = cache["links"]
        found = [n for n in table.index if fnmatch.fnmatchcase(str(n), m.target)]
        if not found:
            raise CaseError(f"{m.text}: no link load matches {m.target!r}")
        rows = table.loc[found]
        values = {"mean": rows["mean"], "rms": rows["rms"], "p2p": rows["max"] - rows["min"],
                  "max_abs": np.maximum(rows["max"].abs(), rows["min"].abs())}[m.column]
        return _largest(values)
    if machine is None:
        raise CaseError(f"{m.text}: needs the machine")
    if m.kind in ("kv", "share"):
        if "drive" not in cache:
            from tbmdyn.analysis.drive_metrics import drive_metrics

            cache["drive"] = drive_metrics(response, machine, transient)
        meshes = cache["drive"].meshes
        names = [f"mesh{j}" if m.kind == "kv" else f"pinion{j}" for j in meshes.index]
        found = [j for j, n in zip(meshes.index, names, strict=True) if fnmatch.fnmatchcase(n, m.target)]
        if not found:
            raise CaseError(f"{m.text}: nothing matches {m.target!r}")
        return _largest(meshes.loc[found, "kv" if m.kind == "kv" else "share"])
    if "life" not in cache:
        from tbmdyn.analysis.life.parts import part_lives

        cache["life"] = part_lives(response, machine, transient)
    found = [p.life_hours for p in cache["life"].parts if fnmatch.fnmatchcase(p.part, m.target)]
    if not found:
        raise CaseError(f"{m.text}: no part matches {m.target!r}")
    return min(found)  # the shortest life governs


def full_rate_only(metrics: Sequence[Metric]) -> bool:
    """Whether every time metric of ``metrics`` is a full-rate statistic of single DOFs (the
    statistics the Newmark kernel accumulates over every step, docs/model.md §9): ``rms:``,
    ``p2p:``, ``max:``, ``mean:`` of a DOF, ``radial-rms:`` and ``summary:DOF:COLUMN``. Such metrics
    do not read the output samples, so they are the same whatever the output decimation (thinning
    or the FIR filter); the others (``radial-p2p``, ``A-B`` differences, ``summary:BODY.radial``,
    the link, drive and life metrics) read the samples or the link histories."""
    for m in metrics:
        if m.kind in ("freq", "dof"):
            continue
        if m.kind == "radial" and m.column == "rms":
            continue
        if m.kind == "summary" and not fnmatch.fnmatchcase("radial", m.target.partition(".")[2]):
            continue
        return False
    return True


def metrics_from_response(response: Any, metrics: Sequence[Metric], *, transient: float,
                          machine: Any = None) -> dict[str, float]:
    """The time metrics of ``metrics`` from a :class:`ResponseResult` (see :func:`evaluate_case`);
    ``machine`` (the machine simulated) for the drive and life metrics.

    The DOF statistics come from the result's full-rate summary as arrays
    (:meth:`~tbmdyn.analysis.response_data.ResponseResult.summary_columns`, the numbers of its
    ``summary()`` table without building it)."""
    out: dict[str, float] = {}
    dofs = [str(d) for d in response.dofs]
    columns = None
    body_table = None
    cache: dict[str, Any] = {}
    for m in metrics:
        if m.kind == "freq":
            continue
        if m.kind in ("link", "kv", "share", "life"):
            out[m.text] = _load_metric(response, m, machine, transient, cache)
            continue
        if m.kind == "radial":
            bodies = [b for b in bodies_of(dofs) if fnmatch.fnmatchcase(b, m.target) and radial_dofs(b, dofs)]
            if not bodies:
                raise CaseError(f"{m.text}: no body with radial DOFs matches {m.target!r} in this model")
            if m.column == "rms":  # RMS of the vector about its mean: from the full-rate per-DOF RMS
                if columns is None:
                    columns = response.summary_columns(transient)
                rms = columns["rms"]
                out[m.text] = _largest(float(np.sqrt(sum(float(rms[dofs.index(d)]) ** 2
                                                         for d in radial_dofs(b, dofs))))
                                       for b in bodies)
                continue
            out[m.text] = _largest(_radial_stat(np.asarray(response.time), np.asarray(response.displacement),
                                                dofs, b, m.column, transient) for b in bodies)
            continue
        if m.kind == "relative":
            out[m.text] = _largest(_relative_stat(response, a, b, m.column, transient)
                                   for a, b in _relative_pairs(m, dofs, CaseError))
            continue
        if columns is None:
            columns = response.summary_columns(transient)
        if m.column not in columns:
            raise CaseError(f"{m.text}: the summary has no column {m.column!r}")
        column = columns[m.column]
        values = [float(column[i]) for i, d in enumerate(dofs) if fnmatch.fnmatchcase(d, m.target)]
        if m.kind == "summary":
            radial = [k for k in summary_radial_keys(dofs) if fnmatch.fnmatchcase(k, m.target)]
            if radial:
                if body_table is None:
                    body_table = response.body_summary(transient=transient)
                values += [float(body_table.loc[(body_of(k), "radial"), m.column]) for k in radial]  # SI
        if not values:
            raise CaseError(f"{m.text}: nothing matches {m.target!r} in this model")
        out[m.text] = _largest(values)
    return out
