"""The "Against the paper" reasons are computed from the model (docs/model.md §12)."""

import numpy as np
import pytest

from tbmdyn import api
from tbmdyn.analysis.modal import modal_analysis
from tbmdyn.analysis.response import speed_loop_matrices
from tbmdyn.analysis.sensitivity import (
    compliance_shares,
    follow_modes,
    parameter_sensitivity,
    strain_energy_shares,
)
from tbmdyn.machine.loader import load_machine
from tbmdyn.model.tbm import build_tbm
from tbmdyn.report.paper import center_axial_reason, frequency_reasons


@pytest.fixture(scope="module")
def report():
    return api.modal(load_machine())


@pytest.fixture(scope="module")
def rows(report):
    return frequency_reasons(report)


def test_each_row_has_its_own_mode_of_its_class(report, rows):
    modes = [r["mode"] for r in rows]
    assert len(set(modes)) == len(modes)  # never one mode for two rows
    for r in rows[:2]:  # the gears-and-ring rows get modes of the motors, pinions and ring
        groups = report.modes.energy_by_group.iloc[r["mode"]]
        assert sum(groups.get(g, 0.0) for g in ("motor", "pinion", "ring")) >= 0.5


def test_named_links_and_parameters_hold_the_largest_shares(report, rows):
    shares = strain_energy_shares(report.modes, report.tbm.matrices)
    sens = parameter_sensitivity(report.tbm.machine)
    for r in rows:
        k = r["mode"]
        first_link = r["reason"].split("strain energy in ")[1].split(" ")[0]
        assert first_link == shares.iloc[k].idxmax()
        first_par = r["reason"].split("d ln f/d ln p: ")[1].split(" ")[0]
        assert first_par == sens.iloc[k].abs().idxmax()
    # the lateral 54 Hz mode: the main bearing's radial link holds most of it, not a_L or the mesh
    lateral = next(r for r in rows if "lateral" in r["ours"])
    assert lateral["links"].index[0].startswith("ring-shell.")
    assert abs(lateral["sensitivity"]["drive.mesh_stiffness"]) < 1e-3
    assert abs(lateral["sensitivity"]["cutterhead.split_radius"]) < 0.05


def test_sensitivity_matches_the_strain_energy_share_of_a_link_stiffness(report):
    """d ln f / d ln k = half the strain-energy share for a parameter that is one link kind's k."""
    sens = parameter_sensitivity(report.tbm.machine, ["drive.motor_shaft_stiffness"])
    shares = strain_energy_shares(report.modes, report.tbm.matrices)
    el = ~report.modes.rigid
    np.testing.assert_allclose(sens["drive.motor_shaft_stiffness"].to_numpy()[el],
                               0.5 * shares["motor-pinion.shaft"].to_numpy()[el], atol=2e-4)


def test_modes_followed_by_mac():
    base_m = load_machine()
    a = modal_analysis(build_tbm(base_m).matrices)
    b = modal_analysis(build_tbm(load_machine(overrides=["drive.motor_inertia=600"])).matrices)
    idx = follow_modes(a, b)
    assert sorted(idx) == list(range(a.n_modes))
    lateral = int(np.flatnonzero(np.isclose(a.frequencies_hz, 53.88, atol=0.05))[0])
    assert b.frequencies_hz[idx[lateral]] == pytest.approx(a.frequencies_hz[lateral], rel=1e-3)


def test_center_axial_reason_is_the_static_compliance(report):
    tbm = report.tbm
    _, K = speed_loop_matrices(tbm)
    c, shares = compliance_shares(tbm.matrices, K, "center.z")
    assert shares.sum() == pytest.approx(1.0, abs=1e-9)
    assert c == pytest.approx(2.94e-11, rel=0.01)
    text = center_axial_reason(tbm, 10.6e6)
    assert f"{0.85e-3 / c / 1e6:.1f} MN" in text and shares.index[0] in text
