"""Measurements against known answers: alignment, fits, drag formula, volume, regimes, moduli."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from ljworkflow import analysis, scenes
from ljworkflow.units import Scales


@pytest.fixture(scope="module")
def ball():
    spec = scenes.ObjectSpec(size=4.0)
    mat = scenes.builtin_material(spec)
    return scenes.builtin_object(spec, mat), mat


def test_aligned_rmsd_ignores_rigid_motion_and_sees_deformation(ball):
    model, _ = ball
    x = model.positions
    moved = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).apply(x) + [0.01, -0.2, 3.0]
    assert analysis.aligned_rmsd(moved, x) < 1e-7 * analysis.size(x, model.radii)  # MDAnalysis' float precision
    squashed = x * [1.1, 1.1, 1 / 1.21]  # volume-preserving flattening
    expected = math.sqrt(np.mean(np.sum((squashed - x) ** 2, axis=1)))
    assert analysis.aligned_rmsd(squashed, x) == pytest.approx(expected, rel=1e-6)
    assert analysis.aspect_ratio(squashed) / analysis.aspect_ratio(x) == pytest.approx(1 / 1.21 / 1.1, rel=0.05)


def test_free_fall_fit_and_langevin_formula_solve_the_ode():
    t = np.linspace(0, 0.3, 61)
    fit = analysis.free_fall(t, 2.0 + 0.5 * t - 0.5 * 9.81 * t**2)
    assert fit["acceleration"] == pytest.approx(-9.81, rel=1e-12)
    g, damp, v0 = 9.81, 0.05, 0.3
    sol = solve_ivp(lambda _, y: [y[1], -g - y[1] / damp], (0, t[-1]), [1.0, v0], t_eval=t, rtol=1e-11, atol=1e-12)
    assert np.allclose(analysis.langevin_fall(t, 1.0, v0, g, damp), sol.y[0], atol=1e-9)


def test_volume_of_a_ball_of_particles(ball):
    model, _ = ball
    model, mat = ball
    v = analysis.volume(model.positions, model.radii)
    # the particles stand for N Voronoi cells of a^3 / sqrt(2) (fcc); the implicit surface sits
    # one radius above the outer centres, measured +9.5 % on this 381-particle ball (a shell
    # of ~ r * area): an offset that cancels in relative changes
    from ljworkflow.lattice import equilibrium_spacing

    p = mat.pair(1, 1)
    cells = len(model) * equilibrium_spacing(p.potential, p.rc) ** 3 / math.sqrt(2.0)
    assert 1.0 < v / cells < 1.12
    # scaling the object scales its volume by s^3 (what the volume-change scene relies on)
    s = 1.1
    assert analysis.volume(model.positions * s, model.radii * s) / v == pytest.approx(s**3, rel=0.01)


def test_regime_classification(ball):
    model, _ = ball
    x, r = model.positions, model.radii
    assert analysis.regime(x, x + 1e-6 * np.sin(x), r)["regime"] == "elastic"
    assert analysis.regime(x, x * [1.3, 1.3, 1 / 1.69], r)["regime"] == "plastic"
    far = x.copy()
    far[: len(x) // 2] += [0, 0, 100 * r[0]]
    assert analysis.regime(x, far, r)["regime"] == "fragmentation"


def test_compression_fit_recovers_known_moduli():
    S = Scales(length=1e-3, energy=1e-6, mass=1e-6)
    strain = np.linspace(0, 0.01, 41)
    E, nu, area, h0, w0, omega, n = 50.0, 0.3, 64.0, 8.0, 8.0, 0.7, 100
    # the object pushes the top grip up (+z) and the bottom one down, on a tensile preload of 5
    th = {"h": h0 * (1 - strain), "f_top_z": E * strain * area - 5.0, "f_bottom_z": -E * strain * area + 5.0, "wx": w0 * (1 + nu * strain),
          "wy": w0 * (1 + nu * strain), "h_core": 4.0 * (1 - strain),
          "szz_core": -E * strain * n * omega,  # compressive: LAMMPS stress/atom is -P V per atom
          "n_core": np.full_like(strain, n), "wx_core": 3.0 * (1 + nu * strain), "wy_core": 3.0 * (1 + nu * strain)}
    out = analysis.compression(th, area, S, atom_volume=omega)
    assert out["young_modulus_plates"] == pytest.approx(E * S.pressure, rel=1e-9)
    assert out["poisson"] == pytest.approx(nu, rel=1e-9)
    assert out["young_modulus_interior"] == pytest.approx(E * S.pressure, rel=1e-9)
    assert out["poisson_interior"] == pytest.approx(nu, rel=1e-9)


def test_finite_size_limit_recovers_the_bulk_value():
    sizes = np.array([6.0, 8.0, 11.0, 14.0])
    assert analysis.finite_size_limit(sizes, 0.36 + 0.2 / sizes) == pytest.approx(0.36, rel=1e-12)
    assert analysis.finite_size_limit(sizes[:2], [0.39, 0.38]) == pytest.approx(0.35, rel=1e-12)


def test_area_of_discs_fills_enclosed_pores():
    r = 1e-3
    one = analysis.area(np.zeros((1, 3)), np.array([r]))
    assert one == pytest.approx(math.pi * r**2, rel=0.01)
    two = analysis.area(np.array([[0, 0, 0], [5 * r, 0, 0]]), np.full(2, r))
    assert two == pytest.approx(2 * math.pi * r**2, rel=0.01)
    # a ring of 24 touching discs on a circle of radius R: the empty middle is inside the outline
    R = 24 * r / math.pi
    phi = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    ring = np.stack([R * np.cos(phi), R * np.sin(phi), 0 * phi], 1)
    a = analysis.area(ring, np.full(24, r))
    assert math.pi * (R + r) ** 2 > a > math.pi * (R - r) ** 2 + 0.5 * 24 * math.pi * r**2


def test_frames_are_in_the_decks_coordinates(tmp_path):
    """A drop's contact test compares the lowest particle with the floor's level, both LAMMPS
    coordinates: frames must not shift the box to the origin as MDAnalysis does (the contact was
    never found while they did), and a step written twice is read once."""
    S = Scales(length=1e-3, energy=1e-6, mass=1e-6)
    (tmp_path / "manifest.json").write_text(json.dumps({"scales": S.to_dict()}))
    frame = ("ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS mm mm mm\n-5 5\n-6 4\n-7 3\n"
             "ITEM: ATOMS id type x y z radius\n2 1 1.0 0.0 -1.5 0.5\n1 1 0.5 0.25 -1.0 0.5\n")
    (tmp_path / "traj.lammpstrj").write_text("".join(frame.format(step=s) for s in (0, 10, 10, 20)))
    got = list(analysis.frames(tmp_path))
    assert [s for s, *_ in got] == [0, 10, 20]
    step, pos, rad = got[0]
    assert np.allclose(pos, [[0.5e-3, 0.25e-3, -1.0e-3], [1.0e-3, 0.0, -1.5e-3]], rtol=0, atol=1e-15)
    assert np.allclose(rad, 0.5e-3)
