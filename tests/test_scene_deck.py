"""The scene deck's pieces without LAMMPS: the one pair macro's variants, walls, phases."""

from __future__ import annotations

import re
from dataclasses import replace

import pytest

from ljworkflow import engine, scenes
from ljworkflow.errors import InvalidInput
from ljworkflow.tables import friction_overlay, write_tables
from ljworkflow.targets import derive

WALLS = dict(cutoff=1.5, coeffs=[dict(i=1, j=2, epsilon=1.0, sigma=0.9, rc=1.0), dict(i=1, j=1, epsilon=0.0)])


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    d = tmp_path_factory.mktemp("tables")
    return {"native": write_tables(derive(1e-3, young=2e4, rc=3.2e-3), d, "lj.table"),
            "table": write_tables(derive(1e-3, young=2e4, n=10, m=5, rc=3.2e-3), d, "nm.table")}


def _lines(tables, **kw):
    return [ln for ln in engine.render("pair_lines.j2", tables=tables, **kw).splitlines() if ln.strip()]


@pytest.mark.parametrize("style", ["native", "table"])
def test_one_pair_macro_lists_each_sub_style_once(tables, style):
    t = tables[style]
    material = "lj/cut/opt 1.6" if style == "native" else f"table spline {t.N}"
    # the material alone: shifted energy for lj/cut/opt (a table holds its own shift)
    plain = _lines(t)
    assert plain[0] == f"pair_style      {material}"
    assert ("pair_modify     shift yes" in plain) == (style == "native")
    # friction overlay (eq. 8): dpd/tstat after the material, the shift only on the material
    fr = _lines(t, friction=friction_overlay(t, 0.5))
    assert re.fullmatch(rf"pair_style      hybrid/overlay {re.escape(material)} dpd/tstat 0\.0 0\.0 \S+ \d+", fr[0])
    assert ("pair_modify     pair lj/cut/opt shift yes" in fr) == (style == "native")
    assert fr[-1] == "comm_modify     vel yes" and sum(ln.startswith("pair_coeff") and "dpd/tstat" in ln for ln in fr) == 1
    # walls: a table material runs hybrid with lj/cut, a 12-6 one takes them as its own coefficients
    wl = _lines(t, walls=WALLS)
    if style == "table":
        assert wl[0] == f"pair_style      hybrid {material} lj/cut 1.5"
        assert "pair_coeff      1 2 lj/cut 1.0 0.9 1.0" in wl and "pair_coeff      1 1 none" in wl
    else:
        assert wl[0] == f"pair_style      {material}"
        assert "pair_coeff      1 2 1.0 0.9 1.0" in wl and "pair_coeff      1 1 0.0 1.0 0.0" in wl
    assert wl[-1] == "pair_modify     shift yes"
    assert sum(ln.startswith("pair_style") for ln in plain + fr + wl) == 3


def _deck(tmp_path, scene):
    return scenes.prepare(scene, tmp_path / scene.name, overwrite=True).file("in.lmp").read_text()


def test_scene_walls_act_as_forces_and_each_piece_is_written_once(tmp_path):
    tool = scenes.Obstacle(center=(0.0, 0.0, 0.01), radius=0.002)
    decks = [_deck(tmp_path, scenes.builtin("drop-elastic", object=scenes.ObjectSpec(size=3.0, load_ratio=0.002),
                                            obstacles=(tool,))),
             _deck(tmp_path, scenes.builtin("compress", object=scenes.ObjectSpec(shape="cube", size=4)))]
    walls = [re.findall(r"^fix\s+(\S+) all wall/region (\S+) ", d, re.M) for d in decks]
    # a compression grips its end layers (frictionless, z prescribed): no plate walls to pull them
    assert walls == [[("ljw_floor", "ljw_floor"), ("ljw_tool0", "ljw_tool0")], []]
    assert re.findall(r"^fix\s+(\S+) (\S+) setforce NULL NULL 0.0$", decks[1], re.M) == \
        [("ljw_grip_lo", "ljw_lo"), ("ljw_grip_hi", "ljw_hi")]
    for d in decks:  # the scene's walls stay out of the potential energy (thermo pe: the object's)
        assert "fix_modify" not in d
        assert len(re.findall(r"^neighbor\s", d, re.M)) == 1 and len(re.findall(r"^pair_style\s", d, re.M)) == 1


def test_volume_change_rewrites_only_the_pair_coefficients(tmp_path):
    sc = scenes.builtin("volume-change", object=scenes.ObjectSpec(size=3.0), damping=scenes.Damping("friction"))
    deck = _deck(tmp_path, sc)
    head, grow = deck.split("# volume change: r0 -> r0'")
    assert "pair_style" not in grow and "comm_modify" not in grow and "pair_modify" not in grow
    assert len(re.findall(r"^pair_coeff\s+1 1 lj/cut/opt ", grow, re.M)) == 1
    assert len(re.findall(r"^pair_coeff\s+1 1 dpd/tstat ", grow, re.M)) == 1
    # the phases run back to back, their steps the manifest's total
    man = scenes.prepare(replace(sc, name="v2"), tmp_path / "v2").manifest
    ends = [ph["end"] for ph in man["deck"]["phases"]]
    assert ends == sorted(ends) and ends[-1] == man["derived"]["steps"]


def test_a_drop_without_gravity_needs_a_velocity(tmp_path):
    # height and contact time divide by g: a drop without it fails on creation, naming the fix
    with pytest.raises(InvalidInput, match="needs gravity"):
        scenes.builtin("drop-elastic", gravity=(0.0, 0.0, 0.0), object=scenes.ObjectSpec(size=3.0))
    with pytest.raises(InvalidInput, match="never reaches the floor"):
        scenes.builtin("drop-elastic", gravity=(0.0, 0.0, 0.0), impact_ratio=None,
                       object=scenes.ObjectSpec(size=3.0))
    # thrown at the floor instead: the deck is written
    sc = scenes.builtin("drop-elastic", gravity=(0.0, 0.0, 0.0), impact_ratio=None,
                        object=scenes.ObjectSpec(size=3.0, velocity=(0.0, 0.0, -0.1)))
    assert "ljw_floor" in _deck(tmp_path, sc)
