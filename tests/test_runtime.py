"""LAMMPS loads with no user set-up: plain subprocess, mpirun -np 2 python, ljw info."""

import json
import os
import subprocess
import sys

import pytest

from ljworkflow import _runtime

MPI_SCRIPT = r"""
import ljworkflow.engine as engine
from mpi4py import MPI
lmp = engine.new_lammps()
lmp.commands_string('''
units lj
atom_style sphere
lattice fcc 0.8442
region b block 0 4 0 4 0 4
create_box 1 b
create_atoms 1 box
pair_style lj/cut 2.5
pair_coeff 1 1 1 1
run 0
''')
pe = lmp.get_thermo("pe")
n = lmp.get_natoms()
rows = MPI.COMM_WORLD.gather(f"rank {MPI.COMM_WORLD.Get_rank()} of {MPI.COMM_WORLD.Get_size()} natoms {n} pe {pe!r}")
if rows:
    print("\n".join(rows), flush=True)
"""


SEGMENTS_SCRIPT = r"""
import sys
import numpy as np
from mpi4py import MPI
from ljworkflow import engine
from ljworkflow.units import Scales
d = sys.argv[1]
if MPI.COMM_WORLD.Get_rank() == 0:
    open(d + "/in.lmp", "w").write(engine.render("lj_block.lmp.j2", title="seg", scales=Scales(), density=0.8442,
        cells=4, temperature=0.5, seed=7, rc=2.5, dt=0.005, thermo_every=10, steps=20))
MPI.COMM_WORLD.Barrier()
sim = engine.Simulation(d)
sim.file("in.lmp")
x = sim.gather("x")                                  # every rank sees all atoms, by id
a = (4 / 0.8442) ** (1 / 3)
new = np.array([[0.5, 0, 0], [1.5, 0, 0], [0.5, 1, 2]]) * a   # octahedral holes of the fcc lattice
kept = sim.create_atoms(np.ones(3, int), new, radii=np.full(3, 0.3), masses=np.full(3, 1.0))
assert x.shape == (256, 3) and sim.natoms == 259
sim.run(20)
sim.command("group newbies id 257:259")
sim.command("delete_atoms group newbies compress no")
sim.run(20)
ids = sim.gather("id")
if MPI.COMM_WORLD.Get_rank() == 0:
    print("RESULT", kept, sim.natoms, int(ids.max()), len(ids), flush=True)
"""


def test_atoms_created_and_deleted_between_segments_under_mpirun(tmp_path):
    cmd = [str(_runtime.executable("mpirun")), "-np", "2", sys.executable, "-c", SEGMENTS_SCRIPT, str(tmp_path)]
    out = subprocess.run(cmd, env=clean_env(), capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-3000:]
    res = [ln.split()[1:] for ln in out.stdout.splitlines() if ln.startswith("RESULT")]
    assert res == [["3", "256", "256", "256"]]


def clean_env():
    env = {k: v for k, v in os.environ.items() if k != "LD_LIBRARY_PATH"}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if ".venv" not in p)
    return env


def test_import_and_run_in_plain_subprocess():
    out = subprocess.run([sys.executable, "-c", MPI_SCRIPT], env=clean_env(), capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "rank 0 of 1 natoms 256" in out.stdout


@pytest.mark.parametrize("imports", ["ljworkflow, lammps", "lammps, ljworkflow"])
def test_import_ljworkflow_makes_the_lammps_module_usable(imports):
    """A user's script mixing the two, in either order: libmpi loads at the import of lammps
    (or of ljworkflow, lammps already imported), so `lammps.lammps()` needs no LD_LIBRARY_PATH
    (without ljworkflow: "libmpi.so.12: cannot open shared object file"), and a script that
    imports ljworkflow alone does not load it."""
    script = (f"import {imports}\n"
              "lmp = lammps.lammps(cmdargs=['-log', 'none', '-screen', 'none'])\n"
              "lmp.command('units lj')\n"
              "print('version', lmp.version())\n"
              "lmp.close()\n")
    out = subprocess.run([sys.executable, "-c", script], env=clean_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) > 20200000  # a LAMMPS version date
    bare = subprocess.run([sys.executable, "-c", script.replace("ljworkflow", "json")], env=clean_env(),
                          capture_output=True, text=True, timeout=120)
    assert bare.returncode != 0 and "libmpi" in bare.stderr  # the test can fail: without the import it does
    alone = subprocess.run([sys.executable, "-c", "import ljworkflow; print(any('libmpi' in l for l in "
                            "open('/proc/self/maps')))"], env=clean_env(), capture_output=True, text=True, timeout=60)
    assert alone.stdout.strip() == "False"


def test_under_mpirun_two_ranks():
    cmd = [str(_runtime.executable("mpirun")), "-np", "2", sys.executable, "-c", MPI_SCRIPT]
    out = subprocess.run(cmd, env=clean_env(), capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    lines = sorted(line for line in out.stdout.splitlines() if line.startswith("rank"))
    assert [ln.split()[1:4] for ln in lines] == [["0", "of", "2"], ["1", "of", "2"]]
    pes = {ln.split()[-1] for ln in lines}
    assert len(pes) == 1  # both ranks agree on the reduced energy
    assert abs(float(pes.pop()) - fcc_lattice_sum(0.8442, 2.5)) < 1e-12


def fcc_lattice_sum(rho, rc):
    """Energy per atom of a perfect fcc LJ 12-6 crystal, plain-cut at rc (independent reference)."""
    import numpy as np

    a = (4 / rho) ** (1 / 3)
    k = np.arange(-4, 5)
    cells = np.array(np.meshgrid(k, k, k)).reshape(3, -1).T
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    r = np.linalg.norm((cells[:, None, :] + basis[None]).reshape(-1, 3) * a, axis=1)
    r = r[(r > 0) & (r < rc)]
    return 0.5 * np.sum(4 * (r**-12 - r**-6))


def test_ljw_info_lists_required_styles():
    exe = os.path.join(os.path.dirname(sys.executable), "ljw")
    out = subprocess.run([exe, "info", "--json"], env=clean_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["lammps"] >= 20250722 and info["lammps_mpi"] is True
    for style in ("pair table", "pair nm/cut", "pair dpd/tstat", "fix langevin", "fix wall/region",
                  "fix gravity", "fix deform"):
        assert info["styles"][style] is True, style
    assert "MPICH" in info["mpi"]


def test_threads_shared_among_the_ranks_of_a_node():
    """A process started by mpirun threads on its share of the cores (numpy chunks, KD queries,
    libigl): each of 2 ranks on this machine's n cores gets max(1, n // 2), a plain process n; a
    mesh's depth query then tells libigl as much (IGL_NUM_THREADS)."""
    script = ("import os, trimesh; from ljworkflow import _runtime, shapes as S; "
              "S.check_mesh(trimesh.creation.icosphere(1)).depth([[0, 0, 0]]); "
              "print('cores', _runtime.cores(), os.environ['IGL_NUM_THREADS'], flush=True)")
    n = len(os.sched_getaffinity(0))
    env = {k: v for k, v in clean_env().items() if k not in ("IGL_NUM_THREADS", *_runtime._LOCAL_RANKS)}
    plain = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert plain.returncode == 0, plain.stderr
    assert plain.stdout.split() == ["cores", str(n), str(n)]
    cmd = [str(_runtime.executable("mpirun")), "-np", "2", sys.executable, "-c", script]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    share = str(max(1, n // 2))
    assert sorted(out.stdout.splitlines()) == [f"cores {share} {share}"] * 2
