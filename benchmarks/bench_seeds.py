"""Many seeds of one machine in one product: model-steps/s of ``integrate_seeds`` for B = 1, 8, 64
realisations against the single-system kernel ``integrate`` in this one process, on one core.

System: the default machine (``tbmdyn.api.build(load_machine())``, 64 DOFs, the time-domain
matrices with the motors' speed loops, dense modal damping), all 8 gear meshes time-varying,
dt = 1e-4 s, output every 10th step, the full-rate statistics and the switching correction on (as
``bench_batch``). Each realisation has its own force (a seeded random spatial pattern on a common
waveform plus seeded noise). The bound is the single kernel: 64 separate ``integrate`` runs of
the same realisations (steps/s); each ``integrate_seeds`` row gives its model-steps/s (B x steps /
CPU seconds of this process: the machine is shared, and every kernel here is single-threaded, so
CPU time is what one core gives it), its ratio to that bound and its share of the issue's 2e6
model-steps/s. The repeats are interleaved (the bound and every variant once per round, the best
of each kept), so a change of the machine's load hits them alike. The exact
product is checked bitwise against the separate runs (displacements and statistics); the BLAS
product's largest difference from them, relative to the record's largest value, is in its note.
One core: the kernels are serial numba code (no ``parallel``), the BLAS is held to one thread
(``threadpool_limits(1)``, and ``integrate_seeds`` itself holds it to one for the BLAS product).
End to end: ``tbmdyn.simulate(machine, seeds=8)`` of 1 s of machine time against 8
``tbmdyn.simulate`` calls (the loads are generated seed by seed either way). Run alone:
``python -m benchmarks.bench_seeds``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.common import best_of

DT = 1e-4
OUTPUT_EVERY = 10
STEPS = 4000
REPEATS = 4
COUNTS = (1, 8, 64)
SIM_SEEDS = 8
SIM_DURATION = 1.0
TARGET_STEPS_PER_S = 2e6


def _system():
    from benchmarks.bench_batch import _machines, _system

    return _system(_machines(1)[0])


def _cpu_seconds(fn: Callable[[], Any]) -> tuple[float, Any]:
    """CPU seconds (user + system, this process) of one call of ``fn`` and its result."""
    t = time.process_time()
    out = fn()
    return time.process_time() - t, out


def _worst_relative(res, refs) -> float:
    return max(float(np.abs(r.displacement - q.displacement).max() / np.abs(q.displacement).max())
               for r, q in zip(res, refs, strict=True))


def _bitwise(res, refs) -> bool:
    return all(np.array_equal(r.displacement, q.displacement) and np.array_equal(r.velocity, q.velocity)
               and np.array_equal(r.block_stats.sumsq, q.block_stats.sumsq)
               and np.array_equal(r.block_stats.max, q.block_stats.max) for r, q in zip(res, refs, strict=True))


def _kernel_rows() -> list[dict]:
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

    separate(1)
    seeds(2, "exact")
    seeds(COUNTS[-1], "exact")  # the column kernel (from 48 realisations)
    seeds(2, "blas")  # kernels loaded (or compiled) before timing
    variants = [(count, product) for count in COUNTS for product in ("exact", "blas")]
    best = dict.fromkeys([None, *variants], math.inf)
    results: dict = {}
    for _ in range(REPEATS):  # interleaved rounds: the bound and every variant once per round
        t, refs = _cpu_seconds(lambda: separate(max(COUNTS)))
        best[None] = min(best[None], t)
        for count, product in variants:
            t, results[count, product] = _cpu_seconds(lambda c=count, p=product: seeds(c, p))
            best[count, product] = min(best[count, product], t)
    single = max(COUNTS) * STEPS / best[None]
    rows = [{"metric": "integrate (single kernel)", "value": single, "unit": "steps/s",
             "note": f"{max(COUNTS)} separate runs of {STEPS} steps, CPU time: the bound of the ratios below"}]
    for count, product in variants:
        rate = count * STEPS / best[count, product]
        res = results[count, product]
        check = (f"bitwise equal: {_bitwise(res, refs[:count])}" if product == "exact" else
                 f"largest difference {_worst_relative(res, refs[:count]):.1e} of the record's maximum")
        rows.append({"metric": f"integrate_seeds B={count} {product}", "value": rate, "unit": "model-steps/s",
                     "note": f"{rate / single:.2f}x the single kernel, {rate / TARGET_STEPS_PER_S:.2f} of the "
                             f"target {TARGET_STEPS_PER_S:.0e} (CPU time); {check}"})
    return rows


def _product_ceiling_row() -> dict:
    """The model-steps/s that a step's two dense products alone allow (``U @ C`` and
    ``FH @ Kinv``, each ``(B, n) @ (n, n)``, one BLAS thread, B = the largest count): the ceiling of
    any formulation that keeps them, whatever the rest of the step costs. Measured here, with the
    products of the default machine's size, so the target can be read against it."""
    s = _system()
    n = s.M.shape[0]
    count = max(COUNTS)
    rng = np.random.default_rng(3)
    lhs, rhs, out = rng.normal(size=(count, n)), rng.normal(size=(n, n)), np.empty((count, n))
    reps = 4 * STEPS

    def products() -> None:
        for _ in range(reps):
            np.dot(lhs, rhs, out)
            np.dot(lhs, rhs, out)

    best = min(_cpu_seconds(products)[0] for _ in range(REPEATS))
    rate = count * reps / best
    flops = 2 * 2 * n * n * count * reps / best
    return {"metric": f"ceiling: the two products of a step alone, B={count}", "value": rate,
            "unit": "model-steps/s", "note": f"{flops / 1e9:.1f} GFLOP/s of np.dot ({count}x{n} @ {n}x{n}, CPU "
                                              f"time); the target is {TARGET_STEPS_PER_S / rate:.2f} of it"}


def _simulate_rows() -> list[dict]:
    import tbmdyn

    machine = tbmdyn.load_machine()
    tbmdyn.simulate(machine, duration=0.01, seeds=2)
    t_sep, refs = best_of(lambda: [tbmdyn.simulate(machine, duration=SIM_DURATION, seed=s)
                                   for s in range(SIM_SEEDS)], 1)
    t_ens, ens = best_of(lambda: tbmdyn.simulate(machine, duration=SIM_DURATION, seed=0, seeds=SIM_SEEDS), 1)
    steps = SIM_SEEDS * round(SIM_DURATION / machine.solver.dt)
    same = all(np.array_equal(r.displacement, q.displacement) for r, q in zip(ens, refs, strict=True))
    return [{"metric": f"{SIM_SEEDS} x simulate", "value": steps / t_sep, "unit": "model-steps/s",
             "note": f"{SIM_DURATION:g} s of machine time each"},
            {"metric": f"simulate seeds={SIM_SEEDS}", "value": steps / t_ens, "unit": "model-steps/s",
             "note": f"{t_sep / t_ens:.2f}x the separate calls; bitwise equal: {same}"}]


def run() -> list[dict]:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return [*_kernel_rows(), _product_ceiling_row(), *_simulate_rows()]


if __name__ == "__main__":
    for row in run():
        print(row)
