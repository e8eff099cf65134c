"""Macroscopic targets -> Lennard-Jones n-m parameters of every type pair (paper §3).

The user's quantities (SI) and what they set:

* resolution (§3.1): particle radii ``r_i`` -> ``r0_ij = r_i + r_j`` (particles touch at rest);
* cutoff tolerance ``eta_c`` (§3.3) -> ``rc`` solving ``F(rc) = eta_c F_min`` exactly;
* Young modulus ``E`` (§3.4) -> ``epsilon`` through the *bulk* modulus of the packing
  (lattice sums, :mod:`ljworkflow.lattice`), not the two-particle eq. 16;
* binding energy ``D`` (§3.2) -> ``epsilon`` through the unrelaxed extraction energy of a
  surface (default) or bulk particle of the packing: in fcc 12-6 with rc = 2.5 sigma these
  are 10.6 eps and 14.9 eps, not eps as the paper says;
* both ``E`` and ``D`` with free exponents -> ``n`` and ``m`` (generally non-integer):
  ``D / (E r0^D)`` is a dimensionless function of (n, m, eta_c) alone; with n = 2m (the
  12-6 ratio) it fixes m, with a cutoff range ``rc`` too it fixes n and m separately;
* density -> masses: particle ``i`` carries the mass of its volume in the packing it fills,
  ``rho * Omega(a_ii)`` with ``Omega = a^3/sqrt(2)`` (fcc) or ``sqrt(3)/2 a^2`` (hexagonal) at
  the zero-pressure spacing ``a_ii`` of its own type (so a filled object weighs rho V).

Multi-radius models keep one material: every pair has the same exponents and the same
``rc / r0``, and ``eps_ij = eps_11 (r0_ij / r0_11)^D``, so each layer has the same modulus
and binding energy per volume.  Type 1 is the skin (smallest radius), type K the kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import brentq

from . import lattice
from .checks import as_float, positive
from .errors import InfeasibleTargets, InvalidInput
from .potentials import LJnm
from .units import Scales

#: Default tolerance F(rc)/F_min: 12-6 cut at 2.35 sigma (2.09 r0), first four fcc shells.
DEFAULT_ETA_C = 0.02
#: dt = TIME_STEP_FACTOR / omega_max, omega_max the stiffest pair's frequency (:func:`stiffest_pair`,
#: reduced mass).  Measured (elasticity.measure_time_step; benchmarks/results/pair_speed_dt.csv, whose
#: factor column is on sqrt(k / m), i.e. this one / sqrt(2)): velocity Verlet on a 256-particle fcc
#: solid at kT = 0.1 eps loses atoms from C = 0.35 sqrt(2) on (12-6 and 11.3-5.7) and is still
#: bounded at C = 0.3 sqrt(2); at C = 0.1 sqrt(2) the energy drifts < 0.004 kT per particle in 2000
#: steps.  This C is a safety factor 3.5 below the blow-up (docs/paper-notes.md, "time step").
TIME_STEP_FACTOR = 0.1 * math.sqrt(2.0)
#: Largest cutoff tolerance accepted.  A solid near rest does not feel eta_c (its bonds stay
#: far inside rc: benchmarks/results/pair_speed_eta.csv shows no NVE drift trend up to 0.5), but
#: a bond stretched to rc snaps with a force jump eta_c |F_min|: as eta_c -> 1, rc -> r_fmin
#: (1.11 r0 for 12-6), the object breaks at 11% strain with an impulsive kick.  At 0.5 the
#: jump is half the strongest attraction (rc = 1.33 r0): a design limit, not a measurement.
MAX_ETA_C = 0.5
#: Neighbours per particle beyond which the cutoff is called too costly (eta_c too small).
MAX_NEIGHBOURS = 2000
#: the least relative distance between a lattice's neighbour shell and the cutoff that
#: :func:`shell_safe_cutoff` keeps (a uniaxial strain of that much moves the shell across rc)
SHELL_MARGIN = 0.04
#: Exponent range searched when n and m are solved from the targets (n = 2m unless rc is given).
M_RANGE = (2.5, 64.0)


@dataclass(frozen=True)
class PairParams:
    """LJ n-m parameters of one type pair, SI.

    epsilon : J, binding energy of the pair, ``Phi(r0) = -epsilon``
    r0 : m, equilibrium distance ``r_i + r_j``
    n, m : exponents, n > m > 0
    rc : m, cutoff
    """

    epsilon: float
    r0: float
    n: float
    m: float
    rc: float

    @property
    def potential(self) -> LJnm:
        return LJnm(self.epsilon, self.r0, self.n, self.m)

    @property
    def eta_c(self) -> float:
        """F(rc) / F_min of this pair."""
        p = self.potential
        return float(p.force(self.rc) / p.f_min)

    def reduced(self, scales: Scales) -> "PairParams":
        """This pair in the reduced units of ``scales``: the one conversion of a pair, SI -> deck."""
        return PairParams(self.epsilon / scales.energy, self.r0 / scales.length, self.n, self.m,
                          self.rc / scales.length)

    def to_dict(self) -> dict:
        return dict(epsilon=self.epsilon, r0=self.r0, n=self.n, m=self.m, rc=self.rc)


@dataclass(frozen=True)
class Material:
    """Everything the simulation needs from the targets, SI.

    radii : m per type, type 1 = skin (smallest) ... type K = kernel (largest)
    masses : kg per type
    pairs : ((i, j, PairParams), ...) for every 1 <= i <= j <= K
    scales : reduced units: length = r0 of (1,1), energy = its epsilon, mass = type-1 mass
    dt : s, recommended time step (:func:`time_step`)
    eta_c : F(rc)/F_min of every pair; young : Pa (N/m in 2D), the packing's modulus (target, or
        the one the binding-energy target implies); density : kg/m^3 (kg/m^2 in 2D)
    binding_energy : J, unrelaxed extraction energy of a type-1 particle at ``binding`` site
    extras : lattice facts of the reduced (eps = r0 = 1) pair: ``spacing_over_r0`` (zero-pressure
        nearest-neighbour distance / r0), ``rc_over_r0``, ``neighbours`` (per particle inside rc),
        ``young_reduced`` (E r0^D / eps), ``poisson``, ``binding_reduced`` (D / eps), ``modulus``,
        ``packing``; after :func:`ljworkflow.elasticity.calibrate` also ``calibrated_from`` (Pa)
    """

    radii: tuple
    masses: tuple
    pairs: tuple
    scales: Scales
    dt: float
    eta_c: float
    young: float | None = None
    density: float | None = None
    dimension: int = 3
    binding_energy: float | None = None
    binding: str = "surface"
    extras: dict = field(default_factory=dict, compare=False)

    @property
    def ntypes(self) -> int:
        return len(self.radii)

    @property
    def packing(self) -> str:
        return lattice.default_packing(self.dimension)

    @property
    def reduced_pairs(self) -> tuple:
        """((i, j, PairParams), ...) in the reduced units of :attr:`scales` (the decks')."""
        return tuple((i, j, p.reduced(self.scales)) for i, j, p in self.pairs)

    def pair(self, i: int, j: int) -> PairParams:
        i, j = min(i, j), max(i, j)
        for a, b, p in self.pairs:
            if (a, b) == (i, j):
                return p
        raise InvalidInput("type pair", (i, j), f"types run from 1 to {self.ntypes}")

    def to_dict(self) -> dict:
        return dict(radii=list(self.radii), masses=list(self.masses),
                    pairs=[dict(i=i, j=j, **p.to_dict()) for i, j, p in self.pairs],
                    scales=self.scales.to_dict(), dt=self.dt, eta_c=self.eta_c, young=self.young,
                    density=self.density, dimension=self.dimension, binding_energy=self.binding_energy,
                    binding=self.binding, extras=dict(self.extras))

    @classmethod
    def from_dict(cls, d: dict) -> "Material":
        pairs = tuple((int(p["i"]), int(p["j"]), PairParams(p["epsilon"], p["r0"], p["n"], p["m"], p["rc"]))
                      for p in d["pairs"])
        return cls(tuple(d["radii"]), tuple(d["masses"]), pairs, Scales.from_dict(d["scales"]), d["dt"],
                   d["eta_c"], d.get("young"), d.get("density"), d.get("dimension", 3), d.get("binding_energy"),
                   d.get("binding", "surface"), dict(d.get("extras", {})))


# --------------------------------------------------------------------------------------
# dimensionless properties of the reduced potential (eps = r0 = 1)


def reduced_properties(n: float, m: float, eta_c: float, dimension: int = 3, binding: str = "surface",
                       rc: float | None = None) -> dict:
    """Packing properties of LJ n-m with eps = r0 = 1 cut at ``rc`` (default: from ``eta_c``).

    Returns rc, spacing, young (VRH, in eps/r0^D), young_100, poisson, binding (extraction
    energy in eps), neighbours.
    """
    u = LJnm(1.0, 1.0, n, m)
    rc = u.cutoff(eta_c) if rc is None else float(rc)
    if rc <= u.r_fmin:
        raise InfeasibleTargets(f"cutoff rc = {rc:.4g} r0 is inside the force minimum r_fmin = {u.r_fmin:.4g} r0 "
                                f"(n = {n:g}, m = {m:g}): raise rc above {u.r_fmin:.4g} r0")
    packing = lattice.default_packing(dimension)
    el = lattice.elastic_constants(u, rc, packing)
    mod = el.moduli()
    return dict(rc=rc, spacing=el.spacing, young=mod["young"], young_100=mod["young_100"], poisson=mod["poisson"],
                binding=lattice.extraction_energy(u, rc, packing, binding, el.spacing), neighbours=el.neighbours,
                eta_c=float(u.force(rc) / u.f_min), shell_margin=el.shell_margin)


def _solve_exponents(ratio: float, eta_c: float, dimension: int, binding: str, rc_over_r0: float | None):
    """n, m with extraction / (E r0^D) = ratio; n = 2m unless the cutoff range is fixed."""

    def n_of(m):
        if rc_over_r0 is None:
            return 2.0 * m
        # fixed cutoff range: n such that F(rc) = eta_c F_min at the given rc / r0
        g = lambda n: LJnm(1.0, 1.0, n, m).cutoff(eta_c) - rc_over_r0  # noqa: E731 - decreasing in n
        lo, hi = m * (1 + 1e-3), 400.0
        if g(lo) < 0 or g(hi) > 0:
            return None
        return brentq(g, lo, hi, xtol=1e-10)

    def beta(m):
        n = n_of(m)
        if n is None:
            return None
        try:
            p = reduced_properties(n, m, eta_c, dimension, binding)
        except InfeasibleTargets:
            return None
        return p["binding"] / p["young"] if p["neighbours"] <= MAX_NEIGHBOURS else None

    grid = np.geomspace(*M_RANGE, 48)
    vals = [beta(m) for m in grid]
    ok = [(m, b) for m, b in zip(grid, vals) if b is not None]
    if not ok:
        raise InfeasibleTargets("no n > m > 0 in the searched range reaches the cutoff range: move rc closer to "
                                "2 r0 or raise eta_c")
    # prefer the largest m (shortest cutoff, cheapest) among the brackets
    for (m1, b1), (m2, b2) in reversed(list(zip(ok[:-1], ok[1:]))):
        if (b1 - ratio) * (b2 - ratio) <= 0:
            m = brentq(lambda x: (beta(x) if beta(x) is not None else b1) - ratio, m1, m2, xtol=1e-8)
            return n_of(m), m
    bmin, bmax = min(b for _, b in ok), max(b for _, b in ok)
    want = "lower" if ratio > bmax else "raise"
    bound = bmax if ratio > bmax else bmin
    raise InfeasibleTargets(f"binding energy / (young * r0^{dimension}) = {ratio:.4g} is out of reach: n-m "
                            f"potentials{' with n = 2m' if rc_over_r0 is None else ''} give {bmin:.4g} .. {bmax:.4g}; "
                            f"{want} the binding energy by a factor {ratio / bound:.3g} (to {bound / ratio:.3g} x "
                            f"its value), or {'raise' if want == 'lower' else 'lower'} young by that factor")


def pair_frequency(stiffness: float, m_i: float, m_j: float) -> float:
    """rad/s: the frequency of two particles bound by a pair of curvature ``stiffness`` at its minimum.

    The two-body problem: the separation oscillates as one body of reduced mass
    ``mu = m_i m_j / (m_i + m_j)`` on a spring ``k``, so ``omega = sqrt(k / mu)``; for equal masses
    ``sqrt(2 k / m)``, sqrt(2) above a spring holding one particle to a fixed point.
    """
    stiffness = positive("stiffness", stiffness, "a pair curvature k > 0 (the minimum of a bound pair)")
    m_i, m_j = positive("mass", m_i, "a particle mass > 0 (kg)"), positive("mass", m_j, "a particle mass > 0 (kg)")
    return math.sqrt(stiffness * (m_i + m_j) / (m_i * m_j))


def stiffest_pair(pairs, masses, stiffness: float = 1.0) -> tuple[float, float]:
    """(omega_max rad/s, mu_min kg): the highest :func:`pair_frequency` over the type pairs, and the
    lightest reduced mass.

    pairs : ((i, j, PairParams), ...); masses : kg per type; stiffness : factor on every epsilon
    (a scene's softening), so ``omega`` scales with its square root.
    """
    omega = max(pair_frequency(p.potential.stiffness * stiffness, masses[i - 1], masses[j - 1]) for i, j, p in pairs)
    mu = min(masses[i - 1] * masses[j - 1] / (masses[i - 1] + masses[j - 1]) for i, j, _ in pairs)
    return omega, mu


def time_step(pairs, masses, factor: float = TIME_STEP_FACTOR) -> float:
    """``dt = factor / omega_max``, SI seconds; ``omega_max`` of :func:`stiffest_pair`, whose pair
    curvature at the minimum is ``k_ij = n m eps / r0^2``."""
    factor = positive("factor", factor, f"the time-step factor C of dt = C / omega_max, > 0 (default "
                      f"{TIME_STEP_FACTOR:.4g})")
    return factor / stiffest_pair(pairs, masses)[0]


def _refuse_eta_c(eta_c: float, n: float, m: float):
    """Raise :class:`InfeasibleTargets` for an ``eta_c`` above :data:`MAX_ETA_C`, with the cutoffs of LJ n-m."""
    u = LJnm(1.0, 1.0, n, m)
    raise InfeasibleTargets(f"eta_c = {eta_c:.3g} cuts the force at {100 * eta_c:.0f}% of its strongest "
                            f"attraction (rc = {u.cutoff(eta_c):.3f} r0, force minimum at {u.r_fmin:.3f} r0): "
                            f"bonds snap with a force jump; lower eta_c to at most {MAX_ETA_C} "
                            f"(rc = {u.cutoff(MAX_ETA_C):.3f} r0)")


def derive(radii, *, young: float | None = None, eta_c: float = DEFAULT_ETA_C, n: float | None = None,
           m: float | None = None, binding_energy: float | None = None, binding: str = "surface",
           rc: float | None = None, density: float = 1000.0, dimension: int = 3,
           modulus: str = "vrh") -> Material:
    """Material from SI targets.

    radii : float or sequence of float, m; sorted ascending (type 1 = skin)
    young : Pa (3D) or N/m (2D), bulk Young modulus of the packing; ``modulus="vrh"`` (isotropic
        Voigt-Reuss-Hill average, default) or ``"100"`` (along a cube axis of the fcc packing)
    eta_c : F(rc) / F_min in (0, 1)
    n, m : exponents (default 12, 6); leave None with ``binding_energy`` and ``young`` to solve them
    binding_energy : J, energy to extract a type-1 particle (``binding="surface"`` from a close-packed
        face, ``"bulk"`` from the interior); sets epsilon when young is not given
    rc : m, cutoff range of the (1, 1) pair: with fixed exponents it replaces eta_c; with solved
        exponents it is a third target (n and m then both free)
    density : kg/m^3 (kg/m^2 in 2D); type i gets ``density * Omega(a_ii)``, the volume per particle
        of an fcc (3D) or hexagonal (2D) packing at its zero-pressure spacing ``a_ii``, so a filled
        object weighs density x volume (``Material.masses``, kg)
    """
    try:
        r = np.atleast_1d(np.asarray(radii, dtype=float))
    except (TypeError, ValueError):
        r = np.array([np.nan])
    if r.ndim != 1 or not len(r) or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise InvalidInput("radii", radii, "one or more finite radii > 0 in metres")
    if np.any(np.diff(r) <= 0):
        raise InvalidInput("radii", tuple(r), "strictly increasing: type 1 is the skin (smallest), the last the kernel")
    if dimension not in (2, 3) or isinstance(dimension, bool):
        raise InvalidInput("dimension", dimension, "must be 2 or 3")
    density = as_float("density", density)
    if not (math.isfinite(density) and density > 0):
        raise InvalidInput("density", density, "kg/m^3 (kg/m^2 in 2D), > 0")
    if binding not in ("surface", "bulk"):
        raise InvalidInput("binding", binding, "surface or bulk")
    if modulus not in ("vrh", "100"):
        raise InvalidInput("modulus", modulus, "vrh or 100")
    young, binding_energy, rc = (None if v is None else as_float(name, v) for name, v in
                                 (("young", young), ("binding_energy", binding_energy), ("rc", rc)))
    for name, v in (("young", young), ("binding_energy", binding_energy), ("rc", rc)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InvalidInput(name, v, "must be a finite SI value > 0")
    if (n is None) != (m is None):
        raise InvalidInput("n, m", (n, m), "give both exponents or neither")
    eta_c = as_float("eta_c", eta_c)
    if not 0 < eta_c < 1:
        raise InvalidInput("eta_c", eta_c, "the cutoff tolerance F(rc)/F_min must lie in (0, 1)")
    if eta_c > MAX_ETA_C and (rc is None or n is None):  # refused before the exponent search (~1 s)
        _refuse_eta_c(eta_c, 12.0 if n is None else n, 6.0 if m is None else m)
    r0_11 = 2.0 * float(r[0])
    rc_red = None if rc is None else rc / r0_11
    if rc_red is not None and rc_red <= 1.0:
        raise InfeasibleTargets(f"cutoff range rc = {rc:.4g} m is not beyond r0 = {r0_11:.4g} m: raise rc above "
                                f"{r0_11:.4g} m (at least the force minimum)")
    if n is None:
        if young is not None and binding_energy is not None:
            ratio = binding_energy / (young * r0_11**dimension)
            n, m = _solve_exponents(ratio, eta_c, dimension, binding, rc_red)
            if rc_red is not None:  # eta_c was used with rc to fix n; keep it
                rc_red = None
        else:
            n, m = 12.0, 6.0
    elif young is not None and binding_energy is not None:
        raise InvalidInput("binding_energy", binding_energy, "with fixed n and m, young alone sets epsilon: "
                           "drop n/m to solve them from both targets, or drop one target")
    if rc_red is not None:  # fixed exponents, cutoff range given: it defines eta_c
        u = LJnm(1.0, 1.0, n, m)
        if rc_red <= u.r_fmin:
            raise InfeasibleTargets(f"cutoff range rc = {rc:.4g} m is inside the force minimum "
                                    f"{u.r_fmin * r0_11:.4g} m of LJ {n:g}-{m:g}: raise rc by "
                                    f"{(u.r_fmin * r0_11 - rc) * 1.01:.3g} m at least")
        eta_c = float(u.force(rc_red) / u.f_min)
    if eta_c > MAX_ETA_C * (1 + 1e-9):  # an rc made at MAX_ETA_C reads back 1e-10 above it
        _refuse_eta_c(eta_c, n, m)
    props = reduced_properties(n, m, eta_c, dimension, binding)
    if props["neighbours"] > MAX_NEIGHBOURS:
        base = reduced_properties(12.0, 6.0, DEFAULT_ETA_C, dimension)["neighbours"]
        raise InfeasibleTargets(f"eta_c = {eta_c:.3g} puts the cutoff at {props['rc']:.3g} r0: {props['neighbours']} "
                                f"neighbours per particle, ~{props['neighbours'] / base:.0f}x the cost of 12-6 at "
                                f"eta_c = {DEFAULT_ETA_C}; raise eta_c (at most {MAX_NEIGHBOURS} neighbours allowed)")
    e_red = props["young"] if modulus == "vrh" else props["young_100"]
    if young is not None:
        eps_11 = young * r0_11**dimension / e_red
    elif binding_energy is not None:
        eps_11 = binding_energy / props["binding"]
    else:
        raise InvalidInput("young", None, "give a Young modulus or a binding energy (or use default_material)")
    pairs = []
    for i in range(len(r)):
        for j in range(i, len(r)):
            r0 = float(r[i] + r[j])
            pairs.append((i + 1, j + 1, PairParams(eps_11 * (r0 / r0_11) ** dimension, r0, float(n), float(m),
                                                   props["rc"] * r0)))
    packing = lattice.default_packing(dimension)
    masses = tuple(float(density * lattice.volume_per_particle(packing, props["spacing"] * 2.0 * ri)) for ri in r)
    pairs = tuple(pairs)
    scales = Scales(length=r0_11, energy=eps_11, mass=masses[0], dimension=dimension)
    extras = dict(spacing_over_r0=props["spacing"], rc_over_r0=props["rc"], neighbours=props["neighbours"],
                  young_reduced=e_red, poisson=props["poisson"], binding_reduced=props["binding"],
                  modulus=modulus, packing=packing, shell_margin=props["shell_margin"])
    return Material(tuple(float(x) for x in r), masses, pairs, scales, time_step(pairs, masses), float(eta_c),
                    young if young is not None else e_red * eps_11 / r0_11**dimension, density, dimension,
                    binding_energy if binding_energy is not None else props["binding"] * eps_11, binding, extras)


def shell_safe_cutoff(material: Material, margin: float = SHELL_MARGIN) -> Material:
    """``material`` with its cutoff moved between its packing's neighbour shells if one is within
    ``margin`` of it (relative); else ``material`` itself.

    In a lattice (a lattice or crystal fill) every bond of a shell has one length: a strain of the
    shell's relative distance to ``rc`` moves a whole set of bonds across the cutoff at once, and
    with it the force jump ``eta_c F_min`` of each -- a compressed crystal block at the default
    cutoff (5th fcc shell 1.2 % outside it) lost its stiffness at 0.9 % strain.  The new cutoff
    is the geometric middle of the gap between the shells either side (the same relative margin
    to both); inside the perfect lattice it cuts the same bonds, so spacing, moduli and epsilon do
    not change, only ``eta_c`` (the force left at the new cutoff).

    Parameters
    ----------
    material : Material
        Derived by :func:`derive` (its ``extras`` hold the lattice facts), one (n, m).
    margin : float
        The least relative distance of a shell to the cutoff kept.

    Returns
    -------
    Material
    """
    if material.extras.get("shell_margin", 1.0) >= margin:
        return material
    p, a = material.pair(1, 1), material.extras["spacing_over_r0"]
    inside, outside = lattice.shell_gap(material.packing, a, p.rc / p.r0)
    from .elasticity import scale_epsilon  # elasticity builds on this module

    moved = derive(material.radii, young=material.young, rc=math.sqrt(inside * outside) * p.r0, n=p.n, m=p.m,
                   density=material.density, dimension=material.dimension, binding=material.binding,
                   modulus=material.extras.get("modulus", "vrh"))
    # a calibrated material's epsilon is not its target's: keep its own
    moved = scale_epsilon(moved, p.epsilon / moved.pair(1, 1).epsilon)
    return replace(moved, young=material.young, extras={**material.extras, **moved.extras})


def default_material(radii, dimension: int = 3) -> Material:
    """A soft solid: E = 3e5 Pa (soft tissue, 3e5 N/m in 2D), 1000 kg/m^3, LJ 12-6, eta_c = 0.02."""
    return derive(radii, young=3e5, eta_c=DEFAULT_ETA_C, n=12.0, m=6.0, density=1000.0, dimension=dimension)
