"""Growth from seeds (the paper's algorithm), one layer at a time, kernel first::

    seeds in the layer (random points >= 6 spacings apart)
    repeat
        candidates: M random directions at the equilibrium spacing a around the front
                    (the particles created last); those within 1.7 r of the outer wall
                    move onto its contact surface (depth wall + r)
        accept:     inside the layer, >= 0.95 a from every particle and from each other
                    (KD-tree, vectorised maximal independent set)
        create:     Simulation.create_atoms, one batch
        relax:      damped integration in LAMMPS (nve/limit + viscous) with the
                    boundaries: fix wall/region (CSG) or wall particles (meshes); only
                    the particles within 2 spacings of the new ones move, the rest holds
                    still and its pairs among themselves leave the neighbour lists (a
                    round costs in proportion to the front, not to the layer)
        when the front accepts nothing: relax the whole layer (a growth fill to a local
                    energy minimum by CG: its random packing compacts and opens voids;
                    a lattice fill by damped steps, none before its first sweep), then
                    sweep (candidates around every particle there, plus for the skin
                    points of its contact surface kept down to 0.7 a from the sheet
                    touching the surface, so that sheet is close-packed)
    until two sweeps accept nothing (lattice fills: LATTICE_SWEEPS sweeps; in.lmp relaxes
    the rest, and the polish after it fills the voids it opens)

Lattice fill: the seeds are an fcc (hexagonal in 2D) lattice at the equilibrium spacing,
randomly oriented, clipped to the band (:func:`oriented_lattice`); the same loop then fills
the gaps the clipped lattice leaves along the curved boundaries (a lattice merely clipped
leaves ~1.5 r at the surface).  The lattice's deep core, beyond the reach of every creation
and of the atoms it moves (clearance + 3 spacings + cutoff), stays out of LAMMPS until the
final relaxation.  Each layer grows inside its separation onto the inner layers grown before
it, with the cross-layer pairs on (the inner layers frozen), so the seam is already relaxed.
"""

from __future__ import annotations

import math
import re
import time

import numpy as np

from .. import geometry as G
from .. import lattice
from .._runtime import cores
from ..engine import path, render, run_mpirun
from .candidates import BAND_MARGIN, DIRECTIONS, MIN_GAP, SWEEP_MOVED, candidates, clear, clear_around, moved
from .plan import PARALLEL_FROM, Layer, surface_measure

#: Creation threshold on the contact surfaces (the sheet touching a wall), fraction of the spacing.
SHEET_GAP = 0.7
#: No particle is created closer to another than this many times the pair table's inner limit
#: (run.TABLE_BARRIER: LAMMPS stops on a closer pair).
INNER_MARGIN = 1.1
#: Candidates closer than SNAP radii to a wall are moved onto its contact surface (depth r).
SNAP = 1.7
#: A sweep over all particles first relaxes the layer: a lattice fill this many rounds' worth of
#: damped steps, a growth fill by CG energy minimisation of at most SWEEP_ITERATIONS iterations,
#: stopped when the energy changes by less than SWEEP_ETOL per iteration.  A random packing
#: compacts for long under damped dynamics, reopening voids sweep after sweep; minimised, it
#: shows them at once (sphere of 24 r: 59 -> 35 s, 30 r: 133 -> 94 s, the same figures).  The
#: lattice, near its minimum already, relaxes as fast damped, and 120 steps open what its second
#: sweep fills: with 480 the scan-like mesh at 100k took 66.7-68.6 s, with 120 56.1-61.5 s,
#: the same particles created and every figure met (docs/design-notes.md).
SWEEP_RELAX = 2
SWEEP_ITERATIONS = 400
SWEEP_ETOL = 1e-6
#: A sweep of a layer of PARALLEL_FROM atoms or more relaxes on every core (lattice fills always,
#: growth fills while the packing still compacts: the minimisation before took SWEEP_ITERATIONS / 4
#: iterations or more): the state goes out (write_data, mobile flags included) to
#: fill_sweep.lmp.j2 through mpirun and the positions come back, ~2 s of files at 100k atoms
#: against a relaxation 1.7x faster on 2 cores.
SWEEP_STATE, SWEEP_DECK, SWEEP_OUT, SWEEP_LOG = ".ljw_sweep.data", ".ljw_sweep.lmp", ".ljw_sweep.xyz", ".ljw_sweep.log"
SWEEPS_LOG = "log.sweeps.lammps"  # every such sweep's log, one after the other
#: A lattice fill sweeps its layer this many times, the first without relaxing (the clipped
#: lattice is at its minimum), the next after SWEEP_RELAX rounds of damped steps; in.lmp
#: relaxes the rest.  It used to sweep until two in a row were quiet (<= 0.2 % of the layer,
#: <= 50): each sweep's relaxation reopened fewer vacancies (cube with holes at 100k: 23,574,
#: 109, 49, 33 created), at 26 s each on 2 cores, and the figures did not need them (2 sweeps:
#: 134 s instead of 207 s, deepest hole 1.68 / 1.76 r, coverage 0.489 / 0.474 r).
LATTICE_SWEEPS = 2
#: A growth fill ends at a quiet sweep: one that, with its fronts, created less than this
#: fraction of the layer.  What the next sweeps would find are single vacancies of the random
#: packing (one is 2.0 r of the 2.2 r deep-hole figure) and single windows of the sheet, each
#: after another minimisation of the whole layer; in.lmp relaxes the last creations and the
#: polish fills the voids it opens and raises what sank under a window.
GROWTH_QUIET = 0.01
#: A sweep offers the sheet's holes (SHEET_GAP windows) only while the sheet still gains at least
#: this fraction of the hole particles the sweep before placed.  Where the surface is bumpy at the
#: particle's scale no sheet packs so close that no such window is left: a new particle there
#: pushes one under the sheet and the window reopens.  Scan-like mesh, r = 0.6 mm, growth: the
#: sheet kept 70, 50, 23 % of its holes' particles, then 0-10 % for 90 sweeps: 7,658 particles
#: where 6,527 fill it now, squeezed to 0.907 r0 (0.958 now), 93 % of the fill's 465 s (61 s now).
SHEET_YIELD = 0.25
#: Lattice points are kept this many radii away from the walls (the growth fills the rest).
LATTICE_CLEARANCE = 2.5
#: While the front grows, atoms within this many spacings of the particles created last move
#: while those relax; the rest of the layer holds still and its pairs with itself leave the
#: neighbour lists, so a round costs in proportion to the front, not to the layer.  Sweeps relax
#: the whole layer: relaxing only around their creations left the packing strained (the final
#: minimisation then took 2.4x the iterations, the outer-layer figure got worse); relaxing only
#: the part near the walls left the lattice beyond it mismatched, and in.lmp opened a void
#: releasing it (2D rectangle: deep hole 1.86 -> 2.39 r).  Growth fills
#: relaxed by damped dynamics needed whole-layer rounds (local ones left a strain that opened a
#: 7.9 r void in in.lmp); their CG-minimised sweeps now open any such void while it can still
#: be filled.
ACTIVE_RANGE = 2.0
#: Random points per particle on the contact surface where the sweeps look for holes in the
#: sheet (drawn once per layer): at 8 per particle a hole's window (where a new particle keeps
#: SHEET_GAP) went unsampled in ~1 of 7 (2D rectangle, seed 3: a 3.2 r gap in the edge row,
#: coverage max 0.87 r).
CONTACT_SAMPLES = 32


def oriented_lattice(lo: np.ndarray, hi: np.ndarray, spacing: float, dimension: int, rng) -> np.ndarray:
    """The seeds of a lattice fill: fcc (hexagonal in 2D) sites, randomly oriented and shifted.

    Parameters
    ----------
    lo, hi : (3,) float
        The box to cover.
    spacing : float
        Nearest-neighbour distance.
    dimension : int
        2 or 3.
    rng : numpy.random.Generator
        Draws the rotation, then the shift.

    Returns
    -------
    (n, 3) float
        The sites within one spacing of the box.
    """
    c = (lo + hi) / 2
    half = 0.5 * float(np.linalg.norm((hi - lo)[:dimension])) + spacing
    if dimension == 3:
        p = lattice.points("fcc", spacing, math.ceil(half / (spacing * math.sqrt(2))))
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        p = p @ q.T
    else:
        p = lattice.points("hex", spacing, math.ceil(half / spacing) + 1)
        th = rng.uniform(0, 2 * math.pi)
        rot = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
        p = p @ rot.T
    p = p + c + rng.uniform(-0.5, 0.5, 3) * spacing * (np.arange(3) < dimension)
    return p[np.all((p[:, :dimension] >= lo[:dimension] - spacing) & (p[:, :dimension] <= hi[:dimension] + spacing), axis=1)]


class Grower:
    """The growth of the layers of one fill in an in-process LAMMPS (reduced units).

    While the front grows only the atoms near the latest creations move (``ACTIVE_RANGE``);
    a sweep relaxes the whole layer.  A lattice fill keeps its deep core, which no creation
    can reach, outside LAMMPS until the final relaxation (``cores``).

    Parameters
    ----------
    sim : ljworkflow.engine.Simulation
        Set up by fill_grow.lmp.j2 (None for the tests of the candidate steps alone).
    shape : Shape
        What ``depth`` is taken of (a mesh's sampled depth field while it fills), reduced units.
    plan : LayerPlan
        The layers, reduced units.
    layers : list of Layer
        Their parameters.
    dimension : int
        2 or 3.
    rng : numpy.random.Generator
        Every random draw of the growth.
    progress : tqdm or None
        Counts the particles created.
    relax_steps : int
        Damped steps after each creation.

    Attributes
    ----------
    rounds : list of dict
        Per round: layer, candidates, created, python_s, sweep.
    cores : dict of int to (n, 3) float
        Per layer, the lattice core kept out of LAMMPS.
    gains : dict of int to list of int
        Per layer, created before its first sweep, then per sweep.
    lammps_time : float
        Seconds inside LAMMPS.
    parallel : tuple or None
        (ranks, fill_sweep.lmp.j2 context) of the layer growing; None: in-process only.
    minimisation : dict
        fill_minimise.lmp.j2 context of the layer growing.
    """

    def __init__(self, sim, shape, plan, layers, dimension, rng, progress, relax_steps):
        self.sim, self.shape, self.plan, self.layers = sim, shape, plan, layers
        self.dim, self.depth, self.rng, self.progress = dimension, shape.depth, rng, progress
        self.relax_steps = relax_steps
        self.rounds = []
        self.lammps_time = 0.0
        self.cores: dict[int, np.ndarray] = {}
        self.gains: dict[int, list] = {}  # layer -> particles created before its first sweep, then per sweep
        self.held = np.zeros(0, np.int64)  # ids of the lattice standing in for the cores
        self._swept: dict[int, tuple] = {}  # layer -> (ids, positions) at its last sweep
        self.parallel = None  # (ranks, fill_sweep.lmp.j2 context) of the layer growing; None: in-process only
        self.minimisation: dict = {}  # fill_minimise.lmp.j2 context of the layer growing
        self._types_ids = (-1, None, None)  # (natoms, types, ids) gathered last
        self._compacting = True  # the last sweep's minimisation still took many iterations
        self._regroup = render("fill_mobile.lmp.j2")

    def _in_band(self, lay, p):
        """Centres allowed: below the outer wall's contact, above the inner layer's centres."""
        d = self.depth(p)
        return (d >= lay.band[0] + BAND_MARGIN * lay.radius) & (d <= lay.deepest)

    def _mine(self, lay):
        """The layer's positions and ids in LAMMPS (id order), and the grown inner layers'
        positions with their minimum distances."""
        n = self.sim.natoms
        if self._types_ids[0] != n:  # types and ids change only when atoms are added
            self._types_ids = (n, self.sim.gather("type"), self.sim.gather("id"))
        _, t, ids = self._types_ids
        x = self.sim.gather("x")
        others = [(x[t == j], MIN_GAP * a) for j, a in lay.cross.items()]
        own = t == lay.k + 1
        return x[own], ids[own], [(p, g) for p, g in others if len(p)]

    def _moved(self, lay, x, ids):
        """(n,) bool: the atoms new or moved more than SWEEP_MOVED spacings since the last sweep (all,
        at the first).  That sweep looked around every atom; a void opens only where atoms move."""
        prev = self._swept.get(lay.k)
        self._swept[lay.k] = (ids, x)
        return moved(prev, ids, x, SWEEP_MOVED * lay.spacing)

    def _mobilise(self, lay, centres=None, mine=None):
        """Flag the layer's atoms within ACTIVE_RANGE spacings of ``centres`` (default: all) mobile,
        the rest still; ``mine``: the layer's (positions, ids) if just gathered."""
        x, ids = mine if mine is not None else self._mine(lay)[:2]
        near = ~np.isin(ids, self.held) if len(self.held) else np.ones(len(ids), bool)
        if centres is not None:
            reach = ACTIVE_RANGE * lay.spacing
            # only atoms in the centres' box, widened by the reach, can be that near: a late
            # round's few creations need no query of the whole layer
            box = np.all((x >= centres.min(axis=0) - reach) & (x <= centres.max(axis=0) + reach), axis=1)
            near[~box] = False
            near[box] &= np.isfinite(G.kd_tree(centres).query(x[box], distance_upper_bound=reach, workers=cores())[0])
        t0 = time.perf_counter()
        self.sim.set_flags("ljw_mobile", ids, near)
        self.sim.commands(self._regroup)
        self.lammps_time += time.perf_counter() - t0

    def _create(self, lay, pts, held=None):
        """Add ``pts`` to the layer and relax them; ``held`` (bool per point) hold still for good."""
        n = len(pts)
        t0 = time.perf_counter()
        added = self.sim.create_atoms(np.full(n, lay.k + 1), G.finite_points(pts, "atoms the growth creates in LAMMPS"), np.full(n, lay.radius), np.full(n, lay.mass),
                                      group=f"ljw_layer{lay.k + 1}")
        self.lammps_time += time.perf_counter() - t0
        x, ids, _ = self._mine(lay)
        if held is not None and held.any():  # the newest ids, in creation order
            self.held = np.union1d(self.held, ids[-n:][held])
        self._mobilise(lay, pts, (x, ids))
        self._relax(self.relax_steps)
        if self.progress is not None:
            self.progress.update(added)
        return added

    def _relax(self, steps):
        t0 = time.perf_counter()
        self.sim.run(steps)
        self.lammps_time += time.perf_counter() - t0

    def _settle(self, lay, minimise):
        """Relax the whole layer before a sweep: ``minimise`` (SWEEP_ITERATIONS), else damped
        steps (SWEEP_RELAX); a big one on every core (SWEEP_DECK through mpirun) while it is
        worth the files."""
        self._mobilise(lay)
        t0 = time.perf_counter()
        big = self.parallel is not None and self.sim.natoms >= PARALLEL_FROM
        if not minimise:
            steps = SWEEP_RELAX * self.relax_steps
            if big:
                self._on_every_core(steps=steps)
            else:
                self.sim.run(steps)
        elif big and self._compacting:
            self._compacting = self._on_every_core(steps=0) >= SWEEP_ITERATIONS // 4
        else:
            step = self.sim.step
            self.sim.commands(render("fill_minimise.lmp.j2", **self.minimisation))
            self._compacting = self.sim.step - step >= SWEEP_ITERATIONS // 4
        self.lammps_time += time.perf_counter() - t0

    def _on_every_core(self, steps: int) -> int:
        """The sweep's relaxation through mpirun (fill_sweep.lmp.j2): ``steps`` damped steps, or
        (0) the minimisation; the mobile atoms' positions come back.  Returns the iterations."""
        ranks, context = self.parallel
        d = self.sim.directory
        (d / SWEEP_DECK).write_text(render("fill_sweep.lmp.j2", **context, steps=steps, **self.minimisation))
        try:
            self.sim.command(f"write_data {path(SWEEP_STATE)} nocoeff")
            run_mpirun(d, ranks=ranks, deck=SWEEP_DECK, log=SWEEP_LOG)
            out = np.loadtxt(d / SWEEP_OUT, skiprows=9, ndmin=2)
        finally:
            log = (d / SWEEP_LOG).read_text(errors="replace") if (d / SWEEP_LOG).exists() else ""
            with open(d / SWEEPS_LOG, "a") as f:
                f.write(log)
            for f in (SWEEP_DECK, SWEEP_STATE, SWEEP_OUT, SWEEP_LOG):
                (d / f).unlink(missing_ok=True)
        self.sim.set_positions(out[:, 0].astype(np.int64), out[:, 1:4])
        self.sim.command("velocity ljw_mobile set 0.0 0.0 0.0")
        found = re.search(r"Iterations, force evaluations = (\d+)", log)
        return int(found.group(1)) if found else steps

    def _near_clipped_face(self, lay, x):
        """(n,) bool: the lattice atoms at ``x`` that can have free space one spacing away, near
        the faces where seeds() clipped the lattice.  Deeper, a candidate one spacing away lies
        where the lattice is complete (depth 1-Lipschitz), within 0.71 spacings of a site (fcc's
        largest hole; 0.58 in the hexagonal lattice), never MIN_GAP clear; half a spacing more
        for the depth field's interpolation.  The scan-like mesh at 100k: 72k atoms, 3.4M
        candidates in the first sweep, 3 s."""
        reach = LATTICE_CLEARANCE * lay.radius + (MIN_GAP + 1.5) * lay.spacing
        d = self.depth(x)
        return (d < lay.band[0] + reach) | (d > lay.band[1] - reach)

    def _corner_sites(self, lay):
        """The skin's seeds in the convex corners of a polygon, touching both walls: grown from
        elsewhere, a corner's two neighbours can jam its site (a 24 x 16 r rectangle kept a bare
        corner, coverage p99 1.2-1.3 r, in 2 to 3 seeds of 6)."""
        if lay.band[0] != 0 or not isinstance(self.shape, G.Polygon):
            return np.zeros((0, 3))
        sites = self.shape.corner_sites(lay.radius)
        return sites[G.thin(sites, MIN_GAP * lay.spacing)] if len(sites) else sites

    def _snap(self, lay, cand, src):
        """Candidates within SNAP radii of a wall move onto the contact surface (depth = wall + r),
        in place.  ``cand``: one spacing from each of ``src`` in turn (:func:`candidates`).

        A random packing otherwise blocks the contact sites with particles half a radius
        deeper; the outer particles must touch the surface (coverage, outer-layer targets).
        Only the candidates of sources less than SNAP radii and one spacing (times the depth's
        Lipschitz bound) deep can be that near: the depth of the others is never evaluated
        (a sphere's growth at 100k: 20 % of them are).
        """
        lo = lay.band[0]
        reach = lo + SNAP * lay.radius
        maybe = np.arange(len(cand))
        if len(src) and math.isfinite(self.shape.lipschitz):
            mult = len(cand) // len(src)
            shallow = self.depth(src) < reach + self.shape.lipschitz * lay.spacing * (1 + 1e-9)
            maybe = (np.flatnonzero(shallow)[:, None] * mult + np.arange(mult)).ravel()
        d = self.depth(cand[maybe])
        near = d < reach
        if near.any():
            # -inf depths beyond a mesh's field (it ends a few spacings outside the surface): such
            # a candidate does not move (G.project) and the band test drops it
            at = maybe[near]
            cand[at] = G.project(self.shape, cand[at], lo + lay.radius, steps=2, depths=d[near])

    def _contact_points(self, lay):
        """(n, 3) points on the contact surface one radius inside the input surface, CONTACT_SAMPLES
        per particle.

        Only the skin layer against the input surface: packing a sheet close compresses it
        against its wall, which is harmless there (the wall stays) but would push a layer
        into its neighbour once a virtual separation is removed.
        """
        lo, hi = lay.band
        pts = []
        for level in (lo + lay.radius,) if lo == 0 else ():
            target = G.Offset(self.shape, level)
            m = surface_measure(target, self.dim)
            n = int(min(1e6, max(100, CONTACT_SAMPLES * m / lay.spacing ** (self.dim - 1))))
            pts.append(G.surface_samples(target, n, seed=int(self.rng.integers(1 << 31))))
        return np.concatenate(pts) if pts else np.zeros((0, 3))

    def _sheet(self, lay, x):
        """(n,) bool: the particles at ``x`` in the layer's sheet (within SNAP radii of its outer wall)."""
        return self.depth(x) < lay.band[0] + SNAP * lay.radius

    def _accept(self, lay, cand, src, mine, others=(), holes=None):
        """Candidates kept, holes' first: in the band, >= MIN_GAP a from particles and each other.

        ``cand``: made around ``src`` (of ``mine``) by :func:`candidates`.  ``holes`` (points on
        the contact surfaces) are kept down to SHEET_GAP a: the sheet against a wall must be
        close-packed for the surface coverage, relaxation spreads it.
        Returns (positions, how many of them fill holes).
        """
        out = []
        tree = G.kd_tree(mine) if len(mine) else None  # both passes test against the layer
        for pts, gap in ((holes, SHEET_GAP), (cand, MIN_GAP)):
            if pts is None or len(pts) == 0:
                continue
            ref = mine
            g = gap * lay.spacing
            if gap == MIN_GAP:
                self._snap(lay, pts, src)
                # the layer's own particles reject most candidates: that filter first, around
                # the sources, the depth after
                pts = pts[clear_around(tree, src, pts, g)]
            elif tree is not None:
                # a hole in the sheet counts only the sheet: a deeper particle under it is
                # pushed in by the new one, it does not cover the surface; none comes closer
                # than INNER_MARGIN times the table's inner limit (a hole over a particle
                # sunk 1.7 r deep is 0.36 a from it)
                pts = pts[clear(tree, pts, INNER_MARGIN * lay.inner)]
                ref = mine[self._sheet(lay, mine)]
                if len(ref) and len(pts):
                    pts = pts[clear(G.kd_tree(ref), pts, g)]
            pts = pts[self._in_band(lay, pts)]
            for op, og in others:
                if len(pts):
                    pts = pts[clear(G.kd_tree(op), pts, og)]
            if out and len(pts):
                pts = pts[clear(G.kd_tree(np.concatenate(out)), pts, g)]
            out.append(pts[G.thin(pts, gap * lay.spacing, seed=int(self.rng.integers(1 << 31)))])
        n_holes = len(out[0]) if holes is not None and len(holes) else 0
        return (np.concatenate(out) if out else np.zeros((0, 3))), n_holes

    def seeds(self, lay: Layer, method: str) -> tuple[np.ndarray, np.ndarray]:
        """The layer's seeds.

        Parameters
        ----------
        lay : Layer
            The layer.
        method : {"growth", "lattice"}
            Random seeds >= 6 spacings apart, or the oriented lattice clipped to the band.

        Returns
        -------
        seeds : (n, 3) float
            A lattice's without its deep core (kept in ``cores``).
        held : (n,) bool
            Which hold still for good (the lattice standing in for the core).
        """
        lo, hi = self.shape.bounds
        if method == "lattice":
            # clipped away from the walls: the growth builds the sheet against them
            p = oriented_lattice(lo, hi, lay.spacing, self.dim, self.rng)
            blo, bhi = lay.band
            d = self.depth(p)
            keep = (d >= blo + LATTICE_CLEARANCE * lay.radius) & (d <= bhi - LATTICE_CLEARANCE * lay.radius)
            p, d = p[keep], d[keep]
            if len(p):
                # the deep core: out of reach of every creation and of the atoms they move
                reach = LATTICE_CLEARANCE * lay.radius + (ACTIVE_RANGE + 1) * lay.spacing + lay.reach
                core = (d >= blo + reach) & (d <= bhi - reach)
                self.cores[lay.k] = p[core]
                # the lattice within one interaction range of the core stands in for it: it holds
                # still, else the atoms there would relax as at a free surface
                p, d = p[~core], d[~core]
                return p, (d >= blo + reach - lay.reach) & (d <= bhi - reach + lay.reach)
            # a layer thinner than the lattice's wall clearance: start it from random seeds instead
        vol = float(np.prod((hi - lo)[: self.dim]))
        n = int(min(2e5, max(1000, 20 * vol / (6 * lay.spacing) ** self.dim)))
        p = np.zeros((n, 3))
        p[:, : self.dim] = lo[: self.dim] + self.rng.random((n, self.dim)) * (hi - lo)[: self.dim]
        p = p[self._in_band(lay, p)]
        p = p[G.thin(p, 6 * lay.spacing, seed=int(self.rng.integers(1 << 31)))]
        return p, np.zeros(len(p), bool)

    def grow(self, lay: Layer, method: str) -> int:
        """Grow one layer: seeds, then rounds of creation around the front, sweeps over all at the end.

        Parameters
        ----------
        lay : Layer
            The layer (inner layers grown already).
        method : {"growth", "lattice"}
            How it is seeded.

        Returns
        -------
        int
            Its particles, the lattice core included.
        """
        seeds, buffer = self.seeds(lay, method)
        self._compacting = True  # a new layer's packing has not been minimised yet
        core = self.cores.get(lay.k, np.zeros((0, 3)))
        corners = self._corner_sites(lay)
        # the corner sites come first: dropped for a random seed near them, they left a
        # 24 x 16 r rectangle a bare corner (coverage p99 1.2 r) in 1 seed of 6
        if len(corners) and len(seeds):
            keep = clear(G.kd_tree(corners), seeds, MIN_GAP * lay.spacing)
            seeds, buffer = seeds[keep], buffer[keep]
        seeds, buffer = np.concatenate([corners, seeds]), np.concatenate([np.zeros(len(corners), bool), buffer])
        if len(seeds) and method != "lattice":
            keep = G.thin(seeds, MIN_GAP * lay.spacing, priority=np.arange(len(seeds), 0, -1))
            seeds, buffer = seeds[keep], buffer[keep]
        if len(seeds) == 0:
            return len(core)
        created = self._create(lay, seeds, buffer)
        if self.progress is not None:
            self.progress.update(len(core))
        # the front: the newest atoms (the layer's last, in id order), as they relaxed
        front = None if method == "lattice" else (created or None)
        total, m = len(seeds) + len(core), DIRECTIONS[self.dim]
        swept, contact = 0, None  # sweeps done; the skin's contact points, drawn at the first
        gains = self.gains[lay.k] = []  # created before the first sweep, then by each sweep with its fronts
        sheet, placed = 0, 0  # the sheet's size at the last sweep, and the holes that sweep filled
        while True:
            if front is None:  # sweep: let the whole layer compact first, so the voids it opens get filled
                gains.append(total - sum(gains))
                if method == "lattice" and swept == LATTICE_SWEEPS:
                    break
                if method == "growth" and swept and gains[-1] < GROWTH_QUIET * total:
                    break  # quiet: in.lmp relaxes the last creations, the polish fills what it opens
                if method == "growth":
                    self._settle(lay, minimise=True)
                elif swept:
                    self._settle(lay, minimise=False)
                swept += 1
            t0 = time.perf_counter()
            mine, ids, others = self._mine(lay)
            if front is None:
                src = self._moved(lay, mine, ids)
                if method == "lattice" and swept == 1:
                    src &= self._near_clipped_face(lay, mine)
                src = mine[src]
            else:
                src = mine[-front:]
            mult = m if front is not None else 2 * m
            cand = candidates(src, mult, lay.spacing, self.dim, self.rng)
            if front is None:
                contact = self._contact_points(lay) if contact is None else contact
                now = int(self._sheet(lay, mine).sum())
                if placed and now - sheet < SHEET_YIELD * placed:
                    contact = contact[:0]  # the sheet is as close as this surface lets it pack
                sheet = now
            ref = np.concatenate([mine, core]) if len(core) else mine
            new, holes = self._accept(lay, cand, src, ref, others, contact if front is None else None)
            if front is None:
                placed = holes
            py = time.perf_counter() - t0
            self.rounds.append(dict(layer=lay.k, candidates=len(cand), created=len(new), python_s=py,
                                    sweep=front is None))
            if len(new) == 0:
                front = None
                continue
            front = self._create(lay, new) or None  # none kept (outside the box): sweep
            total += len(new)
        # the layer is done: it holds still while the next one grows onto it
        _, ids, _ = self._mine(lay)
        self.sim.set_flags("ljw_mobile", ids, np.zeros(len(ids), int))
        return total
