"""A scene run directory's files and its restart files: the newest one, pruning, and the
resume deck that continues from it (in this process, or inside a batch job: ljworkflow.cluster)."""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..rundir import RunDirectory, atomic_write_text
from .deck import render_deck
from .spec import Outputs

DECK = "in.lmp"
RESUME_DECK = "in.resume.lmp"
DUMP = "traj.lammpstrj"
THERMO = "thermo.csv"
RESTART_FILE = re.compile(r"^restart\.(\d+)$")


def latest_restart(out: str | os.PathLike) -> tuple[str, int] | None:
    """The newest ``restart.<step>`` of a run directory.

    Parameters
    ----------
    out : str or path-like
        The run directory.

    Returns
    -------
    (str, int) or None
        Its file name and step; None when there is none.
    """
    best = None
    for p in Path(out).iterdir():
        m = RESTART_FILE.match(p.name)
        if m and (best is None or int(m.group(1)) > best[1]):
            best = (p.name, int(m.group(1)))
    return best


def prune_restarts(out: str | os.PathLike, keep: int, protect=()) -> list[str]:
    """Delete all but the newest ``keep`` ``restart.<step>`` files of a run directory.

    Parameters
    ----------
    out : str or path-like
        The run directory.
    keep : int
        How many of the newest stay.
    protect : iterable of str
        File names never deleted (the one a resume reads).

    Returns
    -------
    list of str
        The deleted names.
    """
    found = sorted((int(m.group(1)), p) for p in Path(out).iterdir() if (m := RESTART_FILE.match(p.name)))
    gone = [p for _, p in found[:max(0, len(found) - int(keep))] if p.name not in set(protect)]
    for p in gone:
        p.unlink(missing_ok=True)
    return [p.name for p in gone]


def restart_keep(manifest: dict) -> int:
    """How many restart files a scene run keeps.

    Parameters
    ----------
    manifest : dict
        A scene run directory's manifest.

    Returns
    -------
    int
        Its ``scene.outputs.restart_keep``, the default when absent.
    """
    return int(manifest.get("scene", {}).get("outputs", {}).get("restart_keep", Outputs.restart_keep))


def prepare_resume(out: str | os.PathLike) -> str:
    """Ready a scene run directory to continue from its newest restart file; the deck to run.

    Dump frames and thermo rows from the restart step on are cut (the resumed run writes them
    again), ``in.resume.lmp`` is written (read_restart, finished phases skipped, outputs
    appended) and older restart files are pruned to ``outputs.restart_keep``.  Used by
    :func:`~ljworkflow.scene.run.run` (``resume=True``) and inside batch jobs (``ljworkflow.cluster``).

    Parameters
    ----------
    out : str or path-like
        A scene run directory (manifest with its deck context).

    Returns
    -------
    str
        ``in.resume.lmp``, or ``in.lmp`` when no restart file was written yet.
    """
    rd = RunDirectory(Path(out).absolute())
    rs = latest_restart(rd.path)
    if rs is None:
        return DECK
    man = rd.manifest
    truncate_outputs(rd.path, rs[1])
    atomic_write_text(rd.file(RESUME_DECK), render_deck(man["deck"], restart=rs[0], restart_step=rs[1]))
    prune_restarts(rd.path, restart_keep(man), protect=(rs[0],))
    return RESUME_DECK


def truncate_outputs(out: Path, step: int):
    """Drop dump frames and thermo rows from ``step`` on.

    The resumed run writes both again at its first step (dump, and fix print's setup), so
    they append without a repeated step.

    Parameters
    ----------
    out : Path
        The run directory (``thermo.csv``, ``traj.lammpstrj``).
    step : int
        The restart step.
    """
    th = out / THERMO
    if th.exists():
        lines = th.read_text().splitlines()
        keep = [ln for ln in lines if not ln[:1].isdigit() or int(ln.split(",")[0]) < step]
        atomic_write_text(th, "\n".join(keep) + "\n")
    dp = out / DUMP
    if dp.exists():
        text = dp.read_text()
        frames = text.split("ITEM: TIMESTEP\n")
        keep = [f for f in frames[1:] if int(f.split("\n", 1)[0]) < step]
        atomic_write_text(dp, "".join("ITEM: TIMESTEP\n" + f for f in keep))
