"""The crystal fill (``method="crystal"``, one layer): the material's own crystal carved to the
shape, its surface completed in registry, relaxed free of any wall.

An fcc lattice (hexagonal in 2D) at the material's zero-pressure spacing (the lattice sums' ``spacing_over_r0``),
randomly oriented and shifted (:func:`~ljworkflow.filling.grow.oriented_lattice`), keeps the
sites at depth >= :data:`CARVE_DEPTH` skin radii: a solid at its own equilibrium whose only
unbalanced forces are its surface's.  Carving leaves steps (the released volume 0.88-0.91 of the
input's), so skin particles are deposited into the surface's hollows by the missing volume
(:func:`~ljworkflow.filling.deposit.deposit`), the object minimised free of walls, its volume
measured, up to :data:`COMPLETION_PASSES` times.  No wall ever holds it, so its release moves
it by what its own surface stress does (measured: 0.02-0.12 r RMS and -0.1 to +0.1 % in radius
of gyration, carved state to released, on a ball, a scan-like mesh, a torus and the cube with
holes; docs/design-notes.md, "The carved crystal").

Files: ``grown.data`` (the last deposition, before its relaxation), ``in.lmp`` (that
relaxation, standalone: it turns grown.data into object.data), ``object.data``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .. import geometry as G
from ..errors import InvalidInput
from ..particles import ParticleModel
from ..rundir import RunDirectory
from .deposit import deposit
from .grow import oriented_lattice
from .plan import LayerPlan
from .release import RELEASE_ETOL, release, release_figures, released_volume

#: Lattice sites this many skin radii deep or more are kept (a site at 0.75 r pokes a quarter
#: radius out of a flat face; the deposition fills what the steps leave).
CARVE_DEPTH = 0.75
#: Depositions and free relaxations at most; the volume within COMPLETION_TOLERANCE ends them.
COMPLETION_PASSES = 4
COMPLETION_TOLERANCE = 0.005


def carved_crystal(shape: G.Shape, plan: LayerPlan, material, rng, depth: G.Shape | None = None) -> ParticleModel:
    """The material's fcc crystal (hexagonal in 2D), randomly oriented and shifted, carved to ``shape`` (SI).

    Parameters
    ----------
    shape : Shape
        The object, SI.
    plan : LayerPlan
        One layer.
    material : ljworkflow.targets.Material
        Its pair (1, 1) and ``extras["spacing_over_r0"]`` give the lattice spacing.
    rng : numpy.random.Generator
        Draws the orientation and the shift.
    depth : Shape, optional
        A faster stand-in for ``shape.depth`` (a mesh's sampled depth field).

    Returns
    -------
    ParticleModel
        Sites at depth >= CARVE_DEPTH skin radii, type 1, SI.
    """
    r = plan.radii[0]
    dim = shape.dimension
    spacing = lattice_spacing(material)
    lo, hi = shape.bounds
    sites = oriented_lattice(np.asarray(lo, float), np.asarray(hi, float), spacing, dim, rng)
    sites = sites[(shape if depth is None else depth).depth(sites) >= CARVE_DEPTH * r]
    n = len(sites)
    if n == 0:
        raise InvalidInput("radius", r, f"no lattice site lies {CARVE_DEPTH} radii inside the shape: lower the radius")
    pad = 2 * spacing * (np.arange(3) < dim)
    box = np.array([sites.min(axis=0) - pad, sites.max(axis=0) + pad])
    if dim == 2:
        box[:, 2] = (-0.5 * spacing, 0.5 * spacing)
    return ParticleModel(sites, np.full(n, r), np.ones(n, np.int64), np.full(n, material.masses[0]), box=box,
                         dimension=dim, units="si")


def lattice_spacing(material, i: int = 1, j: int | None = None) -> float:
    """The nearest-neighbour spacing of types ``i`` and ``j`` (default ``i``) at zero pressure, SI."""
    return float(material.extras.get("spacing_over_r0", 1.0)) * material.pair(i, i if j is None else j).r0


def lattice_spacings(material) -> np.ndarray:
    """(ntypes, ntypes) float: :func:`lattice_spacing` of every type pair, SI."""
    n = material.ntypes
    return np.array([[lattice_spacing(material, i + 1, j + 1) for j in range(n)] for i in range(n)])


def crystal_fill(rd: RunDirectory, shape: G.Shape, plan: LayerPlan, material, rng, ranks: int = 1,
                 depth: G.Shape | None = None, progress: bool = False) -> dict:
    """Carve, then deposit and relax until the volume is the input's (:data:`COMPLETION_PASSES`).

    Parameters
    ----------
    rd : RunDirectory
        The fill's, begun.
    shape : Shape
        The object, SI.
    plan : LayerPlan
        One layer, fitted.
    material : ljworkflow.targets.Material
        The material the scenes use by default.
    rng : numpy.random.Generator
        The fill's.
    ranks : int
        MPI ranks of the relaxations.
    depth : Shape, optional
        A faster stand-in for ``shape.depth``.
    progress : bool
        A line per pass on stderr.

    Returns
    -------
    dict
        As :func:`~ljworkflow.filling.run._run_fill`'s: ``timings``, ``rounds`` (``construction``:
        the carved count, the deposited count and released volume per pass, and how far the
        carved particles moved to their free state), ``boundary``, ``object`` (object.data's
        model, reduced units) and ``carved`` (the carved lattice, SI: what the release is judged
        from).
    """
    if plan.layers != 1:
        raise InvalidInput("method", "crystal", "one layer (for more layers use lattice or growth)")
    t0 = time.perf_counter()
    carved = carved_crystal(shape, plan, material, rng, depth)
    t_setup = time.perf_counter() - t0
    relaxed, done = complete_surface(rd, carved, shape if depth is None else depth, shape.volume, material, ranks,
                                     progress, relax_first=True, output="object.data", source="grown.data",
                                     deck="in.lmp")
    n = len(carved)
    moved = release_figures(carved, relaxed.to_si(material.scales).select(slice(n)))
    construction = dict(carved=n, passes=done["passes"], carved_rms_displacement=moved["rms_displacement"],
                        carved_rg_change=moved["rg_change"])
    timings = dict(setup_s=t_setup, lammps_s=done["lammps_s"], python_candidates_s=done["python_s"],
                   final_relax_s=0.0, final_ranks=ranks)
    return dict(timings=timings, rounds=dict(count=len(done["passes"]), construction=construction),
                boundary=dict(kind="none: a carved crystal, relaxed free"), object=relaxed, carved=carved)


def complete_surface(rd: RunDirectory, model: ParticleModel, depth: G.Shape, volume: float, material,
                     ranks: int = 1, progress: bool = False, relax_first: bool = False,
                     **files) -> tuple[ParticleModel, dict]:
    """Deposit skin particles by the missing volume and relax free, until the released volume is
    the input's within :data:`COMPLETION_TOLERANCE` (:data:`COMPLETION_PASSES` at most).

    Parameters
    ----------
    rd : RunDirectory
        Where the relaxations run.
    model : ParticleModel
        The object, free of walls (or a carved crystal), SI.
    depth : Shape
        The input surface (or a mesh's sampled depth field), SI.
    volume : float
        The input's volume, m^3.
    material : ljworkflow.targets.Material
        The scenes' default material.
    ranks : int
        MPI ranks of the relaxations.
    progress : bool
        A line per pass on stderr.
    relax_first : bool
        Relax even where nothing is deposited in the first pass (a carved crystal is not
        relaxed yet; a released object is).
    **files
        ``output``, ``source``, ``deck`` of :func:`~ljworkflow.filling.release.release`.

    Returns
    -------
    model : ParticleModel
        The completed object, relaxed, reduced units, in id order (the given particles first).
    record : dict
        ``start`` (the volume ratio before), ``passes`` (deposited, particles, volume_ratio each),
        ``lammps_s``, ``python_s``.
    """
    sc = material.scales
    spacings = lattice_spacings(material)
    passes, lammps_s, python_s = [], 0.0, 0.0
    volume_ratio = start = released_volume(model) / volume
    relaxed = model.to_reduced(sc)
    for k in range(COMPLETION_PASSES):
        if abs(volume_ratio - 1.0) <= COMPLETION_TOLERANCE and not (relax_first and k == 0):
            break
        t1 = time.perf_counter()
        # the missing volume over the object's volume per particle (one of the bulk's, a^3 / sqrt 2,
        # overshot: a particle on the surface swells the dilated surface by more than its share)
        count = int(round((1.0 - volume_ratio) * len(model))) if volume_ratio < 1.0 - COMPLETION_TOLERANCE else 0
        model, added = deposit(model, depth, spacings, count, radius=material.radii[0], mass=material.masses[0])
        python_s += time.perf_counter() - t1
        if added == 0 and not (relax_first and k == 0):
            break
        t1 = time.perf_counter()
        relaxed = release(rd, model.to_reduced(sc), material, etol=RELEASE_ETOL, ranks=ranks, **files)
        lammps_s += time.perf_counter() - t1
        model = relaxed.to_si(sc)
        volume_ratio = released_volume(model) / volume
        passes.append(dict(deposited=added, particles=len(model), volume_ratio=volume_ratio))
        if progress:
            print(f"ljw fill: completion pass {k + 1}: {added} deposited, {len(model)} particles, released volume "
                  f"{volume_ratio:.4f} of the input's", file=sys.stderr)
    return relaxed, dict(start=start, passes=passes, lammps_s=lammps_s, python_s=python_s)
