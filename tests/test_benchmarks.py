"""The benchmarks' shared CSV / meta.json helpers (no measurement)."""

import json
import os

import pytest

import benchmarks as B


@pytest.fixture
def results(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "RESULTS", tmp_path)
    return tmp_path


def test_meta_cores_are_the_ones_this_process_may_use(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)  # e.g. taskset -c 0
    assert B.meta()["cores"] == 1
    monkeypatch.delattr(os, "sched_getaffinity", raising=False)  # no affinity API: the machine's count
    assert B.meta()["cores"] == os.cpu_count()


def test_write_csv_info_cannot_replace_machine_meta(results):
    with pytest.raises(ValueError, match="cores"):
        B.write_csv("x", [{"a": 1}], {"cores": 1})
    assert not (results / "x.csv").exists() and not (results / "x.meta.json").exists()
    B.write_csv("x", [{"a": 1}], {"threads": 1})
    m = json.loads((results / "x.meta.json").read_text())
    assert m["cores"] == B.available_cores() and m["threads"] == 1


def test_pair_speed_records_machine_cores_and_its_threads(results, monkeypatch):
    from benchmarks import pair_speed

    row = dict(pot="12-6", config="lj/cut", ratio_lj_cut=1.0, force_error=1e-9)
    monkeypatch.setattr(pair_speed, "speed", lambda *a: [row])
    monkeypatch.setattr(pair_speed, "chart", lambda: None)
    pair_speed.main(["--parts", "speed", "--repeats", "1"])
    m = B.read_meta("pair_speed")
    assert m["cores"] == B.meta()["cores"] and m.get("threads") == 1  # was cores: 1 on a 2-core machine
