"""Bulk elasticity and time-step stability measured with LAMMPS (paper §3.4; issue items 4b, 4c, 6).

:func:`measure_moduli` strains a periodic sample (the material's lattice, or any data file
such as a filled object's interior) by ``+-strain`` in each of the 3 (2D) or 6 (3D) Voigt
components, reads the stress (``-p_IJ``) after ``run 0`` (or after relaxing the atoms at
fixed box, for samples that are not Bravais lattices) and returns the central-difference
stiffness matrix with the VRH moduli.  At fixed geometry every force scales with epsilon, so
one measurement calibrates epsilon to a target modulus (:func:`calibrate`).

:func:`interior_sample` carves such a periodic sample out of a filled object's interior
(``ljworkflow.fill``): the modulus of the packing the fill produces, which is not the fcc
lattice sum (§3.4; ``benchmarks/elastic_packing``: a growth fill's interior ~0.4 E_fcc).

:func:`measure_time_step` runs a thermal solid NVE at ``dt = C / omega_max`` for several
``C`` and reports the energy drift and blow-ups, from which
:data:`ljworkflow.targets.TIME_STEP_FACTOR` is chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from scipy.spatial import cKDTree

from . import engine, lattice
from .checks import as_float, finite, integer, positive
from .errors import InvalidInput, LammpsError, UnderResolved, UnstableSimulation
from .particles import ParticleModel, ball_measure, write_data
from . import tables
from .tables import write_tables
from .targets import Material, PairParams, time_step

_VOIGT = {3: ("xx", "yy", "zz", "yz", "xz", "xy"), 2: ("xx", "yy", "xy")}


@dataclass(frozen=True, eq=False)
class Measurement(lattice.StiffnessModuli):
    """Moduli measured on a periodic sample, SI (Pa in 3D, N/m in 2D).

    C : (6, 6) or (3, 3) float Voigt stiffness, SI; natoms, strain used, residual pressure
    (SI) of the unstrained sample.
    """

    C: np.ndarray
    natoms: int
    strain: float
    residual_pressure: float


def _lattice_density(material: Material) -> float:
    a = material.extras["spacing_over_r0"]  # nn distance in reduced units (r0 of (1,1) = 1)
    return 4.0 / (a * math.sqrt(2.0)) ** 3 if material.dimension == 3 else 2.0 / (math.sqrt(3.0) * a * a)


def _single_type(material: Material) -> Material:
    """The type-1 material alone (a lattice sample has one type)."""
    if material.ntypes == 1:
        return material
    return replace(material, radii=material.radii[:1], masses=material.masses[:1],
                   pairs=tuple(p for p in material.pairs if p[:2] == (1, 1)))


def _box(sim) -> dict:
    lo, hi, xy, yz, xz, _, _ = sim.lmp.extract_box()
    return dict(xlo=lo[0], xhi=hi[0], ylo=lo[1], yhi=hi[1], zlo=lo[2], zhi=hi[2], xy=xy, xz=xz, yz=yz)


def _strained(box: dict, comp: str, e: float, dimension: int) -> dict:
    b = dict(box)
    if comp in ("xx", "yy", "zz"):
        ax = comp[0]
        lo, hi = b[f"{ax}lo"], b[f"{ax}hi"]
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * (1 + e)
        b[f"{ax}lo"], b[f"{ax}hi"] = mid - half, mid + half
        if ax == "y":  # tilts scale with the box
            b["xy"] *= 1 + e
        if ax == "z":
            b["xz"] *= 1 + e
            b["yz"] *= 1 + e
    else:  # engineering shear gamma: tilt = gamma * length of the second axis
        second = {"xy": "y", "xz": "z", "yz": "z"}[comp]
        b[comp] += e * (b[f"{second}hi"] - b[f"{second}lo"])
    return b


def measure_moduli(material: Material, directory, *, cells: int = 5, strain: float = 1e-5,
                   data_file: str | None = None, relax: bool = False, relax_box: bool = False,
                   perturb: float = 0.0, seed: int = 12345, force_tolerance: float = 1e-7,
                   native: bool = True) -> Measurement:
    """Stiffness of a periodic sample of ``material`` by +-``strain`` in every Voigt component.

    Sample: ``cells``^D unit cells of the type-1 lattice at the zero-pressure spacing, or
    ``data_file`` (a LAMMPS data file in ``directory``, reduced units of ``material.scales``).
    ``perturb`` (reduced length) displaces atoms randomly first; ``relax_box`` then relaxes
    box and atoms to zero stress, ``relax`` relaxes the atoms after every strain (needed for
    any sample that is not a Bravais lattice).  The pair style is the material's
    (``write_tables``; ``native=False`` forces the table even for 12-6).
    """
    if not (0 < as_float("strain", strain) < 0.05):
        raise InvalidInput("strain", strain, "a small strain in (0, 0.05), e.g. 1e-5")
    cells = integer("cells", cells, 1, "unit cells per axis, an integer >= 1 (default 5)")
    perturb = finite("perturb", perturb, "a random displacement >= 0 in reduced lengths")
    if perturb < 0:
        raise InvalidInput("perturb", perturb, "a random displacement >= 0 in reduced lengths")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    dim = material.dimension
    mat1 = material if data_file else _single_type(material)
    tb = write_tables(mat1, directory, force_tolerance=force_tolerance, native=native)
    ctx = dict(title="strain measurement", scales=material.scales, dimension=dim, tables=tb, cells=cells,
               lattice_density=_lattice_density(material), perturb=perturb, seed=seed, relax_box=relax_box)
    if data_file:
        ctx["data_file"] = data_file
    comps = _VOIGT[dim]
    with engine.Simulation(directory, log="log.strain.lammps") as sim:
        sim.commands(engine.render("strain.lmp.j2", **ctx))
        box0 = _box(sim)
        p0 = np.array([sim.thermo(f"p{c}") for c in comps])
        C = np.empty((len(comps), len(comps)))
        for I, comp in enumerate(comps):
            stress = []
            for sgn in (1.0, -1.0):
                sim.commands(engine.render("strain_step.lmp.j2", box=_strained(box0, comp, sgn * strain, dim),
                                           relax=relax, dimension=dim))
                stress.append(-np.array([sim.thermo(f"p{c}") for c in comps]))
            C[:, I] = (stress[0] - stress[1]) / (2 * strain)
        natoms = sim.natoms
    C = 0.5 * (C + C.T) * material.scales.pressure
    return Measurement(C, natoms, strain, float(np.max(np.abs(p0))) * material.scales.pressure)


@dataclass(frozen=True, eq=False)
class InteriorSample:
    """A periodic sample carved out of a filled object's interior, relaxed to zero stress.

    directory / data_file : the relaxed sample (reduced units of the material's scales), for
    ``measure_moduli(material, directory, data_file=...)``;  natoms;  type : the packing's
    particle type;  edge : (D,) float, relaxed box edges, m;  fraction : packing fraction of
    the type's spheres (discs in 2D);  density_ratio : particles per volume / fcc's (hex's) at
    the zero-pressure spacing;  residual_stress : max |p_IJ| after relaxation, Pa (N/m in 2D);
    min_distance : closest pair / r0;  removed : particles deleted at the periodic seams;
    box_strain : (D,) float, relaxed / carved edge - 1 (tilts not included);  carved_density_ratio :
    density_ratio of the fill's own particles in the carved box (before seam deletions, relaxation).
    """

    directory: Path
    data_file: str
    natoms: int
    type: int
    edge: np.ndarray
    fraction: float
    density_ratio: float
    residual_stress: float
    min_distance: float
    removed: int
    box_strain: np.ndarray
    carved_density_ratio: float


#: Deepest probe point of an interior cube with no particle centre within this many spacings
#: (fcc's deepest hole: 0.71 spacing); a point outside the object is farther than that.
HOLE = 1.0
#: Seam pairs closer than this (in r0) are resolved by deleting one particle before relaxing.
SEAM_OVERLAP = 0.8


def _interior(pts: np.ndarray, others: np.ndarray, center, half: float, margin: float, a: float, dim: int) -> bool:
    """Is the cube ``center +- (half + margin)`` filled with ``pts`` and free of ``others``?"""
    h = half + margin
    if len(others) and np.any(np.all(np.abs(others[:, :dim] - center) <= h, axis=1)):
        return False
    ax = np.arange(-h, h + 1e-12, 0.5 * a)
    probe = np.stack(np.meshgrid(*[ax] * dim, indexing="ij"), -1).reshape(-1, dim) + center
    d, _ = cKDTree(pts[:, :dim]).query(probe, distance_upper_bound=HOLE * a)
    return bool(np.all(np.isfinite(d)))


def _seam_score(x: np.ndarray, lo: np.ndarray, L: np.ndarray, ax: int, a: float, overlap: float) -> tuple:
    """Seam quality of the periodic sample [lo, lo + L): (particles closer than ``overlap`` to
    another, per seam particle;  |mean distance to the 6 nearest of the particles within a
    spacing of the ``ax`` faces - the same mean in the bulk|).  Lower is better."""
    inside = np.all((x >= lo) & (x < lo + L), axis=1)
    y = x[inside] - lo
    if len(y) < 8:
        return (math.inf, math.inf)
    d = cKDTree(y, boxsize=L).query(y, k=7)[0][:, 1:]
    seam = (y[:, ax] < a) | (y[:, ax] > L[ax] - a)
    if not (seam.any() and (~seam).any()):
        return (math.inf, math.inf)
    m = d.mean(axis=1)
    return (float(np.sum(d[:, 0] < overlap)) / int(seam.sum()), abs(float(m[seam].mean() - m[~seam].mean())))


def interior_sample(model: ParticleModel, material: Material, directory, *, edge: float | None = None,
                    center=None, type: int | None = None, margin: float | None = None,
                    stress_tolerance: float = 1e-4, relax_iterations: int = 20000, relax_rounds: int = 3,
                    data_file: str = "interior.data") -> InteriorSample:
    """Carve a periodic cube (square in 2D) out of a filled object's interior and relax it.

    model : a filled object (``ljworkflow.fill.load_fill(dir).model``, SI);  material : its
    material;  type : the particle type sampled (default: the kernel, the largest type);
    center : (D,) m (default: centroid of that type);  edge : cube edge, m (default: the
    largest cube whose ``margin``-thick shell — default one cutoff — still holds only that
    type and no hole deeper than ``HOLE`` spacings, i.e. no surface or other layer nearby).

    Matching the periodic images: along each axis the origin (shifted by up to half a spacing)
    and the edge (+- half a spacing) are chosen with the fewest pairs closer than
    ``SEAM_OVERLAP`` r0 per seam particle, then with seam particles seeing their 6 nearest
    neighbours (images included) as far as the bulk particles do (no gap); seam pairs still
    closer than ``SEAM_OVERLAP`` r0 lose one particle; then atoms and box (edges and tilts)
    are relaxed together (``fix box/relax tri 0``, ``relax_rounds`` minimizations of at most
    ``relax_iterations`` each; the result written by LAMMPS).  The
    sample is accepted only if every stress component is below ``stress_tolerance`` times the
    material's Young modulus and no pair is below the table's inner limit; otherwise
    :class:`~ljworkflow.errors.UnstableSimulation` says which.
    """
    for name, v in (("edge", edge), ("margin", margin)):
        if v is not None:
            positive(name, v, "a finite length > 0 in metres (default: see the docstring)")
    positive("stress_tolerance", stress_tolerance, "a fraction of the Young modulus > 0, e.g. 1e-4")
    relax_iterations = integer("relax_iterations", relax_iterations, 1)
    relax_rounds = integer("relax_rounds", relax_rounds, 1)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    dim, sc = material.dimension, material.scales
    k = int(model.types.max()) if type is None else integer("type", type, 1)
    p = material.pair(k, k).reduced(sc)  # reduced units from here
    pot, rc = p.potential, p.rc
    a = material.extras["spacing_over_r0"] * pot.r0
    x_all = model.positions[:, :dim] / sc.length
    mine = model.types == k
    if mine.sum() < 2:
        raise InvalidInput("type", k, f"holds {int(mine.sum())} particles; the model has types "
                           f"{sorted(set(model.types.tolist()))}")
    x, others = x_all[mine], x_all[~mine]
    c = x.mean(axis=0) if center is None else np.asarray(center, float)[:dim] / sc.length
    margin = rc if margin is None else margin / sc.length
    if edge is None:  # bisection on the half edge: interior-ness is monotone in it
        lo_h, hi_h = 0.0, 0.5 * float(np.ptp(x, axis=0).max())
        if not _interior(x, others, c, lo_h, margin, a, dim):
            raise UnderResolved(f"no interior of type {k} around {np.round(c * sc.length, 6).tolist()} m: the "
                                f"surface or another layer is within the margin {margin * sc.length:.3g} m. "
                                "Fix: a bigger object, fewer layers, or a smaller margin / another center")
        for _ in range(30):
            mid = 0.5 * (lo_h + hi_h)
            lo_h, hi_h = (mid, hi_h) if _interior(x, others, c, mid, margin, a, dim) else (lo_h, mid)
        half = lo_h
    else:
        half = 0.5 * edge / sc.length
        if not _interior(x, others, c, half, margin, a, dim):
            raise UnderResolved(f"the cube of edge {edge:.4g} m around {np.round(c * sc.length, 6).tolist()} m "
                                f"plus a margin of {margin * sc.length:.3g} m leaves the type-{k} interior. "
                                "Fix: a smaller edge (default: the largest that fits) or another center")
    if 2 * half < 2 * rc:
        raise UnderResolved(f"the interior cube is only {2 * half * sc.length:.3g} m wide, less than two cutoffs "
                            f"({2 * rc * sc.length:.3g} m): the sample would interact with its own images. "
                            "Fix: a bigger object or smaller particles")
    lo = c - half
    L = np.full(dim, 2 * half)
    unit = np.arange(dim)
    for _ in range(2):  # coordinate descent over each axis' origin and edge (a spacing's worth of each)
        for ax in range(dim):
            trials = [(o, t) for o in np.linspace(0.0, 0.5 * a, 5) for t in L[ax] + np.linspace(-0.5 * a, 0.5 * a, 21)]
            scores = [_seam_score(x, np.where(unit == ax, lo + o, lo), np.where(unit == ax, t, L), ax, a,
                                  SEAM_OVERLAP * pot.r0) for o, t in trials]
            o, t = trials[min(range(len(trials)), key=scores.__getitem__)]
            lo, L = np.where(unit == ax, lo + o, lo), np.where(unit == ax, t, L)
    carved = L.copy()
    y = x[np.all((x >= lo) & (x < lo + L), axis=1)] - lo
    tree = cKDTree(y, boxsize=L)
    keep = np.ones(len(y), bool)
    for i, j in sorted(tree.query_pairs(SEAM_OVERLAP * pot.r0)):
        if keep[i] and keep[j]:
            keep[j] = False
    removed = int((~keep).sum())
    carved_density = len(y) / float(np.prod(L))
    y = y[keep]
    radius, mass = material.radii[k - 1], material.masses[k - 1]
    pos = np.zeros((len(y), 3))
    pos[:, :dim] = y * sc.length
    box = np.zeros((2, 3))
    box[1, :dim] = L * sc.length
    if dim == 2:
        box[:, 2] = (-0.5 * sc.length, 0.5 * sc.length)
    write_data(ParticleModel(pos, radius, k, mass, box=box, dimension=dim), directory / "carved.data", sc,
               ntypes=material.ntypes)
    tb = write_tables(material, directory)
    comps = _VOIGT[dim]
    with engine.Simulation(directory, log="log.interior.lammps") as sim:
        sim.commands(engine.render("strain.lmp.j2", title="interior sample relaxation", scales=sc, dimension=dim,
                                   tables=tb, cells=1, lattice_density=1.0, perturb=0.0, seed=1, relax_box=True,
                                   relax_iterations=relax_iterations, relax_rounds=relax_rounds,
                                   data_file="carved.data", write_file=data_file))
        stress = max(abs(sim.thermo(f"p{c_}")) for c_ in comps) * sc.pressure
        dmin = float(sim.lmp.extract_compute("ljw_dmin", 0, 0))
        box1 = _box(sim)
        natoms = sim.natoms
    Lr = np.array([box1[f"{ax}hi"] - box1[f"{ax}lo"] for ax in "xyz"[:dim]])
    vol = float(np.prod(Lr))
    inner = next(s.inner for s in tb.sections if (s.i, s.j) == (k, k)) if tb.style == "table" else \
        tables.inner_limit(pot)
    young = material.young if material.young else material.extras["young_reduced"] * sc.pressure
    if not stress <= stress_tolerance * young:
        raise UnstableSimulation(f"the relaxed interior sample keeps a stress of {stress:.3g} Pa "
                                 f"(> {stress_tolerance:g} x E = {stress_tolerance * young:.3g} Pa): the periodic "
                                 "seams did not heal", fix="a larger edge, more relax_iterations, or a larger "
                                 "stress_tolerance")
    if not dmin > inner:
        raise UnstableSimulation(f"a pair of the relaxed interior sample is {dmin / pot.r0:.3g} r0 apart, below the "
                                 f"table's inner limit {inner / pot.r0:.3g} r0", fix="a larger edge or another center")
    packing = lattice.default_packing(dim)
    v_lat = lattice.volume_per_particle(packing, a)
    sphere = ball_measure(radius / sc.length, dim)
    return InteriorSample(directory, data_file, natoms, k, Lr * sc.length, natoms * sphere / vol,
                          natoms * v_lat / vol, stress, dmin / pot.r0, removed, Lr / carved - 1.0,
                          carved_density * v_lat)


def scale_epsilon(material: Material, factor: float) -> Material:
    """``material`` with every epsilon times ``factor`` (geometry, masses unchanged; dt follows)."""
    factor = positive("factor", factor, "a finite epsilon scale factor > 0")
    pairs = tuple((i, j, PairParams(p.epsilon * factor, p.r0, p.n, p.m, p.rc)) for i, j, p in material.pairs)
    sc = replace(material.scales, energy=material.scales.energy * factor)
    young = None if material.young is None else material.young * factor
    be = None if material.binding_energy is None else material.binding_energy * factor
    return replace(material, pairs=pairs, scales=sc, dt=time_step(pairs, material.masses), young=young,
                   binding_energy=be)


def calibrate(material: Material, directory, target: float | None = None, modulus: str = "vrh",
              **measure) -> tuple[Material, Measurement]:
    """Scale epsilon so that the measured Young modulus equals ``target`` (default: material.young).

    Forces are linear in epsilon at fixed geometry, so one measurement fixes the factor;
    returns the calibrated material and the measurement it came from.
    """
    target = positive("target", material.young if target is None else target,
                      "a finite Young modulus > 0 (Pa, N/m in 2D); the material has none: give one")
    meas = measure_moduli(material, directory, **measure)
    got = meas.moduli()["young" if modulus == "vrh" else "young_100"]
    cal = scale_epsilon(material, target / got)
    return replace(cal, young=target, extras={**cal.extras, "calibrated_from": got}), meas


def measure_time_step(material: Material, directory, factors=(0.05, 0.1, 0.2, 0.3, 0.5, 0.8), *,
                      temperature: float = 0.1, steps: int = 2000, cells: int = 4, seed: int = 4242,
                      force_tolerance: float = 1e-7, data_file: str | None = None) -> list[dict]:
    """NVE runs of a thermal solid at ``dt = C / omega_max`` for each ``C`` in ``factors``.

    The solid is the type-1 lattice, or ``data_file`` in ``directory`` (every type of the
    material; box and atoms relaxed to zero pressure first); omega_max and dt are the
    material's (:func:`ljworkflow.targets.time_step`).

    ``temperature`` is kT in units of the (1,1) binding energy.  Returns rows
    ``{factor, dt (s), drift, fluctuation, stable}``: drift = |E_end - E_0| and fluctuation
    = std(E) per particle, both in units of kT; unstable runs are those the energy guard or
    LAMMPS stops (non-finite energy, lost atoms) or whose energy grows by more than 10 kT.
    """
    factors = [positive("factors", c, "time-step factors C > 0 of dt = C / omega_max") for c in factors]
    temperature = positive("temperature", temperature, "kT > 0 in units of the (1,1) binding energy, e.g. 0.1")
    steps, cells = integer("steps", steps, 1), integer("cells", cells, 1)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    mat1 = material if data_file else _single_type(material)
    tb = write_tables(mat1, directory, force_tolerance=force_tolerance)
    base = time_step(mat1.pairs, mat1.masses, 1.0) / material.scales.time  # 1 / omega_max, reduced
    extra = {"data_file": data_file} if data_file else {}
    rows = []
    for c in factors:
        every = max(steps // 50, 1)
        deck = engine.render("pair_dt.lmp.j2", scales=material.scales, dimension=material.dimension, tables=tb,
                             cells=cells, lattice_density=_lattice_density(material), temperature=temperature,
                             seed=seed, dt=c * base, thermo_every=every, **extra)
        row = dict(factor=float(c), dt=float(c * base * material.scales.time))
        try:
            with engine.Simulation(directory, log=f"log.dt_{c:g}.lammps") as sim:
                sim.commands(deck)
                es = []
                for _ in range(50):
                    sim.run(every)
                    es.append(sim.thermo("etotal"))
                es = np.array(es)
                row.update(drift=float(abs(es[-1] - es[0]) / temperature),
                           fluctuation=float(np.std(es) / temperature))
                row["stable"] = bool(np.all(np.isfinite(es)) and np.max(np.abs(es - es[0])) < 10 * temperature)
        except LammpsError as exc:  # UnstableSimulation, LostAtoms, table inner limit, ...
            row.update(drift=math.inf, fluctuation=math.inf, stable=False, error=type(exc).__name__)
        rows.append(row)
    return rows
