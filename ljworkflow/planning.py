"""Model no more than the scene needs (paper §4): the cheapest layer plan that meets a surface tolerance.

The surface error of a model is judged on the object the user simulates, the released fill:
the 99th percentile of the distance from the input surface to the nearest particle sphere
(``accuracy_released.coverage.p99`` of a fill's manifest, there in skin radii, here in metres).
It scales with the skin radius, so a tolerance ``T`` fixes the skin radius

    r_skin = T / c(thickness),

``c`` the released coverage p99 per skin radius measured on real fills (:data:`SURFACE_ERROR_PER_RADIUS`,
benchmarks/results/plan_calibration.csv).  Inner radii double inwards (the pair tables' rule
``eps_ij ~ r0_ij^D`` holds for any radii; ratio 2 keeps each layer's particles able to sit in the
pockets of the next), each layer the fewest of its own diameters thick that the fill holds
(:data:`THICKNESSES`).  The plans considered are every layer count up to ``layers_max`` at every
thickness; the cheapest in CPU time per simulated second that meets the tolerance is chosen.

The particle count of a plan (:func:`particle_estimate`) is calibrated on real fills: a layer's
particles fill its centres' band widened outward by the radius of the layer above it (the
smaller particles sit in the pockets of the bigger ones), at a random packing's density, plus a
sheet of skin particles packed against the surface.  The time step is the material's (the
skin's pair is the stiffest: a layered model keeps the one-layer step, so its gain is its
particle count), the cost per simulated second ``N / dt`` steps at the measured cost of a
particle step, scaled with eta_c by the measured pair cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import geometry as G
from .errors import InvalidInput
from .filling.plan import BYTES_PER_PARTICLE, LayerPlan, band_volumes, cell_volume, surface_measure
from .filling.run import fill
from .rundir import missed_figures
from .targets import DEFAULT_ETA_C, Material, derive

#: Released coverage p99 per skin radius (the surface error over r_skin) by layer thickness in own
#: diameters (None: one layer), the largest measured on the calibration fills
#: (benchmarks/results/plan_calibration.csv: a ball 20 and a cube with holes 25 skin diameters across,
#: growth).
SURFACE_ERROR_PER_RADIUS = {None: 1.46, 1.0: 1.74, 2.0: 1.48}
#: The same in 2D, one value from two released polygon fills only (the plate with holes, 2 layers:
#: 1.92 r at thickness 2 (/tmp/ref's plate2), 1.78 r at thickness 1 (examples/figures/figure1)).
SURFACE_ERROR_PER_RADIUS_2D = {None: 1.95, 1.0: 1.95, 2.0: 1.95}
#: Layer thicknesses considered, in the layer's own particle diameters (LayerPlan's least is 1).
THICKNESSES = (1.0, 2.0)
#: Radius ratio of neighbouring layers.
RATIO = 2.0
#: Most layers planned.  A 4-layer fill (skin to kernel radius 1:8) of a ball 35 skin diameters
#: across stopped in its final relaxation with "Neighbor list overflow, boost neigh_modify one"
#: (the skin-kernel cutoff, 2.16 x 9 r, holds thousands of skin particles); at 20 diameters its
#: kernel got no particle.  Beyond 3 layers the plans gained < 1 % particles on every object measured.
MOST_LAYERS = 3
#: Particle count model (:func:`particle_estimate`), fitted on the calibration fills (least squares
#: of the relative error): packing density of a layer relative to close packing, and skin particles
#: per r_skin^2 of surface of the sheet packed against it.  On those fills the estimate is within
#: -11 % .. +7 % of the count (ball low, cube with holes high); a ball 12 skin diameters across: +15 %.
PACKING_DENSITY = 0.767
SHEET_PER_AREA = 0.084
#: CPU seconds per particle step of a scene on one core (benchmarks/results/scene_speed.csv:
#: 0.54-0.56 us, 99k particles, 12-6 at eta_c = 0.02).
SECONDS_PER_PARTICLE_STEP = 0.55e-6
#: Pair cost against eta_c, 12-6, ms per step of the same solid (benchmarks/results/pair_speed_eta.csv).
ETA_C_COST = ((0.005, 2.17), (0.01, 1.96), (0.02, 1.65), (0.05, 1.15), (0.1, 0.87), (0.2, 0.56), (0.5, 0.36))


@dataclass(frozen=True)
class ModelPlan:
    """One plan considered: layers, pair and step, and what it costs.

    Attributes
    ----------
    layers : LayerPlan
        Radii and separation depths, SI metres (fitted to the shape's thickness).
    thickness : float or None
        Depth of each layer but the kernel in its own diameters (None: one layer).
    eta_c, dt : float
        The material's cutoff tolerance and time step (s).
    per_layer : tuple of int
        Estimated particles per layer, skin first.
    surface_error : float
        Expected released surface error (coverage p99), m.
    notes : tuple of str
    """

    layers: LayerPlan
    thickness: float | None
    eta_c: float
    dt: float
    per_layer: tuple
    surface_error: float
    notes: tuple = ()

    @property
    def particles(self) -> int:
        """Estimated particles in all."""
        return int(sum(self.per_layer))

    @property
    def memory_bytes(self) -> int:
        """Estimated memory of a run, bytes (BYTES_PER_PARTICLE each)."""
        return self.particles * BYTES_PER_PARTICLE

    @property
    def cost_per_simulated_second(self) -> float:
        """Estimated CPU seconds (one core) per simulated second."""
        return self.particles / self.dt * SECONDS_PER_PARTICLE_STEP * eta_c_cost(self.eta_c)

    def to_dict(self) -> dict:
        """JSON-ready: the layers, the pair and step, the estimates."""
        return dict(radii=list(self.layers.radii), depths=list(self.layers.depths), layers=self.layers.layers,
                    thickness=self.thickness, eta_c=self.eta_c, dt=self.dt, particles=self.particles,
                    per_layer=list(self.per_layer), memory_bytes=self.memory_bytes,
                    cost_per_simulated_second=self.cost_per_simulated_second, surface_error=self.surface_error,
                    notes=list(self.notes))


@dataclass(frozen=True)
class Plan:
    """The answer of :func:`plan`: the cheapest model meeting the tolerance, and what it was chosen from.

    Attributes
    ----------
    tolerance : float
        The surface tolerance asked for, m.
    chosen : ModelPlan
    single_layer : ModelPlan
        One layer at the same tolerance.
    considered : tuple of ModelPlan
        Every plan considered (the chosen one and the single layer among them).
    material : Material
        The chosen plan's material (its radii), from the targets.
    notes : tuple of str
        Where the method fails or gains little, and what it would cost.
    feasible : bool
        False: the chosen plan is over ``max_particles``.
    """

    tolerance: float
    chosen: ModelPlan
    single_layer: ModelPlan
    considered: tuple
    material: Material
    notes: tuple = ()
    feasible: bool = True

    @property
    def savings(self) -> float:
        """Single-layer particles over the chosen plan's."""
        return self.single_layer.particles / max(self.chosen.particles, 1)

    def to_dict(self) -> dict:
        """JSON-ready (``ljw plan --json``)."""
        return dict(surface_tolerance=self.tolerance, feasible=self.feasible, chosen=self.chosen.to_dict(),
                    single_layer=self.single_layer.to_dict(), particles_vs_single_layer=self.savings,
                    considered=[p.to_dict() for p in self.considered], notes=list(self.notes),
                    relation=dict(surface_error_per_radius=self.chosen.surface_error / self.chosen.layers.radii[0],
                                  measure="released coverage p99 (accuracy_released.coverage.p99 x r_skin)"))


def eta_c_cost(eta_c: float) -> float:
    """Pair cost at ``eta_c`` over the cost at DEFAULT_ETA_C (log-linear in eta_c between measurements)."""
    e, c = np.log([x for x, _ in ETA_C_COST]), [y for _, y in ETA_C_COST]
    at = lambda x: float(np.interp(math.log(x), e, c))  # noqa: E731 (two uses)
    return at(eta_c) / at(DEFAULT_ETA_C)


def particle_estimate(shape: G.Shape, layers: LayerPlan, area: float | None = None) -> tuple:
    """Particles per layer of a growth fill of ``shape`` with ``layers``, calibrated on real fills.

    Layer ``k``'s particles fill the depths ``[b_k + r_{k-1}, b_{k+1} + r_k)`` (its band widened
    outward by the radius of the layer above: smaller particles fill the pockets between bigger
    ones) at PACKING_DENSITY of close packing; the skin adds SHEET_PER_AREA particles per r_skin^2
    of surface, the sheet packed against it.

    Parameters
    ----------
    shape : Shape
        SI metres.
    layers : LayerPlan
    area : float, optional
        The shape's surface measure (computed when not given).

    Returns
    -------
    tuple of int
        Skin first.
    """
    r = layers.radii
    widened = tuple(b + rk for b, rk in zip(layers.depths, r))
    vols = band_volumes(shape, LayerPlan(r, widened, layers.dimension))
    area = surface_measure(shape, layers.dimension) if area is None else area
    counts = [PACKING_DENSITY * v / cell_volume(2 * rk * 0.978, layers.dimension) for v, rk in zip(vols, r)]
    counts[0] += SHEET_PER_AREA * area / r[0] ** (layers.dimension - 1)
    return tuple(int(round(c)) for c in counts)


def layer_plan(skin_radius: float, layers: int, thickness: float | None, dimension: int = 3) -> LayerPlan:
    """Radii doubling inwards (RATIO), each layer ``thickness`` of its own diameters deep."""
    return LayerPlan.default(skin_radius, layers, ratio=RATIO, thickness=thickness or 2.0, dimension=dimension)


def plan(shape: G.Shape, surface_tolerance: float, *, layers_max: int = 4, material: dict | None = None,
         max_particles: int = 1_000_000) -> Plan:
    """The cheapest model of ``shape`` whose released surface error stays within ``surface_tolerance``.

    Parameters
    ----------
    shape : Shape
        The object, SI metres (anything ``ljw fill`` accepts).
    surface_tolerance : float
        Largest released surface error (coverage p99: distance from the input surface to the
        nearest particle sphere, 99th percentile), m.
    layers_max : int
        Most layers, kernel included, 1 to 6.
    material : dict, optional
        Keywords of :func:`ljworkflow.targets.derive` but ``radii`` and ``dimension`` (default: the
        soft solid of ``targets.default_material``).
    max_particles : int
        A chosen plan above this count is reported infeasible (with its cost).

    Returns
    -------
    Plan
    """
    if not (isinstance(surface_tolerance, (int, float)) and math.isfinite(surface_tolerance) and surface_tolerance > 0):
        raise InvalidInput("surface tolerance", surface_tolerance, "a length in metres > 0")
    if int(layers_max) != layers_max or not 1 <= layers_max <= 6:
        raise InvalidInput("layers_max", layers_max, "an integer from 1 to 6")
    targets = dict(young=3e5, n=12.0, m=6.0, eta_c=DEFAULT_ETA_C) if material is None else dict(material)
    for key in ("radii", "dimension"):
        if key in targets:
            raise InvalidInput(f"material {key}", targets[key], "the plan sets the radii and the shape the dimension")
    dim = shape.dimension
    area = surface_measure(shape, dim)
    considered, notes = [], []
    if layers_max > MOST_LAYERS:
        notes.append(f"at most {MOST_LAYERS} layers planned (asked {layers_max}): a 4-layer fill overflowed "
                     "LAMMPS's neighbour list (skin-kernel cutoff 9 skin radii x 2.16)")
        layers_max = MOST_LAYERS
    per_radius = SURFACE_ERROR_PER_RADIUS if dim == 3 else SURFACE_ERROR_PER_RADIUS_2D
    for thickness in (None, *THICKNESSES):
        rskin = surface_tolerance / per_radius[thickness]
        # the shape's thickness at this skin radius: layers a thin shape cannot hold are dropped
        probe = G.DepthField(shape, G.probe_spacing(shape, rskin), pad=3 * rskin)
        max_depth = float(probe.values.max())
        if max_depth < rskin:
            raise InvalidInput("surface tolerance", surface_tolerance,
                               f"a skin radius of {rskin:.3g} m (tolerance / {per_radius[thickness]}) "
                               f"does not fit the shape, at most {2 * max_depth:.3g} m thick: give a tolerance "
                               f"below {max_depth * per_radius[thickness]:.3g} m")
        for k in ((1,) if thickness is None else range(2, layers_max + 1)):
            full = layer_plan(rskin, k, thickness, dim)
            fitted, dropped = full.fitted(max_depth)
            if fitted.layers < k:
                notes.append(f"{k} layers of {thickness:g} diameter(s): {dropped[0]}")
                continue
            mat = derive(fitted.radii, dimension=dim, **targets)
            considered.append(ModelPlan(fitted, thickness, mat.eta_c, mat.dt, particle_estimate(shape, fitted, area),
                                        per_radius[thickness] * rskin))
    single = considered[0]
    chosen = min(considered, key=lambda p: p.cost_per_simulated_second)
    material_ = derive(chosen.layers.radii, dimension=dim, **targets)
    # where layers gain little: thin parts hold the skin's band almost everywhere
    skin_share = chosen.per_layer[0] / max(chosen.particles, 1)
    if len(considered) == 1 and layers_max > 1:
        notes.append(f"no layered plan fits: the shape is at most {2 * max_depth:.3g} m thick, so its "
                     f"thin parts force the skin radius everywhere ({single.particles} particles)")
    elif chosen is single and layers_max > 1:
        notes.append("one layer is the cheapest: the layered plans' shorter time step (the skin-kernel pairs are "
                     "stiffer) costs more than their particles save")
    elif single.particles < 1.5 * chosen.particles:
        notes.append(f"layers save little ({single.particles / chosen.particles:.2f}x): the skin holds "
                     f"{100 * skin_share:.0f} % of the particles (thin parts force the skin radius almost everywhere)")
    feasible = chosen.particles <= max_particles
    if not feasible:
        notes.append(f"the tolerance needs ~{chosen.particles} particles (> {max_particles}), "
                     f"~{chosen.memory_bytes / 2**30:.1f} GiB and {chosen.cost_per_simulated_second:.3g} CPU s per "
                     f"simulated second: a coarser tolerance, or a cluster")
    return Plan(float(surface_tolerance), chosen, single, tuple(considered), material_, tuple(notes), feasible)


def released_surface_error(accuracy_released: dict, skin_radius: float) -> float:
    """A fill's released surface error, m: ``accuracy_released.coverage.p99`` (skin radii) x r_skin."""
    return float(accuracy_released["coverage"]["p99"]) * skin_radius


def verify(shape: G.Shape, planned: Plan, out, *, seed: int = 0, overwrite: bool = False, progress: bool = True,
           ranks: int | None = None, max_particles: int = 1_000_000) -> dict:
    """Fill the chosen plan into the run directory ``out`` and judge the released object.

    Parameters
    ----------
    shape : Shape
        The shape planned, SI metres.
    planned : Plan
        :func:`plan`'s answer.
    out : path-like
        The fill's run directory (as ``ljw fill`` writes it).
    seed, overwrite, progress, ranks, max_particles
        As :func:`ljworkflow.fill.fill`.

    Returns
    -------
    dict
        ``surface_error`` (m, released), ``surface_tolerance``, ``particles`` and
        ``estimated``, ``estimate_error`` (estimated / filled - 1), ``fill_missed`` (the fill's
        own acceptance, manifest ``missed``), ``missed`` (the tolerance first, if missed, then
        those), ``run_dir``.
    """
    if not planned.feasible:
        raise InvalidInput("plan", planned.chosen.particles, f"is infeasible: {'; '.join(planned.notes)}")
    res = fill(shape, plan=planned.chosen.layers, material=planned.material, out=out, seed=seed, overwrite=overwrite,
               progress=progress, ranks=ranks, max_particles=max_particles)
    err = released_surface_error(res.accuracy_released, planned.chosen.layers.radii[0])
    fill_missed = missed_figures(res.accuracy, res.accuracy_released)
    missed = ([f"released surface error {err:.4g} m > tolerance {planned.tolerance:.4g} m (coverage p99 "
               f"{res.accuracy_released['coverage']['p99']:.3f} skin radii)"] if err > planned.tolerance else [])
    return dict(surface_error=err, surface_tolerance=planned.tolerance, tolerance_met=err <= planned.tolerance,
                particles=len(res.model), per_layer=[res.accuracy["per_layer"].get(k + 1, 0)
                                                     for k in range(res.plan.layers)],
                estimated=planned.chosen.particles, estimate_error=planned.chosen.particles / len(res.model) - 1,
                fill_missed=fill_missed, missed=missed + fill_missed, run_dir=str(res.run_dir))
