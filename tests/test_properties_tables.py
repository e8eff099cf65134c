"""Properties of the pair tables (ljworkflow.tables) written for random valid materials (hypothesis).

For any LJ n-m material (one to three types) and force tolerance: every number in the file is
finite; the file's energies and forces are the analytic ones (energy shifted to 0 at rc) on
LAMMPS's RSQ grid; the force LAMMPS interpolates from it (the emulation that tests/test_tables.py
checks against pair_write) is within the stated tolerance of the analytic force at any r in
[0.85 r0, rc), and its integral from r to rc is the tabulated energy within that tolerance times
|F_min| (rc - r): energy and force are consistent.  Bad arguments raise InvalidInput naming them.
"""

from __future__ import annotations

import math
import tempfile

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.integrate import simpson

from ljworkflow import tables
from ljworkflow.errors import InfeasibleTargets, InvalidInput
from ljworkflow.targets import default_material, derive
from properties import examples


@st.composite
def materials(draw):
    m = draw(st.floats(4.0, 16.0))
    n = m * (1 + draw(st.floats(0.2, 2.0)))
    r1 = draw(st.floats(1e-7, 1e-1))
    ratios = draw(st.lists(st.floats(1.1, 2.5), max_size=2))
    try:
        return derive(list(r1 * np.cumprod([1.0, *ratios])), young=draw(st.floats(1e3, 1e10)), n=n, m=m,
                      eta_c=draw(st.floats(0.005, 0.5)), dimension=draw(st.sampled_from([2, 3])))
    except InfeasibleTargets:
        assume(False)


TOL = st.floats(1e-7, 1e-3)


def _written(material, tol):
    with tempfile.TemporaryDirectory() as d:
        pt = tables.write_tables(material, d, force_tolerance=tol, native=False)
        text = (tables.Path(d) / pt.filename).read_text()
        data = tables.read_table_file(tables.Path(d) / pt.filename)
    return pt, text, data


@examples(12)
@given(materials(), TOL, st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=20, max_size=20))
def test_tables_are_finite_exact_on_the_grid_and_within_their_tolerance(mat, tol, u):
    pt, text, data = _written(mat, tol)
    assert pt.force_error <= tol and f"force error <= {pt.force_error:.3g}" in text
    pots = {(i, j): p.potential for i, j, p in mat.reduced_pairs}
    assert len(data) == len(pots) == len(pt.sections)
    for s in pt.sections:
        pot = pots[(s.i, s.j)]
        r, e, f = data[s.keyword]
        assert len(r) == pt.N and np.all(np.isfinite(r)) and np.all(np.isfinite(e)) and np.all(np.isfinite(f))
        _, rg = tables.grid(s.inner, s.rc, pt.N)
        np.testing.assert_allclose(r, rg, rtol=1e-15)
        assert r[0] < pot.r0 < r[-1] == pytest.approx(s.rc, rel=1e-15)
        # the analytic pair, shifted to 0 at rc; the inner limit 50 binding energies up the wall
        np.testing.assert_allclose(e, pot.energy(r) - pot.energy(s.rc), rtol=1e-14, atol=1e-14 * pot.depth)
        np.testing.assert_allclose(f, pot.force(r), rtol=1e-14, atol=1e-14 * abs(pot.f_min))
        assert e[-1] == pytest.approx(0.0, abs=1e-14 * pot.depth)  # r[-1] = sqrt(rc^2) to round-off
        assert pot.energy(s.inner) + pot.depth == pytest.approx(tables.INNER_BARRIER * pot.depth, rel=1e-9)
        # LAMMPS's interpolated force at arbitrary r in [0.85 r0, rc): within the stated tolerance
        lo = max(s.inner, tables.ERROR_FROM * pot.r0)
        x = lo + (s.rc - lo) * np.asarray(u)
        ft = tables.emulate_force(pot, s.inner, s.rc, pt.N, pt.table_style, x)
        assert np.max(np.abs(ft - pot.force(x))) <= tol * abs(pot.f_min)
        # energy and force consistent: the interpolated force integrated from r to rc is the table's energy
        k = np.flatnonzero(r >= lo)[:: max(1, pt.N // 16)]
        for rk, ek in zip(r[k], e[k]):
            q = np.linspace(rk, s.rc, 4001)
            work = simpson(tables.emulate_force(pot, s.inner, s.rc, pt.N, pt.table_style, q), x=q)
            assert work == pytest.approx(ek, abs=tol * abs(pot.f_min) * (s.rc - rk) + 1e-9 * pot.depth)


@examples(10)
@given(materials())
def test_a_fixed_table_states_its_own_error(mat):
    """style and N fixed: the stated error is the emulation's, whatever it is (no tolerance to meet)."""
    with tempfile.TemporaryDirectory() as d:
        pt = tables.write_tables(mat, d, native=False, style="linear", n=500)
        secs = [(p.potential, s.inner, s.rc) for (_, _, p), s in zip(mat.reduced_pairs, pt.sections)]
    assert pt.N == 500 and pt.table_style == "linear"
    assert pt.force_error == max(tables.force_error(p, inner, rc, 500, "linear") for p, inner, rc in secs)
    assert math.isfinite(pt.force_error) and pt.force_error > 0


@pytest.mark.parametrize("tol", [0.0, 1.0, -1e-5, math.nan, math.inf, "abc", None])
def test_invalid_force_tolerance_is_named(tmp_path, tol):
    with pytest.raises(InvalidInput) as e:
        tables.write_tables(default_material([1e-3]), tmp_path, force_tolerance=tol, native=False)
    assert e.value.field == "force_tolerance"


@pytest.mark.parametrize("kw, field", [
    (dict(filename="a/b.table"), "filename"), (dict(filename=""), "filename"), (dict(filename=".."), "filename"),
    (dict(style="cubic", n=100), "style, n"), (dict(style="linear"), "style, n"), (dict(n=100), "style, n"),
    (dict(style="linear", n=1), "style, n"), (dict(style="linear", n="many"), "style, n"),
    (dict(barrier=0.0), "barrier"), (dict(barrier=math.nan), "barrier"), (dict(barrier=-5.0), "barrier"),
])
def test_invalid_table_arguments_are_named(tmp_path, kw, field):
    with pytest.raises(InvalidInput) as e:
        tables.write_tables(default_material([1e-3]), tmp_path, native=False, **kw)
    assert e.value.field == field
