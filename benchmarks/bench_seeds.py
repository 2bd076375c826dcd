"""Many seeds of one machine in one product: model-steps/s of ``integrate_seeds`` against B separate
``integrate`` runs of the same realisations, in this one process, on one core (BLAS limited to one
thread).

System: the default machine (``tbmdyn.api.build(load_machine())``, 64 DOFs, the time-domain
matrices with the motors' speed loops, dense damping), all 8 gear meshes time-varying, dt = 1e-4 s,
output every 10th step, the full-rate statistics and the switching correction on (as
``bench_batch``). Each realisation has its own force (a seeded random spatial pattern on a common
waveform plus seeded noise). For B = 1, 8, 64: ``integrate_seeds`` with the exact product
(bitwise the separate runs: checked) and with the BLAS-3 product (its largest difference from
the separate runs, relative to the record's largest value, in the note), against the B separate
runs measured in the same process: the ratio is the figure, the bound it is measured against is
the separate kernel. End to end: ``tbmdyn.simulate(machine, seeds=8)`` of 1 s of machine time
against 8 ``tbmdyn.simulate`` calls (the loads are generated seed by seed either way). Run alone:
``python -m benchmarks.bench_seeds``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import best_of

DT = 1e-4
OUTPUT_EVERY = 10
STEPS = 4000
REPEATS = 3
COUNTS = (1, 8, 64)
SIM_SEEDS = 8
SIM_DURATION = 1.0
TARGET_STEPS_PER_S = 2e6


def _system():
    from benchmarks.bench_batch import _machines, _system

    return _system(_machines(1)[0])


def _best(fn, repeats: int = REPEATS):
    return best_of(fn, repeats)


def _worst_relative(res, refs) -> float:
    return max(float(np.abs(r.displacement - q.displacement).max() / np.abs(q.displacement).max())
               for r, q in zip(res, refs, strict=True))


def run() -> list[dict]:
    from threadpoolctl import threadpool_limits

    from tbmdyn.analysis import newmark as nm

    s = _system()
    n = s.M.shape[0]
    rng = np.random.default_rng(15)
    wave = np.sin(2 * np.pi * 0.93 * np.arange(STEPS + 1) * DT)[:, None]
    forces = np.ascontiguousarray(1e4 * (wave[None] * rng.normal(size=(max(COUNTS), 1, n))
                                         + 0.1 * rng.normal(size=(max(COUNTS), STEPS + 1, n))))

    def separate(count: int) -> list:
        return [nm.integrate(s.M, s.C, s.K_base, forces[b], DT, STEPS, mesh=s.mesh, output_every=OUTPUT_EVERY)
                for b in range(count)]

    def seeds(count: int, product: str) -> list:
        return nm.integrate_seeds(s.M, s.C, s.K_base, forces[:count], DT, STEPS, count=count, mesh=s.mesh,
                                  output_every=OUTPUT_EVERY, product=product)

    rows = []
    with threadpool_limits(1):
        separate(1)
        seeds(2, "exact")
        seeds(2, "blas")  # kernels loaded (or compiled) before timing
        for count in COUNTS:
            t_sep, refs = _best(lambda c=count: separate(c))
            steps = count * STEPS
            rows.append({"metric": f"{count} x integrate", "value": steps / t_sep, "unit": "model-steps/s",
                         "note": "separate runs: the bound of the ratios below"})
            for product in ("exact", "blas"):
                t, res = _best(lambda c=count, p=product: seeds(c, p))
                if product == "exact":
                    same = all(np.array_equal(r.displacement, q.displacement) for r, q in zip(res, refs, strict=True))
                    check = f"bitwise equal: {same}"
                else:
                    check = f"largest difference {_worst_relative(res, refs):.1e} of the record's maximum"
                note = f"{t_sep / t:.2f}x the separate runs; {check}"
                if count == max(COUNTS):
                    note += f"; target {TARGET_STEPS_PER_S:.0e} (quiet machine)"
                rows.append({"metric": f"integrate_seeds B={count} {product}", "value": steps / t,
                             "unit": "model-steps/s", "note": note})
        import tbmdyn

        machine = tbmdyn.load_machine()
        tbmdyn.simulate(machine, duration=0.01, seeds=2)
        t_sep, refs = _best(lambda: [tbmdyn.simulate(machine, duration=SIM_DURATION, seed=s)
                                     for s in range(SIM_SEEDS)], 1)
        t_ens, ens = _best(lambda: tbmdyn.simulate(machine, duration=SIM_DURATION, seed=0, seeds=SIM_SEEDS), 1)
        steps = SIM_SEEDS * round(SIM_DURATION / machine.solver.dt)
        same = all(np.array_equal(r.displacement, q.displacement) for r, q in zip(ens, refs, strict=True))
        rows.append({"metric": f"{SIM_SEEDS} x simulate", "value": steps / t_sep, "unit": "model-steps/s",
                     "note": f"{SIM_DURATION:g} s of machine time each"})
        rows.append({"metric": f"simulate seeds={SIM_SEEDS}", "value": steps / t_ens, "unit": "model-steps/s",
                     "note": f"{t_sep / t_ens:.2f}x the separate calls; bitwise equal: {same}"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
