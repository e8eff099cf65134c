"""Error-controlled LAMMPS ``pair_style table`` files (reduced units), one section per type pair.

How LAMMPS uses a table (``pair_table.cpp``): it builds ``N`` points evenly spaced in r^2
from the inner limit to the cutoff, stores ``e`` and ``f/r`` and interpolates them in r^2,
linearly (``linear``) or by a clamped cubic spline (``spline``).  A file written on the
very same grid (keyword ``RSQ``, its ``N`` equal to the style's ``N``, outer limit equal
to the cutoff) is used as is; any other file is re-interpolated by a spline in r first,
which adds its own error.  We therefore always write RSQ tables with the style's N and
the exact force derivative at both ends (``FPRIME``), and can emulate the interpolation here,
so the force error of a candidate (style, N) is known before LAMMPS runs:

    error(style, N) = max |F_table(r) - F(r)| / |F_min|   over  [max(inner, 0.85 r0), rc)

:func:`choose_table` takes the cheapest (style, N) meeting the tolerance on the measured
speed/accuracy frontier (benchmarks/results/pair_speed.csv: a linear table costs more once
it outgrows the caches, a spline costs a little more per lookup at any size).
``benchmarks/pair_speed`` and ``tests/test_tables.py`` check the emulation against LAMMPS's
own ``pair_write``.

``style="plugin"`` writes no table: the n-m pairs run as ``nm/ljw``, our LAMMPS pair style
(ljworkflow/native, built on first use and copied into the run directory, loaded by the deck's
``plugin load``): nm/cut's function to round-off at about lj/cut's speed.  Where it cannot be
built (no C++ compiler) a warning says so and the table is written instead.

Energies are shifted to zero at ``rc``; forces are not (the jump ``eta_c F_min`` is the
price of the cutoff, §3.3).  The inner limit is where the pair energy has climbed
``INNER_BARRIER`` binding energies above its minimum; a pair closer than that stops LAMMPS
with "Pair distance < table inner cutoff" (reported by ljworkflow.engine, never clamped).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from .checks import as_float, integer
from .errors import InvalidInput
from .engine import render
from .native import build
from .potentials import LJnm, PairwiseFriction, sigma_at_minimum
from .rundir import atomic_write_text
from .units import fmt

#: Inner limit: Phi(inner) - Phi(r0) = INNER_BARRIER * D.  No pair of a sane run comes that
#: close (50 binding energies is far beyond any thermal or impact energy of a particle).
INNER_BARRIER = 50.0
#: Force error measured from this fraction of r0 outwards (closer pairs are rare and the
#: relative error there, normalised by |F_min|, is dominated by the steep repulsion).
ERROR_FROM = 0.85
DEFAULT_FORCE_TOLERANCE = 1e-5
N_MIN, N_MAX = 128, 2**18  # beyond ~1e5 points a table is slower than the analytic styles
#: The chosen table meets SAFETY * tolerance in the emulation (which agrees with LAMMPS's
#: pair_write to < 1%, tests/test_tables.py): a margin for the sampling between our points.
SAFETY = 0.9
#: Time per step relative to lj/cut, (N, ratio) points interpolated in log N: the team's reference
#: on a quiet machine (32k fcc, 1 core, wall time, 450 steps: linear 1000 1.16, linear 1e5 1.40,
#: spline 2000 1.22), consistent with benchmarks/results/pair_speed.csv (8.8k fcc, CPU time:
#: spline ~470 1.09-1.11, linear 1e5 1.28-1.52).  Linear tables slow down once they leave the caches.
COST = {"linear": ((1000, 1.16), (20000, 1.25), (100000, 1.40), (1_000_000, 1.60)),
        "spline": ((1000, 1.20), (2000, 1.22), (20000, 1.30), (100000, 1.45), (1_000_000, 1.65))}


def cost(style: str, n: int) -> float:
    """Estimated time per step relative to ``lj/cut`` (measured frontier, :data:`COST`)."""
    pts = np.array(COST[style], dtype=float)
    return float(np.interp(math.log(n), np.log(pts[:, 0]), pts[:, 1]))


def inner_limit(potential, barrier: float = INNER_BARRIER) -> float:
    """r < r0 where the energy is ``barrier`` binding energies above the minimum."""
    r0, d = potential.r0, potential.depth
    g = lambda r: float(potential.energy(r)) + d - barrier * d  # noqa: E731 - decreasing in r below r0
    lo = 0.9 * r0
    while g(lo) < 0:
        lo *= 0.9
        if lo < 1e-3 * r0:
            raise InvalidInput("potential", potential, "repulsion too weak to tabulate (no inner barrier)")
    return brentq(g, lo, r0, xtol=1e-14 * r0)


def grid(inner: float, rc: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """LAMMPS's RSQ grid: (rsq, r), each (n,) float."""
    i = np.arange(n, dtype=float)
    rsq = inner * inner + (rc * rc - inner * inner) * i / (n - 1)
    return rsq, np.sqrt(rsq)


def emulate_force(potential, inner: float, rc: float, n: int, style: str, r: np.ndarray) -> np.ndarray:
    """The force LAMMPS computes from an RSQ table of ``n`` points at distances ``r`` (m,) float."""
    rsq_g, r_g = grid(inner, rc, n)
    fr = np.asarray(potential.force(r_g)) / r_g  # LAMMPS stores f/r
    rsq = np.asarray(r, dtype=float) ** 2
    if style == "linear":
        return np.interp(rsq, rsq_g, fr) * np.sqrt(rsq)
    if style == "spline":
        # clamped spline in r^2 with the exact end slopes d(F/r)/d(r^2) from FPRIME
        def slope(x):
            return (float(potential.dforce(x)) / x - float(potential.force(x)) / x**2) / (2 * x)

        cs = CubicSpline(rsq_g, fr, bc_type=((1, slope(inner)), (1, slope(rc))))
        return cs(rsq) * np.sqrt(rsq)
    raise InvalidInput("table style", style, "linear or spline")


def _sample(potential, inner, rc, n):
    lo = max(inner, ERROR_FROM * potential.r0)
    rsq_g, _ = grid(inner, rc, n)
    rsq_g = rsq_g[max(int(np.searchsorted(rsq_g, lo * lo)) - 1, 0):]
    fr = np.linspace(0.0, 1.0, 11)[1:-1]
    pts = (rsq_g[:-1, None] + np.diff(rsq_g)[:, None] * fr[None, :]).ravel()
    return np.sqrt(np.concatenate([[lo * lo], pts[pts >= lo * lo]]))


def force_error(potential, inner: float, rc: float, n: int, style: str) -> float:
    """max |F_table - F| / |F_min| over [max(inner, 0.85 r0), rc), off the grid (9 points per bin)."""
    r = _sample(potential, inner, rc, n)
    f = emulate_force(potential, inner, rc, n, style, r)
    return float(np.max(np.abs(f - potential.force(r))) / abs(potential.f_min))


def _smallest_n(potential, inner, rc, style, tol):
    """Smallest N (to ~2%) with error <= SAFETY * tol, or None when even N_MAX misses it.

    The first guess uses the interpolation order (error ~ N^-2 linear, N^-4 spline) from one
    evaluation; the round-off floor of very steep walls then shows as a miss at N_MAX.
    """
    tol = SAFETY * tol
    err = lambda n: force_error(potential, inner, rc, n, style)  # noqa: E731
    n0 = 256
    e0 = err(n0)
    if e0 <= tol:
        lo, hi = N_MIN - 1, n0
    else:
        lo, hi = n0, int(min(N_MAX, max(n0 + 1, n0 * (e0 / tol) ** (1 / (2 if style == "linear" else 4)) * 1.05)))
        while err(hi) > tol:
            if hi >= N_MAX:
                return None
            lo, hi = hi, min(2 * hi, N_MAX)
    while hi - lo > max(8, hi // 50):
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if err(mid) <= tol else (mid, hi)
    return max(hi, N_MIN)


def _tolerance(tol) -> float:
    """``tol`` as a float in (0, 1), else :class:`InvalidInput` naming ``force_tolerance``."""
    tol = as_float("force_tolerance", tol)
    if not (0 < tol < 1):
        raise InvalidInput("force_tolerance", tol, "relative force error in (0, 1), e.g. 1e-5")
    return tol


def _barrier(barrier) -> float:
    """``barrier`` as a finite float > 0, else :class:`InvalidInput` naming it."""
    barrier = as_float("barrier", barrier)
    if not (math.isfinite(barrier) and barrier > 0):
        raise InvalidInput("barrier", barrier, f"binding energies above the minimum at the inner limit, finite "
                           f"and > 0 (default {INNER_BARRIER:g})")
    return barrier


def choose_table(sections, tol: float = DEFAULT_FORCE_TOLERANCE) -> tuple[str, int, float]:
    """Cheapest (style, N, error) with force error <= tol for every (potential, inner, rc) section."""
    tol = _tolerance(tol)
    best = None
    for style in ("spline", "linear"):
        if best is not None:  # skip a style whose predicted N (error ~ N^-2 or N^-4) already costs more
            order = 2 if style == "linear" else 4
            pred = max(256 * (force_error(p, inner, rc, 256, style) / (SAFETY * tol)) ** (1 / order)
                       for p, inner, rc in sections)
            if cost(style, max(int(pred / 1.5), N_MIN)) >= best[0]:
                continue
        ns = [_smallest_n(p, inner, rc, style, tol) for p, inner, rc in sections]
        if None in ns:
            continue
        n = max(ns)
        c = cost(style, n)
        if best is None or c <= best[0]:  # ties go to linear (simpler, exact at the grid points)
            err = max(force_error(p, inner, rc, n, style) for p, inner, rc in sections)
            best = (c, style, n, err)
    if best is None:
        p, inner, rc = sections[0]
        reach = min(force_error(p, inner, rc, N_MAX, s) for s in ("linear", "spline"))
        raise InvalidInput("force_tolerance", tol, f"no table of up to {N_MAX} points reaches it for {p} "
                           f"(best {reach:.2g}): the exponents are too steep for a table; loosen the tolerance "
                           "or lower n")
    return best[1], best[2], best[3]


@dataclass(frozen=True)
class TableSection:
    """One type pair of a table file, reduced units (``sigma`` for the native lj/cut form)."""

    i: int
    j: int
    keyword: str
    inner: float
    rc: float
    epsilon: float
    r0: float
    n: float
    m: float

    @property
    def sigma(self) -> float:
        return sigma_at_minimum(self.r0)


@dataclass(frozen=True)
class PairTables:
    """A written table file and the pair style a deck should use (reduced units).

    style : "table", "lj/cut/opt" when every pair is 12-6 (same function, faster), or "nm/ljw"
        (the plugin pair style: no table file, ``filename`` empty)
    table_style, N : ``pair_style table <table_style> <N>``; the file holds N RSQ points per section
    force_error : emulated max relative force error of the table (see module doc); 0 for the
        analytic styles
    plugin : file name of the pair-style plugin beside the deck (``plugin load``), or ""
    length_scale, energy_scale : SI value of one length / energy unit of the file
    """

    filename: str
    style: str
    table_style: str
    N: int
    sections: tuple
    force_error: float
    force_tolerance: float
    length_scale: float = 1.0
    energy_scale: float = 1.0
    spacing: str = "RSQ"
    plugin: str = ""

    @property
    def global_cut(self) -> float:
        return max(s.rc for s in self.sections)

    @property
    def inner(self) -> float:
        return min(s.inner for s in self.sections)

    def threaded(self) -> "PairTables":
        """The same pairs for a deck that threads them (``suffix omp`` after ``package omp``):
        ``lj/cut/opt`` has no OPENMP variant, ``lj/cut`` (the same function) has; ``table``
        keeps its name and the suffix makes it ``table/omp``."""
        return replace(self, style="lj/cut") if self.style == "lj/cut/opt" else self

    def lines(self) -> list[str]:
        """The pair_style / pair_coeff / pair_modify lines, exactly as ``_pair.j2`` renders them."""
        return [ln for ln in render("pair_lines.j2", tables=self).splitlines() if ln.strip()]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["sections"] = [asdict(s) for s in self.sections]
        return d

    def deck_dict(self) -> dict:
        """:meth:`to_dict` plus what ``_pair.j2`` reads of the properties (global_cut, each
        section's sigma): the JSON form a stored deck context renders from."""
        d = self.to_dict()
        d["global_cut"] = self.global_cut
        for s, sec in zip(d["sections"], self.sections):
            s["sigma"] = sec.sigma
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PairTables":
        d = dict(d)
        d["sections"] = tuple(TableSection(**s) for s in d["sections"])
        return cls(**d)


def _section_text(s: TableSection, pot, n: int) -> str:
    _, r = grid(s.inner, s.rc, n)
    e = np.asarray(pot.energy(r)) - float(pot.energy(s.rc))
    f = np.asarray(pot.force(r))
    head = (f"{s.keyword}\nN {n} RSQ {fmt(s.inner)} {fmt(s.rc)} FPRIME {fmt(float(pot.dforce(s.inner)))} "
            f"{fmt(float(pot.dforce(s.rc)))}\n\n")
    body = "\n".join(f"{k + 1} {r[k]:.17g} {e[k]:.17g} {f[k]:.17g}" for k in range(n))
    return head + body + "\n\n"


def write_table_file(path, pots, tol: float = DEFAULT_FORCE_TOLERANCE, native: bool = True,
                     length_scale: float = 1.0, energy_scale: float = 1.0, header: str = "",
                     style: str | None = None, n: int | None = None,
                     barrier: float = INNER_BARRIER) -> PairTables:
    """Tabulate ``pots``: ((i, j, potential, rc), ...) in the units of the file; any potential with
    energy/force/dforce/r0/depth (LJnm, Morse, Murrell).  Written atomically.

    ``style`` and ``n`` fix the table instead of choosing it from ``tol`` (benchmarks, edge tests);
    ``style="plugin"`` (``n`` None) runs n-m pairs as ``nm/ljw`` (module doc) and writes the
    plugin, not a table, beside ``path``; ``barrier`` sets the inner limit (:func:`inner_limit`).
    """
    path = Path(path)
    tol, barrier = _tolerance(tol), _barrier(barrier)
    if style == "plugin":
        plugin = _plugin_tables(path, pots, tol, native, length_scale, energy_scale, barrier, n)
        if plugin is not None:
            return plugin
        style = None  # 12-6 (lj/cut/opt) or no compiler: the default path
    secs, plist = list(_sections(pots, barrier)), [pot for _, _, pot, _ in pots]
    if (style is None) != (n is None):
        raise InvalidInput("style, n", (style, n), "fix both the table style and N, or neither")
    if style is None:
        style, n, err = choose_table([(p, s.inner, s.rc) for p, s in zip(plist, secs)], tol)
    else:
        if style not in ("linear", "spline"):
            raise InvalidInput("style, n", (style, n), "linear or spline, and an integer N >= 2")
        n = integer("style, n", n, 2, "linear or spline, and an integer N >= 2")
        err = max(force_error(p, s.inner, s.rc, n, style) for p, s in zip(plist, secs))
    lines = [f"# ljworkflow pair table: {len(secs)} section(s), RSQ spacing, N = {n}, {style} interpolation",
             f"# force error <= {err:.3g} |F_min| over [{ERROR_FROM} r0, rc); energy shifted to 0 at rc",
             f"# 1 length unit = {fmt(length_scale)} m, 1 energy unit = {fmt(energy_scale)} J"]
    lines += [f"# {h}" for h in header.splitlines()]
    for s, p in zip(secs, plist):
        lines.append(f"# {s.keyword}: types {s.i} {s.j}: {p}")
    text = "\n".join(lines) + "\n\n" + "".join(_section_text(s, p, n) for s, p in zip(secs, plist))
    atomic_write_text(path, text)
    all_126 = native and all(isinstance(p, LJnm) and p.is_12_6 for p in plist)
    return PairTables(path.name, "lj/cut/opt" if all_126 else "table", style, n, tuple(secs), err, float(tol),
                      float(length_scale), float(energy_scale))


def _plugin_tables(path, pots, tol, native, length_scale, energy_scale, barrier, n) -> PairTables | None:
    """The ``nm/ljw`` pair lines for ``pots`` (the plugin copied beside ``path``); None when every
    pair is 12-6 and ``native`` (lj/cut/opt is faster still), or, with a warning, when the plugin
    cannot be built."""
    if n is not None or not all(isinstance(p, LJnm) for _, _, p, _ in pots):
        raise InvalidInput("style", "plugin", "n-m (LJnm) potentials and no fixed N: the nm/ljw plugin evaluates "
                           "the n-m function itself; tabulate other potentials with style None, linear or spline")
    if native and all(p.is_12_6 for _, _, p, _ in pots):
        return None
    try:
        lib = build.install(path.parent)
    except build.PluginUnavailable as exc:
        warnings.warn(f"{exc}\nFalling back to pair_style table (force error <= the tolerance instead of "
                      "round-off; 1.3-1.5x lj/cut's time against the plugin's ~1.0-1.1x)", stacklevel=3)
        return None
    return PairTables("", build.STYLE, "", 0, _sections(pots, barrier), 0.0, float(tol), float(length_scale),
                      float(energy_scale), plugin=lib)


def _sections(pots, barrier) -> tuple:
    out = []
    for i, j, pot, rc in pots:
        lj = isinstance(pot, LJnm)
        out.append(TableSection(int(i), int(j), f"PAIR_{int(i)}_{int(j)}", inner_limit(pot, barrier), float(rc),
                                pot.epsilon if lj else pot.depth, pot.r0, pot.n if lj else 0.0, pot.m if lj else 0.0))
    return tuple(out)


def write_tables(material, directory, filename: str = "pair.table",
                 force_tolerance: float = DEFAULT_FORCE_TOLERANCE, native: bool = True,
                 style: str | None = None, n: int | None = None, barrier: float = INNER_BARRIER) -> PairTables:
    """Write ``directory/filename`` for every type pair of ``material`` in its reduced units.

    ``native=False`` keeps ``pair_style table`` even for 12-6 (which otherwise runs as ``lj/cut/opt``
    with ``pair_modify shift yes``: the same shifted function, no table error).  ``style="plugin"``:
    the ``nm/ljw`` plugin instead of a table (12-6 still runs as ``lj/cut/opt`` unless ``native=False``).
    """
    if os.sep in filename or filename in ("", ".", ".."):
        raise InvalidInput("filename", filename, "a plain file name; the directory is a separate argument")
    sc = material.scales
    pots = [(i, j, p.potential, p.rc) for i, j, p in material.reduced_pairs]
    return write_table_file(Path(directory) / filename, pots, force_tolerance, native, sc.length, sc.energy,
                            style=style, n=n, barrier=barrier)


def read_table_file(path) -> dict:
    """Sections of a LAMMPS pair table (ours or ``pair_write`` output): keyword -> (r, e, f), each (N,) float."""
    out, key, rows = {}, None, []
    for line in Path(path).read_text().splitlines():
        w = line.split()
        if not w or w[0].startswith("#"):
            continue
        if len(w) == 1:
            if key is not None:
                out[key] = tuple(np.array(rows, dtype=float).T[1:4])
            key, rows = w[0], []
        elif w[0] != "N":
            rows.append([float(x) for x in w[:4]])
    if key is not None:
        out[key] = tuple(np.array(rows, dtype=float).T[1:4])
    return out


def friction_overlay(tables: PairTables, k_d: float, contact: float = 1.0, cutoff: float = 1.25,
                     seed: int = 4928) -> dict:
    """Context for ``_pair.j2``'s ``pair_section_friction``: eq. 8 friction on every pair, reduced units.

    k_d : friction coefficient in reduced units (mass / time); ``contact`` and ``cutoff`` in
    units of each pair's r0: the dpd/tstat weight ``(1 - r/rc)^2`` gives exactly ``k_d`` at
    ``contact * r0`` (:meth:`PairwiseFriction.dpd_gamma`) and vanishes at ``cutoff * r0``.
    """
    fr = PairwiseFriction(k_d)
    pairs = [dict(i=s.i, j=s.j, gamma=fr.dpd_gamma(contact * s.r0, cutoff * s.r0), rc=cutoff * s.r0)
             for s in tables.sections]
    return dict(rc=max(q["rc"] for q in pairs), seed=int(seed), pairs=pairs)
