"""The material calibrated on the object the user simulates (issue 24, item 8).

A fill's packing is not fcc: its released interior and its surface layers set the modulus a
test machine would read.  :func:`calibrate_on_fill` compresses the filled object itself (the
``compress`` scene: free release, then quasi-static increments between gripped end layers)
along each axis the user names, and scales every epsilon so that the mean plate-force modulus
of those axes meets the target.  At fixed geometry every force is linear in epsilon and the
static equilibria do not move, so one measurement per axis fixes the factor exactly; the axes'
spread is the object's anisotropy, reported, not hidden.

:func:`directional_young` gives E along any direction of a measured stiffness matrix (an
interior sample's, :func:`ljworkflow.elasticity.measure_moduli`): [100], [111] and the
direction average of a lattice fill's anisotropy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .elasticity import scale_epsilon
from .errors import InvalidInput
from .fill import load_fill
from .particles import ParticleModel
from .scene import run as scene_run
from .scene.spec import builtin

#: an axis of the object -> the cyclic permutation of its coordinates that turns it onto z
#: (the compress scene's axis); a cyclic permutation is a proper rotation
AXES = {"x": (1, 2, 0), "y": (2, 0, 1), "z": (0, 1, 2)}


def directional_young(C: np.ndarray, n) -> float:
    """Young modulus along the unit direction ``n`` of a Voigt stiffness matrix.

    Parameters
    ----------
    C : (6, 6) float
        Voigt stiffness (engineering shear strains), Pa.
    n : (3,) float
        Direction (normalised here).

    Returns
    -------
    float
        ``1 / (s^T C^-1 s)`` with ``s`` the Voigt form of the uniaxial stress ``n n^T``, Pa.
    """
    n = np.asarray(n, float)
    n = n / np.linalg.norm(n)
    s = np.array([n[0] ** 2, n[1] ** 2, n[2] ** 2, n[1] * n[2], n[0] * n[2], n[0] * n[1]])
    return float(1.0 / (s @ np.linalg.solve(C, s)))


def anisotropy(C: np.ndarray, points: int = 2000) -> dict:
    """E along [100], [010], [001], [111] and averaged over directions (Fibonacci sphere), Pa."""
    k = np.arange(points) + 0.5
    z = 1.0 - 2.0 * k / points
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    rho = np.sqrt(1.0 - z * z)
    dirs = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], 1)
    return {"young_100": directional_young(C, (1, 0, 0)), "young_010": directional_young(C, (0, 1, 0)),
            "young_001": directional_young(C, (0, 0, 1)), "young_111": directional_young(C, (1, 1, 1)),
            "young_mean": float(np.mean([directional_young(C, d) for d in dirs]))}


def compress_along(model: ParticleModel, material, axis: str, directory, strain: float = 1e-3) -> dict:
    """The ``compress`` scene's figures of ``model`` compressed along its ``axis`` ("x", "y", "z").

    The object is turned (a cyclic permutation of its coordinates) so that ``axis`` is the
    scene's vertical; the run directory is ``directory / f"compress_{axis}"``.
    """
    if axis not in AXES:
        raise InvalidInput("axis", axis, f"one of {sorted(AXES)}")
    turned = replace(model, positions=model.positions[:, list(AXES[axis])])
    man = scene_run.run(builtin("compress", strain=strain), Path(directory) / f"compress_{axis}", model=turned,
                        material=material, overwrite=True)
    return man["figures"]


@dataclass(frozen=True)
class Calibration:
    """A material calibrated on a filled object.

    material : the calibrated Material (``young`` = target);  target : Pa;  axes : the axes
    whose mean plate modulus meets the target;  factor : epsilon's scale;  before : {axis:
    figures of the compression at the uncalibrated material};  young_plates : {axis: plate
    modulus after calibration, Pa} (linear in epsilon: before times factor);  young_interior :
    {axis: interior modulus after calibration, Pa};  poisson : {axis: interior Poisson ratio}.
    """

    material: object
    target: float
    axes: tuple
    factor: float
    before: dict
    young_plates: dict
    young_interior: dict
    poisson: dict


def calibrate_on_fill(fill, directory, material=None, target: float | None = None, axes=("x", "y", "z"),
                      strain: float = 1e-3) -> Calibration:
    """Scale the material's epsilon so that the filled object's plate modulus meets ``target``.

    Parameters
    ----------
    fill : str, path-like or ParticleModel
        A fill run directory, or its SI model (then give ``material``).
    directory : path-like
        Where the compressions run (one run directory per axis).
    material : Material, optional
        Default: the fill's.
    target : float, optional
        Young modulus, Pa (default: ``material.young``, the user's target).
    axes : iterable of "x", "y", "z"
        The axes the user names: their mean plate modulus meets the target (a lattice fill is
        anisotropic: each axis's own value is in the result).
    strain : float
        The compressions' strain (linear regime).

    Returns
    -------
    Calibration
    """
    if isinstance(fill, ParticleModel):
        if material is None:
            raise InvalidInput("material", None, "give the material of the particle model")
        model = fill
    else:
        rec = load_fill(fill)
        model, material = rec.model, material or rec.material
    target = material.young if target is None else float(target)
    if target is None or not target > 0:
        raise InvalidInput("target", target, "a Young modulus > 0, Pa")
    axes = tuple(axes)
    if not axes or any(a not in AXES for a in axes):
        raise InvalidInput("axes", axes, f"one or more of {sorted(AXES)}")
    before = {a: compress_along(model, material, a, directory, strain) for a in axes}
    measured = float(np.mean([before[a]["young_modulus_plates"] for a in axes]))
    if not measured > 0:
        raise InvalidInput("fill", str(fill), f"its plate modulus is {measured:.3g} Pa: not a solid to calibrate")
    factor = target / measured
    cal = scale_epsilon(material, factor)
    cal = replace(cal, young=target, extras={**cal.extras, "calibrated_on_fill": measured, "calibrated_axes": axes})
    return Calibration(cal, target, axes, factor, before,
                       {a: before[a]["young_modulus_plates"] * factor for a in axes},
                       {a: before[a]["young_modulus_interior"] * factor for a in axes},
                       {a: before[a]["poisson"] for a in axes})
