"""The main job end to end (the README's first command, smaller): fill -> drop -> skin -> mesh -> render."""

import json
import math

from ljworkflow.cli import main
from ljworkflow.rundir import read_status


def test_demo_end_to_end(tmp_path):
    out = tmp_path / "demo"
    size, tolerance = 6e-3, 1.5e-3
    assert main(["demo", "--out", str(out), "--size", str(size), "--surface-tolerance", str(tolerance),
                 "--shape", "ball"]) == 0
    assert read_status(out)["status"] == "complete"
    for sub in ("fill", "drop", "drop-plastic", "compress"):
        assert read_status(out / sub)["status"] == "complete"
    s = json.loads((out / "summary.json").read_text())
    ball = 4 / 3 * math.pi * size**3
    # the dilated skin mesh of the dropped, recovered ball encloses the ball's volume to a
    # few per cent (surface resolution is one skin particle diameter on a 6-radius ball)
    assert s["final_mesh"]["watertight"] is True
    assert abs(s["final_mesh"]["volume_m3"] / ball - 1) < 0.08, s["final_mesh"]
    # the ball survives the drop whole and keeps its volume (paper §4.1.2) to 2 %
    assert s["drop"]["intact_fraction"] == 1.0 and s["drop"]["volume_change_max_after_settle"] < 0.02
    assert 0 < s["skin_particles"] < s["particles"]
    assert (out / "figure5.png").stat().st_size > 10_000 and (out / "drop.gif").exists()
    # frames of the drop carry SI times: step x the scene's SI time step
    from ljworkflow.rundir import read_manifest
    from ljworkflow.trajectory import Trajectory

    frame = Trajectory(out / "drop")[1]
    assert frame.timestep > 0
    assert abs(frame.time - frame.timestep * read_manifest(out / "drop")["derived"]["dt"]) < 1e-12 * frame.time
    # the report: one self-contained file with both states' figures, the measured modulus, the
    # renders and both drops embedded
    report = (out / "report.html").read_text()
    assert report.count('src="data:image/png;base64,') >= 2 and report.count('src="data:image/gif;base64,') == 2
    assert "released" in report and "Young modulus from the plates" in report and "Speed against accuracy" in report
    # the plan: its fill is the demo's, judged on the released object against the tolerance
    v = s["plan_verified"]
    fill_manifest = read_manifest(out / "fill")
    assert v["particles"] == fill_manifest["natoms"] == s["particles"]
    assert v["surface_error"] == fill_manifest["accuracy_released"]["coverage"]["p99"] * fill_manifest["plan"]["radii"][0]
    assert ("tolerance met" if v["tolerance_met"] else "tolerance missed") in report and "ljw plan" in report
    s_plastic = s["drop_plastic"]
    assert s_plastic["regime"] != "elastic" or s_plastic["recovery_rmsd_ratio"] > s["drop"]["recovery_rmsd_ratio"]
    # refuses to overwrite a complete demo unless told
    assert main(["demo", "--out", str(out)]) == 2
