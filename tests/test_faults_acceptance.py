"""A fill that misses an accuracy figure says so: ``accepted: false`` and what was missed in
``ljw status``, the last line of ``ljw fill``, and its exit code (3 unless ``--accept-missed``)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from ljworkflow import _runtime
from ljworkflow.cli import fill as fill_cli
from ljworkflow.cli import main
from ljworkflow.rundir import RunDirectory, acceptance_of, missed_figures, read_status

HELD = dict(misses=["deep hole 2.251 r > 2.2 r"])
RELEASED = dict(misses=["surface coverage p99 0.901 r > 0.75 r", "the release moves the object by 0.59 r RMS"])


def test_missed_figures_are_the_released_objects_where_there_is_one():
    assert missed_figures(HELD, RELEASED) == RELEASED["misses"]
    assert missed_figures(HELD, None) == HELD["misses"]
    assert missed_figures(dict(misses=[]), dict(misses=[])) == []
    assert missed_figures(None, None) == []


def test_acceptance_of_a_manifest_as_written_or_from_its_figures():
    assert acceptance_of(dict(accepted=False, missed=["x"])) == dict(accepted=False, missed=["x"])
    # a manifest written before `accepted` existed: judged from its figures
    assert acceptance_of(dict(accuracy=HELD)) == dict(accepted=False, missed=HELD["misses"])
    assert acceptance_of(dict(accuracy=dict(misses=[]), accuracy_released=dict(misses=[]))) == dict(accepted=True,
                                                                                                    missed=[])
    assert acceptance_of(dict(kind="scene")) == {}


def _complete_fill(path, held, released):
    rd = RunDirectory.create(path)
    rd.begin("fill", {})
    rd.set_status("complete", accuracy=held, accuracy_released=released)
    return rd.path


def test_status_of_a_complete_fill_that_missed_says_accepted_false_and_what(tmp_path, capsys):
    d = _complete_fill(tmp_path / "f", HELD, RELEASED)
    st = read_status(d)
    assert st["status"] == "complete" and st["accepted"] is False and st["missed"] == RELEASED["misses"]
    assert main(["status", str(d)]) == 0  # complete is complete: the state, not the verdict
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("complete")
    assert "  accepted     false" in out
    assert [line.split(None, 1)[1] for line in out if line.startswith("  missed")] == RELEASED["misses"]
    assert main(["status", "--json", str(d)]) == 0
    assert json.loads(capsys.readouterr().out)["accepted"] is False
    ok = _complete_fill(tmp_path / "g", dict(misses=[]), dict(misses=[]))
    assert read_status(ok)["accepted"] is True


def _fake_fill(run_dir, held, released):
    """What fill.fill returns, as far as ljw fill reads it."""
    acc = dict(per_layer=[10], packing_fraction=0.6, centres_outside=0, deep_hole=dict(max=1.5),
               coverage=dict(p99=0.5), outer_gap=dict(max=0.1))
    return SimpleNamespace(model=[0] * 10, run_dir=run_dir, accuracy=dict(acc, **held),
                           accuracy_released=dict(acc, **released, release=dict(rms_displacement=0.1, rg_change=0.001)))


@pytest.mark.parametrize("released, flags, rc", [
    (RELEASED, [], fill_cli.MISSED_EXIT),
    (RELEASED, ["--accept-missed"], 0),
    (dict(misses=[]), [], 0),
])
def test_ljw_fill_exit_code_and_last_line(monkeypatch, tmp_path, capsys, released, flags, rc):
    from ljworkflow import fill as F

    desc = tmp_path / "ball.toml"
    desc.write_text("length_unit = 0.001\n[shape]\nsphere = {center = [0, 0, 0], radius = 7}\n")
    monkeypatch.setattr(F, "fill", lambda *a, **k: _fake_fill(tmp_path / "out", HELD, released))
    monkeypatch.setattr(_runtime, "clean_mpich_segments", lambda: [])  # the real /dev/shm is not this test's
    for quiet in ([], ["--quiet"]):
        assert main(["fill", str(desc), "--radius", "0.001", "--out", str(tmp_path / "out"), *quiet, *flags]) == rc
        last = (capsys.readouterr().out.strip().splitlines() or [""])[-1]
        if released["misses"]:
            assert last.startswith("ljw fill: complete, not accepted: 2 accuracy figure(s) missed")
            assert ("--accept-missed to accept" in last) == (rc != 0)
        else:
            assert last.startswith("ljw fill: complete, accepted") if not quiet else last == ""


def test_fill_help_states_the_exit_code(capsys):
    with pytest.raises(SystemExit):
        main(["fill", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--accept-missed" in text and f"exit {fill_cli.MISSED_EXIT}" in text


def test_a_walled_one_layer_fill_whose_release_misses_points_to_the_crystal(monkeypatch, tmp_path, capsys):
    """The release's own miss (it moved the object) on a one-layer growth fill: ljw fill says which
    method would not move (before its last line, which stays the status); not for a crystal."""
    from ljworkflow import fill as F

    desc = tmp_path / "ball.toml"
    desc.write_text("length_unit = 0.001\n[shape]\nsphere = {center = [0, 0, 0], radius = 7}\n")
    moved = dict(misses=["the release moves the object by 0.90 r RMS"])
    res = _fake_fill(tmp_path / "out", HELD, moved)
    res.accuracy_released["release"]["misses"] = moved["misses"]
    monkeypatch.setattr(F, "fill", lambda *a, **k: res)
    monkeypatch.setattr(_runtime, "clean_mpich_segments", lambda: [])
    for method, hint in (("growth", True), ("crystal", False)):
        main(["fill", str(desc), "--radius", "0.001", "--method", method, "--out", str(tmp_path / "out")])
        lines = capsys.readouterr().out.strip().splitlines()
        assert any("--method crystal" in ln and ln.startswith("ljw fill: hint") for ln in lines) == hint
        assert lines[-1].startswith("ljw fill: complete, not accepted")
