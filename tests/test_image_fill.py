"""Filling one label of a label volume (issue 29): ``ljw fill IMAGE --label K --spacing ...``, the
released object against voxel count x voxel volume, anisotropic voxels turned through 90 degrees,
and the image's record in the manifest."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ljworkflow import fill as F
from ljworkflow import shapes as S
from ljworkflow.cli import main
from ljworkflow.surface import dilated_mesh

from test_image import ellipsoid_labels

#: CT-like anisotropic voxels, m
SPACING = (0.6e-3, 0.6e-3, 1.25e-3)
R = 0.5e-3


def test_label_fill_holds_the_voxels_volume_turns_alike_and_is_recorded(tmp_path):
    """One test, so that the fill (~25 s) runs once under xdist too.

    ``ljw fill ell.npy --label 2 --spacing 0.6e-3 0.6e-3 1.25e-3 --surface-completion`` (growth, ~520 particles): the
    released fill's dilated mesh within 1 % of voxel count x voxel volume (measured: released
    0.95, after the surface completion 0.9992; before the completion, two refills against offset
    surfaces took it 0.9525 -> 0.9876 -> 0.9966), the image's record in the manifest; the same
    image turned about i (voxels 0.6 x 1.25 x 0.6 mm) fills with the first fill's particle count
    within 1 %."""
    lab = ellipsoid_labels(SPACING, label=2)
    lab[:3, :3, :3] = 5  # another label, in a corner, not filled
    np.save(tmp_path / "ell.npy", lab)
    rc = main(["fill", str(tmp_path / "ell.npy"), "--label", "2", "--spacing", *map(str, SPACING), "--radius", str(R),
               "--method", "growth", "--surface-completion", "--accept-missed", "--quiet",
               "--out", str(tmp_path / "run")])
    assert rc == 0
    res = F.load_fill(tmp_path / "run")
    voxels = int((lab == 2).sum())
    target = voxels * np.prod(SPACING)
    assert dilated_mesh(res.released).volume == pytest.approx(target, rel=0.01)
    completion = res.accuracy_released["release"]["completion"]
    assert completion["start"] < 0.97 and completion["passes"][0]["deposited"] > 0  # what it is for

    src = json.loads((tmp_path / "run" / "manifest.json").read_text())["source"]
    assert src["image"] == str((tmp_path / "ell.npy").resolve()) and src["label"] == 2 and src["voxels"] == voxels
    assert src["voxel_volume"] == pytest.approx(np.prod(SPACING), rel=1e-12)
    assert src["spacing"] == pytest.approx(list(SPACING), rel=1e-12)
    assert src["voxels_volume"] == pytest.approx(target, rel=1e-12) and src["warnings"] == []

    np.save(tmp_path / "rot.npy", np.rot90(lab, axes=(1, 2)))
    shape = S.image_shape(tmp_path / "rot.npy", 2, (SPACING[0], SPACING[2], SPACING[1]))
    assert shape.volume == pytest.approx(target, rel=1e-3)
    turned = F.fill(shape, R, 1, "growth", progress=False, samples=2000, out=tmp_path / "turned")
    assert len(turned.model) == pytest.approx(len(res.model), rel=0.01)


def test_cli_refuses_an_npy_without_spacing_and_label_options_on_a_mesh(tmp_path, capsys):
    np.save(tmp_path / "a.npy", ellipsoid_labels(SPACING))
    assert main(["fill", str(tmp_path / "a.npy"), "--radius", str(R), "--out", str(tmp_path / "x")]) == 2
    assert "a .npy holds no voxel size" in capsys.readouterr().err
    (tmp_path / "s.toml").write_text('[shape]\nsphere = {center = [0, 0, 0], radius = 0.005}\n')
    assert main(["fill", str(tmp_path / "s.toml"), "--label", "1", "--radius", str(R),
                 "--out", str(tmp_path / "y")]) == 2
    assert "for label volumes only" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
