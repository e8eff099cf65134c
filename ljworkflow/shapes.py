"""Shapes to fill (paper §4): closed triangle meshes, CSG of LAMMPS region primitives, 2D polygons.

Every shape answers the same questions, in the shape's own length unit:

* ``depth(points)`` -- signed distance, **positive inside** (trimesh's convention),
  ``points : (n, 3) float`` -> ``(n,) float``;
* ``contains(points)`` -> ``(n,) bool``; ``bounds`` -> ``(2, 3) float``; ``volume``
  (area in 2D); ``offset(d)`` -> the shape eroded by ``d`` (the virtual separation at
  depth ``d`` between two layers); ``scaled(f)``.

Exactness.  Primitive depths are exact (ellipsoid: a first-order estimate; prism: exact
inside).  ``Union`` takes the max of its children's depths (exact outside, a lower bound
inside), ``Intersect`` the min (exact inside), ``Complement`` (LAMMPS ``side out``) the
negation.  Offsets are exact for inward offsets of sphere, block, cylinder, cone, prism,
plane and their intersections and of complements of spheres / cylinders; the others are
conservative approximations and say so (:attr:`Shape.exact_offset`).  Mesh depths are the
exact distance to the nearest triangle (libigl's AABB tree), signed with angle-weighted
pseudonormals (Bærentzen & Aanæs 2005), so a query costs a few microseconds --
``trimesh``'s own ``contains`` ray test takes ~10 ms per point on a 20k-face mesh here.

Boundaries in LAMMPS.  A CSG shape renders as ``region`` commands
(:meth:`CSG.region_commands`, template ``_regions.j2``) that ``fix wall/region`` uses
exactly.  A mesh or polygon cannot be a LAMMPS region; :func:`boundary_points` gives the
evenly spaced wall particles the fill puts on its surface (see :mod:`ljworkflow.fill`).

Description files (``examples/shapes/*.toml`` or ``.json``): a table ``shape`` holding one
node; a node is a table with exactly one key::

    sphere    = {center = [x, y, z], radius = R}
    block     = {lo = [x, y, z], hi = [x, y, z]}
    cylinder  = {axis = "z", center = [c1, c2], radius = R, lo = z0, hi = z1}   # lo/hi default -inf/+inf
    cone      = {axis = "z", center = [c1, c2], radlo = R0, radhi = R1, lo = z0, hi = z1}
    ellipsoid = {center = [x, y, z], axes = [a, b, c]}
    prism     = {lo = [x, y, z], hi = [x, y, z], tilt = [xy, xz, yz]}
    plane     = {point = [x, y, z], normal = [nx, ny, nz]}                    # inside: the normal side
    union     = [node, node, ...]
    intersect = [node, node, ...]
    out       = node                                                          # LAMMPS side out
    polygon   = {outer = [[x, y], ...], holes = [[[x, y], ...], ...]}         # dimension 2
    mesh      = {file = "part.stl", scale = 0.001}                            # path relative to the file

Coordinates are in metres unless the file sets ``length_unit`` (metres per file unit).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ._runtime import cores
from .errors import InvalidInput, MeshDefect

# --------------------------------------------------------------------------------------
# base


class Shape:
    """A closed region of space.  Subclasses implement ``depth``, ``bounds`` and ``offset``."""

    dimension: int = 3
    #: a bound on |grad depth|: a point moved by s changes depth by at most lipschitz * s.  1 for
    #: a distance, exact or a min / max of exact ones; inf where the depth is an estimate
    lipschitz: float = 1.0

    def depth(self, points: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def contains(self, points: np.ndarray) -> np.ndarray:
        """points : (n, 3) float -> (n,) bool, strictly inside."""
        return self.depth(points) > 0

    def gradient(self, points: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """(n, 3) float: the depth's gradient, by central differences ``eps`` of the shape's size
        apart (2D depth evaluations per point); subclasses with a cheaper exact one override it."""
        q = _as_points(points)
        d = self.dimension
        e = eps * (float(np.linalg.norm(np.subtract(*self.bounds)[:d])) or 1.0)
        g = np.zeros_like(q)
        for k in range(d):
            dp = np.zeros(3)
            dp[k] = e
            g[:, k] = (self.depth(q + dp) - self.depth(q - dp)) / (2 * e)
        return g

    def depth_and_gradient(self, points: np.ndarray, eps: float = 1e-6):
        """(depths, gradients or None): the gradient only where it comes with the depth at little
        cost (a sampled field's); :func:`project` asks for it where a point still moves."""
        return self.depth(points), None

    @property
    def bounds(self) -> np.ndarray:
        raise NotImplementedError

    @property
    def exact_offset(self) -> bool:
        return True

    def offset(self, d: float) -> "Shape":
        """The shape eroded by ``d`` (dilated if ``d < 0``): points at depth >= d."""
        return Offset(self, float(d))

    def scaled(self, f: float) -> "Shape":
        raise NotImplementedError

    @property
    def volume(self) -> float:
        """Volume (area in 2D), by quasi-Monte Carlo on the bounds (relative error ~1e-3)."""
        return _qmc_volume(self)

    @property
    def max_depth(self) -> float:
        """Radius of the largest inscribed ball (grid estimate, error < grid spacing)."""
        g = DepthField(self, _grid_spacing(self))
        return float(g.values.max())


def _as_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    return p.reshape(-1, 3)


#: relative erosion that staggers the flush faces of a union's or intersection's children in a deck
SEAM = 1e-9


def _size(shape) -> float:
    """A length scale of ``shape``: the largest finite coordinate of its bounds (1 if none)."""
    b = np.asarray(shape.bounds, dtype=float)
    b = np.abs(b[np.isfinite(b)])
    return float(b.max()) if b.size and b.max() > 0 else 1.0


def row_norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row: np.linalg.norm(v, axis=1), 5x faster (the depth of millions of
    fill candidates goes through it)."""
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def quasi_random(n: int, d: int, seed: int) -> np.ndarray:
    """(n, d) points of [0, 1)^d, evenly spread: Roberts' R_d sequence (the additive recurrence on
    the generalised golden ratio, x_i = frac(s + i alpha)), shifted by a random s per ``seed``.
    Its integration error falls as ~1/n, as scrambled Sobol's does; scipy.stats.qmc cost 0.7 s
    of import in every fill."""
    phi = 2.0
    for _ in range(60):  # the root of x^(d+1) = x + 1, to round-off
        phi = (1.0 + phi) ** (1.0 / (d + 1))
    alpha = phi ** -np.arange(1.0, d + 1)
    shift = np.random.default_rng(seed).random(d)
    return (shift + np.arange(1, n + 1)[:, None] * alpha) % 1.0


def _qmc_volume(shape: Shape, m: int = 17) -> float:
    lo, hi = shape.bounds
    d = shape.dimension
    u = quasi_random(1 << m, d, seed=1)
    p = np.zeros((len(u), 3))
    p[:, :d] = lo[:d] + u * (hi[:d] - lo[:d])
    frac = float(np.mean(shape.contains(p)))
    return frac * float(np.prod(hi[:d] - lo[:d]))


@dataclass(frozen=True, eq=False)
class Offset(Shape):
    """``base`` eroded by ``d``: depth - d.  Exact when ``base.depth`` is exact."""

    base: Shape
    d: float

    @property
    def dimension(self):
        return self.base.dimension

    def depth(self, points):
        return self.base.depth(points) - self.d

    def gradient(self, points, eps=1e-6):
        return self.base.gradient(points, eps)

    def depth_and_gradient(self, points, eps=1e-6):
        d, g = self.base.depth_and_gradient(points, eps)
        return d - self.d, g

    @property
    def lipschitz(self):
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


# --------------------------------------------------------------------------------------
# CSG of LAMMPS region primitives


@dataclass(frozen=True)
class RegionCommand:
    """One LAMMPS ``region`` line: ``region ID style args... side in|out units box``.

    args : tuple of (kind, value) with kind in ``num``, ``int``, ``word``, ``ident``; the
    template formats each through the filter of that name.
    """

    id: str
    style: str
    args: tuple
    side: str = "in"


class CSG(Shape):
    """A LAMMPS region: primitives, ``Union``, ``Intersect``, ``Complement`` (``side out``)."""

    def region_commands(self, prefix: str = "ljw") -> list[RegionCommand]:
        """Region lines defining this shape, children first; the last one is the shape."""
        cmds: list[RegionCommand] = []
        self._emit(prefix, cmds, [0])
        return cmds

    def _emit(self, prefix, cmds, counter) -> RegionCommand:
        counter[0] += 1
        c = RegionCommand(f"{prefix}_{counter[0]}", self._style, tuple(self._args()))
        cmds.append(c)
        return c

    def __or__(self, other):
        return Union((self, other))

    def __and__(self, other):
        return Intersect((self, other))

    def __invert__(self):
        return Complement(self)

    def __sub__(self, other):
        return Intersect((self, Complement(other)))


def _n(*vals):
    return [("num", float(v)) for v in vals]


#: Stand-in for an infinite cylinder end in a deck (this LAMMPS refuses INF with ``units box``).
FAR = 1e20


def _bound(v):
    return ("num", math.copysign(FAR, v) if math.isinf(v) else float(v))


_AX = {"x": 0, "y": 1, "z": 2}


def _check_vec(name, v, n=3):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise InvalidInput(name, v, f"{n} finite numbers")
    return tuple(float(x) for x in a)


def _check_pos(name, v):
    if not (math.isfinite(v) and v > 0):
        raise InvalidInput(name, v, "a finite positive length")
    return float(v)


@dataclass(frozen=True)
class Sphere(CSG):
    center: tuple
    radius: float
    _style = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", _check_vec("sphere center", self.center))
        object.__setattr__(self, "radius", _check_pos("sphere radius", self.radius))

    def depth(self, points):
        return self.radius - row_norm(_as_points(points) - self.center)

    def gradient(self, points, eps=1e-6):
        v = _as_points(points) - self.center
        return -v / np.maximum(row_norm(v), 1e-300)[:, None]  # 0 at the centre, as the differences give

    @property
    def bounds(self):
        c = np.array(self.center)
        return np.array([c - self.radius, c + self.radius])

    @property
    def volume(self):
        return 4.0 / 3.0 * math.pi * self.radius**3

    def offset(self, d):
        return Sphere(self.center, self.radius - d) if self.radius - d > 0 else Empty()

    def scaled(self, f):
        return Sphere(tuple(np.multiply(self.center, f)), self.radius * f)

    def _args(self):
        return _n(*self.center, self.radius)


@dataclass(frozen=True)
class Block(CSG):
    lo: tuple
    hi: tuple
    _style = "block"

    def __post_init__(self):
        lo, hi = _check_vec("block lo", self.lo), _check_vec("block hi", self.hi)
        if not all(h > l for l, h in zip(lo, hi)):
            raise InvalidInput("block", (lo, hi), "hi must exceed lo on every axis")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def depth(self, points):
        p = _as_points(points)
        c, h = (np.add(self.lo, self.hi)) / 2, (np.subtract(self.hi, self.lo)) / 2
        q = np.abs(p - c) - h
        outside = row_norm(np.maximum(q, 0.0))
        return -(outside + np.minimum(q.max(axis=1), 0.0))

    @property
    def bounds(self):
        return np.array([self.lo, self.hi])

    @property
    def volume(self):
        return float(np.prod(np.subtract(self.hi, self.lo)))

    @property
    def exact_offset(self):
        return True  # inward; dilation (d < 0) is a box instead of a rounded box

    def offset(self, d):
        lo, hi = np.add(self.lo, d), np.subtract(self.hi, d)
        return Block(tuple(lo), tuple(hi)) if np.all(hi > lo) else Empty()

    def scaled(self, f):
        return Block(tuple(np.multiply(self.lo, f)), tuple(np.multiply(self.hi, f)))

    def _args(self):
        return _n(self.lo[0], self.hi[0], self.lo[1], self.hi[1], self.lo[2], self.hi[2])


def _axial(p, axis, center):
    """(radial distance, axial coordinate) of points about an axis-aligned line."""
    k = _AX[axis]
    others = [i for i in range(3) if i != k]
    rho = np.hypot(p[:, others[0]] - center[0], p[:, others[1]] - center[1])
    return rho, p[:, k]


@dataclass(frozen=True)
class Cylinder(CSG):
    axis: str
    center: tuple
    radius: float
    lo: float = -math.inf
    hi: float = math.inf
    _style = "cylinder"

    def __post_init__(self):
        if self.axis not in _AX:
            raise InvalidInput("cylinder axis", self.axis, "one of x, y, z")
        object.__setattr__(self, "center", _check_vec("cylinder center", self.center, 2))
        object.__setattr__(self, "radius", _check_pos("cylinder radius", self.radius))
        if not self.hi > self.lo:
            raise InvalidInput("cylinder lo/hi", (self.lo, self.hi), "hi must exceed lo")

    def depth(self, points):
        rho, a = _axial(_as_points(points), self.axis, self.center)
        dr = rho - self.radius
        if math.isinf(self.lo) and math.isinf(self.hi):
            return -dr
        mid = 0.0 if math.isinf(self.lo) or math.isinf(self.hi) else (self.lo + self.hi) / 2
        if math.isinf(self.lo):
            da = a - self.hi
        elif math.isinf(self.hi):
            da = self.lo - a
        else:
            da = np.abs(a - mid) - (self.hi - self.lo) / 2
        q = np.stack([dr, da], 1)
        return -(row_norm(np.maximum(q, 0)) + np.minimum(q.max(axis=1), 0))

    @property
    def bounds(self):
        k = _AX[self.axis]
        lo, hi = np.empty(3), np.empty(3)
        others = [i for i in range(3) if i != k]
        for i, c in zip(others, self.center):
            lo[i], hi[i] = c - self.radius, c + self.radius
        lo[k], hi[k] = self.lo, self.hi
        return np.array([lo, hi])

    @property
    def volume(self):
        return math.pi * self.radius**2 * (self.hi - self.lo)

    def offset(self, d):
        r = self.radius - d
        lo, hi = self.lo + d, self.hi - d
        return Cylinder(self.axis, self.center, r, lo, hi) if r > 0 and hi > lo else Empty()

    def scaled(self, f):
        return Cylinder(self.axis, tuple(np.multiply(self.center, f)), self.radius * f, self.lo * f, self.hi * f)

    def _args(self):
        return [("word", self.axis), *_n(*self.center, self.radius), _bound(self.lo), _bound(self.hi)]


@dataclass(frozen=True)
class Cone(CSG):
    """Truncated cone along an axis: radius ``radlo`` at ``lo``, ``radhi`` at ``hi``."""

    axis: str
    center: tuple
    radlo: float
    radhi: float
    lo: float
    hi: float
    _style = "cone"

    def __post_init__(self):
        if self.axis not in _AX:
            raise InvalidInput("cone axis", self.axis, "one of x, y, z")
        object.__setattr__(self, "center", _check_vec("cone center", self.center, 2))
        if min(self.radlo, self.radhi) < 0 or max(self.radlo, self.radhi) <= 0 or not self.hi > self.lo:
            raise InvalidInput("cone", (self.radlo, self.radhi, self.lo, self.hi),
                               "radii >= 0 (not both 0) and hi > lo, finite")

    def depth(self, points):
        # exact capped-cone distance (Quilez), in the (radial, axial) half plane
        rho, a = _axial(_as_points(points), self.axis, self.center)
        h = (self.hi - self.lo) / 2
        y = a - (self.lo + self.hi) / 2
        r1, r2 = self.radlo, self.radhi
        k1 = np.array([r2, h])
        k2 = np.array([r2 - r1, 2 * h])
        cax = rho - np.minimum(rho, np.where(y < 0, r1, r2))
        cay = np.abs(y) - h
        t = np.clip(((k1[0] - rho) * k2[0] + (k1[1] - y) * k2[1]) / (k2 @ k2), 0, 1)
        cbx, cby = rho - k1[0] + k2[0] * t, y - k1[1] + k2[1] * t
        s = np.where((cbx < 0) & (cay < 0), -1.0, 1.0)
        return -s * np.sqrt(np.minimum(cax**2 + cay**2, cbx**2 + cby**2))

    @property
    def bounds(self):
        r = max(self.radlo, self.radhi)
        return Cylinder(self.axis, self.center, r, self.lo, self.hi).bounds

    @property
    def volume(self):
        return math.pi * (self.hi - self.lo) / 3 * (self.radlo**2 + self.radlo * self.radhi + self.radhi**2)

    def offset(self, d):
        # the lateral line moves inward by d along its normal: radius drops by d / cos(phi)
        length = self.hi - self.lo
        slope = (self.radhi - self.radlo) / length
        shift = d * math.sqrt(1 + slope**2)
        lo, hi = self.lo + d, self.hi - d
        rl = self.radlo + slope * d - shift
        rh = self.radhi - slope * d - shift
        if hi <= lo or max(rl, rh) <= 0:
            return Empty()
        if min(rl, rh) < 0:  # the apex region vanishes: clip the cone where the radius reaches 0
            z0 = lo + (0 - rl) / slope if rl < 0 else hi - (0 - rh) / (-slope)
            if rl < 0:
                lo, rl = z0, 0.0
            else:
                hi, rh = z0, 0.0
        return Cone(self.axis, self.center, rl, rh, lo, hi)

    def scaled(self, f):
        return Cone(self.axis, tuple(np.multiply(self.center, f)), self.radlo * f, self.radhi * f,
                    self.lo * f, self.hi * f)

    def _args(self):
        return [("word", self.axis), *_n(*self.center, self.radlo, self.radhi, self.lo, self.hi)]


@dataclass(frozen=True)
class Ellipsoid(CSG):
    center: tuple
    axes: tuple
    _style = "ellipsoid"

    def __post_init__(self):
        object.__setattr__(self, "center", _check_vec("ellipsoid center", self.center))
        axes = _check_vec("ellipsoid axes", self.axes)
        for a in axes:
            _check_pos("ellipsoid semi-axis", a)
        object.__setattr__(self, "axes", axes)

    lipschitz = math.inf  # the estimate's gradient exceeds 1 on an elongated ellipsoid

    def depth(self, points):
        # first-order distance estimate (Quilez): exact on the surface and at the centre
        q = (_as_points(points) - self.center)
        k0 = np.linalg.norm(q / self.axes, axis=1)
        k1 = np.linalg.norm(q / np.square(self.axes), axis=1)
        return -k0 * (k0 - 1.0) / np.maximum(k1, 1e-300)

    @property
    def bounds(self):
        c, a = np.array(self.center), np.array(self.axes)
        return np.array([c - a, c + a])

    @property
    def volume(self):
        return 4.0 / 3.0 * math.pi * float(np.prod(self.axes))

    @property
    def exact_offset(self):
        return False

    def offset(self, d):
        a = np.subtract(self.axes, d)
        return Ellipsoid(self.center, tuple(a)) if np.all(a > 0) else Empty()

    def scaled(self, f):
        return Ellipsoid(tuple(np.multiply(self.center, f)), tuple(np.multiply(self.axes, f)))

    def _args(self):
        return _n(*self.center, *self.axes)


@dataclass(frozen=True)
class Prism(CSG):
    """LAMMPS prism: origin ``lo``, edges a = (xhi-xlo, 0, 0), b = (xy, yhi-ylo, 0), c = (xz, yz, zhi-zlo)."""

    lo: tuple
    hi: tuple
    tilt: tuple = (0.0, 0.0, 0.0)
    _style = "prism"

    def __post_init__(self):
        lo, hi = _check_vec("prism lo", self.lo), _check_vec("prism hi", self.hi)
        if not all(h > l for l, h in zip(lo, hi)):
            raise InvalidInput("prism", (lo, hi), "hi must exceed lo on every axis")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "tilt", _check_vec("prism tilt", self.tilt))

    @property
    def edges(self) -> np.ndarray:
        (x0, y0, z0), (x1, y1, z1), (xy, xz, yz) = self.lo, self.hi, self.tilt
        return np.array([[x1 - x0, 0, 0], [xy, y1 - y0, 0], [xz, yz, z1 - z0]])

    def _planes(self):
        e = self.edges
        o = np.array(self.lo)
        normals, offsets = [], []
        for i in range(3):
            n = np.cross(e[(i + 1) % 3], e[(i + 2) % 3])
            n /= np.linalg.norm(n)
            if n @ e[i] < 0:
                n = -n
            normals += [n, -n]
            offsets += [n @ o, -n @ (o + e[i])]
        return np.array(normals), np.array(offsets)

    def depth(self, points):
        n, c = self._planes()
        return (_as_points(points) @ n.T - c).min(axis=1)  # exact inside (convex), lower bound outside

    @property
    def bounds(self):
        o, e = np.array(self.lo), self.edges
        corners = np.array([o + i * e[0] + j * e[1] + k * e[2] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        return np.array([corners.min(0), corners.max(0)])

    @property
    def volume(self):
        return float(abs(np.linalg.det(self.edges)))

    def offset(self, d):
        e = self.edges
        vol = abs(np.linalg.det(e))
        h = np.array([vol / np.linalg.norm(np.cross(e[(i + 1) % 3], e[(i + 2) % 3])) for i in range(3)])
        if np.any(h <= 2 * d):
            return Empty()
        o = np.array(self.lo) + (d / h) @ e
        e2 = e * (1 - 2 * d / h)[:, None]
        return Prism(tuple(o), (o[0] + e2[0, 0], o[1] + e2[1, 1], o[2] + e2[2, 2]), (e2[1, 0], e2[2, 0], e2[2, 1]))

    def scaled(self, f):
        return Prism(tuple(np.multiply(self.lo, f)), tuple(np.multiply(self.hi, f)), tuple(np.multiply(self.tilt, f)))

    def _args(self):
        (x0, y0, z0), (x1, y1, z1), (xy, xz, yz) = self.lo, self.hi, self.tilt
        return _n(x0, x1, y0, y1, z0, z1, xy, xz, yz)


@dataclass(frozen=True)
class Plane(CSG):
    """Half space on the side the normal points to (LAMMPS ``plane``)."""

    point: tuple
    normal: tuple
    _style = "plane"

    def __post_init__(self):
        object.__setattr__(self, "point", _check_vec("plane point", self.point))
        n = np.array(_check_vec("plane normal", self.normal))
        if np.linalg.norm(n) == 0:
            raise InvalidInput("plane normal", self.normal, "a non-zero vector")
        object.__setattr__(self, "normal", tuple(n / np.linalg.norm(n)))

    def depth(self, points):
        return (_as_points(points) - self.point) @ np.array(self.normal)

    @property
    def bounds(self):
        return np.array([[-np.inf] * 3, [np.inf] * 3])

    def offset(self, d):
        return Plane(tuple(np.add(self.point, np.multiply(self.normal, d))), self.normal)

    def scaled(self, f):
        return Plane(tuple(np.multiply(self.point, f)), self.normal)

    def _args(self):
        return _n(*self.point, *self.normal)


@dataclass(frozen=True)
class Empty(CSG):
    """The empty set (an offset deeper than the shape)."""

    def depth(self, points):
        return np.full(len(_as_points(points)), -np.inf)

    @property
    def bounds(self):
        return np.zeros((2, 3))

    @property
    def volume(self):
        return 0.0

    def offset(self, d):
        return self

    def scaled(self, f):
        return self

    def _emit(self, prefix, cmds, counter):
        raise InvalidInput("shape", "empty", "the offset is deeper than the shape: use fewer or thinner layers")


@dataclass(frozen=True)
class Complement(CSG):
    """Everything outside ``shape``: LAMMPS ``side out``."""

    shape: CSG

    def depth(self, points):
        return -self.shape.depth(points)

    @property
    def lipschitz(self):
        return self.shape.lipschitz

    @property
    def bounds(self):
        return np.array([[-np.inf] * 3, [np.inf] * 3])

    @property
    def exact_offset(self):
        return isinstance(self.shape, (Sphere, Plane)) or (
            isinstance(self.shape, Cylinder) and math.isinf(self.shape.lo) and math.isinf(self.shape.hi))

    def offset(self, d):
        if isinstance(self.shape, Empty):
            return self
        inner = self.shape.offset(-d)
        return Complement(inner)

    def scaled(self, f):
        return Complement(self.shape.scaled(f))

    def _emit(self, prefix, cmds, counter):
        c = self.shape._emit(prefix, cmds, counter)
        flipped = replace(c, side="out" if c.side == "in" else "in")
        cmds[-1] = flipped
        return flipped


@dataclass(frozen=True)
class Union(CSG):
    shapes: tuple
    _style = "union"

    def __post_init__(self):
        object.__setattr__(self, "shapes", tuple(self.shapes))
        if len(self.shapes) < 1:
            raise InvalidInput("union", self.shapes, "at least one shape")

    def depth(self, points):
        return np.max([s.depth(points) for s in self.shapes], axis=0)

    @property
    def lipschitz(self):
        return max(s.lipschitz for s in self.shapes)

    @property
    def bounds(self):
        b = np.array([s.bounds for s in self.shapes if not isinstance(s, Empty)])
        return np.array([b[:, 0].min(0), b[:, 1].max(0)])

    @property
    def exact_offset(self):
        return False  # eroding a union is not the union of erosions where children overlap

    def offset(self, d):
        kids = [s.offset(d) for s in self.shapes]
        kids = [k for k in kids if not isinstance(k, Empty)]
        return Union(tuple(kids)) if kids else Empty()

    def scaled(self, f):
        return Union(tuple(s.scaled(f) for s in self.shapes))

    def _emit(self, prefix, cmds, counter):
        # LAMMPS keeps a child's wall contact only if the contact point lies inside no other
        # child of a union (inside all the others, for an intersection), boundaries counted as
        # inside: two children with flush faces (a fin flush with the slab it stands on) cancel
        # each other's wall there, and particles walked out through it.  Child i is eroded by
        # i * SEAM of the shape's size, so no two faces are flush in the deck.
        seam = SEAM * _size(self)
        subs = [(s.offset(i * seam) if i else s)._emit(prefix, cmds, counter).id for i, s in enumerate(self.shapes)]
        counter[0] += 1
        c = RegionCommand(f"{prefix}_{counter[0]}", self._style, (("int", len(subs)), *(("ident", s) for s in subs)))
        cmds.append(c)
        return c


@dataclass(frozen=True)
class Intersect(Union):
    _style = "intersect"

    def depth(self, points):
        return np.min([s.depth(points) for s in self.shapes], axis=0)

    @property
    def bounds(self):
        b = np.array([s.bounds for s in self.shapes])
        return np.array([b[:, 0].max(0), b[:, 1].min(0)])

    @property
    def exact_offset(self):
        return all(s.exact_offset for s in self.shapes)

    def offset(self, d):
        kids = [s.offset(d) for s in self.shapes]
        if any(isinstance(k, Empty) for k in kids):
            return Empty()
        return Intersect(tuple(kids))

    def scaled(self, f):
        return Intersect(tuple(s.scaled(f) for s in self.shapes))


def cube_with_holes(side: float = 1.0, hole_radius: float = 0.3, center=(0.0, 0.0, 0.0)) -> CSG:
    """The paper's figure-5 object: a cube with a round hole through each pair of faces."""
    c = np.asarray(center, float)
    cube = Block(tuple(c - side / 2), tuple(c + side / 2))
    holes = [Cylinder(ax, tuple(c[[i for i in range(3) if i != k]]), hole_radius) for ax, k in _AX.items()]
    return Intersect((cube, *(Complement(h) for h in holes)))


# --------------------------------------------------------------------------------------
# triangle meshes


@dataclass(frozen=True, eq=False)
class Mesh(Shape):
    """A closed, consistently oriented triangle mesh (checked by :func:`check_mesh`).

    mesh : trimesh.Trimesh;  repairs : what :func:`check_mesh` fixed;  bodies : count.
    """

    mesh: object
    repairs: tuple = ()
    bodies: int = 1

    def depth(self, points):
        return _mesh_depth(self._query, _as_points(points))

    @cached_property
    def _query(self):
        return _MeshQuery.build(self.mesh)

    @property
    def bounds(self):
        return np.array(self.mesh.bounds, dtype=float)

    @property
    def volume(self):
        return float(self.mesh.volume)

    @property
    def area(self) -> float:
        return float(self.mesh.area)

    def scaled(self, f):
        m = self.mesh.copy()
        m.apply_scale(f)
        return Mesh(m, self.repairs, self.bodies)


@dataclass(frozen=True)
class _MeshQuery:
    """libigl's AABB tree over the mesh's triangles, and the angle-weighted pseudonormals that
    sign a closest point (Baerentzen and Aanaes): exact for every point.  The k nearest triangle
    centres used before (trimesh's closest points on those) missed the nearest triangle of 0.4 %
    of points in the scan-like mesh's box (their depths up to 0.34 r too far), and took 2.3x the
    time."""

    vertices: np.ndarray        # (v, 3) float
    faces: np.ndarray           # (f, 3) int64
    tree: object                # igl.AABB on them
    triangles: np.ndarray       # (f, 3, 3)
    face_normals: np.ndarray    # (f, 3)
    edge_normals: np.ndarray    # (f, 3, 3) pseudonormal of face edge j (v_j -> v_j+1)
    vertex_normals: np.ndarray  # (f, 3, 3) pseudonormal at face vertex j

    @classmethod
    def build(cls, m):
        # libigl threads on every core it sees, unless told (read at its first parallel loop)
        os.environ.setdefault("IGL_NUM_THREADS", str(cores()))
        import igl
        import trimesh

        v = np.ascontiguousarray(m.vertices, dtype=np.float64)
        f = np.ascontiguousarray(m.faces, dtype=np.int64)
        tree = igl.AABB()
        tree.init(v, f)
        # from the triangles themselves: trimesh's cached face_normals came out flipped for a
        # marching-cubes mesh after check_mesh inverted it (every inside point read as outside)
        fn = np.zeros((len(f), 3))
        valid_normals, valid = trimesh.triangles.normals(m.triangles)
        fn[valid] = valid_normals
        en = np.zeros((len(m.edges_unique), 3))
        np.add.at(en, m.faces_unique_edges.ravel(), np.repeat(fn, 3, axis=0))
        vn = trimesh.geometry.weighted_vertex_normals(len(v), f, fn, m.face_angles)
        return cls(v, f, tree, m.triangles.copy(), fn, en[m.faces_unique_edges], vn[f])


def _mesh_depth(q: _MeshQuery, p: np.ndarray) -> np.ndarray:
    """Exact signed depths: the closest point from the AABB tree (libigl, on every core; 3.4 us
    a point on 2 cores), signed by the pseudonormal of the face, edge or vertex it lies on."""
    import trimesh

    if len(p) == 0:
        return np.zeros(0)
    d2, face, best = q.tree.squared_distance(q.vertices, q.faces, np.ascontiguousarray(p, dtype=np.float64))
    bary = trimesh.triangles.points_to_barycentric(q.triangles[face], best)
    on = bary > 1e-9
    count = on.sum(axis=1)
    normal = q.face_normals[face].copy()
    edge = count == 2
    if edge.any():  # the zero coordinate is opposite the edge: w=0 -> edge 0 (v0 v1), u=0 -> 1, v=0 -> 2
        zero = np.argmin(bary[edge], axis=1)
        normal[edge] = q.edge_normals[face[edge], np.array([1, 2, 0])[zero]]
    vert = count <= 1
    if vert.any():
        normal[vert] = q.vertex_normals[face[vert], np.argmax(bary[vert], axis=1)]
    sign = np.where(np.einsum("ij,ij->i", p - best, normal) > 0, -1.0, 1.0)
    return sign * np.sqrt(d2)


def check_mesh(mesh, gap_tolerance: float | None = None, name: str = "mesh") -> Mesh:
    """Check a trimesh mesh, repair what can be repaired, raise :class:`MeshDefect` for the rest.

    Repaired (and listed in ``Mesh.repairs``): duplicate vertices, degenerate and
    duplicate faces, gaps narrower than ``gap_tolerance`` (default 1e-6 of the bounding
    diagonal), inconsistent winding, inverted orientation.  Refused: empty, non-finite,
    open surfaces (where), non-manifold edges, zero volume, self-intersections (where:
    crossing triangles, nested bodies, see :func:`_check_self_intersection`).
    """
    import trimesh

    if mesh is None or len(getattr(mesh, "faces", [])) == 0:
        raise MeshDefect(f"{name}: empty (no triangles). Fix: export the closed surface as STL/PLY/OBJ/OFF")
    v = np.asarray(mesh.vertices)
    if not np.all(np.isfinite(v)):
        bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
        raise MeshDefect(f"{name}: {len(bad)} vertices with non-finite coordinates (first: vertex {bad[0]}). "
                         "Fix: re-export the mesh")
    m = trimesh.Trimesh(v.copy(), np.asarray(mesh.faces).copy(), process=False)
    repairs = []
    nv = len(m.vertices)
    m.merge_vertices()
    if len(m.vertices) < nv:
        repairs.append(f"merged {nv - len(m.vertices)} duplicate vertices")
    nf = len(m.faces)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) < nf:
        repairs.append(f"removed {nf - len(m.faces)} degenerate or duplicate faces")
    diag = float(np.linalg.norm(m.extents))
    if diag == 0:
        raise MeshDefect(f"{name}: all vertices coincide. Fix: export the real surface")
    if not m.is_watertight:
        tol = gap_tolerance if gap_tolerance is not None else 1e-6 * diag
        closed = _close_gaps(m, tol)
        if closed is not None:
            m, n = closed
            repairs.append(f"closed gaps narrower than {tol:.3g} by merging {n} vertices")
    edges = m.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    if np.any(counts > 2):
        raise MeshDefect(f"{name}: {int(np.sum(counts > 2))} non-manifold edges (shared by more than two "
                         "triangles). Fix: split the bodies or repair the mesh (e.g. in MeshLab)")
    if not m.is_watertight:
        boundary = trimesh.grouping.group_rows(edges, require_count=1)
        pts = m.vertices[edges[boundary].ravel()]
        lo, hi = pts.min(0), pts.max(0)
        raise MeshDefect(f"{name}: open surface: {len(boundary)} boundary edges between {np.round(lo, 6).tolist()} "
                         f"and {np.round(hi, 6).tolist()}. Fix: close the holes (trimesh.repair.fill_holes, MeshLab) "
                         "or raise the gap tolerance if they are tiny")
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        repairs.append("made the winding consistent")
    bodies = m.split(only_watertight=False)
    if m.volume < 0:
        m.invert()
        repairs.append("inverted the orientation (normals pointed inward)")
    if abs(m.volume) < 1e-12 * diag**3:
        raise MeshDefect(f"{name}: zero volume (a flat or degenerate surface). Fix: export a closed solid")
    shape = Mesh(m, tuple(repairs), len(bodies))
    _check_self_intersection(shape, name)
    return shape


def _close_gaps(m, tol):
    """Merge vertices closer than ``tol``; the repaired mesh if it becomes watertight."""
    import trimesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pairs = cKDTree(m.vertices).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return None
    n = len(m.vertices)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    m2 = trimesh.Trimesh(m.vertices, label[m.faces], process=False)
    m2.update_faces(m2.nondegenerate_faces())
    m2.remove_unreferenced_vertices()
    return (m2, len(pairs)) if m2.is_watertight else None


def _check_self_intersection(shape: Mesh, name: str):
    """Refuse a surface that passes through itself or bodies that overlap, saying where.

    Three tests, cheapest diagnosis first: triangles that cross (:func:`_crossing_pairs`),
    a body inside another of the same orientation (:func:`_misnested_body`), and, for
    overlaps whose surfaces only touch or coincide (no triangle crosses), the enclosed
    volume against the surface integral (:func:`_check_enclosed_volume`).
    """
    import trimesh

    m = shape.mesh
    # crossings shallower than this are roundoff or touching; float32 STL coordinates are
    # rounded to ~1e-7 of their magnitude, hence the magnitude in the scale
    tol = 1e-6 * max(float(np.linalg.norm(m.extents)), float(np.abs(m.bounds).max()))
    label = trimesh.graph.connected_component_labels(m.face_adjacency, node_count=len(m.faces))
    pairs, segs = _crossing_pairs(m.triangles, m.faces, tol)
    fix = "Fix: boolean-union the bodies (trimesh.boolean.union / manifold3d) or remove the intersecting triangles"
    if len(pairs):
        between = int(np.sum(label[pairs[:, 0]] != label[pairs[:, 1]]))
        within = len(pairs) - between
        kind = []
        if between:
            kind.append(f"{between} between different bodies: overlapping bodies")
        if within:
            kind.append(f"{within} within one body: the surface passes through itself")
        lo, hi = segs.reshape(-1, 3).min(axis=0), segs.reshape(-1, 3).max(axis=0)
        first = ", ".join(f"({i}, {j})" for i, j in pairs[:3])
        raise MeshDefect(f"{name}: self-intersecting: {len(pairs)} pairs of triangles cross ({'; '.join(kind)}) "
                         f"inside the box {_fmt(lo)} .. {_fmt(hi)}, the first near {_fmt(segs[0].mean(axis=0))}; "
                         f"first triangle pairs {first} (face indices after the repairs). {fix}")
    bad = _misnested_body(m, label, tol)
    if bad is not None:
        lo, hi, p, outside, inside = bad
        if inside > 1:
            what = "lies (at least partly) inside another body of the same orientation (nested or overlapping shells)"
        elif inside < 0:
            what = "is inside out (normals pointing inward) but not inside another body"
        else:
            what = "lies where other bodies overlap"
        raise MeshDefect(f"{name}: self-intersecting or overlapping bodies: no triangles cross, but the body between "
                         f"{_fmt(lo)} and {_fmt(hi)} {what}: near {_fmt(p)} the winding number is {outside} just "
                         f"outside it and {inside} just inside. Fix: remove or invert that body (a cavity's normals "
                         "point inward), or boolean-union the bodies")
    _check_enclosed_volume(shape, name, fix)


def _fmt(p):
    """A point for a message, rounded like the other mesh defects'."""
    return str(np.round(p, 6).tolist())


def _crossing_pairs(tri: np.ndarray, faces: np.ndarray, tol: float, chunk: int = 200000):
    """Triangle pairs that cross, (k, 2) int, and their common segments, (k, 2, 3) float.

    Pairs sharing an edge are skipped: in a manifold mesh they meet only along it.  Pairs
    sharing one vertex are tested like any other: a fan folded through itself crosses at
    its apex, and the test below sees the shared vertex as touching only.
    """
    cand = _candidate_pairs(tri)
    shared = (faces[cand[:, 0], :, None] == faces[cand[:, 1], None, :]).sum(axis=(1, 2))
    cand = cand[shared < 2]
    found, segs = [np.zeros((0, 2), dtype=np.int64)], [np.zeros((0, 2, 3))]
    for s in range(0, len(cand), chunk):
        c = cand[s:s + chunk]
        hit, seg = _triangles_cross(tri[c[:, 0]], tri[c[:, 1]], tol)
        found.append(c[hit])
        segs.append(seg)
    return np.concatenate(found), np.concatenate(segs)


def _candidate_pairs(tri: np.ndarray) -> np.ndarray:
    """Triangle pairs (i, j) whose bounding boxes overlap, each once.

    A KD-tree on box centres with the largest box radius finds the bulk about 5x faster
    than an R-tree query per triangle (icosphere, scan-like mesh), but one big box would
    make every pair a candidate: boxes more than 4x the 10th-percentile radius (CAD
    slivers, big flat faces) are matched through trimesh's R-tree instead.
    """
    import trimesh

    lo, hi = tri.min(axis=1), tri.max(axis=1)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo, axis=1) / 2
    big = r > 4 * np.quantile(r, 0.1)
    small = np.flatnonzero(~big)
    pairs = [small[cKDTree(c[small]).query_pairs(2 * r[small].max(), output_type="ndarray")]]
    if big.any():
        ids, counts = trimesh.util.bounds_tree(np.hstack([lo[big], hi[big]])).intersection_v(lo, hi)
        i = np.repeat(np.arange(len(tri)), counts.astype(np.int64))
        j = np.flatnonzero(big)[ids.astype(np.int64)]
        once = ~big[i] | (i < j)  # a big-big pair comes back from both of its boxes
        pairs.append(np.column_stack([i[once], j[once]]))
    p = np.concatenate(pairs)
    overlap = np.all((lo[p[:, 0]] <= hi[p[:, 1]]) & (lo[p[:, 1]] <= hi[p[:, 0]]), axis=1)
    return p[overlap]


def _triangles_cross(A: np.ndarray, B: np.ndarray, tol: float):
    """Which triangle pairs (k, 3, 3) cross, and the common segment of those that do.

    Möller's test (1997), vectorised: each triangle must have vertices farther than ``tol``
    on both sides of the other's plane (vertices nearer count as on it), and the two
    triangles' cuts along the planes' common line must overlap by more than ``tol``.  So
    triangles that only touch (at a vertex, along an edge, coplanar) do not cross.
    """
    keep = np.arange(len(A))
    nA, dB = _plane_distances(A, B, tol)
    ok = (dB.max(axis=1) > 0) & (dB.min(axis=1) < 0)
    keep, nA, dB = keep[ok], nA[ok], dB[ok]
    nB, dA = _plane_distances(B[keep], A[keep], tol)
    ok = (dA.max(axis=1) > 0) & (dA.min(axis=1) < 0)
    keep, nA, nB, dA, dB = keep[ok], nA[ok], nB[ok], dA[ok], dB[ok]
    line = np.cross(nA, nB)
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    cut_a, cut_b = _plane_cut(A[keep], dA), _plane_cut(B[keep], dB)
    ta, tb = np.einsum("kpj,kj->kp", cut_a, line), np.einsum("kpj,kj->kp", cut_b, line)
    # order each cut along the line, then the common part runs from the later start to the earlier end
    cut_a = np.where((ta[:, 0] > ta[:, 1])[:, None, None], cut_a[:, ::-1], cut_a)
    cut_b = np.where((tb[:, 0] > tb[:, 1])[:, None, None], cut_b[:, ::-1], cut_b)
    ta, tb = np.sort(ta, axis=1), np.sort(tb, axis=1)
    start = np.where((ta[:, 0] > tb[:, 0])[:, None], cut_a[:, 0], cut_b[:, 0])
    end = np.where((ta[:, 1] < tb[:, 1])[:, None], cut_a[:, 1], cut_b[:, 1])
    cross = np.minimum(ta[:, 1], tb[:, 1]) - np.maximum(ta[:, 0], tb[:, 0]) > tol
    hit = np.zeros(len(A), dtype=bool)
    hit[keep[cross]] = True
    return hit, np.stack([start, end], axis=1)[cross]


def _plane_distances(T: np.ndarray, U: np.ndarray, tol: float):
    """Unit normals of triangles T (k, 3) and signed distances of U's vertices from their planes (k, 3), 0 within tol."""
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    d = np.einsum("kij,kj->ki", U - T[:, :1], n)
    d[np.abs(d) < tol] = 0.0
    return n, d


def _plane_cut(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The two points (k, 2, 3) where triangles T cross a plane their vertices are ``d`` from.

    d has both signs in every row, so exactly two of the edges (sign change) and vertices
    (d == 0) meet the plane.
    """
    b, db = np.roll(T, -1, axis=1), np.roll(d, -1, axis=1)  # edge j runs from vertex j to j+1
    change = d * db < 0
    t = np.where(change, d / np.where(change, d - db, 1.0), 0.0)
    pts = np.concatenate([T + t[..., None] * (b - T), T], axis=1)
    on = np.concatenate([change, d == 0], axis=1)
    pick = np.argsort(~on, axis=1, kind="stable")[:, :2]
    return np.take_along_axis(pts, pick[..., None], axis=1)


def _misnested_body(m, label: np.ndarray, tol: float):
    """(lo, hi, point, winding numbers just outside and inside there) of a body that breaks nesting, or None.

    Bodies that do not cross overlap only by nesting (or along coincident faces, left to
    the volume check).  Just outside a body the winding number is the sum over the other
    bodies of theirs at a point of it (+1 inside an outward body, -1 inside a cavity, from
    the exact signed distance to that body alone), just inside it that plus its own
    orientation; both must be 0 or 1.  A point within ``tol`` of another body's surface
    is ambiguous (touching bodies): skipped.
    """
    import trimesh

    nb = int(label.max()) + 1
    if nb < 2:
        return None
    tri = m.triangles
    orient = np.sign(np.bincount(label, np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])), nb))
    lo, hi = np.full((nb, 3), np.inf), np.full((nb, 3), -np.inf)
    np.minimum.at(lo, label, tri.min(axis=1))
    np.maximum.at(hi, label, tri.max(axis=1))
    probe = tri[np.unique(label, return_index=True)[1]].mean(axis=1)  # a triangle centre of each body
    ids, counts = trimesh.util.bounds_tree(np.hstack([lo, hi])).intersection_v(probe, probe)
    inner, outer = np.repeat(np.arange(nb), counts.astype(np.int64)), ids.astype(np.int64)
    inner, outer = inner[inner != outer], outer[inner != outer]
    outside, touching = np.zeros(nb, dtype=int), np.zeros(nb, dtype=bool)
    for k in np.unique(outer):  # a body and the probes of the bodies in its box
        b = inner[outer == k]
        d = Mesh(m.submesh([np.flatnonzero(label == k)], append=True)).depth(probe[b])
        outside[b] += (d > 0).astype(int) - int(orient[k] < 0)
        touching[b] |= np.abs(d) < tol
    inside = outside + orient.astype(int)
    bad = np.flatnonzero(~touching & ((outside < 0) | (outside > 1) | (inside < 0) | (inside > 1)))
    if len(bad) == 0:
        return None
    b = bad[0]
    return lo[b], hi[b], probe[b], int(outside[b]), int(inside[b])


def _check_enclosed_volume(shape: Mesh, name: str, fix: str, m: int = 14):
    """Refuse a surface whose enclosed volume (sign test) differs from its surface integral.

    With no crossing triangles and no nested bodies this is what is left: bodies that
    overlap while their surfaces only touch or coincide (two boxes sharing part of a face
    plane) count that volume twice in the divergence-theorem volume, while the pseudonormal
    sign test sees it once.  Quasi-Monte Carlo with 2**m points: 4 sigma plus 2 % tolerance.
    """
    lo, hi = shape.bounds
    box = float(np.prod(hi - lo))
    p = lo + quasi_random(1 << m, 3, seed=2) * (hi - lo)
    frac = float(np.mean(shape.depth(p) > 0))
    enclosed = frac * box
    sigma = math.sqrt(max(frac * (1 - frac), 1e-12) / len(p)) * box
    if abs(enclosed - shape.volume) > 4 * sigma + 0.02 * shape.volume:
        raise MeshDefect(f"{name}: self-intersecting or overlapping bodies: no triangles cross, but the surface "
                         f"integral gives volume {shape.volume:.6g} while the surface encloses {enclosed:.6g}: "
                         "bodies overlap where their surfaces touch or coincide without crossing. " + fix)


def load_mesh(path: str | os.PathLike, scale: float = 1.0, gap_tolerance: float | None = None) -> Mesh:
    """Read a mesh file (STL, PLY, OBJ, OFF: anything trimesh reads), scale to metres, check it."""
    import trimesh

    path = Path(path)
    if not path.exists():
        raise InvalidInput("mesh file", str(path), "does not exist")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - any reader failure is an unreadable file
        raise MeshDefect(f"{path}: unreadable ({type(exc).__name__}: {exc}). Fix: export as STL, PLY, OBJ or OFF") from None
    if not hasattr(loaded, "faces") or len(loaded.faces) == 0:
        raise MeshDefect(f"{path}: empty (no triangles). Fix: export the closed surface as STL/PLY/OBJ/OFF")
    if scale != 1.0:
        loaded.apply_scale(scale)
    return check_mesh(loaded, gap_tolerance, name=str(path))


# --------------------------------------------------------------------------------------
# 2D polygons


def _ring(points, what):
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3 or not np.all(np.isfinite(a)):
        raise InvalidInput(what, points, "at least 3 finite (x, y) points")
    if np.allclose(a[0], a[-1]):
        a = a[:-1]
    return a


def _shoelace(a):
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

    outer : (n, 2) float;  holes : tuple of (m, 2) float.  Orientation is repaired (outer
    counter-clockwise, holes clockwise) and listed in ``repairs``; self-crossing rings
    and holes outside the outer ring raise :class:`InvalidInput`.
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
        from matplotlib.path import Path as MPath

        for k, h in enumerate(self.holes):
            if not MPath(self.outer).contains_points(h).all():
                raise InvalidInput(f"polygon hole {k}", h[0].tolist(), "holes must lie inside the outer ring")

    @property
    def rings(self):
        return (self.outer, *self.holes)

    def corner_sites(self, inset: float, min_turn: float = math.radians(30)) -> np.ndarray:
        """(k, 3) float: for every convex corner of the material turning by more than
        ``min_turn``, the point ``inset`` from both of its edges (where a particle of radius
        ``inset`` touches both walls).  Rings run with the material on their left, so a
        left turn is a convex corner, outer ring and holes alike."""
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
        from matplotlib.path import Path as MPath

        p = _as_points(points)[:, :2]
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
        return float(np.linalg.norm(self.segments[:, 1] - self.segments[:, 0], axis=1).sum())

    def scaled(self, f):
        return Polygon(self.outer * f, tuple(h * f for h in self.holes), self.repairs)


# --------------------------------------------------------------------------------------
# fields, iso-surfaces, sampling


def in_threads(work, n: int, chunk: int) -> None:
    """``work(lo, hi)`` over [0, n) in chunks, on every core: numpy's and scipy's array kernels
    release the GIL (the fill's Python runs while LAMMPS, in the same process, waits); one per
    core of :func:`~ljworkflow._runtime.cores`."""
    from concurrent.futures import ThreadPoolExecutor

    starts = range(0, n, chunk)
    if len(starts) < 2:
        if n:
            work(0, n)
        return
    with ThreadPoolExecutor(min(len(starts), cores())) as pool:
        for f in [pool.submit(work, lo, min(lo + chunk, n)) for lo in starts]:
            f.result()


#: Points per chunk of a depth field's interpolation on every core (:func:`in_threads`): 400k
#: points in 7 chunks took 0.52x the time of one on 2 cores.
FIELD_CHUNK = 65536


def _grid_spacing(shape: Shape, target: float | None = None, max_points: float = 4e5) -> float:
    lo, hi = shape.bounds
    d = shape.dimension
    ext = (hi - lo)[:d]
    h = float(np.prod(ext) / max_points) ** (1.0 / d)
    return max(h, target or 0.0)


@dataclass(eq=False)
class DepthField(Shape):
    """The shape's depth sampled on a regular grid, trilinear interpolation for fast queries.

    Grid padded by ``pad`` (at least 2 spacings); ``values`` (nx, ny[, nz]) float; ``axes`` tuple of (n_i,) float;
    ``origin`` the first node.
    Interpolation error near the surface is O(h^2 curvature).  A :class:`Shape` itself (a
    fast stand-in for a mesh while filling), never used for the accuracy figures.
    """

    shape: Shape
    spacing: float
    pad: float = 0.0

    def __post_init__(self):
        lo, hi = self.shape.bounds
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
        if not isinstance(_base_and_level(self.shape)[0], Mesh) or len(g) < FAR_FIELD_FROM:
            return self.shape.depth(pts)
        from scipy import ndimage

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
        """Trilinear (bilinear in 2D) interpolation; -inf beyond the grid."""
        return self._interpolated(points, gradient=False)[0]

    def gradient(self, points, eps=1e-6):
        """The interpolation's own gradient, constant along each axis within a cell (0 beyond the
        grid); from the same corners as the depth, so 1.2x one depth's time, not 2D times."""
        return self._interpolated(points, gradient=True)[1]

    def depth_and_gradient(self, points, eps=1e-6):
        return self._interpolated(points, gradient=True)

    def _interpolated(self, points, gradient: bool):
        """(depths, gradients or None): the cell's corners gathered at once, then lerped one axis
        after the other, each lerp's difference its axis's derivative; chunks of FIELD_CHUNK
        points on every core.  400k points, one core: 0.050 s, 0.061 s with the gradient
        (ndimage.map_coordinates: 0.065 s for the depth alone; scipy's RegularGridInterpolator
        searches each axis, 2.3x that); two cores: 0.52x the time."""
        p = _as_points(points)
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
        values scaled, nothing evaluated again (a mesh's grid of 5e5 nodes costs ~8 s)."""
        out = object.__new__(DepthField)
        out.shape, out.spacing, out.pad = shape if shape is not None else self.shape.scaled(f), self.spacing * f, self.pad * f
        out.axes = tuple(a * f for a in self.axes)
        out.values, out.origin = self.values * f, self.origin * f
        return out

    def iso(self, level: float):
        """Iso-surface ``depth == level``: a trimesh (3D) or a list of (m, 2) polylines (2D)."""
        from skimage import measure

        h = self.spacing
        origin = self.origin
        if self.values.max() <= level:
            return None
        if self.shape.dimension == 3:
            import trimesh

            v, f, _, _ = measure.marching_cubes(self.values, level=level, spacing=(h, h, h))
            return trimesh.Trimesh(v + origin, f[:, ::-1], process=True)  # outward normals
        return [c * h + origin for c in measure.find_contours(self.values, level)]


def project(shape: Shape, points: np.ndarray, level: float = 0.0, steps: int = 3, eps: float = 1e-6,
            depths: np.ndarray | None = None) -> np.ndarray:
    """Move points onto ``depth == level`` by Newton steps along :meth:`Shape.gradient`;
    ``depths``: the points' depths if known.

    A point on the level to 1e-12 of the shape's size takes no further step, and its depth is
    not evaluated again: on a distance field one step lands most points exactly (the gradient
    is constant along the normal), and a finite-difference gradient, 2D depth evaluations per
    point, was 6/7 of the cost (the polish's 3.4M samples of a CSG surface: 2.3x faster)."""
    p = _as_points(points).copy()
    d = shape.dimension
    scale = float(np.linalg.norm(np.subtract(*shape.bounds)[:d])) or 1.0
    act = np.arange(len(p))
    res, g = shape.depth_and_gradient(p, eps) if depths is None else (np.asarray(depths, dtype=float), None)
    res = res - level
    for step in range(steps):
        moving = ~(np.abs(res) <= 1e-12 * scale)  # NaN / inf stay in: they fail as before
        act, res = act[moving], res[moving]
        if len(act) == 0:
            break
        q = p[act]
        g = shape.gradient(q, eps) if g is None else g[moving]
        n2 = np.maximum(np.einsum("ij,ij->i", g, g), 1e-12)
        p[act] = q - (res / n2)[:, None] * g
        if step + 1 < steps:
            res, g = shape.depth_and_gradient(p[act], eps)
            res = res - level
    return p


def _polyline_points(lines, spacing, rng=None, count=None):
    """Points along polylines (list of (m, 2)): every ``spacing`` or ``count`` uniformly at random."""
    segs = np.concatenate([np.stack([l[:-1], l[1:]], 1) if np.allclose(l[0], l[-1]) else
                           np.stack([l, np.roll(l, -1, 0)], 1)[:-1] for l in lines])
    return _segment_points(segs, spacing, rng, count)


def _segment_points(segs, spacing=None, rng=None, count=None):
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


def _base_and_level(shape):
    level = 0.0
    while isinstance(shape, Offset):
        level += shape.d
        shape = shape.base
    return shape, level


def surface_samples(shape: Shape, n: int, seed: int = 0, spacing: float | None = None) -> np.ndarray:
    """(n, 3) float: points uniformly distributed (by area / length) on the shape's surface.

    Meshes and polygons: exact (trimesh sampling, segment lengths).  CSG and offsets:
    marching cubes of the depth field, sampled and projected onto the exact surface.
    """
    rng = np.random.default_rng(seed)
    base, level = _base_and_level(shape)
    if level == 0 and isinstance(base, Mesh):
        import trimesh

        p, _ = trimesh.sample.sample_surface(base.mesh, n, seed=seed)
        return np.asarray(p)
    if level == 0 and isinstance(base, Polygon):
        return _segment_points(base.segments, rng=rng, count=n)
    field_ = DepthField(base, spacing or _grid_spacing(base, max_points=2e5))
    iso = field_.iso(level)
    if iso is None:
        return np.zeros((0, 3))
    if base.dimension == 3:
        import trimesh

        p, _ = trimesh.sample.sample_surface(iso, n, seed=seed)
    else:
        p = _polyline_points(iso, None, rng, n)
    return project(base, np.asarray(p), level)


def boundary_points(shape: Shape, spacing: float, seed: int = 0) -> np.ndarray:
    """(n, 3) float: points on the surface about ``spacing`` apart (wall particles).

    3D: :func:`subdivided_vertices` of the surface; 2D: points every ``spacing`` along the
    rings.  Offsets go through the depth field's iso-surface and are projected onto the exact
    level.
    """
    base, level = _base_and_level(shape)
    if base.dimension == 2:
        if level == 0 and isinstance(base, Polygon):
            return _segment_points(base.segments, spacing)
        iso = DepthField(base, min(spacing, _grid_spacing(base, max_points=2e5))).iso(level)
        return np.zeros((0, 3)) if iso is None else project(base, _polyline_points(iso, spacing), level)
    if level == 0 and isinstance(base, Mesh):
        surf = base.mesh
    else:
        surf = DepthField(base, max(spacing / 2, _grid_spacing(base, max_points=1e6))).iso(level)
        if surf is None:
            return np.zeros((0, 3))
    p = subdivided_vertices(surf, spacing, seed)
    return p if (level == 0 and isinstance(base, Mesh)) else project(base, p, level)


def subdivided_vertices(surface, spacing: float, seed: int = 0) -> np.ndarray:
    """(n, 3) float: vertices of a triangulated ``surface`` (trimesh) subdivided to edges <=
    ``spacing``, which cover it evenly, thinned to 0.6 ``spacing`` to remove the excess where
    its triangles are much smaller (the wall particles of a mesh or a separation)."""
    import trimesh

    v, _ = trimesh.remesh.subdivide_to_size(surface.vertices, surface.faces, max_edge=spacing, max_iter=30)
    return v[thin(v, 0.6 * spacing, seed)]


def kd_tree(points: np.ndarray) -> cKDTree:
    """scipy's KD tree of ``points``, built without balancing or compaction: 15 ms against 32 ms
    for 100k fill particles, its queries as fast (a fill builds one or more per round)."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def thin(points: np.ndarray, min_distance: float, seed: int = 0, priority: np.ndarray | None = None) -> np.ndarray:
    """Indices of a subset of ``points`` no two closer than ``min_distance``, maximal.

    points : (n, d) float.  A greedy maximal independent set on the conflict graph,
    vectorised (Luby rounds): a point is kept when it has the highest priority (random
    unless ``priority`` (n,) is given) among its still-undecided neighbours.
    """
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


# --------------------------------------------------------------------------------------
# under-resolved regions


#: Grids of this many nodes or more sample a mesh's far outside from a coarser grid (DepthField).
FAR_FIELD_FROM = 20_000


def probe_spacing(shape: Shape, radius: float) -> float:
    """Grid spacing for resolution checks: r/4 .. r/2, coarser only above 1e6 points (5e5 for
    meshes, whose grid the fill then reuses for its depths: exact mesh depths cost ~16 us each)."""
    cap = _grid_spacing(shape, max_points=5e5 if isinstance(shape, Mesh) else 1e6)
    return max(min(radius / 2, max(radius / 4, _grid_spacing(shape))), cap)


@dataclass(frozen=True)
class UnderResolvedRegion:
    """A part of the shape particles of ``radius`` cannot resolve.

    kind : ``thin material`` (walls, fins, sharp edges: material no particle sphere of
    this radius reaches) or ``narrow gap`` (channels, slits: empty space the spheres
    bridge); center, lo, hi : (3,) float, where; thickness : twice the largest depth in it;
    volume : of the region (area in 2D).
    """

    kind: str
    center: tuple
    lo: tuple
    hi: tuple
    thickness: float
    volume: float

    def to_dict(self):
        return {"kind": self.kind, "center": list(self.center), "lo": list(self.lo), "hi": list(self.hi),
                "thickness": self.thickness, "volume": self.volume}

    def __str__(self):
        c = ", ".join(f"{x:.4g}" for x in self.center[: 3])
        return f"{self.kind} {self.thickness:.3g} thick around ({c}), volume {self.volume:.3g}"


def under_resolved(shape: Shape, radius: float, spacing: float | None = None,
                   field_: DepthField | None = None) -> list[UnderResolvedRegion]:
    """Regions of the shape (and of the gaps in it) thinner than a particle of ``radius``.

    Morphological opening on the depth grid: material reachable by particle spheres is
    the union of balls of ``radius`` centred at depth >= ``radius``; unreachable material
    whose farthest point is more than ``radius`` from the reachable set is reported (a
    90-degree edge leaves 0.41 r, a cube corner 0.73 r: not reported; a wall thinner than
    a diameter, or an edge sharper than 60 degrees, is).  The same on the outside finds
    gaps narrower than a diameter.  Grid spacing <= radius / 2 unless the shape is large.
    """
    from scipy import ndimage

    f = field_ or DepthField(shape, spacing or probe_spacing(shape, radius), pad=3 * radius)
    h = f.spacing
    out = []
    for kind, vals in (("thin material", f.values), ("narrow gap", -f.values)):
        material = vals > 0
        if kind == "narrow gap":  # only gaps enclosed by the shape's bounds matter
            material &= f.values > -2 * radius
        core = vals >= radius
        if not core.any():
            reach_dist = np.full(vals.shape, np.inf)
        else:
            reach_dist = ndimage.distance_transform_edt(~core, sampling=h) - radius
        lost = material & (reach_dist > 0)
        labels, n = ndimage.label(lost)
        if n == 0:
            continue
        idx = np.arange(1, n + 1)
        far = ndimage.maximum(reach_dist, labels, idx)
        thick = 2 * np.asarray(ndimage.maximum(vals, labels, idx))
        sizes = ndimage.sum(np.ones_like(vals), labels, idx)
        boxes = ndimage.find_objects(labels)
        for k, (fa, th, sz) in enumerate(zip(far, thick, sizes)):
            if fa <= radius or (kind == "narrow gap" and th <= 0):
                continue
            lo = np.array([f.axes[a][sl.start] for a, sl in enumerate(boxes[k])])
            hi = np.array([f.axes[a][sl.stop - 1] for a, sl in enumerate(boxes[k])])
            pad = np.zeros(3 - len(lo))
            out.append(UnderResolvedRegion(kind, tuple(np.r_[(lo + hi) / 2, pad]), tuple(np.r_[lo, pad]),
                                           tuple(np.r_[hi, pad]), float(th), float(sz * h ** len(f.axes))))
    return out


# --------------------------------------------------------------------------------------
# description files


def _node(d, base_dir: Path, unit: float):
    if not isinstance(d, dict) or len(d) != 1:
        raise InvalidInput("shape node", d, "a table with exactly one key (sphere, block, cylinder, cone, "
                           "ellipsoid, prism, plane, union, intersect, out, polygon, mesh)")
    (key, v), = d.items()
    L = lambda x: np.multiply(x, unit)  # noqa: E731
    try:
        if key == "sphere":
            return Sphere(tuple(L(v["center"])), float(v["radius"]) * unit)
        if key == "block":
            return Block(tuple(L(v["lo"])), tuple(L(v["hi"])))
        if key == "cylinder":
            return Cylinder(v.get("axis", "z"), tuple(L(v["center"])), float(v["radius"]) * unit,
                            float(v.get("lo", -math.inf)) * unit, float(v.get("hi", math.inf)) * unit)
        if key == "cone":
            return Cone(v.get("axis", "z"), tuple(L(v["center"])), float(v["radlo"]) * unit,
                        float(v["radhi"]) * unit, float(v["lo"]) * unit, float(v["hi"]) * unit)
        if key == "ellipsoid":
            return Ellipsoid(tuple(L(v["center"])), tuple(L(v["axes"])))
        if key == "prism":
            return Prism(tuple(L(v["lo"])), tuple(L(v["hi"])), tuple(L(v.get("tilt", (0, 0, 0)))))
        if key == "plane":
            return Plane(tuple(L(v["point"])), tuple(v["normal"]))
        if key in ("union", "intersect"):
            kids = tuple(_node(k, base_dir, unit) for k in v)
            return (Union if key == "union" else Intersect)(kids)
        if key == "out":
            return Complement(_node(v, base_dir, unit))
        if key == "polygon":
            return Polygon(L(v["outer"]), tuple(L(h) for h in v.get("holes", ())))
        if key == "mesh":
            return load_mesh(base_dir / v["file"], scale=float(v.get("scale", 1.0)) * unit)
    except KeyError as exc:
        raise InvalidInput(f"{key} field", exc.args[0], f"required for a {key}") from None
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InvalidInput):
            raise
        raise InvalidInput(f"{key}", v, str(exc)) from None
    raise InvalidInput("shape node", key, "one of sphere, block, cylinder, cone, ellipsoid, prism, plane, union, "
                       "intersect, out, polygon, mesh")


def read_shape(path: str | os.PathLike) -> Shape:
    """A shape from a mesh file (STL, PLY, OBJ, OFF, ...) or a description file (.toml, .json)."""
    path = Path(path)
    if not path.exists():
        raise InvalidInput("shape file", str(path), "does not exist")
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        return load_mesh(path)
    try:
        if suffix == ".toml":
            import tomllib

            doc = tomllib.loads(path.read_text())
        else:
            doc = json.loads(path.read_text())
    except Exception as exc:  # noqa: BLE001 - any parse failure is a malformed file
        raise InvalidInput("shape file", str(path), f"cannot be parsed: {exc}") from None
    if "shape" not in doc:
        raise InvalidInput("shape file", str(path), "needs a top-level 'shape' table (see ljworkflow.shapes)")
    unit = float(doc.get("length_unit", 1.0))
    shape = _node(doc["shape"], path.parent, unit)
    if isinstance(shape, (Complement, Plane)):
        raise InvalidInput("shape", type(shape).__name__, "an unbounded shape: intersect it with a bounded one")
    return shape
