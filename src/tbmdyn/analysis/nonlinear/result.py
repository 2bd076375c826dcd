"""What the nonlinear integration returns: histories, mesh forces and flank states, the located
contact events, and the error of a Newton iteration that does not converge."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

STATE_NAMES = {1: "drive", 0: "free", -1: "back"}
"""Flank states of a mesh: the drive flank carries the load, free flight inside the backlash, the
back flank (the teeth hit the other side)."""


class NewtonFailure(ValueError):  # noqa: N818 - a failure of the method, not of the caller
    """Newton's iteration on the mesh coordinates did not converge.

    Attributes: ``mesh`` (index of the mesh with the largest residual), ``time`` (s, the end of
    the step that failed), ``step`` (its index from ``t0``).
    """

    def __init__(self, message: str, *, mesh: int, time: float, step: int):
        super().__init__(message)
        self.mesh = mesh
        self.time = time
        self.step = step


@dataclass
class NonlinearResult:
    """Output of :func:`tbmdyn.analysis.nonlinear.integrate_nonlinear` (SI units).

    ``time`` (n_out,), ``displacement``/``velocity`` (n_out, n) about the static state;
    ``mesh_force`` (n_out, m) the total mesh force (N, positive on the drive flank, negative on
    the back flank) and ``contact`` (n_out, m) the flank state (1 drive, 0 free, -1 back) at the
    kept steps; ``peak_force`` (2, m) the largest and smallest mesh force over every step and
    sub-step; ``event_time``/``event_mesh``/``event_state`` the located flank changes (time, mesh
    index, state entered), ``events_total`` how many there were (the arrays keep the first
    ``len(event_time)``); ``x_final``, ``v_final``, ``a_final`` the state at ``t_final``.
    """

    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    mesh_force: np.ndarray
    contact: np.ndarray
    peak_force: np.ndarray
    event_time: np.ndarray
    event_mesh: np.ndarray
    event_state: np.ndarray
    events_total: int
    x_final: np.ndarray
    v_final: np.ndarray
    a_final: np.ndarray
    t_final: float
    steps: int
    bearing_coordinates: np.ndarray | None = None
    """With the roller bearing: its five coordinates ``z_b`` (n_out, 5) at the kept steps (m,
    :mod:`tbmdyn.analysis.nonlinear.bearing`); None with the linear bearing."""

    def events(self) -> pd.DataFrame:
        """The located flank changes: ``time_s``, ``mesh`` (1-based), ``state`` entered and
        ``kind`` (``contact loss`` leaving the drive flank, ``drive impact`` / ``back impact``
        entering a flank from free flight, ``back release`` leaving the back flank)."""
        kinds = []
        prev: dict[int, int] = {}
        for j, s in zip(self.event_mesh.tolist(), self.event_state.tolist(), strict=True):
            before = prev.get(j, 1)
            if s == 0:
                kinds.append("contact loss" if before == 1 else "back release")
            else:
                kinds.append("drive impact" if s == 1 else "back impact")
            prev[j] = s
        return pd.DataFrame({"time_s": self.event_time, "mesh": self.event_mesh + 1,
                             "state": [STATE_NAMES[int(s)] for s in self.event_state], "kind": kinds})

    def to_pandas(self) -> pd.DataFrame:
        """Mesh forces (N) at the kept steps, one column per mesh, indexed by time (s)."""
        cols = [f"mesh{j + 1}" for j in range(self.mesh_force.shape[1])]
        return pd.DataFrame(self.mesh_force, index=pd.Index(self.time, name="time_s"), columns=cols)
