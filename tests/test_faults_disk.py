"""A full disk while a scene writes its dump: the run says how it ended (status ``failed`` with
LAMMPS's own message, exit 2, no traceback), because the run directory keeps space for its
manifest while a job runs (``rundir.RESERVE``)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys

import pytest

from ljworkflow.errors import RunDirectoryError
from ljworkflow.rundir import RESERVE, RESERVE_BYTES, RunDirectory, read_manifest, read_status


@pytest.fixture
def small_disk(tmp_path):
    """A 400 KiB tmpfs (root only): the built-in drop's dump fills it within its first frames."""
    d = tmp_path / "disk"
    d.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(d)],
                                           capture_output=True).returncode != 0:
        pytest.skip("needs root to mount a small tmpfs")
    yield d
    subprocess.run(["umount", str(d)], check=False)


def test_a_scene_on_a_full_disk_fails_clearly_and_says_so_in_its_manifest(small_disk):
    out = small_disk / "drop"
    p = subprocess.run([sys.executable, "-m", "ljworkflow.cli", "run", "drop-elastic", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert "No space left on device" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert "ljw run --resume" in p.stderr  # what to do once there is space
    man = read_manifest(out)
    assert man["status"] == "failed" and "No space left on device" in man["error"], man
    assert read_status(out)["status"] == "failed"
    assert not (out / RESERVE).exists()  # spent on the last status, or removed when the job ended
    # with space again, the run resumes and ends complete, its earlier error kept as history only
    subprocess.run(["mount", "-o", "remount,size=16m", str(small_disk)], check=True)
    p = subprocess.run([sys.executable, "-m", "ljworkflow.cli", "run", "--resume", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    man = read_manifest(out)
    assert man["status"] == "complete" and "error" not in man and "No space" in man["previous_error"]


def test_the_reserve_lives_while_the_job_runs(tmp_path, monkeypatch):
    rd = RunDirectory.create(tmp_path / "run")
    rd.begin("scene", {})
    assert (rd.path / RESERVE).stat().st_size == RESERVE_BYTES
    # a manifest write that finds the disk full frees the reserve and writes again
    import ljworkflow.rundir as rundir

    real, calls = rundir.atomic_write_json, []

    def full_once(path, obj):
        calls.append(path)
        if len(calls) == 1:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, obj)

    monkeypatch.setattr(rundir, "atomic_write_json", full_once)
    rd.update(step=5)
    assert len(calls) == 2 and read_manifest(rd.path)["step"] == 5 and not (rd.path / RESERVE).exists()
    # with no reserve left, a clear error naming the fix
    calls.clear()
    with pytest.raises(RunDirectoryError, match="free space"):
        rd.update(step=6)
    monkeypatch.setattr(rundir, "atomic_write_json", real)
    rd.set_status("complete")
    assert not (rd.path / RESERVE).exists() and read_manifest(rd.path)["step"] == 5


def test_a_field_may_have_any_name_even_drop(tmp_path):
    """The demo records its drop scene as ``drop``: the manifest's merge must not take it for its
    own argument (it did: a TypeError at the end of ``ljw demo``)."""
    rd = RunDirectory.create(tmp_path / "d")
    rd.set_status("failed", error="disk full")
    m = rd.set_status("complete", drop={"elastic": 1}, removed=[2])
    assert m["drop"] == {"elastic": 1} and m["removed"] == [2] and "error" not in m
    assert read_manifest(tmp_path / "d")["previous_error"] == "disk full"
