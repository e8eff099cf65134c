"""Build the ``nm/ljw`` pair-style plugin (``pair_nm_ljw.cpp``) on first use, cached.

The PyPI ``lammps`` wheel has the PLUGIN package and ships its developer headers
(``lammps/include/lammps``); MPICH's ``mpi.h`` comes with the ``mpich`` wheel.  The shared
object is compiled once with the machine's C++ compiler (``$CXX``, else ``c++``, ``g++``,
``clang++``) into a user cache directory (``$LJW_CACHE_DIR``, else ``$XDG_CACHE_HOME/ljworkflow``,
else ``~/.cache/ljworkflow``), under a key hashing the source, the compiler command and
version and the LAMMPS version: a new LAMMPS or a new source builds anew, never loads a stale
plugin.  The build writes a temporary file beside the target and renames it (atomic: a
concurrent build or a reader sees no half-written library).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, files, version
from pathlib import Path

from ..errors import ExecutableMissing

SOURCE = Path(__file__).with_name("pair_nm_ljw.cpp")
STYLE = "nm/ljw"
LIBRARY = "nm_ljw.so"
#: gnu++17: GCC then contracts a*b+c into FMA (in the FMA clone of the pair loop).  -O3 without
#: -march: the library is copied into run directories that may run on other CPUs; no -ffast-math:
#: the function must stay nm/cut's to round-off.
CXXFLAGS = ("-std=gnu++17", "-O3", "-fPIC", "-shared", "-DLAMMPS_SMALLBIG")


class PluginUnavailable(ExecutableMissing):
    """No C++ compiler, headers, or the build failed: the caller falls back to a table."""


def _lammps_dir() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("lammps")
    if spec is None or not spec.origin:
        raise PluginUnavailable("the lammps Python package is not installed. Fix: pip install \"lammps[mpi]\"")
    return Path(spec.origin).parent


def _mpi_include() -> Path:
    try:
        for f in files("mpich") or []:
            if f.name == "mpi.h":
                return Path(f.locate()).resolve().parent
    except PackageNotFoundError:
        pass
    for d in (Path(sys.prefix) / "include", Path("/usr/include/mpich"), Path("/usr/include")):
        if (d / "mpi.h").exists():
            return d
    raise PluginUnavailable("mpi.h not found (the plugin needs MPICH's headers). Fix: pip install mpich")


def compiler() -> str | None:
    """The C++ compiler to use, or None when the machine has none."""
    for name in ([os.environ["CXX"]] if os.environ.get("CXX") else []) + ["c++", "g++", "clang++"]:
        found = shutil.which(name)
        if found:
            return found
    return None


def cache_dir() -> Path:
    if os.environ.get("LJW_CACHE_DIR"):
        return Path(os.environ["LJW_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ljworkflow"


def _command(cxx: str, out: Path) -> list[str]:
    lam = _lammps_dir()
    return [cxx, *CXXFLAGS, f"-I{lam / 'include' / 'lammps'}", f"-I{_mpi_include()}", str(SOURCE), "-o", str(out),
            f"-L{lam}", f"-Wl,-rpath,{lam}", "-llammps"]


def _key(cxx: str) -> str:
    try:
        lv = version("lammps")
    except PackageNotFoundError:
        lv = "unknown"
    cv = subprocess.run([cxx, "--version"], capture_output=True, text=True).stdout
    h = hashlib.sha256()
    for part in (SOURCE.read_bytes(), " ".join(_command(cxx, Path("x"))).encode(), cv.encode(), lv.encode()):
        h.update(part)
        h.update(b"\0")
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def plugin_library() -> Path:
    """Path of the built ``nm_ljw.so`` (built now if the cache lacks it).

    Raises
    ------
    PluginUnavailable
        No C++ compiler, no headers, or a compile error (its message names the fix).
    """
    cxx = compiler()
    if cxx is None:
        raise PluginUnavailable("no C++ compiler found (tried $CXX, c++, g++, clang++) to build the nm/ljw plugin. "
                                "Fix: install one (Debian: apt-get install g++) or set CXX")
    target = cache_dir() / f"nm_ljw-{_key(cxx)}" / LIBRARY
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".nm_ljw.", suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        res = subprocess.run(_command(cxx, Path(tmp)), capture_output=True, text=True)
        if res.returncode != 0:
            raise PluginUnavailable(f"building the nm/ljw plugin failed ({cxx}):\n{res.stderr[-3000:]}\n"
                                    "Fix: check the compiler and the lammps/mpich wheels' headers, or use a table")
        os.chmod(tmp, 0o755)
        os.replace(tmp, target)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return target


def install(directory) -> str:
    """Copy the plugin into ``directory`` (a run directory: decks stay standalone); its file name."""
    src = plugin_library()
    dest = Path(directory) / LIBRARY
    if not dest.exists() or dest.read_bytes() != src.read_bytes():
        tmp = dest.with_name(f".{LIBRARY}.tmp{os.getpid()}")
        shutil.copyfile(src, tmp)
        os.replace(tmp, dest)
    return LIBRARY
