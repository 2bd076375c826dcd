"""Speed events (``start-up``, ``emergency-stop``, docs/model.md §16): the reference rotation the
small motion is measured from when the cutterhead's speed changes.

The model's coordinates are measured from a rigid rotation of the drive, ``theta_r(t)`` of the
cutterhead (the motors and pinions at ``r theta_r``, ``r`` the rigid-rotation shape). In steady
boring it is ``Omega t``. A speed event makes it a speed ramp: the coordinates then feel the
d'Alembert force ``-M r theta_r''(t)`` of the accelerating reference, the mesh stiffness wave and
the transmission error follow the reference angle (``f_m / Omega`` mesh periods per radian), and
the cutting loads are those of the angle turned, taken at the time the steady machine turns it
(``theta_r / Omega``). The mesh wave has one frequency per integration piece: the run goes in
pieces short enough that the chord of the reference angle stays within ``MESH_PHASE_TOL`` of a mesh
period of it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tbmdyn.analysis.newmark import MeshVariation
from tbmdyn.analysis.nonlinear.events import Event
from tbmdyn.errors import InputError
from tbmdyn.model.labels import dof_label, motor_dofs
from tbmdyn.model.tbm import TBMModel

MESH_PHASE_TOL = 1e-3
"""Largest error (mesh periods) of the mesh phase inside a piece of constant mesh frequency while
the speed changes: the chord of the quadratic reference angle, ``(f_m / Omega) |a| h^2 / 8``."""

START_LOAD_FRACTION = 1e-6
"""A start-up whose load rises with the speed starts with this fraction of the load, not none: the
teeth touch at rest with a deflection of 1e-6 of the static one (under 0.1 nm), on their drive
flank instead of exactly on the flank boundary (where each mesh would count spurious impacts)."""

SPEED_EVENTS = ("start-up", "emergency-stop")
"""The scenarios that change the speed; at most one per run, not combined with a jam or a motor trip."""


@dataclass(frozen=True)
class ReferenceRotation:
    """The reference rotation of the cutterhead (rad, rad/s, rad/s^2): speed ``w0`` until
    ``t_change``, then changing at ``acceleration_value`` until ``t_end`` (included), then ``w1``;
    the angle is 0 at ``t = 0``. ``w1`` is the ramp's end speed, or 0 for a stop cut short where
    the cutterhead came to rest (:meth:`stopped_at`).

    ``omega`` is the operation speed the loads and the mesh wave are defined at; ``load_follows``
    makes the cutting loads scale with ``speed / w1`` (a start-up whose load rises with the speed).

    Examples
    --------
    A start-up from rest to 0.5 rad/s over 2 s from t = 1 s: half way it turns at 0.25 rad/s and
    has turned 0.25 rad; it then runs at the target speed.

    >>> rot = ReferenceRotation(0.5, 0.0, 0.5, 1.0, 3.0)
    >>> float(rot.speed(2.0)), float(rot.angle(2.0)), float(rot.acceleration(2.0)), float(rot.speed(4.0))
    (0.25, 0.125, 0.25, 0.5)
    """

    omega: float
    w0: float
    w1: float
    t_change: float
    t_end: float
    load_follows: bool = False
    accel: float | None = None
    """The acceleration during the change; None: the ramp's ``(w1 - w0) / (t_end - t_change)``."""

    @property
    def acceleration_value(self) -> float:
        """The reference's angular acceleration during the change (rad/s^2)."""
        return (self.w1 - self.w0) / (self.t_end - self.t_change) if self.accel is None else self.accel

    def stopped_at(self, t_stop: float) -> ReferenceRotation:
        """This reference with its change ending at ``t_stop`` at rest (an emergency stop whose
        cutterhead stopped then); unchanged when it has come to rest by itself before."""
        if t_stop >= self.t_end:
            return self
        return dataclasses.replace(self, w1=0.0, t_end=t_stop, accel=self.acceleration_value)

    def speed(self, t: np.ndarray) -> np.ndarray:
        """Reference speed (rad/s) at ``t``."""
        t = np.asarray(t, dtype=float)
        ramp = self.w0 + self.acceleration_value * (np.clip(t, self.t_change, self.t_end) - self.t_change)
        return np.where(t > self.t_end, self.w1, ramp)

    def angle(self, t: np.ndarray) -> np.ndarray:
        """Reference angle (rad) at ``t``: the integral of :meth:`speed` from 0."""
        t = np.asarray(t, dtype=float)
        a = self.acceleration_value
        t_in = np.clip(t, self.t_change, self.t_end) - self.t_change
        return (self.w0 * np.minimum(t, self.t_change) + self.w0 * t_in + 0.5 * a * t_in ** 2
                + self.w1 * np.maximum(t - self.t_end, 0.0))

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        """Reference acceleration (rad/s^2) at ``t`` (the change's value on ``[t_change, t_end)``)."""
        t = np.asarray(t, dtype=float)
        return np.where((t >= self.t_change) & (t < self.t_end), self.acceleration_value, 0.0)

    def load_time(self, t: np.ndarray) -> np.ndarray:
        """The time at which the steady machine has turned the reference angle (s)."""
        return self.angle(t) / self.omega

    def load_scale(self, t: np.ndarray) -> np.ndarray:
        """The factor on the cutting loads (1, or ``speed / w1`` when the load follows the speed)."""
        if not self.load_follows:
            return np.ones(np.shape(t))
        return np.maximum(self.speed(t) / self.w1, START_LOAD_FRACTION)

    def piece_end(self, i: int, dt: float, mesh_frequency_hz: float) -> int | None:
        """The last step of the piece of constant mesh frequency that starts at step ``i`` (None:
        no limit, the speed is constant from there)."""
        i_a, i_b = math.floor(self.t_change / dt + 1e-9), math.ceil(self.t_end / dt - 1e-9)
        if i < i_a:
            return i_a
        if i >= i_b:
            return None
        a = abs(self.acceleration_value)
        if mesh_frequency_hz <= 0:
            return i_b
        h = math.sqrt(8.0 * MESH_PHASE_TOL * self.omega / (mesh_frequency_hz * a))
        return min(i_b, i + max(1, math.floor(h / dt)))

    def mesh(self, base: MeshVariation, t_a: float, t_b: float) -> MeshVariation:
        """``base`` (defined at the speed ``omega``) on ``[t_a, t_b]``: the frequency of the chord of
        the reference angle and the phase that puts the wave at the reference angle at ``t_a``."""
        if base.frequency_hz == 0.0:
            return base
        per_rad = base.frequency_hz / self.omega
        th_a, th_b = float(self.angle(t_a)), float(self.angle(t_b))
        f = per_rad * (th_b - th_a) / (t_b - t_a) if t_b > t_a else per_rad * float(self.speed(t_a))
        phase = np.mod(base.phase + per_rad * th_a - f * t_a, 1.0)
        return dataclasses.replace(base, frequency_hz=max(f, 0.0), phase=np.where(phase >= 1.0, 0.0, phase))


def rigid_inertia(tbm: TBMModel) -> float:
    """The inertia of the rigid drive rotation referred to the cutterhead, ``r^T M r`` (kg m^2)."""
    r = tbm.rigid_rotation_shape()
    return float(r @ tbm.matrices.M @ r)


def speed_event(events: Sequence[Event]) -> Event | None:
    """The run's speed event, if any; refuses two of them or one beside a jam or a motor trip."""
    speed = [e for e in events if e.name in SPEED_EVENTS]
    if not speed:
        return None
    others = sorted({e.name for e in events if e.name in ("jam", "motor-trip")} | {e.name for e in speed[1:]})
    if others:
        raise InputError(f"{speed[0].name} runs alone or with impacts and gripper slips, not with "
                         f"{', '.join(others)}", key=f"event.{speed[0].name}")
    return speed[0]


def brake_torque(event: Event) -> float:
    """An emergency stop's braking torque per motor (N*m, at the motor shaft)."""
    return float(event.params.get("brake") or 0.0)


def stop_deceleration(tbm: TBMModel, mean_force: np.ndarray, event: Event) -> float:
    """The cutterhead's rigid deceleration after an emergency stop (rad/s^2, > 0): the load
    torque ``-r^T f`` and the brakes ``N_p T_b r_m`` over ``r^T M r``."""
    r = tbm.rigid_rotation_shape()
    motors = [tbm.dofs.index(d) for d in motor_dofs(tbm.dofs)]
    resisting = -float(r @ mean_force) + brake_torque(event) * float(np.abs(r[motors]).sum())
    if not resisting > 0:
        raise InputError("the cutterhead does not decelerate: no load torque and no brake",
                         key="event.emergency-stop.brake")
    return resisting / rigid_inertia(tbm)


def reference_rotation(tbm: TBMModel, event: Event | None, mean_force: np.ndarray) -> ReferenceRotation:
    """The reference rotation of a run with ``event`` (steady: ``Omega t``): a start-up's ramp
    from rest, or an emergency stop's deceleration by :func:`stop_deceleration` (rad, s).

    Examples
    --------
    >>> import tbmdyn
    >>> from tbmdyn.analysis.forcing import generalized_load
    >>> from tbmdyn.analysis.nonlinear.events import parse_event
    >>> from tbmdyn.excitation.loads import make_loads
    >>> tbm = tbmdyn.build(tbmdyn.load_machine())
    >>> f = generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0]
    >>> rot = reference_rotation(tbm, parse_event("emergency-stop:time=0.1"), f)
    >>> round(rot.t_end - 0.1, 3)  # s to rest from 5.6 rpm against the mean load torque
    0.346
    """
    omega = 2.0 * math.pi * tbm.machine.operation.speed_rpm / 60.0
    if event is None:
        return ReferenceRotation(omega, omega, omega, 0.0, 1.0)
    p = event.params
    t_e = float(p["time"])
    if event.name == "start-up":
        target = omega if p.get("speed_rpm") is None else 2.0 * math.pi * float(p["speed_rpm"]) / 60.0
        return ReferenceRotation(omega, 0.0, target, t_e, t_e + float(p["ramp"]),
                                 load_follows=p["load"] == "speed")
    decel = stop_deceleration(tbm, mean_force, event)
    return ReferenceRotation(omega, omega, 0.0, t_e, t_e + omega / decel)


def center_rotation(tbm: TBMModel) -> int:
    """Matrix index of the cutterhead's rotation (``center.rz``)."""
    return tbm.dofs.index(dof_label("center", "rz"))


__all__ = ["MESH_PHASE_TOL", "SPEED_EVENTS", "START_LOAD_FRACTION", "ReferenceRotation", "brake_torque",
           "center_rotation", "reference_rotation", "rigid_inertia", "speed_event", "stop_deceleration"]
