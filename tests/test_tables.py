"""Pair tables: LAMMPS's own pair_write vs the analytic potential, table vs nm/cut forces, edges."""

import numpy as np
import pytest

from ljworkflow import engine, tables
from ljworkflow.errors import InvalidInput, UnstableSimulation
from ljworkflow.potentials import LJnm, Morse, Murrell
from ljworkflow.targets import derive


def pair_write(directory, mat, tb, reference="table", points=4001):
    out = directory / "pw.txt"
    out.unlink(missing_ok=True)
    writes = [dict(i=s.i, j=s.j, points=points, lo=max(tables.ERROR_FROM * s.r0, s.inner * (1 + 1e-9)),
                   hi=s.rc * (1 - 1e-9), file="pw.txt",
                   keyword=s.keyword) for s in tb.sections]
    deck = engine.render("pair_write.lmp.j2", scales=mat.scales, tables=tb, writes=writes, box=3 * tb.global_cut,
                         ntypes=mat.ntypes, reference=reference)
    (directory / "in.lmp").write_text(deck)
    with engine.Simulation(directory) as sim:
        sim.file("in.lmp")
    return tables.read_table_file(out)


@pytest.mark.parametrize("tol,n,m", [(1e-3, 11.3, 5.7), (1e-5, 11.3, 5.7), (1e-5, 60.0, 30.0)])
def test_pair_write_matches_analytic_within_tolerance(tmp_path, tol, n, m):
    mat = derive([1e-3, 1.7e-3], young=2e5, n=n, m=m)
    tb = tables.write_tables(mat, tmp_path, force_tolerance=tol)
    assert tb.style == "table" and tb.spacing == "RSQ"
    written = pair_write(tmp_path, mat, tb)
    for s in tb.sections:
        pot = mat.pair(s.i, s.j).potential.scaled(mat.scales.length, mat.scales.energy)
        r, e, f = written[s.keyword]
        ferr = np.max(np.abs(f - pot.force(r))) / abs(pot.f_min)
        assert tol / 30 < ferr <= tol  # meets the tolerance, and is not wastefully finer
        assert ferr == pytest.approx(tb.force_error, rel=0.05)  # the emulation is LAMMPS's interpolation
        eshift = pot.energy(r) - pot.energy(s.rc)
        assert np.max(np.abs(e - eshift)) / pot.depth < tol
    # the chooser picks linear for loose tolerances and the spline for tight ones (measured frontier)
    assert tb.table_style == ("linear" if tol >= 1e-3 else "spline")


def test_native_lj_cut_opt_for_12_6_is_the_same_function(tmp_path):
    mat = derive([1e-3, 2e-3], young=2e5)
    tb = tables.write_tables(mat, tmp_path)
    assert tb.style == "lj/cut/opt"
    nat = pair_write(tmp_path, mat, tb, reference="table")
    ref = pair_write(tmp_path, mat, tb, reference="nm")
    for s in tb.sections:
        assert np.allclose(nat[s.keyword][2], ref[s.keyword][2], rtol=1e-10, atol=1e-12)
        assert np.allclose(nat[s.keyword][1], ref[s.keyword][1], rtol=1e-10, atol=1e-12)


def test_table_forces_match_nm_cut_on_a_thermal_solid(tmp_path):
    """Same fcc sample, 864 atoms, displaced: per-atom forces of the table vs pair_style nm/cut."""
    mat = derive(1e-3, young=2e5, n=11.3, m=5.7)
    tol = 1e-5
    tb = tables.write_tables(mat, tmp_path, force_tolerance=tol)
    a = mat.extras["spacing_over_r0"] * 2**0.5
    forces = []
    for ref in ("table", "nm"):
        deck = engine.render("pair_force.lmp.j2", scales=mat.scales, tables=tb, reference=ref, lattice_a=a, cells=6,
                             seed=7, displacement=0.05, dump="forces.txt")
        (tmp_path / "in.lmp").write_text(deck)
        with engine.Simulation(tmp_path) as sim:
            sim.file("in.lmp")
            forces.append(sim.gather("f"))
    pot = mat.pair(1, 1).potential.scaled(mat.scales.length, mat.scales.energy)
    err = np.max(np.abs(forces[0] - forces[1])) / abs(pot.f_min)
    assert np.max(np.abs(forces[1])) > 1.0  # a real, displaced sample
    assert err < tol * 3  # a few pairs' errors add up on one atom; each pair is below tol


def test_any_potential_tabulated_and_edges(tmp_path):
    mu = Murrell(1.0, 1.0, 4.0, a2=3.0, a3=5.0)
    tb = tables.write_table_file(tmp_path / "mu.table", [(1, 1, mu, mu.cutoff(0.02))], 1e-5)
    assert tb.force_error <= 1e-5 and tb.inner < 1.0
    mo = Morse(1.0, 1.0, 5.0)
    tb = tables.write_table_file(tmp_path / "m.table", [(1, 1, mo, mo.cutoff(0.02))], 1e-5)
    assert tb.style == "table" and tb.force_error <= 1e-5
    r, e, f = tables.read_table_file(tmp_path / "m.table")["PAIR_1_1"]
    assert len(r) == tb.N and e[-1] == pytest.approx(0.0, abs=1e-15)  # shifted to zero at rc
    assert np.allclose(r**2, np.linspace(r[0] ** 2, r[-1] ** 2, len(r)), rtol=1e-14)  # RSQ spacing
    # huge exponents: the table cannot resolve the wall -> clear error naming the tolerance
    steep = LJnm(1.0, 1.0, 400.0, 200.0)
    with pytest.raises(InvalidInput, match="too steep"):
        tables.write_table_file(tmp_path / "s.table", [(1, 1, steep, steep.cutoff(0.02))], 1e-12)


def test_pair_below_inner_limit_is_reported(tmp_path):
    mat = derive(1e-3, young=2e5, n=11.3, m=5.7)
    tb = tables.write_tables(mat, tmp_path)
    deck = engine.render("pair_force.lmp.j2", scales=mat.scales, tables=tb, reference="table", lattice_a=1.0,
                         cells=3, seed=1, displacement=0.0, dump="forces.txt", extra_gap=0.9 * tb.inner)
    (tmp_path / "in.lmp").write_text(deck)
    with pytest.raises(UnstableSimulation, match="inner") as info:
        with engine.Simulation(tmp_path) as sim:
            sim.file("in.lmp")
    assert "time step" in info.value.fix


def test_pairwise_friction_in_lammps_is_eq8(tmp_path):
    """dpd/tstat at T = 0 from friction_overlay: force on the pair = PairwiseFriction.force + conservative."""
    from ljworkflow.potentials import PairwiseFriction

    for n, m in ((12.0, 6.0), (11.3, 5.7)):  # lj/cut/opt and table under hybrid/overlay
        mat = derive(1e-3, young=2e5, n=n, m=m)
        tb = tables.write_tables(mat, tmp_path)
        assert tb.style == ("lj/cut/opt" if n == 12 else "table")
        kd, gap, v = 3.0, 1.05, (-0.4, 0.7)
        fr = tables.friction_overlay(tb, kd, contact=gap, cutoff=1.25)
        deck = engine.render("pair_friction.lmp.j2", scales=mat.scales, tables=tb, friction=fr, gap=gap, vx=v[0],
                             vy=v[1])
        (tmp_path / "in.lmp").write_text(deck)
        with engine.Simulation(tmp_path) as sim:
            sim.file("in.lmp")
            f = sim.gather("f")
        pot = mat.pair(1, 1).potential.scaled(mat.scales.length, mat.scales.energy)
        # on particle 2 at +x: conservative F(r) along +x (repulsive > 0) plus friction on the relative motion
        expect = PairwiseFriction(kd).force(np.array([[gap, 0, 0]]), np.array([[v[0], v[1], 0]]))[0]
        expect[0] += pot.force(gap)
        assert np.allclose(f[1], expect, rtol=1e-4, atol=1e-9)
        assert np.allclose(f[0], -f[1], atol=1e-12)  # momentum conserved
        assert abs(f[1][1]) < 1e-12  # no tangential friction (eq. 8 acts along the line of centres)
