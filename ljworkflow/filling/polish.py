"""The skin's polish after the final relaxation: sunk skin particles raised or removed, voids
filled, each change relaxed where it is (a sub-system in LAMMPS), then in.lmp again."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .. import geometry as G
from .._runtime import cores
from ..engine import Simulation, render
from ..particles import ParticleModel, read_data, write_data
from ..rundir import atomic_write_text
from .accuracy import TARGETS
from .candidates import BAND_MARGIN, DIRECTIONS, MIN_GAP, SWEEP_MOVED, candidates, clear, clear_around, moved
from .grow import ACTIVE_RANGE, SWEEP_ETOL, SWEEP_ITERATIONS

POLISH_STATE, POLISH_WALLS = ".ljw_polish.data", ".ljw_polish_walls.data"  # the polish's sub-system (relaxed_near)
#: The skin's polish after the final relaxation (polish): passes at most (each relaxes its
#: changes where they are), and the room a raised particle needs (fraction of the spacing) from every other.
#: Sphere of 52 r, growth: one particle 1.63 r deep under a sheet hole failed the outer-layer
#: figure (0.315 d); raised, its nearest are 0.945 a away.  Where the sheet is crowded (sharp
#: edges) a raised particle pushes another down; if in.lmp's rerun ends with more defects than
#: before the polish, that state comes back.  Five passes: on the scan-like mesh at 20k
#: (lattice) the sunk went 27, 5, 5, 2, 1, 0 (one raised again goes), where three left 2 at
#: 0.27 d.  A pass ends the polish as soon as it finds nothing.
POLISH_PASSES = 5
#: Rounds of the polish: its passes, then in.lmp again, whose relaxation of the whole object
#: sinks some raised particles back (scan-like mesh at 100k, lattice: 84 sunk -> 0 in three
#: passes, 7 after in.lmp's 12 iterations); the next round removes them (raised again).
POLISH_ROUNDS = 3
POLISH_ROOM = 0.85
#: Random points on the surface where the polish looks for sunk particles: per skin particle
#: of the surface (at least POLISH_MIN_SAMPLES), far denser than the accuracy figure's 10-20k.
#: A sunk particle is outermost only under its small sheet window: on the scan-like mesh at 16 r
#: one 1.68 r deep was the nearest of 4 in 200,000 samples; the polish's 20,000 missed it and the
#: figure's 10,000 caught it (outer layer 0.339 d).
POLISH_SAMPLES = 128
POLISH_MIN_SAMPLES = 200_000
#: ... and counts as outermost a particle within this many radii of a sample's nearest (of its
#: POLISH_NEAREST nearest).  Under a window of the sheet two particles can lie almost equally far
#: from the surface: on the scan-like mesh at 100k one 1.70 r deep was nearer than its neighbour
#: by 0.0006 r to one of the figure's 10,000 samples, and nearest to none of 3M random ones.
#: Within 0.1 r of the nearest a sample finds ~4 per such sliver.
POLISH_MARGIN = 0.1
POLISH_NEAREST = 3


def polish(rd, setup, walls, shape, depth, lays, dim, ntypes, surface, rng, final_relaxation, in_lammps, cutoffs):
    """The skin's polish after in.lmp: sunk skin particles raised or removed (:func:`sunk_skin`),
    voids filled (:func:`find_voids`), each change relaxed where it is; then in.lmp again from the
    polished grown.data, so that in.lmp alone still turns grown.data into object.data.

    The changes relax in-process, in a sub-system (:func:`relaxed_near`): the atoms within
    ACTIVE_RANGE spacings of a change move to a local minimum (the sweeps' CG), the others
    within their interaction range hold, and pairs of two still atoms are out of the lists, so
    the energy tolerance is one of the energy near the changes.  in.lmp's is one of the whole
    object's: rerun for a few changes at 100k particles it stopped after 1-3 iterations with the
    new particles where they were put (a growth fill of the scan-like mesh: 6 passes, never
    clean).  Each round: at most POLISH_PASSES passes, until one finds nothing, then in.lmp;
    POLISH_ROUNDS rounds at most, while in.lmp's result has sunk particles.  The state before
    the polish comes back if the last rerun leaves more defects than it had (a crowded sheet,
    where a raised particle pushes another down).

    Parameters
    ----------
    rd : RunDirectory
        The fill's, with grown.data, in.lmp and object.data.
    setup : callable
        ``setup(grown, walls file)``: fill_relax.lmp.j2 in polish mode.
    walls : ParticleModel or None
        The input surface's wall particles (reduced units), None for CSG.
    shape, depth : Shape
        The input surface (reduced units); what the void search takes depths of.
    lays : list of Layer
        The layers.
    dim, ntypes : int
        Dimension; layer and wall types together.
    surface : SurfaceSamples
        Where the sunk search looks (:func:`polish_samples`).
    rng : numpy.random.Generator
        The void search's draws.
    final_relaxation : callable
        Runs in.lmp.
    in_lammps : Stopwatch
        Times the LAMMPS calls (the searches are Python).
    cutoffs : (2,) tuple of float
        The pairs' and the wall pairs' longest.

    Returns
    -------
    polished : dict
        The manifest's ``rounds.polished``: particles raised, removed, created in voids; in.lmp
        reruns; sunk particles and voids the last of them left.
    model : ParticleModel
        object.data's model as read, reduced units.
    """
    spacings, radii, masses = (np.array([getattr(lay, a) for lay in lays]) for a in ("spacing", "radius", "mass"))
    raised_ids = np.zeros(0, np.int64)  # ids of the particles raised so far
    removed = np.zeros((0, 3)), np.zeros(0, np.int64)  # sites and types of the particles removed so far
    searched = None  # (ids, positions) at the last void search

    def defects(ids, x, types):
        """(sunk, voids found, (indices of the sunk that rise, where to, indices of those that go, voids,
        their types))."""
        nonlocal searched
        sunk, up, raised, gone = sunk_skin(shape, x, types == 1, lays[0].radius, lays[0].spacing, surface, ids)
        # one raised before and sunk again sits in a site the relaxation keeps, room above it or
        # not (the scan-like mesh at 20k: one particle raised in each of 6 passes, 0.28 d each time): it goes
        again = np.isin(ids[up], raised_ids)
        up, raised, gone = up[~again], raised[~again], np.concatenate([gone, up[again]])
        y = x.copy()
        y[up] = raised
        # voids around the raised particles; those going, and those gone before, still block their
        # sites (the ring around them covers the surface there).  After the first search, only
        # around the particles new or moved since (SWEEP_MOVED): 48 around each of 112k took 5 s
        around = moved(searched, ids, y, SWEEP_MOVED * spacings[types - 1])
        searched = (ids, y)
        voids, void_types = find_voids(depth, np.concatenate([y, removed[0]]), np.concatenate([types, removed[1]]),
                                   lays, dim, rng, np.concatenate([around, np.zeros(len(removed[1]), bool)]))
        return sunk, len(voids), (up, raised, gone, voids, np.asarray(void_types, int))

    def relaxed_object():  # in id order (read_data's), velocities zero after the minimisation
        return read_data(rd.file("object.data"), velocities=False, dimension=dim)

    relaxed = first = relaxed_object()
    sunk, nvoids, change = defects(relaxed.ids, relaxed.positions, relaxed.types)
    if sunk + nvoids == 0:
        return dict(raised=0, removed=0, voids_filled=0, reruns=0, sunk_left=0, voids_left=0), relaxed
    before = (sunk, nvoids), {name: rd.file(name).read_text() for name in ("grown.data", "object.data", "log.lammps")}
    polished = np.zeros(3, int)
    reruns = 0
    near = sub_system(rd, setup, walls, lays, ntypes, cutoffs, in_lammps)
    with Simulation(rd.path, log="log.polish.lammps") as sim:
        for _ in range(POLISH_ROUNDS):
            model = relaxed  # object atoms, id order
            for _ in range(POLISH_PASSES):
                up, raised, gone, voids, void_types = change
                x = model.positions.copy()
                x[up] = raised
                polished += (len(up), len(gone), len(voids))
                raised_ids = np.union1d(raised_ids, model.ids[up])
                at_gone = model.positions[gone]
                sites = np.concatenate([raised, at_gone, voids])  # the atoms near them move
                removed = np.concatenate([removed[0], at_gone]), np.concatenate([removed[1], model.types[gone]])
                keep = np.setdiff1d(np.arange(len(model)), gone)
                start = int(model.ids.max()) + 1 if len(model) else 1
                model = ParticleModel(np.concatenate([x[keep], voids]),
                                      np.concatenate([model.radii[keep], radii[void_types - 1]]),
                                      np.concatenate([model.types[keep], void_types]),
                                      np.concatenate([model.masses[keep], masses[void_types - 1]]),
                                      ids=np.concatenate([model.ids[keep], start + np.arange(len(voids))]),
                                      box=model.box, dimension=dim, units="lj")
                model = relaxed_near(sim, model, sites, **near)
                sunk, nvoids, change = defects(model.ids, model.positions, model.types)
                if sunk + nvoids == 0:
                    break
            write_data(model, rd.file("grown.data"), ntypes=ntypes,
                       title="ljworkflow fill: layers as grown and relaxed, sunk skin particles raised or removed, "
                             "voids filled and relaxed around, before the final relaxation")
            final_relaxation()
            reruns += 1
            relaxed = relaxed_object()
            sunk, nvoids, change = defects(relaxed.ids, relaxed.positions, relaxed.types)
            # another round for sunk particles only: a void search samples at random around the
            # particles that moved, and after each rerun it found a few vacancies of the growth's
            # random packing (within the deep-hole figure: 2.0 r) that had been there all along
            # (scan-like mesh at 100k, growth: 21 voids, then 7, 7 and 1 after the reruns)
            if sunk == 0:
                break
    if sunk + nvoids > sum(before[0]):
        for name, text in before[1].items():
            atomic_write_text(rd.file(name), text)
        polished[:], (sunk, nvoids), relaxed = 0, before[0], first
    return dict(raised=int(polished[0]), removed=int(polished[1]), voids_filled=int(polished[2]), reruns=reruns,
                sunk_left=int(sunk), voids_left=int(nvoids)), relaxed


def sub_system(rd, setup, walls, lays, ntypes, cutoffs, in_lammps) -> dict:
    """The keywords of :func:`relaxed_near` for a fill (:func:`polish`'s arguments): the atoms
    within ACTIVE_RANGE spacings of a change move, and the halo reaches a cutoff and one spacing
    (the way a mobile atom may travel) beyond them.

    Parameters
    ----------
    rd, setup, walls, lays, ntypes, cutoffs, in_lammps
        As :func:`polish`'s.

    Returns
    -------
    dict
        The keyword arguments of :func:`relaxed_near` but ``sim``, ``model`` and ``sites``.
    """
    spacing = max(lay.spacing for lay in lays)
    reach = ACTIVE_RANGE * spacing
    return dict(rd=rd, setup=setup, walls=walls, nobject=len(lays), ntypes=ntypes, reach=reach,
                halo=(reach + cutoffs[0] + spacing, reach + cutoffs[1] + spacing), regroup=render("fill_mobile.lmp.j2"),
                minimise=render("fill_minimise.lmp.j2", dmax=0.1 * min(lay.radius for lay in lays), etol=SWEEP_ETOL,
                                iterations=SWEEP_ITERATIONS), in_lammps=in_lammps)


def relaxed_near(sim, model, sites, *, rd, setup, walls, nobject, ntypes, reach, halo, regroup, minimise,
                 in_lammps):
    """``model`` (reduced units, id order) with its atoms within ``reach`` of ``sites`` moved to a
    local minimum (fill_minimise.lmp.j2), the rest where it was.

    LAMMPS holds only a sub-system (POLISH_STATE, POLISH_WALLS): those atoms, and the atoms and
    wall particles within ``halo`` (object, walls) of the sites, still: reach, the cutoff and a
    spacing the mobile ones may travel.  Still-still pairs are out of the lists, so its energy,
    forces and minimum are the whole object's; a minimisation over the whole scan-like mesh at
    100k (231k atoms with the walls) took 5 s for 60 iterations, most of it neighbour builds over
    atoms that never move.

    Parameters
    ----------
    sim : ljworkflow.engine.Simulation
        Cleared and set up anew.
    model : ParticleModel
        The object, n atoms, reduced units, id order.
    sites : (m, 3) float
        The changes.
    rd, setup, walls, nobject, ntypes, reach, halo, regroup, minimise, in_lammps
        From :func:`sub_system`; ``halo`` (2,): for the object's atoms and the walls.

    Returns
    -------
    ParticleModel
        ``model`` with the new positions (n, 3).
    """
    tree = G.kd_tree(sites)
    d = tree.query(model.positions, distance_upper_bound=halo[0], workers=cores())[0]
    sub = model.select(np.isfinite(d))
    write_data(sub, rd.file(POLISH_STATE), ntypes=ntypes,
               title="ljworkflow fill: the polish's sub-system", scratch=True)
    if walls is not None:
        w = walls.select(np.isfinite(tree.query(walls.positions, distance_upper_bound=halo[1], workers=cores())[0]))
        write_data(w, rd.file(POLISH_WALLS), ntypes=ntypes,
                   title="ljworkflow fill: the polish's wall particles", scratch=True)
    try:
        with in_lammps:
            sim.command("clear")
            sim.commands(setup(POLISH_STATE, POLISH_WALLS))
            every = sim.gather("id")
            mobile = np.isin(every, sub.ids[d[np.isfinite(d)] < reach])
            sim.set_flags("ljw_mobile", every, mobile.astype(int))
            sim.commands(regroup)
            sim.commands(minimise)  # moves atoms only: ids and types stay
            ids, x, types = sim.gather("id"), sim.gather("x"), sim.gather("type")
    finally:
        for f in (POLISH_STATE, POLISH_WALLS):
            rd.file(f).unlink(missing_ok=True)
    obj = types <= nobject
    out = model.positions.copy()
    out[np.searchsorted(model.ids, ids[obj])] = x[obj]
    return replace(model, positions=out)


class SurfaceSamples:
    """The polish's surface samples for :func:`sunk_skin`.

    Parameters
    ----------
    points : (n, 3) float
        The samples.
    off : float
        How far they may lie off the surface.

    Attributes
    ----------
    near : (n,) int
        Per sample, the id of a skin particle that was nearer than the sunk search's bound at
        the last search (FAR: none; UNSEEN: no search yet).
    """

    FAR, UNSEEN = -1, -2

    def __init__(self, points: np.ndarray, off: float):
        self.points, self.off = points, off
        self.near = np.full(len(points), self.UNSEEN, np.int64)


def polish_samples(shape: G.Shape, n: int, seed: int) -> SurfaceSamples:
    """``n`` surface samples for the polish.

    Meshes and polygons are sampled on the surface, CSG shapes through a projected
    marching-cubes surface (``off`` says how far from it).

    Parameters
    ----------
    shape : Shape
        The input surface.
    n : int
        Samples.
    seed : int
        Their seed.

    Returns
    -------
    SurfaceSamples
    """
    points = G.surface_samples(shape, n, seed=seed)
    return SurfaceSamples(points, 0.0 if isinstance(shape, (G.Mesh, G.Polygon)) else
                          float(np.abs(shape.depth(points)).max()))


def sunk_skin(shape, x, skin, radius, spacing, surface, ids=None):
    """The skin particles sunk under a hole of the sheet, and what becomes of them.

    Sunk: outermost (the nearest centre of some ``surface`` sample, to POLISH_MARGIN) yet deeper
    than the outer-layer target (``surface``: :class:`SurfaceSamples`).  Where every other
    particle is POLISH_ROOM spacings away or more on the contact surface (depth ``radius``) above
    it, a sunk particle moves there; else the hole is a window the ring of sheet particles around
    it leaves, too small for a particle, and the one under it goes: it sits in a site the final
    relaxation keeps (scan-like mesh: 0.85 a of room above, five ring neighbours at 0.94-0.99 a;
    raised onto the contact surface, with the ring pushed out to MIN_GAP or not, it sank back
    into the same site), and the ring covers the surface there.

    Parameters
    ----------
    shape : Shape
        The input surface.
    x : (n, 3) float
        The particles.
    skin : (n,) bool
        The skin's.
    radius, spacing : float
        The skin's radius and equilibrium spacing.
    surface : SurfaceSamples
        Where to look; its ``near`` is updated when ``ids`` are given.
    ids : (n,) int, optional
        The particles' ids, ascending, to reuse the last search's (``surface.near``).

    Returns
    -------
    count : int
        How many are sunk.
    up : (u,) int
        Indices into ``x`` of those that move.
    raised : (u, 3) float
        Where to.
    gone : (g,) int
        Indices into ``x`` of those that go.
    """
    sk = np.flatnonzero(skin)
    k = min(POLISH_NEAREST, len(sk))
    samples = surface.points
    deep = (1 + 2 * TARGETS["outer_gap"]) * radius
    tree = G.kd_tree(x[sk])
    # a particle within the margin of a sample's nearest at d is at most d + margin from it, and
    # no deeper than that plus ``off``: only the samples with nothing nearer than deep - margin - off
    # can have a sunk one (the scan-like mesh at 100k: 254k of 1.5M; the k nearest of all took 1.1 s)
    bound = (deep - POLISH_MARGIN * radius - surface.off) * (1 - 1e-9)
    far = np.zeros(len(samples), bool)  # queried for their k nearest straight away
    if bound > 0 and len(sk):
        look = np.ones(len(samples), bool)
        if ids is not None:  # a sample whose particle of the last search is still that near needs no query
            sid = ids[sk]
            # id -> row of the skin, -1 for an id gone (the last slot: -1, for ids beyond it and
            # for no id); 1.5M look-ups, a gather instead of a search (0.1 s a search on the scan-like mesh)
            row = np.full(int(sid.max()) + 2, -1)
            row[sid] = np.arange(len(sid))
            kept = np.zeros(len(samples), bool)

            def part(lo, hi):
                last = surface.near[lo:hi]
                j = row[np.where((last >= 0) & (last <= sid.max()), last, -1)]
                at = np.flatnonzero(j >= 0)
                kept[lo + at] = G.row_norm(samples[lo + at] - x[sk[j[at]]]) < bound

            G.in_threads(part, len(samples), 1 << 18)
            # a sample with none that near last time mostly has none again (the scan-like mesh at
            # 100k: 245k of 1.5M): its k nearest tell, without a bounded query first
            far = surface.near == surface.FAR
            look = ~kept & ~far
        d, i = tree.query(samples[look], distance_upper_bound=bound, workers=cores())
        found = np.isfinite(d)
        if ids is not None:
            surface.near[look] = np.where(found, ids[sk[np.minimum(i, len(sk) - 1)]], surface.FAR)
        far[np.flatnonzero(look)[~found]] = True
        samples = samples[far]
    dist, near = (a.reshape(len(samples), k) for a in tree.query(samples, k=k, workers=cores()))
    if ids is not None and bound > 0 and len(sk):
        found = dist[:, 0] < bound  # far no more: those samples have no sunk particle
        surface.near[np.flatnonzero(far)[found]] = ids[sk[near[found, 0]]]
        dist, near = dist[~found], near[~found]
    outer = sk[np.unique(near[dist - dist[:, :1] <= POLISH_MARGIN * radius])]
    depth = shape.depth(x[outer])
    sunk = outer[depth > deep]
    if len(sunk) == 0:
        return 0, sunk, np.zeros((0, 3)), sunk
    with np.errstate(invalid="ignore"):
        raised = G.project(shape, x[sunk], radius, steps=3, depths=depth[depth > deep])
    near, _ = G.kd_tree(np.delete(x, sunk, axis=0)).query(G.finite_points(raised, "the polish's raised skin"),
                                                          workers=cores())
    room = np.isfinite(raised).all(axis=1) & (near >= POLISH_ROOM * spacing)
    up = np.flatnonzero(room)
    up = up[G.thin(raised[up], POLISH_ROOM * spacing)]
    return len(sunk), sunk[up], raised[up], sunk[~room]


def find_voids(depth, x, types, lays, dim, rng, around=None):
    """Sites of the relaxed object where a particle of a layer fits: in its band, MIN_GAP
    times the pair's spacing from every particle (a_ij = (a_i + a_j) / 2: r0 = r_i + r_j), one
    spacing from one of its own.  in.lmp's minimisation can open a void the sweeps never saw
    (a fin along a slab, lattice with two sweeps: deep hole 2.30 r); the polish fills it and
    runs in.lmp again.  Candidates only around the particles moved since the last search: a
    void opens only where particles moved.

    Parameters
    ----------
    depth : Shape
        What the depths are taken of (reduced units).
    x : (n, 3) float
        The relaxed object's particles.
    types : (n,) int
        Their types (layer k: k + 1).
    lays : list of Layer
        The layers.
    dim : int
        2 or 3.
    rng : numpy.random.Generator
        The candidates' draws.
    around : (n,) bool, optional
        The sources (default all).

    Returns
    -------
    positions : (m, 3) float
    types : (m,) int
    """
    trees = {lay.k + 1: G.kd_tree(x[types == lay.k + 1]) for lay in lays if (types == lay.k + 1).any()}
    around = np.ones(len(x), bool) if around is None else around
    out, kinds = [], []
    for lay in lays:
        if lay.k + 1 not in trees:
            continue
        src = x[(types == lay.k + 1) & around]
        cand = candidates(src, 2 * DIRECTIONS[dim], lay.spacing, dim, rng)
        cand = cand[clear_around(trees[lay.k + 1], src, cand, MIN_GAP * lay.spacing)]
        for j in sorted(set(trees) - {lay.k + 1}):
            if len(cand):
                cand = cand[clear(trees[j], cand, MIN_GAP * (lay.spacing + lays[j - 1].spacing) / 2)]
        if len(cand):
            d = depth.depth(cand)
            cand = cand[(d >= lay.band[0] + BAND_MARGIN * lay.radius) & (d <= lay.deepest)]
        if len(cand):
            cand = cand[G.thin(cand, MIN_GAP * lay.spacing, seed=int(rng.integers(1 << 31)))]
        out.append(cand)
        kinds.append(np.full(len(cand), lay.k + 1))
    if not out:
        return np.zeros((0, 3)), np.zeros(0, int)
    return np.concatenate(out), np.concatenate(kinds)
