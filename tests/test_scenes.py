"""Scenes with real LAMMPS: damping, drops, compression, volume change, guard, resume, decks."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ljworkflow import analysis, scenes
from ljworkflow.errors import InvalidInput, UnstableSimulation
from ljworkflow.particles import read_data
from ljworkflow.rundir import read_status
from ljworkflow.units import Scales

SMALL = scenes.ObjectSpec(size=3.0)  # ~120 particles


def _fall(tmp_path, damping, name):
    sc = scenes.Scene(kind="fall", name=name, object=SMALL, damping=damping, minimize=False,
                      duration=0.02, outputs=scenes.Outputs(thermo_every=20))
    man = scenes.run(sc, tmp_path / name, overwrite=True)
    th = analysis.read_thermo(tmp_path / name)
    S = Scales.from_dict(man["scales"])
    return man, th["time"] * S.time, th["zcm"] * S.length


def test_free_fall_friction_keeps_g_langevin_drags_it(tmp_path):
    # pairwise friction conserves momentum: the centre of mass falls exactly at g
    man, t, z = _fall(tmp_path, scenes.Damping("friction", time=1e-4), "friction")
    assert man["status"] == "complete"
    assert abs(man["figures"]["g_error"]) < 1e-3
    # zero-temperature langevin is a drag -m v / damp on every particle: the fall follows
    # z(t) = z0 - g damp t + g damp^2 (1 - exp(-t/damp)), terminal velocity g damp
    damp = 0.01
    man, t, z = _fall(tmp_path, scenes.Damping("langevin", time=damp), "langevin")
    g = 9.81
    z_ref = analysis.langevin_fall(t, z[0], 0.0, g, damp)
    drop = z[0] - z
    assert np.max(np.abs((z - z_ref))) < 2e-3 * drop.max()  # the analytic drag formula, within 0.2 % of the fall
    # the apparent g of a parabola fit falls short of g by the analytic amount: measured 0.398 g
    # (damp = 0.01 s over a 0.02 s fall), the fit of the analytic curve agrees within 0.5 %
    fit_ref = analysis.free_fall(t, z_ref)["acceleration"]
    g_meas = man["figures"]["g_measured"]
    assert g_meas < 0.9 * g  # langevin drags the fall (by > 10 %)
    assert abs(g_meas / -fit_ref - 1) < 5e-3
    print(f"langevin damp {damp} s over {t[-1]:.3g} s: apparent g {g_meas:.4g} m/s^2 = {g_meas / g:.3f} g")


@pytest.fixture(scope="module")
def drops(tmp_path_factory):
    base = tmp_path_factory.mktemp("drops")
    obj = {k: replace(scenes.BUILTIN[f"drop-{k}"].object, size=4.0) for k in ("elastic", "plastic")}
    return {k: scenes.drop(None, kind=k, out=base / k, object=obj[k]) for k in ("elastic", "plastic")}


def test_drop_elastic_recovers_and_keeps_volume(drops):
    f = drops["elastic"]["figures"]
    assert drops["elastic"]["status"] == "complete"
    assert f["recovery_rmsd_ratio"] < 0.05  # shape recovered after contact removal (rigid alignment)
    assert f["volume_change_max_after_settle"] <= 0.02  # |dV|/V after the first contact settles
    assert abs(f["aspect_ratio_change"] - 1) < 0.05
    # the quench takes the ringing away: what is left is the set (measured 1.3e-5 of Rg, a stored
    # energy 1.7e-9 of the cohesive)
    assert f["set_rmsd_over_rg"] < 1e-3 and abs(f["set_energy_ratio"]) < 1e-6


def test_drop_plastic_keeps_a_permanent_deformation(drops):
    f = drops["plastic"]["figures"]
    assert drops["plastic"]["status"] == "complete"
    assert f["recovery_rmsd_ratio"] > 0.05
    assert f["aspect_ratio_change"] < 0.85  # flattened for good (gyration tensor: rotation-invariant)
    assert f["intact_fraction"] > 0.95 and f["regime"] == "plastic"
    # quenched, the set stays (measured 0.72 of Rg, 0.113 of the cohesive energy stored)
    assert f["set_rmsd_over_rg"] > 0.3 and f["set_energy_ratio"] > 0.01
    assert f["set_aspect_ratio_change"] == pytest.approx(f["aspect_ratio_change"], rel=0.02)


def test_compression_measures_young_and_poisson(tmp_path):
    # material calibrated by the targets stage to E[100] = 30 kPa; [100]-aligned fcc cubes of it
    # at 0.1 % strain (linear: at 1 % the lattice's own nonlinearity adds +0.02 to nu)
    from ljworkflow.targets import derive

    mat = derive(1e-3, young=3e4, modulus="100", rc=1.6 * 2e-3, density=1000.0)
    figs = {}
    for edge in (8, 11):
        spec = scenes.ObjectSpec(shape="cube", size=edge)
        sc = scenes.builtin("compress", object=spec)
        figs[edge] = scenes.run(sc, tmp_path / f"c{edge}", model=scenes.builtin_object(spec, mat), material=mat)["figures"]
    ref = figs[8]["reference"]
    for f in figs.values():
        # interior stress / strain: within 5 % of the target (measured +1.6 %, +0.6 %)
        assert f["young_modulus"] == pytest.approx(3e4, rel=0.05)
        assert abs(f["young_error"]) < 0.05  # same against the lattice sums of the run's pair
        # the plate force / cross-section includes the weaker surface layers of a small block:
        # measured -12 % at 8 spacings, -10 % at 11 (converging), so only a loose bound here
        assert -0.2 < f["young_plates_error"] < 0
    # Poisson ratio of the interior: the free faces' layers add a 1/L excess (0.3867 at 8 spacings,
    # 0.3794 at 11 vs nu[100] = C12/(C11+C12) = 0.3607); the 1/L limit of the two is the bulk's
    nu = analysis.finite_size_limit([8, 11], [figs[8]["poisson"], figs[11]["poisson"]])
    assert figs[8]["poisson"] > figs[11]["poisson"] > ref["poisson_100"]
    assert nu == pytest.approx(ref["poisson_100"], rel=0.05)  # measured -0.3 %


def test_indentation_is_a_static_equilibrium_under_a_sphere(tmp_path):
    # the built-in cube, a sphere a quarter of its width pressed one skin diameter deep
    man = scenes.run(scenes.builtin("indent"), tmp_path / "i")
    th, f = analysis.read_thermo(tmp_path / "i"), man["figures"]
    assert np.allclose(th["depth"][1:], np.linspace(0.25, 1.0, 4), rtol=1e-12)  # r0 = one skin diameter
    assert np.all(np.diff(th["f_indenter_z"]) > 0) and th["contacts"][-1] > th["contacts"][1] >= 1
    assert f["force_balance"] < 1e-6  # the sphere's load is the base's reaction: measured 3e-8
    width = np.ptp(scenes.builtin_object(scenes.ObjectSpec(shape="cube", size=8), man_material(man)).positions[:, :2], 0)
    assert man["derived"]["indenter_radius"] == pytest.approx(0.25 * width.min(), rel=1e-9)  # the default radius
    deck = (tmp_path / "i" / "in.lmp").read_text()
    assert "fix_modify      ljw_indenter energy yes" in deck  # minimised with the sphere's energy
    # refused before any run: a sphere deeper than its radius, one that misses, a 2D object
    with pytest.raises(InvalidInput, match="deeper than the indenter's radius"):
        scenes.run(scenes.builtin("indent", indenter_radius=1e-3, depth_steps=(5e-4, 1.2e-3)), tmp_path / "deep")
    ring = scenes.builtin_object(scenes.ObjectSpec(shape="cube", size=8), man_material(man))
    hole = ring.select(np.hypot(*(ring.positions[:, :2] - ring.positions[:, :2].mean(0)).T) > 5e-3)
    with pytest.raises(InvalidInput, match="misses the object"):
        scenes.run(scenes.builtin("indent", indenter_radius=2.5e-3), tmp_path / "miss", model=hole,
                   material=man_material(man))
    with pytest.raises(InvalidInput, match="2D indent"):
        scenes.run(scenes.builtin("indent", object=scenes.ObjectSpec(dimension=2)), tmp_path / "flat")
    assert not any((tmp_path / n).exists() for n in ("deep", "miss", "flat"))


def man_material(man):
    from ljworkflow.targets import Material

    return Material.from_dict(man["material"])


@pytest.mark.slow
def test_indentation_of_a_crystal_block_follows_hertz_exponent(tmp_path):
    # Hertz: F ~ d^1.5 for d << R on a half-space; a carved crystal block 32 skin diameters wide,
    # R = 4 skin radii, depths to 3 radii (measured: exponent 1.45, E* 39 % below the target's:
    # the carved surface is softer than the bulk, ~2 min)
    from ljworkflow import fill as F
    from ljworkflow import shapes as S

    res = F.fill(S.Block((0, 0, 0), (16e-3,) * 3), 0.5e-3, 1, "crystal", out=tmp_path / "box", progress=False)
    man = scenes.run(scenes.builtin("indent", indenter_radius=2e-3, depth_steps=tuple(np.linspace(0.1, 1, 8) * 1.5e-3)),
                     tmp_path / "i", model=res.released, material=res.material)
    assert 1.3 < man["figures"]["hertz_exponent"] < 1.7


def test_volume_change_reaches_the_target_ratio(tmp_path):
    man = scenes.run(scenes.builtin("volume-change", volume_ratio=1.3, object=scenes.ObjectSpec(size=4.0)),
                     tmp_path / "v")
    assert abs(man["figures"]["volume_ratio_error"]) < 0.02


def test_guard_stops_too_large_a_time_step(tmp_path):
    # no floor: the guard's own halt, reported at its step (one of the guard's check steps)
    sc = scenes.builtin("free-fall", dt_factor=8.0, object=scenes.ObjectSpec(size=3.0))
    with pytest.raises(UnstableSimulation) as info:
        scenes.run(sc, tmp_path / "u")
    err = info.value
    halt = re.search(r"Fix halt condition for fix-id ljw_\w+ met on step (\d+)", (tmp_path / "u" / "log.lammps").read_text())
    assert halt and err.step == int(halt.group(1)) > 0 and err.step % sc.guard_every == 0
    assert f"unstable simulation at step {err.step}:" in str(err)
    man = json.loads((tmp_path / "u" / "manifest.json").read_text())
    assert err.suggested_dt < man["derived"]["dt"]
    assert err.suggested_dt <= man["derived"]["dt_recommended"] * 1.0000001
    assert "reduce the time step" in str(err)
    assert read_status(tmp_path / "u")["status"] == "failed" and man["failed_step"] == err.step
    # a drop at 8x dt: a particle goes through the floor before the guard's check; LAMMPS names
    # no step, so the step is the last thermo row's and the message says it is a lower bound
    sc = scenes.builtin("drop-elastic", dt_factor=8.0, object=replace(scenes.BUILTIN["drop-elastic"].object, size=3.0))
    with pytest.raises(UnstableSimulation) as info:
        scenes.run(sc, tmp_path / "d")
    last = int(analysis.read_thermo(tmp_path / "d")["step"][-1])
    assert info.value.step == last and f"after step {last} (its last thermo row)" in str(info.value)
    assert "went through a floor" in str(info.value)


def test_inprocess_and_mpirun_give_the_same_trajectory(tmp_path):
    sc = scenes.builtin("drop-elastic", object=replace(scenes.BUILTIN["drop-elastic"].object, size=3.0),
                        duration=0.004, release=0.0)
    scenes.run(sc, tmp_path / "a", measure_figures=False)
    scenes.run(sc, tmp_path / "b", mpirun=True, ranks=1, measure_figures=False)
    scenes.run(sc, tmp_path / "c", ranks=2, measure_figures=False)
    a, b, c = (read_data(tmp_path / k / "final.data") for k in "abc")
    assert np.array_equal(a.positions, b.positions)  # same binary, same deck: bit for bit
    # 2 ranks sum forces in another order: round-off only (relative to the spacing)
    assert np.max(np.abs(a.positions - c.positions)) < 1e-8


def _ljw(*args, **kw):
    env = dict(os.environ)
    return subprocess.Popen([sys.executable, "-m", "ljworkflow.cli", *args], env=env, **kw)


def test_sigint_interrupts_and_resume_matches_the_uninterrupted_run(tmp_path):
    toml = tmp_path / "drop.toml"
    toml.write_text('kind = "drop"\nimpact_ratio = 0.05\nduration = 0.05\nrelease = 0.0\n'
                    '[object]\nsize = 4.0\nload_ratio = 0.002\n[outputs]\nrestart_every = 200\ndump_every = 100\n')
    full = tmp_path / "full"
    assert _ljw("run", str(toml), "--out", str(full)).wait() == 0
    part = tmp_path / "part"
    p = _ljw("run", str(toml), "--out", str(part))
    deadline = time.time() + 60
    while ((scenes.latest_restart(part) if part.exists() else None) or ("", 0))[1] < 400 and time.time() < deadline:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    assert p.wait(60) != 0
    assert read_status(part)["status"] == "interrupted"
    assert not (part / "final.data").exists()
    assert _ljw("run", "--resume", "--out", str(part)).wait() == 0
    assert read_status(part)["status"] == "complete"
    a, b = read_data(full / "final.data"), read_data(part / "final.data")
    # the restart rebuilds neighbour lists (another force summation order): round-off of
    # 1e-16 that the impact amplifies over ~10^3 steps; measured 3e-8 of a spacing, allowed 1e-6
    assert np.max(np.abs(a.positions - b.positions)) / (2 * a.radii[0]) < 1e-6
    fa, fb = (json.loads((d / "manifest.json").read_text())["figures"] for d in (full, part))
    for k in ("recovery_rmsd", "volume_change_max"):
        assert fb[k] == pytest.approx(fa[k], rel=1e-5)
    ta, tb = analysis.read_thermo(full), analysis.read_thermo(part)
    assert np.array_equal(ta["step"], tb["step"])
    steps_a = [s for s, *_ in analysis.frames(full)]
    steps_b = [s for s, *_ in analysis.frames(part)]
    assert steps_a == steps_b
    # the files themselves, not only their readers: no thermo row or dump frame repeated at the
    # restart step, the same rows as the uninterrupted run
    rows = [ln.split(",")[0] for ln in (part / "thermo.csv").read_text().splitlines() if ln[:1].isdigit()]
    assert len(rows) == len(set(rows)) == len(ta["step"])
    heads = [ln for ln in (part / "thermo.csv").read_text().splitlines() if ln and not ln[:1].isdigit()]
    assert len(heads) == 1  # one header line (the resumed deck appends without a title)
    assert (part / "traj.lammpstrj").read_text().count("ITEM: TIMESTEP") == len(steps_a)
    # restart files pruned to the newest restart_keep (3) in both runs
    for d in (full, part):
        kept = sorted(int(p.name.split(".")[1]) for p in d.iterdir() if re.fullmatch(r"restart\.\d+", p.name))
        assert len(kept) == 3 and kept[-1] == max(kept), kept


def test_prune_restarts_keeps_the_newest_and_the_protected(tmp_path):
    for step in (0, 200, 400, 600, 800, 1000):
        (tmp_path / f"restart.{step}").write_text("x")
    (tmp_path / "restart.400.partial").write_text("x")
    gone = scenes.prune_restarts(tmp_path, 2, protect=("restart.200",))
    assert sorted(gone) == ["restart.0", "restart.400", "restart.600"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["restart.1000", "restart.200", "restart.400.partial",
                                                           "restart.800"]
    assert scenes.latest_restart(tmp_path) == ("restart.1000", 1000)


def test_deck_only_is_standalone(tmp_path):
    out = tmp_path / "deck"
    p = _ljw("run", "drop-elastic", "--out", str(out), "--deck-only", "--np", "2", "--time", "00:10:00")
    assert p.wait() == 0
    assert read_status(out)["status"] == "prepared"
    assert (out / "submit.sh").exists()
    deck = (out / "in.lmp").read_text()
    for line in deck.splitlines():
        if line.startswith(("read_data", "read_restart")):
            assert (out / line.split()[1].strip('"')).exists()
    assert "dpd/tstat" in deck and "comm_modify     vel yes" in deck
    # the deck runs without Python, with bare lmp, from a copy elsewhere
    import shutil

    from ljworkflow import engine

    moved = tmp_path / "moved"
    shutil.copytree(out, moved)
    man = json.loads((moved / "manifest.json").read_text())
    assert man["derived"]["steps"] > 0
    engine.run_mpirun(moved, ranks=1)
    assert read_data(moved / "final.data", Scales.from_dict(man["scales"])).positions.shape[0] == man["derived"]["natoms"]


def test_scene_files_and_bad_input(tmp_path):
    for f in sorted((Path(__file__).parent.parent / "examples" / "scenes").glob("*.toml")):
        assert isinstance(scenes.load_scene(f), scenes.Scene)
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "drop"\nheigth = 1.0\n')
    with pytest.raises(InvalidInput, match="heigth"):
        scenes.load_scene(bad)
    bad.write_text('kind = "drop"\n[floor]\nstyle = "spring"\n')
    with pytest.raises(InvalidInput, match="wall/region"):
        scenes.load_scene(bad)
    with pytest.raises(InvalidInput, match="built-in"):
        scenes.resolve("no-such-scene")


@pytest.mark.parametrize("changes, field", [
    (dict(strain=0.0), "strain"),  # strain / rate: a division by zero
    (dict(strain_rate=0.0), "strain_rate"),
    (dict(guard_every=0), "guard_every"),  # would reach `fix halt 0`
    (dict(dt=0.0), "dt"),  # steps = duration / dt
    (dict(dt=float("nan")), "dt"),
    (dict(duration=-1.0), "duration"),
    (dict(dt_factor=float("inf")), "dt_factor"),
    (dict(height=-0.01), "height"),
    (dict(release=float("nan")), "release"),
    (dict(volume_ratio=0.0), "volume_ratio"),
    (dict(guard_displacement=0.0), "guard_displacement"),
    (dict(gravity=(0.0, 0.0, float("nan"))), "gravity"),
    (dict(outputs=dict(dump_every=0)), "outputs.dump_every"),
    (dict(outputs=dict(restart_keep=-1)), "outputs.restart_keep"),
    (dict(damping=dict(time=0.0)), "damping.time"),  # k_d = mu / time
    (dict(damping=dict(periods=0.0)), "damping.periods"),
    (dict(damping=dict(cutoff=1.0)), "damping.cutoff"),  # dpd/tstat weight zero at r0: gamma infinite
    (dict(damping=dict(seed=0)), "damping.seed"),
    (dict(object=dict(load_ratio=0.0)), "object.load_ratio"),  # stiffness = ... / load_ratio
    (dict(object=dict(stiffness=0.0)), "object.stiffness"),  # dt / sqrt(stiffness)
    (dict(object=dict(size=-2.0)), "object.size"),
    (dict(object=dict(particle_radius=float("nan"))), "object.particle_radius"),
    (dict(floor=dict(sigma=0.0)), "wall sigma"),
])
def test_bad_scene_values_fail_before_any_run(tmp_path, changes, field):
    # each value reaches a division or a deck line: InvalidInput names it and the fix, from the
    # TOML file as from Python, before a run directory exists
    subs = {"outputs": scenes.Outputs, "damping": scenes.Damping, "object": scenes.ObjectSpec, "floor": scenes.Wall}
    with pytest.raises(InvalidInput, match=re.escape(f"invalid {field} = ")) as info:
        kw = {k: subs[k](**v) if k in subs else v for k, v in changes.items()}
        scenes.run(scenes.builtin("compress", **kw), tmp_path / "run")
    assert "must be" in str(info.value)
    assert not (tmp_path / "run").exists()
    toml = "\n".join(f"{k} = {_toml(v)}" for k, v in changes.items() if k not in subs)
    toml += "".join(f"\n[{k}]\n" + "\n".join(f"{a} = {_toml(b)}" for a, b in v.items())
                    for k, v in changes.items() if k in subs)
    (tmp_path / "bad.toml").write_text('kind = "compress"\n' + toml + "\n")
    with pytest.raises(InvalidInput, match=re.escape(f"invalid {field} = ")):
        scenes.load_scene(tmp_path / "bad.toml")


def _toml(v) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(map(_toml, v)) + "]"
    return {"nan": "nan", "inf": "inf"}.get(repr(v), repr(v))


def test_non_integer_exponents_run_through_pair_tables(tmp_path):
    # a material solved from targets (n, m non-integer) goes through pair_style table + dpd/tstat
    from ljworkflow.targets import derive

    mat = derive(1e-3, young=2e4, n=10.5, m=5.25, eta_c=0.1, density=1000.0)
    spec = scenes.ObjectSpec(size=3.0)
    model = scenes.builtin_object(spec, mat)
    man = scenes.run(scenes.Scene(kind="fall", object=spec, minimize=False, duration=0.01), tmp_path / "t",
                     model=model, material=mat)
    deck = (tmp_path / "t" / "in.lmp").read_text()
    assert "hybrid/overlay table" in deck and (tmp_path / "t" / "pair.table").exists()
    assert abs(man["figures"]["g_error"]) < 1e-3


def test_moving_tool_pushes_the_object(tmp_path):
    # a spherical tool moving at prescribed speed along x hits a free object (no gravity):
    # momentum flows into the object and no particle ends inside the tool
    toml = tmp_path / "tool.toml"
    toml.write_text('kind = "relax"\ngravity = [0.0, 0.0, 0.0]\nduration = 0.15\nminimize = false\n'
                    '[object]\nsize = 3.0\n[damping]\nkind = "friction"\n'
                    '[[obstacles]]\nshape = "sphere"\ncenter = [-0.012, 0.0, 0.0]\nradius = 0.004\n'
                    'velocity = [0.1, 0.0, 0.0]\n[obstacles.wall]\nstyle = "harmonic"\n')
    sc = scenes.load_scene(toml)
    assert sc.obstacles[0].wall.style == "harmonic"
    man = scenes.run(sc, tmp_path / "t", measure_figures=False)
    S = Scales.from_dict(man["scales"])
    fin = read_data(tmp_path / "t" / "final.data", S)
    ref = read_data(tmp_path / "t" / "initial.data", S)
    assert "sphere" in (tmp_path / "t" / "in.lmp").read_text()
    vx = fin.velocities[:, 0].mean()
    assert vx > 0.02  # pushed along +x (the tool moves at 0.1 m/s)
    t_end = man["derived"]["steps"] * man["derived"]["dt"]
    centre = np.array([-0.012 + 0.1 * t_end, 0.0, 0.0]) + ref.positions.mean(axis=0)
    assert np.linalg.norm(fin.positions - centre, axis=1).min() > 0.004  # outside the tool


@pytest.mark.slow
def test_builtin_drops_at_default_size(tmp_path):
    # the scenes `ljw run drop-elastic|drop-plastic --out DIR` runs (767-particle ball)
    el = scenes.drop(None, kind="elastic", out=tmp_path / "e")["figures"]
    assert el["volume_change_max_after_settle"] <= 0.02 and el["recovery_rmsd_ratio"] < 0.05  # 0.24 %, 0.30 %
    pl = scenes.drop(None, kind="plastic", out=tmp_path / "p")["figures"]
    assert pl["regime"] == "plastic" and pl["aspect_ratio_change"] < 0.5  # 0.34: a pancake


def test_rotating_paddle_sweeps_the_object_its_way(tmp_path):
    # a paddle (cylinder along z, 10 mm off its pivot) turns at +10 rad/s about +z through the
    # pivot (-10 mm, 0, 0) and sweeps through a free ball (no gravity): the ball gains angular
    # momentum about the pivot with the paddle's sign and moves along the paddle's velocity
    toml = tmp_path / "paddle.toml"
    toml.write_text('kind = "relax"\ngravity = [0.0, 0.0, 0.0]\nduration = 0.15\nminimize = false\n'
                    '[object]\nsize = 3.0\n[damping]\nkind = "friction"\n'
                    '[[obstacles]]\nshape = "cylinder"\naxis = "z"\ncenter = [-0.010, -0.010, 0.0]\nradius = 0.002\n'
                    'angular_velocity = 10.0\nrotation_axis = [0.0, 0.0, 1.0]\npivot = [-0.010, 0.0, 0.0]\n'
                    '[obstacles.wall]\nstyle = "harmonic"\n')
    sc = scenes.load_scene(toml)
    man = scenes.run(sc, tmp_path / "p", measure_figures=False)
    assert " rotate v_ljw_tool0_angle " in (tmp_path / "p" / "in.lmp").read_text()
    S = Scales.from_dict(man["scales"])
    fin = read_data(tmp_path / "p" / "final.data", S)
    ref = read_data(tmp_path / "p" / "initial.data", S)
    c0 = ref.positions.mean(axis=0)
    pivot = c0 + [-0.010, 0.0, 0.0]
    r = fin.positions - pivot
    lz = np.sum(fin.masses * (r[:, 0] * fin.velocities[:, 1] - r[:, 1] * fin.velocities[:, 0]))
    # the paddle's own angular momentum scale: the ball's mass at the paddle's arm and speed
    lz_scale = fin.masses.sum() * 0.010 * (10.0 * 0.010)
    assert lz > 0.05 * lz_scale  # same sign as the paddle's rotation, and not a graze
    # radians: the paddle turned 1.5 rad (86 deg) and the ball ended outside it
    t_end = man["derived"]["steps"] * man["derived"]["dt"]
    phi = 10.0 * t_end
    paddle = pivot + 0.010 * np.array([np.sin(phi), -np.cos(phi), 0.0])
    d = np.linalg.norm((fin.positions - paddle)[:, :2], axis=1)
    assert d.min() > 0.002
    shift = fin.positions.mean(axis=0) - c0
    assert shift[0] > 0 and shift[1] > 0  # pushed along the sweep (+x, then +y)
    print(f"L_z / scale = {lz / lz_scale:.3f}, centroid shift {shift * 1e3} mm, closest to the paddle {d.min() * 1e3:.2f} mm")


def test_2d_drops_hexagonal_disc(tmp_path):
    # dimension 2: a hexagonal disc (lattice.default_packing(2)) of 91 particles dropped in the
    # x-y plane; the "volume" series is the area inside the outline (analysis.area)
    res = {}
    for kind in ("elastic", "plastic"):
        obj = replace(scenes.BUILTIN[f"drop-{kind}"].object, size=5.0, dimension=2)
        res[kind] = scenes.drop(None, kind=kind, out=tmp_path / kind, object=obj, gravity=(0.0, -9.81, 0.0))
    deck = (tmp_path / "elastic" / "in.lmp").read_text()
    assert "dimension       2" in deck and "boundary        m m p" in deck and "enforce2d" in deck
    S = Scales.from_dict(res["elastic"]["scales"])
    fin = read_data(tmp_path / "elastic" / "final.data", S)
    assert fin.dimension == 2 and np.all(fin.positions[:, 2] == 0) and np.all(fin.velocities[:, 2] == 0)
    el, pl = res["elastic"]["figures"], res["plastic"]["figures"]
    assert el["volume_method"].startswith("area")
    # measured: elastic RMSD 0.4 % of the size, |dA|/A <= 0.6 %; plastic RMSD 45 %, aspect 0.20
    assert el["regime"] == "elastic" and el["recovery_rmsd_ratio"] < 0.05
    assert el["volume_change_max_after_settle"] <= 0.02
    assert pl["regime"] == "plastic" and pl["aspect_ratio_change"] < 0.5 and pl["intact_fraction"] > 0.95
    with pytest.raises(InvalidInput, match="x-y plane"):
        scenes.prepare(scenes.builtin("drop-elastic", object=replace(obj, size=2.0)), tmp_path / "bad")
    # the vertical of the plane is y: a 2D free fall keeps g (measured error 4e-12)
    ff = scenes.run(scenes.builtin("free-fall", object=scenes.ObjectSpec(size=3.0, dimension=2),
                                   gravity=(0.0, -9.81, 0.0), duration=0.01), tmp_path / "fall")
    assert abs(ff["figures"]["g_error"]) < 1e-6


def test_sigkill_soak_resumes_to_the_uninterrupted_run(tmp_path):
    """Issue 27 item 7: the same drop (2,150 steps) killed with SIGKILL three times (no handler runs: at a
    random moment after each restart threshold, a restart file possibly half written), resumed
    after each kill with ``ljw run --resume``.  Each kill reads back as ``interrupted``; the end
    is the uninterrupted run's (positions to 1e-6 of a spacing, the same thermo rows and frames,
    none repeated)."""
    toml = tmp_path / "drop.toml"
    toml.write_text('kind = "drop"\nimpact_ratio = 0.05\nduration = 0.05\nrelease = 0.0\n'
                    '[object]\nsize = 4.0\nload_ratio = 0.002\n[outputs]\nrestart_every = 200\ndump_every = 100\n')
    full = tmp_path / "full"
    assert _ljw("run", str(toml), "--out", str(full)).wait() == 0
    last_step = int(analysis.read_thermo(full)["step"][-1])
    rng = np.random.default_rng(27)
    part = tmp_path / "part"
    p = _ljw("run", str(toml), "--out", str(part))
    kills = 0
    for threshold in (200, 600, 1000):
        if threshold >= last_step:
            break
        deadline = time.time() + 120
        while ((scenes.latest_restart(part) if part.exists() else None) or ("", 0))[1] < threshold \
                and p.poll() is None and time.time() < deadline:
            time.sleep(0.02)
        if p.poll() is not None:
            break  # it finished first: nothing left to kill
        time.sleep(float(rng.uniform(0.0, 0.3)))
        p.send_signal(signal.SIGKILL)
        p.wait(60)
        kills += 1
        assert read_status(part)["status"] == "interrupted"
        assert not (part / "final.data").exists()
        p = _ljw("run", "--resume", "--out", str(part))
    assert p.wait(300) == 0 and kills >= 2, (kills, last_step)
    assert read_status(part)["status"] == "complete"
    a, b = read_data(full / "final.data"), read_data(part / "final.data")
    assert np.max(np.abs(a.positions - b.positions)) / (2 * a.radii[0]) < 1e-6
    ta, tb = analysis.read_thermo(full), analysis.read_thermo(part)
    assert np.array_equal(ta["step"], tb["step"])
    assert [s for s, *_ in analysis.frames(full)] == [s for s, *_ in analysis.frames(part)]
    rows = [ln.split(",")[0] for ln in (part / "thermo.csv").read_text().splitlines() if ln[:1].isdigit()]
    assert len(rows) == len(set(rows)) == len(ta["step"])


def test_a_built_in_name_is_not_shadowed_by_a_run_directory_of_it(tmp_path, monkeypatch):
    """`ljw run cut --out cut` then `ljw run cut --out cut2` in the same folder: the second once
    read the directory ``cut`` as a scene file ("Is a directory").  A directory is never a scene
    file; a file is."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cut").mkdir()
    assert scenes.resolve("cut").kind == "cut"
    (tmp_path / "relax").write_text('kind = "drop"\n')
    assert scenes.resolve("relax").kind == "drop"
