"""The particle model: positions, radii, types and masses of an object, and its LAMMPS data file.

Data files use ``atom_style sphere`` (``id type diameter density x y z``), so the per-atom
radius travels with the file and OVITO / MDAnalysis read it; values are in LAMMPS reduced
units, converted with the :class:`~ljworkflow.units.Scales` recorded beside the file.

Units.  A :class:`ParticleModel` says which units it holds (``units``: ``"si"`` or ``"lj"``, the
reduced units of a deck) and is converted in exactly one place each way:
:meth:`ParticleModel.to_reduced` and :meth:`ParticleModel.to_si`.  :func:`write_data` writes a
reduced model as it is and converts an SI one with the scales it is given; :func:`read_data`
returns the file's reduced values, or SI ones when given the scales.
"""

from __future__ import annotations

import io
import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import InvalidInput
from .rundir import atomic_write_text
from .units import Scales, fmt


def ball_measure(radius, dimension: int):
    """Volume (3D) or area (2D) of a particle of ``radius``: float or (n,) float, same shape.

    It is also how LAMMPS's ``atom_style sphere`` turns a data file's density into a mass: the
    ball's volume in 3D, the disc's area in 2D (read_data doc, "density" column).
    """
    return (4.0 / 3.0) * math.pi * radius**3 if dimension == 3 else math.pi * radius**2


#: the units a model can hold: SI, or a deck's reduced ``units lj``
UNITS = ("si", "lj")


@dataclass(frozen=True, eq=False)
class ParticleModel:
    """Particles of one object, in SI units (``units="si"``, the default) or reduced (``"lj"``).

    positions : (n, 3) float, m (z = 0 in 2D)
    radii : (n,) float, m
    types : (n,) int, LAMMPS types from 1, one per radius (layer)
    masses : (n,) float, kg
    ids : (n,) int, LAMMPS atom ids
    velocities : (n, 3) float, m/s
    box : (2, 3) float, m, lower and upper corner of the simulation box
    dimension : 2 or 3
    units : "si" (the units above) or "lj" (the same quantities in one deck's reduced units)
    """

    positions: np.ndarray
    radii: np.ndarray
    types: np.ndarray
    masses: np.ndarray
    ids: np.ndarray = field(default=None)
    velocities: np.ndarray = field(default=None)
    box: np.ndarray = field(default=None)
    dimension: int = 3
    units: str = "si"

    def __post_init__(self):
        if self.units not in UNITS:
            raise InvalidInput("ParticleModel.units", self.units, "'si' or 'lj' (a deck's reduced units)")
        pos = np.ascontiguousarray(self.positions, dtype=float).reshape(-1, 3)
        n = len(pos)
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen init
        set_("positions", pos)
        for name, dtype in (("radii", float), ("masses", float), ("types", np.int64)):
            arr = np.ascontiguousarray(np.broadcast_to(getattr(self, name), (n,)), dtype=dtype)
            set_(name, arr)
        set_("ids", np.arange(1, n + 1) if self.ids is None else np.asarray(self.ids, dtype=np.int64))
        set_("velocities", np.zeros((n, 3)) if self.velocities is None else np.asarray(self.velocities, float).reshape(n, 3))
        if not np.all(np.isfinite(pos)):
            bad = int(np.flatnonzero(~np.isfinite(pos).all(axis=1))[0])
            raise InvalidInput("positions", f"row {bad}", "coordinates must be finite")
        if n and (np.any(self.radii <= 0) or np.any(self.masses <= 0)):
            raise InvalidInput("radii/masses", "<= 0", "every particle needs a positive radius and mass")
        if n and self.types.min() < 1:
            raise InvalidInput("types", int(self.types.min()), "LAMMPS types start at 1")
        if self.box is None:
            if n:
                pad = 2.0 * float(self.radii.max())
                lo, hi = pos.min(axis=0) - pad, pos.max(axis=0) + pad
            else:
                lo, hi = -np.ones(3), np.ones(3)
            if self.dimension == 2:
                lo[2], hi[2] = -0.5 * (hi[0] - lo[0]), 0.5 * (hi[0] - lo[0])
            set_("box", np.array([lo, hi]))
        else:
            set_("box", np.asarray(self.box, float).reshape(2, 3))

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def ntypes(self) -> int:
        return int(self.types.max()) if len(self) else 0

    def require(self, units: str, where: str) -> "ParticleModel":
        """This model if it holds ``units``; else an error naming the conversion that fixes it."""
        if self.units != units:
            fix = "to_si(scales)" if units == "si" else "to_reduced(scales)"
            raise InvalidInput(f"{where}: model units", self.units, f"needs a model in {units!r} units: convert "
                               f"it with ParticleModel.{fix}")
        return self

    def to_reduced(self, scales: Scales) -> "ParticleModel":
        """This SI model in the reduced units of ``scales`` (the one conversion SI -> reduced)."""
        self.require("si", "to_reduced")
        L = scales.length
        return replace(self, positions=self.positions / L, radii=self.radii / L, masses=self.masses / scales.mass,
                       velocities=self.velocities / scales.velocity, box=self.box / L, units="lj")

    def to_si(self, scales: Scales) -> "ParticleModel":
        """This reduced model in SI units (the one conversion reduced -> SI)."""
        self.require("lj", "to_si")
        L = scales.length
        return replace(self, positions=self.positions * L, radii=self.radii * L, masses=self.masses * scales.mass,
                       velocities=self.velocities * scales.velocity, box=self.box * L, units="si")

    def select(self, mask: np.ndarray) -> "ParticleModel":
        """Subset of particles (boolean mask or index array), same box."""
        return replace(self, positions=self.positions[mask], radii=self.radii[mask], types=self.types[mask],
                       masses=self.masses[mask], ids=self.ids[mask], velocities=self.velocities[mask])


def particle_arrays(particles, radii=None, dimension=None):
    """The arrays of a model or of plain positions, checked for the skin and mesh methods.

    Parameters
    ----------
    particles : ParticleModel or (n, 2|3) float
    radii : (n,) float or float, needed with plain positions
    dimension : 2 or 3, default the model's (or the positions' width)

    Returns
    -------
    positions : (n, D) float; radii : (n,) float; ids : (n,) int; D : int
    """
    if isinstance(particles, ParticleModel):
        pos, rad, ids, dim = particles.positions, particles.radii, particles.ids, particles.dimension
    else:
        pos = np.asarray(particles, dtype=float)
        if pos.ndim != 2 or pos.shape[1] not in (2, 3):
            raise InvalidInput("positions", f"shape {pos.shape}", "expected an (n, 3) or (n, 2) float array")
        if radii is None:
            raise InvalidInput("radii", None, "plain position arrays need radii (n,) or a scalar radius")
        rad = np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=float), (len(pos),)))
        ids = np.arange(1, len(pos) + 1)
        dim = pos.shape[1] if dimension is None else dimension
    dim = dimension or dim
    pos = pos[:, :dim]
    n = len(pos)
    if n == 0:
        raise InvalidInput("particles", "empty frame", "the frame holds no particles: choose another --frame")
    if n == 1:
        raise InvalidInput("particles", "1 particle", "a skin needs at least 2 particles (one particle is its own surface)")
    if not np.all(np.isfinite(pos)):
        bad = int(np.flatnonzero(~np.isfinite(pos).all(axis=1))[0])
        raise InvalidInput("positions", f"row {bad}", "coordinates must be finite (the run may have blown up)")
    if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
        raise InvalidInput("radii", "non-positive or non-finite", "every particle needs a finite radius > 0")
    return pos, rad, ids, dim


def write_data(model: ParticleModel, path: str | os.PathLike, scales: Scales | None = None, ntypes: int | None = None,
               title: str = "ljworkflow particle model", scratch: bool = False) -> Path:
    """Write ``model`` as a LAMMPS ``atom_style sphere`` data file in reduced units, atomically.

    scales : the deck's units, to convert an SI model; a reduced model is written as it is (no scales)
    scratch : a file LAMMPS reads at once and that is deleted then, written in place without the
        fsync (53 of them took 0.18 s of a mesh fill)
    """
    path = Path(path)
    if model.units == "si":
        if scales is None:
            raise InvalidInput("write_data scales", None, "an SI model needs the deck's Scales to be written in "
                               "reduced units (or pass a model already reduced: ParticleModel.to_reduced)")
        model = model.to_reduced(scales)
    elif scales is not None:
        raise InvalidInput("write_data scales", scales, "the model is already in reduced units: pass no scales")
    ntypes = max(ntypes or 0, model.ntypes, 1)
    r = model.radii
    dens = model.masses / ball_measure(r, model.dimension)
    box = model.box
    lines = [f"# {title} (units lj; SI scales in manifest.json)", "",
             f"{len(model)} atoms", f"{ntypes} atom types", ""]
    for k, ax in enumerate("xyz"):
        lines.append(f"{fmt(box[0, k])} {fmt(box[1, k])} {ax}lo {ax}hi")
    lines += ["", "Atoms # sphere", ""]
    p = model.positions
    # coordinates by %.17g: exact as repr (fmt's text), 0.7x its time (100k rows: 0.17 s against
    # 0.25 s; per value through fmt a 230k-atom file took 0.8 s).  Diameters and densities
    # repeat per type: each distinct value formatted once, by fmt.
    for values in (r, dens):  # positions: checked by ParticleModel
        if not np.isfinite(values).all():
            fmt(values[~np.isfinite(values)].flat[0])  # raises: a deck value must be finite
    (d_val, d_of), (rho_val, rho_of) = (np.unique(v, return_inverse=True) for v in (2 * r, dens))
    d_txt, rho_txt = [fmt(v) for v in d_val], [fmt(v) for v in rho_val]
    lines += ["%d %d %s %s %.17g %.17g %.17g" % (i, t, d_txt[a], rho_txt[b], x, y, z)
              for i, t, a, b, (x, y, z) in zip(model.ids.tolist(), model.types.tolist(), d_of.tolist(),
                                               rho_of.tolist(), p.tolist())]
    if np.any(model.velocities):
        v = model.velocities
        if not np.isfinite(v).all():
            fmt(v[~np.isfinite(v)].flat[0])  # raises
        lines += ["", "Velocities", ""]
        lines += ["%d %.17g %.17g %.17g 0 0 0" % (i, a, b, c) for i, (a, b, c) in zip(model.ids.tolist(), v.tolist())]
    if scratch:
        path.write_text("\n".join(lines) + "\n")
    else:
        atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def read_data(path: str | os.PathLike, scales: Scales | None = None, velocities: bool = True, *,
              dimension: int | None = None) -> ParticleModel:
    """Read an ``atom_style sphere`` data file (ours or LAMMPS ``write_data``).

    scales : the deck's units: the model is returned in SI; without them, in the file's reduced units
    velocities : False leaves them at zero unread (a third of the parse of write_data's file)
    dimension : 2 or 3 (masses from the densities), default that of ``scales``, else 3
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InvalidInput("data file", str(path), f"cannot be read ({exc.strerror})") from exc
    # sections by their header lines, each body parsed by numpy at once (a Python loop over
    # the lines took 0.7 s per read of a 95k-atom file)
    first = text.find("\n") + 1  # the first line is the title, whatever it says
    heads = [h for h in re.finditer(r"^[ \t]*(Atoms|Velocities|Masses|Bonds|PairIJ|Pair)\b(.*)$", text, re.M)
             if h.start() >= first]
    box = np.zeros((2, 3))
    natoms = None
    for raw in text[first: heads[0].start() if heads else len(text)].splitlines():
        line = raw.split("#", 1)[0].strip()
        words = line.split()
        if line.endswith("atoms"):
            natoms = int(words[0])
        for k, ax in enumerate("xyz"):
            if line.endswith(f"{ax}lo {ax}hi"):
                box[:, k] = float(words[0]), float(words[1])
    body = {}
    for h, nxt in zip(heads, heads[1:] + [None]):
        if h.group(1) == "Atoms" and "#" in h.group(2) and "sphere" not in h.group(2):
            raise InvalidInput("data file", str(path), f"atom style must be sphere, got {h.group(0).strip()!r}")
        if h.group(1) not in ("Atoms", "Velocities") or (h.group(1) == "Velocities" and not velocities):
            continue
        chunk = text[h.end(): nxt.start() if nxt else len(text)]
        try:
            body[h.group(1)] = np.loadtxt(io.StringIO(chunk), comments="#", ndmin=2) if chunk.strip() \
                else np.zeros((0, 7))
        except ValueError as exc:
            raise InvalidInput("data file", str(path), f"unreadable {h.group(1)} section ({exc})") from exc
    atoms = body.get("Atoms", np.zeros((0, 7)))
    if natoms is None or len(atoms) != natoms:
        raise InvalidInput("data file", str(path), f"declares {natoms} atoms but lists {len(atoms)}")
    if atoms.shape[1] < 7:
        raise InvalidInput("data file", str(path), f"Atoms rows have {atoms.shape[1]} columns, atom style sphere has 7")
    vels = body.get("Velocities", np.zeros((0, 4)))
    a = atoms[:, :7]
    order = np.argsort(a[:, 0], kind="stable")
    a = a[order]
    ids, types, r, dens = a[:, 0].astype(np.int64), a[:, 1].astype(np.int64), a[:, 2] / 2, a[:, 3]
    dim = dimension or (scales.dimension if scales is not None else 3)
    masses = dens * ball_measure(r, dim)
    v = np.zeros((len(a), 3))
    if len(vels):
        vid = vels[:, 0].astype(np.int64)
        k = np.minimum(np.searchsorted(ids, vid), len(ids) - 1)
        if len(ids) == 0 or np.any(ids[k] != vid):
            raise InvalidInput("data file", str(path), "lists velocities of atoms it does not have")
        v[k] = vels[:, 1:4]
    model = ParticleModel(positions=a[:, 4:7], radii=r, types=types, masses=masses, ids=ids, velocities=v, box=box,
                          dimension=dim, units="lj")
    return model if scales is None else model.to_si(scales)
