"""Load generation throughput (docs/model.md §8): cutter loads for a 60 s run at dt = 1e-4.

The time integration calls ``CutterLoads.body_loads`` in chunks of 65 536 times; this times the
same pattern (6e5 steps) for the default machine and layout (52 cutters, soft-over-hard face,
fluctuation on) and for a denser 70-cutter layout, after a warm-up call (numba compilation is
reported separately; it is cached on disk after the first run).
"""

from __future__ import annotations

import time

import numpy as np

from tbmdyn.excitation import CutterLayout, CutterLoads, default_layout
from tbmdyn.machine.schema import Machine

STEPS = 600_000
DT = 1e-4
CHUNK = 65_536


def _dense_layout(n: int) -> CutterLayout:
    base = default_layout()
    radius = np.linspace(base.radius.min(), base.radius.max(), n)
    phase = np.mod(np.arange(n) * 2.399963, 2 * np.pi)  # golden-angle phasing
    tilt = np.where(radius > base.radius[base.kind == "gauge"].min(), 0.5, 0.0)
    kind = np.where(tilt > 0, "gauge", "face").astype(object)
    return CutterLayout(radius, phase, tilt, kind, np.zeros(n, dtype=int))


def _time_run(loads: CutterLoads) -> float:
    t = np.arange(STEPS) * DT
    loads.fluctuation._reset()  # the generator as a fresh run sees it
    start = time.perf_counter()
    for i in range(0, STEPS, CHUNK):
        loads.body_loads(t[i:i + CHUNK])
    return time.perf_counter() - start


def run() -> list[dict]:
    start = time.perf_counter()
    loads = CutterLoads(Machine())
    loads.body_loads(np.zeros(4))
    warm = time.perf_counter() - start
    rows = [{"metric": "first call (build + numba compile/cache load)", "value": warm, "unit": "s"}]
    for label, lay in (("default layout", None), ("70 cutters", _dense_layout(70))):
        gen = loads if lay is None else CutterLoads(Machine(), lay)
        n = len(gen.layout)
        best = min(_time_run(gen) for _ in range(3))
        rows.append({"metric": f"{label}: {STEPS:.0e} steps", "value": best, "unit": "s",
                     "note": f"{n} cutters, chunks of {CHUNK}, best of 3"})
        rows.append({"metric": f"{label}: cutter-steps per second", "value": STEPS * n / best,
                     "unit": "1/s", "note": f"{STEPS / best:.3g} time steps/s"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(f"{row['metric']:<50} {row['value']:.4g} {row['unit']}  {row.get('note', '')}")
