"""100k-particle drop: share of wall time inside LAMMPS and parallel efficiency on 2 ranks,
side by side with bare ``lmp`` on the same deck.

For each rank count k in (1, 2), alternating, ``repeats`` times:
  * scene path: ``scenes.run(scene, ranks=k)`` (prepare + run; in-process for k = 1, mpirun for k = 2);
  * bare: ``mpirun -np k lmp -in in.lmp`` on the deck the scene path prepared.
Share inside LAMMPS, two ways: bare wall / scene-path wall (what the same deck costs
without Python; noisy on a shared machine) and, within one scene-path run, the deck
execution's wall time / the whole call (prepare + run).  Parallel efficiency = T(1) / (2 T(2)).
Medians over repeats; the 1-minute load average is recorded with every row.

    python -m benchmarks.scene_speed [--size 25.6] [--steps 200] [--repeats 3] [--chart]
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv
from ljworkflow import _runtime, engine, scenes
from ljworkflow.rundir import read_manifest

NAME = "scene_speed"


def _loop_time(log: Path) -> float:
    return sum(float(x) for x in re.findall(r"^Loop time of ([0-9.eE+-]+)", log.read_text(), re.M))


def main(argv=None):
    a = command_line(__doc__, argv,
                     ("--size", dict(type=float, default=25.6, help="ball radius in spacings (25.6 -> ~100k particles)")),
                     ("--steps", dict(type=int, default=200)), ("--repeats", dict(type=int, default=3)))
    if a.chart:
        chart()
        return 0
    base = scenes.BUILTIN["drop-elastic"]
    sc = replace(base, name="bench", minimize=False, release=0.0,
                 object=replace(base.object, size=a.size),
                 outputs=scenes.Outputs(dump_every=10**6, thermo_every=50, restart_every=10**6))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        probe = scenes.prepare(sc, Path(tmp) / "probe")
        dt = probe.manifest["derived"]["dt"]
        natoms = probe.manifest["derived"]["natoms"]
        sc = replace(sc, duration=a.steps * dt * 0.9999)  # the impact phase only, `steps` steps
        for rep in range(a.repeats):
            for k in (1, 2):
                out = Path(tmp) / f"s{k}_{rep}"
                t0 = time.perf_counter()
                scenes.run(sc, out, ranks=k, overwrite=True, measure_figures=False)
                t_scene = time.perf_counter() - t0
                man = read_manifest(out)
                steps = man["derived"]["steps"]
                run_wall = man["timing"]["wall_time"]  # LAMMPS part of the scene path (deck execution)
                loop_scene = _loop_time(out / "log.lammps")
                # bare LAMMPS, same deck, same folder (outputs overwritten)
                cmd = engine.mpirun_command(k, "in.lmp", "log.bare.lammps")
                t0 = time.perf_counter()
                subprocess.run(cmd, cwd=out, env=_runtime.subprocess_env(), check=True, stdout=subprocess.DEVNULL)
                t_bare = time.perf_counter() - t0
                loop_bare = _loop_time(out / "log.bare.lammps")
                rows.append({"repeat": rep, "ranks": k, "loadavg_1min": os.getloadavg()[0], "natoms": natoms, "steps": steps, "scene_wall_s": t_scene,
                             "bare_wall_s": t_bare, "scene_loop_s": loop_scene, "bare_loop_s": loop_bare,
                             "scene_run_wall_s": run_wall, "share_in_run": run_wall / t_scene,
                             "share_in_lammps": t_bare / t_scene,
                             "us_per_atom_step": 1e6 * loop_bare * k / (natoms * steps)})
                print(rows[-1], flush=True)
    summary = _summary(rows)[1]
    print(summary)
    write_csv(NAME, rows, {"summary": summary, "what": __doc__.splitlines()[0]})
    chart()
    return 0


def _summary(rows) -> tuple[dict, dict]:
    """Medians per rank count, and the shares and efficiencies from them."""
    med = {}
    for k in (1, 2):
        sel = [r for r in rows if r["ranks"] == k]
        med[k] = {key: float(np.median([r[key] for r in sel])) for key in ("scene_wall_s", "bare_wall_s",
                                                                             "scene_loop_s", "bare_loop_s",
                                                                             "share_in_lammps", "share_in_run",
                                                                             "loadavg_1min")}
    summary = {"natoms": rows[0]["natoms"], "steps": rows[0]["steps"],
               "share_in_lammps_1": med[1]["share_in_lammps"], "share_in_lammps_2": med[2]["share_in_lammps"],
               "share_in_run_1": med[1]["share_in_run"], "share_in_run_2": med[2]["share_in_run"],
               "loadavg_1min": med[1]["loadavg_1min"],
               "efficiency_scene": med[1]["scene_wall_s"] / (2 * med[2]["scene_wall_s"]),
               "efficiency_bare": med[1]["bare_wall_s"] / (2 * med[2]["bare_wall_s"]),
               "efficiency_loop_bare": med[1]["bare_loop_s"] / (2 * med[2]["bare_loop_s"])}
    return med, summary


def chart():
    """results/scene_speed.png from the committed CSV (medians recomputed from its rows)."""
    med, summary = _summary(read_csv(NAME))
    fig, ax = subplots(1, 2, figsize=(9, 4))
    x = np.arange(2)
    for off, key, lab in ((-0.2, "scene_wall_s", "scene path (ljworkflow)"), (0.2, "bare_wall_s", "bare lmp")):
        ax[0].bar(x + off, [med[k][key] for k in (1, 2)], width=0.4, label=lab)
    ax[0].set_xticks(x, ["1 rank", "2 ranks"])
    ax[0].set_ylabel("wall time, s (median)")
    ax[0].set_title(f"{int(summary['natoms'])} particles, {int(summary['steps'])} steps, "
                    f"load avg {summary['loadavg_1min']:.1f}", fontsize=10)
    ax[0].legend(fontsize=8)
    ax[1].bar([0, 1, 2], [summary["share_in_run_1"], summary["share_in_run_2"], summary["efficiency_scene"]],
              color=["tab:blue", "tab:blue", "tab:green"])
    ax[1].bar([3], [summary["efficiency_bare"]], color="tab:orange")
    ax[1].axhline(0.95, color="k", ls="--", lw=0.8)
    ax[1].axhline(0.85, color="k", ls=":", lw=0.8)
    ax[1].set_xticks([0, 1, 2, 3], ["in LAMMPS\n1 rank", "in LAMMPS\n2 ranks", "efficiency\nscene", "efficiency\nbare"])
    ax[1].set_ylim(0, 1.1)
    ax[1].set_title("targets: share >= 0.95 (--), efficiency >= 0.85 (:)", fontsize=10)
    save_figure(fig, NAME)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
