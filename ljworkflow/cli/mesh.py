"""``ljw mesh SOURCE [--frame K] [--method triples|implicit] --out MESH.ply``: the dilated mesh (§5.2), SI units."""

from __future__ import annotations

import sys

from ._source import add_source_arguments, load

NAME = "mesh"
HELP = "dilated triangle mesh of one frame (implicit marching cubes, or the paper's adjoining triples, §5.2), SI units"


def add_arguments(p):
    add_source_arguments(p)
    # default None: ljworkflow.surface.DEFAULT_METHOD, resolved when the command runs (the
    # parser is built without importing the mesh libraries)
    p.add_argument("--method", choices=("triples", "implicit"), default=None,
                   help="implicit (default: closed at every size) or triples (the paper's §5.2, may leave "
                        "non-manifold edges where the skin is torn)")
    p.add_argument("--voxel", type=float, default=None, help="implicit: marching-cubes voxel in metres "
                   "(default half the smallest radius)")
    p.add_argument("--gap", type=float, default=0.8, help="triples: adjoining tolerance, fraction of r_i + r_j")
    p.add_argument("--require-closed", action="store_true", help="fail instead of writing an open mesh")
    p.add_argument("--out", required=True, help="mesh file: .ply, .stl, .obj or .off")


def run(args) -> int:
    from ..surface import DEFAULT_METHOD, dilated_mesh

    method = args.method or DEFAULT_METHOD
    frame = load(args)[args.frame]
    mesh = dilated_mesh(frame.model, method=method, voxel=args.voxel, gap=args.gap)
    if args.require_closed:
        mesh.check_closed()
    mesh.export(args.out)
    print(f"{method} mesh of frame {frame.index}: {len(mesh.faces)} triangles, volume {mesh.volume:.6g} m^3, "
          f"area {mesh.area:.6g} m^2, closed {mesh.closed} -> {args.out}")
    if not mesh.closed:
        fix = "; try --method implicit" if method == "triples" else ""
        print(f"ljw mesh: warning: not closed ({mesh.holes} hole(s), {mesh.nonmanifold_edges} non-manifold edge(s), "
              f"{mesh.uncovered} particle(s) outside): the skin is torn or sparse{fix}", file=sys.stderr)
    return 0
