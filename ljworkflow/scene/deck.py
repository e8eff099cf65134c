"""The scene's deck: everything ``templates/scene_deck.j2`` needs, in reduced units, and the
SI figures of the run for the manifest (:func:`deck_context`); the deck text (:func:`render_deck`).

:func:`deck_context` reads as its parts, one per concept: the frame (load, stiffness, time
step, wave transit time), the pairs, the damping, the kind's phases and walls (floor, plates,
volume change), the obstacles, the outputs, and the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import engine
from ..errors import InvalidInput
from ..particles import ParticleModel
from ..potentials import RMIN_OVER_SIGMA, PairwiseFriction
from ..targets import stiffest_pair
from ..units import Scales
from .objects import bulk_young, kernel_spacing, object_density, object_height, scaled_material
from .spec import Scene, Wall

TEMPLATE = "scene_deck.j2"
#: FIRE iterations of a scene's first minimisation (``minimize`` ... maxiter), and of a compression's
MIN_ITERATIONS = 2000
COMPRESS_MIN_ITERATIONS = 30000
#: compression: strain increments, each relaxed by CG to a force 2-norm of COMPRESS_FTOL (reduced)
#: in at most COMPRESS_ITERATIONS; the grips hold the end layers, GRIP r0 deep from each face
COMPRESS_INCREMENTS = 4
COMPRESS_FTOL = 1e-6
COMPRESS_ITERATIONS = 20000
GRIP = 1.5
#: indentation: the rigid sphere's ``fix indent`` constant, reduced (F = K overlap^2 per particle):
#: at a particle load of 0.1 eps/r0 the sphere's surface gives 0.01 r0; reduced, so it scales with
#: epsilon and a calibration's static equilibria stay put
INDENT_K = 1000.0
INDENT_INCREMENTS = 4
#: the minimisation's force tolerance (reduced force, 2-norm of the global force vector)
MIN_FTOL = 1e-8
#: a released drop's quench (FIRE, free): iterations, and the energy stall that ends it (a relative
#: change, as the fill's release: the force norm of a vibrating blob's quench stalls above MIN_FTOL)
QUENCH_ITERATIONS = 20000
QUENCH_ETOL = 1e-10


def _wall_coeffs(wall: Wall, contact: float, eps: float, k: float, S: Scales) -> tuple[float, float, float]:
    """(epsilon, sigma, cutoff) reduced for ``fix wall/region``, contact at ``contact`` (reduced).

    ``eps`` is the pair depth and ``k`` the pair stiffness (reduced): LJ-type walls take the
    depth, ``harmonic`` (E = K (r - rc)^2) takes K = k / 2, the pair's own contact stiffness.
    """
    rmin_over_sigma = RMIN_OVER_SIGMA[wall.style]
    # the Wall's epsilon (J), sigma and cutoff (m) in reduced units
    sigma = wall.sigma / S.length if wall.sigma is not None else contact / rmin_over_sigma
    cutoff = wall.cutoff / S.length if wall.cutoff is not None else sigma * rmin_over_sigma
    if wall.style == "harmonic":  # E = K (r - rc)^2: contact at rc, K from eps/sigma^2
        cutoff = contact if wall.cutoff is None else wall.cutoff / S.length
    default = 0.5 * k if wall.style == "harmonic" else eps
    return (wall.epsilon / S.energy if wall.epsilon is not None else default), sigma, cutoff


@dataclass(frozen=True)
class _Frame:
    """What every part of the context reads: the object, its material and load (SI unless
    named reduced)."""

    scene: Scene
    model: ParticleModel
    material: object
    g: np.ndarray  # m/s^2
    gnorm: float
    down: np.ndarray  # unit vector along gravity (-z without gravity)
    height: float  # object's extent along the vertical, m
    density: float
    young: float  # bulk Young modulus of the material at stiffness 1
    stiffness: float
    omega: float  # rad/s, stiffest pair
    mu_min: float  # kg, lightest reduced mass
    dt: float  # s
    pairs: tuple  # reduced pair records (:func:`_pairs`)
    t_wave: float  # s, transit of the object at the chain sound speed
    pos: np.ndarray  # (n, 3) reduced positions, centred at the centroid
    velocity: np.ndarray  # (3,) reduced initial velocity

    @property
    def S(self) -> Scales:
        return self.material.scales

    @property
    def up(self) -> np.ndarray:
        return -self.down

    @property
    def r0_min(self) -> float:
        return min(q["r0"] for q in self.pairs)

    @property
    def r_skin(self) -> float:
        return float(self.material.radii[0]) / self.S.length

    @property
    def wall_energy(self) -> tuple[float, float]:
        """(depth, stiffness) of the skin pair, reduced: the walls' defaults."""
        q = self.pairs[0]
        return q["epsilon"], q["epsilon"] * q["n"] * q["m"] / q["r0"] ** 2

    def wall(self, wall: Wall) -> tuple[float, float, float]:
        """``fix wall/region`` coefficients of ``wall`` against the skin particles."""
        return _wall_coeffs(wall, self.r_skin, *self.wall_energy, self.S)

    def steps(self, t: float) -> int:
        """Steps of ``t`` seconds, at least one."""
        return max(1, int(round(t / self.dt)))


def _check_dimension(scene: Scene, model: ParticleModel, material):
    if model.dimension == 2 and (scene.gravity[2] != 0 or scene.object.velocity[2] != 0):
        raise InvalidInput("gravity", scene.gravity, "a 2D object moves in the x-y plane: give gravity and "
                           "object.velocity with z = 0, e.g. gravity = [0, -9.81, 0]")
    if model.dimension == 2 and scene.kind in ("compress", "indent"):
        raise InvalidInput("scene kind", scene.kind, f"a 2D {scene.kind} test is not supported: use a 3D object")
    if model.dimension != material.scales.dimension:
        raise InvalidInput("object dimension", model.dimension, f"the material is {material.scales.dimension}D")


def _pairs(material, stiffness: float) -> list[dict]:
    """Every type pair i <= j, reduced, its epsilon times ``stiffness``."""
    return [dict(i=i, j=j, epsilon=q.epsilon * stiffness, r0=q.r0, n=q.n, m=q.m, rc=q.rc)
            for i, j, q in material.reduced_pairs]


def _frame(scene: Scene, model: ParticleModel, material) -> _Frame:
    """Load and stiffness (``load_ratio`` sets it from rho g H / E), time step, wave transit time."""
    S: Scales = material.scales
    spec = scene.object
    g = np.asarray(scene.gravity, dtype=float)
    gnorm = float(np.linalg.norm(g))
    down = g / gnorm if gnorm > 0 else np.array([0.0, 0.0, -1.0])
    height = object_height(model, -down)
    rho = object_density(model, material)
    young = bulk_young(material)
    stiffness = spec.stiffness
    if spec.load_ratio is not None:
        if gnorm == 0:
            raise InvalidInput("object.load_ratio", spec.load_ratio, "needs gravity (rho g H / E)")
        stiffness = rho * gnorm * height / spec.load_ratio / young
    omega, mu_min = stiffest_pair(material.pairs, material.masses, stiffness)
    dt = scene.dt if scene.dt is not None else scene.dt_factor * material.dt / math.sqrt(stiffness)
    pairs = _pairs(material, stiffness)
    r0_min = min(q["r0"] for q in pairs)
    pos = model.require("si", "a scene's object").to_reduced(S).positions
    return _Frame(scene=scene, model=model, material=material, g=g, gnorm=gnorm, down=down, height=height,
                  density=rho, young=young, stiffness=stiffness, omega=omega, mu_min=mu_min, dt=dt,
                  pairs=tuple(pairs), t_wave=height / (r0_min * S.length * omega / math.sqrt(2)),
                  pos=pos - pos.mean(axis=0), velocity=np.asarray(spec.velocity, float) / S.velocity)


def _damping(f: _Frame) -> tuple[dict, float]:
    """The deck's damping (reduced) and the relaxation time, s: ``periods`` of the stiffest
    pair unless given; friction's k_d = mu_min / time on every pair (dpd/tstat, eq. 8)."""
    S, d = f.S, f.scene.damping
    relax_time = d.time if d.time is not None else d.periods * 2 * math.pi / f.omega
    damping = {"kind": d.kind, "time": relax_time / S.time, "seed": int(d.seed)}
    if d.kind == "friction":
        kd = (f.mu_min / S.mass) / (relax_time / S.time)
        damping["pairs"] = [dict(i=q["i"], j=q["j"], gamma=PairwiseFriction(kd).dpd_gamma(q["r0"], d.cutoff * q["r0"]),
                                 rc=d.cutoff * q["r0"]) for q in f.pairs]
        damping["rc"] = max(x["rc"] for x in damping["pairs"])
        damping["k_d"] = kd * S.mass / S.time
    return damping, relax_time


# --------------------------------------------------------------------------------------
# the kinds: (phases, context entries, initial velocity)


def _drop(f: _Frame, damping: dict):
    """Floor just below the object; the fall from ``height`` (or the one of ``impact_ratio``)
    done exactly into the initial velocity; impact, then the release (gravity and floor gone)."""
    scene, S = f.scene, f.S
    r0_min, g_red = f.r0_min, f.g / S.acceleration
    wall = f.wall(scene.floor)
    gap = 0.25 * r0_min  # start just above contact; the rest of the fall is done exactly
    floor_level = float((f.pos @ f.up).min()) - wall[2] - gap
    height = scene.height
    if scene.impact_ratio is not None:
        eps1 = f.material.pair(1, 1).epsilon * f.stiffness
        height = scene.impact_ratio * eps1 / (float(f.model.masses.mean()) * f.gnorm)
    h_red = max(height / S.length - gap, 0.0)
    vel = f.velocity + f.down * math.sqrt(2 * float(np.linalg.norm(g_red)) * h_red)
    extra = dict(floor=dict(style=scene.floor.style, eps=wall[0], sigma=wall[1], cutoff=wall[2],
                            point=(f.up * floor_level).tolist(), normal=f.up.tolist()))
    v_imp = float(np.linalg.norm(vel))
    t_contact = gap / v_imp if v_imp > 0 else math.sqrt(2 * gap / float(np.linalg.norm(g_red)))
    duration = scene.duration if scene.duration is not None else t_contact * S.time + 12 * f.t_wave
    phases = [dict(name="impact", steps=f.steps(duration), begin=[])]
    release = scene.release if scene.release is not None else 12 * f.t_wave
    if release > 0:
        phases.append(dict(name="release", steps=f.steps(release), begin=["gravity", "floor"]))
        # the set the drop left: the released object quenched (its vibration minimised away)
        extra["quench"] = dict(ftol=MIN_FTOL, iterations=QUENCH_ITERATIONS, etol=QUENCH_ETOL)
    extra["height"] = height
    return phases, extra, vel


def _fall(f: _Frame, damping: dict):
    """Gravity alone."""
    duration = f.scene.duration if f.scene.duration is not None else 6 * f.t_wave
    return [dict(name="fall", steps=f.steps(duration), begin=[])], {}, f.velocity


def _compress(f: _Frame, damping: dict):
    """Quasi-static compression along the vertical between gripped end layers (the deck places
    the grips at the relaxed faces), in ``COMPRESS_INCREMENTS`` relaxed increments of the strain
    (or at the scene's ``strain_steps``);
    the strain from the grips' centres of mass, the interior core's measured in the deck."""
    scene, r0_min = f.scene, f.r0_min
    ez = f.up
    lo, hi = float((f.pos @ ez).min()), float((f.pos @ ez).max())
    length = hi - lo
    totals = scene.strain_steps or [scene.strain * (k + 1) / COMPRESS_INCREMENTS for k in range(COMPRESS_INCREMENTS)]
    # each increment maps the current positions about the bottom: the k-th total strain s_k is
    # reached by 1 - (1 - s_k) / (1 - s_k-1) of the current length
    before = [0.0, *totals[:-1]]
    extra = dict(plates=dict(grip=GRIP * r0_min, increments=[1 - (1 - s) / (1 - b) for s, b in zip(totals, before)],
                             ftol=COMPRESS_FTOL, dmax=0.5 * scene.guard_displacement * r0_min,
                             iterations=COMPRESS_ITERATIONS,
                             mid_lo=0.5 * (lo + hi) - 0.6 * r0_min, mid_hi=0.5 * (lo + hi) + 0.6 * r0_min,
                             core_half=0.25 * length + 0.1 * r0_min, half_gap=0.2 * r0_min,
                             core_a=(lo + 0.25 * length - 0.6 * r0_min, lo + 0.25 * length + 0.6 * r0_min),
                             core_b=(hi - 0.25 * length - 0.6 * r0_min, hi - 0.25 * length + 0.6 * r0_min)),
                 # a modulus is a small difference of forces: the start must be the converged
                 # equilibrium (a fill's packing needs ~10^4 FIRE steps; 2000 left it creeping)
                 min_iterations=COMPRESS_MIN_ITERATIONS)
    return [], extra, f.velocity


def _indent(f: _Frame, damping: dict):
    """A rigid sphere pressed quasi-statically into the object's top, on the vertical through its
    centroid, the base layer glued (held in every direction): ``depth_steps`` past the first
    contact of the sphere's surface with a particle's, each relaxed by conjugate gradients."""
    scene, S, r0_min = f.scene, f.S, f.r0_min
    width = np.ptp(f.pos[:, :2], axis=0).min()
    radius = scene.indenter_radius / S.length if scene.indenter_radius is not None else 0.25 * width
    depths = [d / S.length for d in scene.depth_steps] or \
        [2 * f.r_skin * (k + 1) / INDENT_INCREMENTS for k in range(INDENT_INCREMENTS)]
    if depths[-1] >= radius:
        raise InvalidInput("depth_steps", f"{depths[-1] * S.length:.4g} m", f"deeper than the indenter's radius "
                           f"({radius * S.length:.4g} m): a sphere that deep is no longer a cap; use a larger "
                           "indenter_radius or shallower depths")
    if depths[-1] >= 0.5 * f.height / S.length:
        raise InvalidInput("depth_steps", f"{depths[-1] * S.length:.4g} m", f"half the object's height "
                           f"({f.height:.4g} m) or more: that is not an indentation")
    reach = radius + f.r_skin  # the sphere's centre to a skin particle's at contact
    if not np.any(f.pos[:, 0] ** 2 + f.pos[:, 1] ** 2 < reach * reach):  # the deck finds the contact itself
        raise InvalidInput("indenter_radius", radius * S.length, "the indenter, above the centroid, misses the "
                           "object (nothing under it): the object has a hole there")
    extra = dict(indenter=dict(radius=reach, k=INDENT_K, grip=GRIP * r0_min, increments=depths, ftol=COMPRESS_FTOL,
                               dmax=0.5 * scene.guard_displacement * r0_min, iterations=COMPRESS_ITERATIONS),
                 indenter_radius=radius * S.length, min_iterations=COMPRESS_MIN_ITERATIONS)
    return [], extra, f.velocity


def _volume(f: _Frame, damping: dict):
    """Settle, then r0 -> r0' = s r0 with s = volume_ratio^(1/dimension) (paper §4.1.2)."""
    scene, S = f.scene, f.S
    s = scene.volume_ratio ** (1.0 / f.model.dimension)
    settle = scene.duration if scene.duration is not None else 20 * f.t_wave
    phases = [dict(name="settle", steps=f.steps(0.25 * settle), begin=[]),
              dict(name="grow", steps=f.steps(settle), begin=["r0"])]
    extra = dict(scaled_radii=[float(r) / S.length * s for r in f.material.radii], length_scale=s,
                 scaled_damping=dict(damping, pairs=[dict(x, rc=x["rc"] * s) for x in damping["pairs"]])
                 if damping["kind"] == "friction" else damping)
    return phases, extra, f.velocity


def _relax(f: _Frame, damping: dict):
    """Damped relaxation."""
    duration = f.scene.duration if f.scene.duration is not None else 30 * f.t_wave
    return [dict(name="relax", steps=f.steps(duration), begin=[])], {}, f.velocity


def _cut(f: _Frame, damping: dict):
    """A thin blade down through the object (paper figures 2-3) onto a floor just below it.

    The blade (unless the scene gives a ``block`` obstacle) is a slab half a skin diameter thick
    across x through the centroid, unbounded along the other horizontal axis, starting just above
    the top and stopping one skin diameter above the floor's contact.  A blade moving more than the
    guard's per-step displacement is refused: a particle it pushes moves with it, and the guard
    would stop the run at once."""
    scene, S, r_skin = f.scene, f.S, f.r_skin
    D = f.model.dimension
    up = np.array([0.0, 1.0, 0.0]) if D == 2 else np.array([0.0, 0.0, 1.0])
    v_axis = 1 if D == 2 else 2
    wall = f.wall(scene.floor)
    h = f.pos @ up
    floor_level = float(h.min()) - wall[2] - 0.25 * f.r0_min
    chain = f.r0_min * S.length * f.omega / math.sqrt(2)  # m/s, the chain sound speed
    speed = scene.blade_speed if scene.blade_speed is not None else 0.02 * chain
    v_max = scene.guard_displacement * f.r0_min * S.length / f.dt
    if speed > v_max:
        raise InvalidInput("blade_speed", speed, f"at most {v_max:.4g} m/s at dt = {f.dt:.4g} s (the guard's "
                           f"{scene.guard_displacement:g} r0 per step); lower the speed or the time step")
    extra = dict(floor=dict(style=scene.floor.style, eps=wall[0], sigma=wall[1], cutoff=wall[2],
                            point=(up * floor_level).tolist(), normal=up.tolist()), blade_speed=speed,
                 blade_speed_max=v_max)
    if not any(ob.shape == "block" for ob in scene.obstacles):
        bw = f.wall(Wall(style="lj93"))
        lo = [-0.25 * r_skin, None, None]
        hi = [0.25 * r_skin, None, None]
        bottom = float(h.max()) + bw[2] + 0.25 * f.r0_min
        lo[v_axis], hi[v_axis] = bottom, bottom + float(h.max() - h.min()) + 4 * f.r0_min
        travel = bottom - (float(h.min()) + 2 * r_skin)
        extra["blade"] = [dict(id="ljw_blade", shape="block", lo=lo, hi=hi,
                               velocity=(-up * speed / S.velocity).tolist(), omega=0.0, style="lj93",
                               eps=bw[0], sigma=bw[1], cutoff=bw[2])]
        duration = scene.duration if scene.duration is not None else travel * S.length / speed
    else:
        duration = scene.duration if scene.duration is not None else 12 * f.t_wave
    return [dict(name="cut", steps=f.steps(duration), begin=[])], extra, f.velocity


_KINDS = {"drop": _drop, "fall": _fall, "compress": _compress, "indent": _indent, "volume": _volume, "relax": _relax, "cut": _cut}


def _obstacles(f: _Frame) -> list[dict]:
    """The obstacles' regions, motions and walls, reduced."""
    S, out = f.S, []
    for k, ob in enumerate(f.scene.obstacles):
        w = f.wall(ob.wall)
        c, half = np.asarray(ob.center, float) / S.length, 0.5 * np.asarray(ob.size, float) / S.length
        out.append(dict(id=f"ljw_tool{k}", shape=ob.shape, axis=ob.axis, lo=(c - half).tolist(), hi=(c + half).tolist(),
                        center=(np.asarray(ob.center, float) / S.length).tolist(), radius=ob.radius / S.length,
                        velocity=(np.asarray(ob.velocity, float) / S.velocity).tolist(),
                        omega=ob.angular_velocity * S.time, pivot=(np.asarray(ob.pivot, float) / S.length).tolist(),
                        rotation_axis=list(map(float, ob.rotation_axis)),
                        style=ob.wall.style, eps=w[0], sigma=w[1], cutoff=w[2]))
    return out


def _number_phases(phases: list[dict]) -> int:
    """Give each phase its step range (start, end); the total steps."""
    start = 0
    for ph in phases:
        ph["start"], ph["end"] = start, start + ph["steps"]
        start = ph["end"]
    return start


def _figures(f: _Frame, damping: dict, relax_time: float, steps: int, extra: dict) -> dict:
    """The run's SI figures for the manifest."""
    material, stiffness = f.material, f.stiffness
    figures = dict(dt=f.dt, dt_recommended=material.dt / math.sqrt(stiffness), stiffness=stiffness,
                   young_modulus=f.young * stiffness, object_height=f.height, density=f.density,
                   omega_max=f.omega, wave_time=f.t_wave, relaxation_time=relax_time,
                   load_ratio=f.density * f.gnorm * f.height / (f.young * stiffness),
                   steps=steps, natoms=len(f.model), layer_spacing=kernel_spacing(material) / math.sqrt(2.0))
    for key in ("blade_speed", "blade_speed_max", "indenter_radius"):
        if key in extra:
            figures[key] = extra[key]
    if "height" in extra:
        figures["height"] = extra["height"]
        eps1 = material.pair(1, 1).epsilon * stiffness
        figures["impact_ratio"] = float(f.model.masses.mean()) * f.gnorm * extra["height"] / eps1
    if damping["kind"] == "friction":
        figures["k_d"] = damping["k_d"]
    return figures


def deck_context(scene: Scene, model: ParticleModel, material) -> dict:
    """Everything the scene's deck needs, in reduced units, and the run's SI figures.

    Parameters
    ----------
    scene : Scene
    model : ParticleModel
        The object, SI positions ``(n, 3) float``.
    material : Material
        Its pairs and scales (the deck runs in ``units lj`` with ``material.scales``).

    Returns
    -------
    dict
        ``deck``: the template's context (JSON-ready; the pair tables are added by
        :func:`~ljworkflow.scene.run.prepare`), ``derived``: the SI figures,
        ``positions``: ``(n, 3) float`` reduced positions centred at the centroid,
        ``material``: the material at the scene's stiffness, ``scaled_material``: the same
        with r0 scaled by the volume change (None for other kinds).
    """
    _check_dimension(scene, model, material)
    f = _frame(scene, model, material)
    S = f.S
    damping, relax_time = _damping(f)
    phases, extra, vel = _KINDS[scene.kind](f, damping)
    extra["obstacles"] = _obstacles(f) + extra.pop("blade", [])
    extra.setdefault("min_iterations", MIN_ITERATIONS)
    steps = _number_phases(phases)
    g_red = f.g / S.acceleration
    rc_max = max(q["rc"] for q in f.pairs)
    o = scene.outputs
    ctx = dict(
        title=f"ljworkflow scene {scene.name} ({scene.kind})", scales=S.to_dict(), dimension=model.dimension,
        boundary="m m m" if model.dimension == 3 else "m m p", pairs=list(f.pairs), rc_max=rc_max, damping=damping,
        gravity=dict(magnitude=float(np.linalg.norm(g_red)), vector=f.down.tolist()) if f.gnorm > 0 else None,
        velocity=vel.tolist(), dt=f.dt / S.time, phases=phases, minimize=bool(scene.minimize),
        dump_every=int(o.dump_every), thermo_every=int(o.thermo_every), restart_every=int(o.restart_every),
        guard_every=int(scene.guard_every), neighbor_skin=0.3 * f.r0_min, dx_max=scene.guard_displacement * f.r0_min,
        box_pad=rc_max + 2.0, ntypes=material.ntypes, radii=[float(r) / S.length for r in material.radii],
        kind=scene.kind, min_ftol=MIN_FTOL, **extra)
    run_material = scaled_material(material, f.stiffness)
    return {"deck": ctx, "derived": _figures(f, damping, relax_time, steps, extra), "positions": f.pos,
            "material": run_material,
            "scaled_material": scaled_material(run_material, 1.0, extra["length_scale"])
            if "length_scale" in extra else None}


def render_deck(ctx: dict, restart: str | None = None, restart_step: int = 0) -> str:
    """The deck text of a scene context (:func:`deck_context`'s ``deck``, or a manifest's).

    Parameters
    ----------
    ctx : dict
        The stored context, scales as a dict.
    restart : str, optional
        A restart file to continue from (``in.resume.lmp``): read_restart, the phases that
        ended by ``restart_step`` only re-apply their changes, outputs appended.
    restart_step : int
        The restart file's step.

    Returns
    -------
    str
    """
    scales = Scales.from_dict(ctx["scales"])
    return engine.render(TEMPLATE, **{**ctx, "scales": scales}, restart=restart, restart_step=int(restart_step))
