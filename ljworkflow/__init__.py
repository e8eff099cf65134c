"""ljworkflow: physically based particle models of real objects, simulated with LAMMPS.

Stages follow Amrani, Beuve, Jaillet & Shariat, "Physically based modelling with particle
systems": potentials -> targets -> tables -> geometry -> filling -> scene -> skin -> surface
-> render (``shapes``, ``fill`` and ``scenes`` are the API's names of geometry, filling and
scene).  Plain frozen dataclasses travel between stages; particle models say whether they hold
SI or reduced values (:mod:`ljworkflow.particles`); LAMMPS sits behind :mod:`ljworkflow.engine`.
"""

from importlib.metadata import PackageNotFoundError, version

from . import _runtime

# `import ljworkflow, lammps; lammps.lammps()` works: libmpi loads (50 ms) when lammps is imported
_runtime.preload_mpi_for_lammps()

try:
    __version__ = version("ljworkflow")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+source"
