"""Cluster runs under SLURM: prepare, submit, follow, collect.

A run directory with a standalone ``in.lmp`` gets a batch script ``submit.sh``
(:func:`write_submit`, rendered from ``templates/submit.sh.j2``) that runs the LAMMPS part
with this environment's ``mpirun`` and ``lmp`` -- or ``srun --mpi=...`` where a site
prefers it -- in the folder it is submitted from.  After (or during) the job,
:func:`status` reads the state back from what the job left: ``log.lammps`` (LAMMPS's
``ERROR`` line, the deck's ``LJW-END`` marker), the restart files, the events the script
appends to ``jobs.log`` (start, signals, exit code) and the scheduler's own job state
(``scontrol``, then ``sacct``).  :func:`collect` writes that state into the manifest, so
every post-processing stage sees a cluster run exactly as an in-process one.

Long runs: chains of jobs
    A scene longer than the wall-time limit runs as a chain of jobs through restart files:
    ``submit(run_dir, chain=K)`` submits K copies of ``submit.sh``, link k depending on
    every earlier link with ``afternotok`` and ``--kill-on-invalid-dep=yes``: it starts
    only when all of them ended without success.  The link that ends the run (exit 0) --
    or that finds it already ended, complete or failed (it exits 0 without running) --
    leaves every later link without a satisfiable dependency and SLURM removes them at
    once, so no empty jobs run; a link stopped by its wall time (LAMMPS's timer writes a
    restart and exits with 3), cancelled or lost with its node lets the next one continue
    from the newest readable restart file.  (Depending on the previous link only would
    not do: a removed link counts as "not ok" and would release the one after it.)  A dependency chain is preferred to a
    job array because array tasks are independent: ``%1`` serialises them but neither
    orders them by their outcome nor stops the rest when the run is done.  Resubmitting by
    hand (after an ``interrupted`` status) is the same operation with ``chain=1``.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import time as _time
from functools import lru_cache
from pathlib import Path

from markupsafe import Markup

from . import _runtime
from .analysis import measure
from .engine import integer, template_environment
from .errors import ExecutableMissing, InvalidInput, RunDirectoryError, SbatchMissing, SchedulerError
from .rundir import MANIFEST, RunDirectory, atomic_write_text, log_error, now, read_manifest, read_status
from .scene.restarts import prepare_resume

SUBMIT = "submit.sh"
JOBS_LOG = "jobs.log"
LAUNCHERS = ("mpirun", "srun")
#: exit status of a deck stopped by its own timer before the wall time (templates/slurm_restart.j2)
TIMEOUT_EXIT = 3
#: SLURM job states in which the job has not ended
ACTIVE_STATES = ("PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "REQUEUED", "RESIZING",
                 "SIGNALING", "STAGE_OUT", "REQUEUE_HOLD", "REQUEUE_FED")
#: ended states that mean "stopped from outside, resumable" rather than "the run failed"
INTERRUPTED_STATES = ("CANCELLED", "TIMEOUT", "NODE_FAIL", "PREEMPTED", "DEADLINE", "BOOT_FAIL")

_TIME = re.compile(r"^(?:(\d+)-)?(\d+)(?::(\d{1,2}))?(?::(\d{1,2}))?$")
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$")
_MPI = re.compile(r"^[a-z0-9_]{1,32}$")
#: first words a site preamble line may start with
PREAMBLE_COMMANDS = ("module", "ml", "source", ".", "export", "unset", "ulimit", "umask", "spack", "conda")
_PREAMBLE_BAD = re.compile(r"[;&|<>`\\\"'\n\r\0]|\$\(")
_RESTART = re.compile(r"^restart\.(\d+)$")
_LOOP = re.compile(r"^Loop time of \S+ on (\d+) procs", re.M)


# --------------------------------------------------------------------------------------
# validation: no user string reaches submit.sh unchecked


def wall_time_seconds(time: str) -> int:
    """Seconds of a SLURM ``--time`` value: ``MM``, ``MM:SS``, ``HH:MM:SS``, ``D-HH[:MM[:SS]]``."""
    m = _TIME.match(str(time))
    if not m:
        raise InvalidInput("time", time, "a SLURM wall time such as 01:00:00 (HH:MM:SS), 90 (minutes) or 2-00:00:00")
    d, a, b, c = m.groups()
    if d is not None:  # D-HH[:MM[:SS]]
        secs = int(d) * 86400 + int(a) * 3600 + int(b or 0) * 60 + int(c or 0)
    elif c is not None:  # HH:MM:SS
        secs = int(a) * 3600 + int(b) * 60 + int(c)
    elif b is not None:  # MM:SS
        secs = int(a) * 60 + int(b)
    else:  # MM
        secs = int(a) * 60
    if secs <= 0:
        raise InvalidInput("time", time, "the wall time must be positive")
    return secs


def _name(field: str, value) -> Markup:
    if not _NAME.match(str(value)):
        raise InvalidInput(field, value, "letters, digits and _.- only (at most 64 characters)")
    return Markup(str(value))


def _positive(field: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidInput(field, value, "must be an integer >= 1")
    return value


def _preamble_line(line) -> Markup:
    s = str(line).strip()
    first = s.split(None, 1)[0] if s else ""
    if first not in PREAMBLE_COMMANDS or _PREAMBLE_BAD.search(s):
        raise InvalidInput("preamble line", line, f"one command starting with one of {', '.join(PREAMBLE_COMMANDS)}, "
                           "without ; & | < > ` \\ quotes or $( ) (e.g. 'module load gcc/12')")
    return Markup(s)


def _sh(value) -> Markup:
    return Markup(shlex.quote(os.fspath(value)))


def _finalize(value):
    if isinstance(value, Markup):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    raise InvalidInput("batch script value", value, "strings reach submit.sh only validated or through |sh")


@lru_cache(maxsize=1)
def _jinja():
    return template_environment(_finalize, autoescape=False, sh=_sh, int=integer)


# --------------------------------------------------------------------------------------
# prepare


def _venv_ld_library_path() -> str:
    """The loader path this environment's ``lmp`` needs (the mpich wheel's lib), without the caller's own."""
    ld = _runtime.subprocess_env().get("LD_LIBRARY_PATH", "")
    own = os.environ.get("LD_LIBRARY_PATH", "")
    if own and ld.endswith(own):
        ld = ld[: -len(own)].rstrip(os.pathsep)
    return os.pathsep.join(dict.fromkeys(d for d in ld.split(os.pathsep) if d))


def write_submit(run_dir, ntasks: int = 1, nodes: int = 1, time: str = "01:00:00", partition: str | None = None,
                 account: str | None = None, preamble=(), launcher: str = "mpirun", srun_mpi: str = "pmi2",
                 job_name: str | None = None, margin: int | None = None) -> Path:
    """Write ``run_dir/submit.sh`` for the deck ``run_dir/in.lmp``; return its path.

    ``ntasks`` MPI ranks on ``nodes`` nodes for at most ``time`` (SLURM ``--time``);
    ``partition`` / ``account`` as the site names them; ``preamble``: site lines run before
    LAMMPS (``module load ...``, ``export ...``; validated, see :data:`PREAMBLE_COMMANDS`);
    ``launcher``: ``"mpirun"`` (this environment's MPICH ``mpirun``, default) or ``"srun"``
    (``srun --mpi=<srun_mpi>``: needs an MPI that speaks the site's PMI).  ``margin``:
    seconds before the wall time at which a resumable deck stops itself and writes its
    restart (default: 10 % of the time left at job start, between 10 s and 300 s; raise it
    where writing a restart of a large system is slow).  The manifest (status ``prepared``
    if it had none) records the options.
    """
    rd = RunDirectory(Path(run_dir).absolute())
    if not rd.file("in.lmp").exists():
        raise RunDirectoryError(f"{rd.path} has no in.lmp. Fix: prepare the deck first (ljw run ... --deck-only)")
    if launcher not in LAUNCHERS:
        raise InvalidInput("launcher", launcher, f"one of {LAUNCHERS}")
    if not _MPI.match(str(srun_mpi)):
        raise InvalidInput("srun_mpi", srun_mpi, "an srun --mpi plugin name such as pmi2, pmix or none")
    ntasks, nodes = _positive("ntasks", ntasks), _positive("nodes", nodes)
    if nodes > ntasks:
        raise InvalidInput("nodes", nodes, f"at most ntasks = {ntasks} (every node needs one task)")
    secs = wall_time_seconds(time)
    if margin is not None and not (_positive("margin", margin) < secs):
        raise InvalidInput("margin", margin, f"seconds, less than the wall time ({secs} s)")
    if isinstance(preamble, str):
        preamble = preamble.splitlines()
    options = dict(ntasks=ntasks, nodes=nodes, time=str(time), partition=partition, account=account,
                   preamble=[str(p) for p in preamble], launcher=launcher, srun_mpi=str(srun_mpi), margin=margin)
    text = _jinja().get_template("submit.sh.j2").render(
        job_name=_name("job_name", job_name or re.sub(r"[^A-Za-z0-9_.-]", "_", rd.path.name).lstrip(".-")[:64] or "ljw"),
        ntasks=ntasks, nodes=nodes, time=Markup(str(time)),
        partition=None if partition is None else Markup(",".join(_name("partition", p) for p in str(partition).split(","))),
        account=None if account is None else _name("account", account),
        preamble=[_preamble_line(p) for p in preamble], launcher=launcher, srun_mpi=Markup(srun_mpi), margin=margin,
        lmp=_runtime.executable("lmp"), mpirun=_runtime.executable("mpirun"), ld_library_path=_venv_ld_library_path(),
        scene=_is_scene(rd.path), python=Path(sys.executable))
    script = rd.file(SUBMIT)
    atomic_write_text(script, text)
    script.chmod(0o755)
    fields = {"submit": {**options, "wall_time_s": secs, "script": SUBMIT, "resumable": _resumable(rd.path)}}
    if not (rd.path / MANIFEST).exists():
        fields.update(status="prepared", kind="deck")
    elif not rd.file("log.lammps").exists() and not restart_steps(rd.path):
        # a freshly (re)prepared deck: earlier jobs' records are history, kept aside, not read as its state
        old = rd.file(JOBS_LOG)
        if old.exists():
            old.rename(rd.path / f"{JOBS_LOG}.{_time.strftime('%Y%m%dT%H%M%S')}")
        fields["jobs"] = []
    rd.update(**fields)
    return script


def _resumable(path: Path) -> bool:
    """A deck built on templates/slurm_restart.j2, or a scene, continues from its restart files."""
    return "ljw_resume" in (path / "in.lmp").read_text(errors="replace") or _is_scene(path)


def _is_scene(path: Path) -> bool:
    return (path / MANIFEST).exists() and read_manifest(path).get("kind") == "scene"


def scene_resume_deck(run_dir) -> str:
    """Write a scene's resume deck from its newest restart file (the scenes stage's own
    ``in.resume.lmp``: read_restart, finished phases skipped, outputs cut back to the restart
    step and appended) and return its name; ``in.lmp`` when there is no restart yet.
    Called by ``submit.sh`` inside the job, so a scene runs as a chain of jobs too."""
    return prepare_resume(run_dir)  # as scene.run.run(resume=True) does


# --------------------------------------------------------------------------------------
# submit


def sbatch_path() -> Path:
    """``sbatch`` of this machine, or :class:`~ljworkflow.errors.SbatchMissing` saying what to install."""
    try:
        return _runtime.executable("sbatch")
    except ExecutableMissing as exc:
        raise SbatchMissing(f"{exc}. The deck also runs without a scheduler: cd RUN_DIR && bash submit.sh") from None


def submit(run_dir, wait: bool = False, chain: int = 1, sbatch_args=(), poll: float = 0.5) -> list[str]:
    """Submit ``run_dir/submit.sh`` with ``sbatch`` from ``run_dir``; return the job ids.

    ``chain`` > 1 submits a dependency chain (each link ``afternotok`` on all earlier ones,
    ``--kill-on-invalid-dep=yes``: see the module docstring) for runs longer than one
    wall time.  ``wait`` blocks until every link has ended (polling the scheduler every
    ``poll`` s: like ``sbatch --wait``, whose back-off can add tens of seconds).
    ``sbatch_args``: extra options checked by sbatch itself (passed as separate words,
    never through a shell).  The ids go to the manifest's ``jobs`` list.
    """
    rd = RunDirectory(Path(run_dir).absolute())
    if not rd.file(SUBMIT).exists():
        raise RunDirectoryError(f"{rd.path} has no {SUBMIT}. Fix: ljworkflow.cluster.write_submit(run_dir, ...)")
    chain = _positive("chain", chain)
    sbatch = str(sbatch_path())
    ids: list[str] = []
    for _ in range(chain):
        cmd = [sbatch, "--parsable", *map(str, sbatch_args)]
        if ids:
            cmd += ["--dependency=afternotok:" + ":".join(ids), "--kill-on-invalid-dep=yes"]
        cmd.append(SUBMIT)
        proc = subprocess.run(cmd, cwd=rd.path, capture_output=True, text=True, timeout=120)
        job = proc.stdout.strip().split(";")[0]
        if proc.returncode != 0 or not job.isdigit():
            raise SchedulerError(f"sbatch refused {rd.path / SUBMIT}: {proc.stderr.strip() or proc.stdout.strip()}. "
                                 "Fix: check partition, account and time with your site (sinfo, sacctmgr)")
        ids.append(job)
        rd.update(jobs=rd.manifest.get("jobs", []) + [{"id": job, "submitted": now(), "command": cmd[1:]}])
    if wait:
        wait_for(ids, poll=poll)
    return ids


def cancel(job_id: str, signal: str | None = None) -> None:
    """``scancel`` a job (``signal``: e.g. ``"USR1"``; default: SLURM's TERM then KILL)."""
    if not re.match(r"^\d+(_\d+)?$", str(job_id)):
        raise InvalidInput("job_id", job_id, "a SLURM job id (digits)")
    cmd = [str(_scheduler_tool("scancel"))] + ([f"--signal={_name('signal', signal)}", "--full"] if signal else [])
    subprocess.run(cmd + [str(job_id)], check=True, capture_output=True, text=True)


def _scheduler_tool(name: str) -> Path:
    try:
        return _runtime.executable(name)
    except ExecutableMissing as exc:
        raise SbatchMissing(str(exc)) from None


# --------------------------------------------------------------------------------------
# follow, collect


def job_state(job_id: str) -> str | None:
    """SLURM's state of a job (``RUNNING``, ``COMPLETED``, ``TIMEOUT``, ...), None if unknown.

    ``scontrol`` knows jobs until ``MinJobAge`` after their end; ``sacct`` (when the site
    keeps accounting) afterwards.
    """
    for tool, args, pat in (("scontrol", ["show", "job", "-o", str(job_id)], r"\bJobState=(\S+)"),
                            ("sacct", ["-n", "-X", "-P", "-o", "State", "-j", str(job_id)], r"^\s*(\S+)")):
        try:
            exe = _runtime.executable(tool)
        except ExecutableMissing:
            continue
        try:
            out = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            continue
        m = re.search(pat, out.stdout) if out.returncode == 0 else None
        if m and m.group(1) not in ("", "JobState"):
            return m.group(1).split("+")[0]  # sacct may say "CANCELLED by 0"
    return None


def job_events(run_dir) -> dict[str, list[str]]:
    """Events ``submit.sh`` appended to ``jobs.log``, by job id, in order: ``start t=EPOCH ...``,
    ``signal TERM``, ``end rc=N t=EPOCH``, ``skip complete``, ``partial restart.N``."""
    p = Path(run_dir) / JOBS_LOG
    out: dict[str, list[str]] = {}
    if p.exists():
        for line in p.read_text(errors="replace").splitlines():
            parts = line.split("\t", 2)
            if len(parts) == 3:
                out.setdefault(parts[0], []).append(parts[2])
    return out


def restart_steps(run_dir) -> list[int]:
    """Steps of the restart files ``restart.<step>`` beside the deck, ascending."""
    return sorted(int(m.group(1)) for p in Path(run_dir).iterdir() if (m := _RESTART.match(p.name)))


def last_step(log_text: str) -> int | None:
    """Last thermo step printed in a LAMMPS log (None if none)."""
    step, on = None, False
    for line in log_text.splitlines():
        w = line.split()
        if w[:1] == ["Step"]:
            on = True
        elif on and w and w[0].isdigit():
            step = int(w[0])
        elif on:
            on = False
    return step


def status(run_dir) -> dict:
    """State of a run directory from what its jobs left; one JSON-able dict.

    ``status``: ``complete`` / ``failed`` (``error``: the LAMMPS message or the exit code)
    from the log first (:func:`ljworkflow.rundir.read_status`); otherwise, for a submitted
    job, ``running`` while SLURM has it queued or running (``job_state``), ``interrupted``
    when it was stopped from outside (its wall time, ``scancel``, node failure: ``reason``)
    -- ``resumable`` when a restart file exists and the deck can continue from one --, and
    ``failed`` when it ended with a non-zero exit code by itself.  Also: ``job`` (the newest
    job that started, or is still queued), ``jobs`` (all submitted), ``step`` (last thermo
    step of the current log), ``restart_step``.
    """
    path = Path(run_dir).absolute()
    out = read_status(path)
    man = read_manifest(path, missing={})
    events = job_events(path)
    submitted = [j["id"] for j in man.get("jobs", [])]
    jobs = submitted + [j for j in events if j not in submitted]
    log = path / "log.lammps"
    text = log.read_text(errors="replace") if log.exists() else ""
    restarts = restart_steps(path)
    out.update(jobs=jobs, step=last_step(text), restart_step=restarts[-1] if restarts else None)
    if not jobs:
        return out
    # the newest job that started; later links still queued mean "running", later links that
    # ended without starting (dropped by their dependency) do not speak for the run
    job, state = jobs[-1], None
    for j in reversed(jobs):
        job, state = j, job_state(j)
        if j in events or state in ACTIVE_STATES:
            break
    ev = events.get(job, [])
    out.update(job=job, job_state=state)
    started = next((e for e in reversed(ev) if e.startswith("start")), "")
    asked = re.search(r"\bntasks=(\d+)", started)
    ran = {int(n) for n in _LOOP.findall(text)}
    if out["status"] == "complete" and asked and ran - {int(asked.group(1))}:
        return {**out, "status": "failed",
                "error": f"LAMMPS ran on {sorted(ran)} ranks, the job asked for {asked.group(1)}: the launcher started "
                         "separate serial copies (the MPI library does not speak srun's --mpi plugin). "
                         "Fix: write_submit(launcher='mpirun') or srun_mpi='pmi2'"}
    if out["status"] in ("complete", "failed"):
        return out
    resumable = bool(restarts) and (path / "in.lmp").exists() and _resumable(path)
    ended = next((e for e in reversed(ev) if e.startswith("end rc=")), None)
    if state in ACTIVE_STATES and ended is None:
        return {**out, "status": "running"}
    rc = int(re.match(r"end rc=(\d+)", ended).group(1)) if ended else None
    at = f"at step {out['step']}" if out["step"] is not None else "before its first thermo output"
    if not ev and state in (None, *INTERRUPTED_STATES):  # cancelled or lost while queued
        reason = f"job {job} ended ({state or 'unknown to the scheduler'}) before it started"
    elif not ev:  # the script itself could not run (bad interpreter, no in.lmp where it ran, ...)
        return {**out, "status": "failed", "error": f"job {job} {state}: {_tail(path / f'slurm-{job}.out')}"}
    elif "skip not-resumable" in ev:
        return {**out, "status": "interrupted", "resumable": False,
                "reason": "an earlier job stopped and this deck cannot continue from restart files; nothing was "
                          "overwritten. Fix: ljw run --resume --out DIR, or prepare the deck again"}
    elif rc == TIMEOUT_EXIT and "LJW-TIMEOUT" in text:
        reason = f"stopped itself before its wall time {at}; submit again to continue"
    elif any(e.startswith("signal") for e in ev) or state in INTERRUPTED_STATES:
        reason = f"job {job} {(state or 'signalled').lower()} {at}"
    elif rc is not None and rc != 0:
        err = log_error(text) or f"job {job} exited with code {rc}: {_tail(path / f'slurm-{job}.out')}"
        return {**out, "status": "failed", "error": err}
    elif ended is None:
        reason = f"job {job} vanished without an exit record (killed, node lost) {at}"
    else:  # exit 0 without the deck's end marker
        reason = f"job {job} ended (exit 0) without the deck's LJW-END marker {at}"
    return {**out, "status": "interrupted", "reason": reason, "resumable": resumable}


def _tail(p: Path, n: int = 5) -> str:
    try:
        return " | ".join(p.read_text(errors="replace").strip().splitlines()[-n:])
    except OSError:
        return f"{p.name} not found"


def collect(run_dir, figures: bool = True) -> dict:
    """Write the state :func:`status` finds into the manifest (atomically); return it.

    Only an ended state is recorded (``complete``, ``failed`` with its error,
    ``interrupted`` with its reason); a running job leaves the manifest as it is.  A
    complete scene also gets the measured figures an in-process run records
    (:func:`ljworkflow.analysis.measure`; ``figures=False`` skips that), so its manifest
    reads the same.
    """
    st = status(run_dir)
    if st["status"] in ("complete", "failed", "interrupted"):
        rd = RunDirectory(Path(run_dir).absolute())
        keep = {k: st[k] for k in ("error", "reason", "resumable", "step", "restart_step", "job", "job_state")
                if st.get(k) is not None}
        extra = {"error": st["error"]} if "error" in st else {}
        man = rd.manifest
        if figures and st["status"] == "complete" and man.get("kind") == "scene" and not man.get("figures"):
            extra["figures"] = measure(rd.path)  # the figures an in-process scene run measures at its end
        rd.set_status(st["status"], scheduler={"jobs": st["jobs"], **keep}, **extra)
    return st


def wait_for(job_ids, poll: float = 1.0, timeout: float | None = None) -> dict[str, str | None]:
    """Block until every job in ``job_ids`` has left the active states; return their states."""
    t0 = _time.monotonic()
    while True:
        states = {j: job_state(j) for j in job_ids}
        if not any(s in ACTIVE_STATES for s in states.values()):
            return states
        if timeout is not None and _time.monotonic() - t0 > timeout:
            raise SchedulerError(f"jobs {list(job_ids)} still {states} after {timeout} s")
        _time.sleep(poll)
