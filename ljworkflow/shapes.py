"""The README's name for :mod:`ljworkflow.geometry` (``from ljworkflow import shapes``;
``shapes.Sphere(...)``): every name here is geometry's -- see that package for the shapes, their
modules and the description-file format.  Module constants (``FIELD_CHUNK``, ``FAR_FIELD_FROM``)
are copies: set them on :mod:`ljworkflow.geometry.base`.
"""

from .geometry import *  # noqa: F401,F403 - the facade re-exports geometry's public API
from .geometry import __all__  # noqa: F401
