"""Interaction potentials of the paper (§2.2) as immutable value objects.

Sign convention, used everywhere in ljworkflow
    * energy ``Phi(r)``: zero at infinity, minimum ``Phi(r0) = -D`` with the binding
      energy ``D > 0`` (the paper's eq. 5 writes ``+epsilon`` at the minimum; we flip it so
      that a bound pair has negative energy, as LAMMPS does);
    * force ``F(r) = -dPhi/dr`` along the line of centres: positive = repulsive;
    * ``dforce(r) = dF/dr``; the pair stiffness at the minimum is ``k = -F'(r0) = Phi''(r0)``.

Every method takes ``r : float or (n,) float`` and returns the same shape.  Units are
whatever the parameters are in (SI in user code, reduced in tables).

Derived quantities (paper §3.3): ``r_fmin`` where the attraction is strongest (eq. 10),
``f_min = F(r_fmin) < 0``, and the cutoff ``rc`` solving ``F(rc) = eta_c * f_min`` (eq. 9),
found exactly by bracketed root finding for every potential.  :meth:`LJnm.cutoff_approx`
is the leading-order closed form (corrected eq. 11, see docs/paper-notes.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .checks import as_float, finite, positive
from .errors import InvalidInput

#: Smallest relative exponent gap (n - m) / m accepted: below it eq. 5's 1/(n - m) prefactor
#: cancels catastrophically in double precision (the potential tends to a finite limit, but
#: the formula loses ~ -log10(gap) digits).
MIN_EXPONENT_GAP = 1e-6




def _eta(eta_c: float) -> float:
    eta_c = as_float("eta_c", eta_c)
    if not (0.0 < eta_c < 1.0):
        raise InvalidInput("eta_c", eta_c, "the cutoff tolerance F(rc)/F_min must lie in (0, 1): "
                           "eta_c -> 1 puts rc on the force minimum, eta_c -> 0 moves it to infinity")
    return eta_c


class _Pair:
    """Shared derived quantities; subclasses define energy, force, dforce, r0 and depth."""

    r0: float

    @property
    def depth(self) -> float:
        """Binding energy D of the pair (J or reduced): ``Phi(r0) = -D``."""
        return -float(self.energy(self.r0))

    @property
    def stiffness(self) -> float:
        """Pair spring constant at the minimum, ``k = -F'(r0) = Phi''(r0)``."""
        return -float(self.dforce(self.r0))

    @property
    def r_fmin(self) -> float:
        """Distance of the most attractive force (dF/dr = 0 beyond r0), eq. 10."""
        r0 = self.r0
        hi = 1.5 * r0
        while self.dforce(hi) < 0:
            hi = r0 + 2 * (hi - r0)
            if hi > 1e6 * r0:
                raise InvalidInput("potential", self, "has no force minimum beyond r0 (not a bound pair)")
        return brentq(self.dforce, r0 * (1 + 1e-12), hi, xtol=1e-15 * r0, rtol=1e-15, maxiter=500)

    @property
    def f_min(self) -> float:
        """Most attractive force F(r_fmin) < 0."""
        return float(self.force(self.r_fmin))

    def cutoff(self, eta_c: float) -> float:
        """Exact cutoff: the root ``rc > r_fmin`` of ``F(rc) = eta_c * F_min`` (eq. 9)."""
        eta_c = _eta(eta_c)
        rf, fmin = self.r_fmin, self.f_min
        g = lambda r: float(self.force(r)) - eta_c * fmin  # noqa: E731 - <0 at rf, -> -eta*fmin > 0 at infinity
        hi = 2.0 * rf
        while g(hi) < 0:
            hi *= 2.0
            if hi > 1e12 * rf:
                raise InvalidInput("eta_c", eta_c, "no finite cutoff reaches this tolerance")
        return brentq(g, rf, hi, xtol=1e-15 * rf, rtol=1e-15, maxiter=500)


#: where the energy of each LAMMPS wall (``fix wall/region``) or pair form has its minimum, the
#: resting contact, in units of its sigma: lj126 ``2^(1/6)``; lj93 ``(2/5)^(1/6)`` (d/dr of
#: ``2/15 (s/r)^9 - (s/r)^3`` vanishes there); lj1043, colloid and harmonic: taken at sigma
RMIN_OVER_SIGMA = {"lj93": (2 / 5) ** (1 / 6), "lj126": 2 ** (1 / 6), "lj1043": 1.0, "colloid": 1.0, "harmonic": 1.0}


def sigma_at_minimum(r_min: float, style: str = "lj126") -> float:
    """sigma of a ``style`` wall or pair whose minimum (the contact) lies at ``r_min``, same units."""
    if style not in RMIN_OVER_SIGMA:
        raise InvalidInput("style", style, f"one of {', '.join(RMIN_OVER_SIGMA)}")
    return r_min / RMIN_OVER_SIGMA[style]


@dataclass(frozen=True)
class LJnm(_Pair):
    """Generalized Lennard-Jones n-m (eq. 5-6), any real ``n > m > 0``.

    ``Phi(r) = eps/(n-m) * (m (r0/r)^n - n (r0/r)^m)``, ``Phi(r0) = -eps``;
    ``F(r) = n m eps / ((n-m) r0) * ((r0/r)^(n+1) - (r0/r)^(m+1))``.
    ``epsilon`` is the binding energy of the pair, ``r0`` the equilibrium distance.
    """

    epsilon: float
    r0: float
    n: float = 12.0
    m: float = 6.0

    def __post_init__(self):
        eps, r0 = positive("epsilon", self.epsilon), positive("r0", self.r0)
        n, m = positive("n", self.n), positive("m", self.m)
        if not n > m:
            raise InvalidInput("n, m", (n, m), "the repulsive exponent n must exceed the attractive m")
        if (n - m) / m < MIN_EXPONENT_GAP:
            raise InvalidInput("n, m", (n, m), f"n -> m: (n - m)/m = {(n - m) / m:.1e} < {MIN_EXPONENT_GAP:g}; "
                               "the well flattens and eq. 5 cancels catastrophically; widen the gap")
        for k, v in (("epsilon", eps), ("r0", r0), ("n", n), ("m", m)):
            object.__setattr__(self, k, v)

    def energy(self, r):
        x = self.r0 / np.asarray(r, dtype=float)
        n, m = self.n, self.m
        return self.epsilon / (n - m) * (m * x**n - n * x**m)

    def force(self, r):
        x = self.r0 / np.asarray(r, dtype=float)
        n, m = self.n, self.m
        return n * m * self.epsilon / ((n - m) * self.r0) * (x ** (n + 1) - x ** (m + 1))

    def dforce(self, r):
        x = self.r0 / np.asarray(r, dtype=float)
        n, m = self.n, self.m
        return n * m * self.epsilon / ((n - m) * self.r0**2) * ((m + 1) * x ** (m + 2) - (n + 1) * x ** (n + 2))

    # closed forms --------------------------------------------------------------------
    @property
    def p(self) -> float:
        """The paper's ``p = (m+1)/(n+1)`` (< 1)."""
        return (self.m + 1) / (self.n + 1)

    @property
    def r_fmin(self) -> float:
        """Eq. 10: ``r_fmin = r0 ((n+1)/(m+1))^(1/(n-m))``."""
        return self.r0 * self.p ** (-1.0 / (self.n - self.m))

    @property
    def stiffness(self) -> float:
        """``k = Phi''(r0) = n m eps / r0^2``."""
        return self.n * self.m * self.epsilon / self.r0**2

    def cutoff_approx(self, eta_c: float) -> float:
        """Leading-order closed form of eq. 9 (corrected eq. 11).

        Beyond ``r_fmin`` the attractive term dominates, ``F ~ -C (r0/r)^(m+1)``, so
        ``rc = r0 [ p^(p/(p-1)) / (eta_c (1-p)) ]^(1/(m+1))``: exponent ``1/(m+1)`` (not
        ``1/(n+1)``) and ``1 - p > 0`` (not ``p - 1 < 0``).  Relative error ~ ``(r0/rc)^(n-m) / (m+1)``.
        """
        eta_c, p = _eta(eta_c), self.p
        return self.r0 * (p ** (p / (p - 1.0)) / (eta_c * (1.0 - p))) ** (1.0 / (self.m + 1.0))

    def two_particle_modulus(self, dimension: int = 3) -> float:
        """Corrected eq. 16: ``E_LJ = k r0^(2-D) = n m eps / r0^D`` (the paper's ``n m eps`` is r0 = 1).

        A two-particle estimate only; the bulk modulus of a packing is in :mod:`ljworkflow.lattice`.
        """
        if dimension not in (1, 2, 3):
            raise InvalidInput("dimension", dimension, "1, 2 or 3")
        return self.stiffness * self.r0 ** (2 - int(dimension))

    def scaled(self, length: float = 1.0, energy: float = 1.0) -> "LJnm":
        """The same potential in units where one length is ``length`` and one energy ``energy``."""
        length, energy = positive("length", length), positive("energy", energy)
        return LJnm(self.epsilon / energy, self.r0 / length, self.n, self.m)

    @property
    def is_12_6(self) -> bool:
        return self.n == 12.0 and self.m == 6.0


@dataclass(frozen=True)
class Morse(_Pair):
    """Morse (eq. 4): ``Phi = D (exp(-2 mu (r-r0)) - 2 exp(-mu (r-r0)))``, ``mu`` in 1/length."""

    D: float
    r0: float
    mu: float

    def __post_init__(self):
        for k in ("D", "r0", "mu"):
            object.__setattr__(self, k, positive(k, getattr(self, k)))

    def energy(self, r):
        e = np.exp(-self.mu * (np.asarray(r, dtype=float) - self.r0))
        return self.D * (e * e - 2 * e)

    def force(self, r):
        e = np.exp(-self.mu * (np.asarray(r, dtype=float) - self.r0))
        return 2 * self.mu * self.D * (e * e - e)

    def dforce(self, r):
        e = np.exp(-self.mu * (np.asarray(r, dtype=float) - self.r0))
        return 2 * self.mu**2 * self.D * (e - 2 * e * e)

    @property
    def r_fmin(self) -> float:
        return self.r0 + math.log(2.0) / self.mu

    def scaled(self, length: float = 1.0, energy: float = 1.0) -> "Morse":
        length, energy = positive("length", length), positive("energy", energy)
        return Morse(self.D / energy, self.r0 / length, self.mu * length)


@dataclass(frozen=True)
class Murrell(_Pair):
    """Murrell (eq. 7): ``Phi = -D (1 + a1 s + a2 s^2 + a3 s^3) exp(-mu s)``, ``s = r - r0``.

    ``r0`` is a minimum only if ``a1 = mu`` (``Phi'(r0) = D (mu - a1)``; the default does
    that) and ``a2 < mu^2 / 2`` (then ``Phi''(r0) = D (mu^2 - 2 a2) > 0``).  Other coefficients may give several extrema (the paper's "unstable equilibrium
    states"): :attr:`r_fmin` is then the first force minimum beyond the energy minimum.
    """

    D: float
    r0: float
    mu: float
    a1: float | None = None
    a2: float = 0.0
    a3: float = 0.0

    def __post_init__(self):
        for k in ("D", "r0", "mu"):
            object.__setattr__(self, k, positive(k, getattr(self, k)))
        object.__setattr__(self, "a1", self.mu if self.a1 is None else as_float("Murrell.a1", self.a1))
        for k in ("a2", "a3"):
            object.__setattr__(self, k, finite(f"Murrell.{k}", getattr(self, k)))
        if not math.isclose(self.a1, self.mu, rel_tol=1e-12):
            raise InvalidInput("Murrell.a1", self.a1, f"must equal mu = {self.mu} so that r0 is the energy minimum")
        if not self.a2 < self.mu**2 / 2:  # found by tests/test_properties_potentials.py
            raise InvalidInput("Murrell.a2", self.a2, f"must be below mu^2/2 = {self.mu**2 / 2:.6g}: the curvature "
                               "Phi''(r0) = D (mu^2 - 2 a2) must be > 0 for r0 to be the energy minimum")

    def _parts(self, r):
        s = np.asarray(r, dtype=float) - self.r0
        poly = 1 + s * (self.a1 + s * (self.a2 + s * self.a3))
        dpoly = self.a1 + s * (2 * self.a2 + 3 * self.a3 * s)
        d2poly = 2 * self.a2 + 6 * self.a3 * s
        return poly, dpoly, d2poly, np.exp(-self.mu * s)

    def energy(self, r):
        poly, _, _, e = self._parts(r)
        return -self.D * poly * e

    def force(self, r):
        poly, dpoly, _, e = self._parts(r)
        return self.D * (dpoly - self.mu * poly) * e

    def dforce(self, r):
        poly, dpoly, d2poly, e = self._parts(r)
        return self.D * (d2poly - 2 * self.mu * dpoly + self.mu**2 * poly) * e

    @property
    def r_fmin(self) -> float:
        # first sign change of dF/dr on a fine grid beyond r0, then refine
        r = self.r0 * (1 + np.linspace(1e-9, 20.0 / (self.mu * self.r0), 20001))
        d = self.dforce(r)
        idx = np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0))
        if not len(idx):
            raise InvalidInput("Murrell", self, "has no force minimum beyond r0")
        i = int(idx[0])
        return brentq(self.dforce, r[i], r[i + 1], xtol=1e-15 * self.r0)

    def scaled(self, length: float = 1.0, energy: float = 1.0) -> "Murrell":
        length, energy = positive("length", length), positive("energy", energy)
        return Murrell(self.D / energy, self.r0 / length, self.mu * length, self.a1 * length,
                       self.a2 * length**2, self.a3 * length**3)


@dataclass(frozen=True)
class Spring:
    """Spring (eq. 3): ``F = -k (r - r0)``, ``Phi = k/2 (r - r0)^2`` (no binding energy, D = 0).

    Used through LAMMPS bonds: ``bond_style harmonic`` with ``K = k/2`` (:meth:`bond_coeff`),
    since LAMMPS writes ``E = K (r - r0)^2``.  Corrected eq. 12 for a bar of length ``r0``
    and cross-section ``r0^(D-1)``: ``k = E r0^(D-2)`` (the paper's ``k = E/r0`` is 1D).
    """

    k: float
    r0: float

    def __post_init__(self):
        for name in ("k", "r0"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))

    def energy(self, r):
        return 0.5 * self.k * (np.asarray(r, dtype=float) - self.r0) ** 2

    def force(self, r):
        return -self.k * (np.asarray(r, dtype=float) - self.r0)

    def dforce(self, r):
        return np.full_like(np.asarray(r, dtype=float), -self.k)

    @property
    def stiffness(self) -> float:
        return self.k

    def bond_coeff(self) -> tuple[float, float]:
        """(K, r0) for ``bond_style harmonic``."""
        return 0.5 * self.k, self.r0

    @classmethod
    def from_modulus(cls, young: float, r0: float, dimension: int = 3) -> "Spring":
        """Corrected eq. 12: ``k = E r0^(D-2)``."""
        return cls(positive("young", young) * r0 ** (int(dimension) - 2), r0)


@dataclass(frozen=True)
class PairwiseFriction:
    """Pairwise friction (eq. 8): ``f_d = -k_d (v . r_hat) r_hat`` on the first particle.

    ``k_d`` in kg/s; ``r = x_i - x_j`` and ``v = v_i - v_j``.  Dissipates only the normal
    relative motion (Galilean and rotation invariant, conserves momentum).  In LAMMPS it is
    ``pair_style dpd/tstat`` at zero temperature, whose weight ``(1 - r/rc)^2`` is matched at
    contact by :meth:`dpd_gamma`.
    """

    k_d: float

    def __post_init__(self):
        object.__setattr__(self, "k_d", positive("k_d", self.k_d))

    def force(self, rvec, vvec):
        """rvec, vvec : (n, 3) float -> (n, 3) float friction force on particle i."""
        rvec, vvec = np.asarray(rvec, dtype=float), np.asarray(vvec, dtype=float)
        rhat = rvec / np.linalg.norm(rvec, axis=-1, keepdims=True)
        return -self.k_d * np.sum(vvec * rhat, axis=-1, keepdims=True) * rhat

    def dpd_gamma(self, r0: float, rc: float) -> float:
        """``gamma`` of ``pair_style dpd/tstat`` that gives ``k_d`` at distance ``r0 < rc``."""
        if not 0 < r0 < rc:
            raise InvalidInput("r0, rc", (r0, rc), "friction contact distance must be inside the cutoff")
        return self.k_d / (1.0 - r0 / rc) ** 2

    @staticmethod
    def critical(stiffness: float, reduced_mass: float) -> float:
        """``k_d`` of a critically damped pair: ``2 sqrt(k mu)``."""
        return 2.0 * math.sqrt(stiffness * reduced_mass)

