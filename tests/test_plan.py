"""``ljw plan``: the cheapest layered model meeting a released surface tolerance, judged on real fills."""

import json
import math

import pytest

from ljworkflow import planning as P
from ljworkflow import shapes as S
from ljworkflow.cli import main
from ljworkflow.errors import InvalidInput
from ljworkflow.rundir import read_manifest
from ljworkflow.targets import derive

BALL = "[shape]\nsphere = { center = [0, 0, 0], radius = %g }\n"


def test_tolerance_fixes_the_skin_radius_and_inner_radii_double():
    shape = S.Sphere((0, 0, 0), 0.015)
    p = P.plan(shape, 1e-3, layers_max=4)
    for m in p.considered:
        c = P.SURFACE_ERROR_PER_RADIUS[m.thickness]
        assert m.layers.radii[0] == pytest.approx(1e-3 / c, rel=1e-12)
        assert m.surface_error == pytest.approx(1e-3, rel=1e-12)
        assert all(b / a == pytest.approx(2.0, rel=1e-12) for a, b in zip(m.layers.radii, m.layers.radii[1:]))
        # each layer but the kernel as thin as asked: thickness x its own diameter
        b = (0.0, *m.layers.depths)
        for k in range(len(b) - 1):
            assert b[k + 1] - b[k] == pytest.approx((m.thickness or 2.0) * 2 * m.layers.radii[k], rel=1e-6)
    # the chosen one is the cheapest considered, and cheaper than one layer
    assert p.chosen.cost_per_simulated_second == min(m.cost_per_simulated_second for m in p.considered)
    assert p.chosen.layers.layers > 1 and p.savings > 1.5
    assert p.single_layer.layers.layers == 1
    # more than MOST_LAYERS is refused with a note (a 4-layer fill overflowed LAMMPS's neighbour list)
    six = P.plan(shape, 1e-3, layers_max=6)
    assert max(m.layers.layers for m in six.considered) == P.MOST_LAYERS == 3
    assert any("at most 3 layers planned" in n for n in six.notes)


def test_the_skin_sets_the_time_step_and_eta_c_the_pair_cost():
    # eps_ij ~ r0_ij^3, m_i ~ r_i^3: omega_ij^2 = k_ij / mu_ij with k_ij ~ r0_ij.  Skin with radius
    # ratio 2 (k = 1.5 k11, mu = 8/9 m1): below the skin pair's 2 k11 / m1, the one-layer step holds;
    # skin with ratio 4 (k = 2.5 k11, mu = 64/65 m1) is stiffer: dt x sqrt(2 / (2.5 x 65 / 64))
    r = 4e-4
    one = derive([r], young=3e5, n=12.0, m=6.0).dt
    assert derive([r, 2 * r], young=3e5, n=12.0, m=6.0).dt == pytest.approx(one, rel=1e-12)
    assert derive([r, 2 * r, 4 * r], young=3e5, n=12.0, m=6.0).dt == pytest.approx(
        one * math.sqrt(2 / (2.5 * 65 / 64)), rel=1e-9)
    p = P.plan(S.Sphere((0, 0, 0), 0.01), 1e-3)
    m = p.chosen
    assert m.dt == pytest.approx(p.material.dt, rel=1e-12)
    assert m.cost_per_simulated_second == pytest.approx(m.particles / m.dt * P.SECONDS_PER_PARTICLE_STEP, rel=1e-12)
    costs = [P.eta_c_cost(e) for e in (0.005, 0.02, 0.1, 0.5)]
    assert costs[1] == 1.0 and costs == sorted(costs, reverse=True)
    cheap = P.plan(S.Sphere((0, 0, 0), 0.01), 1e-3, material=dict(young=3e5, n=12.0, m=6.0, eta_c=0.1))
    assert cheap.chosen.eta_c == 0.1
    assert cheap.chosen.cost_per_simulated_second < 0.6 * m.cost_per_simulated_second


def test_thin_parts_force_the_skin_radius_and_the_plan_says_so():
    slab = S.Block((-0.02, -0.02, -0.001), (0.02, 0.02, 0.001))  # 2 mm thick, 40 mm wide
    p = P.plan(slab, 1e-3, layers_max=4)
    assert p.chosen.layers.layers <= 2 and p.savings < 1.5
    assert any("thin parts force the skin radius" in n for n in p.notes), p.notes
    with pytest.raises(InvalidInput, match="does not fit the shape"):
        P.plan(slab, 0.01)


def test_infeasible_tolerance_says_what_it_would_cost():
    p = P.plan(S.Sphere((0, 0, 0), 0.05), 1e-4, max_particles=100_000)
    assert not p.feasible and p.chosen.particles > 100_000
    assert any("CPU s per simulated second" in n for n in p.notes)


def test_verify_fills_the_plan_and_judges_the_released_object(tmp_path, capsys):
    shape = tmp_path / "ball.toml"
    shape.write_text("length_unit = 0.001\n" + BALL % 6)
    out = tmp_path / "fill"
    code = main(["plan", str(shape), "--surface-tolerance", "0.0009", "--layers-max", "2", "--json",
                 "--verify", "--out", str(out), "--accept-missed"])
    res = json.loads(capsys.readouterr().out)
    v, chosen = res["verify"], res["chosen"]
    m = read_manifest(out)
    # the released surface error is the manifest's released coverage p99 times the skin radius
    assert v["surface_error"] == pytest.approx(m["accuracy_released"]["coverage"]["p99"] * chosen["radii"][0],
                                               rel=1e-12)
    assert v["particles"] == m["natoms"] and m["plan"]["radii"] == pytest.approx(chosen["radii"], rel=1e-12)
    # the calibrated count estimate holds on a fill it was not fitted on (9 skin diameters across)
    assert abs(v["estimate_error"]) < 0.2, v
    assert code == (0 if v["tolerance_met"] else 4) and v["tolerance_met"] == (v["surface_error"] <= 0.0009)


def test_verify_exits_4_naming_the_missed_tolerance(tmp_path, capsys, monkeypatch):
    # a relation claiming the surface 4x better than fills give: the skin comes out too big to meet it
    monkeypatch.setitem(P.SURFACE_ERROR_PER_RADIUS, None, 0.35)
    shape = tmp_path / "ball.toml"
    shape.write_text("length_unit = 0.001\n" + BALL % 3.5)
    code = main(["plan", str(shape), "--surface-tolerance", "0.0003", "--layers-max", "1",
                 "--verify", "--out", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert code == 4
    assert "missed: released surface error" in err and "> tolerance 0.0003 m" in err


def test_plan_json_names_the_contract(capsys, tmp_path):
    shape = tmp_path / "ball.toml"
    shape.write_text("length_unit = 0.001\n" + BALL % 12)
    assert main(["plan", str(shape), "--surface-tolerance", "0.001", "--young", "1e5", "--eta-c", "0.05",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    for key in ("radii", "depths", "eta_c", "dt", "particles", "memory_bytes", "cost_per_simulated_second"):
        assert key in res["chosen"] and key in res["single_layer"]
    assert res["chosen"]["eta_c"] == 0.05
    assert math.isclose(res["particles_vs_single_layer"],
                        res["single_layer"]["particles"] / res["chosen"]["particles"], rel_tol=1e-12)
    assert main(["plan", str(shape), "--surface-tolerance", "-1"]) == 2
