"""What several benchmarks share: the best-of-N timer and the default machine's time-domain system
with its 8 rectangular mesh waves (not a ``bench_*`` module, so ``benchmarks.run`` does not run it)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def best_of(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """The shortest wall time (s) of ``repeats`` calls of ``fn`` and the last call's result."""
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def default_mesh(tbm, x_s: np.ndarray):
    """The machine's rectangular mesh-stiffness waves (docs/model.md §4), preloaded by ``x_s``."""
    from tbmdyn.analysis import newmark as nm

    drive = tbm.machine.drive
    return nm.MeshVariation.rectangular(
        tbm.mesh_vectors, tbm.mesh_stiffness, frequency_hz=tbm.derived.mesh_frequency_hz,
        contact_ratio=tbm.derived.contact_ratio, ratio_low_high=drive.mesh_stiffness_ratio,
        phase=tbm.mesh_phases, preload=tbm.mesh_vectors @ x_s)


def default_time_domain(static_load: float = 1e3):
    """The built-in machine, its time-domain C and K (speed loops included), the static state under
    ``static_load`` (N or N*m) on every DOF and its mesh waves: ``(tbm, C, K, x_s, mesh)``."""
    from tbmdyn.analysis.response import speed_loop_matrices
    from tbmdyn.api import build, load_machine

    tbm = build(load_machine())
    C, K = speed_loop_matrices(tbm)
    x_s = np.linalg.solve(K, np.full(K.shape[0], static_load))
    return tbm, C, K, x_s, default_mesh(tbm, x_s)
