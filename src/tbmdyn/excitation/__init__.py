"""Excitation of the host system: disc cutter loads (docs/model.md §8).

* :mod:`~tbmdyn.excitation.cutters` - cutter layout (generated default, CSV reader), body assignment;
* :mod:`~tbmdyn.excitation.csm`     - Rostami's CSM disc cutter forces;
* :mod:`~tbmdyn.excitation.geology` - face zones by elevation, log-normal OU force fluctuation;
* :mod:`~tbmdyn.excitation.block_cache` - the fluctuation blocks a process drew, kept per seed;
* :mod:`~tbmdyn.excitation.cutter_kernel` - the numba kernel of the cutter loads (and of the force rows);
* :mod:`~tbmdyn.excitation.loads`   - generalized loads on the center block and splits,
  the paper's resultants, and the measured-series alternative.
* :mod:`~tbmdyn.excitation.csvtable` - the CSV reader of layouts and load series (file + line errors).
"""

from tbmdyn.excitation.csm import CutterForces, csm_forces
from tbmdyn.excitation.cutters import (
    CutterLayout,
    assign_bodies,
    default_layout,
    layout_for,
    read_layout_csv,
)
from tbmdyn.excitation.geology import FaceZones, Fluctuation
from tbmdyn.excitation.loads import (
    BodyLoads,
    CutterLoads,
    SeriesLoads,
    make_loads,
    read_series_csv,
)

__all__ = [
    "BodyLoads",
    "CutterForces",
    "CutterLayout",
    "CutterLoads",
    "FaceZones",
    "Fluctuation",
    "SeriesLoads",
    "assign_bodies",
    "csm_forces",
    "default_layout",
    "layout_for",
    "make_loads",
    "read_layout_csv",
    "read_series_csv",
]
