"""Reference particle sets for the skin and surface tests and the benchmark (until real fills land).

Each shape is a trimesh mesh (the input surface the accuracy is measured against) and an
analytic signed distance (positive inside) used to build the particles fast:

* ``fcc_clipped``: fcc lattice points (nearest-neighbour distance 2 r) whose sphere lies
  inside the surface -- rough: the outermost particles sit anywhere between 0 and one
  layer spacing below the surface, so the dilated mesh cannot reach the 2 % volume target.
* ``relaxed_fill``: the same lattice, with the outermost band (centres within 1.8 r of the
  surface offset by r: one (111) layer spacing, 1.633 r, holds one hexagonal layer's worth
  of particles on a flat face; 10 % more makes up for curvature and for the disorder of a
  projected lattice) projected onto that offset surface, then a few numpy steps of pair
  repulsion with re-projection, as a fresh fill relaxed against the surface would be.
  Used for the skin precision / recall targets.
* ``dense_fill``: see its docstring; used for the mesh accuracy tests (volume and
  Hausdorff targets).  Its outer layer keeps vacancies up to ~3.5 r wide, which is why the
  triples mesh needs a gap tolerance of 0.8 (see ljworkflow.surface.DEFAULT_GAP).

Ground truth skin (``true_skin``): particles whose sphere is within ``tol`` (default r / 2)
of the input surface.  On a relaxed fill the outer layer touches the surface (gap ~ 0) and
the next layer is >= ~1.2 r away, so the tolerance separates them cleanly.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree


def _rotation(seed: int = 3) -> np.ndarray:
    # a fixed generic orientation: no lattice plane parallel to a face of the cube
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


def fcc_points(lo, hi, r: float, seed: int = 3) -> np.ndarray:
    """fcc lattice points (m, 3), nearest-neighbour distance 2 r, rotated, covering [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    a = 2.0 * np.sqrt(2.0) * r
    c = 0.5 * (lo + hi)
    half = 0.5 * np.linalg.norm(hi - lo) + a
    k = np.arange(-np.ceil(half / a), np.ceil(half / a) + 1)
    g = np.stack(np.meshgrid(k, k, k, indexing="ij"), -1).reshape(-1, 3) * a
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    p = (g[:, None, :] + basis[None]).reshape(-1, 3) @ _rotation(seed).T + c + 0.123 * r
    return p[np.all((p >= lo - r) & (p <= hi + r), axis=1)]


def _grad(sdf, p, eps):
    g = np.stack([(sdf(p + e) - sdf(p - e)) / (2 * eps) for e in np.eye(3) * eps], -1)
    return g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)


def _project(sdf, p, target, eps, steps=4):
    for _ in range(steps):
        p = p + (target - sdf(p))[:, None] * _grad(sdf, p, eps)
    return p


def fcc_clipped(shape, r: float) -> np.ndarray:
    """Lattice points (m, 3) whose sphere of radius r is inside the shape."""
    p = fcc_points(*shape.bounds, r)
    return p[shape.sdf(p) >= r]


def _repulsion(p: np.ndarray, r: float) -> np.ndarray:
    """(m, 3) displacement pushing every overlapping pair (centres closer than 2 r) half-way apart."""
    pairs = cKDTree(p).query_pairs(2.0 * r, output_type="ndarray")
    d = p[pairs[:, 1]] - p[pairs[:, 0]]
    dist = np.linalg.norm(d, axis=1)
    push = (0.5 * (2.0 * r - dist) / np.maximum(dist, 1e-12))[:, None] * d
    move = np.zeros_like(p)
    np.add.at(move, pairs[:, 0], -push)
    np.add.at(move, pairs[:, 1], push)
    return move


def relaxed_fill(shape, r: float, steps: int = 12) -> np.ndarray:
    """Lattice inside, outermost band projected onto the surface offset by r and relaxed; (m, 3)."""
    p = fcc_points(*shape.bounds, r)
    s = shape.sdf(p)
    p = p[s >= r]
    s = s[s >= r]
    band = s < r + 1.8 * r
    eps = 1e-3 * r
    p[band] = _project(shape.sdf, p[band], r, eps)
    for _ in range(steps):
        move = _repulsion(p, r)
        move[~band] *= 0.5  # the interior lattice stays nearly put
        p = p + 0.6 * move
        s = shape.sdf(p)
        out = band | (s < r)
        p[out] = _project(shape.sdf, p[out], r, eps, steps=2)
    # a fill never leaves two particles deeply overlapping: drop the later one
    pairs = cKDTree(p).query_pairs(1.4 * r, output_type="ndarray")
    keep = np.ones(len(p), bool)
    keep[np.unique(pairs[:, 1])] = False
    return p[keep]


def dense_fill(shape, r: float, depth: float = 3.0, steps: int = 30) -> np.ndarray:
    """Lattice points with centres inside, the outer ``depth`` r warped onto [r, r + depth r] (no void
    shell under the skin), pair repulsion with re-projection, then the outer band (s < 1.6 r)
    projected onto the surface offset by r; (m, 3).  Denser than ``relaxed_fill`` (nearest
    pairs down to 1.4 r) and used for the mesh tests: its skin touches the input surface."""
    p = fcc_points(*shape.bounds, r)
    s = shape.sdf(p)
    p, s = p[s >= 0], s[s >= 0]
    band = s < r + depth * r
    eps = 1e-3 * r
    p[band] = _project(shape.sdf, p[band], r + s[band] / (r + depth * r) * depth * r, eps)
    for _ in range(steps):
        move = _repulsion(p, r)
        p = p + 0.5 * move
        out = shape.sdf(p) < r
        p[out] = _project(shape.sdf, p[out], r, eps, steps=2)
    pairs = cKDTree(p).query_pairs(1.4 * r, output_type="ndarray")
    keep = np.ones(len(p), bool)
    keep[np.unique(pairs[:, 1])] = False
    p = p[keep]
    outer = shape.sdf(p) < 1.6 * r
    p[outer] = _project(shape.sdf, p[outer], r, eps)
    return p


def true_skin(shape, positions: np.ndarray, r, tol: float | None = None) -> np.ndarray:
    """(n,) bool: sphere within ``tol`` (default r / 2) of the input surface (inside or out)."""
    r = np.broadcast_to(np.asarray(r, float), (len(positions),))
    tol = 0.5 * float(r.min()) if tol is None else tol
    return np.abs(shape.sdf(positions)) - r <= tol


class Shape:
    """A reference shape: ``mesh`` (trimesh, watertight) and ``sdf(points (n, 3)) -> (n,)`` > 0 inside."""

    def __init__(self, name, mesh, sdf):
        self.name, self.mesh, self.sdf = name, mesh, sdf
        self.bounds = mesh.bounds


def sphere(R: float) -> Shape:
    return Shape("sphere", trimesh.creation.icosphere(subdivisions=5, radius=R),
                 lambda p: R - np.linalg.norm(p, axis=1))


def torus(R: float, a: float) -> Shape:
    def sdf(p):
        q = np.hypot(p[:, 0], p[:, 1]) - R
        return a - np.hypot(q, p[:, 2])

    return Shape("torus", trimesh.creation.torus(R, a, major_sections=160, minor_sections=80), sdf)


def _box_sdf(p, half, centre=(0.0, 0.0, 0.0)):
    q = np.abs(p - np.asarray(centre)) - np.asarray(half)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return -(outside + np.minimum(q.max(axis=1), 0.0))


def cube_with_holes(side: float, hole_radius: float) -> Shape:
    """The paper's figure-5 object: a cube with a round hole through each face (3 crossing tunnels)."""
    box = trimesh.creation.box(extents=(side, side, side))
    cyls = []
    for axis in np.eye(3):
        c = trimesh.creation.cylinder(radius=hole_radius, height=2 * side, sections=128)
        c.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], axis))
        cyls.append(c)
    mesh = trimesh.boolean.difference([box, trimesh.boolean.union(cyls, engine="manifold")], engine="manifold")

    def sdf(p):
        s = _box_sdf(p, [side / 2] * 3)
        for k in range(3):
            j, i = [a for a in range(3) if a != k]
            s = np.minimum(s, np.hypot(p[:, i], p[:, j]) - hole_radius)
        return s

    return Shape("cube_with_holes", mesh, sdf)


def slab_with_fin(side: float, thick: float, fin: float, fin_height: float) -> Shape:
    """A block with a thin fin on top: the fin is only ``fin`` thick (about two particles)."""
    base_half = np.array([side / 2, side / 2, thick / 2])
    fin_half = np.array([side / 2, fin / 2, fin_height / 2])
    fin_c = np.array([0.0, 0.0, thick / 2 + fin_height / 2 - 1e-9])
    a = trimesh.creation.box(extents=2 * base_half)
    b = trimesh.creation.box(extents=2 * fin_half)
    b.apply_translation(fin_c)
    mesh = trimesh.boolean.union([a, b], engine="manifold")
    return Shape("slab_with_fin", mesh,
                 lambda p: np.maximum(_box_sdf(p, base_half), _box_sdf(p, fin_half, fin_c)))


def reference_shapes(r: float = 1.0) -> list[Shape]:
    """The shapes of the issue at about 15 particle radii across their features."""
    return [sphere(14 * r), torus(14 * r, 6 * r), cube_with_holes(30 * r, 6 * r),
            slab_with_fin(30 * r, 10 * r, 4 * r, 10 * r)]
