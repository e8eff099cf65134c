"""``ljw bench``: run the benchmarks of a source checkout (results in benchmarks/results/)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ..errors import InvalidInput

NAME = "bench"
HELP = "run benchmarks (all, or the named ones) from the source tree; CSV + PNG into benchmarks/results/"


def add_arguments(p):
    p.add_argument("names", nargs="*", help="benchmark modules, e.g. pair_speed skin_mesh (default: all)")


def source_root() -> Path:
    """The checkout holding ``benchmarks/`` (benchmarks are not part of the installed package)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "benchmarks" / "__main__.py").exists():
        raise InvalidInput("benchmarks", str(root), "benchmarks ship with the source tree: run `make bench` "
                           "or `ljw bench` from a clone of the repository installed with pip install -e")
    return root


def run(args) -> int:
    root = source_root()
    for name in args.names:
        if not (root / "benchmarks" / f"{name}.py").exists():
            raise InvalidInput("benchmark", name, "one of " + ", ".join(
                sorted(p.stem for p in (root / "benchmarks").glob("[a-z]*.py"))))
    return subprocess.call([sys.executable, "-m", "benchmarks", *args.names], cwd=root)
