"""Points on and in shapes: surface samples, evenly spaced boundary (wall) points, thinning.

``trimesh`` (0.3 s of import) is imported inside the functions that sample a triangulated surface.
"""

from __future__ import annotations

import numpy as np

from ..checks import finite, integer, positive
from ..errors import InvalidInput
from .base import DepthField, Shape, base_and_level, grid_spacing, project
from .mesh import Mesh
from .points import kd_tree
from .polygon import Polygon

def polyline_points(lines, spacing, rng=None, count=None):
    """Points along polylines: every ``spacing``, or ``count`` uniformly at random.

    Parameters
    ----------
    lines : list of (m, 2) float
        Open, or closed by repeating the first point.
    spacing : float or None
        Arc length between points (the first at half of it); None with ``count``.
    rng : numpy.random.Generator, optional
        With ``count``.
    count : int, optional

    Returns
    -------
    (k, 3) float
        z = 0.
    """
    if count is None:
        positive("spacing", spacing, "a finite arc length > 0 (or give count)")
    else:
        integer("count", count, 0)
    segs = np.concatenate([np.stack([l[:-1], l[1:]], 1) if np.allclose(l[0], l[-1]) else
                           np.stack([l, np.roll(l, -1, 0)], 1)[:-1] for l in lines])
    return _segment_points(segs, spacing, rng, count)


def _segment_points(segs, spacing=None, rng=None, count=None):
    """:func:`polyline_points` along the segments ``segs`` (m, 2, 2) taken end to end."""
    length = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1)
    cum = np.concatenate([[0], np.cumsum(length)])
    if count is not None:
        s = rng.uniform(0, cum[-1], count)
    else:
        s = np.arange(0.5 * spacing, cum[-1], spacing)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(segs) - 1)
    t = (s - cum[k]) / np.maximum(length[k], 1e-300)
    xy = segs[k, 0] + t[:, None] * (segs[k, 1] - segs[k, 0])
    return np.column_stack([xy, np.zeros(len(xy))])


def surface_samples(shape: Shape, n: int, seed: int = 0, spacing: float | None = None) -> np.ndarray:
    """Points uniformly distributed (by area / length) on the shape's surface.

    Meshes and polygons: exact (trimesh sampling, segment lengths).  CSG and offsets:
    marching cubes of the depth field, sampled and projected onto the exact surface.

    Parameters
    ----------
    shape : Shape
    n : int
    seed : int
    spacing : float, optional
        Grid spacing of the depth field (default: a grid of 2e5 nodes).

    Returns
    -------
    (n, 3) float
        Fewer (none) only where the depth field finds no surface.
    """
    integer("n", n, 0, "a number of samples >= 0")
    if spacing is not None:
        positive("spacing", spacing, "a finite grid spacing > 0, the shape's unit")
    rng = np.random.default_rng(seed)
    base, level = base_and_level(shape)
    if level == 0 and isinstance(base, Mesh):
        import trimesh  # heavy: see the module docstring

        p, _ = trimesh.sample.sample_surface(base.mesh, n, seed=seed)
        return np.asarray(p)
    if level == 0 and isinstance(base, Polygon):
        return _segment_points(base.segments, rng=rng, count=n)
    field_ = DepthField(base, spacing or grid_spacing(base, max_points=2e5))
    iso = field_.iso(level)
    if iso is None:
        return np.zeros((0, 3))
    if base.dimension == 3:
        import trimesh  # heavy: see the module docstring

        p, _ = trimesh.sample.sample_surface(iso, n, seed=seed)
    else:
        p = polyline_points(iso, None, rng, n)
    return project(base, np.asarray(p), level)


def boundary_points(shape: Shape, spacing: float, seed: int = 0) -> np.ndarray:
    """Points on the surface about ``spacing`` apart (wall particles).

    3D: :func:`subdivided_vertices` of the surface; 2D: points every ``spacing`` along the
    rings.  Offsets go through the depth field's iso-surface and are projected onto the exact
    level.

    Parameters
    ----------
    shape : Shape
    spacing : float
    seed : int

    Returns
    -------
    (n, 3) float
    """
    positive("spacing", spacing, "a finite wall-particle spacing > 0, the shape's unit")
    base, level = base_and_level(shape)
    if base.dimension == 2:
        if level == 0 and isinstance(base, Polygon):
            return _segment_points(base.segments, spacing)
        iso = DepthField(base, min(spacing, grid_spacing(base, max_points=2e5))).iso(level)
        return np.zeros((0, 3)) if iso is None else project(base, polyline_points(iso, spacing), level)
    if level == 0 and isinstance(base, Mesh):
        surf = base.mesh
    else:
        surf = DepthField(base, max(spacing / 2, grid_spacing(base, max_points=1e6))).iso(level)
        if surf is None:
            return np.zeros((0, 3))
    p = subdivided_vertices(surf, spacing, seed)
    return p if (level == 0 and isinstance(base, Mesh)) else project(base, p, level)


def subdivided_vertices(surface, spacing: float, seed: int = 0) -> np.ndarray:
    """Vertices of a triangulated ``surface`` subdivided to edges <= ``spacing``, which cover
    it evenly, thinned to 0.6 ``spacing`` to remove the excess where its triangles are much
    smaller (the wall particles of a mesh or a separation).

    Parameters
    ----------
    surface : trimesh.Trimesh
    spacing : float
    seed : int
        Of the thinning.

    Returns
    -------
    (n, 3) float
    """
    import trimesh  # heavy: see the module docstring

    positive("spacing", spacing, "a finite edge length > 0, the surface's unit")
    v, _ = trimesh.remesh.subdivide_to_size(surface.vertices, surface.faces, max_edge=spacing, max_iter=30)
    return v[thin(v, 0.6 * spacing, seed)]


def thin(points: np.ndarray, min_distance: float, seed: int = 0, priority: np.ndarray | None = None) -> np.ndarray:
    """Indices of a subset of ``points`` no two closer than ``min_distance``, maximal.

    A greedy maximal independent set on the conflict graph, vectorised (Luby rounds): a point
    is kept when it has the highest priority among its still-undecided neighbours.

    Parameters
    ----------
    points : (n, d) float
    min_distance : float
    seed : int
        Of the random priorities.
    priority : (n,) float, optional
        Used instead of random ones.

    Returns
    -------
    (k,) int64
        Sorted.
    """
    if not finite("min_distance", min_distance, "a finite distance >= 0") >= 0:
        raise InvalidInput("min_distance", min_distance, "a finite distance >= 0")
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = kd_tree(points).query_pairs(min_distance, output_type="ndarray")
    pr = np.random.default_rng(seed).random(n) if priority is None else np.asarray(priority, float)
    state = np.zeros(n, dtype=np.int8)  # 0 undecided, 1 kept, -1 dropped
    i, j = pairs[:, 0], pairs[:, 1]
    while True:
        live = (state[i] == 0) & (state[j] == 0)
        i, j = i[live], j[live]
        und = state == 0
        if not und.any():
            break
        # beaten: an undecided point with an undecided neighbour of higher priority
        beaten = np.zeros(n, dtype=bool)
        lose_i = pr[i] < pr[j]
        beaten[i[lose_i]] = True
        beaten[j[~lose_i]] = True
        win = und & ~beaten
        state[win] = 1
        drop = np.zeros(n, dtype=bool)
        drop[j[win[i]]] = True
        drop[i[win[j]]] = True
        state[drop & (state == 0)] = -1
    return np.flatnonzero(state == 1)
