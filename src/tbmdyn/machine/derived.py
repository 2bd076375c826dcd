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
    contact_ratio: float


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
    head_inertia = i_cz + i_rz + ch.split_count * (ch.split_mass * a_l**2 + ch.split_inertia_z)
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
        contact_ratio=drive.contact_ratio if drive.contact_ratio is not None else contact_ratio(machine),
    )


def _involute(a: float) -> float:
    return math.tan(a) - a


def _working_pressure_angle(alpha: float, inv_w: float) -> float:
    """The angle whose involute is ``inv_w`` (Newton from ``alpha``)."""
    a = alpha
    for _ in range(60):
        step = (_involute(a) - inv_w) / math.tan(a) ** 2
        a -= step
        if abs(step) < 1e-15:
            break
    return a


def contact_ratio(machine: Machine) -> float:
    """Transverse contact ratio of the pinion-ring mesh from the gear geometry (docs/model.md §4).

    Pitch radii ``r = m z/2``, base radii ``r cos(alpha)``, tip radii ``r_a1 = r_1 + m (h_a* + x_1)``
    for the pinion and, for an internal ring, ``r_a2 = r_2 - m (h_a* - x_2)`` (its teeth point
    inwards; external: ``r_2 + m (h_a* + x_2)``). The working pressure angle follows from
    ``inv(alpha_w) = inv(alpha) + 2 tan(alpha) (x_2 -+ x_1)/(z_2 -+ z_1)`` and the centre distance
    ``a_w = (r_2 -+ r_1) cos(alpha)/cos(alpha_w)`` (upper signs internal), and

        internal: eps = (sqrt(r_a1^2 - r_b1^2) - sqrt(r_a2^2 - r_b2^2) + a_w sin(alpha_w)) / p_b
        external: eps = (sqrt(r_a1^2 - r_b1^2) + sqrt(r_a2^2 - r_b2^2) - a_w sin(alpha_w)) / p_b

    with the base pitch ``p_b = pi m cos(alpha)``. The default (m = 22 mm, 14/174 teeth, 20 deg,
    standard) gives 1.770.
    """
    from tbmdyn.errors import InputError

    drive, ring = machine.drive, machine.ring
    m, z1, z2 = drive.module, drive.pinion_teeth, ring.teeth
    alpha = math.radians(drive.pressure_angle_deg)
    ha, x1, x2 = drive.addendum_coefficient, drive.pinion_profile_shift, drive.ring_profile_shift
    r1, r2 = m * z1 / 2.0, m * z2 / 2.0
    rb1, rb2 = r1 * math.cos(alpha), r2 * math.cos(alpha)
    internal = drive.ring_gear == "internal"
    sign = -1.0 if internal else 1.0
    inv_w = _involute(alpha) + 2.0 * math.tan(alpha) * (x2 + sign * x1) / (z2 + sign * z1)
    alpha_w = _working_pressure_angle(alpha, inv_w)
    a_w = (r2 + sign * r1) * math.cos(alpha) / math.cos(alpha_w)
    ra1 = r1 + m * (ha + x1)
    ra2 = r2 - m * (ha - x2) if internal else r2 + m * (ha + x2)
    if ra1 <= rb1 or ra2 <= rb2:
        raise InputError(f"a tip circle lies inside its base circle (r_a = {ra1:.4g}, {ra2:.4g} m; "
                         f"r_b = {rb1:.4g}, {rb2:.4g} m)", key="drive.addendum_coefficient")
    path = math.sqrt(ra1**2 - rb1**2) + sign * math.sqrt(ra2**2 - rb2**2) - sign * a_w * math.sin(alpha_w)
    eps = path / (math.pi * m * math.cos(alpha))
    if not 1.0 <= eps < 2.0:
        raise InputError(f"the gear geometry gives a contact ratio of {eps:.3f}; the rectangular mesh "
                         "stiffness needs 1 <= epsilon < 2 (give drive.contact_ratio to override)",
                         key="drive.contact_ratio")
    return eps
