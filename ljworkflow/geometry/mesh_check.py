"""Reading and checking triangle meshes: repairs, and refusals that say where the defect is.

``trimesh`` is imported inside the functions: its 0.3 s of import would otherwise be paid by
every fill, mesh or not.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..checks import finite, positive
from ..errors import InvalidInput, MeshDefect
from .mesh import Mesh
from .points import quasi_random

def check_mesh(mesh, gap_tolerance: float | None = None, name: str = "mesh") -> Mesh:
    """Check a trimesh mesh, repair what can be repaired, raise :class:`MeshDefect` for the rest.

    Repaired (and listed in ``Mesh.repairs``): duplicate vertices, degenerate and
    duplicate faces, gaps narrower than ``gap_tolerance`` (default 1e-6 of the bounding
    diagonal), inconsistent winding, inverted orientation.  Refused: empty, non-finite,
    open surfaces (where), non-manifold edges, zero volume, self-intersections (where:
    crossing triangles, nested bodies, see :func:`_check_self_intersection`).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Not modified (the checked mesh is a copy).
    gap_tolerance : float, optional
        Vertices closer than this are merged if that closes the surface.
    name : str
        The mesh's name in messages.

    Returns
    -------
    Mesh

    Raises
    ------
    MeshDefect
    """
    import trimesh  # heavy: see the module docstring

    gap_rule = "a finite length >= 0 (default 1e-6 of the bounding diagonal)"
    if gap_tolerance is not None and not finite("gap_tolerance", gap_tolerance, gap_rule) >= 0:
        raise InvalidInput("gap_tolerance", gap_tolerance, gap_rule)
    if mesh is None or len(getattr(mesh, "faces", [])) == 0:
        raise MeshDefect(f"{name}: empty (no triangles). Fix: export the closed surface as STL/PLY/OBJ/OFF")
    v = np.asarray(mesh.vertices)
    if not np.all(np.isfinite(v)):
        bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
        raise MeshDefect(f"{name}: {len(bad)} vertices with non-finite coordinates (first: vertex {bad[0]}). "
                         "Fix: re-export the mesh")
    m = trimesh.Trimesh(v.copy(), np.asarray(mesh.faces).copy(), process=False)
    repairs = []
    nv = len(m.vertices)
    m.merge_vertices()
    if len(m.vertices) < nv:
        repairs.append(f"merged {nv - len(m.vertices)} duplicate vertices")
    nf = len(m.faces)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) < nf:
        repairs.append(f"removed {nf - len(m.faces)} degenerate or duplicate faces")
    diag = float(np.linalg.norm(m.extents))
    if diag == 0:
        raise MeshDefect(f"{name}: all vertices coincide. Fix: export the real surface")
    if not m.is_watertight:
        tol = gap_tolerance if gap_tolerance is not None else 1e-6 * diag
        closed = _close_gaps(m, tol)
        if closed is not None:
            m, n = closed
            repairs.append(f"closed gaps narrower than {tol:.3g} by merging {n} vertices")
    edges = m.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    if np.any(counts > 2):
        raise MeshDefect(f"{name}: {int(np.sum(counts > 2))} non-manifold edges (shared by more than two "
                         "triangles). Fix: split the bodies or repair the mesh (e.g. in MeshLab)")
    if not m.is_watertight:
        boundary = trimesh.grouping.group_rows(edges, require_count=1)
        pts = m.vertices[edges[boundary].ravel()]
        lo, hi = pts.min(0), pts.max(0)
        raise MeshDefect(f"{name}: open surface: {len(boundary)} boundary edges between {np.round(lo, 6).tolist()} "
                         f"and {np.round(hi, 6).tolist()}. Fix: close the holes (trimesh.repair.fill_holes, MeshLab) "
                         "or raise the gap tolerance if they are tiny")
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        repairs.append("made the winding consistent")
    bodies = m.split(only_watertight=False)
    if m.volume < 0:
        m.invert()
        repairs.append("inverted the orientation (normals pointed inward)")
    if abs(m.volume) < 1e-12 * diag**3:
        raise MeshDefect(f"{name}: zero volume (a flat or degenerate surface). Fix: export a closed solid")
    shape = Mesh(m, tuple(repairs), len(bodies))
    _check_self_intersection(shape, name)
    return shape


def _close_gaps(m, tol):
    """Merge vertices closer than ``tol``; the repaired mesh if it becomes watertight."""
    import trimesh  # heavy: see the module docstring

    pairs = cKDTree(m.vertices).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return None
    n = len(m.vertices)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    m2 = trimesh.Trimesh(m.vertices, label[m.faces], process=False)
    m2.update_faces(m2.nondegenerate_faces())
    m2.remove_unreferenced_vertices()
    return (m2, len(pairs)) if m2.is_watertight else None


def _check_self_intersection(shape: Mesh, name: str):
    """Refuse a surface that passes through itself or bodies that overlap, saying where.

    Three tests, cheapest diagnosis first: triangles that cross (:func:`crossing_pairs`),
    a body inside another of the same orientation (:func:`_misnested_body`), and, for
    overlaps whose surfaces only touch or coincide (no triangle crosses), the enclosed
    volume against the surface integral (:func:`check_enclosed_volume`).
    """
    import trimesh  # heavy: see the module docstring

    m = shape.mesh
    # crossings shallower than this are roundoff or touching; float32 STL coordinates are
    # rounded to ~1e-7 of their magnitude, hence the magnitude in the scale
    tol = 1e-6 * max(float(np.linalg.norm(m.extents)), float(np.abs(m.bounds).max()))
    label = trimesh.graph.connected_component_labels(m.face_adjacency, node_count=len(m.faces))
    pairs, segs = crossing_pairs(m.triangles, m.faces, tol)
    fix = "Fix: boolean-union the bodies (trimesh.boolean.union / manifold3d) or remove the intersecting triangles"
    if len(pairs):
        between = int(np.sum(label[pairs[:, 0]] != label[pairs[:, 1]]))
        within = len(pairs) - between
        kind = []
        if between:
            kind.append(f"{between} between different bodies: overlapping bodies")
        if within:
            kind.append(f"{within} within one body: the surface passes through itself")
        lo, hi = segs.reshape(-1, 3).min(axis=0), segs.reshape(-1, 3).max(axis=0)
        first = ", ".join(f"({i}, {j})" for i, j in pairs[:3])
        raise MeshDefect(f"{name}: self-intersecting: {len(pairs)} pairs of triangles cross ({'; '.join(kind)}) "
                         f"inside the box {_fmt(lo)} .. {_fmt(hi)}, the first near {_fmt(segs[0].mean(axis=0))}; "
                         f"first triangle pairs {first} (face indices after the repairs). {fix}")
    bad = _misnested_body(m, label, tol)
    if bad is not None:
        lo, hi, p, outside, inside = bad
        if inside > 1:
            what = "lies (at least partly) inside another body of the same orientation (nested or overlapping shells)"
        elif inside < 0:
            what = "is inside out (normals pointing inward) but not inside another body"
        else:
            what = "lies where other bodies overlap"
        raise MeshDefect(f"{name}: self-intersecting or overlapping bodies: no triangles cross, but the body between "
                         f"{_fmt(lo)} and {_fmt(hi)} {what}: near {_fmt(p)} the winding number is {outside} just "
                         f"outside it and {inside} just inside. Fix: remove or invert that body (a cavity's normals "
                         "point inward), or boolean-union the bodies")
    check_enclosed_volume(shape, name, fix)


def _fmt(p):
    """A point for a message, rounded like the other mesh defects'."""
    return str(np.round(p, 6).tolist())


def crossing_pairs(tri: np.ndarray, faces: np.ndarray, tol: float, chunk: int = 200000):
    """Triangle pairs that cross, and their common segments.

    Pairs sharing an edge are skipped: in a manifold mesh they meet only along it.  Pairs
    sharing one vertex are tested like any other: a fan folded through itself crosses at
    its apex, and :func:`triangles_cross` sees the shared vertex as touching only.

    Parameters
    ----------
    tri : (f, 3, 3) float
        The triangles.
    faces : (f, 3) int
        Their vertex indices (to find shared edges).
    tol : float
        Crossings shallower than this are touching.
    chunk : int
        Candidate pairs tested at once.

    Returns
    -------
    pairs : (k, 2) int
    segments : (k, 2, 3) float
    """
    cand = candidate_pairs(tri)
    shared = (faces[cand[:, 0], :, None] == faces[cand[:, 1], None, :]).sum(axis=(1, 2))
    cand = cand[shared < 2]
    found, segs = [np.zeros((0, 2), dtype=np.int64)], [np.zeros((0, 2, 3))]
    for s in range(0, len(cand), chunk):
        c = cand[s:s + chunk]
        hit, seg = triangles_cross(tri[c[:, 0]], tri[c[:, 1]], tol)
        found.append(c[hit])
        segs.append(seg)
    return np.concatenate(found), np.concatenate(segs)


def candidate_pairs(tri: np.ndarray) -> np.ndarray:
    """Triangle pairs (i, j) whose bounding boxes overlap, each once.

    A KD-tree on box centres with the largest box radius finds the bulk about 5x faster
    than an R-tree query per triangle (icosphere, scan-like mesh), but one big box would
    make every pair a candidate: boxes more than 4x the 10th-percentile radius (CAD
    slivers, big flat faces) are matched through trimesh's R-tree instead.

    Parameters
    ----------
    tri : (f, 3, 3) float

    Returns
    -------
    (k, 2) int
    """
    import trimesh  # heavy: see the module docstring

    lo, hi = tri.min(axis=1), tri.max(axis=1)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo, axis=1) / 2
    big = r > 4 * np.quantile(r, 0.1)
    small = np.flatnonzero(~big)
    pairs = [small[cKDTree(c[small]).query_pairs(2 * r[small].max(), output_type="ndarray")]]
    if big.any():
        ids, counts = trimesh.util.bounds_tree(np.hstack([lo[big], hi[big]])).intersection_v(lo, hi)
        i = np.repeat(np.arange(len(tri)), counts.astype(np.int64))
        j = np.flatnonzero(big)[ids.astype(np.int64)]
        once = ~big[i] | (i < j)  # a big-big pair comes back from both of its boxes
        pairs.append(np.column_stack([i[once], j[once]]))
    p = np.concatenate(pairs)
    overlap = np.all((lo[p[:, 0]] <= hi[p[:, 1]]) & (lo[p[:, 1]] <= hi[p[:, 0]]), axis=1)
    return p[overlap]


def triangles_cross(A: np.ndarray, B: np.ndarray, tol: float):
    """Which triangle pairs cross, and the common segment of those that do.

    Möller's test (1997), vectorised: each triangle must have vertices farther than ``tol``
    on both sides of the other's plane (vertices nearer count as on it), and the two
    triangles' cuts along the planes' common line must overlap by more than ``tol``.  So
    triangles that only touch (at a vertex, along an edge, coplanar) do not cross.

    Parameters
    ----------
    A, B : (k, 3, 3) float
        Pair i is ``A[i]``, ``B[i]``.
    tol : float

    Returns
    -------
    hit : (k,) bool
    segments : (hit.sum(), 2, 3) float
    """
    keep = np.arange(len(A))
    nA, dB = _plane_distances(A, B, tol)
    ok = (dB.max(axis=1) > 0) & (dB.min(axis=1) < 0)
    keep, nA, dB = keep[ok], nA[ok], dB[ok]
    nB, dA = _plane_distances(B[keep], A[keep], tol)
    ok = (dA.max(axis=1) > 0) & (dA.min(axis=1) < 0)
    keep, nA, nB, dA, dB = keep[ok], nA[ok], nB[ok], dA[ok], dB[ok]
    line = np.cross(nA, nB)
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    cut_a, cut_b = _plane_cut(A[keep], dA), _plane_cut(B[keep], dB)
    ta, tb = np.einsum("kpj,kj->kp", cut_a, line), np.einsum("kpj,kj->kp", cut_b, line)
    # order each cut along the line, then the common part runs from the later start to the earlier end
    cut_a = np.where((ta[:, 0] > ta[:, 1])[:, None, None], cut_a[:, ::-1], cut_a)
    cut_b = np.where((tb[:, 0] > tb[:, 1])[:, None, None], cut_b[:, ::-1], cut_b)
    ta, tb = np.sort(ta, axis=1), np.sort(tb, axis=1)
    start = np.where((ta[:, 0] > tb[:, 0])[:, None], cut_a[:, 0], cut_b[:, 0])
    end = np.where((ta[:, 1] < tb[:, 1])[:, None], cut_a[:, 1], cut_b[:, 1])
    cross = np.minimum(ta[:, 1], tb[:, 1]) - np.maximum(ta[:, 0], tb[:, 0]) > tol
    hit = np.zeros(len(A), dtype=bool)
    hit[keep[cross]] = True
    return hit, np.stack([start, end], axis=1)[cross]


def _plane_distances(T: np.ndarray, U: np.ndarray, tol: float):
    """Unit normals of triangles T (k, 3) and signed distances of U's vertices from their planes (k, 3), 0 within tol."""
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    d = np.einsum("kij,kj->ki", U - T[:, :1], n)
    d[np.abs(d) < tol] = 0.0
    return n, d


def _plane_cut(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The two points (k, 2, 3) where triangles T cross a plane their vertices are ``d`` from.

    d has both signs in every row, so exactly two of the edges (sign change) and vertices
    (d == 0) meet the plane.
    """
    b, db = np.roll(T, -1, axis=1), np.roll(d, -1, axis=1)  # edge j runs from vertex j to j+1
    change = d * db < 0
    t = np.where(change, d / np.where(change, d - db, 1.0), 0.0)
    pts = np.concatenate([T + t[..., None] * (b - T), T], axis=1)
    on = np.concatenate([change, d == 0], axis=1)
    pick = np.argsort(~on, axis=1, kind="stable")[:, :2]
    return np.take_along_axis(pts, pick[..., None], axis=1)


def _misnested_body(m, label: np.ndarray, tol: float):
    """(lo, hi, point, winding numbers just outside and inside there) of a body that breaks nesting, or None.

    Bodies that do not cross overlap only by nesting (or along coincident faces, left to
    the volume check).  Just outside a body the winding number is the sum over the other
    bodies of theirs at a point of it (+1 inside an outward body, -1 inside a cavity, from
    the exact signed distance to that body alone), just inside it that plus its own
    orientation; both must be 0 or 1.  A point within ``tol`` of another body's surface
    is ambiguous (touching bodies): skipped.
    """
    import trimesh  # heavy: see the module docstring

    nb = int(label.max()) + 1
    if nb < 2:
        return None
    tri = m.triangles
    orient = np.sign(np.bincount(label, np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])), nb))
    lo, hi = np.full((nb, 3), np.inf), np.full((nb, 3), -np.inf)
    np.minimum.at(lo, label, tri.min(axis=1))
    np.maximum.at(hi, label, tri.max(axis=1))
    probe = tri[np.unique(label, return_index=True)[1]].mean(axis=1)  # a triangle centre of each body
    ids, counts = trimesh.util.bounds_tree(np.hstack([lo, hi])).intersection_v(probe, probe)
    inner, outer = np.repeat(np.arange(nb), counts.astype(np.int64)), ids.astype(np.int64)
    inner, outer = inner[inner != outer], outer[inner != outer]
    outside, touching = np.zeros(nb, dtype=int), np.zeros(nb, dtype=bool)
    for k in np.unique(outer):  # a body and the probes of the bodies in its box
        b = inner[outer == k]
        d = Mesh(m.submesh([np.flatnonzero(label == k)], append=True)).depth(probe[b])
        outside[b] += (d > 0).astype(int) - int(orient[k] < 0)
        touching[b] |= np.abs(d) < tol
    inside = outside + orient.astype(int)
    bad = np.flatnonzero(~touching & ((outside < 0) | (outside > 1) | (inside < 0) | (inside > 1)))
    if len(bad) == 0:
        return None
    b = bad[0]
    return lo[b], hi[b], probe[b], int(outside[b]), int(inside[b])


def check_enclosed_volume(shape: Mesh, name: str, fix: str, m: int = 14):
    """Refuse a surface whose enclosed volume (sign test) differs from its surface integral.

    With no crossing triangles and no nested bodies this is what is left: bodies that
    overlap while their surfaces only touch or coincide (two boxes sharing part of a face
    plane) count that volume twice in the divergence-theorem volume, while the pseudonormal
    sign test sees it once.  Quasi-Monte Carlo with 2**m points: 4 sigma plus 2 % tolerance.

    Parameters
    ----------
    shape : Mesh
    name : str
        The mesh's name in the message.
    fix : str
        The advice the message ends with.
    m : int

    Raises
    ------
    MeshDefect
    """
    lo, hi = shape.bounds
    box = float(np.prod(hi - lo))
    p = lo + quasi_random(1 << m, 3, seed=2) * (hi - lo)
    frac = float(np.mean(shape.depth(p) > 0))
    enclosed = frac * box
    sigma = math.sqrt(max(frac * (1 - frac), 1e-12) / len(p)) * box
    if abs(enclosed - shape.volume) > 4 * sigma + 0.02 * shape.volume:
        raise MeshDefect(f"{name}: self-intersecting or overlapping bodies: no triangles cross, but the surface "
                         f"integral gives volume {shape.volume:.6g} while the surface encloses {enclosed:.6g}: "
                         "bodies overlap where their surfaces touch or coincide without crossing. " + fix)


def load_mesh(path: str | os.PathLike, scale: float = 1.0, gap_tolerance: float | None = None) -> Mesh:
    """Read a mesh file (STL, PLY, OBJ, OFF: anything trimesh reads), scale to metres, check it.

    Parameters
    ----------
    path : str or os.PathLike
    scale : float
        Metres per file unit.
    gap_tolerance : float, optional
        As for :func:`check_mesh`.

    Returns
    -------
    Mesh

    Raises
    ------
    InvalidInput
        No such file.
    MeshDefect
        Unreadable, or a defect :func:`check_mesh` refuses.
    """
    import trimesh  # heavy: see the module docstring

    positive("scale", scale, "metres per file unit, finite and > 0 (e.g. 0.001 for a file in mm)")
    path = Path(path)
    if not path.exists():
        raise InvalidInput("mesh file", str(path), "does not exist")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - any reader failure is an unreadable file
        raise MeshDefect(f"{path}: unreadable ({type(exc).__name__}: {exc}). Fix: export as STL, PLY, OBJ or OFF") from None
    if not hasattr(loaded, "faces") or len(loaded.faces) == 0:
        raise MeshDefect(f"{path}: empty (no triangles). Fix: export the closed surface as STL/PLY/OBJ/OFF")
    if scale != 1.0:
        loaded.apply_scale(scale)
    return check_mesh(loaded, gap_tolerance, name=str(path))
