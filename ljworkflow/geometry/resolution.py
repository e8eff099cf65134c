"""Under-resolved regions: material too thin, and gaps too narrow, for particles of a radius."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from ..checks import positive
from .base import DepthField, Shape, grid_spacing
from .csg import Intersect
from .primitives import Block
from .mesh import Mesh

def probe_spacing(shape: Shape, radius: float) -> float:
    """Grid spacing for resolution checks: r/4 .. r/2, coarser only above 1e6 points (5e5 for
    meshes, whose grid the fill then reuses for its depths: exact mesh depths cost ~16 us each).

    Parameters
    ----------
    shape : Shape
    radius : float
        Particle radius.

    Returns
    -------
    float
    """
    positive("radius", radius, "a finite particle radius > 0, the shape's unit")
    cap = grid_spacing(shape, max_points=5e5 if isinstance(shape, Mesh) else 1e6)
    return max(min(radius / 2, max(radius / 4, grid_spacing(shape))), cap)


@dataclass(frozen=True)
class UnderResolvedRegion:
    """A part of the shape particles of ``radius`` cannot resolve.

    Parameters
    ----------
    kind : str
        ``thin material`` (walls, fins, sharp edges: material no particle sphere of this
        radius reaches) or ``narrow gap`` (channels, slits: empty space the spheres bridge).
    center, lo, hi : (3,) float
        Where: the middle and corners of its box.
    thickness : float
        Twice the largest depth in it.
    volume : float
        Of the region (area in 2D).
    radius_to_resolve : float or None
        A particle radius checked to resolve it (:func:`resolving_radius`), when searched.
    """

    kind: str
    center: tuple
    lo: tuple
    hi: tuple
    thickness: float
    volume: float
    radius_to_resolve: float | None = None

    def to_dict(self) -> dict:
        """The fields as JSON-ready values (lists for the points)."""
        return {"kind": self.kind, "center": list(self.center), "lo": list(self.lo), "hi": list(self.hi),
                "thickness": self.thickness, "volume": self.volume, "radius_to_resolve": self.radius_to_resolve}

    def __str__(self):
        c = ", ".join(f"{x:.4g}" for x in self.center[: 3])
        fix = "" if self.radius_to_resolve is None else \
            f": a skin radius of {self.radius_to_resolve:.3g} resolves it (checked on the region)"
        return f"{self.kind} {self.thickness:.3g} thick around ({c}), volume {self.volume:.3g}{fix}"


def under_resolved(shape: Shape, radius: float, spacing: float | None = None,
                   field_: DepthField | None = None) -> list[UnderResolvedRegion]:
    """Regions of the shape (and of the gaps in it) thinner than a particle of ``radius``.

    Morphological opening on the depth grid: material reachable by particle spheres is
    the union of balls of ``radius`` centred at depth >= ``radius``; unreachable material
    whose farthest point is more than ``radius`` from the reachable set is reported (a
    90-degree edge leaves 0.41 r, a cube corner 0.73 r: not reported; a wall thinner than
    a diameter, or an edge sharper than 60 degrees, is).  The same on the outside finds
    gaps narrower than a diameter.  Grid spacing <= radius / 2 unless the shape is large.

    Parameters
    ----------
    shape : Shape
    radius : float
        Particle radius.
    spacing : float, optional
        Grid spacing (default :func:`probe_spacing`).
    field_ : DepthField, optional
        A depth field of the shape to reuse (padded by 3 ``radius`` or more).

    Returns
    -------
    list of UnderResolvedRegion
    """
    positive("radius", radius, "a finite particle radius > 0, the shape's unit")
    if spacing is not None:
        positive("spacing", spacing, "a finite grid spacing > 0, the shape's unit")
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


#: :func:`resolving_radius` tries radius x RESOLVE_STEP^k, k = 1 .. RESOLVE_TRIES (down to 0.27 r)
RESOLVE_STEP, RESOLVE_TRIES = 0.85, 8


def resolving_radius(shape: Shape, radius: float, region: UnderResolvedRegion) -> float | None:
    """The largest radius ``radius x 0.85^k`` that resolves ``region``, checked, or None.

    The shape is cropped to the region's box widened by three radii (a CSG intersection with a
    block, so the check's grid is that of the region, r/4 .. r/2 at each radius tried) and
    :func:`under_resolved` is asked again at each smaller radius until no region of the same kind
    meets the box.  The thickness a region reports is twice its deepest grid node's depth, too
    coarse to give the radius by itself (a 1 mm fin read 0.81-0.90 mm).  3D only (None in 2D).

    Parameters
    ----------
    shape : Shape
    radius : float
        The radius the region was found at.
    region : UnderResolvedRegion

    Returns
    -------
    float or None
    """
    if shape.dimension != 3:
        return None
    lo, hi = np.asarray(region.lo, float) - 3 * radius, np.asarray(region.hi, float) + 3 * radius
    crop = Intersect((shape, Block(tuple(lo), tuple(hi))))
    for k in range(1, RESOLVE_TRIES + 1):
        r = radius * RESOLVE_STEP**k
        near = [w for w in under_resolved(crop, r) if w.kind == region.kind
                and np.all(np.asarray(w.hi) >= region.lo) and np.all(np.asarray(w.lo) <= region.hi)]
        if not near:
            return float(r)
    return None


def with_resolving_radii(shape: Shape, radius: float, regions: list, most: int = 4) -> list:
    """``regions`` with :func:`resolving_radius` searched for the ``most`` largest (by volume)."""
    order = sorted(range(len(regions)), key=lambda k: -regions[k].volume)[:most]
    return [replace(w, radius_to_resolve=resolving_radius(shape, radius, w)) if k in order else w
            for k, w in enumerate(regions)]
