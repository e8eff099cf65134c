"""LAMMPS behind one interface: deck rendering, in-process runs, ``mpirun lmp`` runs.

Decks
    Every deck is rendered from a template in ``templates/``.  The renderer refuses any
    raw string: values reach a deck only through the filters ``num`` (round-trip float),
    ``int``, ``ident`` (validated LAMMPS identifier), ``word`` (validated keyword) and
    ``path`` (a plain file name beside the deck, quoted), so no input can add a command
    (LAMMPS has ``shell``).

Two ways to run the same deck
    :class:`Simulation` drives the ``lammps`` Python module in this process (numpy access
    to ids, types, positions, velocities between run segments); :func:`run_mpirun` runs
    ``mpirun -np N lmp -in in.lmp`` in the run directory.  Both turn LAMMPS errors into
    :mod:`ljworkflow.errors` exceptions carrying the message and the log path.
"""

from __future__ import annotations

import ctypes
import math
import numbers
import os
import re
import signal
import subprocess
import threading
import time
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

import jinja2
import numpy as np
from markupsafe import Markup

from . import _runtime
from .errors import (InvalidInput, LammpsError, LammpsMissingFile, LammpsSyntaxError, LostAtoms,
                     NonFiniteEnergy, RunInterrupted, UnknownStyle, UnstableSimulation)
from .particles import ParticleModel, write_data
from .rundir import log_error, log_warnings
from .units import fmt

# --------------------------------------------------------------------------------------
# deck rendering

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
_WORD = re.compile(r"^[A-Za-z0-9_/.+-]{1,64}$")


class DeckText(Markup):
    """Text that a filter has validated; the only strings allowed into a deck.

    A ``Markup`` subclass so Jinja passes it (and macro output, also ``Markup`` with
    autoescape on) through untouched, while :func:`_finalize` refuses any raw ``str``.
    """


def ident(value) -> DeckText:
    """A LAMMPS identifier (group, fix, region, variable ID): letters, digits, underscore."""
    s = str(value)
    if not _IDENT.match(s):
        raise InvalidInput("identifier", s, "use letters, digits and '_' only, starting with a letter "
                           "(at most 64 characters); nothing else can enter a LAMMPS deck")
    return DeckText(s)


def word(value) -> DeckText:
    """A style or keyword (``table``, ``lj/cut``, ``linear``): letters, digits and ``_/.+-``."""
    s = str(value)
    if not _WORD.match(s):
        raise InvalidInput("keyword", s, "a LAMMPS style or keyword of letters, digits and _/.+-")
    return DeckText(s)


def path(value) -> DeckText:
    """A file beside the deck, quoted so spaces, quotes, ``$`` and ``#`` are literal."""
    s = os.fspath(value)
    if "/" in s or s in ("", ".", "..") or any(c in s for c in "\n\r\0"):
        raise InvalidInput("file name", s, "decks read only files beside them: give a plain file name "
                           "without '/' or line breaks")
    for q in ('"', "'", '"""'):
        if q not in s:
            return DeckText(f"{q}{s}{q}")
    raise InvalidInput("file name", s, "contains every LAMMPS quote form; rename the file")


def comment(value) -> DeckText:
    """Text for a ``#`` comment: one line, not ending in LAMMPS's continuation ``&``."""
    s = str(value)
    if any(c in s for c in "\n\r\0") or s.rstrip().endswith("&"):
        raise InvalidInput("comment", s, "one line of text, not ending in '&'")
    return DeckText(s if s.startswith("#") else f"# {s}")


def num(value) -> DeckText:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidInput("deck number", value, "must be a real number")
    return DeckText(fmt(float(value)))


def integer(value) -> DeckText:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, numbers.Real) and float(value).is_integer():
            value = int(value)
        else:
            raise InvalidInput("deck integer", value, "must be an integer")
    return DeckText(str(int(value)))


def _finalize(value):
    if isinstance(value, Markup):
        return value
    if isinstance(value, bool) or value is None:
        raise InvalidInput("deck value", value, "booleans and None must be handled in the template")
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return fmt(float(value))
    raise InvalidInput("deck value", value, "strings reach a deck only through |ident, |word or |path")


def templates_dir() -> Path:
    """``templates/``: shipped inside the wheel as ``ljworkflow/templates``, or the source tree's."""
    here = Path(__file__).resolve().parent
    for cand in (here / "templates", here.parent / "templates"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("ljworkflow templates not found; reinstall the package")


def template_environment(finalize, autoescape: bool = True, **filters):
    """A Jinja2 environment over ``templates/`` whose ``finalize`` decides what may enter the text.

    Decks use :func:`_finalize` with the LAMMPS filters; ``submit.sh`` (ljworkflow.cluster)
    uses its own finalize with shell quoting.
    """
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(templates_dir())), undefined=jinja2.StrictUndefined,
                             finalize=finalize, keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True,
                             autoescape=autoescape)
    env.filters.update(filters)
    return env


@lru_cache(maxsize=1)
def _jinja():
    return template_environment(_finalize, num=num, int=integer, ident=ident, word=word, path=path, comment=comment)


def render(template: str, **context) -> str:
    """Render ``templates/<template>`` with ``context``; every value is formatted by code."""
    text = _jinja().get_template(template).render(**context)
    for line in text.splitlines():
        if line.strip().split(" ", 1)[0] == "shell":
            raise InvalidInput("deck", template, "a rendered deck may not contain the shell command")
    return text


# --------------------------------------------------------------------------------------
# errors

_PATTERNS: list[tuple[type[LammpsError], re.Pattern, str | None]] = [
    (UnknownStyle, re.compile(r"Unrecognized (pair|fix|compute|atom|bond|region|dump|min|integrate) style", re.I),
     "check `ljw info` for the styles this LAMMPS build has"),
    (LammpsMissingFile, re.compile(r"Cannot open|No such file|could not open|cannot be opened", re.I),
     "decks read files beside them: check the run directory holds every file the deck names"),
    (LostAtoms, re.compile(r"Lost atoms|Out of range atoms|Too many atoms", re.I),
     "atoms flew out: reduce the time step or check the initial overlaps and the box"),
    (UnstableSimulation, re.compile(r"table inner cutoff", re.I),
     "two particles were pushed inside the table's inner limit: reduce the time step or the impact speed "
     "(tables.INNER_BARRIER sets the limit)"),
    (UnstableSimulation, re.compile(r"Non-numeric|nan|inf\b|unstable", re.I), "reduce the time step"),
    (LammpsSyntaxError, re.compile(r"Unknown command|Illegal|Unrecognized|Expected|Invalid|Incorrect", re.I),
     "the deck has a command LAMMPS does not accept; see the log line above the error"),
]


def lammps_error(message: str, log_path: str | os.PathLike | None = None) -> LammpsError:
    """The :mod:`ljworkflow.errors` exception for a LAMMPS error message."""
    msg = message.strip().removeprefix("ERROR:").strip()
    for cls, pat, fix in _PATTERNS:
        if pat.search(msg):
            return cls(msg, str(log_path) if log_path else None, fix)
    return LammpsError(msg, str(log_path) if log_path else None)


# --------------------------------------------------------------------------------------
# in-process


def new_lammps(log: str | os.PathLike | None = None, screen: bool = False, comm=None):
    """A ``lammps.lammps`` instance, libmpi preloaded; logs to ``log`` (None: no log)."""
    _runtime.preload_mpi()
    import lammps  # its liblammps links libmpi: only after preload_mpi

    args = ["-nocite", "-log", str(log) if log else "none"]
    if not screen:
        args += ["-screen", "none"]
    return lammps.lammps(cmdargs=args, comm=comm)


class Simulation:
    """One LAMMPS instance in this process, run in a directory.

    The working directory is switched to ``directory`` while commands run, so decks name
    their files plainly, exactly as under ``mpirun lmp -in in.lmp``.

        sim = Simulation(rundir)            # log.lammps in rundir
        sim.file("in.lmp")                  # or sim.commands(text)
        x = sim.gather("x")                 # (n, 3) by atom id, every rank
        sim.run(1000)                       # checks energy is finite afterwards
        sim.close()
    """

    def __init__(self, directory: str | os.PathLike, log: str = "log.lammps", screen: bool = False, comm=None):
        self.directory = Path(directory).absolute()
        self.log_path = self.directory / log if log else None
        self.comm = comm
        self._in_call, self._watcher = False, None
        self._cwd = os.getcwd()
        os.chdir(self.directory)
        try:
            self.lmp = new_lammps(self.log_path, screen=screen, comm=comm)
        finally:
            os.chdir(self._cwd)

    # context manager
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if getattr(self, "_watcher", None) is not None:
            os.write(self._wake[1], bytes([self._STOP_WATCHER]))
            self._watcher.join()
            for fd in self._wake:
                os.close(fd)
            self._watcher = None
        if getattr(self, "lmp", None) is not None:
            self.lmp.close()
            self.lmp = None

    def _call(self, fn, *args):
        os.chdir(self.directory)
        try:
            with self._interruptible():
                return fn(*args)
        except Exception as exc:  # the lammps module raises plain Exception with the message
            if isinstance(exc, (LammpsError, RunInterrupted)):
                raise
            raise lammps_error(str(exc), self.log_path) from None
        finally:
            os.chdir(self._cwd)

    _STOP_WATCHER = 255  # not a signal number: tells the watcher thread to end

    def _start_watcher(self):
        """One wake-up pipe and one watcher thread per instance (a thread per call cost 0.7 ms)."""
        r, w = os.pipe()
        os.set_blocking(w, False)

        def watch():
            while True:
                got = set(os.read(r, 64))  # blocks without polling; ctypes and os.read free the GIL
                if self._STOP_WATCHER in got:
                    return
                if got & {signal.SIGINT, signal.SIGTERM} and self._in_call:
                    self.lmp.force_timeout()

        self._wake = (r, w)
        self._watcher = threading.Thread(target=watch, daemon=True)
        self._watcher.start()

    @contextmanager
    def _interruptible(self):
        """Let SIGINT/SIGTERM stop a run that is inside LAMMPS's C code.

        Python handlers only run when the C call returns, but the signal is also written
        to a wake-up pipe at once; the watcher thread reads it and calls LAMMPS's
        ``force_timeout`` (ctypes releases the GIL), so the run ends at its next timeout
        check (every 10 steps) and :class:`RunInterrupted` is raised here.
        """
        if threading.current_thread() is not threading.main_thread() or self._in_call:
            yield
            return
        if self._watcher is None:
            self._start_watcher()
        hit: list[int] = []
        old_handlers = {s: signal.signal(s, lambda sig, _f: hit.append(sig)) for s in (signal.SIGINT, signal.SIGTERM)}
        old_fd = signal.set_wakeup_fd(self._wake[1], warn_on_full_buffer=False)
        self._in_call = True
        try:
            yield
        finally:
            self._in_call = False
            signal.set_wakeup_fd(old_fd)
            for s, h in old_handlers.items():
                signal.signal(s, h)
        if hit:
            self.lmp.command("timer timeout off")  # later runs of this instance work again
            raise RunInterrupted(f"signal {signal.Signals(hit[0]).name} at step {self.step}")  # the caller says what to do

    def command(self, line: str):
        self._call(self.lmp.command, line)

    def commands(self, text: str):
        self._call(self.lmp.commands_string, text)

    def file(self, name: str | os.PathLike):
        if not (self.directory / name).exists():
            raise LammpsMissingFile(f"deck {name} not found in {self.directory}", str(self.log_path))
        self._call(self.lmp.file, str(name))
        self.check_finite()

    def run(self, steps: int, pre: bool = True):
        self.command(f"run {int(steps)}" + ("" if pre else " pre no post no"))
        self.check_finite()

    # state ------------------------------------------------------------------------------
    @property
    def natoms(self) -> int:
        return int(self.lmp.get_natoms())

    @property
    def step(self) -> int:
        return int(self.lmp.get_thermo("step"))

    def thermo(self, keyword: str) -> float:
        """Current value of a thermo keyword (``pe``, ``ke``, ``press``, ...), reduced units."""
        return float(self._call(self.lmp.get_thermo, keyword))

    def check_finite(self):
        if self.natoms == 0:
            return
        pe, ke = self.thermo("pe"), self.thermo("ke")
        if not (math.isfinite(pe) and math.isfinite(ke)):
            raise NonFiniteEnergy(f"non-finite energy at step {self.step} (pe={pe}, ke={ke})",
                                  str(self.log_path), "reduce the time step", step=self.step)

    def gather(self, name: str) -> np.ndarray:
        """Per-atom property for all atoms on every rank, sorted by atom id.

        ``x``, ``v``, ``f`` -> (n, 3) float; ``type``, ``id`` -> (n,) int; ``radius``,
        ``mass`` (per-atom, atom_style sphere) -> (n,) float.  Atom ids need not be
        consecutive (atoms deleted or added between segments): the values are gathered in
        rank order with their ids and sorted.  Consecutive ids (1..n, as in a growing fill)
        come in id order from LAMMPS's own map instead: 2.6 ms for 230k positions, 17 ms
        through the ids' sort.
        """
        shapes = {"x": (1, 3), "v": (1, 3), "f": (1, 3), "type": (0, 1), "id": (0, 1), "radius": (1, 1),
                  "rmass": (1, 1), "image": (0, 1)}
        if name == "mass":
            name = "rmass"
        if name not in shapes:
            raise InvalidInput("per-atom property", name, f"one of {sorted(shapes)}")
        kind, count = shapes[name]
        n = self.natoms
        if n == 0:
            return np.zeros((0, 3) if count == 3 else 0, dtype=float if kind else np.int64)

        def values(gather, prop, k, c):
            data = self._call(gather, prop, k, c)
            return np.array(np.ctypeslib.as_array(data)[: n * c], dtype=float if k else np.int64)

        if self.lmp.extract_global("map_tag_max") == n:  # the largest id is the count: 1..n (LAMMPS checks)
            arr = values(self.lmp.gather_atoms, name, kind, count).reshape(n, count)
        else:
            order = np.argsort(values(self.lmp.gather_atoms_concat, "id", 0, 1), kind="stable")
            arr = values(self.lmp.gather_atoms_concat, name, kind, count).reshape(n, count)[order]
        return arr if count == 3 else arr[:, 0]

    def set_flags(self, name: str, ids: np.ndarray, values: np.ndarray):
        """Set the custom per-atom integer ``i_<name>`` (``fix property/atom i_<name>``) of the atoms ``ids``.

        Decks turn such flags into groups (``group G variable``), so Python can choose which
        atoms move between run segments without a command line listing thousands of ids.
        """
        self._scatter(f"i_{ident(name)}", ids, values, np.int32, 1, "flags", "one value per atom id")

    def set_positions(self, ids: np.ndarray, positions: np.ndarray):
        """Move the atoms ``ids`` to ``positions`` (n, 3), reduced units (e.g. relaxed by another run)."""
        self._scatter("x", ids, positions, np.float64, 3, "positions", "one (x, y, z) per atom id")

    def _scatter(self, prop, ids, values, dtype, count, what, expect):
        """``lammps_scatter_atoms_subset``: ``count`` values per atom of ``ids``."""
        ids = np.ascontiguousarray(ids, dtype=np.int32)
        values = np.ascontiguousarray(values, dtype=dtype).reshape(-1)
        if len(values) != count * len(ids):
            raise InvalidInput(what, f"{len(values) // count} values for {len(ids)} atoms", expect)
        if len(ids) == 0:
            return
        c_type = ctypes.c_int if dtype is np.int32 else ctypes.c_double
        self._call(self.lmp.scatter_atoms_subset, prop, int(dtype is np.float64), count, len(ids),
                   ids.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), values.ctypes.data_as(ctypes.POINTER(c_type)))

    def create_atoms(self, types: np.ndarray, positions: np.ndarray, radii: np.ndarray, masses: np.ndarray,
                     velocities: np.ndarray | None = None, group: str | None = None) -> int:
        """Add atoms in one batch (reduced units); returns how many LAMMPS kept.

        types : (n,) int;  positions : (n, 3) float;  radii, masses : (n,) float;
        velocities : (n, 3) float or None.  Goes through ``read_data ... add append``
        of a scratch file: MPI-safe, keeps per-atom radius and mass exact, and avoids
        ``lammps_create_atoms``, which crashed in ``Atom::map_set`` in this build after
        an ``mpirun`` child process had run.
        """
        n = len(types)
        if n == 0:
            return 0
        before = self.natoms
        box = self.box()
        model = ParticleModel(positions=positions, radii=radii, types=types, masses=masses,
                              ids=np.arange(1, n + 1), velocities=velocities, box=box, dimension=self.dimension,
                              units="lj")
        scratch = self.directory / ".ljw_add.data"
        # under `mpirun python`, every rank runs this: one writes, all read
        comm = self._comm()
        if comm.Get_rank() == 0:
            write_data(model, scratch, ntypes=self.ntypes, scratch=True)
        comm.Barrier()
        try:
            extra = f" group {ident(group)}" if group else ""
            self.command(f"read_data {path(scratch.name)} add append{extra}")
        finally:
            comm.Barrier()
            if comm.Get_rank() == 0:
                scratch.unlink(missing_ok=True)
        return self.natoms - before

    def _comm(self):
        from mpi4py import MPI  # importing it initialises MPI: only where a communicator is needed

        return self.comm if self.comm is not None else MPI.COMM_WORLD

    @property
    def dimension(self) -> int:
        return int(self.lmp.extract_setting("dimension"))

    @property
    def ntypes(self) -> int:
        return int(self.lmp.extract_setting("ntypes"))

    def box(self) -> np.ndarray:
        """(2, 3) float: lower and upper corner of the simulation box."""
        lo, hi, *_ = self.lmp.extract_box()
        return np.array([lo, hi], dtype=float)

    def warnings(self) -> list[str]:
        if self.log_path and self.log_path.exists():
            self.lmp.flush_buffers()
            return log_warnings(self.log_path.read_text(errors="replace"))
        return []


# --------------------------------------------------------------------------------------
# out of process


def mpirun_command(ranks: int, deck: str = "in.lmp", log: str = "log.lammps") -> list[str]:
    """``mpirun -np N lmp -in in.lmp -log log.lammps`` with this environment's executables (the
    LAMMPS binary itself: :func:`_runtime.rank_executable`)."""
    if int(ranks) < 1:
        raise InvalidInput("ranks", ranks, "number of MPI ranks must be >= 1")
    return [str(_runtime.executable("mpirun")), "-np", str(int(ranks)), str(_runtime.rank_executable()),
            "-nocite", "-in", deck, "-log", log]


def run_mpirun(directory: str | os.PathLike, ranks: int = 1, deck: str = "in.lmp", log: str = "log.lammps",
               timeout: float | None = None) -> dict:
    """Run a deck with ``mpirun`` in its directory; return ``{wall_time, warnings, returncode}``.

    More ranks than cores works (MPICH's hydra oversubscribes), only slower.  SIGINT or
    SIGTERM to this process stops the ranks and raises :class:`RunInterrupted`; a LAMMPS
    error raises the matching :mod:`ljworkflow.errors` exception.
    """
    directory = Path(directory).absolute()
    if not (directory / deck).exists():
        raise LammpsMissingFile(f"deck {deck} not found in {directory}", None, "prepare the run directory first")
    cmd = mpirun_command(ranks, deck, log)
    _runtime.clean_mpich_segments_once()  # /dev/shm segments that SIGKILLed runs left behind
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=directory, env=_runtime.subprocess_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except BaseException as exc:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        if isinstance(exc, (KeyboardInterrupt, subprocess.TimeoutExpired)):
            raise RunInterrupted(f"mpirun in {directory} stopped ({type(exc).__name__}); "
                                 "resume from its restart files") from None
        raise
    wall = time.perf_counter() - t0
    log_path = directory / log
    text = log_path.read_text(errors="replace") if log_path.exists() else ""
    err = log_error(text) or log_error(out or "")
    if err or proc.returncode != 0:
        raise lammps_error(err or f"mpirun exited with code {proc.returncode}: {(out or '')[-2000:]}", log_path)
    return {"wall_time": wall, "warnings": log_warnings(text), "returncode": proc.returncode, "command": cmd}


def run_deck(rundir, deck: str = "in.lmp", ranks: int = 1, inprocess: bool | None = None, kind: str = "deck",
             inputs: dict | None = None) -> dict:
    """Run a prepared deck in its run directory with status bookkeeping; return the record.

    ``inprocess`` (default: ``ranks == 1``) runs it through :class:`Simulation` in this
    process, otherwise ``mpirun -np N lmp``.  The manifest goes ``running`` ->
    ``complete`` / ``failed`` (with the LAMMPS message and log) / ``interrupted``; LAMMPS
    warnings are kept in it.
    """
    inprocess = (ranks == 1) if inprocess is None else inprocess
    if inprocess and ranks != 1:
        raise InvalidInput("ranks", ranks, "an in-process run uses 1 rank; use inprocess=False for mpirun")
    with rundir.job(kind, inputs or {"deck": deck}, mode="inprocess" if inprocess else "mpirun", np=ranks) as record:
        if inprocess:
            t0 = time.perf_counter()
            try:
                with Simulation(rundir.path) as sim:
                    sim.file(deck)
                    record.update(natoms=sim.natoms, step=sim.step, pe=sim.thermo("pe"), ke=sim.thermo("ke"))
                    record["warnings"] = sim.warnings()
            finally:
                record["lammps_wall_time"] = time.perf_counter() - t0
        else:
            out = run_mpirun(rundir.path, ranks, deck)
            record.update(lammps_wall_time=out["wall_time"], warnings=out["warnings"], command=out["command"])
    return rundir.manifest
