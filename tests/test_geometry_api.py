"""The geometry package as an API: the one ball measure, cached derived properties, docstrings on
every public name, a one-way import graph, and the old ``shapes`` names still importable."""

from __future__ import annotations

import ast
import importlib
import inspect
import math
import pkgutil
from functools import cached_property
from pathlib import Path

import numpy as np
import pytest

from ljworkflow import geometry, shapes
from ljworkflow.geometry import base

#: the modules of geometry, each importing only modules before it
LAYERS = ["points", "base", "csg", "primitives", "mesh", "mesh_check", "polygon", "sampling", "resolution", "image", "files"]

#: names other modules, tests, benchmarks and examples take from ljworkflow.shapes
FACADE = ["Block", "CSG", "Complement", "Cone", "Cylinder", "DepthField", "Ellipsoid", "Intersect", "Mesh", "Offset",
          "Polygon", "Prism", "SEAM", "Shape", "Sphere", "Union", "boundary_points", "check_mesh", "cube_with_holes",
          "in_threads", "kd_tree", "load_mesh", "probe_spacing", "project", "quasi_random", "read_shape", "row_norm",
          "subdivided_vertices", "surface_samples", "thin", "under_resolved"]


def test_ball_measure_is_the_disc_area_and_the_sphere_volume():
    r = np.array([0.5, 1.0, 2.5])
    np.testing.assert_allclose(geometry.ball_measure(r, 2), math.pi * r**2, rtol=1e-15)
    np.testing.assert_allclose(geometry.ball_measure(r, 3), 4 / 3 * math.pi * r**3, rtol=1e-15)
    assert isinstance(geometry.ball_measure(2.0, 3), float)
    assert geometry.ball_measure(2.0, 3) == pytest.approx(32 / 3 * math.pi, rel=1e-15)
    assert geometry.Sphere((0, 0, 0), 2.0).volume == geometry.ball_measure(2.0, 3)


def test_volume_and_max_depth_are_computed_once(monkeypatch):
    shape = geometry.Sphere((0, 0, 0), 1.0) | geometry.Block((0, 0, 0), (2, 1, 1))  # the generic estimates
    volumes, fields = [], []
    qmc, field = base._qmc_volume, base.DepthField
    monkeypatch.setattr(base, "_qmc_volume", lambda s: volumes.append(s) or qmc(s))
    monkeypatch.setattr(base, "DepthField", lambda *a, **k: fields.append(a) or field(*a, **k))
    first = shape.volume
    assert shape.volume is first and len(volumes) == 1
    assert first == pytest.approx(4 / 3 * math.pi + 2 - math.pi / 6, rel=3e-3)  # the overlap: an octant
    depth = shape.max_depth
    assert shape.max_depth is depth and len(fields) == 1
    assert depth == pytest.approx(1.0, abs=0.05)
    assert shape.offset(0.1).volume < first and len(volumes) == 2  # another shape, its own estimate


def _own_doc(v):
    if isinstance(v, property):
        return v.fget.__doc__
    if isinstance(v, cached_property):
        return v.func.__doc__
    return v.__doc__ if inspect.isfunction(v) else ""


def test_every_public_name_has_a_docstring():
    missing = []
    for info in pkgutil.iter_modules(geometry.__path__):
        mod = importlib.import_module(f"ljworkflow.geometry.{info.name}")
        assert mod.__doc__, info.name
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and not obj.__doc__:
                missing.append(f"{info.name}.{name}")
            if inspect.isclass(obj):
                for attr, v in vars(obj).items():  # an override without one inherits its base's
                    if attr.startswith("_") or _own_doc(v) is not None:
                        continue
                    if not any(_own_doc(vars(b)[attr]) for b in obj.__mro__[1:] if attr in vars(b)):
                        missing.append(f"{info.name}.{name}.{attr}")
    assert not missing


def test_imports_run_one_way():
    root = Path(geometry.__file__).parent
    assert sorted(LAYERS) == sorted(p.stem for p in root.glob("*.py") if p.stem != "__init__")
    for k, name in enumerate(LAYERS):
        tree = ast.parse((root / f"{name}.py").read_text())
        used = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 1}
        assert used <= set(LAYERS[:k]), (name, used - set(LAYERS[:k]))


def test_the_old_module_still_has_every_name_in_use():
    for name in FACADE:
        assert getattr(shapes, name) is getattr(geometry, name.lstrip("_")), name
