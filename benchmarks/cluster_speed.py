"""Scheduler path vs bare ``mpirun``: the same ~100k-particle deck at 1 and 2 tasks.

Deck (``--deck drop``, the default when the scenes stage is installed): the scenes' drop
(``ljw run SCENE.toml --deck-only``) of a built-in ball of 95,811 particles (size 25.3
spacings, LJ 12-6 + pairwise friction, gravity, floor), a short impact phase (~200 steps, no
minimisation) so each run takes about a minute.  ``--deck block``: the LJ 12-6 fcc block of
``templates/lj_block.lmp.j2`` with 29^3 cells (97,556 atoms), rho = 0.8442, T = 1, NVE.
For each repeat the four cases run interleaved (bare 1, sbatch 1, bare 2, sbatch 2; the pair
order alternates between repeats), each in a fresh copy of the prepared deck, so machine
noise hits them alike; medians and the sbatch/mpirun ratios of side-by-side pairs reported.

Per run: ``step_ms`` (LAMMPS loop time per step, from the log), ``lammps_s`` (LAMMPS's own
total wall time), ``wall_s`` (bare: mpirun process; sbatch: job start to end as submit.sh
recorded them), ``queue_s`` (sbatch only: submission to job start) and ``end_s`` (job end
to the scheduler reporting it ended).  Parallel efficiency = t(1) / (2 t(2)).

    python -m benchmarks.cluster_speed [--deck drop|block] [--repeats 3] [--steps 200] [--cells 29] [--chart]
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from benchmarks import command_line, read_csv, read_meta, save_figure, subplots, write_csv

NAME = "cluster_speed"
DROP_TOML = """kind = "drop"
impact_ratio = 0.05
duration = {duration!r}
release = 0.0
minimize = false
[object]
size = 25.3
load_ratio = 0.002
[outputs]
dump_every = 1000000
thermo_every = 50
restart_every = 1000000
"""


def _prepare(master: Path, deck: str, cells: int, steps: int) -> str:
    """Write the deck once into ``master``; return a description of it."""
    if master.exists():
        shutil.rmtree(master)
    if deck == "drop":
        master.parent.mkdir(parents=True, exist_ok=True)
        toml = master.parent / "drop100k.toml"
        ljw = str(Path(sys.executable).parent / "ljw")
        duration = 1e-3
        for _ in range(2):  # the second pass scales the duration to the scene's own time step
            toml.write_text(DROP_TOML.format(duration=duration))
            subprocess.run([ljw, "run", str(toml), "--out", str(master), "--deck-only", "--overwrite"], check=True,
                           capture_output=True)
            nsteps = int(re.findall(r"^run\s+(\d+)", (master / "in.lmp").read_text(), re.M)[-1])
            duration *= steps / nsteps
        natoms = int((master / "object.data").read_text().split(" atoms", 1)[0].split()[-1])
        return f"scenes drop (ljw run --deck-only), {natoms} particles, {nsteps} steps"
    from ljworkflow import engine
    from ljworkflow.rundir import RunDirectory
    from ljworkflow.units import Scales

    rd = RunDirectory.create(master)
    rd.file("in.lmp").write_text(engine.render("lj_block.lmp.j2", title="cluster benchmark", scales=Scales(),
                                               density=0.8442, cells=cells, temperature=1.0, seed=1234, rc=2.5,
                                               dt=0.005, thermo_every=steps, steps=steps))
    return f"templates/lj_block.lmp.j2, {4 * cells**3} atoms, {steps} steps"


def _copy(master: Path, dest: Path):
    from ljworkflow.rundir import RunDirectory

    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(master, dest)
    return RunDirectory(dest)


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
    args = command_line(__doc__, argv, ("--repeats", dict(type=int, default=3)), ("--steps", dict(type=int, default=200)),
                        ("--cells", dict(type=int, default=29)),
                        ("--deck", dict(choices=("drop", "block"),
                                        default="drop" if importlib.util.find_spec("ljworkflow.cli.run") else "block")))
    if args.chart:
        chart()
        return
    from ljworkflow import cluster

    cluster.sbatch_path()  # fail early, saying what to install
    load_before = os.getloadavg()
    work = Path(__file__).resolve().parents[1] / "runs" / "bench-cluster"
    described = _prepare(work / "master", args.deck, args.cells, args.steps)
    print(described, flush=True)
    rows = []
    for rep in range(args.repeats):
        for np_ in (1, 2):
            pair = (("mpirun", _bare), ("sbatch", _sbatch))
            for kind, fn in pair if rep % 2 == 0 else pair[::-1]:  # alternate who goes first
                rd = _copy(work / "master", work / f"{kind}-{np_}")
                row = {"repeat": rep, "load1": os.getloadavg()[0], **fn(rd, np_)}
                rows.append(row)
                print({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    natoms = int(re.search(r"(\d+) (?:particles|atoms)", described).group(1))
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
            summary.append({"path": kind, "ntasks": np_, "natoms": natoms,
                            "step_ms_median": m["step_ms"], "wall_s_median": m["wall_s"],
                            "queue_s_median": m.get("queue_s", 0.0), "end_s_median": m.get("end_s", 0.0),
                            "efficiency_step": med[kind, 1]["step_ms"] / (np_ * m["step_ms"]),
                            "efficiency_wall": med[kind, 1]["wall_s"] / (np_ * m["wall_s"]),
                            **_paired(rows, kind, np_)})
    info = {"deck": described, "repeats": args.repeats,
            "loadavg_before": load_before, "loadavg_after": os.getloadavg()}
    write_csv(f"{NAME}_runs", rows, info)
    write_csv(NAME, summary, info)
    chart()
    for s in summary:
        print(s, flush=True)


def _paired(rows, kind: str, np_: int) -> dict:
    """sbatch / mpirun ratios of the runs side by side in one repeat: median, min, max."""
    if kind == "mpirun":
        return {"step_ratio_sbatch_over_mpirun": 1.0, "wall_ratio_sbatch_over_mpirun": 1.0}
    out = {}
    for key in ("step", "wall"):
        col = "step_ms" if key == "step" else "wall_s"
        r = [next(x for x in rows if x["repeat"] == rep and x["path"] == "sbatch" and x["ntasks"] == np_)[col]
             / next(x for x in rows if x["repeat"] == rep and x["path"] == "mpirun" and x["ntasks"] == np_)[col]
             for rep in sorted({x["repeat"] for x in rows})]
        out.update({f"{key}_ratio_sbatch_over_mpirun": statistics.median(r), f"{key}_ratio_min": min(r),
                    f"{key}_ratio_max": max(r)})
    return out


def chart():
    """results/cluster_speed.png from the summary CSV; the deck and repeats from its meta.json."""
    summary, info = read_csv(NAME), read_meta(NAME)
    fig, (a, b) = subplots(1, 2, figsize=(10, 4))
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
    a.set(xlabel="MPI tasks", ylabel="time per step (ms)", xticks=[1, 2])
    b.set(xlabel="MPI tasks", ylabel="parallel efficiency t1/(N tN)", xticks=[1, 2], ylim=(0, 1.1))
    a.legend(fontsize=8)
    b.legend(fontsize=8)
    fig.suptitle(f"{info['deck']} (medians of {info['repeats']})", fontsize=10)
    save_figure(fig, NAME)


if __name__ == "__main__":
    main()
