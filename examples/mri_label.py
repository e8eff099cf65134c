"""A label volume from a real MRI that nibabel ships (its test data ``anatomical.nii``: 33 x 41 x
25 voxels of 2 mm, a mirroring LAS affine), segmented here by Otsu's threshold, its largest
connected part, holes filled; saved as ``head_label.nii.gz`` (label 1) with the scan's affine.

    python examples/mri_label.py OUT_DIR
    ljw fill OUT_DIR/head_label.nii.gz --label 1 --radius 3e-3 --release-corrections 1 --out OUT_DIR/fill

No installed package ships a segmentation (nibabel's ``standard.nii.gz`` is a 30-voxel test
pattern; scikit-image's 3D data download at run time), hence the threshold.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nibabel as nib
import numpy as np
from scipy import ndimage as ndi
from skimage.filters import threshold_otsu

#: the MRI that nibabel ships with its tests
SCAN = Path(nib.__file__).parent / "tests" / "data" / "anatomical.nii"


def head_label(out: Path) -> Path:
    """Write ``out/head_label.nii.gz`` (uint8, 1 inside) and return its path."""
    scan = nib.load(SCAN)
    intensity = np.asanyarray(scan.dataobj).astype(float)
    parts, n = ndi.label(intensity > threshold_otsu(intensity))
    largest = 1 + int(np.argmax(ndi.sum(np.ones_like(parts), parts, range(1, n + 1))))
    mask = ndi.binary_fill_holes(parts == largest)
    img = nib.Nifti1Image(mask.astype(np.uint8), scan.affine)
    img.header.set_xyzt_units("mm")
    out.mkdir(parents=True, exist_ok=True)
    nib.save(img, out / "head_label.nii.gz")
    return out / "head_label.nii.gz"


if __name__ == "__main__":
    print(head_label(Path(sys.argv[1] if len(sys.argv) > 1 else ".")))
