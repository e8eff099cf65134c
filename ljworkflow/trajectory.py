"""Frames of a particle system from a run directory, a LAMMPS dump or a data file, read lazily.

Dumps are read with MDAnalysis (``format="LAMMPSDUMP"``, frames sorted by atom id) and
need ``id type x y z`` (or ``xs ys zs`` / ``xu yu zu``) and, for the per-atom size,
``radius`` or ``diameter``.  A dump without a size column takes the radius of each type
from the run's ``manifest.json`` (``material -> radii``: a list indexed by type - 1 or a
mapping type -> radius, in metres) or from ``radii=``.  Reduced lengths are converted to SI
with the run's ``Scales`` (manifest key ``scales``); plain files outside a run directory
are taken as already in the user's unit unless ``scales`` is given.

Per-frame surface series: :func:`surface_series` writes skin count, mesh volume and
area for every frame to CSV, and optionally each frame's mesh (PLY / STL / OBJ).
"""

from __future__ import annotations

import csv
import io
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .errors import InvalidInput
from .particles import ParticleModel, read_data
from .rundir import atomic_write_text, read_manifest
from .skin import skin_mask
from .surface import DEFAULT_METHOD, dilated_mesh
from .units import Scales

_DUMP_GLOBS = ("*.lammpstrj", "dump*", "*.dump")
_DATA_GLOBS = ("*.data", "data.*")


@dataclass(frozen=True)
class Frame:
    """One frame: ``index`` in the source, LAMMPS ``timestep``, ``time`` (s, NaN if the time step is unknown)
    and the SI ``model``."""

    index: int
    timestep: int
    time: float
    model: ParticleModel


def _type_radii(spec) -> dict[int, float] | None:
    if spec is None:
        return None
    if isinstance(spec, dict):
        return {int(k): float(v) for k, v in spec.items()}
    if np.ndim(spec) == 0:
        return {0: float(spec)}  # one radius for every type
    return {k + 1: float(v) for k, v in enumerate(spec)}


def _box_low(path: Path, offset: int) -> np.ndarray:
    """(3,) float lower box corner of the dump frame starting at byte ``offset`` (MDAnalysis shifts
    positions so the box starts at 0; we keep LAMMPS coordinates)."""
    with open(path) as f:
        f.seek(offset)
        for line in f:
            if line.startswith("ITEM: BOX BOUNDS"):
                rows = [list(map(float, f.readline().split())) for _ in range(3)]
                break
        else:
            raise InvalidInput("dump", str(path), "a frame lacks its 'ITEM: BOX BOUNDS'")
    lo = np.array([r[0] for r in rows])
    if len(rows[0]) == 3:  # triclinic: bounds of the tilted box, as MDAnalysis reads them
        xy, xz, yz = rows[0][2], rows[1][2], rows[2][2]
        lo[0] -= min(0.0, xy, xz, xy + xz)
        lo[1] -= min(0.0, yz)
    return lo


def _dump_columns(path: Path) -> list[str]:
    with open(path) as f:
        for line in f:
            if line.startswith("ITEM: ATOMS"):
                return line.split()[2:]
    raise InvalidInput("dump", str(path), "has no 'ITEM: ATOMS' header: not a LAMMPS text dump")


class Trajectory:
    """Lazy frames of ``source`` (run directory, dump or data file), ``len``, indexing, iteration.

    scales : length/energy/mass of one reduced unit; default the run's manifest, else SI as is
    radii : per-type radius fallback in metres (list by type - 1, mapping, or one number)
    dt : LAMMPS time step in reduced units, for frame times (default manifest ``dt`` or ``deck.dt``; else NaN)
    """

    def __init__(self, source: str | os.PathLike, scales: Scales | None = None, radii=None, dt: float | None = None):
        path = Path(source)
        if not path.exists():
            raise InvalidInput("source", str(path), "does not exist: give a run directory, a dump or a data file")
        manifest = read_manifest(path if path.is_dir() else path.parent, missing={})
        if path.is_dir():
            files = sorted({f for g in _DUMP_GLOBS for f in path.glob(g) if f.is_file()})
            kind = "dump"
            if not files:
                files, kind = sorted({f for g in _DATA_GLOBS for f in path.glob(g) if f.is_file()}), "data"
            if not files:
                raise InvalidInput("source", str(path), "holds no dump (*.lammpstrj) and no data file (*.data)")
            path = max(files, key=lambda f: f.stat().st_mtime_ns)  # the latest written; pass a file to choose
        else:
            with open(path) as f:
                head = f.read(200)
            kind = "dump" if head.startswith("ITEM:") else "data"
        self.path, self.kind = path, kind
        if scales is None:
            scales = Scales.from_dict(manifest["scales"]) if "scales" in manifest else Scales()
        self.scales = scales
        # scene run directories record the deck's reduced time step under "deck"
        dt = dt if dt is not None else manifest.get("dt", manifest.get("deck", {}).get("dt", np.nan))
        self.dt = float(dt)
        self.radii = _type_radii(radii if radii is not None else manifest.get("material", {}).get("radii"))
        self._universe = None
        if kind == "dump":
            self._open_dump()

    def _open_dump(self):
        import MDAnalysis as mda  # ~1 s of import: only where a dump is read

        cols = _dump_columns(self.path)
        missing = [c for c in ("id", "type") if c not in cols]
        if not any(all(f"{a}{s}" in cols for a in "xyz") for s in ("", "s", "u")):
            missing.append("x y z")
        if missing:
            raise InvalidInput("dump columns", " ".join(cols), f"missing {', '.join(missing)}: dump at least "
                               "'id type x y z radius' (dump ... custom ... id type x y z vx vy vz radius)")
        self._size = "radius" if "radius" in cols else "diameter" if "diameter" in cols else None
        if self._size is None and self.radii is None:
            raise InvalidInput("dump columns", " ".join(cols), "no radius or diameter column and no per-type "
                               "radii in manifest.json (material -> radii): add 'radius' to the dump or pass radii")
        extra = [c for c in (self._size, "mass") if c and c in cols]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # MDAnalysis guesses masses and warns
            self._universe = mda.Universe(str(self.path), format="LAMMPSDUMP", additional_columns=extra)

    def __len__(self) -> int:
        return len(self._universe.trajectory) if self._universe is not None else 1

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def __getitem__(self, k: int) -> Frame:
        n = len(self)
        if not -n <= k < n:
            raise InvalidInput("frame", k, f"the source has {n} frame(s): use 0..{n - 1} or -1 for the last")
        k %= n
        if self._universe is None:
            return Frame(0, 0, 0.0, read_data(self.path, self.scales))
        u = self._universe
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ts = u.trajectory[k]
        types = np.asarray(u.atoms.types).astype(np.int64)
        L = self.scales.length
        if not len(types):
            raise InvalidInput("frame", k, "is empty (0 atoms): choose another frame")
        if self._size is not None:
            r = np.asarray(ts.data[self._size], float) * (0.5 if self._size == "diameter" else 1.0) * L
        else:
            get = self.radii.get
            r = np.array([get(int(t), get(0, np.nan)) for t in types])
            if np.isnan(r).any():
                raise InvalidInput("material radii", self.radii, f"no radius for type(s) {sorted(set(types[np.isnan(r)]))}")
        masses = np.asarray(ts.data["mass"], float) * self.scales.mass if "mass" in ts.data else np.ones(len(types))
        low = _box_low(self.path, u.trajectory._offsets[k])
        model = ParticleModel(positions=(ts.positions.astype(float) + low) * L, radii=r, types=types, masses=masses,
                              ids=np.asarray(u.atoms.ids, dtype=np.int64), dimension=self.scales.dimension)
        step = int(ts.data.get("step", k))
        return Frame(k, step, step * self.dt * self.scales.time, model)


def frame_model(source, frame: int = -1, scales: Scales | None = None, radii=None) -> ParticleModel:
    """The SI model of one frame (default the last) of ``source``."""
    return Trajectory(source, scales, radii)[frame].model


def surface_series(trajectory: Trajectory, out_csv: str | os.PathLike, method: str = DEFAULT_METHOD,
                   voxel: float | None = None, mesh_dir: str | os.PathLike | None = None,
                   mesh_format: str = "ply", frames=None, progress: bool = False) -> list[dict]:
    """Per frame: skin count, dilated mesh volume (m^3) and area (m^2), closedness; CSV written atomically.

    frames : iterable of frame indices (default all); mesh_dir : write ``frame_<k>.<mesh_format>`` there.
    """
    frames = range(len(trajectory)) if frames is None else list(frames)
    if mesh_dir is not None:
        Path(mesh_dir).mkdir(parents=True, exist_ok=True)
    rows = []
    it = frames
    if progress:
        it = tqdm(frames, desc="frames", unit="frame")
    for k in it:
        f = trajectory[k]
        skin = skin_mask(f.model)
        mesh = dilated_mesh(f.model, method=method, voxel=voxel if method == "implicit" else None)
        rows.append({"frame": f.index, "timestep": f.timestep, "time_s": f.time, "particles": len(f.model),
                     "skin": int(skin.sum()), "volume_m3": mesh.volume, "area_m2": mesh.area,
                     "closed": mesh.closed, "nonmanifold_edges": mesh.nonmanifold_edges,
                     "uncovered": mesh.uncovered})
        if mesh_dir is not None:
            mesh.export(Path(mesh_dir) / f"frame_{f.index:05d}.{mesh_format}")
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["frame"])
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(out_csv, buf.getvalue())
    return rows
