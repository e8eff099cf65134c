"""The ``ljw`` command.  Each sub-command is a module of this package defining

    NAME = "targets"                        # the sub-command
    HELP = "one line for ljw --help"
    def add_arguments(parser): ...         # argparse options, same names as the Python API
    def run(args) -> int: ...              # exit status

Modules are discovered, so a stage adds its command without editing a shared file.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from ..errors import LjwError, RunInterrupted


def _commands():
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if not info.name.startswith("_"):
            mod = importlib.import_module(f"{__name__}.{info.name}")
            yield mod.NAME, mod


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(prog="ljw", description="Physically based particle models with LAMMPS "
                                     "(Amrani et al.): targets -> fill -> run -> skin -> mesh -> render")
    parser.add_argument("--version", action="version", version=f"ljworkflow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, mod in _commands():
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except RunInterrupted as exc:
        print(f"ljw {args.command}: interrupted: {exc}", file=sys.stderr)
        return 130
    except LjwError as exc:
        print(f"ljw {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ljw {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
