"""Frames from LAMMPS dumps (MDAnalysis), data files and run directories; per-frame series; CLI."""

import csv
import json

import numpy as np
import pytest
import trimesh

import reference_fills as rf
from ljworkflow.cli import main
from ljworkflow.engine import Simulation
from ljworkflow.errors import InvalidInput
from ljworkflow.particles import ParticleModel, write_data
from ljworkflow.skin import skin_ids
from ljworkflow.trajectory import Trajectory, surface_series
from ljworkflow.units import Scales

SC = Scales(length=1e-3, energy=1e-6, mass=1e-6)  # a millimetre-sized particle


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A real LAMMPS run: a ball of particles dumped every 10 steps while it drifts (3 frames)."""
    d = tmp_path_factory.mktemp("run")
    p = rf.dense_fill(rf.sphere(8.0), 1.0)
    model = ParticleModel(p * SC.length, SC.length, 1, SC.mass, velocities=np.tile([1e-3, 0, 0], (len(p), 1)),
                          box=np.array([[-20, -20, -20], [30, 20, 20]]) * SC.length)
    write_data(model, d / "ball.data", SC)
    with Simulation(d) as sim:
        sim.commands("units lj\natom_style sphere\nboundary f f f\nread_data ball.data\n"
                     "pair_style zero 3.0\npair_coeff * *\nfix 1 all nve\n"
                     "dump 1 all custom 10 dump.lammpstrj id type x y z vx vy vz radius\n")
        sim.run(20)
    (d / "manifest.json").write_text(json.dumps({"scales": SC.to_dict(), "dt": 0.005,
                                                         "material": {"radii": [SC.length]}}))
    return d, model


def test_dump_frames_lazy_si(run):
    d, model = run
    t = Trajectory(d)
    assert t.kind == "dump" and len(t) == 3
    f0, f2 = t[0], t[-1]
    assert f2.timestep == 20 and f2.time == pytest.approx(20 * 0.005 * SC.time)
    assert np.array_equal(f0.model.ids, model.ids)
    assert np.allclose(f0.model.positions, model.positions, rtol=0, atol=1e-8)  # MDAnalysis: float32
    assert np.allclose(f0.model.radii, SC.length)
    # the drift in SI: v t = 1e-3 m/s * 20 steps * dt
    dx = f2.model.positions[:, 0] - f0.model.positions[:, 0]
    assert np.allclose(dx, 1e-3 * f2.time, rtol=1e-3)
    # skin is translation invariant along the run
    assert np.array_equal(skin_ids(f0.model), skin_ids(f2.model))


def test_data_file_and_manifest_radius_fallback(run, tmp_path):
    d, model = run
    t = Trajectory(d / "ball.data")
    assert t.kind == "data" and len(t) == 1
    assert np.allclose(t[0].model.positions, model.positions)
    # a dump without radius: per-type radii from the manifest (material -> radii, metres)
    src = (d / "dump.lammpstrj").read_text().replace(" radius", "")
    rows = [" ".join(line.split()[:-1]) if len(line.split()) == 9 else line for line in src.splitlines()]
    (tmp_path / "dump.lammpstrj").write_text("\n".join(rows) + "\n")
    with pytest.raises(InvalidInput, match="radius"):
        Trajectory(tmp_path / "dump.lammpstrj")
    (tmp_path / "manifest.json").write_text(json.dumps({"scales": SC.to_dict(), "material": {"radii": [2e-3]}}))
    f = Trajectory(tmp_path / "dump.lammpstrj")[0]
    assert np.allclose(f.model.radii, 2e-3)


def test_bad_dumps(tmp_path):
    head = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\nITEM: ATOMS {cols}\n"
    (tmp_path / "a.lammpstrj").write_text(head.format(n=1, cols="id type x y radius") + "1 1 0 0 1\n")
    with pytest.raises(InvalidInput, match="x y z"):
        Trajectory(tmp_path / "a.lammpstrj")
    (tmp_path / "b.lammpstrj").write_text(head.format(n=2, cols="id type x y z radius") + "1 1 0 0 0 1\n2 1 nan 0 0 1\n")
    with pytest.raises(InvalidInput, match="finite"):
        Trajectory(tmp_path / "b.lammpstrj")[0]
    (tmp_path / "c.lammpstrj").write_text(head.format(n=1, cols="id type x y z radius") + "1 1 0 0 0 1\n")
    with pytest.raises(InvalidInput, match="2 particles"):
        skin_ids(Trajectory(tmp_path / "c.lammpstrj")[0].model)
    with pytest.raises(InvalidInput, match="frame"):
        Trajectory(tmp_path / "c.lammpstrj")[5]
    with pytest.raises(InvalidInput, match="does not exist"):
        Trajectory(tmp_path / "nope")
    (tmp_path / "e.lammpstrj").write_text(head.format(n=0, cols="id type x y z radius"))
    with pytest.raises(InvalidInput, match="empty"):
        Trajectory(tmp_path / "e.lammpstrj")[0]


def test_series_csv_and_meshes(run, tmp_path):
    d, _ = run
    rows = surface_series(Trajectory(d), tmp_path / "series.csv", mesh_dir=tmp_path / "meshes")
    back = list(csv.DictReader(open(tmp_path / "series.csv")))
    assert len(back) == 3 and [int(r["timestep"]) for r in back] == [0, 10, 20]
    V = [float(r["volume_m3"]) for r in back]
    assert np.ptp(V) / V[0] < 1e-6  # a rigid drift keeps the volume
    # dilated-mesh volume near the input ball's (R = 8 mm) within the reference fill's deficit
    assert V[0] == pytest.approx(4 / 3 * np.pi * (8e-3) ** 3, rel=0.08)
    m = trimesh.load(tmp_path / "meshes" / "frame_00002.ply")
    assert m.is_watertight and m.volume == pytest.approx(V[2], rel=1e-6)
    assert all(r["closed"] for r in rows)


def test_cli_skin_and_mesh(run, tmp_path, capsys):
    d, _ = run
    assert main(["skin", str(d), "--frame", "0", "--out", str(tmp_path / "ids.txt")]) == 0
    ids = np.loadtxt(tmp_path / "ids.txt", dtype=int)
    assert np.array_equal(ids, skin_ids(Trajectory(d)[0].model))
    for method in ("triples", "implicit"):
        out = tmp_path / f"{method}.ply"
        assert main(["mesh", str(d), "--method", method, "--out", str(out)]) == 0
        m = trimesh.load(out)
        assert m.is_watertight and m.volume == pytest.approx(4 / 3 * np.pi * (8e-3) ** 3, rel=0.08)  # SI, m^3
    # bad input is a clear error, exit status 2
    assert main(["mesh", str(tmp_path / "missing"), "--out", str(tmp_path / "x.ply")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_torn_mesh_suggests_implicit(tmp_path, capsys):
    p = rf.dense_fill(rf.sphere(8.0), 1.0)
    p = p[np.random.default_rng(2).random(len(p)) > 0.5]
    write_data(ParticleModel(p, 1.0, 1, 1.0), tmp_path / "torn.data", Scales())
    assert main(["mesh", str(tmp_path / "torn.data"), "--method", "triples", "--out", str(tmp_path / "t.ply")]) == 0
    assert "--method implicit" in capsys.readouterr().err
    assert main(["mesh", str(tmp_path / "torn.data"), "--method", "triples", "--require-closed", "--out",
                 str(tmp_path / "u.ply")]) == 2
    assert "implicit" in capsys.readouterr().err
