"""The layer plan of a fill (paper §4): radii, virtual separations, and the estimate before filling.

A :class:`LayerPlan` puts a kernel of big particles inside and layers of smaller ones towards
the surface; layer ``k`` (type ``k + 1``; type 1 = skin) holds the centres whose depth lies in
``[b_k, b_k+1)``, ``b_0 = 0``.  The virtual separations at ``b_k`` are exact offsets for CSG
shapes (``region`` commands), iso-surfaces of the signed distance for meshes and polygons.
Default: radii double inwards, each layer two of its own particle diameters thick, so a user
gives only the skin radius and the number of layers.  :class:`Layer` is one layer of the plan
in reduced units, as the growth, the walls and the polish use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import geometry as G
from ..errors import InvalidInput

#: Fills estimated at this many particles or more run their final relaxation (and growth layers
#: this big their sweep minimisations) on every core.
PARALLEL_FROM = 20_000
#: LAMMPS memory per particle (positions, neighbour lists at ~55 neighbours, ghosts), measured
#: roughly from ``Per MPI rank memory`` of 30k-particle fills; Python side ~ the same again.
BYTES_PER_PARTICLE = 2000


@dataclass(frozen=True)
class LayerPlan:
    """Radii and separation depths of a multi-layer model, SI metres.

    Parameters
    ----------
    radii : (K,) tuple of float
        Layer 0 = skin (type 1, smallest) ... layer K-1 = kernel (type K), strictly increasing.
    depths : (K-1,) tuple of float
        Depths of the virtual separations b_1 < ... < b_{K-1}; each layer at least one of its
        particle diameters deep.
    dimension : int
        2 or 3.
    """

    radii: tuple
    depths: tuple = ()
    dimension: int = 3

    def __post_init__(self):
        r = tuple(float(x) for x in self.radii)
        d = tuple(float(x) for x in self.depths)
        if not r or any(not (math.isfinite(x) and x > 0) for x in r):
            raise InvalidInput("radii", self.radii, "one or more finite radii > 0 (m)")
        if any(b >= a for a, b in zip(r[1:], r)):
            raise InvalidInput("radii", r, "strictly increasing from the skin (layer 0) to the kernel")
        if len(d) != len(r) - 1:
            raise InvalidInput("depths", d, f"{len(r) - 1} separation depths for {len(r)} layers")
        b = (0.0, *d)
        for k in range(len(d)):
            if b[k + 1] - b[k] < 2 * r[k] * (1 - 1e-9):  # depths summed in floating point: a rounding short
                raise InvalidInput(f"layer {k} thickness", b[k + 1] - b[k],
                                   f"at least one particle diameter ({2 * r[k]:.4g} m)")
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "depths", d)

    @classmethod
    def default(cls, skin_radius: float, layers: int = 1, ratio: float = 2.0, thickness: float = 2.0,
                dimension: int = 3) -> "LayerPlan":
        """Radii ``skin_radius * ratio**k``; each layer ``thickness`` of its own diameters deep.

        Parameters
        ----------
        skin_radius : float
            Radius of the skin particles, m.
        layers : int
            Number of layers, kernel included, 1 to 6.
        ratio : float
            Radius ratio of neighbouring layers, > 1.
        thickness : float
            Depth of each layer but the kernel, in its own particle diameters, >= 1.
        dimension : int
            2 or 3.

        Returns
        -------
        LayerPlan
        """
        if int(layers) != layers or not 1 <= layers <= 6:
            raise InvalidInput("layers", layers, "an integer from 1 to 6")
        if not ratio > 1:
            raise InvalidInput("ratio", ratio, "> 1: radii grow towards the kernel")
        if not thickness >= 1:
            raise InvalidInput("thickness", thickness, ">= 1 particle diameter per layer")
        r = [float(skin_radius) * ratio**k for k in range(int(layers))]
        b = np.cumsum([thickness * 2 * x for x in r[:-1]])
        return cls(tuple(r), tuple(b), dimension)

    @property
    def layers(self) -> int:
        """Number of layers K."""
        return len(self.radii)

    def band(self, k: int) -> tuple[float, float]:
        """Depth interval ``(lo, hi)`` of layer ``k``'s centres' band, hi = inf for the kernel."""
        b = (0.0, *self.depths, math.inf)
        return b[k], b[k + 1]

    def fitted(self, max_depth: float) -> tuple["LayerPlan", list[str]]:
        """Drop inner layers the shape is too thin to hold (a centre needs depth >= lo + r).

        Parameters
        ----------
        max_depth : float
            The shape's largest depth, m.

        Returns
        -------
        plan : LayerPlan
            The layers kept (at least the skin).
        notes : list of str
            A warning if layers were dropped.
        """
        k = self.layers
        while k > 1 and self.band(k - 1)[0] + self.radii[k - 1] > max_depth:
            k -= 1
        notes = []
        if k < self.layers:
            notes.append(f"the shape is {2 * max_depth:.4g} m thick at most: kept {k} of {self.layers} layers")
        return LayerPlan(self.radii[:k], self.depths[: k - 1], self.dimension), notes

    def scaled(self, f: float) -> "LayerPlan":
        """The plan with every length times ``f`` (``1 / length scale``: reduced units)."""
        return LayerPlan(tuple(x * f for x in self.radii), tuple(x * f for x in self.depths), self.dimension)

    def to_dict(self) -> dict:
        """The manifest's ``plan``: radii, depths, dimension."""
        return dict(radii=list(self.radii), depths=list(self.depths), dimension=self.dimension)

    @classmethod
    def from_dict(cls, d: dict) -> "LayerPlan":
        """The plan of a manifest's ``plan`` (:meth:`to_dict`)."""
        return cls(tuple(d["radii"]), tuple(d["depths"]), d.get("dimension", 3))


def band_volumes(shape: G.Shape, plan: LayerPlan, m: int = 15) -> list[float]:
    """Volume (area in 2D) of each layer's depth band, by 2^m quasi-random points in the bounds.

    Parameters
    ----------
    shape : Shape
        The shape, SI metres.
    plan : LayerPlan
        Its layers.
    m : int
        log2 of the number of sample points.

    Returns
    -------
    volumes : (K,) list of float
        Layer 0 (skin) first, m^3 (m^2 in 2D).
    """
    lo, hi = shape.bounds
    d = shape.dimension
    u = G.quasi_random(1 << m, d, seed=3)
    p = np.zeros((len(u), 3))
    p[:, :d] = lo[:d] + u * (hi[:d] - lo[:d])
    depth = shape.depth(p)
    box = float(np.prod(hi[:d] - lo[:d]))
    return [float(np.mean((depth >= a) & (depth < b))) * box for a, b in (plan.band(k) for k in range(plan.layers))]


def cell_volume(spacing: float, dimension: int) -> float:
    """Volume per particle of fcc (area of the hexagonal packing in 2D) at nearest-neighbour ``spacing``."""
    return spacing**3 / math.sqrt(2) if dimension == 3 else math.sqrt(3) / 2 * spacing**2


def estimate(shape: G.Shape, plan: LayerPlan, spacing_over_r0: float = 0.978) -> dict:
    """Particles per layer (close packing at the equilibrium spacing) and memory, before filling.

    Parameters
    ----------
    shape : Shape
        The shape to fill, SI metres.
    plan : LayerPlan
        Its layers.
    spacing_over_r0 : float
        Equilibrium nearest-neighbour distance over the pair's r0 (the material's).

    Returns
    -------
    dict
        ``per_layer`` (K,) list of int, ``total`` int, ``memory_bytes`` int (BYTES_PER_PARTICLE
        each) and ``band_volumes`` (K,) list of float.
    """
    vols = band_volumes(shape, plan)
    counts = [int(round(v / cell_volume(2 * r * spacing_over_r0, plan.dimension))) for v, r in zip(vols, plan.radii)]
    total = sum(counts)
    return dict(per_layer=counts, total=total, memory_bytes=total * BYTES_PER_PARTICLE, band_volumes=vols)


def surface_measure(shape: G.Shape, dim: int) -> float:
    """Area (3D) or perimeter (2D) of ``shape``'s surface, or of the iso-surface of an offset of it.

    Parameters
    ----------
    shape : Shape
        A shape, or an ``G.Offset`` of one (its level set then from a sampled depth field).
    dim : int
        2 or 3.

    Returns
    -------
    float
        The measure, in the shape's units (squared in 3D); 0.0 if the level set is empty.
    """
    base, level = G.base_and_level(shape)
    if level == 0 and isinstance(base, G.Mesh):
        return base.area
    if level == 0 and isinstance(base, G.Polygon):
        return base.perimeter
    iso = G.DepthField(base, G.grid_spacing(base, max_points=2e5)).iso(level)
    if iso is None:
        return 0.0
    if dim == 3:
        return float(iso.area)
    return float(sum(np.linalg.norm(np.diff(c, axis=0), axis=1).sum() for c in iso))


@dataclass
class Layer:
    """Reduced-unit parameters of one layer while it grows (and while the polish works on it).

    Attributes
    ----------
    k : int
        Layer index, 0 = skin; its particle type is ``k + 1``.
    radius, mass, spacing : float
        Particle radius, mass, equilibrium nearest-neighbour distance of its own pair.
    band : (2,) tuple of float
        Depth interval [lo, hi) of its centres' layer (hi = inf for the kernel).
    epsilon, stiffness : float
        Its own pair's well depth and stiffness (second derivative at the minimum).
    deepest : float
        Deepest centre allowed: the inner layer's contact plane.
    cross : dict of int to float
        Inner type -> equilibrium spacing to it.
    reach : float
        Pair cutoff plus neighbour skin.
    wall_depth : float
        The input surface's well depth (skin layer): :func:`~ljworkflow.filling.walls.wall_depth`.
    inner : float
        The pair table's inner limit: LAMMPS stops on a pair closer.
    """

    k: int
    radius: float
    mass: float
    spacing: float
    band: tuple
    epsilon: float
    stiffness: float
    deepest: float = math.inf   # deepest centre: the inner layer's contact plane
    cross: dict = field(default_factory=dict)  # inner type -> equilibrium spacing to it
    reach: float = 0.0          # pair cutoff plus neighbour skin
    wall_depth: float = 0.0     # the input surface's well depth (skin layer): wall_depth
    inner: float = 0.0          # the pair table's inner limit: LAMMPS stops on a pair closer
