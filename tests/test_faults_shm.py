"""MPICH segments of SIGKILLed runs are cleaned from /dev/shm; a live run's never are."""

from __future__ import annotations

import mmap
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ljworkflow import _runtime

HOLD = r"""
import mmap, sys, time
f = open(sys.argv[1], "r+b")
m = mmap.mmap(f.fileno(), 0)
print("mapped", flush=True)
time.sleep(120)
"""

RANKS = r"""
import time
from mpi4py import MPI
MPI.COMM_WORLD.Barrier()
if MPI.COMM_WORLD.Get_rank() == 0:  # one line: two ranks' prints can share it
    print("ready", flush=True)
time.sleep(120)
"""


def _segment(d: Path, name: str, age: float) -> Path:
    p = d / name
    p.write_bytes(b"\0" * mmap.PAGESIZE)
    t = time.time() - age
    os.utime(p, (t, t))
    return p


def test_only_unused_old_segments_of_this_user_are_stale(tmp_path):
    """A dead run's segment goes; one a live process maps stays, as do a young one (a run that
    is starting) and files that are not MPICH's."""
    dead = _segment(tmp_path, "mpich_shm_1f68123d_0", 3600)
    vci = _segment(tmp_path, "mpich_vci_1f68123d_0", 3600)
    live = _segment(tmp_path, "mpich_shm_21e21b9e_0", 3600)
    young = _segment(tmp_path, "mpich_shm_4914_0", 1)
    other = _segment(tmp_path, "sem.mp-4ntqgd5q", 3600)
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(live)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "mapped"
        assert _runtime.stale_mpich_segments(tmp_path) == sorted([dead, vci])
        assert _runtime.clean_mpich_segments(tmp_path) == sorted([dead, vci])
        assert not dead.exists() and not vci.exists() and live.exists() and young.exists() and other.exists()
    finally:
        holder.kill()
        holder.wait()
    # its holder gone, the live one is stale too (the young one still too young)
    assert _runtime.clean_mpich_segments(tmp_path) == [live]
    assert young.exists() and other.exists()


@pytest.mark.mpi
def test_a_sigkilled_mpirun_leaves_its_segment_and_only_it_is_cleaned():
    """The real leak: two ranks under mpirun, SIGKILLed.  While they run their segment is not
    stale even with no age limit; once they are dead it is, and cleaning removes it.  Only the
    segment this run made is touched (others' in /dev/shm are left to their own cleaning)."""
    shm = Path("/dev/shm")
    if not shm.is_dir():
        pytest.skip("no /dev/shm")
    before = set(shm.glob("mpich_*"))
    cmd = [str(_runtime.executable("mpirun")), "-np", "2", sys.executable, "-c", RANKS]
    job = subprocess.Popen(cmd, env=_runtime.subprocess_env(), stdout=subprocess.PIPE, text=True,
                           start_new_session=True)
    try:
        assert job.stdout.readline().strip() == "ready"
        mine = set(shm.glob("mpich_*")) - before
        assert mine, "MPICH made no segment for two local ranks"
        assert not mine & set(_runtime.stale_mpich_segments(shm, min_age=0))
    finally:
        os.killpg(job.pid, signal.SIGKILL)  # the job's own process group: mpirun, hydra and the ranks
        job.wait()
    # another ljworkflow process of the suite (xdist) may clean them as stale at any moment: a
    # segment is judged while it exists, and one gone was removed by that cleaning, not mapped
    def settled():
        stale = set(_runtime.stale_mpich_segments(shm, min_age=0))
        return all(p in stale or not p.exists() for p in mine)

    deadline = time.time() + 10
    while time.time() < deadline and not settled():
        time.sleep(0.2)  # the ranks' exit after the group's SIGKILL
    assert settled()  # MPICH left them behind, unmapped: stale
    for p in mine:  # clean_mpich_segments removes the same list; here only this run's
        p.unlink(missing_ok=True)
