"""Arrays of points: their layout, row norms, quasi-random points, KD trees, threaded chunks.

The bottom of :mod:`ljworkflow.geometry`: numpy and scipy only, no shape.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.spatial import cKDTree

from .._runtime import cores
from ..errors import InvalidInput, NonFinitePoints
from ..particles import ball_measure  # noqa: F401 - one definition, re-exported with the geometry


def as_points(points) -> np.ndarray:
    """Points as a float array of rows.

    Parameters
    ----------
    points : (n, 3) float, or (3,) for one point
        Anything ``np.asarray`` reads.

    Returns
    -------
    (n, 3) float
    """
    p = np.asarray(points, dtype=float)
    if p.size % 3 or (p.size and p.shape[-1] != 3):
        raise InvalidInput("points", f"shape {p.shape}", "(n, 3) float: x, y, z per row (z = 0 in 2D)")
    return p.reshape(-1, 3)


def row_norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row: ``np.linalg.norm(v, axis=1)``, 5x faster (the depth of
    millions of fill candidates goes through it).

    Parameters
    ----------
    v : (n, d) float

    Returns
    -------
    (n,) float
    """
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def quasi_random(n: int, d: int, seed: int) -> np.ndarray:
    """Points of [0, 1)^d, evenly spread: Roberts' R_d sequence (the additive recurrence on the
    generalised golden ratio, x_i = frac(s + i alpha)), shifted by a random s per ``seed``.

    Its integration error falls as ~1/n, as scrambled Sobol's does; scipy.stats.qmc cost 0.7 s
    of import in every fill.

    Parameters
    ----------
    n : int
        Number of points.
    d : int
        Dimension.
    seed : int
        Seed of the random shift.

    Returns
    -------
    (n, d) float
    """
    phi = 2.0
    for _ in range(60):  # the root of x^(d+1) = x + 1, to round-off
        phi = (1.0 + phi) ** (1.0 / (d + 1))
    alpha = phi ** -np.arange(1.0, d + 1)
    shift = np.random.default_rng(seed).random(d)
    return (shift + np.arange(1, n + 1)[:, None] * alpha) % 1.0


def finite_points(points: np.ndarray, step: str) -> np.ndarray:
    """``points``, after checking every coordinate is finite.

    The check at the boundaries (KD-trees, the atoms created in LAMMPS, wall files): scipy's
    KD-tree would say only "'x' must be finite", from deep inside a fill.

    Parameters
    ----------
    points : (n, d) float
    step : str
        What was about to use them, for the message.

    Returns
    -------
    (n, d) float
        ``points`` itself.

    Raises
    ------
    NonFinitePoints
        Naming ``step``, how many rows and the first.
    """
    p = np.asarray(points)
    ok = np.isfinite(p).all(axis=-1) if p.size else np.ones(len(p), bool)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        raise NonFinitePoints(f"{step}: {len(bad)} of {len(p)} points are not finite (first: row {bad[0]}, "
                              f"{p[bad[0]].tolist()}). This is a bug of ljworkflow, not of the input: "
                              "please report it with the shape and the command")
    return points


def kd_tree(points: np.ndarray) -> cKDTree:
    """scipy's KD tree of ``points``, built without balancing or compaction: 15 ms against 32 ms
    for 100k fill particles, its queries as fast (a fill builds one or more per round).

    Parameters
    ----------
    points : (n, d) float

    Returns
    -------
    scipy.spatial.cKDTree

    Raises
    ------
    NonFinitePoints
        A point is not finite.
    """
    return cKDTree(finite_points(points, "KD-tree of points"), balanced_tree=False, compact_nodes=False)


def in_threads(work, n: int, chunk: int) -> None:
    """Run ``work(lo, hi)`` over [0, n) in chunks, on every core.

    numpy's and scipy's array kernels release the GIL (the fill's Python runs while LAMMPS, in
    the same process, waits); one thread per core of :func:`~ljworkflow._runtime.cores`.

    Parameters
    ----------
    work : callable ``(lo: int, hi: int) -> None``
        Does rows ``lo:hi``; writes its results itself.
    n : int
        Number of rows.
    chunk : int
        Rows per call.
    """
    starts = range(0, n, chunk)
    if len(starts) < 2:
        if n:
            work(0, n)
        return
    with ThreadPoolExecutor(min(len(starts), cores())) as pool:
        for f in [pool.submit(work, lo, min(lo + chunk, n)) for lo in starts]:
            f.result()
