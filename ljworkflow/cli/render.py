"""``ljw render SOURCE [--frame K | --all-frames] --style spheres|mesh|shaded|figure5 --out FILE``."""

from __future__ import annotations

from ._source import add_source_arguments, load

NAME = "render"
HELP = "headless PNG of a frame (spheres, mesh, shaded mesh, or the paper's figure 5), or PNGs + GIF of all frames"


def add_arguments(p):
    add_source_arguments(p)
    p.add_argument("--style", choices=("spheres", "mesh", "shaded", "figure5"), default="figure5")
    p.add_argument("--method", choices=("triples", "implicit"), default="implicit",
                   help="mesh method (default implicit: closed at every size; triples: the paper's §5.2)")
    p.add_argument("--all-frames", action="store_true", help="render every frame: --out is a directory, "
                   "a GIF animation.gif is written in it")
    p.add_argument("--elev", type=float, default=25.0, help="camera elevation, degrees")
    p.add_argument("--azim", type=float, default=-60.0, help="camera azimuth, degrees")
    p.add_argument("--size", type=int, nargs=2, default=None, metavar=("W", "H"), help="image size, pixels")
    p.add_argument("--colors", nargs="+", default=None, help="one matplotlib colour per type (layer)")
    p.add_argument("--out", required=True, help="PNG file (or directory with --all-frames)")


def run(args) -> int:
    from pathlib import Path

    from .. import render as R
    from ..surface import dilated_mesh

    traj = load(args)
    kw = dict(elev=args.elev, azim=args.azim, colors=args.colors)
    if args.all_frames:
        style = "shaded" if args.style == "figure5" else args.style
        paths = R.render_frames(traj, args.out, style=style, method=args.method, gif=Path(args.out) / "animation.gif",
                                size=tuple(args.size or (600, 600)), **kw)
        print(f"{len(paths)} frames -> {args.out} (animation.gif)")
        return 0
    frame = traj[args.frame]
    mesh = None if args.style == "spheres" else dilated_mesh(frame.model, method=args.method)
    if args.style == "figure5":
        R.figure5(args.out, frame.model, mesh, size=tuple(args.size or (1500, 500)), **kw)
    else:
        R.render(args.out, model=frame.model, mesh=mesh, style=args.style, size=tuple(args.size or (800, 800)), **kw)
    print(f"{args.style} of frame {frame.index} -> {args.out}")
    return 0
