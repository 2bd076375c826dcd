"""Many machines: parameter sweeps, the paper's four studies and a bounded optimizer.

This layer sits above :mod:`tbmdyn.api` (one machine at a time) and below the report and the
command line.
"""

from tbmdyn.studies.optimize import OptimizeResult, optimize
from tbmdyn.studies.paper import STUDIES, StudyResult, run_studies, run_study
from tbmdyn.studies.sweep import SweepResult, run_sweep

__all__ = ["STUDIES", "OptimizeResult", "StudyResult", "SweepResult", "optimize", "run_studies", "run_study",
           "run_sweep"]
