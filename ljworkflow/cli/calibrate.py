"""``ljw calibrate``: fit the material of a filled object to a measured force-displacement curve."""

from __future__ import annotations

import json

NAME = "calibrate"
HELP = "fit the material to a measured force-displacement curve (CSV: displacement_m,force_N)"


def add_arguments(p):
    p.add_argument("curve", metavar="CURVE.csv", help="header line, columns displacement_m,force_N (the moving "
                   "plate's displacement and the force on it, compression positive)")
    p.add_argument("--object", required=True, metavar="FILL_DIR", help="fill run directory of the specimen")
    p.add_argument("--test", choices=("compress", "indent"), default="compress",
                   help="the test the curve comes from: compress (between gripped end layers, default) or indent "
                   "(a rigid sphere into the top, the base glued; the displacement is its depth past first contact)")
    p.add_argument("--axis", choices=("x", "y", "z"), default="z", help="the test's axis in the object's frame (indent: "
                   "the sphere comes down along it onto the side it points to)")
    p.add_argument("--indenter-radius", type=float, default=None, help="indent: the spherical indenter's radius, m "
                   "(required for indent)")
    p.add_argument("--fit", default="young", help="young (default: epsilon, one run) | young,exponents (n and m "
                   "scaled together, Brent over runs) | young,damping (refused: a static test has no damping)")
    p.add_argument("--np", type=int, default=1, help="MPI ranks of each LAMMPS run (> 1: mpirun)")
    p.add_argument("--out", required=True, help="the calibration's run directory (fit.csv, fit.png, "
                   "material.json for `ljw run --material`, the LAMMPS runs)")
    p.add_argument("--json", action="store_true", help="print the fitted parameters and material as JSON")


def run(args) -> int:
    from ..calibration import calibrate_to_curve, read_curve  # the stack loads only when the command runs
    from ..errors import InvalidInput

    if args.indenter_radius is not None and args.test != "indent":
        raise InvalidInput("--indenter-radius", args.indenter_radius, "for --test indent only")
    fit = calibrate_to_curve(read_curve(args.curve), args.object, args.out, test=args.test, axis=args.axis,
                             fit=args.fit, indenter_radius=args.indenter_radius, ranks=args.np)
    m = fit.material
    summary = dict(factor=fit.factor, young=fit.young, rms=fit.rms, exponent_scale=fit.exponent_scale,
                   runs=list(fit.runs), notes=list(fit.notes),
                   out=str(args.out), material=m.to_dict())
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"epsilon x {fit.factor:.6g}: Young modulus {fit.young:.6g} Pa; RMS residual {100 * fit.rms:.3g} % of the "
          f"peak force ({len(fit.runs)} LAMMPS run(s))")
    for i, j, p in m.pairs:
        print(f"  pair {i}-{j}: epsilon {p.epsilon:.6g} J, r0 {p.r0:.6g} m, n {p.n:g}, m {p.m:g}, rc {p.rc:.6g} m")
    print(f"  dt {m.dt:.6g} s")
    for note in fit.notes:
        print(f"ljw calibrate: note: {note}")
    print(f"ljw calibrate: fit.csv, fit.png and material.json in {args.out} (`ljw run SCENE --object "
          f"{args.object} --material {args.out}/material.json`)")
    return 0
