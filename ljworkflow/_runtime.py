"""Make the PyPI ``lammps`` wheel loadable without any user set-up.

The wheel's ``liblammps.so`` links ``libmpi.so.12`` from the ``mpich`` wheel, which lives
in ``<prefix>/lib`` -- not on the loader path.  Loading it once with ``RTLD_GLOBAL``
before ``import lammps`` satisfies the dependency in a plain shell, under pytest, in
subprocesses and under ``mpirun -np N python ...`` alike.  Executables (``lmp``,
``mpirun``) are taken from the same environment as the running interpreter.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import shutil
import sys
import time
from functools import lru_cache
from importlib.metadata import files
from pathlib import Path

from .errors import ExecutableMissing

_LIBMPI = "libmpi.so.12"


def _wheel_lib_dir() -> Path | None:
    """Where the mpich wheel put libmpi, from its file list (60 ms: read only when the
    interpreter's own lib directories do not hold it)."""
    try:
        for f in files("mpich") or []:
            if f.name == _LIBMPI:
                return Path(f.locate()).resolve().parent
    except Exception:  # noqa: BLE001 - metadata missing is not an error here
        pass
    return None


def _candidate_lib_dirs() -> list[Path]:
    """The directories that may hold libmpi: the wheel's, then the interpreter's."""
    wheel = _wheel_lib_dir()
    return ([wheel] if wheel is not None else []) + [Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"]


def _libmpi_candidates():
    """The interpreter's lib directories' libmpi, then (looked up only if needed) the wheel's."""
    yield Path(sys.prefix) / "lib" / _LIBMPI
    yield Path(sys.base_prefix) / "lib" / _LIBMPI
    wheel = _wheel_lib_dir()
    if wheel is not None:
        yield wheel / _LIBMPI


@lru_cache(maxsize=1)
def preload_mpi() -> Path | None:
    """Load ``libmpi.so.12`` globally; return its path (None if the system already has it).

    At the import of ``lammps`` once ljworkflow is imported (:func:`preload_mpi_for_lammps`), so
    ``lammps.lammps()`` works in a user's own script too.  The interpreter's lib directories are
    looked in before the wheel's file list (60 ms more).
    """
    for lib in _libmpi_candidates():
        if lib.exists():
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
            return lib
    try:
        ctypes.CDLL(_LIBMPI, mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        raise ExecutableMissing(
            f"{_LIBMPI} not found: the LAMMPS wheel needs the MPICH wheel. "
            'Fix: pip install "lammps[mpi]" mpi4py mpich'
        ) from exc
    return None


class _PreloadBeforeLammps:
    """A meta-path finder that finds nothing: it loads libmpi when ``lammps`` is first imported,
    then leaves the import to the real finders."""

    @staticmethod
    def find_spec(name, path=None, target=None):
        if name == "lammps":
            try:
                preload_mpi()
            except ExecutableMissing:  # ljworkflow's own LAMMPS calls raise it again, with the fix
                pass
        return None


def preload_mpi_for_lammps() -> None:
    """Make ``lammps.lammps()`` usable in a user's own script once ljworkflow is imported: libmpi
    is loaded at the import of ``lammps`` (now, if it is imported already).  Loading it costs
    ~50 ms, paid only by a process that uses LAMMPS."""
    if "lammps" in sys.modules:
        _PreloadBeforeLammps.find_spec("lammps")
    elif not any(isinstance(f, _PreloadBeforeLammps) for f in sys.meta_path):
        sys.meta_path.insert(0, _PreloadBeforeLammps())


def _env_bin() -> Path:
    return Path(sys.executable).parent


@lru_cache(maxsize=None)
def executable(name: str) -> Path:
    """Path of ``lmp`` or ``mpirun`` from this interpreter's environment (then PATH)."""
    p = _env_bin() / name
    if p.exists() and os.access(p, os.X_OK):
        return p
    found = shutil.which(name)
    if found:
        return Path(found)
    fix = {
        "lmp": 'pip install "lammps[mpi]" (it provides bin/lmp)',
        "mpirun": "pip install mpich (it provides bin/mpirun)",
        "sbatch": "install a SLURM client (Debian: apt-get install slurm-client) or run the deck with mpirun",
    }.get(name, f"install {name}")
    raise ExecutableMissing(f"executable {name!r} not found beside {sys.executable} nor on PATH. Fix: {fix}")


@lru_cache(maxsize=1)
def rank_executable() -> Path:
    """The LAMMPS binary itself, for ``mpirun``'s ranks.  The wheel's ``bin/lmp`` is a Python
    wrapper that runs it as a child (``subprocess.call``): a rank that mpirun stops (SIGINT or
    SIGTERM to the job) ends the wrapper and leaves the binary running, orphaned, on its core.
    The binary needs only the loader path of :func:`subprocess_env`."""
    spec = importlib.util.find_spec("lammps")
    if spec is not None and spec.origin:
        binary = Path(spec.origin).parent / "lmp"
        if binary.is_file() and os.access(binary, os.X_OK):
            return binary
    return executable("lmp")


#: What MPI launchers tell a process of its node's ranks: MPICH's Hydra, Open MPI.
_LOCAL_RANKS = ("MPI_LOCALNRANKS", "OMPI_COMM_WORLD_LOCAL_SIZE")


def cores() -> int:
    """The cores this process may use for threads of its own (numpy's chunks, KD-tree queries,
    libigl): those it may run on, shared among its node's ranks when an MPI launcher started it,
    so that ``mpirun -np 2 python`` on 2 cores runs one thread per rank, not two."""
    n = len(os.sched_getaffinity(0))
    for var in _LOCAL_RANKS:
        local = os.environ.get(var, "")
        if local.isdigit() and int(local) > 0:
            return max(1, n // int(local))
    return n


def subprocess_env() -> dict[str, str]:
    """Environment for child processes (``lmp``, ``mpirun``): the venv's lib on the loader path."""
    env = dict(os.environ)
    libdirs = [str(d) for d in _candidate_lib_dirs() if (d / _LIBMPI).exists()]
    if libdirs:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(libdirs + [env.get("LD_LIBRARY_PATH", "")]).rstrip(os.pathsep)
    env["PATH"] = os.pathsep.join([str(_env_bin()), env.get("PATH", "")])
    return env


#: MPICH's shared-memory segments, ``mpich_shm_<world id>_<node>`` (and its VCI slabs): the
#: ranks unlink them at MPI_Finalize, so a SIGKILLed run leaves them behind (50 files, 68 MB here).
MPICH_SEGMENTS = ("mpich_shm_*", "mpich_vci_*")
#: A segment younger than this (seconds, by its mtime) is kept: a run that starts has created it
#: but may not have mapped it yet.
SEGMENT_MIN_AGE = 60.0


def stale_mpich_segments(directory: str | os.PathLike = "/dev/shm", min_age: float = SEGMENT_MIN_AGE) -> list[Path]:
    """MPICH segments of dead runs: this user's, older than ``min_age``, mapped and held open by
    no process.

    MPICH names a segment by its world id, not by a process id, so only the processes themselves
    tell whether a run still uses it: every process's ``/proc/PID/maps`` and open files are
    looked at.  A segment is a 0600 file: only its owner's processes (and root's) can hold it.

    Parameters
    ----------
    directory : path-like
        Where the segments live.
    min_age : float
        Seconds since a segment's last change below which it is kept.

    Returns
    -------
    list of Path
        Sorted; empty where /proc is not there to tell (not Linux).
    """
    d = Path(directory)
    if not Path("/proc/self/maps").exists() or not d.is_dir():
        return []
    uid, now = os.getuid(), time.time()
    ours = set()
    for pattern in MPICH_SEGMENTS:
        for p in d.glob(pattern):
            try:
                st = p.lstat()
            except FileNotFoundError:  # removed meanwhile
                continue
            if st.st_uid == uid and now - st.st_mtime >= min_age:
                ours.add(str(p.absolute()))
    if not ours:
        return []
    return sorted(Path(p) for p in ours - _files_in_use(ours))


def _files_in_use(paths: set[str]) -> set[str]:
    """Which of ``paths`` some process maps or holds open.  A process that cannot be looked at
    (another user's; one the kernel hides, as a container's init here) is taken to hold none:
    a rank is a process of the user who started the run, and those are readable."""
    used = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            for line in (proc / "maps").read_text().splitlines():
                parts = line.split(None, 5)
                if len(parts) == 6 and parts[5] in paths:
                    used.add(parts[5])
            for fd in (proc / "fd").iterdir():
                target = os.readlink(fd)
                if target in paths:
                    used.add(target)
        except (FileNotFoundError, ProcessLookupError, PermissionError):  # ended meanwhile, or not ours
            continue
    return used


def clean_mpich_segments(directory: str | os.PathLike = "/dev/shm", min_age: float = SEGMENT_MIN_AGE) -> list[Path]:
    """Remove :func:`stale_mpich_segments`: a full /dev/shm makes the next MPI start die with a
    SIGBUS before main.

    Parameters
    ----------
    directory : path-like
    min_age : float
        As for :func:`stale_mpich_segments`.

    Returns
    -------
    list of Path
        The segments removed.
    """
    removed = []
    for p in stale_mpich_segments(directory, min_age):
        try:
            p.unlink()
        except FileNotFoundError:  # another cleaner was first
            continue
        except PermissionError:
            continue
        removed.append(p)
    return removed


@lru_cache(maxsize=1)
def clean_mpich_segments_once() -> tuple[Path, ...]:
    """:func:`clean_mpich_segments` once per process: a fill's sweeps start mpirun every round,
    and the /proc scan (~0.1 s) need not run before each of them."""
    return tuple(clean_mpich_segments())
