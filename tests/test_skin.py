"""Skin particles by the voxel method (§5.1) against ground truth on reference fills.

Reference set: ``reference_fills.relaxed_fill`` (fcc lattice inside the input surface, its
outermost band projected onto the surface offset by r and relaxed): the outer layer
touches the surface like a fresh fill's, so "sphere within r/2 of the input surface" is a
clean ground truth and the issue's targets (recall >= 99 %, precision >= 95 %) apply.
"""

import numpy as np
import pytest

import reference_fills as rf
from ljworkflow.errors import InvalidInput
from ljworkflow.particles import ParticleModel
from ljworkflow.skin import skin_ids, skin_mask

SHAPES = {s.name: s for s in rf.reference_shapes(1.0)}


def _scores(shape, voxel=None):
    p = rf.relaxed_fill(shape, 1.0)
    truth = rf.true_skin(shape, p, 1.0)
    got = skin_mask(p, 1.0, voxel=voxel)
    tp = np.sum(got & truth)
    return tp / truth.sum(), tp / got.sum(), p, got


@pytest.mark.parametrize("name", list(SHAPES))
def test_recall_precision_targets(name):
    recall, precision, _, _ = _scores(SHAPES[name])
    assert recall >= 0.99, recall
    assert precision >= 0.95, precision


def test_tunnel_walls_are_skin():
    # the cube with holes: particles lining the three tunnels must be found too
    shape = SHAPES["cube_with_holes"]
    _, _, p, got = _scores(shape)
    rho = np.stack([np.hypot(p[:, 1], p[:, 2]), np.hypot(p[:, 0], p[:, 2]), np.hypot(p[:, 0], p[:, 1])], 1)
    lining = (rho.min(axis=1) < 6.0 + 1.5) & (np.abs(p).max(axis=1) < 15.0 - 4.0)
    assert lining.sum() > 100
    assert got[lining].all()


def test_interior_never_skin_and_scale_invariant():
    # a ball of lattice points: nothing deeper than 2 layers is skin, whatever the unit
    p = rf.fcc_clipped(rf.sphere(12.0), 1.0)
    deep = np.linalg.norm(p, axis=1) < 12.0 - 1.0 - 2 * 1.633 - 0.5
    m1 = skin_mask(p, 1.0)
    m2 = skin_mask(p * 1e-3, 1e-3)  # SI metres vs reduced units
    assert not m1[deep].any()
    assert np.array_equal(m1, m2)


def test_too_fine_voxel_loses_precision():
    # where the method fails: voxels finer than the gaps of the skin layer fall through it
    _, precision_fine, _, _ = _scores(SHAPES["sphere"], voxel=0.5)
    _, precision_default, _, _ = _scores(SHAPES["sphere"])
    assert precision_fine < 0.8 < precision_default


def test_enclosed_cavity_keeps_inner_skin():
    # a hollow ball: the inner wall is skin too, packing voids are not cavities
    p = rf.fcc_points([-14] * 3, [14] * 3, 1.0)
    d = np.linalg.norm(p, axis=1)
    p = p[(d < 13) & (d > 5)]
    got = skin_mask(p, 1.0)
    d = np.linalg.norm(p, axis=1)
    assert got[d < 5.5].all() and got[d > 12.5].all()
    assert not got[(d > 7.5) & (d < 9.5)].any()
    # with every pocket counted as a packing void, the cavity is filled and loses its skin
    assert not skin_mask(p, 1.0, max_cavity=1e9)[d < 6.0].any()


def test_2d_disc():
    k = np.arange(-12, 13)
    g = np.stack(np.meshgrid(k, k), -1).reshape(-1, 2).astype(float)
    p = g[:, :1] * [2.0, 0.0] + g[:, 1:] * [1.0, np.sqrt(3.0)]
    p = p[np.linalg.norm(p, axis=1) < 15]
    model = ParticleModel(np.column_stack([p, np.zeros(len(p))]), 1.0, 1, 1.0, dimension=2)
    got = skin_mask(model)
    d = np.linalg.norm(p, axis=1)
    assert got[d > 14 - 1e-9].all() and not got[d < 11].any()
    assert np.array_equal(skin_ids(model), model.ids[got])


@pytest.mark.parametrize("pos, msg", [(np.zeros((0, 3)), "empty"), (np.zeros((1, 3)), "at least 2"),
                                      (np.array([[0, 0, 0], [np.nan, 0, 0.0]]), "finite")])
def test_bad_input(pos, msg):
    with pytest.raises(InvalidInput, match=msg):
        skin_mask(pos, 1.0)
    with pytest.raises(InvalidInput, match="voxel"):
        skin_mask(np.eye(3), 1.0, voxel=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("R", [20.0, 30.0])
def test_targets_on_larger_shapes(R):
    # up to 26k particles: precision grows with size (fewer curved vacancies per area)
    for shape in (rf.sphere(R), rf.torus(R, 0.43 * R), rf.cube_with_holes(2.1 * R, 0.43 * R)):
        recall, precision, _, _ = _scores(shape)
        assert recall >= 0.99 and precision >= 0.95, (shape.name, recall, precision)
