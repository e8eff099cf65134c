"""Run directories: the single source of truth of a job.

``runs/<name>/`` holds the standalone ``in.lmp``, every file it reads, ``log.lammps``,
dumps, restarts and ``manifest.json``.  The manifest is written atomically (temporary file
in the same folder, fsync, rename); only a finished job says ``complete``.  A job run
outside Python leaves its log and restarts; :func:`read_status` reads the status back from
them, so post-processing never depends on how the deck was run.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import platform
import re
import socket
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from .errors import LjwError, RunDirectoryError, RunInterrupted

MANIFEST = "manifest.json"
#: Space kept free for the manifest while a job runs: a full disk (a dump filling it) must still
#: let the job say how it ended.  Freed to write that status, removed when the job ends.
RESERVE, RESERVE_BYTES = ".ljw_reserve", 1 << 18
_FULL = (errno.ENOSPC, errno.EDQUOT)
STATUSES = ("prepared", "running", "complete", "failed", "interrupted")
_ERROR_LINE = re.compile(r"^ERROR(?: on proc \d+)?: (.*)$", re.M)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` so a reader sees the old file or the new one, never half."""
    return atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` so a reader sees the old file or the new one, never half."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise RunDirectoryError(f"cannot write in {path.parent}: {exc.strerror}. "
                                "Fix: choose a writable output directory (--out)") from exc
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual permissions
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_json(path: str | os.PathLike, obj) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "to_dict"):
        return o.to_dict()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def software_versions() -> dict:
    out = {"python": platform.python_version()}
    for dist in ("ljworkflow", "lammps", "mpich", "mpi4py", "numpy", "scipy", "trimesh", "MDAnalysis",
                 "scikit-image", "matplotlib"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            pass
    return out


@dataclass(frozen=True)
class RunDirectory:
    """A job's folder.  Create with :meth:`create`; every write goes through it."""

    path: Path

    @classmethod
    def create(cls, path: str | os.PathLike, overwrite: bool = False) -> "RunDirectory":
        """Make (or reuse) ``path``; refuse a ``complete`` one unless ``overwrite``."""
        path = Path(path).absolute()
        existing = read_manifest(path) if (path / MANIFEST).exists() else None
        if existing and existing.get("status") == "complete" and not overwrite:
            raise RunDirectoryError(f"{path} already holds a complete job ({existing.get('kind')}). "
                                    "Fix: choose another --out or pass --overwrite")
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunDirectoryError(f"cannot create run directory {path}: {exc.strerror}. "
                                    "Fix: choose a writable location for --out") from exc
        if not os.access(path, os.W_OK):
            raise RunDirectoryError(f"run directory {path} is read-only. Fix: choose a writable location for --out")
        if overwrite and existing:
            for p in path.iterdir():
                if p.is_file() and not p.name.startswith("."):
                    p.unlink()
        return cls(path)

    def file(self, name: str) -> Path:
        """Path of a file beside the deck (plain names only: decks read only their own folder)."""
        if "/" in name or name in ("", ".", "..") or "\n" in name:
            raise RunDirectoryError(f"{name!r} is not a plain file name inside the run directory")
        return self.path / name

    # -- manifest -------------------------------------------------------------------------
    @property
    def manifest(self) -> dict:
        return read_manifest(self.path) if (self.path / MANIFEST).exists() else {}

    def update(self, removed=(), /, **fields) -> dict:
        """Merge ``fields`` into the manifest (nested dicts merged one level), remove the keys in
        ``removed`` (positional only: a field may be named anything, a demo's ``drop`` too), and
        write it atomically."""
        m = self.manifest
        for k in removed:
            m.pop(k, None)
        for k, v in fields.items():
            if isinstance(v, dict) and isinstance(m.get(k), dict):
                m[k] = {**m[k], **v}
            else:
                m[k] = v
        m["updated"] = now()
        try:
            atomic_write_json(self.path / MANIFEST, m)
        except OSError as exc:
            reserve = self.path / RESERVE
            if exc.errno not in _FULL or not reserve.exists():
                raise RunDirectoryError(f"cannot write {self.path / MANIFEST}: {exc.strerror}. Fix: free space on "
                                        "the disk holding the run directory (or choose another --out)") from exc
            reserve.unlink()  # the status of a job on a full disk still gets written
            atomic_write_json(self.path / MANIFEST, m)
        return m

    def set_status(self, status: str, **fields) -> dict:
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}")
        extra = {"pid": os.getpid(), "host": socket.gethostname()} if status == "running" else {}
        removed = ()
        if status in ("running", "complete") and "error" not in fields:
            # a resumed job that ends well is not shown with the error it was resumed from
            last = self.manifest.get("error")
            if last:
                extra["previous_error"], removed = last, ("error",)
        m = self.update(removed, status=status, **extra, **fields)
        if status == "running":
            self._reserve()
        elif status != "prepared":
            (self.path / RESERVE).unlink(missing_ok=True)
        return m

    def _reserve(self):
        """Keep RESERVE_BYTES for the manifest while the job runs (see RESERVE)."""
        reserve = self.path / RESERVE
        if reserve.exists():
            return
        try:
            with open(reserve, "wb") as f:
                f.write(bytes(RESERVE_BYTES))
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            reserve.unlink(missing_ok=True)
            if exc.errno in _FULL:
                raise RunDirectoryError(f"the disk holding {self.path} is full ({exc.strerror}). Fix: free space "
                                        "or choose another --out") from exc
            raise

    def begin(self, kind: str, inputs: dict, **fields) -> dict:
        """Start a job: record what it is and mark it ``running``."""
        return self.set_status("running", kind=kind, inputs=inputs, versions=software_versions(),
                               command_line=sys.argv, started=now(), **fields)

    @contextmanager
    def job(self, kind: str, inputs: dict, **fields):
        """Status bookkeeping around a job's body::

            with rd.job("fill", inputs) as record:   # status: running (pid, host)
                ...; record["accuracy"] = {...}      # merged into the manifest at the end
            # normal exit -> complete; SIGINT / RunInterrupted -> interrupted;
            # any error -> failed (with the message); SIGKILL leaves running, which
            # read_status() reports as interrupted once the process is gone.
        """
        self.begin(kind, inputs, **fields)
        t0 = time.perf_counter()
        record: dict = {}
        try:
            yield record
        except (KeyboardInterrupt, RunInterrupted) as exc:
            self.set_status("interrupted", reason=str(exc) or "interrupted by signal", **record,
                            wall_time=time.perf_counter() - t0)
            raise
        except BaseException as exc:
            err = {"error": str(exc), "error_type": type(exc).__name__}
            if isinstance(exc, LjwError) and getattr(exc, "log_path", None):
                err["log"] = exc.log_path
            self.set_status("failed", **err, **record, wall_time=time.perf_counter() - t0)
            raise
        self.set_status("complete", **record, finished=now(), wall_time=time.perf_counter() - t0)


def read_manifest(path: str | os.PathLike, missing: dict | None = None) -> dict:
    """The manifest of run directory ``path`` (or the manifest file itself).

    missing : returned when there is no manifest file; without it a missing or unreadable
        manifest raises :class:`~ljworkflow.errors.RunDirectoryError`.
    """
    p = Path(path)
    p = p / MANIFEST if p.is_dir() else p
    if missing is not None and not p.exists():
        return missing
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RunDirectoryError(f"cannot read {p}: {exc}") from exc


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def log_error(log_text: str) -> str | None:
    """The first LAMMPS ``ERROR`` message in a log, if any."""
    m = _ERROR_LINE.search(log_text)
    return m.group(1).strip() if m else None


def log_warnings(log_text: str) -> list[str]:
    return sorted({ln[len("WARNING: "):].strip() for ln in log_text.splitlines() if ln.startswith("WARNING: ")})


def missed_figures(accuracy: dict | None, accuracy_released: dict | None = None) -> list[str]:
    """What a fill missed of its acceptance figures: the released object's misses (the figures
    and the release's own) where it was released, else those of the object held by its walls.

    Parameters
    ----------
    accuracy, accuracy_released : dict or None
        The fill's figures (manifest ``accuracy`` / ``accuracy_released``), each with ``misses``.

    Returns
    -------
    list of str
        Empty: every figure met.
    """
    for acc in (accuracy_released, accuracy):
        if acc and "misses" in acc:
            return list(acc["misses"])
    return []


def acceptance_of(manifest: dict) -> dict:
    """``accepted`` and ``missed`` of a complete fill's manifest: as written, else (a manifest
    from before they were) from its figures; {} where it holds no figures (a scene, a deck).

    Parameters
    ----------
    manifest : dict

    Returns
    -------
    dict
        ``accepted`` (bool) and ``missed`` (list of str), or empty.
    """
    if "accepted" in manifest:
        return dict(accepted=bool(manifest["accepted"]), missed=list(manifest.get("missed", [])))
    if "accuracy" not in manifest:
        return {}
    missed = missed_figures(manifest["accuracy"], manifest.get("accuracy_released"))
    return dict(accepted=not missed, missed=missed)


def read_status(path: str | os.PathLike) -> dict:
    """Status of a run directory from what its job left, whoever ran it.

    A complete fill also has ``accepted`` and ``missed`` (:func:`acceptance_of`).

    Order: a manifest that says ``complete``/``failed``/``interrupted`` is final (a new
    run rewrites it); a ``running`` job whose
    process (on this host) is gone is ``interrupted``; a deck run outside Python is judged
    by its log: an ``ERROR`` line -> failed, LAMMPS's closing ``Total wall time`` with the
    deck's own end marker -> complete, otherwise running if the log still grows or
    interrupted.
    """
    path = Path(path)
    m = read_manifest(path, missing={})
    status = m.get("status", "prepared" if (path / "in.lmp").exists() else None)
    if status is None:
        raise RunDirectoryError(f"{path} is not a run directory (no manifest.json, no in.lmp)")
    out = {"status": status, "path": str(path)}
    if status in ("complete", "failed", "interrupted"):
        out.update({k: m[k] for k in ("error", "kind", "reason") if k in m})
        if status == "complete":  # complete, yet its figures missed: a script must be able to tell
            out.update(acceptance_of(m))
        return out
    if status == "running" and m.get("host") == socket.gethostname() and m.get("pid") and not _pid_alive(m["pid"]):
        if not m.get("external"):
            return {**out, "status": "interrupted", "reason": f"process {m['pid']} is gone"}
    log = path / "log.lammps"
    if log.exists():
        text = log.read_text(errors="replace")
        err = log_error(text)
        if err:
            return {**out, "status": "failed", "error": err}
        if "LJW-END" in text and "Total wall time" in text:
            return {**out, "status": "complete"}
        if status == "prepared":
            out["status"] = "running"
    return out

