"""Quantities derived from a machine's parameters (gear geometry, inertias, operating point).

Each derived parameter of the schema that the user left out is computed here, with the
formula named in its provenance tag; the rest are passed through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tbmdyn.machine.schema import Machine

GRAVITY = 9.80665  # m/s^2


@dataclass(frozen=True)
class Derived:
    """Derived geometry and properties, SI units (m, kg, kg*m^2, rad, Hz)."""

    pinion_pitch_radius: float
    ring_pitch_radius: float
    pinion_base_radius: float
    ring_base_radius: float
    pressure_angle: float
    gear_ratio: float
    center_inertia_z: float
    center_inertia_xy: float
    ring_inertia_z: float
    ring_inertia_xy: float
    pinion_inertia: float
    rotation_frequency_hz: float
    mesh_frequency_hz: float
    pinion_speed_rpm: float
    penetration_per_rev: float
    drive_inertia_at_motor: float
    speed_loop_stiffness: float
    speed_loop_damping: float
    bearing_radial_load: float


def derive(machine: Machine) -> Derived:
    """Compute the derived quantities of ``machine`` (user-given values take precedence)."""
    ch, ring, drive, op = machine.cutterhead, machine.ring, machine.drive, machine.operation
    r_p = drive.module * drive.pinion_teeth / 2.0
    r_g = drive.module * ring.teeth / 2.0
    alpha = math.radians(drive.pressure_angle_deg)
    a_l = ch.split_radius
    i_cz = ch.center_inertia_z or 0.5 * ch.center_mass * a_l**2
    i_cxy = ch.center_inertia_xy or (0.25 * ch.center_mass * a_l**2
                                     + ch.center_mass * ch.center_thickness**2 / 12.0)
    i_rz = ring.inertia_z or ring.mass * r_g**2
    i_rxy = ring.inertia_xy or 0.5 * ring.mass * r_g**2
    i_p = drive.pinion_inertia or 0.5 * drive.pinion_mass * r_p**2
    ratio = ring.teeth / drive.pinion_teeth
    n_rev_s = op.speed_rpm / 60.0
    # The rigid drive rotation referred to the motor shaft: motors and pinions turn at the pinion
    # speed, the cutterhead (center, splits) and ring at 1/ratio of it.
    head_inertia = i_cz + i_rz + ch.split_count * ch.split_mass * a_l**2
    j_motor = drive.pinion_count * (drive.motor_inertia + i_p) + head_inertia / ratio**2
    omega_c = 2.0 * math.pi * drive.speed_loop_bandwidth_hz
    per_motor = j_motor / drive.pinion_count
    supported = ch.center_mass + ch.split_count * ch.split_mass + ring.mass
    rollers = ring.bearing_rollers
    radial_load = (rollers.radial_load if rollers is not None and rollers.radial_load is not None
                   else GRAVITY * supported)
    return Derived(
        pinion_pitch_radius=r_p,
        ring_pitch_radius=r_g,
        pinion_base_radius=r_p * math.cos(alpha),
        ring_base_radius=r_g * math.cos(alpha),
        pressure_angle=alpha,
        gear_ratio=ratio,
        center_inertia_z=i_cz,
        center_inertia_xy=i_cxy,
        ring_inertia_z=i_rz,
        ring_inertia_xy=i_rxy,
        pinion_inertia=i_p,
        rotation_frequency_hz=n_rev_s,
        mesh_frequency_hz=ring.teeth * n_rev_s,
        pinion_speed_rpm=op.speed_rpm * ratio,
        penetration_per_rev=op.advance_rate_m_per_h / (op.speed_rpm * 60.0),
        drive_inertia_at_motor=j_motor,
        speed_loop_stiffness=per_motor * omega_c**2,
        speed_loop_damping=2.0 * drive.speed_loop_damping_ratio * omega_c * per_motor,
        bearing_radial_load=radial_load,
    )
