import os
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
