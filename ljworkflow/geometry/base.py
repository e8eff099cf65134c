"""The shape interface, offsets, the sampled depth field and projection onto a level.

Every shape answers the same questions, in its own length unit: ``depth(points)`` (signed
distance, **positive inside**, trimesh's convention), ``contains``, ``bounds``, ``volume``
(area in 2D), ``offset(d)`` (the shape eroded by ``d``: the virtual separation at depth ``d``
between two layers) and ``scaled(f)``.

:class:`DepthField` lives here, not in a module of its own, because every shape's
:attr:`Shape.max_depth` is read from one, and a field is itself a shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import ndimage
from skimage import measure

from ..checks import finite, integer, positive
from ..errors import InvalidInput
from .points import as_points, in_threads, quasi_random


class Shape:
    """A closed region of space.  Subclasses implement ``depth``, ``bounds``, ``scaled`` and,
    where they can do better than :class:`Offset`, ``offset``.

    Attributes
    ----------
    dimension : int
        3, or 2 for a planar shape at z = 0 (its points still have 3 coordinates).
    lipschitz : float
        A bound on |grad depth|: a point moved by s changes depth by at most lipschitz * s.
        1 for a distance, exact or a min / max of exact ones; inf where the depth is an estimate.
    costly_depth : bool
        Exact depths cost ~15 us each (a mesh): a :class:`DepthField` of this shape samples the
        far outside from a coarser grid.
    """

    dimension: int = 3
    lipschitz: float = 1.0
    costly_depth: bool = False

    def depth(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the surface, positive inside.

        Parameters
        ----------
        points : (n, 3) float
            z = 0 for a 2D shape.

        Returns
        -------
        depth : (n,) float
        """
        raise NotImplementedError

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which points lie strictly inside (depth > 0).

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        inside : (n,) bool
            True where the depth is positive; a point on the surface is not inside.
        """
        return self.depth(points) > 0

    def gradient(self, points: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """The depth's gradient, by central differences ``eps`` of the shape's size apart (2D
        depth evaluations per point); subclasses with a cheaper exact one override it.

        Parameters
        ----------
        points : (n, 3) float
        eps : float
            Step, relative to the diagonal of the bounds.

        Returns
        -------
        (n, 3) float
        """
        q = as_points(points)
        d = self.dimension
        e = eps * extent(self)
        g = np.zeros_like(q)
        for k in range(d):
            dp = np.zeros(3)
            dp[k] = e
            g[:, k] = (self.depth(q + dp) - self.depth(q - dp)) / (2 * e)
        return g

    def normal(self, points: np.ndarray) -> np.ndarray:
        """The depth's unit gradient where :meth:`gradient` may vanish or mislead (a sampled
        field's slope across a ridge of the distance, a central difference straddling an edge):
        :func:`project`'s fallback.  Here central differences NORMAL_STEP of the shape's size
        apart, normalised; subclasses with an exact one (a mesh's closest point, its pseudonormal
        on the surface) override it.

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        (n, 3) float
            Unit rows; zero rows where no direction is found (a point on a medial surface).
        """
        return unit_rows(self.gradient(points, NORMAL_STEP))

    def depth_and_gradient(self, points: np.ndarray, eps: float = 1e-6):
        """Depths, and gradients only where they come with the depth at little cost (a sampled
        field's); :func:`project` asks for them where a point still moves.

        Parameters
        ----------
        points : (n, 3) float
        eps : float
            As for :meth:`gradient`.

        Returns
        -------
        depths : (n,) float
        gradients : (n, 3) float or None
        """
        return self.depth(points), None

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float: lower and upper corner of an axis-aligned box holding the shape
        (infinite for unbounded shapes; z = 0 in 2D)."""
        raise NotImplementedError

    @property
    def exact_offset(self) -> bool:
        """Whether :meth:`offset` is the exact erosion (else a conservative approximation)."""
        return True

    def offset(self, d: float) -> "Shape":
        """The shape eroded by ``d`` (dilated if ``d < 0``): the points at depth >= d.

        Parameters
        ----------
        d : float
            The new surface's depth in this shape.

        Returns
        -------
        Shape
            An :class:`Offset`, where a subclass has no exact erosion of its own.
        """
        return Offset(self, float(d))

    def scaled(self, f: float) -> "Shape":
        """The shape scaled by ``f`` about the origin.

        Parameters
        ----------
        f : float

        Returns
        -------
        Shape
            Of the same kind.
        """
        raise NotImplementedError

    @cached_property
    def volume(self) -> float:
        """Volume (area in 2D), by quasi-Monte Carlo on the bounds (relative error ~1e-3);
        computed once (2^17 depths)."""
        return _qmc_volume(self)

    @cached_property
    def max_depth(self) -> float:
        """Radius of the largest inscribed ball (grid estimate, error < grid spacing); computed
        once (a depth field of 4e5 nodes)."""
        g = DepthField(self, grid_spacing(self))
        return float(g.values.max())


def extent(shape: Shape) -> float:
    """The shape's length scale: the diagonal of its bounds over the axes where they are finite
    (1 where none is), so a half space or an infinite cylinder gets finite steps and tolerances
    (an infinite diagonal made every central-difference gradient NaN and project a no-op).

    Parameters
    ----------
    shape : Shape

    Returns
    -------
    float
        > 0.
    """
    diagonal = np.subtract(*shape.bounds)[:shape.dimension]
    return float(np.linalg.norm(diagonal[np.isfinite(diagonal)])) or 1.0


def _qmc_volume(shape: Shape, m: int = 17) -> float:
    """Volume (area in 2D) of ``shape``: the fraction of 2**m quasi-random points of its bounds inside."""
    lo, hi = shape.bounds
    d = shape.dimension
    u = quasi_random(1 << m, d, seed=1)
    p = np.zeros((len(u), 3))
    p[:, :d] = lo[:d] + u * (hi[:d] - lo[:d])
    frac = float(np.mean(shape.contains(p)))
    return frac * float(np.prod(hi[:d] - lo[:d]))


@dataclass(frozen=True, eq=False)
class Offset(Shape):
    """``base`` eroded by ``d`` (dilated if ``d < 0``): depth - d.  Exact when ``base.depth`` is exact.

    Parameters
    ----------
    base : Shape
    d : float
    """

    base: Shape
    d: float

    def __post_init__(self):
        if not isinstance(self.base, Shape):
            raise InvalidInput("offset base", type(self.base).__name__, "a Shape")
        object.__setattr__(self, "d", finite("offset d", self.d, "a finite depth (negative: a dilation)"))

    @property
    def dimension(self):
        """The base's."""
        return self.base.dimension

    def depth(self, points):
        return self.base.depth(points) - self.d

    def gradient(self, points, eps=1e-6):
        return self.base.gradient(points, eps)

    def depth_and_gradient(self, points, eps=1e-6):
        d, g = self.base.depth_and_gradient(points, eps)
        return d - self.d, g

    def normal(self, points):
        return self.base.normal(points)

    @property
    def lipschitz(self):
        """The base's."""
        return self.base.lipschitz

    @property
    def bounds(self):
        lo, hi = self.base.bounds
        pad = max(-self.d, 0.0)
        b = np.array([lo - pad, hi + pad])
        if self.dimension == 2:
            b[:, 2] = 0.0
        return b

    def offset(self, d):
        return Offset(self.base, self.d + float(d))

    def scaled(self, f):
        return Offset(self.base.scaled(f), self.d * f)


def base_and_level(shape: Shape) -> tuple[Shape, float]:
    """The shape under any :class:`Offset` wrappers and the level of ``shape`` in its depth.

    Parameters
    ----------
    shape : Shape

    Returns
    -------
    base : Shape
        Not an :class:`Offset`.
    level : float
        ``shape`` is the points of ``base`` at depth >= level.
    """
    level = 0.0
    while isinstance(shape, Offset):
        level += shape.d
        shape = shape.base
    return shape, level


#: Points per chunk of a depth field's interpolation on every core (:func:`in_threads`): 400k
#: points in 7 chunks took 0.52x the time of one on 2 cores.
FIELD_CHUNK = 65536


#: Shape.normal's central differences: this fraction of the shape's size apart.
NORMAL_STEP = 1e-3
#: project: a gradient shorter than this is degenerate (a Newton step over 10 times its residual:
#: a distance's gradient is of unit length, a sampled field's falls below this only across a
#: ridge), and Shape.normal stands in for it.
MIN_GRADIENT = 0.1


def unit_rows(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` scaled to unit length; zero (and non-finite) rows come back zero.

    Parameters
    ----------
    v : (n, 3) float

    Returns
    -------
    (n, 3) float
    """
    n = np.sqrt(np.einsum("ij,ij->i", v, v))
    ok = np.isfinite(n) & (n > 0)
    out = np.zeros_like(v)
    out[ok] = v[ok] / n[ok, None]
    return out


def grid_spacing(shape: Shape, target: float | None = None, max_points: float = 4e5) -> float:
    """Spacing of a grid of about ``max_points`` nodes over the shape's bounds, at least ``target``.

    Parameters
    ----------
    shape : Shape
    target : float, optional
        The finest spacing wanted.
    max_points : float

    Returns
    -------
    float
    """
    lo, hi = shape.bounds
    d = shape.dimension
    ext = (hi - lo)[:d]
    h = float(np.prod(ext) / max_points) ** (1.0 / d)
    return max(h, target or 0.0)


#: Grids of this many nodes or more sample a mesh's far outside from a coarser grid (DepthField).
FAR_FIELD_FROM = 20_000


@dataclass(eq=False)
class DepthField(Shape):
    """The shape's depth sampled on a regular grid, trilinear interpolation for fast queries.

    Interpolation error near the surface is O(h^2 curvature).  A :class:`Shape` itself (a
    fast stand-in for a mesh while filling), never used for the accuracy figures.

    Parameters
    ----------
    shape : Shape
    spacing : float
        Node spacing.
    pad : float
        The grid reaches this far beyond the shape's bounds (at least 2 spacings).

    Attributes
    ----------
    values : (nx, ny[, nz]) float
        Depths at the nodes.
    axes : tuple of (n_i,) float
        Node coordinates along each axis.
    origin : (dimension,) float
        The first node.
    """

    shape: Shape
    spacing: float
    pad: float = 0.0

    def __post_init__(self):
        self.spacing = positive("spacing", self.spacing, "a finite node spacing > 0, the shape's length unit")
        self.pad = finite("pad", self.pad, "a finite length >= 0")
        if self.pad < 0:
            raise InvalidInput("pad", self.pad, "a finite length >= 0")
        lo, hi = self.shape.bounds
        if not np.all(np.isfinite(lo)) or not np.all(np.isfinite(hi)):
            raise InvalidInput("shape", type(self.shape).__name__, "a bounded shape (a depth field is a finite grid)")
        d = self.shape.dimension
        h = self.spacing
        pad = max(self.pad, 2 * h)
        self.axes = tuple(np.arange(lo[k] - pad, hi[k] + pad + 0.5 * h, h) for k in range(d))
        self.origin = np.array([a[0] for a in self.axes])  # the grid's first node
        self.values = self._sampled(pad).reshape([len(a) for a in self.axes])

    def _sampled(self, pad) -> np.ndarray:
        """The depths at the nodes (flat, C order).  A mesh's (exact depths ~15 us each) are exact
        inside and up to ``pad`` outside only: beyond, the interpolation of a grid twice as coarse
        stands in, within sqrt(D) * 2 spacings of the truth (1-Lipschitz), its sign exact.  The
        nodes more than 3 r outside were 60 % of the scan-like mesh's grid at 100k particles."""
        d, h = self.shape.dimension, self.spacing
        g = np.stack(np.meshgrid(*self.axes, indexing="ij"), -1).reshape(-1, d)
        pts = np.zeros((len(g), 3))
        pts[:, :d] = g
        if not base_and_level(self.shape)[0].costly_depth or len(g) < FAR_FIELD_FROM:
            return self.shape.depth(pts)
        coarse_axes = [np.arange(len(a) // 2 + 2) * 2 * h + a[0] for a in self.axes]  # covers every node
        c = np.stack(np.meshgrid(*coarse_axes, indexing="ij"), -1).reshape(-1, d)
        cp = np.zeros((len(c), 3))
        cp[:, :d] = c
        coarse = self.shape.depth(cp).reshape([len(a) for a in coarse_axes])
        idx = np.stack(np.meshgrid(*[np.arange(len(a)) / 2.0 for a in self.axes], indexing="ij"), -1).reshape(-1, d)
        out = ndimage.map_coordinates(coarse, idx.T, order=1, mode="nearest")
        near = out > -(pad + 2 * math.sqrt(d) * h)
        out[near] = self.shape.depth(pts[near])
        return out

    def depth(self, points):
        """Trilinear (bilinear in 2D) interpolation of the node depths.

        Parameters
        ----------
        points : (n, 3) float
            Anywhere; beyond the grid the depth is -inf.

        Returns
        -------
        depth : (n,) float
        """
        return self._interpolated(points, gradient=False)[0]

    def gradient(self, points, eps=1e-6):
        """The interpolation's own gradient, constant along each axis within a cell (0 beyond the
        grid); from the same corners as the depth, so 1.2x one depth's time, not 2D times.

        Parameters
        ----------
        points : (n, 3) float
        eps : float
            Unused (the gradient is exact for the interpolation).

        Returns
        -------
        (n, 3) float
        """
        return self._interpolated(points, gradient=True)[1]

    def depth_and_gradient(self, points, eps=1e-6):
        return self._interpolated(points, gradient=True)

    def normal(self, points):
        """The sampled shape's own: across a ridge of the distance (a cell straddling the medial
        surface of a thin wall or a pocket's corner) the interpolation's slope falls to a few
        per cent of 1 (a contact point of a pocketed box: 0.028, a Newton step 35 times its
        residual, out of the grid: NaN)."""
        return self.shape.normal(points)

    def _interpolated(self, points, gradient: bool):
        """(depths, gradients or None): the cell's corners gathered at once, then lerped one axis
        after the other, each lerp's difference its axis's derivative; chunks of FIELD_CHUNK
        points on every core.  400k points, one core: 0.050 s, 0.061 s with the gradient
        (ndimage.map_coordinates: 0.065 s for the depth alone; scipy's RegularGridInterpolator
        searches each axis, 2.3x that); two cores: 0.52x the time."""
        p = as_points(points)
        out = np.full(len(p), -np.inf)
        g = np.zeros((len(p), 3)) if gradient else None

        def part(lo, hi):
            self._lerp(p[lo:hi], out[lo:hi], None if g is None else g[lo:hi])

        in_threads(part, len(p), FIELD_CHUNK)
        return out, g

    def _lerp(self, p, out, g):
        """:meth:`_interpolated` of the points ``p``, into ``out`` (and ``g``: None, no gradient)."""
        d = self.shape.dimension
        c = (p[:, :d] - self.origin) / self.spacing
        n = np.array(self.values.shape)
        inside = np.all((c >= 0) & (c <= n - 1), axis=1)
        c = c[inside]
        i0 = np.minimum(c.astype(np.intp), n - 2)  # the cell; a node on the last face is its t = 1
        t = c - i0
        strides = np.array(self.values.strides) // self.values.itemsize
        corners = np.array(list(np.ndindex(*(2,) * d))) @ strides  # C order: axis 0 leads
        v = self.values.reshape(-1)[(i0 @ strides)[None, :] + corners[:, None]].reshape((2,) * d + (-1,))
        derivatives = []
        for k in range(d):  # lerp along axis k, v's leading axis and that of the derivatives so far
            tk = t[:, k]
            derivatives = [q[0] + tk * (q[1] - q[0]) for q in derivatives]
            step = v[1] - v[0]
            if g is not None:
                derivatives.append(step)
            v = v[0] + tk * step
        out[inside] = v
        if g is not None:
            g[inside, :d] = np.stack(derivatives, 1) / self.spacing

    @property
    def dimension(self):
        """The shape's."""
        return self.shape.dimension

    @property
    def lipschitz(self):
        """Per axis, the interpolation's slope is a mean of node differences, each at most the
        shape's bound times the spacing: sqrt(D) times the shape's bound in all."""
        return math.sqrt(self.shape.dimension) * self.shape.lipschitz

    @property
    def bounds(self):
        return self.shape.bounds

    @property
    def volume(self):
        return self.shape.volume

    def scaled(self, f, shape: Shape | None = None) -> "DepthField":
        """The field of ``shape.scaled(f)`` (or of ``shape``, that shape already scaled): grid and
        values scaled, nothing evaluated again (a mesh's grid of 5e5 nodes costs ~8 s).

        Parameters
        ----------
        f : float
        shape : Shape, optional
            The scaled shape, if already made.

        Returns
        -------
        DepthField
        """
        out = object.__new__(DepthField)
        out.shape, out.spacing, out.pad = shape if shape is not None else self.shape.scaled(f), self.spacing * f, self.pad * f
        out.axes = tuple(a * f for a in self.axes)
        out.values, out.origin = self.values * f, self.origin * f
        return out

    def iso(self, level: float):
        """Iso-surface ``depth == level`` of the sampled depths (marching cubes / squares).

        Parameters
        ----------
        level : float

        Returns
        -------
        trimesh.Trimesh (3D), list of (m, 2) float polylines (2D), or None
            None where no node is deeper than ``level``.
        """
        h = self.spacing
        origin = self.origin
        if self.values.max() <= level:
            return None
        if self.shape.dimension == 3:
            import trimesh  # 0.3 s of import: only where a surface is made

            v, f, _, _ = measure.marching_cubes(self.values, level=level, spacing=(h, h, h))
            return trimesh.Trimesh(v + origin, f[:, ::-1], process=True)  # outward normals
        return [c * h + origin for c in measure.find_contours(self.values, level)]


def project(shape: Shape, points: np.ndarray, level: float = 0.0, steps: int = 3, eps: float = 1e-6,
            depths: np.ndarray | None = None) -> np.ndarray:
    """Move points onto ``depth == level`` by Newton steps along :meth:`Shape.gradient`.

    A point on the level to 1e-12 of the shape's size takes no further step, and its depth is
    not evaluated again: on a distance field one step lands most points exactly (the gradient
    is constant along the normal), and a finite-difference gradient, 2D depth evaluations per
    point, was 6/7 of the cost (the polish's 3.4M samples of a CSG surface: 2.3x faster).

    Never returns a non-finite point.  A gradient shorter than MIN_GRADIENT (a sampled field's
    slope across a ridge of the distance) gives way to :meth:`Shape.normal` (a mesh's exact
    direction, its pseudonormal on the surface); a point with no direction at all, or whose
    depth is not finite (beyond a depth field's grid), does not move; one that a step takes
    beyond the grid goes back to where it was and moves no more.  Such points stay off the
    level: callers that need the level test the depth (the growth's band test does).

    Parameters
    ----------
    shape : Shape
    points : (n, 3) float
    level : float
        The depth to move onto.
    steps : int
        Newton steps at most.
    eps : float
        As for :meth:`Shape.gradient`.
    depths : (n,) float, optional
        The points' depths, if known.

    Returns
    -------
    (n, 3) float
        The moved points (a copy), finite where ``points`` are.
    """
    p = as_points(points).copy()
    level, steps = finite("level", level, "a finite depth"), integer("steps", steps, 0)
    scale = extent(shape)
    act = np.arange(len(p))
    res, g = shape.depth_and_gradient(p, eps) if depths is None else (np.asarray(depths, dtype=float), None)
    res = res - level
    for step in range(steps):
        moving = np.isfinite(res) & ~(np.abs(res) <= 1e-12 * scale)
        act, res = act[moving], res[moving]
        if len(act) == 0:
            break
        q = p[act]
        g = shape.gradient(q, eps) if g is None else g[moving]
        n2 = np.einsum("ij,ij->i", g, g)
        weak = ~(n2 >= MIN_GRADIENT ** 2)  # NaN too
        if weak.any():
            g[weak] = unit_rows(shape.normal(q[weak]))
            n2[weak] = np.einsum("ij,ij->i", g[weak], g[weak])  # 1, or 0 where there is no direction: no step
        n2 = np.maximum(n2, 1e-12)
        p[act] = q - (res / n2)[:, None] * g
        if step + 1 < steps:
            res, g = shape.depth_and_gradient(p[act], eps)
            res = res - level
            lost = ~np.isfinite(res)  # stepped beyond a depth field's grid: back, and still
            p[act[lost]] = q[lost]
    return p
