"""Meshes from adjoining triples + dilation (§5.2), the implicit alternative, accuracy metrics.

Reference set: ``reference_fills.dense_fill`` (fcc lattice warped so its outer layer lies on
the surface offset by r, relaxed, outer band re-projected): its spheres touch the input
surface like a fresh fill's, so the issue's targets apply -- dilated volume within 2 % of
the input, Hausdorff <= one skin diameter (2 r).  Measured (r = 1, gap 0.8, mitred
dilation): volume ratio sphere 0.989, torus 0.987, cube with holes 1.000, slab with fin
0.999; Hausdorff 0.12-1.2 r.  Implicit: 0.979-0.985, Hausdorff 0.8-2.0 r.
"""

import numpy as np
import pytest
import trimesh

import reference_fills as rf
from ljworkflow.errors import InvalidInput, MeshDefect
from ljworkflow.surface import compare, dilate, dilated_mesh, implicit_mesh, iso_level, triangle_mesh

SHAPES = {s.name: s for s in rf.reference_shapes(1.0)}
FILLS = {}


def fill(name):
    if name not in FILLS:
        FILLS[name] = rf.dense_fill(SHAPES[name], 1.0)
    return FILLS[name]


@pytest.mark.parametrize("name", list(SHAPES))
def test_triples_meets_targets(name):
    shape, p = SHAPES[name], fill(name)
    m = dilated_mesh(p, 1.0, method="triples")
    assert m.closed and m.watertight
    acc = compare(m, shape.mesh, samples=8000)
    assert acc["euler"] == acc["reference_euler"]  # genus 0, 1, 5 (three crossing tunnels), 0
    assert abs(acc["volume_ratio"] - 1) <= 0.02, acc
    assert acc["hausdorff"] <= 2.0 and acc["mean_distance"] < 0.25, acc


def test_vertices_are_the_skin():
    # the triples surface and the voxel skin (§5.1) agree on which particles are external
    from ljworkflow.skin import skin_mask

    p = fill("cube_with_holes")
    m = triangle_mesh(p, 1.0)
    skin = skin_mask(p, 1.0)
    assert skin[m.particles].mean() >= 0.99
    assert len(m.particles) / skin.sum() > 0.85  # the voxel skin also takes some second-layer ones seen through vacancies


def test_paper_dilation_cuts_edges():
    # the paper's literal dilation (every vertex moved by r) chamfers the cube's edges:
    # spheres poke out there and the volume falls short; the mitred one keeps the edges
    shape, p = SHAPES["cube_with_holes"], fill("cube_with_holes")
    plain = dilated_mesh(p, 1.0, method="triples", mitre=False).volume / shape.mesh.volume
    mitred = dilated_mesh(p, 1.0, method="triples").volume / shape.mesh.volume
    assert plain < 0.98 < mitred


@pytest.mark.parametrize("name", ["sphere", "torus", "cube_with_holes"])
def test_implicit_meets_volume_target(name):
    shape, p = SHAPES[name], fill(name)
    m = dilated_mesh(p, 1.0, method="implicit")
    acc = compare(m, shape.mesh, samples=8000)
    assert m.closed and acc["euler"] == acc["reference_euler"]
    assert abs(acc["volume_ratio"] - 1) <= 0.025, acc
    assert acc["hausdorff"] <= 2.0, acc


def test_dilation_puts_every_particle_inside_and_moves_by_radius():
    p = fill("sphere")
    raw = triangle_mesh(p, 1.0)
    dil = dilate(raw, np.ones(len(p)), mitre=False)
    # undilated vertices are the outer centres (R - r = 13); the paper's move is exactly r
    assert np.allclose(np.linalg.norm(raw.vertices, axis=1), 13.0, atol=1e-6)
    assert np.allclose(np.linalg.norm(dil.vertices - raw.vertices, axis=1), 1.0)
    assert np.all(dil.trimesh.contains(p))
    assert dilate(dil, np.ones(len(p))) is dil


def test_clipped_lattice_is_rough():
    # where the method meets its input: a merely clipped lattice loses 20-30 % of the volume
    shape = SHAPES["sphere"]
    m = dilated_mesh(rf.fcc_clipped(shape, 1.0), 1.0, method="triples")
    assert m.closed and m.volume / shape.mesh.volume < 0.85


def test_torn_skin_reported_and_implicit_offered():
    p = fill("sphere")
    sparse = p[np.random.default_rng(1).random(len(p)) >= 0.5]  # a fragmenting object
    m = dilated_mesh(sparse, 1.0, method="triples")
    assert not m.closed and m.nonmanifold_edges > 50
    scattered = dilated_mesh(p[np.random.default_rng(1).random(len(p)) >= 0.7], 1.0, method="triples")
    assert scattered.uncovered > 10  # isolated particles left outside every triangle
    with pytest.raises(MeshDefect, match="implicit"):
        m.check_closed()
    alt = dilated_mesh(sparse, 1.0, method="implicit")
    assert alt.check_closed().closed  # every particle's own kernel (1) exceeds the iso level: all inside


def test_gap_tolerance_edge():
    # a gap tolerance below the square-facet diagonal (sqrt 2 - 1 = 0.414) tears the mesh;
    # 0.5 stays closed but dips into the vacancies of the outer layer
    shape, p = SHAPES["torus"], fill("torus")
    half = dilated_mesh(p, 1.0, method="triples", gap=0.5)
    assert half.closed and half.volume < 0.995 * dilated_mesh(p, 1.0, method="triples").volume
    assert not dilated_mesh(p, 1.0, method="triples", gap=0.2).closed


def test_iso_level_calibration():
    # single particle's iso radius would be (1 - (1/2)^2)^3 = 0.42 at r; a packed face adds neighbours
    c = iso_level(2.0)
    assert 0.2 < c < 0.42
    # no closing: a ball of 10 voxels costs seconds here and leaves isolated spheres as they are
    m = implicit_mesh(np.zeros((2, 3)) + [[0, 0, 0], [50, 0, 0]], 1.0, voxel=0.1, closing=0.0)
    # two isolated particles: spheres of radius 2 sqrt(1 - c^(1/3))
    R = 2 * np.sqrt(1 - c ** (1 / 3))
    assert m.volume == pytest.approx(2 * 4 / 3 * np.pi * R**3, rel=0.02)


def test_compare_metrics_against_known_offset():
    a = trimesh.creation.icosphere(subdivisions=5, radius=10.0)
    b = trimesh.creation.icosphere(subdivisions=5, radius=10.5)
    acc = compare(b, a, samples=5000)
    assert acc["hausdorff"] == pytest.approx(0.5, abs=0.01)
    assert acc["mean_distance"] == pytest.approx(0.5, abs=0.05)
    assert acc["volume_ratio"] == pytest.approx(1.05**3, rel=1e-3)
    assert acc["watertight"] and acc["euler"] == 2


def test_export_roundtrip(tmp_path):
    m = dilated_mesh(fill("sphere"), 1.0)
    for ext in ("ply", "stl", "obj"):
        m.export(tmp_path / f"m.{ext}")
        back = trimesh.load(tmp_path / f"m.{ext}", force="mesh")
        assert back.volume == pytest.approx(m.volume, rel=1e-6)
    with pytest.raises(InvalidInput, match="extension"):
        m.export(tmp_path / "m.xyz")


def test_bad_input():
    with pytest.raises(InvalidInput, match="method"):
        dilated_mesh(np.eye(4, 3), 1.0, method="nope")
    with pytest.raises(InvalidInput, match="at least 4"):
        triangle_mesh(np.eye(3), 1.0)
    with pytest.raises(InvalidInput, match="finite"):
        dilated_mesh(np.array([[0, 0, 0], [1, 1, np.inf], [0, 1, 0], [1, 0, 0.0]]), 1.0)


@pytest.mark.slow
def test_triples_targets_on_27k_cube_with_holes():
    shape = rf.cube_with_holes(60.0, 12.0)
    m = dilated_mesh(rf.dense_fill(shape, 1.0), 1.0, method="triples")
    acc = compare(m, shape.mesh, samples=20000)
    assert m.closed and acc["euler"] == acc["reference_euler"]
    assert abs(acc["volume_ratio"] - 1) <= 0.02 and acc["hausdorff"] <= 2.0, acc


def test_real_fill_meets_targets(tmp_path):
    # a fill by ljworkflow.fill (lattice then relaxation in LAMMPS): the issue's own reference
    from ljworkflow.fill import fill as make_fill
    from ljworkflow.shapes import Sphere
    from ljworkflow.skin import skin_mask

    R, r = 14e-3, 1e-3
    model = make_fill(Sphere(center=(0.0, 0.0, 0.0), radius=R), radius=r, layers=1, method="lattice",
                      progress=False, out=tmp_path / "fill").model
    shape = rf.sphere(R / r)
    p, rad = model.positions / r, model.radii / r
    truth, got = rf.true_skin(shape, p, rad), skin_mask(model)
    tp = np.sum(truth & got)
    assert tp / truth.sum() >= 0.99 and tp / got.sum() >= 0.95  # measured 1.000 / 0.99
    # Hausdorff in radii: the paper's triples within one skin diameter, the default (implicit)
    # within the smooth-shape figure of issue 24, 0.75 d
    for method, hausdorff in (("triples", 2.0), ("implicit", 1.5)):
        m = dilated_mesh(model, method=method)  # SI
        acc = compare(m.trimesh.apply_scale(1 / r), shape.mesh, samples=8000)
        assert m.closed and acc["euler"] == 2, (method, acc)
        assert abs(acc["volume_ratio"] - 1) <= 0.02 and acc["hausdorff"] <= hausdorff, (method, acc)
