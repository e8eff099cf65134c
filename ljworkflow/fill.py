"""Fill a shape with a multi-layer particle system through LAMMPS (paper §4).

Layers.  A :class:`LayerPlan` puts a kernel of big particles inside and layers of smaller
ones towards the surface; layer ``k`` (type ``k + 1``; type 1 = skin) holds the centres
whose depth lies in ``[b_k, b_k+1)``, ``b_0 = 0``.  The virtual separations at ``b_k`` are
exact offsets for CSG shapes (``region`` commands), iso-surfaces of the signed distance
for meshes and polygons.  Default: radii double inwards, each layer two of its own
particle diameters thick, so a user gives only the skin radius and the number of layers.

Growth from seeds (the paper's algorithm), one layer at a time, kernel first::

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
randomly oriented, clipped to the band; the same loop then fills the gaps the clipped
lattice leaves along the curved boundaries (a lattice merely clipped leaves ~1.5 r at the
surface).  The lattice's deep core, beyond the reach of every creation and of the atoms it
moves (clearance + 3 spacings + cutoff), stays out of LAMMPS until the final relaxation.
Both end with ``in.lmp``: separations removed, every layer relaxed together with the
cross-layer pairs (``r0 = r_i + r_j``) against the input surface by energy
minimisation (damped dynamics would let the small skin particles flow into the kernel's
surface pockets: with ``eps_ij ~ r0_ij^D`` the cross bonds are the strongest), ``object.data``
written.  The deck is standalone (``mpirun -np N lmp -in in.lmp`` redoes it).

Boundaries.  The input surface stands in for the material beyond it: its minimum, one
particle radius from it, is as deep as the bonds a particle of a close-packed surface misses
(bulk minus surface extraction energy of the layer's own pair, :func:`_wall_depth`: 4.2 eps
for 12-6 at eta_c = 0.02 in 3D, 2.2 eps in 2D), so a skin particle at the wall is bound as in
the bulk and the skin has no surface energy to lower by sinking particles below it.  A
weaker wall (two bonds) let crowded sheets sink particles (cube with holes 24 r: 2-11
outer particles 0.33-0.38 d deep) and squeezed the packing under the sheet (median nearest
neighbour 0.87-0.92 r0, vs 0.93-0.96 with the missing bonds); a purely repulsive wall leaves
the outer particles wherever the growth put them.
Virtual separations only repel (zero force beyond one radius): an attractive one would
hold the inner layer in tension, which snaps into the outer layer once it is removed.
Each layer grows inside its separation onto the inner layers grown before it, with the
cross-layer pairs on (the inner layers frozen), so the seam is already relaxed.
Meshes and polygons get immobile wall particles on the surface (``walls.data``, spacing 0.8 r) whose lj/cut pair with the
layer's type sums to a smooth wall (its minimum and depth from :func:`_wall_integral`);
wall-wall pairs are excluded from the neighbour lists.

Accuracy (:func:`accuracy`, in the manifest): particles per layer, packing fraction,
centres outside, deep holes, surface coverage, outer-layer distance to the surface,
sphere crossing of the surface, coordination histogram; :func:`acceptance` checks the
issue's figures.  Under-resolved regions (thin walls, narrow gaps, sharp edges, a mesh
at the wrong scale) are measured before filling: a shape that cannot hold one skin
particle raises :class:`~ljworkflow.errors.UnderResolved`; local regions go into the
manifest as warnings (the fill is still useful, and the user sees where and how thin).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import lattice
from . import shapes as S
from ._runtime import cores
from .errors import InvalidInput, UnderResolved
from .particles import ParticleModel, read_data, write_data
from .units import Scales

METHODS = ("growth", "lattice")
#: Refuse fills estimated above this many particles unless ``force=True``.
MAX_PARTICLES = 1_000_000
#: Fills estimated at this many particles or more run their final relaxation (and growth layers
#: this big their sweep minimisations) on every core.
PARALLEL_FROM = 20_000
#: LAMMPS memory per particle (positions, neighbour lists at ~55 neighbours, ghosts), measured
#: roughly from ``Per MPI rank memory`` of 30k-particle fills; Python side ~ the same again.
BYTES_PER_PARTICLE = 2000
#: Creation threshold: candidates keep this fraction of the equilibrium spacing from every particle
#: (close to 1: a layer packed tighter is compressed against its walls and, once a separation
#: is removed, pushes into its neighbour).
MIN_GAP = 0.95
#: Particles are created this many radii or more inside their layer's outer boundary (the wall's
#: contact is one radius in; candidates within SNAP radii of it are moved there).
BAND_MARGIN = 0.8
#: Creation threshold on the contact surfaces (the sheet touching a wall), fraction of the spacing.
SHEET_GAP = 0.7
#: The fill's pair table reaches down to this many binding energies above the minimum (scenes:
#: tables.INNER_BARRIER = 50, 0.71 r0 for 12-6).  Sheet holes are filled SHEET_GAP = 0.7 a =
#: 0.68 r0 from the sheet, ~50 binding energies up already, and the relaxation pushes such pairs
#: apart: at 50 every fill with a table (any pair not 12-6) stopped at once with "Pair distance
#: < table inner cutoff".  4000 puts the limit at 0.5 r0 for 12-6, and costs the table ~6 % more
#: points (its error is controlled from 0.85 r0 out).  No particle is created closer to another
#: than INNER_MARGIN times that limit.
TABLE_BARRIER = 4000.0
INNER_MARGIN = 1.1
#: Candidate directions per front particle (final sweeps use twice as many).
DIRECTIONS = {2: 12, 3: 24}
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
#: After the first, a sweep looks only around the atoms new or moved more than this many spacings
#: since the sweep before (which looked around all): a void opens where atoms move.  The tail of a
#: 95k growth fill was ~20 sweeps creating 1-3 particles each, at ~4 s of Python around every atom.
SWEEP_MOVED = 0.05
#: A sweep of a layer of PARALLEL_FROM atoms or more relaxes on every core (lattice fills always,
#: growth fills while the packing still compacts: the minimisation before took SWEEP_ITERATIONS / 4
#: iterations or more): the state goes out (write_data, mobile flags included) to
#: fill_sweep.lmp.j2 through mpirun and the positions come back, ~2 s of files at 100k atoms
#: against a relaxation 1.7x faster on 2 cores.
SWEEP_STATE, SWEEP_DECK, SWEEP_OUT, SWEEP_LOG = ".ljw_sweep.data", ".ljw_sweep.lmp", ".ljw_sweep.xyz", ".ljw_sweep.log"
POLISH_STATE, POLISH_WALLS = ".ljw_polish.data", ".ljw_polish_walls.data"  # the polish's sub-system (_relaxed_near)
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
#: _clear_around: a source's nearest particles that test its candidates before the KD-tree
#: (4.7M candidates, dense packing: 8 let 5 % through in 0.6-0.9 s, 12 let 1 % in 0.7-1.0 s)
NEAREST_CHECK = 8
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
#: The skin's polish after the final relaxation (_polish): passes at most (each relaxes its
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
#: Random points per particle on the contact surface where the sweeps look for holes in the
#: sheet (drawn once per layer): at 8 per particle a hole's window (where a new particle keeps
#: SHEET_GAP) went unsampled in ~1 of 7 (2D rectangle, seed 3: a 3.2 r gap in the edge row,
#: coverage max 0.87 r).
CONTACT_SAMPLES = 32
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
#: Wall particles on mesh / polygon surfaces: spacing and lj/cut range (in sigma) of their pairs.
#: At 0.8 r spacing the corrugation of the summed wall is ~1e-4 of its depth.
WALL_SPACING = 0.8
WALL_CUT = 1.8
#: Neighbour-list skin of the fill decks, in radii of the biggest particle: new particles move
#: up to 0.1 r per step, and a rebuild sorts every atom of the layer, still ones included; at
#: 0.3 r the lists were rebuilt every 2-3 steps (60 % of a 100k-particle round).
NEIGHBOR_SKIN = 0.6
#: Final relaxation (in.lmp): CG stops when the energy changes by less than this fraction per
#: iteration.  What it does after that is a slow creep of the whole object (the attractive input
#: surface stretches it ~1 %) that changes no figure: scan-like mesh at 100k, lattice, 90
#: iterations (11 s) at 1e-5, 278 at 1e-6, 583 at 1e-7, with 2, 3 and 3 particles above the
#: outer-layer target before the polish.
FINAL_ETOL = 1e-5
#: Fill time step as a multiple of the material's (damped, displacement-limited runs stay stable).
DT_FACTOR = 3.0
#: Acceptance figures of the issue (r = local particle radius).
TARGETS = dict(centres_outside=0, deep_hole=2.2, coverage_p99=0.75, outer_gap=0.25)


# --------------------------------------------------------------------------------------
# layers


@dataclass(frozen=True)
class LayerPlan:
    """Radii and separation depths of a multi-layer model, SI metres.

    radii : (K,) layer 0 = skin (type 1, smallest) ... layer K-1 = kernel (type K)
    depths : (K-1,) depths of the virtual separations b_1 < ... < b_{K-1}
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
            if b[k + 1] - b[k] < 2 * r[k]:
                raise InvalidInput(f"layer {k} thickness", b[k + 1] - b[k],
                                   f"at least one particle diameter ({2 * r[k]:.4g} m)")
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "depths", d)

    @classmethod
    def default(cls, skin_radius: float, layers: int = 1, ratio: float = 2.0, thickness: float = 2.0,
                dimension: int = 3) -> "LayerPlan":
        """Radii ``skin_radius * ratio**k``; each layer ``thickness`` of its own diameters deep."""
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
        return len(self.radii)

    def band(self, k: int) -> tuple[float, float]:
        """Depth interval [lo, hi) of layer k (hi = inf for the kernel)."""
        b = (0.0, *self.depths, math.inf)
        return b[k], b[k + 1]

    def fitted(self, max_depth: float) -> tuple["LayerPlan", list[str]]:
        """Drop inner layers the shape is too thin to hold (a centre needs depth >= lo + r)."""
        k = self.layers
        while k > 1 and self.band(k - 1)[0] + self.radii[k - 1] > max_depth:
            k -= 1
        notes = []
        if k < self.layers:
            notes.append(f"the shape is {2 * max_depth:.4g} m thick at most: kept {k} of {self.layers} layers")
        return LayerPlan(self.radii[:k], self.depths[: k - 1], self.dimension), notes

    def scaled(self, f: float) -> "LayerPlan":
        return LayerPlan(tuple(x * f for x in self.radii), tuple(x * f for x in self.depths), self.dimension)

    def to_dict(self) -> dict:
        return dict(radii=list(self.radii), depths=list(self.depths), dimension=self.dimension)

    @classmethod
    def from_dict(cls, d: dict) -> "LayerPlan":
        return cls(tuple(d["radii"]), tuple(d["depths"]), d.get("dimension", 3))




def _band_volumes(shape: S.Shape, plan: LayerPlan, m: int = 15) -> list[float]:
    lo, hi = shape.bounds
    d = shape.dimension
    u = S.quasi_random(1 << m, d, seed=3)
    p = np.zeros((len(u), 3))
    p[:, :d] = lo[:d] + u * (hi[:d] - lo[:d])
    depth = shape.depth(p)
    box = float(np.prod(hi[:d] - lo[:d]))
    return [float(np.mean((depth >= a) & (depth < b))) * box for a, b in (plan.band(k) for k in range(plan.layers))]


def _cell_volume(spacing: float, dimension: int) -> float:
    return spacing**3 / math.sqrt(2) if dimension == 3 else math.sqrt(3) / 2 * spacing**2


def estimate(shape: S.Shape, plan: LayerPlan, spacing_over_r0: float = 0.978) -> dict:
    """Particles per layer (close packing at the equilibrium spacing) and memory, before filling."""
    vols = _band_volumes(shape, plan)
    counts = [int(round(v / _cell_volume(2 * r * spacing_over_r0, plan.dimension))) for v, r in zip(vols, plan.radii)]
    total = sum(counts)
    return dict(per_layer=counts, total=total, memory_bytes=total * BYTES_PER_PARTICLE, band_volumes=vols)


# --------------------------------------------------------------------------------------
# accuracy


def _sphere_measure(r, dimension):
    return 4.0 / 3.0 * math.pi * r**3 if dimension == 3 else math.pi * r**2


def accuracy(shape: S.Shape, model: ParticleModel, plan: LayerPlan, samples: int = 20000, seed: int = 7) -> dict:
    """Accuracy figures of a fill against its input surface (units of the shape, SI for fills).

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
    sv = float(_sphere_measure(r, d).sum())
    out = dict(n=len(x), per_layer={int(k): int(np.sum(t == k)) for k in np.unique(t)}, shape_volume=vol,
               sphere_volume=sv, packing_fraction=sv / vol if vol else float("nan"),
               centres_outside=int(np.sum(depth_c <= 0)),
               max_crossing=float(np.max((r - depth_c) / r)) if len(x) else float("nan"))
    tree = S.kd_tree(x[:, :d])
    # deep holes
    lo, hi = shape.bounds
    u = S.quasi_random(1 << int(math.ceil(math.log2(max(samples, 2) * 4))), d, seed=seed)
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
        out["deep_hole"] = dict(max=float("nan"), p99=float("nan"), samples=0)
    # surface coverage and the outer layer
    sp = S.surface_samples(shape, samples, seed=seed)
    k = min(8, len(x))
    dist, idx = tree.query(sp[:, :d], k=k)
    dist, idx = dist.reshape(len(sp), k), idx.reshape(len(sp), k)
    gap = dist - r[idx]
    j = gap.argmin(axis=1)
    cov = gap[np.arange(len(sp)), j] / rskin
    out["coverage"] = dict(p99=float(np.percentile(cov, 99)), max=float(cov.max()), mean=float(cov.mean()),
                           samples=len(sp), above_target=int(np.sum(cov > TARGETS["coverage_p99"])),
                           worst=_worst(sp, cov, TARGETS["coverage_p99"], 4 * rskin))
    outer = np.unique(idx[np.arange(len(sp)), j])
    og = (depth_c[outer] - r[outer]) / (2 * rskin)
    out["outer_gap"] = dict(max=float(og.max()), p99=float(np.percentile(og, 99)), particles=int(len(outer)),
                            above_target=int(np.sum(og > TARGETS["outer_gap"])),
                            worst=_worst(x[outer], og, TARGETS["outer_gap"], 4 * rskin))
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


def _worst(points, values, target, apart, count=5) -> list[dict]:
    """Up to ``count`` points with the largest ``values`` above ``target``, ``apart`` from each
    other (one per defect, not five samples of the same one): where a figure is missed."""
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


def acceptance(acc: dict) -> list[str]:
    """The issue's figures a fill misses (empty list: all met)."""
    bad = []
    if acc["centres_outside"] > TARGETS["centres_outside"]:
        bad.append(f"{acc['centres_outside']} particle centres outside the surface")
    if acc["deep_hole"]["samples"] and acc["deep_hole"]["max"] > TARGETS["deep_hole"]:
        bad.append(f"deep hole {acc['deep_hole']['max']:.3f} r > {TARGETS['deep_hole']} r")
    if acc["coverage"]["p99"] > TARGETS["coverage_p99"]:
        bad.append(f"surface coverage p99 {acc['coverage']['p99']:.3f} r > {TARGETS['coverage_p99']} r"
                   + _where(acc["coverage"]))
    if acc["outer_gap"]["max"] > TARGETS["outer_gap"]:
        bad.append(f"outer layer {acc['outer_gap']['max']:.3f} skin diameters from the surface > {TARGETS['outer_gap']}"
                   + _where(acc["outer_gap"]))
    return bad


# --------------------------------------------------------------------------------------
# the fill record


@dataclass(frozen=True, eq=False)
class Fill:
    """Result of a fill: the particle model (SI), its material, layers and accuracy figures."""

    model: ParticleModel
    material: object
    plan: LayerPlan
    accuracy: dict
    method: str
    run_dir: Path | None = None
    timings: dict = field(default_factory=dict)
    warnings: tuple = ()


def load_fill(run_dir: str | os.PathLike) -> Fill:
    """Read a complete fill run directory back (``object.data`` + ``manifest.json``)."""
    from .rundir import read_manifest
    from .targets import Material

    run_dir = Path(run_dir)
    m = read_manifest(run_dir)
    if m.get("kind") != "fill" or m.get("status") != "complete":
        raise InvalidInput("fill run directory", str(run_dir),
                           f"holds a {m.get('kind')} job with status {m.get('status')}; run `ljw fill` first")
    material = Material.from_dict(m["material"])
    model = read_data(run_dir / "object.data", Scales.from_dict(m["scales"]))
    return Fill(model, material, LayerPlan.from_dict(m["plan"]), m["accuracy"], m["inputs"]["method"], run_dir,
                m.get("timings", {}), tuple(m.get("warnings", ())))


# --------------------------------------------------------------------------------------
# the fill


@dataclass
class _Layer:
    """Reduced-unit parameters of one layer while it grows."""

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
    wall_depth: float = 0.0     # the input surface's well depth (skin layer): _wall_depth
    inner: float = 0.0          # the pair table's inner limit: LAMMPS stops on a pair closer


_DIRECTION_POOL: dict[int, np.ndarray] = {}


def _candidates(src: np.ndarray, mult: int, spacing: float, dimension: int, rng) -> np.ndarray:
    """(len(src) * mult, 3): ``mult`` points one ``spacing`` from each of ``src`` in random
    directions (in the xy plane in 2D).  The directions come from a fixed pool of 2^16, picked
    at random: a normal draw and its norm per candidate, and np.repeat of the sources, took
    6 s of the 27 s of Python of a 95k-particle growth fill (4.6M candidates in its first sweep)."""
    pool = _DIRECTION_POOL.get(dimension)
    if pool is None:
        v = np.random.default_rng(0).normal(size=(1 << 16, 3))
        if dimension == 2:
            v[:, 2] = 0.0
        pool = _DIRECTION_POOL[dimension] = v / np.linalg.norm(v, axis=1, keepdims=True)
    out = np.take(pool, rng.integers(len(pool), size=len(src) * mult), axis=0).reshape(len(src), mult, 3)
    out *= spacing
    out += src[:, None, :]
    return out.reshape(-1, 3)


def _lattice_points(lo, hi, spacing, dimension, rng) -> np.ndarray:
    """fcc (hexagonal in 2D) points at nearest-neighbour ``spacing``, random orientation, covering [lo, hi]."""
    c = (lo + hi) / 2
    half = 0.5 * float(np.linalg.norm((hi - lo)[:dimension])) + spacing
    if dimension == 3:
        a = spacing * math.sqrt(2)
        basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
        k = np.arange(-math.ceil(half / a), math.ceil(half / a) + 1)
        g = np.stack(np.meshgrid(k, k, k, indexing="ij"), -1).reshape(-1, 3) * a
        p = (g[:, None] + basis[None]).reshape(-1, 3)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        p = p @ q.T
    else:
        k = np.arange(-math.ceil(half / spacing) - 1, math.ceil(half / spacing) + 2)
        i, j = np.meshgrid(k, k, indexing="ij")
        p = np.column_stack([(i + 0.5 * j).ravel() * spacing, (j * math.sqrt(3) / 2).ravel() * spacing,
                             np.zeros(i.size)])
        th = rng.uniform(0, 2 * math.pi)
        rot = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
        p = p @ rot.T
    p = p + c + rng.uniform(-0.5, 0.5, 3) * spacing * (np.arange(3) < dimension)
    return p[np.all((p[:, :dimension] >= lo[:dimension] - spacing) & (p[:, :dimension] <= hi[:dimension] + spacing), axis=1)]


def _clear(tree, pts, gap) -> np.ndarray:
    """(n,) bool: no point of ``tree`` closer than ``gap`` to ``pts`` (n, 3).  Every core: LAMMPS
    (in this process) waits meanwhile."""
    dist, _ = tree.query(pts, distance_upper_bound=gap, workers=cores())
    return dist >= gap


def _clear_around(tree, src, cand, gap, chunk: int = 8192) -> np.ndarray:
    """:func:`_clear` of candidates made around ``src`` (points of ``tree``; source-major,
    len(cand) // len(src) each, as :func:`_candidates` makes them, moved or NaN rows allowed),
    the same answer in about half the time.  A candidate closer than ``gap`` to one of its
    source's NEAREST_CHECK nearest is rejected by one small product per source, |w - e|^2 =
    |w|^2 + |e|^2 - 2 w.e (candidate and neighbour relative to the source); only the rest,
    ~5 % in a dense packing, walk the tree (4.7M candidates around 97k sources: 0.7-1.0 s
    instead of 1.4-1.5 s).  NaN rows come back False."""
    out = np.zeros(len(cand), bool)
    if len(cand) == 0:
        return out
    m = len(cand) // len(src)
    k = min(NEAREST_CHECK, tree.n)
    g2 = gap * gap * (1 - 1e-9)  # the expansion's round-off must never reject a clear candidate

    def part(lo, hi):
        s = src[lo:hi]
        e = tree.data[tree.query(s, k=k)[1].reshape(hi - lo, k)] - s[:, None, :]
        w = cand[lo * m:hi * m].reshape(hi - lo, m, 3) - s[:, None, :]
        d2 = np.einsum("nkj,nkj->nk", e, e)[:, None, :] + np.einsum("nmj,nmj->nm", w, w)[:, :, None]
        d2 -= 2 * np.matmul(w, e.transpose(0, 2, 1))
        out[lo * m:hi * m] = (d2 >= g2).all(axis=2).ravel()

    S.in_threads(part, len(src), chunk)
    rest = np.flatnonzero(out)
    out[rest] = _clear(tree, cand[rest], gap)
    return out


class _Grower:
    """Candidate generation and acceptance for one in-process fill (reduced units).

    While the front grows only the atoms near the latest creations move (``ACTIVE_RANGE``);
    a sweep relaxes the whole layer.  A lattice fill keeps its deep core, which no creation can reach, outside LAMMPS until
    the final relaxation (``cores``).
    """

    def __init__(self, sim, shape, plan, layers, dimension, rng, progress, relax_steps):
        from .engine import render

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
        return _moved(prev, ids, x, SWEEP_MOVED * lay.spacing)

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
            near[box] &= np.isfinite(S.kd_tree(centres).query(x[box], distance_upper_bound=reach, workers=cores())[0])
        t0 = time.perf_counter()
        self.sim.set_flags("ljw_mobile", ids, near)
        self.sim.commands(self._regroup)
        self.lammps_time += time.perf_counter() - t0

    def _create(self, lay, pts, held=None):
        """Add ``pts`` to the layer and relax them; ``held`` (bool per point) hold still for good."""
        n = len(pts)
        t0 = time.perf_counter()
        added = self.sim.create_atoms(np.full(n, lay.k + 1), pts, np.full(n, lay.radius), np.full(n, lay.mass),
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
        from .engine import render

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
        import re

        from .engine import path, render, run_mpirun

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
        if lay.band[0] != 0 or not isinstance(self.shape, S.Polygon):
            return np.zeros((0, 3))
        sites = self.shape.corner_sites(lay.radius)
        return sites[S.thin(sites, MIN_GAP * lay.spacing)] if len(sites) else sites

    def _snap(self, lay, cand, src):
        """Candidates within SNAP radii of a wall move onto the contact surface (depth = wall + r),
        in place.  ``cand``: one spacing from each of ``src`` in turn (:func:`_candidates`).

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
            # -inf depths beyond a mesh's field: a mesh's depth field ends a few spacings outside
            # the surface, and a candidate from there has no gradient to follow: NaN, dropped
            at = maybe[near]
            with np.errstate(invalid="ignore"):
                cand[at] = S.project(self.shape, cand[at], lo + lay.radius, steps=2, depths=d[near])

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
            target = S.Offset(self.shape, level)
            m = _surface_measure(target, self.dim)
            n = int(min(1e6, max(100, CONTACT_SAMPLES * m / lay.spacing ** (self.dim - 1))))
            pts.append(S.surface_samples(target, n, seed=int(self.rng.integers(1 << 31))))
        return np.concatenate(pts) if pts else np.zeros((0, 3))

    def _sheet(self, lay, x):
        """(n,) bool: the particles at ``x`` in the layer's sheet (within SNAP radii of its outer wall)."""
        return self.depth(x) < lay.band[0] + SNAP * lay.radius

    def _accept(self, lay, cand, src, mine, others=(), holes=None):
        """Candidates kept, holes' first: in the band, >= MIN_GAP a from particles and each other.

        ``cand``: made around ``src`` (of ``mine``) by :func:`_candidates`.  ``holes`` (points on
        the contact surfaces) are kept down to SHEET_GAP a: the sheet against a wall must be
        close-packed for the surface coverage, relaxation spreads it.
        Returns (positions, how many of them fill holes).
        """
        lo = lay.band[0]
        out = []
        tree = S.kd_tree(mine) if len(mine) else None  # both passes test against the layer
        for pts, gap in ((holes, SHEET_GAP), (cand, MIN_GAP)):
            if pts is None or len(pts) == 0:
                continue
            ref = mine
            g = gap * lay.spacing
            if gap == MIN_GAP:
                self._snap(lay, pts, src)
                # the layer's own particles reject most candidates: that filter first, around
                # the sources, the depth after
                pts = pts[_clear_around(tree, src, pts, g)]
            elif tree is not None:
                # a hole in the sheet counts only the sheet: a deeper particle under it is
                # pushed in by the new one, it does not cover the surface; none comes closer
                # than INNER_MARGIN times the table's inner limit (a hole over a particle
                # sunk 1.7 r deep is 0.36 a from it)
                pts = pts[_clear(tree, pts, INNER_MARGIN * lay.inner)]
                ref = mine[self._sheet(lay, mine)]
                if len(ref) and len(pts):
                    pts = pts[_clear(S.kd_tree(ref), pts, g)]
            pts = pts[self._in_band(lay, pts)]
            for op, og in others:
                if len(pts):
                    pts = pts[_clear(S.kd_tree(op), pts, og)]
            if out and len(pts):
                pts = pts[_clear(S.kd_tree(np.concatenate(out)), pts, g)]
            out.append(pts[S.thin(pts, gap * lay.spacing, seed=int(self.rng.integers(1 << 31)))])
        n_holes = len(out[0]) if holes is not None and len(holes) else 0
        return (np.concatenate(out) if out else np.zeros((0, 3))), n_holes

    def seeds(self, lay, method):
        """Seed positions (a lattice's without its deep core, kept in ``cores``) and which of them
        hold still for good (the lattice standing in for the core)."""
        lo, hi = self.shape.bounds
        if method == "lattice":
            # clipped away from the walls: the growth builds the sheet against them
            p = _lattice_points(lo, hi, lay.spacing, self.dim, self.rng)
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
        p = p[S.thin(p, 6 * lay.spacing, seed=int(self.rng.integers(1 << 31)))]
        return p, np.zeros(len(p), bool)

    def grow(self, lay, method):
        """Seeds, then rounds of creation around the front; sweeps over all particles at the end."""
        seeds, buffer = self.seeds(lay, method)
        self._compacting = True  # a new layer's packing has not been minimised yet
        core = self.cores.get(lay.k, np.zeros((0, 3)))
        corners = self._corner_sites(lay)
        # the corner sites come first: dropped for a random seed near them, they left a
        # 24 x 16 r rectangle a bare corner (coverage p99 1.2 r) in 1 seed of 6
        if len(corners) and len(seeds):
            keep = _clear(S.kd_tree(corners), seeds, MIN_GAP * lay.spacing)
            seeds, buffer = seeds[keep], buffer[keep]
        seeds, buffer = np.concatenate([corners, seeds]), np.concatenate([np.zeros(len(corners), bool), buffer])
        if len(seeds) and method != "lattice":
            keep = S.thin(seeds, MIN_GAP * lay.spacing, priority=np.arange(len(seeds), 0, -1))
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
            cand = _candidates(src, mult, lay.spacing, self.dim, self.rng)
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


def _material_for(plan: LayerPlan, material):
    from .targets import default_material

    if material is None:
        return default_material(plan.radii, plan.dimension)
    if material.ntypes != plan.layers or not np.allclose(material.radii, plan.radii, rtol=1e-9):
        raise InvalidInput("material radii", material.radii, f"must equal the layer radii {plan.radii}")
    return material


def fill(shape: S.Shape, radius: float | None = None, layers: int = 1, method: str = "growth", *,
         plan: LayerPlan | None = None, material=None, out: str | os.PathLike | None = None,
         max_particles: int = MAX_PARTICLES, force: bool = False, overwrite: bool = False, seed: int = 0,
         relax_steps: int = 60, final_steps: int = 1500, progress: bool = True, samples: int = 20000,
         np: int | None = None) -> Fill:  # noqa: A002 - the name of scenes.run and --np
    """Fill ``shape`` (SI metres) with particles; write and return the run directory's record.

    radius : skin particle radius, m (or give ``plan``);  layers : number of layers (kernel
    included);  method : ``growth`` (seeds, paper §4) or ``lattice`` (fcc / hexagonal, then
    gap filling);  material : a ``targets.Material`` for the plan's radii (default:
    ``targets.default_material``);  out : run directory (default: a new temporary one).
    Prints the estimated particle count and memory first; refuses more than
    ``max_particles`` unless ``force``.  np : MPI ranks of the final relaxation (in.lmp
    through ``mpirun``; default: every core from PARALLEL_FROM estimated particles, else 1
    in-process) and of the sweeps of layers that big (fill_sweep.lmp.j2); the rest of the
    growth runs in this process.
    """
    import tempfile

    from . import tables
    from .engine import Simulation, render
    from .rundir import RunDirectory

    if method not in METHODS:
        raise InvalidInput("method", method, f"one of {', '.join(METHODS)}")
    t_start = time.perf_counter()
    dim = shape.dimension
    if plan is None:
        if radius is None or not (math.isfinite(radius) and radius > 0):
            raise InvalidInput("radius", radius, "the skin particle radius in metres, > 0")
        plan = LayerPlan.default(radius, layers, dimension=dim)
    if plan.dimension != dim:
        raise InvalidInput("plan dimension", plan.dimension, f"must match the shape's ({dim})")
    # under-resolution, plan fitting, estimate
    rskin = plan.radii[0]
    probe = S.DepthField(shape, S.probe_spacing(shape, rskin), pad=3 * rskin)
    max_depth = float(probe.values.max())
    if max_depth < rskin:
        lo, hi = shape.bounds
        raise UnderResolved(f"the shape is at most {2 * max_depth:.4g} m thick (extent {[round(float(v), 6) for v in hi - lo]} m) "
                            f"but a skin particle is {2 * rskin:.4g} m wide: nothing fits. Fix: lower --radius below "
                            f"{max_depth:.3g} m, or check the mesh units (a mesh in mm read as m is 1000x too big, "
                            "scale = 0.001)")
    plan, notes = plan.fitted(max_depth)
    material = _material_for(plan, material)
    est = estimate(shape, plan, float(material.extras.get("spacing_over_r0", 0.978)))
    msg = (f"ljw fill: estimated {est['total']} particles ({', '.join(map(str, est['per_layer']))} per layer), "
           f"~{est['memory_bytes'] / 2**20:.0f} MiB")
    if progress:
        print(msg, file=sys.stderr)
    if est["total"] > max_particles and not force:
        raise InvalidInput("radius", rskin, f"the fill would need ~{est['total']} particles (> {max_particles}): raise "
                           "the radius, add layers, or pass force=True (--force) if the memory is there")
    ranks = np if np is not None else (len(os.sched_getaffinity(0)) if est["total"] >= PARALLEL_FROM else 1)
    if not (isinstance(ranks, int) and ranks >= 1):
        raise InvalidInput("np", ranks, "a number of MPI ranks >= 1")
    if probe.spacing <= rskin / 2:
        weak = S.under_resolved(shape, rskin, field_=probe)
    else:  # a grid fine enough would not fit in memory: say so rather than report nothing
        weak = []
        notes.append(f"under-resolution not checked: the probe grid ({probe.spacing:.3g} m) is coarser than r/2")
    warnings = [*notes, *(f"under-resolved: {w}" for w in weak)]
    if progress:
        for w in warnings:
            print(f"ljw fill: warning: {w}", file=sys.stderr)

    rd = RunDirectory.create(out if out is not None else tempfile.mkdtemp(prefix="ljw_fill_"), overwrite=overwrite)
    inputs = dict(radius=rskin, layers=plan.layers, method=method, shape=type(shape).__name__, seed=seed,
                  relax_steps=relax_steps, final_steps=final_steps, ranks=ranks)
    rd.begin("fill", inputs, plan=plan.to_dict(), estimate=est, scales=material.scales.to_dict(),
             material=material.to_dict(), warnings=warnings,
             under_resolved=[w.to_dict() for w in weak],
             repairs=list(getattr(shape, "repairs", ())))
    try:
        record = _run_fill(rd, shape, plan, material, method, seed, relax_steps, final_steps, progress, render,
                           Simulation, tables, ranks, probe)
        model = replace(record.pop("object"), units="lj").to_si(material.scales)  # interim  # object.data, as the polish read it last
        t_acc = time.perf_counter()
        acc = accuracy(shape, model, plan, samples=samples)
        acc["misses"] = acceptance(acc)
        timings = dict(record["timings"], accuracy_s=time.perf_counter() - t_acc,
                       total_s=time.perf_counter() - t_start)
        rd.set_status("complete", accuracy=acc, timings=timings, rounds=record["rounds"], natoms=len(model),
                      boundary=record["boundary"])
    except BaseException as exc:
        rd.set_status("interrupted" if isinstance(exc, KeyboardInterrupt) else "failed",
                      error=f"{type(exc).__name__}: {exc}")
        raise
    return Fill(model, material, plan, acc, method, rd.path, timings, tuple(warnings))


def _run_fill(rd, shape, plan, material, method, seed, relax_steps, final_steps, progress, render, Simulation, tables,
              ranks, probe):
    """Grow every layer in LAMMPS in-process, write grown.data and in.lmp, run in.lmp, polish.  ``probe``:
    the shape's depth field of the resolution checks (SI), a mesh's depths while it fills.  Returns
    the manifest's records and ``object``: object.data's model (reduced units)."""
    sc = material.scales
    L = sc.length
    dim = shape.dimension
    K = plan.layers
    rs = shape.scaled(1.0 / L)
    pr = plan.scaled(1.0 / L)
    rng = np.random.default_rng(seed)
    tab = tables.write_tables(material, rd.path, barrier=TABLE_BARRIER)
    in_process_tab = tab.threaded() if ranks > 1 else tab  # its decks thread (templates/_common.j2)
    spacing_ratio = float(material.extras.get("spacing_over_r0", 1.0))
    rmax = max(pr.radii)
    rc_max = max(p.rc for _, _, p in material.pairs) / L
    lays = []
    for k in range(K):
        p = material.pair(k + 1, k + 1)
        eps = p.epsilon / sc.energy
        r0 = p.r0 / L
        deepest = pr.band(k)[1] + pr.radii[k + 1] if k + 1 < K else math.inf
        cross = {j: spacing_ratio * material.pair(k + 1, j).r0 / L for j in range(k + 2, K + 1)}
        lays.append(_Layer(k, pr.radii[k], material.masses[k] / sc.mass, spacing_ratio * r0, pr.band(k), eps,
                           p.potential.stiffness * L**2 / sc.energy, deepest, cross, rc_max + NEIGHBOR_SKIN * rmax,
                           _wall_depth(p, material.extras.get("packing", lattice.default_packing(dim))) / sc.energy,
                           next(t.inner for t in tab.sections if t.i == t.j == k + 1)))
    lo, hi = rs.bounds
    pad = 2 * rmax + rc_max
    box = np.array([lo - pad, hi + pad])
    if dim == 2:
        box[:, 2] = (-0.5, 0.5)
    boundary = "f f p" if dim == 2 else "f f f"
    csg = isinstance(rs, S.CSG)
    t0 = time.perf_counter()
    # boundaries
    region_cmds, walls_info, boundary_info = [], None, {}
    surface_walls = None  # the input surface's wall particles (meshes, polygons): walls.data, the polish
    layer_regions = []
    if csg:
        outer = rs.region_commands("ljw_s0")
        region_cmds += outer
        outer_id = outer[-1].id
        for k in range(K):
            # a layer grows inside its own separation, onto the inner layers grown before it
            if k == 0:
                layer_regions.append(outer_id)
                continue
            sub = rs.offset(pr.band(k)[0]).region_commands(f"ljw_l{k + 1}")
            region_cmds += sub
            layer_regions.append(sub[-1].id)
        boundary_info = dict(kind="fix wall/region", exact_offsets=bool(rs.offset(pr.radii[0]).exact_offset))
        nwall = 0
    else:
        nwall = K  # wall surface s at depth b_s: the outer boundary of layer s while it grows
    ntypes = K + nwall
    # meshes: a sampled depth field stands in for the exact (slow) distance while growing, the one
    # the resolution checks sampled (r/4 .. r/2, 5e5 nodes at most)
    fast = probe.scaled(1.0 / L, rs) if isinstance(rs, S.Mesh) else rs
    if not csg:
        field_ = (fast if isinstance(fast, S.DepthField) else S.DepthField(rs, max(pr.radii[0] / 2, S._grid_spacing(
            rs, max_points=5e5)))) if K > 1 else None
        surf_pts = []
        for s in range(nwall):
            depth_s = 0.0 if s == 0 else pr.depths[s - 1]
            rlay = lays[s].radius
            spacing = WALL_SPACING * rlay
            target = rs if s == 0 else S.Offset(rs, depth_s)
            pts = S.boundary_points(target, spacing) if (s == 0 or field_ is None) else \
                _iso_points(field_, rs, depth_s, spacing, dim)
            surf_pts.append(pts)
        walls_info = _wall_pairs(lays, surf_pts, rs, pr, dim, ntypes)
        # walls.data: the input surface (kept by in.lmp); separations.data: the virtual separations
        surface_walls = _wall_model(surf_pts[:1], K + 1, box, dim)
        write_data(surface_walls, rd.file("walls.data"), Scales(dimension=dim), ntypes=ntypes)
        if nwall > 1:
            write_data(_wall_model(surf_pts[1:], K + 2, box, dim), rd.file("separations.data"),
                       Scales(dimension=dim), ntypes=ntypes)
        boundary_info = dict(kind="wall particles", per_surface=[len(p) for p in surf_pts],
                             spacing_over_radius=WALL_SPACING)
    t_setup = time.perf_counter() - t0
    from tqdm import tqdm

    est_total = None
    bar = tqdm(total=est_total, unit=" particles", desc="ljw fill", disable=not progress, file=sys.stderr)
    lammps_time = 0.0
    try:
        sim = Simulation(rd.path, log="log.fill.lammps")
        t1 = time.perf_counter()
        groups = [f"ljw_layer{k + 1}" for k in range(K)]
        setup = render("fill_grow.lmp.j2", title="ljworkflow fill (in-process growth)", scales=sc, dimension=dim,
                       boundary=boundary, box=box, ntypes=ntypes, groups=groups, tables=in_process_tab,
                       walls=walls_info, separations="separations.data" if (not csg and nwall > 1) else None,
                       neighbor_skin=NEIGHBOR_SKIN * rmax, region_cmds=region_cmds, thermo_every=100000,
                       threads=ranks)
        sim.commands(setup)
        lammps_time += time.perf_counter() - t1
        grower = _Grower(sim, fast, pr, lays, dim, rng, bar, relax_steps)
        active: list[str] = []
        per_layer = {}
        for lay in reversed(lays):  # kernel first
            k = lay.k
            excl = _exclusions(K, nwall, active_layer=k, csg=csg)
            walls = [_region_wall(f"ljw_wall{k + 1}", "ljw_mobile", layer_regions[k], lay, outer=k == 0)] if csg else []
            omega = math.sqrt(lay.stiffness / lay.mass)
            damping = dict(xmax=0.1 * lay.radius, gamma=lay.mass * omega, dt=DT_FACTOR * 0.1 / omega)
            text = render("fill_layer.lmp.j2", unfix=active, exclude=excl, walls=walls, dimension=dim, **damping)
            t1 = time.perf_counter()
            sim.commands(text)
            lammps_time += time.perf_counter() - t1
            active = [w["id"] for w in walls] + ["ljw_move", "ljw_damp"] + (["ljw_2d"] if dim == 2 else [])
            grower.minimisation = dict(dmax=0.1 * lay.radius, etol=SWEEP_ETOL, iterations=SWEEP_ITERATIONS)
            grower.parallel = (ranks, dict(
                title=f"ljworkflow fill: sweep relaxation of layer {k + 1}", scales=sc, dimension=dim,
                boundary=boundary, state=SWEEP_STATE, tables=tab, walls=walls_info, neighbor_skin=NEIGHBOR_SKIN * rmax,
                exclude=excl, region_cmds=region_cmds, region_wall_fixes=walls, output=SWEEP_OUT, **damping)) \
                if ranks > 1 else None
            per_layer[k + 1] = grower.grow(lay, method)
        lammps_time += grower.lammps_time
        # grown.data: the object particles as grown, all types declared for in.lmp
        x, t = sim.gather("x"), sim.gather("type")
        sim.close()
    finally:
        bar.close()
    # the lattice cores, kept outside LAMMPS while the layers grew, join the object
    cores = [(c, k + 1) for k, c in sorted(grower.cores.items()) if len(c)]
    keep = t <= K
    x = np.concatenate([c for c, _ in cores] + [x[keep]])
    t = np.concatenate([np.full(len(c), ty) for c, ty in cores] + [t[keep]])
    radii = np.array([lays[i - 1].radius for i in t])
    masses = np.array([lays[i - 1].mass for i in t])
    grown = ParticleModel(x, radii, t, masses, box=box, dimension=dim)
    write_data(grown, rd.file("grown.data"), Scales(dimension=dim), ntypes=ntypes,
               title="ljworkflow fill: layers as grown, before the final relaxation")
    # in.lmp: separations removed, cross-layer pairs on, relaxed against the input surface
    rw = []
    if csg:
        rw = [_region_wall(f"ljw_wall{k + 1}", f"ljw_t{k + 1}", outer_id, lays[k], outer=True) for k in range(K)]
        final_regions = outer
        final_walls = None
    else:
        final_regions = []
        # only the input surface's walls (type K + 1) act on the skin; separations are gone
        final_walls = dict(walls_info, coeffs=[c if c["j"] == K + 1 else dict(c, epsilon=0)
                                               for c in walls_info["coeffs"]])
    excl = [] if csg else [(i, j) for i in range(K + 1, ntypes + 1) for j in range(i, ntypes + 1)]
    relax = dict(title="ljworkflow fill: final relaxation of all layers", scales=sc, dimension=dim,
                 boundary=boundary, grown="grown.data", nobject=K,
                 groups=[dict(id=f"ljw_t{k + 1}", type=k + 1) for k in range(K)], tables=tab, walls=final_walls,
                 neighbor_skin=NEIGHBOR_SKIN * rmax, exclude=excl, region_cmds=final_regions, region_wall_fixes=rw,
                 dmax=0.1 * min(pr.radii), etol=FINAL_ETOL, ftol=1e-6, thermo_every=max(final_steps // 10, 1),
                 steps=final_steps, output="object.data", polish=False, threads=1)
    deck = render("fill_relax.lmp.j2", **relax)
    from .rundir import atomic_write_text

    atomic_write_text(rd.file("in.lmp"), deck)

    in_lammps = _Stopwatch()

    def final_relaxation():
        with in_lammps:
            if ranks > 1:
                from .engine import run_mpirun

                run_mpirun(rd.path, ranks=ranks)
            else:
                with Simulation(rd.path) as sim:
                    sim.file("in.lmp")

    t1 = time.perf_counter()
    final_relaxation()
    n_surface = int(min(4e6, max(POLISH_MIN_SAMPLES,
                                 POLISH_SAMPLES * _surface_measure(rs, dim) / lays[0].spacing ** (dim - 1))))
    surface = _polish_samples(rs, n_surface, seed=int(rng.integers(1 << 31)))

    def polish_setup(grown, walls_file):
        return render("fill_relax.lmp.j2", **dict(relax, grown=grown, polish=True, threads=ranks,
                                                  tables=in_process_tab,
                                                  walls=final_walls and dict(final_walls, file=walls_file),
                                                  title="ljworkflow fill: the skin's polish, a sub-system"))

    polished, relaxed = _polish(rd, Simulation, polish_setup, surface_walls, rs, fast, lays, dim, ntypes, surface,
                                rng, final_relaxation, in_lammps,
                                cutoffs=(rc_max, walls_info["cutoff"] if walls_info else 0.0))
    t_final = time.perf_counter() - t1
    lammps_time += in_lammps.seconds  # the polish's searches are Python
    python_grow = sum(r["python_s"] for r in grower.rounds)
    timings = dict(setup_s=t_setup, lammps_s=lammps_time, python_candidates_s=python_grow, final_relax_s=t_final,
                   final_ranks=ranks)
    return dict(timings=timings, rounds=dict(count=len(grower.rounds), per_layer=per_layer,
                                             created=[r["created"] for r in grower.rounds],
                                             lattice_core={k + 1: len(c) for k, c in grower.cores.items()},
                                             sweeps={k + 1: g for k, g in sorted(grower.gains.items())},
                                             polished=polished),
                boundary=boundary_info, object=relaxed)


class _Stopwatch:
    """Seconds inside LAMMPS, summed over the ``with`` blocks that call it."""

    seconds = 0.0

    def __enter__(self):
        self._t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.seconds += time.perf_counter() - self._t0


def _polish(rd, Simulation, setup, walls, shape, depth, lays, dim, ntypes, surface, rng, final_relaxation,
            in_lammps, cutoffs):
    """The skin's polish after in.lmp: sunk skin particles raised or removed (:func:`_sunk_skin`),
    voids filled (:func:`_voids`), each change relaxed where it is; then in.lmp again from the
    polished grown.data, so that in.lmp alone still turns grown.data into object.data.

    The changes relax in-process, in a sub-system (:func:`_relaxed_near`): the atoms within
    ACTIVE_RANGE spacings of a change move to a local minimum (the sweeps' CG), the others
    within their interaction range hold, and pairs of two still atoms are out of the lists, so
    the energy tolerance is one of the energy near the changes.  in.lmp's is one of the whole
    object's: rerun for a few changes at 100k particles it stopped after 1-3 iterations with the
    new particles where they were put (a growth fill of the scan-like mesh: 6 passes, never
    clean).  Each round: at most POLISH_PASSES passes, until one finds nothing, then in.lmp;
    POLISH_ROUNDS rounds at most, while in.lmp's result has sunk particles.  The state before
    the polish comes back if the last rerun leaves more defects than it had (a crowded sheet,
    where a raised particle pushes another down).  ``setup(grown, walls file)``: fill_relax.lmp.j2
    in polish mode; ``walls``: the input surface's wall particles (reduced units), None for CSG;
    ``cutoffs``: the pairs' and the wall pairs' longest.
    ``in_lammps`` times the LAMMPS calls (the searches are Python).  Returns (the manifest's
    ``rounds.polished``: particles raised, removed, created in voids; in.lmp reruns; sunk
    particles and voids the last of them left;  object.data's model as read, reduced units)."""
    from .rundir import atomic_write_text

    spacings, radii, masses = (np.array([getattr(lay, a) for lay in lays]) for a in ("spacing", "radius", "mass"))
    raised_ids = np.zeros(0, np.int64)  # ids of the particles raised so far
    removed = np.zeros((0, 3)), np.zeros(0, np.int64)  # sites and types of the particles removed so far
    searched = None  # (ids, positions) at the last void search

    def defects(ids, x, types):
        """(sunk, voids found, (indices of the sunk that rise, where to, indices of those that go, voids,
        their types))."""
        nonlocal searched
        sunk, up, raised, gone = _sunk_skin(shape, x, types == 1, lays[0].radius, lays[0].spacing, surface, ids)
        # one raised before and sunk again sits in a site the relaxation keeps, room above it or
        # not (the scan-like mesh at 20k: one particle raised in each of 6 passes, 0.28 d each time): it goes
        again = np.isin(ids[up], raised_ids)
        up, raised, gone = up[~again], raised[~again], np.concatenate([gone, up[again]])
        y = x.copy()
        y[up] = raised
        # voids around the raised particles; those going, and those gone before, still block their
        # sites (the ring around them covers the surface there).  After the first search, only
        # around the particles new or moved since (SWEEP_MOVED): 48 around each of 112k took 5 s
        around = _moved(searched, ids, y, SWEEP_MOVED * spacings[types - 1])
        searched = (ids, y)
        voids, void_types = _voids(depth, np.concatenate([y, removed[0]]), np.concatenate([types, removed[1]]),
                                   lays, dim, rng, np.concatenate([around, np.zeros(len(removed[1]), bool)]))
        return sunk, len(voids), (up, raised, gone, voids, np.asarray(void_types, int))

    def relaxed_object():  # in id order (read_data's), velocities zero after the minimisation
        return read_data(rd.file("object.data"), Scales(dimension=dim), velocities=False)

    relaxed = first = relaxed_object()
    sunk, nvoids, change = defects(relaxed.ids, relaxed.positions, relaxed.types)
    if sunk + nvoids == 0:
        return dict(raised=0, removed=0, voids_filled=0, reruns=0, sunk_left=0, voids_left=0), relaxed
    before = (sunk, nvoids), {name: rd.file(name).read_text() for name in ("grown.data", "object.data", "log.lammps")}
    polished = np.zeros(3, int)
    reruns = 0
    near = _sub_system(rd, setup, walls, lays, ntypes, cutoffs, in_lammps)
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
                                      box=model.box, dimension=dim)
                model = _relaxed_near(sim, model, sites, **near)
                sunk, nvoids, change = defects(model.ids, model.positions, model.types)
                if sunk + nvoids == 0:
                    break
            write_data(model, rd.file("grown.data"), Scales(dimension=dim), ntypes=ntypes,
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


def _sub_system(rd, setup, walls, lays, ntypes, cutoffs, in_lammps) -> dict:
    """The keywords of :func:`_relaxed_near` for a fill (:func:`_polish`'s arguments): the atoms
    within ACTIVE_RANGE spacings of a change move, and the halo reaches a cutoff and one spacing
    (the way a mobile atom may travel) beyond them."""
    from .engine import render

    spacing = max(lay.spacing for lay in lays)
    reach = ACTIVE_RANGE * spacing
    return dict(rd=rd, setup=setup, walls=walls, nobject=len(lays), ntypes=ntypes, reach=reach,
                halo=(reach + cutoffs[0] + spacing, reach + cutoffs[1] + spacing), regroup=render("fill_mobile.lmp.j2"),
                minimise=render("fill_minimise.lmp.j2", dmax=0.1 * min(lay.radius for lay in lays), etol=SWEEP_ETOL,
                                iterations=SWEEP_ITERATIONS), in_lammps=in_lammps)


def _relaxed_near(sim, model, sites, *, rd, setup, walls, nobject, ntypes, reach, halo, regroup, minimise,
                  in_lammps):
    """``model`` (reduced units, id order) with its atoms within ``reach`` of ``sites`` moved to a
    local minimum (fill_minimise.lmp.j2), the rest where it was.

    LAMMPS holds only a sub-system (POLISH_STATE, POLISH_WALLS): those atoms, and the atoms and
    wall particles within ``halo`` (object, walls) of the sites, still: reach, the cutoff and a
    spacing the mobile ones may travel.  Still-still pairs are out of the lists, so its energy,
    forces and minimum are the whole object's; a minimisation over the whole scan-like mesh at
    100k (231k atoms with the walls) took 5 s for 60 iterations, most of it neighbour builds over
    atoms that never move.  ``sim`` is cleared and set up anew."""
    tree = S.kd_tree(sites)
    d = tree.query(model.positions, distance_upper_bound=halo[0], workers=cores())[0]
    sub = model.select(np.isfinite(d))
    write_data(sub, rd.file(POLISH_STATE), Scales(dimension=model.dimension), ntypes=ntypes,
               title="ljworkflow fill: the polish's sub-system", scratch=True)
    if walls is not None:
        w = walls.select(np.isfinite(tree.query(walls.positions, distance_upper_bound=halo[1], workers=cores())[0]))
        write_data(w, rd.file(POLISH_WALLS), Scales(dimension=model.dimension), ntypes=ntypes,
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


class _SurfaceSamples:
    """The polish's surface samples for :func:`_sunk_skin`: ``points`` (n, 3); ``off``, how far they
    may lie off the surface; ``near``, per sample, the id of a skin particle that was nearer than
    the sunk search's bound at the last search (FAR: none; UNSEEN: no search yet)."""

    FAR, UNSEEN = -1, -2

    def __init__(self, points: np.ndarray, off: float):
        self.points, self.off = points, off
        self.near = np.full(len(points), self.UNSEEN, np.int64)


def _polish_samples(shape: S.Shape, n: int, seed: int) -> _SurfaceSamples:
    """n surface samples for the polish: meshes and polygons are sampled on the surface, CSG shapes
    through a projected marching-cubes surface (``off`` says how far from it)."""
    points = S.surface_samples(shape, n, seed=seed)
    return _SurfaceSamples(points, 0.0 if isinstance(shape, (S.Mesh, S.Polygon)) else
                           float(np.abs(shape.depth(points)).max()))


def _sunk_skin(shape, x, skin, radius, spacing, surface, ids=None):
    """The skin particles sunk under a hole of the sheet, and what becomes of them.

    Sunk: outermost (the nearest centre of some ``surface`` sample, to POLISH_MARGIN) yet deeper
    than the outer-layer target (``surface``: :class:`_SurfaceSamples`).  Where every other
    particle is POLISH_ROOM spacings away or more on the contact surface (depth ``radius``) above
    it, a sunk particle moves there; else the hole is a window the ring of sheet particles around
    it leaves, too small for a particle, and the one under it goes: it sits in a site the final
    relaxation keeps (scan-like mesh: 0.85 a of room above, five ring neighbours at 0.94-0.99 a;
    raised onto the contact surface, with the ring pushed out to MIN_GAP or not, it sank back
    into the same site), and the ring covers the surface there.  ``ids`` (ascending, one per
    row of ``x``): the particles' ids, to reuse the last search's (``surface.near``).  Returns
    (how many are sunk, indices into ``x`` of those that move, their positions, indices of
    those that go)."""
    sk = np.flatnonzero(skin)
    k = min(POLISH_NEAREST, len(sk))
    samples = surface.points
    deep = (1 + 2 * TARGETS["outer_gap"]) * radius
    tree = S.kd_tree(x[sk])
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
                kept[lo + at] = S.row_norm(samples[lo + at] - x[sk[j[at]]]) < bound

            S.in_threads(part, len(samples), 1 << 18)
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
        raised = S.project(shape, x[sunk], radius, steps=3, depths=depth[depth > deep])
    near, _ = S.kd_tree(np.delete(x, sunk, axis=0)).query(raised, workers=cores())
    room = np.isfinite(raised).all(axis=1) & (near >= POLISH_ROOM * spacing)
    up = np.flatnonzero(room)
    up = up[S.thin(raised[up], POLISH_ROOM * spacing)]
    return len(sunk), sunk[up], raised[up], sunk[~room]


def _moved(prev, ids, x, distance):
    """(n,) bool: the atoms (``ids`` ascending, positions ``x``) new or moved more than ``distance``
    (scalar or per atom) since ``prev`` = (ids ascending, positions); all when ``prev`` is None."""
    moved = np.ones(len(x), bool)
    if prev is not None and len(prev[0]):
        pid, px = prev
        j = np.minimum(np.searchsorted(pid, ids), len(pid) - 1)
        same = pid[j] == ids
        moved[same] = S.row_norm(x[same] - px[j[same]]) > np.broadcast_to(distance, moved.shape)[same]
    return moved


def _voids(depth, x, types, lays, dim, rng, around=None):
    """Sites of the relaxed object where a particle of a layer fits: in its band, MIN_GAP
    times the pair's spacing from every particle (a_ij = (a_i + a_j) / 2: r0 = r_i + r_j), one
    spacing from one of its own.  in.lmp's minimisation can open a void the sweeps never saw
    (a fin along a slab, lattice with two sweeps: deep hole 2.30 r); the polish fills it and
    runs in.lmp again.  Candidates only around the particles ``around`` (bool; default all): a
    void opens only where particles moved since the last search.  Returns (positions (n, 3),
    types (n,))."""
    trees = {lay.k + 1: S.kd_tree(x[types == lay.k + 1]) for lay in lays if (types == lay.k + 1).any()}
    around = np.ones(len(x), bool) if around is None else around
    out, kinds = [], []
    for lay in lays:
        if lay.k + 1 not in trees:
            continue
        src = x[(types == lay.k + 1) & around]
        cand = _candidates(src, 2 * DIRECTIONS[dim], lay.spacing, dim, rng)
        cand = cand[_clear_around(trees[lay.k + 1], src, cand, MIN_GAP * lay.spacing)]
        for j in sorted(set(trees) - {lay.k + 1}):
            if len(cand):
                cand = cand[_clear(trees[j], cand, MIN_GAP * (lay.spacing + lays[j - 1].spacing) / 2)]
        if len(cand):
            d = depth.depth(cand)
            cand = cand[(d >= lay.band[0] + BAND_MARGIN * lay.radius) & (d <= lay.deepest)]
        if len(cand):
            cand = cand[S.thin(cand, MIN_GAP * lay.spacing, seed=int(rng.integers(1 << 31)))]
        out.append(cand)
        kinds.append(np.full(len(cand), lay.k + 1))
    if not out:
        return np.zeros((0, 3)), np.zeros(0, int)
    return np.concatenate(out), np.concatenate(kinds)


def _region_wall(fix_id, group, region, lay, outer):
    """fix wall/region of a layer: attractive lj126 (minimum at one radius) on the input surface,
    purely repulsive harmonic (zero beyond one radius) on a virtual separation, so an inner
    layer is not held in tension by it and stays put when it is removed."""
    if outer:
        sigma = lay.radius / 2 ** (1 / 6)
        return dict(id=fix_id, group=group, region=region, style="lj126", epsilon=lay.wall_depth,
                    sigma=sigma, cutoff=2.5 * sigma)
    return dict(id=fix_id, group=group, region=region, style="harmonic", epsilon=lay.stiffness / 2,
                sigma=lay.radius, cutoff=lay.radius)


def _wall_depth(pair, packing) -> float:
    """The input surface's well depth for a layer of ``pair``: the binding a particle of a
    close-packed surface misses, unrelaxed (lattice.extraction_energy bulk minus surface), SI."""
    return (lattice.extraction_energy(pair.potential, pair.rc, packing, "bulk")
            - lattice.extraction_energy(pair.potential, pair.rc, packing, "surface"))


def _iso_points(field_, shape, level, spacing, dim):
    """Wall points on the separation ``depth == level`` from the shared depth field."""
    iso = field_.iso(level)
    if iso is None:
        return np.zeros((0, 3))
    if dim == 2:
        return S.project(shape, S._polyline_points(iso, spacing), level)
    return S.project(shape, S.subdivided_vertices(iso, spacing), level)


def _wall_model(surfaces, first_type, box, dim):
    pts = [p for p in surfaces]
    types = np.concatenate([np.full(len(p), first_type + s) for s, p in enumerate(pts)]) if pts else np.zeros(0, int)
    x = np.concatenate(pts) if pts else np.zeros((0, 3))
    return ParticleModel(x, np.full(len(x), 0.05), types, np.ones(len(x)), box=box, dimension=dim)


def _wall_pairs(lays, surf_pts, shape, plan, dim, ntypes):
    """lj/cut coefficients between layer types and wall types: minimum one radius from the surface."""
    K = len(lays)
    coeffs = []
    cut = 0.0
    for s, pts in enumerate(surf_pts):
        w = K + 1 + s
        target = shape if s == 0 else S.Offset(shape, plan.depths[s - 1])
        measure = _surface_measure(target, dim)
        rho = len(pts) / measure if measure > 0 else 0.0
        for k in range(K):
            lay = lays[k]
            if k == s and rho > 0:
                h_min, depth1 = _wall_integral(dim, WALL_CUT)
                sigma = lay.radius / h_min
                eps = lay.wall_depth / (depth1 * rho * sigma ** (dim - 1))
                rc = WALL_CUT * sigma
                if s > 0:  # a separation only repels (WCA cut): no force beyond one radius
                    sigma = lay.radius / 2 ** (1 / 6)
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


def _wall_integral(dim: int, cut: float) -> tuple[float, float]:
    """Minimum position h / sigma and depth / (eps rho sigma^(D-1)) of a plane (3D) or line (2D)
    of LJ 12-6 points of density rho, pairs cut and shifted at ``cut`` sigma."""
    from scipy.integrate import quad
    from scipy.optimize import minimize_scalar

    lj = lambda r: 4 * (r**-12 - r**-6) - 4 * (cut**-12 - cut**-6)  # noqa: E731

    def energy(h):
        if h >= cut:
            return 0.0
        if dim == 3:  # rings: dA = 2 pi r dr
            return 2 * math.pi * quad(lambda r: lj(r) * r, h, cut)[0]
        return 2 * quad(lambda u: lj(math.hypot(h, u)), 0, math.sqrt(cut**2 - h**2))[0]

    res = minimize_scalar(energy, bounds=(0.8, min(cut, 1.5)), method="bounded", options=dict(xatol=1e-10))
    return float(res.x), float(-res.fun)


def _surface_measure(shape, dim):
    base, level = S._base_and_level(shape)
    if level == 0 and isinstance(base, S.Mesh):
        return base.area
    if level == 0 and isinstance(base, S.Polygon):
        return base.perimeter
    iso = S.DepthField(base, S._grid_spacing(base, max_points=2e5)).iso(level)
    if iso is None:
        return 0.0
    if dim == 3:
        return float(iso.area)
    return float(sum(np.linalg.norm(np.diff(c, axis=0), axis=1).sum() for c in iso))


def _exclusions(K, nwall, active_layer, csg):
    """Type pairs left out of the neighbour lists while layer ``active_layer`` grows."""
    c = active_layer + 1
    keep = {(c, j) for j in range(c, K + 1)}  # itself and the inner layers it grows onto
    if not csg:
        keep.add((c, K + 1 + active_layer))  # its outer separation (the surface for the skin)
    n = K + nwall
    return [(i, j) for i in range(1, n + 1) for j in range(i, n + 1) if (i, j) not in keep]
