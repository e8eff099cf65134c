"""Triangle meshes of a particle system (paper §5.2) and their accuracy against the input surface.

Two methods:

* ``triples`` -- the paper's: triangles of three mutually adjoining particles (centre
  distance below ``(r_i + r_j) * (1 + gap)``) covering the object, then a dilation of every
  vertex along the average of its triangles' normals by the particle's radius.  Which
  adjoining triples form *the* surface is decided on the Delaunay tetrahedralisation of
  the centres (qhull): a tetrahedron is *solid* when its four particles mutually adjoin;
  the outside is flooded from infinity through the non-solid ones; the surface is the
  faces between solid tetrahedra and the outside, oriented towards it.  So it is closed by
  construction, its vertices are external particles (99 % of them in the §5.1 skin), and it
  never has crossing triangles nor the non-manifold fans a plain enumeration of adjoining
  triples gives where the skin is more than one particle thick (edges, corners, thin
  parts); voids of the packing that the outside does not reach are ignored.  Where the
  skin is torn or sparse (gaps wider than the tolerance) solid tetrahedra touch by an edge
  only or particles are left alone: the mesh counts its ``nonmanifold_edges`` and the
  ``uncovered`` particles, and :meth:`SurfaceMesh.check_closed` points to ``implicit``.
  The dilation is mitred by default (see :func:`dilate`).
* ``implicit`` -- marching cubes (scikit-image) on a smooth summed-kernel field (Desbrun
  1997 style: ``F(x) = sum_i w(|x - p_i| / (s r_i))``, ``w(q) = (1 - q^2)^3``).  The iso
  level puts the surface of a flat fcc (111) face at one radius above its outer centres,
  so this mesh is already "dilated".  Closed by construction (zero field on the border).
  The default (:data:`DEFAULT_METHOD`): on real fills the triples surface is not closed at
  every size (gaps of the skin wider than the tolerance leave edge-touching solid
  tetrahedra) and, closed, can bridge a concave edge into a wrong genus; the implicit one
  is closed at every size and meets the volume and Hausdorff figures of issue 24.

Accuracy (:func:`compare`): symmetric Hausdorff and mean surface distance, volume and
area ratios, watertightness and Euler characteristic against the input mesh.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage, sparse
from scipy.sparse.csgraph import connected_components
from scipy.signal import fftconvolve
from scipy.spatial import Delaunay, cKDTree

from .errors import InvalidInput, MeshDefect
from .particles import ball_measure, particle_arrays
from .rundir import atomic_write_text
from .skin import skin_mask

METHODS = ("triples", "implicit")
#: the default of :func:`dilated_mesh` and ``ljw mesh``: ``implicit`` is closed at every size;
#: on held fills of ljw fill (CSG sphere, scan-like blob, torus, cube with holes; growth and
#: lattice; 0.2k-95k particles) volume +0.5 to +1.2 % from 1k particles (+2.1 % at 0.75-0.9k),
#: Hausdorff 0.18-0.32 d smooth, 0.42-0.54 d CSG; the paper's triples left non-manifold edges
#: (blob 171, torus 915, cube 212 and 29k particles) or, closed, a wrong genus and 1.4-1.6 d
#: (cube 1.4k and 5.8k, blob 88k) -- benchmarks/skin_mesh.py, docs/design-notes.md
DEFAULT_METHOD = "implicit"

#: default adjoining tolerance: the diagonal of a square facet of touching spheres is
#: sqrt(2) (r_i + r_j), so >= 0.42 is needed; 0.8 also bridges the vacancies of a relaxed
#: outer layer (measured on the reference fills: the volume error falls from 4-5 % at 0.5
#: to 1-3 % at 0.8).  Cost: slots narrower than 0.8 particle diameters are bridged.
DEFAULT_GAP = 0.8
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
    uncovered : particles left outside the mesh (triples: torn or sparse skin; those that are
        no corner of an inside tetrahedron)
    """

    vertices: np.ndarray
    faces: np.ndarray
    method: str
    dilated: bool = False
    particles: np.ndarray | None = None
    holes: int = 0
    nonmanifold_edges: int = 0
    uncovered: int = 0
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
    def closed(self) -> bool:
        """Watertight and enclosing every particle: what the visualisation needs."""
        return self.watertight and self.uncovered == 0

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

        path = Path(path)
        ext = path.suffix.lower().lstrip(".")
        if ext not in ("ply", "stl", "obj", "off"):
            raise InvalidInput("mesh file", str(path), "extension must be .ply, .stl, .obj or .off")
        # text formats, so the atomic text writer serves them all
        kw = {"ply": {"file_type": "ply", "encoding": "ascii"}, "stl": {"file_type": "stl_ascii"}}.get(ext, {"file_type": ext})
        data = self.trimesh.export(**kw)
        atomic_write_text(path, data if isinstance(data, str) else data.decode())

    def check_closed(self) -> "SurfaceMesh":
        """Raise MeshDefect if the mesh is not a closed 2-manifold, naming the repair."""
        if not self.closed:
            raise MeshDefect(
                f"the {self.method} mesh is not closed: {self.holes} hole(s), {self.nonmanifold_edges} non-manifold "
                f"edge(s), {self.uncovered} particle(s) outside -- the skin is torn or sparse (gaps wider than the adjoining tolerance). Fix: use "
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


def triangle_mesh(particles, radii=None, gap: float = DEFAULT_GAP, skin: np.ndarray | bool | None = None) -> SurfaceMesh:
    """Mesh through the centres of the external particles from adjoining triples (not dilated).

    particles : ParticleModel or positions (n, 3) float with ``radii`` (n,) float
    gap : two particles adjoin when their centre distance < (r_i + r_j) * (1 + gap)
    skin : (n,) bool external particles (default :func:`ljworkflow.skin.skin_mask`): only
        they and the particles within adjoining reach of them are tetrahedralised (about
        half the points of a 100k object, twice as fast); if the outside leaks under the
        skin, every particle is.  ``False``: every particle from the start.

    A Delaunay tetrahedron of the centres is *solid* when its four particles mutually
    adjoin; the outside is flooded from infinity through the tetrahedra that are not solid;
    the surface is the faces of solid tetrahedra on the outside, oriented towards it.
    Every such face is a triple of mutually adjoining external particles (§5.2); the
    surface is closed by construction; enclosed voids of the packing are ignored.
    """
    pos, rad, _, dim = particle_arrays(particles, radii)
    if dim != 3:
        raise InvalidInput("dimension", dim, "triangle meshes are 3D; a 2D system's outline is its skin")
    if not (math.isfinite(gap) and gap >= 0):
        raise InvalidInput("gap", gap, "must be a finite fraction >= 0 (default 0.8)")
    if len(pos) < 4:
        raise InvalidInput("particles", f"{len(pos)} particles", "a closed mesh needs at least 4 particles")
    everyone, radii_all = pos, rad
    shell = np.arange(len(pos))
    if skin is not False:
        skin = skin_mask(pos, rad) if skin is None or skin is True else np.asarray(skin, bool)
        near = cKDTree(pos).query_ball_point(pos[skin], 2.0 * float(rad.max()) * (1.0 + gap), return_sorted=False)
        shell = np.unique(np.concatenate([np.flatnonzero(skin)] + [np.asarray(k, dtype=np.int64) for k in near]))
        if len(shell) < 4:
            raise InvalidInput("skin", f"{len(shell)} particles", "a closed mesh needs at least 4 skin particles")
        pos, rad = pos[shell], rad[shell]
    try:
        tri = Delaunay(pos)
    except Exception as exc:  # qhull: flat or degenerate set
        raise InvalidInput("particles", f"{len(pos)} particles", f"cannot be tetrahedralised ({exc}); "
                           "use method='implicit'") from exc
    T, N = tri.simplices, tri.neighbors
    m = len(T)
    pairs = T[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]]
    length = np.linalg.norm(pos[pairs[..., 0]] - pos[pairs[..., 1]], axis=-1)
    solid = np.all(length < (rad[pairs[..., 0]] + rad[pairs[..., 1]]) * (1.0 + gap), axis=1)
    nb = np.where(N < 0, m, N)
    solid_ext = np.append(solid, False)  # node m is infinity
    t_idx = np.repeat(np.arange(m), 4).reshape(m, 4)
    link = ~solid[:, None] & ~solid_ext[nb]
    g = sparse.coo_matrix((np.ones(int(link.sum())), (t_idx[link], nb[link])), shape=(m + 1, m + 1))
    comp = connected_components(g, directed=False)[1]
    outside = ~solid_ext & (comp == comp[m])
    face = solid[:, None] & outside[nb]
    tet, k = np.nonzero(face)
    faces = T[tet][np.arange(len(tet))[:, None], _TET_FACES[k]]
    a, b, c = pos[faces[:, 0]], pos[faces[:, 1]], pos[faces[:, 2]]
    nrm = np.cross(b - a, c - a)
    behind = np.einsum("ij,ij->i", nrm, pos[T[tet, k]] - a)  # < 0 when oriented outwards
    # a flat (sliver) solid tetrahedron cannot tell: ask the outside one, in front of the face
    other = N[tet, k]
    has = other >= 0
    front = np.zeros(len(tet))
    opp = _opposite(T, other[has], faces[has])
    front[has] = np.einsum("ij,ij->i", nrm[has], pos[opp] - a[has])
    behind = np.where(has & (np.abs(front) > np.abs(behind)), -front, behind)
    flip = behind > 0
    faces[flip] = faces[flip][:, ::-1]
    used, inv = np.unique(faces, return_inverse=True)
    faces = inv.reshape(-1, 3)
    holes, nonmanifold = _edge_stats(faces)
    # a particle is enclosed when some inside (not flooded) tetrahedron has it as a corner
    covered = np.zeros(len(pos), bool)
    covered[T[~outside[:m]].ravel()] = True
    uncovered = int(np.sum(~covered))
    if len(shell) < len(everyone) and (outside[:m] & ~skin[shell][T].any(axis=1)).any():
        # the outside leaked under the skin (a flooded tetrahedron without an external
        # corner): the left-out interior matters, tetrahedralise everything
        return triangle_mesh(everyone, radii_all, gap=gap, skin=False)
    return SurfaceMesh(vertices=pos[used], faces=faces, method="triples", particles=shell[used], holes=holes,
                       nonmanifold_edges=nonmanifold, uncovered=uncovered)


def _opposite(T: np.ndarray, tets: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(k,) int: the vertex of each tetrahedron ``tets`` (k,) not on its face ``faces`` (k, 3)."""
    v = T[tets]
    off = ~(v[:, :, None] == faces[:, None, :]).any(axis=2)
    return v[np.arange(len(v)), off.argmax(axis=1)]


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    return fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(v, 3) float unit normals: the average of the unit normals of the triangles at each vertex (§5.2)."""
    fn = _face_normals(vertices, faces)
    vn = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)


def dilate(mesh: SurfaceMesh, radii: np.ndarray, mitre: bool = True) -> SurfaceMesh:
    """Move every vertex along its normal by its radius ((v,) float, or (n,) per particle of the model).

    mitre : the paper moves each vertex by exactly r; then, where the surface bends, the
        triangles' planes end up closer than r to the centres (a 90-degree edge by 0.29 r) and
        the spheres poke through.  With ``mitre`` the move is r / cos, cos the mean of
        n_vertex . n_triangle over the vertex's triangles (bounded to 2 r), so each plane
        lies about r out and sharp edges stay sharp.  Identical on smooth parts.
    """
    if mesh.dilated:
        return mesh
    radii = np.asarray(radii, float)
    if mesh.particles is not None and len(radii) != len(mesh.vertices):
        radii = radii[mesh.particles]
    vn = vertex_normals(mesh.vertices, mesh.faces)
    if mitre:
        fn = _face_normals(mesh.vertices, mesh.faces)
        cos, count = np.zeros(len(vn)), np.zeros(len(vn))
        for k in range(3):
            np.add.at(cos, mesh.faces[:, k], np.einsum("ij,ij->i", vn[mesh.faces[:, k]], fn))
            np.add.at(count, mesh.faces[:, k], 1.0)
        radii = radii / np.clip(cos / np.maximum(count, 1.0), 0.5, 1.0)
    v = mesh.vertices + vn * radii[:, None]
    return SurfaceMesh(vertices=v, faces=mesh.faces, method=mesh.method, dilated=True, particles=mesh.particles,
                       holes=mesh.holes, nonmanifold_edges=mesh.nonmanifold_edges, uncovered=mesh.uncovered)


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
    pairs = cKDTree(probe).sparse_distance_matrix(cKDTree(pts), support, output_type="coo_matrix")
    F = np.bincount(pairs.row, weights=_kernel(pairs.data / support), minlength=len(probe))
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


def implicit_mesh(particles, radii=None, voxel: float | None = None, support: float = SUPPORT,
                  max_cavity: float | None = None, closing: float | None = None) -> SurfaceMesh:
    """Marching cubes (scikit-image) of :func:`closed_field` at :func:`iso_level`; already dilated.

    ``voxel``, ``max_cavity`` and ``closing`` as :func:`closed_field`'s.
    """
    from skimage.measure import marching_cubes  # scikit-image takes ~0.5 s to import: only the implicit mesh needs it

    F, origin, voxel = closed_field(particles, radii, voxel, support, max_cavity, closing)
    verts, faces, _, _ = marching_cubes(F, level=iso_level(support), spacing=(voxel,) * 3, allow_degenerate=False)
    mesh = trimesh.Trimesh(verts + origin, faces, process=False)  # Lewiner's vertices are already shared
    if mesh.volume < 0:
        mesh.invert()
    holes, nonmanifold = _edge_stats(np.asarray(mesh.faces))
    return SurfaceMesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), method="implicit",
                       dilated=True, holes=holes, nonmanifold_edges=nonmanifold)


def closed_field(particles, radii=None, voxel: float | None = None, support: float = SUPPORT,
                 max_cavity: float | None = None, closing: float | None = None):
    """The summed-kernel field whose :func:`iso_level` surface is the implicit mesh: the inside is
    where it is at least that level.

    max_cavity : enclosed pockets of low field up to this volume are packing voids and are
        filled (a real fill has some: without this they come out as inner bubbles, wrong
        Euler characteristic); default 8 volumes of the largest particle
    closing : radius (length) of the ball the inside is morphologically closed with before
        meshing, default the smallest particle radius (0: none).  A fill's surface keeps
        pits where a skin particle is missing (its accuracy allows holes 2.2 r deep): the
        field follows them into the object, 1.2 skin diameters deep on the blob of 9.7k
        particles (Hausdorff 1.16 d); closed with one radius, 0.20 d.  It rounds concave
        edges to about that radius (0.2 d) and adds 0.1-0.7 % to the volume (most on a
        coarse cube with holes, whose bores' edges are concave).

    Returns
    -------
    field : (a, b, c) float
    origin : (3,) float
        The position of node (0, 0, 0).
    voxel : float
        The node spacing (default half the smallest radius).
    """
    pos, rad, _, dim = particle_arrays(particles, radii)
    if dim != 3:
        raise InvalidInput("dimension", dim, "implicit meshes are 3D")
    voxel = IMPLICIT_VOXEL_FRACTION * float(rad.min()) if voxel is None else float(voxel)
    if not (math.isfinite(voxel) and voxel > 0):
        raise InvalidInput("voxel", voxel, "must be a finite length > 0 (default half the smallest radius)")
    F, origin = implicit_field(pos, rad, voxel, support)
    level = iso_level(support)
    labels, count = ndimage.label(F < level)
    if count > 1:
        if max_cavity is None:
            max_cavity = 8.0 * ball_measure(float(rad.max()), 3)
        sizes = np.bincount(labels.ravel()) * voxel**3
        pocket = sizes <= max_cavity
        pocket[0] = False
        pocket[np.unique(np.concatenate([np.unique(np.take(labels, [0, -1], axis=a)) for a in range(3)]))] = False
        F[pocket[labels]] = 2.0 * level
    closing = float(rad.min()) if closing is None else float(closing)
    if not (math.isfinite(closing) and closing >= 0):
        raise InvalidInput("closing", closing, "must be a finite length >= 0 (default the smallest radius; 0: none)")
    k = int(round(closing / voxel))
    if k > 0:
        inside = F >= level
        ax = np.arange(-k, k + 1)
        ball = ax[:, None, None] ** 2 + ax[None, :, None] ** 2 + ax[None, None, :] ** 2 <= k * k
        # the field's pad (>= 2 r + 2 voxels) keeps the dilation off the grid's border
        F[ndimage.binary_closing(inside, structure=ball) & ~inside] = 2.0 * level
    return F, origin, voxel


def dilated_mesh(particles, radii=None, method: str = DEFAULT_METHOD, voxel: float | None = None,
                 gap: float = DEFAULT_GAP, mitre: bool = True) -> SurfaceMesh:
    """The visualisation mesh of §5: ``implicit`` (default, :data:`DEFAULT_METHOD`) or ``triples``
    (the paper's adjoining triples and dilation, §5.2).

    ``voxel`` is the marching-cubes voxel of ``implicit``; ``gap`` and ``mitre`` are the
    adjoining tolerance and the dilation of ``triples``.
    """
    if method == "triples":
        pos, rad, _, _ = particle_arrays(particles, radii)
        return dilate(triangle_mesh(pos, rad, gap=gap), rad, mitre=mitre)
    if method == "implicit":
        return implicit_mesh(particles, radii, voxel=voxel)
    raise InvalidInput("method", method, f"must be one of {', '.join(METHODS)}")


# ---------------------------------------------------------------- accuracy


def _one_sided(a: trimesh.Trimesh, b: trimesh.Trimesh, n: int, seed: int, chunk: int = 256):
    """(n,) float distances from samples of ``a`` to ``b``; exact wherever they can be the maximum."""
    pa = trimesh.sample.sample_surface(a, n, seed=seed)[0]
    pb = trimesh.sample.sample_surface(b, 4 * n, seed=seed + 1)[0]
    d = cKDTree(pb).query(pa)[0]  # an upper bound of the distance to the surface b
    order = np.argsort(d)[::-1]
    exact = 0.0
    for start in range(0, n, chunk):
        # refine, farthest first, until no bound left can beat the exact maximum
        idx = order[start:start + chunk]
        if d[idx[0]] <= exact:
            break
        d[idx] = trimesh.proximity.closest_point(b, pa[idx])[1]
        exact = max(exact, float(d[idx].max()))
    return d


def compare(mesh, reference: trimesh.Trimesh, samples: int = 50_000, seed: int = 0) -> dict:
    """Accuracy of ``mesh`` (SurfaceMesh or trimesh) against the input surface ``reference``.

    Distances from ``samples`` random surface points of each mesh to the other: the nearest
    of 4x denser samples (an upper bound, biased by about a third of the sample spacing in
    the mean), made exact (point to triangle) for every sample that could be the maximum,
    so the Hausdorff distance is exact up to sampling.
    Returns hausdorff, mean_distance (symmetric), volume_ratio, area_ratio, watertight,
    euler and reference_euler.
    """
    tm = mesh.trimesh if isinstance(mesh, SurfaceMesh) else mesh
    if not len(tm.faces):
        raise InvalidInput("mesh", "no triangles", "nothing to compare")
    dab = _one_sided(tm, reference, samples, seed)
    dba = _one_sided(reference, tm, samples, seed + 2)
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
