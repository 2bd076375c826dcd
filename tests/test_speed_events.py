"""The speed events on the default machine (docs/model.md §16): a start-up's motor torque is the
load torque plus the total inertia times the acceleration and the speed reaches its target; an
emergency stop decelerates at load torque / inertia, stops without turning back, and its meshes
change flank only when the brakes take more than the drive side's share; the mesh wave follows the
reference angle; bad input is one line.

The inertias are summed here by hand from the machine's parameters (not the mass matrix), and the
load torque of each window is the cutting load the steady machine would see over the same angle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

import tbmdyn
from helpers import one_line_error
from tbmdyn.analysis.forcing import generalized_load
from tbmdyn.analysis.nonlinear.events import parse_event
from tbmdyn.analysis.nonlinear.rotation import MESH_PHASE_TOL, START_LOAD_FRACTION, ReferenceRotation
from tbmdyn.analysis.nonlinear.scenario import simulate_event
from tbmdyn.cli import app
from tbmdyn.excitation.loads import make_loads
from tbmdyn.model.labels import dof_label

MOMENTUM_TOL = 2e-3
"""The drive's angular momentum against the impulse of the external torques, relative to J Omega:
the impulse is the trapezoid of the kept samples (dt = 5e-4 s) and the modal damping of the speed
loops' modes also acts on the rigid rotation (docs/model.md §6); seen 3.5e-4 to 1.1e-3."""

DT = 5e-4  # 123 steps per mesh period at the rated speed; the rigid motion is what is checked


@pytest.fixture(scope="module")
def tbm():
    return tbmdyn.build(tbmdyn.load_machine())


def hand_inertias(tbm):
    """(J1, J2): the drive side (motors and pinions, through the gear ratio squared) and the
    cutterhead side (ring, center block, splits at a_L), referred to the cutterhead (kg m^2)."""
    m, d = tbm.machine, tbm.derived
    i = d.ring_pitch_radius / d.pinion_pitch_radius
    j1 = m.drive.pinion_count * (m.drive.motor_inertia + d.pinion_inertia) * i ** 2
    c = m.cutterhead
    j2 = d.ring_inertia_z + d.center_inertia_z + c.split_count * c.split_mass * c.split_radius ** 2
    return j1, j2, i


def load_torques(tbm, angles):
    """Load torque (N*m) of the cutting loads at the cutterhead angles ``angles`` (rad), as the
    steady machine sees them at the time it turns them."""
    loads = make_loads(tbm.machine)
    omega = 2 * math.pi * tbm.machine.operation.speed_rpm / 60
    return -generalized_load(tbm, loads.body_loads(np.asarray(angles) / omega)) @ tbm.rigid_rotation_shape()


def load_torque(tbm, angles):
    """Mean load torque (N*m) over the angles ``angles``."""
    return float(load_torques(tbm, angles).mean())


def smooth(x, n):
    """Moving mean over ``n`` samples (the valid part)."""
    return np.convolve(x, np.ones(n) / n, mode="valid")


def test_hand_inertia_is_the_rigid_rotation_of_the_mass_matrix(tbm):
    j1, j2, _ = hand_inertias(tbm)
    r = tbm.rigid_rotation_shape()
    assert (j1 + j2) == pytest.approx(float(r @ tbm.matrices.M @ r), rel=1e-9)


def rigid_loop(tbm, rot, t, torque0):
    """The independent reference of a start-up: the drive as one rigid body of inertia J (by
    hand) under the load torque T_L(t) s(t) and N_p PI speed loops (k_e, c_e of docs/model.md §7)
    on the deviation e from the reference angle,
    J (alpha_r + e'') = N_p i T_m - T_L s,  T_m = T_0 - i (c_e e' + k_e e),
    integrated by the classical Runge-Kutta rule at half the kept spacing (the load between the
    kept times linear). Returns the cutterhead speed and the motor torque at ``t`` (uniform)."""
    j1, j2, i = hand_inertias(tbm)
    n_p, d = tbm.machine.drive.pinion_count, tbm.derived
    fine = np.linspace(t[0], t[-1], 2 * len(t) - 1)
    tl = load_torques(tbm, rot.angle(fine)) * rot.load_scale(fine)
    acc = rot.acceleration(fine)
    h = fine[2] - fine[0]

    def rhs(k, y):  # at fine[k]
        tm = torque0 - i * (d.speed_loop_damping * y[1] + d.speed_loop_stiffness * y[0])
        return np.array([y[1], (n_p * i * tm - tl[k]) / (j1 + j2) - acc[k]])

    y = np.zeros((len(t), 2))
    for n in range(len(t) - 1):
        k = 2 * n
        k1 = rhs(k, y[n])
        k2 = rhs(k + 1, y[n] + 0.5 * h * k1)
        k3 = rhs(k + 1, y[n] + 0.5 * h * k2)
        k4 = rhs(k + 2, y[n] + h * k3)
        y[n + 1] = y[n] + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    e, de = y.T
    return rot.speed(t) + de, torque0 - i * (d.speed_loop_damping * de + d.speed_loop_stiffness * e)


def momentum_balance(r, tbm, motor_torque=True):
    """(left, right): the drive's angular momentum r^T M v_abs and J Omega_0 plus the integral of
    the external torques (motors, load at the reference's angle) since 0, at the kept steps."""
    rr = tbm.rigid_rotation_shape()
    t = r.result.time
    momentum = float(rr @ tbm.matrices.M @ rr) * r.rotation.speed(t) + r.result.velocity @ (tbm.matrices.M @ rr)
    loads = make_loads(tbm.machine)
    f = generalized_load(tbm, loads.body_loads(r.rotation.load_time(t))) * r.rotation.load_scale(t)[:, None]
    torque = f @ rr
    if motor_torque:
        motors = [tbm.dofs.index(dd) for dd in tbm.dofs if dd.startswith("motor") and dd.endswith(".rz")]
        torque = torque + r.motor_torque @ rr[motors]
    impulse = np.concatenate([[0.0], np.cumsum(0.5 * (torque[1:] + torque[:-1]) * np.diff(t))])
    return momentum, momentum[0] + impulse


def momentum_after(r, tbm, t_trip):
    """The momentum balance's error from the first kept step after the trip on (the motors' torque
    steps there, between two samples), and the rows up to the stop."""
    left, right = momentum_balance(r, tbm)
    k = int(np.searchsorted(r.result.time, t_trip + 0.5 * DT))
    err = (left - left[k]) - (right - right[k])
    return err[k:], r.result.time[k:] <= r.rest_time


def test_start_up_under_full_load_needs_load_plus_inertia_torque_and_reaches_the_speed(tbm):
    """A 2 s ramp from rest with the full cutting load from the start. The speed loop is a PI
    controller (0.5 Hz, zeta 0.7) on the error against the ramping reference: after its transient
    (exp(-zeta w_c t) = 0.07 of the 6 kN*m step 1.2 s into the ramp: 1 % of the torque) each motor
    supplies (T_L + J alpha) / (N_p i), tolerance 2 %. The speed follows the rigid drive under
    its loops (an independent DOP853 integration) within 0.5 % of the target in every 0.1 s mean
    (which averages the 17.6 Hz twist of the drive started by the ramp's steps of acceleration and
    the cutting fluctuation; single samples differ by up to 1.9 %), and the momentum balance of the
    whole drive holds to MOMENTUM_TOL of J Omega; the teeth stay on the drive flank
    throughout (the drive pushes)."""
    r = simulate_event(tbm, parse_event("start-up:time=0,ramp=2,load=full"), duration=3.5, dt=DT)
    j1, j2, i = hand_inertias(tbm)
    omega = 2 * math.pi * tbm.machine.operation.speed_rpm / 60
    alpha = omega / 2.0
    t = r.result.time
    w = (t >= 1.2) & (t <= 2.0)
    expected = (load_torque(tbm, 0.5 * alpha * t[w] ** 2) + (j1 + j2) * alpha) / (tbm.machine.drive.pinion_count * i)
    assert r.motor_torque[w].mean() == pytest.approx(expected, rel=0.02)
    assert expected > 1.15 * r.mean_torque  # the inertia's share is resolved (it is 17 % of T_L)
    speed, _ = rigid_loop(tbm, r.rotation, t, r.mean_torque)
    n = round(0.1 / DT)  # 0.1 s means: the twist (17.6 Hz) and the cutting fluctuation averaged out
    assert np.abs(smooth(r.cutterhead_speed(), n) - smooth(speed, n)).max() < 0.005 * omega  # seen: 0.23 %
    assert abs(r.cutterhead_speed()[-1] - omega) < 0.02 * omega  # reached (the loop's overshoot: 1 %)
    left, right = momentum_balance(r, tbm)
    assert np.abs(left - right).max() < MOMENTUM_TOL * (j1 + j2) * omega
    s = r.summary()
    assert not s["contact_lost"] and s["events"] == 0
    assert r.result.peak_force[1].min() > 0


def test_start_up_with_the_load_rising_with_the_speed_starts_unloaded(tbm):
    """load=speed: at rest there is no load and no motor torque (START_LOAD_FRACTION of them) and
    the teeth touch on their drive flank, which they keep: no flank change; the torque then follows the
    rigid drive under its loops with the load rising with the speed (DOP853) within 0.5 % of the
    balancing torque in every 0.1 s mean (seen: 0.12 %; the twist of the drive averaged out)."""
    r = simulate_event(tbm, parse_event("start-up:ramp=1"), duration=2.5, dt=DT)
    assert abs(r.motor_torque[0]).max() < 2 * START_LOAD_FRACTION * r.mean_torque
    assert abs(r.shaft_torque()[0]).max() < 2 * START_LOAD_FRACTION * r.mean_torque
    assert r.summary()["events"] == 0 and np.all(r.result.contact == 1)
    t = r.result.time
    _, torque = rigid_loop(tbm, r.rotation, t, 0.0)
    late = t >= 0.05
    n = round(0.1 / DT)
    assert np.abs(smooth(r.motor_torque[late].mean(axis=1) - torque[late], n)).max() < 0.005 * r.mean_torque
    assert abs(torque[-1] / r.mean_torque - 1) < 0.05  # at speed: the balancing torque, transient left


def mesh_torque(r, tbm):
    """Total torque of the meshes on the ring (N*m): sum of the mesh forces times the base radius."""
    return r.result.mesh_force.sum(axis=1) * tbm.derived.ring_base_radius


def test_emergency_stop_decelerates_at_load_torque_over_inertia_and_stops_without_reversal(tbm):
    """Drives off at 0.05 s, no brake: the rock's torque decelerates the whole drive as one body,
    alpha = T_L / (J1 + J2) (fit of the speed over the deceleration, tolerance 1.5 %: the torsional
    oscillation started by the trip averages out over 0.23 s); the meshes still push the ring
    (they decelerate the drive side: sum F r_b = J1 / J T_L, 3 %), so no flank change before the
    stop; after it the rock holds the cutterhead within its elastic twist. Until the stop the drive's
    momentum falls by the impulse of the load torque (MOMENTUM_TOL)."""
    r = simulate_event(tbm, parse_event("emergency-stop:time=0.05"), duration=0.6, dt=DT)
    j1, j2, _ = hand_inertias(tbm)
    t, speed = r.result.time, r.cutterhead_speed()
    ic = tbm.dofs.index(dof_label("center", "rz"))
    angle = r.rotation.angle(t) + r.result.displacement[:, ic]
    w = (t >= 0.1) & (t <= 0.33)
    tl = load_torque(tbm, angle[w])
    alpha = -np.polyfit(t[w], speed[w], 1)[0]
    assert alpha == pytest.approx(tl / (j1 + j2), rel=0.015)
    t_stop = r.rest_time
    assert t_stop == pytest.approx(0.05 + speed[0] / (tl / (j1 + j2)), rel=0.03)
    assert np.all(speed[t < t_stop - 0.01] > 0)
    held = angle[t >= t_stop]
    turned = angle[t <= t_stop][-1] - angle[t <= 0.05][-1]
    hold = float(r.event.params["hold"])
    assert np.abs(held - held[0]).max() < 3 * tl / hold  # the hold's twist under the load, dynamic factor < 3
    assert 3 * tl / hold < 4e-3 * turned
    after_trip, before = momentum_after(r, tbm, 0.05)
    assert np.abs(after_trip)[before].max() < MOMENTUM_TOL * (j1 + j2) * speed[0]
    assert mesh_torque(r, tbm)[w].mean() == pytest.approx(j1 / (j1 + j2) * tl, rel=0.03)
    assert r.result.mesh_force[t < t_stop].min() > 0
    assert np.all(r.motor_torque[t > 0.05] == 0.0)


def test_an_emergency_stop_braking_harder_than_the_drive_share_drives_the_meshes_onto_the_back_flank(tbm):
    """With 150 kN*m of brake per motor the drive side is slowed harder than the rock slows the
    cutterhead: in the rigid estimate the ring drives the pinions, sum F r_b = (J1 T_L - J2 N_p i
    T_b) / J < 0, and every mesh hits its back flank (the mean itself is not checked: the
    deceleration lasts about one period of the drive's twist, which the backlash makes nonlinear).
    Until the stop the drive's momentum falls by the impulse of the load and the brakes."""
    brake = 1.5e5
    r = simulate_event(tbm, parse_event(f"emergency-stop:time=0.02,brake={brake}"), duration=0.12, dt=DT)
    j1, j2, i = hand_inertias(tbm)
    n_p = tbm.machine.drive.pinion_count
    tl = r.mean_torque * n_p * i  # the load torque the balancing torque holds
    assert (j1 * tl - j2 * n_p * i * brake) / (j1 + j2) < 0
    s = r.summary()
    assert all(m["back_impacts"] > 0 for m in s["meshes"])
    assert np.all(r.motor_torque[(r.result.time > 0.02) & (r.result.time <= r.rest_time)] == -brake)
    after_trip, before = momentum_after(r, tbm, 0.02)
    omega = 2 * math.pi * tbm.machine.operation.speed_rpm / 60
    assert np.abs(after_trip)[before].max() < MOMENTUM_TOL * (j1 + j2) * omega


def test_the_mesh_wave_follows_the_reference_angle_piece_by_piece(tbm):
    """Over a start-up's ramp the double-contact state of each mesh from the pieces of constant
    frequency equals the state at the exact angle, except within MESH_PHASE_TOL of a switch."""
    from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem

    mean = generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0]
    base = TimeDomainSystem.build(tbm, mean).mesh
    omega = 2 * math.pi * tbm.machine.operation.speed_rpm / 60
    rot = ReferenceRotation(omega, 0.0, omega, 0.1, 1.1)
    exact_total, checked, cursor = 0, 0, 0
    while cursor < round(1.2 / DT):
        end = rot.piece_end(cursor, DT, base.frequency_hz) or round(1.2 / DT)
        t = np.linspace(cursor * DT, end * DT, 7)
        piece = rot.mesh(base, cursor * DT, end * DT)
        u_piece = piece.frequency_hz * t[:, None] + piece.phase
        u_exact = base.frequency_hz / omega * rot.angle(t)[:, None] + base.phase
        diff = (u_piece - u_exact + 0.5) % 1.0 - 0.5
        assert np.abs(diff).max() <= MESH_PHASE_TOL * 1.001
        exact_total += int(np.abs(diff[[0, -1]]).max() < 1e-9)
        checked += 1
        cursor = end
    assert exact_total == checked  # continuous at every piece end
    assert checked > 20


@pytest.mark.parametrize(("spec", "needles"), [
    ("start-up:ramp=-1", ["event.start-up.ramp", "must be > 0 s"]),
    ("start-up:time=3", ["event.start-up.time", "outside the run"]),
    ("start-up:load=half", ["event.start-up.load", "must be one of speed, full"]),
    ("emergency-stop:time=0.5", ["event.emergency-stop.time", "outside the run"]),
    ("emergency-stop:brake=-5 kN*m", ["event.emergency-stop.brake", "must be >= 0"]),
])
def test_bad_speed_events_exit_2_with_one_line(spec, needles):
    res = CliRunner().invoke(app, ["events", "--duration", "0.2", "--event", spec])
    one_line_error(res, *needles)


def test_a_speed_event_beside_a_jam_is_refused_with_one_line(tmp_path):
    res = CliRunner().invoke(app, ["simulate", "-o", str(tmp_path / "x.nc"), "--duration", "0.2",
                                   "--event", "emergency-stop", "--event", "jam"])
    one_line_error(res, "event.emergency-stop", "not with jam")


def test_simulate_with_a_stop_writes_the_reference_rotation(tmp_path):
    """The dataset of ``simulate --event emergency-stop`` says what its rotations are measured from:
    the reference's deceleration (the mean load torque over J, by hand) and the instant of rest."""
    import json

    out = tmp_path / "stop.nc"
    res = CliRunner().invoke(app, ["simulate", "-o", str(out), "--duration", "0.45", "--dt", str(DT),
                                   "--event", "emergency-stop:time=0.02"])
    assert res.exit_code == 0, res.output
    ds = tbmdyn.open_dataset(str(out))
    ref = json.loads(ds.attrs["reference_rotation"])
    tbm = tbmdyn.build(tbmdyn.load_machine())
    j1, j2, _ = hand_inertias(tbm)
    mean_tl = float(make_loads(tbm.machine).mean_loads().resultants[1])
    assert ref["acceleration_rad_s2"] == pytest.approx(-mean_tl / (j1 + j2), rel=1e-6)
    assert 0.02 < ds.attrs["rest_time_s"] <= ref["change_end_s"] < 0.45
