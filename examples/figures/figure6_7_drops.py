"""Paper figures 6 and 7: the same object dropped very deformable (6) and elastic (7).

The cube with holes of figure 5 (planned, filled in layers, released) falls on a floor under
gravity twice: plastic (it flattens and stays so) and elastic (it deforms partly, then goes back
to its shape); writes each drop's frames as PNG and a GIF, and prints the drops' figures.
Run: ``.venv/bin/python examples/figures/figure6_7_drops.py [--out DIR] [--tolerance M]``.
"""

import argparse
from pathlib import Path

from ljworkflow import planning, render, scenes, shapes
from ljworkflow.trajectory import Trajectory

#: the plastic drop's step against the recommended one (ljw demo's: thin walls fly apart at 0.5)
PLASTIC_DT_FACTOR = 0.25


def main(out="runs/figures6-7", tolerance=1.5e-3, layers_max=3) -> dict:
    out = Path(out)
    cube = shapes.cube_with_holes(side=0.020, hole_radius=0.005)
    planning.verify(cube, planning.plan(cube, tolerance, layers_max=layers_max), out / "fill", overwrite=True,
                    progress=False)
    figures = {}
    for figure, kind in (("figure6", "plastic"), ("figure7", "elastic")):
        m = scenes.drop(out / "fill", kind=kind, out=out / figure,
                        **({"dt_factor": PLASTIC_DT_FACTOR} if kind == "plastic" else {}))
        render.render_frames(Trajectory(out / figure), out / f"{figure}_frames", gif=out / f"{figure}.gif")
        figures[kind] = m.get("figures", {})
        print(kind, {k: figures[kind].get(k) for k in ("regime", "recovery_rmsd_ratio", "intact_fraction")})
    return figures


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/figures6-7")
    ap.add_argument("--tolerance", type=float, default=1.5e-3, help="released surface error, m")
    a = ap.parse_args()
    main(a.out, a.tolerance)
