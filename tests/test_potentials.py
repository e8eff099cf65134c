"""Potentials: closed forms checked symbolically (sympy), sign convention, exact cutoff, edges."""

import math

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import minimize_scalar

from ljworkflow.errors import InvalidInput
from ljworkflow.potentials import LJnm, Morse, Murrell, PairwiseFriction, Spring, sigma_at_minimum

r, r0, eps, n, m, eta = sp.symbols("r r0 epsilon n m eta", positive=True)
PHI = eps / (n - m) * (m * (r0 / r) ** n - n * (r0 / r) ** m)
CASES = [(12.0, 6.0), (11.3, 5.7), (9.0, 3.0), (30.0, 2.5), (6.5, 6.0)]


@pytest.mark.parametrize("nv,mv", CASES)
def test_energy_force_dforce_match_sympy(nv, mv):
    sub = {eps: 1.7, r0: 0.9, n: nv, m: mv}
    p = LJnm(1.7, 0.9, nv, mv)
    F = -sp.diff(PHI, r)
    rs = np.linspace(0.7, 3.0, 7)
    for expr, fn in ((PHI, p.energy), (F, p.force), (sp.diff(F, r), p.dforce)):
        f = sp.lambdify(r, expr.subs(sub), "mpmath")
        exact = np.array([float(f(x)) for x in rs])
        assert np.allclose(fn(rs), exact, rtol=1e-11, atol=0)
    # sign convention: Phi(r0) = -eps, F > 0 (repulsive) inside r0, F < 0 outside
    assert p.energy(0.9) == pytest.approx(-1.7, rel=1e-14)
    assert p.force(0.8) > 0 > p.force(1.0)


def test_eq10_rfmin_and_corrected_eq16_symbolic():
    F = -sp.diff(PHI, r)
    # eq. 10: dF/dr = 0 at r0 ((n+1)/(m+1))^(1/(n-m))
    rf = r0 * ((n + 1) / (m + 1)) ** (1 / (n - m))
    val = sp.diff(F, r).subs(r, rf)
    for nv, mv in CASES:
        assert abs(float(val.subs({n: nv, m: mv, r0: 1.3, eps: 2.0}))) < 1e-9
        assert LJnm(2.0, 1.3, nv, mv).r_fmin == pytest.approx(float(rf.subs({n: nv, m: mv, r0: 1.3})), rel=1e-13)
    # stiffness k = Phi''(r0) = n m eps / r0^2 exactly; eq. 16 in D dimensions: E = k r0^(2-D)
    k = sp.simplify(sp.diff(PHI, r, 2).subs(r, r0))
    assert sp.simplify(k - n * m * eps / r0**2) == 0
    p = LJnm(2.0, 1.3, 11.3, 5.7)
    assert p.two_particle_modulus(3) == pytest.approx(11.3 * 5.7 * 2.0 / 1.3**3, rel=1e-14)
    assert p.two_particle_modulus(1) == pytest.approx(11.3 * 5.7 * 2.0 / 1.3, rel=1e-14)  # paper: r0 = 1


def test_corrected_eq11_is_the_leading_order_of_eq9():
    """rc from the attractive tail alone solves eq. 9 with F ~ -C (r0/r)^(m+1); printed eq. 11 does not."""
    C = n * m * eps / ((n - m) * r0)
    p_ = (m + 1) / (n + 1)
    rf = r0 * p_ ** (-1 / (n - m))
    Fmin = C * ((r0 / rf) ** (n + 1) - (r0 / rf) ** (m + 1))
    rc_closed = r0 * (p_ ** (p_ / (p_ - 1)) / (eta * (1 - p_))) ** (1 / (m + 1))
    tail = -C * (r0 / rc_closed) ** (m + 1)
    for nv, mv, ev in ((12, 6, 0.01), (11.3, 5.7, 0.05), (20, 3, 0.001)):
        s = {n: nv, m: mv, eta: ev, r0: 1.1, eps: 1.0}
        assert float((tail - eta * Fmin).subs(s)) == pytest.approx(0.0, abs=1e-12)
        pot = LJnm(1.0, 1.1, nv, mv)
        assert pot.cutoff_approx(ev) == pytest.approx(float(rc_closed.subs(s)), rel=1e-13)
        # printed eq. 11 (exponent 1/(n+1), factor p - 1 < 0) is not even real
        printed = (1 / (ev * ((mv + 1) / (nv + 1) - 1))) * ((mv + 1) / (nv + 1)) ** (((mv + 1) / (nv + 1)) / ((mv + 1) / (nv + 1) - 1))
        assert printed < 0


@pytest.mark.parametrize("nv,mv,ev", [(12, 6, 0.01), (12, 6, 0.1), (11.3, 5.7, 0.02), (40, 20, 0.001), (7, 6.9, 0.3)])
def test_exact_cutoff_solves_eq9_and_closed_form_error_is_small(nv, mv, ev):
    p = LJnm(1.0, 1.0, nv, mv)
    rc = p.cutoff(ev)
    assert rc > p.r_fmin
    assert p.force(rc) == pytest.approx(ev * p.f_min, rel=1e-12)
    # the neglected repulsion delta = (r0/rc)^(n-m) sets the closed form's error exactly:
    # rc_approx / rc = (1 - delta)^(-1/(m+1)) ~ 1 + delta/(m+1)
    delta = (1 / rc) ** (nv - mv)
    assert p.cutoff_approx(ev) / rc == pytest.approx((1 - delta) ** (-1 / (mv + 1)), rel=1e-11)


def test_other_potentials_minimum_force_minimum_and_cutoff():
    mo = Morse(D=2.0, r0=1.5, mu=3.0)
    assert mo.energy(1.5) == pytest.approx(-2.0)
    assert mo.r_fmin == pytest.approx(1.5 + math.log(2) / 3.0)
    assert mo.f_min == pytest.approx(-3.0 * 2.0 / 2)
    assert mo.force(mo.cutoff(0.01)) == pytest.approx(0.01 * mo.f_min, rel=1e-12)
    assert mo.stiffness == pytest.approx(2 * 3.0**2 * 2.0)
    mu = Murrell(D=1.0, r0=1.0, mu=4.0, a2=3.0, a3=0.5)
    h = 1e-6
    assert (mu.energy(1 + h) - mu.energy(1 - h)) / (2 * h) == pytest.approx(0.0, abs=1e-6)  # r0 is a minimum
    assert mu.force(1.2) == pytest.approx(-(mu.energy(1.2 + h) - mu.energy(1.2 - h)) / (2 * h), rel=1e-6)
    assert mu.dforce(1.3) == pytest.approx((mu.force(1.3 + h) - mu.force(1.3 - h)) / (2 * h), rel=1e-6)
    rc = mu.cutoff(0.02)
    assert mu.force(rc) == pytest.approx(0.02 * mu.f_min, rel=1e-10)
    with pytest.raises(InvalidInput, match="a1"):
        Murrell(D=1.0, r0=1.0, mu=4.0, a1=1.0)
    s = Spring.from_modulus(1e5, 0.01, dimension=3)  # corrected eq. 12: k = E r0^(D-2)
    assert s.k == pytest.approx(1e5 * 0.01) and s.bond_coeff() == (0.5 * s.k, 0.01)
    assert Spring.from_modulus(1e5, 0.01, dimension=1).k == pytest.approx(1e5 / 0.01)  # the paper's 1D form


def test_pairwise_friction_dissipates_normal_motion_only():
    fr = PairwiseFriction(k_d=2.5)
    rvec = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    v = np.array([[-3.0, 1.0, 0], [0, 0, 5.0]])
    f = fr.force(rvec, v)
    assert np.allclose(f, [[7.5, 0, 0], [0, 0, 0]])
    assert np.all(np.sum(f * v, axis=1) <= 0)
    assert fr.dpd_gamma(1.0, 2.0) == pytest.approx(2.5 * 4)


def test_edges_n_to_m_and_eta_limits():
    with pytest.raises(InvalidInput, match="n -> m"):
        LJnm(1.0, 1.0, 6.0 * (1 + 1e-8), 6.0)
    with pytest.raises(InvalidInput, match="n must exceed"):
        LJnm(1.0, 1.0, 6.0, 12.0)
    # close exponents: the well widens, rc runs away
    assert LJnm(1, 1, 6.01, 6).cutoff(0.01) > LJnm(1, 1, 12, 6).cutoff(0.01)
    p = LJnm(1.0, 1.0)
    for bad in (0.0, 1.0, 1.5, -0.1):
        with pytest.raises(InvalidInput, match="eta_c"):
            p.cutoff(bad)
    # eta_c -> 1: rc -> r_fmin; eta_c -> 0: rc ~ eta^(-1/(m+1))
    assert p.cutoff(1 - 1e-9) == pytest.approx(p.r_fmin, rel=1e-3)
    assert p.cutoff(1e-8) / p.cutoff(1e-7) == pytest.approx(10 ** (1 / 7), rel=1e-6)


def test_close_exponents_keep_accuracy_down_to_the_gap_limit():
    """n -> m: eq. 5 cancels; above MIN_EXPONENT_GAP double precision still gives ~1e-9 vs 50-digit mpmath."""
    import mpmath as mp

    from ljworkflow.potentials import MIN_EXPONENT_GAP

    mp.mp.dps = 50
    m_ = 6.0
    for gap in (1e-2, 1e-4, 10 * MIN_EXPONENT_GAP):
        n_ = m_ * (1 + gap)
        p = LJnm(1.0, 1.0, n_, m_)
        for x in (0.9, 1.3, 2.5):
            exact = mp.mpf(1) / (mp.mpf(n_) - m_) * (m_ * mp.mpf(1 / x) ** mp.mpf(n_) - mp.mpf(n_) * mp.mpf(1 / x) ** m_)
            fexact = mp.mpf(n_) * m_ / (mp.mpf(n_) - m_) * (mp.mpf(1 / x) ** (n_ + 1) - mp.mpf(1 / x) ** (m_ + 1))
            assert float(p.energy(x)) == pytest.approx(float(exact), rel=1e-8, abs=1e-12)
            assert float(p.force(x)) == pytest.approx(float(fexact), rel=1e-8, abs=1e-12)


@pytest.mark.parametrize("style, energy", [
    ("lj126", lambda r: 4 * (r**-12 - r**-6)),                 # pair lj/cut and fix wall/region lj126, sigma = 1
    ("lj93", lambda r: 2 / 15 * r**-9 - r**-3),                 # fix wall/region lj93
])
def test_sigma_at_minimum_puts_the_minimum_there(style, energy):
    r_min = minimize_scalar(energy, bounds=(0.5, 2.0), method="bounded", options={"xatol": 1e-12}).x
    assert sigma_at_minimum(r_min, style) == pytest.approx(1.0, rel=1e-8)
    assert sigma_at_minimum(3.0, style) * r_min == pytest.approx(3.0, rel=1e-8)
