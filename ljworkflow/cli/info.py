"""``ljw info``: versions, the LAMMPS styles the workflow relies on, and the nm/ljw plugin
(built on first use here, then loaded into a LAMMPS instance)."""

from __future__ import annotations

import json

NAME = "info"
HELP = ("print ljworkflow, LAMMPS and MPI versions, check the LAMMPS styles the workflow uses and that the "
        "nm/ljw pair-style plugin builds and loads")

#: (category, style) pairs every stage of the workflow needs from the LAMMPS build.
REQUIRED_STYLES = (
    ("pair", "table"), ("pair", "nm/cut"), ("pair", "lj/cut/opt"), ("pair", "dpd/tstat"), ("pair", "hybrid/overlay"),
    ("fix", "langevin"), ("fix", "wall/region"), ("fix", "gravity"), ("fix", "deform"), ("fix", "nve"),
    ("fix", "halt"), ("atom", "sphere"), ("command", "create_atoms"), ("command", "delete_atoms"),
)


def add_arguments(p):
    p.add_argument("--json", action="store_true", help="print one JSON object")


def collect() -> dict:
    from .. import __version__, _runtime, engine
    from ..native import build

    lib = _runtime.preload_mpi()
    from mpi4py import MPI

    lmp = engine.new_lammps()
    try:
        styles = {f"{c} {s}": bool(lmp.has_style(c, s)) for c, s in REQUIRED_STYLES}
        info = {
            "ljworkflow": __version__,
            "lammps": lmp.version(),
            "lammps_mpi": bool(lmp.has_mpi_support),
            "mpi": MPI.Get_library_version().splitlines()[0].strip(),
            "libmpi": str(lib) if lib else "system",
            "lmp": str(_runtime.executable("lmp")),
            "mpirun": str(_runtime.executable("mpirun")),
            "templates": str(engine.templates_dir()),
            "styles": styles,
        }
        try:
            so = build.plugin_library()
        except build.PluginUnavailable as exc:  # optional: decks then use pair_style table
            info["plugin"] = f"unavailable ({exc}); n-m pairs fall back to pair_style table"
            info["plugin_loads"] = None
        else:
            lmp.command(f'plugin load "{so}"')
            info["plugin"] = str(so)
            info["plugin_loads"] = bool(lmp.has_style("pair", build.STYLE))
    finally:
        lmp.close()
    return info


def run(args) -> int:
    info = collect()
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for k, v in info.items():
            if k != "styles":
                print(f"{k:12s} {v}")
        print("styles:")
        for s, ok in info["styles"].items():
            print(f"  {'ok     ' if ok else 'MISSING'} {s}")
    if info["plugin_loads"] is False:
        print(f"plugin {info['plugin']} built but LAMMPS does not load it: delete it to rebuild")
    return 0 if all(info["styles"].values()) and info["plugin_loads"] is not False else 1
