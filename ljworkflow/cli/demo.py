"""``ljw demo``: the main job on the paper's figure-5 object, end to end, with a report.

targets -> plan (``ljw plan``: the cheapest layers meeting the surface tolerance) -> fill (growth
from seeds; also released as every scene first does) ->
an elastic and a plastic drop onto a floor -> a static compression (the measured Young
modulus) -> skin particles -> dilated mesh -> renders, each stage in its own run directory
under ``--out``, with ``summary.json`` and ``report.html`` (self-contained: every image and
animation embedded) beside them.
"""

from __future__ import annotations

import json
import time

NAME = "demo"
HELP = ("run the main job on the paper's figure-5 object (a cube with a hole through each face): fill, release, "
        "drop twice, compress, skin, mesh, render, report.html")
SHAPES = ("cube-with-holes", "ball")
#: the plastic drop's step against the recommended one (the builtin's 0.5 lets the thin walls of a
#: small cube with holes fly apart at impact: "Too many neighbor bins")
PLASTIC_DT_FACTOR = 0.25
#: most frames of a drop rendered (PNG and GIF)
FRAMES = 16
#: the benchmarks' speed-vs-accuracy charts the report shows, where the source tree has them
CHARTS = (("plan_pareto.png", "the plans considered: CPU time per simulated second against released surface error"),
          ("fill_targets.png", "fill accuracy and time against size"),
          ("fill_layers.png", "particles and time against layers"),
          ("pair_speed.png", "pair styles: time against force error"),
          ("skin_mesh.png", "skin and mesh: time and accuracy against size"))


def add_arguments(p):
    p.add_argument("--out", default="runs/demo", help="output directory (default runs/demo)")
    p.add_argument("--surface-tolerance", type=float, default=1.5e-3,
                   help="released surface error the plan must meet, m (default 1.5 mm: a skin of about 1 mm)")
    p.add_argument("--layers-max", type=int, default=3, help="most layers the plan may use (default 3)")
    p.add_argument("--size", type=float, default=10.0e-3,
                   help="half the object's width, m: the cube's half side (its bores of half that radius) or the "
                        "ball's radius (default 10 mm)")
    p.add_argument("--shape", choices=SHAPES, default="cube-with-holes", help="the object (default the paper's "
                   "figure 5: a cube with a hole through each face)")
    p.add_argument("--np", type=int, default=1, help="MPI ranks for the scenes (1: in-process)")
    p.add_argument("--overwrite", action="store_true", help="replace a complete earlier demo")


def demo(out="runs/demo", surface_tolerance=1.5e-3, size=10.0e-3, layers_max=3, ranks=1, overwrite=False,
         shape="cube-with-holes") -> dict:
    """Run the demo; return its manifest (the summary is also in ``out/summary.json``, the report in
    ``out/report.html``)."""
    # every command module is imported to build ljw's parser: the stages load only when the demo runs
    from dataclasses import replace
    from pathlib import Path

    from .. import fill as fill_mod
    from .. import planning, render, scenes, shapes, skin, surface
    from ..errors import InvalidInput, MeasurementFailed
    from ..rundir import RunDirectory, atomic_write_json, atomic_write_text
    from ..trajectory import Trajectory, frame_model

    if shape not in SHAPES:
        raise InvalidInput("shape", shape, f"one of {', '.join(SHAPES)}")
    rd = RunDirectory.create(out, overwrite=overwrite)
    inputs = dict(surface_tolerance=surface_tolerance, size=size, layers_max=layers_max, np=ranks, shape=shape)
    with rd.job("demo", inputs) as record:
        times = {}
        t = time.perf_counter()
        obj = (shapes.cube_with_holes(side=2 * size, hole_radius=size / 2) if shape == "cube-with-holes"
               else shapes.Sphere(center=(0.0, 0.0, 0.0), radius=size))
        planned = planning.plan(obj, surface_tolerance, layers_max=layers_max)
        times["plan"] = time.perf_counter() - t
        t = time.perf_counter()
        verified = planning.verify(obj, planned, rd.path / "fill", overwrite=True)
        filled = fill_mod.load_fill(rd.path / "fill")
        times["fill"] = time.perf_counter() - t
        drops = {}
        for kind, sub in (("elastic", "drop"), ("plastic", "drop-plastic")):
            t = time.perf_counter()
            # the plastic drop's collapse of thin walls needs a quarter of the recommended step
            drops[kind] = scenes.drop(rd.path / "fill", kind=kind, out=rd.path / sub, ranks=ranks,
                                      **({"dt_factor": PLASTIC_DT_FACTOR} if kind == "plastic" else {}))
            times[f"drop_{kind}"] = time.perf_counter() - t
        t = time.perf_counter()
        squeeze = scenes.BUILTIN["compress"]
        try:
            compress = scenes.run(replace(squeeze, object=replace(squeeze.object, fill=str(rd.path / "fill"))),
                                  rd.path / "compress", ranks=ranks, overwrite=True)
        except MeasurementFailed as exc:  # the report says why; the drops, meshes and renders still stand
            compress = {"figures": {"error": str(exc)}}
        times["compress"] = time.perf_counter() - t
        t = time.perf_counter()
        mesh_released = surface.dilated_mesh(filled.released)
        render.figure5(rd.path / "figure5_released.png", filled.released, mesh_released)
        final = frame_model(rd.path / "drop", frame=-1)
        ids = skin.skin_ids(final)
        mesh = surface.dilated_mesh(final)
        mesh.export(rd.path / "final_mesh.ply")
        atomic_write_text(rd.path / "skin_ids.txt", "\n".join(map(str, ids)) + "\n")
        render.figure5(rd.path / "figure5.png", final, mesh)
        for sub, gif in (("drop", "drop.gif"), ("drop-plastic", "drop_plastic.gif")):
            traj = Trajectory(rd.path / sub)
            # at most FRAMES frames (each meshed and rendered: 2-3 s), always the last
            every = -(-len(traj) // FRAMES)
            render.render_frames(traj, rd.path / f"frames_{sub}", gif=rd.path / gif, size=(480, 480),
                                 frames=sorted({*range(0, len(traj), every), len(traj) - 1}))
        times["skin_mesh_render"] = time.perf_counter() - t
        record.update(
            plan=planned.to_dict(),
            plan_verified=verified,
            particles=len(filled.model),
            fill_accuracy=filled.accuracy,
            fill_accuracy_released=filled.accuracy_released,
            drop=drops["elastic"].get("figures", {}),
            drop_plastic=drops["plastic"].get("figures", {}),
            compress=compress.get("figures", {}),
            skin_particles=int(len(ids)),
            final_mesh={"volume_m3": mesh.volume, "area_m2": mesh.area, "watertight": mesh.watertight},
            stage_seconds=times,
        )
        keys = ("plan_verified", "particles", "skin_particles", "final_mesh", "drop", "drop_plastic", "compress",
                "stage_seconds")
        atomic_write_json(rd.path / "summary.json", {k: record[k] for k in keys})
        _report(rd.path / "report.html", obj, filled, record, Path(__file__).resolve().parents[2] / "benchmarks"
                / "results")
    return rd.manifest


def _report(path, obj, filled, record, charts):
    """report.html: the targets and derived parameters, the plan, both states' figures, the drops,
    the measured modulus, the timings, the renders and the benchmarks' charts."""
    from ..report import Report

    d = path.parent
    mat, plan = filled.material, filled.plan
    rep = Report("ljworkflow demo: the paper's figure-5 object")
    rep.heading("Targets and derived parameters (SI)")
    rep.table([("Young modulus (target)", mat.young, "Pa"), ("density", mat.density, "kg/m^3"),
               ("cutoff tolerance eta_c", mat.eta_c, ""), ("time step", mat.dt, "s")], header=("", "value", "unit"))
    rep.table([(f"{i}-{j}", p.epsilon, p.r0, p.n, p.m, p.rc) for i, j, p in mat.pairs],
              header=("pair", "epsilon (J)", "r0 (m)", "n", "m", "rc (m)"))
    rep.heading("Plan (ljw plan): the cheapest layers meeting the surface tolerance")
    pl, v = record["plan"], record["plan_verified"]
    rep.text(f"surface tolerance {pl['surface_tolerance']:.4g} m (released coverage p99; skin radius = tolerance / "
             f"{pl['chosen']['surface_error'] / pl['chosen']['radii'][0]:.3g}); chosen: {pl['chosen']['layers']} "
             f"layer(s), {pl['particles_vs_single_layer']:.2f}x fewer particles than one layer (estimated)")
    rep.table([(f"{m['layers']} layer(s)" + ("" if m["thickness"] is None else f", {m['thickness']:g} d thick"),
                ", ".join(f"{x:.3g}" for x in m["radii"]), ", ".join(f"{x:.3g}" for x in m["depths"]) or "-",
                m["particles"], m["dt"], m["cost_per_simulated_second"],
                "chosen" if m == pl["chosen"] else ("one layer" if m == pl["single_layer"] else ""))
               for m in pl["considered"]],
              header=("plan", "radii (m)", "separations (m)", "particles (est.)", "dt (s)", "CPU s / simulated s", ""))
    for n in pl["notes"]:
        rep.text(f"note: {n}")
    rep.table([("particles", v["estimated"], v["particles"]),
               ("released surface error (m)", pl["chosen"]["surface_error"], v["surface_error"])],
              header=("verified", "planned", "filled"))
    met = "met" if v["tolerance_met"] else "missed"
    rep.text(f"tolerance {met}: released surface error {v['surface_error']:.4g} m "
             f"against {v['surface_tolerance']:.4g} m", "met" if v["tolerance_met"] else "miss")
    rep.table([(k + 1, r, m) for k, (r, m) in enumerate(zip(plan.radii, mat.masses))],
              header=("layer (type)", "radius (m)", "mass (kg)"))
    rep.text(f"object volume {obj.volume:.4g} m^3; {record['particles']} particles "
             f"{record['fill_accuracy']['per_layer']}")
    rep.heading("Fill: held by the input surface, and released as every scene first does")
    keys = (("packing_fraction", None), ("centres_outside", None), ("deep_hole", "max"), ("coverage", "p99"),
            ("outer_gap", "max"))
    held, rel = record["fill_accuracy"], record["fill_accuracy_released"]
    rep.table([(k if s is None else f"{k} {s}", held[k] if s is None else held[k][s], rel[k] if s is None else rel[k][s])
               for k, s in keys], header=("figure", "held", "released"))
    r = rel["release"]
    rep.table([("RMS displacement (skin radii)", r["rms_displacement"]), ("radius of gyration change", r["rg_change"])],
              header=("release", "value"))
    for m in rel["misses"]:
        rep.text(f"missed (released): {m}", "miss")
    rep.image(d / "figure5_released.png", "figure 5 (a) spheres, (b) mesh, (c) shaded: the released object")
    rep.heading("Drops (elastic and plastic)")
    # the set is the quenched end state against the first frame (the last frame still rings)
    fig = ("recovery_rmsd_ratio", "set_rmsd_over_rg", "set_energy_ratio", "volume_change_max_after_settle",
           "intact_fraction", "regime")
    rep.table([(k, record["drop"].get(k), record["drop_plastic"].get(k)) for k in fig],
              header=("figure", "elastic", "plastic"))
    rep.image(d / "figure5.png", "figure 5 of the elastic drop's last frame")
    rep.image(d / "drop.gif", "the elastic drop")
    rep.image(d / "drop_plastic.gif", "the plastic drop")
    rep.heading("Measured stiffness (static compression of the filled object)")
    c = record["compress"]
    if "error" in c:
        rep.text(f"not measured: {c['error']}", "miss")
    rep.table([("Young modulus from the plates (Pa)", c.get("young_modulus_plates")),
               ("Young modulus from the interior (Pa)", c.get("young_modulus_interior")),
               ("target (Pa)", mat.young), ("Poisson ratio", c.get("poisson")),
               ("central-force limit of the Poisson ratio", c.get("poisson_central_force_limit"))],
              header=("figure", "value"))
    rep.heading("Timings (s)")
    rep.table(sorted(record["stage_seconds"].items()), header=("stage", "seconds"))
    rep.heading("Speed against accuracy (the committed benchmarks)")
    for name, caption in CHARTS:
        rep.image(charts / name, caption)
    rep.write(path)


def run(args) -> int:
    m = demo(out=args.out, surface_tolerance=args.surface_tolerance, size=args.size, layers_max=args.layers_max,
             ranks=args.np, overwrite=args.overwrite, shape=args.shape)
    print(json.dumps({k: m.get(k) for k in ("status", "particles", "skin_particles", "final_mesh", "drop",
                                            "stage_seconds")}, indent=2, default=str))
    print(f"demo: {m['status']}; outputs in {args.out}/ (report.html, figure5.png, drop.gif, final_mesh.ply, fill/, "
          "drop/, drop-plastic/, compress/)")
    return 0 if m["status"] == "complete" else 1
