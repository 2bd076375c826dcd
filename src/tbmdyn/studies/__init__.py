"""Many machines: parameter sweeps, the paper's four studies and a bounded optimizer.

This layer sits above :mod:`tbmdyn.api` (one machine at a time) and below the report and the
command line. Modules, one concern each:

* :mod:`~tbmdyn.studies.settings`  - :class:`RunSettings` (what to run) and :class:`Execution` (where);
* :mod:`~tbmdyn.studies.cases`     - the ``vary`` grammar, cases CSV, each case's machine and seed;
* :mod:`~tbmdyn.studies.metrics`   - the ``metric`` grammar and its measurement;
* :mod:`~tbmdyn.studies.evaluate`  - one case (the worker task), and cases that share their loads;
* :mod:`~tbmdyn.studies.executors` - worker processes and Dask;
* :mod:`~tbmdyn.studies.store`     - the NetCDF sweep store and its lock;
* :mod:`~tbmdyn.studies.sweep`     - :func:`run_sweep`, which ties them together;
* :mod:`~tbmdyn.studies.paper`, :mod:`~tbmdyn.studies.tables`, :mod:`~tbmdyn.studies.figures` -
  the paper's four studies;
* :mod:`~tbmdyn.studies.optimize`  - bounded scalar optimum with its spread over load seeds.
"""

from tbmdyn.studies.cases import Case, build_cases, grid_cases, make_case
from tbmdyn.studies.metrics import Metric, parse_metric
from tbmdyn.studies.optimize import OptimizeResult, optimize
from tbmdyn.studies.paper import STUDIES, StudyResult, run_studies, run_study
from tbmdyn.studies.settings import Execution, RunSettings
from tbmdyn.studies.store import as_grid
from tbmdyn.studies.sweep import SweepResult, run_sweep

__all__ = ["STUDIES", "Case", "Execution", "Metric", "OptimizeResult", "RunSettings", "StudyResult", "SweepResult",
           "as_grid", "build_cases", "grid_cases", "make_case", "optimize", "parse_metric", "run_studies", "run_study",
           "run_sweep"]
