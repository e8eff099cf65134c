"""``ljw run``: run a deformation scene (TOML file or built-in name) into a run directory."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from ..errors import InvalidInput

NAME = "run"
HELP = ("run a scene (SCENE.toml or a built-in: drop-elastic, drop-plastic, compress, volume-change, relax, free-fall, "
        "cut, cut-2d)")


def add_arguments(p):
    p.add_argument("scene", nargs="?", help="scene file (.toml) or built-in scene name; optional with --resume")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--object", dest="object", metavar="FILL_DIR", help="fill run directory of the object "
                   "(default: the scene's object, or a small built-in fcc ball)")
    p.add_argument("--material", default=None, metavar="MATERIAL.json", help="the object's material from a file "
                   "(e.g. `ljw calibrate`'s material.json; default: the fill's)")
    p.add_argument("--np", type=int, default=1, help="MPI ranks (> 1 runs mpirun -np N lmp -in in.lmp)")
    p.add_argument("--no-subdivision", action="store_true", help="cut, cut-2d: no adaptive subdivision (paper "
                   "§4.1.1); the deck then also runs standalone and under mpirun")
    p.add_argument("--blade-speed", type=float, default=None, help="cut, cut-2d: blade speed, m/s (default 2 %% of "
                   "the chain sound speed; refused above the stable limit)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its newest restart file")
    p.add_argument("--overwrite", action="store_true", help="replace a complete run in --out")
    p.add_argument("--deck-only", action="store_true", help="write in.lmp, its files, submit.sh and the manifest "
                   "(status prepared) without running")
    p.add_argument("--nodes", type=int, default=1, help="batch script: nodes (--deck-only)")
    p.add_argument("--time", default="01:00:00", help="batch script: wall time HH:MM:SS (--deck-only)")
    p.add_argument("--partition", default=None, help="batch script: partition (--deck-only)")
    p.add_argument("--account", default=None, help="batch script: account (--deck-only)")
    p.add_argument("--json", action="store_true", help="print the manifest's status and figures as JSON")


def run(args) -> int:
    # the package's stages load here, not at `ljw` start-up (every command module is imported for --help)
    from ..cluster import write_submit
    from ..scene.run import prepare, run as run_scene
    from ..scene.spec import BUILTIN, resolve

    if args.resume:
        man = run_scene(None, args.out, ranks=args.np, resume=True)
    else:
        if not args.scene:
            raise InvalidInput("SCENE", None, "give a scene file or a built-in name "
                               f"({', '.join(sorted(BUILTIN))}), or --resume")
        scene = resolve(args.scene)
        if args.object:
            # the object's dimension is the fill's (a 2D built-in scene on a 3D fill is caught by the deck)
            scene = replace(scene, object=replace(scene.object, fill=str(Path(args.object).absolute())))
        if args.no_subdivision or args.blade_speed is not None:
            if scene.kind != "cut":
                raise InvalidInput("--no-subdivision / --blade-speed", scene.name, "options of the cut scenes "
                                   "(cut, cut-2d)")
            scene = replace(scene, subdivision=scene.subdivision and not args.no_subdivision,
                            blade_speed=args.blade_speed if args.blade_speed is not None else scene.blade_speed)
        material = _material(args.material) if args.material else None
        if args.deck_only:
            rd = prepare(scene, args.out, material=material, overwrite=args.overwrite)
            write_submit(rd.path, ntasks=args.np, nodes=args.nodes, time=args.time, partition=args.partition,
                         account=args.account)
            man = rd.update(status="prepared")
        else:
            man = run_scene(scene, args.out, ranks=args.np, material=material, overwrite=args.overwrite)
    summary = {"status": man.get("status"), "path": str(args.out), "figures": man.get("figures", {})}
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        print(f"{summary['status']}: {args.out}")
        for k, v in summary["figures"].items():
            if not isinstance(v, dict):
                print(f"  {k:32s} {v}")
    return 0


def _material(path):
    """A Material from a JSON file (Material.to_dict's form)."""
    from ..targets import Material

    try:
        return Material.from_dict(json.loads(Path(path).read_text()))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InvalidInput("--material", str(path), f"a material JSON file as `ljw calibrate` writes it ({exc})") \
            from None
