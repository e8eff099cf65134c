"""Pair-style speed vs force accuracy, cutoff tolerance trade-off, and time-step stability.

1. ``pair_speed.csv``: one thermal fcc solid (``--cells``^3 x 4 atoms, 1 core, in-process
   LAMMPS, kT = 0.1 eps), the same cutoff for every style (12-6 at eta_c = 0.02, rc = 2.162 r0):
   ljworkflow tables (auto N and style for 1e-5 and 1e-3, and fixed linear / spline N) vs
   ``lj/cut`` vs ``lj/cut/opt`` vs ``nm/cut`` vs ``mie/cut`` vs ``lepton``, for 12-6 and 11.3-5.7.
   Time per step: CPU time of the in-process run, median over ``--repeats`` alternating runs
   of ``--steps`` steps (after a warm-up); ratio to lj/cut of the same repeat.  Force error: max |F - F_exact| / |F_min|
   over [0.85 r0, rc) from LAMMPS ``pair_write`` (7777 points, off the table grid).
2. ``pair_speed_eta.csv``: eta_c vs rc, neighbours, time per step (auto table), NVE energy
   drift, and the measured Young modulus's deviation from the long-cutoff value at fixed eps.
3. ``pair_speed_dt.csv``: time-step factor C (dt = C / omega_max) vs energy drift and blow-up.
4. ``pair_speed_process.csv`` (part ``process``): what a user waits for.  Whole ``lmp`` processes
   pinned to one core (``taskset``), 20^3 x 4 = 32,000 atoms, an LJ melt (T* = 1, rho = 0.8442
   sigma^-3) and a thermal fcc solid (T* = 0.1), the 11.3-5.7 material of
   ``ljw targets --n 11.3 --m 5.7 --eta-c 0.01``: the nm/ljw plugin, the automatic table (1e-5) and
   nm/cut against lj/cut at the same r0, eps and cutoff; in the solid also two types (3 type pairs)
   and the friction overlay (hybrid/overlay with dpd/tstat) against lj/cut set up the same way.
   ``--pairs`` alternating repeats (order reversed every other one); per repeat the ratio of
   LAMMPS's loop time (and of the process wall time) to its reference of the same repeat; median
   and range.  The 1.15 target counts as "met" only when the whole range is below it, else
   "not shown": on a shared machine a median alone can come from the noise.

    python -m benchmarks.pair_speed [--cells 13] [--steps 300] [--repeats 5] [--parts speed,eta,dt,process]
                                    [--pairs 7] [--process-steps 100] [--core N] [--ranks N] [--only ROWS]
                                    [--chart]
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv

NAME = "pair_speed"


def _material(n, m, rc=None, eta_c=0.02):
    from ljworkflow.targets import derive

    return derive(1e-3, young=3e5, n=n, m=m, rc=rc, eta_c=eta_c)


def _lattice_density(mat):
    a = mat.extras["spacing_over_r0"] * 2**0.5
    return 4.0 / a**3


def _force_error(mat, directory, pw):
    from ljworkflow.tables import read_table_file

    pot = mat.pair(1, 1).potential.scaled(mat.scales.length, mat.scales.energy)
    r, _, f = read_table_file(directory / pw)["PW"]
    return float(np.max(np.abs(f - pot.force(r))) / abs(pot.f_min))


def _sim(mat, tb, style, directory, cells, steps_thermo, writes=()):
    from ljworkflow import engine

    deck = engine.render("pair_bench.lmp.j2", scales=mat.scales, tables=tb, style=style, cells=cells,
                         lattice_density=_lattice_density(mat), temperature=0.1, seed=2024, dt=mat.dt / mat.scales.time,
                         thermo_every=steps_thermo, writes=list(writes))
    sim = engine.Simulation(directory, log=None)
    sim.commands(deck)
    return sim


def speed(cells: int, steps: int, repeats: int, work: Path) -> list[dict]:
    from ljworkflow.tables import ERROR_FROM, write_tables

    m126 = _material(12.0, 6.0)
    rc = m126.pair(1, 1).rc
    mnon = _material(11.3, 5.7, rc=rc)
    configs = []  # (label, material, style, tables kwargs)
    for tag, mat in (("12-6", m126), ("11.3-5.7", mnon)):
        base = [("table auto 1e-5", "material", dict(force_tolerance=1e-5, native=False)),
                ("table auto 1e-3", "material", dict(force_tolerance=1e-3, native=False)),
                ("table linear 1000", "material", dict(style="linear", n=1000, native=False)),
                ("table linear 20000", "material", dict(style="linear", n=20000, native=False)),
                ("table linear 100000", "material", dict(style="linear", n=100000, native=False)),
                ("table spline 2000", "material", dict(style="spline", n=2000, native=False)),
                ("nm/cut", "nm", {}), ("mie/cut", "mie", {}), ("lepton", "lepton", {})]
        if tag == "12-6":
            base = [("lj/cut", "lj/cut", {}), ("lj/cut/opt", "lj/cut/opt", {}),
                    ("ljworkflow default (lj/cut/opt)", "material", dict(force_tolerance=1e-5))] + base
        for label, style, kw in base:
            configs.append((tag, label, mat, style, kw))
    prepared = []
    for k, (tag, label, mat, style, kw) in enumerate(configs):
        d = work / f"speed_{k}"
        d.mkdir(parents=True, exist_ok=True)
        tb = write_tables(mat, d, **kw)
        s = tb.sections[0]
        writes = [dict(i=1, j=1, points=7777, lo=ERROR_FROM * s.r0, hi=s.rc * (1 - 1e-9), file="pw.txt", keyword="PW")]
        (d / "pw.txt").unlink(missing_ok=True)
        with _sim(mat, tb, style, d, 2, 100, writes):
            pass
        err = _force_error(mat, d, "pw.txt")
        tabled = style == "material" and tb.style == "table"
        prepared.append(dict(pot=tag, config=label, style=style, table_style=tb.table_style if tabled else "",
                             N=tb.N if tabled else "", force_error=err,
                             _mat=mat, _tb=tb, _dir=d, times=[]))
        print(f"{tag:9s} {label:32s} force error {err:.2e}", flush=True)
    for rep in range(repeats):
        order = prepared if rep % 2 == 0 else prepared[::-1]  # alternate the order against drifts
        for row in order:
            with _sim(row["_mat"], row["_tb"], row["style"], row["_dir"], cells, steps) as sim:
                sim.run(20)  # warm-up: neighbour lists, caches
                # CPU time of this process (LAMMPS runs in it, one thread): insensitive to other
                # jobs sharing the cores, which swing wall-clock ratios by +-30% on a loaded machine
                t0 = time.process_time()
                sim.run(steps)
                row["times"].append((time.process_time() - t0) / steps)
                natoms = sim.natoms
        print(f"repeat {rep + 1}/{repeats} done", flush=True)
    ref = {rep: next(r for r in prepared if r["config"] == "lj/cut")["times"][rep] for rep in range(repeats)}
    rows = []
    for r in prepared:
        ratios = [t / ref[k] for k, t in enumerate(r["times"])]
        rows.append(dict(pot=r["pot"], config=r["config"], table_style=r["table_style"], N=r["N"], natoms=natoms,
                         steps=steps, repeats=repeats, ms_per_step=1e3 * statistics.median(r["times"]),
                         ratio_lj_cut=statistics.median(ratios), ratio_min=min(ratios), ratio_max=max(ratios),
                         force_error=r["force_error"]))
    return rows


#: the issue's target: the plugin's time per step relative to lj/cut
TARGET = 1.15
_LOOP = re.compile(r"^Loop time of ([0-9.eE+-]+) on", re.M)


def _process_configs(work: Path) -> list[dict]:
    """Run directories: (system, label, reference label, directory) with their decks written."""
    from ljworkflow import engine
    from ljworkflow.potentials import sigma_at_minimum
    from ljworkflow.tables import friction_overlay, write_tables

    one = _material(11.3, 5.7, eta_c=0.01)
    two = _two_types()
    rows = []

    def add(system, label, ref, mat, tb, density, temperature, ntypes=1, friction=None, steps=100):
        d = work / f"process_{len(rows)}"
        d.mkdir(parents=True, exist_ok=True)
        if label.endswith("lj/cut"):  # lj/cut at the same r0, eps and cutoffs: the same sections
            tb = replace(tb, style="lj/cut", plugin="", filename="", table_style="", N=0)
        elif tb.plugin:
            from ljworkflow.native import build

            build.install(d)
        deck = engine.render("pair_bench.lmp.j2", scales=mat.scales, tables=tb, style="nm" if label == "nm/cut"
                             else "material", cells=20, lattice_density=density, temperature=temperature,
                             seed=2024, dt=mat.dt / mat.scales.time, thermo_every=1000, writes=[], ntypes=ntypes,
                             friction=friction, steps=steps)
        (d / "in.lmp").write_text(deck)
        rows.append(dict(system=system, config=label, reference=ref, dir=d, loop=[], wall=[],
                         pair_style="nm/cut" if label == "nm/cut" else
                         f"table {tb.table_style} {tb.N}" if tb.style == "table" else tb.style))

    solid = _lattice_density(one)
    sigma = sigma_at_minimum(1.0)
    for system, density, temperature in (("LJ melt T*=1", 0.8442 / sigma**3, 1.0), ("solid T*=0.1", solid, 0.1)):
        d0 = work / "tables"
        d0.mkdir(parents=True, exist_ok=True)
        plug = write_tables(one, d0, "plugin.table", style="plugin")
        table = write_tables(one, d0, "auto.table", force_tolerance=1e-5)
        for label, tb in (("lj/cut", plug), ("nm/ljw", plug), ("table auto 1e-5", table), ("nm/cut", plug)):
            add(system, label, "lj/cut", one, tb, density, temperature)
            if tb.style == "table":
                (work / f"process_{len(rows) - 1}" / tb.filename).write_bytes((d0 / tb.filename).read_bytes())
    plug2 = write_tables(two, work / "tables", "plugin2.table", style="plugin")
    dens2 = _lattice_density(two) / max(s.r0 for s in plug2.sections) ** 3
    for label in ("2 types lj/cut", "2 types nm/ljw"):
        add("solid T*=0.1", label, "2 types lj/cut", two, plug2, dens2, 0.1, ntypes=2)
    fr = friction_overlay(plug, 1.0)
    for label in ("friction lj/cut", "friction nm/ljw"):
        add("solid T*=0.1", label, "friction lj/cut", one, plug, solid, 0.1, friction=fr)
    return rows


def _two_types():
    from ljworkflow.targets import derive

    return derive([1e-3, 1.1e-3], young=3e5, n=11.3, m=5.7, eta_c=0.01)


def _run_pinned(d: Path, core: int, ranks: int = 1) -> tuple[float, float]:
    """(LAMMPS loop time, process wall time) of ``lmp -in in.lmp`` pinned to ``core``, or of
    ``mpirun -np ranks lmp ...`` on every core for ``ranks`` > 1."""
    from ljworkflow import _runtime
    from ljworkflow.engine import mpirun_command

    cmd = (["taskset", "-c", str(core), str(_runtime.rank_executable()), "-nocite", "-in", "in.lmp", "-log",
            "log.lammps", "-screen", "none"] if ranks == 1 else mpirun_command(ranks) + ["-screen", "none"])
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=d, env=_runtime.subprocess_env(), check=True, capture_output=True)
    wall = time.perf_counter() - t0
    loop = _LOOP.findall((d / "log.lammps").read_text())
    return float(loop[-1]), wall


def process_speed(work: Path, pairs: int, steps: int, core: int, ranks: int = 1, only=()) -> list[dict]:
    """``only``: "system/config" names to run (their references come along); empty: every row."""
    rows = _process_configs(work)
    if only:
        keep = {(r["system"], r["config"]) for r in rows if f"{r['system']}/{r['config']}" in only}
        unknown = set(only) - {f"{s}/{c}" for s, c in keep}
        if unknown:
            raise SystemExit(f"--only: no such row {sorted(unknown)}; rows: "
                             f"{[r['system'] + '/' + r['config'] for r in rows]}")
        keep |= {(r["system"], r["reference"]) for r in rows if (r["system"], r["config"]) in keep}
        rows = [r for r in rows if (r["system"], r["config"]) in keep]
    if steps != 100:
        for r in rows:
            deck = r["dir"] / "in.lmp"
            deck.write_text(re.sub(r"^run\s+100$", f"run             {int(steps)}", deck.read_text(), flags=re.M))
    for rep in range(pairs):
        for r in rows if rep % 2 == 0 else rows[::-1]:  # alternate against drifts of the machine's load
            loop, wall = _run_pinned(r["dir"], core, ranks)
            r["loop"].append(loop)
            r["wall"].append(wall)
        print(f"pair {rep + 1}/{pairs} done", flush=True)
    out = []
    for r in rows:
        ref = next(q for q in rows if q["system"] == r["system"] and q["config"] == r["reference"])
        ratio = [a / b for a, b in zip(r["loop"], ref["loop"])]
        wall = [a / b for a, b in zip(r["wall"], ref["wall"])]
        target = r["config"].endswith("nm/ljw")
        out.append(dict(system=r["system"], config=r["config"], pair_style=r["pair_style"], reference=r["reference"],
                        natoms=32000, steps=steps, pairs=pairs, ranks=ranks, loop_s=statistics.median(r["loop"]),
                        ratio=statistics.median(ratio), ratio_min=min(ratio), ratio_max=max(ratio),
                        wall_ratio=statistics.median(wall), wall_ratio_min=min(wall), wall_ratio_max=max(wall),
                        target=TARGET if target else "",
                        verdict=("met" if max(ratio) <= TARGET else "not shown") if target else ""))
        print(f"{r['system']:13s} {r['config']:18s} loop {out[-1]['ratio']:.3f} ({min(ratio):.3f}-{max(ratio):.3f}) "
              f"wall {out[-1]['wall_ratio']:.3f}  {out[-1]['verdict']}", flush=True)
    return out


def eta_sweep(work: Path, cells: int, steps: int) -> list[dict]:
    from ljworkflow import elasticity, lattice
    from ljworkflow.potentials import LJnm
    from ljworkflow.tables import write_tables

    rows = []
    u = LJnm(1.0, 1.0)
    e_long = lattice.elastic_constants(u, u.cutoff(1e-4)).young
    for eta in (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5):
        for tag, (n, m) in (("12-6", (12.0, 6.0)), ("11.3-5.7", (11.3, 5.7))):
            mat = _material(n, m, eta_c=eta)
            d = work / f"eta_{tag}_{eta:g}"
            d.mkdir(parents=True, exist_ok=True)
            tb = write_tables(mat, d, native=False)
            with _sim(mat, tb, "material", d, cells, 10) as sim:
                sim.run(20)
                e0 = sim.thermo("etotal")
                t0 = time.process_time()
                sim.run(steps)
                tps = (time.process_time() - t0) / steps
                drift = abs(sim.thermo("etotal") - e0) / 0.1
            meas = elasticity.measure_moduli(mat, d / "strain", cells=5)
            # at fixed eps (reduced units), how far the truncated solid's modulus is from the long-cutoff one
            e_red = meas.young / mat.scales.pressure
            u_nm = LJnm(1.0, 1.0, n, m)
            e_ref = lattice.elastic_constants(u_nm, u_nm.cutoff(1e-4)).young if tag != "12-6" else e_long
            rows.append(dict(pot=tag, eta_c=eta, rc_over_r0=mat.extras["rc_over_r0"],
                             neighbours=mat.extras["neighbours"], table=f"{tb.table_style} {tb.N}",
                             ms_per_step=1e3 * tps, drift_kT_per_particle=drift,
                             young_measured_vs_target=meas.young / mat.young - 1,
                             young_vs_long_cutoff=e_red / e_ref - 1))
            print(rows[-1], flush=True)
    return rows


def dt_sweep(work: Path) -> list[dict]:
    from ljworkflow import elasticity

    rows = []
    for tag, (n, m) in (("12-6", (12.0, 6.0)), ("11.3-5.7", (11.3, 5.7))):
        mat = _material(n, m)
        for r in elasticity.measure_time_step(mat, work / f"dt_{tag}", factors=(0.05, 0.1, 0.2, 0.3, 0.35, 0.4, 0.5),
                                              steps=2000, cells=4):
            rows.append(dict(pot=tag, **r))
            print(rows[-1], flush=True)
    return rows


def chart():
    """results/pair_speed.png from the three committed CSVs (stamped with the speed part's meta.json)."""
    speed_rows, eta_rows, dt_rows = (read_csv(f"{NAME}{suffix}") for suffix in ("", "_eta", "_dt"))
    fig, ax = subplots(1, 3, figsize=(17, 5.2))
    for tag, mk in (("12-6", "o"), ("11.3-5.7", "s")):
        sel = [r for r in speed_rows if r["pot"] == tag]
        for r in sel:
            err = max(r["force_error"], 1e-16)
            ax[0].scatter(err, r["ratio_lj_cut"], marker=mk, color="C0" if r["table_style"] else "C3")
            ax[0].annotate(f"{r['config']} ({tag})", (err, r["ratio_lj_cut"]), fontsize=6, xytext=(3, 2),
                           textcoords="offset points")
    ax[0].axhline(1.2, ls=":", color="k", lw=0.8)
    ax[0].axvline(1e-5, ls=":", color="k", lw=0.8)
    ax[0].set(xscale="log", xlabel="max |F - F_exact| / |F_min| (pair_write)", ylabel="time per step / lj/cut",
              title=f"pair styles, {int(speed_rows[0]['natoms'])} atoms fcc, 1 core (CPU time)")
    for tag, mk in (("12-6", "o-"), ("11.3-5.7", "s--")):
        sel = [r for r in eta_rows if r["pot"] == tag]
        eta = [r["eta_c"] for r in sel]
        ax[1].plot(eta, [r["ms_per_step"] for r in sel], mk, label=f"ms/step {tag}")
        ax[1].plot(eta, [100 * abs(r["young_vs_long_cutoff"]) for r in sel], mk, color="C2",
                   label=f"|E - E(long rc)| % {tag}")
        ax[1].plot(eta, [r["drift_kT_per_particle"] * 100 for r in sel], mk, color="C3",
                   label=f"NVE drift x100 kT {tag}")
    ax[1].set(xscale="log", yscale="log", xlabel="eta_c", title="cutoff tolerance trade-off")
    ax[1].legend(fontsize=7)
    for tag, mk in (("12-6", "o-"), ("11.3-5.7", "s--")):
        sel = [r for r in dt_rows if r["pot"] == tag and r["stable"]]
        ax[2].plot([r["factor"] for r in sel], [max(r["drift"], 1e-6) for r in sel], mk, label=tag)
        bad = [r["factor"] for r in dt_rows if r["pot"] == tag and not r["stable"]]
        if bad:
            ax[2].axvline(min(bad), color="C3", ls=":", lw=1)
    ax[2].axvline(0.1, color="k", ls="--", lw=0.8, label="TIME_STEP_FACTOR")
    ax[2].set(yscale="log", xlabel="C (dt = C / omega_max)", ylabel="|dE| per particle / kT, 2000 steps",
              title="time step: drift; red: first unstable C")
    ax[2].legend(fontsize=7)
    save_figure(fig, NAME)


def main(argv=None):
    args = command_line(__doc__, argv, ("--cells", dict(type=int, default=13)), ("--steps", dict(type=int, default=300)),
                        ("--repeats", dict(type=int, default=5)), ("--pairs", dict(type=int, default=7)),
                        ("--process-steps", dict(type=int, default=100)),
                        ("--core", dict(type=int, default=max(os.sched_getaffinity(0)))),
                        ("--ranks", dict(type=int, default=1, help="process part: mpirun -np N on every core "
                                                                    "(results/pair_speed_process_npN.csv)")),
                        ("--parts", dict(default="speed,eta,dt", help="comma list of speed, eta, dt (others are read "
                                                                      "back from results/ for the chart)")),
                        ("--only", dict(default="", help="process part: comma list of system/config rows to run, "
                                                         "e.g. 'solid T*=0.1/nm/ljw' (their references come along; "
                                                         "written to results/pair_speed_process[_npN]_sSTEPS.csv)")))
    if args.chart:
        chart()
        return
    parts = set(args.parts.split(","))
    work = Path(__file__).resolve().parents[1] / "runs" / "bench-pair-speed"
    work.mkdir(parents=True, exist_ok=True)
    if "speed" in parts:
        write_csv(NAME, speed(args.cells, args.steps, args.repeats, work),
                  dict(cells=args.cells, steps=args.steps, repeats=args.repeats, threads=1,
                       timer="process CPU time"))
    if "eta" in parts:
        write_csv(f"{NAME}_eta", eta_sweep(work, 8, 200))
    if "dt" in parts:
        write_csv(f"{NAME}_dt", dt_sweep(work))
    if "process" in parts:
        load = os.getloadavg()[1]  # how busy the machine was: the ranges' noise
        only = tuple(x.strip() for x in args.only.split(",") if x.strip())
        rows = process_speed(work, args.pairs, args.process_steps, args.core, args.ranks, only)
        # a selection (longer runs of some rows) is its own table, beside the full one
        write_csv(f"{NAME}_process" + (f"_np{args.ranks}" if args.ranks > 1 else "")
                  + (f"_s{args.process_steps}" if only else ""), rows,
                  dict(pairs=args.pairs, steps=args.process_steps, threads=1, ranks=args.ranks,
                       pinned_core=args.core if args.ranks == 1 else None,
                       load_average_5min=[load, os.getloadavg()[1]],
                       timer="LAMMPS loop time and process wall time of whole lmp processes"))
        if parts == {"process"}:
            return
    chart()
    for r in read_csv(NAME):
        print(f"{r['pot']:9s} {r['config']:32s} {r['ratio_lj_cut']:.3f} x lj/cut  force error {r['force_error']:.1e}")


if __name__ == "__main__":
    main()
