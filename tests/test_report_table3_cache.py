"""The report's Table 3 fit kept between reports (report/table3_cache.py): the cached fit is the
computed one to the last bit, only the same machine and the same code read it back, and a bad or
unwritable cache only costs the time."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import tbmdyn.report.table3_cache as tc
from tbmdyn.analysis.newmark.decimate import CACHE_ENV
from tbmdyn.machine import load_machine
from tbmdyn.report.html import Page
from tbmdyn.report.sections.table3_fit import table3_fit_html
from tbmdyn.studies.table3_fit import fit_table3

ARRAYS = ("start", "values", "targets_hz", "fitted_hz", "sensitivity", "singular_values")


@pytest.fixture(scope="module")
def machine():
    return load_machine(None, ())


@pytest.fixture(scope="module")
def small_fit(machine):
    """A real fit of the default ranges with a small budget (the full one is 5 s of CPU)."""
    return fit_table3(machine, max_evaluations=3)


@pytest.fixture
def counted(monkeypatch, tmp_path, small_fit):
    """The cache in ``tmp_path``; the fit that the cache would compute is ``small_fit``, counted."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    calls = []

    def fit(machine):
        calls.append(machine)
        return small_fit

    monkeypatch.setattr(tc, "fit_table3", fit)
    return calls


def same_fit(a, b) -> None:
    for name in ("assumed", "paper"):
        ca, cb = getattr(a, name), getattr(b, name)
        assert ca.parameters == cb.parameters and ca.modes == cb.modes
        assert (ca.success, ca.message) == (cb.success, cb.message)
        for arr in ARRAYS:  # bit for bit: JSON keeps the shortest repr that reads back to the same double
            assert np.array_equal(getattr(ca, arr), getattr(cb, arr)), (name, arr)
    assert np.array_equal(a.start_hz, b.start_hz)
    assert a.assumed_bounds == b.assumed_bounds and a.paper_bounds == b.paper_bounds
    assert a.verdict() == b.verdict()
    pd.testing.assert_frame_equal(a.rows(), b.rows(), check_exact=True)
    pd.testing.assert_frame_equal(a.parameters(), b.parameters(), check_exact=True)


def test_the_second_report_reads_back_the_first_ones_fit_exactly(counted, machine, small_fit, tmp_path):
    first = tc.cached_table3_fit(machine)
    assert not first.from_cache and len(counted) == 1
    assert first.path.parent == tmp_path / "cache" and first.path.is_file()
    again = tc.cached_table3_fit(load_machine(None, ()))  # the same machine, loaded anew
    assert again.from_cache and again.path == first.path and len(counted) == 1
    same_fit(again.fit, small_fit)


def test_another_machine_or_budget_has_another_key(machine):
    key = tc.fit_key(machine)
    assert tc.fit_key(load_machine(None, ())) == key
    assert tc.fit_key(load_machine(None, ["ring.bolt_radius=1.8"])) != key
    assert tc.fit_key(load_machine(None, ["operation.speed_rpm=4"])) != key  # every value, not only the fitted
    assert tc.fit_key(machine, max_evaluations=399) != key


def test_the_fits_code_is_in_the_key(machine, monkeypatch, tmp_path):
    edited = tmp_path / "table3_fit.py"
    edited.write_bytes(Path(tc.fit_module.__file__).read_bytes() + b"\n# changed\n")
    key = tc.fit_key(machine)

    class Edited:
        __file__ = str(edited)

    monkeypatch.setattr(tc, "KEY_MODULES", (Edited, *tc.KEY_MODULES[1:]))
    assert tc.fit_key(machine) != key


@pytest.mark.parametrize("content", ["{not json", json.dumps({"format": 1, "assumed": {}}), json.dumps([1, 2]),
                                     "corrupt-shape"])
def test_a_bad_cache_file_is_computed_afresh_and_replaced(counted, machine, small_fit, content):
    path = tc.cache_root() / f"table3-{tc.fit_key(machine)}.json"
    path.parent.mkdir(parents=True)
    if content == "corrupt-shape":  # a valid file of another shape: one value too few
        doc = tc.fit_document(small_fit)
        doc["assumed"]["values"] = doc["assumed"]["values"][:-1]
        content = json.dumps(doc)
    path.write_text(content, encoding="utf-8")
    got = tc.cached_table3_fit(machine)
    assert not got.from_cache and len(counted) == 1
    same_fit(tc.cached_table3_fit(machine).fit, small_fit)  # rewritten whole: read back now
    assert len(counted) == 1


def test_an_unwritable_cache_only_costs_the_time(monkeypatch, tmp_path, machine, small_fit, counted):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    monkeypatch.setenv(CACHE_ENV, str(blocker / "cache"))  # below a file: cannot be created, even by root
    for expected_calls in (1, 2):
        got = tc.cached_table3_fit(machine)
        assert not got.from_cache and len(counted) == expected_calls
        same_fit(got.fit, small_fit)
    assert not list(tmp_path.glob("**/.table3-*"))


def test_the_report_says_where_its_fit_came_from(counted, machine, tmp_path):
    page_dir = tmp_path / "page"
    page_dir.mkdir()
    first = table3_fit_html(Page(page_dir), machine, [])
    assert "computed in this run and kept in" in first and "read back" not in first
    (page_dir / "data").rename(tmp_path / "data-1")
    (page_dir / "figures").rename(tmp_path / "figures-1")
    second = table3_fit_html(Page(page_dir), machine, [])
    assert "read back from" in second and "computed in this run" not in second
    # the same tables either way
    for table in ("table3-fit", "table3-fit-parameters"):
        def part(text, tid=table):
            start = text.index(f'<table id="{tid}"')
            return text[start:text.index("</table>", start)]

        assert part(first) == part(second)
    assert len(counted) == 1


def test_the_frequency_sensitivity_is_kept_to_the_last_bit(monkeypatch, tmp_path, machine):
    """The sensitivities behind the reasons of "Against the paper" (57 modal analyses) are computed
    once per machine and code, read back as the same doubles (NaN included), and computed again
    for another machine or a kept table of another shape."""
    from tbmdyn.analysis.sensitivity import FREQUENCY_PARAMETERS

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    rng = np.random.default_rng(3)
    calls = []

    def stand_in(m):  # the real table is checked in tests/test_paper_reasons.py; here its keeping
        calls.append(m)
        values = rng.standard_normal((64, len(FREQUENCY_PARAMETERS))) * 10.0 ** rng.integers(-12, 2)
        values[0, 0] = np.nan
        return pd.DataFrame(values, index=pd.RangeIndex(1, 65, name="mode"), columns=list(FREQUENCY_PARAMETERS))

    monkeypatch.setattr(tc, "parameter_sensitivity", stand_in)
    first = tc.cached_sensitivity(machine, 64)
    again = tc.cached_sensitivity(machine, 64)
    assert len(calls) == 1
    pd.testing.assert_frame_equal(first, again, check_exact=True)
    assert np.array_equal(first.to_numpy(), again.to_numpy(), equal_nan=True)
    assert list(tmp_path.glob("sensitivity-*.json")) == [tmp_path / f"sensitivity-{tc.fit_key(machine)}.json"]
    tc.cached_sensitivity(machine, 63)  # another shape: computed again
    other = machine.model_copy(deep=True)
    other.ring.mass *= 1.01
    tc.cached_sensitivity(other, 64)  # another machine: another file
    assert len(calls) == 3
    assert len(list(tmp_path.glob("sensitivity-*.json"))) == 2
