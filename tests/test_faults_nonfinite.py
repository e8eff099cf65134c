"""No NaN or infinite value reaches a KD-tree or LAMMPS: the geometric steps that made one are
guarded at their source, and the boundaries raise an error that names the step.

The source found (issue 27): the contact surface of a pocketed box, sampled from the depth field
the fill queries, had a point in a cell straddling a ridge of the distance (the pocket's medial
surface), where the interpolation's slope was 0.028; project's Newton step took it 35 residuals
away, out of the grid (depth -inf, slope 0), and the next step made it NaN.  Seed 1 of the test
below gave one such point in 20,000 before the guard.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ljworkflow import geometry as G
from ljworkflow.filling.candidates import clear, clear_around
from test_cad_catalogue import PARTS, part_mesh

trimesh = pytest.importorskip("trimesh")


@pytest.fixture(scope="module")
def cube():
    """A 2 x 2 x 2 cube about the origin, as a checked mesh (12 triangles: every face a diagonal)."""
    return G.check_mesh(trimesh.creation.box([2.0, 2.0, 2.0]))


@pytest.fixture(scope="module")
def pocketed():
    """The catalogue's box with pockets (m), its skin radius and the depth field the fill queries."""
    r = PARTS["box_with_pockets"][1] * 1e-3
    m = G.check_mesh(part_mesh("box_with_pockets"))
    return m, r, G.DepthField(m, G.grid_spacing(m, r / 2))


def _unit(v):
    return np.asarray(v, float) / np.linalg.norm(v)


@pytest.mark.parametrize("point, expected", [
    ((0.3, -0.2, 1.0), (0, 0, -1)),           # on a flat face, on its triangles' diagonal too
    ((0.0, 0.0, 1.0), (0, 0, -1)),            # the face's centre: on the diagonal edge of two coplanar triangles
    ((1.0, 0.4, 1.0), _unit((-1, 0, -1))),    # on an edge: the two faces' mean
    ((1.0, 1.0, 1.0), _unit((-1, -1, -1))),   # a corner: three right angles, equal weights
    ((0.3, -0.2, 0.9), (0, 0, -1)),           # inside, nearest a face
    ((1.5, 0.4, 1.5), _unit((-1, 0, -1))),    # outside, nearest an edge: towards it
    ((2.0, 2.0, 2.0), _unit((-1, -1, -1))),   # outside, nearest a corner
])
def test_mesh_normal_is_the_unit_inward_direction_on_faces_edges_and_corners(cube, point, expected):
    g = cube.normal(np.array([point]))
    assert np.all(np.isfinite(g))
    assert np.linalg.norm(g[0]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(g[0], expected, atol=1e-9)


def test_mesh_normal_is_the_depth_gradient_off_the_medial_surface(cube):
    """Away from the surface and the medial surface, the exact direction equals the depth's
    central-difference gradient (1e-6 of the size apart) to 1e-6."""
    rng = np.random.default_rng(3)
    p = rng.uniform(-1.6, 1.6, (400, 3))
    a = np.sort(np.abs(p), axis=1)
    inside = a[:, 2] < 1
    clear_of_ridges = ~inside | (a[:, 2] - a[:, 1] > 0.05)  # not near a plane where two faces are equally near
    p = p[clear_of_ridges & (np.abs(cube.depth(p)) > 0.05)]
    np.testing.assert_allclose(cube.normal(p), cube.gradient(p), atol=1e-6)


def test_primitive_normal_is_unit_on_edges_and_corners():
    """A CSG box has no closest point: its normal is the normalised central difference, NORMAL_STEP
    of the size apart, finite and of unit length at an edge and a corner."""
    b = G.Block((0, 0, 0), (1, 2, 3))
    p = np.array([[1.0, 2.0, 3.0], [1.0, 1.0, 3.0], [0.5, 1.0, 0.0], [1.2, 2.2, 3.2]])
    g = b.normal(p)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(g[2], (0, 0, 1), atol=1e-9)


def test_unit_rows_leaves_zero_and_non_finite_rows_zero():
    v = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [np.nan, 1.0, 0.0], [np.inf, 0.0, 0.0]])
    np.testing.assert_array_equal(G.unit_rows(v), [[0.6, 0.8, 0.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])


def test_depth_field_slope_vanishes_across_a_ridge_and_project_falls_back(pocketed):
    """The cell of the pocketed box's contact surface where the fill's field has a slope of a few
    per cent: project lands the point on the level (the field's, to 1e-3 r) by the mesh's exact
    direction instead of jumping out of the grid."""
    m, r, f = pocketed
    p = np.array([[0.02341656, 0.01388004, 0.01859584]])  # the point of seed 1 that became NaN
    _, g = f.depth_and_gradient(p)
    assert np.linalg.norm(g) < G.MIN_GRADIENT  # the degenerate slope is really there
    q = G.project(f, p, r)
    assert np.all(np.isfinite(q))
    assert abs(f.depth(q)[0] - r) < 1e-3 * r
    assert abs(m.depth(q)[0] - r) < 0.2 * r  # and on the exact contact surface, to the field's accuracy


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contact_surface_samples_of_a_pocketed_box_are_finite_and_on_the_level(pocketed, seed):
    """The sweep's contact points (surface_samples of the field offset by r): all finite, on the
    field's level to 0.01 r (measured: 2.3e-3 r at most), on the exact one to 0.2 r (0.18 r:
    the field's own error at edges)."""
    m, r, f = pocketed
    p = G.surface_samples(G.Offset(f, r), 20000, seed=seed)
    assert len(p) == 20000 and np.all(np.isfinite(p))
    assert np.max(np.abs(f.depth(p) - r)) < 0.01 * r
    assert np.max(np.abs(m.depth(p) - r)) < 0.2 * r


def test_project_leaves_points_beyond_the_grid_finite_and_still(pocketed):
    """Depth -inf (beyond the field's grid): the point neither moves nor becomes NaN; points a
    step would take beyond the grid go back to where they were."""
    m, r, f = pocketed
    lo, hi = f.bounds
    far = np.array([hi + 1.0, lo - 1.0])
    assert np.all(np.isneginf(f.depth(far)))
    np.testing.assert_array_equal(G.project(f, far, r), far)
    np.testing.assert_array_equal(G.project(f, far, r, depths=f.depth(far)), far)
    # candidates jittered by a radius about the contact surface, some out of the grid: all finite
    rng = np.random.default_rng(0)
    p = G.surface_samples(m, 5000, seed=4) + rng.normal(scale=r, size=(5000, 3))
    q = G.project(f, p, r, steps=2, depths=f.depth(p))
    assert np.all(np.isfinite(q))
    ok = np.isfinite(f.depth(p))
    # two steps from up to 3 r away: most on the level (the rest, at concave edges, on their way)
    assert np.mean(np.abs(f.depth(q[ok]) - r) < 0.01 * r) > 0.9


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # the NaN rows, on purpose
def test_kd_tree_and_neighbour_test_name_the_step_on_non_finite_points():
    good = np.random.default_rng(1).random((50, 3))
    bad = good.copy()
    bad[7, 1] = np.nan
    with pytest.raises(G.NonFinitePoints, match="KD-tree.*1 of 50 points.*row 7"):
        G.kd_tree(bad)
    with pytest.raises(G.NonFinitePoints, match="neighbour test"):
        clear(G.kd_tree(good), bad, 0.1)
    # clear_around's own product rejects NaN rows (its documented contract) before the tree
    cand = np.repeat(good, 2, axis=0) + 0.5
    cand[3] = np.inf
    cand[4] = np.nan
    out = clear_around(G.kd_tree(good), good, cand, 0.01)
    assert not out[3] and not out[4]


def test_wall_model_refuses_non_finite_wall_points():
    from ljworkflow.filling.walls import wall_model

    pts = np.zeros((3, 3))
    pts[2, 0] = math.inf
    with pytest.raises(G.NonFinitePoints, match="walls.data"):
        wall_model([pts], 2, np.array([[-1.0, -1, -1], [1, 1, 1]]), 3)
