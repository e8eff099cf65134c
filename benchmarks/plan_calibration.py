"""Calibration of ``ljw plan`` (issue 26): released surface error and particle counts of real fills.

Growth fills of a ball (20 skin diameters across) and of the paper's cube with holes (25), each
with one layer and with 2-4 layers one or two of their own diameters thick.  Per fill: the
released coverage p99 over the skin radius (the surface error per radius ``c`` of
ljworkflow.planning.SURFACE_ERROR_PER_RADIUS, whose values are the largest per thickness here),
the particles per layer against the band terms of planning.particle_estimate (volume of the
widened band over a close-packed cell, surface over r_skin^2), from which PACKING_DENSITY and
SHEET_PER_AREA are fitted (least squares on every layer), and the estimate's error.
Writes benchmarks/results/plan_calibration.csv (+ .meta.json).
Run: ``.venv/bin/python -m benchmarks.plan_calibration`` (``--chart``: refit from the CSV).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import tempfile
import time

import numpy as np

from benchmarks import command_line, read_csv, write_csv

NAME = "plan_calibration"
CASES = ((None, 1), (1.0, 2), (1.0, 3), (1.0, 4), (2.0, 3))


def objects():
    from ljworkflow import shapes as S

    return (("ball", S.Sphere((0, 0, 0), 0.010), 0.0005),
            ("cube_with_holes", S.cube_with_holes(side=0.020, hole_radius=0.005), 0.0004))


def rows():
    from ljworkflow import fill as F
    from ljworkflow import planning as P
    from ljworkflow.filling.plan import LayerPlan, band_volumes, cell_volume, surface_measure

    out = []
    for name, shape, r in objects():
        area = surface_measure(shape, 3)
        for thickness, k in CASES:
            lp = P.layer_plan(r, k, thickness)
            with tempfile.TemporaryDirectory() as d:
                t = time.perf_counter()
                res = F.fill(shape, plan=lp, out=d + "/f", progress=False, samples=10000)
                wall = time.perf_counter() - t
            lp = res.plan
            widened = tuple(b + rk for b, rk in zip(lp.depths, lp.radii))
            vols = band_volumes(shape, LayerPlan(lp.radii, widened))
            a = res.accuracy_released
            est = P.particle_estimate(shape, lp, area)
            across = float(np.ptp(shape.bounds[:, 0])) / (2 * r)
            row = dict(shape=name, skin_radius=r, diameters_across=round(across, 1),
                       layers=lp.layers, thickness=thickness or "", particles=len(res.model),
                       per_layer=" ".join(str(res.accuracy["per_layer"].get(i + 1, 0)) for i in range(lp.layers)),
                       band_cells=" ".join(f"{v / cell_volume(2 * rk * 0.978, 3):.1f}"
                                           for v, rk in zip(vols, lp.radii)),
                       area_over_r2=round(area / r**2, 1), estimate=sum(est),
                       estimate_error=round(sum(est) / len(res.model) - 1, 4),
                       released_coverage_p99=round(a["coverage"]["p99"], 3),
                       released_outer_gap_max=round(a["outer_gap"]["max"], 3),
                       release_rms=round(a["release"]["rms_displacement"], 3),
                       held_coverage_p99=round(res.accuracy["coverage"]["p99"], 3), wall_s=round(wall, 1))
            print(row, flush=True)
            out.append(row)
    return out


def fit(rows_):
    """PACKING_DENSITY and SHEET_PER_AREA by least squares over every layer of every fill, each
    weighted by 1 / its fill's count (relative errors: small fills count as much as big ones)."""
    A, y = [], []
    for r in rows_:
        counts = [float(x) for x in str(r["per_layer"]).split()]
        cells = [float(x) for x in str(r["band_cells"]).split()]
        for k, (n, c) in enumerate(zip(counts, cells)):
            A.append([c / r["particles"], (r["area_over_r2"] if k == 0 else 0.0) / r["particles"]])
            y.append(n / r["particles"])
    (phi, s), *_ = np.linalg.lstsq(np.array(A), np.array(y), rcond=None)
    return float(phi), float(s)


def main(argv=None):
    args = command_line(__doc__, argv)
    if not args.chart:
        write_csv(NAME, rows(), {"method": "growth", "note": "one core, machine shared"})
    rows_ = read_csv(NAME)
    phi, s = fit(rows_)
    print(f"PACKING_DENSITY = {phi:.3f}, SHEET_PER_AREA = {s:.3f}")
    for r in rows_:
        est = phi * sum(float(x) for x in str(r["band_cells"]).split()) + s * r["area_over_r2"]
        print(f"  {r['shape']} {r['layers']:g} layers, thickness {r['thickness']}: {r['particles']:g} particles, "
              f"estimate {est / r['particles'] - 1:+.3f}, released coverage p99 {r['released_coverage_p99']} r")


if __name__ == "__main__":
    main()
