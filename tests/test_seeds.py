"""Many load realisations of one system in one kernel (integrate_seeds, simulate --seeds): each
realisation equals its own separate run, bitwise with the exact product and within 1e-11 of the
record's largest value with the BLAS-3 product; the column kernels repeat the single-system
kernel's operations bitwise; the dataset's realization dimension; the summary's confidence
interval."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

import tbmdyn
from helpers import one_line_error
from tbmdyn.analysis import newmark as nm
from tbmdyn.analysis.ensemble import mean_interval
from tbmdyn.analysis.newmark.links import LinkProbe
from tbmdyn.cli import app

N = 9
STEPS = 600
DT = 1e-3
BLAS_RTOL = 1e-11
"""The BLAS product sums in another order (and with FMA): each step's products round differently by
about 1e-16 relative, and the differences accumulate through the lightly damped modes over the 600
steps (measured up to 1.5e-12 of a record's largest value, 20 realisations); the bound is 1e-11.
The default exact product is bitwise equal (asserted with array_equal)."""


def _system(seed: int, *, dense_c: bool, te: float = 0.0, meshes: int = 2):
    rng = np.random.default_rng(seed)
    M = np.diag(rng.uniform(1.0, 3.0, N)) + 0.1 * (np.eye(N, k=1) + np.eye(N, k=-1))  # a CSR mass part
    K = 1e3 * np.eye(N)
    for i in range(N - 1):
        K[i : i + 2, i : i + 2] += rng.uniform(0.5e4, 2e4) * np.array([[1.0, -1.0], [-1.0, 1.0]])
    if dense_c:
        A = rng.normal(size=(N, N))
        C = 0.5 * M + 2e-4 * K + 0.05 * (A @ A.T)  # a full C: the dense product
    else:
        C = 0.5 * M + 2e-4 * K  # tridiagonal: the SELL-4 product
    mesh = nm.MeshVariation.rectangular(
        rng.normal(size=(meshes, N)), rng.uniform(2e3, 6e3, meshes), frequency_hz=37.0,
        contact_ratio=rng.uniform(1.3, 1.8, meshes), ratio_low_high=0.5, phase=rng.uniform(0, 1, meshes),
        preload=rng.normal(scale=1e-3, size=meshes), te_amplitude=te) if meshes else None
    return M, C, K, mesh


def _probe(mesh):
    rng = np.random.default_rng(3)
    S = np.zeros((3, N))
    S[0, :2], S[1, 4], S[2, 7:] = [2e3, -2e3], 1e3, [5e2, -5e2]
    return LinkProbe(stiffness=S, damping=1e-3 * S, offset=rng.normal(size=3),
                     mesh_weights=rng.normal(size=(3, 0 if mesh is None else mesh.n_meshes)))


def _compare(res, refs, *, exact: bool):
    for r, q in zip(res, refs, strict=True):
        pairs = [("displacement", r.displacement, q.displacement), ("velocity", r.velocity, q.velocity),
                 ("x_final", r.x_final, q.x_final), ("a_final", r.a_final, q.a_final),
                 ("stats.sum", r.block_stats.sum, q.block_stats.sum),
                 ("stats.sumsq", r.block_stats.sumsq, q.block_stats.sumsq),
                 ("stats.min", r.block_stats.min, q.block_stats.min),
                 ("stats.max", r.block_stats.max, q.block_stats.max)]
        if q.acceleration is not None:
            pairs.append(("acceleration", r.acceleration, q.acceleration))
        if q.link_forces is not None:
            pairs.append(("link_forces", r.link_forces, q.link_forces))
            if q.link_stats is not None:
                pairs += [("link_stats.sum", r.link_stats.sum, q.link_stats.sum),
                          ("link_stats.max", r.link_stats.max, q.link_stats.max)]
        for name, a, b in pairs:
            if exact:
                np.testing.assert_array_equal(a, b, err_msg=name)
            else:
                np.testing.assert_allclose(a, b, rtol=0, atol=BLAS_RTOL * np.abs(b).max(), err_msg=name)
        assert (r.factorizations, r.steps, r.t_final) == (q.factorizations, q.steps, q.t_final)


CASES = [  # (B, system, settings): decimated and filtered outputs, links, TE, no mesh, small chunks
    # (B = 1: the BLAS kernel; the exact product of one realisation is integrate() itself)
    (1, {"dense_c": True}, {"output_every": 3, "chunk_steps": 97, "store_acceleration": True}),
    (3, {"dense_c": False, "te": 2e-5}, {"output_every": 4, "output_filter": "fir", "chunk_steps": 150}),
    (8, {"dense_c": True, "meshes": 3}, {"output_every": 5, "chunk_steps": 128}),
    (3, {"dense_c": True, "meshes": 0}, {"output_every": 1, "chunk_steps": 200}),
    (20, {"dense_c": True}, {"output_every": 2, "chunk_steps": 250}),  # the row kernel (< COLUMNS_FROM)
    (50, {"dense_c": True, "te": 2e-5}, {"output_every": 1, "store_acceleration": True, "chunk_steps": 170}),
    (64, {"dense_c": True, "meshes": 3}, {"output_every": 5, "chunk_steps": 128}),  # the column kernel
    (100, {"dense_c": False}, {"output_every": 1, "chunk_steps": 300}),  # two column blocks (SEED_BLOCK = 64)
    (100, {"dense_c": True}, {"output_every": 4, "output_filter": "fir", "chunk_steps": 450}),  # 327-step calls
    (70, {"dense_c": True}, {"output_every": 2, "chunk_steps": 260}),  # two row blocks of 35
]


@pytest.mark.parametrize("product", ["exact", "blas"])
@pytest.mark.parametrize(("count", "spec", "settings"), CASES)
def test_seeds_equal_separate_runs(count, spec, settings, product):
    M, C, K, mesh = _system(count, **spec)
    rng = np.random.default_rng(100 + count)
    F = rng.normal(size=(count, STEPS + 1, N))  # each realisation its own load
    x0 = rng.normal(scale=1e-3, size=(count, N))
    probe = _probe(mesh) if count not in (8, 64) else None  # links at output_every > 1: the row kernel
    res = nm.integrate_seeds(M, C, K, F, DT, STEPS, count=count, mesh=mesh, x0=x0, links=probe, product=product,
                             **settings)
    refs = [nm.integrate(M, C, K, F[b], DT, STEPS, mesh=mesh, x0=x0[b], links=probe, **settings)
            for b in range(count)]
    _compare(res, refs, exact=product == "exact")
    if count > 1:  # the realisations are really different runs
        assert not np.allclose(res[0].displacement, res[1].displacement)
    if mesh is not None:
        assert refs[0].factorizations > 2  # the cache grew inside the run (shared by the realisations)


def test_column_kernels_repeat_the_single_system_operations():
    """exact_product and solve_small_columns give, column by column, the bits of axpy_matvec and
    solve_small (the single-system kernel's operations), for n below, at and above the block of
    eight, any column count, and a Woodbury matrix that needs row exchanges."""
    from tbmdyn.analysis.newmark.kernels import axpy_matvec, solve_small
    from tbmdyn.analysis.newmark.seed_column_kernels import exact_product, solve_small_columns

    rng = np.random.default_rng(11)
    for n, m, cols in [(3, 3, 1), (8, 8, 5), (9, 9, 7), (20, 37, 66)]:
        At = rng.normal(size=(n, m)) * 10.0 ** rng.integers(-3, 4, size=(n, m))  # mixed magnitudes
        Y = rng.normal(size=(n, cols))
        for fresh in (True, False):
            out = rng.normal(size=(m, cols))
            ref = np.zeros((m, cols)) if fresh else out.copy()
            for b in range(cols):
                col = ref[:, b].copy()
                axpy_matvec(At, Y[:, b].copy(), col)
                ref[:, b] = col
            exact_product(At, Y, out, fresh)
            np.testing.assert_array_equal(out, ref)
    S = rng.normal(size=(5, 5))
    S[0, 0] = 1e-9  # forces a pivot exchange in the first column
    R = rng.normal(size=(5, 6))
    ref = np.empty_like(R)
    for b in range(R.shape[1]):
        rhs = R[:, b].copy()
        solve_small(S.copy(), 5, rhs)
        ref[:, b] = rhs
    solve_small_columns(S.copy(), 5, R)
    np.testing.assert_array_equal(R, ref)


def test_seeds_callable_force_and_errors():
    M, C, K, mesh = _system(5, dense_c=True)
    F = np.random.default_rng(5).normal(size=(2, 101, N))
    calls = []

    def force(i0, i1):
        calls.append((i0, i1))
        return F[:, i0:i1]

    res = nm.integrate_seeds(M, C, K, force, DT, 100, count=2, mesh=mesh, chunk_steps=40, product="exact")
    assert calls == [(0, 40), (40, 80), (80, 101)]
    ref = nm.integrate(M, C, K, F[1], DT, 100, mesh=mesh)
    np.testing.assert_array_equal(res[1].displacement, ref.displacement)
    with pytest.raises(ValueError, match="count"):
        nm.integrate_seeds(M, C, K, F, DT, 100, count=0)
    with pytest.raises(ValueError, match="product"):
        nm.integrate_seeds(M, C, K, F, DT, 100, count=2, product="fast")
    with pytest.raises(ValueError, match=r"force: expected shape \(count"):
        nm.integrate_seeds(M, C, K, F[0], DT, 100, count=2)
    with pytest.raises(ValueError, match="beta"):
        nm.integrate_seeds(M, C, K, F, DT, 100, count=2, beta=0.7)
    bad = F.copy()
    bad[1, 7, 3] = np.inf
    with pytest.raises(ValueError, match=r"step 7 .*DOF 3 of system 1"):
        nm.integrate_seeds(M, C, K, bad, DT, 100, count=2)


def test_unstable_realisation_is_named():
    M, K = np.eye(3), np.diag([1e4, -1e4, 4e4])
    F = np.zeros((3, 9001, 3))
    x0 = np.zeros((3, 3))
    x0[2, 1] = 1e-3  # only realisation 2 leaves the unstable equilibrium (and overflows)
    with pytest.raises(nm.NonFiniteResponse, match="realisation 2") as info:
        nm.integrate_seeds(M, np.zeros((3, 3)), K, F, 1e-3, 9000, count=3, x0=x0, output_every=10)
    with pytest.raises(nm.NonFiniteResponse) as one:
        nm.integrate(M, np.zeros((3, 3)), K, F[2], 1e-3, 9000, x0=x0[2], output_every=10)
    assert info.value.system == 2 and (info.value.step, info.value.dof_index) == (one.value.step, one.value.dof_index)


def test_mean_interval_is_the_student_t_interval():
    mean, sd, half = mean_interval(np.array([[1.0], [2.0], [3.0]]), 0.95)
    # two degrees of freedom have a closed-form quantile: t_p = (2p - 1) / sqrt(2 p (1 - p)); s = 1, n = 3
    p = 0.975
    assert mean[0] == 2.0 and sd[0] == pytest.approx(1.0, rel=1e-15)
    assert half[0] == pytest.approx((2 * p - 1) / np.sqrt(2 * p * (1 - p)) / np.sqrt(3.0), rel=1e-12)
    assert np.isnan(mean_interval(np.array([[1.0]]))[2][0])


# ---------------------------------------------------------------------------------------------
# the machine: the API and the command line

DURATION = 0.05


def test_simulate_seeds_equals_single_seed_runs():
    machine = tbmdyn.load_machine()
    ens = tbmdyn.simulate(machine, duration=DURATION, seed=11, seeds=3, save_links=["mesh1"])
    assert ens.seeds == (11, 12, 13)
    for k, res in enumerate(ens):
        one = tbmdyn.simulate(machine, duration=DURATION, seed=11 + k, save_links=["mesh1"])
        assert res.attrs["seed"] == 11 + k
        for name in ("displacement", "velocity", "loads"):
            np.testing.assert_array_equal(getattr(res, name), getattr(one, name), err_msg=name)
        np.testing.assert_array_equal(res.links.forces, one.links.forces)
        np.testing.assert_array_equal(res.summary(0.01).to_numpy(), one.summary(0.01).to_numpy())
    table = ens.summary(0.01)
    rms = np.stack([r.body_summary(0.01)["rms"].to_numpy() for r in ens])
    np.testing.assert_allclose(table["rms"], rms.mean(axis=0), rtol=1e-14)
    assert np.all(table["rms_ci"] > 0) and np.all(np.isfinite(table["max_abs_ci"]))
    explicit = tbmdyn.simulate(machine, duration=DURATION, seeds=[13, 11])
    np.testing.assert_array_equal(explicit[0].displacement, ens[2].displacement)


runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_cli_seeds_round_trip(tmp_path):
    out = tmp_path / "ens.nc"
    res = run("simulate", "-o", out, "--duration", DURATION, "--seed", 3, "--seeds", 2, "--double",
              "--summary-json", tmp_path / "s.json")
    assert res.exit_code == 0, res.output
    assert "2 load realisations" in res.output
    tbmdyn.simulate(tbmdyn.load_machine(), duration=DURATION, seed=4).to_netcdf(tmp_path / "one.nc",
                                                                                precision="double")
    with xr.open_dataset(out) as ds, xr.open_dataset(tmp_path / "one.nc") as single:
        assert ds.translation.dims == ("realization", "time", "dof")
        assert list(ds.seed.values) == [3, 4] and ds.realization.attrs["standard_name"] == "realization"
        assert ds.static_translation.dims == ("dof",)
        np.testing.assert_array_equal(ds.translation.isel(realization=1).values, single.translation.values)
        np.testing.assert_array_equal(ds.cutting_force.isel(realization=1).values, single.cutting_force.values)
        assert ds.attrs["Conventions"] == single.attrs["Conventions"] and list(ds.attrs["seeds"]) == [3, 4]
        assert "seed = 3" in ds.attrs["config_toml"] and "seed" not in ds.attrs
    import json

    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["seeds"] == [3, 4] and doc["units"] == "SI" and doc["rows"][0]["rms_ci"] >= 0


@pytest.mark.parametrize(("args", "needles"), [
    (("--seeds", 0), ("--seeds", "at least 1")),
    (("--seeds", 2, "--seed-list", "1,2"), ("--seed-list", "not both")),
    (("--seed", 1, "--seed-list", "1,2"), ("--seed-list", "not both")),
    (("--seed-list", "4,4"), ("--seed-list", "repeats")),
    (("--seed-list", "1,x"), ("--seed-list", "integers")),
    (("--seed-list", "1,-3"), ("--seed-list", "[0, 2**63)")),
    (("--seeds", 2, "--legacy-variables"), ("--legacy-variables", "load realisations")),
])
def test_cli_seed_input_errors(tmp_path, args, needles):
    res = run("simulate", "-o", tmp_path / "e.nc", "--duration", DURATION, *args)
    one_line_error(res, *needles)
    assert not (tmp_path / "e.nc").exists()


# ---------------------------------------------------------------------------------------------
# sweeps with replicates


def test_replicate_sweep_store_and_spread(tmp_path, monkeypatch):
    from scipy import stats

    import tbmdyn.studies as sw
    from tbmdyn.studies import Execution, RunSettings
    from tbmdyn.studies import cases as sc
    from tbmdyn.studies import evaluate as se
    from tbmdyn.studies.replicates import replicate_cases, replicate_spread

    calls = []
    evaluate_seeds = se.evaluate_seeds

    def counting(machine, metrics, seeds, **kw):
        calls.append(list(seeds))
        return evaluate_seeds(machine, metrics, seeds, **kw)

    monkeypatch.setattr(se, "evaluate_seeds", counting)
    base = tbmdyn.load_machine()
    metric = "rms:center.z"
    cases = replicate_cases(sw.build_cases(base, ["operation.speed_rpm=5.0,5.6"]), 3, 21)
    res = sw.run_sweep(base, cases, [metric, "freq:2"], tmp_path / "r.nc", execution=Execution(jobs=1),
                       run=RunSettings(duration=0.12, transient=0.04), seed_mode="common")
    assert res.failed == 0 and calls == [[21, 22, 23], [21, 22, 23]]  # each case's replicates in one run
    frame = res.frame()
    assert list(frame["replicate"]) == [0, 1, 2] * 2 and list(frame["seed"]) == [21, 22, 23] * 2
    with xr.open_dataset(tmp_path / "r.nc") as ds:
        assert "replicate" in ds.variables and ds.sizes["case"] == 6
    for i in (0, 4):  # a replicate is its own seed's separate run, bitwise (two of them, for time)
        case = cases[i]
        want = se.evaluate_case(sc.case_machine(base, case.overrides), [metric], transient=0.04,
                                seed=int(frame["seed"].iloc[i]), duration=0.12)
        assert frame[metric].iloc[i] == want[metric]
    spread = replicate_spread(frame, [metric, "freq:2"])
    assert list(spread["operation.speed_rpm"]) == [5.0, 5.6] and list(spread["replicates"]) == [3, 3]
    values = frame[metric].to_numpy()[:3]
    half = stats.t.ppf(0.975, 2) * values.std(ddof=1) / np.sqrt(3)
    assert spread[metric].iloc[0] == pytest.approx(values.mean(), rel=1e-14)
    assert spread[f"{metric} ci"].iloc[0] == pytest.approx(half, rel=1e-12)
    assert spread["freq:2 sd"].iloc[0] == 0.0  # a modal metric does not depend on the load seed
    assert spread[f"{metric} sd"].iloc[0] > 0.0


def test_cli_sweep_replicates_and_bad_input(tmp_path):
    out = tmp_path / "s.nc"
    res = run("sweep", "-o", out, "--vary", "operation.speed_rpm=5.0", "--metric", "rms:center.z", "--duration",
              0.1, "--transient", 0.03, "--replicates", 2, "--seed", 8, "-j", 1, "--seed-mode", "common")
    assert res.exit_code == 0, res.output
    assert "Over the replicates" in res.output
    with xr.open_dataset(out) as ds:
        assert list(ds["seed"].values) == [8, 9]
    one_line_error(run("sweep", "-o", tmp_path / "b.nc", "--vary", "operation.speed_rpm=5.0", "--metric",
                       "rms:center.z", "--replicates", 0), "--replicates", "at least 1")
    one_line_error(run("sweep", "-o", tmp_path / "c.nc", "--vary", "loads.seed=1,2", "--metric",
                       "rms:center.z", "--replicates", 2), "--replicates", "loads.seed")


def _layout_summary(radial, std, n):
    """A layout-study summary (the per-value frame of a study, built by the study's own summarizer)."""
    import pandas as pd

    from tbmdyn.studies import paper as st

    rows = []
    for layout, mean in zip(st.LAYOUTS, radial, strict=True):
        for k in range(n):  # values mean +- std with sample standard deviation std (n = 2: mean -+ std/sqrt 2)
            sign = (-1.0) ** k
            rows.append({"layout": layout, "status": "done", "radial-rms:center": mean + sign * std / np.sqrt(2.0),
                         "rms:center.rz": 1e-3, "radial-max:center": 3e-5})
    metrics = ["radial-rms:center", "rms:center.rz", "radial-max:center"]
    return st, st.summarize(pd.DataFrame(rows), "layout", metrics, list(st.LAYOUTS))


def test_layout_findings_report_confidence_intervals():
    st, apart = _layout_summary([1.0e-5, 2.0e-5, 1.5e-5], 1e-7, 2)
    # the half-width from its definition: t_{0.975, 1} = tan(pi (0.975 - 1/2)) (the Cauchy quantile), s / sqrt(2)
    np.testing.assert_allclose(apart["std"]["radial-rms:center"], 1e-7, rtol=1e-9)
    np.testing.assert_allclose(apart["ci"]["radial-rms:center"], np.tan(np.pi * 0.475) * 1e-7 / np.sqrt(2.0),
                               rtol=1e-9)
    spec = st.SPECS["layout"]
    row = spec.findings(apart, spec).iloc[-1]
    assert "confidence interval" in row["quantity"] and row["ours"].count("±") == 3
    assert row["note"] == "2 seeds per layout; uniform and uneven: intervals apart"
    _, close = _layout_summary([1.0e-5, 2.0e-5, 1.05e-5], 1e-7, 2)  # 0.5e-6 apart, intervals of +-0.9e-6
    assert spec.findings(close, spec).iloc[-1]["note"].endswith("intervals overlap, more seeds needed to rank them")
