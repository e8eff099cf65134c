"""One exception hierarchy for the whole workflow.

Every message names the problem (field, value, allowed range) and the fix.  LAMMPS
failures carry the LAMMPS message and the log path.
"""

from __future__ import annotations


class LjwError(Exception):
    """Base of every ljworkflow error."""


class InvalidInput(LjwError, ValueError):
    """A user value outside its allowed range, a malformed file or identifier."""

    def __init__(self, field: str, value: object, allowed: str):
        self.field, self.value, self.allowed = field, value, allowed
        super().__init__(f"invalid {field} = {value!r}: {allowed}")


class InfeasibleTargets(LjwError, ValueError):
    """No potential reaches the requested macroscopic targets; says which target to move."""


class MeshDefect(LjwError, ValueError):
    """An input surface that cannot be repaired (open, self-intersecting, empty, unreadable)."""


class UnderResolved(LjwError):
    """A region of the shape thinner than the particles can resolve."""


class ExecutableMissing(LjwError, FileNotFoundError):
    """lmp, mpirun, sbatch or a shared library is missing; says what to install."""


class RunDirectoryError(LjwError):
    """A run directory that cannot be used (complete and not overwritable, read-only, ...)."""


class LammpsError(LjwError, RuntimeError):
    """LAMMPS stopped with an error."""

    def __init__(self, message: str, log_path: str | None = None, fix: str | None = None):
        self.lammps_message, self.log_path, self.fix = message, log_path, fix
        text = f"LAMMPS: {message}"
        if log_path:
            text += f" (log: {log_path})"
        if fix:
            text += f". Fix: {fix}"
        super().__init__(text)


class LammpsSyntaxError(LammpsError):
    """Unknown or malformed command in a deck."""


class UnknownStyle(LammpsError):
    """A style (pair, fix, ...) that this LAMMPS build does not have."""


class LammpsMissingFile(LammpsError):
    """A file read by the deck does not exist."""


class LostAtoms(LammpsError):
    """Atoms left the box or were lost between processors."""


class UnstableSimulation(LammpsError):
    """Non-finite energy, exploding speeds or forces: the time step is too large or the system blew up."""

    def __init__(self, message: str, log_path: str | None = None, fix: str | None = None,
                 step: int | None = None, suggested_dt: float | None = None):
        self.step, self.suggested_dt = step, suggested_dt
        super().__init__(message, log_path, fix)


class NonFiniteEnergy(UnstableSimulation):
    """The potential or kinetic energy became NaN or infinite."""


class NonFinitePoints(LjwError, ValueError):
    """A non-finite coordinate reached a neighbour search or a data file: a bug of the geometry
    steps (every one of them is guarded), never of the input, which is checked on reading."""


class MeasurementFailed(LjwError):
    """A scene's run is complete but the figure it is for cannot be read from it (says why)."""


class RunInterrupted(LjwError):
    """The run was interrupted (signal, wall time); it can be resumed from its restart files."""


class SchedulerError(LjwError):
    """sbatch missing, a job rejected or lost by the scheduler."""


class SbatchMissing(SchedulerError, ExecutableMissing):
    """sbatch (or another SLURM client tool) is not installed; says what to install."""
