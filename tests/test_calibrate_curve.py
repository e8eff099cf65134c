"""Calibration to a measured force-displacement curve (issue 30): a curve made by the real LAMMPS
compression of the same object with a known material is recovered; a measured-like curve (1 %
noise, stiffening by a tenth) is fitted within the issue's RMS; curves no n-m solid can give, and
displacements beyond the object, are refused before any run."""

from __future__ import annotations

import json
import re
import subprocess
from dataclasses import replace
import sys

import numpy as np
import pytest

from ljworkflow import fill as F
from ljworkflow import shapes as S
from ljworkflow.calibration import MeasuredCurve, calibrate_to_curve, read_curve, simulated_curve, with_exponents
from ljworkflow.elasticity import scale_epsilon
from ljworkflow.errors import InvalidInput
from ljworkflow.targets import Material

SIDE, R = 8e-3, 0.6e-3
TRUE = 1.37  # the "specimen's" epsilon over the fill's
DISPLACEMENTS = np.linspace(1, 8, 8) * 1e-3 * SIDE  # 0.1 .. 0.8 % of the side


@pytest.fixture(scope="module")
def specimen(tmp_path_factory):
    """A lattice box of 355 particles, and its curve under the real compression at TRUE x epsilon."""
    d = tmp_path_factory.mktemp("cal")
    res = F.fill(S.Block((0, 0, 0), (SIDE,) * 3), R, 1, "lattice", out=d / "box", progress=False)
    disp, force, _ = simulated_curve(res.released, scale_epsilon(res.material, TRUE), DISPLACEMENTS, "z", d / "gen")
    return res, MeasuredCurve(disp, force), d


def _csv(path, d, f):
    path.write_text("displacement_m,force_N\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(d, f)))
    return path


def test_a_curve_of_a_known_material_is_recovered(specimen):
    res, curve, d = specimen
    fit = calibrate_to_curve(read_curve(_csv(d / "known.csv", curve.displacement, curve.force)), res.run_dir,
                             d / "fit_known")
    # the issue: E within 2 %, RMS <= 1 %; measured 1e-4 and 2e-5 (the grips' length known to 0.3 %)
    assert fit.factor == pytest.approx(TRUE, rel=2e-3) and fit.young == pytest.approx(TRUE * res.material.young,
                                                                                     rel=2e-3)
    assert fit.rms < 1e-3 and len(fit.runs) == 1 and fit.notes == ()
    table = np.loadtxt(d / "fit_known" / "fit.csv", delimiter=",", skiprows=1)
    assert table.shape == (8, 3) and np.allclose(table[:, 1], curve.force, rtol=1e-15)
    assert (d / "fit_known" / "fit.png").read_bytes()[:4] == b"\x89PNG"
    mat = Material.from_dict(json.loads((d / "fit_known" / "material.json").read_text()))
    assert mat.scales.energy == pytest.approx(fit.factor * res.material.scales.energy, rel=1e-12)
    man = json.loads((d / "fit_known" / "manifest.json").read_text())
    assert man["status"] == "complete" and man["fitted"]["rms"] == fit.rms


def test_a_noisy_stiffening_curve_is_fitted_within_five_percent(specimen):
    res, curve, d = specimen
    rng = np.random.default_rng(3)
    x = curve.displacement
    measured = curve.force * (1 + 0.1 * x / x[-1]) * (1 + 0.01 * rng.standard_normal(len(x)))
    fit = calibrate_to_curve(MeasuredCurve(x, measured), res.run_dir, d / "fit_noisy")
    assert fit.rms <= 0.05 and TRUE < fit.factor < 1.1 * TRUE  # measured RMS 1.2 %, epsilon x 1.47
    assert np.sqrt(np.mean((fit.measured - fit.simulated) ** 2)) / measured.max() == pytest.approx(fit.rms)


def test_a_softening_curve_is_fitted_and_named(specimen):
    res, curve, d = specimen
    x = curve.displacement
    fit = calibrate_to_curve(MeasuredCurve(x, curve.force * (1 - 0.4 * x / x[-1])), res.run_dir, d / "fit_soft")
    assert len(fit.notes) == 1 and "softening" in fit.notes[0] and f"{100 * fit.rms:.1f} %" in fit.notes[0]
    assert fit.rms > 0.05  # a stiffening family cannot follow it


def test_curves_no_solid_gives_are_refused_before_any_run(specimen, tmp_path):
    res, curve, _ = specimen
    x = curve.displacement
    with pytest.raises(InvalidInput, match="too few points"):
        MeasuredCurve(x[:3], curve.force[:3])
    with pytest.raises(InvalidInput, match="negative stiffness"):
        MeasuredCurve(x, curve.force * (1 - 1.2 * x / x[-1]))
    with pytest.raises(InvalidInput, match="ascending"):
        MeasuredCurve(x[::-1], curve.force)
    bad = tmp_path / "bad.csv"
    bad.write_text("d,f\n1,2\n")
    with pytest.raises(InvalidInput, match="displacement_m and force_N"):
        read_curve(bad)
    with pytest.raises(InvalidInput, match="beyond what a compression"):
        calibrate_to_curve(MeasuredCurve(x * 60, curve.force), res.run_dir, tmp_path / "far")
    with pytest.raises(InvalidInput, match="indenter's radius"):
        calibrate_to_curve(curve, res.run_dir, tmp_path / "ind", test="indent")
    with pytest.raises(InvalidInput, match="deeper than the indenter's radius"):
        calibrate_to_curve(curve, res.run_dir, tmp_path / "deep", test="indent", indenter_radius=0.5 * x[-1])
    with pytest.raises(InvalidInput, match="no damping"):
        calibrate_to_curve(curve, res.run_dir, tmp_path / "damp", fit="young,damping")
    mixed = replace(res.material, pairs=tuple((i, j, replace(p, n=13.0) if i == 1 else p)
                                              for i, j, p in res.material.pairs))
    with pytest.raises(InvalidInput, match="one \\(n, m\\) for every pair"):
        with_exponents(replace(mixed, pairs=mixed.pairs + ((1, 2, replace(mixed.pairs[0][2], n=14.0)),)), 1.2)
    assert not any((tmp_path / n).exists() for n in ("ind", "damp"))


INDENTER = 2e-3
DEPTHS = np.linspace(0.1, 0.4, 6) * R  # up to 0.4 particle radius: one particle carries it (deeper, it slips aside)


def test_an_indentation_curve_of_a_known_material_is_recovered(specimen):
    # a rigid sphere into the box's top, base glued: the curve of TRUE x epsilon, then the fit
    res, _, d = specimen
    disp, force, run = simulated_curve(res.released, scale_epsilon(res.material, TRUE), DEPTHS, "z", d / "gen_ind",
                                       "indent", INDENTER)
    assert np.allclose(disp, DEPTHS, rtol=1e-9) and np.all(np.diff(force) > 0)
    th = np.loadtxt(run / "thermo.csv", delimiter=",", skiprows=1)
    assert np.abs(th[1:, 10] + th[1:, 11]).max() < 1e-6 * th[1:, 10].max()  # indenter = -base: static equilibrium
    fit = calibrate_to_curve(MeasuredCurve(disp, force), res.run_dir, d / "fit_ind", test="indent",
                             indenter_radius=INDENTER)
    # the issue: E within 2 %, RMS <= 1 % (measured: the same equilibria, exact to the minimiser's tolerance)
    assert fit.factor == pytest.approx(TRUE, rel=2e-3) and fit.rms < 1e-3 and len(fit.runs) == 1
    assert len(fit.notes) == 1 and re.search(r"only [12] particle\(s\) under the indenter", fit.notes[0])  # says it


def test_the_exponents_of_a_known_material_are_recovered(tmp_path):
    # a curve of (n, m) x 1.3 and TRUE x epsilon to 2 % strain of a crystal block (693 particles),
    # fitted from the fill's 12-6.  Not the lattice box: relaxed at each lam, its 355 particles
    # settle differently (the fitted factor jumped 1.28 -> 1.33 between lam 1.080 and 1.086)
    from ljworkflow import shapes as S

    side = 8e-3
    res = F.fill(S.Block((0, 0, 0), (side,) * 3), 0.5e-3, 1, "crystal", out=tmp_path / "box", progress=False)
    x = np.linspace(0.1, 1.0, 8) * 0.02 * side
    truth = scale_epsilon(with_exponents(res.material, 1.3), TRUE)
    assert (truth.pair(1, 1).n, truth.pair(1, 1).m) == pytest.approx((15.6, 7.8))
    disp, force, _ = simulated_curve(res.released, truth, x, "z", tmp_path / "gen")
    curve = MeasuredCurve(disp, force)
    young = calibrate_to_curve(curve, res.run_dir, tmp_path / "fit_young")
    fit = calibrate_to_curve(curve, res.run_dir, tmp_path / "fit", fit="young,exponents")
    # measured: lam 1.2975, epsilon x 1.371, RMS 2e-5 in 11 runs; epsilon alone RMS 0.25 %
    assert fit.exponent_scale == pytest.approx(1.3, abs=0.02) and fit.young == pytest.approx(truth.young, rel=0.02)
    assert fit.rms <= 0.01 and fit.rms < young.rms / 10 and len(fit.runs) <= 12
    man = json.loads((tmp_path / "fit" / "manifest.json").read_text())
    assert man["fitted"]["n"] == pytest.approx(12 * fit.exponent_scale) and len(man["fitted"]["trials"]) == len(fit.runs)


def test_ljw_calibrate_then_ljw_run_with_the_fitted_material(specimen, tmp_path):
    res, curve, _ = specimen
    csv = _csv(tmp_path / "c.csv", curve.displacement, curve.force)
    out = tmp_path / "cal"
    p = subprocess.run([sys.executable, "-m", "ljworkflow.cli", "calibrate", str(csv), "--object", str(res.run_dir),
                        "--test", "compress", "--axis", "z", "--fit", "young", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    assert got["factor"] == pytest.approx(TRUE, rel=2e-3) and got["rms"] < 1e-3
    run = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "ljworkflow.cli", "run", "compress", "--object", str(res.run_dir),
                        "--material", str(out / "material.json"), "--deck-only", "--out", str(run)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    man = json.loads((run / "manifest.json").read_text())
    assert man["material"]["scales"]["energy"] == pytest.approx(got["material"]["scales"]["energy"], rel=1e-12)


@pytest.mark.parametrize("n,m", [(12.0, 6.0), (15.6, 7.8), (9.0, 3.0)])
def test_one_curve_reads_n_plus_m(n, m):
    # the exponent fit's premise (docs/design-notes.md): at r0, U''' / U'' = -(n + m + 3) / r0,
    # here from the potential's own dforce (-U'') by a central difference
    from ljworkflow.potentials import LJnm

    u, r0, h = LJnm(2.0, 1.5, n, m), 1.5, 1e-5
    u2 = -u.dforce(r0)
    u3 = -(u.dforce(r0 + h) - u.dforce(r0 - h)) / (2 * h)
    assert u2 == pytest.approx(2.0 * n * m / r0**2, rel=1e-12)
    assert u3 / u2 == pytest.approx(-(n + m + 3) / r0, rel=1e-8)


def test_ljw_calibrate_indent_from_the_command_line(specimen, tmp_path):
    res, _, d = specimen
    disp, force, _ = simulated_curve(res.released, scale_epsilon(res.material, TRUE), DEPTHS, "z", tmp_path / "gen",
                                     "indent", INDENTER)
    csv = _csv(tmp_path / "i.csv", disp, force)
    cmd = [sys.executable, "-m", "ljworkflow.cli", "calibrate", str(csv), "--object", str(res.run_dir), "--test",
           "indent", "--indenter-radius", repr(INDENTER), "--fit", "young", "--out", str(tmp_path / "cal"), "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    assert got["factor"] == pytest.approx(TRUE, rel=2e-3) and got["rms"] < 1e-3 and got["exponent_scale"] == 1.0
    # the radius belongs to an indentation; without it an indentation is refused
    base = cmd[:7] + ["--out", str(tmp_path / "bad")]
    for extra, msg in ((["--test", "compress", "--indenter-radius", "1e-3"], "for --test indent only"),
                       (["--test", "indent"], "indenter's radius")):
        q = subprocess.run(base + extra, capture_output=True, text=True, timeout=120)
        assert q.returncode != 0 and msg in q.stderr, q.stderr
    assert not (tmp_path / "bad").exists()
