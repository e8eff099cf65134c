"""Time step vs stiffness: energy drift of an undamped vibrating object, stable/unstable frontier.

A built-in fcc ball (LJ n-m, rc = 1.6 r0) with every particle displaced at random by 3 % of
the spacing vibrates freely (no damping, no gravity) for a fixed physical time; the time
step is dt = factor x dt_recommended (ljworkflow.targets.time_step) for several n-m
exponent pairs (pair stiffness n m eps / r0^2).  Energy drift = max |E(t) - E(0)| over the
mean kinetic energy (velocity Verlet's energy error grows as dt^2); a run the guard stops
(or that blows up) is unstable.  Accurate: stable and drift below DRIFT_LIMIT.

    python -m benchmarks.dt_stability [--chart]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv
from ljworkflow import analysis, scenes
from ljworkflow.errors import UnstableSimulation

NAME = "dt_stability"
EXPONENTS = ((8.0, 4.0), (12.0, 6.0), (18.0, 9.0), (24.0, 12.0))
FACTORS = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0)
DRIFT_LIMIT = 0.05  # energy error above 5 % of the kinetic energy: stable but not accurate


def one(n, m, factor, work: Path) -> dict:
    from ljworkflow.targets import derive

    spec = scenes.ObjectSpec(size=3.0)
    mat = derive(1e-3, young=2e4, n=n, m=m, rc=1.6 * 2e-3, density=1000.0)
    model = scenes.builtin_object(spec, mat)
    rng = np.random.default_rng(1)
    spacing = 2e-3
    from dataclasses import replace

    model = replace(model, positions=model.positions + rng.normal(scale=0.03 * spacing, size=model.positions.shape),
                    box=None)
    t_total = 400 * mat.dt  # the same physical time for every factor
    sc = scenes.Scene(kind="relax", name="dt", object=spec, gravity=(0, 0, 0), damping=scenes.Damping("none"),
                      minimize=False, dt=factor * mat.dt, duration=t_total,
                      outputs=scenes.Outputs(dump_every=10**6, thermo_every=5, restart_every=10**6))
    out = work / f"n{n}_f{factor}"
    row = {"n": n, "m": m, "stiffness_nm": n * m, "dt_over_recommended": factor, "dt_recommended_s": mat.dt}
    try:
        scenes.run(sc, out, model=model, material=mat, overwrite=True, measure_figures=False)
    except UnstableSimulation as exc:
        return {**row, "drift": float("nan"), "stable": False, "accurate": False, "stopped_at_step": exc.step}
    th = analysis.read_thermo(out)
    scale = max(float(np.mean(th["ke"])), 1e-300)
    drift = float(np.max(np.abs(th["etotal"] - th["etotal"][0])) / scale)
    return {**row, "drift": drift, "stable": bool(np.isfinite(drift)), "accurate": drift < DRIFT_LIMIT,
            "stopped_at_step": None}


def main(argv=None):
    if not command_line(__doc__, argv).chart:
        rows = []
        with tempfile.TemporaryDirectory() as tmp:
            for n, m in EXPONENTS:
                for f in FACTORS:
                    rows.append(one(n, m, f, Path(tmp)))
                    print(rows[-1], flush=True)
        write_csv(NAME, rows, {"drift_limit": DRIFT_LIMIT, "what": __doc__.splitlines()[0]})
    chart()
    return 0


def chart():
    """results/dt_stability.png from the committed CSV."""
    rows = read_csv(NAME)
    fig, ax = subplots(figsize=(6.4, 4.8))
    for n, m in EXPONENTS:
        sel = [r for r in rows if r["n"] == n]
        # an unstable run's drift is nan: no point, the dotted line and x mark it instead
        line, = ax.plot([r["dt_over_recommended"] for r in sel], [r["drift"] for r in sel], "o-",
                        label=f"LJ {n:g}-{m:g} (n m = {n * m:g})")
        bad = [r["dt_over_recommended"] for r in sel if not r["stable"]]
        if bad:
            ax.axvline(min(bad), color=line.get_color(), ls=":", lw=1)
            ax.scatter([min(bad)], [DRIFT_LIMIT * 3], marker="x", color=line.get_color(), s=60)
    ax.axhline(DRIFT_LIMIT, color="k", lw=0.8, ls="--")
    ax.text(FACTORS[0], DRIFT_LIMIT * 1.2, "accuracy limit; dotted line + x: first unstable dt (guard stop)",
            fontsize=7)
    ax.set_yscale("log")
    ax.set_xlabel("dt / dt_recommended")
    ax.set_ylabel("energy drift / kinetic energy")
    ax.set_title("undamped vibrating fcc ball, 123 particles, same physical time", fontsize=10)
    ax.legend(fontsize=8)
    save_figure(fig, NAME)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
