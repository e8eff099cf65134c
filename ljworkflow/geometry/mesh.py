"""Closed triangle meshes as shapes, and their exact signed distance.

Mesh depths are the exact distance to the nearest triangle (libigl's AABB tree), signed with
angle-weighted pseudonormals (Baerentzen & Aanaes 2005), so a query costs a few microseconds
-- ``trimesh``'s own ``contains`` ray test takes ~10 ms per point on a 20k-face mesh here.
Reading and checking a mesh file: :mod:`~ljworkflow.geometry.mesh_check`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property

import igl
import numpy as np

from .._runtime import cores
from .base import Shape
from .points import as_points

@dataclass(frozen=True, eq=False)
class Mesh(Shape):
    """A closed, consistently oriented triangle mesh (made by
    :func:`~ljworkflow.geometry.mesh_check.check_mesh`).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    repairs : tuple of str
        What the check fixed.
    bodies : int
        Connected components.
    """

    mesh: object
    repairs: tuple = ()
    bodies: int = 1
    costly_depth = True

    def depth(self, points):
        """Exact signed distance to the nearest triangle, positive inside (:func:`mesh_depth`).

        Parameters
        ----------
        points : (n, 3) float
            Anywhere: the distance is exact far outside too.

        Returns
        -------
        depth : (n,) float
        """
        return mesh_depth(self._query, as_points(points))

    def normal(self, points):
        """The exact unit gradient of the depth (:func:`mesh_normal`).

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        (n, 3) float
        """
        return mesh_normal(self._query, as_points(points))

    @cached_property
    def _query(self) -> "MeshQuery":
        """The AABB tree and pseudonormals, built at the first depth query."""
        return MeshQuery.build(self.mesh)

    @property
    def bounds(self):
        return np.array(self.mesh.bounds, dtype=float)

    @property
    def volume(self):
        return float(self.mesh.volume)

    @property
    def area(self) -> float:
        """Surface area."""
        return float(self.mesh.area)

    def scaled(self, f):
        m = self.mesh.copy()
        m.apply_scale(f)
        return Mesh(m, self.repairs, self.bodies)


@dataclass(frozen=True)
class MeshQuery:
    """libigl's AABB tree over the mesh's triangles, and the angle-weighted pseudonormals that
    sign a closest point (Baerentzen and Aanaes): exact for every point.

    The k nearest triangle centres used before (trimesh's closest points on those) missed the
    nearest triangle of 0.4 % of points in the scan-like mesh's box (their depths up to 0.34 r
    too far), and took 2.3x the time.
    """

    vertices: np.ndarray        # (v, 3) float
    faces: np.ndarray           # (f, 3) int64
    tree: object                # igl.AABB on them
    triangles: np.ndarray       # (f, 3, 3)
    face_normals: np.ndarray    # (f, 3)
    edge_normals: np.ndarray    # (f, 3, 3) pseudonormal of face edge j (v_j -> v_j+1)
    vertex_normals: np.ndarray  # (f, 3, 3) pseudonormal at face vertex j

    @classmethod
    def build(cls, m) -> "MeshQuery":
        """The query structure of a closed trimesh.

        Parameters
        ----------
        m : trimesh.Trimesh

        Returns
        -------
        MeshQuery
        """
        # libigl threads on every core it sees, unless told (read at its first parallel loop)
        os.environ.setdefault("IGL_NUM_THREADS", str(cores()))
        import trimesh  # 0.3 s of import: only where there is a mesh

        v = np.ascontiguousarray(m.vertices, dtype=np.float64)
        f = np.ascontiguousarray(m.faces, dtype=np.int64)
        tree = igl.AABB()
        tree.init(v, f)
        # from the triangles themselves: trimesh's cached face_normals came out flipped for a
        # marching-cubes mesh after check_mesh inverted it (every inside point read as outside)
        fn = np.zeros((len(f), 3))
        valid_normals, valid = trimesh.triangles.normals(m.triangles)
        fn[valid] = valid_normals
        en = np.zeros((len(m.edges_unique), 3))
        np.add.at(en, m.faces_unique_edges.ravel(), np.repeat(fn, 3, axis=0))
        vn = trimesh.geometry.weighted_vertex_normals(len(v), f, fn, m.face_angles)
        return cls(v, f, tree, m.triangles.copy(), fn, en[m.faces_unique_edges], vn[f])


def mesh_depth(q: MeshQuery, p: np.ndarray) -> np.ndarray:
    """Exact signed depths: the closest point from the AABB tree (libigl, on every core; 3.4 us
    a point on 2 cores), signed by the pseudonormal of the face, edge or vertex it lies on.

    Parameters
    ----------
    q : MeshQuery
    p : (n, 3) float

    Returns
    -------
    (n,) float
        Positive inside.
    """
    if len(p) == 0:
        return np.zeros(0)
    d2, best, normal = _closest(q, p)
    sign = np.where(np.einsum("ij,ij->i", p - best, normal) > 0, -1.0, 1.0)
    return sign * np.sqrt(d2)


def mesh_normal(q: MeshQuery, p: np.ndarray) -> np.ndarray:
    """The exact depth's gradient, of unit length everywhere: away from (inside) or towards
    (outside) the closest point, and on the surface itself the inward pseudonormal of the face,
    edge or vertex the point lies on -- defined on flat faces, edges and corners alike, where a
    central difference or a sampled field's slope can vanish.

    Parameters
    ----------
    q : MeshQuery
    p : (n, 3) float

    Returns
    -------
    (n, 3) float
        Unit rows (zero only where the mesh has a zero pseudonormal: a degenerate mesh).
    """
    if len(p) == 0:
        return np.zeros((0, 3))
    d2, best, normal = _closest(q, p)
    away = p - best
    sign = np.where(np.einsum("ij,ij->i", away, normal) > 0, -1.0, 1.0)
    dist = np.sqrt(d2)
    # on the surface to round-off (1e-9 of the mesh's size) the direction to the closest point is noise
    on = dist <= 1e-9 * float(np.linalg.norm(np.ptp(q.vertices, axis=0)))
    g = np.empty_like(away)
    g[~on] = sign[~on, None] * away[~on] / dist[~on, None]
    n = -normal[on]
    g[on] = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    return g


def _closest(q: MeshQuery, p: np.ndarray):
    """(squared distances (n,), closest points (n, 3), outward pseudonormals there (n, 3)) of ``p``."""
    import trimesh  # 0.3 s of import: only where there is a mesh

    d2, face, best = q.tree.squared_distance(q.vertices, q.faces, np.ascontiguousarray(p, dtype=np.float64))
    bary = trimesh.triangles.points_to_barycentric(q.triangles[face], best)
    on = bary > 1e-9
    count = on.sum(axis=1)
    normal = q.face_normals[face].copy()
    edge = count == 2
    if edge.any():  # the zero coordinate is opposite the edge: w=0 -> edge 0 (v0 v1), u=0 -> 1, v=0 -> 2
        zero = np.argmin(bary[edge], axis=1)
        normal[edge] = q.edge_normals[face[edge], np.array([1, 2, 0])[zero]]
    vert = count <= 1
    if vert.any():
        normal[vert] = q.vertex_normals[face[vert], np.argmax(bary[vert], axis=1)]
    return d2, best, normal
