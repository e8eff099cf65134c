"""The particle source shared by ``ljw skin``, ``ljw mesh`` and ``ljw render``: one frame of a run
directory, dump or data file."""

from __future__ import annotations


def add_source_arguments(p):
    """SOURCE, --frame, --length-scale, --radius: shared by skin, mesh and render."""
    p.add_argument("source", metavar="SOURCE", help="run directory, LAMMPS dump or data file")
    p.add_argument("--frame", type=int, default=-1, help="frame index (default -1: the last)")
    p.add_argument("--length-scale", type=float, default=None,
                   help="metres per file length unit (default: the run's manifest scales, else 1)")
    p.add_argument("--radius", type=float, nargs="+", default=None,
                   help="per-type radii in metres for dumps without a radius column (type 1 first)")


def load(args):
    # every command module is imported to build the parser: the readers only when one runs
    from ..trajectory import Trajectory
    from ..units import Scales

    scales = Scales(length=args.length_scale) if args.length_scale else None
    radii = args.radius[0] if args.radius and len(args.radius) == 1 else args.radius
    return Trajectory(args.source, scales=scales, radii=radii)
