"""Candidate sites of the growth and the polish: points one spacing around sources, and the
neighbour test that keeps those clear of every particle (KD-tree, with a cheap product first)."""

from __future__ import annotations

import numpy as np

from .. import geometry as G
from .._runtime import cores

#: Creation threshold: candidates keep this fraction of the equilibrium spacing from every particle
#: (close to 1: a layer packed tighter is compressed against its walls and, once a separation
#: is removed, pushes into its neighbour).
MIN_GAP = 0.95
#: Particles are created this many radii or more inside their layer's outer boundary (the wall's
#: contact is one radius in; candidates within SNAP radii of it are moved there).
BAND_MARGIN = 0.8
#: Candidate directions per front particle (final sweeps use twice as many).
DIRECTIONS = {2: 12, 3: 24}
#: After the first, a sweep looks only around the atoms new or moved more than this many spacings
#: since the sweep before (which looked around all): a void opens where atoms move.  The tail of a
#: 95k growth fill was ~20 sweeps creating 1-3 particles each, at ~4 s of Python around every atom.
SWEEP_MOVED = 0.05
#: clear_around: a source's nearest particles that test its candidates before the KD-tree
#: (4.7M candidates, dense packing: 8 let 5 % through in 0.6-0.9 s, 12 let 1 % in 0.7-1.0 s)
NEAREST_CHECK = 8


_DIRECTION_POOL: dict[int, np.ndarray] = {}


def candidates(src: np.ndarray, mult: int, spacing: float, dimension: int, rng) -> np.ndarray:
    """``mult`` points one ``spacing`` from each of ``src`` in random directions (the xy plane in 2D).

    The directions come from a fixed pool of 2^16, picked at random: a normal draw and its norm
    per candidate, and np.repeat of the sources, took 6 s of the 27 s of Python of a
    95k-particle growth fill (4.6M candidates in its first sweep).

    Parameters
    ----------
    src : (n, 3) float
        The sources.
    mult : int
        Candidates per source.
    spacing : float
        Their distance from the source.
    dimension : int
        2 or 3.
    rng : numpy.random.Generator
        Picks the directions.

    Returns
    -------
    (n * mult, 3) float
        Source-major: rows ``i * mult .. (i + 1) * mult - 1`` are around ``src[i]``.
    """
    pool = _DIRECTION_POOL.get(dimension)
    if pool is None:
        v = np.random.default_rng(0).normal(size=(1 << 16, 3))
        if dimension == 2:
            v[:, 2] = 0.0
        pool = _DIRECTION_POOL[dimension] = v / np.linalg.norm(v, axis=1, keepdims=True)
    out = np.take(pool, rng.integers(len(pool), size=len(src) * mult), axis=0).reshape(len(src), mult, 3)
    out *= spacing
    out += src[:, None, :]
    return out.reshape(-1, 3)


def clear(tree, pts: np.ndarray, gap: float) -> np.ndarray:
    """Which points have no point of ``tree`` closer than ``gap``.

    Every core: LAMMPS (in this process) waits meanwhile.

    Parameters
    ----------
    tree : scipy.spatial.cKDTree
        The particles.
    pts : (n, 3) float
        The points to test.
    gap : float
        The smallest distance allowed.

    Returns
    -------
    (n,) bool

    Raises
    ------
    NonFinitePoints
        A point to test is not finite.
    """
    dist, _ = tree.query(G.finite_points(pts, "neighbour test of the fill's candidates"), distance_upper_bound=gap,
                         workers=cores())
    return dist >= gap


def clear_around(tree, src: np.ndarray, cand: np.ndarray, gap: float, chunk: int = 8192) -> np.ndarray:
    """:func:`clear` of candidates made around ``src``, the same answer in about half the time.

    Parameters
    ----------
    tree : scipy.spatial.cKDTree
        The particles; ``src`` are points of it.
    src : (n, 3) float
        The sources.
    cand : (n * m, 3) float
        Source-major, ``m`` each, as :func:`candidates` makes them; moved or NaN rows allowed.
    gap : float
        The smallest distance allowed.
    chunk : int
        Sources per thread's part.

    Returns
    -------
    (n * m,) bool
        NaN rows come back False.

    Notes
    -----
    A candidate closer than ``gap`` to one of its
    source's NEAREST_CHECK nearest is rejected by one small product per source, |w - e|^2 =
    |w|^2 + |e|^2 - 2 w.e (candidate and neighbour relative to the source); only the rest,
    ~5 % in a dense packing, walk the tree (4.7M candidates around 97k sources: 0.7-1.0 s
    instead of 1.4-1.5 s).
    """
    out = np.zeros(len(cand), bool)
    if len(cand) == 0:
        return out
    m = len(cand) // len(src)
    k = min(NEAREST_CHECK, tree.n)
    g2 = gap * gap * (1 - 1e-9)  # the expansion's round-off must never reject a clear candidate

    def part(lo, hi):
        s = src[lo:hi]
        e = tree.data[tree.query(s, k=k)[1].reshape(hi - lo, k)] - s[:, None, :]
        w = cand[lo * m:hi * m].reshape(hi - lo, m, 3) - s[:, None, :]
        d2 = np.einsum("nkj,nkj->nk", e, e)[:, None, :] + np.einsum("nmj,nmj->nm", w, w)[:, :, None]
        d2 -= 2 * np.matmul(w, e.transpose(0, 2, 1))
        out[lo * m:hi * m] = (d2 >= g2).all(axis=2).ravel()

    G.in_threads(part, len(src), chunk)
    rest = np.flatnonzero(out)
    out[rest] = clear(tree, cand[rest], gap)
    return out


def moved(prev, ids: np.ndarray, x: np.ndarray, distance) -> np.ndarray:
    """Which atoms are new or moved more than ``distance`` since ``prev``.

    Parameters
    ----------
    prev : tuple of ((m,) int, (m, 3) float) or None
        Ids (ascending) and positions before; None: every atom counts as moved.
    ids : (n,) int
        Ids now, ascending.
    x : (n, 3) float
        Positions now.
    distance : float or (n,) float
        How far an atom may move and still count as still.

    Returns
    -------
    (n,) bool
    """
    moved = np.ones(len(x), bool)
    if prev is not None and len(prev[0]):
        pid, px = prev
        j = np.minimum(np.searchsorted(pid, ids), len(pid) - 1)
        same = pid[j] == ids
        moved[same] = G.row_norm(x[same] - px[j[same]]) > np.broadcast_to(distance, moved.shape)[same]
    return moved
