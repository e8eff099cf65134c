"""Regime map of a drop: rho g H / E x impact energy per particle / binding energy -> regime.

Short runs of the drop scene on a small built-in fcc ball (lattice LJ 12-6, pairwise friction);
each run ends with a release phase (gravity and floor removed), then the final shape is
classified against the relaxed initial one (ljworkflow.analysis.regime): elastic (RMSD after
rigid alignment < 5 % of the size), plastic, fragmentation (largest piece < 95 % of the
particles).  The chart picks the defaults of the built-in drop-elastic / drop-plastic scenes.

    python -m benchmarks.regime_map [--size 4] [--chart]
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv
from ljworkflow import analysis, scenes
from ljworkflow.errors import UnstableSimulation
from ljworkflow.particles import read_data
from ljworkflow.rundir import read_manifest
from ljworkflow.units import Scales

NAME = "regime_map"
LOADS = (0.001, 0.003, 0.01, 0.03, 0.1)
IMPACTS = (0.03, 0.1, 0.3, 1.0, 3.0)


def one(load: float, impact: float, size: float, work: Path) -> dict:
    sc = replace(scenes.BUILTIN["drop-elastic"], name="regime", impact_ratio=impact,
                 object=replace(scenes.BUILTIN["drop-elastic"].object, size=size, load_ratio=load),
                 outputs=scenes.Outputs(dump_every=10**6, thermo_every=200, restart_every=10**6))
    out = work / f"L{load}_I{impact}"
    t0 = time.perf_counter()
    try:
        scenes.run(sc, out, overwrite=True, measure_figures=False)
    except UnstableSimulation:  # what a user would do: the guard's suggestion, half the time step
        sc = replace(sc, dt_factor=0.5 * sc.dt_factor)
        scenes.run(sc, out, overwrite=True, measure_figures=False)
    S = Scales.from_dict(read_manifest(out)["scales"])
    ref, fin = read_data(out / "initial.data", S), read_data(out / "final.data", S)
    r = analysis.regime(ref.positions, fin.positions, ref.radii)
    return {"load_ratio": load, "impact_ratio": impact, **r, "natoms": len(ref), "dt_factor": sc.dt_factor,
            "wall_s": time.perf_counter() - t0}


def main(argv=None):
    a = command_line(__doc__, argv, ("--size", dict(type=float, default=4.0)))
    if a.chart:
        chart()
        return 0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for load in LOADS:
            for imp in IMPACTS:
                rows.append(one(load, imp, a.size, Path(tmp)))
                print(rows[-1], flush=True)
    write_csv(NAME, rows, {"object_size_spacings": a.size, "what": __doc__.splitlines()[0]})
    chart()
    return 0


def chart():
    """results/regime_map.png from the committed CSV."""
    rows = read_csv(NAME)
    colors = {"elastic": "tab:blue", "plastic": "tab:orange", "fragmentation": "tab:red"}
    fig, ax = subplots(figsize=(7.6, 4.8))  # wider: the legend sits right of the axes
    for kind, c in colors.items():
        sel = [r for r in rows if r["regime"] == kind]
        ax.scatter([r["load_ratio"] for r in sel], [r["impact_ratio"] for r in sel], c=c, s=120, label=kind)
    for r in rows:
        ax.annotate(f"{r['rmsd_ratio']:.2f}", (r["load_ratio"], r["impact_ratio"]), fontsize=7,
                    xytext=(0, -14), textcoords="offset points", ha="center")
    for name in ("drop-elastic", "drop-plastic"):
        s = scenes.BUILTIN[name]
        ax.scatter([s.object.load_ratio], [s.impact_ratio], marker="*", s=260, facecolors="none", edgecolors="k")
        ax.annotate(name, (s.object.load_ratio, s.impact_ratio), xytext=(6, 6), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\rho g H / E$")
    ax.set_ylabel("impact energy per particle / pair binding energy")
    ax.set_title("drop regimes (labels: RMSD / size after release)", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)  # covers no point
    save_figure(fig, NAME)


if __name__ == "__main__":
    sys.exit(main())
