"""``ljw demo``: the main job on a built-in default, end to end.

targets -> fill (two layers, growth from seeds) -> elastic drop onto a floor -> skin
particles -> dilated mesh -> renders, each stage in its own run directory under ``--out``,
with ``summary.json`` and the paper's figure-5 style picture beside them.
"""

from __future__ import annotations

import json
import time

NAME = "demo"
HELP = "run the main job on a built-in default: fill a ball, drop it, extract skin and mesh, render"


def add_arguments(p):
    p.add_argument("--out", default="runs/demo", help="output directory (default runs/demo)")
    p.add_argument("--radius", type=float, default=1.0e-3, help="skin particle radius, m (default 1 mm)")
    p.add_argument("--size", type=float, default=10.0e-3, help="radius of the ball, m (default 10 mm)")
    p.add_argument("--layers", type=int, default=2, help="number of layers, kernel included (default 2)")
    p.add_argument("--method", choices=("growth", "lattice"), default="growth", help="fill method")
    p.add_argument("--np", type=int, default=1, help="MPI ranks for the drop (1: in-process)")
    p.add_argument("--overwrite", action="store_true", help="replace a complete earlier demo")


def demo(out="runs/demo", radius=1.0e-3, size=10.0e-3, layers=2, method="growth", ranks=1, overwrite=False) -> dict:
    """Run the demo; return its summary (also written to ``out/summary.json``)."""
    from pathlib import Path

    from .. import fill as fill_mod
    from .. import render, scenes, shapes, skin, surface
    from ..rundir import RunDirectory, atomic_write_json, atomic_write_text

    rd = RunDirectory.create(out, overwrite=overwrite)
    inputs = dict(radius=radius, size=size, layers=layers, method=method, np=ranks)
    with rd.job("demo", inputs) as record:
        times = {}
        t = time.perf_counter()
        shape = shapes.Sphere(center=(0.0, 0.0, 0.0), radius=size)
        filled = fill_mod.fill(shape, radius=radius, layers=layers, method=method, out=rd.path / "fill",
                               overwrite=True, progress=True)
        times["fill"] = time.perf_counter() - t
        t = time.perf_counter()
        drop = scenes.drop(rd.path / "fill", kind="elastic", out=rd.path / "drop", ranks=ranks)
        times["drop"] = time.perf_counter() - t
        t = time.perf_counter()
        from ..trajectory import frame_model

        final = frame_model(rd.path / "drop", frame=-1)
        ids = skin.skin_ids(final)
        mesh = surface.dilated_mesh(final, method="triples")
        mesh.export(rd.path / "final_mesh.ply")
        atomic_write_text(rd.path / "skin_ids.txt", "\n".join(map(str, ids)) + "\n")
        render.figure5(rd.path / "figure5.png", final, mesh)
        from ..trajectory import Trajectory

        render.render_frames(Trajectory(rd.path / "drop"), rd.path / "frames", gif=rd.path / "drop.gif")
        times["skin_mesh_render"] = time.perf_counter() - t
        record.update(
            particles=len(filled.model),
            fill_accuracy=filled.accuracy,
            drop=drop.get("figures", {}),
            skin_particles=int(len(ids)),
            final_mesh={"volume_m3": mesh.volume, "area_m2": mesh.area, "watertight": mesh.watertight},
            stage_seconds=times,
        )
        atomic_write_json(rd.path / "summary.json", {k: record[k] for k in ("particles", "skin_particles",
                                                                             "final_mesh", "drop", "stage_seconds")})
    return rd.manifest


def run(args) -> int:
    m = demo(out=args.out, radius=args.radius, size=args.size, layers=args.layers, method=args.method, ranks=args.np,
             overwrite=args.overwrite)
    print(json.dumps({k: m.get(k) for k in ("status", "particles", "skin_particles", "final_mesh", "drop",
                                            "stage_seconds")}, indent=2, default=str))
    print(f"demo: {m['status']}; outputs in {args.out}/ (figure5.png, drop.gif, final_mesh.ply, fill/, drop/)")
    return 0 if m["status"] == "complete" else 1
