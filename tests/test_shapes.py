"""Shapes: exact depths, LAMMPS regions equal to the Python inside test, mesh checks and repairs,
polygons, under-resolved regions, description files."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ljworkflow import geometry as S
from ljworkflow import shapes
from ljworkflow.geometry import base, mesh as geometry_mesh
from ljworkflow.errors import InvalidInput, MeshDefect

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "shapes"
rng = np.random.default_rng(0)


def test_cube_with_holes_volume_exact():
    # cube 2a minus three orthogonal bores of radius r: inclusion-exclusion with Steinmetz solids
    a, r = 1.0, 0.3
    shape = S.cube_with_holes(2 * a, r)
    bores = 3 * math.pi * r**2 * 2 * a - 3 * (16 / 3) * r**3 + 8 * (2 - math.sqrt(2)) * r**3
    assert shape.volume == pytest.approx(8 * a**3 - bores, rel=2e-3)


@pytest.mark.parametrize("shape", [
    S.Sphere((0.1, 0.2, 0.3), 1.0), S.Block((0, 0, 0), (1, 2, 3)),
    S.Cylinder("y", (0.0, 0.5), 0.7, -1.0, 1.0), S.Cone("z", (0.0, 0.0), 1.0, 0.4, -1.0, 1.0),
    S.Prism((0, 0, 0), (2, 1, 1), (0.3, 0.2, 0.1))])
def test_inward_offsets_are_exact(shape):
    """offset(d).depth == depth - d for points deeper than d (convex primitives)."""
    lo, hi = shape.bounds
    p = lo + rng.random((20000, 3)) * (hi - lo)
    d = shape.depth(p)
    dd = 0.15
    inside = d > dd
    assert inside.sum() > 1000
    np.testing.assert_allclose(shape.offset(dd).depth(p[inside]), d[inside] - dd, atol=1e-9)


def test_depth_is_a_distance():
    """|depth| equals the distance to densely sampled surface points (cone, exact formula)."""
    cone = S.Cone("x", (0.0, 0.0), 1.0, 0.2, 0.0, 2.0)
    surf = S.surface_samples(cone, 200000, seed=1)
    np.testing.assert_allclose(cone.depth(surf), 0.0, atol=2e-6)
    p = np.array([[1.0, 0.0, 0.0], [-0.5, 0.3, 0.0], [1.0, 2.0, 0.0], [2.5, 0.1, 0.0]])
    from scipy.spatial import cKDTree

    nearest, _ = cKDTree(surf).query(p)
    np.testing.assert_allclose(np.abs(cone.depth(p)), nearest, atol=0.01)


def test_lammps_regions_match_python_inside_test(tmp_path):
    """The rendered region commands select in LAMMPS exactly the points Python calls inside."""
    from ljworkflow.engine import Simulation, render

    shape = S.Union((S.cube_with_holes(2.0, 0.4),
                     S.Intersect((S.Sphere((1.5, 0, 0), 0.6), S.Complement(S.Ellipsoid((1.5, 0, 0), (0.3, 0.4, 0.5))))),
                     S.Cone("z", (-1.5, 0.0), 0.5, 0.0, -1.0, 1.0),
                     S.Prism((-0.5, 1.2, -0.5), (0.5, 1.8, 0.5), (0.2, 0.1, -0.1))))
    cmds = shape.region_commands("t")
    lo, hi = shape.bounds
    p = lo + rng.random((4000, 3)) * (hi - lo)
    depth = shape.depth(p)
    p = p[np.abs(depth) > 1e-6]
    text = render("fill_grow.lmp.j2", title="region test", scales=__import__("ljworkflow.units").units.Scales(),
                  dimension=3, boundary="f f f", box=np.array([lo - 1, hi + 1]), ntypes=1, groups=[],
                  tables=_dummy_tables(), walls=None, separations=None, neighbor_skin=0.3, region_cmds=cmds,
                  thermo_every=1, threads=1)
    with Simulation(tmp_path, log=None) as sim:
        sim.commands(text)
        sim.create_atoms(np.ones(len(p), int), p, np.full(len(p), 0.01), np.ones(len(p)))
        sim.command(f"group inside region {cmds[-1].id}")
        sim.command("variable n equal count(inside)")
        n = int(sim.lmp.extract_variable("n"))
    assert n == int(np.sum(shape.contains(p)))


def test_flush_faces_of_a_union_keep_their_wall(tmp_path):
    """A fin flush with the slab it stands on (both end at x = 0): LAMMPS keeps a child's wall
    contact only outside the other children, boundary counted inside, so the flush faces
    cancelled each other's wall and a particle 0.3 from x = 0 in the overlap felt nothing
    (fills of such a union crashed, "Particle outside surface of region").  The emitted
    children are staggered by SEAM: exactly one harmonic contact, energy (0.3 - 1)^2."""
    from ljworkflow.engine import Simulation, render

    shape = S.Union((S.Block((0, 0, 0), (4, 4, 2)), S.Block((0, 1.5, 1), (4, 2.5, 4))))
    cmds = shape.region_commands("t")
    assert cmds[1].args[0] == ("num", pytest.approx(4 * S.SEAM, rel=1e-6))  # the fin's x lo, eroded
    text = render("fill_grow.lmp.j2", title="flush faces", scales=__import__("ljworkflow.units").units.Scales(),
                  dimension=3, boundary="f f f", box=np.array([[-1.0, -1, -1], [5, 5, 5]]), ntypes=1, groups=[],
                  tables=_dummy_tables(), walls=None, separations=None, neighbor_skin=0.3, region_cmds=cmds,
                  thermo_every=1, threads=1)
    with Simulation(tmp_path, log=None) as sim:
        sim.commands(text)
        sim.create_atoms(np.ones(1, int), np.array([[0.3, 2.0, 1.5]]), np.full(1, 0.01), np.ones(1))
        sim.command(f"fix w all wall/region {cmds[-1].id} harmonic 1.0 1.0 1.0")
        sim.command("fix_modify w energy yes")
        sim.command("run 0")
        e = sim.lmp.get_thermo("pe")
    assert e == pytest.approx(0.49, rel=1e-6)


def _dummy_tables():
    from ljworkflow.tables import PairTables, TableSection

    return PairTables("none", "lj/cut", "linear", 0, (TableSection(1, 1, "P", 0.5, 0.1, 0.0, 0.1, 12, 6),), 0, 0)


def test_mesh_depth_matches_analytic_box_everywhere():
    """Pseudonormal signs are right next to faces, edges and corners of a 12-triangle box."""
    mesh = S.check_mesh(trimesh.creation.box((2, 2, 2)))
    block = S.Block((-1, -1, -1), (1, 1, 1))
    p = rng.uniform(-1.5, 1.5, (20000, 3))
    corners = np.array([[1, 1, 1], [-1, 1, 1], [1, -1, 1]]) * (1 + rng.uniform(-0.02, 0.02, (3, 1)))
    p = np.vstack([p, corners])
    np.testing.assert_allclose(mesh.depth(p), block.depth(p), atol=1e-9)


def test_mesh_depth_is_the_distance_to_the_nearest_triangle_deep_inside_too():
    """A scan-like blob (marching cubes of a bumpy ball, 12.7k small triangles): |depth| equals
    trimesh's closest-point distance at points everywhere in its box, the deep ones included,
    to trimesh's own error (1.6e-6 here; against a search of every triangle, ours is the
    nearer by that much); the sign is inside-ness.  The k nearest triangle centres' depths
    used before were 1.5e-4 too far at one point of these 20k (0.4 % of the scan-like mesh's
    box, up to 0.34 particle radii)."""
    from skimage import measure

    g = np.linspace(-1.3, 1.3, 48)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    f = np.sqrt(X**2 + Y**2 + Z**2) - 1 - 0.12 * np.sin(5 * X) * np.sin(4 * Y) * np.sin(3 * Z)
    v, faces, _, _ = measure.marching_cubes(f, 0.0, spacing=(g[1] - g[0],) * 3)
    mesh = S.check_mesh(trimesh.Trimesh(v + g[0], faces[:, ::-1]))
    p = np.random.default_rng(4).uniform(-1.2, 1.2, (20000, 3))
    _, dist, _ = trimesh.proximity.closest_point(mesh.mesh, p)
    d = mesh.depth(p)
    np.testing.assert_allclose(np.abs(d), dist, rtol=0, atol=1e-5)
    assert (d > 0).sum() > 5000 and np.array_equal(d[:500] > 0, mesh.mesh.contains(p[:500]))


def test_mesh_depth_sphere_and_volume():
    mesh = S.check_mesh(trimesh.creation.icosphere(4, radius=3.0))
    p = rng.uniform(-4, 4, (5000, 3))
    err = mesh.depth(p) - (3.0 - np.linalg.norm(p, axis=1))
    assert np.abs(err).max() < 0.005  # faceting of a 5120-face icosphere
    assert mesh.volume == pytest.approx(4 / 3 * math.pi * 27, rel=0.003)


def test_mesh_repairs_are_reported():
    box = trimesh.creation.box((1, 1, 1))
    inv = box.copy()
    inv.invert()
    assert any("inverted" in r for r in S.check_mesh(inv).repairs)
    soup = trimesh.Trimesh(box.triangles.reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)
    rep = S.check_mesh(soup).repairs
    assert any("duplicate vertices" in r for r in rep)
    flipped = box.copy()
    flipped.faces[0] = flipped.faces[0][::-1]
    fixed = S.check_mesh(flipped)
    assert any("winding" in r for r in fixed.repairs) and fixed.volume == pytest.approx(1.0)
    # a gap of 1e-9 between two copies of a vertex: closed by the gap tolerance
    gap = trimesh.Trimesh(soup.vertices + rng.uniform(-1e-9, 1e-9, soup.vertices.shape), soup.faces, process=False)
    closed = S.check_mesh(gap, gap_tolerance=1e-7)
    assert closed.volume == pytest.approx(1.0, rel=1e-6)


def test_mesh_defects_raise_with_where(tmp_path):
    box = trimesh.creation.box((1, 1, 1))
    open_box = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)
    with pytest.raises(MeshDefect, match="open surface: 3 boundary edges"):
        S.check_mesh(open_box)
    two = trimesh.util.concatenate([box, box.copy().apply_translation((0.5, 0, 0))])
    with pytest.raises(MeshDefect, match="self-intersecting"):
        S.check_mesh(two)
    bad = box.copy()
    bad.vertices[3] = np.nan
    with pytest.raises(MeshDefect, match="non-finite"):
        S.check_mesh(bad)
    empty = tmp_path / "empty.stl"
    empty.write_text("")
    with pytest.raises((MeshDefect, InvalidInput)):
        S.load_mesh(empty)


def test_two_separate_bodies_accepted_and_counted():
    box = trimesh.creation.box((1, 1, 1))
    two = trimesh.util.concatenate([box, box.copy().apply_translation((3, 0, 0))])
    m = S.check_mesh(two)
    assert m.bodies == 2 and m.volume == pytest.approx(2.0)


def test_polygon_with_hole():
    pg = S.Polygon([[0, 0], [0, 4], [4, 4], [4, 0]], ([[1, 1], [2, 1], [2, 2], [1, 2]],))
    assert "outer ring made counter-clockwise" in pg.repairs
    assert pg.volume == pytest.approx(15.0)
    d = pg.depth(np.array([[0.5, 0.5, 0], [1.5, 1.5, 0], [3, 3, 0], [5, 5, 0], [1.5, 0.5, 0]]))
    np.testing.assert_allclose(d, [0.5, -0.5, 1.0, -math.sqrt(2), 0.5])
    with pytest.raises(InvalidInput, match="cross"):
        S.Polygon([[0, 0], [1, 1], [1, 0], [0, 1]])


def test_under_resolved_thin_wall_and_slit():
    r = 0.1
    plate = S.Union((S.Block((0, 0, 0), (1, 1, 1)), S.Block((1, 0, 0), (2.5, 1, 0.12))))
    found = S.under_resolved(plate, r)
    thin = [f for f in found if f.kind == "thin material"]
    assert len(thin) == 1 and thin[0].thickness == pytest.approx(0.12, abs=0.03)
    assert thin[0].center[0] > 1.0  # on the fin, not the cube
    slit = S.Block((0, 0, 0), (2, 1, 1)) - S.Block((0.95, -1, 0.3), (1.05, 2, 2))
    gaps = [f for f in S.under_resolved(slit, r) if f.kind == "narrow gap"]
    assert gaps and gaps[0].thickness == pytest.approx(0.1, abs=0.03)
    assert S.under_resolved(S.Sphere((0, 0, 0), 1.0), r) == []


def test_an_under_resolved_fin_says_the_radius_that_resolves_it():
    # a fin 1 mm thick on a slab, at r = 0.8 mm: the radius offered is checked on the region and,
    # here, on the whole shape (measured 0.418 mm, 0.42 of the thickness; ~2 s)
    from ljworkflow.geometry import with_resolving_radii

    slab = S.Block((0, 0, 0), (20e-3, 20e-3, 4e-3))
    shape = S.Union((slab, S.Block((0, 9.5e-3, 4e-3), (20e-3, 10.5e-3, 10e-3))))
    weak = with_resolving_radii(shape, 0.8e-3, S.under_resolved(shape, 0.8e-3))
    assert len(weak) == 1 and 0.3e-3 < weak[0].radius_to_resolve < 0.5e-3
    assert "a skin radius of 0.000418 resolves it" in str(weak[0])
    assert S.under_resolved(shape, weak[0].radius_to_resolve) == []
    assert weak[0].to_dict()["radius_to_resolve"] == weak[0].radius_to_resolve


def test_thin_keeps_min_distance_and_is_maximal():
    p = rng.random((3000, 3))
    keep = S.thin(p, 0.05)
    from scipy.spatial import cKDTree

    kept = p[keep]
    assert len(cKDTree(kept).query_pairs(0.05)) == 0
    dist, _ = cKDTree(kept).query(np.delete(p, keep, axis=0))
    assert dist.max() < 0.05  # every dropped point has a kept neighbour: maximal


def test_boundary_points_cover_the_surface():
    sphere = S.Sphere((0, 0, 0), 2.0)
    pts = S.boundary_points(sphere, 0.2)
    np.testing.assert_allclose(sphere.depth(pts), 0, atol=1e-6)
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(pts).query(S.surface_samples(sphere, 5000))
    assert gap.max() < 0.2


@pytest.mark.parametrize("dim", [2, 3])
def test_depth_field_interpolates_its_grid(dim, monkeypatch):
    """The field's own kernel against scipy's general interpolator on the same grid: equal to
    1e-12 everywhere inside the grid, -inf beyond it; its gradient that of the interpolation
    (central differences of scipy's, within the cells), 0 beyond.  In chunks on every core (7
    here), the same numbers as in one."""
    from scipy.interpolate import RegularGridInterpolator

    shape = S.cube_with_holes(1.0, 0.25) if dim == 3 else S.Polygon([(0, 0), (1, 0), (0.3, 0.8)])
    f = S.DepthField(shape, 0.05)
    ref = RegularGridInterpolator(f.axes, f.values, bounds_error=False, fill_value=-np.inf)
    lo, hi = shape.bounds
    p = np.zeros((20000, 3))
    p[:, :dim] = np.random.default_rng(1).uniform(lo[:dim] - 0.3, hi[:dim] + 0.3, (20000, dim))
    whole = f.depth_and_gradient(p)  # one chunk
    monkeypatch.setattr(base, "FIELD_CHUNK", 3000)
    a, b = ref(p[:, :dim]), f.depth(p)
    assert np.array_equal(b, whole[0]) and np.array_equal(f.gradient(p), whole[1])
    assert 0 < np.isinf(a).sum() < len(p)  # some points beyond the grid, most inside
    assert (np.isinf(a) == np.isinf(b)).all()
    np.testing.assert_allclose(b[np.isfinite(a)], a[np.isfinite(a)], atol=1e-12)
    g, e = f.gradient(p), 1e-7
    cell = (p[:, :dim] - f.origin) / f.spacing
    inner = np.isfinite(a) & np.all(np.abs(cell - np.round(cell)) > 1e-4, axis=1)  # not on a cell face
    for k in range(dim):
        dp = np.zeros(dim)
        dp[k] = e
        fd = (ref(p[inner, :dim] + dp) - ref(p[inner, :dim] - dp)) / (2 * e)
        np.testing.assert_allclose(g[inner, k], fd, atol=1e-6)
    assert np.abs(g[inner, :dim]).max() > 0.5 and not g[:, dim:].any() and not g[np.isinf(a)].any()
    both = f.depth_and_gradient(p)  # one pass, the same numbers
    assert np.array_equal(both[0], b) and np.array_equal(both[1], g)


def test_a_sphere_s_gradient_is_the_differences_one():
    """The sphere's exact gradient (the inward normal) against the central differences of the
    base class, and 0 at the centre, as they give."""
    sphere = S.Sphere((0.1, -0.2, 0.3), 1.0)
    p = np.random.default_rng(2).uniform(-1.5, 1.5, (5000, 3))
    np.testing.assert_allclose(sphere.gradient(p), S.Shape.gradient(sphere, p), atol=1e-8)
    assert not sphere.gradient(np.array([[0.1, -0.2, 0.3]])).any()


def test_mesh_depth_field_is_exact_where_it_counts(monkeypatch):
    """A mesh's field (a rod along its box's diagonal): every node inside or within ``pad``
    outside holds the exact depth; the far outside, from a grid twice as coarse, is within its
    bound (sqrt(3) * 2 spacings) and negative; far fewer exact depths than nodes."""
    import trimesh

    rod = trimesh.creation.cylinder(radius=0.1, height=2.0, sections=32)  # along a diagonal of its box
    rod.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], [1, 1, 1]))
    mesh = S.check_mesh(rod)
    calls = []
    depth = S.mesh_depth
    monkeypatch.setattr(geometry_mesh, "mesh_depth", lambda q, p, **kw: calls.append(len(p)) or depth(q, p, **kw))
    monkeypatch.setattr(base, "FAR_FIELD_FROM", 1000)
    far = S.DepthField(mesh, 0.04, pad=0.1)
    exact_count = sum(calls)
    monkeypatch.setattr(base, "FAR_FIELD_FROM", 10**12)
    full = S.DepthField(mesh, 0.04, pad=0.1)
    assert far.values.shape == full.values.shape
    a, b = far.values.ravel(), full.values.ravel()
    near = b > -0.1
    assert np.array_equal(a[near], b[near])
    assert (a[~near] < 0).all() and np.abs(a - b).max() <= 2 * math.sqrt(3) * 0.04
    assert exact_count < 0.6 * a.size, (exact_count, a.size)


@pytest.mark.parametrize("name", ["cube_with_holes.toml", "plate_with_holes.json", "fin.toml"])
def test_example_description_files(name):
    shape = S.read_shape(EXAMPLES / name)
    assert shape.volume > 0


def test_bad_description_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[shape]\nsphere = {center = [0, 0, 0]}\n')
    with pytest.raises(InvalidInput, match="radius"):
        S.read_shape(f)
    f.write_text('[shape]\ntorus = {r = 1}\n')
    with pytest.raises(InvalidInput, match="one of"):
        S.read_shape(f)


def test_scan_like_marching_cubes_mesh_inside_is_inside():
    """A segmented, noisy image through marching cubes (skimage's winding points inwards, so
    check_mesh inverts it): the sign test must agree with trimesh's ray test everywhere, the
    self-intersection check must pass.  Regression: trimesh's cached face normals stayed
    flipped after the inversion and every inside point read as outside."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks.fill_speed import scan_like_mesh

    m = scan_like_mesh()
    assert any("inverted" in r for r in m.repairs)
    lo, hi = m.bounds
    p = lo + np.random.default_rng(1).random((3000, 3)) * (hi - lo)
    d = m.depth(p)
    far = np.abs(d) > 1e-6  # ties on the surface aside
    assert np.array_equal((d > 0)[far], m.mesh.contains(p)[far])


# --------------------------------------------------------------------------------------
# self-intersections: triangle crossings (where), nesting, coincident overlaps

_BOX = re.compile(r"inside the box (\[[^\]]*\]) \.\. (\[[^\]]*\]), the first near (\[[^\]]*\])")


def _where(exc):
    """(lo, hi, first point) named by a crossing error."""
    return tuple(np.array(json.loads(s)) for s in _BOX.search(str(exc.value)).groups())


def test_overlapping_spheres_refused_with_the_lens_as_location():
    r, c2 = 1.0, np.array([1.2, 0.0, 0.0])
    ball = trimesh.creation.icosphere(4, radius=r)
    with pytest.raises(MeshDefect, match="self-intersecting: .* between different bodies") as exc:
        S.check_mesh(trimesh.util.concatenate([ball, ball.copy().apply_translation(c2)]))
    lo, hi, p = _where(exc)
    # the lens: x in [c2 - r, r], |y|, |z| <= h; the surfaces meet on the circle x = 0.6, radius h
    h = math.sqrt(r**2 - (c2[0] / 2) ** 2)
    assert np.all(lo >= [c2[0] - r, -h, -h]) and np.all(hi <= [r, h, h])
    assert np.linalg.norm(p) <= r and np.linalg.norm(p - c2) <= r
    assert abs(p[0] - 0.6) < 1e-6 and math.hypot(p[1], p[2]) == pytest.approx(h, abs=0.01)
    assert np.all(hi[1:] - lo[1:] > 1.9 * h - 0.02)  # the whole circle, not one spot


def test_dent_through_a_thin_box_refused_though_the_volume_passes():
    s, top, bottom, tip = 1 / 32, 0.05, -0.05, -0.08
    box = trimesh.creation.box((1, 1, top - bottom))
    m = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.05))
    k = np.argmin(np.linalg.norm(m.vertices - [0, 0, top], axis=1))
    m.vertices[k] = [0, 0, tip]  # a grid vertex of the top pushed through the bottom
    S.check_enclosed_volume(S.Mesh(m), "dent", "")  # the volume check alone lets it through
    with pytest.raises(MeshDefect, match="within one body: the surface passes through itself") as exc:
        S.check_mesh(m)
    lo, hi, p = _where(exc)
    # the dent's pyramid (neighbours <= s away in x and y) meets the bottom plane this far from its axis
    reach = s * (1 - (top - bottom) / (top - tip))
    assert np.all(np.abs(np.r_[lo[:2], hi[:2]]) <= reach + 1e-6)  # the message rounds to 1e-6
    assert lo[2] == pytest.approx(bottom, abs=1e-6) and hi[2] == pytest.approx(bottom, abs=1e-6)


def _scan_like():
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks.fill_speed import scan_like_mesh

    return scan_like_mesh().mesh


def _hollow_ball():
    cavity = trimesh.creation.icosphere(3, radius=0.5)
    cavity.invert()
    return trimesh.util.concatenate([trimesh.creation.icosphere(4), cavity])


@pytest.mark.parametrize("make", [lambda: trimesh.creation.icosphere(5),
                                  lambda: trimesh.creation.torus(1.0, 0.4, major_sections=128, minor_sections=64),
                                  _hollow_ball, _scan_like], ids=["icosphere", "torus", "hollow ball", "scan-like"])
def test_clean_meshes_have_no_crossings_and_are_accepted(make):
    mesh = make()
    tol = 1e-6 * np.linalg.norm(mesh.extents)
    pairs, _ = S.crossing_pairs(mesh.triangles, mesh.faces, tol)
    assert len(pairs) == 0
    assert S.check_mesh(mesh).volume == pytest.approx(mesh.volume)


def test_nested_sphere_refused_and_located():
    outer = trimesh.creation.icosphere(4)
    inner = trimesh.creation.icosphere(3, radius=0.5).apply_translation((0.1, 0, 0))
    with pytest.raises(MeshDefect, match="no triangles cross, but the body between .* lies .*inside another body "
                                         "of the same orientation") as exc:
        S.check_mesh(trimesh.util.concatenate([outer, inner]))
    where = re.search(r"the body between (\[[^\]]*\]) and (\[[^\]]*\])", str(exc.value)).groups()
    np.testing.assert_allclose([json.loads(g) for g in where], inner.bounds, atol=1e-6)


def test_overlap_along_coincident_faces_refused_by_the_volume_check():
    """Two boxes sharing part of the plane of a face: every contact is touching (no crossing),
    and neither body's probe point is inside the other, so only the enclosed volume sees it."""
    box = trimesh.creation.box((1, 1, 1))
    with pytest.raises(MeshDefect, match="surface integral gives volume 2 .* touch or coincide"):
        S.check_mesh(trimesh.util.concatenate([box, box.copy().apply_translation((0, 0.5, 0))]))


def test_crossing_test_on_hand_made_pairs():
    """Shared vertex and crossing: found; shared vertex and apart, coplanar overlap, an edge
    lying on the other triangle, disjoint: not crossing."""
    a = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    others = np.array([[[0, 0, 0], [0.3, 0.3, 1], [0.3, 0.3, -1]],        # fan folded through itself
                       [[0, 0, 0], [-0.3, -0.3, 1], [-0.3, -0.3, -1]],    # shares the vertex only
                       [[0.1, 0.1, 0], [0.8, 0.1, 0], [0.1, 0.8, 0]],     # coplanar, overlapping
                       [[0.2, 0.2, 0], [0.6, 0.2, 0], [0.4, 0.2, 1]],     # edge on the face
                       [[2, 2, -1], [2, 3, 1], [3, 2, 1]]], float)        # crosses the plane elsewhere
    A = np.broadcast_to(a, others.shape)
    hit, seg = S.triangles_cross(A, others, 1e-9)
    assert hit.tolist() == [True, False, False, False, False]
    np.testing.assert_allclose(np.sort(seg[0], axis=0), [[0, 0, 0], [0.3, 0.3, 0]], atol=1e-12)
    assert S.triangles_cross(others, A, 1e-9)[0].tolist() == hit.tolist()
    # through the broad phase: the pair sharing vertex 0 is tested, not skipped
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1], [0.3, 0.3, -1]], float)
    faces = np.array([[0, 1, 2], [0, 3, 4]])
    assert S.crossing_pairs(v[faces], faces, 1e-9)[0].tolist() == [[0, 1]]


def _segment_hits_triangle(p, q, t):
    """Reference: does the segment p-q meet triangle t (generic position)?  Solves
    p + s (q - p) = t0 + u (t1 - t0) + v (t2 - t0)."""
    m = np.stack([q - p, t[:, 0] - t[:, 1], t[:, 0] - t[:, 2]], axis=-1)
    s, u, v = np.linalg.solve(m, (t[:, 0] - p)[..., None])[..., 0].T
    return (s >= 0) & (s <= 1) & (u >= 0) & (v >= 0) & (u + v <= 1)


def test_crossing_test_agrees_with_edge_piercing_on_random_pairs():
    """Two triangles in generic position intersect iff an edge of one pierces the other."""
    g = np.random.default_rng(3)
    A, B = g.random((20000, 3, 3)), g.random((20000, 3, 3))
    ref = np.zeros(len(A), bool)
    for T, U in ((A, B), (B, A)):
        for e in range(3):
            ref |= _segment_hits_triangle(T[:, e], T[:, (e + 1) % 3], U)
    hit, seg = S.triangles_cross(A, B, 1e-12)
    assert ref.sum() > 1000 and np.array_equal(hit, ref)
    # the common segment lies on both triangles' planes
    for T in (A, B):
        n = np.cross(T[hit, 1] - T[hit, 0], T[hit, 2] - T[hit, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        np.testing.assert_allclose(np.einsum("kpj,kj->kp", seg - T[hit, :1], n), 0, atol=1e-9)


def test_candidate_pairs_are_every_overlapping_box_pair():
    """The KD-tree / R-tree split finds exactly the brute-force box overlaps on a mesh mixing
    big flat faces, slivers and small triangles."""
    mesh = trimesh.util.concatenate([trimesh.creation.box((3, 3, 3)), trimesh.creation.icosphere(2),
                                     trimesh.creation.cylinder(0.5, 2.5, sections=64)])
    tri = mesh.triangles
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    i, j = np.triu_indices(len(tri), 1)
    brute = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    found = np.sort(S.candidate_pairs(tri), axis=1)
    assert len(found) == brute.sum()
    assert {tuple(p) for p in found} == set(zip(i[brute].tolist(), j[brute].tolist()))


@pytest.mark.parametrize("dim", [2, 3])
def test_quasi_random_points_integrate_better_than_random_ones(dim):
    """The R_d sequence's estimate of a ball's share of the unit box, 2^14 points: within 0.4 of
    Monte Carlo's standard deviation on each of 5 seeds (random points pass that with a
    chance of 0.3 %), in [0, 1)^d, and another seed gives other points."""
    exact = math.pi * 0.16 if dim == 2 else 4 / 3 * math.pi * 0.064
    sigma = math.sqrt(exact * (1 - exact) / (1 << 14))
    for seed in range(5):
        u = S.quasi_random(1 << 14, dim, seed)
        assert u.shape == (1 << 14, dim) and u.min() >= 0 and u.max() < 1
        assert abs(np.mean(np.sum((u - 0.5) ** 2, axis=1) < 0.16) - exact) < 0.4 * sigma
    assert not np.allclose(S.quasi_random(100, dim, 0), S.quasi_random(100, dim, 1))


def test_project_lands_on_the_level_and_known_depths_change_nothing():
    """Newton steps along the gradient put points of a CSG shape and of a mesh's sampled field
    on depth == level (to 1e-7 of the size in 3 steps); passing the depths already known gives
    the same points bit for bit; NaN rows stay NaN."""
    mesh = S.check_mesh(trimesh.creation.torus(1.0, 0.4))
    for shape in (S.cube_with_holes(1.0, 0.25), S.DepthField(mesh, 0.02)):
        lo, hi = shape.bounds
        p = np.random.default_rng(6).uniform(lo, hi, (4000, 3))
        d = shape.depth(p)
        p = p[np.abs(d - 0.1) < 0.08]
        p[0] = np.nan
        with np.errstate(invalid="ignore"):
            a = S.project(shape, p, 0.1, steps=3)
            b = S.project(shape, p, 0.1, steps=3, depths=shape.depth(p))
        assert np.array_equal(a, b, equal_nan=True) and np.isnan(a[0]).all()
        assert len(a) > 500 and np.abs(shape.depth(a[1:]) - 0.1).max() < 1e-7
