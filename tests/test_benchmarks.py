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


def test_read_csv_types_each_column_as_a_whole(results):
    B.write_csv("t", [dict(n=1, per_layer="9364", edge="max", ok=True, note=""),
                      dict(n=2.5, per_layer="5102 576", edge=10.0, ok=False, note="x"),
                      dict(n="", per_layer="5367 495 8", edge=14.0, ok="", note="")])
    rows = B.read_csv("t")
    assert [r["per_layer"] for r in rows] == ["9364", "5102 576", "5367 495 8"]  # one layer: not 9364.0
    assert [r["edge"] for r in rows] == ["max", "10.0", "14.0"]
    assert [r["n"] for r in rows] == [1.0, 2.5, None] and isinstance(rows[0]["n"], float)
    assert [r["ok"] for r in rows] == [True, False, None]
    assert [r["note"] for r in rows] == [None, "x", None]



def test_regime_map_legend_covers_no_point_or_label(monkeypatch):
    import numpy as np
    from matplotlib.transforms import Bbox

    from benchmarks import regime_map

    figs = []
    monkeypatch.setattr(regime_map, "save_figure", lambda fig, name: figs.append(fig))
    regime_map.chart()
    fig = figs[0]
    try:
        fig.tight_layout()
        fig.canvas.draw()
        (ax,) = fig.axes
        box = ax.get_legend().get_window_extent()
        marks = []  # each marker's square in pixels (scatter size s is the area in points^2)
        for c in ax.collections:
            half = np.sqrt(c.get_sizes()[0]) / 2 * fig.dpi / 72
            marks += [Bbox.from_extents(x - half, y - half, x + half, y + half)
                      for x, y in ax.transData.transform(c.get_offsets())]
        assert len(marks) == 25 + 2  # the map and the two built-in scenes
        assert [m.bounds for m in marks if box.overlaps(m)] == []
        labels = [t for t in ax.texts if box.overlaps(t.get_window_extent())]
        assert [t.get_text() for t in labels] == []
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
