"""``ljw skin SOURCE [--frame K] --out IDS.txt``: ids of the external particles (paper §5.1)."""

from __future__ import annotations

NAME = "skin"
HELP = "external (skin) particle ids of one frame of a run directory, dump or data file (voxel method, §5.1)"


def add_source_arguments(p):
    """SOURCE, --frame, --length-scale, --radius: shared by skin, mesh and render."""
    p.add_argument("source", metavar="SOURCE", help="run directory, LAMMPS dump or data file")
    p.add_argument("--frame", type=int, default=-1, help="frame index (default -1: the last)")
    p.add_argument("--length-scale", type=float, default=None,
                   help="metres per file length unit (default: the run's manifest scales, else 1)")
    p.add_argument("--radius", type=float, nargs="+", default=None,
                   help="per-type radii in metres for dumps without a radius column (type 1 first)")


def load(args):
    from ..trajectory import Trajectory
    from ..units import Scales

    scales = Scales(length=args.length_scale) if args.length_scale else None
    radii = args.radius[0] if args.radius and len(args.radius) == 1 else args.radius
    return Trajectory(args.source, scales=scales, radii=radii)


def add_arguments(p):
    add_source_arguments(p)
    p.add_argument("--voxel", type=float, default=None, help="voxel side in metres (default: the smallest radius)")
    p.add_argument("--out", required=True, help="output text file, one atom id per line")


def run(args) -> int:
    from ..rundir import atomic_write_text
    from ..skin import skin_ids

    frame = load(args)[args.frame]
    ids = skin_ids(frame.model, voxel=args.voxel)
    atomic_write_text(args.out, "".join(f"{i}\n" for i in ids))
    print(f"{len(ids)} skin particles of {len(frame.model)} (frame {frame.index}, step {frame.timestep}) -> {args.out}")
    return 0
