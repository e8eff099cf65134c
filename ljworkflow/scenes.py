"""Deformation scenes (paper §4.1, §6): the public names of :mod:`ljworkflow.scene`.

A :class:`Scene` is a plain frozen record (read from TOML or built in Python); :func:`prepare`
turns it into a standalone run directory (``in.lmp`` + the data and files it reads +
``manifest.json`` with status ``prepared``); :func:`run` runs that directory in this process
or through ``mpirun lmp`` -- the same deck either way -- and writes the measured figures into
the manifest; :func:`drop` drops an object on the floor in one call; :func:`subdivide` is the
adaptive subdivision of paper §4.1.1 that the ``cut`` scenes run between segments.
"""

from __future__ import annotations

from .scene.deck import TEMPLATE, deck_context, render_deck
from .scene.objects import builtin_material, builtin_object, load_object, scaled_material
from .scene.restarts import DECK, DUMP, RESUME_DECK, THERMO, latest_restart, prepare_resume, prune_restarts
from .scene.cut import blade, dump_frames, kernel_near_surface
from .scene.run import drop, prepare, run
from .scene.subdivision import Event, Refusal, Subdivision, cluster, conservation, near_tool, rule, subdivide
from .scene.spec import (BUILTIN, DAMPING_KINDS, KINDS, WALL_STYLES, Damping, ObjectSpec, Obstacle, Outputs, Scene,
                         Wall, builtin, load_scene, resolve)

__all__ = ["BUILTIN", "DAMPING_KINDS", "DECK", "DUMP", "KINDS", "RESUME_DECK", "TEMPLATE", "THERMO", "WALL_STYLES",
           "Damping", "Event", "ObjectSpec", "Obstacle", "Outputs", "Refusal", "Scene", "Subdivision", "Wall", "blade",
           "builtin", "builtin_material", "builtin_object", "cluster", "conservation", "deck_context", "drop",
           "dump_frames", "kernel_near_surface", "latest_restart", "load_object", "load_scene", "near_tool", "prepare",
           "prepare_resume", "prune_restarts", "render_deck", "resolve", "rule", "run", "scaled_material", "subdivide"]

