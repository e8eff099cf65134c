"""The default dilated mesh (issue 24, item 7): closed at every size and within the figures of
item 4 -- volume within 2 % of the input, Hausdorff <= 0.75 skin diameters (d = 2 r) on smooth
shapes and <= 1.0 d on sharp-edged CSG -- on cases where the paper's triples mesh is not.

Measured (held fills of ``ljw fill``, default implicit mesh; benchmarks/skin_mesh.py and
docs/design-notes.md): blob 0.2-88k particles volume 1.005-1.021, Hausdorff 0.18-0.28 d; cube
with holes 0.2-6k particles 1.003-1.010, 0.42-0.55 d; the triples mesh of the same fills left
non-manifold edges (blob 171, cube 212, torus 915 particles) or, closed, a wrong genus and
1.64 d (cube, 1375) and 1.41 d (blob, 88k).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

import reference_fills as rf
from ljworkflow.fill import fill as make_fill
from ljworkflow.geometry.files import read_shape
from ljworkflow.surface import DEFAULT_METHOD, compare, dilated_mesh, implicit_mesh
from ljworkflow.targets import default_material

CUBE_TOML = Path(__file__).resolve().parents[1] / "examples" / "shapes" / "cube_with_holes.toml"


@pytest.fixture(scope="module")
def cube_fill(tmp_path_factory):
    # the paper's cube with holes (20 mm, bores of 10 mm), lattice at r = 1.5 mm: 212 particles,
    # about 7 diameters across the cube (3.7 s)
    r = 1.5e-3
    # at the material whose cutoff sits near the fcc's 5th shell (the default before session 19):
    # the fill this fixture was measured on; between shells the triples mesh of it is closed
    model = make_fill(read_shape(CUBE_TOML), radius=r, method="lattice", progress=False,
                      material=default_material(r), out=tmp_path_factory.mktemp("cube") / "fill").model
    return model, r


def test_default_is_implicit():
    assert DEFAULT_METHOD == "implicit"


def test_default_mesh_of_a_csg_fill_is_closed_and_within_figures(cube_fill):
    model, r = cube_fill
    shape = rf.cube_with_holes(20e-3 / r, 5e-3 / r)  # the input surface, in radii
    triples = dilated_mesh(model, method="triples")
    # the case of item 7 at a testable size: the paper's mesh leaves a non-manifold edge here
    # (measured: 1); if a changed fill closes it, this fixture no longer shows the defect
    assert not triples.closed and triples.nonmanifold_edges > 0
    m = dilated_mesh(model)
    assert m.method == "implicit" and m.closed
    acc = compare(m.trimesh.apply_scale(1 / r), shape.mesh, samples=8000)
    assert acc["euler"] == acc["reference_euler"] == -8, acc  # three crossing tunnels
    assert abs(acc["volume_ratio"] - 1) <= 0.02, acc  # measured 1.0067
    assert acc["hausdorff"] / 2 <= 1.0, acc  # sharp-edged CSG, in skin diameters; measured 0.49 d


def test_default_closes_where_triples_has_nonmanifold_edges():
    # a sparse relaxed skin (reference_fills.relaxed_fill, sphere of 8 r, 241 particles): the
    # triples' solid tetrahedra touch by an edge (measured 2 non-manifold edges, wrong genus)
    shape = rf.sphere(8.0)
    p = rf.relaxed_fill(shape, 1.0)
    assert dilated_mesh(p, 1.0, method="triples").nonmanifold_edges > 0
    m = dilated_mesh(p, 1.0)
    acc = compare(m, shape.mesh, samples=8000)
    assert m.closed and acc["euler"] == 2, acc
    assert acc["hausdorff"] / 2 <= 0.75, acc  # smooth; measured 0.62 d


def test_closing_bridges_a_pit_of_the_skin():
    # five neighbouring skin particles missing: without the closing the surface follows the pit
    # 1.56 d deep; closed with one radius it stays within the smooth-shape figure (0.61 d)
    shape = rf.sphere(14.0)
    p = rf.dense_fill(shape, 1.0)
    q = np.delete(p, cKDTree(p).query(p[np.argmax(p[:, 2])], 5)[1], axis=0)
    open_pit = compare(implicit_mesh(q, 1.0, closing=0.0), shape.mesh, samples=8000)
    closed = compare(dilated_mesh(q, 1.0), shape.mesh, samples=8000)
    assert open_pit["hausdorff"] / 2 > 1.2, open_pit
    assert closed["hausdorff"] / 2 <= 0.75 and abs(closed["volume_ratio"] - 1) <= 0.02, closed
