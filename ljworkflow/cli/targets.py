"""``ljw targets``: macroscopic targets (SI) -> LJ n-m parameters, time step, optional table file."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InvalidInput

NAME = "targets"
HELP = "map radius, Young modulus, cutoff tolerance, binding energy, density to LJ n-m parameters (SI)"


def add_material_arguments(p):
    """The material targets, as every command that derives a material takes them (``ljw targets``,
    ``ljw plan``)."""
    p.add_argument("--young", type=float, help="Young modulus of the packed solid, Pa (N/m in 2D)")
    p.add_argument("--eta-c", type=float, default=None, help="cutoff tolerance F(rc)/F_min in (0, 1) (default 0.02)")
    p.add_argument("--n", type=float, help="repulsive exponent (with --m)")
    p.add_argument("--m", type=float, help="attractive exponent (with --n)")
    p.add_argument("--binding-energy", type=float, help="energy to extract a skin particle, J")
    p.add_argument("--binding", choices=["surface", "bulk"], default="surface",
                   help="where --binding-energy extracts the particle from (default: a close-packed surface)")
    p.add_argument("--density", type=float, default=1000.0, help="kg/m^3 (kg/m^2 in 2D), default 1000")


def check_material_arguments(args):
    """The combinations of :func:`add_material_arguments`'s options ``derive`` cannot take."""
    if (args.n is None) != (args.m is None):
        raise InvalidInput("--n/--m", (args.n, args.m), "give both exponents or neither")
    if args.n is not None and args.binding_energy is not None and args.young is not None:
        raise InvalidInput("--binding-energy", args.binding_energy,
                           "use either --n/--m or --binding-energy together with --young")


def add_arguments(p):
    p.add_argument("--potential", default="lj-nm", choices=["lj-nm"], help="pair potential family (default lj-nm)")
    p.add_argument("--radius", type=float, nargs="+", required=True, metavar="R",
                   help="particle radius in m (several: one per type, skin first); r0 = 2R for one type")
    add_material_arguments(p)
    p.add_argument("--rc", type=float, help="cutoff range of the skin pair, m (with fixed n/m it replaces --eta-c)")
    p.add_argument("--dimension", type=int, choices=[2, 3], default=3)
    p.add_argument("--force-tolerance", type=float, default=1e-5, help="table force error / |F_min| (default 1e-5)")
    p.add_argument("--table", metavar="PATH", help="also write the LAMMPS pair table file (reduced units)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from ..targets import DEFAULT_ETA_C, derive

    check_material_arguments(args)
    if args.rc is not None and args.eta_c is not None and args.binding_energy is None:
        raise InvalidInput("--rc", args.rc, "with fixed exponents --rc defines eta_c: give --rc or --eta-c, not both")
    if args.young is None and args.binding_energy is None:
        raise InvalidInput("--young", None, "give --young (Pa) or --binding-energy (J)")
    mat = derive(args.radius, young=args.young, eta_c=DEFAULT_ETA_C if args.eta_c is None else args.eta_c,
                 n=args.n, m=args.m, binding_energy=args.binding_energy, binding=args.binding, rc=args.rc,
                 density=args.density, dimension=args.dimension)
    p = mat.pair(1, 1)
    out = dict(epsilon=p.epsilon, r0=p.r0, n=p.n, m=p.m, rc=p.rc, dt=mat.dt, eta_c=mat.eta_c,
               young=mat.young, binding_energy=mat.binding_energy, binding=mat.binding, density=mat.density,
               dimension=mat.dimension, masses=list(mat.masses), radii=list(mat.radii),
               pairs=[dict(i=i, j=j, **q.to_dict()) for i, j, q in mat.pairs], scales=mat.scales.to_dict(),
               lattice=dict(mat.extras))
    if args.table:
        from ..tables import write_tables

        path = Path(args.table)
        if path.parent and not path.parent.exists():
            raise InvalidInput("--table", args.table, f"directory {path.parent} does not exist")
        tb = write_tables(mat, path.parent, path.name, force_tolerance=args.force_tolerance, native=False)
        lines = tb.lines()
        out.update(table=str(path), pair_style=lines[0].split(None, 1)[1].strip(),
                   pair_coeff=[ln.split(None, 1)[1].strip() for ln in lines if ln.startswith("pair_coeff")],
                   table_keywords=[s.keyword for s in tb.sections], table_style=tb.table_style, table_N=tb.N,
                   table_force_error=tb.force_error, table_inner=tb.inner,
                   table_length_scale=tb.length_scale, table_energy_scale=tb.energy_scale)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k in ("epsilon", "r0", "n", "m", "rc", "dt", "young", "binding_energy"):
            print(f"{k:15s} {out[k]:.6g}")
        print(f"{'masses':15s} {', '.join(f'{x:.6g}' for x in mat.masses)} kg")
        if args.table:
            print(f"table          {out['table']} ({tb.table_style} N={tb.N}, force error {tb.force_error:.2g})")
            print(f"pair_style     {out['pair_style']}")
            for c in out["pair_coeff"]:
                print(f"pair_coeff     {c}")
            print(f"table units    1 length = {tb.length_scale:.6g} m, 1 energy = {tb.energy_scale:.6g} J")
    return 0
