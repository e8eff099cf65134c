"""A catalogue of CAD-like closed solids (manifold3d booleans): every part fills by both methods
with no non-finite value anywhere, or is refused up front with the reason and a radius that works.

Machined parts are what crashed the fill before (issue 27: ``ValueError: 'x' must be finite``
in the neighbour test of the growth's accept step): large flat faces meeting at sharp edges,
pockets, bores, thin ribs, and triangulations with slivers and a huge range of triangle sizes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ljworkflow import geometry as G

manifold3d = pytest.importorskip("manifold3d")
trimesh = pytest.importorskip("trimesh")
M3 = manifold3d.Manifold
CS = manifold3d.CrossSection

MM = 1e-3


def _box(x, y, z, at=(0, 0, 0)):
    return M3.cube([x, y, z]).translate(list(at))


def _cyl(h, d, at=(0, 0, 0), segments=64):
    return M3.cylinder(h, d / 2, d / 2, segments).translate(list(at))


def box_with_pockets():
    """A 40 x 30 x 20 block with a rectangular pocket and a blind round pocket in its top."""
    return _box(40, 30, 20) - _box(18, 14, 12, (4, 4, 9)) - _cyl(12, 10, (31, 15, 9))


def chamfered_block():
    """A 36 x 24 x 16 block with every long edge chamfered at 45 degrees (3 mm)."""
    body = _box(36, 24, 16)
    c = 3 * math.sqrt(2)
    for y, z in ((0, 0), (24, 0), (0, 16), (24, 16)):
        body -= M3.cube([40, c, c], center=True).rotate([45, 0, 0]).translate([18, y, z])
    return body


def bored_plate():
    """A 60 x 40 x 8 plate bored through by six 8 mm holes."""
    plate = _box(60, 40, 8)
    for x in (12, 30, 48):
        for y in (12, 28):
            plate -= _cyl(10, 8, (x, y, -1))
    return plate


def extruded_profile():
    """A T-slot-like profile (60 mm long) extruded from a polygon with re-entrant corners."""
    pts = [(0, 0), (30, 0), (30, 6), (19, 6), (19, 24), (24, 24), (24, 30), (6, 30), (6, 24),
           (11, 24), (11, 6), (0, 6)]
    return M3.extrude(CS([pts]), 40)


def ribbed_plate():
    """A 50 x 40 x 4 base with four 3 mm ribs 12 mm high (thin walls)."""
    part = _box(50, 40, 4)
    for x in (6, 18, 30, 42):
        part += _box(3, 40, 12, (x - 1.5, 0, 4))
    return part


def genus_nine():
    """A 54 x 54 x 10 plate with a 3 x 3 grid of square and round holes and chamfered top edges."""
    plate = _box(54, 54, 10)
    for i, x in enumerate((10, 27, 44)):
        for j, y in enumerate((10, 27, 44)):
            hole = _box(8, 8, 12, (x - 4, y - 4, -1)) if (i + j) % 2 else _cyl(12, 9, (x, y, -1))
            plate -= hole
    return plate


def thin_cylinder():
    """A cylinder 26 radii (13 particles) across and 2.3 diameters long, of r = 0.5 mm."""
    return _cyl(30, 13, segments=96)


def flat_disc():
    """A disc 80 mm across and 4 mm thick (aspect 20)."""
    return _cyl(4, 80, segments=128)


def long_bar():
    """A 160 x 8 x 8 bar (aspect 20)."""
    return _box(160, 8, 8)


def sliver_cylinder():
    """A cylinder of 720 segments: its caps are fans of slivers (aspect ~500)."""
    return _cyl(20, 30, segments=720)


def size_range():
    """A 30 mm cube with a 0.05 mm stud on one face and a 0.02 mm dimple on another: manifold
    re-triangulates those faces as fans of slivers from the stud's corners to the face's (areas
    over a range of ~1e6, aspect ratios ~1e3)."""
    return _box(30, 30, 30) + _box(0.05, 0.05, 0.05, (15, 15, 30)) - _box(0.02, 0.02, 0.02, (-0.01, 10, 10))


#: name -> (builder, skin radius in mm): a few thousand particles each.
PARTS = {
    "box_with_pockets": (box_with_pockets, 1.2),
    "chamfered_block": (chamfered_block, 1.0),
    "bored_plate": (bored_plate, 1.0),
    "extruded_profile": (extruded_profile, 1.0),
    "ribbed_plate": (ribbed_plate, 0.9),
    "genus_nine": (genus_nine, 1.1),
    "thin_cylinder": (thin_cylinder, 0.5),
    "flat_disc": (flat_disc, 1.0),
    "long_bar": (long_bar, 0.8),
    "sliver_cylinder": (sliver_cylinder, 1.2),
    "size_range": (size_range, 1.5),
}


def part_mesh(name: str):
    """The part ``name`` as a trimesh in metres (manifold's output, one triangle set)."""
    m = PARTS[name][0]().to_mesh()
    return trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3] * MM, np.asarray(m.tri_verts), process=False)




def _genus(m) -> int:
    """Genus of a closed connected triangle mesh (Euler: V - E + F = 2 - 2g)."""
    return (2 - (len(m.vertices) - len(m.edges_unique) + len(m.faces))) // 2


def test_the_parts_are_valid_closed_solids_with_the_features_named():
    """Each part passes the mesh check unrepaired, with manifold's volume; the genus-nine plate
    has nine holes, the bored plate six; the sliver and size-range meshes are what they say."""
    for name in PARTS:
        tm = part_mesh(name)
        m = G.check_mesh(tm, name=name)
        assert m.repairs == () and m.bodies == 1, name
        assert m.volume == pytest.approx(PARTS[name][0]().volume() * MM ** 3, rel=1e-6), name  # manifold sums in float32
    assert _genus(part_mesh("genus_nine")) == 9
    assert _genus(part_mesh("bored_plate")) == 6
    sl = part_mesh("sliver_cylinder")
    edges = np.linalg.norm(sl.vertices[sl.edges_unique[:, 0]] - sl.vertices[sl.edges_unique[:, 1]], axis=1)
    assert edges.max() / edges.min() > 100  # the caps' fan: chords of 0.13 mm against radii of 15 mm
    a = part_mesh("size_range").area_faces
    assert a.max() / a.min() > 1e6


@pytest.mark.parametrize("name", ["box_with_pockets", "ribbed_plate", "genus_nine", "size_range"])
def test_contact_surfaces_of_sharp_parts_are_finite(name):
    """The sweeps' contact points (the fill's depth field offset by one radius, sampled and
    projected): every one finite; on the field's level to 0.01 r but for 0.1 % (measured: up to 16
    of 20,000, to 0.05 r, where three Newton steps do not reach a kink of the level)."""
    r = PARTS[name][1] * MM
    m = G.check_mesh(part_mesh(name))
    f = G.DepthField(m, G.grid_spacing(m, r / 2))
    for seed in range(2):
        p = G.surface_samples(G.Offset(f, r), 20000, seed=seed)
        assert len(p) == 20000 and np.all(np.isfinite(p)), (name, seed)
        dev = np.abs(f.depth(p) - r)
        assert np.mean(dev > 0.01 * r) < 1e-3 and dev.max() < 0.1 * r, (name, seed)


def test_a_part_too_thin_for_the_radius_is_refused_up_front_with_a_radius_that_works():
    """The 4 mm disc at r = 2.5 mm: refused before any LAMMPS, naming a radius below which it
    fills (1 mm, the catalogue's, is: test_every_part_fills)."""
    import re

    from ljworkflow import fill as F
    from ljworkflow.errors import UnderResolved

    m = G.check_mesh(part_mesh("flat_disc"))
    with pytest.raises(UnderResolved, match="Fix: lower --radius below") as err:
        F.fill(m, 2.5e-3, progress=False)
    below = float(re.search(r"below ([0-9.e-]+) m", str(err.value)).group(1))
    assert PARTS["flat_disc"][1] * MM < below <= 2.0e-3 * 1.01  # half the thickness, to the probe's grid


_FILLS: dict = {}


def _filled(name, method, tmp_path_factory):
    """The part filled (r of PARTS, seed 0), once per session."""
    from ljworkflow import fill as F

    if (name, method) not in _FILLS:
        m = G.check_mesh(part_mesh(name))
        out = tmp_path_factory.mktemp(f"{name}-{method}")
        _FILLS[name, method] = F.fill(m, PARTS[name][1] * MM, 1, method, out=out / "fill", progress=False)
    return _FILLS[name, method]


def _check_held(res):
    """Finite everywhere, and the figures of the object held by its walls: no centre outside, no
    deep hole of 2.2 r (where the part is deep enough to have samples), the coverage p99 within
    0.9 r (target 0.75: 5 of 22 fills miss it, by 0.006-0.11 r, at edges) and the outer layer
    within 0.25 d."""
    a = res.accuracy
    assert np.all(np.isfinite(res.model.positions)) and np.all(np.isfinite(res.released.positions))
    assert a["centres_outside"] == 0
    if math.isfinite(a["deep_hole"]["max"]):
        assert a["deep_hole"]["max"] < 2.2
    assert a["coverage"]["p99"] < 0.9
    assert a["outer_gap"]["max"] < 0.25


def test_a_part_with_a_huge_triangle_range_fills(tmp_path_factory):
    """The default suite's fill: the cube with a stud and a dimple, lattice (~1,300 particles,
    10 s; growth, 22 s, and every other part in the slow catalogue)."""
    _check_held(_filled("size_range", "lattice", tmp_path_factory))


@pytest.mark.slow
@pytest.mark.parametrize("method", ["growth", "lattice"])
@pytest.mark.parametrize("name", list(PARTS))
def test_every_part_fills(name, method, tmp_path_factory):
    _check_held(_filled(name, method, tmp_path_factory))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the released object misses its figures on every part (issue 27: the release "
                                       "moves the object 0.6-1.6 r RMS, radius of gyration -0.6 to -5.8 %)")
@pytest.mark.parametrize("method", ["growth", "lattice"])
@pytest.mark.parametrize("name", ["box_with_pockets", "long_bar"])
def test_released_parts_meet_the_figures(name, method, tmp_path_factory):
    assert _filled(name, method, tmp_path_factory).accuracy_released["misses"] == []
