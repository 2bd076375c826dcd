"""The paper's four studies and the design optimum."""

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from tbmdyn.cli import app
from tbmdyn.errors import InputError
from tbmdyn.machine.loader import load_machine
from tbmdyn.studies import Execution, RunSettings, tables
from tbmdyn.studies import paper as st
from tbmdyn.studies import verdicts as vd
from tbmdyn.studies.cases import case_machine, make_case
from tbmdyn.studies.evaluate import evaluate_case
from tbmdyn.studies.optimize import optimize, parse_bounds

runner = CliRunner()
SHORT = {"run": RunSettings(duration=1.0, transient=0.3), "replicates": 1, "quick": True}


@pytest.fixture(scope="module")
def machine():
    return load_machine()


@pytest.fixture(scope="module")
def all_studies(machine, tmp_path_factory):
    out = tmp_path_factory.mktemp("studies")
    return out, st.run_studies("all", machine, out, execution=Execution(jobs=2), **SHORT)


def test_mass_ratio_uses_table5_exactly(machine):
    table5 = {(c, s) for _, c, _, s in tables.TABLE5}
    assert table5 == {(25600.0, 9600.0), (28800.0, 8800.0), (32000.0, 8000.0), (35200.0, 7200.0), (38400.0, 6400.0)}
    for quick in (True, False):
        cases = st.study_cases("mass-ratio", machine, replicates=1, quick=quick)
        masses = set()
        for case in cases:
            m = case_machine(machine, case.overrides)
            masses.add((m.cutterhead.center_mass, m.cutterhead.split_mass))
            assert m.cutterhead.center_mass + 4 * m.cutterhead.split_mass == pytest.approx(64000.0)
            pct = case.coord("center_mass_pct")
            assert m.cutterhead.center_mass == pytest.approx(640.0 * pct)
        assert masses == table5 if quick else table5 < masses
    assert len(st.study_cases("mass-ratio", machine, replicates=1)) == 21


def test_study_cases_of_the_other_studies(machine):
    speeds = {c.coord("speed_rpm") for c in st.study_cases("speed", machine, replicates=1)}
    assert set(tables.ENGINEERING_SPEEDS_RPM) <= speeds and min(speeds) == 1.0 and max(speeds) == 7.0
    # without a duration each speed gets at least one revolution after the transient
    slow = next(c for c in st.study_cases("speed", machine, replicates=1) if c.coord("speed_rpm") == 1.44)
    assert case_machine(machine, slow.overrides).solver.duration == pytest.approx(1.0 + 60 / 1.44)
    layouts = {c.coord("layout"): case_machine(machine, c.overrides).drive.pinion_azimuths_deg
               for c in st.study_cases("layout", machine, replicates=1)}
    assert layouts["uniform"] == [45.0 * k for k in range(8)]
    assert layouts["symmetric"] == [26.0, 52.0, 128.0, 154.0, 206.0, 232.0, 308.0, 334.0]
    shafts = [case_machine(machine, c.overrides).drive.motor_shaft_stiffness
              for c in st.study_cases("motor-shaft", machine, replicates=1)]
    assert shafts == [8.90e7, 5.23e6, 4.09e6]
    reps = st.study_cases("motor-shaft", machine, replicates=3, seed=10)
    seeds = {case_machine(machine, c.overrides).loads.seed for c in reps}
    assert seeds == {10, 11, 12}


def test_studies_produce_their_files(all_studies):
    out, results = all_studies
    assert [r.name for r in results] == list(st.STUDIES)
    for r in results:
        for suffix in (".nc", ".csv", ".png", ".svg", "-findings.md", "-findings.csv"):
            path = out / f"{r.name}{suffix}"
            assert path.is_file() and path.stat().st_size > 0, path
        assert (out / f"{r.name}.png").read_bytes()[:4] == b"\x89PNG"
        assert "<svg" in (out / f"{r.name}.svg").read_text()[:1000]
        assert (r.data["status"] == "done").all(), r.data["error"]
        assert list(r.findings.columns) == ["quantity", "ours", "paper", "verdict", "note"]
        assert set(r.findings["verdict"]) <= {vd.AGREES, vd.DIFFERS, vd.NOT_SIGNIFICANT, vd.NOT_COMPARED}
        assert "n/a" not in " ".join(r.findings["ours"])
        md = (out / f"{r.name}-findings.md").read_text()
        assert "| quantity | ours | paper | verdict |" in md
    text = (out / "findings.md").read_text()
    assert all(f"## {r.title}" in text for r in results)
    mass = pd.read_csv(out / "mass-ratio.csv")
    assert sorted(mass["center_mass_pct"]) == [40.0, 45.0, 50.0, 55.0, 60.0]
    assert "cutterhead.center_mass=25600.0; cutterhead.split_mass=9600.0" in mass["case_key"].iloc[0]


def test_study_cli(tmp_path):
    r = runner.invoke(app, ["study", "motor-shaft", "-o", str(tmp_path), "--quick", "--replicates", "1",
                            "--duration", "1", "--transient", "0.3", "-j", "1"])
    assert r.exit_code == 0, r.output
    assert "solid short" in r.stdout and (tmp_path / "motor-shaft.png").is_file()
    # same settings again: everything comes from the store
    again = st.run_study("motor-shaft", load_machine(), tmp_path, execution=Execution(jobs=1), **SHORT)
    assert again.sweep.computed == 0 and again.sweep.skipped == 3
    bad = runner.invoke(app, ["study", "mass-ration", "-o", str(tmp_path)])
    assert bad.exit_code == 2 and "did you mean 'mass-ratio'" in bad.stderr


# ---------------------------------------------------------------------------------------------
# optimum


def quadratic(machine, metrics, *, transient, seed, duration, dt):
    """Minimum at a center fraction of 0.53 + 0.01 * (seed - 100), value 1 + seed / 1000."""
    f = machine.cutterhead.center_mass / 64000.0
    x0 = 0.53 + 0.01 * (seed - 100)
    return {m.text: (f - x0) ** 2 + 1.0 + seed / 1000 for m in metrics}


def test_optimize_finds_a_known_minimum_and_its_spread(machine):
    res = optimize(machine, "mass-fraction", (0.4, 0.6), "p2p:center.z", run=RunSettings(seed=100),
                   execution=Execution(jobs=2), evaluator=quadratic, repeats=2, refits=2, xatol=1e-5)
    assert res.x == pytest.approx(0.53, abs=1e-4) and res.converged and not res.at_bound
    assert list(res.refits["x"]) == pytest.approx([0.54, 0.55], abs=1e-4)
    assert res.x_std == pytest.approx(0.01, rel=1e-2)
    assert list(res.repeats["seed"]) == [101, 102]
    assert res.value_std > 0
    assert "ours 53.0 ± 1.0 %, paper 53 %" in "\n".join(res.lines())
    doc = res.to_dict()
    assert doc["paper_optimum"] == 0.53 and len(doc["history"]) == res.nfev


def test_optimize_modal_metric_at_a_bound(machine):
    res = optimize(machine, "drive.motor_shaft_stiffness", "4e6:9e7", "freq:2", execution=Execution(jobs=1),
                   maximize=True, repeats=0)
    assert res.at_bound and res.x == pytest.approx(9e7, rel=1e-2)
    assert res.value == pytest.approx(res.history["value"].max())


def test_optimize_mass_fraction_with_the_time_response(machine):
    res = optimize(machine, "mass-fraction", (0.4, 0.6), "p2p:center.z", run=RunSettings(duration=0.6, transient=0.2),
                   execution=Execution(jobs=1), xatol=0.01, repeats=1, refits=0)
    assert len(res.repeats) == 1 and np.isfinite(res.value_std)
    def metric_at(x):  # evaluated here on its own, with the fit's seed
        m = case_machine(machine, make_case([("mass-fraction", x)], machine).overrides)
        return evaluate_case(m, ["p2p:center.z"], transient=0.2, seed=res.seed, duration=0.6)["p2p:center.z"]

    # the reported value is the metric at the reported optimum (one seed: a deterministic objective),
    # the least the search saw, and no worse than the worse bound (bounded Brent stops within xatol
    # of a bound, so it need not beat the better one on a nearly flat metric)
    assert metric_at(res.x) == pytest.approx(res.value, rel=1e-12)
    assert min(res.history["value"]) == res.value
    assert res.value <= max(metric_at(0.4), metric_at(0.6))


def test_optimize_cli(tmp_path):
    r = runner.invoke(app, ["optimize", "--parameter", "drive.motor_shaft_stiffness", "--bounds", "4e6:9e7",
                            "--metric", "freq:2", "--repeats", "0", "--refits", "0", "--json", "-j", "1"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["at_bound"] and doc["goal"] == "minimize" and doc["optimum"] == pytest.approx(4e6, rel=3e-2)
    for args, needle in [(["--bounds", "0.6:0.4"], "LO < HI"), (["--bounds", "a:b"], "two numbers"),
                         (["--parameter", "mass-fractoin"], "did you mean 'mass-fraction'"),
                         (["--metric", "rms:centre.z"], "did you mean 'center.z'"),
                         (["--bounds", "40:60"], "fraction")]:
        base = {"--parameter": "mass-fraction", "--bounds": "0.4:0.6", "--metric": "p2p:center.z"}
        base[args[0]] = args[1]
        res = runner.invoke(app, ["optimize", *[t for kv in base.items() for t in kv]])
        assert res.exit_code == 2, res.output
        assert needle in res.stderr and "\n" not in res.stderr.strip()


def test_parse_bounds():
    assert parse_bounds("0.4:0.6") == (0.4, 0.6)
    with pytest.raises(InputError):
        parse_bounds("0.4")


# ---------------------------------------------------------------------------------------------
# the verdicts against the paper follow their rules


def summary_of(values, spread, index):
    """A study summary with one metric ``m``: means ``values``, every load-seed spread ``spread``."""
    mean = pd.DataFrame({"m": values}, index=index)
    std = pd.DataFrame({"m": [spread] * len(values)}, index=index)
    return pd.concat({"mean": mean, "std": std, "n": mean * 0 + 3}, axis=1)


def test_an_optimum_near_the_papers_agrees_and_one_far_from_it_differs():
    pct = [40.0, 45.0, 50.0, 55.0, 60.0]
    clear = summary_of([5.0, 4.0, 3.0, 3.5, 4.5], 0.1, pct)  # minimum at 50 %, differences >> spread
    assert vd.verdict_near(50.0, 53.0, 2.5, clear, "m") == vd.DIFFERS  # 3 points off, tolerance 2.5
    assert vd.verdict_near(55.0, 53.0, 2.5, clear, "m") == vd.AGREES
    noisy = summary_of([5.0, 4.0, 3.0, 3.5, 4.5], 2.0, pct)  # span 2 <= 2 x spread 2: not significant
    assert vd.verdict_near(50.0, 53.0, 2.5, noisy, "m") == vd.NOT_SIGNIFICANT
    assert vd.verdict_near(None, 53.0, 2.5, clear, "m") == vd.NOT_COMPARED


def test_choices_intervals_and_bounds_compare_by_rule():
    layouts = summary_of([1.0, 2.0, 1.5], 0.01, ["uniform", "symmetric", "uneven"])
    assert vd.verdict_is("uniform", "uniform", layouts, "m") == vd.AGREES
    assert vd.verdict_is("uneven", "uniform", layouts, "m") == vd.DIFFERS
    speeds = summary_of([1.0, 3.0, 2.0], 0.01, [2.0, 3.5, 5.0])
    assert vd.verdict_in(3.5, (3.0, 4.0), speeds, "m") == vd.AGREES
    assert vd.verdict_in(5.0, (3.0, 4.0), speeds, "m") == vd.DIFFERS
    assert vd.verdict_at_most(0.03, 0.035) == vd.AGREES and vd.verdict_at_most(0.04, 0.035) == vd.DIFFERS


def test_the_studies_verdicts_are_computed_from_their_data(all_studies):
    """Each verdict equals its rule applied to the study's own summary (not a fixed string)."""
    _, results = all_studies
    by_name = {r.name: r for r in results}
    mass = by_name["mass-ratio"]
    amp = mass.summary["mean"]["p2p:center.z"]
    best = float(amp.idxmin())
    want = vd.verdict_near(best, 53.0, 2.5, mass.summary, "p2p:center.z")
    assert mass.findings["verdict"].iloc[0] == want
    layout = by_name["layout"]
    radial = layout.summary["mean"]["radial-rms:center"]
    assert layout.findings["verdict"].iloc[0] == vd.verdict_is(radial.idxmin(), "uniform", layout.summary,
                                                               "radial-rms:center")
