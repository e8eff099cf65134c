"""Foundation: one deck, two ways to run it; LAMMPS failures become distinct Python errors."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ljworkflow import engine, errors
from ljworkflow.errors import InvalidInput
from ljworkflow.particles import ParticleModel, read_data, write_data
from ljworkflow.rundir import RunDirectory, read_manifest, read_status
from ljworkflow.units import Scales

BLOCK = dict(title="block", scales=Scales(), density=0.8442, cells=4, temperature=1.0, seed=1234, rc=2.5,
             dt=0.005, thermo_every=50, steps=200)


def write_block(rd, **kw):
    rd.file("in.lmp").write_text(engine.render("lj_block.lmp.j2", **{**BLOCK, **kw}))
    return rd


def thermo_rows(log: Path) -> np.ndarray:
    rows, on = [], False
    for line in log.read_text().splitlines():
        w = line.split()
        if w[:1] == ["Step"]:
            on = True
            continue
        if on:
            try:
                rows.append([float(x) for x in w])
            except ValueError:
                on = False
    return np.array(rows)


def test_same_deck_inprocess_and_mpirun(tmp_path):
    a = write_block(RunDirectory.create(tmp_path / "inproc"))
    b = write_block(RunDirectory.create(tmp_path / "mpi"))
    ma = engine.run_deck(a, ranks=1)
    mb = engine.run_deck(b, ranks=2)
    assert ma["status"] == mb["status"] == "complete" and mb["mode"] == "mpirun" and mb["np"] == 2
    ta, tb = thermo_rows(a.file("log.lammps")), thermo_rows(b.file("log.lammps"))
    assert ta.shape == tb.shape == (5, 6)
    # step 0: same positions, velocities (loop geom) and forces, only the summation order differs
    np.testing.assert_allclose(ta[0], tb[0], rtol=1e-10, atol=0)
    # after 200 steps (1 tau) of a chaotic LJ liquid, round-off (1e-16) grows by ~e^(lambda t),
    # lambda ~ 5/tau for LJ near the triple point: 1e-16 * e^5 ~ 1e-14; total energy is
    # conserved to ~1e-4 by the integrator anyway, so 1e-9 relative is a safe, still sharp bound.
    np.testing.assert_allclose(ta[-1, 2:5], tb[-1, 2:5], rtol=1e-9)
    assert abs(ta[-1, 4] - ta[0, 4]) / abs(ta[0, 4]) < 1e-3  # NVE energy conservation


def test_numpy_access_between_segments(run_dir):
    write_block(run_dir, steps=0)
    with engine.Simulation(run_dir.path) as sim:
        sim.file("in.lmp")
        ids, x, v, t = sim.gather("id"), sim.gather("x"), sim.gather("v"), sim.gather("type")
        assert (ids == np.arange(1, 257)).all() and x.shape == (256, 3) and set(t) == {1}
        np.testing.assert_allclose(v.sum(axis=0), 0, atol=1e-12)  # velocity create zeroes momentum
        kept = sim.create_atoms(np.array([1, 1]), np.array([[0.8, 0.8, 0.8], [2.5, 2.5, 2.5]]),
                                radii=np.array([0.25, 0.3]), masses=np.array([0.5, 2.0]),
                                velocities=np.array([[1.0, 0, 0], [0, 0, -1.0]]))
        assert kept == 2 and sim.natoms == 258
        assert sim.gather("id")[-1] == 258
        np.testing.assert_allclose(sim.gather("radius")[-2:], [0.25, 0.3], rtol=1e-15)
        np.testing.assert_allclose(sim.gather("mass")[-2:], [0.5, 2.0], rtol=1e-14)
        np.testing.assert_allclose(sim.gather("v")[-1], [0, 0, -1.0], rtol=1e-15)
        np.testing.assert_allclose(sim.gather("x")[-2], [0.8, 0.8, 0.8], rtol=1e-15)
        sim.command("delete_atoms group all compress yes")
        assert sim.natoms == 0


def test_read_data_reads_lammps_write_data_exactly(run_dir):
    """LAMMPS's own write_data (image flags after the 7 sphere columns, Velocities, Pair
    Coeffs) read back: every value as LAMMPS holds it, velocities matched by id."""
    write_block(run_dir, steps=20)
    with engine.Simulation(run_dir.path) as sim:
        sim.file("in.lmp")
        sim.command("write_data out.data")
        ids, x, v, r = sim.gather("id"), sim.gather("x"), sim.gather("v"), sim.gather("radius")
    m = read_data(run_dir.path / "out.data", Scales())
    assert "Pair Coeffs" in (run_dir.path / "out.data").read_text()
    o = np.argsort(ids)
    assert (m.ids == ids[o]).all()
    np.testing.assert_allclose(m.positions, x[o], rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.velocities, v[o], rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.radii, r[o], rtol=1e-15)
    assert np.abs(v).max() > 0.1  # the velocities really were read, not left zero
    still = read_data(run_dir.path / "out.data", Scales(), velocities=False)  # the positions only
    assert not still.velocities.any() and np.array_equal(still.positions, m.positions)


def test_write_data_round_trips_every_value_bit_for_bit_and_refuses_non_finite(tmp_path):
    """Our data files: positions, diameters, densities and velocities read back (by us and by
    LAMMPS) exactly as written, whatever their magnitude; a NaN never reaches a file."""
    rng = np.random.default_rng(3)
    n = 500
    x = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-6, 6, size=(n, 1))
    t = rng.integers(1, 4, n)
    model = ParticleModel(x, np.array([0.5, 0.25, 1e-3])[t - 1], t, rng.uniform(0.1, 2.0, n),
                          velocities=rng.normal(size=(n, 3)), box=np.array([[-1e7] * 3, [1e7] * 3]))
    write_data(model, tmp_path / "m.data", Scales())
    back = read_data(tmp_path / "m.data", Scales())
    assert (back.ids == model.ids).all() and (back.types == model.types).all()
    assert (back.positions == model.positions).all() and (back.velocities == model.velocities).all()
    assert (back.radii == model.radii).all()
    np.testing.assert_allclose(back.masses, model.masses, rtol=1e-14)  # through the density
    with engine.Simulation(tmp_path) as sim:
        sim.commands("units lj\natom_style sphere\nread_data m.data")
        np.testing.assert_array_equal(sim.gather("x"), model.positions)
    v = model.velocities.copy()
    v[7, 1] = np.inf
    with pytest.raises(errors.InvalidInput, match="finite"):
        write_data(ParticleModel(x, 0.5, 1, 1.0, velocities=v), tmp_path / "bad.data", Scales())
    assert not (tmp_path / "bad.data").exists()


def test_injected_identifier_refused_and_odd_paths_work(tmp_path):
    with pytest.raises(errors.InvalidInput, match="identifier"):
        engine.render("lj_block.lmp.j2", **BLOCK) and engine.ident("x\nshell touch pwned")
    with pytest.raises(errors.InvalidInput):
        engine.path("data\nshell touch pwned")
    with pytest.raises(errors.InvalidInput):
        engine.comment("ok\nshell touch pwned")
    with pytest.raises(errors.InvalidInput, match="must be a real number"):
        engine.render("lj_block.lmp.j2", **{**BLOCK, "density": "0.8\nshell touch pwned"})
    with pytest.raises(errors.InvalidInput, match="one line"):
        engine.render("lj_block.lmp.j2", **{**BLOCK, "title": "x\nshell touch pwned"})
    with pytest.raises(errors.InvalidInput, match="file name"):
        engine.render("lj_block.lmp.j2", **{**BLOCK, "data_name": "x.data\nshell touch pwned"})
    odd = RunDirectory.create(tmp_path / "a run 'with' \"quotes\"")
    write_block(odd, steps=10, data_name="my data 'x' $y #z.data")
    m = engine.run_deck(odd)
    assert m["status"] == "complete"
    assert (odd.path / "my data 'x' $y #z.data").exists()
    assert not (tmp_path / "pwned").exists() and not Path("pwned").exists()


@pytest.mark.parametrize("deck, exc, words", [
    ("units lj\nfoo_bar 1 2\n", errors.LammpsSyntaxError, "Unknown command"),
    ("units lj\natom_style sphere\nread_data missing.data\n", errors.LammpsMissingFile, "missing.data"),
    ("units lj\nregion b block 0 1 0 1 0 1\ncreate_box 1 b\npair_style nonexistent/style 1.0\n",
     errors.UnknownStyle, "nonexistent"),
])
def test_lammps_errors_are_distinct(run_dir, deck, exc, words):
    run_dir.file("in.lmp").write_text(deck)
    with pytest.raises(exc) as info:
        engine.run_deck(run_dir)
    assert words in info.value.lammps_message and info.value.log_path.endswith("log.lammps")
    m = read_manifest(run_dir.path)
    assert m["status"] == "failed" and words in m["error"]
    with pytest.raises(exc):  # same class through mpirun, parsed from the log
        engine.run_deck(run_dir, ranks=2)


def test_lost_atoms_and_non_finite_energy(run_dir):
    # a huge time step on a compressed lattice throws atoms out of a fixed box
    write_block(run_dir, density=1.3, dt=0.5, steps=200)
    text = run_dir.file("in.lmp").read_text().replace("boundary        p p p", "boundary        f f f")
    run_dir.file("in.lmp").write_text(text)
    with pytest.raises(errors.LostAtoms, match="Lost atoms"):
        engine.run_deck(run_dir)
    # energy made infinite: two atoms on top of each other with an unshifted LJ
    run_dir.file("in.lmp").write_text(
        "units lj\natom_style sphere\nregion b block 0 5 0 5 0 5\ncreate_box 1 b\n"
        "create_atoms 1 single 1 1 1\ncreate_atoms 1 single 1 1 1\npair_style lj/cut 2.5\npair_coeff 1 1 1 1\n"
        "run 0\n")
    with pytest.raises(errors.NonFiniteEnergy) as info:
        engine.run_deck(run_dir)
    assert info.value.log_path and read_manifest(run_dir.path)["status"] == "failed"


def test_warnings_kept_in_manifest(run_dir):
    write_block(run_dir, steps=10)
    text = run_dir.file("in.lmp").read_text().replace("fix             integrate all nve\n", "")
    run_dir.file("in.lmp").write_text(text)
    m = engine.run_deck(run_dir)
    assert m["status"] == "complete"
    assert any("No fixes with time integration" in w for w in m["warnings"]), m["warnings"]


JOB = """
import sys
from ljworkflow import engine
from ljworkflow.rundir import RunDirectory
rd = RunDirectory.create(sys.argv[1], overwrite=True)
engine.run_deck(rd, ranks=int(sys.argv[2]))
"""


def _start_long_job(tmp_path, np_):
    rd = write_block(RunDirectory.create(tmp_path / f"long{np_}"), cells=8, steps=10_000_000, thermo_every=1000)
    proc = subprocess.Popen([sys.executable, "-c", JOB, str(rd.path), str(np_)])
    deadline = time.time() + 60
    while time.time() < deadline and not (rd.file("manifest.json").exists()
                                          and read_manifest(rd.path).get("status") == "running"):
        time.sleep(0.1)
    time.sleep(1.5)  # LAMMPS set up and inside its run loop
    return rd, proc


def _processes_in(directory) -> list[int]:
    """pids of the processes working in ``directory`` (a LAMMPS rank left running)."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and Path(os.readlink(proc / "cwd")) == Path(directory).resolve():
                pids.append(int(proc.name))
        except OSError:  # gone meanwhile, or not ours
            pass
    return pids


@pytest.mark.parametrize("np_", [1, 2])
def test_sigint_gives_interrupted(tmp_path, np_):
    """SIGINT stops the job, says so, and leaves no rank running: the wheel's bin/lmp wrapper,
    signalled by mpirun, used to leave its LAMMPS binary computing on, orphaned."""
    rd, proc = _start_long_job(tmp_path, np_)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(60) != 0
    assert read_manifest(rd.path)["status"] == "interrupted"
    assert read_status(rd.path)["status"] == "interrupted"
    deadline = time.time() + 10
    while _processes_in(rd.path) and time.time() < deadline:
        time.sleep(0.2)
    assert _processes_in(rd.path) == []


def test_sigkill_never_looks_complete(tmp_path):
    rd, proc = _start_long_job(tmp_path, 1)
    proc.kill()
    proc.wait(30)
    assert read_manifest(rd.path)["status"] == "running"  # what the killed job left
    assert read_status(rd.path)["status"] == "interrupted"  # what readers are told


def test_complete_directory_refused_unless_overwrite(tmp_path):
    rd = write_block(RunDirectory.create(tmp_path / "r"), steps=10)
    engine.run_deck(rd)
    with pytest.raises(errors.RunDirectoryError, match="overwrite"):
        RunDirectory.create(rd.path)
    assert RunDirectory.create(rd.path, overwrite=True).manifest == {}


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions")
def test_read_only_directory_nonroot(tmp_path):  # pragma: no cover - CI runs as root
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    with pytest.raises(errors.RunDirectoryError, match="read-only|cannot"):
        RunDirectory.create(ro / "x")


def test_read_only_filesystem(tmp_path):
    # root ignores permission bits, so use a path whose parent is a file: the kernel refuses
    (tmp_path / "file").write_text("")
    with pytest.raises(errors.RunDirectoryError, match="cannot create run directory"):
        RunDirectory.create(tmp_path / "file" / "run")
    with pytest.raises(errors.RunDirectoryError, match="read-only|cannot"):
        RunDirectory.create("/proc/ljw-run")


def test_missing_executable_is_clear(monkeypatch):
    from ljworkflow import _runtime

    _runtime.executable.cache_clear()
    monkeypatch.setattr(_runtime, "_env_bin", lambda: Path("/nonexistent"))
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(errors.ExecutableMissing, match="pip install"):
        _runtime.executable("lmp")
    _runtime.executable.cache_clear()


def test_oversubscribed_mpirun_still_runs(run_dir):
    write_block(run_dir, steps=20)
    m = engine.run_deck(run_dir, ranks=(os.cpu_count() or 2) + 1)
    assert m["status"] == "complete"


def test_atomic_outputs_have_the_usual_permissions(tmp_path):
    from ljworkflow.rundir import atomic_write_json

    p = atomic_write_json(tmp_path / "m.json", {"a": 1})
    mask = os.umask(0o022)
    os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~mask
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]  # no temporary left behind


def test_gather_after_deleting_atoms_sorts_by_id(run_dir):
    write_block(run_dir, steps=0)
    with engine.Simulation(run_dir.path) as sim:
        sim.file("in.lmp")
        # ids 1..n come through LAMMPS's map, in id order while the atoms are stored in another
        sim.commands("atom_modify sort 1 0.5\nvelocity all create 1.0 4 loop geom\nrun 20")
        local = np.array(sim.lmp.numpy.extract_atom("id")[:256])
        assert np.any(np.diff(local) < 0)  # sorted in space, not by id
        x = sim.gather("x")
        np.testing.assert_array_equal(x[local - 1], sim.lmp.numpy.extract_atom("x")[:256])
        np.testing.assert_array_equal(sim.gather("id"), np.arange(1, 257))
        sim.command("group gone id 3:200:2")
        sim.command("delete_atoms group gone compress no")  # ids 3, 5, ..., 199 now missing
        ids = sim.gather("id")
        assert len(ids) == 256 - 99 and np.all(np.diff(ids) > 0) and 3 not in ids and 4 in ids
        np.testing.assert_array_equal(sim.gather("x"), x[ids - 1])


def test_flags_choose_which_atoms_move(run_dir):
    """set_flags on a custom per-atom integer, turned into a group: exactly the flagged atoms
    move, the others keep their positions bit for bit; a wrong-length call is refused."""
    write_block(run_dir, steps=0)
    with engine.Simulation(run_dir.path) as sim:
        sim.file("in.lmp")
        sim.commands("fix flags all property/atom i_mob ghost no\nvariable mob atom i_mob\nunfix integrate")
        ids = sim.gather("id")
        chosen = ids[::7]
        sim.set_flags("mob", chosen, np.ones(len(chosen), int))
        sim.commands("group mob variable mob\nvelocity all create 1.0 4 loop geom\nfix 2 mob nve")
        x0 = sim.gather("x")
        sim.run(50)
        moved = np.abs(sim.gather("x") - x0).max(axis=1) > 0
        np.testing.assert_array_equal(moved, np.isin(ids, chosen))
        with pytest.raises(InvalidInput):
            sim.set_flags("mob", chosen, np.ones(len(chosen) + 1, int))


def test_a_model_knows_its_units_and_is_converted_once_each_way(tmp_path):
    """SI -> reduced -> SI through the one conversion each way; a data file holds the reduced
    values whether the model was written from SI with its scales or reduced as it is; a model in
    the wrong units is refused, not silently taken as the other."""
    sc = Scales(length=2e-3, energy=3e-6, mass=5e-6, dimension=3)
    rng = np.random.default_rng(1)
    si = ParticleModel(rng.normal(size=(5, 3)) * 1e-2, 1e-3, [1, 1, 2, 2, 2], 2e-6, velocities=rng.normal(size=(5, 3)))
    red = si.to_reduced(sc)
    assert red.units == "lj" and np.allclose(red.positions * sc.length, si.positions, rtol=1e-15, atol=0)
    back = red.to_si(sc)
    assert back.units == "si" and np.allclose(back.velocities, si.velocities, rtol=1e-15, atol=0)
    write_data(si, tmp_path / "a.data", sc)
    write_data(red, tmp_path / "b.data")
    assert (tmp_path / "a.data").read_text() == (tmp_path / "b.data").read_text()
    raw = read_data(tmp_path / "a.data")
    assert raw.units == "lj" and np.array_equal(raw.positions, red.positions)
    assert read_data(tmp_path / "a.data", sc).units == "si"
    with pytest.raises(InvalidInput, match="to_reduced"):
        red.to_reduced(sc)
    with pytest.raises(InvalidInput, match="needs the deck's Scales"):
        write_data(si, tmp_path / "c.data")
    with pytest.raises(InvalidInput, match="already in reduced units"):
        write_data(red, tmp_path / "c.data", sc)

