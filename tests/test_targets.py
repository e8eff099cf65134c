"""Targets -> Material: moduli and binding energies reproduced, both directions, infeasible targets."""

import json
import math

import numpy as np
import pytest

from ljworkflow import lattice
from ljworkflow.errors import InfeasibleTargets, InvalidInput
from ljworkflow.potentials import LJnm
from ljworkflow.targets import Material, default_material, derive, pair_frequency


def test_young_target_reproduced_by_lattice_sums_every_pair():
    mat = derive([1e-3, 2.5e-3], young=4e5, eta_c=0.02, n=11.3, m=5.7, density=1100.0)
    assert mat.ntypes == 2 and [(i, j) for i, j, _ in mat.pairs] == [(1, 1), (1, 2), (2, 2)]
    for i, j, p in mat.pairs:
        assert p.r0 == pytest.approx(mat.radii[i - 1] + mat.radii[j - 1])
        assert p.eta_c == pytest.approx(0.02, rel=1e-9)
        el = lattice.elastic_constants(p.potential, p.rc, "fcc")
        assert el.young == pytest.approx(4e5, rel=1e-9)  # same modulus in every layer
    # masses: density times the fcc volume per particle at the zero-pressure spacing
    for t in (1, 2):
        a = lattice.equilibrium_spacing(mat.pair(t, t).potential, mat.pair(t, t).rc)
        assert mat.masses[t - 1] == pytest.approx(1100.0 * a**3 / 2**0.5, rel=1e-9)
    assert mat.scales.length == mat.pair(1, 1).r0 and mat.scales.energy == mat.pair(1, 1).epsilon
    back = Material.from_dict(json.loads(json.dumps(mat.to_dict())))
    assert back.pairs == mat.pairs and back.masses == mat.masses and back.dt == mat.dt


def test_binding_energy_target_surface_vs_bulk():
    d = 1e-6
    s = derive(1e-3, binding_energy=d, binding="surface")
    b = derive(1e-3, binding_energy=d, binding="bulk")
    for mat, site in ((s, "surface"), (b, "bulk")):
        p = mat.pair(1, 1)
        assert lattice.extraction_energy(p.potential, p.rc, "fcc", site) == pytest.approx(d, rel=1e-9)
    assert s.pair(1, 1).epsilon > b.pair(1, 1).epsilon  # fewer bonds at the surface


def test_solve_exponents_from_binding_energy_and_young():
    r, e = 1e-3, 3e5
    ref = derive(r, young=e, n=10.0, m=5.0)  # a target pair that is reachable
    mat = derive(r, young=e, binding_energy=ref.binding_energy)
    p = mat.pair(1, 1)
    assert p.n == pytest.approx(2 * p.m)
    el = lattice.elastic_constants(p.potential, p.rc)
    assert el.young == pytest.approx(e, rel=1e-6)
    assert lattice.extraction_energy(p.potential, p.rc, "fcc", "surface") == pytest.approx(ref.binding_energy, rel=1e-6)
    assert p.m == pytest.approx(5.0, rel=1e-6)  # the cheapest (largest-m) root


def test_infeasible_targets_say_what_to_move():
    r, e = 1e-3, 3e5
    with pytest.raises(InfeasibleTargets, match="lower the binding energy by a factor"):
        derive(r, young=e, binding_energy=100 * e * (2 * r) ** 3)
    with pytest.raises(InfeasibleTargets, match="raise the binding energy"):
        derive(r, young=e, binding_energy=1e-6 * e * (2 * r) ** 3)
    with pytest.raises(InfeasibleTargets, match="inside the force minimum"):
        derive(r, young=e, rc=2.1 * r)  # below r_fmin = 1.109 r0
    with pytest.raises(InfeasibleTargets, match=r"neighbours per particle.*raise eta_c"):
        derive(r, young=e, eta_c=1e-7)
    with pytest.raises(InfeasibleTargets, match=r"lower eta_c to at most"):
        derive(r, young=e, eta_c=0.95)  # eta_c -> 1: rc on the force minimum
    with pytest.raises(InvalidInput, match="eta_c"):
        derive(r, young=e, eta_c=1.0)
    with pytest.raises(InvalidInput, match="strictly increasing"):
        derive([2e-3, 1e-3], young=e)


def test_default_material_is_soft_solid():
    mat = default_material([1e-3, 2e-3, 4e-3])
    assert mat.young == 3e5 and mat.density == 1000.0 and mat.ntypes == 3
    assert mat.pair(1, 1).n == 12 and 2.0 < mat.pair(1, 1).rc / mat.pair(1, 1).r0 < 2.3
    assert mat.dt > 0


def test_cli_json_and_table_contract(tmp_path, capsys):
    from ljworkflow.cli import main
    from ljworkflow.tables import read_table_file

    table = tmp_path / "pair.table"
    rc = main(["targets", "--radius", "1e-3", "--young", "3e5", "--eta-c", "0.02", "--n", "11.3", "--m", "5.7",
               "--density", "1000", "--json", "--table", str(table)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("epsilon", "r0", "n", "m", "rc", "dt", "pair_style", "pair_coeff", "table_length_scale",
                "table_energy_scale"):
        assert key in out
    assert out["r0"] == 2e-3 and out["n"] == 11.3
    ref = derive(1e-3, young=3e5, eta_c=0.02, n=11.3, m=5.7)
    assert out["epsilon"] == pytest.approx(ref.pair(1, 1).epsilon, rel=1e-12)
    assert out["pair_style"].startswith("table ") and out["pair_coeff"] == ['1 1 "pair.table" PAIR_1_1']
    assert out["table_length_scale"] == out["r0"] and out["table_energy_scale"] == out["epsilon"]
    # the file in SI after scaling: energy at r0 is -(epsilon - |Phi(rc)|)
    r, e, _ = read_table_file(table)["PAIR_1_1"]
    assert r[-1] * out["table_length_scale"] == pytest.approx(out["rc"], rel=1e-12)
    assert int(out["pair_style"].split()[-1]) == len(r)
    # infeasible targets exit 2 with the target to move
    assert main(["targets", "--radius", "1e-3", "--young", "3e5", "--binding-energy", "1e-2"]) == 2
    assert "lower the binding energy" in capsys.readouterr().err


def test_binding_energy_young_and_cutoff_range_fix_n_and_m_separately():
    """Three targets (D, E, rc at eta_c) recover a non-2:1 pair: 14-5."""
    r, e = 1e-3, 3e5
    ref = derive(r, young=e, n=14.0, m=5.0)
    mat = derive(r, young=e, binding_energy=ref.binding_energy, rc=ref.pair(1, 1).rc)
    p = mat.pair(1, 1)
    assert (p.n, p.m) == pytest.approx((14.0, 5.0), rel=1e-6)
    assert p.rc == pytest.approx(ref.pair(1, 1).rc, rel=1e-9) and p.eta_c == pytest.approx(0.02, rel=1e-6)
    assert lattice.extraction_energy(p.potential, p.rc, "fcc", "surface") == pytest.approx(ref.binding_energy, rel=1e-6)


@pytest.mark.parametrize("m_i, m_j", [(1.0, 1.0), (1.0, 8.0)])
def test_pair_frequency_is_the_two_body_frequency(m_i, m_j):
    """Two particles on the real n-m force, integrated by velocity Verlet from a 1e-4 r0 stretch:
    the period is 2 pi / sqrt(k / mu), mu the reduced mass (not sqrt(k / min m): sqrt(2) apart for
    equal masses)."""
    u = LJnm(1.0, 1.0, 11.3, 5.7)
    omega = pair_frequency(u.stiffness, m_i, m_j)
    x = np.array([0.0, 1.0 + 1e-4])  # positions on a line
    v = np.zeros(2)
    m = np.array([m_i, m_j])
    dt = 2 * math.pi / omega / 2000
    acc = lambda x: np.array([-1.0, 1.0]) * float(u.force(x[1] - x[0])) / m  # noqa: E731 - F > 0 repels
    a, t, crossings, prev = acc(x), 0.0, [], x[1] - x[0] - 1.0
    while len(crossings) < 5:
        v += 0.5 * dt * a
        x += dt * v
        a = acc(x)
        v += 0.5 * dt * a
        t += dt
        s = x[1] - x[0] - 1.0
        if prev > 0 >= s or prev < 0 <= s:
            crossings.append(t - dt * s / (s - prev))
        prev = s
    period = 2 * (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    assert period == pytest.approx(2 * math.pi / omega, rel=1e-5)
    assert abs(period * math.sqrt(u.stiffness / min(m_i, m_j)) / (2 * math.pi) - 1) > 0.05  # the old rule fails


def test_time_step_keeps_its_value_on_the_reduced_mass():
    # one rule for the stiffest pair (targets.stiffest_pair): for one type dt = 0.1 / sqrt(k / m), as
    # measured before the frequency moved to the reduced mass (TIME_STEP_FACTOR carries the sqrt(2))
    mat = derive(1e-3, young=3e5, eta_c=0.02, n=12, m=6)
    k = mat.pair(1, 1).potential.stiffness
    assert mat.dt == pytest.approx(0.1 / math.sqrt(k / mat.masses[0]), rel=1e-14)


def test_the_cutoff_moves_between_shells_and_nothing_else_changes():
    # default 12-6 at eta_c = 0.02: rc = 2.162 r0, the fcc's 5th shell (sqrt(5) a) 1.2 % outside it
    from ljworkflow.elasticity import scale_epsilon
    from ljworkflow.targets import SHELL_MARGIN, shell_safe_cutoff

    m = default_material(0.5e-3)
    a = m.extras["spacing_over_r0"]
    assert m.extras["shell_margin"] == pytest.approx(math.sqrt(5) * a / m.extras["rc_over_r0"] - 1, rel=1e-9)
    assert m.extras["shell_margin"] < SHELL_MARGIN
    cal = scale_epsilon(m, 1.3)  # a calibrated material keeps its own epsilon
    for mat in (m, cal):
        s = shell_safe_cutoff(mat)
        assert s.extras["rc_over_r0"] == pytest.approx(math.sqrt(2 * math.sqrt(5)) * a, rel=1e-12)  # mid 2a, sqrt5 a
        assert s.extras["shell_margin"] == pytest.approx(1 - math.sqrt(2 / math.sqrt(5)), rel=1e-9)  # 5.4 %, of rc
        for key in ("spacing_over_r0", "young_reduced", "poisson", "neighbours"):  # the same bonds
            assert s.extras[key] == pytest.approx(mat.extras[key], rel=1e-12)
        assert s.pair(1, 1).epsilon == pytest.approx(mat.pair(1, 1).epsilon, rel=1e-12) and s.young == mat.young
        assert s.eta_c == pytest.approx(LJnm(1, 1, 12, 6).force(s.extras["rc_over_r0"]) / LJnm(1, 1, 12, 6).f_min)
    m2 = default_material(0.5e-3, dimension=2)  # hex: rc 10 % inside the 4th shell (sqrt 7 a)
    assert m2.extras["shell_margin"] > SHELL_MARGIN and shell_safe_cutoff(m2) is m2
