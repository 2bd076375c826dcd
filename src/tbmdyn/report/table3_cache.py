"""The Table 3 fit of a machine, kept between reports: only the first report of a machine pays.

:func:`tbmdyn.studies.table3_fit.fit_table3` runs two bounded least-squares fits of some 180
modal analyses together, the slowest part of a default report, and its result depends only on
the machine and on the code of the fit. :func:`cached_table3_fit` keeps the result as a JSON file
in the cache folder (``$TBMDYN_CACHE_DIR``, default ``$XDG_CACHE_HOME/tbmdyn`` or
``~/.cache/tbmdyn``, the folder of the anti-alias taps). The file name is a hash of

* the machine (every resolved value, :meth:`Machine.model_dump_json`),
* the ranges and the evaluation budget of both fits,
* the source text of the modules that compute the fit (the fit, the calibration, the modal
  sensitivity, the modal analysis, the model's assembly) and the versions of tbmdyn, numpy and
  scipy,

so a changed machine or a changed fit is computed afresh. :func:`cached_sensitivity` keeps the
frequency sensitivities of the section's reasons (another 57 modal analyses) the same way, under
the same hash. A file that cannot be read, or that does
not hold a fit of the same shape, is ignored and replaced; a cache folder that cannot be written
only costs the time. The report says whether its fit was computed in this run or read back.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from tbmdyn import __version__
from tbmdyn.analysis import calibrate as calibrate_module
from tbmdyn.analysis import modal as modal_module
from tbmdyn.analysis import sensitivity as sensitivity_module
from tbmdyn.analysis.calibrate import Calibration
from tbmdyn.analysis.newmark.decimate import CACHE_ENV
from tbmdyn.analysis.sensitivity import FREQUENCY_PARAMETERS, parameter_sensitivity
from tbmdyn.machine.schema import Machine
from tbmdyn.model import system as system_module
from tbmdyn.model import tbm as tbm_module
from tbmdyn.studies import table3_fit as fit_module
from tbmdyn.studies.table3_fit import ASSUMED_RANGES, PAPER_RANGES, Table3Fit, fit_table3

__all__ = ["KEY_MODULES", "CachedFit", "cache_root", "cached_sensitivity", "cached_table3_fit", "fit_document",
           "fit_from_document", "fit_key"]

FORMAT = 1
"""Version of the cache file's layout."""

KEY_MODULES = (fit_module, calibrate_module, sensitivity_module, modal_module, system_module, tbm_module)
"""The modules whose source text is part of the key: the fit, the calibration, the sensitivity, the
modal analysis and the model's assembly."""
_ARRAYS = ("start", "values", "targets_hz", "fitted_hz", "sensitivity", "singular_values")


def cache_root() -> Path:
    """The cache folder: ``$TBMDYN_CACHE_DIR``, else ``$XDG_CACHE_HOME/tbmdyn``, else ``~/.cache/tbmdyn``."""
    return Path(os.environ.get(CACHE_ENV) or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "tbmdyn"))


@dataclass(frozen=True)
class CachedFit:
    """A Table 3 fit and where it came from: ``from_cache`` (read back from ``path``) or computed
    in this run (and kept in ``path`` when the folder was writable)."""

    fit: Table3Fit
    from_cache: bool
    path: Path


def fit_key(machine: Machine, max_evaluations: int = 400) -> str:
    """The hash naming the cache file of ``machine``'s fit (hex, 24 characters)."""
    import scipy

    h = hashlib.sha256()
    for part in (f"table3 format {FORMAT}", __version__, np.__version__, scipy.__version__,
                 machine.model_dump_json(), repr(ASSUMED_RANGES), repr(PAPER_RANGES), str(max_evaluations)):
        h.update(part.encode())
        h.update(b"\0")
    for module in KEY_MODULES:
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()[:24]


def fit_document(fit: Table3Fit) -> dict:
    """The JSON document of ``fit`` kept in the cache (every float as the double it is)."""
    def one(c: Calibration) -> dict:
        return {"parameters": list(c.parameters), "modes": [int(m) for m in c.modes],
                "success": bool(c.success), "message": str(c.message),
                **{name: np.asarray(getattr(c, name), float).tolist() for name in _ARRAYS}}

    return {"format": FORMAT, "assumed": one(fit.assumed), "paper": one(fit.paper),
            "start_hz": np.asarray(fit.start_hz, float).tolist()}


def fit_from_document(doc: dict, machine: Machine) -> Table3Fit | None:
    """The fit in ``doc``, or None when it is not a fit of the default ranges of this shape."""
    def one(d: dict, ranges) -> Calibration:
        if tuple(d["parameters"]) != tuple(r.path for r in ranges):
            raise ValueError("other parameters")
        arrays = {name: np.asarray(d[name], float) for name in _ARRAYS}
        n_t = len(d["modes"])
        if (arrays["start"].shape != (len(ranges),) or arrays["values"].shape != (len(ranges),)
                or arrays["targets_hz"].shape != (n_t,) or arrays["fitted_hz"].shape != (n_t,)
                or not all(np.all(np.isfinite(a)) for a in arrays.values())):
            raise ValueError("wrong shape")
        return Calibration(parameters=tuple(d["parameters"]), modes=tuple(int(m) for m in d["modes"]),
                           success=bool(d["success"]), message=str(d["message"]), **arrays)

    try:
        if doc.get("format") != FORMAT:
            return None
        assumed, paper = one(doc["assumed"], ASSUMED_RANGES), one(doc["paper"], PAPER_RANGES)
        start_hz = np.asarray(doc["start_hz"], float)
        if start_hz.shape != assumed.targets_hz.shape:
            return None
    except (KeyError, TypeError, ValueError):
        return None
    return Table3Fit(assumed=assumed, paper=paper, assumed_ranges=ASSUMED_RANGES, paper_ranges=PAPER_RANGES,
                     assumed_bounds=tuple(r.bound(machine) for r in ASSUMED_RANGES),
                     paper_bounds=tuple(r.bound(machine) for r in PAPER_RANGES), start_hz=start_hz)


def _read(path: Path) -> dict | None:
    """The JSON object in ``path``; None when it is missing or unreadable."""
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def cached_sensitivity(machine: Machine, n_modes: int) -> pd.DataFrame:
    """:func:`~tbmdyn.analysis.sensitivity.parameter_sensitivity` of ``machine`` (its default
    parameters and step), read from the cache folder when an earlier run kept it for the same
    machine and code (the hash of :func:`fit_key`; file ``sensitivity-HASH.json``).

    Parameters
    ----------
    machine : Machine
        The machine.
    n_modes : int
        Its number of modes (a kept table of another shape is computed again).

    Returns
    -------
    pandas.DataFrame
        ``d ln f_k / d ln p``, rows the modes from 1, columns the parameters: the same doubles as
        computing it (JSON keeps every float exactly).
    """
    path = cache_root() / f"sensitivity-{fit_key(machine)}.json"
    doc = _read(path)
    if doc is not None and doc.get("format") == FORMAT and doc.get("parameters") == list(FREQUENCY_PARAMETERS):
        with contextlib.suppress(TypeError, ValueError):
            values = np.asarray(doc["values"], float)
            if values.shape == (n_modes, len(FREQUENCY_PARAMETERS)):
                return pd.DataFrame(values, index=pd.RangeIndex(1, n_modes + 1, name="mode"),
                                    columns=list(FREQUENCY_PARAMETERS))
    table = parameter_sensitivity(machine)
    _keep(path, {"format": FORMAT, "parameters": list(table.columns), "values": table.to_numpy().tolist()})
    return table


def _keep(path: Path, doc: dict) -> None:
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".table3-", suffix=".part")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(doc, fh)
        os.replace(tmp, path)  # whole or not at all: a reader never sees a half-written file
        tmp = None
    except OSError:  # a read-only cache folder: computed again next time
        pass
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def cached_table3_fit(machine: Machine) -> CachedFit:
    """:func:`~tbmdyn.studies.table3_fit.fit_table3` of ``machine`` with its default ranges, read
    from the cache folder when an earlier run of the same machine and the same code kept it.

    Parameters
    ----------
    machine : Machine
        The starting machine.

    Returns
    -------
    CachedFit
        The fit (the same numbers as ``fit_table3(machine)``: the file keeps every float exactly,
        JSON writes the shortest repr that reads back to the same double), whether it was read
        from the cache, and the cache file.

    Examples
    --------
    >>> import tbmdyn
    >>> getfixture("monkeypatch").setenv("TBMDYN_CACHE_DIR", str(getfixture("tmp_path")))
    >>> m = tbmdyn.load_machine()
    >>> path = cache_root() / f"table3-{fit_key(m)}.json"
    >>> _ = path.write_text(json.dumps(fit_document(fit_table3(m, max_evaluations=2))))  # a stand-in
    >>> again = cached_table3_fit(m)
    >>> again.from_cache, again.path == path
    (True, True)
    """
    path = cache_root() / f"table3-{fit_key(machine)}.json"
    doc = _read(path)
    fit = fit_from_document(doc, machine) if doc is not None else None
    if fit is not None:
        return CachedFit(fit, True, path)
    fit = fit_table3(machine)
    _keep(path, fit_document(fit))
    return CachedFit(fit, False, path)
