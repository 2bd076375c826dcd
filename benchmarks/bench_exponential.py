"""Exponential scheme speed: its kernel's steps/s against the Newmark kernel's in the same run.

System: the default machine (64 DOFs, the time-domain matrices with the motors' speed loops, all 8
gear meshes time-varying with the static preload), dt = 1e-4 s, a constant force (the kernels
alone, no load generation), output every 10th step without filter. Each figure is the best of a
few repeats on one core; the per-state cache (Taylor series and squarings, about 12 states) is
built once per run and timed apart.

Bound: a step without a switch is one dense product with the ``(4n, 2n)`` propagator block, eight
times the ``n x n`` product of a Newmark step; the split steps (2 per mesh per mesh period, ~2.6 %
of the steps at 1e-4 s) cost a few such products each. The exponential kernel should therefore
reach at least 1/12 of the Newmark kernel's steps/s (ratio to that bound >= 1).

Run alone: ``python -m benchmarks.bench_exponential``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import best_of, default_time_domain

DT = 1e-4
STEPS = 40_000
REPEATS = 3
BOUND_FRACTION = 1.0 / 12.0


def _setup():
    tbm, C, K, _, mesh = default_time_domain()
    force = np.tile(np.sin(np.arange(64) * 0.1) * 1e3, (STEPS + 1, 1))
    return tbm.matrices.M, C, K, mesh, force


def _best(fn) -> float:
    return best_of(fn, REPEATS)[0]


def run() -> list[dict]:
    from tbmdyn.analysis.newmark import integrate

    M, C, K, mesh, force = _setup()

    def go(scheme: str, steps: int = STEPS):
        return integrate(M, C, K, force[: steps + 1], DT, steps, mesh=mesh, output_every=10, scheme=scheme)

    go("newmark")  # compile
    go("exponential")
    setup_exp = _best(lambda: go("exponential", 1))
    setup_nm = _best(lambda: go("newmark", 1))
    t_nm = _best(lambda: go("newmark")) - setup_nm
    t_exp = _best(lambda: go("exponential")) - setup_exp
    rate_nm, rate_exp = STEPS / t_nm, STEPS / t_exp
    ratio = rate_exp / rate_nm
    note = "machine shared with other jobs: compare the ratios, not the raw figures"
    return [
        {"metric": "newmark kernel", "value": rate_nm, "unit": "steps/s", "note": f"best of {REPEATS} x {STEPS} steps"},
        {"metric": "exponential kernel", "value": rate_exp, "unit": "steps/s",
         "note": f"best of {REPEATS} x {STEPS} steps, cache build excluded"},
        {"metric": "exponential cache build", "value": setup_exp, "unit": "s",
         "note": "all contact states, once per run"},
        {"metric": "exponential / newmark", "value": ratio, "unit": "x", "note": note},
        {"metric": "ratio to bound (>= 1)", "value": ratio / BOUND_FRACTION, "unit": "x",
         "note": f"bound: {BOUND_FRACTION:.3g} of the Newmark steps/s"},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
