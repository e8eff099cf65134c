"""Description files of shapes (``examples/shapes/*.toml`` or ``.json``), and reading any shape file.

A table ``shape`` holding one node; a node is a table with exactly one key::

    sphere    = {center = [x, y, z], radius = R}
    block     = {lo = [x, y, z], hi = [x, y, z]}
    cylinder  = {axis = "z", center = [c1, c2], radius = R, lo = z0, hi = z1}   # lo/hi default -inf/+inf
    cone      = {axis = "z", center = [c1, c2], radlo = R0, radhi = R1, lo = z0, hi = z1}
    ellipsoid = {center = [x, y, z], axes = [a, b, c]}
    prism     = {lo = [x, y, z], hi = [x, y, z], tilt = [xy, xz, yz]}
    plane     = {point = [x, y, z], normal = [nx, ny, nz]}                    # inside: the normal side
    union     = [node, node, ...]
    intersect = [node, node, ...]
    out       = node                                                          # LAMMPS side out
    polygon   = {outer = [[x, y], ...], holes = [[[x, y], ...], ...]}         # dimension 2
    mesh      = {file = "part.stl", scale = 0.001}                            # path relative to the file

Label volumes (``.npy``, ``.nii``, ``.nii.gz``, TIFF stacks, ``.vti``) are read by
:func:`~ljworkflow.geometry.image.image_shape`: one label's closed surface.

Coordinates are in metres unless the file sets ``length_unit`` (metres per file unit).
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np

from ..errors import InvalidInput
from .base import Shape
from .csg import Complement, Intersect, Union
from .image import image_shape, image_suffix
from .mesh_check import load_mesh
from .polygon import Polygon
from .primitives import Block, Cone, Cylinder, Ellipsoid, Plane, Prism, Sphere

def _node(d, base_dir: Path, unit: float):
    """The shape of one description node ``d`` (see the module docstring), lengths times ``unit``."""
    if not isinstance(d, dict) or len(d) != 1:
        raise InvalidInput("shape node", d, "a table with exactly one key (sphere, block, cylinder, cone, "
                           "ellipsoid, prism, plane, union, intersect, out, polygon, mesh)")
    (key, v), = d.items()
    L = lambda x: np.multiply(x, unit)  # noqa: E731
    try:
        if key == "sphere":
            return Sphere(tuple(L(v["center"])), float(v["radius"]) * unit)
        if key == "block":
            return Block(tuple(L(v["lo"])), tuple(L(v["hi"])))
        if key == "cylinder":
            return Cylinder(v.get("axis", "z"), tuple(L(v["center"])), float(v["radius"]) * unit,
                            float(v.get("lo", -math.inf)) * unit, float(v.get("hi", math.inf)) * unit)
        if key == "cone":
            return Cone(v.get("axis", "z"), tuple(L(v["center"])), float(v["radlo"]) * unit,
                        float(v["radhi"]) * unit, float(v["lo"]) * unit, float(v["hi"]) * unit)
        if key == "ellipsoid":
            return Ellipsoid(tuple(L(v["center"])), tuple(L(v["axes"])))
        if key == "prism":
            return Prism(tuple(L(v["lo"])), tuple(L(v["hi"])), tuple(L(v.get("tilt", (0, 0, 0)))))
        if key == "plane":
            return Plane(tuple(L(v["point"])), tuple(v["normal"]))
        if key in ("union", "intersect"):
            kids = tuple(_node(k, base_dir, unit) for k in v)
            return (Union if key == "union" else Intersect)(kids)
        if key == "out":
            return Complement(_node(v, base_dir, unit))
        if key == "polygon":
            return Polygon(L(v["outer"]), tuple(L(h) for h in v.get("holes", ())))
        if key == "mesh":
            return load_mesh(base_dir / v["file"], scale=float(v.get("scale", 1.0)) * unit)
    except KeyError as exc:
        raise InvalidInput(f"{key} field", exc.args[0], f"required for a {key}") from None
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InvalidInput):
            raise
        raise InvalidInput(f"{key}", v, str(exc)) from None
    raise InvalidInput("shape node", key, "one of sphere, block, cylinder, cone, ellipsoid, prism, plane, union, "
                       "intersect, out, polygon, mesh")


def read_shape(path: str | os.PathLike, *, label: int | None = None, spacing=None, mesh_scale: float = 1.0) -> Shape:
    """A shape from a mesh file (STL, PLY, OBJ, OFF, ...), a description file (.toml, .json) or a
    label volume (.npy, .nii, .nii.gz, .tif, .tiff, .vti: one label's surface).

    Parameters
    ----------
    path : str or os.PathLike
    label : int, optional
        A label volume's label (default: its one label other than 0).
    spacing : (3,) float, optional
        A label volume's voxel edges, m (required for .npy; see :func:`~ljworkflow.geometry.image.image_shape`).
    mesh_scale : float
        Metres per file unit of a mesh (0.001 for mm) or of a .vti (which names no unit).

    Returns
    -------
    Shape
        Bounded: a bare complement or plane is refused.

    Raises
    ------
    InvalidInput
        No such file, a malformed description, an unbounded shape.
    MeshDefect
        A mesh file that cannot be read or checked.
    """
    path = Path(path)
    if not path.exists():
        raise InvalidInput("shape file", str(path), "does not exist")
    if image_suffix(path):
        return image_shape(path, label, spacing, scale=mesh_scale)
    if label is not None or spacing is not None:
        raise InvalidInput("label / spacing", (label, spacing), f"for label volumes only ({path.name} is not one)")
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        return load_mesh(path, mesh_scale)
    try:
        if suffix == ".toml":
            doc = tomllib.loads(path.read_text())
        else:
            doc = json.loads(path.read_text())
    except Exception as exc:  # noqa: BLE001 - any parse failure is a malformed file
        raise InvalidInput("shape file", str(path), f"cannot be parsed: {exc}") from None
    if "shape" not in doc:
        raise InvalidInput("shape file", str(path), "needs a top-level 'shape' table (see ljworkflow.geometry.files)")
    unit = float(doc.get("length_unit", 1.0))
    shape = _node(doc["shape"], path.parent, unit)
    if isinstance(shape, (Complement, Plane)):
        raise InvalidInput("shape", type(shape).__name__, "an unbounded shape: intersect it with a bounded one")
    return shape
