"""Objects from segmented 3D images (CT/MRI label volumes): the label volume, and one label's
closed surface as a :class:`~ljworkflow.geometry.mesh.Mesh` the fill takes.

A :class:`LabelVolume` holds whole-number labels ``(ni, nj, nk)`` and the affine that puts the
centre of voxel ``(i, j, k)`` at ``affine @ (i, j, k, 1)`` in metres -- the file's own
convention: NIfTI's affine (qform/sform, its spatial unit); ``origin + index x spacing``
otherwise (a TIFF stack's x, y, z are its columns, rows, pages; a ``.vti``'s point data sit on
its points, cell data mid-cell).

The surface (:func:`label_surface`): scikit-image's marching cubes at :data:`ISO_LEVEL` on the label's mask
padded by one empty voxel (closed where the label touches the image border), a light Taubin
smoothing (trimesh) of the staircase, then one shift along the vertex normals that brings the
enclosed volume to voxel count x voxel volume.  Why this and not a blurred mask or no
smoothing: see docs/design-notes.md (objects from images).
"""

from __future__ import annotations

import base64
import os
import re
import xml.etree.ElementTree as ET
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from skimage.measure import marching_cubes

from ..errors import InvalidInput
from .mesh import Mesh
from .mesh_check import check_mesh

#: file name endings read as label volumes
IMAGE_SUFFIXES = (".npy", ".nii", ".nii.gz", ".tif", ".tiff", ".vti")
#: the mask's level of the marching cubes: just under 0.5, as at 0.5 exactly the binary mask's
#: saddles tie with the level and Lewiner's cases meet in non-manifold edges (39 of 40 random
#: 12^3 masks, 6 edges on nibabel's MRI head); under it diagonal neighbours join (0 of 40)
ISO_LEVEL = 0.499
#: Taubin iterations of the label surface (lambda 0.5, mu -0.53): the staircase's steps go, the
#: shape's features of a few voxels stay (design notes)
TAUBIN_ITERATIONS = 20
#: metres per unit of the length units the formats name
_UNITS = {"m": 1.0, "meter": 1.0, "metre": 1.0, "cm": 1e-2, "centimeter": 1e-2, "mm": 1e-3, "millimeter": 1e-3,
          "micron": 1e-6, "um": 1e-6, "\u00b5m": 1e-6, "\\u00b5m": 1e-6, "micrometer": 1e-6, "nm": 1e-9,
          "inch": 0.0254}
_VTK_TYPES = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4", "UInt32": "u4",
              "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8"}


@dataclass(frozen=True, eq=False)
class LabelVolume:
    """A label volume and where its voxels are.

    Parameters
    ----------
    labels : (ni, nj, nk) int
        One whole-number label per voxel, 0 the background.
    affine : (4, 4) float
        Voxel index ``(i, j, k, 1)`` -> the voxel's centre in metres.
    path : str
        The file it was read from (``""`` if none).
    """

    labels: np.ndarray
    affine: np.ndarray
    path: str = ""

    @property
    def spacing(self) -> np.ndarray:
        """(3,) float: the voxel's edges along i, j, k, m."""
        return np.linalg.norm(self.affine[:3, :3], axis=0)

    @property
    def voxel_volume(self) -> float:
        """One voxel's volume, m^3."""
        return float(abs(np.linalg.det(self.affine[:3, :3])))

    def counts(self) -> dict:
        """``{label: voxel count}`` of every label present, the background 0 included."""
        values, n = np.unique(self.labels, return_counts=True)
        return {int(v): int(c) for v, c in zip(values, n)}


@dataclass(frozen=True, eq=False)
class LabelMesh(Mesh):
    """One label's closed surface (:func:`image_shape`): a :class:`Mesh` that remembers its image.

    Parameters
    ----------
    source : dict
        JSON-able: image path, label, voxel count, voxel volume (m^3), spacing (m), the surface's
        volume before its correction and the warnings (a label cut by the image border); the fill
        writes it into the manifest's ``source``.
    """

    source: dict | None = None


def image_suffix(path: str | os.PathLike) -> str | None:
    """The image suffix of ``path`` (``.nii.gz`` counted whole), or None for any other file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    str or None
    """
    name = Path(path).name.lower()
    return next((s for s in sorted(IMAGE_SUFFIXES, key=len, reverse=True) if name.endswith(s)), None)


def read_label_volume(path: str | os.PathLike, spacing=None, scale: float = 1.0) -> LabelVolume:
    """A label volume from ``.npy``, NIfTI (``.nii``, ``.nii.gz``), a TIFF stack or a VTK ``.vti``.

    Parameters
    ----------
    path : str or os.PathLike
    spacing : (3,) float, optional
        Voxel edges along i, j, k in metres; required for ``.npy`` and for a TIFF without
        resolution tags, and overrides the file's otherwise (NIfTI: its directions are kept).
    scale : float
        Metres per length unit of a ``.vti`` (VTK files name no unit; 0.001 for mm).

    Returns
    -------
    LabelVolume

    Raises
    ------
    InvalidInput
        No such file, an unknown suffix, a 2D or non-integer image, missing or bad spacing.
    """
    path = Path(path)
    if not path.exists():
        raise InvalidInput("image file", str(path), "does not exist")
    suffix = image_suffix(path)
    if spacing is not None:
        spacing = np.asarray(spacing, dtype=float)
        if spacing.shape != (3,) or not np.all(np.isfinite(spacing) & (spacing > 0)):
            raise InvalidInput("spacing", spacing.tolist(), "three voxel edges SX SY SZ in metres, each > 0")
    if suffix == ".npy":
        if spacing is None:
            raise InvalidInput("spacing", None, f"a .npy holds no voxel size: give it (--spacing SX SY SZ, metres) "
                               f"for {path.name}")
        data, affine = np.load(path, allow_pickle=False), None
    elif suffix in (".nii", ".nii.gz"):
        data, affine = _read_nifti(path)
    elif suffix in (".tif", ".tiff"):
        data, affine = _read_tiff(path, spacing)
    elif suffix == ".vti":
        data, affine = _read_vti(path, scale)
    else:
        raise InvalidInput("image file", path.name, f"one of {', '.join(IMAGE_SUFFIXES)}")
    labels = _whole_labels(data, path.name)
    if affine is None:
        affine = np.diag([*spacing, 1.0])
    elif spacing is not None:  # the given edges, the file's directions and origin
        affine = affine.copy()
        affine[:3, :3] *= spacing / np.linalg.norm(affine[:3, :3], axis=0)
    if not (np.all(np.isfinite(affine)) and abs(np.linalg.det(affine[:3, :3])) > 0):
        raise InvalidInput("image affine", affine.tolist(), f"{path.name}: a finite, invertible voxel-to-metres map "
                           "(give --spacing)")
    return LabelVolume(labels, affine, str(path))


def _whole_labels(data: np.ndarray, name: str) -> np.ndarray:
    """``data`` as a 3D int64 label array, or a clear refusal."""
    data = np.asarray(data)
    if data.ndim == 4 and data.shape[3] == 1:
        data = data[..., 0]
    if data.ndim == 2 or (data.ndim == 3 and 1 in data.shape):
        raise InvalidInput("image", f"{name} of shape {data.shape}", "a 2D image (one slice): a label volume needs "
                           "3D voxels; stack the slices, or fill the section as a polygon description (.toml)")
    if data.ndim != 3:
        raise InvalidInput("image", f"{name} of shape {data.shape}", "a 3D label volume (one value per voxel; a "
                           "time series or multi-channel image: save the one label volume)")
    if data.dtype.kind in "iub":
        return data.astype(np.int64)
    if data.dtype.kind != "f":
        raise InvalidInput("image", f"{name} of dtype {data.dtype}", "whole-number labels (an integer image)")
    bad = ~np.isfinite(data) | (data != np.round(data))
    if bad.any():  # a float label map with whole values (common) is fine; intensities are not labels
        at = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidInput("image", f"{name} ({int(bad.sum())} voxels not whole numbers, e.g. {float(data[at]):.6g} at "
                           f"voxel {at})", "a label volume of whole numbers (a segmentation, not the CT/MRI "
                           "intensities: segment it first, e.g. threshold and save the labels)")
    return data.astype(np.int64)


def _read_nifti(path: Path):
    """(data, affine in metres) of a NIfTI file: nibabel's best affine (sform, else qform), its unit."""
    import nibabel as nib  # heavy optional reader: only for NIfTI files

    img = nib.load(str(path))
    unit = img.header.get_xyzt_units()[0]
    # NIfTI's 'unknown' is millimetres by the format's convention (and every tool's)
    f = {"unknown": 1e-3, "meter": 1.0, "mm": 1e-3, "micron": 1e-6}.get(unit)
    if f is None:
        raise InvalidInput("NIfTI spatial unit", unit, f"{path.name}: one of meter, mm, micron")
    affine = np.asarray(img.affine, dtype=float).copy()
    affine[:3, :] *= f
    return np.asanyarray(img.dataobj), affine


def _read_tiff(path: Path, spacing):
    """(data transposed to (x, y, z), affine) of a TIFF stack: x/y from the resolution tags, z from
    ImageJ's ``spacing``, in ImageJ's ``unit`` (or the TIFF resolution unit)."""
    import tifffile  # optional reader: only for TIFF stacks

    with tifffile.TiffFile(path) as tf:
        series = tf.series[0]
        axes, data = series.axes, series.asarray()
        meta = tf.imagej_metadata or {}
        tags = tf.pages[0].tags
        xres, yres, runit = (tags.get(k) for k in ("XResolution", "YResolution", "ResolutionUnit"))
    if data.ndim == 2:  # one page: one slice (refused as 2D below)
        data = data[None]
    if set(axes) - set("ZYXQI") or data.ndim != 3:
        raise InvalidInput("TIFF stack", f"{path.name} with axes {axes} and shape {data.shape}",
                           "a stack of single-channel pages (axes ZYX): save the label volume alone")
    data = np.transpose(data, (2, 1, 0))  # pages, rows, columns -> x, y, z
    if spacing is not None:
        return data, None
    unit = str(meta.get("unit", "")).strip().lower()
    f = _UNITS.get(unit)
    if f is None and runit is not None and int(runit.value) in (2, 3):
        f = 0.0254 if int(runit.value) == 2 else 0.01
    if f is None or xres is None or yres is None or "spacing" not in meta:
        raise InvalidInput("spacing", None, f"{path.name} does not say its voxel size (ImageJ unit {unit!r}, "
                           f"spacing {meta.get('spacing')!r}, resolution tags {'present' if xres else 'absent'}): "
                           "give --spacing SX SY SZ in metres")
    sx, sy = (float(t.value[1]) / float(t.value[0]) for t in (xres, yres))  # pixels per unit -> unit per pixel
    return data, np.diag([sx * f, sy * f, float(meta["spacing"]) * f, 1.0])


def _read_vti(path: Path, scale: float):
    """(data as (i, j, k), affine) of a VTK XML ImageData: ascii, base64 binary (zlib or not) or
    raw appended arrays of its first point (or cell) data array."""
    raw = path.read_bytes()
    head, appended = raw, b""
    cut = raw.find(b"<AppendedData")
    if cut >= 0:  # raw bytes follow '_': parse the XML before them
        head = raw[:cut] + b"</VTKFile>"
        appended = raw[raw.index(b"_", cut) + 1:]
    try:
        root = ET.fromstring(head)
        image = root.find("ImageData")
        extent = np.array(image.get("WholeExtent").split(), dtype=int)
        origin = np.array(image.get("Origin", "0 0 0").split(), dtype=float)
        step = np.array(image.get("Spacing", "1 1 1").split(), dtype=float)
        direction = np.array(image.get("Direction", "1 0 0 0 1 0 0 0 1").split(), dtype=float).reshape(3, 3)
        piece = image.find("Piece")
        arrays = [(kind, a) for kind in ("PointData", "CellData")
                  for a in (piece.find(kind) if piece.find(kind) is not None else [])]
    except (AttributeError, ET.ParseError, ValueError) as exc:
        raise InvalidInput("VTK image", path.name, f"a VTK XML ImageData file (.vti) that parses: {exc}") from None
    if not arrays:
        raise InvalidInput("VTK image", path.name, "holds no point or cell data array: save the labels in it")
    kind, a = arrays[0]
    n = extent[1::2] - extent[::2] + (1 if kind == "PointData" else 0)
    dtype = np.dtype(_VTK_TYPES[a.get("type")]).newbyteorder("<" if root.get("byte_order") != "BigEndian" else ">")
    if int(a.get("NumberOfComponents", "1")) != 1:
        raise InvalidInput("VTK image array", a.get("Name"), f"{path.name}: one component per voxel (a label)")
    fmt = a.get("format")
    if fmt == "ascii":
        values = np.array(a.text.split(), dtype=dtype)
    else:
        header = np.dtype("u8" if root.get("header_type") == "UInt64" else "u4").newbyteorder(dtype.byteorder)
        compressed = root.get("compressor") is not None
        if fmt == "binary":
            values = _vtk_binary(re.sub(rb"\s", b"", a.text.encode()), header, compressed, dtype)
        elif fmt == "appended":
            values = _vtk_block(appended[int(a.get("offset")):], header, compressed, dtype)
        else:
            raise InvalidInput("VTK data array format", fmt, f"{path.name}: ascii, binary or appended")
    if values.size != np.prod(n):
        raise InvalidInput("VTK image", path.name, f"holds {values.size} values for {n.tolist()} voxels")
    data = values.reshape(n[::-1]).transpose(2, 1, 0)  # VTK's x varies fastest
    affine = np.eye(4)
    affine[:3, :3] = direction * step * scale
    start = extent[::2] + (0.0 if kind == "PointData" else 0.5)  # cell data: the cell's middle
    affine[:3, 3] = origin * scale + affine[:3, :3] @ start
    return data, affine


def _vtk_binary(text: bytes, header: np.dtype, compressed: bool, dtype: np.dtype) -> np.ndarray:
    """An inline base64 array: one stream (header then data), or, compressed, a header stream of
    its own before the blocks'."""
    if not compressed:
        return _vtk_block(base64.b64decode(text), header, False, dtype)
    first = base64.b64decode(text[:4 * -(-header.itemsize // 3)])
    nblocks = int(np.frombuffer(first[:header.itemsize], header)[0])
    chars = 4 * -(-(3 + nblocks) * header.itemsize // 3)
    return _vtk_block(base64.b64decode(text[:chars]) + base64.b64decode(text[chars:]), header, True, dtype)


def _vtk_block(buf: bytes, header: np.dtype, compressed: bool, dtype: np.dtype) -> np.ndarray:
    """The values of one decoded array: ``[nbytes] data`` or ``[nblocks, size, last, sizes...] zlib blocks``."""
    h = header.itemsize
    if not compressed:
        nbytes = int(np.frombuffer(buf[:h], header)[0])
        return np.frombuffer(buf[h:h + nbytes], dtype)
    nblocks = int(np.frombuffer(buf[:h], header)[0])
    sizes = np.frombuffer(buf[3 * h:(3 + nblocks) * h], header).astype(int)
    at, out = (3 + nblocks) * h, []
    for s in sizes:
        out.append(zlib.decompress(buf[at:at + s]))
        at += s
    return np.frombuffer(b"".join(out), dtype)


def label_surface(volume: LabelVolume, label: int, iterations: int = TAUBIN_ITERATIONS):
    """The closed surface of one label: marching cubes on the padded mask, Taubin smoothing, the
    enclosed volume brought to voxel count x voxel volume.

    Parameters
    ----------
    volume : LabelVolume
    label : int
    iterations : int
        Taubin iterations (0: the marching-cubes surface as it is, then the volume shift).

    Returns
    -------
    mesh : trimesh.Trimesh
        Metres, outward faces.
    notes : dict
        ``voxels``, ``raw_volume`` (m^3, marching cubes), ``smoothed_volume`` (before the shift),
        ``shift`` (m, along the normals), ``warnings`` (list of str).

    Raises
    ------
    InvalidInput
        A label absent (the message lists those present), or of one voxel.
    """
    import trimesh  # 0.3 s of import: only where there is a mesh

    mask = volume.labels == int(label)
    count = int(mask.sum())
    if count == 0:
        present = {k: v for k, v in volume.counts().items() if k != 0}
        raise InvalidInput("label", label, f"absent from {Path(volume.path).name or 'the image'}; labels present "
                           f"(voxels): {present or 'none but the background 0'}")
    if count == 1:
        at = tuple(int(i) for i in np.argwhere(mask)[0])
        raise InvalidInput("label", label, f"a single voxel (at {at}): too small for an object (a stray voxel of "
                           "the segmentation?); choose a label of several voxels across")
    warnings = []
    shape = np.array(mask.shape)
    for axis, name in enumerate("ijk"):
        for side, index in (("first", 0), ("last", shape[axis] - 1)):
            n = int(np.take(mask, index, axis=axis).sum())
            if n:
                warnings.append(f"label {label} touches the image border ({n} voxels on {name} = {index}, the "
                                f"{side} slice): closed there (the object is cut by the image)")
    idx = np.argwhere(mask)
    lo, hi = idx.min(0), idx.max(0) + 1
    padded = np.pad(mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]], 1).astype(np.float32)
    verts, faces, _, _ = marching_cubes(padded, ISO_LEVEL, gradient_direction="ascent", allow_degenerate=False)
    ijk = verts + (lo - 1)
    points = ijk @ volume.affine[:3, :3].T + volume.affine[:3, 3]
    if np.linalg.det(volume.affine[:3, :3]) < 0:  # a mirroring affine (e.g. LAS) turns the faces inward
        faces = faces[:, ::-1]
    m = trimesh.Trimesh(points, faces, process=False)
    target = count * volume.voxel_volume
    raw = float(m.volume)
    if iterations:
        trimesh.smoothing.filter_taubin(m, lamb=0.5, nu=0.53, iterations=iterations)
    smoothed = float(m.volume)
    shift = (target - smoothed) / float(m.area)  # one step: exact to O(shift^2 x curvature)
    m.vertices = m.vertices + shift * m.vertex_normals
    return m, dict(voxels=count, raw_volume=raw, smoothed_volume=smoothed, shift=shift, warnings=warnings)


def label_shape(volume: LabelVolume, label: int) -> LabelMesh:
    """The closed, checked surface of one label of ``volume`` (:func:`label_surface`, then
    :func:`~ljworkflow.geometry.mesh_check.check_mesh`), with its record.

    Parameters
    ----------
    volume : LabelVolume
    label : int

    Returns
    -------
    LabelMesh
        Its ``repairs`` hold the border warnings; ``source`` the image, label, voxels, spacing.
    """
    m, notes = label_surface(volume, label)
    name = Path(volume.path).name or "image"
    checked = check_mesh(m, name=f"{name} label {label}")
    source = dict(image=str(Path(volume.path).resolve()) if volume.path else "", label=int(label),
                  voxels=notes["voxels"], voxel_volume=volume.voxel_volume, spacing=volume.spacing.tolist(),
                  voxels_volume=notes["voxels"] * volume.voxel_volume, surface_volume=float(checked.mesh.volume),
                  marching_cubes_volume=notes["raw_volume"], smoothed_volume=notes["smoothed_volume"],
                  volume_shift=notes["shift"], warnings=notes["warnings"])
    return LabelMesh(checked.mesh, checked.repairs + tuple(notes["warnings"]), checked.bodies, source)


def image_shape(path: str | os.PathLike, label: int | None = None, spacing=None, scale: float = 1.0) -> LabelMesh:
    """The closed, checked surface of one label of a label volume file, ready to fill.

    Parameters
    ----------
    path : str or os.PathLike
        ``.npy``, ``.nii``, ``.nii.gz``, ``.tif``/``.tiff`` stack, ``.vti``.
    label : int, optional
        The label to model (default: the one label other than 0, if there is only one).
    spacing : (3,) float, optional
        Voxel edges in metres (:func:`read_label_volume`; required for ``.npy``).
    scale : float
        Metres per length unit of a ``.vti``.

    Returns
    -------
    LabelMesh
        See :func:`label_shape`.

    Raises
    ------
    InvalidInput
        See :func:`read_label_volume` and :func:`label_surface`.
    """
    volume = read_label_volume(path, spacing, scale)
    if label is None:
        present = [k for k in volume.counts() if k != 0]
        if len(present) != 1:
            raise InvalidInput("label", None, f"{Path(path).name} holds labels {present}: choose one (--label K)")
        label = present[0]
    return label_shape(volume, label)


def image_shapes(path: str | os.PathLike, labels=None, spacing=None, scale: float = 1.0) -> dict:
    """One closed surface per label of a label volume file (the file read once): one object per
    label.  Touching labels are surfaced each on its own, so their interfaces overlap or part by
    a fraction of a voxel (design notes); one object of several materials is not there yet.

    Parameters
    ----------
    path : str or os.PathLike
    labels : sequence of int, optional
        Default: every label other than 0.
    spacing : (3,) float, optional
    scale : float
        See :func:`image_shape`.

    Returns
    -------
    dict
        ``{label: LabelMesh}`` in the order of ``labels``.
    """
    volume = read_label_volume(path, spacing, scale)
    labels = [k for k in volume.counts() if k != 0] if labels is None else [int(k) for k in labels]
    return {k: label_shape(volume, k) for k in labels}
