"""The old name of :mod:`ljworkflow.geometry`, kept while the package moves over: every name
here is geometry's (see that package for the shapes, their modules and the description-file
format).

The underscored names are aliases of geometry's public ones for the modules that still use
them (fill.py); they go when those are repointed.  Module constants (``FIELD_CHUNK``,
``FAR_FIELD_FROM``) are copies: set them on :mod:`ljworkflow.geometry.base`.
"""

from .geometry import *  # noqa: F401,F403 - the facade re-exports geometry's public API
from .geometry import __all__ as _geometry_all
from .geometry import base_and_level as _base_and_level
from .geometry import grid_spacing as _grid_spacing
from .geometry import polyline_points as _polyline_points

__all__ = [*_geometry_all, "_base_and_level", "_grid_spacing", "_polyline_points"]
