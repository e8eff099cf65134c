"""Properties of the target inversion (paper §3): targets.derive for any valid targets (hypothesis).

Round trips to 1e-10 relative over the valid ranges: Young modulus -> epsilon -> Young modulus,
Young modulus -> binding energy -> epsilon, cutoff range -> eta_c -> cutoff range, and the solved
exponents (both targets) reproduce both.  Every type pair has the same eta_c and rc / r0 and
eps_ij = eps_11 (r0_ij / r0_11)^D; masses are density x volume per particle.  Invalid inputs
(zero, negative, NaN, inf, non-numbers, n <= m) raise InvalidInput naming the field.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from ljworkflow import lattice
from ljworkflow.errors import InfeasibleTargets, InvalidInput
from ljworkflow.targets import MAX_ETA_C, derive, reduced_properties
from properties import examples

RADIUS = st.floats(1e-9, 1.0)        # m
YOUNG = st.floats(1e-2, 1e12)        # Pa (N/m in 2D)
DENSITY = st.floats(1e-3, 1e5)
ETA = st.floats(5e-3, MAX_ETA_C)
DIM = st.sampled_from([2, 3])


@st.composite
def exponents(draw):
    """n > m > 0 of solids: m from 4 (softer tails reach tens of spacings, or the lattice collapses:
    InfeasibleTargets, see :func:`_derive`) to 24."""
    m = draw(st.floats(4.0, 24.0))
    return m * (1 + draw(st.floats(0.2, 2.0))), m


def _derive(*args, **kw):
    """derive, or an InfeasibleTargets saying what to move: then the example is not a valid target set."""
    try:
        return derive(*args, **kw)
    except InfeasibleTargets as e:
        assert "raise" in str(e) or "lower" in str(e), str(e)
        assume(False)


@st.composite
def radii(draw):
    r1 = draw(RADIUS)
    ratios = draw(st.lists(st.floats(1.05, 3.0), max_size=2))
    return list(r1 * np.cumprod([1.0, *ratios]))


def _eps(mat):
    return mat.pair(1, 1).epsilon


@examples(25)
@given(radii(), YOUNG, exponents(), ETA, DIM, DENSITY)
def test_young_epsilon_binding_round_trips(r, young, nm, eta, dim, density):
    n, m = nm
    a = _derive(r, young=young, n=n, m=m, eta_c=eta, dimension=dim, density=density)
    assert a.young == pytest.approx(young, rel=1e-10)
    r0 = 2 * r[0]
    assert _eps(a) == pytest.approx(young * r0**dim / a.extras["young_reduced"], rel=1e-10)
    # the binding energy it implies gives back the same epsilon and Young modulus
    b = derive(r, binding_energy=a.binding_energy, n=n, m=m, eta_c=eta, dimension=dim, density=density)
    assert _eps(b) == pytest.approx(_eps(a), rel=1e-10)
    assert b.young == pytest.approx(young, rel=1e-10)
    assert b.binding_energy == pytest.approx(a.binding_energy, rel=1e-10)
    # one material: every pair has the same eta_c and rc / r0, and eps_ij = eps_11 (r0_ij / r0_11)^D
    for i, j, p in a.pairs:
        assert p.eta_c == pytest.approx(eta, rel=1e-9)
        assert p.rc / p.r0 == pytest.approx(a.pair(1, 1).rc / r0, rel=1e-12)
        assert p.r0 == pytest.approx(r[i - 1] + r[j - 1], rel=1e-15)
        assert p.epsilon == pytest.approx(_eps(a) * (p.r0 / r0) ** dim, rel=1e-12)
    # masses: density x the volume per particle of the packing at each type's own spacing
    for ri, mass in zip(r, a.masses):
        omega = lattice.volume_per_particle(a.packing, a.extras["spacing_over_r0"] * 2 * ri)
        assert mass == pytest.approx(density * omega, rel=1e-12)
    assert a.dt > 0 and math.isfinite(a.dt)


@examples(20)
@given(RADIUS, YOUNG, exponents(), ETA)
def test_cutoff_range_and_eta_c_are_inverse(r, young, nm, eta):
    n, m = nm
    a = _derive([r], young=young, n=n, m=m, eta_c=eta)
    rc = a.pair(1, 1).rc
    b = derive([r], young=young, n=n, m=m, rc=rc)
    assert b.eta_c == pytest.approx(eta, rel=1e-9)
    assert b.pair(1, 1).rc == pytest.approx(rc, rel=1e-10)
    assert _eps(b) == pytest.approx(_eps(a), rel=1e-9)


@examples(4)
@given(RADIUS, YOUNG, st.floats(0.05, 1.0))
def test_solved_exponents_reproduce_both_targets(r, young, frac):
    """Binding energy and Young modulus with free exponents (n = 2m): both reached (1e-8)."""
    lo, hi = 0.002, 0.11  # D / (E r0^3) reachable with n = 2m at the default eta_c
    ratio = lo * (hi / lo) ** frac
    binding = ratio * young * (2 * r) ** 3
    a = derive([r], young=young, binding_energy=binding)
    p = a.pair(1, 1)
    assert p.n == pytest.approx(2 * p.m, rel=1e-12)
    props = reduced_properties(p.n, p.m, a.eta_c)
    assert props["young"] * p.epsilon / p.r0**3 == pytest.approx(young, rel=1e-8)
    assert props["binding"] * p.epsilon == pytest.approx(binding, rel=1e-8)


BAD = [0.0, -1.0, math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("value", BAD + ["abc", None])
@pytest.mark.parametrize("field", ["radii", "young", "binding_energy", "rc", "density", "eta_c", "n", "m"])
def test_invalid_target_is_named(field, value):
    kw = dict(young=1e5)
    if field == "radii":
        r = [value]
    else:
        r = [1e-3]
        if field in ("n", "m"):
            kw.update(n=12.0, m=6.0)
        if value is None and field in ("young", "binding_energy", "rc", "n", "m"):
            pytest.skip("None means 'not given' here")
        kw[field] = value
        if field == "binding_energy":
            kw.pop("young")
    with pytest.raises(InvalidInput) as e:
        derive(r, **kw)
    assert field in e.value.field, str(e.value)


@examples(30)
@given(st.floats(0.5, 30.0), st.floats(0.0, 1.0))
def test_n_not_above_m_is_named(m, shrink):
    with pytest.raises(InvalidInput) as e:
        derive([1e-3], young=1e5, n=m * (1 - 0.99 * shrink), m=m)
    assert e.value.field == "n, m"


@pytest.mark.parametrize("kw, field", [
    (dict(dimension=1), "dimension"), (dict(dimension="3"), "dimension"),
    (dict(binding="edge"), "binding"), (dict(modulus="bulk"), "modulus"),
    (dict(n=12.0), "n, m"),
])
def test_invalid_choice_is_named(kw, field):
    with pytest.raises(InvalidInput) as e:
        derive([1e-3], young=1e5, **kw)
    assert e.value.field == field


@pytest.mark.parametrize("r", [[2e-3, 1e-3], [1e-3, 1e-3], [[1e-3]], []])
def test_radii_must_be_a_strictly_increasing_list(r):
    with pytest.raises(InvalidInput) as e:
        derive(r, young=1e5)
    assert e.value.field == "radii"


@pytest.mark.parametrize("eta", [0.6, 0.9, 0.999])
def test_eta_c_above_the_limit_is_refused_before_any_search(eta):
    """Both targets with free exponents search 48 exponent pairs (~1 s); a refused eta_c must not wait for it."""
    with pytest.raises(InfeasibleTargets, match="lower eta_c"):
        derive([1e-3], young=1e5, binding_energy=1e-12, eta_c=eta)  # a ratio out of reach, too


def test_a_cutoff_made_at_the_eta_c_limit_reads_back_within_it():
    """Found by the rc <-> eta_c round trip: rc made at eta_c = MAX_ETA_C read back as
    0.5000000001 and was refused ("lower eta_c to at most 0.5")."""
    a = derive([1.0], young=1.0, n=6.0, m=4.0, eta_c=MAX_ETA_C)
    b = derive([1.0], young=1.0, n=6.0, m=4.0, rc=a.pair(1, 1).rc)
    assert b.eta_c == pytest.approx(MAX_ETA_C, rel=1e-9)
