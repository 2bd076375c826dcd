"""`tbmdyn simulate` close to its kernel (issue 15): what it loads and the shortcuts it takes.

The command must not load the libraries only other commands need (pandas, xarray, dask and
distributed, pint, plotly, matplotlib): checked in a fresh process running the real entry point,
with a positive control (the kernels it must load are seen). The shortcuts must not change a
number: the force rows made in one pass equal the numpy composition they replace bitwise, and
the FIR filter run in a worker thread beside the kernel gives the rows of filtering in line
(any chunking) and passes a failure of the worker on instead of hanging.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tbmdyn import api
from tbmdyn.analysis.forcing import generalized_load, generalized_rows
from tbmdyn.analysis.newmark import decimate, integrate
from tbmdyn.excitation.loads import make_loads

NOT_LOADED = ("pandas", "xarray", "dask", "distributed", "pint", "plotly", "matplotlib")

PROBE = """
import atexit, json, runpy, sys
# an exit function: the command ends the process after its exit functions, without the teardown
atexit.register(lambda: print(json.dumps({"modules": sorted(sys.modules)}), flush=True))
sys.argv = ["tbmdyn", "simulate", "-o", sys.argv[1], "--duration", "0.05", "--summary-json", sys.argv[2]]
runpy.run_module("tbmdyn", run_name="__main__")
"""


def test_simulate_does_not_load_the_other_commands_libraries(tmp_path):
    proc = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path / "run.nc"), str(tmp_path / "s.json")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    modules = set(doc["modules"])
    loaded = sorted(m for m in modules if m.split(".")[0] in NOT_LOADED)
    assert not loaded, loaded
    # the probe sees what the command did load: the kernels, the file writer, the summary
    assert {"numba", "tbmdyn.analysis.newmark.kernels", "h5netcdf"} <= modules
    rows = json.loads((tmp_path / "s.json").read_text())["rows"]
    assert {(r["body"], r["component"]) for r in rows} >= {("center", "z"), ("pinion1", "radial")}


def test_force_rows_in_one_pass_equal_the_numpy_composition():
    tbm = api.build(api.load_machine())
    loads = make_loads(tbm.machine).body_loads(np.arange(300) * 1e-4)
    rng = np.random.default_rng(3)
    add, sub = rng.normal(size=len(tbm.dofs)) * 1e5, rng.normal(size=len(tbm.dofs)) * 1e5
    add[::5] = 0.0  # DOFs without a constant term, and -0.0 (its sign must come out as before)
    add[1::7] = -0.0
    want = generalized_load(tbm, loads)
    want += add
    want -= sub
    got = generalized_rows(tbm, loads, add, sub)
    assert got.shape == want.shape
    np.testing.assert_array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))


def _system(n: int = 4):
    rng = np.random.default_rng(11)
    M = np.diag(rng.uniform(1, 2, n))
    A = rng.normal(size=(n, n))
    K = 1e6 * (A @ A.T / n + np.eye(n))
    return M, 1e-4 * K, K, rng.normal(size=(9001, n))


def test_filtered_rows_are_those_of_filtering_in_line():
    """Reference: the kernel's every step (no filter) filtered afterwards by the same taps in one
    pass of :class:`FirDecimator`; the run filters block by block in the worker thread."""
    M, C, K, F = _system()
    every = 10  # two stages (5, then 2), several full-rate blocks of FILTER_BLOCK_STEPS
    run = integrate(M, C, K, F, 1e-4, 9000, output_every=every, output_filter="fir", chunk_steps=2500,
                    store_acceleration=True)
    raw = integrate(M, C, K, F, 1e-4, 9000, store_acceleration=True)
    for name in ("displacement", "velocity", "acceleration"):
        out = np.empty_like(getattr(run, name))
        dec = decimate.FirDecimator(decimate.design(every), 9000, out)
        dec.push(getattr(raw, name))
        dec.finish()
        # the steps do not depend on the output settings or the chunking, and a row is the same
        # sum in the same order however the steps reach the filter: equal bit for bit
        np.testing.assert_array_equal(getattr(run, name), out)


def test_a_failing_filter_worker_fails_the_run(monkeypatch):
    M, C, K, F = _system()
    calls = {"n": 0}
    push = decimate.FirDecimator.push

    def failing(self, rows):
        calls["n"] += 1
        if calls["n"] > 4:
            raise RuntimeError("filter failed")
        return push(self, rows)

    monkeypatch.setattr(decimate.FirDecimator, "push", failing)
    with pytest.raises(RuntimeError, match="filter failed"):
        integrate(M, C, K, F, 1e-4, 9000, output_every=10, output_filter="fir")
