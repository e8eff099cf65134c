"""Label volumes (issue 29): each format's voxel centres where the file puts them, one label's
closed surface holding voxel count x voxel volume, and refusals that name the problem."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import manifold3d
import nibabel as nib
import numpy as np
import pytest
import tifffile
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from ljworkflow import shapes as S
from ljworkflow.cli import fill as fill_cli
from ljworkflow.cli import main
from ljworkflow.errors import InvalidInput

DATA = Path(__file__).parent / "data" / "image"


def ellipsoid_labels(spacing, axes=(6e-3, 4.5e-3, 3.5e-3), label=1):
    """(ni, nj, nk) uint8: ``label`` inside the ellipsoid of semi-axes ``axes`` (m) centred in the
    volume, two empty voxels around it, voxel centres at index x ``spacing``."""
    n = [int(np.ceil(2 * a / s)) + 4 for a, s in zip(axes, spacing)]
    g = np.meshgrid(*[(np.arange(k) - (k - 1) / 2) * s for k, s in zip(n, spacing)], indexing="ij")
    return (sum((x / a) ** 2 for x, a in zip(g, axes)) <= 1).astype(np.uint8) * label


def test_npy_voxel_centres_are_index_times_spacing(tmp_path):
    lab = ellipsoid_labels((0.6e-3, 0.6e-3, 1.25e-3))
    np.save(tmp_path / "a.npy", lab)
    v = S.read_label_volume(tmp_path / "a.npy", spacing=(0.6e-3, 0.6e-3, 1.25e-3))
    assert np.array_equal(v.labels, lab) and np.array_equal(v.affine, np.diag([0.6e-3, 0.6e-3, 1.25e-3, 1.0]))
    assert v.voxel_volume == pytest.approx(0.6e-3 * 0.6e-3 * 1.25e-3, rel=1e-15)


@pytest.mark.parametrize("spacing", [(0.5e-3,) * 3, (0.6e-3, 0.6e-3, 1.25e-3)])
def test_the_surface_holds_the_voxels_volume_and_the_ellipsoid(tmp_path, spacing):
    """Marching cubes loses 0.6 % (0.5 mm) and 1.6 % (0.6 x 0.6 x 1.25 mm) of the voxels' volume; the
    smoothed and shifted surface holds it to 2e-4, and lies within a voxel of the true ellipsoid."""
    np.save(tmp_path / "e.npy", ellipsoid_labels(spacing))
    shape = S.image_shape(tmp_path / "e.npy", 1, spacing)
    src = shape.source
    assert src["voxels_volume"] == pytest.approx(src["voxels"] * math.prod(spacing), rel=1e-12)
    assert src["marching_cubes_volume"] < 0.995 * src["voxels_volume"]  # what the shift is for
    assert shape.volume == pytest.approx(src["voxels_volume"], rel=2e-4)
    assert shape.volume == pytest.approx(4 / 3 * math.pi * 6e-3 * 4.5e-3 * 3.5e-3, rel=0.035)  # voxelisation
    assert shape.bodies == 1 and shape.mesh.is_watertight and shape.repairs == ()
    n = np.array(ellipsoid_labels(spacing).shape)
    p = shape.mesh.vertices - (n - 1) / 2 * np.array(spacing)
    a = np.array((6e-3, 4.5e-3, 3.5e-3))
    F = np.sqrt(((p / a) ** 2).sum(axis=1))
    dist = (F - 1) * F / np.linalg.norm(p / a**2, axis=1)  # first-order distance to the ellipsoid
    assert np.abs(dist).max() < max(spacing)


def test_nifti_surface_is_the_affine_image_of_the_index_surface(tmp_path):
    """A mirroring, rotating, shifting NIfTI affine in mm: the surface is the npy surface moved by
    that affine (metres), to round-off -- no axis swapped, no unit lost, outward faces."""
    lab = ellipsoid_labels((0.5e-3,) * 3)[:, :-3]  # asymmetric: a cut ellipsoid
    rot = Rotation.from_euler("xyz", [20, -35, 50], degrees=True).as_matrix() @ np.diag([-1.0, 1.0, 1.0])
    affine = np.eye(4)
    affine[:3, :3] = 0.8 * rot
    affine[:3, 3] = [-40.0, 12.5, 7.0]
    img = nib.Nifti1Image(lab.astype(np.int16), affine)
    img.header.set_xyzt_units("mm")
    nib.save(img, tmp_path / "a.nii.gz")
    affine = nib.load(tmp_path / "a.nii.gz").affine  # as stored: float32
    v = S.read_label_volume(tmp_path / "a.nii.gz")
    assert np.array_equal(v.affine[:3], affine[:3] * 1e-3)
    assert np.allclose(v.spacing, 0.8e-3, rtol=1e-7)
    mesh = S.image_shape(tmp_path / "a.nii.gz", 1).mesh
    np.save(tmp_path / "a.npy", lab)
    ref = S.image_shape(tmp_path / "a.npy", 1, (0.8e-3,) * 3).mesh
    moved = ref.vertices @ (affine[:3, :3] / 0.8).T + affine[:3, 3] * 1e-3
    assert len(mesh.vertices) == len(moved)
    assert cKDTree(moved).query(mesh.vertices)[0].max() < 1e-9  # 1e-6 voxel: float32 round-off
    assert mesh.volume == pytest.approx(ref.volume, rel=1e-6) and mesh.volume > 0


def test_tiff_stack_spacing_from_imagej_metadata_and_resolution_tags(tmp_path):
    lab = ellipsoid_labels((0.6e-3, 0.6e-3, 1.25e-3))  # (x, y, z)
    tifffile.imwrite(tmp_path / "a.tif", np.transpose(lab, (2, 1, 0)), imagej=True,
                     resolution=(1 / 0.6, 1 / 0.6), metadata={"spacing": 1.25, "unit": "mm", "axes": "ZYX"})
    v = S.read_label_volume(tmp_path / "a.tif")
    assert np.array_equal(v.labels, lab)
    assert np.allclose(v.spacing, [0.6e-3, 0.6e-3, 1.25e-3], rtol=1e-6)  # the tags are rationals
    assert np.allclose(v.affine[:3, 3], 0.0)
    tifffile.imwrite(tmp_path / "bare.tif", np.transpose(lab, (2, 1, 0)))
    with pytest.raises(InvalidInput, match="does not say its voxel size.*--spacing"):
        S.read_label_volume(tmp_path / "bare.tif")
    given = S.read_label_volume(tmp_path / "bare.tif", spacing=(1e-3, 2e-3, 3e-3))
    assert np.array_equal(given.spacing, [1e-3, 2e-3, 3e-3])


@pytest.mark.parametrize("name", sorted(p.name for p in DATA.glob("*.vti")))
def test_vti_written_by_vtk_reads_to_vtks_own_centres(name):
    """VTK 9.7's writer (ascii, base64, zlib, raw appended; point and cell data; a rotated
    Direction): the labels and each voxel's centre as VTK places it (points; cell centroids)."""
    v = S.read_label_volume(DATA / name)
    lab = np.load(DATA / "vti_labels.npy")
    assert np.array_equal(v.labels, lab)
    ref = np.load(DATA / f"vti_{name.split('_')[0]}_centres.npy")
    ijk = np.stack(np.meshgrid(*[np.arange(n) for n in lab.shape], indexing="ij"), axis=-1)
    assert np.abs(ijk @ v.affine[:3, :3].T + v.affine[:3, 3] - ref).max() < 1e-12
    assert np.allclose(S.read_label_volume(DATA / name, scale=1e-3).affine[:3], v.affine[:3] * 1e-3, atol=1e-18)


def test_an_absent_label_lists_the_labels_present(tmp_path):
    lab = ellipsoid_labels((0.5e-3,) * 3, label=3)
    lab[:2, :2, :2] = 7
    np.save(tmp_path / "a.npy", lab)
    with pytest.raises(InvalidInput, match=r"label = 4.*labels present \(voxels\): \{3: \d+, 7: 8\}"):
        S.image_shape(tmp_path / "a.npy", 4, (0.5e-3,) * 3)
    with pytest.raises(InvalidInput, match=r"holds labels \[3, 7\]: choose one"):
        S.image_shape(tmp_path / "a.npy", None, (0.5e-3,) * 3)
    np.save(tmp_path / "empty.npy", np.zeros((5, 5, 5), np.uint8))
    with pytest.raises(InvalidInput, match="none but the background 0"):
        S.image_shape(tmp_path / "empty.npy", 1, (0.5e-3,) * 3)


def test_one_voxel_label_is_refused_with_where(tmp_path):
    lab = np.zeros((6, 6, 6), np.int32)
    lab[2, 3, 4] = 5
    np.save(tmp_path / "a.npy", lab)
    with pytest.raises(InvalidInput, match=r"a single voxel \(at \(2, 3, 4\)\)"):
        S.image_shape(tmp_path / "a.npy", 5, (1e-3,) * 3)


def test_a_label_cut_by_the_border_is_closed_there_and_reported(tmp_path):
    """A block of 6 x 5 x 4 voxels on the i = 0 face: a closed surface holding its voxels' volume,
    the cut in the shape's repairs and the manifest's source."""
    lab = np.zeros((10, 9, 8), np.uint8)
    lab[0:6, 2:7, 2:6] = 1
    np.save(tmp_path / "a.npy", lab)
    shape = S.image_shape(tmp_path / "a.npy", 1, (1e-3, 1e-3, 2e-3))
    assert shape.mesh.is_watertight and shape.volume == pytest.approx(120 * 2e-9, rel=1e-3)
    assert any("touches the image border (20 voxels on i = 0, the first slice)" in r for r in shape.repairs)
    assert shape.source["warnings"] == [r for r in shape.repairs if "border" in r] and len(shape.repairs) == 1
    # closed at the first voxel's outer face, moved out 0.19 voxel by the shift that restores the volume the
    # block's rounded edges lost
    assert shape.bounds[0][0] == pytest.approx(-0.5e-3, abs=0.25e-3)


def test_image_values_that_are_not_labels_are_refused(tmp_path):
    lab = ellipsoid_labels((0.5e-3,) * 3).astype(np.float32)
    np.save(tmp_path / "whole.npy", lab * 2)  # a float label map with whole values is a label map
    assert S.image_shape(tmp_path / "whole.npy", 2, (0.5e-3,) * 3).source["label"] == 2
    lab[3, 4, 5] = 0.37
    np.save(tmp_path / "ct.npy", lab)
    with pytest.raises(InvalidInput, match=r"1 voxels not whole numbers, e.g. 0.37.* at voxel \(3, 4, 5\).*segment it"):
        S.read_label_volume(tmp_path / "ct.npy", (0.5e-3,) * 3)
    np.save(tmp_path / "slice.npy", np.ones((8, 8), np.uint8))
    with pytest.raises(InvalidInput, match="a 2D image.*polygon"):
        S.read_label_volume(tmp_path / "slice.npy", (0.5e-3,) * 3)
    tifffile.imwrite(tmp_path / "page.tif", np.ones((8, 8), np.uint8))
    with pytest.raises(InvalidInput, match="a 2D image"):
        S.read_label_volume(tmp_path / "page.tif", (0.5e-3,) * 3)
    np.save(tmp_path / "one.npy", np.ones((8, 1, 8), np.uint8))
    with pytest.raises(InvalidInput, match="a 2D image"):
        S.read_label_volume(tmp_path / "one.npy", (0.5e-3,) * 3)


def test_npy_needs_its_spacing_and_bad_spacings_are_named(tmp_path):
    np.save(tmp_path / "a.npy", ellipsoid_labels((0.5e-3,) * 3))
    with pytest.raises(InvalidInput, match=r"a .npy holds no voxel size.*--spacing SX SY SZ"):
        S.read_shape(tmp_path / "a.npy", label=1)
    for bad in [(1e-3, 1e-3), (1e-3, 0.0, 1e-3), (1e-3, math.nan, 1e-3)]:
        with pytest.raises(InvalidInput, match="three voxel edges"):
            S.read_label_volume(tmp_path / "a.npy", bad)
    with pytest.raises(InvalidInput, match="does not exist"):
        S.read_label_volume(tmp_path / "none.nii.gz")
    assert S.read_shape(tmp_path / "a.npy", label=1, spacing=(0.5e-3,) * 3).source["voxels"] > 0


def test_a_real_mri_label_volume_nibabel_ships(tmp_path):
    """nibabel's bundled MRI (2 mm voxels, a mirroring LAS affine), segmented by
    examples/mri_label.py: one closed, outward body holding its voxels' volume (to 1e-3), cut by
    the field of view on all six faces and saying so."""
    spec = importlib.util.spec_from_file_location("mri_label", Path(__file__).parent.parent / "examples/mri_label.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    path = example.head_label(tmp_path)
    v = S.read_label_volume(path)
    assert np.linalg.det(v.affine[:3, :3]) < 0 and np.allclose(v.spacing, 2e-3)
    shape = S.image_shape(path, 1)
    assert shape.bodies == 1 and shape.mesh.is_watertight
    assert shape.volume == pytest.approx(shape.source["voxels"] * 8e-9, rel=1e-3)
    assert not any("invert" in r for r in shape.repairs)  # the mirror's faces were turned outward
    assert sorted(w.split(" voxels on ")[1][:1] for w in shape.source["warnings"]) == list("iijjkk")
    lo, hi = shape.bounds  # the scan's box, corners from the affine (x mirrored), to a voxel
    corners = np.array([[0, 0, 0], [32, 40, 24]]) @ v.affine[:3, :3].T + v.affine[:3, 3]
    assert np.allclose(lo, corners.min(0) - 1e-3, atol=2e-3) and np.allclose(hi, corners.max(0) + 1e-3, atol=2e-3)


def test_one_object_per_label_each_holding_its_voxels(tmp_path, monkeypatch):
    """An ellipsoid split across i into labels 1 and 2: two surfaces, each holding its own voxels'
    volume; surfaced each on its own, they overlap at their interface by 0.05 voxel x its area
    (measured 0.052 at 0.5 mm, 0.106 at 0.6 x 0.6 x 1.25 mm) -- not the shared interface of one
    object of several materials.  ``ljw fill --label 1 2`` fills each into OUT/label_K."""
    sp = (0.5e-3,) * 3
    lab = ellipsoid_labels(sp).astype(np.int16)
    n = lab.shape[0]
    lab[(lab == 1) & (np.arange(n)[:, None, None] >= n // 2)] = 2
    np.save(tmp_path / "two.npy", lab)
    shapes = S.image_shapes(tmp_path / "two.npy", None, sp)
    assert list(shapes) == [1, 2]
    for k, shape in shapes.items():
        assert shape.source["voxels"] == int((lab == k).sum())
        assert shape.volume == pytest.approx(shape.source["voxels_volume"], rel=2e-4)
    a, b = (manifold3d.Manifold(manifold3d.Mesh(np.asarray(s.mesh.vertices, np.float32),
                                                np.asarray(s.mesh.faces, np.uint32))) for s in shapes.values())
    interface = (lab[n // 2 - 1] == 1).sum() * sp[1] * sp[2]
    assert 0.01 < (a ^ b).volume() / (interface * sp[0]) < 0.1

    calls = []
    monkeypatch.setattr(fill_cli, "_fill", lambda args, shape, out: calls.append((shape.source["label"], out)) or 0)
    assert main(["fill", str(tmp_path / "two.npy"), "--label", "2", "1", "--spacing", *map(str, sp),
                 "--radius", "1e-3", "--out", str(tmp_path / "run"), "--quiet"]) == 0
    assert calls == [(2, tmp_path / "run" / "label_2"), (1, tmp_path / "run" / "label_1")]
