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


@lru_cache(maxsize=1)
def preload_mpi() -> Path | None:
    """Load ``libmpi.so.12`` globally; return its path (None if the system already has it).

    Run by ``import ljworkflow`` (about 1 ms: the interpreter's lib directories are looked in
    before the wheel's file list), so ``lammps.lammps()`` works in a user's own script too.
    """
    for d in (Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib", None):
        lib = (d if d is not None else _wheel_lib_dir() or Path(sys.prefix)) / _LIBMPI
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
