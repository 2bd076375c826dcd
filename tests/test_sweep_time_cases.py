"""Time sweeps close to the kernel: what a worker shares between cases, and that it changes no number.

* full-rate metrics (a DOF's statistics over every step) do not depend on the output filter, so a
  sweep that needs only them integrates without it;
* a case with the base's bodies, links and damping (another speed) runs on the base's model,
  which equals the case's own build array for array; a case that changes a stiffness gets its
  own model;
* a sweep's values equal separate :func:`tbmdyn.api.simulate` runs of each case with the
  machine's own decimation, measured from the documented ``summary()`` table, bitwise;
* the process pool sends chunks of cases and stores each chunk in one write.
"""

from __future__ import annotations

import fnmatch

import numpy as np
import pytest

import tbmdyn.studies as sw
from tbmdyn import api
from tbmdyn.machine.loader import load_machine, machine_data
from tbmdyn.model.labels import radial_dofs
from tbmdyn.studies import Execution, RunSettings
from tbmdyn.studies import cases as sc
from tbmdyn.studies import store as st
from tbmdyn.studies.case_models import case_models
from tbmdyn.studies.evaluate import CHUNK_MODAL, SEED_BATCH, chunk_size, task_chunks
from tbmdyn.studies.metrics import cf_name, full_rate_only, parse_metrics

DURATION = 0.3
TRANSIENT = 0.1
FULL_RATE = ["rms:center.z", "p2p:split*.z", "max:pinion*.h", "mean:center.rz", "radial-rms:center",
             "summary:ring.x:rms"]


@pytest.fixture(scope="module")
def base():
    return load_machine()


def test_full_rate_only_names_the_metrics_that_read_no_samples():
    assert full_rate_only(parse_metrics([*FULL_RATE, "freq:3"]))
    for sampled in ("radial-p2p:center", "rms:motor1.rz-pinion1.rz", "summary:ring.radial:rms", "summary:ring.*:rms",
                    "rms:link:mesh*", "kv:mesh*"):
        assert not full_rate_only(parse_metrics([*FULL_RATE, sampled])), sampled


def test_full_rate_statistics_do_not_depend_on_the_output_filter(base):
    """The property the sweep relies on: the kernel's full-rate statistics, hence ``summary()``,
    are the same bit for bit with the FIR filter and with plain thinning (the statistics are
    accumulated over every step before any output row is made)."""
    assert base.solver.output_filter == "fir" and base.solver.output_every > 1
    thinned = base.model_copy(update={"solver": base.solver.model_copy(update={"output_filter": "none"})})
    a = api.simulate(base, duration=DURATION, seed=3).summary(transient=TRANSIENT)
    b = api.simulate(thinned, duration=DURATION, seed=3).summary(transient=TRANSIENT)
    assert a.equals(b)
    sampled_a = api.simulate(base, duration=DURATION, seed=3).displacement
    sampled_b = api.simulate(thinned, duration=DURATION, seed=3).displacement
    assert not np.array_equal(sampled_a, sampled_b)  # the samples do differ: the filter did run


def test_a_case_of_another_speed_runs_on_the_base_model_and_a_stiffness_case_on_its_own(base):
    models = case_models(machine_data(base), full_rate=True)
    built = models.built
    speed = models.machine(machine_data(base), ["operation.speed_rpm=5.5"], 11)
    tbm = models.model(speed)
    own = api.build(sc.case_machine(base, ["operation.speed_rpm=5.5"]))
    for name in ("M", "C", "K", "G", "k"):
        np.testing.assert_array_equal(getattr(tbm.matrices, name), getattr(own.matrices, name))
    assert tbm.derived == own.derived and tbm.machine.operation.speed_rpm == 5.5 and tbm.machine.loads.seed == 11
    assert tbm.machine.solver.output_filter == "none"  # full-rate metrics: no filter
    again = models.model(models.machine(machine_data(base), ["operation.speed_rpm=6.0"]))
    assert again.matrices is tbm.matrices and models.built <= built + 1  # the base's model, built once
    k = base.drive.motor_shaft_stiffness
    stiff = models.model(models.machine(machine_data(base), [f"drive.motor_shaft_stiffness={2 * k!r}"]))
    assert stiff.matrices is not tbm.matrices and not np.array_equal(stiff.matrices.K, tbm.matrices.K)
    np.testing.assert_array_equal(
        stiff.matrices.K, api.build(sc.case_machine(base, [f"drive.motor_shaft_stiffness={2 * k!r}"])).matrices.K)


def _reference(machine, metric: str, transient: float) -> float:
    """A full-rate metric of one ``api.simulate`` run with the machine's own decimation (FIR), from
    its documented ``summary()`` table: written here, not the sweep's code."""
    res = api.simulate(machine, duration=DURATION)
    table = res.summary(transient=transient)
    head, _, target = metric.partition(":")
    if head == "radial-rms":
        return float(np.sqrt(sum(float(table.loc[d, "rms"]) ** 2 for d in radial_dofs(target, res.dofs))))
    if head == "summary":
        label, column = target.rsplit(":", 1)
        return float(table.loc[label, column])
    column = {"max": "max_abs"}.get(head, head)
    rows = [d for d in res.dofs if fnmatch.fnmatchcase(d, target)]
    return max(float(table.loc[d, column]) for d in rows)


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_sweep_over_a_stiffness_and_a_speed_equals_separate_simulate_runs(base, tmp_path, jobs):
    """Six cases: three motor-shaft stiffnesses (each its own model) x two speeds (other loads);
    in one process the stiffnesses of a speed share a run, in two processes chunks of cases. The
    values equal a separate ``api.simulate`` of each case's machine with the FIR decimation,
    bitwise: the same model arrays, loads and kernel, and the full-rate statistics do not read
    the filtered samples (test above)."""
    k = base.drive.motor_shaft_stiffness
    cases = sw.build_cases(base, ["operation.speed_rpm=5.0,5.6", f"drive.motor_shaft_stiffness={0.7 * k!r},{k!r},"
                                                                  f"{1.3 * k!r}"])
    res = sw.run_sweep(base, cases, FULL_RATE, tmp_path / "s.nc", run=RunSettings(duration=DURATION,
                                                                                  transient=TRANSIENT),
                       execution=Execution(jobs=jobs), seed_mode="common")
    assert res.failed == 0
    frame = res.frame()
    for i, case in enumerate(cases):
        machine = sc.case_machine(base, case.overrides)
        for m in FULL_RATE:
            assert frame[m].iloc[i] == _reference(machine, m, TRANSIENT), (case.key, m)
    assert frame["rms:center.z"].nunique() == len(cases)  # every case its own response


def test_the_pool_stores_each_chunk_in_one_write(base, tmp_path, monkeypatch):
    writes = []
    record_many = st.StoreTable.record_many

    def counting(self, path, results, *, run):
        writes.append(len(results))
        return record_many(self, path, results, run=run)

    monkeypatch.setattr(st.StoreTable, "record_many", counting)
    cases = sw.build_cases(base, ["drive.motor_shaft_stiffness=2e6:9e6:10", "drive.motor_inertia=800,1600"])
    res = sw.run_sweep(base, cases, ["freq:1", "freq:9"], tmp_path / "p.nc", execution=Execution(jobs=2))
    size = chunk_size(len(cases), modal=True, workers=2)  # ceil(20 / 8) = 3: 7 chunks, six of 3 and one of 2
    assert res.computed == 20 and sorted(writes, reverse=True) == [3] * 6 + [2] and size == 3
    ref = sw.run_sweep(base, cases, ["freq:1", "freq:9"], tmp_path / "r.nc", execution=Execution(jobs=1))
    for m in ("freq:1", "freq:9"):
        np.testing.assert_array_equal(res.dataset[cf_name(m)].values, ref.dataset[cf_name(m)].values)


def test_chunks_differ_by_at_most_one_case():
    """29 time cases for 2 workers: chunks of at most ceil(29 / 4) = 8, four of them, and 8, 7, 7, 7
    rather than 8, 8, 8, 5 (a worker would wait 3 cases' time for the other at the end)."""
    time_cases = [{"index": i, "metrics": ["rms:center.z"]} for i in range(29)]
    chunks = task_chunks(time_cases, workers=2)
    assert [len(c) for c in chunks] == [8, 7, 7, 7]
    assert [p["index"] for c in chunks for p in c] == list(range(29))  # consecutive, each case once
    modal = [{"index": i, "metrics": ["freq:1"]} for i in range(1000)]
    sizes = [len(c) for c in task_chunks(modal, workers=2)]  # ceil(1000 / 8) = 125 -> 8 chunks of 125
    assert sizes == [125] * 8
    sizes = [len(c) for c in task_chunks(modal[:902], workers=2)]  # 902 cases: ceil(902 / 8) = 113
    assert len(sizes) == 8 and sum(sizes) == 902 and max(sizes) - min(sizes) <= 1 and max(sizes) <= 113
    # a cluster of unknown size: at least CHUNK_MODAL[0] modal cases a task, also after the even split
    for n in (5, 16, 17, 31, 33, 100, 4097, 40_000):
        sizes = [len(c) for c in task_chunks([{"index": i, "metrics": ["freq:1"]} for i in range(n)])]
        assert sum(sizes) == n and max(sizes) - min(sizes) <= 1, n
        assert min(sizes) >= min(n, CHUNK_MODAL[0]) and max(sizes) <= max(CHUNK_MODAL[1], 2 * CHUNK_MODAL[0]), n


def test_chunk_sizes():
    assert chunk_size(20, modal=True, workers=2) == 3  # 4 tasks per worker: ceil(20 / 8)
    assert chunk_size(10_000, modal=True, workers=2) == CHUNK_MODAL[1]
    assert chunk_size(10**5, modal=True) == CHUNK_MODAL[1] and chunk_size(100, modal=True) == CHUNK_MODAL[0]
    assert chunk_size(16, modal=False, workers=1) == 8 and chunk_size(16, modal=False, workers=2) == 4
    assert chunk_size(10**5, modal=False, workers=2) == SEED_BATCH and chunk_size(3, modal=False) == 1
