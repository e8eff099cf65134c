"""Properties of the geometry guards (issue 27: no NaN or inf reaches a KD-tree or LAMMPS), hypothesis.

For CSG primitives and their combinations, meshes (flat faces, sharp edges, pockets) and polygons,
at any finite point -- random, on a face, an edge or a vertex, at the centre, far away, and a
round-off away from each of those: ``depth``, ``gradient``, ``normal`` and ``project`` are never
NaN or inf; the signed distance is 1-Lipschitz (``Shape.lipschitz``); every normal is of unit
length, or zero where there is no direction (a medial point of a central difference), and a
mesh's is always of unit length; ``finite_points`` and ``kd_tree`` refuse exactly the arrays with
a non-finite coordinate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ljworkflow import geometry as G
from ljworkflow.errors import NonFinitePoints
from properties import examples
from test_cad_catalogue import part_mesh

trimesh = pytest.importorskip("trimesh")


def _star(tips=7, r_out=1.0, r_in=0.45):
    a = np.arange(2 * tips) * math.pi / tips
    r = np.where(np.arange(2 * tips) % 2 == 0, r_out, r_in)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _shapes():
    """name -> shape: every kind the fill takes, with flat faces, edges, corners, apexes, holes."""
    box = G.Block((-1.0, -0.5, -2.0), (1.0, 0.5, 2.0))
    c = math.cos(math.radians(30))
    shapes = {
        "sphere": G.Sphere((0.1, -0.2, 0.3), 1.3),
        "block": box,
        "cylinder": G.Cylinder("z", (0.2, -0.1), 0.7, -1.0, 1.5),
        "cylinder_infinite": G.Cylinder("x", (0.0, 0.0), 0.5),
        "cone_apex": G.Cone("y", (0.0, 0.0), 0.0, 1.0, -1.0, 1.0),
        "cone": G.Cone("z", (0.3, 0.3), 0.8, 0.3, 0.0, 2.0),
        "ellipsoid": G.Ellipsoid((0.0, 0.0, 0.0), (2.0, 1.0, 0.25)),
        "prism": G.Prism((0.0, 0.0, 0.0), (2.0, 1.0, 1.0), (0.5, 0.3, -0.2)),
        "plane": G.Plane((0.0, 0.0, 0.5), (1.0, 1.0, 0.0)),
        "cube_with_holes": G.cube_with_holes(2.0, 0.6),
        "union": G.Sphere((0.0, 0.0, 1.0), 0.8) | box,
        "difference": box - G.Sphere((1.0, 0.5, 2.0), 0.5),
        "offset": G.Offset(box, 0.1),
        "mesh_box": G.check_mesh(trimesh.creation.box([2.0, 1.0, 3.0])),
        "mesh_sphere": G.check_mesh(trimesh.creation.icosphere(2, radius=1.0)),
        "mesh_pockets": G.check_mesh(part_mesh("box_with_pockets")),
        "polygon_star": G.Polygon(_star(), (0.2 * np.array([[c, 0.5], [-c, 0.5], [0.0, -1.0]]),)),
        "polygon_square": G.Polygon(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])),
    }
    return shapes


SHAPES = _shapes()
NAMES = sorted(SHAPES)


def _normal(shape, p):
    """shape.normal(p); a Plane's ``normal`` is its vector (a field), so its query is Shape.normal's."""
    return G.Shape.normal(shape, p) if isinstance(shape, G.Plane) else shape.normal(p)


def _size(shape):
    b = np.asarray(shape.bounds, float)
    b = b[:, np.all(np.isfinite(b), axis=0)]
    return float(np.linalg.norm(b[1] - b[0])) if b.size else 2.0


def _special(shape) -> np.ndarray:
    """Points where a guard can fail: the centre, bounds corners, face centres and edge midpoints of
    the bounds, a mesh's vertices and edge midpoints, a polygon's corners and edge midpoints."""
    b = np.asarray(shape.bounds, float)
    b = np.where(np.isfinite(b), b, np.sign(b) * 3.0)
    lo, hi = b
    mid = (lo + hi) / 2
    grid = np.array(np.meshgrid(*[[lo[k], mid[k], hi[k]] for k in range(3)], indexing="ij")).reshape(3, -1).T
    pts = [grid]
    if isinstance(shape, G.Mesh):
        v = np.asarray(shape.mesh.vertices)
        e = np.asarray(shape.mesh.edges_unique)
        pts += [v, (v[e[:, 0]] + v[e[:, 1]]) / 2, np.asarray(shape.mesh.triangles_center)]
    if isinstance(shape, G.Polygon):
        for ring in shape.rings:
            ring3 = np.column_stack([ring, np.zeros(len(ring))])
            pts += [ring3, (ring3 + np.roll(ring3, -1, axis=0)) / 2]
    p = np.concatenate(pts)
    if shape.dimension == 2:
        p[:, 2] = 0.0
    return p


SPECIAL = {name: _special(s) for name, s in SHAPES.items()}


@st.composite
def shape_and_points(draw, far=1e6):
    """(name, shape, (k, 3) points): special points, each perhaps a round-off or a step away, random
    points about the shape, and far ones (up to ``far`` sizes away)."""
    name = draw(st.sampled_from(NAMES))
    shape, special = SHAPES[name], SPECIAL[name]
    size = _size(shape)
    k = draw(st.integers(1, 12))
    idx = draw(st.lists(st.integers(0, len(special) - 1), min_size=k, max_size=k))
    nudge = draw(st.lists(st.sampled_from([0.0, 0.0, 1e-15, -1e-15, 1e-9, 1e-6, 1e-3]), min_size=k, max_size=k))
    axis = draw(st.lists(st.integers(0, 2), min_size=k, max_size=k))
    p = special[idx].copy()
    p[np.arange(k), axis] += np.asarray(nudge) * size
    coords = st.floats(-2 * size, 2 * size)
    rand = np.array(draw(st.lists(st.tuples(coords, coords, coords), min_size=1, max_size=8)))
    faraway = np.array(draw(st.lists(st.tuples(*[st.floats(-far, far)] * 3), min_size=1, max_size=3))) * size
    p = np.concatenate([p, rand, faraway])
    if shape.dimension == 2:
        p[:, 2] = 0.0
    return name, shape, p


@examples(150)
@given(shape_and_points(far=1e12))
def test_depth_gradient_normal_are_finite_everywhere(case):
    name, shape, p = case
    d = shape.depth(p)
    assert d.shape == (len(p),) and np.all(np.isfinite(d)), (name, p[~np.isfinite(d)])
    g = shape.gradient(p)
    assert np.all(np.isfinite(g)), (name, p[~np.isfinite(g).all(axis=1)])
    n = _normal(shape, p)
    assert np.all(np.isfinite(n)), (name, p[~np.isfinite(n).all(axis=1)])
    norm = np.linalg.norm(n, axis=1)
    unit = np.abs(norm - 1) <= 1e-9
    assert np.all(unit | (norm == 0)), (name, p[~(unit | (norm == 0))], norm)
    if isinstance(shape, G.Mesh):
        assert unit.all(), (name, p[~unit])


@examples(120)
@given(shape_and_points(far=1e6))
def test_normal_is_unit_outside_convex_primitives(case):
    """Outside a convex primitive the distance has one direction everywhere: never a zero normal
    (far points up to 1e6 sizes away: the central difference still resolves there)."""
    name, shape, p = case
    if name not in ("sphere", "block", "cylinder", "cylinder_infinite", "cone", "cone_apex", "prism", "plane"):
        return
    out = shape.depth(p) < -1e-3 * _size(shape)
    norm = np.linalg.norm(_normal(shape, p[out]), axis=1)
    np.testing.assert_allclose(norm, 1.0, atol=1e-9)


@examples(150)
@given(shape_and_points(far=1e3), st.data())
def test_signed_distance_is_lipschitz(case, data):
    name, shape, p = case
    if not math.isfinite(shape.lipschitz):
        return
    size = _size(shape)
    step = data.draw(st.sampled_from([1e-9, 1e-6, 1e-3, 0.1, 1.0])) * size
    direction = np.asarray(data.draw(st.tuples(*[st.floats(-1, 1)] * 3)))
    if shape.dimension == 2:
        direction[2] = 0.0
    if not np.linalg.norm(direction) > 1e-3:
        return
    q = p + step * direction / np.linalg.norm(direction)
    change = np.abs(shape.depth(q) - shape.depth(p))
    moved = np.linalg.norm(q - p, axis=1)
    slack = 1e-12 * (size + np.abs(p).max())  # round-off of the coordinates themselves
    assert np.all(change <= shape.lipschitz * moved * (1 + 1e-9) + slack), (name, (change / moved).max())


@examples(120)
@given(shape_and_points(far=1e6), st.sampled_from([0.0, 0.05, -0.05, 0.2]))
def test_project_returns_finite_points_and_lands_exact_distances(case, level):
    name, shape, p = case
    lvl = level * _size(shape)
    out = G.project(shape, p, level=lvl)
    assert out.shape == p.shape and np.all(np.isfinite(out)), (name, p[~np.isfinite(out).all(axis=1)])
    if name in ("sphere", "mesh_sphere", "plane") and abs(lvl) < 0.5:
        # an exact, smooth distance: one Newton step lands every point that has a direction
        d = shape.depth(p)
        moved = np.abs(d) < 1e3 * _size(shape)
        if name == "sphere":
            moved &= np.linalg.norm(p - shape.center, axis=1) > 1e-6
        if name == "mesh_sphere":
            moved &= np.linalg.norm(p, axis=1) > 0.1  # not the medial centre
        err = np.abs(shape.depth(out[moved]) - lvl)
        assert np.all(err <= 1e-9 * _size(shape) * (1 + np.abs(d[moved]))), (name, err.max())


@pytest.fixture(scope="module")
def fields():
    """Depth fields of the shapes the fill samples (coarse: ~20k nodes), the NaN source of issue 27."""
    out = {}
    for name in ("cube_with_holes", "mesh_pockets", "polygon_star", "cone_apex"):
        s = SHAPES[name]
        out[name] = G.DepthField(s, G.grid_spacing(s, max_points=2e4))
    return out


@examples(40)
@given(st.sampled_from(["cube_with_holes", "mesh_pockets", "polygon_star", "cone_apex"]), st.data())
def test_project_onto_a_depth_field_never_makes_a_non_finite_point(fields, name, data):
    field = fields[name]
    _, _, p = data.draw(shape_and_points(far=10.0).filter(lambda c: c[0] == name))
    for level in (0.0, 0.5 * field.spacing, 2 * field.spacing):
        out = G.project(field, p, level=level)
        assert np.all(np.isfinite(out)), (name, p[~np.isfinite(out).all(axis=1)])
        g = field.gradient(out)
        assert np.all(np.isfinite(g))
        d = field.depth(out)
        assert not np.isnan(d).any()  # -inf beyond the grid is the documented outside; NaN never
    # the interpolation keeps its stated bound sqrt(D) x the shape's, inside the grid
    q = p + data.draw(st.sampled_from([1e-6, 1e-3, 0.3])) * field.spacing * np.array([0.6, -0.48, 0.64])
    dp, dq = field.depth(p), field.depth(q)
    both = np.isfinite(dp) & np.isfinite(dq)
    moved = np.linalg.norm(q - p, axis=1)
    assert np.all(np.abs(dq[both] - dp[both]) <= field.lipschitz * moved[both] * (1 + 1e-9) + 1e-12 * _size(field))


@examples(60)
@given(st.integers(1, 40), st.integers(2, 3), st.data())
def test_finite_points_refuses_exactly_the_non_finite(n, dim, data):
    p = np.asarray(data.draw(st.lists(st.tuples(*[st.floats(-1e300, 1e300)] * dim), min_size=n, max_size=n)))
    bad = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, dim - 1),
                                       st.sampled_from([math.nan, math.inf, -math.inf])), max_size=3))
    for i, k, v in bad:
        p[i, k] = v
    if bad:
        with pytest.raises(NonFinitePoints, match="the step"):
            G.finite_points(p, "the step")
        with pytest.raises(NonFinitePoints, match="KD-tree"):
            G.kd_tree(p)
    else:
        assert G.finite_points(p, "the step") is p
        assert G.kd_tree(p).n == n


@pytest.mark.parametrize("shape", [G.Plane((0.0, 0.0, 0.5), (1.0, 1.0, 0.0)), G.Cylinder("x", (0.0, 0.0), 0.5),
                                   G.Complement(G.Sphere((0.0, 0.0, 0.0), 1.0)),
                                   G.Complement(G.Cylinder("z", (0.0, 0.0), 1.0))],
                         ids=["plane", "infinite_cylinder", "complement_sphere", "complement_cylinder"])
def test_unbounded_shapes_have_finite_gradients_and_project(shape):
    """Found by the finite-everywhere property: an unbounded shape's bounds diagonal is infinite, so
    the central-difference step was inf (every gradient NaN) and project's on-level tolerance inf
    (no point ever moved); a Plane's gradient fell back on ``shape.normal``, its vector, not a method
    (TypeError).  Now the step is from the finite axes (geometry.base.extent) and a plane's gradient exact."""
    p = np.array([[-3.0, -3.0, -3.0], [0.3, 2.0, 0.1], [2.0, 0.2, -0.4]])
    g = shape.gradient(p)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, rtol=1e-6)
    out = G.project(shape, p, level=0.1)
    np.testing.assert_allclose(shape.depth(out), 0.1, atol=1e-9)
