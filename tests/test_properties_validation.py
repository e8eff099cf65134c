"""Parameter validation at the public entry points of the physics and geometry modules: every
bad value (zero, negative, NaN, inf, a non-number, a wrong shape) is an InvalidInput naming the
field, the value and the allowed range -- never a TypeError, a KeyError, a silent NaN or an
Empty shape from deep inside, and never a LAMMPS run with a NaN in its deck.

Each row was a gap found by the audit (issue 27, item 5): what it raised or returned before is
in its comment.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ljworkflow import elasticity, lattice, targets
from ljworkflow import geometry as G
from ljworkflow.errors import InvalidInput
from ljworkflow.potentials import LJnm, Morse, sigma_at_minimum
from properties import examples

nan, inf = math.nan, math.inf
SPHERE = G.Sphere((0.0, 0.0, 0.0), 1.0)
BLOCK = G.Block((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))


def _mat():
    return targets.default_material([1e-3])


CASES = [
    # geometry: primitives (TypeError / ValueError before), cone (NaN and infinite ends accepted: NaN depths)
    ("sphere radius", lambda: G.Sphere((0, 0, 0), "a")),
    ("sphere radius", lambda: G.Sphere((0, 0, 0), None)),
    ("sphere center", lambda: G.Sphere("abc", 1.0)),
    ("cylinder lo", lambda: G.Cylinder("z", (0, 0), 1.0, "a", 1.0)),
    ("cylinder radius", lambda: G.Cylinder("z", (0, 0), "a")),
    ("cylinder axis", lambda: G.Cylinder(["z"], (0, 0), 1.0)),
    ("cone radlo", lambda: G.Cone("z", (0, 0), nan, 1.0, 0.0, 1.0)),
    ("cone radhi", lambda: G.Cone("z", (0, 0), 1.0, nan, 0.0, 1.0)),
    ("cone lo", lambda: G.Cone("z", (0, 0), 1.0, 0.5, -inf, 1.0)),
    ("cone hi", lambda: G.Cone("z", (0, 0), 1.0, 0.5, 0.0, nan)),
    ("cone radlo", lambda: G.Cone("z", (0, 0), "a", 0.5, 0.0, 1.0)),
    # offsets: NaN gave NaN depths (Offset) or an Empty shape (primitives), silently
    ("offset d", lambda: G.Offset(SPHERE, nan)),
    ("offset d", lambda: G.Offset(SPHERE, "a")),
    ("offset d", lambda: SPHERE.offset(nan)),
    ("offset d", lambda: BLOCK.offset(inf)),
    ("offset d", lambda: G.Cylinder("z", (0, 0), 1.0, 0.0, 1.0).offset(nan)),
    ("offset d", lambda: G.cube_with_holes().offset(nan)),
    ("offset base", lambda: G.Offset("sphere", 0.1)),
    # depth fields: a zero, NaN or negative spacing raised numpy's errors
    ("spacing", lambda: G.DepthField(SPHERE, 0.0)),
    ("spacing", lambda: G.DepthField(SPHERE, nan)),
    ("spacing", lambda: G.DepthField(SPHERE, -1.0)),
    ("pad", lambda: G.DepthField(SPHERE, 0.1, -1.0)),
    ("shape", lambda: G.DepthField(G.Plane((0, 0, 0), (0, 0, 1)), 0.1)),
    # CSG of non-regions (accepted, failed later)
    ("union", lambda: G.Union((1, 2))),
    ("intersect", lambda: G.Intersect((SPHERE, G.Polygon([[0, 0], [1, 0], [0, 1]])))),
    ("complement", lambda: G.Complement("sphere")),
    # polygons: a ring on one line (zero area) was accepted
    ("polygon outer ring", lambda: G.Polygon(np.array([[0, 0], [1, 0], [2, 0]]))),
    ("polygon hole 0", lambda: G.Polygon([[0, 0], [4, 0], [4, 4], [0, 4]], ([[1, 1], [2, 2], [3, 3]],))),
    # points of the wrong width (reshaped silently, or a ValueError)
    ("points", lambda: SPHERE.depth(np.ones((4, 2)))),
    ("points", lambda: G.project(SPHERE, np.ones((2, 6)))),
    ("level", lambda: G.project(SPHERE, np.ones((2, 3)), level=nan)),
    ("steps", lambda: G.project(SPHERE, np.ones((2, 3)), steps=-1)),
    # sampling, resolution, meshes (a zero spacing looped without end in boundary_points; a
    # negative n a numpy ValueError; a zero mesh scale a TypeError, a negative one mirrored the mesh)
    ("spacing", lambda: G.boundary_points(SPHERE, 0.0)),
    ("spacing", lambda: G.boundary_points(SPHERE, nan)),
    ("spacing", lambda: G.surface_samples(SPHERE, 10, spacing=0.0)),
    ("n", lambda: G.surface_samples(SPHERE, -1)),
    ("n", lambda: G.surface_samples(SPHERE, "a")),
    ("spacing", lambda: G.polyline_points([np.array([[0, 0], [1, 0.0]])], 0.0)),
    ("min_distance", lambda: G.thin(np.zeros((3, 3)), nan)),
    ("min_distance", lambda: G.thin(np.zeros((3, 3)), -1.0)),
    ("radius", lambda: G.under_resolved(SPHERE, 0.0)),
    ("radius", lambda: G.probe_spacing(SPHERE, -1.0)),
    ("scale", lambda: G.load_mesh("never-read.stl", scale=0.0)),
    ("scale", lambda: G.load_mesh("never-read.stl", scale=-1e-3)),
    ("scale", lambda: G.load_mesh("never-read.stl", scale="mm")),
    ("gap_tolerance", lambda: G.check_mesh(None, gap_tolerance=nan)),
    # lattice (zero, NaN, negative spacings returned degenerate or NaN lattices)
    ("spacing", lambda: lattice.points("fcc", 0.0, 2)),
    ("spacing", lambda: lattice.points("fcc", nan, 2)),
    ("cells", lambda: lattice.points("fcc", 1.0, -1)),
    ("cells", lambda: lattice.points("fcc", 1.0, "a")),
    ("spacing", lambda: lattice.volume_per_particle("fcc", -1.0)),
    ("spacing", lambda: lattice.elastic_constants(LJnm(1, 1), 2.5, "fcc", nan)),
    ("rc", lambda: lattice.elastic_constants(LJnm(1, 1), nan, "fcc")),
    ("rc", lambda: lattice.elastic_constants(LJnm(1, 1), "a", "fcc")),
    ("rc", lambda: lattice.extraction_energy(LJnm(1, 1), inf, "fcc")),
    # potentials and targets
    ("style", lambda: sigma_at_minimum(1.0, "lj99")),          # KeyError
    ("dimension", lambda: LJnm(1, 1).two_particle_modulus(5)),  # a number for 5 dimensions
    ("length", lambda: LJnm(1, 1).scaled(0.0)),                 # ZeroDivisionError
    ("energy", lambda: Morse(1, 1, 1).scaled(1.0, -1.0)),
    ("factor", lambda: targets.time_step(_mat().pairs, _mat().masses, -1.0)),  # a negative dt
    ("stiffness", lambda: targets.pair_frequency(-1.0, 1.0, 1.0)),           # math domain error
    ("mass", lambda: targets.pair_frequency(1.0, 0.0, 1.0)),
    # elasticity (TypeErrors; a NaN perturbation ran LAMMPS; cells = 0 a LAMMPS syntax error;
    # negative time-step factors and zero steps ran)
    ("factor", lambda: elasticity.scale_epsilon(_mat(), "a")),
    ("target", lambda: elasticity.calibrate(_mat(), "/nonexistent/never-made", target=inf)),
    ("cells", lambda: elasticity.measure_moduli(_mat(), "/nonexistent/never-made", cells=0)),
    ("strain", lambda: elasticity.measure_moduli(_mat(), "/nonexistent/never-made", strain="a")),
    ("perturb", lambda: elasticity.measure_moduli(_mat(), "/nonexistent/never-made", perturb=nan)),
    ("factors", lambda: elasticity.measure_time_step(_mat(), "/nonexistent/never-made", factors=(-0.1,))),
    ("temperature", lambda: elasticity.measure_time_step(_mat(), "/nonexistent/never-made", temperature=nan)),
    ("steps", lambda: elasticity.measure_time_step(_mat(), "/nonexistent/never-made", steps=0)),
]


@pytest.mark.parametrize("field, call", CASES, ids=[f"{k}-{i}" for i, (k, _) in enumerate(CASES)])
def test_bad_value_is_invalid_input_naming_the_field(field, call):
    with pytest.raises(InvalidInput) as e:
        call()
    assert e.value.field.startswith(field), str(e.value)
    assert str(e.value).startswith(f"invalid {e.value.field} = ")


BAD = st.one_of(st.sampled_from([0.0, -1.0, nan, inf, -inf, "x", None, (1.0,)]), st.floats(max_value=0.0))


@examples(60)
@given(st.sampled_from(["sphere", "cylinder", "cone", "ellipsoid", "block"]), BAD)
def test_any_bad_size_of_a_primitive_is_named(kind, bad):
    """Every length a primitive takes, set to any non-positive, non-finite or non-number value."""
    make = {
        "sphere": lambda v: G.Sphere((0, 0, 0), v),
        "cylinder": lambda v: G.Cylinder("z", (0, 0), v, 0.0, 1.0),
        "cone": lambda v: G.Cone("z", (0, 0), 1.0, 0.5, 0.0, v if v is None or isinstance(v, (str, tuple))
                                 or not math.isfinite(v) else v - 1e300),
        "ellipsoid": lambda v: G.Ellipsoid((0, 0, 0), (1.0, v, 1.0)),
        "block": lambda v: G.Block((0, 0, 0), (1.0, v, 1.0)),
    }[kind]
    with pytest.raises(InvalidInput) as e:
        make(bad)
    assert kind in e.value.field


def test_valid_edge_values_still_pass():
    """The checks take what they took: integral floats for counts, infinite cylinder ends, zero
    offsets, numpy scalars, a single point as (3,)."""
    assert len(lattice.points("fcc", np.float64(1.0), 2.0)) == 4 * 5**3
    c = G.Cylinder("z", (0, 0), 1.0, -inf, inf)
    assert c.depth(np.zeros(3))[0] == 1.0
    assert SPHERE.offset(np.float64(0.0)) == SPHERE
    assert G.project(SPHERE, np.array([2.0, 0, 0]), steps=np.int64(1)).shape == (1, 3)
    assert SPHERE.depth(np.zeros((0, 3))).shape == (0,)
