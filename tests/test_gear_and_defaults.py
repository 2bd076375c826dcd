"""The smaller physics defects of issue 9 point 4: each test fails on the old behaviour."""

import math

import numpy as np
import pytest

from tbmdyn import api
from tbmdyn.analysis.modal import modal_analysis
from tbmdyn.errors import InputError
from tbmdyn.machine.derived import contact_ratio, derive
from tbmdyn.machine.describe import parameter_rows
from tbmdyn.machine.loader import load_machine
from tbmdyn.model.tbm import build_tbm


def test_contact_ratio_from_the_gear_geometry():
    machine = load_machine()
    assert machine.drive.contact_ratio is None
    eps = derive(machine).contact_ratio
    # by hand: r_a1 = 0.176, r_b1 = 0.154 cos 20, r_a2 = 1.892, r_b2 = 1.914 cos 20, a = 1.76 m
    a = math.radians(20.0)
    path = (math.sqrt(0.176**2 - (0.154 * math.cos(a)) ** 2) - math.sqrt(1.892**2 - (1.914 * math.cos(a)) ** 2)
            + 1.76 * math.sin(a))
    assert eps == pytest.approx(path / (math.pi * 0.022 * math.cos(a)), rel=1e-12)
    assert eps == pytest.approx(1.77, abs=0.005)  # the old fixed value was 1.6


def test_contact_ratio_profile_shift_external_gear_and_override():
    base = derive(load_machine()).contact_ratio
    shifted = derive(load_machine(overrides=["drive.pinion_profile_shift=0.3"])).contact_ratio
    assert shifted != pytest.approx(base, abs=1e-3)
    # an external pair of the same teeth, by the external formula
    ext = load_machine(overrides=['drive.ring_gear="external"'])
    a = math.radians(20.0)
    r1, r2, m = 0.154, 1.914, 0.022
    path = (math.sqrt((r1 + m) ** 2 - (r1 * math.cos(a)) ** 2) + math.sqrt((r2 + m) ** 2 - (r2 * math.cos(a)) ** 2)
            - (r1 + r2) * math.sin(a))
    assert contact_ratio(ext) == pytest.approx(path / (math.pi * m * math.cos(a)), rel=1e-12)
    # zero shift sum of an internal pair with equal shifts keeps the working angle
    same = load_machine(overrides=["drive.pinion_profile_shift=0.2", "drive.ring_profile_shift=0.2"])
    assert contact_ratio(same) > 1.0
    assert derive(load_machine(overrides=["drive.contact_ratio=1.5"])).contact_ratio == 1.5
    rows = {r.path: r for r in parameter_rows(load_machine())}
    assert rows["drive.contact_ratio"].value == pytest.approx(base)


def test_mesh_phase_is_a_lag():
    tbm = build_tbm(load_machine())
    phi = np.radians(tbm.machine.drive.pinion_azimuths_deg)
    lag = np.mod(174 * phi / (2 * math.pi), 1.0)
    # the wave is frac(f t + phase): a lag of `lag` periods means phase = -lag (mod 1)
    np.testing.assert_allclose(np.mod(tbm.mesh_phases + lag, 1.0) % 1.0, 0.0, atol=1e-9)
    assert not np.allclose(tbm.mesh_phases, lag)  # the old lead


def test_meshes_in_tension_are_refused_in_one_line():
    machine = load_machine(overrides=['drive.line_of_action="negative"'])
    with pytest.raises(InputError) as err:
        api.simulate(machine, duration=0.01)
    text = str(err.value)
    assert "\n" not in text and "drive.line_of_action" in text and "tension" in text


def test_motor_inertia_calibrated_on_the_coupled_model():
    modes = modal_analysis(build_tbm(load_machine()).matrices)
    motors = [f for f, c in zip(modes.frequencies_hz, modes.classes, strict=True) if c.startswith("torsional: motors")]
    assert min(motors) == pytest.approx(8.8, abs=1e-3)  # the old 1340 kg m^2 gave 8.40 Hz


def test_optional_split_rotational_inertia():
    plain = build_tbm(load_machine())
    heavy = build_tbm(load_machine(overrides=["cutterhead.split_inertia_z=5000"]))
    i = plain.dofs.index("split1.tau")
    assert heavy.matrices.M[i, i] == pytest.approx(plain.matrices.M[i, i] + 5000 / 2.3**2)
    j = plain.dofs.index("split1.mu")
    assert heavy.matrices.M[j, j] == plain.matrices.M[j, j]
    assert heavy.derived.drive_inertia_at_motor > plain.derived.drive_inertia_at_motor
    f0 = modal_analysis(plain.matrices).frequencies_hz
    f1 = modal_analysis(heavy.matrices).frequencies_hz
    assert np.all(f1 <= f0 + 1e-9) and np.any(f1 < f0 - 1e-3)


def test_rock_zones_are_tagged_assumed():
    rows = [r for r in parameter_rows(load_machine()) if r.path.startswith("loads.geology.zones")
            and r.path.endswith(("ucs", "uts"))]
    assert rows and all(r.provenance.startswith("[assumed") for r in rows)
