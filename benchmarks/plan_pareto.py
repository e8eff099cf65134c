"""Model no more than the scene needs (issue 26): CPU time per simulated second against released
surface error, for every plan ``ljw plan`` considers, from real growth fills of a ball.

At each size (the ball's diameter in one-layer skin diameters: the tolerance is
``c x R / size``), every plan considered is filled and released; its surface error is the
released coverage p99 x its skin radius, its cost the filled count / dt x the measured cost of a
particle step (ljworkflow.planning).  The issue's targets are judged on the cheapest plan whose
released error met the tolerance, against the one-layer fill at the same tolerance (and, where
that fill missed it, against the count a one-layer model meeting it would need: scaled by the
cube of error over tolerance, an estimate) (``--big``
adds 60 diameters, the chosen plan filled only: the others there, the one-layer model included,
are estimated).
Writes benchmarks/results/plan_pareto.csv (+ .meta.json) and plan_pareto.png.
Run: ``.venv/bin/python -m benchmarks.plan_pareto`` (``--chart``: redraw from the CSV).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import tempfile
import time

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv

NAME = "plan_pareto"
RADIUS = 0.010
SIZES = (20.0, 35.0)


def rows(sizes):
    from ljworkflow import fill as F
    from ljworkflow import planning as P
    from ljworkflow import shapes as S

    ball = S.Sphere((0, 0, 0), RADIUS)
    out = []
    for size in sizes:
        tol = P.SURFACE_ERROR_PER_RADIUS[None] * RADIUS / size
        planned = P.plan(ball, tol, layers_max=5)
        for m in planned.considered:
            row = dict(size_diameters=size, tolerance=tol, layers=m.layers.layers, thickness=m.thickness or "",
                       skin_radius=m.layers.radii[0], dt=m.dt, eta_c=m.eta_c, estimated=m.particles,
                       chosen=m is planned.chosen)
            if size > 40 and m is not planned.chosen:
                row.update(particles="", surface_error="", cost_per_simulated_second=m.cost_per_simulated_second,
                           cost_from="estimate", fill_s="")
            else:
                with tempfile.TemporaryDirectory() as d:
                    t = time.perf_counter()
                    res = F.fill(ball, plan=m.layers, material=planned.material if m is planned.chosen else None,
                                 out=d + "/f", progress=False, samples=10000)
                    wall = time.perf_counter() - t
                n = len(res.model)
                row.update(particles=n, per_layer=" ".join(str(v) for v in res.accuracy["per_layer"].values()),
                           surface_error=P.released_surface_error(res.accuracy_released, m.layers.radii[0]),
                           cost_per_simulated_second=n / m.dt * P.SECONDS_PER_PARTICLE_STEP * P.eta_c_cost(m.eta_c),
                           cost_from="filled count", fill_s=round(wall, 1))
            print(row, flush=True)
            out.append(row)
    return out


def verdicts(rows_):
    """Per size: the one-layer count over the cheapest layered plan's that met the tolerance."""
    out = {}
    for size in sorted({r["size_diameters"] for r in rows_}):
        rs = [r for r in rows_ if r["size_diameters"] == size]
        one = next(r for r in rs if r["layers"] == 1)
        met = [r for r in rs if r["layers"] > 1 and r["surface_error"] is not None
               and r["surface_error"] <= r["tolerance"]]
        n1 = one["particles"] or one["estimated"]
        best = min(met, key=lambda r: r["cost_per_simulated_second"]) if met else None
        # a one-layer fill that missed the tolerance would need its radius smaller by tolerance / error:
        # its count scaled by the cube of that (an estimate, not a fill)
        err1 = one["surface_error"]
        n1_met = n1 * (err1 / one["tolerance"]) ** 3 if err1 and err1 > one["tolerance"] else n1
        out[size] = dict(one_layer=n1, one_layer_from="fill" if one["particles"] else "estimate",
                         one_layer_error=err1, one_layer_meeting_tolerance=round(n1_met),
                         best=best and dict(layers=best["layers"], thickness=best["thickness"],
                                            particles=best["particles"], error=best["surface_error"],
                                            ratio=n1 / best["particles"], ratio_met=n1_met / best["particles"]))
    return out


def chart():
    """results/plan_pareto.png from the committed CSV."""
    rows_ = read_csv(NAME)
    fig, ax = subplots(figsize=(6.5, 4.5))
    for i, size in enumerate(sorted({r["size_diameters"] for r in rows_})):
        rs = [r for r in rows_ if r["size_diameters"] == size and r["surface_error"] is not None]
        pts = sorted((1e3 * r["surface_error"], r["cost_per_simulated_second"], r) for r in rs)
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], color=f"C{i}", label=f"{size:g} skin diameters")
        front, best = [], float("inf")
        for e, c, _ in pts:  # the Pareto front: no plan both more accurate and cheaper
            if c < best:
                front.append((e, c))
                best = c
        ax.plot(*zip(*front), color=f"C{i}", lw=0.8)
        for e, c, r in pts:
            label = f"{r['layers']:g}L" + ("" if r["thickness"] is None else f" t{r['thickness']:g}")
            ax.annotate(label, (e, c),
                        xytext=(4, 3), textcoords="offset points", fontsize=7)
        ax.axvline(1e3 * rs[0]["tolerance"], color=f"C{i}", ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("released surface error (coverage p99), mm")
    ax.set_ylabel("CPU s per simulated s (one core)")
    ax.set_title("ball, growth fills: plans considered (dashed: tolerance)", fontsize=9)
    ax.legend(fontsize=8)
    save_figure(fig, NAME)


def main(argv=None):
    args = command_line(__doc__, argv, ("--big", dict(action="store_true", help="also 60 diameters (layered only)")))
    if not args.chart:
        write_csv(NAME, rows(SIZES + ((60.0,) if args.big else ())),
                  {"ball_radius_m": RADIUS, "method": "growth", "note": "one core, machine shared"})
    for size, v in verdicts(read_csv(NAME)).items():
        print(size, v)
    chart()


if __name__ == "__main__":
    main()
