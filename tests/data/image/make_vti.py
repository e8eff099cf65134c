"""How the .vti fixtures were written: VTK's own XML writer (vtk 9.7.2, not a dependency of the
package; run once with it installed), and VTK's own voxel centres for the reader's test.

    python tests/data/image/make_vti.py
"""

from pathlib import Path

import numpy as np
import vtk
from vtk.util import numpy_support as ns

HERE = Path(__file__).parent
i, j, k = np.meshgrid(np.arange(7), np.arange(5), np.arange(4), indexing="ij")
labels = ((i + 2 * j + 3 * k) % 4).astype(np.int16)  # asymmetric: an axis mix-up shows
np.save(HERE / "vti_labels.npy", labels)
for kind in ("point", "cell"):
    im = vtk.vtkImageData()
    im.SetDimensions(*(np.array(labels.shape) + (kind == "cell")))
    im.SetSpacing(0.5, 0.75, 1.25)
    im.SetOrigin(1.0, -2.0, 3.0)
    im.SetDirectionMatrix(0, -1, 0, 1, 0, 0, 0, 0, 1)
    arr = ns.numpy_to_vtk(labels.ravel(order="F"), deep=True)
    arr.SetName("labels")
    (im.GetPointData() if kind == "point" else im.GetCellData()).SetScalars(arr)
    for name, mode, zlib in [("ascii", "Ascii", False), ("binary", "Binary", False), ("binary_zlib", "Binary", True),
                             ("appended_raw", "Appended", False), ("appended_zlib", "Appended", True)]:
        w = vtk.vtkXMLImageDataWriter()
        w.SetInputData(im)
        w.SetFileName(str(HERE / f"{kind}_{name}.vti"))
        getattr(w, f"SetDataModeTo{mode}")()
        if mode == "Appended":  # raw bytes after the XML
            w.EncodeAppendedDataOff()
        w.SetCompressorTypeToZLib() if zlib else w.SetCompressorTypeToNone()
        w.Write()
    centres = np.empty((*labels.shape, 3))
    for a, b, c in np.ndindex(labels.shape):
        if kind == "point":
            centres[a, b, c] = im.GetPoint(im.ComputePointId((a, b, c)))
        else:
            cell = im.GetCell(im.ComputeCellId((a, b, c)))
            centres[a, b, c] = ns.vtk_to_numpy(cell.GetPoints().GetData()).mean(axis=0)
    np.save(HERE / f"vti_{kind}_centres.npy", centres)
