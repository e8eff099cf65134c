"""The scene's object and its material: a fill run directory, or a built-in fcc ball/cube
(2D: hexagonal disc/square) of an LJ 12-6 material; and the material's figures a scene
derives its time scales and loads from (stiffest pair, density, bulk Young modulus)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import InvalidInput
from .. import lattice
from ..fill import load_fill
from ..lattice import default_packing, elastic_constants, equilibrium_spacing, volume_per_particle
from ..particles import ParticleModel
from ..targets import derive
from .spec import ObjectSpec


def builtin_material(spec: ObjectSpec, rc_factor: float = 1.6):
    """LJ 12-6 material of the built-in object (:func:`ljworkflow.targets.derive`).

    Parameters
    ----------
    spec : ObjectSpec
        Its radius, Young modulus, density and dimension.
    rc_factor : float
        Cutoff in units of r0: 1.6 holds two neighbour shells, the shortest the elastic
        response needs (~2.4x fewer pairs than eta_c = 0.02).

    Returns
    -------
    Material
    """
    return derive(spec.particle_radius, young=spec.young_modulus, density=spec.density,
                  rc=rc_factor * 2.0 * spec.particle_radius, dimension=spec.dimension)


def scaled_material(material, stiffness: float = 1.0, length: float = 1.0):
    """``material`` with every pair's epsilon times ``stiffness`` and every r0, rc times ``length``.

    Parameters
    ----------
    material : Material
    stiffness, length : float
        Factors on the energies and on the lengths of every pair.

    Returns
    -------
    Material
    """
    pairs = tuple((i, j, replace(p, epsilon=p.epsilon * stiffness, r0=p.r0 * length, rc=p.rc * length))
                  for i, j, p in material.pairs)
    return replace(material, pairs=pairs)


def builtin_object(spec: ObjectSpec, material) -> ParticleModel:
    """The built-in object, centred at 0.

    Parameters
    ----------
    spec : ObjectSpec
        ``shape`` ``ball`` (radius ``size`` spacings) or ``cube`` (edge ``size`` spacings);
        fcc in 3D, the hexagonal packing of the plane in 2D (``spec.dimension``).
    material : Material
        Its type-1 pair sets the spacing, radius and mass.

    Returns
    -------
    ParticleModel
        One type, SI positions ``(n, 3) float`` (z = 0 in 2D).
    """
    p = material.pair(1, 1)
    a = equilibrium_spacing(p.potential, p.rc, default_packing(spec.dimension))  # nearest-neighbour distance, m
    if spec.dimension == 2:
        return _hex_object(spec, material, a)
    c = a * math.sqrt(2.0)  # cubic cell
    pts = lattice.points("fcc", a, int(math.ceil(spec.size)) + 2)
    if spec.shape == "ball":
        pts = pts[np.linalg.norm(pts, axis=1) <= spec.size * a + 1e-9 * a]
    elif spec.shape == "cube":
        # layers of the [100] stacking are c/2 apart: keep a whole number of them
        nl = max(2, int(round(spec.size * a / (c / 2))))
        lo = -0.5 * (nl - 1) * (c / 2)
        keep = np.all((pts >= lo - 1e-9 * a) & (pts <= lo + (nl - 1) * c / 2 + 1e-9 * a), axis=1)
        pts = pts[keep]
    else:
        raise InvalidInput("object shape", spec.shape, "built-in objects: 'ball' or 'cube' (or give a fill)")
    pts = pts - pts.mean(axis=0)
    return ParticleModel(positions=pts, radii=material.radii[0], types=1, masses=material.masses[0])


def _hex_object(spec: ObjectSpec, material, a: float) -> ParticleModel:
    """2D built-in object: the hexagonal packing (spacing ``a``) cut to a disc or a square, z = 0."""
    # the rhombus of 2 k + 1 rows covers the disc or square of half-width k - 2 rows
    pts = lattice.points("hex", a, 2 * (int(math.ceil(spec.size / math.sqrt(0.75))) + 2))
    if spec.shape == "ball":
        pts = pts[np.linalg.norm(pts, axis=1) <= spec.size * a + 1e-9 * a]
    elif spec.shape == "cube":
        pts = pts[np.all(np.abs(pts[:, :2]) <= 0.5 * spec.size * a + 1e-9 * a, axis=1)]
    else:
        raise InvalidInput("object shape", spec.shape, "built-in objects: 'ball' or 'cube' (or give a fill)")
    pts = pts - pts.mean(axis=0)
    return ParticleModel(positions=pts, radii=material.radii[0], types=1, masses=material.masses[0], dimension=2)


def load_object(spec: ObjectSpec):
    """The scene's object and its material.

    Parameters
    ----------
    spec : ObjectSpec
        ``fill``: a fill run directory (object.data + manifest), or None for the built-in object.

    Returns
    -------
    (ParticleModel, Material)
    """
    if spec.fill is None:
        material = builtin_material(spec)
        return builtin_object(spec, material), material
    rec = load_fill(spec.fill)
    # the released object where the fill has it: the state the scene's own minimisation starts
    # from is then already free of the walls, and the floor, plates and tools are placed on it
    return (rec.released if rec.released is not None else rec.model), rec.material


# --------------------------------------------------------------------------------------
# the material's figures


def object_height(model: ParticleModel, axis: np.ndarray) -> float:
    """Extent of the object along ``axis``, particle radii included.

    Parameters
    ----------
    model : ParticleModel
        SI positions ``(n, 3) float``.
    axis : (3,) float
        Unit vector.

    Returns
    -------
    float
        m.
    """
    h = model.positions @ axis
    return float(h.max() - h.min() + 2 * model.radii.max())


def _packing(material) -> str:
    return default_packing(material.scales.dimension)


def object_density(model: ParticleModel, material) -> float:
    """Mean mass over the packing's volume (2D: area) per particle.

    Parameters
    ----------
    model : ParticleModel
    material : Material

    Returns
    -------
    float
        kg/m^3 (2D: kg/m^2).
    """
    return float(model.masses.mean() / volume_per_particle(_packing(material), kernel_spacing(material)))


def _kernel(material) -> tuple:
    """(potential, cutoff, packing) of the kernel pair (the last type's)."""
    p = material.pair(material.ntypes, material.ntypes)
    return p.potential, p.rc, _packing(material)


def kernel_spacing(material) -> float:
    """Nearest-neighbour distance of the kernel pair's packing (fcc; 2D hexagonal) at zero pressure.

    Parameters
    ----------
    material : Material
        Its kernel pair (the last type's) and dimension.

    Returns
    -------
    float
        m.
    """
    return float(equilibrium_spacing(*_kernel(material)))


def bulk_young(material) -> float:
    """Isotropic (VRH) Young modulus of the kernel pair's packing: the bulk stiffness.

    Parameters
    ----------
    material : Material
        As stored (stiffness 1): a scene's stiffness multiplies the result.

    Returns
    -------
    float
        Pa (2D: N/m).
    """
    return float(elastic_constants(*_kernel(material)).young)
