"""Lattice sums against closed forms: nearest-neighbour springs, Cauchy relation, §3.2 binding energies."""

import math

import numpy as np
import pytest

from ljworkflow import lattice
from ljworkflow.errors import InfeasibleTargets
from ljworkflow.potentials import LJnm, Morse

SIGMA_12_6 = 2 ** (1 / 6)


def test_first_shell_only_matches_central_spring_network():
    """Cut inside the second shell: fcc C11 = 2k/a, C12 = C44 = k/a (a = cube edge); hex lambda = mu = sqrt3 k/4."""
    p = LJnm(1.0, 1.0, 12, 6)
    k = p.stiffness
    el = lattice.elastic_constants(p, 1.2, "fcc")
    assert el.spacing == pytest.approx(1.0, abs=1e-12)
    a = math.sqrt(2.0)
    assert (el.C11, el.C12, el.C44) == pytest.approx((2 * k / a, k / a, k / a), rel=1e-12)
    assert el.young_100 == pytest.approx((el.C11 - el.C12) * (el.C11 + 2 * el.C12) / (el.C11 + el.C12), rel=1e-12)
    hx = lattice.elastic_constants(p, 1.2, "hex")
    lam = math.sqrt(3) * k / 4
    assert (hx.C11, hx.C12, hx.C44) == pytest.approx((3 * lam, lam, lam), rel=1e-12)
    assert hx.poisson == pytest.approx(1 / 3, rel=1e-12)  # 2D Cauchy solid
    assert hx.young == pytest.approx(8 * lam / 3, rel=1e-12)


@pytest.mark.parametrize("pot", [LJnm(1, 1, 12, 6), LJnm(1, 1, 11.3, 5.7), Morse(1, 1, 6)])
def test_cauchy_relation_and_zero_pressure(pot):
    rc = pot.cutoff(0.02)
    el = lattice.elastic_constants(pot, rc, "fcc")
    assert el.spacing < pot.r0  # farther shells pull the lattice in
    assert el.C12 == pytest.approx(el.C44, rel=1e-10)  # central forces, zero stress
    vec = lattice.neighbour_vectors("fcc", rc / el.spacing) * el.spacing
    d = np.linalg.norm(vec, axis=1)
    assert abs(np.sum(pot.force(d) * d)) < 1e-9 * len(d) * abs(pot.f_min)
    iso = el.moduli()
    assert iso["bulk"] == pytest.approx((el.C11 + 2 * el.C12) / 3, rel=1e-12)
    assert iso["shear_reuss"] <= iso["shear"] <= iso["shear_voigt"]
    assert 0.24 < iso["poisson"] < 0.3  # fcc is anisotropic: VRH nu ~ 0.27, the isotropic Cauchy value is 1/4


def test_binding_energies_of_section_3_2():
    """Unrelaxed fcc 12-6 with rc = 2.5 sigma: 14.9 eps (bulk), 10.6 eps ((111) surface), not eps."""
    p = LJnm(1.0, SIGMA_12_6)
    bulk = lattice.extraction_energy(p, 2.5, "fcc", "bulk")
    surf = lattice.extraction_energy(p, 2.5, "fcc", "surface")
    assert bulk == pytest.approx(14.93, abs=0.01)
    assert surf == pytest.approx(10.60, abs=0.01)
    assert lattice.extraction_energy(p, 2.5, "fcc", "100") < surf  # fewer bonds on (100)
    # first shell only: 12 and 9 bonds of depth eps (shifted energy at rc)
    q = LJnm(1.0, 1.0)
    assert lattice.extraction_energy(q, 1.2, "fcc", "bulk") == pytest.approx(12 * (1 + q.energy(1.2)), rel=1e-12)
    assert lattice.extraction_energy(q, 1.2, "fcc", "surface") == pytest.approx(9 * (1 + q.energy(1.2)), rel=1e-12)
    assert lattice.extraction_energy(q, 1.2, "hex", "surface") == pytest.approx(4 * (1 + q.energy(1.2)), rel=1e-12)


def test_collapse_and_runaway_cutoff_detected():
    with pytest.raises(InfeasibleTargets, match="collapses"):
        p = LJnm(1, 1, 4, 2)
        lattice.equilibrium_spacing(p, p.cutoff(0.02))
    with pytest.raises(InfeasibleTargets, match="neighbours per particle"):
        p = LJnm(1, 1, 2, 1)
        lattice.equilibrium_spacing(p, p.cutoff(0.02))
    with pytest.raises(InfeasibleTargets, match="no bonds"):
        lattice.equilibrium_spacing(LJnm(1, 1), 0.9)


@pytest.mark.parametrize("packing, neighbours", [("fcc", 12), ("hex", 6)])
def test_lattice_points_are_the_packing_at_its_spacing(packing, neighbours):
    """lattice.points: every nearest-neighbour distance is the spacing (to 1e-12), and a site at
    the centre has the packing's 12 (fcc) / 6 (hexagonal) neighbours at it and none nearer."""
    from scipy.spatial import cKDTree

    spacing = 0.37
    p = lattice.points(packing, spacing, 3)
    assert p.shape == ((4 * 7**3, 3) if packing == "fcc" else (7**2, 3))
    if packing == "hex":
        assert np.all(p[:, 2] == 0)
    tree = cKDTree(p)
    d, _ = tree.query(p, k=2)
    np.testing.assert_allclose(d[:, 1], spacing, rtol=0, atol=1e-12)
    centre = int(np.argmin(np.linalg.norm(p, axis=1)))
    assert np.linalg.norm(p[centre]) == 0.0
    ring = np.linalg.norm(p - p[centre], axis=1)
    ring = ring[ring > 0]
    assert np.sum(np.abs(ring - spacing) < 1e-12) == neighbours and ring.min() > spacing - 1e-12
