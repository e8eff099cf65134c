"""Shapes to fill (paper §4): closed triangle meshes, CSG of LAMMPS region primitives, 2D polygons.

Every shape answers the same questions in its own length unit (:class:`Shape`): ``depth``
(signed distance, positive inside), ``contains``, ``bounds``, ``volume``, ``offset``,
``scaled``.  The modules, each using only those above it::

    points      arrays of points: row norms, quasi-random points, KD trees, threaded chunks
    base        Shape, Offset, the sampled DepthField, project onto a level
    csg         CSG, Union, Intersect, Complement, Empty; LAMMPS region commands
    primitives  Sphere, Block, Cylinder, Cone, Ellipsoid, Prism, Plane
    mesh        Mesh and its exact signed distance (libigl)
    mesh_check  check_mesh (repairs, refusals that say where), load_mesh
    polygon     Polygon
    sampling    surface samples, boundary (wall) points, thinning
    resolution  under-resolved regions (thin material, narrow gaps)
    image       label volumes (CT/MRI segmentations): LabelVolume, one label's surface as a LabelMesh
    files       description files (TOML / JSON), read_shape

A mesh or polygon cannot be a LAMMPS region; :func:`boundary_points` gives the evenly spaced
wall particles the fill puts on its surface (see :mod:`ljworkflow.fill`).
"""

from .base import (FAR_FIELD_FROM, FIELD_CHUNK, MIN_GRADIENT, NORMAL_STEP, DepthField, Offset, Shape, base_and_level,
                   grid_spacing, project, unit_rows)
from .csg import CSG, SEAM, Complement, Empty, Intersect, RegionCommand, Union
from .files import read_shape
from .image import (IMAGE_SUFFIXES, TAUBIN_ITERATIONS, LabelMesh, LabelVolume, image_shape, image_shapes,
                    image_suffix, label_shape, label_surface, read_label_volume)
from .mesh import Mesh, MeshQuery, mesh_depth, mesh_normal
from .mesh_check import candidate_pairs, check_enclosed_volume, check_mesh, crossing_pairs, load_mesh, triangles_cross
from .points import NonFinitePoints, as_points, ball_measure, finite_points, in_threads, kd_tree, quasi_random, row_norm
from .polygon import Polygon
from .primitives import FAR, Block, Cone, Cylinder, Ellipsoid, Plane, Prism, Sphere, cube_with_holes
from .resolution import UnderResolvedRegion, probe_spacing, resolving_radius, under_resolved, with_resolving_radii
from .sampling import boundary_points, polyline_points, subdivided_vertices, surface_samples, thin

__all__ = [
    "IMAGE_SUFFIXES", "LabelMesh", "LabelVolume", "TAUBIN_ITERATIONS", "image_shape", "image_shapes",
    "image_suffix", "label_shape", "label_surface", "read_label_volume",
    "Block", "CSG", "Complement", "Cone", "Cylinder", "DepthField", "Ellipsoid", "Empty", "FAR", "FAR_FIELD_FROM",
    "FIELD_CHUNK", "Intersect", "MIN_GRADIENT", "Mesh", "MeshQuery", "NORMAL_STEP", "NonFinitePoints", "Offset",
    "Plane", "Polygon", "Prism", "RegionCommand", "SEAM", "Shape", "Sphere", "UnderResolvedRegion", "Union",
    "as_points", "ball_measure", "base_and_level", "boundary_points", "candidate_pairs", "check_enclosed_volume",
    "check_mesh", "crossing_pairs", "cube_with_holes", "finite_points", "grid_spacing", "in_threads", "kd_tree",
    "load_mesh", "mesh_depth", "mesh_normal", "polyline_points", "probe_spacing", "project", "quasi_random",
    "read_shape", "resolving_radius", "row_norm", "subdivided_vertices", "surface_samples", "thin", "triangles_cross",
    "under_resolved", "unit_rows", "with_resolving_radii",
]
