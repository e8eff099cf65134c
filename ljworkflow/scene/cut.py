"""Cutting by a tool with adaptive subdivision (paper §4.1.1, figures 2-3), in this process.

Between run segments of ``subdivide_every`` steps, :class:`Subdivider` reads the atoms from
LAMMPS, finds the particles whose surface is within ``subdivide_distance`` of the blade
(:func:`~ljworkflow.scene.subdivision.near_tool`), subdivides the big ones
(:func:`~ljworkflow.scene.subdivision.subdivide`, conservation checked at every event), adds the
children (``read_data add append``: ids continue from the largest), moves the neighbours the local
relaxation moved, deletes the parents (``compress no``: ids stay) and measures the potential-energy
jump with LAMMPS's own tables (``run 0``).  Skin particles touching the blade are reported once
each (nothing smaller to become).  Every event is a row of ``subdivisions.csv``.

:func:`figures` measures the run from its dumps: layer coherence (kernel particles within one skin
diameter of the current surface, per frame), particle counts per type, and the shape error away
from the cut.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .. import engine
from ..errors import LammpsError
from ..particles import ParticleModel, read_data
from ..rundir import atomic_write_text
from ..skin import skin_mask
from ..targets import Material
from ..units import Scales
from .objects import scaled_material
from .subdivision import conservation, near_tool, subdivide

EVENTS = "subdivisions.csv"
METRICS = "cut_metrics.csv"
#: shape error: particles starting farther than this many kernel diameters from the blade's plane
AWAY = 2.0
TEMPLATE = "scene_subdivide.j2"


def blade(deck: dict, time: float):
    """The signed distance to the scene's block tools at ``time`` (reduced), ``(p, 3) -> (p,)``.

    Parameters
    ----------
    deck : dict
        The deck context (manifest ``deck``): its ``obstacles`` of shape ``block``.
    time : float
        Reduced time (LAMMPS ``time``).

    Returns
    -------
    callable
        Negative inside a tool; the smallest over the tools.
    """
    boxes = []
    for ob in deck.get("obstacles", ()):
        if ob["shape"] == "block":
            shift = np.asarray(ob["velocity"], float) * time
            lo = np.array([-np.inf if v is None else v for v in ob["lo"]]) + shift
            hi = np.array([np.inf if v is None else v for v in ob["hi"]]) + shift
            boxes.append((lo, hi))

    def distance(p):
        out = np.full(len(p), np.inf)
        for lo, hi in boxes:
            d = np.maximum(lo - p, p - hi)  # per axis, negative inside the slab
            outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
            out = np.minimum(out, outside + np.minimum(d.max(axis=1), 0.0))
        return out

    return distance


class Subdivider:
    """The between-segments step of a cut: detect, subdivide, re-read into LAMMPS, log.

    Parameters
    ----------
    run_dir : Path
        The run directory.
    manifest : dict
        Its manifest: material, scales, deck (blade, floor), derived (stiffness), scene
        (``subdivide_distance``).
    """

    def __init__(self, run_dir: Path, manifest: dict):
        self.path = Path(run_dir)
        self.deck = manifest["deck"]
        self.scales = Scales.from_dict(manifest["scales"])
        self.material = scaled_material(Material.from_dict(manifest["material"]), manifest["derived"]["stiffness"])
        scene = manifest["scene"]
        r_skin = self.material.radii[0] / self.scales.length
        d = scene.get("subdivide_distance")
        self.distance = 2 * r_skin if d is None else d / self.scales.length
        floor = self.deck.get("floor")
        if floor is None:
            self.floor = lambda p: np.full(len(p), np.inf)
        else:
            n, level = np.asarray(floor["normal"], float), float(np.dot(floor["point"], floor["normal"]))
            self.floor = lambda p: p @ n - level
        self.rows: list[str] = []
        self.reported: set[int] = set()
        self.refused = {"smallest type": 0, "no room": 0}
        self.worst = {"mass": 0.0, "momentum": 0.0, "kinetic_energy": 0.0, "volume": 0.0}
        self.jumps: list[float] = []  # NumPy, per event (pair energies, reduced)
        self.lammps_jumps: list[tuple[float, float]] = []  # per batch: (LAMMPS pe change, NumPy sum)
        self.children = 0
        self.seconds = 0.0  # wall time of the bookkeeping: detection, subdivision, re-reading

    def model(self, sim) -> ParticleModel:
        return ParticleModel(positions=sim.gather("x"), radii=sim.gather("radius"), types=sim.gather("type"),
                             masses=sim.gather("mass"), ids=sim.gather("id"), velocities=sim.gather("v"),
                             dimension=sim.dimension, units="lj")

    def __call__(self, sim) -> bool:
        """One check; True if atoms changed (the next segment then needs its setup)."""
        t0 = time.perf_counter()
        try:
            return self._check(sim)
        finally:
            self.seconds += time.perf_counter() - t0

    def _check(self, sim) -> bool:
        model = self.model(sim)
        tool = blade(self.deck, sim.thermo("time"))
        ids = near_tool(model, tool, self.distance)
        fresh = [int(i) for i in ids if int(i) not in self.reported]
        if not fresh:
            return False
        # children and the particles the relaxation moves keep clear of the floor too
        res = subdivide(model, fresh, self.material, tool=lambda p: np.minimum(tool(p), self.floor(p)))
        for r in res.refused:
            if r.reason == "smallest type" or r.parent not in self.reported:
                self.refused[r.reason] += 1
            self.reported.add(r.parent)  # reported once: the skin stays the skin
        if not res.events:
            return False
        for key, err in res.conservation.items():
            self.worst[key] = max(self.worst[key], err)
        step = sim.step
        pe0 = sim.thermo("pe")
        out = res.model
        old = np.isin(out.ids, model.ids)  # model.ids are sorted (gathered by id)
        kids = ~old
        # children first: read_data add append numbers them from the largest id, as subdivide did
        sim.create_atoms(out.types[kids], out.positions[kids], out.radii[kids], out.masses[kids],
                         out.velocities[kids])
        before = model.positions[np.searchsorted(model.ids, out.ids[old])]
        moved = np.any(out.positions[old] != before, axis=1)  # by the local relaxation
        sim.set_positions(out.ids[old][moved], out.positions[old][moved])
        sim.commands(engine.render(TEMPLATE, parents=[e.parent for e in res.events]))
        got = sim.gather("id")
        if len(got) != len(out) or np.any(got != np.sort(out.ids)):
            raise LammpsError(f"atom ids after the subdivision at step {step} are not the children's",
                              str(sim.log_path))
        pe1 = sim.thermo("pe")
        batch = sum(e.energy_jump for e in res.events)
        self.lammps_jumps.append((pe1 - pe0, batch))
        for e in res.events:
            self.jumps.append(e.energy_jump)
            self.children += len(e.children)
            self.rows.append(f"{step},{e.parent},{e.parent_type},{' '.join(map(str, e.children))},{e.child_type},"
                             f"{e.energy_jump:.9g},{e.gap:.6g}")
        self.write()
        return True

    def write(self):
        atomic_write_text(self.path / EVENTS, "step,parent_id,parent_type,child_ids,child_type,energy_jump_reduced,"
                          "gap_over_r0\n" + "".join(r + "\n" for r in self.rows))

    def summary(self) -> dict:
        """``figures.subdivision``: events, children, refusals, worst conservation errors, energy jumps."""
        eps = self.material.pair(self.material.ntypes, self.material.ntypes).epsilon / self.scales.energy
        lj = np.array(self.lammps_jumps) if self.lammps_jumps else np.zeros((0, 2))
        return {"events": len(self.jumps), "children": self.children, "refused": dict(self.refused),
                "bookkeeping_seconds": self.seconds,
                "conservation": dict(self.worst), "distance_reduced": self.distance,
                "energy_jump_mean_kernel_eps": float(np.mean(self.jumps) / eps) if self.jumps else 0.0,
                "energy_jump_max_kernel_eps": float(np.max(self.jumps) / eps) if self.jumps else 0.0,
                "energy_jump_lammps_reduced": float(lj[:, 0].sum()), "energy_jump_numpy_reduced": float(lj[:, 1].sum()),
                "energy_jump_lammps_vs_numpy_max": float(np.max(np.abs(lj[:, 0] - lj[:, 1]) / np.maximum(
                    np.abs(lj[:, 1]), 1e-300))) if len(lj) else 0.0}


def dump_frames(path: Path):
    """Yield ``(step, ParticleModel)`` (reduced, ids and types) per frame of a text dump whose
    atom count changes (MDAnalysis, behind :mod:`ljworkflow.trajectory`, refuses that).

    The columns are the scene deck's: ``id type x y z vx vy vz radius``; a step written twice is
    yielded once.
    """
    seen = set()
    for block in Path(path).read_text().split("ITEM: TIMESTEP")[1:]:
        lines = block.split("\n")
        step, n = int(lines[1]), int(lines[3])
        if step in seen:
            continue
        seen.add(step)
        head = next(k for k, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS"))
        a = np.loadtxt(lines[head + 1: head + 1 + n], ndmin=2)
        dim = 2 if np.all(a[:, 4] == 0) else 3
        yield step, ParticleModel(positions=a[:, 2:5], radii=a[:, 8], types=a[:, 1].astype(int), masses=1.0,
                                  ids=a[:, 0].astype(int), velocities=a[:, 5:8], dimension=dim, units="lj")


def kernel_near_surface(model: ParticleModel, tool=None) -> int:
    """Kernel particles within one skin diameter of the current surface.

    The surface is that of the external particles (voxel skin test, paper §5.1) and the tool's
    (a slit narrower than a voxel is closed to the skin test); a kernel particle is near it when
    its own surface is less than one skin diameter deep: ``min_e |x_k - x_e| + r_e - R_k < 2 r_skin``
    or ``d_tool(x_k) - R_k < 2 r_skin`` (a correctly layered kernel, under two skin layers, is four
    skin radii deep).
    """
    r_skin = float(model.radii.min())
    kernel = model.types == model.types.max()
    if not kernel.any() or model.types.max() == 1:
        return 0
    ext = skin_mask(model)
    near = ext[kernel].copy()
    if ext.any():
        d, j = cKDTree(model.positions[ext]).query(model.positions[kernel])
        near |= d + model.radii[ext][j] - model.radii[kernel] < 2 * r_skin
    if tool is not None:
        near |= np.asarray(tool(model.positions[kernel])) - model.radii[kernel] < 2 * r_skin
    return int(np.count_nonzero(near))


def figures(run_dir: Path, manifest: dict, subdivider: Subdivider | None) -> dict:
    """Coherence, counts per type and shape error from the dumps; the metrics CSV.

    Returns
    -------
    dict
        ``coherence`` {``kernel_near_surface_max``, ``_initial``, ``_final``}, ``particles``
        {type: count} at the end, ``shape_error_away`` (aligned RMSD over the size, of the
        original particles starting more than AWAY kernel diameters from the blade's plane,
        initial.data vs final.data), ``subdivision`` (:meth:`Subdivider.summary`).
    """
    ntypes = int(manifest["deck"]["ntypes"])
    rows = []
    for step, m in dump_frames(run_dir / "traj.lammpstrj"):
        counts = np.bincount(m.types, minlength=ntypes + 1)[1:]
        rows.append([step, kernel_near_surface(m, blade(manifest["deck"], step * manifest["deck"]["dt"])), len(m),
                     *counts])
    rows = np.array(rows, dtype=float)
    header = "step,kernel_near_surface,particles," + ",".join(f"type{t}" for t in range(1, ntypes + 1))
    atomic_write_text(run_dir / METRICS, header + "\n" + "".join(",".join(f"{v:.0f}" for v in r) + "\n" for r in rows))
    a, b = read_data(run_dir / "initial.data"), read_data(run_dir / "final.data")
    R_k = a.radii.max()
    away = a.ids[np.abs(a.positions[:, 0]) > AWAY * 2 * R_k]
    ia, ib = np.isin(a.ids, away) & np.isin(a.ids, b.ids), np.isin(b.ids, away)
    pa, pb = a.positions[ia][np.argsort(a.ids[ia])], b.positions[ib][np.argsort(b.ids[ib])]
    c = pa - pa.mean(0)
    size = float(np.sqrt((c * c).sum(1).mean()))
    d = (pb - pb.mean(0)) - c  # translation removed; a cut does not turn the object
    out = {"coherence": {"kernel_near_surface_max": int(rows[:, 1].max()), "kernel_near_surface_initial": int(rows[0, 1]),
                         "kernel_near_surface_final": int(rows[-1, 1])},
           "particles": {str(t): int(v) for t, v in enumerate(np.bincount(b.types, minlength=ntypes + 1)[1:], 1)},
           "shape_error_away": float(np.sqrt((d * d).sum(1).mean()) / size) if size else math.nan,
           "frames": len(rows)}
    out["subdivision"] = subdivider.summary() if subdivider is not None else {
        "events": 0, "children": 0, "conservation": {"mass": 0.0, "momentum": 0.0, "kinetic_energy": 0.0, "volume": 0.0}}
    return out
