"""External (skin) particles by the paper's voxel method (§5.1).

1. split the bounding box into voxels of side ``voxel``;
2. first pass: mark every voxel intersecting a particle (exact sphere-box test).
   Unmarked voxels connected to the outside are removed; unmarked pockets enclosed by
   the particles and smaller than ``max_cavity`` (the voids of a packing) are marked too,
   otherwise a voxel finer than the gaps between spheres would see the whole interior as
   surface.  Larger enclosed pockets are real cavities and keep their inner skin;
   second pass: remove marked voxels whose 26 neighbours (8 in 2D) are all marked;
3. the skin is the particles intersecting the remaining (boundary) voxels -- among those
   touching a voxel, the ones reaching (nearly) deepest into it, so a graze from a hollow
   of the outer layer does not count.

Everything is vectorised over particles: a particle of radius r touches voxels within
``ceil(r / voxel)`` of its own, so the passes loop over that small stencil of offsets only.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy import ndimage

from .checks import as_float
from .errors import InvalidInput
from .particles import ParticleModel, ball_measure, particle_arrays

#: step 3: a remaining voxel names the particles reaching into it within a quarter voxel of
#: the deepest one.  Any contact (the literal wording) also names second-layer particles
#: grazing it from the hollows of the outer layer: on two fills of ljworkflow.fill (lattice
#: and growth, sphere of 14 r) precision rises from 0.90-0.91 (any contact) to 0.99, on the
#: reference fills from 0.93-0.99 to 0.95-0.99; recall stays 1.000.  A fixed minimum overlap
#: instead loses face particles where a flat face meets the grid in a thin voxel layer.
DEFAULT_SHARE = 0.25

#: default voxel side as a fraction of the smallest radius.  Measured (benchmarks/skin_mesh.py,
#: relaxed fill of the cube with holes, 90k particles): recall 1.000 at 0.75, 1.0 and 1.25;
#: precision 0.900, 0.996, 0.999 -- finer voxels fall through the vacancies of the outer
#: layer and reach the second one; much coarser (>= 1.5) a voxel spans two layers itself.
#: 1.0 keeps the stencil at 3^3 voxels: 1M particles in 2.4 s on one core.
DEFAULT_VOXEL_FRACTION = 1.0


class _Grid:
    """Voxel grid over the padded bounding box; each particle's voxel and in-voxel fraction."""

    def __init__(self, pos: np.ndarray, rad: np.ndarray, voxel: float):
        self.h = float(voxel)
        rmax = float(rad.max())
        # one free voxel layer around the particles, so the outside is connected
        self.origin = pos.min(axis=0) - rmax - 1.5 * self.h
        top = pos.max(axis=0) + rmax + 1.5 * self.h
        self.shape = tuple(int(s) for s in np.ceil((top - self.origin) / self.h).astype(int) + 1)
        cells = math.prod(self.shape)
        if cells > 2_000_000_000:
            raise InvalidInput("voxel", voxel, f"gives {cells:.3g} voxels; use a larger voxel (about the smallest radius)")
        u = (pos - self.origin) / self.h
        self.cell = np.floor(u).astype(np.int64)
        self.frac = u - self.cell
        self.rh = rad / self.h
        self.reach = np.ceil(rad / self.h).astype(np.int64)
        self.strides = np.array([math.prod(self.shape[k + 1:]) for k in range(len(self.shape))], dtype=np.int64)

    def touches(self):
        """Yield (particle indices, flat voxel indices, depths) for every particle-voxel
        intersection; depth: how far (voxel sides) the sphere reaches into the voxel."""
        D = self.cell.shape[1]
        for k in np.unique(self.reach):
            sel = np.flatnonzero(self.reach == k)
            rh = self.rh[sel]
            rr = rh**2
            f, base = self.frac[sel], self.cell[sel] @ self.strides
            offs = np.arange(-k, k + 1)
            # squared distance, along each axis, from the centre to the voxel at offset o
            axis = [np.maximum(0.0, np.maximum(offs[:, None] - f[:, a], f[:, a] - offs[:, None] - 1.0)) ** 2
                    for a in range(D)]
            for o in itertools.product(range(2 * k + 1), repeat=D):
                d2 = axis[0][o[0]].copy()
                for a in range(1, D):
                    d2 += axis[a][o[a]]
                hit = np.flatnonzero(d2 < rr)
                if len(hit):
                    shift = int(np.dot(offs[list(o)], self.strides))
                    yield sel[hit], base[hit] + shift, rh[hit] - np.sqrt(d2[hit])


def default_voxel(radii: np.ndarray) -> float:
    """Voxel side (same unit as radii): ``DEFAULT_VOXEL_FRACTION`` x the smallest radius."""
    return DEFAULT_VOXEL_FRACTION * float(np.min(radii))


def boundary_voxels(particles, radii=None, voxel: float | None = None, max_cavity: float | None = None,
                    dimension: int | None = None):
    """Both passes of §5.1; returns (grid, marked, boundary) with boolean voxel arrays of ``grid.shape``."""
    if dimension not in (None, 2, 3):
        raise InvalidInput("dimension", dimension, "2 or 3 (default: the model's, or the positions' width)")
    pos, rad, _, dim = particle_arrays(particles, radii, dimension)
    voxel = default_voxel(rad) if voxel is None else as_float("voxel", voxel)
    if not (math.isfinite(voxel) and voxel > 0):
        raise InvalidInput("voxel", voxel, "must be a finite length > 0 (default: the smallest radius)")
    if max_cavity is not None and not as_float("max_cavity", max_cavity) >= 0:  # NaN too
        raise InvalidInput("max_cavity", max_cavity, "a volume (length^D) >= 0; inf: every enclosed pocket is a void")
    grid = _Grid(pos, rad, voxel)
    marked = np.zeros(math.prod(grid.shape), dtype=bool)
    for _, vox, _ in grid.touches():
        marked[vox] = True
    marked = marked.reshape(grid.shape)
    # unmarked pockets not connected to the outside (background connectivity: faces only)
    labels, count = ndimage.label(~marked)
    if count > 1:
        sizes = np.bincount(labels.ravel())
        outside = np.unique(np.concatenate([np.unique(np.take(labels, [0, -1], axis=a)) for a in range(dim)]))
        if max_cavity is None:
            # a packing void is smaller than the largest particle
            max_cavity = ball_measure(float(rad.max()), dim)
        small = sizes * voxel**dim <= max_cavity
        small[outside] = False
        small[0] = False
        marked |= small[labels]
    interior = ndimage.binary_erosion(marked, structure=np.ones((3,) * dim, dtype=bool), border_value=0)
    return grid, marked, marked & ~interior


def skin_mask(particles, radii=None, voxel: float | None = None, max_cavity: float | None = None,
              dimension: int | None = None, share: float = DEFAULT_SHARE) -> np.ndarray:
    """External particles (paper §5.1).

    particles : ParticleModel, or positions (n, 3) / (n, 2) float with ``radii``
    radii : (n,) float or scalar, only with plain positions
    voxel : voxel side, same length unit; default the smallest radius
    max_cavity : enclosed empty pockets up to this volume (length^D) count as packing voids;
        default the volume of the largest particle
    share : step 3 counts, in each remaining voxel, the particles reaching within ``share``
        voxel sides as deep into it as the deepest one (``inf``: every particle touching it,
        the paper's literal wording)
    Returns (n,) bool, True for skin particles.
    """
    if not (as_float("share", share) >= 0.0):
        raise InvalidInput("share", share, "must be >= 0 voxel sides (inf: any contact)")
    grid, _, boundary = boundary_voxels(particles, radii, voxel, max_cavity, dimension)
    flat = boundary.ravel()
    hits = [(idx[keep], vox[keep], depth[keep]) for idx, vox, depth in grid.touches()
            for keep in [flat[vox]] if keep.any()]
    idx, vox, depth = (np.concatenate(a) for a in zip(*hits))
    deepest = np.full(flat.size, -np.inf)
    np.maximum.at(deepest, vox, depth)
    mask = np.zeros(len(grid.cell), dtype=bool)
    mask[idx[depth >= deepest[vox] - share]] = True
    return mask


def skin_ids(model: ParticleModel, voxel: float | None = None, max_cavity: float | None = None,
             share: float = DEFAULT_SHARE) -> np.ndarray:
    """LAMMPS ids (k,) int of the external particles of ``model``, sorted."""
    return np.sort(model.ids[skin_mask(model, voxel=voxel, max_cavity=max_cavity, share=share)])
