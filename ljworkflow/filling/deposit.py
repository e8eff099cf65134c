"""Particles deposited into the hollows of a free surface: the surface's completion, and the
layers a crystal fill builds outward from its kernel.

A site is a hollow: a point at contact with three mutually near surface particles (two in 2D)
-- one lattice spacing of the pair (new type, neighbour's type) from each -- the place a
close-packed crystal's next layer takes, so a deposited particle starts at its own minimum, in
registry with the particles under it.  Sites are kept at the depth asked for (a skin centre at
depth >= 0: inside the input surface), clear of every particle and of each other by
:data:`CLEARANCE` contact spacings, and taken deepest first: the hollows furthest below the
input surface are where the object lacks volume.  Measured on a carved crystal ball of ten radii
(631 particles, volume 0.88 of the input's): 79 then 9 deposited particles brought its released
volume to 0.998 and its voxel IoU from 0.872 to 0.915, the particles moving 0.02 r when the
object was minimised again (docs/design-notes.md, "The carved crystal").
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from .. import geometry as G
from ..particles import ParticleModel

#: A site is kept at least this many contact spacings from every particle and from the other
#: sites taken: a hollow of a close-packed layer is one spacing from its three particles and
#: 1.63 spacings from the particle under it, a site over a particle a spacing or less from it.
CLEARANCE = 0.93
#: Two particles are neighbours of one hollow within this many of their own contact spacings.
NEIGHBOUR_RANGE = 1.25
#: A particle with fewer neighbours than this (within NEIGHBOUR_RANGE contact spacings; 12 in
#: the bulk of fcc, 6 in the hexagonal plane) is on the surface the sites are built on.
SURFACE_COORDINATION = {3: 12, 2: 6}


def hollow_sites(points: np.ndarray, distances, dimension: int, types=None, spacings=None) -> np.ndarray:
    """The points at ``distances[i]`` from each of three mutually near ``points`` (two in 2D).

    Parameters
    ----------
    points : (n, 3) float
        Surface particle centres (z = 0 in 2D).
    distances : (n,) float, or float
        How far a site lies from each point: the new particle's contact spacing with it.
    dimension : int
        2 or 3.
    types : (n,) int, optional
        The points' types from 0, rows of ``spacings``.
    spacings : (ntypes, ntypes) float, optional
        The contact spacing of each type pair (default: ``distances``, one type): two points are
        neighbours within NEIGHBOUR_RANGE of theirs.

    Returns
    -------
    (m, 3) float
        Sites on both sides, finite (collinear triples and those too far apart give none).
    """
    points = G.finite_points(np.asarray(points, dtype=float), "surface particles")
    d = np.broadcast_to(np.asarray(distances, dtype=float), (len(points),))
    if len(points) < dimension:
        return np.zeros((0, 3))
    reach = float(d.max()) if spacings is None else float(np.max(spacings))
    pairs = cKDTree(points).query_pairs(NEIGHBOUR_RANGE * reach, output_type="ndarray")
    if len(pairs) and spacings is not None:
        sep = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        pairs = pairs[sep <= NEIGHBOUR_RANGE * spacings[types[pairs[:, 0]], types[pairs[:, 1]]]]
    if dimension == 2:
        return _bilaterate(points, d, pairs)
    triples = _triangles(pairs, len(points))
    return _trilaterate(points, d, triples) if len(triples) else np.zeros((0, 3))


def _bilaterate(points, d, pairs):
    """The two points in the plane at d_i and d_j from each pair (i, j)."""
    if not len(pairs):
        return np.zeros((0, 3))
    a, b = points[pairs[:, 0]], points[pairs[:, 1]]
    da, db = d[pairs[:, 0]], d[pairs[:, 1]]
    sep = np.linalg.norm(b - a, axis=1)
    ex = (b - a) / sep[:, None]
    along = (da**2 - db**2 + sep**2) / (2 * sep)
    h2 = da**2 - along**2
    ok = h2 > 0
    h = np.sqrt(np.where(ok, h2, 0.0))
    perp = np.stack([-ex[:, 1], ex[:, 0], np.zeros(len(ex))], axis=1)
    foot = a + along[:, None] * ex
    return np.concatenate([(foot + h[:, None] * perp)[ok], (foot - h[:, None] * perp)[ok]])


def _trilaterate(points, d, triples):
    """The two points at d_i, d_j, d_k from each triangle (i, j, k)."""
    p1, p2, p3 = (points[triples[:, k]] for k in range(3))
    d1, d2, d3 = (d[triples[:, k]] for k in range(3))
    a, b = p2 - p1, p3 - p1
    sep = np.linalg.norm(a, axis=1)
    ex = a / sep[:, None]
    i = np.einsum("ij,ij->i", ex, b)
    ey = b - i[:, None] * ex
    j = np.linalg.norm(ey, axis=1)
    ok = j > 1e-9 * sep  # not collinear
    j = np.where(ok, j, 1.0)
    ey = ey / j[:, None]
    ez = np.cross(ex, ey)
    x = (d1**2 - d2**2 + sep**2) / (2 * sep)
    y = (d1**2 - d3**2 + i**2 + j**2) / (2 * j) - i / j * x
    z2 = d1**2 - x**2 - y**2
    ok &= z2 > 0  # a triangle wider than a hollow has none
    z = np.sqrt(np.where(ok, z2, 0.0))
    foot = p1 + x[:, None] * ex + y[:, None] * ey
    return np.concatenate([(foot + z[:, None] * ez)[ok], (foot - z[:, None] * ez)[ok]])


def _triangles(pairs: np.ndarray, n: int) -> np.ndarray:
    """(t, 3) int: the triangles i < j < k of a neighbour graph given as its edges i < j."""
    if not len(pairs):
        return np.zeros((0, 3), np.int64)
    upper = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    # edge e = (i, j) and k: i -> k and j -> k both edges (so k > j > i)
    e, k = upper[pairs[:, 0]].multiply(upper[pairs[:, 1]]).nonzero()
    return np.column_stack([pairs[e, 0], pairs[e, 1], k]).astype(np.int64)


def surface_particles(model: ParticleModel, spacings: np.ndarray) -> np.ndarray:
    """Indices of the particles with fewer than SURFACE_COORDINATION neighbours (within
    NEIGHBOUR_RANGE of each pair's contact spacing): the free surface, at any depth."""
    x, t = model.positions, model.types - 1
    pairs = cKDTree(x).query_pairs(NEIGHBOUR_RANGE * float(spacings.max()), output_type="ndarray")
    sep = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    near = pairs[sep <= NEIGHBOUR_RANGE * spacings[t[pairs[:, 0]], t[pairs[:, 1]]]]
    z = np.bincount(near.ravel(), minlength=len(x))
    return np.flatnonzero(z < SURFACE_COORDINATION[model.dimension])


def deposit(model: ParticleModel, shape: G.Shape, spacings, count: int | None, new_type: int = 1,
            radius: float | None = None, mass: float | None = None, min_depth: float = 0.0) -> tuple[ParticleModel, int]:
    """``model`` with up to ``count`` particles of ``new_type`` deposited in its surface's hollows.

    Parameters
    ----------
    model : ParticleModel
        The object, free of walls (released), in the units of ``shape``.
    shape : Shape
        The input surface (a mesh's sampled depth field is faster and as good).
    spacings : (ntypes, ntypes) float, or float
        The nearest-neighbour spacing of each type pair at zero pressure (one value: one type).
    count : int or None
        At most this many particles (None: every site the clearance allows).
    new_type : int
        The type deposited (LAMMPS, from 1).
    radius, mass : float, optional
        Its particles' (default: those of a particle of that type in ``model``).
    min_depth : float
        The least depth of a deposited centre.

    Returns
    -------
    model : ParticleModel
        The particles of ``model`` first, in their order, then the deposited ones (ids after
        the largest).
    deposited : int
    """
    x, t = model.positions, model.types
    c = np.atleast_2d(np.asarray(spacings, dtype=float))
    of_type = t == new_type
    radius = float(model.radii[of_type][0]) if radius is None else radius
    mass = float(model.masses[of_type][0]) if mass is None else mass
    dim = model.dimension
    if count is not None and count <= 0:
        return model, 0
    source = surface_particles(model, c)
    st = t[source] - 1
    sites = hollow_sites(x[source], c[new_type - 1, st], dim, st, c)
    if not len(sites):
        return model, 0
    site_depth = shape.depth(sites)
    keep = site_depth >= min_depth
    sites, site_depth = sites[keep], site_depth[keep]
    # clear of every particle by CLEARANCE times its contact spacing with the new one
    reach = CLEARANCE * float(c[new_type - 1].max())
    dist, j = cKDTree(x).query(sites, k=16, distance_upper_bound=reach)
    found = j < len(x)
    need = np.where(found, CLEARANCE * c[new_type - 1, t[np.where(found, j, 0)] - 1], 0.0)
    clear = np.all(~found | (dist >= need), axis=1)
    sites, site_depth = sites[clear], site_depth[clear]
    sites = sites[np.argsort(-site_depth, kind="stable")]  # deepest first
    blocked = np.zeros(len(sites), bool)
    taken = []
    for i, near in enumerate(cKDTree(sites).query_ball_point(sites, CLEARANCE * c[new_type - 1, new_type - 1])):
        if blocked[i]:
            continue
        taken.append(i)
        blocked[near] = True
        if count is not None and len(taken) >= count:
            break
    new = sites[taken]
    k = len(new)
    top = int(model.ids.max())
    out = ParticleModel(np.concatenate([x, new]), np.concatenate([model.radii, np.full(k, radius)]),
                        np.concatenate([t, np.full(k, new_type, t.dtype)]),
                        np.concatenate([model.masses, np.full(k, mass)]),
                        ids=np.concatenate([model.ids, np.arange(top + 1, top + 1 + k)]),
                        velocities=np.concatenate([model.velocities, np.zeros((k, 3))]),
                        box=_box(model.box, new), dimension=dim, units=model.units)
    return out, k


def _box(box, new):
    """The box grown to hold the new particles (a free object's box is shrink-wrapped anyway)."""
    if box is None or not len(new):
        return box
    return np.array([np.minimum(box[0], new.min(axis=0)), np.maximum(box[1], new.max(axis=0))])
