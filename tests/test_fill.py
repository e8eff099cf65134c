"""Fills through LAMMPS: the issue's accuracy figures on small instances, the run directory
contract, the standalone deck, input checks and the failure modes that must be detected."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from ljworkflow import fill as F
from ljworkflow import shapes as S
from ljworkflow.filling import candidates as fcand
from ljworkflow.filling import grow as fgrow
from ljworkflow.filling import plan as fplan
from ljworkflow.filling import polish as fpolish
from ljworkflow.filling import run as frun
from ljworkflow.filling import walls as fwalls
from ljworkflow.errors import InvalidInput, UnderResolved
from ljworkflow.particles import read_data
from ljworkflow.units import Scales

R_SKIN = 0.001  # 1 mm skin particles


@pytest.fixture(scope="module")
def sphere_fill(tmp_path_factory):
    out = tmp_path_factory.mktemp("fill") / "sphere"
    return F.fill(S.Sphere((0, 0, 0), 10 * R_SKIN), R_SKIN, 1, "growth", out=out, progress=False, samples=8000)


def test_growth_fill_meets_the_figures(sphere_fill):
    a = sphere_fill.accuracy
    assert a["misses"] == [], a["misses"]
    assert a["centres_outside"] == 0
    assert a["deep_hole"]["max"] <= 2.2 and a["coverage"]["p99"] <= 0.75 and a["outer_gap"]["max"] <= 0.25
    # a random close packing of equal spheres: 0.55 .. 0.74 (fcc); growth gives ~0.63
    assert 0.55 < a["packing_fraction"] < 0.74
    assert 8 < a["mean_coordination"] < 13


def test_growth_ends_at_a_quiet_sweep(sphere_fill):
    """The sweeps stop at the first whose creations (with its fronts) are below GROWTH_QUIET of the
    layer; every sweep before it created more; the manifest lists them (rounds.sweeps)."""
    rounds = json.loads((sphere_fill.run_dir / "manifest.json").read_text())["rounds"]
    gains = rounds["sweeps"]["1"]
    size = np.cumsum(gains)
    assert size[-1] == rounds["per_layer"]["1"]  # every particle grown is counted once
    assert len(gains) >= 3 and gains[-1] < F.GROWTH_QUIET * size[-1]
    assert all(gains[i] >= F.GROWTH_QUIET * size[i] for i in range(1, len(gains) - 1)), gains


def test_run_directory_contract(sphere_fill):
    d = sphere_fill.run_dir
    m = json.loads((d / "manifest.json").read_text())
    assert m["status"] == "complete" and m["kind"] == "fill"
    assert {"scales", "material", "accuracy", "plan", "estimate"} <= set(m)
    assert Scales.from_dict(m["scales"]) == sphere_fill.material.scales
    model = read_data(d / "object.data", Scales.from_dict(m["scales"]))
    assert len(model) == m["natoms"] and set(model.types) == {1}
    np.testing.assert_allclose(model.radii, R_SKIN, rtol=1e-12)
    np.testing.assert_allclose(model.masses, sphere_fill.material.masses[0], rtol=1e-12)
    # the fill returns object.data as written (from the polish's last read of it), to the bit
    for name in ("ids", "types", "positions", "radii", "masses", "velocities", "box"):
        assert np.array_equal(getattr(sphere_fill.model, name), getattr(model, name)), name
    back = F.load_fill(d)
    assert len(back.model) == len(sphere_fill.model) and back.accuracy == m["accuracy"]
    assert "fix             ljw_wall1 ljw_t1 wall/region" in (d / "in.lmp").read_text()


def test_standalone_deck_reproduces_the_relaxation(sphere_fill, tmp_path):
    """in.lmp rerun by the lmp executable (no Python) from grown.data gives the same object.data."""
    import shutil
    import subprocess

    from ljworkflow import _runtime

    for f in ("in.lmp", "grown.data", "pair.table"):
        if (sphere_fill.run_dir / f).exists():
            shutil.copy(sphere_fill.run_dir / f, tmp_path / f)
    out = subprocess.run([str(_runtime.executable("lmp")), "-in", "in.lmp"], cwd=tmp_path,
                         env=_runtime.subprocess_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "LJW-END" in out.stdout
    a = read_data(tmp_path / "object.data").positions
    b = read_data(sphere_fill.run_dir / "object.data").positions
    assert np.abs(a - b).max() < 1e-6


def test_growth_fill_stays_whole_when_minimised_further(sphere_fill, tmp_path):
    """A growth fill's random packing keeps compacting under relaxation and opens voids where it
    does; the sweeps minimise it (CG) so those voids show and get filled while it grows.  The
    standalone deck minimised 100x tighter (energy tolerance 1e-8, up to 2000 iterations) must
    then open no deep hole, keep every centre inside and not collapse."""
    import re
    import shutil

    from ljworkflow.engine import Simulation

    for f in ("grown.data", "pair.table"):
        if (sphere_fill.run_dir / f).exists():
            shutil.copy(sphere_fill.run_dir / f, tmp_path / f)
    deck = (sphere_fill.run_dir / "in.lmp").read_text()
    deck, n = re.subn(r"(?m)^minimize .*$", "minimize        1e-08 0.0 2000 20000", deck)
    assert n == 1
    (tmp_path / "in.lmp").write_text(deck)
    with Simulation(tmp_path) as sim:
        sim.file("in.lmp")
    tight = read_data(tmp_path / "object.data", sphere_fill.material.scales)
    a = F.accuracy(S.Sphere((0, 0, 0), 10 * R_SKIN), tight, sphere_fill.plan, samples=8000)
    assert a["centres_outside"] == 0 and a["deep_hole"]["max"] <= F.TARGETS["deep_hole"], a["deep_hole"]
    # the random packing still creeps (median 0.01 r here, 0.08 r at 14 r): no collapse
    moved = np.linalg.norm(tight.positions - sphere_fill.model.positions, axis=1)
    assert np.median(moved) < 0.25 * R_SKIN, np.percentile(moved, [50, 99])


def test_lattice_fill_meets_the_figures(tmp_path):
    res = F.fill(S.Sphere((0, 0, 0), 8 * R_SKIN), R_SKIN, 1, "lattice", out=tmp_path / "lat", progress=False,
                 samples=8000)
    a = res.accuracy
    assert a["misses"] == [], a["misses"]
    assert a["packing_fraction"] > 0.6  # fcc interior, growth only along the surface


def test_a_missed_figure_says_where(tmp_path):
    """A missed figure names where it is missed: sink the outermost particle of a fill by 0.6
    radius; the outer-layer figure must count it and point at it, and the message say where.
    (Sunk by a whole radius, it is as far from the surface above it as its neighbours in the
    sheet are, and whether any sample has it nearest depends on the last bit of the fill.)"""
    import dataclasses

    shape = S.Sphere((0, 0, 0), 8 * R_SKIN)
    f = F.fill(shape, R_SKIN, 1, "lattice", out=tmp_path / "f", progress=False, samples=4000)
    assert f.accuracy["outer_gap"]["worst"] == [] and f.accuracy["outer_gap"]["above_target"] == 0
    x = f.model.positions.copy()
    i = int(np.argmin(shape.depth(x)))
    x[i] *= 1 - 0.6 * R_SKIN / np.linalg.norm(x[i])  # 0.6 radius deeper, under a hole in the sheet
    a = F.accuracy(shape, dataclasses.replace(f.model, positions=x), f.plan, samples=8000)
    worst = a["outer_gap"]["worst"]
    assert a["outer_gap"]["above_target"] == 1 and len(worst) == 1
    np.testing.assert_allclose(worst[0]["at"], x[i], atol=1e-12)
    assert 0.27 < worst[0]["value"] < 0.35  # ~0.3 skin diameters: its sphere 0.6 r below the surface
    miss = [m for m in F.acceptance(a) if m.startswith("outer layer")]
    assert miss and "1 above; worst at" in miss[0], F.acceptance(a)


def test_polish_finds_a_sunk_skin_particle_and_where_it_fits(sphere_fill):
    """The skin's polish (_sunk_skin): sink one outermost particle of a fill by 0.7 r (under its
    sheet hole, like those the relaxation leaves); it must be the only one found, and go back
    onto the contact surface (depth r) with room (>= POLISH_ROOM spacings from every other)."""
    from scipy.spatial import cKDTree

    shape = S.Sphere((0, 0, 0), 10 * R_SKIN)
    x = sphere_fill.model.positions.copy()
    spacing = sphere_fill.material.extras["spacing_over_r0"] * sphere_fill.material.pair(1, 1).r0
    surface = fpolish.polish_samples(shape, 20000, seed=3)
    skin = np.ones(len(x), bool)
    assert fpolish.sunk_skin(shape, x, skin, R_SKIN, spacing, surface)[0] == 0  # the fill itself: none
    i = int(np.argmin(shape.depth(x)))
    x[i] *= 1 - 0.7 * R_SKIN / np.linalg.norm(x[i])
    count, up, raised, gone = fpolish.sunk_skin(shape, x, skin, R_SKIN, spacing, surface)
    assert count == 1 and up.tolist() == [i] and len(gone) == 0
    np.testing.assert_allclose(shape.depth(raised), R_SKIN, rtol=1e-9)
    assert cKDTree(np.delete(x, i, axis=0)).query(raised)[0][0] >= F.POLISH_ROOM * spacing


def test_clipped_lattice_alone_misses_the_coverage():
    """The reference the issue quotes: an fcc lattice merely clipped leaves ~1.5 r at the surface."""
    shape = S.Sphere((0, 0, 0), 10.0)
    p = fgrow.oriented_lattice(*shape.bounds, 2.0, 3, np.random.default_rng(1))
    p = p[shape.depth(p) >= 1.0]
    from ljworkflow.particles import ParticleModel

    model = ParticleModel(p, 1.0, 1, 1.0)
    a = F.accuracy(shape, model, F.LayerPlan((1.0,)), samples=5000)
    assert a["coverage"]["p99"] > 1.0
    assert any("coverage" in m for m in F.acceptance(a))


def _two_layers_met(res, shape):
    """A two-layer fill's figures: both layers, each of its own type and radius (skin R_SKIN,
    kernel 2 R_SKIN), every acceptance figure met, no centre outside, the kernel inside its
    separation, the separation's wall particles written (meshes, polygons)."""
    a, m = res.accuracy, res.model
    assert res.plan.radii == pytest.approx((R_SKIN, 2 * R_SKIN)) and len(res.plan.depths) == 1
    assert set(a["per_layer"]) == {1, 2} and a["per_layer"][2] >= 5, a["per_layer"]
    for k, r in enumerate(res.plan.radii):
        assert np.all(m.radii[m.types == k + 1] == pytest.approx(r, rel=1e-12))
    assert a["misses"] == [], a["misses"]
    assert a["centres_outside"] == 0 and shape.depth(m.positions).min() > 0
    assert shape.depth(m.positions[m.types == 2]).min() > res.plan.depths[0]
    boundary = json.loads((res.run_dir / "manifest.json").read_text())["boundary"]
    assert boundary["kind"] == "wall particles" and len(boundary["per_surface"]) == 2, boundary
    assert (res.run_dir / "separations.data").exists()


def test_two_layer_mesh_fill_meets_the_figures(tmp_path):
    """A two-layer fill of a mesh end to end (icosphere of 10 r: ~620 skin, ~6 kernel particles, ~5 s)."""
    mesh = S.check_mesh(trimesh.creation.icosphere(3, radius=10 * R_SKIN))
    res = F.fill(mesh, R_SKIN, 2, "growth", out=tmp_path / "mesh2", progress=False, samples=4000)
    _two_layers_met(res, mesh)


def test_two_layer_polygon_fill_meets_the_figures(tmp_path):
    """A two-layer 2D fill end to end: a 40 x 36 r gabled plate with a square hole (~230 skin,
    ~25 kernel particles, ~2 s)."""
    a = 40 * R_SKIN
    outer = np.array([[0, 0], [1, 0], [1, 0.75], [0.5, 0.9], [0, 0.75]]) * a
    hole = np.array([[0.2, 0.2], [0.2, 0.4], [0.4, 0.4], [0.4, 0.2]]) * a
    pg = S.Polygon(outer, (hole,))
    res = F.fill(pg, R_SKIN, 2, "growth", out=tmp_path / "pg2", progress=False, samples=4000)
    assert res.model.dimension == 2 and np.all(res.model.positions[:, 2] == 0)
    _two_layers_met(res, pg)


def test_fill_takes_ranks(monkeypatch, tmp_path):
    """``ranks`` (the CLI's --np) reaches the run; by default 1 below PARALLEL_FROM particles."""
    seen = []

    def stop(job):  # the run itself is not needed: its job tells the ranks
        seen.append(job.ranks)
        raise KeyError("stop")

    monkeypatch.setattr(frun, "_run_fill", stop)
    shape = S.Sphere((0, 0, 0), 4 * R_SKIN)
    for k, ranks in enumerate((3, None)):
        with pytest.raises(KeyError):
            F.fill(shape, R_SKIN, out=tmp_path / f"r{k}", progress=False, ranks=ranks)
    assert seen == [3, 1]


def test_polygon_fill_2d(tmp_path):
    t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t)])
    pg = S.Polygon(ring * 12 * R_SKIN, (ring[::-1] * 4 * R_SKIN + [3 * R_SKIN, 0],))
    res = F.fill(pg, R_SKIN, 1, "growth", out=tmp_path / "pg", progress=False, samples=4000)
    a = res.accuracy
    assert res.model.dimension == 2 and np.all(res.model.positions[:, 2] == 0)
    assert a["centres_outside"] == 0 and a["deep_hole"]["max"] <= 2.2
    assert a["coverage"]["p99"] <= 0.75, a
    assert (res.run_dir / "walls.data").exists()


@pytest.mark.parametrize("method", ("growth", "lattice"))  # held by walls
def test_sharp_corners_in_2d_are_reached(tmp_path, method):
    """A 90-degree convex corner in 2D, where a particle must touch both walls.  Grown from
    elsewhere, the corner's two neighbours can jam its site (both ~0.7 a from it) and leave
    the corner bare: coverage p99 1.2-1.3 r on this small rectangle in 2 or 3 seeds of 6, the
    outcome moving with any change of the trajectory.  The skin is seeded in the corners
    (Polygon.corner_sites): every seed of 0-5 must meet every figure, the worst covered
    point within 0.75 r (measured 0.45-0.72 r).  The lattice fill, too (before: 2 of 3 seeds
    missed the coverage; relaxing only the part near the walls opened a 2.39 r hole)."""
    pg = S.Polygon(np.array([[0, 0], [24, 0], [24, 16], [0, 16]]) * R_SKIN)
    accs = [F.fill(pg, R_SKIN, 1, method, out=tmp_path / f"sq{seed}", progress=False, samples=4000,
                   seed=seed).accuracy for seed in range(6)]
    assert all(not a["misses"] for a in accs), [a["misses"] for a in accs]
    assert max(a["coverage"]["max"] for a in accs) < 0.75, [a["coverage"]["max"] for a in accs]


def test_polygon_corner_sites_touch_both_walls():
    """Convex corners only (a hole's corners are reflex for the material), each site one inset
    from both of its edges: depth = inset, and for a right angle the corner plus (r, r)."""
    pg = S.Polygon(np.array([[0, 0], [24, 0], [24, 16], [0, 16]]),
                   holes=(np.array([[8, 6], [8, 10], [12, 10], [12, 6]]),))
    sites = pg.corner_sites(1.0)
    np.testing.assert_allclose(sorted(map(tuple, sites)), [(1, 1, 0), (1, 15, 0), (23, 1, 0), (23, 15, 0)])
    tri = S.Polygon(np.array([[0, 0], [10, 0], [0, 10]]))
    np.testing.assert_allclose(tri.depth(tri.corner_sites(0.5)), 0.5, atol=1e-12)
    assert len(S.Polygon(np.array([[0, 0], [10, 0], [10, 10], [5, 10.01], [0, 10]])).corner_sites(1.0)) == 4


def test_estimate_refuses_big_fills(tmp_path):
    with pytest.raises(InvalidInput, match="particles"):
        F.fill(S.Sphere((0, 0, 0), 0.1), 0.0005, out=tmp_path / "big", progress=False)
    assert not (tmp_path / "big").exists()


def test_estimate_is_close_to_the_count(sphere_fill):
    m = json.loads((sphere_fill.run_dir / "manifest.json").read_text())
    est = m["estimate"]["total"]
    # estimate = close packing; growth packs ~0.63 / 0.74 of it
    assert 0.75 * est < len(sphere_fill.model) <= 1.05 * est


def test_shape_thinner_than_a_particle_is_refused(tmp_path):
    with pytest.raises(UnderResolved, match="thick"):
        F.fill(S.Block((0, 0, 0), (0.01, 0.01, 0.0015)), R_SKIN, out=tmp_path / "thin", progress=False)


def test_wrong_mesh_scale_is_detected(tmp_path):
    """A mesh in mm read as metres with a 1 mm radius is fine; read as mm with 1 m radius is not."""
    mesh = S.check_mesh(trimesh.creation.icosphere(2, radius=5.0))  # "5 mm" sphere, unscaled
    with pytest.raises(UnderResolved, match="mesh units"):
        F.fill(mesh.scaled(0.001), 0.01, out=tmp_path / "scale", progress=False)


def test_thin_fin_is_reported_in_the_manifest(tmp_path):
    shape = S.read_shape(__import__("pathlib").Path(__file__).resolve().parent.parent / "examples/shapes/fin.toml")
    plan = F.LayerPlan((0.001,))
    weak = S.under_resolved(shape, plan.radii[0])
    fin = [w for w in weak if w.kind == "thin material" and w.hi[0] > 0.029]  # reaches the fin's tip
    assert fin and fin[0].thickness < 2 * plan.radii[0]  # thinner than a particle diameter


def test_layer_plan_defaults_and_checks():
    p = F.LayerPlan.default(0.001, 3)
    assert p.radii == (0.001, 0.002, 0.004)
    assert p.depths == pytest.approx((0.004, 0.012))
    assert p.band(2) == (pytest.approx(0.012), math.inf)
    fitted, notes = p.fitted(0.010)  # a 20 mm thick shape holds the skin and layer 1 only
    assert fitted.layers == 2 and notes
    with pytest.raises(InvalidInput, match="thickness"):
        F.LayerPlan((0.001, 0.002), (0.001,))
    with pytest.raises(InvalidInput, match="increasing"):
        F.LayerPlan((0.002, 0.001), (0.004,))


def test_cli_fill(tmp_path, capsys):
    from ljworkflow.cli import main

    desc = tmp_path / "ball.toml"
    desc.write_text("length_unit = 0.001\n[shape]\nsphere = {center = [0, 0, 0], radius = 7}\n")
    rc = main(["fill", str(desc), "--radius", "0.001", "--out", str(tmp_path / "cli"), "--quiet"])
    m = json.loads((tmp_path / "cli" / "manifest.json").read_text())
    assert m["status"] == "complete" and m["accuracy"]["centres_outside"] == 0
    assert rc == (0 if m["accepted"] else 3) and m["accepted"] == (not m["missed"])  # judged released
    rc = main(["fill", str(desc), "--radius", "0.00002", "--out", str(tmp_path / "cli2"), "--quiet"])
    assert rc == 2 and "particles" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.mpi
def test_standalone_deck_under_mpirun_two_ranks(sphere_fill, tmp_path):
    """The same deck on 2 MPI ranks: same particles, relaxed to the same energy.

    The energy is the minimisation's final one (per atom, reduced) in log.lammps, against the
    fill's own in.lmp run on one rank (the last, from the same grown.data).  Two ranks sum the
    forces in another order, so the CG path differs by round-off and both stop where the energy
    changes by less than FINAL_ETOL = 1e-5 per iteration, short of the minimum by the slow creep
    FINAL_ETOL's note describes (a few etol): 1e-4 relative is ten etol, and a deck that relaxed
    something else (other pairs, walls, particles) is off by far more.  Measured: 1.4e-15 (the
    two paths stay together to round-off on this sphere)."""
    import shutil

    from ljworkflow.engine import run_mpirun

    def final_energy(log):
        found = re.findall(r"Energy initial, next-to-last, final =\s*\n\s*(\S+)\s+(\S+)\s+(\S+)", log.read_text())
        assert found, log
        return float(found[-1][2])

    for f in ("in.lmp", "grown.data", "pair.table"):
        shutil.copy(sphere_fill.run_dir / f, tmp_path / f)
    run_mpirun(tmp_path, ranks=2)
    a = read_data(tmp_path / "object.data")
    assert len(a) == len(sphere_fill.model)
    assert "with 2 MPI tasks" in (tmp_path / "log.lammps").read_text()
    two, one = final_energy(tmp_path / "log.lammps"), final_energy(sphere_fill.run_dir / "log.lammps")
    assert two == pytest.approx(one, rel=1e-4), (two, one)


@pytest.mark.slow
def test_two_layer_fill_meets_the_figures(tmp_path):
    res = F.fill(S.Sphere((0, 0, 0), 12 * R_SKIN), R_SKIN / 1.5, 2, "growth", out=tmp_path / "two", progress=False)
    a = res.accuracy
    assert set(a["per_layer"]) == {1, 2}
    assert a["misses"] == [], a["misses"]  # with a two-bond wall: outer layer 0.37-0.39 d


@pytest.mark.slow
def test_mesh_fill_meets_the_figures(tmp_path):
    """... and in.lmp keeps grown.data's ids when it deletes the wall particles: with gaps (the
    polish removes particles), renumbered they made the polish's record of the particles it
    moved, and its void search's, meaningless after a rerun."""
    from ljworkflow.engine import Simulation
    from ljworkflow.particles import write_data

    mesh = S.check_mesh(trimesh.creation.icosphere(4, radius=10 * R_SKIN))
    res = F.fill(mesh, R_SKIN, 1, "growth", out=tmp_path / "mesh", progress=False)
    a = res.accuracy
    assert a["centres_outside"] == 0 and a["max_crossing"] < 0.25
    assert a["misses"] == [], a["misses"]
    d = tmp_path / "mesh"
    grown = read_data(d / "grown.data", dimension=3)
    gappy = grown.select(np.arange(len(grown)) % 10 != 3)
    write_data(gappy, d / "grown.data", ntypes=2)
    with Simulation(d) as sim:
        sim.file("in.lmp")
    assert sorted(read_data(d / "object.data", dimension=3).ids.tolist()) == sorted(gappy.ids.tolist())


@pytest.mark.slow
def test_cube_with_holes_fill(tmp_path):
    shape = S.read_shape(__import__("pathlib").Path(__file__).resolve().parent.parent
                         / "examples/shapes/cube_with_holes.toml")
    res = F.fill(shape, 0.0008, 1, "growth", out=tmp_path / "cube", progress=False)
    assert res.accuracy["misses"] == [], res.accuracy["misses"]


@pytest.mark.parametrize("method", ("growth", "lattice"))  # held by walls
def test_crowded_edges_hug_the_surface(tmp_path, method):
    """The cube with holes' edges and bore rims crowd the sheet.  With the input surface as deep
    as the bonds a surface particle misses (4.2 eps), every figure is met and the packing under
    the sheet is not squeezed; with a two-bond wall 2-4 outer particles sank 0.33-0.34 d below
    the sheet and the median nearest neighbour under it was 0.87-0.88 r0 (0.934-0.963 now)."""
    res = F.fill(S.cube_with_holes(24 * R_SKIN, 6 * R_SKIN), R_SKIN, 1, method, out=tmp_path / method,
                 progress=False, samples=10000)
    a = res.accuracy
    assert a["misses"] == [], a["misses"]
    assert a["outer_gap"]["max"] < 0.1
    x = res.model.positions
    nn = cKDTree(x).query(x, k=2)[0][:, 1] / (2 * R_SKIN)
    deep = S.cube_with_holes(24 * R_SKIN, 6 * R_SKIN).depth(x) > 1.5 * R_SKIN
    assert np.median(nn[deep]) > 0.925, np.median(nn[deep])
    # the manifest's figure: the sheet is packed closer than the rest, the rest near zero pressure
    assert 0.85 < a["nearest_neighbour"]["outer"] < a["nearest_neighbour"]["inner"] < 0.99


def test_a_bumpy_sheet_is_not_pumped_under(tmp_path):
    """The scan-like mesh (marching cubes of a noisy image: bumps at the particle's scale), 16 r.
    No sheet packs so close there that no SHEET_GAP window is left; filled sweep after sweep,
    each new sheet particle pushed another under it (the sheet gained 0-10 % of them): 50 rounds,
    1,535 particles, median nearest neighbour under the sheet 0.92 r0.  The holes stop once the
    sheet stops gaining (SHEET_YIELD): 22 rounds, 1,415 particles, 0.95 r0, every figure met."""
    import json

    from benchmarks.fill_speed import scan_like_mesh

    res = F.fill(scan_like_mesh(), 0.001, 1, "growth", out=tmp_path / "scan", progress=False, samples=10000)
    a = res.accuracy
    assert a["misses"] == [], a["misses"]
    assert a["nearest_neighbour"]["inner"] > 0.94, a["nearest_neighbour"]
    rounds = json.loads((res.run_dir / "manifest.json").read_text())["rounds"]["count"]
    assert rounds < 35, rounds


@pytest.mark.parametrize("kind, method", [("sphere", "growth"), ("sphere", "lattice"), ("mesh", "growth")])
def test_a_table_pair_fills(tmp_path, kind, method):
    """Exponents other than 12-6 run as ``pair_style table``, and LAMMPS stops on a pair closer
    than a table's inner limit.  The sweeps put sheet particles 0.7 a from the sheet (0.68 r0,
    ~50 binding energies up), and a hole over a particle sunk 1.7 r deep is 0.36 a from it:
    with the scenes' limit (50 binding energies, 0.69 r0 here) every such fill stopped at the
    first sweep with "Pair distance < table inner cutoff".  The fill's table reaches down to
    TABLE_BARRIER, and no particle is created within INNER_MARGIN of its limit.  The mesh fills
    on two ranks: the in-process instance threads the table and the walls' lj/cut (hybrid)."""
    from ljworkflow.targets import derive

    shape = S.Sphere((0, 0, 0), 6 * R_SKIN) if kind == "sphere" else \
        S.check_mesh(trimesh.creation.icosphere(3, radius=6 * R_SKIN))
    res = F.fill(shape, R_SKIN, 1, method, material=derive(R_SKIN, young=2e5, n=11.3, m=5.7),
                 out=tmp_path / "f", progress=False, samples=4000, ranks=1 if kind == "sphere" else 2)
    assert res.accuracy["misses"] == [], res.accuracy["misses"]
    deck = (tmp_path / "f" / "in.lmp").read_text()
    assert " table linear " in deck or " table spline " in deck
    if kind == "mesh":
        # hybrid's sub-styles take the suffix (table/omp, lj/cut/omp), listed by their keywords
        log = (tmp_path / "f" / "log.fill.lammps").read_text()
        assert re.search(r"\(1\) pair table, .*\n +attributes: .*omp\n", log)
        assert "Last active /omp style is pair_style lj/cut" in log


def test_fin_flush_with_its_slab_fills(tmp_path):
    """A union whose children have flush faces (a fin along a slab, both ending at x = 0 and
    x = 30 r): before the deck's children were staggered (shapes.SEAM) the wall vanished on
    the flush faces and both methods stopped with "Particle outside surface of region"."""
    slab = S.Block((0, 0, 0), (30 * R_SKIN, 30 * R_SKIN, 8 * R_SKIN))
    fin = S.Block((0, 12 * R_SKIN, 8 * R_SKIN), (30 * R_SKIN, 18 * R_SKIN, 20 * R_SKIN))
    res = F.fill(S.Union((slab, fin)), R_SKIN, 1, "lattice", out=tmp_path / "fin", progress=False, samples=10000)
    a = res.accuracy
    assert a["centres_outside"] == 0 and a["max_crossing"] < 0.1
    assert [m for m in a["misses"] if not m.startswith("outer layer")] == [], a["misses"]


@pytest.mark.slow
def test_polish_samples_the_surface_densely_enough(tmp_path):
    """Cube with holes of 60 r, lattice (20,648 particles): one particle sinks 0.34 d under a
    small sheet hole (room 0.93 a above it).  It is the nearest of a surface sample only under
    that hole: 20,000 polish samples missed it (polished 0, the figure missed); samples as
    dense as the sweeps' contact points find it and raise it."""
    res = F.fill(S.cube_with_holes(60 * R_SKIN, 15 * R_SKIN), R_SKIN, 1, "lattice", out=tmp_path / "c",
                 progress=False, samples=10000)
    assert res.accuracy["misses"] == [], res.accuracy["misses"]
    polished = json.loads((tmp_path / "c" / "manifest.json").read_text())["rounds"]["polished"]
    assert polished["raised"] >= 1
    # the raised particle relaxed where it is, in.lmp's rerun kept it up: nothing sunk is left
    assert polished["reruns"] >= 1 and polished["sunk_left"] == 0, polished


def test_sunk_skin_in_a_window_too_small_goes_one_with_room_rises():
    """A flat sheet (square lattice at the spacing a, one radius under the top face of a block)
    with two windows: one where a sheet particle is missing (room a above the particle sunk
    1.6 r under it: raised onto the contact surface) and one where the ring around it is
    squeezed to 0.8 a of room (the particle under it is removed)."""
    r, a = 1.0, 2 * 0.978
    box = S.Block((-20, -20, -20), (20, 20, 0))
    g = np.arange(-8, 9) * a
    sheet = np.array([(x, y, -r) for x in g for y in g], float)
    hole, tight = np.array([0.0, 0.0]), np.array([4 * a, 4 * a])
    from_tight = np.linalg.norm(sheet[:, :2] - tight, axis=1)
    ring = (from_tight > 0.1) & (from_tight < 1.5 * a)
    sheet[ring, :2] = tight + 0.8 * (sheet[ring, :2] - tight)  # squeezed towards the window
    keep = (np.linalg.norm(sheet[:, :2] - hole, axis=1) > 0.1) & (from_tight > 0.1)  # the windows
    sunk = np.array([[*hole, -1.6 * r], [*tight, -1.6 * r]])
    x = np.concatenate([sheet[keep], sunk])
    surface = np.array([[*hole, 0.0], [*tight, 0.0]])
    count, up, raised, gone = fpolish.sunk_skin(box, x, np.ones(len(x), bool), r, a, fpolish.SurfaceSamples(surface, 0.0))
    assert count == 2
    assert list(up) == [len(x) - 2] and np.allclose(raised, [[*hole, -r]], atol=1e-9)
    assert list(gone) == [len(x) - 1]


def test_sunk_skin_nearly_outermost_counts():
    """A sample of the surface 1.77 r from a skin particle (depth r) and 0.014 r farther from one
    1.7 r deep: that one is nearest only in a sliver of the surface a few random samples miss
    (the scan-like mesh at 100k: nearest to one of the figure's 10,000 samples, to none of 3M).
    Within POLISH_MARGIN of the nearest, it counts as outermost: sunk, and raised (room above)."""
    box = S.Block((-20, -20, -20), (20, 20, 0))
    x = np.array([[0.0, 0.0, -1.0], [2.0, 0.0, -1.7]])
    s = np.array([[1.46, 0.0, 0.0]])
    d = np.linalg.norm(x - s, axis=1)
    assert 0 < d[1] - d[0] < F.POLISH_MARGIN  # the premise: the deep one second, and close
    count, up, raised, gone = fpolish.sunk_skin(box, x, np.ones(2, bool), 1.0, 2 * 0.978, fpolish.SurfaceSamples(s, 0.0))
    assert count == 1 and list(up) == [1] and len(gone) == 0
    np.testing.assert_allclose(raised, [[2.0, 0.0, -1.0]], atol=1e-9)


def test_sunk_skin_search_skips_only_samples_that_cannot_see_one():
    """The sunk search queries the 3 nearest only for samples with no particle within
    (1 + 2 outer_gap - margin - off) r.  At that bound: a sample 0.05 r inside the surface
    (``off``), its nearest 1.38 r away, a particle 1.52 r deep second within the margin: found,
    and missed if ``off`` were left out (bound 1.40 r) or the margin (1.45 r).  At large: the
    same sunk particles as a brute-force search over every sample, on a jittered sheet with 40
    particles sunk 1.2-2.2 r deep, and again after changes with the last search's particles
    reused."""
    r, a = 1.0, 2 * 0.978
    box = S.Block((-30, -30, -30), (30, 30, 0))
    s = np.array([[0.0, 0.0, -0.05]])
    x = np.array([[1.0, 0.0, -0.05 - np.sqrt(1.38**2 - 1.0)], [0.0, 0.0, -1.52]])
    assert fpolish.sunk_skin(box, x, np.ones(2, bool), r, a, fpolish.SurfaceSamples(s, 0.05))[0] == 1
    assert fpolish.sunk_skin(box, x, np.ones(2, bool), r, a, fpolish.SurfaceSamples(s, 0.0))[0] == 0  # the premise: at the bound

    rng = np.random.default_rng(5)
    g = np.arange(-6, 7) * a
    x = np.array([(u, v, -r) for u in g for v in g], float) + rng.normal(0, 0.08, (len(g) ** 2, 3))
    x[rng.choice(len(x), 40, replace=False), 2] = -rng.uniform(1.2, 2.2, 40)
    s = np.column_stack([rng.uniform(-12, 12, (30000, 2)), np.full(30000, -0.05)])
    d = np.linalg.norm(s[:, None, :] - x[None, :, :], axis=2)
    d3 = np.sort(d, axis=1)[:, :3]
    outer = np.unique(np.nonzero((d <= d3[:, :1] + F.POLISH_MARGIN * r) & (d <= d3[:, 2:3]))[1])
    expected = int((box.depth(x[outer]) > (1 + 2 * F.TARGETS["outer_gap"]) * r).sum())
    assert expected >= 10  # the premise: many sunk particles are outermost
    cached = fpolish.SurfaceSamples(s, 0.05)
    ids = np.arange(1, len(x) + 1)
    assert fpolish.sunk_skin(box, x, np.ones(len(x), bool), r, a, cached, ids)[0] == expected
    # again after changes, reusing each sample's particle of the last search (cached.near): as a
    # search from scratch.  Sheet particles sunk (so samples' last particles moved away), some gone
    sheet = np.flatnonzero(x[:, 2] > -1.2)
    y = x.copy()
    y[sheet[::7], 2] -= 0.6
    y[np.flatnonzero(x[:, 2] <= -1.2)[::4], 2] = -r  # and sunk ones raised: samples far before are not
    keep = np.setdiff1d(np.arange(len(x)), sheet[3::11])
    found = fpolish.sunk_skin(box, y[keep], np.ones(len(keep), bool), r, a, cached, ids[keep])
    fresh = fpolish.sunk_skin(box, y[keep], np.ones(len(keep), bool), r, a, fpolish.SurfaceSamples(s, 0.05))
    assert found[0] == fresh[0] > expected and all(np.array_equal(u, v) for u, v in zip(found[1:], fresh[1:]))
    assert (cached.near >= 0).mean() > 0.3  # the premise: the last search's particles were reused
    assert (cached.near == cached.FAR).any()  # ... and samples far at it were queried for their nearest


@pytest.mark.parametrize("removed", [0, 13])
def test_polish_finds_the_voids_in_a_relaxed_object(removed):
    """An fcc ball (spacing a) with its centre particle and that one's 12 neighbours taken out:
    the polish's void search puts particles there only, each MIN_GAP spacings from every other
    (a void of one spacing's radius holds 1 to 13); the intact ball has no void (its widest
    interstice, the octahedral site, is 0.71 a from its neighbours)."""
    r = 1.0
    lay = fplan.Layer(0, r, 1.0, 2 * 0.978 * r, (0.0, math.inf), 1.0, 1.0)
    a = lay.spacing
    p = fgrow.oriented_lattice(np.full(3, -8 * a), np.full(3, 8 * a), a, 3, np.random.default_rng(2))
    p -= p[np.argmin(S.row_norm(p))]  # a lattice site at the centre
    p = p[S.row_norm(p) <= 6 * a]
    x = p[np.argsort(S.row_norm(p))[removed:]] if removed else p
    shape = S.Sphere((0, 0, 0), 6 * a + 0.5 * r)  # the clipped ball's outermost sites 0.5 r in
    voids, types = fpolish.find_voids(shape, x, np.ones(len(x), int), [lay], 3, np.random.default_rng(3))
    if not removed:
        assert len(voids) == 0
        return
    assert 1 <= len(voids) <= 13 and set(types) == {1}
    assert S.row_norm(voids).max() < 1.5 * a  # in the void only
    assert cKDTree(x).query(voids)[0].min() >= F.MIN_GAP * a
    if len(voids) > 1:
        assert cKDTree(voids).query(voids, k=2)[0][:, 1].min() >= F.MIN_GAP * a
    # later passes search only around the particles that moved (fcand.moved): the void's rim finds
    # it, the rest of the ball does not
    rim = S.row_norm(x) < 2.5 * a
    rng = np.random.default_rng(3)
    assert len(fpolish.find_voids(shape, x, np.ones(len(x), int), [lay], 3, rng, around=~rim)[0]) == 0
    assert len(fpolish.find_voids(shape, x, np.ones(len(x), int), [lay], 3, rng, around=rim)[0]) >= 1


@pytest.mark.slow
def test_polish_removes_a_particle_trapped_under_a_small_window(tmp_path):
    """Scan-like mesh at r = 0.6 mm, lattice: two skin particles sit 1.50 and 1.56 r deep
    (target 1.5 r) under windows of the sheet with 0.80-0.85 a of room, bonded to five ring
    particles at 0.94-0.99 a.  Raised onto the contact surface, with or without the ring
    pushed out, they sank back into the same sites (outer layer 0.28-0.29 d); removed, the
    ring covers the surface there and every figure is met."""
    from benchmarks.fill_speed import scan_like_mesh

    res = F.fill(scan_like_mesh(), 0.0006, 1, "lattice", out=tmp_path / "scan", progress=False, samples=10000)
    assert res.accuracy["misses"] == [], res.accuracy["misses"]
    polished = json.loads((tmp_path / "scan" / "manifest.json").read_text())["rounds"]["polished"]
    assert polished["removed"] >= 1 and polished["sunk_left"] == 0, polished


def test_a_change_relaxes_in_a_sub_system_as_in_the_whole_object(tmp_path, monkeypatch):
    """The polish relaxes each change in a sub-system (_relaxed_near): the atoms near it, and the
    atoms and wall particles within a cutoff and a spacing of those.  Two skin particles of a
    mesh fill (sphere of 16 r, opposite sides) pushed 0.4 r inwards and relaxed so, then over the whole object and its walls: the
    same minimum (1e-6 r).  With a halo of the mobile range only, the minimum differs."""
    from ljworkflow.engine import Simulation

    args = {}
    polish = frun.polish
    monkeypatch.setattr(frun, "polish", lambda *a, **k: args.update(a=a, k=k) or polish(*a, **k))
    mesh = S.check_mesh(trimesh.creation.icosphere(4, radius=16 * R_SKIN))
    F.fill(mesh, R_SKIN, 1, "lattice", out=tmp_path / "m", progress=False, samples=4000)
    rd, setup, walls, shape, _, lays, _, ntypes, *_ = args["a"]
    near = fpolish.sub_system(rd, setup, walls, lays, ntypes, args["k"]["cutoffs"], args["a"][-1])
    model = read_data(tmp_path / "m" / "object.data", dimension=3)  # reduced, as the polish holds it
    model = model.select(np.argsort(model.ids))
    r = lays[0].radius
    outer = np.argsort(shape.depth(model.positions))[:200]
    far = outer[np.argmax(np.linalg.norm(model.positions[outer] - model.positions[outer[0]], axis=1))]
    pick = np.array([outer[0], far])  # on opposite sides
    x = model.positions.copy()
    x[pick] *= (1 - 0.4 * r / np.linalg.norm(x[pick], axis=1))[:, None]
    model = dataclasses.replace(model, positions=x, velocities=None)
    out, atoms = {}, {}
    for name, halo in (("sub", near["halo"]), ("whole", (np.inf, np.inf)), ("short", (near["reach"],) * 2)):
        with Simulation(tmp_path / "m", log=f"log.{name}.lammps") as sim:
            out[name] = fpolish.relaxed_near(sim, model, x[pick], **dict(near, halo=halo)).positions
        log = (tmp_path / "m" / f"log.{name}.lammps").read_text()
        atoms[name] = int(re.findall(r"Loop time of .* with (\d+) atoms", log)[-1])
    assert atoms["sub"] < 0.5 * atoms["whole"]  # the premise: a sub-system
    assert np.linalg.norm(out["whole"][pick] - x[pick], axis=1).min() > 0.1 * r  # the premise: they move back
    np.testing.assert_allclose(out["sub"], out["whole"], rtol=0, atol=1e-6 * r)
    assert np.abs(out["short"] - out["whole"]).max() > 1e-3 * r


def test_wall_depth_is_the_binding_a_surface_particle_misses():
    """12-6 cut at 2.5 sigma, unrelaxed fcc: extracting a particle costs 14.93 eps in the bulk
    and 10.60 eps from a (111) face (paper section 3.2 corrected): the wall makes up 4.32 eps.
    In 2D (hexagonal, close-packed edge row) 2 of 6 nearest bonds and their tails."""
    from ljworkflow.potentials import LJnm
    from ljworkflow.targets import PairParams

    sigma = 1e-3
    pair = PairParams(epsilon=2e-5, r0=2 ** (1 / 6) * sigma, n=12.0, m=6.0, rc=2.5 * sigma)
    assert fwalls.wall_depth(pair, "fcc") / pair.epsilon == pytest.approx(14.9265 - 10.6025, abs=2e-3)
    hex_ = fwalls.wall_depth(pair, "hex") / pair.epsilon
    nearest = -LJnm(n=12.0, m=6.0, epsilon=1.0, r0=1.0).energy(1.0)  # one bond at the minimum
    assert 2 * nearest < hex_ < 2.3 * nearest


def test_wall_integral_matches_the_analytic_walls():
    """Summed LJ 12-6 points: plane -> 10-4 wall (min at sigma, depth 1.2 pi), line -> min at 1.063 sigma."""
    h3, d3 = fwalls.wall_integral(3, 12.0)
    assert h3 == pytest.approx(1.0, abs=1e-5) and d3 == pytest.approx(1.2 * math.pi, rel=2e-3)
    h2, d2 = fwalls.wall_integral(2, 12.0)
    assert h2 == pytest.approx((15 / 8 / (693 / 256)) ** (-1 / 6), abs=1e-5) and d2 == pytest.approx(1.8926, rel=2e-3)


def test_lattice_fill_of_walls_thinner_than_its_clearance_starts_from_seeds(tmp_path):
    """cube_with_holes.toml at r = 1.5 mm: 3.3 radii between bore and face leave no lattice seed
    after the wall clearance; the layer is grown from random seeds instead of coming out empty."""
    shape = S.read_shape(__import__("pathlib").Path(__file__).resolve().parent.parent
                         / "examples/shapes/cube_with_holes.toml")
    f = F.fill(shape, radius=1.5e-3, layers=1, method="lattice", out=tmp_path / "f", progress=False)
    assert len(f.model) > 150 and f.accuracy["centres_outside"] == 0


def test_lattice_core_held_outside_lammps_rejoins_intact(tmp_path):
    """A lattice fill keeps its deep core out of LAMMPS while the boundary grows: the core
    must come back once (no particle doubled, none lost: every pair >= 0.85 spacing), on
    its lattice (uniform nearest-neighbour distances after the final relaxation), and the
    fill must still meet the figures."""
    from scipy.spatial import cKDTree

    res = F.fill(S.Sphere((0, 0, 0), 20 * R_SKIN), R_SKIN, 1, "lattice", out=tmp_path / "lat", progress=False,
                 samples=8000, ranks=1)
    m = json.loads((res.run_dir / "manifest.json").read_text())
    core = m["rounds"]["lattice_core"]["1"]
    assert core > 200, core  # the case must exercise the core
    x = res.model.positions
    spacing = res.material.extras["spacing_over_r0"] * res.material.pair(1, 1).r0
    d, _ = cKDTree(x).query(x, k=2)
    assert d[:, 1].min() > 0.85 * spacing
    deep = d[S.Sphere((0, 0, 0), 20 * R_SKIN).depth(x) > 10 * R_SKIN, 1]
    # still one lattice: uniform nearest-neighbour distance; the attractive input surface holds
    # the relaxed object ~1 % stretched (1.009-1.011 measured)
    assert deep.std() / deep.mean() < 5e-3 and abs(deep.mean() / spacing - 1) < 0.02
    assert res.accuracy["misses"] == [], res.accuracy["misses"]
    grown = read_data(res.run_dir / "grown.data")
    assert len(grown.positions[grown.types == 1]) == len(x) == m["rounds"]["per_layer"]["1"]


@pytest.mark.parametrize("dim", [2, 3])
def test_lattice_first_sweep_looks_only_near_the_clipped_faces(dim):
    """The first sweep of a lattice fill looks around the lattice atoms near the faces where it
    was clipped (_near_clipped_face), not around all of them: around every atom, each candidate
    that clears the lattice by MIN_GAP comes from one of those (sphere of 14 r, a band with an
    inner face too; fcc, and hexagonal in 2D)."""
    shape = S.Sphere((0, 0, 0), 14.0) if dim == 3 else S.Polygon(14.0 * np.column_stack(
        [np.cos(np.linspace(0, 2 * np.pi, 90, endpoint=False)), np.sin(np.linspace(0, 2 * np.pi, 90, endpoint=False))]))
    grower = fgrow.Grower(None, shape, None, None, dim, np.random.default_rng(0), None, 0)
    lay = fplan.Layer(0, 0.5, 1.0, 0.978, (0.0, 9.0), 1.0, 1.0, reach=2.0)
    x, _ = grower.seeds(lay, "lattice")
    core = grower.cores.get(0, np.zeros((0, 3)))
    near = grower._near_clipped_face(lay, x)
    assert 0.2 < near.mean() < 0.9  # the premise: some atoms are left out
    mult = 2 * F.DIRECTIONS[dim]
    cand = fcand.candidates(x, mult, lay.spacing, dim, np.random.default_rng(1))
    free = fcand.clear(cKDTree(np.concatenate([x, core])), cand, F.MIN_GAP * lay.spacing)
    source = np.repeat(np.arange(len(x)), mult)[free]
    assert len(source) > 100 and near[source].all()


def test_clearance_around_the_sources_is_the_kd_trees():
    """_clear_around (a source's nearest first, then the tree) answers exactly as _clear: on a
    dense packing, with candidates moved off their sphere (snapped) and NaN rows, and for a
    candidate 1e-11 past the gap from a neighbour (kept by _clear; a round-off margin of the
    wrong sign rejects it)."""
    rng = np.random.default_rng(3)
    x = fgrow.oriented_lattice(np.full(3, -6.0), np.full(3, 6.0), 1.0, 3, rng)
    x += rng.normal(scale=0.08, size=x.shape)
    tree, gap = cKDTree(x), F.MIN_GAP
    src = x[rng.choice(len(x), 300, replace=False)]
    cand = fcand.candidates(src, 48, 1.0, 3, rng)
    moved = rng.random(len(cand)) < 0.2
    cand[moved] += rng.normal(scale=0.3, size=(moved.sum(), 3))
    cand[rng.random(len(cand)) < 0.01] = np.nan
    ok = np.isfinite(cand).all(axis=1)
    expect = np.zeros(len(cand), bool)
    expect[ok] = fcand.clear(tree, cand[ok], gap)
    got = fcand.clear_around(tree, src, cand, gap, chunk=64)
    assert got.sum() > 20 and np.array_equal(got, expect)
    # at the gap: a source, one neighbour, a candidate just clear of it on the far side
    pair = np.array([[0.0, 0.0, 0.0], [1.2, 0.0, 0.0]])
    edge = np.array([[1.2 + gap * (1 + 1e-11), 0.0, 0.0]])
    assert fcand.clear(cKDTree(pair), edge, gap)[0] and fcand.clear_around(cKDTree(pair), pair[:1], edge, gap)[0]
    edge = np.array([[1.2 + gap * (1 - 1e-7), 0.0, 0.0]])
    assert not fcand.clear_around(cKDTree(pair), pair[:1], edge, gap)[0]


@pytest.mark.parametrize("kind", ["csg", "mesh field"])
def test_the_snap_looks_only_near_the_wall_yet_snaps_the_same(kind, monkeypatch):
    """_snap evaluates the depth only of candidates whose source lies within SNAP radii and one
    spacing (times the Lipschitz bound: 1 for CSG, sqrt(3) for a mesh's field) of the wall;
    the candidates it snaps, and where to, are those of a snap that evaluates every one."""
    if kind == "csg":
        shape, cls = S.cube_with_holes(40 * R_SKIN, 12 * R_SKIN), S.Union
    else:
        shape, cls = S.DepthField(S.check_mesh(trimesh.creation.torus(20 * R_SKIN, 8 * R_SKIN)), R_SKIN / 2), \
            S.DepthField
    lay = fplan.Layer(0, R_SKIN, 1.0, 1.956 * R_SKIN, (0.0, math.inf), 1.0, 1.0)
    rng = np.random.default_rng(5)
    lo, hi = shape.bounds
    src = rng.uniform(lo, hi, (40000, 3))
    d = shape.depth(src)
    src = src[(d > 0) & (d < 6 * R_SKIN)]
    cand = fcand.candidates(src, 24, lay.spacing, 3, rng)
    grower = fgrow.Grower(None, shape, None, None, 3, rng, None, 0)
    got = cand.copy()
    grower._snap(lay, got, src)
    monkeypatch.setattr(cls, "lipschitz", math.inf)  # every candidate's depth evaluated
    expect = cand.copy()
    grower._snap(lay, expect, src)
    moved = ~np.all(expect == cand, axis=1)
    assert moved.sum() > 1000 and np.array_equal(got, expect, equal_nan=True)


def test_candidates_from_outside_a_mesh_depth_field_are_dropped():
    """The sampled depth field of a mesh ends a few spacings outside it (-inf beyond): a
    candidate from there has no gradient; it stays finite and unmoved (project's guard) and is
    dropped by the band test, never passed to the KD-tree as a NaN (it crashed a torus fill)."""
    torus = S.check_mesh(trimesh.creation.torus(10 * R_SKIN, 4 * R_SKIN))
    field = S.DepthField(torus, R_SKIN / 2)
    grower = fgrow.Grower(None, field, None, None, 3, np.random.default_rng(0), None, 0)
    lay = fplan.Layer(0, R_SKIN, 1.0, 2 * R_SKIN, (0.0, math.inf), 1.0, 1.0)
    cand = np.array([[10 * R_SKIN, 0, 3.5 * R_SKIN], [100 * R_SKIN, 0, 0], [10 * R_SKIN, 0, 0]])
    snapped = cand.copy()
    grower._snap(lay, snapped, cand)  # each its own source
    assert np.all(np.isfinite(snapped))
    np.testing.assert_array_equal(snapped[1], cand[1])
    src = np.array([[0.0, 0.0, 50 * R_SKIN]])  # far from all three
    kept = fcand.clear_around(cKDTree(src), src, snapped, R_SKIN) & grower._in_band(lay, snapped)
    assert kept.tolist() == [True, False, True]
    kept = snapped[kept]
    np.testing.assert_allclose(torus.depth(kept[:1]), R_SKIN, atol=0.05 * R_SKIN)  # snapped onto depth r


def test_sweeps_after_the_first_look_only_where_atoms_moved():
    """A sweep looks around every atom once; later sweeps only around atoms that are new or moved
    more than SWEEP_MOVED spacings since the sweep before (a void opens only where atoms move)."""
    grower = fgrow.Grower(None, S.Sphere((0, 0, 0), 1.0), None, None, 3, np.random.default_rng(0), None, 0)
    lay = fplan.Layer(0, 0.1, 1.0, 0.2, (0.0, math.inf), 1.0, 1.0)
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.5, 0.5, (50, 3))
    ids = np.arange(1, 51)
    assert grower._moved(lay, x, ids).all()  # the first sweep: every atom
    assert not grower._moved(lay, x, ids).any()  # nothing moved, nothing new
    y = np.concatenate([x, rng.uniform(-0.5, 0.5, (3, 3))])
    y[7] += [0.02, 0, 0]  # 0.1 spacing: moved
    y[9] += [0.005, 0, 0]  # 0.025 spacing: below SWEEP_MOVED = 0.05
    moved = grower._moved(lay, y, np.arange(1, 54))
    assert np.flatnonzero(moved).tolist() == [7, 50, 51, 52]
    # the polish's form: ids with gaps (removed particles), a distance per atom (its layer's)
    ids = np.array([1, 2, 5, 6])
    prev = (np.array([1, 2, 3, 5]), np.zeros((4, 3)))
    step = np.array([[0.1, 0, 0], [0.1, 0, 0], [0, 0, 0], [0, 0, 0]])
    assert fcand.moved(prev, ids, step, np.array([0.05, 0.2, 0.05, 0.05])).tolist() == [True, False, False, True]
    assert fcand.moved(None, ids, step, 0.05).all()


@pytest.mark.parametrize("method, relaxations", [("growth", ["Minimization stats"]),
                                                  ("lattice", [f"for {F.SWEEP_RELAX * 60} steps"])])
def test_big_sweeps_relax_on_two_ranks_through_mpirun(tmp_path, monkeypatch, method, relaxations):
    """Sweeps of big layers relax through mpirun (fill_sweep.lmp.j2): the state goes out by
    write_data with the mobile flags, the positions come back.  Forced here on a small sphere
    (PARALLEL_FROM lowered): the fill must still meet the figures, the sweep log must show two
    MPI tasks and the method's relaxations (a growth fill minimises, a lattice fill's second
    sweep takes damped steps), and no scratch file may stay behind."""
    monkeypatch.setattr(fgrow, "PARALLEL_FROM", 100)  # the sweeps read it in grow
    res = F.fill(S.Sphere((0, 0, 0), 10 * R_SKIN), R_SKIN, 1, method, out=tmp_path / "par", progress=False,
                 samples=4000, ranks=2)
    assert res.accuracy["misses"] == [], res.accuracy["misses"]
    log = (res.run_dir / F.SWEEPS_LOG).read_text()
    assert "with 2 MPI tasks" in log and all(r in log for r in relaxations)
    assert log.count("Loop time") == (1 if method == "lattice" else log.count("Minimization stats"))
    # the in-process instance, alone meanwhile, threads its neighbour builds and pairs; the decks
    # through mpirun (the sweep, in.lmp) do not
    inproc = (res.run_dir / "log.fill.lammps").read_text()
    assert re.search(r"pair build: \S+/omp\n", inproc) and re.search(r"\(1\) pair lj/cut/omp,", inproc)
    assert "pair_style      lj/cut/opt" in log
    assert "package" not in (res.run_dir / "in.lmp").read_text()
    assert not [f for f in (F.SWEEP_STATE, F.SWEEP_DECK, F.SWEEP_OUT, F.SWEEP_LOG) if (res.run_dir / f).exists()]


def test_final_relaxation_through_mpirun_two_ranks(tmp_path):
    """fill(ranks=2): in.lmp runs through mpirun on two ranks (the default from 20k particles) and
    meets the figures; the same in.lmp on one rank, from the same grown.data, agrees to round-off
    growth.  With ranks=2 the in-process fill threads its pairs, whose sums then come in another
    order than on one thread: its packing is not ranks=1's, but the same seed and ranks give the same
    fill (each thread's share of the forces is reduced in a fixed order)."""
    import shutil

    from ljworkflow.engine import Simulation

    shape = S.Sphere((0, 0, 0), 8 * R_SKIN)
    two = F.fill(shape, R_SKIN, 1, "lattice", out=tmp_path / "two", progress=False, samples=4000, ranks=2)
    assert two.timings["final_ranks"] == 2
    assert "with 2 MPI tasks" in (two.run_dir / "log.lammps").read_text()
    assert two.accuracy["misses"] == [], two.accuracy["misses"]
    one = tmp_path / "one"
    one.mkdir()
    for f in ("in.lmp", "grown.data", "pair.table"):
        shutil.copy(two.run_dir / f, one / f)
    with Simulation(one) as sim:
        sim.file("in.lmp")
    a = read_data(one / "object.data", Scales.from_dict(json.loads((two.run_dir / "manifest.json").read_text())["scales"]))
    assert np.array_equal(np.sort(a.ids), np.sort(two.model.ids))
    by_id = a.select(np.argsort(a.ids)).positions, two.model.select(np.argsort(two.model.ids)).positions
    assert np.abs(by_id[0] - by_id[1]).max() < 0.05 * R_SKIN
    again = F.fill(shape, R_SKIN, 1, "lattice", out=tmp_path / "again", progress=False, samples=4000, ranks=2)
    assert (again.run_dir / "grown.data").read_text() == (two.run_dir / "grown.data").read_text()


def test_a_creation_mobilises_exactly_the_atoms_within_reach_of_it():
    """_mobilise flags mobile the layer's atoms within ACTIVE_RANGE spacings of the new centres
    (and not those held), the others still: the box around the centres that spares a late
    round's query of the whole layer changes none of them (brute force over all pairs)."""
    class Flags:
        def set_flags(self, name, ids, values):
            self.flags = dict(zip(ids.tolist(), np.asarray(values, bool).tolist()))

        def commands(self, text):
            pass

    rng = np.random.default_rng(8)
    x = rng.uniform(0, 20, (4000, 3))
    ids = np.arange(1, len(x) + 1)
    lay = fplan.Layer(0, 0.5, 1.0, 1.0, (0.0, math.inf), 1.0, 1.0)
    reach = F.ACTIVE_RANGE * lay.spacing
    for centres in (rng.uniform(0, 20, (300, 3)), rng.uniform(8, 9, (3, 3))):  # a front round, a late one
        sim = Flags()
        grower = fgrow.Grower(sim, S.Sphere((10, 10, 10), 10.0), None, None, 3, rng, None, 0)
        grower.held = ids[::50]
        grower._mobilise(lay, centres, (x, ids))
        d = np.sqrt(((x[:, None, :] - centres[None]) ** 2).sum(-1)).min(axis=1)
        expect = (d < reach) & ~np.isin(ids, grower.held)
        got = np.array([sim.flags[i] for i in ids.tolist()])
        assert 0 < expect.sum() < len(x) and np.array_equal(got, expect)
