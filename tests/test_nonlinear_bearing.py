"""The roller main bearing in the nonlinear time response (docs/model.md §5, §16).

The references are written here, apart from the kernel: the law itself is
:func:`tbmdyn.model.bearing.roller_bearing_force` (tested against its closed forms in
tests/test_bearing_law.py), integrated by scipy's DOP853, solved by scipy's root finder, and the
energy is summed roller by roller in numpy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import root

from tbmdyn.analysis.newmark import MeshVariation
from tbmdyn.analysis.nonlinear import NEWTON_TOL, NewtonFailure, integrate_nonlinear
from tbmdyn.analysis.nonlinear.bearing import RollerBearing
from tbmdyn.model.bearing import roller_bearing_force, roller_constant_si

R = 1.9
N_EXP = 10.0 / 9.0
Z_R, Z_A = 200, 360
K_N = roller_constant_si(0.07, 0.07, N_EXP)
THRUST, WEIGHT = 1.0e7, 2.0e5
MASS, INERTIA = 1.0e4, 2.0e4
KERNEL = np.array([1.0, 1.0, 1.0, 1.0 / R, 1.0 / R])  # kernel coordinates (tilts as R * angle) -> the law's


def law(delta):
    """The reference law in kernel coordinates: the forces and ``M / R``."""
    return roller_bearing_force(np.asarray(delta) * KERNEL, k_n=K_N, radial_rollers=Z_R, axial_rollers=Z_A,
                                radius=R) * KERNEL


def law_energy(delta):
    """``sum_i K_n d_i^(n+1) / (n + 1)`` over the compressed rollers, written out here."""
    phi_r = 2 * np.pi * np.arange(Z_R) / Z_R
    phi_a = 2 * np.pi * np.arange(Z_A) / Z_A
    d_r = delta[0] * np.cos(phi_r) + delta[1] * np.sin(phi_r)
    d_a = delta[2] + np.sin(phi_a) * delta[3] - np.cos(phi_a) * delta[4]
    d = np.clip(np.concatenate([d_r, d_a]), 0.0, None)
    return float(K_N * np.sum(d ** (N_EXP + 1)) / (N_EXP + 1))


@pytest.fixture(scope="module")
def body():
    """A ring (x, y, z, R rx, R ry) on the bearing to ground, preloaded by the thrust and its
    weight; the linear part is the law's tangent at the preload."""
    b0 = RollerBearing(rows=np.eye(5), preload=np.zeros(5), klin=np.zeros((5, 5)), k_n=K_N, exponent=N_EXP,
                       radial_azimuths=2 * np.pi * np.arange(Z_R) / Z_R,
                       axial_azimuths=2 * np.pi * np.arange(Z_A) / Z_A, contact_angle=math.pi / 2, radius=R)
    target = np.array([0.0, -WEIGHT, THRUST, 0.0, 0.0])
    d0 = b0.solve_preload(target, np.array([0.0, -1e-5, 3e-5, 0.0, 0.0]))
    b = dataclasses.replace(b0, preload=d0, klin=b0.tangent(d0))
    M = np.diag([MASS, MASS, MASS, INERTIA / R**2, INERTIA / R**2])
    mesh = MeshVariation.rectangular(np.zeros((0, 5)), np.zeros(0), frequency_hz=0.0, contact_ratio=1.0,
                                     ratio_low_high=1.0)
    return b, M, mesh


def pulse(t, t_p):
    return np.where(t < t_p, np.sin(np.pi * t / t_p) ** 2, 0.0)


def test_numba_twin_and_tangent_against_the_law(body):
    b, _, _ = body
    rng = np.random.default_rng(12)
    for _ in range(20):  # some rollers lift off in most of these (tilts as large as the compression)
        delta = b.preload + rng.normal(scale=2e-5, size=5)
        ref = law(delta)
        got = b.force(delta)[0]
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        # the tangent against central differences at h = 1e-7 |delta|: rounding ~ eps |F| / h ~ 1e-9
        # of the largest entry; truncation h^2 f''' is largest for the rollers just loaded
        # (f''' ~ d^(n-3)), below 1e-6 of the largest entry for these draws
        h = 1e-7 * np.abs(delta).max()
        fd = np.column_stack([(law(delta + h * e) - law(delta - h * e)) / (2 * h) for e in np.eye(5)])
        assert np.allclose(b.tangent(delta), fd, rtol=0, atol=1e-5 * np.abs(fd).max())
    # in tension every roller lifts off: no force, no stiffness
    assert np.all(b.force(np.array([0, 0, -1e-5, 0, 0]))[0] == 0.0)
    assert np.all(b.tangent(np.array([0, 0, -1e-5, 0, 0])) == 0.0)


def test_small_amplitude_equals_linear_to_second_order(body):
    """The correction F(d0 + z) - F(d0) - K z of each thrust roller is ``(n - 1)/2 (e/d0)`` of its
    linear term to first order in its compression change ``e``: halving the load quarters the
    difference from the linear run, and the difference stays within that fraction of the response."""
    b, M, mesh = body
    dt, steps = 2e-5, 400
    t = np.arange(steps + 1) * dt
    f = np.zeros((steps + 1, 5))
    f[:, 2] = -0.02 * THRUST * pulse(t, 2e-3)
    f[:, 3] = 0.01 * THRUST * pulse(t, 3e-3)
    K = b.klin
    diffs, ratios = [], []
    for scale in (1.0, 0.5):
        lin = integrate_nonlinear(M, np.zeros((5, 5)), K, scale * f, dt, steps, mesh=mesh)
        rol = integrate_nonlinear(M, np.zeros((5, 5)), K, scale * f, dt, steps, mesh=mesh, bearing=b)
        diffs.append(np.abs(rol.displacement - lin.displacement).max())
        e_max = np.abs(lin.displacement[:, 2:]).sum(axis=1).max()  # |dz| + |R rx| + |R ry| bounds a roller's e
        ratios.append((N_EXP - 1) / 2 * e_max / b.preload[2])
        assert diffs[-1] <= 2.0 * ratios[-1] * np.abs(lin.displacement).max()  # 2: dynamic amplification
        assert diffs[-1] > 0.05 * ratios[-1] * np.abs(lin.displacement).max()  # the run is not the linear one
    assert diffs[0] / diffs[1] == pytest.approx(4.0, rel=0.05)


def test_single_body_against_dop853(body):
    """A half-thrust unloading and a radial blow: Newmark against DOP853 of the same ODE. The
    tolerance is the average-acceleration phase error ``w t (w dt)^2 / 12`` of the stiffest
    mode (axial, w ~ 6.4e3 rad/s), times two, of the amplitude."""
    b, M, mesh = body
    dt, steps = 1e-6, 3000
    t_p = 1e-3

    def load(t):
        p = np.sin(np.pi * t / t_p) ** 2 if t < t_p else 0.0
        return np.array([0.5 * WEIGHT, 0.5 * WEIGHT, -0.5 * THRUST, 0.0, 0.02 * THRUST]) * p

    t = np.arange(steps + 1) * dt
    f = np.array([load(ti) for ti in t])
    res = integrate_nonlinear(M, np.zeros((5, 5)), b.klin, f, dt, steps, mesh=mesh, bearing=b)
    f0 = law(b.preload)
    minv = 1.0 / np.diag(M)

    def rhs(ti, s):
        return np.concatenate([s[5:], minv * (f0 + load(ti) - law(b.preload + s[:5]))])

    ref = solve_ivp(rhs, (0.0, t[-1]), np.zeros(10), method="DOP853", t_eval=t[::100], rtol=1e-11, atol=1e-16)
    got = res.displacement[::100]
    amp = np.abs(ref.y[:5].T).max(axis=0)
    w = math.sqrt(b.klin[2, 2] / MASS)
    tol = 2 * w * t[-1] * (w * dt) ** 2 / 12
    assert np.all(np.abs(got - ref.y[:5].T).max(axis=0) <= tol * amp.max())
    lin = integrate_nonlinear(M, np.zeros((5, 5)), b.klin, f, dt, steps, mesh=mesh)
    assert np.abs(lin.displacement[::100] - ref.y[:5].T).max() > 50 * tol * amp.max()  # the law matters here


def test_energy_conserved_without_damping(body):
    """Started with a velocity that unloads the thrust row by a quarter, tilts it and throws the
    ring radially ten times its radial preload (the upper rollers engage), undamped: the kinetic
    energy plus the rollers' energy less the work of the constant preload force. Average
    acceleration conserves the energy of each linear piece exactly; for the law it errs by
    O((w dt)^2) (the trapezoidal work of a curved force): below 1e-6 at dt = 1.5 us (w dt ~ 0.01
    for the axial mode), and four times that at twice the step."""
    b, M, mesh = body
    v0 = np.array([0.02, 0.02, -0.05, 0.02, 0.01])
    f0 = law(b.preload)
    e_ref = law_energy(b.preload)
    errors = []
    for dt in (1.5e-6, 3e-6):
        steps = round(5e-3 / dt)
        res = integrate_nonlinear(M, np.zeros((5, 5)), b.klin, np.zeros((steps + 1, 5)), dt, steps, mesh=mesh,
                                  bearing=b, v0=v0, output_every=5)
        energy = np.array([0.5 * v @ M @ v + law_energy(b.preload + y) - e_ref - f0 @ y
                           for y, v in zip(res.displacement, res.velocity, strict=True)])
        errors.append(np.abs(energy - energy[0]).max() / energy[0])
        assert np.abs(res.displacement[:, 2]).max() > 0.2 * b.preload[2]  # well beyond the linear range
        assert np.abs(res.displacement[:, 1]).max() > 1.5 * abs(b.preload[1])  # the radial row's upper half loads
    assert errors[0] < 1e-6
    assert errors[1] / errors[0] == pytest.approx(4.0, rel=0.15)

def test_static_deflection_under_a_tilting_load_with_lift_off(body):
    """A tilting moment that lifts off part of the thrust row and a radial load, ramped and held,
    with heavy mass-proportional damping: the settled state against scipy's root of the law."""
    b, M, mesh = body
    dt, steps = 2e-5, 2500
    t = np.arange(steps + 1) * dt
    extra = np.array([0.5 * WEIGHT, 2.0 * WEIGHT, 0.2 * THRUST, 0.0, 0.8 * THRUST])
    ramp = np.clip(t / 0.01, 0.0, 1.0)
    f = ramp[:, None] * extra
    C = 2 * 0.7 * math.sqrt(b.klin[0, 0] / MASS) * M  # the slowest mode (radial x) near critical damping
    res = integrate_nonlinear(M, C, b.klin, f, dt, steps, mesh=mesh, bearing=b)
    f0 = law(b.preload)
    sol = root(lambda d: (law(d) - f0 - extra) / THRUST, b.preload, method="hybr", tol=1e-13)
    assert np.abs(law(sol.x) - f0 - extra).max() < 1e-9 * THRUST  # solved (hybr may flag its xtol at this tol)
    delta = b.preload + res.x_final
    tilt = math.hypot(delta[3], delta[4])
    assert tilt > delta[2]  # part of the thrust row has lifted off
    assert np.allclose(delta, sol.x, rtol=0, atol=1e-6 * np.abs(sol.x).max())


def test_zero_amplitude_is_the_linear_run_and_newton_failure(body):
    b, M, mesh = body
    z = np.zeros((51, 5))
    res = integrate_nonlinear(M, np.zeros((5, 5)), b.klin, z, 1e-5, 50, mesh=mesh, bearing=b)
    assert np.all(res.displacement == 0.0) and np.all(res.bearing_coordinates == 0.0)
    f = np.zeros((11, 5))
    f[:, 2] = -0.9 * THRUST
    with pytest.raises(NewtonFailure, match="bearing coordinate 3 in the step ending at t = 1e-05 s") as exc:
        integrate_nonlinear(M, np.zeros((5, 5)), b.klin, f, 1e-5, 10, mesh=mesh, bearing=b, newton_iterations=0)
    assert exc.value.mesh == 2 and exc.value.time == pytest.approx(1e-5)  # the axial coordinate (no meshes)


@pytest.fixture(scope="module")
def impact_runs():
    """The closing-note impact (500 kN for 10 ms on split 1) on the machine with the roller
    geometry's linearized bearing and with its roller law, over a short run."""
    import tbmdyn
    from tbmdyn.analysis.nonlinear.events import parse_event
    from tbmdyn.analysis.nonlinear.scenario import simulate_event

    event = parse_event("impact:time=0.01,duration=10 ms,magnitude=500 kN,body=split1")
    runs = {}
    for model in ("linear", "roller"):
        machine = tbmdyn.load_machine(overrides=["ring.bearing_rollers.exponent=1.1111111111111112",
                                                 f"ring.bearing_model={model}"])
        runs[model] = simulate_event(tbmdyn.build(machine), event, duration=0.03)
    return runs


def test_machine_impact_bearing_loads_from_the_law(impact_runs):
    """The roller run's bearing loads are the reference law at the run's own coordinates
    (``rows @ y``), added to the linear static force; they start at the linear static loads."""
    lin, rol = impact_runs["linear"], impact_runs["roller"]
    b = rol.bearing
    assert lin.bearing is None and b is not None
    y = rol.result.displacement
    zb = y @ b.rows.T
    # the kernel's z_b (Newton's) against rows @ (Phi eta): they differ by Newton's residual,
    # NEWTON_TOL of the deflection scale (here the 1 mm backlash) or of the modal terms summed
    from tbmdyn.analysis.forcing import generalized_load
    from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem
    from tbmdyn.analysis.nonlinear.solver import classical_modes
    from tbmdyn.excitation.loads import make_loads

    system = TimeDomainSystem.build(rol.tbm, generalized_load(rol.tbm, make_loads(rol.tbm.machine).mean_loads())[0])
    phi = classical_modes(system.M, system.C, system.K)[0]
    psi = np.vstack([rol.tbm.mesh_vectors, b.rows]) @ phi
    terms = (np.abs(y @ system.M @ phi) @ np.abs(psi).T).max()  # the modal terms the kernel sums
    assert np.abs(rol.result.bearing_coordinates - zb).max() <= 2 * NEWTON_TOL * max(rol.backlash, terms)
    kn = b.k_n
    scale = np.array([1.0, 1.0, 1.0, 1.0 / b.radius, 1.0 / b.radius])

    def ref(delta):
        return roller_bearing_force(delta * scale, k_n=kn, radial_rollers=len(b.radial_azimuths),
                                    axial_rollers=len(b.axial_azimuths), radius=b.radius) * scale

    static = b.klin @ (b.rows @ rol.x_s)
    radial, axial = rol.bearing_loads()
    for r in (0, len(y) // 3, len(y) // 2, len(y) - 1):
        f = static + ref(b.preload + zb[r]) - ref(b.preload)
        assert radial[r] == pytest.approx(math.hypot(f[0], f[1]), rel=1e-10)
        assert axial[r] == pytest.approx(b.axial_sign * f[2], rel=1e-10)
    # the preload carries the model's static bearing force and the weight (downwards)
    target = static + np.array([0.0, -rol.tbm.derived.bearing_radial_load, 0.0, 0.0, 0.0])
    assert np.allclose(ref(b.preload), target, rtol=0, atol=1e-9 * np.abs(target).max())
    s_lin, s_rol = lin.summary(), rol.summary()
    assert s_rol["static_bearing_axial_n"] == pytest.approx(s_lin["static_bearing_axial_n"], rel=1e-12)
    # a 500 kN blow on a ~10 MN preload stays near the linearization: peaks within 1 %, and above static
    for key in ("peak_bearing_axial_n", "peak_bearing_radial_n"):
        assert s_rol[key] == pytest.approx(s_lin[key], rel=0.01)
    assert s_rol["peak_bearing_axial_n"] > s_rol["static_bearing_axial_n"] + 1e5


def test_bearing_model_option_and_refusals():
    import tbmdyn
    from tbmdyn.analysis.nonlinear.events import parse_event
    from tbmdyn.analysis.nonlinear.scenario import simulate_event
    from tbmdyn.errors import InputError

    assert tbmdyn.load_machine().ring.bearing_model == "linear"
    m = tbmdyn.load_machine(overrides=["ring.bearing_model=roller"])
    assert m.ring.bearing_rollers is not None  # the roller table's defaults
    with pytest.raises(InputError, match="bearing_model"):
        tbmdyn.load_machine(overrides=["ring.bearing_model=hertz"])
    # a gripper slip changes K under the modal damping (no longer classical): the physical path
    slip = tbmdyn.build(tbmdyn.load_machine(overrides=["ring.bearing_model=roller"]))
    r = simulate_event(slip, parse_event("gripper-slip:time=0.002,ramp=0.002"), duration=0.005)
    assert r.bearing is not None and r.result.bearing_coordinates.shape == (51, 5)


def test_mesh_contact_loss_located_with_the_roller_bearing():
    """A 40 Hz pinion torque of 1.5 x the mean opens every mesh: with the roller bearing the flank
    changes are located as on the backlash-only path of the same system, the bearing moving them
    by ~1e-3 of a step. Over the first 17 ms only: later, grazing contacts (two meshes hitting
    within 0.1 us of each other) come and go with any perturbation, on either path."""
    import tbmdyn
    from tbmdyn.analysis.forcing import generalized_load
    from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem, cutting_force
    from tbmdyn.excitation.loads import make_loads
    from tbmdyn.model.labels import dof_label

    tbm = tbmdyn.build(tbmdyn.load_machine(overrides=["ring.bearing_model=roller"]))
    s = TimeDomainSystem.build(tbm, generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0])
    dt, steps = 1e-4, 170
    F = cutting_force(tbm, dt, s.f_static)(0, steps + 1)
    t = np.arange(steps + 1) * dt
    pinions = [tbm.dofs.index(dof_label(f"pinion{j + 1}", "rz")) for j in range(8)]
    F[:, pinions] += 1.5 * s.control.mean_torque * np.sin(2 * np.pi * 40.0 * t)[:, None]
    b = tbm.machine.drive.backlash
    plain = integrate_nonlinear(s.M, s.C, s.K, F, dt, steps, mesh=s.mesh, backlash=b)
    roller = integrate_nonlinear(s.M, s.C, s.K, F, dt, steps, mesh=s.mesh, backlash=b, bearing=s.bearing)
    ep, er = plain.events(), roller.events()
    assert len(ep) > 20 and list(er["kind"]) == list(ep["kind"]) and list(er["mesh"]) == list(ep["mesh"])
    assert np.abs(er["time_s"].to_numpy() - ep["time_s"].to_numpy()).max() < 0.01 * dt
    assert np.abs(roller.displacement - plain.displacement).max() > 0  # the bearing is in the run
    # the physical-coordinate path (for non-classical damping) on the same system: the same run,
    # to Newton's tolerance (NEWTON_TOL of the 1 mm backlash, 1e-13 m, in each of two solutions)
    physical = integrate_nonlinear(s.M, s.C, s.K, F, dt, steps, mesh=s.mesh, backlash=b, bearing=s.bearing,
                                   modal=False)
    assert np.abs(physical.bearing_coordinates - roller.bearing_coordinates).max() < 10 * NEWTON_TOL * b
    assert np.abs(physical.displacement - roller.displacement).max() < 1e-8 * np.abs(roller.displacement).max()
    assert np.abs(physical.event_time - roller.event_time).max() < 1e-6 * dt


def test_newton_failure_names_the_bearing_dof(monkeypatch):
    import tbmdyn
    from tbmdyn.analysis.forcing import generalized_load
    from tbmdyn.analysis.nonlinear import machine_run
    from tbmdyn.errors import InputError
    from tbmdyn.excitation.loads import make_loads

    tbm = tbmdyn.build(tbmdyn.load_machine(overrides=["ring.bearing_model=roller"]))
    s = machine_run.TimeDomainSystem.build(tbm, generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0])

    def fails(*args, **kwargs):
        raise NewtonFailure("x", mesh=8 + 2, time=0.0123, step=123)  # coordinate 3 after the 8 meshes

    monkeypatch.setattr(machine_run, "integrate_nonlinear", fails)
    with pytest.raises(InputError, match=r"Newton did not converge at ring\.z \(main bearing\) at t = 0\.0123 s"):
        machine_run.run_nonlinear(s, np.zeros((11, len(tbm.dofs))), duration=1e-3, dt=1e-4, backlash=1e-3)
