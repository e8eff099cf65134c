"""The issue-4 figures at scale: every reference shape filled with ~20k particles, both methods,
side by side in one run (2 cores: the final relaxation and the sweeps of layers from 20k
particles on both, the growth in-process on one).

Shapes (skin radius r): the paper's cube with holes (side 60 r, bores 15 r), a torus mesh
(major radius 32 r, minor 14 r), a slab with a thin fin (80 x 80 x 14 r slab, fin 6 r = three
particle diameters thick and 24 r high: a thin feature the fill must still resolve), and the
scan-like mesh of ``fill_speed`` (marching cubes of a segmented, noisy 3D image) at r = 0.41 mm.
The sphere of 30 and 52 r (20k and 100k) is ``fill_speed --big``.  Writes
benchmarks/results/fill_targets.csv (+ .meta.json) and fill_targets.png.
Run: ``.venv/bin/python -m benchmarks.fill_targets`` (``--chart``: redraw from the CSV; ``--big``: only
the scan-like mesh at ~100k particles, r = 0.24 mm, into fill_targets_big.csv, no chart).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv
from benchmarks.fill_speed import measure, scan_like_mesh, torus_mesh

NAME = "fill_targets"
R = 0.001
SCAN_R = 0.00041  # the scan-like mesh (16 mm) at ~20k particles


def finned_slab(r=R):
    from ljworkflow import shapes as S

    slab = S.Block((0, 0, 0), (80 * r, 80 * r, 14 * r))
    fin = S.Block((0, 37 * r, 14 * r), (80 * r, 43 * r, 38 * r))
    return S.Union((slab, fin))


def cases():
    from ljworkflow import shapes as S

    return [("cube_with_holes", 60.0, S.cube_with_holes(60 * R, 15 * R), R),
            ("torus_mesh", 46.0, torus_mesh(32 * R, 14 * R), R),
            ("finned_slab", 80.0, finned_slab(), R),
            ("scan_like_mesh", 16e-3 / SCAN_R, scan_like_mesh(), SCAN_R)]


#: ``--big``: the scan-like mesh at ~100k particles (results/fill_targets_big.csv)
BIG_SCAN_R = 0.00024


def rows(big=False):
    from ljworkflow import fill as F

    todo = [("scan_like_mesh", 16e-3 / BIG_SCAN_R, scan_like_mesh(), BIG_SCAN_R)] if big else cases()
    return [measure(name, round(size, 1), shape, method, r) for name, size, shape, r in todo for method in F.METHODS]


def chart():
    """results/fill_targets.png from the committed CSV: each figure over its target, per shape."""
    rows_ = read_csv(NAME)
    fig, axes = subplots(1, 2, figsize=(12, 4))
    keys = (("deep_hole_max", 2.2, "deepest hole"), ("coverage_p99", 0.75, "coverage p99"),
            ("outer_gap_max", 0.25, "outer layer max"))
    width = 0.13
    for ax, method in zip(axes, ("growth", "lattice")):
        pts = [r for r in rows_ if r["method"] == method]
        for k, (key, target, label) in enumerate(keys):
            ax.bar([i + (k - 1) * width for i in range(len(pts))], [r[key] / target for r in pts], width,
                   label=f"{label} / target {target:g}")
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_xticks(range(len(pts)))
        ax.set_xticklabels([f"{r['shape']}\n{int(r['particles']):,} in {r['wall_s']:.0f} s" for r in pts], fontsize=8)
        ax.set_ylabel("figure / target (below 1: met)")
        ax.set_title(f"{method}: ~20k particles per shape")
        ax.set_ylim(0, max(1.2, 1.05 * max(r[k] / t for r in pts for k, t, _ in keys)))
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("ljw fill: the issue's figures at scale (dashed: target)")
    save_figure(fig, NAME)


#: the released object's figures over their targets (issue 24): (column, target, label, how far off);
#: below 1 is met
RELEASED = (("coverage_p99", 0.75, "coverage p99 held", abs), ("released_coverage_p99", 0.75, "released", abs),
            ("outer_gap_max", 0.25, "outer layer held", abs), ("released_outer_gap_max", 0.25, "released", abs),
            ("release_rms_r", 0.25, "release RMS (crystal: from its carved lattice)", abs),
            ("release_rg_change", 0.005, "|Rg change|", abs),
            ("released_volume_ratio", 0.02, "|volume - 1|", lambda v: abs(v - 1)),
            ("released_iou", 0.05, "1 - IoU", lambda v: 1 - v), ("released_hausdorff_d", 0.75, "Hausdorff", abs))


def chart_release():
    """results/fill_targets_release.png: the held and released figures per shape over their targets."""
    rows_ = [r for r in read_csv(NAME) if r.get("release_rms_r") is not None]
    if not rows_:
        return
    fig, ax = subplots(1, 1, figsize=(13, 4.5))
    width = 0.8 / len(RELEASED)
    for k, (key, target, label, off) in enumerate(RELEASED):
        vals = [off(r[key]) / target if r.get(key) is not None else 0.0 for r in rows_]
        ax.bar([i + (k - len(RELEASED) / 2 + 0.5) * width for i in range(len(rows_))], vals, width,
               label=f"{label} / {target:g}", color=f"C{k}", hatch="" if "held" in label or k > 3 else "//")
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xticks(range(len(rows_)))
    ax.set_xticklabels([f"{r['shape']}\n{r['method']}, {int(r['particles']):,}" for r in rows_], fontsize=8)
    ax.set_ylabel("figure / target (below 1: met)")
    ax.legend(fontsize=7, ncol=3, loc="upper left")
    fig.suptitle("ljw fill: held vs released (the object a scene simulates), ~20k particles per shape")
    save_figure(fig, f"{NAME}_release", measured=NAME)


def main(argv=None):
    args = command_line(__doc__, argv, ("--big", dict(action="store_true", help="only the scan-like mesh at "
                                                                                 "~100k particles, both methods")))
    if args.big:
        if not args.chart:
            write_csv(f"{NAME}_big", rows(big=True), {"scan_like_skin_radius_m": BIG_SCAN_R,
                                                      "note": "growth in-process on one core; sweeps and the "
                                                              "final relaxation on both"})
        return
    if not args.chart:
        write_csv(NAME, rows(), {"skin_radius_m": R, "scan_like_skin_radius_m": SCAN_R,
                                 "note": "growth in-process on one core; sweeps from 20k particles and the final "
                                         "relaxation on both; machine shared: compare within one run"})
    chart()
    chart_release()


if __name__ == "__main__":
    main()
