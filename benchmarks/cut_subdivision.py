"""Cutting with vs without adaptive subdivision (paper §4.1.1, figures 2-3): coherence, shape, particles, wall time.

Two released two-layer fills (layer ratio 2): a 2D rectangle (20 x 12 mm) and a 3D block
(12 x 12 x 8 mm), skin radius 0.5 mm, cut by the built-in scenes ``cut-2d`` / ``cut`` (a blade a
quarter skin radius thick, 2 % of the chain sound speed) with and without subdivision.  Layer
coherence: kernel particles within one skin diameter of the current surface or the blade, per
dump frame.  Shape error: aligned RMSD over the size of the particles starting more than two kernel
diameters from the blade's plane (the two halves moving apart counts).  Bookkeeping: the wall time
of detection, subdivision and re-reading, over the run's.

    python -m benchmarks.cut_subdivision [--chart]
"""

from __future__ import annotations

import csv
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv
from ljworkflow import fill, shapes
from ljworkflow.scene import spec
from ljworkflow.scene.cut import dump_frames
from ljworkflow.scene.run import run

NAME = "cut_subdivision"
SERIES = "cut_subdivision_series"
FRAMES = "cut_subdivision_frames"  # the 2D cut's particles at four frames (paper figures 2 and 3)
CASES = {"2d": ("cut-2d", lambda: shapes.Polygon(np.array([[0, 0], [40, 0], [40, 24], [0, 24]]) * 0.5e-3)),
         "3d": ("cut", lambda: shapes.Block(lo=(-6e-3, -6e-3, -4e-3), hi=(6e-3, 6e-3, 4e-3)))}


def one(case: str, work: Path) -> tuple[list[dict], list[dict], list[dict]]:
    scene_name, shape = CASES[case]
    f = fill.fill(shape(), radius=0.5e-3, layers=2, out=work / f"fill_{case}", progress=False)
    rows, series, frames = [], [], []
    for sub in (True, False):
        sc = spec.builtin(scene_name, subdivision=sub)
        sc = replace(sc, object=replace(sc.object, fill=str(f.run_dir)))
        out = work / f"{case}_{sub}"
        t0 = time.perf_counter()
        m = run(sc, out, overwrite=True)
        wall = time.perf_counter() - t0
        fig = m["figures"]
        s = fig["subdivision"]
        rows.append({"case": case, "subdivision": sub, "particles_initial": len(f.model),
                     "particles_final": sum(fig["particles"].values()),
                     "kernel_near_surface_max": fig["coherence"]["kernel_near_surface_max"],
                     "kernel_near_surface_final": fig["coherence"]["kernel_near_surface_final"],
                     "shape_error_away": fig["shape_error_away"], "events": s["events"], "children": s["children"],
                     "conservation_max": max(s["conservation"].values()),
                     "energy_jump_mean_kernel_eps": s.get("energy_jump_mean_kernel_eps", 0.0),
                     "bookkeeping_fraction": s.get("bookkeeping_fraction") or 0.0, "wall_time_s": wall,
                     "steps": m["derived"]["steps"]})
        with open(out / "cut_metrics.csv") as fh:
            for r in csv.DictReader(fh):
                series.append({"case": case, "subdivision": sub, "step": int(r["step"]),
                               "kernel_near_surface": int(r["kernel_near_surface"]), "particles": int(r["particles"])})
        if case == "2d":
            got = list(dump_frames(out / "traj.lammpstrj"))
            for k in np.linspace(0, len(got) - 1, 4).astype(int):
                step, fm = got[k]
                frames += [{"subdivision": sub, "step": step, "x": p[0], "y": p[1], "radius": r, "type": t}
                           for p, r, t in zip(fm.positions, fm.radii, fm.types)]
        print(rows[-1], flush=True)
    return rows, series, frames


def main(argv=None):
    if not command_line(__doc__, argv).chart:
        rows, series, frames = [], [], []
        with tempfile.TemporaryDirectory() as tmp:
            for case in CASES:
                r, s, f = one(case, Path(tmp))
                rows += r
                series += s
                frames += f
        write_csv(NAME, rows, {"what": __doc__.splitlines()[0]})
        write_csv(SERIES, series, {"what": "per dump frame: " + __doc__.splitlines()[0]})
        write_csv(FRAMES, frames, {"what": "2D cut, four frames, reduced units: " + __doc__.splitlines()[0]})
    chart()
    return 0


def chart():
    """results/cut_subdivision.png from the committed CSVs."""
    rows, series = read_csv(NAME), read_csv(SERIES)
    fig, axes = subplots(2, 2, figsize=(10, 7))
    for case, style in (("2d", "-"), ("3d", "--")):
        for sub, color in ((True, "C0"), (False, "C3")):
            sel = [r for r in series if r["case"] == case and r["subdivision"] == sub]
            lab = f"{case}, {'with' if sub else 'without'} subdivision"
            axes[0, 0].plot([r["step"] for r in sel], [r["kernel_near_surface"] for r in sel], style, color=color,
                            label=lab)
            axes[0, 1].plot([r["step"] for r in sel], [r["particles"] for r in sel], style, color=color, label=lab)
    axes[0, 0].set(xlabel="step", ylabel="kernel particles near the surface", title="layer coherence")
    axes[0, 1].set(xlabel="step", ylabel="particles", title="particle count")
    axes[0, 0].legend(fontsize=7)
    labels = [f"{r['case']} {'with' if r['subdivision'] else 'without'}" for r in rows]
    x = np.arange(len(rows))
    colors = ["C0" if r["subdivision"] else "C3" for r in rows]
    axes[1, 0].bar(x, [r["wall_time_s"] for r in rows], color=colors)
    for k, r in enumerate(rows):
        if r["subdivision"]:
            axes[1, 0].text(k, r["wall_time_s"], f"{100 * r['bookkeeping_fraction']:.0f} % bookkeeping",
                            ha="center", va="bottom", fontsize=7)
    axes[1, 0].set(xticks=x, xticklabels=labels, ylabel="wall time, s", title="wall time (shared 2-core VM)")
    axes[1, 1].bar(x, [r["shape_error_away"] for r in rows], color=colors)
    axes[1, 1].set(xticks=x, xticklabels=labels, ylabel="RMSD / size", title="shape error away from the cut")
    for ax in axes[1]:
        ax.tick_params(axis="x", labelsize=7)
    save_figure(fig, NAME)
    frames_chart()


def frames_chart():
    """results/cut_subdivision_frames.png: the 2D cut with (paper figure 3) and without (figure 2)."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    rows = read_csv(FRAMES)
    fig, axes = subplots(2, 4, figsize=(14, 5.5))
    for ax_row, sub in zip(axes, (False, True)):
        steps = sorted({r["step"] for r in rows if r["subdivision"] == sub})
        for ax, step in zip(ax_row, steps):
            sel = [r for r in rows if r["subdivision"] == sub and r["step"] == step]
            ax.add_collection(PatchCollection([Circle((r["x"], r["y"]), r["radius"]) for r in sel],
                                              array=np.array([r["type"] for r in sel]), cmap="coolwarm", ec="k",
                                              lw=0.2))
            ax.set_aspect("equal")
            ax.autoscale()
            ax.set_title(f"{'with' if sub else 'without'} subdivision, step {step:.0f}", fontsize=8)
    save_figure(fig, FRAMES)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
