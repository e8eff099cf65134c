"""Cluster runs under a real SLURM scheduler: submit.sh, status from what the job left, chains.

Tests marked ``slurm`` need a running one-node cluster (``bash .ci/slurm-up.sh`` as root;
``.ci/run`` starts it); they skip, saying so, where ``sbatch`` or the node is missing.
"""

import hashlib
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ljworkflow import _runtime, cluster, engine, errors
from ljworkflow.rundir import RunDirectory, read_manifest, read_status
from ljworkflow.units import Scales
from test_engine import thermo_rows

BLOCK = dict(title="block", scales=Scales(), density=0.8442, cells=4, temperature=1.0, seed=1234, rc=2.5,
             dt=0.005, thermo_every=50, steps=200)
# a cold fcc crystal (T = 0.05, rho = 1.1: far below melting): nearly harmonic, so round-off
# differences (summation order of 1 vs 2 ranks, re-neighbouring after a restart) grow slowly;
# measured on this machine: 6e-14 sigma after 3300 steps resumed from a restart on 2 ranks.
LONG = dict(title="long", scales=Scales(), density=1.1, cells=6, temperature=0.05, seed=1234, rc=2.5, dt=0.005,
            thermo_every=500, steps=5000, restart_every=1000, dump_every=1000)


def _slurm_up() -> str | None:
    """None when a SLURM node takes jobs, else why not."""
    if shutil.which("sbatch") is None:
        return "sbatch not installed (Debian: apt-get install slurm-client; CI starts SLURM with .ci/slurm-up.sh)"
    try:
        out = subprocess.run(["sinfo", "-h", "-N", "-o", "%T"], capture_output=True, text=True, timeout=30)
    except subprocess.TimeoutExpired:
        return "sinfo did not answer in 30 s (slurmctld down?); run bash .ci/slurm-up.sh as root"
    if out.returncode != 0 or not {"idle", "mixed", "allocated"} & set(out.stdout.split()):
        return f"no SLURM node up (sinfo: {out.stdout.strip() or out.stderr.strip()}); run bash .ci/slurm-up.sh as root"
    return None


_WHY = _slurm_up()
needs_slurm = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))


def run_inprocess(rd: RunDirectory) -> None:
    """The reference: the same deck in this process, 1 rank (ljworkflow.engine.Simulation)."""
    with engine.Simulation(rd.path) as sim:
        sim.file("in.lmp")


def deck(path, long: bool = False, **kw) -> RunDirectory:
    """The lj_block deck: short (BLOCK) or long and resumable across jobs (LONG)."""
    rd = RunDirectory.create(path)
    params = {**(LONG if long else BLOCK), **kw}
    rd.file("in.lmp").write_text(engine.render("lj_block.lmp.j2", **params))
    rd.update(status="prepared", kind="deck", inputs={k: v for k, v in params.items() if k != "scales"})
    return rd


def frame(path: Path) -> np.ndarray:
    """A LAMMPS dump frame: (n, 9) id type x y z vx vy vz radius, sorted by id."""
    return np.loadtxt(path, skiprows=9)


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


# --------------------------------------------------------------------------------------
# no scheduler needed


def test_submit_script_options_and_refused_input(tmp_path):
    rd = deck(tmp_path / "r")
    script = cluster.write_submit(rd.path, ntasks=4, nodes=2, time="2-00:00:00", partition="compute",
                                  account="proj_42", preamble=["module load gcc/12", "export OMP_PROC_BIND=true"])
    text = script.read_text()
    for line in ("#SBATCH --nodes=2", "#SBATCH --ntasks=4", "#SBATCH --time=2-00:00:00",
                 "#SBATCH --partition=compute", "#SBATCH --account=proj_42", "module load gcc/12"):
        assert line in text.splitlines(), line
    assert f"LMP={_runtime.executable('lmp')}" in text and str(_runtime.executable("mpirun")) in text
    assert str(rd.path) not in text  # no fixed run-directory path: a moved deck runs where it is
    assert read_manifest(rd.path)["submit"]["wall_time_s"] == 2 * 86400
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    srun = cluster.write_submit(rd.path, ntasks=2, launcher="srun", srun_mpi="pmix").read_text()
    assert 'srun --mpi=pmix -n "$NP"' in srun
    bad = [dict(partition="debug\n#SBATCH --uid=0"), dict(account="a b"), dict(time="1h"), dict(ntasks=0),
           dict(nodes=3, ntasks=2), dict(preamble=["module load x; rm -rf ~"]), dict(preamble=["curl evil | sh"]),
           dict(preamble=["export A=$(id)"]), dict(launcher="aprun"), dict(srun_mpi="pmi2 --x")]
    for kw in bad:
        with pytest.raises(errors.InvalidInput):
            cluster.write_submit(rd.path, **kw)
    assert cluster.wall_time_seconds("90") == 5400 and cluster.wall_time_seconds("1:30") == 90


def test_sbatch_missing_names_what_to_install(tmp_path, monkeypatch):
    rd = deck(tmp_path / "r")
    cluster.write_submit(rd.path)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    _runtime.executable.cache_clear()
    try:
        with pytest.raises(errors.SbatchMissing, match="slurm-client") as exc:
            cluster.submit(rd.path)
        assert isinstance(exc.value, errors.SchedulerError) and isinstance(exc.value, errors.ExecutableMissing)
    finally:
        _runtime.executable.cache_clear()
    assert cluster.status(rd.path)["status"] == "prepared"  # nothing was submitted, nothing changed


def test_script_runs_without_scheduler_and_never_restarts_a_deck_over_its_outputs(tmp_path):
    """`bash submit.sh` works outside SLURM; stopped by SIGTERM it is interrupted; a deck that
    cannot resume in-deck is then refused rather than rerun from step 0 over the old log."""
    rd = deck(tmp_path / "r", cells=6, steps=100000, thermo_every=100)
    cluster.write_submit(rd.path, ntasks=1)
    proc = subprocess.Popen(["bash", "submit.sh"], cwd=rd.path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while "Step" not in (rd.file("log.lammps").read_text() if rd.file("log.lammps").exists() else ""):
        assert proc.poll() is None and time.monotonic() - t0 < 60
        time.sleep(0.05)
    time.sleep(0.5)
    proc.terminate()  # what scancel and the wall time send first
    assert proc.wait(30) != 0
    st = cluster.status(rd.path)
    assert st["status"] == "interrupted" and st["job"].startswith("local-") and not st["resumable"], st
    before = sha(rd.file("log.lammps"))
    again = subprocess.run(["bash", "submit.sh"], cwd=rd.path, capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "cannot continue from restart files" in again.stderr
    st = cluster.status(rd.path)
    assert st["status"] == "interrupted" and "nothing was overwritten" in st["reason"], st
    assert sha(rd.file("log.lammps")) == before and not rd.file("log.1.lammps").exists()


# --------------------------------------------------------------------------------------
# a real scheduler


@pytest.mark.slurm
@needs_slurm
def test_sbatch_wait_matches_inprocess_run(tmp_path, np_=2):
    ref = deck(tmp_path / "inproc")
    run_inprocess(ref)
    rd = deck(tmp_path / "slurm")
    cluster.write_submit(rd.path, ntasks=np_, time="00:05:00")
    # the conventional way, exactly as a user types it
    proc = subprocess.run(["sbatch", "--wait", "submit.sh"], cwd=rd.path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    st = cluster.status(rd.path)
    assert st["status"] == "complete" and st["step"] == 200 and st["job_state"] == "COMPLETED", st
    events = cluster.job_events(rd.path)[st["job"]]
    assert events[0].startswith("start") and f"ntasks={np_}" in events[0] and events[-1].startswith("end rc=0 t=")
    a, b = thermo_rows(ref.file("log.lammps")), thermo_rows(rd.file("log.lammps"))
    assert a.shape == b.shape == (5, 6)
    # step 0: identical state, only the force summation order of 1 vs 2 ranks differs
    np.testing.assert_allclose(a[0], b[0], rtol=1e-10, atol=0)
    # 200 steps (1 tau) of a chaotic LJ liquid amplify 1e-16 round-off by ~e^(5/tau * 1 tau) ~ 150:
    # 1e-9 relative on pe, ke, etotal is far above that and far below any physics difference
    # (a wrong deck, rank count bug or lost atoms moves them by > 1e-3)
    np.testing.assert_allclose(a[-1, 2:5], b[-1, 2:5], rtol=1e-9)
    assert cluster.collect(rd.path)["status"] == "complete"
    assert read_manifest(rd.path)["status"] == "complete" and read_status(rd.path)["status"] == "complete"



def drop_via_sbatch(tmp_path, collect_args=("--collect",)):
    """The drop scene prepared by `ljw run --deck-only --np 2`, submitted with sbatch, and the
    same deck run in this process; returns (in-process dir, cluster dir, ljw status JSON)."""
    ljw = str(Path(sys.executable).parent / "ljw")
    out = tmp_path / "drop"
    prep = subprocess.run([ljw, "run", "drop-elastic", "--out", str(out), "--deck-only", "--np", "2", "--time", "00:10:00"],
                          capture_output=True, text=True)
    assert prep.returncode == 0, prep.stderr
    assert cluster.status(out)["status"] == "prepared" and (out / "submit.sh").exists()
    ref = tmp_path / "inproc"
    shutil.copytree(out, ref)
    run_inprocess(RunDirectory(ref))
    # sbatch from the run directory; polled every 0.5 s (sbatch --wait's back-off adds ~20 s here)
    cluster.submit(out, wait=True)
    st = json.loads(subprocess.run([ljw, "status", str(out), "--json", *collect_args], capture_output=True,
                                   text=True).stdout)
    return ref, out, st


@pytest.mark.slurm
@needs_slurm
def test_drop_scene_via_sbatch_matches_inprocess_and_postprocesses_alike(tmp_path):
    ref, out, st = drop_via_sbatch(tmp_path, collect_args=())
    assert st["status"] == "complete" and st["job_state"] == "COMPLETED", st
    assert cluster.collect(out, figures=False)["status"] == "complete" and read_manifest(out)["status"] == "complete"
    from ljworkflow.particles import read_data

    a, b = read_data(ref / "final.data"), read_data(out / "final.data")
    # the damped drop (friction at zero temperature: no random forces) is deterministic; 1 vs 2
    # ranks differ by force summation order only: measured 5e-12 of the ~9-unit object size over
    # 7537 steps; 1e-8 (as the scenes' own in-process vs mpirun test) is far from any real change
    assert np.max(np.abs(a.positions - b.positions)) < 1e-8
    # post-processing reads the cluster run exactly as the in-process one
    ljw = str(Path(sys.executable).parent / "ljw")
    for d in (ref, out):
        r = subprocess.run([ljw, "skin", str(d), "--out", str(d / "skin.txt")], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    assert (ref / "skin.txt").read_text() == (out / "skin.txt").read_text()
    assert len((out / "skin.txt").read_text().split()) > 0


@pytest.mark.slow
@pytest.mark.slurm
@needs_slurm
def test_collect_gives_a_cluster_scene_the_figures_of_an_inprocess_run(tmp_path):
    ref, out, st = drop_via_sbatch(tmp_path)  # ljw status --collect measures (~15 s here)
    assert st["status"] == "complete", st
    from ljworkflow.analysis import measure

    got, want = read_manifest(out)["figures"], measure(ref)
    assert got.keys() == want.keys() and got
    for k, v in want.items():  # same files up to 1e-8 round-off in positions: figures agree to 1e-6
        if isinstance(v, float):
            assert got[k] == pytest.approx(v, rel=1e-6, abs=1e-12), k


@pytest.mark.slurm
@needs_slurm
def test_job_the_scheduler_refuses_is_a_scheduler_error(tmp_path):
    rd = deck(tmp_path / "r")
    cluster.write_submit(rd.path, partition="no_such_partition")
    with pytest.raises(errors.SchedulerError, match="sbatch refused.*partition"):
        cluster.submit(rd.path)
    assert cluster.status(rd.path)["status"] == "prepared" and not read_manifest(rd.path).get("jobs")


@pytest.mark.slurm
@needs_slurm
def test_srun_launcher_and_serial_copies_detected(tmp_path):
    ok = deck(tmp_path / "pmi2")
    cluster.write_submit(ok.path, ntasks=2, time="00:05:00", launcher="srun", srun_mpi="pmi2")
    cluster.submit(ok.path, wait=True)
    st = cluster.status(ok.path)
    assert st["status"] == "complete", st
    assert "Loop time of" in ok.file("log.lammps").read_text() and " on 2 procs " in ok.file("log.lammps").read_text()
    # --mpi=none: srun starts 2 independent 1-rank LAMMPS runs that both "finish" -- must not pass as complete
    bad = deck(tmp_path / "none")
    cluster.write_submit(bad.path, ntasks=2, time="00:05:00", launcher="srun", srun_mpi="none")
    cluster.submit(bad.path)
    cluster.wait_for(cluster.status(bad.path)["jobs"], poll=0.3, timeout=120)
    st = cluster.status(bad.path)
    assert st["status"] == "failed" and "separate serial copies" in st["error"], st


@pytest.mark.slurm
@needs_slurm
def test_moved_directory_runs_where_it_is(tmp_path):
    rd = deck(tmp_path / "prepared here")
    cluster.write_submit(rd.path, ntasks=2, time="00:05:00")
    moved = tmp_path / "elsewhere" / "moved 'deck'"
    moved.parent.mkdir()
    shutil.move(rd.path, moved)
    ids = cluster.submit(moved, wait=True)  # cd moved && sbatch --wait submit.sh
    st = cluster.status(moved)
    assert st["status"] == "complete" and st["jobs"] == ids, st
    assert not (tmp_path / "prepared here").exists()
    # copied again and submitted from another run directory: `sbatch DIR/submit.sh` runs DIR's deck
    copy = tmp_path / "copy"
    shutil.copytree(moved, copy, ignore=shutil.ignore_patterns("log.lammps", "jobs.log", "slurm-*.out"))
    other = deck(tmp_path / "other", steps=0)
    proc = subprocess.run(["sbatch", "--wait", str(copy / "submit.sh")], cwd=other.path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert read_status(copy)["status"] == "complete" and (copy / "jobs.log").exists()
    assert not other.file("log.lammps").exists() and not other.file("jobs.log").exists()
    np.testing.assert_array_equal(thermo_rows(copy / "log.lammps")[0], thermo_rows(moved / "log.lammps")[0])


@pytest.mark.slurm
@needs_slurm
def test_job_failing_inside_lammps_is_failed_with_its_message(tmp_path):
    rd = deck(tmp_path / "r", dt=0.1)  # 20x the stable step: the liquid explodes at once
    cluster.write_submit(rd.path, ntasks=2, time="00:05:00")
    cluster.submit(rd.path, wait=True)
    st = cluster.collect(rd.path)
    assert st["status"] == "failed" and "Lost atoms" in st["error"], st
    assert read_manifest(rd.path)["error"] == st["error"]
    out = subprocess.run([str(Path(sys.executable).parent / "ljw"), "status", str(rd.path), "--json"],
                         capture_output=True, text=True)
    assert out.returncode == 1 and json.loads(out.stdout)["status"] == "failed"
    # resubmitting a failed run does not run it again (a chain link after a failure stops too)
    cluster.submit(rd.path, wait=True)
    assert cluster.job_events(rd.path)[cluster.status(rd.path)["job"]] == ["skip failed"]


@pytest.mark.slurm
@needs_slurm
def test_cancelled_job_resumes_to_the_uninterrupted_result(tmp_path):
    ref = deck(tmp_path / "ref", long=True)
    run_inprocess(ref)  # uninterrupted
    rd = deck(tmp_path / "job", long=True)
    cluster.write_submit(rd.path, ntasks=2, time="00:05:00")
    (first,) = cluster.submit(rd.path)
    t0 = time.monotonic()
    while not rd.file("restart.2000").exists():  # mid-run: a restart written, the run far from its end
        assert time.monotonic() - t0 < 120 and cluster.job_state(first) in cluster.ACTIVE_STATES
        time.sleep(0.05)
    cluster.cancel(first)
    cluster.wait_for([first], timeout=60)
    st = cluster.status(rd.path)
    assert st["status"] == "interrupted" and st["resumable"] and st["restart_step"] >= 2000, st
    assert st["restart_step"] < LONG["steps"], "the job ended before it was cancelled: lengthen LONG"
    kept = {p.name: sha(p) for p in rd.path.iterdir() if p.name.startswith(("dump.", "restart."))}
    first_log = rd.file("log.lammps").read_text()

    (second,) = cluster.submit(rd.path)
    cluster.wait_for([second], timeout=300)
    st = cluster.collect(rd.path)
    assert st["status"] == "complete" and st["step"] == LONG["steps"], st
    ev = cluster.job_events(rd.path)
    assert "signal TERM" in ev[first] and ev[second][0].startswith("start"), ev
    resumed_from = int(ev[second][0].split("resume=")[1].split()[0])
    assert 2000 <= resumed_from < LONG["steps"]
    # nothing already written is lost: the first job's log, dumps and restart files are intact
    assert rd.file("log.1.lammps").read_text() == first_log
    for name, digest in kept.items():
        if not name.endswith(".partial") and (rd.path / name).exists():
            assert sha(rd.path / name) == digest, f"{name} was rewritten"
    assert all((rd.path / n).exists() or (rd.path / f"{n}.partial").exists() for n in kept)
    # the final state equals the uninterrupted run: in a cold crystal 1-vs-2-rank and restart
    # round-off stays ~1e-13 sigma over 5000 steps (measured 6e-14 after 3300); 1e-9 sigma in
    # positions and velocities is far below any real difference (one step lost or repeated moves
    # atoms by ~v*dt ~ 1e-3)
    for step in range(0, LONG["steps"] + 1, LONG["dump_every"]):
        a, b = frame(ref.file(f"dump.{step}.lammpstrj")), frame(rd.file(f"dump.{step}.lammpstrj"))
        np.testing.assert_array_equal(a[:, 0], b[:, 0])
        np.testing.assert_allclose(b[:, 2:8], a[:, 2:8], rtol=0, atol=1e-9, err_msg=f"step {step}")
    ta, tb = thermo_rows(ref.file("log.lammps")), thermo_rows(rd.file("log.lammps"))
    np.testing.assert_allclose(tb[-1], ta[-1], rtol=1e-9)


@pytest.mark.slow
@pytest.mark.slurm
@needs_slurm
def test_run_longer_than_wall_time_continues_as_a_job_chain(tmp_path):
    """Links of ~12 s (SLURM's shortest wall time, 1 minute, with a 48 s stop margin) and a run
    of 30000 steps (~25-90 s here, load dependent): LAMMPS's timer stops each link before its
    limit and writes a restart at that step (exit 3); the next link (afternotok) continues;
    the links after the one that finishes are dropped by SLURM.  1-3 minutes."""
    steps = 30000
    kw = dict(steps=steps, restart_every=5000, dump_every=steps, thermo_every=1000)
    rd = deck(tmp_path / "chain", long=True, **kw)
    cluster.write_submit(rd.path, ntasks=2, time="1", margin=48)
    ids = cluster.submit(rd.path, chain=12, wait=True)
    st = cluster.collect(rd.path)
    assert st["status"] == "complete" and st["step"] == steps, st
    ev = cluster.job_events(rd.path)
    ran = [j for j in ids if j in ev]
    assert len(ran) >= 2, "one job did it all: the chain was not exercised (lengthen the run)"
    assert ran == ids[: len(ran)], "links ran out of order"
    assert all(cluster.job_state(j) != "COMPLETED" for j in ids[len(ran):])  # dropped, never ran
    logs = [rd.file(f"log.{k}.lammps") for k in range(1, len(ran))] + [rd.file("log.lammps")]
    for k, (job, log) in enumerate(zip(ran, logs)):
        assert not any(e.startswith("signal") for e in ev[job]), "SLURM killed a link: the timer margin is too small"
        if k < len(ran) - 1:  # stopped itself, restart written at the stop step: nothing lost, nothing repeated
            assert any(e.startswith("end rc=3") for e in ev[job]), ev[job]
            stop = int(re.search(r"LJW-TIMEOUT at step (\d+)", log.read_text()).group(1))
            assert f"resume={stop} " in ev[ran[k + 1]][0] and rd.file(f"restart.{stop}").exists()
    ref = deck(tmp_path / "ref", long=True, **kw)
    engine.run_mpirun(ref.path, 2)  # the uninterrupted run, same ranks
    a, b = frame(ref.file(f"dump.{steps}.lammpstrj")), frame(rd.file(f"dump.{steps}.lammpstrj"))
    # cold crystal: 2 resumes over 30000 steps measured 1e-11 sigma here; 1e-9 is far below one lost step
    np.testing.assert_allclose(b[:, 2:8], a[:, 2:8], rtol=0, atol=1e-9)


@pytest.mark.slow
@pytest.mark.slurm
@needs_slurm
def test_cancelled_scene_resumes_through_its_restart_files(tmp_path):
    """The drop scene cancelled mid-run and submitted again continues from its newest restart
    (the scenes stage's resume deck), and ends where the uninterrupted run ends."""
    ljw = str(Path(sys.executable).parent / "ljw")
    out = tmp_path / "drop"
    subprocess.run([ljw, "run", "drop-elastic", "--out", str(out), "--deck-only", "--np", "2"], check=True,
                   capture_output=True)
    ref = tmp_path / "inproc"
    shutil.copytree(out, ref)
    run_inprocess(RunDirectory(ref))
    (first,) = cluster.submit(out)
    t0 = time.monotonic()
    while not (out / "restart.2000").exists():
        assert time.monotonic() - t0 < 300 and cluster.job_state(first) in cluster.ACTIVE_STATES
        time.sleep(0.05)
    cluster.cancel(first)
    cluster.wait_for([first], timeout=60)
    st = cluster.status(out)
    assert st["status"] == "interrupted" and st["resumable"], st
    (second,) = cluster.submit(out, wait=True)
    st = cluster.collect(out, figures=False)
    assert st["status"] == "complete", st
    start = cluster.job_events(out)[second][0]
    assert "deck=in.resume.lmp" in start and "resume=-1" not in start, start
    from ljworkflow.particles import read_data

    a, b = read_data(ref / "final.data"), read_data(out / "final.data")
    # 1 vs 2 ranks plus a restart (neighbour lists rebuilt: another summation order): round-off
    # that the impact amplifies over ~10^3 steps; measured 1.4e-7 units = 1e-7 of a spacing here,
    # allowed 1e-6 of a spacing as in the scenes' own resume test; a lost or repeated step is >1e-3
    assert np.max(np.abs(a.positions - b.positions)) / (2 * a.radii[0]) < 1e-6
    # the outputs continue without a gap or a repeated frame (thermo read as the scenes stage reads it)
    from ljworkflow import analysis

    assert np.array_equal(analysis.read_thermo(out)["step"], analysis.read_thermo(ref)["step"])
    assert (out / "traj.lammpstrj").read_text().count("ITEM: TIMESTEP") == \
        (ref / "traj.lammpstrj").read_text().count("ITEM: TIMESTEP")
