"""Issue 30's targets at size: ``ljw calibrate`` on a 5,000-particle object, both tests, both fits.

The specimen: a carved crystal block (15 mm, skin radius 0.5 mm, ~5k particles, 12-6).  Its
"measured" curves are the real LAMMPS tests of the same object at a known material: both
exponents x 1.2 (14.4-7.2) and 1.37 x epsilon; compression 8 points to 2 % of the height,
indentation by a sphere of 6 r, 8 depths to 3 r.  Each curve is fitted from the fill's own
12-6 by ``young`` (epsilon only: one run) and ``young,exponents`` (Brent over runs); every run
on both cores (mpirun -np 2).  Per row: LAMMPS runs, wall time, RMS over the peak force, the
fitted E against the truth's, the fitted exponent scale.  The issue: E within 2 % and RMS <= 1 %
for a known material, <= 20 runs and <= 10 min.  Writes results/calibrate_curve.csv (+ .meta.json)
and calibrate_curve.png (RMS against wall time).
Run: ``.venv/bin/python -m benchmarks.calibrate_curve`` (``--chart``: redraw from the CSV).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv

NAME = "calibrate_curve"
SIDE, R = 15e-3, 0.5e-3
TRUE_EPSILON, TRUE_SCALE = 1.37, 1.2
INDENTER = 6 * R
RANKS = 2
TARGET_S, TARGET_RMS = 600.0, 0.01


def rows(work: Path) -> list[dict]:
    import numpy as np

    from ljworkflow import fill as F
    from ljworkflow import shapes as S
    from ljworkflow.calibration import MeasuredCurve, calibrate_to_curve, simulated_curve, with_exponents
    from ljworkflow.elasticity import scale_epsilon

    res = F.fill(S.Block((0, 0, 0), (SIDE,) * 3), R, 1, "crystal", out=work / "specimen", progress=False)
    truth = scale_epsilon(with_exponents(res.material, TRUE_SCALE), TRUE_EPSILON)
    tests = {"compress": (np.linspace(0.125, 1.0, 8) * 0.02 * SIDE, None),
             "indent": (np.linspace(0.125, 1.0, 8) * 3 * R, INDENTER)}
    out = []
    for test, (x, radius) in tests.items():
        disp, force, _ = simulated_curve(res.released, truth, x, "z", work / f"truth_{test}", test, radius,
                                         ranks=RANKS)
        for fit in ("young", "young,exponents"):
            t = time.perf_counter()
            got = calibrate_to_curve(MeasuredCurve(disp, force), res.run_dir, work / f"fit_{test}_{fit}", test=test,
                                     fit=fit, indenter_radius=radius, ranks=RANKS)
            out.append(dict(test=test, fit=fit, particles=len(res.released), runs=len(got.runs),
                            wall_s=round(time.perf_counter() - t, 1), rms=got.rms,
                            young_error=got.young / truth.young - 1.0, exponent_scale=got.exponent_scale,
                            notes=" | ".join(got.notes)))
            print(out[-1], flush=True)
    return out


def chart():
    """results/calibrate_curve.png: RMS residual against wall time per test and fit."""
    rows_ = read_csv(NAME)
    fig, ax = subplots(1, 1, figsize=(7, 4.2))
    for r in rows_:
        marker = "o" if r["test"] == "compress" else "s"
        color = "C0" if r["fit"] == "young" else "C1"
        ax.plot(r["wall_s"] / 60, max(r["rms"], 1e-6), marker, color=color, ms=8)
        ax.annotate(f"{r['test']}, {r['fit']}\n{int(r['runs'])} runs, E {100 * r['young_error']:+.1f} %",
                    (r["wall_s"] / 60, max(r["rms"], 1e-6)), fontsize=7, xytext=(6, 4), textcoords="offset points")
    ax.axvline(TARGET_S / 60, color="k", ls="--", lw=0.8)
    ax.axhline(TARGET_RMS, color="k", ls=":", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of the fit, min (dashed: the issue's 10 min)")
    ax.set_ylabel("RMS residual / peak force (dotted: 1 %)")
    n = int(rows_[0]["particles"]) if rows_ else 0
    ax.set_title(f"ljw calibrate on a {n:,}-particle crystal block: a known 14.4-7.2 material from 12-6", fontsize=9)
    save_figure(fig, NAME)


def main(argv=None):
    args = command_line(__doc__, argv)
    if not args.chart:
        with tempfile.TemporaryDirectory(prefix="ljw_calibrate_") as work:
            write_csv(NAME, rows(Path(work)), {"ranks": RANKS, "true_epsilon_factor": TRUE_EPSILON,
                                               "true_exponent_scale": TRUE_SCALE, "skin_radius_m": R,
                                               "note": "every LAMMPS run on mpirun -np 2"})
    chart()


if __name__ == "__main__":
    main()
