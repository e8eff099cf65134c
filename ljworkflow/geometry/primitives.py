"""The LAMMPS region primitives as shapes: sphere, block, cylinder, cone, ellipsoid, prism, plane.

Depths are exact (ellipsoid: a first-order estimate; prism: exact inside, a lower bound
outside), and so are inward offsets (ellipsoid: an approximation, see
:attr:`Shape.exact_offset`).  Each renders as one ``region`` line (:meth:`CSG.region_commands`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..checks import as_float, finite, positive
from ..errors import InvalidInput
from .csg import CSG, Complement, Empty, Intersect
from .points import as_points, ball_measure, row_norm

def _n(*vals):
    """Region arguments: numbers."""
    return [("num", float(v)) for v in vals]


#: Stand-in for an infinite cylinder end in a deck (this LAMMPS refuses INF with ``units box``).
FAR = 1e20


def _bound(v):
    """A region argument: an axial bound, infinite ends as :data:`FAR`."""
    return ("num", math.copysign(FAR, v) if math.isinf(v) else float(v))


_AX = {"x": 0, "y": 1, "z": 2}


def _check_vec(name, v, n=3):
    """``v`` as a tuple of ``n`` finite floats, else :class:`InvalidInput` naming ``name``."""
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.full(n + 1, np.nan)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise InvalidInput(name, v, f"{n} finite numbers")
    return tuple(float(x) for x in a)


def _check_box(what, lo, hi):
    """``lo`` and ``hi`` as the corners of a box: 3 finite floats each, ``hi > lo`` on every axis."""
    lo, hi = _check_vec(f"{what} lo", lo), _check_vec(f"{what} hi", hi)
    if not all(h > l for l, h in zip(lo, hi)):
        raise InvalidInput(what, (lo, hi), "hi must exceed lo on every axis")
    return lo, hi


def _check_pos(name, v):
    """``v`` as a finite positive float, else :class:`InvalidInput` naming ``name``."""
    return positive(name, v, "a finite positive length")


def _check_axis(what, axis):
    """``axis`` one of x, y, z, else :class:`InvalidInput` naming ``what``."""
    if not (isinstance(axis, str) and axis in _AX):
        raise InvalidInput(f"{what} axis", axis, "one of x, y, z")
    return axis


def _offset(d):
    """An offset depth as a finite float (a NaN made an Empty shape silently)."""
    return finite("offset d", d, "a finite depth (negative: a dilation)")


@dataclass(frozen=True)
class Sphere(CSG):
    """A ball (LAMMPS ``sphere``).

    Parameters
    ----------
    center : (3,) float
    radius : float
    """

    center: tuple
    radius: float
    _style = "sphere"
    exact_complement_offset = True

    def __post_init__(self):
        object.__setattr__(self, "center", _check_vec("sphere center", self.center))
        object.__setattr__(self, "radius", _check_pos("sphere radius", self.radius))

    def depth(self, points):
        return self.radius - row_norm(as_points(points) - self.center)

    def gradient(self, points, eps=1e-6):
        v = as_points(points) - self.center
        return -v / np.maximum(row_norm(v), 1e-300)[:, None]  # 0 at the centre, as the differences give

    @property
    def bounds(self):
        c = np.array(self.center)
        return np.array([c - self.radius, c + self.radius])

    @property
    def volume(self):
        return ball_measure(self.radius, 3)

    def offset(self, d):
        d = _offset(d)
        return Sphere(self.center, self.radius - d) if self.radius - d > 0 else Empty()

    def scaled(self, f):
        return Sphere(tuple(np.multiply(self.center, f)), self.radius * f)

    def _args(self):
        return _n(*self.center, self.radius)


@dataclass(frozen=True)
class Block(CSG):
    """An axis-aligned box (LAMMPS ``block``).

    Parameters
    ----------
    lo, hi : (3,) float
        Opposite corners, ``hi > lo`` on every axis.
    """

    lo: tuple
    hi: tuple
    _style = "block"

    def __post_init__(self):
        lo, hi = _check_box("block", self.lo, self.hi)
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def depth(self, points):
        p = as_points(points)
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
        d = _offset(d)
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
    """A round cylinder along a coordinate axis (LAMMPS ``cylinder``), infinite by default.

    Parameters
    ----------
    axis : {"x", "y", "z"}
    center : (2,) float
        The axis's position in the other two coordinates, in order.
    radius : float
    lo, hi : float
        Axial ends (may be infinite).
    """

    axis: str
    center: tuple
    radius: float
    lo: float = -math.inf
    hi: float = math.inf
    _style = "cylinder"

    def __post_init__(self):
        _check_axis("cylinder", self.axis)
        object.__setattr__(self, "center", _check_vec("cylinder center", self.center, 2))
        object.__setattr__(self, "radius", _check_pos("cylinder radius", self.radius))
        lo, hi = as_float("cylinder lo", self.lo), as_float("cylinder hi", self.hi)
        if not hi > lo:
            raise InvalidInput("cylinder lo/hi", (self.lo, self.hi), "hi must exceed lo (either may be infinite)")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def depth(self, points):
        rho, a = _axial(as_points(points), self.axis, self.center)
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
        return ball_measure(self.radius, 2) * (self.hi - self.lo)

    @property
    def exact_complement_offset(self):
        """Only an infinite cylinder's complement offsets exactly (no end caps)."""
        return math.isinf(self.lo) and math.isinf(self.hi)

    def offset(self, d):
        d = _offset(d)
        r = self.radius - d
        lo, hi = self.lo + d, self.hi - d
        return Cylinder(self.axis, self.center, r, lo, hi) if r > 0 and hi > lo else Empty()

    def scaled(self, f):
        return Cylinder(self.axis, tuple(np.multiply(self.center, f)), self.radius * f, self.lo * f, self.hi * f)

    def _args(self):
        return [("word", self.axis), *_n(*self.center, self.radius), _bound(self.lo), _bound(self.hi)]


@dataclass(frozen=True)
class Cone(CSG):
    """Truncated cone along a coordinate axis (LAMMPS ``cone``): radius ``radlo`` at ``lo``,
    ``radhi`` at ``hi``.

    Parameters
    ----------
    axis : {"x", "y", "z"}
    center : (2,) float
        As for :class:`Cylinder`.
    radlo, radhi : float
        Radii at the ends, >= 0, not both 0.
    lo, hi : float
        Finite axial ends, ``hi > lo``.
    """

    axis: str
    center: tuple
    radlo: float
    radhi: float
    lo: float
    hi: float
    _style = "cone"

    def __post_init__(self):
        _check_axis("cone", self.axis)
        object.__setattr__(self, "center", _check_vec("cone center", self.center, 2))
        vals = [finite(f"cone {k}", getattr(self, k), "a finite number") for k in ("radlo", "radhi", "lo", "hi")]
        rl, rh, lo, hi = vals
        if min(rl, rh) < 0 or max(rl, rh) <= 0 or not hi > lo:
            raise InvalidInput("cone", (self.radlo, self.radhi, self.lo, self.hi),
                               "radii >= 0 (not both 0) and hi > lo, finite")
        for k, v in zip(("radlo", "radhi", "lo", "hi"), vals):
            object.__setattr__(self, k, v)

    def depth(self, points):
        # exact capped-cone distance (Quilez), in the (radial, axial) half plane
        rho, a = _axial(as_points(points), self.axis, self.center)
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
        d = _offset(d)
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
    """An axis-aligned ellipsoid (LAMMPS ``ellipsoid``); its depth is a first-order estimate.

    Parameters
    ----------
    center : (3,) float
    axes : (3,) float
        Semi-axes along x, y, z.
    """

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
        q = (as_points(points) - self.center)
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
        d = _offset(d)
        a = np.subtract(self.axes, d)
        return Ellipsoid(self.center, tuple(a)) if np.all(a > 0) else Empty()

    def scaled(self, f):
        return Ellipsoid(tuple(np.multiply(self.center, f)), tuple(np.multiply(self.axes, f)))

    def _args(self):
        return _n(*self.center, *self.axes)


@dataclass(frozen=True)
class Prism(CSG):
    """A parallelepiped (LAMMPS ``prism``): origin ``lo``, edges a = (xhi-xlo, 0, 0),
    b = (xy, yhi-ylo, 0), c = (xz, yz, zhi-zlo).

    Parameters
    ----------
    lo, hi : (3,) float
        ``hi > lo`` on every axis.
    tilt : (3,) float
        xy, xz, yz.
    """

    lo: tuple
    hi: tuple
    tilt: tuple = (0.0, 0.0, 0.0)
    _style = "prism"

    def __post_init__(self):
        lo, hi = _check_box("prism", self.lo, self.hi)
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "tilt", _check_vec("prism tilt", self.tilt))

    @property
    def edges(self) -> np.ndarray:
        """(3, 3) float: the edge vectors a, b, c as rows."""
        (x0, y0, z0), (x1, y1, z1), (xy, xz, yz) = self.lo, self.hi, self.tilt
        return np.array([[x1 - x0, 0, 0], [xy, y1 - y0, 0], [xz, yz, z1 - z0]])

    def _planes(self):
        """Inward unit normals (6, 3) and offsets (6,) of the faces: inside is n . x >= c."""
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
        return (as_points(points) @ n.T - c).min(axis=1)  # exact inside (convex), lower bound outside

    @property
    def bounds(self):
        o, e = np.array(self.lo), self.edges
        corners = np.array([o + i * e[0] + j * e[1] + k * e[2] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        return np.array([corners.min(0), corners.max(0)])

    @property
    def volume(self):
        return float(abs(np.linalg.det(self.edges)))

    def offset(self, d):
        d = _offset(d)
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
    """Half space on the side the normal points to (LAMMPS ``plane``).

    ``normal`` is the plane's vector (LAMMPS's and the shape files' word), so the
    :meth:`Shape.normal` query is not a method here: the exact :meth:`gradient` (that vector
    everywhere) stands for it, and :func:`project` never needs the fallback.

    Parameters
    ----------
    point : (3,) float
        On the boundary.
    normal : (3,) float
        Non-zero; stored normalised.
    """

    point: tuple
    normal: tuple
    _style = "plane"
    exact_complement_offset = True

    def __post_init__(self):
        object.__setattr__(self, "point", _check_vec("plane point", self.point))
        n = np.array(_check_vec("plane normal", self.normal))
        if np.linalg.norm(n) == 0:
            raise InvalidInput("plane normal", self.normal, "a non-zero vector")
        object.__setattr__(self, "normal", tuple(n / np.linalg.norm(n)))

    def depth(self, points):
        return (as_points(points) - self.point) @ np.array(self.normal)

    def gradient(self, points, eps=1e-6):
        return np.broadcast_to(np.array(self.normal), as_points(points).shape).copy()

    @property
    def bounds(self):
        return np.array([[-np.inf] * 3, [np.inf] * 3])

    def offset(self, d):
        d = _offset(d)
        return Plane(tuple(np.add(self.point, np.multiply(self.normal, d))), self.normal)

    def scaled(self, f):
        return Plane(tuple(np.multiply(self.point, f)), self.normal)

    def _args(self):
        return _n(*self.point, *self.normal)


def cube_with_holes(side: float = 1.0, hole_radius: float = 0.3, center=(0.0, 0.0, 0.0)) -> CSG:
    """The paper's figure-5 object: a cube with a round hole through each pair of faces.

    Parameters
    ----------
    side : float
        Edge length.
    hole_radius : float
    center : (3,) float

    Returns
    -------
    CSG
    """
    c = np.asarray(center, float)
    cube = Block(tuple(c - side / 2), tuple(c + side / 2))
    holes = [Cylinder(ax, tuple(c[[i for i in range(3) if i != k]]), hole_radius) for ax, k in _AX.items()]
    return Intersect((cube, *(Complement(h) for h in holes)))
