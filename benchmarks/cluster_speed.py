"""Scheduler path vs bare ``mpirun``: the same ~100k-atom deck at 1 and 2 tasks.

Deck: the LJ 12-6 fcc block of ``templates/lj_block.lmp.j2`` with 29^3 cells (97,556 atoms;
the scenes' 100k drop deck was not available when this was written), rho = 0.8442, T = 1,
r_c = 2.5, NVE.  For each repeat the four cases run interleaved (bare 1, sbatch 1, bare 2,
sbatch 2) so machine noise hits them alike; medians are reported.

Per run: ``step_ms`` (LAMMPS loop time per step, from the log), ``lammps_s`` (LAMMPS's own
total wall time), ``wall_s`` (bare: mpirun process; sbatch: job start to end as submit.sh
recorded them), ``queue_s`` (sbatch only: submission to job start) and ``end_s`` (job end
to the scheduler reporting it ended).  Parallel efficiency = t(1) / (2 t(2)).

    python -m benchmarks.cluster_speed [--repeats 3] [--steps 200] [--cells 29]
"""

from __future__ import annotations

import argparse
import re
import statistics
import time
from pathlib import Path

from benchmarks import RESULTS, write_csv

NAME = "cluster_speed"


def _deck(path: Path, cells: int, steps: int):
    from ljworkflow import engine
    from ljworkflow.rundir import RunDirectory
    from ljworkflow.units import Scales

    rd = RunDirectory.create(path, overwrite=True)
    rd.file("in.lmp").write_text(engine.render("lj_block.lmp.j2", title="cluster benchmark", scales=Scales(),
                                               density=0.8442, cells=cells, temperature=1.0, seed=1234, rc=2.5,
                                               dt=0.005, thermo_every=steps, steps=steps))
    for p in rd.path.glob("*"):
        if p.name.startswith(("log.", "slurm-", "jobs.log")):
            p.unlink()
    return rd


def _log_times(log: Path) -> tuple[float, int, float]:
    text = log.read_text()
    loop = re.search(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps", text, re.M)
    total = re.search(r"^Total wall time: (\d+):(\d+):(\d+)", text, re.M)
    h, m, s = map(int, total.groups())
    return float(loop.group(1)) / int(loop.group(3)), int(loop.group(2)), h * 3600 + m * 60 + s


def _bare(rd, np_: int) -> dict:
    from ljworkflow import engine

    out = engine.run_mpirun(rd.path, np_)
    step, procs, lammps = _log_times(rd.file("log.lammps"))
    assert procs == np_
    return {"path": "mpirun", "ntasks": np_, "step_ms": step * 1e3, "lammps_s": lammps, "wall_s": out["wall_time"]}


def _sbatch(rd, np_: int) -> dict:
    from ljworkflow import cluster

    cluster.write_submit(rd.path, ntasks=np_, time="00:30:00")
    t_submit = time.time()
    (job,) = cluster.submit(rd.path)
    states = cluster.wait_for([job], poll=0.1, timeout=3600)
    t_seen = time.time()
    st = cluster.status(rd.path)
    assert st["status"] == "complete" and states[job] == "COMPLETED", st
    ev = cluster.job_events(rd.path)[job]
    t_start = float(re.search(r"\bt=(\S+)", ev[0]).group(1))
    t_end = float(re.search(r"\bt=(\S+)", ev[-1]).group(1))
    step, procs, lammps = _log_times(rd.file("log.lammps"))
    assert procs == np_
    return {"path": "sbatch", "ntasks": np_, "step_ms": step * 1e3, "lammps_s": lammps, "wall_s": t_end - t_start,
            "queue_s": t_start - t_submit, "end_s": t_seen - t_end}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--cells", type=int, default=29)
    args = ap.parse_args(argv)
    from ljworkflow import cluster

    cluster.sbatch_path()  # fail early, saying what to install
    import os

    load_before = os.getloadavg()
    work = Path(__file__).resolve().parents[1] / "runs" / "bench-cluster"
    rows = []
    for rep in range(args.repeats):
        for np_ in (1, 2):
            for kind, fn in (("mpirun", _bare), ("sbatch", _sbatch)):
                rd = _deck(work / f"{kind}-{np_}", args.cells, args.steps)
                row = {"repeat": rep, **fn(rd, np_)}
                rows.append(row)
                print({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    natoms = 4 * args.cells**3
    med = {}
    for kind in ("mpirun", "sbatch"):
        for np_ in (1, 2):
            sel = [r for r in rows if r["path"] == kind and r["ntasks"] == np_]
            med[kind, np_] = {k: statistics.median(r[k] for r in sel) for k in sel[0] if k not in ("path", "ntasks",
                                                                                                  "repeat")}
    summary = []
    for kind in ("mpirun", "sbatch"):
        for np_ in (1, 2):
            m = med[kind, np_]
            summary.append({"path": kind, "ntasks": np_, "natoms": natoms, "steps": args.steps,
                            "step_ms_median": m["step_ms"], "wall_s_median": m["wall_s"],
                            "queue_s_median": m.get("queue_s", 0.0), "end_s_median": m.get("end_s", 0.0),
                            "efficiency_step": med[kind, 1]["step_ms"] / (np_ * m["step_ms"]),
                            "efficiency_wall": med[kind, 1]["wall_s"] / (np_ * m["wall_s"]),
                            "step_ratio_sbatch_over_mpirun": m["step_ms"] / med["mpirun", np_]["step_ms"],
                            "wall_ratio_sbatch_over_mpirun": m["wall_s"] / med["mpirun", np_]["wall_s"]})
    info = {"deck": "templates/lj_block.lmp.j2", "cells": args.cells, "natoms": natoms, "steps": args.steps,
            "repeats": args.repeats, "note": "100k-atom LJ block stands in for the scenes' 100k drop deck",
            "loadavg_before": load_before, "loadavg_after": os.getloadavg()}
    write_csv(f"{NAME}_runs", rows, info)
    write_csv(NAME, summary, info)
    _plot(summary, natoms, args)
    for s in summary:
        print(s, flush=True)


def _plot(summary, natoms, args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    w = 0.35
    for i, kind in enumerate(("mpirun", "sbatch")):
        rows = [s for s in summary if s["path"] == kind]
        x = [r["ntasks"] + (i - 0.5) * w for r in rows]
        a.bar(x, [r["step_ms_median"] for r in rows], w, label=f"{kind}: LAMMPS loop")
        b.bar(x, [r["efficiency_step"] for r in rows], w, label=kind)
        q = [r["queue_s_median"] + r["end_s_median"] for r in rows]
        if any(q):
            for xi, r, qi in zip(x, rows, q):
                a.annotate(f"+{qi:.1f} s sched.", (xi, r["step_ms_median"]), ha="center", va="bottom", fontsize=8)
    a.set(xlabel="MPI tasks", ylabel="time per step (ms)", xticks=[1, 2],
          title=f"{natoms} atoms LJ, {args.steps} steps (medians of {args.repeats})")
    b.set(xlabel="MPI tasks", ylabel="parallel efficiency t1/(N tN)", xticks=[1, 2], ylim=(0, 1.1))
    a.legend(fontsize=8)
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / f"{NAME}.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
