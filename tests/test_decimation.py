"""Full-rate statistics and the anti-alias filter of the decimated output (docs/model.md §9)."""

import numpy as np
import pytest
from scipy.signal import freqz, welch

from tbmdyn import api
from tbmdyn.analysis.newmark import integrate
from tbmdyn.analysis.newmark.decimate import design
from tbmdyn.machine.loader import load_machine

DURATION = 2.0


@pytest.fixture(scope="module")
def runs():
    machine = load_machine()
    full = api.simulate(machine, duration=DURATION, output_every=1)
    dec = api.simulate(machine, duration=DURATION, output_every=10)
    thinned = api.simulate(load_machine(overrides=['solver.output_filter="none"']), duration=DURATION,
                           output_every=10)
    return full, dec, thinned


def full_rate_stats(full):
    x = full.displacement[full.window()]
    mean = x.mean(axis=0)
    return mean, np.sqrt(((x - mean) ** 2).mean(axis=0)), x.min(axis=0), x.max(axis=0)


def test_summary_is_the_full_rate_statistics(runs):
    full, dec, thinned = runs
    mean, rms, lo, hi = full_rate_stats(full)
    for res in (dec, thinned, full):
        s = res.summary()
        np.testing.assert_allclose(s["mean"], mean, rtol=1e-12, atol=0)
        np.testing.assert_allclose(s["rms"], rms, rtol=1e-9, atol=1e-30)
        np.testing.assert_array_equal(s["p2p"], hi - lo)
        np.testing.assert_array_equal(s["max_abs"], np.maximum(np.abs(lo), np.abs(hi)))
    # the samples alone miss peaks: the thinned samples' p2p is smaller somewhere
    x = thinned.displacement[thinned.window()]
    assert np.any(x.max(axis=0) - x.min(axis=0) < 0.99 * (hi - lo))
    body = dec.body_summary(units="display")
    assert body.loc[("pinion1", "h"), "p2p"] == pytest.approx(1e3 * (hi - lo)[dec.index("pinion1.h")], rel=1e-12)


def test_other_transients_use_the_full_rate_blocks(runs):
    full, dec, _ = runs
    x = full.displacement[full.window(0.5)]
    np.testing.assert_array_equal(dec.summary(0.5)["p2p"], x.max(axis=0) - x.min(axis=0))


def psd(x, fs, seconds=1.0):
    return welch(x - x.mean(), fs=fs, nperseg=round(seconds * fs))


def test_decimated_spectrum_matches_the_full_rate_one_up_to_0_4_of_the_output_rate(runs):
    full, dec, thinned = runs
    w, wf = dec.window(), full.window()
    n = len(dec.time[w])
    worst_thinned = 0.0
    for label in dec.dofs:
        i = dec.index(label)
        xf = full.displacement[wf, i][: 10 * (n - 1) + 1]
        ff, pf = psd(xf, 1e4)
        fd, pd_ = psd(dec.displacement[w, i], 1e3)
        np.testing.assert_allclose(ff[: len(fd)], fd)
        # the bin at 0 Hz only holds what the mean removal left; bins 100 dB below the DOF's peak are
        # round-off and window leakage (the rotations carry the speed loop's slow drift)
        band = (fd >= 1.0) & (fd <= 0.4 * 1e3) & (pf[: len(fd)] > 1e-10 * pf.max())
        assert band.sum() > 0.5 * np.sum(fd <= 400.0) or label.endswith(("rz", "tau")), label
        ref = pf[: len(fd)][band]
        rel = np.abs(pd_[band] - ref) / ref
        assert rel.max() < 0.01, (label, float(rel.max()), float(fd[band][np.argmax(rel)]))
        _, pt = psd(thinned.displacement[w, i], 1e3)
        worst_thinned = max(worst_thinned, float((np.abs(pt[band] - ref) / ref).max()))
    assert worst_thinned > 1.0  # thinning alone folds the kHz modes into the band


def test_filter_design_and_attributes(runs):
    _, dec, thinned = runs
    fir = design(10)
    assert [st.factor for st in fir.stages] == [5, 2]  # two stages: a quarter of the work of one
    assert all((len(st.taps) - 1) % st.factor == 0 and len(st.taps) % 2 == 1 for st in fir.stages)
    assert len(design(7).stages) == 1
    assert fir.taps.sum() == pytest.approx(1.0, abs=1e-12)
    f, h = freqz(fir.taps, worN=8192, fs=10.0)  # output rate 1
    assert np.max(np.abs(np.abs(h[f <= 0.4]) - 1.0)) < 1e-5
    # what thinning folds into the pass band (the output frequency of content at f is f folded
    # about multiples of the output rate 1) is removed; the two-stage chain is this filter
    folded = np.abs(f - np.round(f))
    assert np.max(np.abs(h[(f >= 0.6) & (folded <= 0.4)])) < 1e-5
    assert dec.attrs["output_cutoff_hz"] == pytest.approx(500.0)
    assert dec.attrs["output_passband_hz"] == pytest.approx(400.0)
    assert "FIR" in dec.attrs["output_filter"]
    assert thinned.attrs["output_filter"].startswith("none")


def test_filtered_output_does_not_depend_on_the_chunking():
    rng = np.random.default_rng(5)
    n = 5
    M = np.diag(rng.uniform(1, 2, n))
    A = rng.normal(size=(n, n))
    K = 1e6 * (A @ A.T / n + np.eye(n))
    C = 1e-4 * K
    F = rng.normal(size=(3001, n))
    kw = {"output_every": 7, "output_filter": "fir", "store_acceleration": True}
    a = integrate(M, C, K, F, 1e-4, 3000, **kw)
    b = integrate(M, C, K, F, 1e-4, 3000, chunk_steps=97, **kw)
    raw = integrate(M, C, K, F, 1e-4, 3000)
    np.testing.assert_allclose(a.displacement, b.displacement, rtol=1e-12, atol=1e-15 * np.abs(a.displacement).max())
    np.testing.assert_allclose(a.acceleration, b.acceleration, rtol=1e-12, atol=1e-12 * np.abs(a.acceleration).max())
    assert a.displacement.shape == raw.displacement[::7].shape


@pytest.mark.parametrize("factor", [2, 3, 4, 5, 6, 7, 10, 20])
def test_every_filter_meets_the_documented_band_edges(factor):
    """docs/model.md §9 for every design, from the equivalent single-rate taps by ``freqz`` (output
    rate 1): pass band to 0.4 within 1e-5 of 1, below 1e-5 wherever thinning folds content into
    [0, 0.4], -6 dB at the cut-off 0.5 (each Kaiser stage is centred there). The 120 dB designs
    reach 1.1e-6 and 2.5e-6; the bound leaves a decade for the window's approximation."""
    fir = design(factor)
    f, h = freqz(fir.taps, worN=1 << 15, fs=float(factor))
    a = np.abs(h)
    assert np.max(np.abs(a[f <= 0.4] - 1.0)) < 1e-5
    folded = np.abs(f - np.round(f))
    assert np.max(a[(f >= 0.6) & (folded <= 0.4)]) < 1e-5
    assert np.interp(0.5, f, a) == pytest.approx(0.5, abs=0.01)


def test_the_stages_are_no_longer_than_their_band_edges_need():
    """The work per step and DOF (taps / cumulative thinning) of the default N = 10: 71/5 + 81/10 =
    22.3 multiply-adds; a stage designed for a transition band half as wide (the former second
    stage, 159 taps) would cost 30. The length follows kaiserord's estimate for the stage's own
    band edges, rounded up to the next odd length with L - 1 a multiple of the factor."""
    from scipy.signal import kaiserord

    fir = design(10)
    assert [len(st.taps) for st in fir.stages] == [71, 81]
    work = sum(len(st.taps) / np.prod([s.factor for s in fir.stages[: k + 1]]) for k, st in enumerate(fir.stages))
    assert work == pytest.approx(22.3)
    second = fir.stages[1]  # thinning by 2 at twice the output rate: 0.4 .. 0.6 is 0.2 of its Nyquist 1
    need, _ = kaiserord(120.0, 0.2)
    assert need <= len(second.taps) < need + 2 * second.factor
