"""Static lattice sums of a pair potential: spacing, elastic constants, extraction energies (paper §3.2, §3.4).

The paper notes that an object's Young modulus "depends on the structure of the particle
system and must be computed".  For the two regular packings ljworkflow fills objects with —
fcc in 3D, hexagonal (triangular) in 2D — the zero-temperature answer is a lattice sum:

* equilibrium spacing ``a`` (nearest-neighbour distance) at zero pressure: with a cutoff
  beyond the first shell the farther shells pull the lattice in, so ``a < r0`` — which
  changes the volume per particle, the particle count and the masses;
* Born elastic constants of a Bravais lattice at zero stress
  ``C_abcd = 1/(2 Omega) sum_R (Phi'' - Phi'/R) R_a R_b R_c R_d / R^2``;
  central forces give the Cauchy relation ``C12 = C44`` (``C12 = C66`` in 2D);
* moduli from the Voigt matrix: ``E[100] = 1/S11``, Voigt-Reuss-Hill isotropic averages
  (:func:`isotropic_moduli`, shared with the LAMMPS measurement in :mod:`ljworkflow.elasticity`);
* unrelaxed extraction energies of a bulk and a surface particle (§3.2).

Potentials are :mod:`ljworkflow.potentials` objects; ``rc`` is a sharp cutoff with the
energy shifted to zero there (as the pair tables do); forces are not shifted.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from .checks import integer, positive
from .errors import InfeasibleTargets, InvalidInput

PACKINGS = {"fcc": 3, "hex": 2}
#: Largest cutoff, in nearest-neighbour distances, a lattice sum accepts (~1e5 neighbours in fcc).
MAX_REACH = 30.0


def default_packing(dimension: int) -> str:
    if dimension not in (2, 3):
        raise InvalidInput("dimension", dimension, "must be 2 or 3")
    return "fcc" if dimension == 3 else "hex"


def points(packing: str, spacing: float, cells: int) -> np.ndarray:
    """Sites of the fcc (3D) or hexagonal (2D) lattice around the origin, one a site at the origin.

    Parameters
    ----------
    packing : {"fcc", "hex"}
        fcc: cubic axes, cubic cell ``spacing * sqrt(2)``, 4 sites per cell.  hex: x along a
        close-packed row, z = 0.
    spacing : float
        Nearest-neighbour distance.
    cells : int
        Cell indices ``-cells .. cells`` along each axis: cubic cells for fcc; for hex the
        rhombus ``(i + j / 2, j sqrt(3) / 2) * spacing``, ``|i|, |j| <= cells``.

    Returns
    -------
    (n, 3) float
        n = 4 (2 cells + 1)^3 for fcc (cell-major, the 4 sites of a cell in a row), (2 cells + 1)^2
        for hex (i-major).
    """
    _check(packing)
    spacing = _spacing(spacing)
    cells = integer("cells", cells, 0)
    if packing == "fcc":
        a = spacing * math.sqrt(2)
        basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
        k = np.arange(-cells, cells + 1)
        g = np.stack(np.meshgrid(k, k, k, indexing="ij"), -1).reshape(-1, 3) * a
        return (g[:, None] + basis[None]).reshape(-1, 3)
    k = np.arange(-cells, cells + 1)
    i, j = np.meshgrid(k, k, indexing="ij")
    return np.column_stack([(i + 0.5 * j).ravel() * spacing, (j * math.sqrt(3) / 2).ravel() * spacing,
                            np.zeros(i.size)])


def _cutoff(rc) -> float:
    """``rc`` as a finite float > 0, else :class:`InvalidInput`."""
    return positive("rc", rc, "the cutoff, a finite distance > 0 in the potential's length unit")


def _spacing(spacing) -> float:
    """``spacing`` as a finite float > 0, else :class:`InvalidInput`."""
    return positive("spacing", spacing, "the nearest-neighbour distance, finite and > 0")


def _check(packing: str) -> int:
    if packing not in PACKINGS:
        raise InvalidInput("packing", packing, f"one of {sorted(PACKINGS)}")
    return PACKINGS[packing]


@lru_cache(maxsize=64)
def _vectors(packing: str, reach: int) -> np.ndarray:
    if packing == "fcc":  # cubic axes; nearest-neighbour distance 1
        pts = [p for p in itertools.product(range(-reach, reach + 1), repeat=3) if sum(p) % 2 == 0 and any(p)]
        v = np.array(pts, dtype=float) / math.sqrt(2.0)
    else:  # x along a close-packed row
        a1, a2 = np.array([1.0, 0.0]), np.array([0.5, math.sqrt(3.0) / 2.0])
        pts = [i * a1 + j * a2 for i, j in itertools.product(range(-reach, reach + 1), repeat=2) if (i, j) != (0, 0)]
        v = np.array(pts)
    v.setflags(write=False)
    return v


def neighbour_vectors(packing: str, rmax: float) -> np.ndarray:
    """Lattice vectors of length < ``rmax`` for a unit nearest-neighbour distance: (k, D) float."""
    _check(packing)
    if not rmax <= MAX_REACH:
        raise InfeasibleTargets(f"the cutoff reaches {rmax:.3g} neighbour spacings (more than {MAX_REACH}): "
                                "about {:.2g} neighbours per particle; raise eta_c or the attractive exponent m"
                                .format(4.19 * rmax**3 if packing == "fcc" else 3.6 * rmax**2))
    reach = int(math.ceil(rmax * (math.sqrt(2.0) if packing == "fcc" else 2.0 / math.sqrt(3.0)))) + 1
    v = _vectors(packing, reach)
    return v[np.linalg.norm(v, axis=1) < rmax]


def shells(packing: str, spacing: float, rmax: float) -> np.ndarray:
    """Distances of the neighbour shells shorter than ``rmax``, ascending: (k,) float.

    Parameters
    ----------
    packing : {"fcc", "hex"}
    spacing : float
        Nearest-neighbour distance.
    rmax : float
    """
    d = np.linalg.norm(neighbour_vectors(packing, rmax / spacing), axis=1) * spacing
    return np.unique(np.round(d, 12))


def shell_gap(packing: str, spacing: float, rc: float) -> tuple[float, float]:
    """The neighbour shells either side of a cutoff ``rc``: (inside, outside) distances."""
    d = shells(packing, spacing, rc + 2.0 * spacing)
    return float(d[d <= rc].max()), float(d[d > rc].min())


def volume_per_particle(packing: str, spacing: float) -> float:
    """Volume (3D) or area (2D) per particle at nearest-neighbour distance ``spacing``."""
    _check(packing)
    spacing = _spacing(spacing)
    return spacing**3 / math.sqrt(2.0) if packing == "fcc" else math.sqrt(3.0) / 2.0 * spacing**2


def _distances(packing: str, spacing: float, rc: float) -> np.ndarray:
    d = np.linalg.norm(neighbour_vectors(packing, rc / spacing + 1e-9), axis=1) * spacing
    return d[d < rc]


def equilibrium_spacing(potential, rc: float, packing: str = "fcc") -> float:
    """Nearest-neighbour distance at zero pressure (virial ``sum F(R) R = 0``), sharp cutoff ``rc``.

    Raises :class:`InfeasibleTargets` when ``rc`` does not reach beyond the first shell
    (a solid needs bonds) or a shell crosses ``rc`` at the root (the spacing is then ill
    defined: move ``eta_c`` a little).
    """
    _check(packing)
    r0, rc = potential.r0, _cutoff(rc)
    if rc <= r0:
        raise InfeasibleTargets(f"cutoff rc = {rc:.6g} is not beyond r0 = {r0:.6g}: no bonds; raise rc "
                                "(lower eta_c)")

    def virial(a):
        d = _distances(packing, a, rc)
        return float(np.sum(potential.force(d) * d))

    lo, hi = 0.5 * r0, r0 * (1 + 1e-12)
    if virial(hi) > 0:  # only the first shell inside: the spacing is r0
        return r0
    while virial(lo) < 0:
        lo *= 0.9
        if lo < 0.3 * r0:
            raise InfeasibleTargets(f"the lattice collapses: with n = {getattr(potential, 'n', '?')}, "
                                    f"m = {getattr(potential, 'm', '?')} and rc = {rc:.4g} the far-shell "
                                    "attraction beats the repulsion; raise the exponents or eta_c")
    a = brentq(virial, lo, hi, xtol=1e-15 * r0, rtol=1e-15, maxiter=500)
    scale = abs(potential.f_min) * r0 * len(_distances(packing, a, rc))
    if abs(virial(a)) > 1e-8 * scale:
        raise InfeasibleTargets(f"a neighbour shell sits on the cutoff rc = {rc:.6g} at the equilibrium spacing "
                                f"{a:.6g}: the lattice has no zero-pressure state; change eta_c by a few percent")
    return a


class StiffnessModuli:
    """Moduli of a Voigt stiffness matrix ``self.C`` (shared by lattice sums and measurements)."""

    C: np.ndarray

    def moduli(self) -> dict:
        return isotropic_moduli(self.C)

    @property
    def young(self) -> float:
        """Voigt-Reuss-Hill isotropic Young modulus."""
        return self.moduli()["young"]

    @property
    def poisson(self) -> float:
        return self.moduli()["poisson"]

    @property
    def young_100(self) -> float:
        """Young modulus for uniaxial stress along x ([100] in fcc)."""
        return self.moduli()["young_100"]

    @property
    def poisson_100(self) -> float:
        return self.moduli()["poisson_100"]


@dataclass(frozen=True, eq=False)
class Elastic(StiffnessModuli):
    """Zero-temperature elastic constants of a packing (units of the potential: energy/length^D).

    C : (6, 6) float Voigt matrix in 3D (xx yy zz yz xz xy), (3, 3) in 2D (xx yy xy), cubic /
    close-packed-row axes.  ``spacing`` is the nearest-neighbour distance, ``volume`` the
    volume (area) per particle, ``shell_margin`` the smallest relative gap between a
    neighbour shell and the cutoff (a strain larger than it moves bonds across ``rc``).
    """

    packing: str
    spacing: float
    volume: float
    C: np.ndarray
    neighbours: int
    shell_margin: float

    @property
    def dimension(self) -> int:
        return PACKINGS[self.packing]

    @property
    def C11(self) -> float:
        return float(self.C[0, 0])

    @property
    def C12(self) -> float:
        return float(self.C[0, 1])

    @property
    def C44(self) -> float:
        """C44 in 3D, C66 (in-plane shear) in 2D."""
        return float(self.C[-1, -1])



def isotropic_moduli(C: np.ndarray) -> dict:
    """Voigt, Reuss and Hill bulk/shear moduli, Hill Young modulus and Poisson ratio of a Voigt matrix.

    C : (6, 6) float (3D) or (3, 3) float (2D: xx, yy, xy; 2D moduli, ``E = 4KG/(K+G)``).
    """
    C = np.asarray(C, dtype=float)
    S = np.linalg.inv(C)
    if C.shape == (6, 6):
        d, o, s = np.trace(C[:3, :3]), C[0, 1] + C[1, 2] + C[0, 2], np.trace(C[3:, 3:])
        ds, os_, ss = np.trace(S[:3, :3]), S[0, 1] + S[1, 2] + S[0, 2], np.trace(S[3:, 3:])
        kv, gv = (d + 2 * o) / 9, (d - o + 3 * s) / 15
        kr, gr = 1 / (ds + 2 * os_), 15 / (4 * ds - 4 * os_ + 3 * ss)
        k, g = (kv + kr) / 2, (gv + gr) / 2
        young, poisson = 9 * k * g / (3 * k + g), (3 * k - 2 * g) / (2 * (3 * k + g))
    elif C.shape == (3, 3):
        kv, gv = (C[0, 0] + C[1, 1] + 2 * C[0, 1]) / 4, (C[0, 0] + C[1, 1] - 2 * C[0, 1] + 4 * C[2, 2]) / 8
        kr, gr = 1 / (S[0, 0] + S[1, 1] + 2 * S[0, 1]), 2 / (S[0, 0] + S[1, 1] - 2 * S[0, 1] + S[2, 2])
        k, g = (kv + kr) / 2, (gv + gr) / 2
        young, poisson = 4 * k * g / (k + g), (k - g) / (k + g)
    else:
        raise InvalidInput("C", C.shape, "a (6, 6) or (3, 3) Voigt matrix")
    return {k_: float(v) for k_, v in dict(bulk=k, shear=g, bulk_voigt=kv, bulk_reuss=kr, shear_voigt=gv,
                                            shear_reuss=gr, young=young, poisson=poisson,
                                            young_100=1 / S[0, 0], poisson_100=-S[0, 1] / S[0, 0]).items()}


_VOIGT3 = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]
_VOIGT2 = [(0, 0), (1, 1), (0, 1)]


def elastic_constants(potential, rc: float, packing: str = "fcc", spacing: float | None = None) -> Elastic:
    """Born elastic constants at the zero-pressure spacing (or at ``spacing``, then not stress-free)."""
    dim, rc = _check(packing), _cutoff(rc)
    a = equilibrium_spacing(potential, rc, packing) if spacing is None else _spacing(spacing)
    vec = neighbour_vectors(packing, rc / a + 1e-9) * a
    d = np.linalg.norm(vec, axis=1)
    keep = d < rc
    vec, d = vec[keep], d[keep]
    # Phi'' - Phi'/r = -F' + F/r
    w = (-potential.dforce(d) + potential.force(d) / d) / d**2
    omega = volume_per_particle(packing, a)
    pairs = _VOIGT3 if dim == 3 else _VOIGT2
    C = np.empty((len(pairs), len(pairs)))
    for I, (i, j) in enumerate(pairs):
        for J, (k, l) in enumerate(pairs):
            C[I, J] = np.sum(w * vec[:, i] * vec[:, j] * vec[:, k] * vec[:, l]) / (2 * omega)
    margin = float(np.min(np.abs(shells(packing, a, rc + 2.0 * a) - rc)) / rc)
    C.setflags(write=False)
    return Elastic(packing, a, omega, C, int(len(d)), margin)


def extraction_energy(potential, rc: float, packing: str = "fcc", site: str = "bulk",
                      spacing: float | None = None) -> float:
    """Energy to pull one particle out to infinity, neighbours unrelaxed (paper §3.2).

    ``site``: ``"bulk"``; ``"surface"`` — a particle of a close-packed surface, the (111)
    face in fcc, a close-packed row edge in 2D (the densest, most common face; a (100) face
    particle has fewer bonds: ``site="100"``).  Energy shifted to zero at ``rc``; at the
    zero-pressure spacing unless ``spacing`` is given.  Units of the potential.
    """
    _check(packing)
    rc = _cutoff(rc)
    a = equilibrium_spacing(potential, rc, packing) if spacing is None else _spacing(spacing)
    vec = neighbour_vectors(packing, rc / a + 1e-9) * a
    d = np.linalg.norm(vec, axis=1)
    if site == "bulk":
        keep = d < rc
    else:
        normals = {("fcc", "surface"): (1, 1, 1), ("fcc", "111"): (1, 1, 1), ("fcc", "100"): (0, 0, 1),
                   ("hex", "surface"): (0, 1)}
        if (packing, site) not in normals:
            raise InvalidInput("site", site, "bulk, surface (close-packed face) or, in fcc, 111 or 100")
        nrm = np.asarray(normals[packing, site], dtype=float)
        keep = (d < rc) & (vec @ (nrm / np.linalg.norm(nrm)) <= 1e-9 * a)
    return float(-np.sum(potential.energy(d[keep]) - potential.energy(rc)))
