"""The nonlinear integrator with gear backlash (tbmdyn.analysis.nonlinear) against references
written here, independently of its kernel: the linear integrator (backlash 0), an event-located
DOP853 solution of a two-mass gear pair, and the energy of an undamped impact sequence."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tbmdyn
from tbmdyn.analysis.forcing import generalized_load
from tbmdyn.analysis.newmark import MeshVariation, integrate
from tbmdyn.analysis.nonlinear import NewtonFailure, integrate_nonlinear
from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem, cutting_force
from tbmdyn.excitation.loads import make_loads


@pytest.fixture(scope="module")
def default_system():
    tbm = tbmdyn.build(tbmdyn.load_machine())
    mean = generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0]
    return TimeDomainSystem.build(tbm, mean)


def test_backlash_zero_reproduces_the_linear_integrator(default_system):
    """With backlash 0 the flank law is k (p + z - e) on both sides: the linear kernel's mesh term.
    The two integrators solve the same equations with different floating-point paths (cached
    per-state inverses vs. one inverse and a rank-8 solve), over 1000 steps with the cutting loads
    and the switching mesh wave. Their difference is rounding, and it grows as n^2: a rounding of the
    force in the drive's rigid rotation is integrated twice (measured: 1.0e-13 after 10 steps,
    3.6e-12 after 100, 1.2e-10 after 1000, i.e. ~eps n^2 / 2 of each DOF's amplitude; the exact
    figure moves with the BLAS build). The bound 10 eps n^2 (2.2e-9 at n = 1000) is rounding's with
    a margin; a wrong mesh term shows at 1e-6 of the amplitude or more."""
    s = default_system
    dt, n = 1e-4, 1000
    F = cutting_force(s.tbm, dt, s.f_static)(0, n + 1)
    lin = integrate(s.M, s.C, s.K, F, dt, n, mesh=s.mesh)
    nl = integrate_nonlinear(s.M, s.C, s.K, F, dt, n, mesh=s.mesh, backlash=0.0)
    amp = np.abs(lin.displacement).max(axis=0)
    err = np.abs(nl.displacement - lin.displacement) / amp
    for steps in (100, n):  # the bound holds along the way, not only at the end
        bound = 10 * np.finfo(float).eps * steps**2
        worst = err[: steps + 1].max(axis=0)
        assert worst.max() < bound, (steps, s.tbm.dofs[int(np.argmax(worst))], worst.max())
    assert nl.events_total == 0
    # the mesh force is the static force plus k times the dynamic deflection, on the drive flank
    assert np.all(nl.contact == 1)
    assert np.all(nl.mesh_force > 0)


# --- a two-mass gear pair: x1, x2 with ground springs, one mesh d = x1 - x2 -----------------------

M2 = np.diag([2.0, 3.0])
K_MESH = 1.0e7
K_GROUND = np.array([2.0e5, 4.0e5])
G2 = np.array([[1.0, -1.0]])
BACKLASH = 20e-6
F_STATIC = np.array([100.0, -100.0])  # presses the drive flank
AMP = 1500.0


def pair(damping: float):
    K = K_MESH * G2.T @ G2 + np.diag(K_GROUND)
    C = damping * (M2 + 1e-4 * K)  # constant (Rayleigh) damping, the same in the reference
    x_s = np.linalg.solve(K, F_STATIC)
    mesh = MeshVariation.rectangular(G2, [K_MESH], frequency_hz=0.0, contact_ratio=1.0, ratio_low_high=1.0,
                                     preload=G2 @ x_s)
    return K, C, x_s, mesh


def drive(t):
    """The excitation about the static load: a 300 Hz force on mass 1 of 15x the static force,
    enough to open the mesh and hit the back flank every period."""
    return np.outer(AMP * np.sin(2 * np.pi * 300.0 * np.asarray(t)), [1.0, 0.0])


def reference_pair(K, C, t_end, damping_free_law=True):
    """DOP853 of the absolute motion, restarted at every flank change (events on d = 0, d = -b);
    in each segment the law is the linear piece the segment starts in."""
    K_lin = K - K_MESH * G2.T @ G2
    minv = np.linalg.inv(M2)

    def piece_of(d, dd):
        if d > 1e-15 or (abs(d) <= 1e-15 and dd > 0):
            return 1
        if d < -BACKLASH - 1e-15 or (abs(d + BACKLASH) <= 1e-15 and dd < 0):
            return -1
        return 0

    def law(d, piece):
        return K_MESH * d if piece == 1 else (K_MESH * (d + BACKLASH) if piece == -1 else 0.0)

    x = np.linalg.solve(K, F_STATIC)
    state = np.concatenate([x, np.zeros(2)])
    t0, events, forces, times = 0.0, [], [], []
    while t0 < t_end:
        d0 = float(G2[0] @ state[:2])
        piece = piece_of(d0, float(G2[0] @ state[2:]))

        def rhs(t, s, piece=piece):
            xx, vv = s[:2], s[2:]
            f = F_STATIC + drive([t])[0] - C @ vv - K_lin @ xx - G2[0] * law(float(G2[0] @ xx), piece)
            return np.concatenate([vv, minv @ f])

        def leave_drive(t, s):
            return G2[0] @ s[:2]

        def leave_back(t, s):
            return G2[0] @ s[:2] + BACKLASH

        for ev in (leave_drive, leave_back):
            ev.terminal = True
        leave_drive.direction = -1 if piece == 1 else 1
        leave_back.direction = 1 if piece == -1 else -1
        evs = [leave_drive] if piece == 1 else [leave_back] if piece == -1 else [leave_drive, leave_back]
        sol = solve_ivp(rhs, (t0, t_end), state, method="DOP853", rtol=1e-10, atol=1e-14, events=evs,
                        dense_output=True, max_step=2e-5)
        tt = np.linspace(t0, sol.t[-1], max(2, int((sol.t[-1] - t0) / 1e-6)))
        dd = G2[0] @ sol.sol(tt)[:2]
        times.append(tt)
        forces.append(np.array([law(d, piece) for d in dd]))
        if sol.status == 1:
            te = min(float(e[0]) for e in sol.t_events if len(e))
            state = sol.sol(te)
            events.append(te)
            t0 = te
        else:
            break
    return np.array(events), np.concatenate(times), np.concatenate(forces)


def test_gear_pair_against_an_event_located_dop853_reference():
    """Peak mesh force within 0.5 % and every flank change within 0.1 ms of the reference (the
    issue's bounds). Newmark's error at dt = 2e-5 s (the 460 Hz mesh mode: omega dt = 0.058) is a
    period error of (omega dt)^2 / 12 = 3e-4 per period; with each contact change located inside
    its step no impact is shifted to a step boundary."""
    K, C, _, mesh = pair(damping=5.0)
    t_end, dt = 0.03, 2e-5
    n = round(t_end / dt)
    t = np.arange(n + 1) * dt
    res = integrate_nonlinear(M2, C, K, drive(t), dt, n, mesh=mesh, backlash=BACKLASH)
    ref_events, _, ref_force = reference_pair(K, C, t_end)
    assert len(ref_events) >= 6  # contact is lost and regained repeatedly, with back-flank impacts
    assert res.events_total == len(ref_events), (res.event_time, ref_events)
    assert np.max(np.abs(res.event_time - ref_events)) < 1e-4
    peak_ref = np.max(np.abs(ref_force))
    peak = max(res.peak_force[0, 0], -res.peak_force[1, 0])
    assert abs(peak - peak_ref) < 5e-3 * peak_ref, (peak, peak_ref)
    assert res.peak_force[1, 0] < 0  # the back flank was hit
    kinds = set(res.events()["kind"])
    assert {"contact loss", "back impact"} <= kinds


def test_energy_is_conserved_over_an_undamped_impact_sequence():
    """No damping, no load, constant mesh stiffness: the average-acceleration rule conserves the
    energy of each linear piece exactly, and the sub-steps end on the flank boundaries (to
    1e-9 of the deflection scale), so the energy over many impacts drifts by less than 1e-6."""
    K = K_MESH * G2.T @ G2 + np.diag(K_GROUND)
    mesh = MeshVariation.rectangular(G2, [K_MESH], frequency_hz=0.0, contact_ratio=1.0, ratio_low_high=1.0,
                                     preload=[0.0])
    dt, n = 2e-5, 2500
    v0 = np.array([0.05, -0.05])  # the gears fly apart through the backlash, hit the back flank, ...
    res = integrate_nonlinear(M2, np.zeros((2, 2)), K, np.zeros((n + 1, 2)), dt, n, mesh=mesh,
                              backlash=BACKLASH, v0=v0)
    assert res.events_total >= 10
    y, v = res.displacement, res.velocity
    d = y @ G2[0]
    v_mesh = np.where(d > 0, 0.5 * K_MESH * d**2, np.where(d < -BACKLASH, 0.5 * K_MESH * (d + BACKLASH)**2, 0.0))
    energy = 0.5 * np.einsum("ti,ij,tj->t", v, M2, v) + 0.5 * (y**2) @ K_GROUND + v_mesh
    assert np.max(np.abs(energy - energy[0])) < 1e-6 * energy[0]


def test_negative_backlash_and_a_failing_newton_are_errors():
    K, C, _, mesh = pair(damping=5.0)
    f = drive(np.arange(101) * 2e-5)
    with pytest.raises(ValueError, match="backlash"):
        integrate_nonlinear(M2, C, K, f, 2e-5, 100, mesh=mesh, backlash=-1e-6)
    # one iteration cannot find a changed flank state: Newton fails, naming the mesh and time
    with pytest.raises(NewtonFailure, match=r"mesh 1 .* t = ") as info:
        integrate_nonlinear(M2, C, K, -30 * f, 2e-5, 100, mesh=mesh, backlash=BACKLASH, newton_iterations=1)
    assert info.value.mesh == 0 and 0 < info.value.time <= 100 * 2e-5
