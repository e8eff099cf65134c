"""The fill (paper §4): plan, growth of every layer in LAMMPS, final relaxation, polish, accuracy.

:func:`fill` checks the shape's resolution, fits the layer plan and estimates the fill, then
:func:`_run_fill` grows the layers in-process (:class:`~ljworkflow.filling.grow.Grower`) against
their boundaries (:mod:`~ljworkflow.filling.walls`) and ends with ``in.lmp``: separations
removed, every layer relaxed together with the cross-layer pairs (``r0 = r_i + r_j``) against
the input surface by energy minimisation (damped dynamics would let the small skin particles
flow into the kernel's surface pockets: with ``eps_ij ~ r0_ij^D`` the cross bonds are the
strongest), ``object.data`` written.  The deck is standalone (``mpirun -np N lmp -in in.lmp``
redoes it).  The polish (:mod:`~ljworkflow.filling.polish`) follows; the accuracy figures
(:mod:`~ljworkflow.filling.accuracy`) go into the manifest.

Under-resolved regions (thin walls, narrow gaps, sharp edges, a mesh at the wrong scale) are
measured before filling: a shape that cannot hold one skin particle raises
:class:`~ljworkflow.errors.UnderResolved`; local regions go into the manifest as warnings (the
fill is still useful, and the user sees where and how thin).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import geometry as G
from .. import lattice, tables
from ..engine import Simulation, render, run_mpirun
from ..errors import InvalidInput, RunInterrupted, UnderResolved
from ..particles import ParticleModel, read_data, write_data
from ..rundir import RunDirectory, atomic_write_text, missed_figures, read_manifest
from ..targets import SHELL_MARGIN, Material, default_material, shell_safe_cutoff
from ..units import Scales
from .accuracy import acceptance, accuracy
from .crystal import complete_surface, crystal_fill
from .grow import SWEEP_ETOL, SWEEP_ITERATIONS, SWEEP_OUT, SWEEP_STATE, Grower
from .plan import PARALLEL_FROM, Layer, LayerPlan, estimate, surface_measure
from .polish import POLISH_MIN_SAMPLES, POLISH_SAMPLES, polish, polish_samples
from .release import (RELEASE_ETOL, RELEASE_VOLUME_TOLERANCE, RELEASED, best_fill, next_offset, release,
                      release_figures, released_shape, released_volume)
from .walls import WALL_SPACING, exclusions, iso_points, region_wall, wall_depth, wall_model, wall_pairs

#: The fill methods: growth from seeds (paper §4), an fcc / hexagonal lattice then gap filling
#: (both held by walls), or the material's crystal carved and completed free (one layer).
METHODS = ("growth", "lattice", "crystal")
#: Refuse fills estimated above this many particles unless ``force=True``.
MAX_PARTICLES = 1_000_000
#: The fill's pair table reaches down to this many binding energies above the minimum (scenes:
#: tables.INNER_BARRIER = 50, 0.71 r0 for 12-6).  Sheet holes are filled grow.SHEET_GAP = 0.7 a =
#: 0.68 r0 from the sheet, ~50 binding energies up already, and the relaxation pushes such pairs
#: apart: at 50 every fill with a table (any pair not 12-6) stopped at once with "Pair distance
#: < table inner cutoff".  4000 puts the limit at 0.5 r0 for 12-6, and costs the table ~6 % more
#: points (its error is controlled from 0.85 r0 out).  No particle is created closer to another
#: than grow.INNER_MARGIN times that limit.
TABLE_BARRIER = 4000.0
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


@dataclass(frozen=True, eq=False)
class Fill:
    """Result of a fill: the particle model (SI), its material, layers and accuracy figures.

    Attributes
    ----------
    model : ParticleModel
        The filled object, SI: ``positions`` (n, 3), ``radii`` (n,), ``types`` (n,), 1 = skin.
    material : ljworkflow.targets.Material
        Its pairs and masses.
    plan : LayerPlan
        Its layers (as fitted to the shape).
    accuracy : dict
        :func:`~ljworkflow.filling.accuracy.accuracy`'s figures of the model held by its walls,
        with ``misses``.
    method : str
        One of :data:`METHODS`.
    run_dir : Path or None
        The run directory.
    timings : dict
        Seconds per stage.
    warnings : tuple of str
        The notes and under-resolved regions reported before filling.
    released : ParticleModel or None
        The model minimised free of its walls as a scene first does (released.data, SI).
    accuracy_released : dict or None
        The released model's figures, with ``release`` (:func:`release_figures`) and ``misses``
        (the fill's acceptance: these, and the release's own).
    """

    model: ParticleModel
    material: object
    plan: LayerPlan
    accuracy: dict
    method: str
    run_dir: Path | None = None
    timings: dict = field(default_factory=dict)
    warnings: tuple = ()
    released: ParticleModel | None = None
    accuracy_released: dict | None = None


def load_fill(run_dir: str | os.PathLike) -> Fill:
    """Read a complete fill run directory back (``object.data`` + ``manifest.json``).

    Parameters
    ----------
    run_dir : path-like
        A fill's run directory, status complete.

    Returns
    -------
    Fill
        Its model in SI units, material, plan, accuracy, method, timings and warnings.
    """
    run_dir = Path(run_dir)
    m = read_manifest(run_dir)
    if m.get("kind") != "fill" or m.get("status") != "complete":
        raise InvalidInput("fill run directory", str(run_dir),
                           f"holds a {m.get('kind')} job with status {m.get('status')}; run `ljw fill` first")
    material = Material.from_dict(m["material"])
    scales = Scales.from_dict(m["scales"])
    model = read_data(run_dir / "object.data", scales)
    released = read_data(run_dir / RELEASED, scales) if (run_dir / RELEASED).exists() else None
    return Fill(model, material, LayerPlan.from_dict(m["plan"]), m["accuracy"], m["inputs"]["method"], run_dir,
                m.get("timings", {}), tuple(m.get("warnings", ())), released, m.get("accuracy_released"))


def _material_for(plan: LayerPlan, material, method: str, notes: list):
    """The fill's material: the given one, or the default, its cutoff between the lattice's
    shells for a lattice or crystal fill (:func:`~ljworkflow.targets.shell_safe_cutoff`); a note
    when it moved, or when a given one's cutoff sits near a shell."""
    lattice_like = method in ("lattice", "crystal")
    if material is None:
        material = default_material(plan.radii, plan.dimension)
        safe = shell_safe_cutoff(material) if lattice_like else material
        if safe is not material:
            p, q = material.pair(1, 1), safe.pair(1, 1)
            notes.append(f"cutoff moved from {p.rc / p.r0:.4g} r0 ({100 * material.extras['shell_margin']:.1f} % from a "
                         f"neighbour shell of the {material.packing}) to {q.rc / q.r0:.4g} r0, between shells (eta_c "
                         f"{material.eta_c:g} -> {safe.eta_c:.3g}): the same bonds in the lattice, the same E; a "
                         "strain no longer carries a whole shell across it")
        return safe
    if material.ntypes != plan.layers or not np.allclose(material.radii, plan.radii, rtol=1e-9):
        raise InvalidInput("material radii", material.radii, f"must equal the layer radii {plan.radii}")
    if lattice_like and material.extras.get("shell_margin", 1.0) < SHELL_MARGIN:
        notes.append(f"the material's cutoff is {100 * material.extras['shell_margin']:.1f} % from a neighbour shell of "
                     f"the {material.packing}: a strain that large carries the whole shell across it (a compressed "
                     "block loses its stiffness); targets.shell_safe_cutoff(material) moves it between shells")
    return material


def fill(shape: G.Shape, radius: float | None = None, layers: int = 1, method: str = "growth", *,
         plan: LayerPlan | None = None, material=None, out: str | os.PathLike | None = None,
         max_particles: int = MAX_PARTICLES, force: bool = False, overwrite: bool = False, seed: int = 0,
         relax_steps: int = 60, final_steps: int = 1500, progress: bool = True, samples: int = 20000,
         ranks: int | None = None, release_corrections: int = 0, surface_completion: bool = False) -> Fill:
    """Fill ``shape`` with particles; write and return the run directory's record.

    Prints the estimated particle count and memory first; refuses more than ``max_particles``
    unless ``force``.  The growth runs in this process; the final relaxation (in.lmp) and the
    sweeps of layers of PARALLEL_FROM particles or more run on ``ranks`` MPI ranks.

    Parameters
    ----------
    shape : Shape
        The object, SI metres (CSG, mesh or polygon).
    radius : float, optional
        Skin particle radius, m (or give ``plan``).
    layers : int
        Number of layers, kernel included (:meth:`LayerPlan.default`).
    method : {"growth", "lattice"}
        Growth from seeds (paper §4) or an fcc / hexagonal lattice, then gap filling.
    plan : LayerPlan, optional
        The layers, instead of ``radius`` and ``layers``.
    material : ljworkflow.targets.Material, optional
        For the plan's radii (default: ``targets.default_material``).
    out : path-like, optional
        Run directory (default: a new temporary one).
    max_particles, force : int, bool
        Refuse fills estimated above ``max_particles`` unless ``force``.
    overwrite : bool
        Replace a complete run directory.
    seed : int
        Every random draw of the fill.
    relax_steps, final_steps : int
        Damped steps after each creation; the final relaxation's most steps.
    progress : bool
        Estimate, warnings and a progress bar on stderr.
    samples : int
        Surface samples of the accuracy figures.
    ranks : int, optional
        MPI ranks (the CLI's ``--np``) of the final relaxation (in.lmp through ``mpirun``) and of
        the sweeps of layers that big (fill_sweep.lmp.j2); default: every core from
        PARALLEL_FROM estimated particles, else 1 in-process.

    release_corrections : int
        Fills again, at most this many times, against the input offset by what the released
        object lost (or gained) in volume beyond RELEASE_VOLUME_TOLERANCE (0, the default: never;
        3D shapes only; offsets from :func:`~ljworkflow.filling.release.next_offset`).  If the
        last fill is further from the input's volume than an earlier one, that one is filled once
        more and kept.
    surface_completion : bool
        Deposit skin particles into the released surface's hollows by the volume it lacks
        (:func:`~ljworkflow.filling.crystal.complete_surface`; 3D; a crystal fill does it
        anyway): released.data then holds them after object.data's particles.  Not the default
        for the walled methods: at ~20k particles it brings their released volume to 0.995-0.999
        and their IoU up by 0.02-0.04, but costs 20-50 s and, on a fin three particles thick,
        opened a 3.4 r hole.

    Returns
    -------
    Fill
        The model (SI), material, plan, accuracy figures, run directory.
    """
    if method not in METHODS:
        raise InvalidInput("method", method, f"one of {', '.join(METHODS)}")
    if not (isinstance(release_corrections, int) and release_corrections >= 0):
        raise InvalidInput("release_corrections", release_corrections, "a whole number >= 0 (0: no refill)")
    if release_corrections and shape.dimension != 3:
        raise InvalidInput("release_corrections", release_corrections, "the release correction fills 3D shapes "
                           "only (a polygon's outward offset is not there yet): use 0 in 2D")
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
    probe = G.DepthField(shape, G.probe_spacing(shape, rskin), pad=3 * rskin)
    max_depth = float(probe.values.max())
    if max_depth < rskin:
        lo, hi = shape.bounds
        raise UnderResolved(f"the shape is at most {2 * max_depth:.4g} m thick (extent {[round(float(v), 6) for v in hi - lo]} m) "
                            f"but a skin particle is {2 * rskin:.4g} m wide: nothing fits. Fix: lower --radius below "
                            f"{max_depth:.3g} m, or check the mesh units (a mesh in mm read as m is 1000x too big, "
                            "scale = 0.001)")
    plan, notes = plan.fitted(max_depth)
    if method == "crystal" and plan.layers != 1:
        raise InvalidInput("method", method, f"a crystal fill is one layer (this is {plan.layers}): use lattice or "
                           "growth")
    material = _material_for(plan, material, method, notes)
    est = estimate(shape, plan, float(material.extras.get("spacing_over_r0", 0.978)))
    msg = (f"ljw fill: estimated {est['total']} particles ({', '.join(map(str, est['per_layer']))} per layer), "
           f"~{est['memory_bytes'] / 2**20:.0f} MiB")
    if progress:
        print(msg, file=sys.stderr)
    if est["total"] > max_particles and not force:
        units = (" -- or the mesh's units are wrong (a mesh in mm read as m is 1000x too big: --mesh-scale 0.001)"
                 if est["total"] > 1000 * max_particles else "")
        raise InvalidInput("radius", rskin, f"the fill would need ~{est['total']} particles (> {max_particles}): raise "
                           f"the radius, add layers, or pass force=True (--force) if the memory is there{units}")
    if ranks is None:
        ranks = len(os.sched_getaffinity(0)) if est["total"] >= PARALLEL_FROM else 1
    if not (isinstance(ranks, int) and ranks >= 1):
        raise InvalidInput("ranks (--np)", ranks, "a number of MPI ranks >= 1")
    if probe.spacing <= rskin / 2:
        weak = G.with_resolving_radii(shape, rskin, G.under_resolved(shape, rskin, field_=probe))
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
             repairs=list(getattr(shape, "repairs", ())), source=getattr(shape, "source", None))
    try:
        target, offset, corrections, refill_of = shape, 0.0, [], None
        while True:
            # the fill held by ``target``, then released as a scene would; a released object that
            # shrank (or swelled) is filled again against the input offset by what it lost
            if method == "crystal":
                record = crystal_fill(rd, target, plan, material, np.random.default_rng(seed), ranks,
                                      _fast_depths(probe, target, 1.0), progress)
            else:
                record = _run_fill(FillJob(rd, target, plan, material, method, seed, relax_steps, final_steps,
                                           progress, ranks, probe))
            held = record.pop("object")  # object.data, as the polish read it last (reduced)
            # what the release is judged from: the held object, or a crystal's carved lattice
            start = record.pop("carved", None)
            model = held.to_si(material.scales)
            t_release = time.perf_counter()
            released = release(rd, held, material, etol=RELEASE_ETOL, ranks=ranks).to_si(material.scales)
            completion = None
            if surface_completion and dim == 3:
                # the released surface's hollows filled by the volume it lacks (a crystal's: done)
                completed, completion = complete_surface(rd, released, _fast_depths(probe, shape, 1.0), shape.volume,
                                                         material, ranks, progress)
                released = completed.to_si(material.scales)
            t_release = time.perf_counter() - t_release
            t_shape = time.perf_counter()
            shape_figures = released_shape(shape, released, probe if isinstance(shape, G.Mesh) else None) \
                if dim == 3 else None
            t_shape = time.perf_counter() - t_shape
            volume_ratio = shape_figures["volume_ratio"] if dim == 3 else released_volume(released) / shape.volume
            corrections.append(dict(offset=offset, volume_ratio=volume_ratio, particles=len(model),
                                    fill_s=record["timings"]["lammps_s"] + record["timings"]["final_relax_s"],
                                    release_s=t_release, **({} if refill_of is None else dict(refill_of=refill_of))))
            if abs(volume_ratio - 1.0) <= RELEASE_VOLUME_TOLERANCE:
                break
            if len(corrections) > release_corrections:
                best = best_fill(corrections)
                if best is corrections[-1] or refill_of is not None:
                    break
                # the last correction went further from the input than an earlier one: that one
                # again (the same offset and seed fill nearly the same object), and no further
                offset, refill_of = best["offset"], corrections.index(best)
            else:
                offset = next_offset(corrections, shape.volume / surface_measure(shape, dim))
            target = shape.offset(-offset)  # CSG: its own exact offset; a mesh: an Offset of it
        t_acc = time.perf_counter()
        acc_released = accuracy(shape, released, plan, samples=samples)
        if method == "crystal" and target is shape:
            # nothing holds a crystal: its output is already relaxed free (the release moves it
            # < 1e-4 r), so its held figures are the released ones, not measured twice
            acc = dict(acc_released)
        else:
            acc = accuracy(target, model, plan, samples=samples)  # against the surface that held it
        acc["misses"] = acceptance(acc)
        start = model if start is None else start
        acc_released["release"] = dict(release_figures(start, released.select(slice(len(start)))), corrections=corrections,
                                       start="held object" if start is model else "carved lattice",
                                       completion=completion)
        if shape_figures is not None:
            acc_released["shape"] = shape_figures
        acc_released["misses"] = (acceptance(acc_released, surface=shape_figures is None)
                                  + acc_released["release"]["misses"]
                                  + acc_released.get("shape", {}).get("misses", []))
        timings = dict(record["timings"], accuracy_s=time.perf_counter() - t_acc + t_shape,
                       release_s=sum(c["release_s"] for c in corrections), total_s=time.perf_counter() - t_start)
        missed = missed_figures(acc, acc_released)
        rd.set_status("complete", accuracy=acc, accuracy_released=acc_released, timings=timings,
                      rounds=record["rounds"], natoms=len(model), boundary=record["boundary"],
                      accepted=not missed, missed=missed)
    except (KeyboardInterrupt, RunInterrupted) as exc:
        # a fill keeps no restart files: what it grew is in grown.data at best, and it starts again
        again = f"`ljw fill ... --out {rd.path} --resume` fills it again from its first round"
        rd.set_status("interrupted", error=f"interrupted by a signal ({exc or type(exc).__name__}); {again}")
        raise RunInterrupted(f"fill in {rd.path} interrupted ({exc or type(exc).__name__}); {again}") from exc
    except BaseException as exc:
        rd.set_status("failed", error=f"{type(exc).__name__}: {exc}")
        raise
    return Fill(model, material, plan, acc, method, rd.path, timings, tuple(warnings), released, acc_released)


@dataclass(frozen=True)
class FillJob:
    """What :func:`_run_fill` runs: the checked inputs of :func:`fill`.

    Attributes
    ----------
    rd : RunDirectory
        The run directory, begun.
    shape : Shape
        The object, SI.
    plan : LayerPlan
        Its layers, fitted, SI.
    material : ljworkflow.targets.Material
        For the plan's radii.
    method : str
        One of :data:`METHODS`.
    seed, relax_steps, final_steps : int
        As :func:`fill`'s.
    progress : bool
        Show a progress bar.
    ranks : int
        MPI ranks of the final relaxation and of the big sweeps.
    probe : DepthField
        The shape's depth field of the resolution checks (SI), a mesh's depths while it fills.
    """

    rd: RunDirectory
    shape: G.Shape
    plan: LayerPlan
    material: Material
    method: str
    seed: int
    relax_steps: int
    final_steps: int
    progress: bool
    ranks: int
    probe: G.DepthField


def _run_fill(job: FillJob) -> dict:
    """Grow every layer in LAMMPS in-process, write grown.data and in.lmp, run in.lmp, polish.

    Returns the manifest's records (timings, rounds, boundary) and ``object``: object.data's
    model (reduced units)."""
    rd, shape, plan, material, method = job.rd, job.shape, job.plan, job.material, job.method
    relax_steps, final_steps, progress, ranks = job.relax_steps, job.final_steps, job.progress, job.ranks
    sc = material.scales
    L = sc.length
    dim = shape.dimension
    K = plan.layers
    rs = shape.scaled(1.0 / L)
    pr = plan.scaled(1.0 / L)
    rng = np.random.default_rng(job.seed)
    tab = tables.write_tables(material, rd.path, barrier=TABLE_BARRIER)
    in_process_tab = tab.threaded() if ranks > 1 else tab  # its decks thread (templates/_common.j2)
    spacing_ratio = float(material.extras.get("spacing_over_r0", 1.0))
    rmax = max(pr.radii)
    reduced = {(i, j): q for i, j, q in material.reduced_pairs}
    rc_max = max(q.rc for q in reduced.values())
    lays = []
    for k in range(K):
        p, q = material.pair(k + 1, k + 1), reduced[k + 1, k + 1]
        deepest = pr.band(k)[1] + pr.radii[k + 1] if k + 1 < K else math.inf
        cross = {j: spacing_ratio * reduced[k + 1, j].r0 for j in range(k + 2, K + 1)}
        lays.append(Layer(k, pr.radii[k], material.masses[k] / sc.mass, spacing_ratio * q.r0, pr.band(k), q.epsilon,
                           q.potential.stiffness, deepest, cross, rc_max + NEIGHBOR_SKIN * rmax,
                           # the SI pair's lattice sums, scaled: on the reduced pair they round otherwise
                           wall_depth(p, material.extras.get("packing", lattice.default_packing(dim))) / sc.energy,
                           next(t.inner for t in tab.sections if t.i == t.j == k + 1)))
    lo, hi = rs.bounds
    pad = 2 * rmax + rc_max
    box = np.array([lo - pad, hi + pad])
    if dim == 2:
        box[:, 2] = (-0.5, 0.5)
    boundary = "f f p" if dim == 2 else "f f f"
    csg = isinstance(rs, G.CSG)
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
    fast = _fast_depths(job.probe, rs, L)
    if not csg:
        field_ = (fast if isinstance(fast, G.DepthField) else G.DepthField(rs, max(pr.radii[0] / 2, G.grid_spacing(
            rs, max_points=5e5)))) if K > 1 else None
        surf_pts = []
        for s in range(nwall):
            depth_s = 0.0 if s == 0 else pr.depths[s - 1]
            rlay = lays[s].radius
            spacing = WALL_SPACING * rlay
            target = rs if s == 0 else G.Offset(rs, depth_s)
            pts = G.boundary_points(target, spacing) if (s == 0 or field_ is None) else \
                iso_points(field_, rs, depth_s, spacing, dim)
            surf_pts.append(pts)
        walls_info = wall_pairs(lays, surf_pts, rs, pr, dim, ntypes)
        # walls.data: the input surface (kept by in.lmp); separations.data: the virtual separations
        surface_walls = wall_model(surf_pts[:1], K + 1, box, dim)
        write_data(surface_walls, rd.file("walls.data"), ntypes=ntypes)
        if nwall > 1:
            write_data(wall_model(surf_pts[1:], K + 2, box, dim), rd.file("separations.data"), ntypes=ntypes)
        boundary_info = dict(kind="wall particles", per_surface=[len(p) for p in surf_pts],
                             spacing_over_radius=WALL_SPACING)
    t_setup = time.perf_counter() - t0
    from tqdm import tqdm  # heavy optional: imported only once a fill runs (start-up of the CLI)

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
        grower = Grower(sim, fast, pr, lays, dim, rng, bar, relax_steps)
        active: list[str] = []
        per_layer = {}
        for lay in reversed(lays):  # kernel first
            k = lay.k
            excl = exclusions(K, nwall, active_layer=k, csg=csg)
            walls = [region_wall(f"ljw_wall{k + 1}", "ljw_mobile", layer_regions[k], lay, outer=k == 0)] if csg else []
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
    grown = ParticleModel(x, radii, t, masses, box=box, dimension=dim, units="lj")
    write_data(grown, rd.file("grown.data"), ntypes=ntypes,
               title="ljworkflow fill: layers as grown, before the final relaxation")
    # in.lmp: separations removed, cross-layer pairs on, relaxed against the input surface
    rw = []
    if csg:
        rw = [region_wall(f"ljw_wall{k + 1}", f"ljw_t{k + 1}", outer_id, lays[k], outer=True) for k in range(K)]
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
    atomic_write_text(rd.file("in.lmp"), deck)

    in_lammps = _Stopwatch()

    def final_relaxation():
        with in_lammps:
            if ranks > 1:
                run_mpirun(rd.path, ranks=ranks)
            else:
                with Simulation(rd.path) as sim:
                    sim.file("in.lmp")

    t1 = time.perf_counter()
    final_relaxation()
    n_surface = int(min(4e6, max(POLISH_MIN_SAMPLES,
                                 POLISH_SAMPLES * surface_measure(rs, dim) / lays[0].spacing ** (dim - 1))))
    surface = polish_samples(rs, n_surface, seed=int(rng.integers(1 << 31)))

    def polish_setup(grown, walls_file):
        return render("fill_relax.lmp.j2", **dict(relax, grown=grown, polish=True, threads=ranks,
                                                  tables=in_process_tab,
                                                  walls=final_walls and dict(final_walls, file=walls_file),
                                                  title="ljworkflow fill: the skin's polish, a sub-system"))

    polished, relaxed = polish(rd, polish_setup, surface_walls, rs, fast, lays, dim, ntypes, surface,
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


def _fast_depths(probe: G.DepthField, rs: G.Shape, L: float) -> G.Shape:
    """The shape a fill queries: a mesh's (or an offset mesh's) sampled field, reduced; else the shape."""
    if isinstance(rs, G.Mesh):
        return probe.scaled(1.0 / L, rs)
    if isinstance(rs, G.Offset) and isinstance(rs.base, G.Mesh):
        return G.Offset(probe.scaled(1.0 / L, rs.base), rs.d)
    return rs


class _Stopwatch:
    """Seconds inside LAMMPS, summed over the ``with`` blocks that call it."""

    seconds = 0.0

    def __enter__(self):
        self._t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.seconds += time.perf_counter() - self._t0
