"""Planar regions (``dimension 2``, z = 0): an outer ring and holes, with exact depths.

``matplotlib.path`` (the inside test) is imported inside the methods: 0.1 s of import, paid
only by 2D shapes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import InvalidInput
from .base import Shape
from .points import as_points

def _ring(points, what):
    """(m, 2) float: a ring's points, the closing repeat of the first dropped; checked."""
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3 or not np.all(np.isfinite(a)):
        raise InvalidInput(what, points, "at least 3 finite (x, y) points")
    if np.allclose(a[0], a[-1]):
        a = a[:-1]
    return a


def _shoelace(a):
    """Signed area of the ring ``a`` (m, 2): positive counter-clockwise."""
    x, y = a[:, 0], a[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _segments_cross(s):
    """Indices of pairs of non-adjacent segments that intersect.  s : (m, 2, 2)."""
    a, b = s[:, 0], s[:, 1]
    m = len(s)
    i, j = np.triu_indices(m, 2)
    keep = ~((i == 0) & (j == m - 1))
    i, j = i[keep], j[keep]

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    o1, o2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
    o3, o4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
    hit = (o1 * o2 < 0) & (o3 * o4 < 0)
    return i[hit], j[hit]


@dataclass(frozen=True, eq=False)
class Polygon(Shape):
    """A 2D region (``dimension 2``, z = 0): an outer ring and holes.

    Orientation is repaired (outer counter-clockwise, holes clockwise) and listed in
    ``repairs``; self-crossing rings and holes outside the outer ring raise
    :class:`InvalidInput`.

    Parameters
    ----------
    outer : (n, 2) float
    holes : tuple of (m, 2) float
    repairs : tuple of str
        Repairs made before (kept, the new ones appended).
    """

    outer: np.ndarray
    holes: tuple = ()
    repairs: tuple = field(default=())

    dimension = 2

    def __post_init__(self):
        outer = _ring(self.outer, "polygon outer ring")
        holes = tuple(_ring(h, f"polygon hole {k}") for k, h in enumerate(self.holes))
        repairs = list(self.repairs)
        if _shoelace(outer) < 0:
            outer = outer[::-1]
            repairs.append("outer ring made counter-clockwise")
        fixed = []
        for k, h in enumerate(holes):
            if _shoelace(h) > 0:
                h = h[::-1]
                repairs.append(f"hole {k} made clockwise")
            fixed.append(h)
        object.__setattr__(self, "outer", outer)
        object.__setattr__(self, "holes", tuple(fixed))
        object.__setattr__(self, "repairs", tuple(dict.fromkeys(repairs)))
        segs = self.segments
        if len(segs) <= 4000:
            i, j = _segments_cross(segs)
            if len(i):
                x = segs[i[0], 0]
                raise InvalidInput("polygon", f"segments {i[0]} and {j[0]} cross near {x.tolist()}",
                                   "rings must not cross themselves or each other")
        for what, ring in zip(("polygon outer ring", *(f"polygon hole {k}" for k in range(len(self.holes)))),
                              self.rings):
            if _shoelace(ring) == 0:
                raise InvalidInput(what, ring.tolist(), "a ring enclosing an area: not all its points on one line")
        from matplotlib.path import Path as MPath  # heavy: see the module docstring

        for k, h in enumerate(self.holes):
            if not MPath(self.outer).contains_points(h).all():
                raise InvalidInput(f"polygon hole {k}", h[0].tolist(), "holes must lie inside the outer ring")

    @property
    def rings(self):
        """tuple of (m, 2) float: the outer ring, then the holes; the material on their left."""
        return (self.outer, *self.holes)

    def corner_sites(self, inset: float, min_turn: float = math.radians(30)) -> np.ndarray:
        """For every convex corner of the material turning by more than ``min_turn``, the
        point ``inset`` from both of its edges (where a particle of radius ``inset`` touches
        both walls).  Rings run with the material on their left, so a left turn is a convex
        corner, outer ring and holes alike.

        Parameters
        ----------
        inset : float
        min_turn : float
            Radians.

        Returns
        -------
        (k, 3) float
        """
        out = []
        for ring in self.rings:
            d_in = ring - np.roll(ring, 1, axis=0)
            d_out = np.roll(ring, -1, axis=0) - ring
            d_in /= np.linalg.norm(d_in, axis=1, keepdims=True)
            d_out /= np.linalg.norm(d_out, axis=1, keepdims=True)
            turn = np.arctan2(d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0], np.einsum("ij,ij->i", d_in, d_out))
            n_in, n_out = d_in[:, ::-1] * [-1, 1], d_out[:, ::-1] * [-1, 1]  # left normals: inwards
            site = ring + inset * (n_in + n_out) / (1 + np.einsum("ij,ij->i", n_in, n_out))[:, None]
            out.append(site[turn > min_turn])
        pts = np.concatenate(out) if out else np.zeros((0, 2))
        return np.column_stack([pts, np.zeros(len(pts))])

    @cached_property
    def segments(self) -> np.ndarray:
        """(m, 2, 2) float: every edge of every ring."""
        return np.concatenate([np.stack([r, np.roll(r, -1, axis=0)], 1) for r in self.rings])

    def depth(self, points, chunk: int = 20000):
        """Exact signed distance to the nearest edge, positive inside (even-odd rule).

        Parameters
        ----------
        points : (n, 3) float
            z is ignored.
        chunk : int
            Bounds the point-segment distance table held at once.

        Returns
        -------
        (n,) float
        """
        from matplotlib.path import Path as MPath  # heavy: see the module docstring

        p = as_points(points)[:, :2]
        s = self.segments
        a, ab = s[:, 0], s[:, 1] - s[:, 0]
        ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
        dist = np.empty(len(p))
        step = max(1, chunk * 64 // max(len(s), 1))
        for i in range(0, len(p), step):
            q = p[i:i + step, None, :] - a[None]
            t = np.clip(np.einsum("nmj,mj->nm", q, ab) / ab2, 0, 1)
            d = q - t[..., None] * ab
            dist[i:i + step] = np.sqrt(np.einsum("nmj,nmj->nm", d, d).min(axis=1))
        inside = np.zeros(len(p), dtype=int)
        for r in self.rings:
            inside += MPath(r).contains_points(p)
        return np.where(inside % 2 == 1, dist, -dist)

    @property
    def bounds(self):
        lo, hi = self.outer.min(0), self.outer.max(0)
        return np.array([[lo[0], lo[1], 0.0], [hi[0], hi[1], 0.0]])

    @property
    def volume(self):
        return _shoelace(self.outer) + sum(_shoelace(h) for h in self.holes)

    @property
    def perimeter(self) -> float:
        """Total length of the rings."""
        return float(np.linalg.norm(self.segments[:, 1] - self.segments[:, 0], axis=1).sum())

    def scaled(self, f):
        return Polygon(self.outer * f, tuple(h * f for h in self.holes), self.repairs)
