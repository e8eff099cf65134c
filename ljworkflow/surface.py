"""Triangle meshes of a particle system (paper §5.2) and their accuracy against the input surface.

Two methods:

* ``triples`` -- the paper's: triangles of three mutually adjoining skin particles (centre
  distance below ``(r_i + r_j) * (1 + gap)``), then a dilation of every vertex along the
  average of its triangles' normals by the particle's radius.  Which adjoining triples form
  *the* surface is decided on the Delaunay tetrahedralisation of the skin centres: a
  triangle is a *wall* when its three edges adjoin; the outside is flooded from infinity
  through every face that is not a wall; the surface is the walls between the outside and
  the rest, oriented towards the outside.  This drops the triples that cross the skin where
  it is more than one particle thick (edges, corners, thin parts) -- the non-manifold fans
  a plain enumeration of triples gives -- and never makes crossing triangles.  Where the
  skin is torn (gaps wider than the gap tolerance) the flood enters the object; walls
  with the outside on both sides are kept once, oriented away from the particles, and the
  mesh reports its ``holes`` (boundary loops): use the ``implicit`` method there.
* ``implicit`` -- marching cubes (scikit-image) on a smooth summed-kernel field (Desbrun
  1997 style: ``F(x) = sum_i w(|x - p_i| / (s r_i))``, ``w(q) = (1 - q^2)^3``).  The iso
  level puts the surface of a flat fcc (111) face at one radius above its outer centres,
  so this mesh is already "dilated".  Closed by construction (zero field on the border).

Accuracy (:func:`compare`): symmetric Hausdorff and mean surface distance, volume and
area ratios, watertightness and Euler characteristic against the input mesh.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, cKDTree

from .errors import InvalidInput, MeshDefect
from .skin import _arrays, skin_mask

METHODS = ("triples", "implicit")

#: default adjoining tolerance: the diagonal of a square facet of touching spheres is
#: sqrt(2) (r_i + r_j), so 0.5 bridges it and the slight gaps of a relaxed skin.
DEFAULT_GAP = 0.5
#: implicit method: kernel support in radii and default voxel in smallest radii
SUPPORT = 2.0
IMPLICIT_VOXEL_FRACTION = 0.5


@dataclass(frozen=True, eq=False)
class SurfaceMesh:
    """A triangle mesh of a particle system, same length unit as the particles (SI for models).

    vertices : (v, 3) float
    faces : (f, 3) int, counter-clockwise seen from outside
    method : "triples" or "implicit"
    dilated : True once vertices are moved out by the particle radii
    particles : (v,) int, index of each vertex's particle in the model (triples), else None
    holes : number of boundary loops (0 for a closed mesh)
    nonmanifold_edges : number of edges shared by more than two triangles
    """

    vertices: np.ndarray
    faces: np.ndarray
    method: str
    dilated: bool = False
    particles: np.ndarray | None = None
    holes: int = 0
    nonmanifold_edges: int = 0
    _mesh: trimesh.Trimesh | None = field(default=None, repr=False)

    @property
    def trimesh(self) -> trimesh.Trimesh:
        if self._mesh is None:
            object.__setattr__(self, "_mesh", trimesh.Trimesh(self.vertices, self.faces, process=False))
        return self._mesh

    @property
    def watertight(self) -> bool:
        return bool(len(self.faces)) and self.holes == 0 and self.nonmanifold_edges == 0 and self.trimesh.is_watertight

    @property
    def volume(self) -> float:
        return float(self.trimesh.volume)

    @property
    def area(self) -> float:
        return float(self.trimesh.area)

    @property
    def euler(self) -> int:
        return int(self.trimesh.euler_number)

    def export(self, path) -> None:
        """Write PLY / STL / OBJ / OFF (by extension) atomically."""
        from pathlib import Path

        from .rundir import atomic_write_text

        path = Path(path)
        ext = path.suffix.lower().lstrip(".")
        if ext not in ("ply", "stl", "obj", "off"):
            raise InvalidInput("mesh file", str(path), "extension must be .ply, .stl, .obj or .off")
        data = self.trimesh.export(file_type=ext, encoding="ascii") if ext in ("ply", "stl") else self.trimesh.export(file_type=ext)
        atomic_write_text(path, data if isinstance(data, str) else data.decode())

    def check_closed(self) -> "SurfaceMesh":
        """Raise MeshDefect if the mesh is not a closed 2-manifold, naming the repair."""
        if not self.watertight:
            raise MeshDefect(
                f"the {self.method} mesh is not closed: {self.holes} hole(s), {self.nonmanifold_edges} non-manifold "
                "edge(s) -- the skin is torn or sparse (gaps wider than the adjoining tolerance). Fix: use "
                "method='implicit' (ljw mesh --method implicit), or a larger gap tolerance")
        return self


# ---------------------------------------------------------------- triples (§5.2)

_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])  # face k: opposite vertex k, outward


def _edge_stats(faces: np.ndarray) -> tuple[int, int]:
    """(boundary loops, non-manifold edges) of a triangle list."""
    if not len(faces):
        return 0, 0
    e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    border = uniq[count == 1]
    nonmanifold = int(np.sum(count > 2))
    if not len(border):
        return 0, nonmanifold
    nodes, inv = np.unique(border, return_inverse=True)
    inv = inv.reshape(-1, 2)
    g = sparse.coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(len(nodes),) * 2)
    return int(connected_components(g, directed=False)[0]), nonmanifold


def triangle_mesh(particles, radii=None, skin: np.ndarray | None = None, gap: float = DEFAULT_GAP,
                  voxel: float | None = None) -> SurfaceMesh:
    """Mesh through the centres of the skin particles from adjoining triples (not dilated).

    particles : ParticleModel or positions (n, 3) float with ``radii`` (n,) float
    skin : (n,) bool skin mask; default :func:`ljworkflow.skin.skin_mask` with ``voxel``
    gap : two particles adjoin when their centre distance < (r_i + r_j) * (1 + gap)
    """
    pos, rad, _, dim = _arrays(particles, radii)
    if dim != 3:
        raise InvalidInput("dimension", dim, "triangle meshes are 3D; a 2D system's outline is its skin")
    if not (math.isfinite(gap) and gap >= 0):
        raise InvalidInput("gap", gap, "must be a finite fraction >= 0 (default 0.5)")
    skin = skin_mask(pos, rad, voxel=voxel) if skin is None else np.asarray(skin, bool)
    S = np.flatnonzero(skin)
    if len(S) < 4:
        raise InvalidInput("skin", f"{len(S)} particles", "a closed mesh needs at least 4 skin particles")
    p, r = pos[S], rad[S]
    try:
        tri = Delaunay(p)
    except Exception as exc:  # qhull: flat or degenerate skin
        raise InvalidInput("skin", f"{len(S)} particles", f"cannot be tetrahedralised ({exc}); "
                           "use method='implicit'") from exc
    T, N = tri.simplices, tri.neighbors
    m = len(T)

    def adjoin(a, b):
        return np.linalg.norm(p[a] - p[b], axis=-1) < (r[a] + r[b]) * (1.0 + gap)

    fv = T[:, _TET_FACES]  # (m, 4, 3) face vertices
    wall = adjoin(fv[..., 0], fv[..., 1]) & adjoin(fv[..., 1], fv[..., 2]) & adjoin(fv[..., 2], fv[..., 0])
    # flood the outside from infinity (node m) through non-wall faces
    t_idx = np.repeat(np.arange(m), 4).reshape(m, 4)
    nb = np.where(N < 0, m, N)
    open_ = ~wall
    g = sparse.coo_matrix((np.ones(int(open_.sum())), (t_idx[open_], nb[open_])), shape=(m + 1, m + 1))
    comp = connected_components(g, directed=False)[1]
    outside = np.append(comp[:m] == comp[m], True)
    inner_side = ~outside[:m, None] & outside[nb] & wall  # walls seen from an inside tet
    sheet = outside[:m, None] & outside[nb] & wall & ((nb > t_idx) | (N < 0))
    faces = fv[inner_side]
    # orient: the fourth vertex of the inside tet must be behind the triangle
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    tet, k = np.nonzero(inner_side)
    fourth = T[tet, k]
    nrm = np.cross(b - a, c - a)
    flip = np.einsum("ij,ij->i", nrm, p[fourth] - a) > 0
    faces[flip] = faces[flip][:, ::-1]
    if sheet.any():
        # torn skin: orient the sheet walls away from the local mass of particles
        sf = fv[sheet]
        cen = p[sf].mean(axis=1)
        tree = cKDTree(pos)
        near = tree.query_ball_point(cen, 3.0 * float(rad.max()))
        inward = np.array([pos[k].mean(axis=0) for k in near]) - cen
        sn = np.cross(p[sf[:, 1]] - p[sf[:, 0]], p[sf[:, 2]] - p[sf[:, 0]])
        f2 = np.einsum("ij,ij->i", sn, inward) > 0
        sf[f2] = sf[f2][:, ::-1]
        faces = np.concatenate([faces, sf])
    used, inv = np.unique(faces, return_inverse=True)
    faces = inv.reshape(-1, 3)
    holes, nonmanifold = _edge_stats(faces)
    return SurfaceMesh(vertices=p[used], faces=faces, method="triples", particles=S[used],
                       holes=holes, nonmanifold_edges=nonmanifold)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(v, 3) float unit normals: the average of the unit normals of the triangles at each vertex (§5.2)."""
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    vn = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)


def dilate(mesh: SurfaceMesh, radii: np.ndarray) -> SurfaceMesh:
    """Move every vertex along its normal by ``radii`` ((v,) float, or (n,) per particle of the model)."""
    if mesh.dilated:
        return mesh
    radii = np.asarray(radii, float)
    if mesh.particles is not None and len(radii) != len(mesh.vertices):
        radii = radii[mesh.particles]
    v = mesh.vertices + vertex_normals(mesh.vertices, mesh.faces) * radii[:, None]
    return SurfaceMesh(vertices=v, faces=mesh.faces, method=mesh.method, dilated=True, particles=mesh.particles,
                       holes=mesh.holes, nonmanifold_edges=mesh.nonmanifold_edges)


# ---------------------------------------------------------------- implicit alternative


def _kernel(q: np.ndarray) -> np.ndarray:
    return np.where(q < 1.0, (1.0 - np.minimum(q, 1.0) ** 2) ** 3, 0.0)


@functools.lru_cache(maxsize=8)
def iso_level(support: float = SUPPORT) -> float:
    """Field value whose iso-surface lies, on average, one radius above a flat fcc (111) face.

    Calibrated numerically on a half crystal of touching unit spheres (ABC stacking, 4 layers).
    """
    a1, a2 = np.array([2.0, 0.0]), np.array([1.0, math.sqrt(3.0)])
    k = np.arange(-8, 9)
    ij = np.stack(np.meshgrid(k, k, indexing="ij"), -1).reshape(-1, 2)
    xy = ij[:, :1] * a1 + ij[:, 1:] * a2
    shift = [np.zeros(2), (a1 + a2) / 3.0, 2.0 * (a1 + a2) / 3.0]
    dz = 2.0 * math.sqrt(2.0 / 3.0)
    pts = np.concatenate([np.column_stack([xy + shift[L % 3], np.full(len(xy), -L * dz)]) for L in range(4)])
    u = np.linspace(0, 1, 12, endpoint=False)
    cell = (u[:, None, None] * a1 + u[None, :, None] * a2).reshape(-1, 2)
    z = np.linspace(0.0, support + 0.5, 400)
    probe = np.concatenate([np.repeat(cell, len(z), 0), np.tile(z, len(cell))[:, None]], axis=1)
    tree = cKDTree(pts)
    F = np.zeros(len(probe))
    for i, nbrs in enumerate(tree.query_ball_point(probe, support)):
        F[i] = _kernel(np.linalg.norm(pts[nbrs] - probe[i], axis=1) / support).sum()
    F = F.reshape(len(cell), len(z))

    def mean_height(c):
        # first height where the field falls below c, above each point of the cell
        return float(np.mean(z[np.argmax(F < c, axis=1)]))

    lo, hi = 1e-6, float(F.max())
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mean_height(mid) > 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def implicit_field(pos: np.ndarray, rad: np.ndarray, voxel: float, support: float = SUPPORT):
    """Summed-kernel field on a grid: (field (a, b, c) float, origin (3,) float).

    Particles are spread on the grid nodes with trilinear weights, then convolved (FFT)
    with the kernel, one pass per distinct radius (one per layer).
    """
    from scipy.signal import fftconvolve

    pad = support * float(rad.max()) + 2.0 * voxel
    origin = pos.min(axis=0) - pad
    shape = tuple(int(s) for s in np.ceil((pos.max(axis=0) + pad - origin) / voxel).astype(int) + 1)
    field_ = np.zeros(shape)
    for radius in np.unique(np.round(rad, 12)):
        sel = np.isclose(rad, radius, rtol=1e-9, atol=0)
        u = (pos[sel] - origin) / voxel
        i0 = np.floor(u).astype(np.int64)
        f = u - i0
        splat = np.zeros(math.prod(shape))
        for corner in np.ndindex(2, 2, 2):
            c = np.array(corner)
            w = np.prod(np.where(c, f, 1.0 - f), axis=1)
            flat = np.ravel_multi_index((i0 + c).T, shape)
            splat += np.bincount(flat, weights=w, minlength=len(splat))
        k = int(math.ceil(support * radius / voxel))
        ax = np.arange(-k, k + 1) * voxel
        q = np.sqrt(ax[:, None, None] ** 2 + ax[None, :, None] ** 2 + ax[None, None, :] ** 2) / (support * radius)
        field_ += fftconvolve(splat.reshape(shape), _kernel(q), mode="same")
    return field_, origin


def implicit_mesh(particles, radii=None, voxel: float | None = None, support: float = SUPPORT) -> SurfaceMesh:
    """Marching cubes (scikit-image) of the summed-kernel field at :func:`iso_level`; already dilated."""
    from skimage.measure import marching_cubes

    pos, rad, _, dim = _arrays(particles, radii)
    if dim != 3:
        raise InvalidInput("dimension", dim, "implicit meshes are 3D")
    voxel = IMPLICIT_VOXEL_FRACTION * float(rad.min()) if voxel is None else float(voxel)
    if not (math.isfinite(voxel) and voxel > 0):
        raise InvalidInput("voxel", voxel, "must be a finite length > 0 (default half the smallest radius)")
    F, origin = implicit_field(pos, rad, voxel, support)
    verts, faces, _, _ = marching_cubes(F, level=iso_level(support), spacing=(voxel,) * 3, allow_degenerate=False)
    mesh = trimesh.Trimesh(verts + origin, faces, process=True)
    if mesh.volume < 0:
        mesh.invert()
    holes, nonmanifold = _edge_stats(np.asarray(mesh.faces))
    return SurfaceMesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), method="implicit",
                       dilated=True, holes=holes, nonmanifold_edges=nonmanifold)


def dilated_mesh(particles, radii=None, method: str = "triples", voxel: float | None = None,
                 gap: float = DEFAULT_GAP, skin: np.ndarray | None = None) -> SurfaceMesh:
    """The visualisation mesh of §5: ``triples`` (skin, triangles, dilation) or ``implicit``.

    ``voxel`` is the skin voxel for ``triples`` and the marching-cubes voxel for ``implicit``.
    """
    if method == "triples":
        pos, rad, _, _ = _arrays(particles, radii)
        return dilate(triangle_mesh(pos, rad, skin=skin, gap=gap, voxel=voxel), rad)
    if method == "implicit":
        return implicit_mesh(particles, radii, voxel=voxel)
    raise InvalidInput("method", method, f"must be one of {', '.join(METHODS)}")


# ---------------------------------------------------------------- accuracy


def _one_sided(a: trimesh.Trimesh, b: trimesh.Trimesh, n: int, refine: int, seed: int):
    pa = trimesh.sample.sample_surface(a, n, seed=seed)[0]
    pb = trimesh.sample.sample_surface(b, 4 * n, seed=seed + 1)[0]
    d = cKDTree(pb).query(pa)[0]
    # exact point-to-triangle distance for the farthest samples: the Hausdorff candidates
    top = np.argsort(d)[-refine:]
    d[top] = trimesh.proximity.closest_point(b, pa[top])[1]
    return d


def compare(mesh, reference: trimesh.Trimesh, samples: int = 50_000, seed: int = 0) -> dict:
    """Accuracy of ``mesh`` (SurfaceMesh or trimesh) against the input surface ``reference``.

    Distances from ``samples`` random surface points of each mesh to the other (nearest of 4x
    denser samples, exact for the 200 farthest: the mean carries a bias of about a third of
    the sample spacing, the Hausdorff distance is exact up to sampling).
    Returns hausdorff, mean_distance (symmetric), volume_ratio, area_ratio, watertight,
    euler and reference_euler.
    """
    tm = mesh.trimesh if isinstance(mesh, SurfaceMesh) else mesh
    if not len(tm.faces):
        raise InvalidInput("mesh", "no triangles", "nothing to compare")
    dab = _one_sided(tm, reference, samples, 200, seed)
    dba = _one_sided(reference, tm, samples, 200, seed + 2)
    watertight = mesh.watertight if isinstance(mesh, SurfaceMesh) else bool(tm.is_watertight)
    return {
        "hausdorff": float(max(dab.max(), dba.max())),
        "mean_distance": float(0.5 * (dab.mean() + dba.mean())),
        "volume_ratio": float(tm.volume / reference.volume),
        "area_ratio": float(tm.area / reference.area),
        "watertight": watertight,
        "euler": int(tm.euler_number),
        "reference_euler": int(reference.euler_number),
    }
