"""The nonlinear time response of a machine: its linear time-domain system (speed loops, static
state, mesh wave) as :func:`tbmdyn.analysis.response.simulate_model` builds it, the cutting loads,
the backlash, and the scenario forces on top (docs/model.md §4, §9, §16)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from tbmdyn.analysis.forcing import generalized_load
from tbmdyn.analysis.newmark import MeshVariation, NonFiniteResponse
from tbmdyn.analysis.nonlinear.bearing import RollerBearing, coordinate_dof, machine_bearing
from tbmdyn.analysis.nonlinear.result import NewtonFailure, NonlinearResult
from tbmdyn.analysis.nonlinear.solver import integrate_nonlinear
from tbmdyn.analysis.response import (
    DriveControl,
    balancing_torque,
    check_meshes_in_compression,
    check_step,
    controlled_matrices,
    motor_indices,
)
from tbmdyn.errors import InputError
from tbmdyn.model.labels import dof_label
from tbmdyn.model.tbm import TBMModel


@dataclass
class TimeDomainSystem:
    """A machine's time-domain system about its static state ``x_s`` (SI).

    ``C``, ``K`` include the speed loops (``control``); ``f_static`` = mean load + motor torques;
    ``mesh`` the stiffness wave with the static mesh deflections as preload (None with a constant
    mesh model: then the wave is flat at the mean); ``bearing`` the roller main bearing about
    ``x_s`` with ``ring.bearing_model = "roller"`` (docs/model.md §5), else None.
    """

    tbm: TBMModel
    control: DriveControl
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    f_static: np.ndarray
    x_s: np.ndarray
    mesh: MeshVariation
    bearing: RollerBearing | None = None

    @classmethod
    def build(cls, tbm: TBMModel, mean_force: np.ndarray) -> TimeDomainSystem:
        """The system of ``tbm`` under the generalized mean load ``mean_force`` (N, N*m)."""
        machine = tbm.machine
        d = tbm.derived
        motors = motor_indices(tbm)
        control = DriveControl(d.speed_loop_stiffness, d.speed_loop_damping, balancing_torque(tbm, mean_force),
                               motors)
        u = np.zeros(len(tbm.dofs))
        u[list(motors)] = control.mean_torque
        C, K = controlled_matrices(tbm, control)
        f_static = mean_force + u
        x_s = np.linalg.solve(K, f_static)
        check_meshes_in_compression(tbm, x_s)
        varying = machine.drive.mesh_model == "time-varying"
        mesh = MeshVariation.rectangular(
            tbm.mesh_vectors, tbm.mesh_stiffness, frequency_hz=d.mesh_frequency_hz if varying else 0.0,
            contact_ratio=d.contact_ratio if varying else 1.0,
            ratio_low_high=machine.drive.mesh_stiffness_ratio if varying else 1.0,
            phase=tbm.mesh_phases, preload=tbm.mesh_vectors @ x_s,
            te_amplitude=machine.drive.transmission_error if varying else 0.0)
        bearing = machine_bearing(tbm, x_s) if machine.ring.bearing_model == "roller" else None
        return cls(tbm, control, tbm.matrices.M, C, K, f_static, x_s, mesh, bearing)

    def motor_torque(self, y: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Each motor's torque ``T_m0 - c_e w - k_e theta`` (N*m), rows of ``y``/``v`` (about x_s)."""
        idx = list(self.control.motor_dofs)
        theta = y[:, idx] + self.x_s[idx]
        return self.control.mean_torque - self.control.damping * v[:, idx] - self.control.stiffness * theta


def mesh_dof(tbm: TBMModel, j: int) -> str:
    """The DOF label that names mesh ``j`` in messages: its pinion's rotation."""
    return dof_label(f"pinion{j + 1}", "rz")


def run_nonlinear(system: TimeDomainSystem, force: Callable[[int, int], np.ndarray] | np.ndarray, *,
                  duration: float, dt: float, backlash: float | Sequence[float], force_dt: bool = False,
                  output_every: int = 1, x0: np.ndarray | None = None,
                  v0: np.ndarray | None = None, t0: float = 0.0) -> NonlinearResult:
    """Integrate ``system`` with backlash through ``force`` (rows of the generalized force about
    ``f_static``); library errors become one-line :class:`tbmdyn.errors.InputError`."""
    tbm = system.tbm
    check_step(tbm, dt, force_dt=force_dt)
    if not duration > 0:
        raise InputError(f"duration must be > 0, got {duration:g}", key="duration")
    bl = np.broadcast_to(np.asarray(backlash, dtype=np.float64), (system.mesh.n_meshes,))
    if not np.all(np.isfinite(bl)) or np.any(bl < 0):
        raise InputError(f"backlash must be >= 0 m, got {float(np.min(bl)):g} m", key="drive.backlash")
    n_steps = round(duration / dt)
    try:
        return integrate_nonlinear(system.M, system.C, system.K, force, dt, n_steps, mesh=system.mesh,
                                   backlash=bl, beta=tbm.machine.solver.beta, gamma=tbm.machine.solver.gamma,
                                   x0=x0, v0=v0, t0=t0, output_every=output_every, bearing=system.bearing)
    except NewtonFailure as exc:
        m = system.mesh.n_meshes
        where = (f"{mesh_dof(tbm, exc.mesh)} (mesh {exc.mesh + 1})" if exc.mesh < m
                 else f"{coordinate_dof(exc.mesh - m)} (main bearing)")
        raise InputError(f"Newton did not converge at {where} at "
                         f"t = {exc.time:.6g} s: reduce dt or the event's severity", key="solver.dt") from None
    except ValueError as exc:
        if system.bearing is None or not str(exc).startswith("bearing:"):
            raise
        raise InputError(str(exc).removeprefix("bearing: "), key="ring.bearing_model") from None
    except NonFiniteResponse as exc:
        raise InputError(f"the response became non-finite at t = {exc.time:.6g} s (unstable parameters or step)",
                         key="solver") from None


def cutting_force(tbm: TBMModel, dt: float, f_static: np.ndarray,
                  rotation=None) -> Callable[[int, int], np.ndarray]:
    """Rows ``i0 .. i1 - 1`` of the cutting load about ``f_static`` at ``t = i dt`` (plus the motor
    torques, which ``f_static`` contains). With a ``rotation`` (a speed event's
    :class:`~tbmdyn.analysis.nonlinear.rotation.ReferenceRotation`) the loads are those of the
    angle turned (at its ``load_time``), times its ``load_scale``, and the reference's d'Alembert
    force ``-M r theta_r''`` is added."""
    from tbmdyn.excitation.loads import make_loads

    loads = make_loads(tbm.machine)
    u = f_static - generalized_load(tbm, loads.mean_loads())[0]
    inertia = None if rotation is None else tbm.matrices.M @ tbm.rigid_rotation_shape()

    def force(i0: int, i1: int) -> np.ndarray:
        t = np.arange(i0, i1) * dt
        if rotation is None:
            return generalized_load(tbm, loads.body_loads(t)) + u - f_static
        cut = generalized_load(tbm, loads.body_loads(rotation.load_time(t))) * rotation.load_scale(t)[:, None]
        return cut + u - f_static - np.outer(rotation.acceleration(t), inertia)

    return force
