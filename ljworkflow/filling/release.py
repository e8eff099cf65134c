"""The released object: a fill minimised free of its walls, as every scene first does (issue 24).

A fill relaxes against its input surface (walls whose well gives back the missing bonds); every
scene then minimises the object with no walls (``scene_deck.j2``: FIRE to a force tolerance of
1e-8) and the user simulates that object from then on.  :func:`release` runs the same
minimisation -- the scenes' pair table, neighbour skin and minimiser -- on ``object.data`` in the
fill's run directory and writes ``released.data``; :func:`release_figures` says how far the
object moved.  The fill's manifest holds the accuracy figures of both states.
"""

from __future__ import annotations

import numpy as np

from .. import analysis, surface, tables
from .. import geometry as G
from ..engine import Simulation, render, run_mpirun
from ..particles import ParticleModel, read_data, write_data
from ..rundir import RunDirectory, atomic_write_text
from .accuracy import worst_points

RELEASE_DECK = "in.release.lmp"
RELEASED = "released.data"
RELEASE_SOURCE = ".ljw_release_in.data"
#: the scenes' table (their inner limit), not the fill's deeper one
RELEASE_TABLE = "pair_release.table"
#: issue 24's figures of the release, r = skin radius: RMS displacement after the best rigid
#: alignment, and the relative change of the radius of gyration
RELEASE_TARGETS = dict(rms_displacement=0.25, rg_change=0.005)
#: a released object whose volume is off the input's by more than this is filled again against
#: the input offset by the missing volume over its area (issue 24: within 2 %)
RELEASE_VOLUME_TOLERANCE = 0.01
#: The fill's release also stops once the energy changes by less than this per iteration
#: (relative): the scenes' force criterion (two-norm 1e-8) is never reached on thousands of
#: particles, and the last 1,500 of 2,000 iterations of a 22k-particle object moved it by nothing
#: measurable (its energy by 2e-10 relative).
RELEASE_ETOL = 1e-10
#: issue 24's shape figures of the released object against the input (3D): its implicit dilated
#: mesh's volume within ``volume`` of the input's, voxel IoU at least ``iou``, Hausdorff distance
#: at most ``hausdorff`` skin diameters (``hausdorff_csg`` on CSG shapes, whose sharp edges round
#: over about a radius)
SHAPE_TARGETS = dict(volume=0.02, iou=0.95, hausdorff=0.75, hausdorff_csg=1.0)
#: a mesh is sharp-edged where two faces meet at more than this (degrees between their normals)
SHARP_EDGE = 60.0


def release(rd: RunDirectory, held: ParticleModel, material, etol: float = 0.0, ranks: int = 1,
            output: str = RELEASED, source: str = RELEASE_SOURCE, deck: str = RELEASE_DECK) -> ParticleModel:
    """Minimise ``held`` free of walls, as a scene does; write released.data in the run directory.

    Parameters
    ----------
    rd : RunDirectory
        The fill's run directory.
    held : ParticleModel
        The fill as its final relaxation left it (object.data), reduced units, its types only
        (written again for the release: object.data also declares the wall types and their
        pair coefficients).
    material : ljworkflow.targets.Material
        The material the scenes use by default: the fill's.
    etol : float
        Also stop once the energy changes by less than this, relative, per iteration (0: the
        scenes' force criterion alone).
    ranks : int
        MPI ranks (through ``mpirun``; 1: in-process).
    output, source, deck : str
        The data file written, the object's data file and the deck, in the run directory (the
        source is removed unless named: a named one is the deck's input, kept beside it).

    Returns
    -------
    ParticleModel
        The released object, reduced units, in id order.
    """
    held.require("lj", "the release")
    dimension = held.dimension
    write_data(held, rd.file(source), ntypes=material.ntypes, title="ljworkflow fill: the object to release",
               scratch=source == RELEASE_SOURCE)
    tab = tables.write_tables(material, rd.path, RELEASE_TABLE)
    r0_min = min(q.r0 for _, _, q in material.reduced_pairs)
    text = render("fill_release.lmp.j2", title="ljworkflow fill: the object released from its walls",
                  scales=material.scales, dimension=dimension, boundary="m m m" if dimension == 3 else "m m p",
                  tables=tab, neighbor_skin=0.3 * r0_min, source=source,
                  output=output, thermo_every=200, etol=etol,
                  dt=material.dt / material.scales.time)  # a default scene's step
    atomic_write_text(rd.file(deck), text)
    log = "log.release.lammps" if deck == RELEASE_DECK else "log.lammps"
    if ranks > 1:
        run_mpirun(rd.path, ranks=ranks, deck=deck, log=log)
    else:
        with Simulation(rd.path, log=log) as sim:
            sim.file(deck)
    if source == RELEASE_SOURCE:
        rd.file(source).unlink()
    if tab.style != "table":  # lj/cut/opt: the deck did not read it
        rd.file(RELEASE_TABLE).unlink()
    return read_data(rd.file(output), velocities=False, dimension=dimension)


def next_offset(tried: list[dict], scale: float) -> float:
    """The outward offset of the input surface to fill against next, from the fills tried so far.

    The released volume grows with the offset in steps (a lattice fill gains a shell of sites at a
    time: on a 540-particle ellipsoid, offsets of 0, 0.17 r and 0.29 r gave 0.939, 0.959 and 1.028
    of the input's volume), so a fixed-point step can jump over the target.  Once one fill fell
    short and one overshot, the next offset interpolates between the two nearest the target
    (regula falsi); before that, the offset grows by the missing volume over the input's area.

    Parameters
    ----------
    tried : list of dict
        ``offset`` (m, outward) and ``volume_ratio`` (released over input) of each fill so far.
    scale : float
        The input's volume over its area, m.

    Returns
    -------
    float
        The next offset, m.
    """
    below = [t for t in tried if t["volume_ratio"] < 1.0]
    above = [t for t in tried if t["volume_ratio"] >= 1.0]
    if below and above:
        lo = max(below, key=lambda t: t["volume_ratio"])
        hi = min(above, key=lambda t: t["volume_ratio"])
        w = (1.0 - lo["volume_ratio"]) / (hi["volume_ratio"] - lo["volume_ratio"])
        return lo["offset"] + w * (hi["offset"] - lo["offset"])
    last = tried[-1]
    return last["offset"] + (1.0 - last["volume_ratio"]) * scale


def best_fill(tried: list[dict]) -> dict:
    """The fill of ``tried`` whose released volume is nearest the input's."""
    return min(tried, key=lambda t: abs(t["volume_ratio"] - 1.0))


def released_volume(model: ParticleModel) -> float:
    """Volume (area in 2D) of the object the particles make, SI: the implicit dilated mesh's in 3D
    (:func:`ljworkflow.analysis.volume`), the union of the discs with their pores filled in 2D.

    Parameters
    ----------
    model : ParticleModel
        SI.

    Returns
    -------
    float
    """
    if model.dimension == 3:
        return analysis.volume(model.positions, model.radii, "implicit")
    return analysis.area(model.positions, model.radii)


def released_shape(shape: G.Shape, model: ParticleModel, depth: G.Shape | None = None) -> dict:
    """The released object's shape against the input, judged on :data:`SHAPE_TARGETS` (3D).

    The object is its implicit dilated mesh (:func:`ljworkflow.surface.dilated_mesh`, the
    default ``ljw mesh``).  The voxel IoU counts the nodes of the mesh's own grid (spacing half
    the smallest radius, :func:`ljworkflow.surface.closed_field`) inside both, against the
    input's exact volume; the
    Hausdorff distance is :func:`ljworkflow.surface.compare`'s against the input mesh (a CSG
    shape's: marching cubes of its depth at a quarter radius).

    Parameters
    ----------
    shape : Shape
        The input surface, SI.
    model : ParticleModel
        The released object, SI.
    depth : Shape, optional
        A faster stand-in for ``shape.depth`` at the grid nodes (a mesh's sampled depth field).

    Returns
    -------
    dict
        ``volume_ratio``, ``iou``, ``hausdorff`` and ``mean_distance`` (skin diameters),
        ``watertight``; ``misses``: the targets not met, in words.
    """
    x, rad = model.positions, model.radii
    d = 2 * float(rad.min())
    mesh = surface.dilated_mesh(x, rad)
    field_, origin, voxel = surface.closed_field(x, rad)  # the mesh's inside, on its own grid
    nodes = np.argwhere(field_ >= surface.iso_level()) * voxel + origin
    both = float(np.count_nonzero((depth or shape).depth(nodes) > 0)) * voxel**3
    iou = both / (float(shape.volume) + len(nodes) * voxel**3 - both)
    reference = getattr(shape, "mesh", None)
    if reference is None:
        reference = G.DepthField(shape, d / 8, pad=d).iso(0.0)
    cmp = surface.compare(mesh, reference, samples=10_000)
    fig = dict(volume_ratio=mesh.volume / float(shape.volume), iou=iou, hausdorff=cmp["hausdorff"] / d,
               mean_distance=cmp["mean_distance"] / d, watertight=bool(mesh.watertight))
    h_target = SHAPE_TARGETS["hausdorff_csg" if sharp_edged(shape) else "hausdorff"]
    misses = []
    if abs(fig["volume_ratio"] - 1) > SHAPE_TARGETS["volume"]:
        misses.append(f"the released object's volume is {fig['volume_ratio']:.3f} of the input's (target within "
                      f"{100 * SHAPE_TARGETS['volume']:.0f} %)")
    if fig["iou"] < SHAPE_TARGETS["iou"]:
        misses.append(f"the released object's voxel IoU with the input is {fig['iou']:.3f} (target >= "
                      f"{SHAPE_TARGETS['iou']})")
    if fig["hausdorff"] > h_target:
        misses.append(f"the released object's surface is up to {fig['hausdorff']:.2f} skin diameters from the input's "
                      f"(Hausdorff; target <= {h_target})")
    fig["misses"] = misses
    return fig


def sharp_edged(shape: G.Shape) -> bool:
    """Whether ``shape`` has sharp edges: a CSG shape other than a sphere or an ellipsoid, a mesh
    with faces meeting at more than SHARP_EDGE degrees (an offset: its base's)."""
    while isinstance(shape, G.Offset):
        shape = shape.base
    if isinstance(shape, G.Mesh):
        angles = shape.mesh.face_adjacency_angles
        return bool(len(angles) and np.degrees(angles.max()) > SHARP_EDGE)
    return not isinstance(shape, (G.Sphere, G.Ellipsoid))


def rigid_alignment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``b`` moved rigidly onto ``a`` (the rotation and translation that minimise the RMS, Kabsch).

    Parameters
    ----------
    a, b : (n, d) float
        The same particles in two states, d = 2 or 3.

    Returns
    -------
    (n, d) float
        ``b`` aligned: ``a - aligned`` is the deformation.
    """
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((b - cb).T @ (a - ca))
    flip = np.ones(a.shape[1])
    flip[-1] = np.sign(np.linalg.det(u @ vt))  # a rotation, not a reflection
    return (b - cb) @ ((u * flip) @ vt) + ca


def release_figures(held: ParticleModel, released: ParticleModel) -> dict:
    """How far the release moved the object, judged on :data:`RELEASE_TARGETS`.

    Parameters
    ----------
    held, released : ParticleModel
        The fill against its walls and released: the same particles in the same order, same units.

    Returns
    -------
    dict
        ``rms_displacement``, ``max_displacement``: of the particles after the best rigid
        alignment, in skin radii; ``rg_change``: radius of gyration released / held - 1;
        ``worst``: where the particles moved most (held positions, at least 4 r apart);
        ``misses``: the targets not met, in words.
    """
    if not np.array_equal(held.ids, released.ids):
        raise ValueError("the held and released models must hold the same particles in the same order")
    d = held.dimension
    a = held.positions[:, :d]
    moved = np.linalg.norm(a - rigid_alignment(a, released.positions[:, :d]), axis=1)
    r = float(held.radii.min())
    rg = analysis.radius_of_gyration
    fig = dict(rms_displacement=float(np.sqrt(np.mean(moved**2))) / r, max_displacement=float(moved.max()) / r,
               rg_change=rg(released.positions[:, :d]) / rg(a) - 1.0,
               worst=worst_points(held.positions, moved / r, RELEASE_TARGETS["rms_displacement"], 4 * r))
    misses = []
    if fig["rms_displacement"] > RELEASE_TARGETS["rms_displacement"]:
        where = [round(v, 6) for v in fig["worst"][0]["at"]]
        misses.append(f"the release moves the object by {fig['rms_displacement']:.2f} r RMS (target "
                      f"<= {RELEASE_TARGETS['rms_displacement']} r; most, {fig['max_displacement']:.2f} r, at "
                      f"{where})")
    if abs(fig["rg_change"]) > RELEASE_TARGETS["rg_change"]:
        misses.append(f"the release changes its radius of gyration by {100 * fig['rg_change']:+.2f} % (target "
                      f"within {100 * RELEASE_TARGETS['rg_change']:.1f} %)")
    fig["misses"] = misses
    return fig
