"""High-level entry points: machine file in, results objects out.

These functions tie the layers together for one machine (the command line uses only them):
``build`` compiles the machine, ``modal`` runs the modal and resonance analysis, ``static``
the static deflection under the mean cutterhead loads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tbmdyn.errors import InputError, check_seed
from tbmdyn.machine.loader import load_machine
from tbmdyn.machine.schema import Machine
from tbmdyn.model.labels import motor_dofs
from tbmdyn.model.tbm import TBMModel, build_tbm

if TYPE_CHECKING:  # the analyses are imported where used: `tbmdyn simulate` needs none of them
    import pandas as pd

    from tbmdyn.analysis.modal import ModalResult
    from tbmdyn.analysis.resonance import CampbellResult
    from tbmdyn.analysis.response import ResponseResult
    from tbmdyn.analysis.static import StaticResult

__all__ = ["ModalReport", "build", "load_machine", "mean_load_vector", "modal", "simulate", "static"]


def build(machine: Machine) -> TBMModel:
    """Compile ``machine``; with bearing roller geometry, linearize the bearing at the mean thrust."""
    thrust = None
    if machine.ring.bearing_rollers is not None:
        from tbmdyn.excitation.loads import make_loads

        thrust = float(make_loads(machine).mean_loads().resultants[0])
    return build_tbm(machine, mean_thrust=thrust)


@dataclass(frozen=True)
class ModalReport:
    """Modal analysis of a machine with its resonance check and gear frequency table."""

    tbm: TBMModel
    modes: ModalResult
    campbell: CampbellResult
    gears: pd.DataFrame

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.modes.frequencies_hz

    def to_json_dict(self, n_modes: int | None = None) -> dict[str, Any]:
        """The document of docs/formats.md (``tbmdyn modal --json``)."""
        ring = self.gears.loc["ring gear"]
        pinion = self.gears.loc["pinion"]
        return {
            "machine": self.tbm.machine.name,
            "dofs": list(self.modes.dofs),
            "frequencies_hz": [float(f) for f in self.modes.frequencies_hz],
            "rigid_modes": [int(i) + 1 for i in np.flatnonzero(self.modes.rigid)],
            "modes": self.modes.mode_records(n_modes),
            "speed_rpm": float(ring["speed_rpm"]),
            "mesh_frequency_hz": float(ring["mesh_frequency_hz"]),
            "rotation_frequency_hz": float(ring["rotation_frequency_hz"]),
            "pinion_speed_rpm": float(pinion["speed_rpm"]),
            "pinion_rotation_frequency_hz": float(pinion["rotation_frequency_hz"]),
            "speed_range_rpm": list(self.campbell.speed_range_rpm),
            "resonance_margin": self.campbell.margin,
            "speeds_to_avoid_rpm": self.campbell.speeds_to_avoid_rpm,
            "critical_speeds": [{k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
                                for row in self.campbell.to_frame().to_dict(orient="records")],
            "operating_point_warnings": [c.order + f" near mode {c.mode}"
                                         for c in self.campbell.operating_point_warnings()],
        }


def modal(machine: Machine) -> ModalReport:
    """Natural frequencies, modes, energy distribution, Table 4 and speeds to avoid."""
    from tbmdyn.analysis.modal import modal_analysis
    from tbmdyn.analysis.resonance import campbell, gear_frequency_table

    tbm = build(machine)
    modes = modal_analysis(tbm.matrices)
    return ModalReport(tbm=tbm, modes=modes,
                       campbell=campbell(machine, modes.frequencies_hz, modes.rigid),
                       gears=gear_frequency_table(machine))


def mean_load_vector(tbm: TBMModel) -> np.ndarray:
    """Generalized mean cutterhead load (over one revolution, no fluctuation) on the DOFs."""
    from tbmdyn.analysis.forcing import generalized_load
    from tbmdyn.excitation.loads import make_loads

    return generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0]


def static(machine: Machine | TBMModel, load: np.ndarray | None = None) -> StaticResult:
    """Static deflection under ``load`` (default: the mean cutterhead loads), motors balancing."""
    from tbmdyn.analysis.static import static_deflection

    tbm = machine if isinstance(machine, TBMModel) else build(machine)
    f = mean_load_vector(tbm) if load is None else np.asarray(load, float)
    return static_deflection(tbm.matrices, f, rigid_modes=tbm.rigid_rotation_shape()[:, None],
                             drive_dofs=motor_dofs(tbm.dofs))


def simulate(machine: Machine | TBMModel, *, duration: float | None = None, dt: float | None = None,
             seed: int | None = None, output_every: int | None = None, save_forces: bool = False,
             force_dt: bool = False, on_progress=None) -> ResponseResult:
    """Newmark time response through the machine's loads (defaults from ``[solver]``).

    Returns a :class:`tbmdyn.analysis.response.ResponseResult` (time histories of every DOF, the
    cutting loads, ``summary()``, ``body_summary()``, ``spectrum(label)``, ``to_xarray()``).
    """
    from tbmdyn.analysis.response import simulate_model

    check_seed(seed)
    if duration is not None and not math.isfinite(duration):
        raise InputError(f"duration must be a finite number of seconds, got {duration:g}", key="solver.duration")
    tbm = machine if isinstance(machine, TBMModel) else build(machine)
    solver = tbm.machine.solver
    return simulate_model(tbm, duration=solver.duration if duration is None else duration,
                          dt=solver.dt if dt is None else dt, seed=seed,
                          output_every=solver.output_every if output_every is None else output_every,
                          save_forces=save_forces, force_dt=force_dt, on_progress=on_progress)
