"""The nm/ljw pair-style plugin: nm/cut's energies and forces to round-off, in-process and under
mpirun, multi-type; the cached build; the table fallback without a compiler."""

import re

import numpy as np
import pytest

from ljworkflow import engine, tables
from ljworkflow.native import build
from ljworkflow.targets import derive

#: nm/cut and nm/ljw evaluate the same function; pair_write prints 15 significant digits
REL = 1e-12


def _pair_write(directory, mat, tb, reference, lo_r0=0.5, points=4001):
    out = directory / f"pw_{reference}.txt"
    out.unlink(missing_ok=True)
    writes = [dict(i=s.i, j=s.j, points=points, lo=lo_r0 * s.r0, hi=s.rc * (1 - 1e-9), file=out.name,
                   keyword=s.keyword) for s in tb.sections]
    deck = engine.render("pair_write.lmp.j2", scales=mat.scales, tables=tb, writes=writes, box=3 * tb.global_cut,
                         ntypes=mat.ntypes, reference=reference)
    (directory / "in.lmp").write_text(deck)
    with engine.Simulation(directory) as sim:
        sim.file("in.lmp")
    return tables.read_table_file(out)


def test_plugin_pairs_are_nm_cut_to_round_off(tmp_path):
    """Every type pair of a two-type 11.3-5.7 material, from 0.5 r0 (the pow() branch below 0.6 r0)
    to rc: pair_write of nm/ljw against nm/cut and against the analytic potential."""
    mat = derive([1e-3, 1.7e-3], young=2e5, n=11.3, m=5.7)
    tb = tables.write_tables(mat, tmp_path, style="plugin")
    assert tb.style == "nm/ljw" and (tmp_path / tb.plugin).is_file() and tb.lines()[0].startswith("plugin load")
    got, ref = _pair_write(tmp_path, mat, tb, "table"), _pair_write(tmp_path, mat, tb, "nm")
    for s in tb.sections:
        pot = mat.pair(s.i, s.j).potential.scaled(mat.scales.length, mat.scales.energy)
        r, e, f = got[s.keyword]
        r_ref, e_ref, f_ref = ref[s.keyword]
        assert len(r) == 4001 and np.array_equal(r, r_ref)
        fscale = np.maximum(np.abs(f_ref), abs(pot.f_min))
        escale = np.maximum(np.abs(e_ref), pot.depth)
        assert np.max(np.abs(f - f_ref) / fscale) < REL
        assert np.max(np.abs(e - e_ref) / escale) < REL
        # and both are the n-m potential, shifted to zero at rc
        assert np.max(np.abs(f - pot.force(r)) / fscale) < REL
        assert np.max(np.abs(e - (pot.energy(r) - pot.energy(s.rc))) / escale) < REL


def _bench_deck(mat, tb, style, steps):
    """A 2-type thermal fcc solid of 256 atoms (types at random, the lattice of the largest r0:
    no overlaps), thermo every 10 steps."""
    a = mat.extras["spacing_over_r0"] * 2**0.5 * max(s.r0 for s in tb.sections)
    return engine.render("pair_bench.lmp.j2", scales=mat.scales, tables=tb, style=style, cells=4,
                         lattice_density=4.0 / a**3, temperature=0.1, seed=2024, dt=mat.dt / mat.scales.time,
                         thermo_every=10, writes=[], ntypes=2, steps=steps)


def _thermo(log_text):
    """Rows (step, temp, pe, ke, etotal, press) of the first run's thermo block."""
    block = log_text.split("Step", 1)[1].split("Loop time", 1)[0].splitlines()[1:]
    return np.array([[float(x) for x in ln.split()] for ln in block if re.match(r"^\s*\d", ln)])


@pytest.fixture(scope="module")
def two_types(tmp_path_factory):
    d = tmp_path_factory.mktemp("plugin")
    mat = derive([1e-3, 1.7e-3], young=2e5, n=11.3, m=5.7)
    return d, mat, tables.write_tables(mat, d, style="plugin")


def test_plugin_forces_energy_pressure_equal_nm_cut(two_types):
    """Per-atom forces, energy and pressure of a displaced two-type solid (every type pair in
    play, the compute() loop itself): nm/ljw against nm/cut."""
    d, mat, tb = two_types
    out = {}
    for style in ("material", "nm"):
        (d / "in.lmp").write_text(_bench_deck(mat, tb, style, 0))
        with engine.Simulation(d) as sim:
            sim.file("in.lmp")
            types = sim.gather("type")
            out[style] = sim.gather("f"), sim.thermo("pe"), sim.thermo("press")
    assert set(np.unique(types)) == {1, 2}
    (f, pe, press), (f_ref, pe_ref, press_ref) = out["material"], out["nm"]
    assert np.max(np.abs(f_ref)) > 1.0  # a thermal solid: real forces
    assert np.max(np.abs(f - f_ref)) < REL * np.max(np.abs(f_ref))
    assert pe == pytest.approx(pe_ref, rel=REL) and press == pytest.approx(press_ref, rel=REL)


@pytest.mark.mpi
def test_plugin_under_mpirun_equals_nm_cut(two_types):
    """The standalone deck (plugin file beside it) under mpirun -np 2: nm/cut's thermo at step 0
    to round-off, and after 20 steps of the same trajectory."""
    d, mat, tb = two_types
    rows = {}
    for style in ("material", "nm"):
        sub = d / f"mpi_{style}"
        sub.mkdir(exist_ok=True)
        if style == "material":
            build.install(sub)
        (sub / "in.lmp").write_text(_bench_deck(mat, tb, style, 20))
        engine.run_mpirun(sub, ranks=2, timeout=300)
        text = (sub / "log.lammps").read_text()
        assert ("nm/ljw" in text) == (style == "material")
        rows[style] = _thermo(text)
    assert rows["material"].shape == rows["nm"].shape == (3, 6)
    np.testing.assert_allclose(rows["material"][0], rows["nm"][0], rtol=REL)
    np.testing.assert_allclose(rows["material"][-1], rows["nm"][-1], rtol=1e-9)


def test_build_is_cached_by_source_and_lammps_version(tmp_path, monkeypatch):
    lib = build.plugin_library()
    cxx = build.compiler()
    assert lib.is_file() and lib.parent.name == f"nm_ljw-{build._key(cxx)}"
    monkeypatch.setattr(build, "version", lambda name: "0.0.0")  # another LAMMPS: another build
    assert build._key(cxx) != lib.parent.name.split("-", 1)[1]


def test_no_compiler_falls_back_to_a_table_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setattr(build, "compiler", lambda: None)
    build.plugin_library.cache_clear()
    try:
        mat = derive(1e-3, young=2e5, n=11.3, m=5.7)
        with pytest.warns(UserWarning, match="(?s)no C\\+\\+ compiler.*Falling back to pair_style table"):
            tb = tables.write_tables(mat, tmp_path, style="plugin")
    finally:
        build.plugin_library.cache_clear()
    assert tb.style == "table" and tb.force_error <= 1e-5 and not tb.plugin
    assert (tmp_path / tb.filename).is_file() and not (tmp_path / build.LIBRARY).exists()


def test_plugin_rejects_other_potentials(tmp_path):
    from ljworkflow.errors import InvalidInput
    from ljworkflow.potentials import Morse

    mo = Morse(1.0, 1.0, 5.0)
    with pytest.raises(InvalidInput, match="LJnm"):
        tables.write_table_file(tmp_path / "m.table", [(1, 1, mo, mo.cutoff(0.02))], style="plugin")


def test_ljw_info_builds_and_loads_the_plugin():
    from ljworkflow.cli import info

    got = info.collect()
    assert got["plugin_loads"] is True and got["plugin"].endswith(build.LIBRARY)
