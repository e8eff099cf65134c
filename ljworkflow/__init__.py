"""ljworkflow: physically based particle models of real objects, simulated with LAMMPS.

Stages follow Amrani, Beuve, Jaillet & Shariat, "Physically based modelling with particle
systems": potentials -> targets -> tables -> shapes -> fill -> scenes -> skin -> surface
-> render.  Plain frozen dataclasses travel between stages; LAMMPS sits behind
:mod:`ljworkflow.engine`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ljworkflow")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+source"
