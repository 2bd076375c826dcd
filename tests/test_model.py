"""Analytical cases built through the public model API (bodies and links), the same assembly path
the TBM goes through."""

import math

import numpy as np
import pytest
import scipy.linalg as sla

from tbmdyn.analysis.modal import modal_analysis
from tbmdyn.model import Body, LinearLink, Model, Spring, TorsionSpring
from tbmdyn.model.system import radial, tangential

REL = 1e-9


def test_single_spring_mass():
    m, k = 3.7, 2.9e6
    model = Model([Body.rigid("mass", m, dofs=("z",))], [Spring("ground", k, b="mass")])
    modes = modal_analysis(model.assemble())
    assert modes.frequencies_hz[0] == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=REL)


def test_two_mass_chain():
    # ground -k1- m1 -k2- m2: det(K - w^2 M) = 0 in closed form
    m1, m2, k1, k2 = 2.0, 5.0, 3.0e5, 7.0e5
    model = Model([Body.rigid("a", m1, dofs=("x",)), Body.rigid("b", m2, dofs=("x",))],
                  [Spring("g-a", k1, b="a", direction=(1, 0, 0)),
                   Spring("a-b", k2, a="a", b="b", direction=(1, 0, 0))])
    mats = model.assemble()
    np.testing.assert_allclose(mats.K, [[k1 + k2, -k2], [-k2, k2]], rtol=1e-15)
    # w^4 m1 m2 - w^2 (m1 k2 + m2 (k1 + k2)) + k1 k2 = 0
    a, b, c = m1 * m2, -(m1 * k2 + m2 * (k1 + k2)), k1 * k2
    w2 = sorted(((-b - math.sqrt(b * b - 4 * a * c)) / (2 * a), (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)))
    expected = np.sqrt(w2) / (2 * math.pi)
    modes = modal_analysis(mats)
    np.testing.assert_allclose(modes.frequencies_hz, expected, rtol=REL)
    # kinetic-energy share of each mass in each mode, by hand: the shape (1, r) with
    # r = (k1 + k2 - w^2 m1) / k2 from the first row of (K - w^2 M) phi = 0, so the shares are
    # m1 / (m1 + m2 r^2) and m2 r^2 / (m1 + m2 r^2) - not a normalisation the code could force
    for k, w2_k in enumerate(w2):
        r = (k1 + k2 - w2_k * m1) / k2
        share_a = m1 / (m1 + m2 * r * r)
        assert modes.energy_by_dof.iloc[k]["a.x"] == pytest.approx(share_a, rel=1e-9)
        assert modes.energy_by_dof.iloc[k]["b.x"] == pytest.approx(1 - share_a, rel=1e-9)


@pytest.mark.parametrize("internal", [True, False])
def test_free_gear_pair_torsional_frequency(internal):
    """w^2 = k_m (r_bp^2/I_p + r_bg^2/I_g) for a free pinion-gear pair (one rigid mode)."""
    alpha = math.radians(20)
    r_p, r_g, i_p, i_g, k_m = 0.154, 1.914, 1.98, 3099.0, 5e9
    az = math.radians(37.0)
    r_c = r_g - r_p if internal else r_g + r_p
    pinion = Body.polar("pinion", az, r_c, 0.0, {"rz": "spin"}, spin_inertia=i_p)
    gear = Body.rigid("gear", inertia=(1.0, 1.0, i_g), dofs=("rz",))
    n = math.cos(alpha) * tangential(az) + (1 if internal else -1) * math.sin(alpha) * radial(az)
    mesh = Spring("mesh", k_m, group="mesh", a="gear", b="pinion", direction=tuple(n),
                  point=tuple(r_g * radial(az)))
    modes = modal_analysis(Model([pinion, gear], [mesh]).assemble())
    r_bp, r_bg = r_p * math.cos(alpha), r_g * math.cos(alpha)
    expected = math.sqrt(k_m * (r_bp**2 / i_p + r_bg**2 / i_g)) / (2 * math.pi)
    assert modes.rigid.tolist() == [True, False]
    assert modes.frequencies_hz[1] == pytest.approx(expected, rel=REL)


def test_lever_arm_of_a_rigid_body_spring():
    """An axial spring at radius r on a body's rotation DOF gives rotational stiffness k r^2."""
    r, k, inertia = 1.9, 4e10, 2.0e3
    body = Body.rigid("disc", inertia=(inertia, inertia, 1.0), dofs=("rx",))
    model = Model([body], [Spring("s", k, b="disc", direction=(0, 0, 1), point=(0, r, 0))])
    assert model.assemble().K[0, 0] == pytest.approx(k * r**2, rel=1e-14)


def test_torsion_and_linear_link():
    model = Model([Body.rigid("a", inertia=(0, 0, 2.0), dofs=("rz",)),
                   Body.rigid("b", 4.0, dofs=("z",))],
                  [TorsionSpring("t", 10.0, b="a"),
                   LinearLink("l", 3.0, terms={"a.rz": 0.5, "b.z": -1.0})])
    K = model.assemble().K
    np.testing.assert_allclose(K, [[10 + 3 * 0.25, -1.5], [-1.5, 3.0]], rtol=1e-15)


def test_link_damping_uses_general_effective_mass():
    """c = 2 xi sqrt(m_e k), m_e = m_a m_b / (m_a + m_b) for two masses (Eq. 17)."""
    ma, mb, k, xi = 3.0, 6.0, 1e6, 0.05
    model = Model([Body.rigid("a", ma, dofs=("x",)), Body.rigid("b", mb, dofs=("x",))],
                  [Spring("ab", k, a="a", b="b", direction=(1, 0, 0))], {"structural": xi})
    mats = model.assemble()
    assert mats.c[0] == pytest.approx(2 * xi * math.sqrt(k * ma * mb / (ma + mb)), rel=1e-14)
    # the damped two-mass system has exactly the damping ratio xi in its elastic mode
    A = np.block([[np.zeros((2, 2)), np.eye(2)],
                  [-np.linalg.solve(mats.M, mats.K), -np.linalg.solve(mats.M, mats.C)]])
    lam = sla.eigvals(A)
    lam = lam[np.abs(lam) > 1e-6]
    assert -lam[0].real / abs(lam[0]) == pytest.approx(xi, rel=1e-9)


def test_invalid_bodies_and_links_are_refused():
    with pytest.raises(ValueError, match="needs mass"):
        Body.rigid("a", 0.0, dofs=("x",))
    with pytest.raises(ValueError, match="inertia"):
        Body.rigid("a", 1.0, dofs=("rz",))
    with pytest.raises(ValueError, match="positive"):
        Spring("s", -1.0, b="a")
    with pytest.raises(ValueError, match="unique"):
        Model([Body.rigid("a", 1.0, dofs=("x",))] * 2, [])


def test_damping_ratio_of_an_unknown_group_is_refused():
    # a misspelt group used to leave every link of the real group undamped, silently
    bodies = [Body.rigid("a", 1.0, dofs=("x",))]
    links = [Spring("g-a", 1e4, b="a", direction=(1, 0, 0))]
    with pytest.raises(ValueError, match=r"'structual'.*structural"):
        Model(bodies, links, {"structual": 0.02})
    c = Model(bodies, links, {"structural": 0.02}).assemble().C
    assert c[0, 0] == pytest.approx(2 * 0.02 * math.sqrt(1e4 * 1.0))


def test_link_directions_must_be_unit_vectors():
    # a non-unit direction used to scale the stiffness by its squared length, silently
    with pytest.raises(ValueError, match="unit vector"):
        Spring("s", 1e4, b="a", direction=(1, 1, 0))
    with pytest.raises(ValueError, match="unit vector"):
        TorsionSpring("t", 1e4, b="a", axis=(0, 0, 2))
