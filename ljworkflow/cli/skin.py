"""``ljw skin SOURCE [--frame K] --out IDS.txt``: ids of the external particles (paper §5.1)."""

from __future__ import annotations

from ._source import add_source_arguments, load

NAME = "skin"
HELP = "external (skin) particle ids of one frame of a run directory, dump or data file (voxel method, §5.1)"


def add_arguments(p):
    add_source_arguments(p)
    p.add_argument("--voxel", type=float, default=None, help="voxel side in metres (default: the smallest radius)")
    p.add_argument("--out", required=True, help="output text file, one atom id per line")


def run(args) -> int:
    from ..rundir import atomic_write_text
    from ..skin import skin_ids

    frame = load(args)[args.frame]
    ids = skin_ids(frame.model, voxel=args.voxel)
    atomic_write_text(args.out, "".join(f"{i}\n" for i in ids))
    print(f"{len(ids)} skin particles of {len(frame.model)} (frame {frame.index}, step {frame.timestep}) -> {args.out}")
    return 0
