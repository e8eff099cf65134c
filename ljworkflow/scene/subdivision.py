"""Adaptive subdivision (paper §4.1.1, corrected): a big particle near the external world is
replaced by n smaller ones that conserve mass, momentum, kinetic energy and volume.

The rule.  A particle of radius R, mass M, velocity V becomes n children of radius
``R' = R / n**(1/D)`` (the paper prints ``R / nD``; volume conservation, ``n R'^D = R^D``, gives
the root), mass ``M / n`` and velocity V each, so ``sum m V = M V`` and ``sum m V^2 / 2 = M V^2 / 2``.
Children take the type of the next layer inwards-out (type t -> t - 1: types run from the skin,
type 1, to the kernel), so the pair tables stay valid; this needs ``n = (R_t / R_{t-1})^D`` to be
a whole number (layer ratio 2: n = 8 in 3D, 4 in 2D), else :func:`rule` refuses the material.
The skin (type 1) is never subdivided: repeated subdivision stops there.

Placement.  The n children form a compact cluster centred on the parent (:func:`cluster`), turned
and shrunk against the neighbours: of a fixed, seeded set of rotations and scales the one with the
smallest potential-energy change (the pair potentials the tables tabulate, shifted to zero at the
cutoff; LAMMPS's own energies agree to 1e-11) is kept.  No cluster of n touching children fits in
the parent's sphere, so the placed cluster always presses on the neighbours (measured: ~160 skin
pair energies per 3D event in a released block); a local relaxation (conjugate gradients on the
children and the parent's contact shell, velocities untouched, what touches a tool held) takes
three quarters of it away.  A parent whose relaxed cluster still puts a child closer than
``min_gap`` r0 to any particle, or a child or moved particle into the tool, has no room: the event
is undone, refused and reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from ..errors import InvalidInput
from ..particles import ParticleModel, ball_measure

#: r/r0 below which a child is said to have no room (the 12-6 pair is +1.7 eps there, 2.7 eps
#: above its minimum; the tables' inner limit, where LAMMPS stops, is 0.69 r0)
MIN_GAP = 0.85
#: cluster scales tried (child spacing / the child pair's r0)
SCALES = (1.0, 0.95, 0.9)
#: rotations tried per event (seeded: the same events give the same children)
ROTATIONS = 48
#: iterations of the local relaxation after each event
RELAX = 60
#: the relaxation moves the children and the particles within SHELL parent radii of the parent
SHELL = 2.6


@dataclass(frozen=True)
class Event:
    """One subdivision: ``parent`` (id) of ``parent_type`` replaced by ``children`` (ids) of
    ``child_type``; ``energy_jump``: the potential-energy change it causes (model units);
    ``gap``: the smallest child-neighbour distance over that pair's r0."""

    parent: int
    parent_type: int
    children: tuple
    child_type: int
    energy_jump: float
    gap: float
    energy_jump_placed: float


@dataclass(frozen=True)
class Refusal:
    """A particle asked to subdivide that was not: ``reason`` is ``"smallest type"`` (the skin
    layer has no smaller type) or ``"no room"`` (``gap``: the best cluster's smallest r/r0)."""

    parent: int
    parent_type: int
    reason: str
    gap: float = math.nan


@dataclass(frozen=True)
class Subdivision:
    """The result of :func:`subdivide`: the new ``model`` (children appended, parents removed),
    its ``events`` and ``refused`` parents, and ``conservation``: the relative errors of total
    mass, linear momentum (``|dP| / sum m |v|``), kinetic energy and the sum of sphere volumes
    (2D: disc areas)."""

    model: ParticleModel
    events: tuple
    refused: tuple
    conservation: dict


def rule(material, parent_type: int) -> tuple[int, int] | None:
    """The child type and count of a particle of ``parent_type``.

    Parameters
    ----------
    material : Material
        Its layer radii (type 1 the skin) and dimension.
    parent_type : int

    Returns
    -------
    (child_type, n) or None
        None for the skin (type 1): the smallest type is not subdivided.

    Raises
    ------
    InvalidInput
        ``(R / R')^D`` of the two layers is not a whole number: volume and the children's tabulated
        radius cannot both hold (make the fill with a layer ratio r whose r^D is whole, e.g. 2).
    """
    if not 1 <= parent_type <= material.ntypes:
        raise InvalidInput("parent type", parent_type, f"types run from 1 to {material.ntypes}")
    if parent_type == 1:
        return None
    D = material.dimension
    n_real = (material.radii[parent_type - 1] / material.radii[parent_type - 2]) ** D
    n = round(n_real)
    if n < 2 or abs(n_real - n) > 1e-6 * n:
        raise InvalidInput(f"layer radii of types {parent_type - 1} and {parent_type}",
                           (material.radii[parent_type - 2], material.radii[parent_type - 1]),
                           f"subdivision needs (R/R')^D whole: it is {n_real:.6g}; fill with a layer ratio r "
                           "whose r^D is a whole number (ratio 2: 8 children in 3D, 4 in 2D)")
    return parent_type - 1, n


def cluster(n: int, dimension: int, packing: str = "cubic") -> np.ndarray:
    """Offsets of n touching children, unit spacing, centroid at 0.

    Parameters
    ----------
    n : int
        k^D for a whole k (``cubic``: the k x k (x k) grid); ``packing="close"`` with n = 8 (3D: the
        bicapped octahedron, a piece of fcc) or n = 4 (2D: the rhombus of two triangles, hexagonal).
    dimension : 2 or 3
    packing : {"cubic", "close"}

    Returns
    -------
    (n, 3) float
        z = 0 in 2D.  Cubic and close clusters of 8 (4) have the same second moment, 0.75 (0.5);
        the cubic one's farthest child is nearer the centre, 0.87 vs 1.22 (0.71 vs 0.87) spacings.
    """
    if packing == "close" and (n, dimension) == (8, 3):
        s = 1 / math.sqrt(2)
        octa = np.array([[s, 0, 0], [-s, 0, 0], [0, s, 0], [0, -s, 0], [0, 0, s], [0, 0, -s]])
        cap = math.sqrt(1.5) / math.sqrt(3)  # caps over two opposite faces, 1.22 from the centre
        return np.vstack([octa, [[cap, cap, cap], [-cap, -cap, -cap]]])
    if packing == "close" and (n, dimension) == (4, 2):
        h = math.sqrt(3) / 2
        return np.array([[0.5, 0, 0], [-0.5, 0, 0], [0, h, 0], [0, -h, 0]])
    k = round(n ** (1 / dimension))
    if packing not in ("cubic", "close") or k**dimension != n:
        raise InvalidInput("cluster", (n, dimension, packing), "cubic: n = k^D children; close: n = 8 (3D) or 4 (2D)")
    g = np.arange(k) - (k - 1) / 2
    axes = np.meshgrid(*([g] * dimension), indexing="ij")
    pts = np.stack([a.ravel() for a in axes], axis=1)
    return np.hstack([pts, np.zeros((n, 3 - dimension))])


def _rotations(dimension: int, count: int, seed: int) -> np.ndarray:
    """(count, 3, 3) rotation matrices, the identity first (2D: about z, evenly spaced)."""
    if dimension == 2:
        a = np.linspace(0, math.pi / 2, count, endpoint=False)  # the square's symmetry
        c, s = np.cos(a), np.sin(a)
        R = np.zeros((count, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1
        return R
    return np.concatenate([np.eye(3)[None], Rotation.random(count - 1, random_state=seed).as_matrix()])


class _Pairs:
    """Pair energies by type, shifted to zero at the cutoff as the tables are; +inf inside 0.5 r0."""

    def __init__(self, material, units: str):
        pairs = material.reduced_pairs if units == "lj" else material.pairs
        K = material.ntypes
        self.r0 = np.zeros((K + 1, K + 1))
        self.rc = np.zeros((K + 1, K + 1))
        self.pot = {}
        for i, j, p in pairs:
            pot = p.potential
            for a, b in ((i, j), (j, i)):
                self.r0[a, b], self.rc[a, b] = pot.r0, p.rc
                self.pot[a, b] = (pot, float(pot.energy(p.rc)))
        self.reach = float(self.rc.max())

    def energy(self, r: np.ndarray, ti: int, tj: np.ndarray) -> np.ndarray:
        """Energy of pairs at distances ``r`` (..., m) between type ``ti`` and types ``tj`` (m,)."""
        out = np.zeros(r.shape)
        for t in np.unique(tj):
            pot, shift = self.pot[ti, t]
            sel = np.broadcast_to(tj == t, r.shape)
            rr = r[sel]
            e = np.where(rr < self.rc[ti, t], pot.energy(np.maximum(rr, 1e-300)) - shift, 0.0)
            out[sel] = np.where(rr < 0.5 * self.r0[ti, t], np.inf, e)
        return out


def _totals(model: ParticleModel) -> dict:
    m, v = model.masses, model.velocities
    return {"mass": m.sum(), "momentum": (m[:, None] * v).sum(axis=0),
            "momentum_scale": (m * np.linalg.norm(v, axis=1)).sum(),
            "kinetic_energy": 0.5 * (m * (v * v).sum(axis=1)).sum(),
            "volume": ball_measure(model.radii, model.dimension).sum()}


def conservation(before: ParticleModel, after: ParticleModel) -> dict:
    """Relative errors of total mass, momentum, kinetic energy and volume between two models.

    Parameters
    ----------
    before, after : ParticleModel

    Returns
    -------
    dict
        ``mass``, ``momentum`` (``|P' - P| / sum m |v|``, so a body at rest is judged on the
        momenta it holds, not on ~0), ``kinetic_energy``, ``volume``: floats (0 where both are 0).
    """
    a, b = _totals(before), _totals(after)
    rel = lambda d, s: float(d / s) if s else float(d)  # noqa: E731 - at rest: the absolute error
    return {"mass": rel(abs(b["mass"] - a["mass"]), a["mass"]),
            "momentum": rel(np.linalg.norm(b["momentum"] - a["momentum"]), a["momentum_scale"]),
            "kinetic_energy": rel(abs(b["kinetic_energy"] - a["kinetic_energy"]), a["kinetic_energy"]),
            "volume": rel(abs(b["volume"] - a["volume"]), a["volume"])}


def _pair_list(tree: cKDTree, pos: np.ndarray, typ, alive: np.ndarray, members: np.ndarray, pairs: _Pairs,
               margin: float = 1.0):
    """(i, j) index pairs with i in ``members`` and j any living particle within ``margin`` times
    their pair's cutoff, each pair once."""
    nb = tree.query_ball_point(pos[members], margin * pairs.reach)
    i = np.repeat(members, [len(x) for x in nb])
    j = np.fromiter((x for row in nb for x in row), np.int64, len(i))
    inside = np.zeros(len(pos), bool)
    inside[members] = True
    keep = alive[j] & (i != j) & ((i < j) | ~inside[j])
    i, j = i[keep], j[keep]
    keep = np.linalg.norm(pos[i] - pos[j], axis=1) < margin * pairs.rc[typ[i], typ[j]]
    return i[keep], j[keep]


def _groups(pairs: _Pairs, typ, i, j):
    """The pairs (i, j) split by type pair: [(index array, potential, shift, cutoff), ...]."""
    key = typ[i] * (len(pairs.r0) + 1) + typ[j]
    out = []
    for kv in np.unique(key):
        sel = np.flatnonzero(key == kv)
        a, b = int(typ[i[sel[0]]]), int(typ[j[sel[0]]])
        out.append((sel, *pairs.pot[a, b], pairs.rc[a, b]))
    return out


def _energy(pairs: _Pairs, pos, typ, i, j, grad: bool = False, groups=None):
    """Total energy of the pairs (i, j); with ``grad`` also dE/dx (len(pos), 3)."""
    d = pos[i] - pos[j]
    r = np.linalg.norm(d, axis=1)
    e = 0.0
    g = np.zeros_like(pos) if grad else None
    for sel, pot, shift, rc in groups if groups is not None else _groups(pairs, typ, i, j):
        sel = sel[r[sel] < rc]
        e += float((pot.energy(r[sel]) - shift).sum())
        if grad:
            f = -(pot.force(r[sel]) / r[sel])[:, None] * d[sel]  # dE/dx_i = -F (x_i - x_j) / r
            g[:, 0] += np.bincount(i[sel], f[:, 0], len(pos)) - np.bincount(j[sel], f[:, 0], len(pos))
            g[:, 1] += np.bincount(i[sel], f[:, 1], len(pos)) - np.bincount(j[sel], f[:, 1], len(pos))
            g[:, 2] += np.bincount(i[sel], f[:, 2], len(pos)) - np.bincount(j[sel], f[:, 2], len(pos))
    return (e, g) if grad else e


def _relax(pairs: _Pairs, pos, typ, alive, mobile, iterations: int):
    """Minimise the energy over the positions of ``mobile`` (the rest held): L-BFGS, ``iterations`` at most.

    Works on the particles within 1.2 cutoffs of the mobile ones (the margin: the pair list is
    not rebuilt while they move)."""
    idx = np.flatnonzero(alive)
    nb = cKDTree(pos[idx]).query_ball_point(pos[mobile], 1.2 * pairs.reach)
    near = np.unique(np.concatenate([idx[np.asarray(x, dtype=np.int64)] for x in nb] + [mobile]))
    lpos, ltyp = pos[near], typ[near]
    lmob = np.searchsorted(near, mobile)
    i, j = _pair_list(cKDTree(lpos), lpos, ltyp, np.ones(len(near), bool), lmob, pairs, 1.2)
    groups = _groups(pairs, ltyp, i, j)

    def fun(x):
        lpos[lmob] = x.reshape(-1, 3)
        e, g = _energy(pairs, lpos, ltyp, i, j, grad=True, groups=groups)
        return e, g[lmob].ravel()

    res = minimize(fun, lpos[lmob].ravel(), jac=True, method="CG", options={"maxiter": iterations})
    pos[mobile] = res.x.reshape(-1, 3)


def subdivide(model: ParticleModel, parents, material, *, tool=None, min_gap: float = MIN_GAP,
              packing: str = "cubic", rotations: int = ROTATIONS, scales=SCALES, relax: int = RELAX,
              seed: int = 0) -> Subdivision:
    """Subdivide the particles ``parents`` of ``model`` (paper §4.1.1, corrected rule, see the module).

    Parameters
    ----------
    model : ParticleModel
        SI or reduced (``units``); the material's pairs are taken in the same units.
    parents : (k,) int
        Atom ids to subdivide; done in increasing id order, each against the neighbours left by
        the ones before (children of an earlier event included).
    material : Material
        Layer radii, pairs, dimension.
    tool : callable, optional
        ``tool(points (p, 3)) -> (p,) float``: signed distance to the tool's surface (negative
        inside), model units.  A cluster with a child centre nearer than its radius is refused.
    min_gap : float
        A child still nearer than ``min_gap`` times the pair's r0 to any particle after the local
        relaxation: no room (the event is undone and reported).
    packing : {"cubic", "close"}
        The cluster (:func:`cluster`).
    rotations : int
        Orientations tried per event; ``scales``: cluster spacings tried, in units of the child pair's r0.
    relax : int
        Iterations of the local relaxation (children and the particles within one cutoff of the
        parent move, velocities untouched; 0: none).
    seed : int
        Seed of the orientations (deterministic children).

    Returns
    -------
    Subdivision
        Child ids are ``max(model.ids) + 1, + 2, ...`` in event order; neighbours the relaxation
        moved have new positions.

    Raises
    ------
    InvalidInput
        An id not in the model, or layer radii the rule refuses (:func:`rule`).
    """
    parents = np.unique(np.asarray(parents, dtype=np.int64))
    index = {int(i): k for k, i in enumerate(model.ids)}
    missing = [int(p) for p in parents if int(p) not in index]
    if missing:
        raise InvalidInput("parent ids", missing[:5], "ids of particles in the model")
    D = model.dimension
    L = material.scales.length if model.units == "lj" else 1.0
    radii_by_type = np.array([0.0, *material.radii]) / L
    pairs = _Pairs(material, model.units)
    Rm = _rotations(D, rotations, seed)
    # working arrays: the model's particles, then the children as they come
    pos, typ = model.positions.copy(), model.types.copy()
    rad, mass, vel, ids = model.radii.copy(), model.masses.copy(), model.velocities.copy(), model.ids.copy()
    alive = np.ones(len(model), bool)
    events, refused = [], []
    next_id = int(model.ids.max()) + 1 if len(model) else 1
    for pid in parents:
        k = index[int(pid)]
        t = int(typ[k])
        r = rule(material, t)
        if r is None:
            refused.append(Refusal(int(pid), t, "smallest type"))
            continue
        ct, n = r
        base = cluster(n, D, packing)
        spacing = pairs.r0[ct, ct]
        tree = cKDTree(pos)
        # the parent's contact shell: what the children push, and what the relaxation moves
        shell = np.array([j for j in tree.query_ball_point(pos[k], SHELL * rad[k]) if alive[j] and j != k], np.int64)
        i0, j0 = _pair_list(tree, pos, typ, alive, np.concatenate([[k], shell]), pairs)
        e_before = _energy(pairs, pos, typ, i0, j0)
        around = np.array([j for j in tree.query_ball_point(pos[k], pairs.reach) if alive[j] and j != k], np.int64)
        npos, ntyp = pos[around], typ[around]
        # candidates: (C, n, 3) child positions over rotations x scales, scored by their pair energy
        cand = np.concatenate([pos[k] + spacing * s * np.einsum("rij,nj->rni", Rm, base) for s in scales])
        d = np.linalg.norm(cand[:, :, None, :] - npos[None, None], axis=-1)  # (C, n, m)
        dc = np.linalg.norm(cand[:, :, None] - cand[:, None], axis=-1)
        iu = np.triu_indices(n, 1)
        e = pairs.energy(d, ct, ntyp).sum(axis=(1, 2)) + pairs.energy(dc[:, iu[0], iu[1]], ct,
                                                                     np.full(len(iu[0]), ct)).sum(axis=1)
        if tool is not None:
            inside = (np.asarray(tool(cand.reshape(-1, 3))).reshape(len(cand), n) < radii_by_type[ct]).any(axis=1)
            e = np.where(inside, np.inf, e)
        best = int(np.argmin(e))
        if not np.isfinite(e[best]):
            refused.append(Refusal(int(pid), t, "no room"))
            continue
        kids = np.arange(len(pos), len(pos) + n)
        saved = pos[shell].copy()
        pos = np.vstack([pos, cand[best]])
        typ = np.concatenate([typ, np.full(n, ct)])
        alive = np.concatenate([alive, np.ones(n, bool)])
        alive[k] = False
        held = shell
        if tool is not None:  # what the tool touches stays (the relaxation does not see the tool)
            shell = shell[np.asarray(tool(pos[shell])) > 2 * rad[shell]]
        mobile = np.concatenate([kids, shell])
        if relax:
            _relax(pairs, pos, typ, alive, mobile, relax)
        tree = cKDTree(pos)
        # the energy over what the event touched: children and the whole contact shell (as before)
        i1, j1 = _pair_list(tree, pos, typ, alive, np.concatenate([kids, held]), pairs)
        rr = np.linalg.norm(pos[i1] - pos[j1], axis=1) / pairs.r0[typ[i1], typ[j1]]
        touch = np.isin(i1, kids) | np.isin(j1, kids)
        gap = float(rr[touch].min()) if touch.any() else math.inf
        inside = tool is not None and bool((np.asarray(tool(pos[mobile])) < np.concatenate(
            [np.full(n, radii_by_type[ct]), rad[shell]])).any())
        if gap < min_gap or inside:  # undo: the parent stays
            pos, typ, alive = pos[:-n], typ[:-n], alive[:-n]
            pos[held], alive[k] = saved, True
            refused.append(Refusal(int(pid), t, "no room", gap))
            continue
        e_after = _energy(pairs, pos, typ, i1, j1)
        new_ids = np.arange(next_id, next_id + n)
        next_id += n
        # the corrected rule exactly (not the tabulated layer radius): volume holds to rounding
        rad = np.concatenate([rad, np.full(n, rad[k] / n ** (1 / D))])
        mass = np.concatenate([mass, np.full(n, mass[k] / n)])
        vel = np.vstack([vel, np.repeat(vel[k][None], n, axis=0)])
        ids = np.concatenate([ids, new_ids])
        e_parent = pairs.energy(np.linalg.norm(npos - pos[k], axis=1), t, ntyp).sum()
        events.append(Event(int(pid), t, tuple(int(x) for x in new_ids), ct, float(e_after - e_before), gap,
                            float(e[best] - e_parent)))
    out = replace(model, positions=pos[alive], radii=rad[alive], types=typ[alive], masses=mass[alive],
                  ids=ids[alive], velocities=vel[alive]) if events else model
    return Subdivision(out, tuple(events), tuple(refused), conservation(model, out))


def near_tool(model: ParticleModel, tool, distance: float) -> np.ndarray:
    """Ids of the particles whose surface is within ``distance`` of the tool.

    Parameters
    ----------
    model : ParticleModel
    tool : callable
        Signed distance to the tool's surface, ``(p, 3) -> (p,)``, model units.
    distance : float
        The stated distance, model units (e.g. one skin diameter).

    Returns
    -------
    (k,) int
        Sorted ids, skin particles included (:func:`subdivide` refuses and reports them).
    """
    gap = np.asarray(tool(model.positions)) - model.radii
    return np.sort(model.ids[gap < distance])
