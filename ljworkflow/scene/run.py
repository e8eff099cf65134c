"""Prepare and run a scene: a standalone run directory (:func:`prepare`), run in this process
or through ``mpirun lmp`` -- the same deck either way -- and measured (:func:`run`); the drop
of an object on the floor in one call (:func:`drop`).

Order of operations of :func:`run`::

    prepare(scene, out)            # object.data, in.lmp, manifest (prepared)
    status -> running
    execute in.lmp                 # minimise (optional), phases, restart files every N steps
        guard: non-finite energy, per-step displacement from speed or force above the limit
    measure(out)                   # figures from dumps / thermo.csv / data files (analysis.py)
    status -> complete (figures)   # failed (error, step, suggested dt) / interrupted (SIGINT)
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .. import analysis, engine
from ..errors import InvalidInput, LammpsError, LostAtoms, RunInterrupted, UnstableSimulation
from ..particles import ParticleModel, write_data
from ..rundir import RunDirectory, atomic_write_text, now
from ..tables import write_tables
from . import cut
from .deck import deck_context, render_deck
from .objects import load_object
from .restarts import RESTART_FILE, DECK, DUMP, RESUME_DECK, THERMO, latest_restart, prepare_resume, prune_restarts, \
    restart_keep
from .spec import BUILTIN, Scene, resolve


def _refuse_standalone(scene: Scene, where: str):
    """A cut with subdivision runs only in this process: its deck alone would not subdivide."""
    if scene.kind == "cut" and scene.subdivision:
        raise InvalidInput(where, scene.name, "a cut with subdivision runs in this process only (the standalone "
                           "deck does not subdivide): run it with --np 1, or give --no-subdivision "
                           "(Scene.subdivision = False) for a standalone or mpirun deck")


def prepare(scene: Scene, out: str | os.PathLike, model: ParticleModel | None = None, material=None,
            overwrite: bool = False, inprocess: bool = False) -> RunDirectory:
    """Write a standalone run directory for ``scene``: object.data, in.lmp, its pair tables,
    manifest (status ``prepared``).

    Parameters
    ----------
    scene : Scene
    out : str or path-like
        The run directory; outputs of an earlier run in it are removed.
    model, material : ParticleModel and Material, optional
        Override the scene's object (Python API); otherwise loaded from ``scene.object``
        (fill run directory or built-in).  A material alone replaces the object's (e.g. one
        fitted by ``ljw calibrate``): it must cover the object's types.
    overwrite : bool
        Replace a complete run in ``out``.
    inprocess : bool
        The deck will run in this process (:func:`run`); a cut with subdivision needs it.

    Returns
    -------
    RunDirectory

    Raises
    ------
    InvalidInput
        A cut with subdivision for a standalone deck (it would not subdivide).
    """
    if not inprocess:
        _refuse_standalone(scene, "standalone deck")
    if model is None:
        model, own = load_object(scene.object)
        material = material or own
    elif material is None:
        raise InvalidInput("material", None, "give the material of the particle model")
    if int(model.types.max()) > material.ntypes or material.dimension != model.dimension:
        raise InvalidInput("material", f"{material.ntypes} types, {material.dimension}D",
                           f"does not fit the object ({int(model.types.max())} types, {model.dimension}D): use the "
                           "material of its fill, or one calibrated on it")
    c = deck_context(scene, model, material)  # a value the deck refuses leaves no directory behind
    rd = RunDirectory.create(out, overwrite=overwrite)
    for p in rd.path.iterdir():  # a fresh deck never mixes with an older run's outputs
        if p.is_file() and (RESTART_FILE.match(p.name) or p.name in (DUMP, THERMO, "log.lammps", RESUME_DECK,
                                                                   "final.data", "initial.data", "quenched.data",
                                                                   "quenched.csv", cut.EVENTS, cut.METRICS)):
            p.unlink()
    S = material.scales
    placed = replace(model, positions=c["positions"] * S.length, velocities=np.zeros_like(model.positions),
                     box=None)
    write_data(placed, rd.file("object.data"), S, ntypes=material.ntypes, title=f"scene {scene.name}")
    files = [DECK, "object.data"]
    for key, mat, name in (("tables", c["material"], "pair.table"), ("scaled_tables", c["scaled_material"],
                                                                      "pair_scaled.table")):
        if mat is not None:
            t = write_tables(mat, rd.path, name)
            c["deck"][key] = t.deck_dict()
            if t.style == "table":
                files.append(name)
            else:  # lj/cut/opt: the deck does not read the file
                rd.file(name).unlink()
    atomic_write_text(rd.file(DECK), render_deck(c["deck"]))
    rd.update(status="prepared", kind="scene", scene=scene.to_dict(), material=material.to_dict(),
              scales=S.to_dict(), deck=c["deck"], derived=c["derived"], files=files)
    return rd


_HALT = re.compile(r"Fix halt condition for fix-id (\w+) met on step (\d+)")
#: LAMMPS messages of a system that blew up: the guard's halt; shrink-wrapped boxes grown huge
_EXPLODED = re.compile(r"Fix halt condition for fix-id ljw_|neighbor bins|Neighbor list overflow|"
                       r"Particle outside surface of region|Pair distance < table inner cutoff", re.I)


def _unstable(exc: LammpsError, rd: RunDirectory) -> UnstableSimulation:
    """Turn a guard halt, lost atoms or a non-finite energy into UnstableSimulation(step, suggested dt)."""
    deck = rd.manifest.get("deck", {})
    derived = rd.manifest.get("derived", {})
    dt, dt_rec = derived.get("dt"), derived.get("dt_recommended")
    suggested = None if dt is None else min(0.5 * dt, dt_rec or dt)
    m = _HALT.search(exc.lammps_message or "")
    step = int(m.group(2)) if m else getattr(exc, "step", None)
    when = f"at step {step}"
    if step is None:  # not the guard: the last step the thermo output reached, a lower bound
        try:
            step = int(analysis.read_thermo(rd.path)["step"][-1])
        except (InvalidInput, IndexError, StopIteration):
            step = 0
        when = f"after step {step} (its last thermo row)"
    what = {"ljw_guard": "non-finite energy", "ljw_jumps": "a per-step displacement (from speed or force) above "
            f"{deck.get('dx_max', 0):.3g} reduced lengths"}.get(m.group(1) if m else "", None)
    if what is None and "outside surface of region" in (exc.lammps_message or ""):
        what = "a particle went through a floor, plate or tool (too soft a wall for this impact, or too large a dt)"
    if what is None:
        what = "lost atoms" if isinstance(exc, LostAtoms) else f"the particles flew apart ({exc.lammps_message})"
    sugg = f"{suggested:.4g} s" if suggested else "a smaller one"
    return UnstableSimulation(f"unstable simulation {when}: {what}", exc.log_path,
                              f"reduce the time step (dt = {dt:.4g} s; try dt = {sugg})" if dt else "reduce the time step",
                              step=step, suggested_dt=suggested)


_RUN = re.compile(r"^run\s+(\d+)\s+upto\s*$")


def _execute_inprocess(rd: RunDirectory, deck: str, segment: int, keep: int, protect=(), between=None):
    """Run a deck in this process; long ``run N upto`` lines go in segments so SIGINT is seen.

    ``between(sim)``, if given, runs after each segment (a cut's subdivision); when it returns
    True the atoms changed and the next segment starts with its setup (``pre yes``).

    Segments continue with ``pre no``: no extra neighbour rebuild, so the trajectory equals
    the one of ``lmp -in`` on the same deck.  After each segment the restart files are pruned
    to the newest ``keep`` (and ``protect``).  On SIGINT/SIGTERM a restart file of the
    current step is written before the status becomes ``interrupted``.
    """
    sim = engine.Simulation(rd.path)
    try:
        block: list[str] = []
        try:
            for line in (rd.path / deck).read_text().splitlines():
                m = _RUN.match(line.strip())
                if not m:
                    block.append(line)
                    continue
                sim.commands("\n".join(block))
                block = []
                target, first = int(m.group(1)), True
                while sim.step < target:
                    nxt = min(target, (sim.step // segment + 1) * segment)
                    sim.command(f"run {nxt} upto pre {'yes' if first else 'no'} post no")
                    first = False
                    sim.check_finite()
                    if between is not None:
                        first = bool(between(sim))
                    prune_restarts(rd.path, keep, protect)
            sim.commands("\n".join(block))
        except KeyboardInterrupt:
            try:
                sim.command(f"write_restart restart.{sim.step}")
            finally:
                raise
    finally:
        sim.close()


def run(scene_or_dir, out: str | os.PathLike | None = None, ranks: int = 1, mpirun: bool | None = None,
        model: ParticleModel | None = None, material=None, resume: bool = False, overwrite: bool = False,
        measure_figures: bool = True) -> dict:
    """Prepare (unless ``resume``) and run a scene; the manifest.

    Parameters
    ----------
    scene_or_dir : Scene, str or path-like
        A Scene, a TOML file or a built-in name (:func:`~ljworkflow.scene.spec.resolve`);
        ignored with ``resume``.
    out : str or path-like, optional
        The run directory (default ``runs/<scene name>``; required with ``resume``).
    ranks : int
        MPI ranks: ``ranks > 1`` (or ``mpirun=True``) runs ``mpirun -np ranks lmp -in in.lmp``,
        otherwise the deck runs in this process (CLI: ``--np``).
    mpirun : bool, optional
        Force (True) or forbid (False) the ``mpirun`` launcher.
    model, material : ParticleModel and Material, optional
        Override the scene's object (see :func:`prepare`).
    resume : bool
        Continue the run directory ``out`` from its newest restart file.
    overwrite : bool
        Replace a complete run in ``out``.
    measure_figures : bool
        Measure the figures (:func:`ljworkflow.analysis.measure`) after the run.

    Returns
    -------
    dict
        The manifest, status ``complete``.

    Raises
    ------
    UnstableSimulation
        The guard stopped the run (``step``, ``suggested_dt``); status ``failed``.
    RunInterrupted
        SIGINT/SIGTERM; status ``interrupted``, resumable.
    """
    if resume:
        rd = RunDirectory(Path(out).absolute())
        man = rd.manifest
        if man.get("kind") != "scene":
            raise InvalidInput("--resume", str(out), "not a scene run directory (no scene manifest)")
        if man.get("status") == "complete":
            return man
        rs = latest_restart(rd.path)
        deck = prepare_resume(rd.path)
    else:
        rs = None
        scene = resolve(scene_or_dir)
        if out is None:
            out = Path("runs") / scene.name
        use_mpirun = (ranks > 1) if mpirun is None else mpirun
        if use_mpirun:
            _refuse_standalone(scene, "mpirun")
        rd = prepare(scene, out, model=model, material=material, overwrite=overwrite, inprocess=not use_mpirun)
        deck = DECK
    use_mpirun = (ranks > 1) if mpirun is None else mpirun
    sc = rd.manifest.get("scene", {})
    subdivider = None
    if sc.get("kind") == "cut" and sc.get("subdivision"):
        if resume:
            raise InvalidInput("--resume", str(out), "a cut with subdivision cannot resume (its events are kept in "
                               "this process): run it again")
        subdivider = cut.Subdivider(rd.path, rd.manifest)
    rd.begin("scene", rd.manifest.get("scene", {}), np=int(ranks), launcher="mpirun" if use_mpirun else "in-process",
             resumed=bool(resume))
    old_term = None
    t0 = time.perf_counter()
    try:
        if use_mpirun:
            res = engine.run_mpirun(rd.path, ranks=ranks, deck=deck,
                                    log="log.lammps" if deck == DECK else "log.resume.lammps")
            timing = {"wall_time": res["wall_time"]}
        else:
            if threading.current_thread() is threading.main_thread():
                old_term = signal.signal(signal.SIGTERM, signal.default_int_handler)
            seg = max(1, int(rd.manifest["deck"]["restart_every"]))
            if subdivider is not None:
                seg = int(sc["subdivide_every"])
            _execute_inprocess(rd, deck, seg, restart_keep(rd.manifest), protect=(rs[0],) if rs else (),
                               between=subdivider)
            timing = {"wall_time": time.perf_counter() - t0}
    except (KeyboardInterrupt, RunInterrupted) as exc:
        rd.set_status("interrupted", error="interrupted by a signal; continue with ljw run --resume")
        raise RunInterrupted(f"run in {rd.path} interrupted; resume with `ljw run --resume --out {rd.path}`") from exc
    except LammpsError as exc:
        err = exc
        if isinstance(exc, (UnstableSimulation, LostAtoms)) or _EXPLODED.search(exc.lammps_message or ""):
            err = _unstable(exc, rd)
        elif "No space left on device" in (exc.lammps_message or ""):
            err = LammpsError(exc.lammps_message, exc.log_path,
                              fix=f"the disk holding {rd.path} is full: free space, then `ljw run --resume --out "
                                  f"{rd.path}` continues from the newest restart file")
        rd.set_status("failed", error=str(err), failed_step=getattr(err, "step", None),
                      suggested_dt=getattr(err, "suggested_dt", None))
        raise err from None
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    if resume:
        timing["resumed_from"] = rs
    prune_restarts(rd.path, restart_keep(rd.manifest))  # the resume source is no longer needed
    # a cut's atom count changes: its own figures (the volume series' reader needs a fixed count)
    figures = analysis.measure(rd.path) if measure_figures and sc.get("kind") != "cut" else {}
    if measure_figures and sc.get("kind") == "cut":
        if subdivider is not None:
            subdivider.write()
        else:  # the run without subdivision has its (empty) event log too
            atomic_write_text(rd.file(cut.EVENTS), "step,parent_id,parent_type,child_ids,child_type,"
                              "energy_jump_reduced,gap_over_r0\n")
        figures.update(cut.figures(rd.path, rd.manifest, subdivider))
        figures["subdivision"]["bookkeeping_fraction"] = (figures["subdivision"].get("bookkeeping_seconds", 0.0)
                                                          / timing["wall_time"] if timing.get("wall_time") else None)
    return rd.set_status("complete", timing=timing, figures=figures, finished=now())


def drop(model_or_fill=None, material=None, kind: str = "elastic", out: str | os.PathLike = "runs/drop",
         ranks: int = 1, **changes) -> dict:
    """Drop an object on the floor (built-in ``drop-elastic`` / ``drop-plastic``); the manifest.

    Runs end to end in well under a minute for ~1-3k particles.

    Parameters
    ----------
    model_or_fill : ParticleModel, str or path-like, optional
        A ParticleModel (with ``material``), a fill run directory, or None for the built-in ball.
    material : Material, optional
        The material of a ParticleModel.
    kind : {"elastic", "plastic"}
    out : str or path-like
        The run directory (overwritten).
    ranks : int
        MPI ranks (see :func:`run`).
    **changes
        Fields of :class:`~ljworkflow.scene.spec.Scene` to replace.

    Returns
    -------
    dict
        The manifest.
    """
    if kind not in ("elastic", "plastic"):
        raise InvalidInput("kind", kind, "'elastic' or 'plastic'")
    scene = BUILTIN[f"drop-{kind}"]
    model = None
    if isinstance(model_or_fill, ParticleModel):
        if material is None:
            raise InvalidInput("material", None, "give the material of the particle model")
        model = model_or_fill
    elif model_or_fill is not None:
        scene = replace(scene, object=replace(scene.object, fill=str(Path(model_or_fill).absolute())))
    if changes:
        scene = replace(scene, **changes)
    return run(scene, out, ranks=ranks, model=model, material=material, overwrite=True)
