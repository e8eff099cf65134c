"""The cut scenes (paper figures 2-3): a blade through a released two-layer fill, with and without
adaptive subdivision; the events, their conservation and energy jumps, ids, the refusals."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from ljworkflow import fill, shapes
from ljworkflow.cli import main
from ljworkflow.errors import InvalidInput
from ljworkflow.particles import read_data
from ljworkflow.scene import spec
from ljworkflow.scene.run import prepare, run


@pytest.fixture(scope="module")
def rect(tmp_path_factory):
    pg = shapes.Polygon(np.array([[0, 0], [40, 0], [40, 24], [0, 24]]) * 0.5e-3)
    out = tmp_path_factory.mktemp("fill") / "rect"
    fill.fill(pg, radius=0.5e-3, layers=2, out=out, progress=False)
    return out


def _scene(name, fill_dir, **changes):
    sc = spec.builtin(name, **changes)
    return replace(sc, object=replace(sc.object, fill=str(fill_dir)))


@pytest.fixture(scope="module")
def cut2d(rect, tmp_path_factory):
    base = tmp_path_factory.mktemp("cut")
    with_ = run(_scene("cut-2d", rect), base / "with", overwrite=True)
    without = run(_scene("cut-2d", rect, subdivision=False), base / "without", overwrite=True)
    return base, with_, without


def test_cut_2d_subdivides_conserves_and_keeps_the_kernel_off_the_cut(cut2d):
    base, w, wo = cut2d
    sub = w["figures"]["subdivision"]
    assert sub["events"] >= 3 and sub["children"] == 4 * sub["events"]  # 2D, layer ratio 2: 4 children
    assert max(sub["conservation"].values()) < 1e-12, sub["conservation"]
    # the jump LAMMPS measures with its tables (run 0) is the one the placement predicted
    assert sub["energy_jump_lammps_vs_numpy_max"] < 1e-8
    assert sub["refused"]["smallest type"] > 0  # skin particles touch the blade: reported, kept
    assert wo["figures"]["subdivision"]["events"] == 0
    # paper figure 2 vs 3: without subdivision kernel particles end at the cut
    cw, cwo = w["figures"]["coherence"], wo["figures"]["coherence"]
    assert cwo["kernel_near_surface_max"] >= 3 * max(cw["kernel_near_surface_max"], 1)
    for m in (w, wo):
        assert m["status"] == "complete"
        assert set(m["figures"]["coherence"]) >= {"kernel_near_surface_max"}


def test_cut_event_log_ids_and_final_data_agree(cut2d):
    base, w, _ = cut2d
    rows = list(csv.DictReader(open(base / "with" / "subdivisions.csv")))
    assert len(rows) == w["figures"]["subdivision"]["events"]
    initial = read_data(base / "with" / "initial.data")
    final = read_data(base / "with" / "final.data")
    kids = [int(c) for r in rows for c in r["child_ids"].split()]
    top = int(initial.ids.max())
    assert kids == list(range(top + 1, top + 1 + len(kids)))  # deterministic: max id + k, in event order
    parents = [int(r["parent_id"]) for r in rows]
    assert set(parents).isdisjoint(final.ids) and set(kids) <= set(final.ids)
    assert all(r["parent_type"] == "2" and r["child_type"] == "1" for r in rows)
    # final.data is atom_style sphere: the children's diameter is the corrected rule's, R / 4^(1/2)
    k = np.isin(final.ids, kids)
    np.testing.assert_allclose(final.radii[k], initial.radii.max() / 2, rtol=1e-9)
    assert len(final) == len(initial) + 3 * len(rows)
    metrics = (base / "with" / "cut_metrics.csv").read_text().splitlines()
    assert metrics[0].startswith("step,kernel_near_surface,particles,type1,type2") and len(metrics) > 3


def test_a_blade_too_fast_for_the_time_step_is_refused(rect, tmp_path):
    with pytest.raises(InvalidInput, match=r"at most [0-9.]+ m/s at dt"):
        prepare(_scene("cut-2d", rect, blade_speed=1e3, subdivision=False), tmp_path / "fast")


def test_standalone_and_mpirun_refuse_a_subdividing_cut(rect, tmp_path, capsys):
    with pytest.raises(InvalidInput, match="standalone deck does not subdivide"):
        prepare(_scene("cut-2d", rect), tmp_path / "deck")
    with pytest.raises(InvalidInput, match="does not subdivide"):
        run(_scene("cut-2d", rect), tmp_path / "mpi", ranks=2)
    assert main(["run", "cut-2d", "--object", str(rect), "--out", str(tmp_path / "cli"), "--deck-only"]) == 2
    assert "--no-subdivision" in capsys.readouterr().err
    assert main(["run", "cut-2d", "--object", str(rect), "--out", str(tmp_path / "cli"), "--deck-only",
                 "--no-subdivision"]) == 0
    deck = (tmp_path / "cli" / "in.lmp").read_text()
    assert "region          ljw_blade block" in deck and "fix             ljw_blade all wall/region" in deck
    man = json.loads((tmp_path / "cli" / "manifest.json").read_text())
    assert man["status"] == "prepared" and man["scene"]["subdivision"] is False


@pytest.mark.slow
def test_cut_3d_block(tmp_path):
    f = fill.fill(shapes.Block(lo=(-6e-3, -6e-3, -4e-3), hi=(6e-3, 6e-3, 4e-3)), radius=0.5e-3, layers=2,
                  out=tmp_path / "block", progress=False)
    w = run(_scene("cut", tmp_path / "block"), tmp_path / "with")
    wo = run(_scene("cut", tmp_path / "block", subdivision=False), tmp_path / "without")
    sub = w["figures"]["subdivision"]
    assert sub["events"] >= 5 and sub["children"] == 8 * sub["events"]
    assert max(sub["conservation"].values()) < 1e-12
    assert sub["energy_jump_lammps_vs_numpy_max"] < 1e-8
    assert (wo["figures"]["coherence"]["kernel_near_surface_max"]
            > w["figures"]["coherence"]["kernel_near_surface_max"])
    assert len(f.model) > 1000
