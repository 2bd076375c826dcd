"""Exports beside the report: ``tbmdyn.mat`` (MATLAB) with the matrices, modes and time response."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tbmdyn.analysis.response import ResponseResult
from tbmdyn.api import ModalReport

__all__ = ["EXPORT_FORMATS", "export_mat"]

EXPORT_FORMATS = ("mat",)
"""The formats :func:`tbmdyn.report.write_report` can ``export``."""


def export_mat(root: Path, report: ModalReport, sim: ResponseResult | None) -> Path:
    """Write ``root/tbmdyn.mat``: M, C, K, DOF labels, frequencies, mode shapes, rigid flags, mesh
    vectors and, with ``sim``, its time, displacement and loads (SI units)."""
    import scipy.io

    mats = report.tbm.matrices
    data: dict[str, Any] = {
        "M": mats.M, "C": mats.C, "K": mats.K,
        "dofs": np.array(mats.dofs, dtype=object),
        "frequencies_hz": np.asarray(report.modes.frequencies_hz),
        "mode_shapes": np.asarray(report.modes.shapes),
        "rigid": np.asarray(report.modes.rigid, dtype=np.uint8),
        "mesh_vectors": report.tbm.mesh_vectors,
    }
    if sim is not None:
        loads = sim.loads_frame()
        data["time"] = sim.time
        data["displacement"] = sim.displacement
        data["sim_dofs"] = np.array(sim.dofs, dtype=object)
        data["loads"] = loads.to_numpy(float)
        data["load_names"] = np.array([str(c) for c in loads.columns], dtype=object)
        data["load_time"] = loads.index.to_numpy(float)
    path = root / "tbmdyn.mat"
    scipy.io.savemat(path, data, do_compression=True)
    return path
