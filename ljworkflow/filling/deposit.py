"""Skin particles deposited into the hollows of a free surface: the surface's completion.

A site is a hollow: a point one lattice spacing from three mutually near skin particles (two
in 2D), the place a particle of a close-packed crystal's next layer takes, so a deposited
particle starts at its own minimum, in registry with the particles under it.  Sites are kept
inside the input surface (centre depth >= 0), clear of every particle and of each other by
:data:`CLEARANCE` spacings, and taken deepest first: the hollows furthest below the input
surface are where the object lacks volume.  Measured on a carved crystal ball of ten radii
(631 particles, volume 0.88 of the input's): 74 then 12 deposited particles brought its
released volume to 0.9994 and its voxel IoU from 0.872 to 0.916, and the particles deposited
moved 0.02 r when the object was minimised again (docs/design-notes.md, "The carved crystal").
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from .. import geometry as G
from ..particles import ParticleModel

#: A site is kept at least this many spacings from every particle and from the other sites
#: taken: a hollow of a close-packed layer is one spacing from its three particles and 1.63
#: spacings from the particle under it, a site over a particle a spacing or less from it.
CLEARANCE = 0.93
#: Skin particles this many skin radii deep or less are the surface the sites are built on.
SURFACE_BAND = 4.0
#: Two surface particles are neighbours of one hollow when they are within this many spacings.
NEIGHBOUR_RANGE = 1.25


def hollow_sites(points: np.ndarray, spacing: float, dimension: int) -> np.ndarray:
    """The points one ``spacing`` from three mutually near ``points`` (two in 2D), both sides.

    Parameters
    ----------
    points : (n, 3) float
        Surface particle centres (z = 0 in 2D).
    spacing : float
        The distance of a site from each of its particles: the lattice's nearest neighbour.
    dimension : int
        2 or 3.

    Returns
    -------
    (m, 3) float
        Sites, finite (degenerate triples, collinear or too far apart, give none).
    """
    points = G.finite_points(np.asarray(points, dtype=float), "surface particles")
    if len(points) < dimension:
        return np.zeros((0, 3))
    pairs = cKDTree(points).query_pairs(NEIGHBOUR_RANGE * spacing, output_type="ndarray")
    if dimension == 2:
        a, b = points[pairs[:, 0]], points[pairs[:, 1]]
        mid, half = (a + b) / 2, np.linalg.norm(b - a, axis=1) / 2
        h = np.sqrt(np.clip(spacing**2 - half**2, 0.0, None))
        u = (b - a) / np.maximum(2 * half, 1e-300)[:, None]
        perp = np.stack([-u[:, 1], u[:, 0], np.zeros(len(u))], axis=1)
        return np.concatenate([mid + h[:, None] * perp, mid - h[:, None] * perp])
    triples = _triangles(pairs, len(points))
    if not len(triples):
        return np.zeros((0, 3))
    p1, p2, p3 = (points[triples[:, k]] for k in range(3))
    a, b = p2 - p1, p3 - p1
    n = np.cross(a, b)
    nn = np.einsum("ij,ij->i", n, n)
    ok = nn > 1e-12 * np.einsum("ij,ij->i", a, a) * np.einsum("ij,ij->i", b, b)  # not collinear
    nn = np.where(ok, nn, 1.0)
    # the circumcentre of the triangle, from p1
    c = (np.cross(n, a) * np.einsum("ij,ij->i", b, b)[:, None]
         + np.cross(b, n) * np.einsum("ij,ij->i", a, a)[:, None]) / (2 * nn[:, None])
    h2 = spacing**2 - np.einsum("ij,ij->i", c, c)
    ok &= h2 > 0  # a triangle wider than a hollow has none
    h = np.sqrt(np.where(ok, h2, 0.0))[:, None] * n / np.sqrt(nn)[:, None]
    centre = p1 + c
    return np.concatenate([(centre + h)[ok], (centre - h)[ok]])


def _triangles(pairs: np.ndarray, n: int) -> np.ndarray:
    """(t, 3) int: the triangles i < j < k of a neighbour graph given as its edges i < j."""
    if not len(pairs):
        return np.zeros((0, 3), np.int64)
    upper = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    # edge e = (i, j) and k: i -> k and j -> k both edges (so k > j > i)
    e, k = upper[pairs[:, 0]].multiply(upper[pairs[:, 1]]).nonzero()
    return np.column_stack([pairs[e, 0], pairs[e, 1], k]).astype(np.int64)


def deposit(model: ParticleModel, shape: G.Shape, spacing: float, count: int,
            contact: np.ndarray | None = None) -> tuple[ParticleModel, int]:
    """``model`` with up to ``count`` skin particles (type 1) deposited in its surface's hollows.

    Parameters
    ----------
    model : ParticleModel
        The object, free of walls (released), in the units of ``shape``.
    shape : Shape
        The input surface (a mesh's sampled depth field is faster and as good).
    spacing : float
        The skin layer's nearest-neighbour spacing.
    count : int
        At most this many particles.
    contact : (ntypes,) float, optional
        The nearest-neighbour spacing of a skin particle with each type (default ``spacing``
        scaled by the radii): a site is kept :data:`CLEARANCE` times it from every particle.

    Returns
    -------
    model : ParticleModel
        The particles of ``model`` first, in their order, then the deposited ones (ids after
        the largest, radius, mass and type of the skin).
    deposited : int
    """
    x, t = model.positions, model.types
    skin = t == 1
    r = float(model.radii[skin].min())
    dim = model.dimension
    if count <= 0 or not skin.any():
        return model, 0
    if contact is None:
        radius_of = np.zeros(int(t.max()))
        for k in np.unique(t):
            radius_of[k - 1] = model.radii[t == k][0]
        contact = spacing * (radius_of + r) / (2 * r)
    depth = shape.depth(x)
    surface = np.flatnonzero(skin & (depth < SURFACE_BAND * r))
    sites = hollow_sites(x[surface], spacing, dim)
    if not len(sites):
        return model, 0
    site_depth = shape.depth(sites)
    inside = site_depth >= 0.0
    sites, site_depth = sites[inside], site_depth[inside]
    # clear of every particle by CLEARANCE times its contact spacing with a skin particle
    d, j = cKDTree(x).query(sites, k=16, distance_upper_bound=CLEARANCE * float(np.max(contact)))
    found = j < len(x)
    need = np.where(found, CLEARANCE * contact[t[np.where(found, j, 0)] - 1], 0.0)
    clear = np.all(~found | (d >= need), axis=1)
    sites, site_depth = sites[clear], site_depth[clear]
    order = np.argsort(-site_depth, kind="stable")  # deepest first
    sites = sites[order]
    blocked = np.zeros(len(sites), bool)
    taken = []
    for i, near in enumerate(cKDTree(sites).query_ball_point(sites, CLEARANCE * spacing)):
        if blocked[i]:
            continue
        taken.append(i)
        blocked[near] = True
        if len(taken) >= count:
            break
    new = sites[taken]
    k = len(new)
    mass = float(model.masses[skin][0])
    ids = np.arange(int(model.ids.max()) + 1, int(model.ids.max()) + 1 + k)
    vel = None if model.velocities is None else np.concatenate([model.velocities, np.zeros((k, 3))])
    out = ParticleModel(np.concatenate([x, new]), np.concatenate([model.radii, np.full(k, r)]),
                        np.concatenate([t, np.ones(k, t.dtype)]), np.concatenate([model.masses, np.full(k, mass)]),
                        ids=np.concatenate([model.ids, ids]), velocities=vel, box=_box(model.box, new),
                        dimension=dim, units=model.units)
    return out, k


def _box(box, new):
    """The box grown to hold the new particles (a free object's box is shrink-wrapped anyway)."""
    if box is None or not len(new):
        return box
    return np.array([np.minimum(box[0], new.min(axis=0)), np.maximum(box[1], new.max(axis=0))])
