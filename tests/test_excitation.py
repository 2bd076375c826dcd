"""Cutter loads (docs/model.md §8): CSM forces, layout, geology, fluctuation, loads on the bodies."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from helpers import shared_scope
from tbmdyn.errors import InputError
from tbmdyn.excitation import (
    CutterLayout,
    CutterLoads,
    FaceZones,
    Fluctuation,
    SeriesLoads,
    csm_forces,
    default_layout,
    make_loads,
    read_layout_csv,
    read_series_csv,
)
from tbmdyn.excitation.cutters import GAUGE_MARGIN
from tbmdyn.machine.schema import Cutterhead, Cutters, Loads, Machine, Zone

DATA = Path(__file__).resolve().parents[1] / "src" / "tbmdyn" / "data"
HARD = Zone(name="hard", bottom=-1e3, top=1e3, ucs=150e6, uts=12.5e6)
SOFT = Zone(name="soft", bottom=-1e3, top=1e3, ucs=60e6, uts=6e6)


def machine_with(zones=None, cov=None, **cutterhead) -> Machine:
    m = Machine()
    if cutterhead:
        m.cutterhead = Cutterhead(**cutterhead)
    if zones is not None:
        m.loads.geology.zones = zones
    if cov is not None:
        m.loads.geology.fluctuation_cov = cov
    return m


def one_rev(loads: CutterLoads, n: int = 3600) -> np.ndarray:
    return (np.arange(n) + 0.5) * loads.revolution_period / n


@pytest.fixture(scope=shared_scope)
def default_loads() -> CutterLoads:
    return CutterLoads(Machine())


# --- CSM ---------------------------------------------------------------------------------------

def test_csm_sanity_figure():
    # docs/model.md §8 check (Rostami's CSM for a 17-inch disc): R = 0.2159 m, T = 0.02 m,
    # S = 0.085 m, p = 6 mm, 150/12.5 MPa -> F_n ~ 262 kN, F_r ~ 32 kN. By hand: phi = 0.2363 rad,
    # P0 = 2.12*(0.085*150e6^2*12.5e6/(0.2363*sqrt(0.2159*0.02)))^(1/3) = 245 MPa, psi = -0.0545,
    # F_t = P0*phi*R*T/(1+psi) = 264 kN, beta = phi/(2 + psi) (Rostami's resultant angle),
    # F_n = F_t*cos(beta), F_r = F_t*sin(beta). (The old phi/2 gave F_r = 31.1 kN.)
    f = csm_forces(0.2159, 0.02, 0.085, 0.006, 150e6, 12.5e6)
    assert f.normal == pytest.approx(262e3, rel=0.02)
    assert f.rolling == pytest.approx(32.0e3, rel=0.005)
    phi = math.acos((0.2159 - 0.006) / 0.2159)
    psi = 0.2 - 0.4 * (0.02 - 0.013) / 0.011
    assert f.rolling / f.normal == pytest.approx(math.tan(phi / (2 + psi)), rel=1e-12)
    assert f.rolling / f.normal > 1.02 * math.tan(phi / 2)


def test_csm_penetration_dependence():
    p = np.linspace(0.002, 0.015, 14)
    f = csm_forces(0.2159, 0.02, 0.085, p, 150e6, 12.5e6)
    assert np.all(np.diff(f.normal) > 0)
    ratio = f.rolling / f.normal  # = tan(phi/(2 + psi)): the cutting coefficient grows with p
    assert np.all(np.diff(ratio) > 0)
    # stronger rock -> larger forces; F ~ (sigma_c^2*sigma_t)^(1/3)
    f2 = csm_forces(0.2159, 0.02, 0.085, 0.006, 2 * 150e6, 8 * 12.5e6)
    f1 = csm_forces(0.2159, 0.02, 0.085, 0.006, 150e6, 12.5e6)
    assert f2.normal / f1.normal == pytest.approx((2.0**2 * 8.0) ** (1 / 3), rel=1e-12)


@pytest.mark.parametrize("kwargs", [
    {"penetration": 0.2159}, {"penetration": 0.3}, {"penetration": 0.0}, {"ucs": -1.0},
    {"tip_width": 0.0}, {"spacing": float("nan")}, {"uts": 0.0}, {"radius": -0.2},
])
def test_csm_rejects_bad_inputs(kwargs):
    args = {"radius": 0.2159, "tip_width": 0.02, "spacing": 0.085, "penetration": 0.006,
            "ucs": 150e6, "uts": 12.5e6} | kwargs
    with pytest.raises(ValueError):
        csm_forces(**args)


# --- layout ------------------------------------------------------------------------------------

def test_default_layout_geometry():
    ch, cut = Cutterhead(), Cutters()
    lay = default_layout(ch, cut)
    kinds = list(lay.kind)
    assert kinds.count("center") == cut.center_cutters == 8
    assert kinds.count("gauge") == cut.gauge_cutters == 8
    # Robbins' 8.03 m Dahuofang TBM: 51 cutters; an 8.53 m head at 85 mm spacing carries ~50-55
    assert 48 <= len(lay) <= 56
    assert np.all(lay.radius > 0) and np.all(lay.radius <= ch.diameter / 2)
    assert lay.radius.max() == pytest.approx(ch.diameter / 2 - GAUGE_MARGIN)
    assert np.all(np.diff(lay.radius) > 0)  # one cutter per track, ordered
    flat = lay.radius[lay.kind != "gauge"]
    assert np.allclose(np.diff(flat), cut.face_spacing, rtol=0.03)
    gauge = lay.kind == "gauge"
    tilt = np.degrees(lay.tilt[gauge])
    assert np.all(np.diff(tilt) > 0) and tilt[-1] == pytest.approx(cut.gauge_tilt_max_deg)
    assert np.all(lay.tilt[~gauge] == 0)
    # gauge cutters on a profile arc: spacing along the profile ~ S
    r_g = lay.radius[gauge]
    along = np.diff(r_g) / np.cos(0.5 * (lay.tilt[gauge][1:] + lay.tilt[gauge][:-1]))
    assert np.allclose(along, cut.face_spacing, rtol=0.02)
    # successive tracks on different arms: 90 deg apart for 4 arms (mod the spiral advance)
    dphi = np.degrees(np.mod(np.diff(lay.phase), 2 * np.pi))
    assert np.all((dphi > 60) & (dphi < 150))
    # spiral: along each arm (every 4th track) the phase advances by one constant step
    arm = np.degrees(np.mod(np.diff(lay.phase[:: cut.arms]), 2 * np.pi))
    assert np.allclose(arm, arm[0]) and 5 < arm[0] < 90
    frame = lay.to_frame()
    assert list(frame.columns) == ["radius_m", "phase_deg", "tilt_deg", "kind", "body"]
    assert len(frame) == len(lay)


def _wrapped(a):
    return np.abs(np.mod(a + np.pi, 2 * np.pi) - np.pi)


def test_bodies_follow_the_split_sectors():
    ch = Cutterhead()
    lay = default_layout(ch, Cutters())
    psi = np.radians(ch.split_azimuths_deg)
    center = lay.radius < ch.split_radius
    assert np.all(lay.body[center] == 0)
    assert np.all(lay.body[~center] >= 1)
    for k in np.flatnonzero(~center):
        own = _wrapped(lay.phase[k] - psi[lay.body[k] - 1])
        assert own <= np.pi / 4 + 1e-12  # within the +-45 deg sector of its split
        assert own <= _wrapped(lay.phase[k] - psi).min() + 1e-12
    for i in range(1, 5):  # each split carries some cutters at t = 0
        assert np.count_nonzero(lay.body == i) >= 3
    none = default_layout(Cutterhead(split_count=0, split_azimuths_deg=[]), Cutters())
    assert np.all(none.body == 0)


def test_layout_that_does_not_fit_is_an_input_error():
    with pytest.raises(InputError, match="does not fit"):
        default_layout(Cutterhead(diameter=1.0), Cutters())


# --- resultants --------------------------------------------------------------------------------

def test_homogeneous_face_is_balanced():
    loads = CutterLoads(machine_with([HARD]))
    res = loads.deterministic_loads(one_rev(loads)).resultants
    f_l = res[:, 0]
    # homogeneous face, fluctuation off: every cutter has a constant force, F_L is constant
    assert np.ptp(f_l) < 1e-9 * f_l[0]
    expected = np.sum(loads.normal_table[:, 0] * np.cos(loads.layout.tilt))
    assert f_l[0] == pytest.approx(expected, rel=1e-12)
    head_r = loads.machine.cutterhead.diameter / 2
    moment = np.hypot(res[:, 2], res[:, 3]) / (f_l * head_r)
    radial = np.hypot(res[:, 4], res[:, 5]) / f_l
    assert moment.max() < 0.02 and radial.max() < 0.02
    # the check can fail: the same cutters all at one phase are far from balanced
    lay = loads.layout
    bad = CutterLayout(lay.radius, np.zeros(len(lay)), lay.tilt, lay.kind, lay.body)
    res_bad = CutterLoads(machine_with([HARD]), bad).deterministic_loads(one_rev(loads)).resultants
    assert (np.hypot(res_bad[:, 2], res_bad[:, 3]) / (res_bad[:, 0] * head_r)).min() > 0.3


def test_soft_over_hard_face():
    m = Machine()  # default geology: 60 MPa above the axis over 150 MPa below
    assert [z.name for z in m.loads.geology.zones] == ["soft", "hard"]
    mixed = CutterLoads(m).mean_loads().resultants
    soft = CutterLoads(machine_with([SOFT])).mean_loads().resultants
    hard = CutterLoads(machine_with([HARD])).mean_loads().resultants
    assert soft[0] < mixed[0] < hard[0]
    assert mixed[0] == pytest.approx(0.5 * (soft[0] + hard[0]), rel=0.02)
    # M_X = sum F_n*r*sin(theta): the harder lower half (sin < 0) pushes harder on the rock, so
    # M_X < 0 (and the load on the machine, -M_X about +X, tilts the lower part back). Its size
    # is of the order of the thrust difference times the mean lever arm r*|sin| ~ 0.4 R.
    head_r = m.cutterhead.diameter / 2
    assert mixed[2] < -0.1 * (hard[0] - soft[0]) * head_r
    assert abs(mixed[3]) < 0.02 * abs(mixed[2])  # left-right symmetric face: M_Y ~ 0
    # the rolling forces of the lower half dominate: F_X = -sum F_r*sin(theta) > 0
    assert mixed[4] > 0
    swapped = [Zone(name="hard", bottom=0, top=1e3, ucs=150e6, uts=12.5e6),
               Zone(name="soft", bottom=-1e3, top=0, ucs=60e6, uts=6e6)]
    flipped = CutterLoads(machine_with(swapped)).mean_loads().resultants
    assert flipped[2] == pytest.approx(-mixed[2], rel=0.02)


def test_tilted_gauge_cutters_penetrate_the_inclined_profile(default_loads):
    # the face profile under a cutter tilted by beta is inclined by beta: an advance p per rev
    # is a normal penetration p*cos(beta) (the CSM forces act along the cutter's own axis)
    lay, cut = default_loads.layout, default_loads.machine.loads.cutters
    p = default_loads.penetration
    assert p == pytest.approx(3.0 / (5.6 * 60))  # 3 m/h at 5.6 rpm = 8.9 mm/rev
    zone = default_loads.machine.loads.geology.zones[1]
    k = len(lay) - 1  # outermost gauge cutter, 60 deg
    ref = csm_forces(cut.disc_radius, cut.tip_width, cut.face_spacing, p * math.cos(lay.tilt[k]),
                     zone.ucs, zone.uts)
    assert default_loads.normal_table[k, 1] == pytest.approx(ref.normal, rel=1e-12)
    face = csm_forces(cut.disc_radius, cut.tip_width, cut.face_spacing, p, zone.ucs, zone.uts)
    assert default_loads.normal_table[20, 1] == pytest.approx(face.normal, rel=1e-12)


def _reference_resultants(loads: CutterLoads, t: np.ndarray):
    """Plain-numpy resultants from docs/model.md §8's sums, and the cutters' zone and body."""
    lay = loads.layout
    theta = lay.phase[None, :] + loads.omega * t[:, None]
    y = lay.radius * np.sin(theta)
    zone = loads.zones.zone_of(y)
    assert np.all(zone >= 0)
    g = loads.fluctuation.factors(t)
    k = np.arange(len(lay))
    fn = loads.normal_table[k, zone] * g
    fr = loads.rolling_table[k, zone] * g
    fa, frad = fn * np.cos(lay.tilt), fn * np.sin(lay.tilt)
    r, c, s = lay.radius, np.cos(theta), np.sin(theta)
    res = np.column_stack([
        fa.sum(1), (fr * r).sum(1), (fa * r * s).sum(1), -(fa * r * c).sum(1),
        (-fr * s + frad * c).sum(1), (fr * c + frad * s).sum(1)])
    return res, fa, frad, fr, theta


def test_resultants_match_the_formulas(default_loads):
    t = np.sort(np.random.default_rng(1).uniform(0, 30, 500))
    got = default_loads.body_loads(t).resultants
    ref = _reference_resultants(default_loads, t)[0]
    assert np.allclose(got, ref, rtol=1e-10, atol=1e-6 * np.abs(ref).max())


def test_layered_face_matches_the_formulas():
    # thin layers whose boundaries graze the top and bottom of cutters' circles (0.2 mm below
    # y = r): the kernel's once-per-block zone look-up must see the short excursions
    lay = default_layout()
    picks = lay.radius[5::5]
    bounds = np.sort(np.concatenate([picks - 2e-4, -(picks - 2e-4), [-1e3, 1e3]]))
    zones = [Zone(name=f"z{i}", bottom=lo, top=hi, ucs=(60e6 if i % 2 else 150e6),
                  uts=(6e6 if i % 2 else 12.5e6))
             for i, (lo, hi) in enumerate(itertools.pairwise(bounds))]
    loads = CutterLoads(machine_with(zones))
    t = np.arange(0.0, loads.revolution_period, 1e-3)
    got = loads.body_loads(t).resultants
    ref = _reference_resultants(loads, t)[0]
    assert np.allclose(got, ref, rtol=1e-10, atol=1e-6 * np.abs(ref).max())


def test_body_loads_balance_the_resultants(default_loads):
    t = np.linspace(0, 20, 2001)
    b = default_loads.body_loads(t)
    psi = default_loads.split_azimuths
    e_t = np.column_stack([-np.sin(psi), np.cos(psi)])
    e_r = np.column_stack([np.cos(psi), np.sin(psi)])
    split_xy = b.splits[:, :, :1] * e_t + b.splits[:, :, 1:2] * e_r  # (nt, ns, 2) global
    force = b.center[:, :3] + np.concatenate(
        [split_xy.sum(1), b.splits[:, :, 2].sum(1, keepdims=True)], axis=1)
    # total load on the machine = minus (F_X, F_Y, F_L)
    assert np.allclose(force, -b.resultants[:, [4, 5, 0]], rtol=0, atol=1e-8 * b.resultants[:, 0].max())
    # moments about the origin, split forces at their points a_i = a_L*e_r(psi_i)
    pts = default_loads.split_points
    f3 = np.concatenate([split_xy, b.splits[:, :, 2:3]], axis=2)
    moment = b.center[:, 3:] + np.cross(pts[None], f3).sum(1)
    scale = b.resultants[:, 0].max() * 4.3
    assert np.allclose(moment, -b.resultants[:, [2, 3, 1]], rtol=0, atol=1e-8 * scale)
    # torque: center rz + a_L * sum(tau) = -T_L, exactly
    torque = b.center[:, 5] + default_loads.split_radius * b.splits[:, :, 0].sum(1)
    assert np.allclose(torque, -b.resultants[:, 1], rtol=1e-12)
    # split loads are the cutters' reaction forces (the rock pushes them back: z < 0)
    assert np.all(b.splits[:, :, 2] < 0)


def test_split_loads_are_the_cutters_in_each_sector(default_loads):
    # at t = 0 the kernel's per-split sums must use the assignment of CutterLayout.body
    lay = default_loads.layout
    t = np.array([0.0, 3.3])
    b = default_loads.body_loads(t)
    _, fa, _, _, theta = _reference_resultants(default_loads, t)
    from tbmdyn.excitation import assign_bodies
    for row in range(2):
        body = assign_bodies(lay.radius, theta[row], default_loads.machine.cutterhead)
        if row == 0:
            assert np.array_equal(body, lay.body)
        for i in range(1, default_loads.n_splits + 1):
            assert b.splits[row, i - 1, 2] == pytest.approx(-fa[row, body == i].sum(), rel=1e-12)
    # the loads move between splits as the cutters pass: split 1 (upper) is not constant
    z1 = default_loads.deterministic_loads(one_rev(default_loads)).splits[:, 0, 2]
    assert np.ptp(z1) > 0.05 * abs(z1.mean())


def test_no_splits_puts_everything_on_the_center():
    loads = CutterLoads(machine_with(split_count=0, split_azimuths_deg=[]))
    b = loads.body_loads(np.linspace(0, 5, 101))
    assert b.splits.shape == (101, 0, 3)
    assert np.allclose(b.center, -b.resultants[:, [4, 5, 0, 2, 3, 1]], rtol=1e-12, atol=1e-6)


def test_mean_loads_and_labels(default_loads):
    mean = default_loads.mean_loads()
    assert mean.center.shape == (6,) and mean.splits.shape == (4, 3) and mean.instant
    det = default_loads.deterministic_loads(one_rev(default_loads, 7200))
    assert np.allclose(mean.resultants, det.resultants.mean(0), rtol=1e-3,
                       atol=1e-3 * det.resultants[:, 0].mean())
    labels = ["ring.z", "center.z", "split3.tau", "center.rz"]
    gen = mean.generalized(labels)
    assert gen.shape == (4,) and gen[0] == 0 and gen[1] == mean.center[2]
    assert gen[2] == mean.splits[2, 0] and gen[3] == mean.center[5]
    series = default_loads.body_loads(np.array([0.0, 1.0])).generalized(labels)
    assert series.shape == (2, 4) and series[1, 3] == default_loads.body_loads(
        np.array([1.0])).center[0, 5]
    assert mean.dof_labels()[:3] == ["split1.tau", "split1.mu", "split1.z"]
    # the mean torque is what the drive delivers: below the 3440 kW installed power
    power = mean.resultants[1] * default_loads.omega
    assert 0.3 * 3.44e6 < power < 3.44e6


# --- zones -------------------------------------------------------------------------------------

def test_zones_must_cover_the_face():
    gap = [Zone(name="a", bottom=0.5, top=10, ucs=1e8, uts=1e7),
           Zone(name="b", bottom=-10, top=0, ucs=1e8, uts=1e7)]
    with pytest.raises(InputError) as err:
        CutterLoads(machine_with(gap))
    assert err.value.key == "loads.geology.zones"
    assert "+0.000" in str(err.value) and "+0.500" in str(err.value)
    short = [Zone(name="a", bottom=-4.0, top=4.0, ucs=1e8, uts=1e7)]  # face radius 4.265 m
    with pytest.raises(InputError, match="do not cover"):
        FaceZones.from_zones(short, 4.265)
    # first listed zone wins where zones overlap
    over = FaceZones.from_zones([Zone(name="lens", bottom=-1, top=1, ucs=2e8, uts=1e7), HARD], 4.3)
    assert list(over.zone_of([-2.0, 0.0, 0.99, 1.0])) == [1, 0, 0, 1]


# --- fluctuation -------------------------------------------------------------------------------

def test_fluctuation_statistics():
    cov, tau = 0.5, 0.05
    fl = Fluctuation(40, cov, tau, seed=7)
    t = np.arange(0.0, 600 * tau, 1.3e-3)  # not on the grid: includes the interpolation
    f = fl.factors(t)
    # 40 cutters x 600 correlation times: sampling errors ~1 %; linear interpolation between
    # grid nodes lowers the CoV by < 1 %
    assert f.mean() == pytest.approx(1.0, abs=0.015)
    assert (f.std() / f.mean()) == pytest.approx(cov, rel=0.04)
    assert np.all(f > 0)
    # log-space autocorrelation at lag tau ~ exp(-1): estimate the correlation time
    x = np.log(f) - np.log(f).mean(0)
    lag = round(tau / 1.3e-3)
    rho = np.sum(x[lag:] * x[:-lag]) / np.sum(x * x)
    tau_est = lag * 1.3e-3 / -math.log(rho)
    assert tau_est == pytest.approx(tau, rel=0.1)
    # and a clearly different correlation time is distinguishable
    f_slow = Fluctuation(40, cov, 4 * tau, seed=7).factors(t)
    xs = np.log(f_slow) - np.log(f_slow).mean(0)
    assert np.sum(xs[lag:] * xs[:-lag]) / np.sum(xs * xs) > 0.7


def test_fluctuation_is_reproducible_and_seeded():
    t = np.linspace(0, 12, 5000)
    a = Fluctuation(5, 0.2, 0.05, seed=3).factors(t)
    b = Fluctuation(5, 0.2, 0.05, seed=3).factors(t)
    c = Fluctuation(5, 0.2, 0.05, seed=4).factors(t)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    # a value depends only on its time: single times, reversed order and restarts agree
    fl = Fluctuation(5, 0.2, 0.05, seed=3)
    assert np.array_equal(fl.factors(t[4000:4001]), a[4000:4001])
    assert np.array_equal(fl.factors(t[10:20]), a[10:20])  # back in time: regenerated
    assert np.array_equal(fl.factors(t[::-1]), a[::-1])
    assert np.array_equal(Fluctuation(5, 0.0, 0.05, seed=3).factors(t), np.ones((5000, 5)))


def test_fluctuation_is_stationary_from_its_first_node_and_across_blocks():
    """The log-space OU stream x starts in its stationary law and carries its state over every block
    boundary. Over N = 4000 cutters (independent streams): the variance of x at the first node, and at
    nodes in later blocks, is sigma^2 = ln(1 + cov^2) (standard error sqrt(2 / N) = 2.2 %: 12 %
    allowed, > 5 errors); the correlation of consecutive nodes across each block boundary is the
    one-node OU factor a = exp(-h / tau) = exp(-1/20) (its standard error (1 - a^2) / sqrt(N) ~ 0.0015:
    0.01 allowed). Blocks of 64 nodes, so that four boundaries fall in the first 300 nodes."""
    cov, tau, n = 0.3, 0.1, 4000
    fl = Fluctuation(n, cov, tau, seed=11, block_nodes=64, cache=None)
    first, nodes = fl.window(0.0, 299 * fl.spacing)
    assert first == 0 and nodes.shape[0] >= 300
    sigma2 = math.log1p(cov**2)
    x = np.log(nodes) + 0.5 * sigma2
    for node in (0, 1, 63, 64, 128, 192, 256, 299):
        assert x[node].var() == pytest.approx(sigma2, rel=0.12), node
    a = math.exp(-fl.spacing / tau)
    assert a == pytest.approx(math.exp(-1 / 20))
    for boundary in (64, 128, 192, 256):
        rho = np.corrcoef(x[boundary - 1], x[boundary])[0, 1]
        assert rho == pytest.approx(a, abs=0.01), boundary
        rho_inside = np.corrcoef(x[boundary - 2], x[boundary - 1])[0, 1]  # as inside a block
        assert rho_inside == pytest.approx(a, abs=0.01), boundary


def test_fluctuation_read_forward_through_many_blocks_matches_a_fresh_stream():
    """Windows read forward (old blocks dropped as the stream moves on, the retained blocks'
    numbering kept) give, block after block, the nodes a fresh stream gives for the same range:
    first node and values, bitwise, over ten blocks of 64 nodes."""
    fl = Fluctuation(3, 0.4, 0.05, seed=5, block_nodes=64, cache=None)
    h = fl.spacing
    for lo in range(0, 640, 50):  # windows of 51 nodes, each starting later than the last
        first, nodes = fl.window(lo * h, (lo + 50) * h)
        ref_first, ref = Fluctuation(3, 0.4, 0.05, seed=5, block_nodes=64, cache=None).window(lo * h, (lo + 50) * h)
        assert first == ref_first == (lo // 64) * 64, lo
        np.testing.assert_array_equal(nodes, ref)
        whole = Fluctuation(3, 0.4, 0.05, seed=5, block_nodes=64, cache=None).window(0.0, (lo + 50) * h)[1]
        np.testing.assert_array_equal(nodes, whole[first:first + len(nodes)])


def test_loads_do_not_depend_on_chunking():
    loads_a, loads_b = CutterLoads(Machine()), CutterLoads(Machine())
    t = np.arange(0, 250_000) * 1e-4  # 25 s: spans several fluctuation blocks
    whole = loads_a.body_loads(t)
    cuts = [0, 1, 777, 65536, 65537, 131072, 200_000, t.size]
    parts = [loads_b.body_loads(t[i:j]) for i, j in itertools.pairwise(cuts)]
    for name in ("center", "splits", "resultants"):
        assert np.array_equal(getattr(whole, name),
                              np.concatenate([getattr(p, name) for p in parts]))
    # another seed gives other loads; cov = 0 gives the deterministic loads exactly
    other = Machine()
    other.loads.seed = 1
    assert not np.allclose(CutterLoads(other).body_loads(t[:1000]).center, whole.center[:1000])
    flat = CutterLoads(machine_with(cov=0.0))
    assert np.array_equal(flat.body_loads(t[:1000]).center,
                          flat.deterministic_loads(t[:1000]).center)


# --- CSV readers -------------------------------------------------------------------------------

def test_layout_csv_roundtrip(tmp_path):
    lay = default_layout()
    path = tmp_path / "cutters.csv"
    lay.write_csv(path)
    back = read_layout_csv(path)
    assert np.allclose(back.radius, lay.radius, atol=1e-6)
    assert np.allclose(back.phase, lay.phase, atol=1e-7)
    assert np.allclose(back.tilt, lay.tilt, atol=1e-7)
    assert list(back.kind) == list(lay.kind) and np.array_equal(back.body, lay.body)
    shipped = read_layout_csv(DATA / "example_cutters.csv")
    assert len(shipped) == len(lay)
    # a machine that names the file uses it
    m = Machine()
    m.loads.cutters.layout = str(path)
    assert np.allclose(CutterLoads(m).layout.radius, back.radius)


def test_layout_csv_without_kind(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("# my cutters\nradius_m,phase_deg,tilt_deg\n0.1,0,0\n\n3.0,90,0\n4.2,180,40\n")
    lay = read_layout_csv(path)
    assert list(lay.kind) == ["center", "face", "gauge"]
    assert list(lay.body) == [0, 1, 2]


@pytest.mark.parametrize(("text", "line", "match"), [
    ("radius_m,phase_deg\n1,2\n", 1, "lacks column"),
    ("radius_m,phase_deg,tilt_deg,extra\n1,2,3,4\n", 1, "unknown column"),
    ("radius_m,phase_deg,tilt_deg\n1,0,0\n1.5,x,0\n", 3, "phase_deg: not a number"),
    ("radius_m,phase_deg,tilt_deg\n1,0,0\n\n-1,0,0\n", 4, "negative radius"),
    ("radius_m,phase_deg,tilt_deg\n4.5,0,0\n", 2, "beyond the cutterhead"),
    ("radius_m,phase_deg,tilt_deg\n1,0\n", 2, "2 fields"),
    ("radius_m,phase_deg,tilt_deg\n1,0,95\n", 2, "tilt_deg"),
    ("radius_m,phase_deg,tilt_deg\n1,0,nan\n", 2, "finite"),
    ("radius_m,phase_deg,tilt_deg,kind\n1,0,0,disc\n", 2, "unknown kind"),
])
def test_layout_csv_errors_name_file_and_line(tmp_path, text, line, match):
    path = tmp_path / "bad_layout.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_layout_csv(path)
    msg = str(err.value)
    assert "bad_layout.csv" in msg and f"line {line}" in msg


def test_layout_csv_empty_and_missing(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("radius_m,phase_deg,tilt_deg\n")
    with pytest.raises(InputError, match=r"empty\.csv: no cutters"):
        read_layout_csv(path)
    with pytest.raises(InputError, match="not found"):
        read_layout_csv(tmp_path / "nope.csv")


def test_series_loads(tmp_path):
    path = tmp_path / "series.csv"
    path.write_text("t,F_L,T_L,M_X,M_Y,F_X,F_Y\n"
                    "0,1e7,3e6,1e5,-2e5,1e4,2e4\n"
                    "2,2e7,5e6,3e5,-2e5,3e4,0\n")
    t, vals = read_series_csv(path)
    assert t.tolist() == [0.0, 2.0] and vals.shape == (2, 6)
    m = Machine(loads=Loads(source="series", series_file=str(path)))
    loads = make_loads(m)
    assert isinstance(loads, SeriesLoads)
    b = loads.body_loads(np.array([-1.0, 1.0, 5.0]))
    assert b.resultants[:, 0].tolist() == [1e7, 1.5e7, 2e7]  # held outside, linear inside
    # center: x=-F_X, y=-F_Y, z=-F_L, rx=-M_X, ry=-M_Y, rz=-T_L
    assert b.center[1].tolist() == [-2e4, -1e4, -1.5e7, -2e5, 2e5, -4e6]
    assert b.splits.shape == (3, 4, 3) and not b.splits.any()
    mean = loads.mean_loads()
    assert mean.resultants[0] == pytest.approx(1.5e7)
    assert mean.center[2] == pytest.approx(-1.5e7) and mean.splits.shape == (4, 3)
    # columns may come in any order
    path.write_text("F_L,t,T_L,M_X,M_Y,F_X,F_Y\n5,0,1,2,3,4,6\n")
    assert read_series_csv(path)[1].tolist() == [[5, 1, 2, 3, 4, 6]]
    assert isinstance(make_loads(Machine()), CutterLoads)
    shipped = SeriesLoads.from_csv(DATA / "example_loads.csv")
    assert shipped.t.size > 10 and shipped.mean_loads().resultants[0] > 1e6


@pytest.mark.parametrize(("text", "line", "match"), [
    ("t,F_L,T_L,M_X,M_Y,F_X\n0,1,2,3,4,5\n", 1, "lacks column"),
    ("0,1,2,3,4,5,6\n", 1, "lacks column"),  # header required
    ("t,F_L,T_L,M_X,M_Y,F_X,F_Y\n0,1,2,3,4,5,6\n1,1,2,3,4,5,6\n1,1,2,3,4,5,6\n", 4,
     "does not increase"),
    ("t,F_L,T_L,M_X,M_Y,F_X,F_Y\n0,1,2,3,4,5,6\n# note\n1,1,two,3,4,5,6\n", 4, "T_L: not a number"),
    ("t,F_L,T_L,M_X,M_Y,F_X,F_Y\n0,1,2,3,4,5\n", 2, "6 fields"),
    ("t,F_L,T_L,M_X,M_Y,F_X,F_Y,F_Z\n0,1,2,3,4,5,6,7\n", 1, "unknown column"),
])
def test_series_csv_errors_name_file_and_line(tmp_path, text, line, match):
    path = tmp_path / "bad_series.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_series_csv(path)
    msg = str(err.value)
    assert "bad_series.csv" in msg and f"line {line}" in msg


def test_csv_repeated_column_is_an_error(tmp_path):
    # the layout reader used to take the last of two same-named columns silently
    path = tmp_path / "dup.csv"
    path.write_text("radius_m,phase_deg,tilt_deg,radius_m\n1,0,0,2\n")
    with pytest.raises(InputError, match="repeats column 'radius_m'") as err:
        read_layout_csv(path)
    assert "dup.csv" in str(err.value) and "line 1" in str(err.value)


def test_csv_with_byte_order_mark(tmp_path):
    # spreadsheet programs write UTF-8 CSV with a BOM: the first column must still be found
    layout = tmp_path / "excel_layout.csv"
    layout.write_text("\ufeffradius_m,phase_deg,tilt_deg\n1,0,0\n", encoding="utf-8")
    assert read_layout_csv(layout).radius.tolist() == [1.0]
    series = tmp_path / "excel_series.csv"
    series.write_text("\ufefft,F_L,T_L,M_X,M_Y,F_X,F_Y\n0,1,2,3,4,5,6\n", encoding="utf-8")
    assert read_series_csv(series)[1].tolist() == [[1, 2, 3, 4, 5, 6]]
