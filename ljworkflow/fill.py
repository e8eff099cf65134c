"""Fill a shape with a multi-layer particle system through LAMMPS (paper §4).

The stages live in :mod:`ljworkflow.filling`: ``plan`` (layer plan, estimate), ``grow``
(growth from seeds), ``walls`` (boundaries), ``polish`` (sunk skin, voids), ``accuracy``
(figures, acceptance) and ``run`` (the fill).  This module keeps the names of the README's API
(``fill.fill``, ``fill.load_fill``, ...) and those other modules, tests, benchmarks and
examples use.
"""

from .filling.accuracy import TARGETS, acceptance, accuracy
from .filling.candidates import DIRECTIONS, MIN_GAP
from .filling.grow import (ACTIVE_RANGE, GROWTH_QUIET, SWEEP_DECK, SWEEP_LOG, SWEEP_OUT, SWEEP_RELAX, SWEEP_STATE,
                           SWEEPS_LOG)
from .filling.plan import BYTES_PER_PARTICLE, PARALLEL_FROM, LayerPlan, estimate
from .filling.polish import POLISH_MARGIN, POLISH_ROOM
from .filling.run import MAX_PARTICLES, METHODS, Fill, fill, load_fill

__all__ = ["ACTIVE_RANGE", "BYTES_PER_PARTICLE", "DIRECTIONS", "GROWTH_QUIET", "MAX_PARTICLES", "METHODS",
           "MIN_GAP", "PARALLEL_FROM", "POLISH_MARGIN", "POLISH_ROOM", "SWEEPS_LOG", "SWEEP_DECK", "SWEEP_LOG",
           "SWEEP_OUT", "SWEEP_RELAX", "SWEEP_STATE", "TARGETS", "Fill", "LayerPlan", "acceptance", "accuracy",
           "estimate", "fill", "load_fill"]
