"""Accuracy of a fill against its input surface, and the issue's acceptance figures.

:func:`accuracy` (in the manifest): particles per layer, packing fraction, centres outside,
deep holes, surface coverage, outer-layer distance to the surface, sphere crossing of the
surface, coordination histogram; :func:`acceptance` checks the figures of :data:`TARGETS`.
"""

from __future__ import annotations

import math

import numpy as np

from .. import geometry as G
from ..particles import ParticleModel, ball_measure
from .plan import LayerPlan

#: Acceptance figures of the issue (r = local particle radius).
TARGETS = dict(centres_outside=0, deep_hole=2.2, coverage_p99=0.75, outer_gap=0.25)


def accuracy(shape: G.Shape, model: ParticleModel, plan: LayerPlan, samples: int = 20000, seed: int = 7) -> dict:
    """Accuracy figures of a fill against its input surface (units of the shape, SI for fills).

    Parameters
    ----------
    shape : Shape
        The input surface.
    model : ParticleModel
        The fill, n particles: ``positions`` (n, 3), ``radii`` (n,), ``types`` (n,).
    plan : LayerPlan
        Its layers (the local radius of a point is its depth band's).
    samples : int
        Points on the surface (and about 4x as many inside) to measure with.
    seed : int
        Seed of the samples.

    Returns
    -------
    dict
        The figures below (JSON-ready), keyed as named.

    Notes
    -----
    r = local particle radius (the radius of the layer a point's depth falls in):

    * ``per_layer``: particle count per type; ``sphere_volume`` and ``packing_fraction``
      (sphere volumes over the shape's volume; area in 2D);
    * ``centres_outside``: centres at depth <= 0; ``max_crossing``: the largest (r - depth)/r,
      how far a sphere pokes out of the surface (0.0 touching, 1.0 centre on the surface);
    * ``deep_hole``: points sampled uniformly inside at depth > 2 r, distance to the nearest
      centre / r: max and 99th percentile (perfect fcc 1.41, one vacancy 2.0);
    * ``coverage``: points sampled uniformly on the surface, distance to the nearest
      particle's sphere / r_skin: 99th percentile, max, mean (touching spheres on a flat
      wall 0.53);
    * ``outer_gap``: for the outermost particles (nearest sphere of some surface sample),
      sphere-to-surface distance / skin diameter: max and 99th percentile;
    * for both: ``above_target`` (samples, particles) and ``worst``: where (``at``, shape
      units) the worst, at most 5, at least 4 skin radii apart;
    * ``coordination``: histogram of neighbours within 1.2 (r_i + r_j);
    * ``nearest_neighbour``: median distance to the nearest particle over r_i + r_j (= r0) of
      the outermost particles and of the rest: how squeezed the packing is (zero-pressure fcc
      of 12-6 at eta_c = 0.02: 0.978; relaxed random packings here 0.95-0.97; the sheet
      against the surface, packed close for the coverage: ~0.90).
    """
    d = shape.dimension
    x, r, t = model.positions, model.radii, model.types
    rskin = plan.radii[0]
    depth_c = shape.depth(x)
    vol = float(shape.volume)
    sv = float(ball_measure(r, d).sum())
    out = dict(n=len(x), per_layer={int(k): int(np.sum(t == k)) for k in np.unique(t)}, shape_volume=vol,
               sphere_volume=sv, packing_fraction=sv / vol if vol else float("nan"),
               centres_outside=int(np.sum(depth_c <= 0)),
               max_crossing=float(np.max((r - depth_c) / r)) if len(x) else float("nan"))
    tree = G.kd_tree(x[:, :d])
    # deep holes
    lo, hi = shape.bounds
    u = G.quasi_random(1 << int(math.ceil(math.log2(max(samples, 2) * 4))), d, seed=seed)
    p = np.zeros((len(u), 3))
    p[:, :d] = lo[:d] + u * (hi[:d] - lo[:d])
    dep = shape.depth(p)
    bands = np.array([0.0, *plan.depths])
    local_r = np.asarray(plan.radii)[np.clip(np.searchsorted(bands, dep, side="right") - 1, 0, plan.layers - 1)]
    deep = dep > 2 * local_r
    if deep.any():
        dist, _ = tree.query(p[deep][:, :d])
        hole = dist / local_r[deep]
        out["deep_hole"] = dict(max=float(hole.max()), p99=float(np.percentile(hole, 99)), samples=int(deep.sum()))
    else:
        out["deep_hole"] = dict(max=None, p99=None, samples=0, note="no point deeper than 2 r: nothing to judge")
    # surface coverage and the outer layer
    sp = G.surface_samples(shape, samples, seed=seed)
    k = min(8, len(x))
    dist, idx = tree.query(sp[:, :d], k=k)
    dist, idx = dist.reshape(len(sp), k), idx.reshape(len(sp), k)
    gap = dist - r[idx]
    j = gap.argmin(axis=1)
    cov = gap[np.arange(len(sp)), j] / rskin
    out["coverage"] = dict(p99=float(np.percentile(cov, 99)), max=float(cov.max()), mean=float(cov.mean()),
                           samples=len(sp), above_target=int(np.sum(cov > TARGETS["coverage_p99"])),
                           worst=worst_points(sp, cov, TARGETS["coverage_p99"], 4 * rskin))
    outer = np.unique(idx[np.arange(len(sp)), j])
    og = (depth_c[outer] - r[outer]) / (2 * rskin)
    out["outer_gap"] = dict(max=float(og.max()), p99=float(np.percentile(og, 99)), particles=int(len(outer)),
                            above_target=int(np.sum(og > TARGETS["outer_gap"])),
                            worst=worst_points(x[outer], og, TARGETS["outer_gap"], 4 * rskin))
    dd, ii = tree.query(x[:, :d], k=2)
    nn = dd[:, 1] / (r + r[ii[:, 1]])
    inner = np.ones(len(x), bool)
    inner[outer] = False
    out["nearest_neighbour"] = dict(outer=float(np.median(nn[outer])),
                                    inner=float(np.median(nn[inner])) if inner.any() else float("nan"))
    # coordination
    pairs = tree.query_pairs(1.2 * 2 * float(r.max()), output_type="ndarray")
    if len(pairs):
        dd = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
        pairs = pairs[dd < 1.2 * (r[pairs[:, 0]] + r[pairs[:, 1]])]
    z = np.bincount(pairs.ravel(), minlength=len(x)) if len(pairs) else np.zeros(len(x), int)
    hist = np.bincount(z)
    out["coordination"] = {int(i): int(c) for i, c in enumerate(hist) if c}
    out["mean_coordination"] = float(z.mean()) if len(z) else 0.0
    return out


def worst_points(points, values, target, apart, count=5) -> list[dict]:
    """Where a figure is missed: up to ``count`` points with the largest ``values`` above
    ``target``, ``apart`` from each other (one per defect, not five samples of the same one).

    Parameters
    ----------
    points : (n, 3) float
    values : (n,) float
    target, apart : float
    count : int

    Returns
    -------
    list of dict
        ``at`` (3 floats) and ``value``, worst first.
    """
    picked = []
    for i in np.argsort(-values)[:1000]:
        if values[i] <= target or len(picked) == count:
            break
        if all(np.linalg.norm(points[i] - points[k]) >= apart for k in picked):
            picked.append(i)
    return [dict(at=[float(v) for v in points[i]], value=float(values[i])) for i in picked]


def _where(figure: dict) -> str:
    w = figure.get("worst") or []
    return f" ({figure['above_target']} above; worst at {[round(v, 6) for v in w[0]['at']]})" if w else ""


def acceptance(acc: dict, surface: bool = True) -> list[str]:
    """The issue's figures a fill misses.

    Parameters
    ----------
    acc : dict
        :func:`accuracy`'s figures.
    surface : bool
        Judge the surface figures too (centres outside, coverage, outer layer): those of an
        object against the walls that held it.  A released 3D object's surface is judged by its
        shape figures instead (:func:`~ljworkflow.filling.release.released_shape`): a free
        surface is rough at the particle scale (a perfect crystal carved to a ball of ten radii
        has coverage p99 1.2-1.6 r), and its deep holes are judged alike.

    Returns
    -------
    list of str
        One sentence per figure beyond :data:`TARGETS`, with where the worst is; empty: all met.
    """
    bad = []
    if surface and acc["centres_outside"] > TARGETS["centres_outside"]:
        bad.append(f"{acc['centres_outside']} particle centres outside the surface")
    if acc["deep_hole"]["samples"] and acc["deep_hole"]["max"] > TARGETS["deep_hole"]:
        bad.append(f"deep hole {acc['deep_hole']['max']:.3f} r > {TARGETS['deep_hole']} r")
    if not surface:
        return bad
    if acc["coverage"]["p99"] > TARGETS["coverage_p99"]:
        bad.append(f"surface coverage p99 {acc['coverage']['p99']:.3f} r > {TARGETS['coverage_p99']} r"
                   + _where(acc["coverage"]))
    if acc["outer_gap"]["max"] > TARGETS["outer_gap"]:
        bad.append(f"outer layer {acc['outer_gap']['max']:.3f} skin diameters from the surface > {TARGETS['outer_gap']}"
                   + _where(acc["outer_gap"]))
    return bad
