"""Fill speed vs accuracy (issue 4): growth from seeds and lattice fill of a sphere and of the
paper's cube with holes at several resolutions, a torus mesh and a scan-like mesh (marching
cubes of a segmented, bumpy 3D image, as a CT pipeline gives), side by side in one run.

For each fill: wall time, time inside LAMMPS, particle count, and the accuracy figures of
``ljworkflow.fill.accuracy`` (deep hole, surface coverage p99, outer-layer gap, packing
fraction).  Writes benchmarks/results/fill_speed.csv (+ .meta.json) and fill_speed.png
(accuracy vs time).  Run: ``.venv/bin/python -m benchmarks.fill_speed`` (``--quick``: the two
smallest sizes only; ``--big``: adds ~20k- and ~100k-particle spheres; ``--chart``: redraw from
the CSV).  Fills below 20k particles run on one core; the big ones' final relaxation (in.lmp)
runs on both (``fill(ranks=None)``), their growth in-process on one.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import tempfile
import time

import numpy as np

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv

NAME = "fill_speed"
SPHERE_RADII = (8.0, 12.0, 18.0)  # sphere radius in skin radii
CUBE_SIDES = (24.0, 32.0)          # cube side in skin radii (holes 1/4 of the side in radius)
BIG_SPHERES = (30.0, 52.0)         # ~20k and ~100k particles
R = 0.001


def torus_mesh(major=14 * R, minor=6 * R):
    import trimesh

    from ljworkflow import shapes as S

    return S.check_mesh(trimesh.creation.torus(major, minor, major_sections=128, minor_sections=64), name="torus")


def scan_like_mesh(size=16 * R, voxel=0.5 * R, seed=5):
    """Marching cubes of a segmented image: a lumpy blob (sum of Gaussians) with noise, filtered
    and thresholded, largest component, cavities filled."""
    import trimesh
    from scipy import ndimage
    from skimage.measure import marching_cubes

    from ljworkflow import shapes as S

    rng = np.random.default_rng(seed)
    n = int(2.6 * size / voxel)
    g = (np.arange(n) - n / 2) * voxel
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    f = np.zeros_like(X)
    for c, w in zip(rng.normal(scale=0.35 * size, size=(6, 3)), rng.uniform(0.5, 0.8, 6) * size):
        f += np.exp(-((X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2) / (2 * (0.5 * w) ** 2))
    # scanner noise, the usual Gaussian pre-filter, a threshold: bumpy, voxel-sized triangles
    seg = ndimage.gaussian_filter(f + rng.normal(scale=0.15, size=f.shape), 1.0) > 0.5
    lab, k = ndimage.label(seg)
    seg = lab == (1 + np.argmax(ndimage.sum(seg, lab, range(1, k + 1))))
    seg = ndimage.binary_fill_holes(seg)
    v, fc, _, _ = marching_cubes(np.pad(seg, 1).astype(float), 0.5, spacing=(voxel,) * 3)
    return S.check_mesh(trimesh.Trimesh(v, fc), name="scan-like")


def rows(quick=False, big=False, only=None):
    from ljworkflow import fill as F
    from ljworkflow import shapes as S

    cases = [("sphere", k, S.Sphere((0, 0, 0), k * R)) for k in SPHERE_RADII[: 2 if quick else None]]
    cases += [("cube_with_holes", k, S.cube_with_holes(k * R, k * R / 4)) for k in CUBE_SIDES[: 1 if quick else None]]
    if not quick:
        cases += [("torus_mesh", 20.0, torus_mesh()), ("scan_like_mesh", 16.0, scan_like_mesh())]
    if big:
        cases += [("sphere", k, S.Sphere((0, 0, 0), k * R)) for k in BIG_SPHERES]
    out = []
    for name, size, shape in cases:
        for method in F.METHODS:
            if only and (name, size, method) not in only:
                continue
            out.append(measure(name, size, shape, method, R))
    return out


def measure(name, size, shape, method, radius, np_=None) -> dict:
    """One fill of ``shape`` at skin ``radius``, timed, its figures as a CSV row."""
    from ljworkflow import fill as F

    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        res = F.fill(shape, radius, 1, method, out=d + "/f", progress=False, samples=10000, ranks=np_)
        wall = time.perf_counter() - t
    a = res.accuracy
    row = dict(shape=name, size_over_r=size, method=method, particles=len(res.model), wall_s=round(wall, 2),
               final_relax_ranks=res.timings.get("final_ranks", 1),
               lammps_s=round(res.timings["lammps_s"], 2),
               lammps_fraction_of_fill=round(res.timings["lammps_s"] / (res.timings["total_s"]
                                                                          - res.timings["accuracy_s"]), 3),
               packing_fraction=round(a["packing_fraction"], 4), deep_hole_max=round(a["deep_hole"]["max"], 3),
               coverage_p99=round(a["coverage"]["p99"], 3), outer_gap_max=round(a["outer_gap"]["max"], 3),
               centres_outside=a["centres_outside"], misses="; ".join(a["misses"]))
    b = res.accuracy_released  # the object a scene simulates (issue 24)
    if b is not None:
        rel, shp = b["release"], b.get("shape", {})
        row.update(release_rms_r=round(rel["rms_displacement"], 3), release_rg_change=round(rel["rg_change"], 4),
                   released_deep_hole_max=round(b["deep_hole"]["max"], 3) if b["deep_hole"]["max"] else None,
                   released_coverage_p99=round(b["coverage"]["p99"], 3),
                   released_outer_gap_max=round(b["outer_gap"]["max"], 3),
                   released_centres_outside=b["centres_outside"],
                   released_volume_ratio=round(shp["volume_ratio"], 4) if shp else None,
                   released_iou=round(shp["iou"], 4) if shp else None,
                   released_hausdorff_d=round(shp["hausdorff"], 3) if shp else None,
                   release_s=round(res.timings.get("release_s", 0.0), 2))
    print(row, flush=True)
    return row


def chart():
    """results/fill_speed.png from the committed CSV."""
    rows_ = read_csv(NAME)
    fig, axes = subplots(1, 3, figsize=(13, 4))
    for ax, key, target, label in zip(axes, ("deep_hole_max", "coverage_p99", "outer_gap_max"), (2.2, 0.75, 0.25),
                                      ("deepest hole / r", "surface coverage p99 / r", "outer layer gap / skin d")):
        for method, mk in (("growth", "o"), ("lattice", "s")):
            for shape, c in (("sphere", "C0"), ("cube_with_holes", "C1"), ("torus_mesh", "C2"), ("scan_like_mesh", "C3")):
                pts = [r for r in rows_ if r["method"] == method and r["shape"] == shape]
                if not pts:
                    continue
                ax.plot([r["wall_s"] for r in pts], [r[key] for r in pts], mk + "-", color=c, label=f"{method}, {shape}")
        ax.axhline(target, color="k", ls="--", lw=0.8)
        ax.set_xlabel("fill wall time (s)")
        ax.set_ylabel(label)
        ax.set_xscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle("ljw fill: accuracy vs time (dashed: issue targets)")
    save_figure(fig, NAME)


def main(argv=None):
    args = command_line(__doc__, argv, ("--quick", dict(action="store_true", help="a smaller, faster set")),
                        ("--big", dict(action="store_true", help="add the 100k-particle spheres")))
    if not args.chart:
        write_csv(NAME, rows(quick=args.quick, big=args.big),
                  {"skin_radius_m": R, "note": "growth on one core; final relaxation on both from 20k "
                                              "particles; machine shared: compare within one run"})
    chart()


if __name__ == "__main__":
    main()
