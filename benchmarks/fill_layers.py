"""Model no more than the scene needs (issue 4): particle count vs surface error for 1, 2 and 3
layers at the same skin radius, growth fills of one sphere, side by side in one run.

The surface error is the coverage (99th percentile of surface-point distance to the nearest
sphere, over the skin radius) and the outer-layer gap; with the skin the same, a layered
model should give the same surface error with fewer particles.  Writes
benchmarks/results/fill_layers.csv (+ .meta.json) and fill_layers.png.
Run: ``.venv/bin/python -m benchmarks.fill_layers`` (``--quick``: smaller sphere; ``--chart``: redraw
from the CSV).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import tempfile
import time

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv

NAME = "fill_layers"
R = 0.0005


def rows(quick=False):
    from ljworkflow import fill as F
    from ljworkflow import shapes as S

    size = 14.0 if quick else 24.0
    shape = S.Sphere((0, 0, 0), size * R)
    out = []
    for layers in (1, 2, 3):
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            res = F.fill(shape, R, layers, "growth", out=d + "/f", progress=False, samples=10000)
            wall = time.perf_counter() - t
        a = res.accuracy
        row = dict(sphere_radius_over_r=size, layers=res.plan.layers, particles=len(res.model),
                   per_layer=" ".join(str(a["per_layer"][k]) for k in sorted(a["per_layer"])), wall_s=round(wall, 2),
                   coverage_p99=round(a["coverage"]["p99"], 3), outer_gap_max=round(a["outer_gap"]["max"], 3),
                   deep_hole_max=round(a["deep_hole"]["max"], 3), packing_fraction=round(a["packing_fraction"], 4),
                   misses="; ".join(a["misses"]))
        print(row, flush=True)
        out.append(row)
    base = out[0]["particles"]
    for r in out:
        r["particles_vs_1_layer"] = round(r["particles"] / base, 3)
    return out


def chart():
    """results/fill_layers.png from the committed CSV."""
    rows_ = read_csv(NAME)
    fig, ax = subplots(figsize=(6, 4))
    n = [r["particles"] for r in rows_]
    ax.plot(n, [r["coverage_p99"] for r in rows_], "o-", label="surface coverage p99 / r")
    ax.plot(n, [r["outer_gap_max"] for r in rows_], "s-", label="outer layer gap / skin d")
    for r in rows_:
        ax.annotate(f"{r['layers']:g} layer{'s' if r['layers'] > 1 else ''}", (r["particles"], r["coverage_p99"]),
                    xytext=(0, 8 if r["layers"] % 2 else -14), textcoords="offset points", ha="center",
                    fontsize=8)  # alternately above and below: 2 and 3 layers need about as many
    ax.axhline(0.75, color="C0", ls="--", lw=0.8)
    ax.axhline(0.25, color="C1", ls="--", lw=0.8)
    ax.margins(x=0.12)  # room for the labels of the end points
    ax.set_xlabel("particles")
    ax.set_ylabel("surface error")
    ax.set_title("same skin radius, 1-3 layers (dashed: targets)")
    ax.legend(fontsize=8)
    save_figure(fig, NAME)


def main(argv=None):
    args = command_line(__doc__, argv, ("--quick", dict(action="store_true", help="a smaller, faster set")))
    if not args.chart:
        write_csv(NAME, rows(quick=args.quick), {"skin_radius_m": R, "note": "one core, machine shared"})
    chart()


if __name__ == "__main__":
    main()
