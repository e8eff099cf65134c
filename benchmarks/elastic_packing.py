"""Young modulus and Poisson ratio of the packings ljworkflow builds vs the fcc lattice sums (paper §3.4).

The paper says an object's modulus depends on its packing and must be computed.  For one
material (LJ 12-6, eta_c = 0.02, the default) this measures, by +-1e-4 strains in LAMMPS:

* the perfect fcc lattice (5^3 cells; equals the lattice sums, ratio 1 by construction);
* the interior of one-layer sphere fills (growth from seeds and lattice filling), carved by
  ``ljworkflow.elasticity.interior_sample`` (periodic cube one cutoff inside the surface,
  seam-matched, relaxed to zero stress), for several sphere sizes (sample size dependence),
  and for cubes of several edges carved from the largest fill.

``carved_density_ratio`` is the fill's own density (vs fcc) in the carved box, ``density_ratio``
the relaxed periodic sample's: a growth fill's interior is looser than the zero-stress packing.

E is the VRH average; ratios E/E_fcc side by side in one run.

    python -m benchmarks.elastic_packing [--chart]
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks import command_line, read_csv, save_figure, subplots, write_csv
from ljworkflow import elasticity, fill, lattice, shapes
from ljworkflow.errors import LjwError

NAME = "elastic_packing"
RADIUS = 1e-3
SPHERES = (15, 20, 25)  # sphere radius / particle radius
EDGES = (10e-3, 14e-3, 18e-3, None)  # cubes carved from the largest fill (None: the largest that fits)
STRAIN = 1e-4


def _measure(f, work: Path, edge, fcc) -> dict:
    s = elasticity.interior_sample(f.model, f.material, work, edge=edge)
    m = elasticity.measure_moduli(f.material, work, data_file=s.data_file, relax=True, strain=STRAIN)
    return dict(natoms=s.natoms, edge_mm=1e3 * float(s.edge.mean()), removed=s.removed,
                density_ratio=s.density_ratio, carved_density_ratio=s.carved_density_ratio,
                box_strain=float(s.box_strain.mean()), fraction=s.fraction, E_over_Efcc=m.young / fcc["young"],
                nu=m.poisson, E100_over_Efcc=m.young_100 / fcc["young"], residual_stress_Pa=s.residual_stress,
                min_distance_r0=s.min_distance)


def main(argv=None) -> None:
    if command_line(__doc__, argv).chart:
        chart()
        return
    work = Path(tempfile.mkdtemp(prefix="ljw_bench_elastic_"))
    rows = []
    fills = {}
    for method in ("growth", "lattice"):
        for k in SPHERES:
            t = time.perf_counter()
            f = fill.fill(shapes.Sphere(center=(0, 0, 0), radius=k * RADIUS), radius=RADIUS, method=method,
                          out=work / f"{method}_{k}", progress=False)
            fills[method, k] = f
            p = f.material.pair(1, 1)
            fcc = lattice.elastic_constants(p.potential, p.rc, "fcc").moduli()
            if not rows:
                m = elasticity.measure_moduli(f.material, work / "fcc", cells=5, strain=STRAIN)
                rows.append(dict(packing="fcc lattice", sphere_over_r=0, natoms=m.natoms, edge_mm=0, removed=0,
                                 density_ratio=1.0, fraction=0.7405, E_over_Efcc=m.young / fcc["young"],
                                 nu=m.poisson, E100_over_Efcc=m.young_100 / fcc["young"],
                                 residual_stress_Pa=m.residual_pressure,
                                 min_distance_r0=f.material.extras["spacing_over_r0"]))
            edges = EDGES if k == SPHERES[-1] else (None,)
            for edge in edges:
                row = dict(packing=f"{method} fill interior", sphere_over_r=k, fill_particles=len(f.model),
                           fill_s=time.perf_counter() - t, requested_edge_mm=1e3 * edge if edge else "max")
                try:
                    row.update(_measure(f, work / f"{method}_{k}_{edge}", edge, fcc))
                except LjwError as exc:  # a cube that does not fit or does not relax: recorded, not hidden
                    row["error"] = f"{type(exc).__name__}: {exc}"[:200]
                rows.append(row)
                print(row, flush=True)
    write_csv(NAME, rows, {"material": "LJ 12-6, eta_c 0.02, E 3e5 Pa (ljworkflow default)", "strain": STRAIN,
                           "work": str(work)})
    chart()


def chart():
    """results/elastic_packing.png from the committed CSV."""
    rows = read_csv(NAME)
    fig, (a1, a2) = subplots(1, 2, figsize=(10, 4))
    for ax in (a1, a2):
        ax.set_xscale("log")
        ax.set_xlabel("particles in the periodic sample")
    fcc = rows[0]
    for ax, key in ((a1, "E_over_Efcc"), (a2, "nu")):
        ax.axhline(fcc[key], color="k", ls="--", label="fcc lattice (lattice sums)")
        for method, mk in (("growth", "o"), ("lattice", "s")):
            # a row whose sample did not fit or relax has its error and no natoms
            pts = sorted((r["natoms"], r[key]) for r in rows if r["packing"].startswith(method) and r["natoms"])
            if pts:
                ax.plot(*zip(*pts), mk, label=f"{method} fill interior")
    a1.set_ylabel("E / E_fcc (VRH)")
    a2.set_ylabel("Poisson ratio (VRH)")
    a1.legend(fontsize=8)
    fig.suptitle("Elastic moduli of the packing: fcc vs filled interiors (LJ 12-6, strain 1e-4)")
    save_figure(fig, NAME)


if __name__ == "__main__":
    main()
