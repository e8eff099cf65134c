"""The boundaries of a fill: the input surface and the virtual separations between layers.

The input surface stands in for the material beyond it: its minimum, one particle radius from
it, is as deep as the bonds a particle of a close-packed surface misses (bulk minus surface
extraction energy of the layer's own pair, :func:`wall_depth`: 4.2 eps for 12-6 at eta_c = 0.02
in 3D, 2.2 eps in 2D), so a skin particle at the wall is bound as in the bulk and the skin has
no surface energy to lower by sinking particles below it.  A weaker wall (two bonds) let
crowded sheets sink particles (cube with holes 24 r: 2-11 outer particles 0.33-0.38 d deep) and
squeezed the packing under the sheet (median nearest neighbour 0.87-0.92 r0, vs 0.93-0.96 with
the missing bonds); a purely repulsive wall leaves the outer particles wherever the growth put
them.  Virtual separations only repel (zero force beyond one radius): an attractive one would
hold the inner layer in tension, which snaps into the outer layer once it is removed.

CSG shapes get ``fix wall/region`` (:func:`region_wall`).  Meshes and polygons get immobile
wall particles on the surface (``walls.data``, spacing WALL_SPACING r) whose lj/cut pair with
the layer's type sums to a smooth wall (its minimum and depth from :func:`wall_integral`);
wall-wall pairs are excluded from the neighbour lists (:func:`exclusions`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import quad
from scipy.optimize import minimize_scalar

from .. import geometry as G
from .. import lattice
from ..particles import ParticleModel
from ..potentials import sigma_at_minimum
from .plan import Layer, LayerPlan, surface_measure

#: Wall particles on mesh / polygon surfaces: spacing and lj/cut range (in sigma) of their pairs.
#: At 0.8 r spacing the corrugation of the summed wall is ~1e-4 of its depth.
WALL_SPACING = 0.8
WALL_CUT = 1.8


def region_wall(fix_id: str, group: str, region: str, lay: Layer, outer: bool) -> dict:
    """The ``fix wall/region`` of a layer against a CSG boundary (templates' ``region_walls``).

    Attractive lj126 (minimum at one radius) on the input surface, purely repulsive harmonic
    (zero beyond one radius) on a virtual separation, so an inner layer is not held in tension
    by it and stays put when it is removed.

    Parameters
    ----------
    fix_id, group, region : str
        LAMMPS ids of the fix, the group it acts on and the region.
    lay : Layer
        The layer (radius, wall_depth, stiffness), reduced units.
    outer : bool
        The input surface (else a virtual separation).

    Returns
    -------
    dict
        id, group, region, style, epsilon, sigma, cutoff.
    """
    if outer:
        sigma = sigma_at_minimum(lay.radius)
        return dict(id=fix_id, group=group, region=region, style="lj126", epsilon=lay.wall_depth,
                    sigma=sigma, cutoff=2.5 * sigma)
    return dict(id=fix_id, group=group, region=region, style="harmonic", epsilon=lay.stiffness / 2,
                sigma=lay.radius, cutoff=lay.radius)


def wall_depth(pair, packing: str) -> float:
    """The input surface's well depth for a layer of ``pair``.

    Parameters
    ----------
    pair : ljworkflow.targets.PairParams
        The layer's own pair, SI.
    packing : {"fcc", "hex"}
        Its packing.

    Returns
    -------
    float
        The binding a particle of a close-packed surface misses, unrelaxed
        (:func:`ljworkflow.lattice.extraction_energy` bulk minus surface), J.
    """
    return (lattice.extraction_energy(pair.potential, pair.rc, packing, "bulk")
            - lattice.extraction_energy(pair.potential, pair.rc, packing, "surface"))


def iso_points(field_, shape, level: float, spacing: float, dim: int) -> np.ndarray:
    """Wall points on the separation ``depth == level`` from the shared depth field.

    Parameters
    ----------
    field_ : DepthField
        The shape's sampled depth field.
    shape : Shape
        The shape (the points are projected onto its level set).
    level : float
        The separation's depth.
    spacing : float
        Distance between neighbouring points.
    dim : int
        2 or 3.

    Returns
    -------
    (n, 3) float
    """
    iso = field_.iso(level)
    if iso is None:
        return np.zeros((0, 3))
    if dim == 2:
        return G.project(shape, G.polyline_points(iso, spacing), level)
    return G.project(shape, G.subdivided_vertices(iso, spacing), level)


def wall_model(surfaces, first_type: int, box: np.ndarray, dim: int) -> ParticleModel:
    """The wall particles of ``surfaces`` as a particle model (type ``first_type + s`` for surface s).

    Parameters
    ----------
    surfaces : list of (n_s, 3) float
        Wall points per surface.
    first_type : int
        Type of the first surface's particles.
    box : (2, 3) float
        The simulation box.
    dim : int
        2 or 3.

    Returns
    -------
    ParticleModel
        Radius 0.05 and mass 1 each (immobile: only their pairs matter).
    """
    pts = [p for p in surfaces]
    types = np.concatenate([np.full(len(p), first_type + s) for s, p in enumerate(pts)]) if pts else np.zeros(0, int)
    x = G.finite_points(np.concatenate(pts) if pts else np.zeros((0, 3)), "wall particles (walls.data)")
    return ParticleModel(x, np.full(len(x), 0.05), types, np.ones(len(x)), box=box, dimension=dim, units="lj")


def wall_pairs(lays, surf_pts, shape, plan: LayerPlan, dim: int, ntypes: int) -> dict:
    """lj/cut coefficients between layer types and wall types: minimum one radius from the surface.

    Parameters
    ----------
    lays : list of Layer
        The layers, reduced units.
    surf_pts : list of (n_s, 3) float
        Wall points: the input surface, then each separation.
    shape : Shape
        The shape, reduced units.
    plan : LayerPlan
        Its layers, reduced units.
    dim : int
        2 or 3.
    ntypes : int
        Layer and wall types together.

    Returns
    -------
    dict
        ``file`` ("walls.data"), ``coeffs`` (list of dict i, j, epsilon[, sigma, rc]) and
        ``cutoff``, the longest wall pair's.
    """
    K = len(lays)
    coeffs = []
    cut = 0.0
    for s, pts in enumerate(surf_pts):
        w = K + 1 + s
        target = shape if s == 0 else G.Offset(shape, plan.depths[s - 1])
        measure = surface_measure(target, dim)
        rho = len(pts) / measure if measure > 0 else 0.0
        for k in range(K):
            lay = lays[k]
            if k == s and rho > 0:
                h_min, depth1 = wall_integral(dim, WALL_CUT)
                sigma = lay.radius / h_min
                eps = lay.wall_depth / (depth1 * rho * sigma ** (dim - 1))
                rc = WALL_CUT * sigma
                if s > 0:  # a separation only repels (WCA cut): no force beyond one radius
                    sigma = sigma_at_minimum(lay.radius)
                    rc = lay.radius
                cut = max(cut, rc)
                coeffs.append(dict(i=k + 1, j=w, epsilon=eps, sigma=sigma, rc=rc))
            else:
                coeffs.append(dict(i=k + 1, j=w, epsilon=0))
    # wall-wall pairs: no interaction, out of the lists, but a cutoff all the same: `neighbor multi`
    # bins each type by its own cutoff, and a zero one made 1e7 bins of 0.3 sigma (110 s of a 6 s run)
    for i in range(K + 1, ntypes + 1):
        for j in range(i, ntypes + 1):
            coeffs.append(dict(i=i, j=j, epsilon=0, sigma=1.0, rc=cut))
    return dict(file="walls.data", coeffs=coeffs, cutoff=cut)


def wall_integral(dim: int, cut: float) -> tuple[float, float]:
    """The wall a plane (3D) or line (2D) of LJ 12-6 points sums to.

    Parameters
    ----------
    dim : int
        2 (a line) or 3 (a plane).
    cut : float
        The pairs' cutoff, in sigma (cut and shifted there).

    Returns
    -------
    h_min : float
        Distance of the wall's minimum, in sigma.
    depth : float
        Its depth over eps rho sigma^(D-1) (rho: points per area, per length in 2D).
    """
    lj = lambda r: 4 * (r**-12 - r**-6) - 4 * (cut**-12 - cut**-6)  # noqa: E731

    def energy(h):
        if h >= cut:
            return 0.0
        if dim == 3:  # rings: dA = 2 pi r dr
            return 2 * math.pi * quad(lambda r: lj(r) * r, h, cut)[0]
        return 2 * quad(lambda u: lj(math.hypot(h, u)), 0, math.sqrt(cut**2 - h**2))[0]

    res = minimize_scalar(energy, bounds=(0.8, min(cut, 1.5)), method="bounded", options=dict(xatol=1e-10))
    return float(res.x), float(-res.fun)


def exclusions(K: int, nwall: int, active_layer: int, csg: bool) -> list[tuple[int, int]]:
    """Type pairs left out of the neighbour lists while layer ``active_layer`` grows.

    Parameters
    ----------
    K : int
        Layers.
    nwall : int
        Wall surfaces (types K + 1 ..): 0 for CSG shapes.
    active_layer : int
        The layer growing, 0 = skin.
    csg : bool
        A CSG shape (its walls are fixes, no types).

    Returns
    -------
    list of (int, int)
        (i, j), i <= j: all but the growing type with itself, the inner layers and its outer wall.
    """
    c = active_layer + 1
    keep = {(c, j) for j in range(c, K + 1)}  # itself and the inner layers it grows onto
    if not csg:
        keep.add((c, K + 1 + active_layer))  # its outer separation (the surface for the skin)
    n = K + nwall
    return [(i, j) for i in range(1, n + 1) for j in range(i, n + 1) if (i, j) not in keep]
