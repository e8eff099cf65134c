"""A fill stopped by Ctrl-C says so and loses nothing it claimed: status ``interrupted`` (not
``failed``), exit 130, a message saying how to go on (a fill keeps no restart files: ``--resume``
runs it again from its first round in the same directory)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from ljworkflow.rundir import read_manifest, read_status

BALL = "length_unit = 0.001\n[shape]\nsphere = {center = [0, 0, 0], radius = 12}\n"


def _ljw(*args):
    return [sys.executable, "-m", "ljworkflow.cli", *args]


def test_sigint_during_the_growth_leaves_an_interrupted_fill_that_fills_again(tmp_path):
    shape = tmp_path / "ball.toml"
    shape.write_text(BALL)
    out = tmp_path / "fill"
    # ~30k particles: many seconds of growth, stopped a moment after LAMMPS starts
    proc = subprocess.Popen(_ljw("fill", str(shape), "--radius", "0.0006", "--out", str(out), "--quiet"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    log = out / "log.fill.lammps"
    while not (log.exists() and log.stat().st_size > 0) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    assert proc.poll() is None, "the fill ended before it could be interrupted: make it bigger"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "--resume" in err and "restart file" not in err, err
    man = read_manifest(out)
    assert man["status"] == "interrupted" and "--resume" in man["error"], man
    assert read_status(out)["status"] == "interrupted"
    assert not (out / "object.data").exists()  # nothing looks complete
    # --resume fills it again into the same directory, saying why from the start (a coarser one: quick)
    again = subprocess.run(_ljw("fill", str(shape), "--radius", "0.003", "--out", str(out), "--resume",
                                "--accept-missed"), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "keeps no restart files" in again.stderr and read_manifest(out)["status"] == "complete"
    done = subprocess.run(_ljw("fill", str(shape), "--radius", "0.003", "--out", str(out), "--resume",
                               "--accept-missed"), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "complete already" in done.stdout, done.stderr
    none = subprocess.run(_ljw("fill", str(shape), "--radius", "0.003", "--out", str(tmp_path / "none"),
                               "--resume"), capture_output=True, text=True, timeout=300)
    assert none.returncode == 2 and "holds no fill to resume" in none.stderr
