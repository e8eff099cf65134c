"""``ljw fill SHAPE --radius R [--layers K] [--method growth|lattice|crystal] --out DIR``; SHAPE may be a label
volume (``--label K [--spacing SX SY SZ]``)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InvalidInput

NAME = "fill"
HELP = ("fill a mesh (STL/PLY/OBJ/OFF), a CSG/polygon description (.toml/.json) or one label of a label volume "
        "(.npy/.nii/.nii.gz/.tif/.vti) with a multi-layer "
        "particle model through LAMMPS (paper §4); exits 3 when the fill misses an accuracy figure "
        "(unless --accept-missed)")
#: Exit code of a fill that completed but missed an accuracy figure (``--accept-missed``: 0).
MISSED_EXIT = 3


def add_arguments(p):
    p.add_argument("shape", metavar="SHAPE", help="mesh file, CSG/polygon description file (see ljworkflow.shapes) or label volume "
                   "(.npy, .nii, .nii.gz, TIFF stack, .vti)")
    p.add_argument("--radius", type=float, required=True, help="skin particle radius, m")
    p.add_argument("--layers", type=int, default=1, help="number of layers, kernel included (default 1)")
    p.add_argument("--method", choices=("growth", "lattice", "crystal"), default="growth",
                   help="growth from seeds (paper §4, default), fcc/hexagonal lattice then gap filling (both held by "
                        "walls), or crystal: the material's fcc carved to the shape, its surface completed, relaxed "
                        "free (one layer; released, it moves least)")
    p.add_argument("--out", required=True, help="run directory to write")
    p.add_argument("--mesh-scale", type=float, default=1.0,
                   help="metres per mesh file unit (0.001 for mm); of a .vti label volume too (VTK names no unit)")
    p.add_argument("--label", type=int, nargs="+", default=None, metavar="K",
                   help="the label of a label volume to fill (default: its one label other than 0); several: one "
                        "object per label, each in OUT/label_K")
    p.add_argument("--spacing", type=float, nargs=3, default=None, metavar=("SX", "SY", "SZ"),
                   help="a label volume's voxel edges along i, j, k, m (required for .npy; overrides the file's)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--max-particles", type=int, default=None, help="refuse fills estimated above this count")
    p.add_argument("--force", action="store_true", help="fill even above --max-particles")
    p.add_argument("--overwrite", action="store_true", help="replace a complete run directory")
    p.add_argument("--resume", action="store_true", help="continue the interrupted or failed fill in --out: a fill "
                   "keeps no restart files, so it starts again from its first round there (a complete one is left "
                   "as it is)")
    p.add_argument("--np", type=int, default=None,
                   help="MPI ranks of the final relaxation and of the sweeps of layers of 20k particles or more "
                        "(default: every core from 20k particles, else 1)")
    p.add_argument("--surface-completion", action="store_true",
                   help="deposit skin particles into the released surface's hollows by the volume it lacks (3D; a "
                        "crystal fill always does)")
    p.add_argument("--release-corrections", type=int, default=0,
                   help="fill again (at most this many times) against the input offset by the volume the "
                        "released object lost, where it is off by more than 1 %% (3D; default 0)")
    p.add_argument("--accept-missed", action="store_true",
                   help=f"exit 0 even when the fill misses an accuracy figure (default: exit {MISSED_EXIT}; the run "
                        "directory is complete either way, `ljw status DIR` says accepted: false)")
    p.add_argument("--quiet", action="store_true", help="no estimate, warnings or progress bar")


def run(args) -> int:
    # ljw imports every command module to build its parser: the fill's stack (scipy, trimesh,
    # LAMMPS bindings) loads only when this command runs
    from .. import shapes as S
    from .._runtime import clean_mpich_segments

    # what SIGKILLed MPI runs left in /dev/shm: a full one makes the next MPI start die (SIGBUS)
    removed = clean_mpich_segments()
    if removed and not args.quiet:
        print(f"ljw fill: removed {len(removed)} MPICH segment(s) of dead runs from /dev/shm", file=sys.stderr)

    return max(_fill(args, shape, out) for shape, out in _shapes(args, S))


def _shapes(args, S) -> list:
    """[(shape, run directory)] of the command line: one, or one per label of a label volume."""
    path = Path(args.shape)
    if S.image_suffix(path):
        labels = args.label or [None]
        if len(labels) == 1:
            shapes = [(S.read_shape(path, label=labels[0], spacing=args.spacing, mesh_scale=args.mesh_scale), args.out)]
        else:
            shapes = [(s, Path(args.out) / f"label_{k}")
                      for k, s in S.image_shapes(path, labels, args.spacing, scale=args.mesh_scale).items()]
        if not args.quiet:
            for shape, _ in shapes:
                src = shape.source
                print(f"ljw fill: label {src['label']} of {path.name}: {src['voxels']} voxels of "
                      f"{' x '.join(f'{s:.4g}' for s in src['spacing'])} m, {src['voxels_volume']:.4g} m^3",
                      file=sys.stderr)
                for w in src["warnings"]:
                    print(f"ljw fill: warning: {w}", file=sys.stderr)
        return shapes
    if args.label is not None or args.spacing is not None:
        raise InvalidInput("--label / --spacing", path.name, "for label volumes only (.npy, .nii, .nii.gz, .tif, "
                           ".tiff, .vti)")
    return [(S.read_shape(path, mesh_scale=args.mesh_scale), args.out)]


def _fill(args, shape, out) -> int:
    """Fill one shape into ``out``, report it; the exit code."""
    from .. import fill as F
    from ..rundir import acceptance_of, missed_figures, read_manifest, read_status

    if args.resume:
        status = read_status(out).get("status") if (Path(out) / "manifest.json").exists() else None
        if status is None or read_manifest(out).get("kind") != "fill":
            raise InvalidInput("--resume", str(out), "holds no fill to resume: run without --resume")
        if status == "complete":
            missed = acceptance_of(read_manifest(out)).get("missed", [])
            print(f"ljw fill: {out} is complete already ({'accepted' if not missed else 'not accepted'}); "
                  "nothing to resume")
            return 0 if not missed or args.accept_missed else MISSED_EXIT
        if status == "running":
            raise InvalidInput("--resume", str(out), "its fill is still running (`ljw status` says which process)")
        print(f"ljw fill: the fill in {out} was {status}; a fill keeps no restart files (its growth lives in one "
              "LAMMPS instance), so it starts again from its first round", file=sys.stderr)

    res = F.fill(shape, args.radius, args.layers, args.method, out=out, seed=args.seed,
                 max_particles=args.max_particles or F.MAX_PARTICLES, force=args.force, overwrite=args.overwrite,
                 progress=not args.quiet, ranks=args.np, release_corrections=args.release_corrections,
                 surface_completion=args.surface_completion)
    if not args.quiet:
        print(f"{len(res.model)} particles {res.accuracy['per_layer']} in {res.run_dir}")
        rel = res.accuracy_released["release"]
        held = "built free (no walls)" if rel.get("start") == "carved lattice" else "held by the surface"
        for state, a in ((held, res.accuracy), ("released", res.accuracy_released)):
            deep = a["deep_hole"]["max"]  # None: no point deeper than 2 r (a thin part)
            print(f"  {state}: packing {a['packing_fraction']:.3f}, centres outside {a['centres_outside']}, "
                  f"deep hole {'-' if deep is None else f'{deep:.2f}'} r, coverage p99 {a['coverage']['p99']:.2f} r, "
                  f"outer layer {a['outer_gap']['max']:.3f} d")
        print(f"  release (from the {rel.get('start', 'held object')}): {rel['rms_displacement']:.3f} r RMS, "
              f"radius of gyration {100 * rel['rg_change']:+.2f} %")
        shp = res.accuracy_released.get("shape")
        if shp:
            print(f"  released shape: volume {shp['volume_ratio']:.3f} of the input's, voxel IoU {shp['iou']:.3f}, "
                  f"Hausdorff {shp['hausdorff']:.2f} d")
        for m in res.accuracy_released["misses"]:
            print(f"ljw fill: below target (released): {m}")
        if args.method != "crystal" and args.layers == 1 and rel.get("misses"):
            print("ljw fill: hint: a one-layer object built free of walls hardly moves when released: "
                  "--method crystal (0.02-0.06 r at 20k particles; docs/design-notes.md, \"The carved crystal\")")
    missed = missed_figures(res.accuracy, res.accuracy_released)
    if not missed:
        if not args.quiet:
            print(f"ljw fill: complete, accepted: every accuracy figure met ({res.run_dir})")
        return 0
    # the last line, --quiet or not: a script reading it (or the exit code) can tell
    print(f"ljw fill: complete, not accepted: {len(missed)} accuracy figure(s) missed "
          f"({'accepted with --accept-missed' if args.accept_missed else f'exit {MISSED_EXIT}; --accept-missed to accept'}"
          f"); see `ljw status {res.run_dir}`")
    return 0 if args.accept_missed else MISSED_EXIT
