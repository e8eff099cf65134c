"""Paper figure 5: the cube with a hole through each face as (a) spheres, (b) a mesh, (c) a rendered mesh.

Planned for a surface tolerance, filled in layers, released (the object a scene simulates),
its dilated skin meshed; writes ``figure5.png`` and ``cube.ply``.
Run: ``.venv/bin/python examples/figures/figure5_cube_with_holes.py [--out DIR] [--tolerance M]``.
"""

import argparse
from pathlib import Path

from ljworkflow import planning, render, shapes, surface
from ljworkflow.fill import load_fill


def main(out="runs/figure5", tolerance=1.5e-3, layers_max=3) -> dict:
    cube = shapes.cube_with_holes(side=0.020, hole_radius=0.005)
    planned = planning.plan(cube, tolerance, layers_max=layers_max)
    verified = planning.verify(cube, planned, Path(out) / "fill", overwrite=True, progress=False)
    released = load_fill(Path(out) / "fill").released
    mesh = surface.dilated_mesh(released)
    mesh.export(Path(out) / "cube.ply")
    render.figure5(Path(out) / "figure5.png", released, mesh)
    print(f"{verified['particles']} particles {verified['per_layer']}, mesh volume {mesh.volume / cube.volume:.3f} of "
          f"the cube's, released surface error {1e3 * verified['surface_error']:.3f} mm")
    return dict(verified, mesh_volume_ratio=mesh.volume / cube.volume, watertight=mesh.watertight)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/figure5")
    ap.add_argument("--tolerance", type=float, default=1.5e-3, help="released surface error, m")
    a = ap.parse_args()
    main(a.out, a.tolerance)
