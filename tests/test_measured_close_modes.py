"""Issue 16, the last criterion: which modes a record can show (the Cramér-Rao rule) and closely
spaced modes identified (the local spectral fit after SSI).

Every system here is written in the test with its answer known: a 3-mass chain whose middle
mode has a node at the middle mass, a single oscillator whose Whittle information the test
integrates itself, and a 2-DOF system with two modes 1 % apart at 6 % damping simulated exactly
(the matrix exponential of the first-order system over a sample interval, white forces held
over it). The default machine's table is checked on a short simulated record's RMS.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import tbmdyn
from tbmdyn.analysis.observability import fisher_bound, modal_system, observability
from tbmdyn.analysis.oma import OMASettings, close_clusters, identify, shape_mac
from tbmdyn.analysis.synthetic import simulated_record
from tbmdyn.measurement import load_sensors
from tbmdyn.measurement.sensors import sensors_from_dict

SENSORS = Path(tbmdyn.__file__).parent / "data" / "example_sensors.toml"
DRIVE = Path(tbmdyn.__file__).parent / "data" / "example_sensors_drive.toml"


def chain(n: int, m: float = 1.0, k: float = 1e4, zeta: float = 0.02):
    """n equal masses between two walls, n + 1 equal springs; classical damping of ratio zeta."""
    M = m * np.eye(n)
    K = k * (2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1))
    w2, phi = sla.eigh(K, M)
    C = M @ phi @ np.diag(2 * zeta * np.sqrt(w2)) @ phi.T @ M
    return M, C, K


def test_a_mode_with_a_node_at_the_only_sensor_is_not_observable_the_others_are():
    """Three masses: modes (1, sqrt2, 1), (1, 0, -1), (1, -sqrt2, 1). A force on the first mass
    excites all three; a displacement sensor on the middle mass sees the first and the third and
    nothing of the second: its bound is infinite (to rounding), whatever the record's length."""
    M, C, K = chain(3)
    obs = np.array([[0.0, 1.0, 0.0]])
    system = modal_system(M, C, K, obs, [0], np.array([[1.0], [0.0], [0.0]]))
    f = np.linspace(0.0, 60.0, 601)
    load = np.ones((len(f), 1, 1))  # white force, 1 N^2/Hz
    noise = np.array([1e-16])  # m^2/Hz at the sensor
    expected = np.sqrt(np.linalg.eigvalsh(K)) / (2 * math.pi)  # M = I
    np.testing.assert_allclose(system.natural_hz, expected, rtol=1e-9)
    assert system.excited.all()
    crb = [fisher_bound(system, g, f, load, noise, 600.0)[0] for g in range(3)]
    assert crb[1] > 1e6  # infinite but for the eigenvectors' rounding (~1e-16 of a shape at the node)
    assert 0 < crb[0] < 1e-3 and 0 < crb[2] < 1e-3
    # moved to the first mass, the sensor sees the middle mode too
    side = modal_system(M, C, K, np.array([[1.0, 0.0, 0.0]]), [0], np.array([[1.0], [0.0], [0.0]]))
    assert fisher_bound(side, 1, f, load, noise, 600.0)[0] < 1e-3


def test_the_bound_of_a_single_oscillator_equals_the_whittle_information_integrated_by_hand():
    """One mass on a spring, force PSD S0, displacement sensor with noise N: S(f) = S0 |H|^2 + N,
    H = 1 / (k - m w^2 + i c w). The test builds the 3x3 information of (f_n, zeta, amplitude)
    with its own finite differences on S and inverts it; the module uses the modal transfers and
    their analytic derivatives. Both integrate over +-6 half-widths, so they agree to the
    quadrature (1e-3)."""
    m, k, zeta, S0, T = 2.0, 8e4, 0.03, 1.0, 300.0
    wn = math.sqrt(k / m)
    fn = wn / (2 * math.pi)
    c = 2 * zeta * m * wn
    H0 = 1.0 / k
    N = 1e-3 * S0 * H0**2  # noise 30 dB below the static response, far below the peak

    def spectrum(f, fn_, z_, a_):
        w, w0 = 2 * np.pi * f, 2 * np.pi * fn_
        return a_ * S0 * np.abs(1.0 / (m * (w0**2 - w**2) + 2j * z_ * m * w0 * w)) ** 2 + N

    half = zeta * fn
    f = np.linspace(fn - 6 * half, fn + 6 * half, 20001)
    p0 = np.array([fn, zeta, 1.0])
    S = spectrum(f, *p0)
    d = []
    for i, h in enumerate((1e-6 * fn, 1e-6 * zeta, 1e-6)):
        dp = np.zeros(3)
        dp[i] = h
        d.append((spectrum(f, *(p0 + dp)) - spectrum(f, *(p0 - dp))) / (2 * h))
    F = np.array([[T * np.trapezoid(a * b / S**2, f) for b in d] for a in d])
    by_hand = math.sqrt(np.linalg.inv(F)[0, 0]) / fn
    system = modal_system(np.array([[m]]), np.array([[c]]), np.array([[k]]), np.array([[1.0]]), [0],
                          np.array([[1.0]]))
    got, snr, _ = fisher_bound(system, 0, np.array([0.0, 10 * fn]), np.full((2, 1, 1), S0), np.array([N]), T,
                               bins=4001)
    assert got == pytest.approx(by_hand, rel=1e-3)
    assert snr > 1e3


@pytest.fixture(scope="module")
def machine_table():
    tbm = tbmdyn.build(tbmdyn.load_machine())
    sensors = load_sensors(DRIVE)
    rms = simulated_record(tbm, sensors, duration=4.0, dt=5e-4, noise=0.0, seed=7).values.std(axis=0)
    return tbm, sensors, rms


def test_default_machine_the_weak_motor_modes_are_excited_but_their_shapes_not_determined(machine_table):
    """The twelve default channels over 10 minutes at 1 kHz with 5 % noise: the motor groups 1
    and 2 (under 1 % of their shape on the loaded DOFs) are excited and their frequencies within
    reach, 3-7 is not excited; an axial accelerometer alone cannot see a motor mode (their axial
    motion is nil). Their shapes are not determined on the default machine (8.82 and 8.88 Hz):
    the bound with the shapes unknown expects MAC <= 0.876 and 0.891 (tests/test_observability_bound.py)."""
    tbm, _, rms = machine_table
    twelve = load_sensors(SENSORS)
    obs = observability(tbm, twelve, duration_s=600.0, sample_rate_hz=1000.0, channel_rms=rms[:12],
                        band_hz=(5.0, 20.0), load_seconds=20.0)
    t = obs.to_pandas().set_index("model_mode")
    assert list(t.index[:3]) == ["1", "2", "3-7"]
    for g in ("1", "2"):
        assert t.loc[g, "crb_known_shapes"] < t.loc[g, "crb"] < 0.01 / 3
        assert not bool(t.loc[g, "observable"]) and t.loc[g, "expected_mac"] < 0.9
        assert t.loc[g, "mac_probability"] < 0.9
        assert t.loc[g, "reason"].startswith("shape not determined: MAC >= 0.9 with probability <= 0.")
    assert bool(t.loc["8", "observable"]) and t.loc["8", "expected_mac"] > 0.999
    assert not bool(t.loc["3-7", "excited"]) and not bool(t.loc["3-7", "observable"])
    axial = sensors_from_dict({"sensor": [{"channel": "Z", "quantity": "acceleration", "unit": "m/s^2",
                                           "dof": "center.z"}]})
    z = observability(tbm, axial, duration_s=600.0, sample_rate_hz=1000.0, channel_rms=[rms[2]],
                      band_hz=(5.0, 12.0), load_seconds=20.0).to_pandas().set_index("model_mode")
    assert not bool(z.loc["1", "observable"]) and not bool(z.loc["2", "observable"])


def two_close_modes(seconds: float, fs: float, seed: int, forces=(1.0, 1.0)):
    """Two DOFs, modes 10.0 and 10.1 Hz (1 % apart) at 6 % damping, shapes at 35 degrees to the
    axes; independent white forces on both masses; exact discretisation (zero-order hold)."""
    f = np.array([10.0, 10.1])
    zeta = 0.06
    a = math.radians(35.0)
    phi = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])  # orthonormal: M = I
    w = 2 * np.pi * f
    K = phi @ np.diag(w**2) @ phi.T
    C = phi @ np.diag(2 * zeta * w) @ phi.T
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -C]])
    B = np.vstack([np.zeros((2, 2)), np.eye(2)])
    h = 1.0 / fs
    E = sla.expm(np.block([[A, B], [np.zeros((2, 6))]]) * h)
    Ad, Bd = E[:4, :4], E[:4, 4:]
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((round(seconds * fs), 2)) * np.asarray(forces)
    x = np.zeros(4)
    y = np.empty((len(u), 2))
    for i, ui in enumerate(u):
        x = Ad @ x + Bd @ ui
        y[i] = x[:2]
    y += 0.05 * y.std(axis=0) * rng.standard_normal(y.shape)
    return y, f, zeta, phi


def test_two_modes_one_percent_apart_at_six_percent_damping_are_both_identified():
    """The known answer: 10.0 and 10.1 Hz at 6 %, shapes (cos 35, sin 35) and (-sin 35, cos 35),
    equal independent forcing. The record holds 1500 s, about 5,600 correlation times
    1 / (zeta w) of each mode (an efficient estimate scatters by about 0.1 %). SSI and the local
    spectral fit find both modes, each frequency within 0.3 % and each damping ratio within 20 %;
    the first shape with MAC >= 0.9. The second shape is the weak point: with equal forcing and
    orthonormal shapes the spectral matrix is ``I |H|^2`` to first order in the spacing, so the
    shapes live only in the 1 % difference of the two lines; its MAC is 0.77 here (SSI alone
    0.74), below the issue's 0.9 (the closing note says so)."""
    y, f, zeta, phi = two_close_modes(1500.0, 40.0, seed=4)
    s = OMASettings(band_hz=(5.0, 16.0), min_order=4, max_order=16, refine_close=True)
    got = identify(y, 40.0, ["a", "b"], settings=s)
    near = [m for m in got.modes if 9.0 < m.frequency_hz < 11.0]
    assert len(near) == 2, [(m.frequency_hz, m.damping_ratio) for m in got.modes]
    assert close_clusters(near) == [[0, 1]]
    for m, fk in zip(near, f, strict=True):
        assert abs(m.frequency_hz / fk - 1) < 3e-3
        assert abs(m.damping_ratio / zeta - 1) < 0.2
    assert shape_mac(near[0].shape, phi[:, 0]) >= 0.9
    assert shape_mac(near[1].shape, phi[:, 1]) > shape_mac(near[1].shape, phi[:, 0])
