"""LAMMPS strain measurements vs lattice sums, calibration of epsilon, time-step stability edge."""

import pytest

from ljworkflow import elasticity, lattice
from ljworkflow.targets import TIME_STEP_FACTOR, derive


@pytest.mark.parametrize("n,m,dim", [(12.0, 6.0, 3), (11.3, 5.7, 3), (11.3, 5.7, 2)])
def test_strain_measurement_matches_lattice_sums(tmp_path, n, m, dim):
    mat = derive(1e-3, young=3e5, n=n, m=m, dimension=dim)
    p = mat.pair(1, 1)
    el = lattice.elastic_constants(p.potential, p.rc, lattice.default_packing(dim))
    meas = elasticity.measure_moduli(mat, tmp_path, cells=5 if dim == 3 else 8)
    assert meas.residual_pressure < 1e-6 * mat.young  # the lattice sums' spacing is stress-free in LAMMPS
    got, ref = meas.moduli(), el.moduli()
    for key in ("young", "poisson", "young_100", "bulk", "shear"):
        assert got[key] == pytest.approx(ref[key], rel=0.01), key
    assert got["young"] == pytest.approx(3e5, rel=0.01)
    assert meas.C[0, 1] == pytest.approx(meas.C[-1, -1], rel=0.01)  # Cauchy relation measured


def test_calibration_reaches_target_modulus(tmp_path):
    """epsilon set from E[100] (wrong target measure); one VRH measurement recalibrates it."""
    target = 3e5
    mat = derive(1e-3, young=target, n=11.3, m=5.7, modulus="100")
    cal, meas = elasticity.calibrate(mat, tmp_path / "a", target=target, cells=4, perturb=0.02, relax=True,
                                     relax_box=True)
    assert abs(meas.young / target - 1) > 0.3  # the uncalibrated sample was far off
    check = elasticity.measure_moduli(cal, tmp_path / "b", cells=4, perturb=0.02, relax=True, relax_box=True, seed=99)
    assert check.young == pytest.approx(target, rel=0.02)
    assert cal.dt > mat.dt  # E[100] < E_VRH: epsilon was too large; softer pairs, longer time step


def test_time_step_above_the_stable_one_is_detected(tmp_path):
    mat = derive(1e-3, young=3e5, n=11.3, m=5.7)
    ok, bad = elasticity.measure_time_step(mat, tmp_path, factors=(TIME_STEP_FACTOR, 6 * TIME_STEP_FACTOR),
                                           steps=1000, cells=3)
    assert ok["stable"] and ok["drift"] < 0.02  # energy per particle conserved to 2% of kT
    assert ok["dt"] == pytest.approx(mat.dt, rel=1e-9)
    assert not bad["stable"] and bad["error"] in ("LostAtoms", "NonFiniteEnergy", "UnstableSimulation", "LammpsError")


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_calibration_on_relaxed_disordered_sample(tmp_path, dim):
    """A perturbed, box-relaxed sample measured through the table (not the native style)."""
    target = 2e5
    mat = derive(1e-3, young=target, n=12.0, m=6.0, dimension=dim, modulus="100")
    kw = dict(cells=6 if dim == 3 else 10, perturb=0.05, relax=True, relax_box=True, native=False,
              force_tolerance=1e-5)
    cal, meas = elasticity.calibrate(mat, tmp_path / "a", target=target, **kw)
    check = elasticity.measure_moduli(cal, tmp_path / "b", seed=7, **kw)
    assert check.young == pytest.approx(target, rel=0.02)
    assert check.poisson == pytest.approx(meas.poisson, rel=0.02)


def test_measurement_from_a_data_file_sample(tmp_path):
    """A filled-interior stand-in: perturbed fcc written by particles.write_data, relaxed, strained."""
    import math

    import numpy as np

    from ljworkflow.particles import ParticleModel, write_data

    mat = derive([1e-3, 1.5e-3], young=3e5, n=11.3, m=5.7)
    p = mat.pair(1, 1)
    a = mat.extras["spacing_over_r0"] * p.r0 * math.sqrt(2)  # cube edge, m
    cells = 5
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    grid = np.array([[i, j, k] for i in range(cells) for j in range(cells) for k in range(cells)], float)
    pos = ((grid[:, None, :] + base[None, :, :]).reshape(-1, 3) + 0.25) * a
    pos += np.random.default_rng(3).normal(0, 0.02 * p.r0, pos.shape)
    model = ParticleModel(pos, 1e-3, 1, mat.masses[0], box=np.array([[0, 0, 0], [cells * a] * 3]))
    write_data(model, tmp_path / "sample.data", mat.scales, ntypes=mat.ntypes)
    meas = elasticity.measure_moduli(mat, tmp_path, data_file="sample.data", relax=True, relax_box=True)
    assert meas.natoms == 500
    assert meas.young == pytest.approx(3e5, rel=0.01)  # relaxes back to the lattice the sums describe


@pytest.mark.slow
def test_recommended_time_step_is_stable_on_a_bidisperse_sample(tmp_path):
    """Two radii (1 : 1.25) mixed on a relaxed random packing: dt from the stiffest pair and lightest mass."""
    import math

    import numpy as np

    from ljworkflow.particles import ParticleModel, write_data

    mat = derive([1e-3, 1.25e-3], young=3e5, n=11.3, m=5.7)
    rng = np.random.default_rng(11)
    r0_mean = mat.pair(1, 2).r0
    a = mat.extras["spacing_over_r0"] * r0_mean * math.sqrt(2)
    cells = 5
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    grid = np.array([[i, j, k] for i in range(cells) for j in range(cells) for k in range(cells)], float)
    pos = ((grid[:, None, :] + base[None, :, :]).reshape(-1, 3) + 0.25) * a
    types = rng.integers(1, 3, len(pos))
    radii = np.where(types == 1, 1e-3, 1.25e-3)
    masses = np.where(types == 1, mat.masses[0], mat.masses[1])
    model = ParticleModel(pos, radii, types, masses, box=np.array([[0, 0, 0], [cells * a] * 3]))
    write_data(model, tmp_path / "mix.data", mat.scales, ntypes=2)
    ok, bad = elasticity.measure_time_step(mat, tmp_path, factors=(TIME_STEP_FACTOR, 6 * TIME_STEP_FACTOR),
                                           steps=2000, data_file="mix.data")
    assert ok["stable"] and ok["drift"] < 0.02
    assert not bad["stable"]


@pytest.fixture(scope="module")
def growth_fill(tmp_path_factory):
    """A one-layer growth fill of a sphere, 16 particle radii (~2700 particles: the carved cube of
    2 rc then holds > 100 after relaxation)."""
    from ljworkflow import fill, shapes

    return fill.fill(shapes.Sphere(center=(0, 0, 0), radius=16e-3), radius=1e-3, layers=1, method="growth",
                     out=tmp_path_factory.mktemp("fill") / "sphere", progress=False)


def test_interior_sample_of_a_growth_fill_is_periodic_relaxed_and_calibrates(growth_fill, tmp_path):
    """Carved well inside (one cutoff from the surface), made periodic, relaxed; E measured, epsilon calibrated."""
    mat = growth_fill.material
    p = mat.pair(1, 1)
    s = elasticity.interior_sample(growth_fill.model, mat, tmp_path / "s")
    assert s.natoms > 100 and s.removed < 0.25 * s.natoms
    assert s.residual_stress < 1e-6 * mat.young  # relaxed to zero stress (acceptance: 1e-4 E)
    assert s.min_distance > 0.85  # no pair near the table's inner limit (0.72 r0 for 12-6)
    assert 0.85 < s.density_ratio < 1.01  # a dense packing, not denser than fcc
    assert min(s.edge) > 1.5 * p.rc  # carved >= 2 rc; relaxation shrinks the edges by the seam deletions
    meas = elasticity.measure_moduli(mat, s.directory, data_file=s.data_file, relax=True, strain=1e-4)
    assert meas.natoms == s.natoms
    fcc = lattice.elastic_constants(p.potential, p.rc, "fcc").moduli()
    assert 0.2 < meas.young / fcc["young"] < 1.0  # the disordered packing is softer than the lattice
    assert fcc["poisson"] < meas.poisson < 0.5  # above the Cauchy value of a central-force lattice
    target = 2e5
    cal, first = elasticity.calibrate(mat, s.directory, target=target, data_file=s.data_file, relax=True,
                                      strain=1e-4)
    assert first.young == pytest.approx(meas.young, rel=1e-6)
    check = elasticity.measure_moduli(cal, s.directory, data_file=s.data_file, relax=True, strain=1e-4)
    assert check.young == pytest.approx(target, rel=0.02)


def test_interior_sample_refuses_a_cube_reaching_the_surface(growth_fill, tmp_path):
    from ljworkflow.errors import UnderResolved

    with pytest.raises(UnderResolved, match="leaves the type-1 interior"):
        elasticity.interior_sample(growth_fill.model, growth_fill.material, tmp_path, edge=25e-3)
