"""Paper figure 1: a 2D object reconstructed with a multi-layer particle system.

The plate with a square and a triangular hole (examples/shapes/plate_with_holes.json) is planned
(``ljw plan``: the cheapest layers meeting the surface tolerance), filled layer by layer (growth
from seeds against each layer's virtual separation) and released; writes ``figure1.png`` (the
released particles coloured by layer, seen from above) and prints the plan against one layer.
Run: ``.venv/bin/python examples/figures/figure1_multilayer_2d.py [--out DIR] [--tolerance M]``.
"""

import argparse
from pathlib import Path

from ljworkflow import planning, render, shapes
from ljworkflow.fill import load_fill

SHAPE = Path(__file__).resolve().parents[1] / "shapes" / "plate_with_holes.json"


def main(out="runs/figure1", tolerance=1.2e-3, layers_max=3) -> dict:
    shape = shapes.read_shape(SHAPE)
    planned = planning.plan(shape, tolerance, layers_max=layers_max)
    verified = planning.verify(shape, planned, Path(out) / "fill", overwrite=True, progress=False)
    filled = load_fill(Path(out) / "fill")
    render.render(Path(out) / "figure1.png", model=filled.released, style="spheres", size=(900, 760), elev=90.0,
                  azim=-90.0)
    radii = [round(1e3 * r, 3) for r in planned.chosen.layers.radii]
    print(f"plan: {planned.chosen.layers.layers} layers, radii {radii} mm, {verified['particles']} particles "
          f"{verified['per_layer']} (one layer: ~{planned.single_layer.particles}); "
          f"released surface error {1e3 * verified['surface_error']:.3f} mm (tolerance {1e3 * tolerance:.3f} mm)")
    return verified


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/figure1")
    ap.add_argument("--tolerance", type=float, default=1.2e-3, help="released surface error, m")
    a = ap.parse_args()
    main(a.out, a.tolerance)
