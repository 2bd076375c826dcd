"""Nonlinear Newmark (gear backlash) speed on the default machine, against the linear kernel.

1. Steady boring with backlash active: the default machine's 1 mm backlash, the cutting loads;
   contact is never lost, so every step is one Newton solve on the 8 mesh coordinates (target
   >= 3e5 steps/s).
2. Repeated contact loss: the same machine with a 40 Hz torque of 1.5 x the mean motor torque on
   every pinion, which opens each mesh and hits both flanks every period; every flank change is
   located inside its step by sub-steps with their own K_hat (target >= 1e5 steps/s).

3. The roller main bearing (``ring.bearing_model = "roller"``, docs/model.md §5): steady boring
   with the backlash active and the roller law on the bearing's five coordinates, Newton on
   8 + 5 coordinates (:mod:`tbmdyn.analysis.nonlinear.bearing_kernel`), against the linear kernel
   and the backlash-only path on the same system (the roller geometry's linearized bearing).

The default machine is classically damped, so both run in its modal coordinates
(:mod:`tbmdyn.analysis.nonlinear.modal_kernel`: O(n m) per step, a sub-step without a
factorization). The targets are for an idle core; the ratio to the linear kernel measured in the
same run is the figure that survives a loaded machine.

The loads are computed before the clock starts; best of three runs in this one process, one core.
Run alone: ``python -m benchmarks.bench_nonlinear``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import best_of

DT = 1e-4
STEPS = 20000
TARGET_STEADY = 3e5
TARGET_CONTACT_LOSS = 1e5


def _setup():
    import tbmdyn
    from tbmdyn.analysis.forcing import generalized_load
    from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem, cutting_force
    from tbmdyn.excitation.loads import make_loads
    from tbmdyn.model.labels import dof_label, motor_dofs

    tbm = tbmdyn.build(tbmdyn.load_machine())
    mean = generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0]
    system = TimeDomainSystem.build(tbm, mean)
    F = cutting_force(tbm, DT, system.f_static)(0, STEPS + 1)
    rattle = F.copy()
    t = np.arange(STEPS + 1) * DT
    pinions = [tbm.dofs.index(dof_label(f"pinion{j + 1}", "rz")) for j in range(len(motor_dofs(tbm.dofs)))]
    rattle[:, pinions] += 1.5 * system.control.mean_torque * np.sin(2 * np.pi * 40.0 * t)[:, None]
    return system, F, rattle, tbm.machine.drive.backlash


def _setup_roller():
    import tbmdyn
    from tbmdyn.analysis.forcing import generalized_load
    from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem, cutting_force
    from tbmdyn.excitation.loads import make_loads

    tbm = tbmdyn.build(tbmdyn.load_machine(overrides=["ring.bearing_model=roller"]))
    system = TimeDomainSystem.build(tbm, generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0])
    return system, cutting_force(tbm, DT, system.f_static)(0, STEPS + 1)


def _best(fn, repeats=3):
    return best_of(fn, repeats)


def run() -> list[dict]:
    from tbmdyn.analysis.newmark import integrate
    from tbmdyn.analysis.nonlinear import integrate_nonlinear

    s, F, rattle, b = _setup()

    def nonlinear(force):
        return lambda: integrate_nonlinear(s.M, s.C, s.K, force, DT, STEPS, mesh=s.mesh, backlash=b,
                                           output_every=10)

    integrate_nonlinear(s.M, s.C, s.K, F[:101], DT, 100, mesh=s.mesh, backlash=b)  # compile
    t_lin, _ = _best(lambda: integrate(s.M, s.C, s.K, F, DT, STEPS, mesh=s.mesh, output_every=10))
    t_steady, steady = _best(nonlinear(F))
    t_loss, loss = _best(nonlinear(rattle))
    r, Fr = _setup_roller()

    def roller(bearing):
        return lambda: integrate_nonlinear(r.M, r.C, r.K, Fr, DT, STEPS, mesh=r.mesh, backlash=b, output_every=10,
                                           bearing=bearing)

    roller(r.bearing)()  # compile (cached after the first run)
    t_rlin, _ = _best(lambda: integrate(r.M, r.C, r.K, Fr, DT, STEPS, mesh=r.mesh, output_every=10))
    t_rbl, _ = _best(roller(None))
    t_roller, _ = _best(roller(r.bearing))
    return [
        {"metric": "linear kernel, same system", "value": STEPS / t_lin, "unit": "steps/s"},
        {"metric": "steady boring, backlash active", "value": STEPS / t_steady, "unit": "steps/s",
         "note": f"target >= {TARGET_STEADY:.0e}; {steady.events_total} flank changes; "
                 f"{t_lin / t_steady:.2f} x the linear kernel"},
        {"metric": "repeated contact loss", "value": STEPS / t_loss, "unit": "steps/s",
         "note": f"target >= {TARGET_CONTACT_LOSS:.0e}; {loss.events_total} located flank changes in "
                 f"{STEPS} steps ({loss.events_total / (STEPS * DT):.0f} per s); "
                 f"{t_lin / t_loss:.2f} x the linear kernel"},
        {"metric": "roller bearing, steady boring", "value": STEPS / t_roller, "unit": "steps/s",
         "note": f"{t_rlin / t_roller:.3f} x the linear kernel ({STEPS / t_rlin:.3g} steps/s), "
                 f"{t_rbl / t_roller:.3f} x the backlash-only path ({STEPS / t_rbl:.3g} steps/s), same system"},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
