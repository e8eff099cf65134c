"""``ljw status DIR``: the state of a run directory from what its job left (log, restarts, scheduler)."""

from __future__ import annotations

import json

NAME = "status"
HELP = ("print a run directory's status (complete, failed, interrupted, prepared, running), also for SLURM jobs; "
        "a complete fill also says whether it met its accuracy figures (accepted: true/false, and what it missed)")


def add_arguments(p):
    p.add_argument("directory", metavar="DIR", help="run directory (holds in.lmp / manifest.json)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--collect", action="store_true",
                   help="also write an ended state (complete, failed, interrupted) into DIR/manifest.json")


def run(args) -> int:
    from .. import cluster  # loads the scene stage: here, not at `ljw` start-up (--help imports every command)

    st = cluster.collect(args.directory) if args.collect else cluster.status(args.directory)
    if args.json:
        print(json.dumps(st))
    else:
        print(f"{st['status']:12s} {st['path']}")
        for k in ("error", "reason", "job", "job_state", "step", "restart_step", "resumable", "accepted"):
            if st.get(k) is not None:
                print(f"  {k:12s} {str(st[k]).lower() if k == 'accepted' else st[k]}")
        for m in st.get("missed", ()):
            print(f"  missed       {m}")
    return 0 if st["status"] in ("complete", "running", "prepared") else 1
