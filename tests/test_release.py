"""The released object (issue 24): the fill minimised free of its walls as a scene first does,
its figures, and the release-and-correct loop."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from ljworkflow import fill as F
from ljworkflow import scenes
from ljworkflow import shapes as S
from ljworkflow.errors import InvalidInput
from ljworkflow import geometry as G
from ljworkflow import lattice
from ljworkflow.filling.release import (RELEASE_TARGETS, RELEASE_VOLUME_TOLERANCE, SHAPE_TARGETS, best_fill, next_offset,
                                        release_figures, released_shape, released_volume, rigid_alignment, sharp_edged)
from ljworkflow.particles import ParticleModel, read_data

R = 1e-3


def _blob(radius: float) -> S.Mesh:
    """A scan-like closed mesh: an icosphere with smooth radial bumps (about 8 r across at radius 4 r)."""
    m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    d = m.vertices / np.linalg.norm(m.vertices, axis=1)[:, None]
    m.vertices = d * (radius * (1 + 0.15 * np.sin(3 * d[:, 0]) * np.cos(2 * d[:, 1]) + 0.1 * d[:, 2] ** 2))[:, None]
    return S.check_mesh(m)


@pytest.fixture(scope="module")
def blob_fill(tmp_path_factory):
    shape = _blob(5 * R)
    return shape, F.fill(shape, R, 1, "lattice", out=tmp_path_factory.mktemp("f") / "blob", progress=False,
                         samples=4000, release_corrections=1)


def test_release_figures_see_deformation_and_not_rigid_motion():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(400, 3)) * 5 * R
    held = ParticleModel(x, R, 1, 1.0)
    moved = replace(held, positions=Rotation.from_euler("xyz", [0.4, -1.2, 2.2]).apply(x) + [3 * R, -R, 0.5 * R])
    f = release_figures(held, moved)
    assert f["rms_displacement"] < 1e-12 and f["max_displacement"] < 1e-12 and abs(f["rg_change"]) < 1e-12
    assert f["misses"] == []
    shrunk = replace(held, positions=0.95 * x)
    f = release_figures(held, shrunk)
    assert f["rg_change"] == pytest.approx(-0.05, rel=1e-12)
    expected = 0.05 * np.sqrt(np.mean(np.sum((x - x.mean(0)) ** 2, axis=1))) / R  # a pure shrink stays after alignment
    assert f["rms_displacement"] == pytest.approx(expected, rel=1e-9)
    assert len(f["misses"]) == 2 and f["rms_displacement"] > RELEASE_TARGETS["rms_displacement"]
    far = int(np.argmax(np.linalg.norm(x - x.mean(0), axis=1)))  # a shrink moves the farthest most
    assert np.allclose(f["worst"][0]["at"], x[far], rtol=0, atol=1e-15) and str(round(x[far][0], 6)) in f["misses"][0]
    # Kabsch: the aligned copy of a rotated copy is the original
    assert np.allclose(rigid_alignment(x, moved.positions), x, atol=1e-15)


def _crystal_ball(radius: float) -> ParticleModel:
    """fcc spheres of radius R at close contact, centres at depth >= R in a ball of ``radius``."""
    p = lattice.points("fcc", 2 * R, int(radius / (1.4 * R)) + 2)
    return ParticleModel(p[radius - np.linalg.norm(p, axis=1) >= R], R, 1, 1.0)


def test_released_shape_figures_are_the_voxels_and_the_surfaces():
    """The shape figures of a crystal ball of 8 r against its ball, against a ball 10 % wider, and the
    voxel IoU against a brute-force count of grid points inside both (exact mesh depths)."""
    ball = S.Sphere((0, 0, 0), 8 * R)
    model = _crystal_ball(8 * R)
    f = released_shape(ball, model)
    assert f["watertight"] and 0.6 < f["volume_ratio"] < 1.0 and 0.6 < f["iou"] < f["volume_ratio"] + 0.01
    wide = released_shape(S.Sphere((0, 0, 0), 8.8 * R), model)
    assert wide["volume_ratio"] == pytest.approx(f["volume_ratio"] / 1.1**3, rel=1e-6)  # the same mesh
    assert wide["iou"] < f["iou"] - 0.1 and wide["hausdorff"] > f["hausdorff"] + 0.35  # 0.8 r = 0.4 d further
    assert any("IoU" in m for m in wide["misses"]) and any("volume" in m for m in wide["misses"])
    from ljworkflow import surface
    mesh = surface.dilated_mesh(model.positions, model.radii)
    g = np.stack(np.meshgrid(*[np.arange(-9.5 * R, 9.5 * R, R / 3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    a, b = ball.depth(g) > 0, G.Mesh(mesh.trimesh).depth(g) > 0
    assert f["iou"] == pytest.approx((a & b).sum() / (a | b).sum(), abs=0.01)
    # the Hausdorff figure is the mesh's, in skin diameters
    ref = surface.compare(mesh, G.DepthField(ball, R / 4, pad=2 * R).iso(0.0), samples=10_000)
    assert f["hausdorff"] == pytest.approx(ref["hausdorff"] / (2 * R), abs=0.02)


def test_sharp_edges_get_the_csg_hausdorff_target():
    assert not sharp_edged(S.Sphere((0, 0, 0), R)) and not sharp_edged(_blob(5 * R))
    assert sharp_edged(S.cube_with_holes(20 * R, 5 * R)) and sharp_edged(S.check_mesh(trimesh.creation.box((R,) * 3)))
    assert sharp_edged(G.Offset(S.check_mesh(trimesh.creation.box((R,) * 3)), 0.1 * R))
    assert SHAPE_TARGETS["hausdorff_csg"] > SHAPE_TARGETS["hausdorff"]


def test_the_release_is_the_scenes_first_minimisation(blob_fill, tmp_path):
    """A scene of the fill starts from released.data, an equilibrium of the scene's own material and
    minimiser: its own release (its deck, centred, from SI: FIRE from a point already within its
    force tolerance) moves it by less than 1e-3 r (measured 7e-7 to 6e-5 r), where the fill's
    release moved the held object by more than 0.05 r."""
    shape, res = blob_fill
    assert (res.run_dir / "released.data").exists() and res.released.units == "si"
    assert np.linalg.norm(res.model.positions - res.released.positions, axis=1).max() > 0.05 * R
    sc = replace(scenes.BUILTIN["relax"], object=scenes.ObjectSpec(fill=str(res.run_dir)), duration=1e-12,
                 minimize=True)
    out = tmp_path / "relax"
    scenes.run(sc, out, measure_figures=False)
    start = read_data(out / "object.data", res.material.scales)
    first = read_data(out / "initial.data", res.material.scales)
    assert np.array_equal(first.ids, res.released.ids)
    assert np.linalg.norm(start.positions - first.positions, axis=1).max() < 1e-3 * R
    aligned = rigid_alignment(res.released.positions, first.positions)  # the scene centres its object
    assert np.abs(aligned - res.released.positions).max() < 1e-3 * R


def test_manifest_holds_both_states_and_the_correction(blob_fill):
    shape, res = blob_fill
    m = json.loads((res.run_dir / "manifest.json").read_text())
    held, rel = m["accuracy"], m["accuracy_released"]
    assert held["misses"] == []  # held by its (offset) surface, every figure met
    corr = rel["release"]["corrections"]
    # the first release shrank the blob beyond the tolerance: filled again, and the released volume
    # comes within it
    assert corr[0]["offset"] == 0.0 and corr[0]["volume_ratio"] < 1 - RELEASE_VOLUME_TOLERANCE
    assert len(corr) == 2 and corr[1]["offset"] > 0 and corr[1]["particles"] > corr[0]["particles"]
    assert abs(released_volume(res.released) / shape.volume - 1) < 2 * RELEASE_VOLUME_TOLERANCE
    # the shape figures are the last round's: its volume is the one the loop stopped on
    assert rel["shape"]["volume_ratio"] == pytest.approx(corr[-1]["volume_ratio"], rel=1e-12)
    assert rel["shape"]["watertight"] and set(rel["shape"]["misses"]) <= set(rel["misses"])
    assert rel["release"]["rms_displacement"] == pytest.approx(release_figures(res.model, res.released)["rms_displacement"])
    loaded = F.load_fill(res.run_dir)
    assert np.array_equal(loaded.released.positions, res.released.positions)
    assert loaded.accuracy_released["release"]["corrections"] == corr


def test_the_correction_says_where_it_does_not_go(tmp_path):
    square = S.Polygon(outer=[(0, 0), (8 * R, 0), (8 * R, 8 * R), (0, 8 * R)])
    with pytest.raises(InvalidInput, match="3D shapes only"):
        F.fill(square, R, out=tmp_path / "p", progress=False, release_corrections=1)
    with pytest.raises(InvalidInput, match="whole number"):
        F.fill(_blob(5 * R), R, out=tmp_path / "b", progress=False, release_corrections=-1)


def test_the_correction_brackets_a_step_in_the_volume_and_keeps_the_nearest():
    """The released volume moves in steps with the offset (a lattice fill gains sites a shell at a
    time): once one fill fell short and one overshot, the next offset lies between them; before
    that the missing volume over the area; the fill kept is the one nearest the input's volume."""
    scale = 1e-3  # volume over area, m
    tried = [dict(offset=0.0, volume_ratio=0.94)]
    assert next_offset(tried, scale) == pytest.approx(0.06e-3, rel=1e-12)
    tried.append(dict(offset=0.06e-3, volume_ratio=0.96))
    assert next_offset(tried, scale) == pytest.approx(0.10e-3, rel=1e-12)
    tried.append(dict(offset=0.10e-3, volume_ratio=1.03))
    # regula falsi between 0.96 (at 0.06 mm) and 1.03 (at 0.10 mm): 4/7 of the way
    assert next_offset(tried, scale) == pytest.approx(0.06e-3 + 0.04e-3 * 4 / 7, rel=1e-12)
    tried.append(dict(offset=0.083e-3, volume_ratio=0.985))
    assert 0.083e-3 < next_offset(tried, scale) < 0.10e-3  # the bracket narrowed from below
    assert best_fill(tried) is tried[-1]
    assert best_fill(tried[:3]) is tried[2] and best_fill(tried[:2]) is tried[1]  # 1.03 is nearer 1 than 0.96
