"""``ljw plan SHAPE --surface-tolerance T [material targets] [--layers-max K] [--json] [--verify --out DIR]``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import InvalidInput
from .fill import MISSED_EXIT as FILL_MISSED_EXIT  # a verified plan whose fill missed its own figures
from .targets import add_material_arguments, check_material_arguments

NAME = "plan"
HELP = ("the cheapest layered model of SHAPE whose released surface stays within a tolerance: layer radii and "
        "depths, eta_c, time step, estimated particles, memory and cost, against one layer; --verify fills it")
#: Exit code of a verified plan whose released object missed the surface tolerance.
TOLERANCE_MISSED_EXIT = 4


def add_arguments(p):
    p.add_argument("shape", metavar="SHAPE", help="mesh file or CSG/polygon description file, as `ljw fill` takes")
    p.add_argument("--surface-tolerance", type=float, required=True,
                   help="largest released surface error, m: 99th percentile of the distance from the input surface "
                        "to the nearest particle sphere")
    p.add_argument("--layers-max", type=int, default=3,
                   help="most layers, kernel included (default 3, the most planned)")
    p.add_argument("--mesh-scale", type=float, default=1.0, help="metres per mesh file unit (0.001 for mm)")
    add_material_arguments(p.add_argument_group("material targets (as `ljw targets`; default: E = 3e5 Pa, 12-6, "
                                                 "eta_c = 0.02)"))
    p.add_argument("--max-particles", type=int, default=1_000_000, help="plans above this count are infeasible")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--verify", action="store_true", help="fill the chosen plan (into --out) and judge the released "
                   f"object: exit {TOLERANCE_MISSED_EXIT} if the tolerance is missed, {FILL_MISSED_EXIT} if the fill "
                   "missed its own figures (unless --accept-missed)")
    p.add_argument("--out", help="the fill's run directory (with --verify)")
    p.add_argument("--overwrite", action="store_true", help="replace a complete run directory (with --verify)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the fill (with --verify)")
    p.add_argument("--np", type=int, default=None, help="MPI ranks of the fill (with --verify; as `ljw fill`)")
    p.add_argument("--accept-missed", action="store_true",
                   help="exit 0 when the tolerance is met though the fill missed one of its own figures")


def material_targets(args) -> dict:
    """The ``derive`` keywords of the targets given (12-6 and E = 3e5 Pa where none are)."""
    check_material_arguments(args)
    young = 3e5 if args.young is None and args.binding_energy is None else args.young
    # both a modulus and a binding energy with free exponents: derive solves n and m
    solve = args.n is None and young is not None and args.binding_energy is not None
    nm = {} if solve else dict(n=12.0 if args.n is None else args.n, m=6.0 if args.m is None else args.m)
    return dict(young=young, binding_energy=args.binding_energy, binding=args.binding, density=args.density,
                eta_c=0.02 if args.eta_c is None else args.eta_c, **nm)


def _line(name, p) -> str:
    radii = ", ".join(f"{1e3 * r:.3g}" for r in p.layers.radii)
    depths = ", ".join(f"{1e3 * b:.3g}" for b in p.layers.depths) or "-"
    return (f"{name:13s} {p.layers.layers} layer(s), radii {radii} mm, separations at {depths} mm; "
            f"~{p.particles} particles ({', '.join(map(str, p.per_layer))}), ~{p.memory_bytes / 2**20:.0f} MiB, "
            f"dt {p.dt:.3g} s, eta_c {p.eta_c:g}, {p.cost_per_simulated_second:.3g} CPU s per simulated s")


def run(args) -> int:
    # ljw imports every command module to build its parser: the planner's stack loads only here
    from .. import planning
    from .. import shapes as S

    if args.verify and not args.out:
        raise InvalidInput("--out", None, "--verify fills the plan: give the fill's run directory with --out DIR")
    path = Path(args.shape)
    shape = S.read_shape(path, mesh_scale=args.mesh_scale)
    planned = planning.plan(shape, args.surface_tolerance, layers_max=args.layers_max,
                            material=material_targets(args), max_particles=args.max_particles)
    out = planned.to_dict()
    code = 0
    if args.verify:
        v = planning.verify(shape, planned, args.out, seed=args.seed, overwrite=args.overwrite,
                            progress=not args.json, ranks=args.np, max_particles=args.max_particles)
        out["verify"] = v
        if not v["tolerance_met"]:
            code = TOLERANCE_MISSED_EXIT
        elif v["fill_missed"] and not args.accept_missed:
            code = FILL_MISSED_EXIT
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"surface tolerance {args.surface_tolerance:.4g} m"
              + ("" if planned.feasible else " (infeasible: over --max-particles)"))
        print(_line("plan", planned.chosen))
        print(_line("single layer", planned.single_layer))
        print(f"particles: {planned.savings:.2f}x fewer than one layer")
        for n in planned.notes:
            print(f"note: {n}")
        if args.verify:
            v = out["verify"]
            print(f"verified in {v['run_dir']}: {v['particles']} particles (estimated {v['estimated']}, "
                  f"{100 * v['estimate_error']:+.0f} %), released surface error {v['surface_error']:.4g} m")
    if args.verify:
        for m in out["verify"]["missed"]:
            print(f"ljw plan: missed: {m}", file=sys.stderr)
    return code
