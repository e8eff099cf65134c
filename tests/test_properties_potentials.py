"""Properties of the pair potentials (paper §2.2, §3.3) for any valid parameters (hypothesis).

The n-m form for every n > m > 0: its minimum is at r0 with value -eps, its force is -dE/dr and
its dforce dF/dr (against central differences), its stiffness is Phi''(r0) = n m eps / r0^2, the
closed-form r_fmin (eq. 10) is where dF/dr vanishes, the exact cutoff solves eq. 9 and the pair's
eta_c read back from that rc is the eta_c asked for.  Morse and Murrell share the minimum, force
and cutoff properties.  Invalid parameters raise InvalidInput naming the field.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ljworkflow.errors import InvalidInput
from ljworkflow.potentials import LJnm, Morse, Murrell, _Pair
from ljworkflow.targets import PairParams
from properties import examples

#: Exponents spanning the paper's range and beyond: m from 0.5 to 40, n - m from 1e-3 m to 10 m.
M = st.floats(0.5, 40.0)
GAP = st.floats(1e-3, 10.0)
EPS = st.floats(1e-25, 1e5)   # J (SI) or reduced: any scale
R0 = st.floats(1e-10, 10.0)   # m or reduced
ETA = st.floats(1e-4, 0.9)


@st.composite
def ljnm(draw):
    m = draw(M)
    return LJnm(draw(EPS), draw(R0), m * (1 + draw(GAP)), m)


@st.composite
def morse(draw):
    r0 = draw(R0)
    return Morse(draw(EPS), r0, draw(st.floats(0.5, 20.0)) / r0)


@st.composite
def murrell(draw):
    r0 = draw(R0)
    mu = draw(st.floats(1.0, 20.0)) / r0
    return Murrell(draw(EPS), r0, mu, a2=draw(st.floats(0.0, 0.45)) * mu**2)  # a2 < mu^2/2: a minimum


def _fd(f, r, h):
    """Central difference of f at r, step h (4th order, Richardson)."""
    return (8 * (f(r + h) - f(r - h)) - (f(r + 2 * h) - f(r - 2 * h))) / (12 * h)


@examples(60)
@given(ljnm())
def test_ljnm_minimum_is_at_r0_with_value_minus_eps(p):
    # the formula loses ~ -log10((n - m)/m) digits to the 1/(n - m) prefactor
    digits = 15 + math.log10((p.n - p.m) / p.m)
    tol = 10 ** -(digits - 2)
    assert p.energy(p.r0) == pytest.approx(-p.epsilon, rel=tol)
    assert p.depth == pytest.approx(p.epsilon, rel=tol)
    assert float(p.force(p.r0)) == pytest.approx(0.0, abs=tol * p.n * p.m * p.epsilon / p.r0)
    # a minimum: higher on both sides, force repulsive inside and attractive outside
    for s in (1e-3, 1e-2, 0.1):
        assert p.energy(p.r0 * (1 - s)) > -p.epsilon
        assert p.energy(p.r0 * (1 + s)) > -p.epsilon
        assert p.force(p.r0 * (1 - s)) > 0 > p.force(p.r0 * (1 + s))
    # zero at infinity: the attractive tail -eps n/(n-m) (r0/r)^m, the repulsion a fraction
    # (m/n) (r0/r)^(n-m) of it
    x = 1e-3
    tail = -p.epsilon * p.n / (p.n - p.m) * x**p.m
    assert p.energy(p.r0 / x) == pytest.approx(tail, rel=p.m / p.n * x ** (p.n - p.m) + 1e-9, abs=1e-300)


def _pots():
    return st.one_of(ljnm(), morse(), murrell())


@examples(60)
@given(_pots(), st.floats(0.85, 4.0))
def test_force_is_minus_de_dr_and_dforce_is_df_dr(p, x):
    """Against 4th-order central differences (step 1e-4 r: truncation and round-off ~1e-9)."""
    r, h = x * p.r0, 1e-4 * x * p.r0
    scale_f = abs(p.f_min) + abs(float(p.force(r)))
    assert float(p.force(r)) == pytest.approx(-_fd(p.energy, r, h), abs=1e-7 * scale_f)
    scale_k = p.stiffness + abs(float(p.dforce(r)))
    assert float(p.dforce(r)) == pytest.approx(_fd(p.force, r, h), abs=1e-7 * scale_k)


@examples(60)
@given(_pots())
def test_stiffness_is_the_curvature_at_the_minimum(p):
    h = 1e-3 * p.r0 / (p.n if isinstance(p, LJnm) else p.mu * p.r0)  # truncation ~ (h n / r0)^2 / 12
    curvature = (p.energy(p.r0 + h) - 2 * p.energy(p.r0) + p.energy(p.r0 - h)) / h**2
    assert p.stiffness == pytest.approx(-float(p.dforce(p.r0)), rel=1e-9)
    assert p.stiffness == pytest.approx(float(curvature), rel=1e-5)
    if isinstance(p, LJnm):
        assert p.stiffness == pytest.approx(p.n * p.m * p.epsilon / p.r0**2, rel=1e-12)
        assert p.two_particle_modulus(3) == pytest.approx(p.stiffness / p.r0, rel=1e-12)


@examples(60)
@given(ljnm())
def test_eq10_closed_form_r_fmin_is_where_dforce_vanishes(p):
    assert p.r_fmin > p.r0
    assert p.r_fmin == pytest.approx(_Pair.r_fmin.fget(p), rel=1e-10)  # the generic root of dF/dr
    assert p.f_min < 0
    assert p.f_min <= float(p.force(p.r_fmin * (1 + 1e-3)))
    assert p.f_min <= float(p.force(p.r_fmin * (1 - 1e-3)))


@examples(60)
@given(_pots(), ETA)
def test_cutoff_solves_eq9_and_eta_c_is_its_inverse(p, eta):
    rc = p.cutoff(eta)
    assert rc > p.r_fmin
    assert float(p.force(rc)) == pytest.approx(eta * p.f_min, rel=1e-10)
    if isinstance(p, LJnm):
        # the inverse relation: the pair cut at rc has F(rc)/F_min = eta_c
        assert PairParams(p.epsilon, p.r0, p.n, p.m, rc).eta_c == pytest.approx(eta, rel=1e-10)
        # the closed form (corrected eq. 11) is the leading order: its error is (r0/rc)^(n-m) / (m+1) at most
        delta = (p.r0 / rc) ** (p.n - p.m)
        if delta < 0.5:
            assert p.cutoff_approx(eta) / rc == pytest.approx((1 - delta) ** (-1 / (p.m + 1)), rel=1e-9)
    # a looser tolerance cuts closer
    assert p.cutoff(min(0.99, 1.5 * eta)) < rc


@examples(40)
@given(ljnm(), st.floats(1e-6, 1e6), st.floats(1e-6, 1e6), st.floats(0.9, 3.0))
def test_scaled_potential_is_the_same_function_in_new_units(p, length, energy, x):
    q = p.scaled(length, energy)
    # x^(n+1) - x^(m+1) cancels to a fraction (n - m) |ln x| of its terms: that many digits lost
    rel = 1e-12 + 1e-14 / ((p.n - p.m) * abs(math.log(x)) + 1e-300)
    assert q.energy(x * q.r0) == pytest.approx(p.energy(x * p.r0) / energy, rel=rel, abs=1e-300)
    assert q.force(x * q.r0) == pytest.approx(p.force(x * p.r0) * length / energy, rel=rel, abs=1e-300)


BAD = [0.0, -1.0, -math.inf, math.inf, math.nan]


@pytest.mark.parametrize("field", ["epsilon", "r0", "n", "m"])
@pytest.mark.parametrize("value", BAD)
def test_invalid_ljnm_parameter_is_named(field, value):
    kw = dict(epsilon=1.0, r0=1.0, n=12.0, m=6.0)
    kw[field] = value
    with pytest.raises(InvalidInput) as e:
        LJnm(**kw)
    assert field in e.value.field


@examples(40)
@given(st.floats(0.1, 40.0), st.floats(0.0, 1.0))
def test_n_not_above_m_is_refused(m, shrink):
    with pytest.raises(InvalidInput) as e:
        LJnm(1.0, 1.0, m * (1 - 0.99 * shrink), m)
    assert e.value.field == "n, m"


@pytest.mark.parametrize("value", ["twelve", None, (1, 2), "nan"])
def test_non_numbers_are_invalid_input_not_a_type_error(value):
    for field in ("epsilon", "r0", "n", "m"):
        kw = dict(epsilon=1.0, r0=1.0, n=12.0, m=6.0)
        kw[field] = value
        with pytest.raises(InvalidInput) as e:
            LJnm(**kw)
        assert e.value.field.startswith(field)
    with pytest.raises(InvalidInput) as e:
        Morse(1.0, 1.0, value)
    assert e.value.field == "mu"


@pytest.mark.parametrize("eta", [0.0, 1.0, -0.1, 1.5, math.nan, math.inf, "abc", None])
def test_invalid_eta_c_is_named(eta):
    p = LJnm(1.0, 1.0)
    for f in (p.cutoff, p.cutoff_approx):
        with pytest.raises(InvalidInput) as e:
            f(eta)
        assert e.value.field == "eta_c"


def test_arrays_keep_their_shape():
    p = LJnm(1.0, 1.0, 11.3, 5.7)
    r = np.linspace(0.9, 2.0, 12).reshape(3, 4)
    for f in (p.energy, p.force, p.dforce):
        assert f(r).shape == (3, 4)


@pytest.mark.parametrize("a2", [0.5, 0.6, 2.0])
def test_murrell_without_a_minimum_at_r0_is_refused(a2):
    """Found by the stiffness property: a2 = mu^2/2 gave Phi''(r0) = 0 (r0 an inflection point,
    stiffness 0, dt infinite); a2 > mu^2/2 a maximum."""
    with pytest.raises(InvalidInput) as e:
        Murrell(D=1.0, r0=1.0, mu=1.0, a2=a2)
    assert e.value.field == "Murrell.a2" and "mu^2/2" in str(e.value)
