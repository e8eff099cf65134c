import os
import signal
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def run_dir(tmp_path):
    from ljworkflow.rundir import RunDirectory

    return RunDirectory.create(tmp_path / "run")


@pytest.fixture(scope="session")
def python_exe():
    return sys.executable


def pytest_configure(config):
    os.environ.setdefault("MPLBACKEND", "Agg")
    # the interruption tests send SIGINT to child jobs as a user's Ctrl-C would; a pytest run in
    # the background of a script (`make test &`) starts with SIGINT ignored and its children
    # inherit that, so the jobs ran on to the end (returncode 0).  A Python handler here is
    # reset to the default in the children, which then take Ctrl-C as a terminal would give it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
