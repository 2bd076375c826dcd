"""Internal loads: the Newmark kernel's steps/s with every link load recorded at full rate against
the same run without them (issue 10: the links may cost at most 30 % of the steps/s).

System: the default machine (64 DOFs, the time-domain matrices with the motors' speed loops, all 8
gear meshes time-varying), dt = 1e-4 s, a constant force (the kernel alone, no load generation).
Cases, each the best of a few repeats on one core:

* output every step (``output_every = 1``, every link at full rate in the output) with all 65
  named link loads, against the same run without links;
* output every 10th step through the FIR filter (the ``simulate`` default), links filtered as the
  states, against the same run without links.

Run alone: ``python -m benchmarks.bench_links``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import best_of, default_time_domain

DT = 1e-4
STEPS = 60_000
REPEATS = 3


def _setup():
    from tbmdyn.analysis.link_data import link_probe, select_link_loads

    tbm, C, K, x_s, mesh = default_time_domain()
    probe = link_probe(tbm, select_link_loads(tbm, ["*"]), x_s)
    force = np.tile(np.sin(np.arange(64) * 0.1) * 1e3, (STEPS + 1, 1))
    return tbm, C, K, mesh, probe, force


def _best(fn) -> float:
    return best_of(fn, REPEATS)[0]


def run() -> list[dict]:
    from tbmdyn.analysis.newmark import integrate

    tbm, C, K, mesh, probe, force = _setup()
    M = tbm.matrices.M
    rows = []
    for every, filt in ((1, "none"), (10, "fir")):
        def go(links, every=every, filt=filt):
            return integrate(M, C, K, force, DT, STEPS, mesh=mesh, output_every=every, output_filter=filt,
                             links=links)

        go(probe)  # compile
        plain = _best(lambda go=go: go(None))
        with_links = _best(lambda go=go: go(probe))
        a, b = go(None), go(probe)
        assert np.array_equal(a.displacement, b.displacement), "recording links changed the states"
        cost = 100.0 * (1.0 - plain / with_links)
        label = "every step" if every == 1 else "every 10th step, FIR"
        rows += [{"metric": f"steps/s without links ({label})", "value": STEPS / plain, "unit": "steps/s"},
                 {"metric": f"steps/s with {probe.n_links} link loads ({label})", "value": STEPS / with_links,
                  "unit": "steps/s"},
                 {"metric": f"cost of the links ({label})", "value": cost, "unit": "% of steps/s",
                  "note": "target <= 30 %"}]
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table({"bench_links": run()})
