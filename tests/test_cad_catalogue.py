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


