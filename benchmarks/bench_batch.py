"""Batched Newmark: model-steps/s of ``integrate_batch`` against the single-model ``integrate``.

Systems: the default machine (``tbmdyn.api.build(load_machine())``, 64 DOFs, the time-domain
matrices with the motors' speed loops) with its shaft stiffness ``drive.motor_shaft_stiffness``
scaled by 0.6 .. 1.4 (B variants), all 8 gear meshes time-varying (rectangular wave, each
variant's own static preload), dt = 1e-4 s, output every 10th step, one shared force block.
Measured in this one process, on one core, best of a few repeats:

* kernel: ``integrate_batch`` of B = 1, 4, 8 systems (and B = 8 with ``loop="steps"``) against B
  separate ``integrate`` calls on the same matrices (model-steps/s = B x steps / wall time);
* end to end: ``simulate_models`` of B = 4, 8 machines against B ``simulate_model`` calls (the
  batch also generates the cutting loads once instead of B times).

Every batched result is checked bitwise against the separate runs. Run alone:
``python -m benchmarks.bench_batch``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import best_of, default_mesh

DT = 1e-4
OUTPUT_EVERY = 10
STEPS = 60_000
REPEATS = 3
SIM_DURATION = 2.0
SCALES = (1.0, 0.6, 1.4, 0.8, 1.2, 0.7, 1.3, 0.9)


def _machines(count: int):
    from tbmdyn.api import build, load_machine
    from tbmdyn.studies.sweep import case_machine

    base = load_machine()
    k = base.drive.motor_shaft_stiffness
    return [build(case_machine(base, [f"drive.motor_shaft_stiffness={k * s!r}"])) for s in SCALES[:count]]


def _system(tbm):
    from tbmdyn.analysis import newmark as nm
    from tbmdyn.analysis.response import speed_loop_matrices

    C, K = speed_loop_matrices(tbm)
    x_s = np.linalg.lstsq(K, np.full(K.shape[0], 1e3), rcond=None)[0]
    return nm.BatchSystem(tbm.matrices.M, C, K, default_mesh(tbm, x_s))


def _best(fn, repeats: int = REPEATS):
    return best_of(fn, repeats)


def _same(a, b) -> bool:
    return all(np.array_equal(x.displacement, y.displacement) and np.array_equal(x.velocity, y.velocity)
               for x, y in zip(a, b, strict=True))


def run() -> list[dict]:
    from tbmdyn.analysis import newmark as nm
    from tbmdyn.analysis.response import simulate_model, simulate_models

    tbms = _machines(8)
    systems = [_system(t) for t in tbms]
    n = systems[0].M.shape[0]
    rng = np.random.default_rng(7)
    block = np.ascontiguousarray(np.sin(2 * np.pi * 0.93 * np.arange(STEPS + 1) * DT)[:, None]
                                 * rng.normal(size=n) * 1e4)

    def force(i0: int, i1: int) -> np.ndarray:
        return block[i0:i1]

    def singles(count: int) -> list:
        return [nm.integrate(s.M, s.C, s.K_base, force, DT, STEPS, mesh=s.mesh, output_every=OUTPUT_EVERY)
                for s in systems[:count]]

    def batch(count: int, loop: str = "systems") -> list:
        return nm.integrate_batch(systems[:count], force, DT, STEPS, output_every=OUTPUT_EVERY, loop=loop)

    singles(1)
    batch(2)  # numba kernels loaded (or compiled) before timing
    t_single, ref = _best(lambda: singles(8))
    single_rate = 8 * STEPS / t_single
    rows = [{"metric": "integrate, 8 separate calls", "value": single_rate, "unit": "model-steps/s",
             "note": f"64 DOF, 8 time-varying meshes, dt {DT:g} s, {STEPS} steps each, output every "
                     f"{OUTPUT_EVERY}; shaft stiffness x {', '.join(f'{s:g}' for s in SCALES)}"}]
    for count, loop in ((1, "systems"), (4, "systems"), (8, "systems"), (8, "steps")):
        t_batch, res = _best(lambda count=count, loop=loop: batch(count, loop))
        rate = count * STEPS / t_batch
        rows.append({"metric": f"integrate_batch B={count}" + (", loop=steps" if loop == "steps" else ""),
                     "value": rate, "unit": "model-steps/s",
                     "note": f"{rate / single_rate:.2f}x the separate calls; bitwise equal: "
                             f"{_same(res, ref[:count])}"})

    sim = {"duration": SIM_DURATION, "dt": DT, "output_every": OUTPUT_EVERY}
    simulate_models(tbms[:2], duration=0.01, dt=DT)  # warm-up
    for count in (4, 8):
        t_sep, ref_sim = _best(lambda count=count: [simulate_model(t, **sim) for t in tbms[:count]], 2)
        t_bat, res_sim = _best(lambda count=count: simulate_models(tbms[:count], **sim), 2)
        steps = count * round(SIM_DURATION / DT)
        rows.append({"metric": f"{count} x simulate_model", "value": steps / t_sep, "unit": "model-steps/s",
                     "note": f"{SIM_DURATION:g} s of machine time each, loads generated {count} times"})
        rows.append({"metric": f"simulate_models B={count}", "value": steps / t_bat, "unit": "model-steps/s",
                     "note": f"{t_sep / t_bat:.2f}x the separate calls (loads generated once); bitwise equal: "
                             f"{_same(res_sim, ref_sim)}"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
