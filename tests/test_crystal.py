"""The crystal fill (issue 24): the material's fcc carved to the shape, its surface completed by
deposition into hollows, relaxed free.  Judged on the released object against the input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from ljworkflow import fill as F
from ljworkflow import geometry as G
from ljworkflow.engine import Simulation
from ljworkflow.errors import InvalidInput
from ljworkflow.filling.deposit import CLEARANCE, deposit, hollow_sites
from ljworkflow.particles import ParticleModel, read_data

R = 1e-3


def test_a_hollow_is_one_spacing_from_its_three_particles():
    """Three touching particles of a close-packed layer: the two hollows lie sqrt(2/3) spacings
    above and below the triangle's centre (fcc's layer spacing); two in 2D: sqrt(3)/2."""
    a = 1.7
    tri = np.array([[0, 0, 0], [a, 0, 0], [a / 2, a * np.sqrt(3) / 2, 0]])
    sites = hollow_sites(tri, a, 3)
    assert len(sites) == 2
    np.testing.assert_allclose(np.linalg.norm(sites[:, None] - tri[None], axis=2), a, rtol=1e-12)
    np.testing.assert_allclose(sorted(sites[:, 2]), [-a * np.sqrt(2 / 3), a * np.sqrt(2 / 3)], rtol=1e-12)
    np.testing.assert_allclose(sites[:, :2], [[a / 2, a / (2 * np.sqrt(3))]] * 2, atol=1e-12)
    two = hollow_sites(tri[:2], a, 2)
    np.testing.assert_allclose(sorted(two[:, 1]), [-a * np.sqrt(3) / 2, a * np.sqrt(3) / 2], rtol=1e-12)
    # a small particle in the hollow of three big ones, each at its own contact distance
    big = np.array([[0, 0, 0], [2 * a, 0, 0], [a, 1.9 * a, 0.3 * a]])
    d = np.array([1.5 * a, 1.45 * a, 1.55 * a])
    mixed = hollow_sites(big, d, 3, np.array([0, 0, 1]), np.array([[2 * a, 2.1 * a], [2.1 * a, 2.2 * a]]))
    assert len(mixed) == 2
    np.testing.assert_allclose(np.linalg.norm(mixed[:, None] - big[None], axis=2), [d, d], rtol=1e-12)
    # collinear or too far apart: no hollow, and nothing non-finite
    line = np.array([[0, 0, 0], [a, 0, 0], [2 * a, 0, 0]])
    assert len(hollow_sites(line, a, 3)) == 0
    assert len(hollow_sites(tri * 3, a, 3)) == 0


def test_deposits_sit_in_registry_on_a_crystal_face():
    """On a (111) face of the fcc crystal, every deposited particle takes a hollow of the face:
    the next site of the crystal's own stacking or its twin's, to 1e-9 of a spacing; none
    closer than CLEARANCE spacings to another, none outside the shape, no more than asked."""
    a = 1.0
    # close-packed layers A, B (z = 0 and sqrt(2/3) a) of a patch 12 x 12 particles
    layer = np.array([[i + 0.5 * (j % 2), j * np.sqrt(3) / 2, 0.0] for i in range(12) for j in range(12)]) * a
    shift = np.array([0.5, np.sqrt(3) / 6, np.sqrt(2 / 3)]) * a
    x = np.concatenate([layer, layer + shift])
    n = len(x)
    model = ParticleModel(x, np.full(n, a / 2), np.ones(n, int), np.ones(n), dimension=3, units="lj")
    box = G.Block((0.5 * a, 0.5 * a, -0.3 * a), (10.5 * a, 8.5 * a, 2.5 * a))  # room for one more layer, on top
    out, k = deposit(model, box, a, 50)
    assert 0 < k <= 50 and len(out) == n + k
    new = out.positions[n:]
    assert np.all(box.depth(new) >= 0)
    nn = cKDTree(out.positions).query(new, k=2)[0][:, 1]
    assert nn.min() >= CLEARANCE * a - 1e-12
    # the hollows of layer B: C sites (fcc's continuation) and A sites (the twin), both at
    # the next layer's height
    top = new[new[:, 2] > 1.2 * a]
    assert len(top) == k
    np.testing.assert_allclose(top[:, 2], 2 * np.sqrt(2 / 3) * a, rtol=1e-9)
    c_sites = layer + 2 * shift
    a_sites = layer + np.array([0, 0, 2 * np.sqrt(2 / 3)]) * a
    d = np.minimum(cKDTree(c_sites).query(top)[0], cKDTree(a_sites).query(top)[0])
    assert d.max() < 1e-9 * a
    assert out.ids[n:].min() > model.ids.max() and np.all(out.types[n:] == 1)


def test_deposit_takes_the_deepest_hollows_first():
    """A flat face under a surface that is deeper on one side: a budget smaller than the sites
    goes to where the object lacks the most (the deepest sites), not the first found."""
    a = 1.0
    layer = np.array([[i + 0.5 * (j % 2), j * np.sqrt(3) / 2, 0.0] for i in range(16) for j in range(16)]) * a
    n = len(layer)
    model = ParticleModel(layer, np.full(n, a / 2), np.ones(n, int), np.ones(n), dimension=3, units="lj")
    below = G.Plane((0.0, 0.0, 1.5 * a), (-0.05, 0.0, -1.0))  # the inside: under it, deeper at small x
    shape = G.Intersect((G.Block((-5 * a, -5 * a, -0.3 * a), (25 * a, 25 * a, 5 * a)), below))
    out, k = deposit(model, shape, a, 10)
    assert k == 10
    new = out.positions[n:]
    depths = shape.depth(new)
    others = hollow_sites(layer, a, 3)
    others = others[(others[:, 2] > 0) & (shape.depth(others) >= 0)]
    # the ten deposited are among the deepest of the free sites
    assert depths.min() >= np.sort(shape.depth(others))[::-1][40] - 1e-12


@pytest.fixture(scope="module")
def crystal_ball(tmp_path_factory):
    out = tmp_path_factory.mktemp("crystal") / "ball"
    return F.fill(G.Sphere((0.0, 0.0, 0.0), 10 * R), R, 1, "crystal", out=out, progress=False, samples=8000)


def test_the_released_crystal_is_the_input_ball(crystal_ball):
    """A ball of ten radii (~720 particles): carved at 0.88 of the input's volume, completed to
    0.998 in two passes (measured).  Released, the fill's output moves 1.5e-5 r; its carved
    particles moved 0.017 r and +0.06 % in radius of gyration from the carved crystal (the release
    figures a crystal is judged on, target 0.25 r and 0.5 %); the
    dilated mesh holds the input's volume to 1 %, Hausdorff 0.62 d (target 0.75 d).  The voxel
    IoU, 0.915, misses the issue's 0.95 at this size (docs/design-notes.md, "The carved
    crystal": IoU goes as 1 - c r / R)."""
    from ljworkflow.filling.release import release_figures

    res = crystal_ball
    rel, shp = res.accuracy_released["release"], res.accuracy_released["shape"]
    # judged from the carved lattice (no held state); its own output barely moves
    assert rel["start"] == "carved lattice" and rel["rms_displacement"] < 0.1 and abs(rel["rg_change"]) < 0.005, rel
    own = release_figures(res.model, res.released.select(slice(len(res.model))))
    assert own["rms_displacement"] < 1e-3 and abs(own["rg_change"]) < 1e-5, own
    built = json.loads((res.run_dir / "manifest.json").read_text())["rounds"]["construction"]
    assert built["carved_rms_displacement"] < 0.1 and abs(built["carved_rg_change"]) < 0.005, built
    assert built["passes"][0]["deposited"] > 0.05 * built["carved"]  # the steps the carving left
    assert abs(shp["volume_ratio"] - 1.0) < 0.01 and shp["hausdorff"] < 0.75 and shp["iou"] > 0.9, shp
    assert res.accuracy_released["deep_hole"]["max"] < 2.2
    assert not any("coverage" in m or "outer layer" in m for m in res.accuracy_released["misses"])


def test_its_deck_alone_turns_grown_data_into_object_data(crystal_ball, tmp_path):
    """in.lmp is standalone: run again on grown.data in a copy of the run directory, it writes
    object.data with the same positions (same binary, same deck: to round-off)."""
    import shutil

    d = tmp_path / "again"
    shutil.copytree(crystal_ball.run_dir, d)
    (d / "object.data").unlink()
    with Simulation(d) as sim:
        sim.file("in.lmp")
    a = read_data(crystal_ball.run_dir / "object.data")
    b = read_data(d / "object.data")
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-9 * a.radii.min())


def test_the_crystal_refuses_what_it_cannot_build(tmp_path):
    with pytest.raises(InvalidInput, match="a crystal fill is one layer"):
        F.fill(G.Sphere((0.0, 0.0, 0.0), 10 * R), R, 2, "crystal", out=tmp_path / "two", progress=False)
    assert not (tmp_path / "two").exists()


def test_a_plate_with_a_hole_in_2d(tmp_path):
    """The hexagonal crystal carved to a 40 x 24 r plate with an 8 x 8 r hole, completed in the
    plane (sites at contact with two neighbours): released area within 1 % of the input's
    (measured 0.998), 0.13 r and -0.08 % in radius of gyration from the carved lattice (the
    lattice fill of the same plate: 0.68 r, -2.2 %, area 0.958), no deep hole."""
    from ljworkflow.filling.release import released_volume

    plate = G.Polygon(np.array([[0, 0], [40, 0], [40, 24], [0, 24]]) * R,
                      holes=(np.array([[12, 8], [12, 16], [20, 16], [20, 8]]) * R,))
    res = F.fill(plate, R, 1, "crystal", out=tmp_path / "plate", progress=False, samples=4000)
    rel = res.accuracy_released["release"]
    assert res.released.dimension == 2 and np.all(res.released.positions[:, 2] == 0)
    assert rel["start"] == "carved lattice" and rel["rms_displacement"] < 0.25 and abs(rel["rg_change"]) < 0.005, rel
    assert released_volume(res.released) / plate.volume == pytest.approx(1.0, abs=0.01)
    assert res.accuracy_released["deep_hole"]["max"] is None or res.accuracy_released["deep_hole"]["max"] < 2.2


def test_the_crystal_is_the_materials_zero_pressure_lattice(crystal_ball):
    """The carving keeps the lattice sums' spacing: released, the particles deeper than three
    radii keep the material's fcc nearest-neighbour distance (their median to 0.2 %) and twelve
    neighbours each."""
    from ljworkflow.filling.crystal import lattice_spacing

    a = lattice_spacing(crystal_ball.material)
    assert a == pytest.approx(crystal_ball.material.extras["spacing_over_r0"] * 2 * R, rel=1e-12)
    x = crystal_ball.released.positions
    deep = G.Sphere((0.0, 0.0, 0.0), 10 * R).depth(x) > 3 * R
    d, _ = cKDTree(x).query(x[deep], k=13)
    assert np.median(d[:, 1]) == pytest.approx(a, rel=2e-3)
    assert np.all(d[:, 12] < 1.05 * a)  # twelve neighbours at about one spacing


def test_a_scene_starts_from_the_crystal_as_it_is(crystal_ball, tmp_path):
    """The scene's own first minimisation (its deck, its force criterion) moves the released
    crystal by less than 1e-3 r: the fill's energy-stopped release is already its equilibrium."""
    from dataclasses import replace

    from ljworkflow import scenes

    sc = replace(scenes.BUILTIN["relax"], object=scenes.ObjectSpec(fill=str(crystal_ball.run_dir)), duration=1e-12,
                 minimize=True)
    scenes.run(sc, tmp_path / "relax", measure_figures=False)
    start = read_data(tmp_path / "relax" / "object.data", crystal_ball.material.scales)
    first = read_data(tmp_path / "relax" / "initial.data", crystal_ball.material.scales)
    assert len(first) == len(crystal_ball.released)
    assert np.linalg.norm(start.positions - first.positions, axis=1).max() < 1e-3 * R


def test_a_fin_too_thin_for_the_crystal_is_not_accepted_and_says_where(tmp_path):
    """A fin three particle diameters thick on a slab: a randomly oriented crystal carved to it
    rearranges when released (measured here: 1,690 particles, 0.91 r RMS from the carved lattice,
    radius of gyration -2.8 %, most, 3.9 r, at the fin's top corner; the benchmark's 80 r slab:
    0.59 r).  The fill is not accepted, and the release's miss names a place on the fin."""
    slab = G.Block((0.0, 0.0, 0.0), (30 * R, 30 * R, 8 * R))
    fin = G.Block((0.0, 12 * R, 8 * R), (30 * R, 18 * R, 24 * R))
    res = F.fill(G.Union((slab, fin)), R, 1, "crystal", out=tmp_path / "fin", progress=False, samples=4000)
    rel = res.accuracy_released["release"]
    assert rel["rms_displacement"] > 0.25, rel  # what the target is for
    missed = [m for m in res.accuracy_released["misses"] if m.startswith("the release moves the object")]
    assert missed, res.accuracy_released["misses"]
    worst = np.array(rel["worst"][0]["at"])
    assert worst[2] > 6 * R, worst  # on the fin (or its root), not the slab's bulk


def test_a_compressed_crystal_keeps_its_stiffness_with_the_cutoff_between_shells(tmp_path):
    # a crystal block 8 mm (693 particles) to 3 % strain: at the old default cutoff (the 5th fcc
    # shell 1.2 % outside it) the tangent stiffness fell to ~0 at 0.9 % (measured 1e-4 of the
    # first); the fill's own material, its cutoff between shells, softens smoothly (0.72 at 3 %)
    from ljworkflow import shapes as S
    from ljworkflow.calibration import simulated_curve
    from ljworkflow.targets import default_material

    side = 8e-3
    res = F.fill(S.Block((0, 0, 0), (side,) * 3), 0.5e-3, 1, "crystal", out=tmp_path / "box", progress=False)
    assert any(w.startswith("cutoff moved from 2.162 r0") for w in res.warnings)
    x = np.linspace(0.1, 1.0, 10) * 0.03 * side
    tangent = {}
    for name, mat in (("old", default_material(res.material.radii)), ("fill", res.material)):
        d, f, _ = simulated_curve(res.released, mat, x, "z", tmp_path / name)
        k = np.diff(np.r_[0.0, f]) / np.diff(np.r_[0.0, d])
        tangent[name] = k / k[0]
    assert tangent["old"].min() < 0.2
    assert np.all(np.diff(tangent["fill"]) < 0) and tangent["fill"].min() > 0.6
