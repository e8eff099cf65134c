"""Constructive solid geometry of LAMMPS regions: the :class:`CSG` base, ``Union``,
``Intersect``, ``Complement`` (LAMMPS ``side out``) and ``Empty``; the primitives are in
:mod:`~ljworkflow.geometry.primitives`.

Exactness.  ``Union`` takes the max of its children's depths (exact outside, a lower bound
inside), ``Intersect`` the min (exact inside), ``Complement`` the negation.  Offsets are exact
for inward offsets of the primitives but the ellipsoid and of their intersections, and of
complements of spheres, planes and infinite cylinders; the others are conservative
approximations and say so (:attr:`Shape.exact_offset`).

Boundaries in LAMMPS.  A CSG shape renders as ``region`` commands
(:meth:`CSG.region_commands`; the ``regions`` macro of ``templates/_boundary.j2`` writes them
into the fill's decks) that ``fix wall/region`` uses exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import InvalidInput
from .base import Shape
from .points import as_points

#: relative erosion that staggers the flush faces of a union's or intersection's children in a deck
SEAM = 1e-9


def _size(shape) -> float:
    """A length scale of ``shape``: the largest finite coordinate of its bounds (1 if none)."""
    b = np.asarray(shape.bounds, dtype=float)
    b = np.abs(b[np.isfinite(b)])
    return float(b.max()) if b.size and b.max() > 0 else 1.0


@dataclass(frozen=True)
class RegionCommand:
    """One LAMMPS ``region`` line: ``region ID style args... side in|out units box``.

    Parameters
    ----------
    id : str
    style : str
        LAMMPS region style (``sphere``, ``union``, ...).
    args : tuple of (kind, value)
        kind in ``num``, ``int``, ``word``, ``ident``; the template formats each value through
        the filter of that name.
    side : str
        ``in`` or ``out``.
    """

    id: str
    style: str
    args: tuple
    side: str = "in"


class CSG(Shape):
    """A LAMMPS region: primitives, ``Union``, ``Intersect``, ``Complement`` (``side out``).

    ``a | b``, ``a & b``, ``~a`` and ``a - b`` build unions, intersections and complements.

    Attributes
    ----------
    exact_complement_offset : bool
        Whether the offset of this shape's complement is exact (see :class:`Complement`).
    """

    exact_complement_offset: bool = False

    def region_commands(self, prefix: str = "ljw") -> list[RegionCommand]:
        """Region lines defining this shape, children first; the last one is the shape.

        Parameters
        ----------
        prefix : str
            Region ids are ``{prefix}_1``, ``{prefix}_2``, ...

        Returns
        -------
        list of RegionCommand
        """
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


@dataclass(frozen=True)
class Empty(CSG):
    """The empty set (an offset deeper than the shape)."""

    def depth(self, points):
        return np.full(len(as_points(points)), -np.inf)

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
    """Everything outside ``shape``: LAMMPS ``side out``.

    Parameters
    ----------
    shape : CSG
    """

    shape: CSG

    def __post_init__(self):
        if not isinstance(self.shape, CSG):
            raise InvalidInput("complement", type(self.shape).__name__, "a CSG shape (LAMMPS region)")

    def depth(self, points):
        return -self.shape.depth(points)

    @property
    def lipschitz(self):
        """The shape's."""
        return self.shape.lipschitz

    @property
    def bounds(self):
        return np.array([[-np.inf] * 3, [np.inf] * 3])

    @property
    def exact_offset(self):
        return self.shape.exact_complement_offset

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
    """Points inside any of ``shapes``: the max of their depths.

    Parameters
    ----------
    shapes : tuple of CSG
        At least one.
    """

    shapes: tuple
    _style = "union"

    def __post_init__(self):
        object.__setattr__(self, "shapes", tuple(self.shapes))
        if len(self.shapes) < 1:
            raise InvalidInput(self._style, self.shapes, "at least one shape")
        for s in self.shapes:
            if not isinstance(s, CSG):
                raise InvalidInput(self._style, type(s).__name__, "CSG shapes only (LAMMPS regions: primitives, "
                                   "union, intersect, complement); a mesh or polygon cannot be a region")

    def depth(self, points):
        return np.max([s.depth(points) for s in self.shapes], axis=0)

    @property
    def lipschitz(self):
        """The largest of the children's."""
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
    """Points inside all of ``shapes``: the min of their depths (parameters as :class:`Union`'s)."""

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
