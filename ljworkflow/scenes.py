"""Deformation scenes (paper §4.1, §6): gravity, floors and plates, damping, volume change.

A :class:`Scene` is a plain frozen record (read from TOML or built in Python); :func:`prepare`
turns it into a standalone run directory (``in.lmp`` + the data and files it reads +
``manifest.json`` with status ``prepared``); :func:`run` runs that directory in this process
(:class:`ljworkflow.engine.Simulation`) or through ``mpirun lmp`` (:func:`ljworkflow.engine.run_mpirun`)
-- the same deck either way -- and writes the measured figures into the manifest.

Order of operations of :func:`run`::

    prepare(scene, out)            # object.data, in.lmp, manifest (prepared)
    status -> running
    execute in.lmp                 # minimise (optional), phases, restart files every N steps
        guard: non-finite energy, per-step displacement from speed or force above the limit
    measure(out)                   # figures from dumps / thermo.csv / data files (analysis.py)
    status -> complete (figures)   # failed (error, step, suggested dt) / interrupted (SIGINT)

Units: the scene's quantities are SI; decks run in ``units lj`` with the material's scales.
Kinds: ``drop`` (floor, optional release phase), ``fall`` (gravity only), ``compress`` (two
plates), ``volume`` (r0 -> r0' for a volume ratio), ``relax`` (damped relaxation).
"""

from __future__ import annotations

import math
import os
import re
import signal
import time
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from . import engine
from .errors import InvalidInput, LammpsError, LostAtoms, RunInterrupted, UnstableSimulation
from .particles import ParticleModel, write_data
from .rundir import RunDirectory, now
from .units import Scales

KINDS = ("drop", "fall", "compress", "volume", "relax")
WALL_STYLES = ("lj93", "lj126", "lj1043", "colloid", "harmonic")
DAMPING_KINDS = ("none", "langevin", "friction")
DECK = "in.lmp"
RESUME_DECK = "in.resume.lmp"
DUMP = "traj.lammpstrj"
THERMO = "thermo.csv"
TEMPLATE = "scene_deck.j2"
_RESTART = re.compile(r"^restart\.(\d+)$")


# --------------------------------------------------------------------------------------
# scene records


@dataclass(frozen=True)
class ObjectSpec:
    """The object: a fill run directory, or a built-in ``ball``/``cube`` when ``fill`` is None
    (fcc in 3D; in ``dimension`` 2 a hexagonal disc/square, gravity then in the x-y plane).

    size : built-in object's radius (ball) or edge (cube) in particle spacings
    particle_radius : m, density : kg/m^3 (2D: kg/m^2), young_modulus : Pa (2D: N/m) (built-in material)
    stiffness : multiplies every pair's epsilon (all forces scale with it at fixed geometry)
    load_ratio : if set, the stiffness is chosen so rho g H / E equals it (H: object height)
    """

    fill: str | None = None
    shape: str = "ball"
    size: float = 5.0
    particle_radius: float = 1e-3
    density: float = 1000.0
    young_modulus: float = 2.0e4
    stiffness: float = 1.0
    load_ratio: float | None = None
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dimension: int = 3

    def __post_init__(self):
        if self.dimension not in (2, 3):
            raise InvalidInput("object dimension", self.dimension, "2 or 3")


@dataclass(frozen=True)
class Wall:
    """A plane acting through ``fix wall/region`` (floor, plates); ``style`` one of WALL_STYLES.

    epsilon : J, sigma and cutoff : m; None -> contact at the skin particle radius with the
    material's pair energy, cutoff at the wall potential's minimum (purely repulsive).
    """

    style: str = "lj93"
    epsilon: float | None = None
    sigma: float | None = None
    cutoff: float | None = None


@dataclass(frozen=True)
class Obstacle:
    """A rigid obstacle or tool: a LAMMPS region acting through ``fix wall/region``, with a
    prescribed motion: rotation at constant ``angular_velocity`` (rad/s, right-handed about
    ``rotation_axis`` through ``pivot``; region ``rotate`` with an angle variable), then
    translation at constant ``velocity`` (m/s; region ``move`` variables) of the whole, pivot
    included.  Positions in m relative to the object's centroid.

    shape : ``sphere`` (center, radius) or ``cylinder`` (axis "x"/"y"/"z", center: the two
    coordinates across the axis + unused third, radius; infinite along the axis).  A wall is
    frictionless: a tool turning about its own axis pushes nothing, a paddle (an off-pivot
    cylinder) sweeps.
    """

    shape: str = "sphere"
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 1e-3
    axis: str = "z"
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular_velocity: float = 0.0
    rotation_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    pivot: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wall: Wall = field(default_factory=Wall)

    def __post_init__(self):
        if self.shape not in ("sphere", "cylinder"):
            raise InvalidInput("obstacle shape", self.shape, "sphere or cylinder")
        if self.axis not in ("x", "y", "z"):
            raise InvalidInput("obstacle axis", self.axis, "x, y or z")
        if not self.radius > 0:
            raise InvalidInput("obstacle radius", self.radius, "m, > 0")
        if self.wall.style not in WALL_STYLES:
            raise InvalidInput("obstacle wall style", self.wall.style, f"one of {WALL_STYLES} (fix wall/region styles)")
        if self.angular_velocity and not np.linalg.norm(np.asarray(self.rotation_axis, float)) > 0:
            raise InvalidInput("obstacle rotation_axis", self.rotation_axis, "a non-zero vector")


@dataclass(frozen=True)
class Damping:
    """``none``, ``langevin`` (zero temperature) or ``friction`` (pairwise, paper eq. 8).

    time : s, velocity relaxation time (langevin ``damp``; friction: ``k_d = mu_min / time``
    for the lightest pair); None -> ``periods`` periods of the stiffest pair vibration.
    cutoff : friction range in units of the pair's r0 (dpd/tstat weight ``(1-r/rc)^2``).
    """

    kind: str = "friction"
    time: float | None = None
    periods: float = 10.0
    cutoff: float = 1.5
    seed: int = 4928459


@dataclass(frozen=True)
class Outputs:
    """Cadence in steps: dumps (``id type x y z vx vy vz radius``), thermo CSV rows, restarts;
    ``restart_keep``: how many of the newest restart files stay (the one a resume reads is never
    deleted while it runs)."""

    dump_every: int = 200
    thermo_every: int = 50
    restart_every: int = 1000
    restart_keep: int = 3


@dataclass(frozen=True)
class Scene:
    """One deformation scene.  SI throughout.

    duration : s of the main phase (None: automatic from the object's wave transit time)
    dt : s (None: the material's recommended dt, times ``dt_factor``)
    gravity : m/s^2 vector
    height : drop height, m, of the object's bottom above the floor contact
    impact_ratio : if set, the height giving this impact energy per particle / pair binding energy
    release : s of the release phase of a drop (gravity and floor removed: contact gone)
    strain, strain_rate : compression (dimensionless, 1/s)
    volume_ratio : target V'/V of a volume change
    """

    kind: str = "drop"
    name: str = "scene"
    object: ObjectSpec = field(default_factory=ObjectSpec)
    damping: Damping = field(default_factory=Damping)
    outputs: Outputs = field(default_factory=Outputs)
    floor: Wall = field(default_factory=Wall)
    obstacles: tuple[Obstacle, ...] = ()
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    duration: float | None = None
    dt: float | None = None
    dt_factor: float = 1.0
    height: float = 0.0
    impact_ratio: float | None = None
    release: float | None = None
    strain: float = 0.01
    strain_rate: float | None = None
    volume_ratio: float = 1.2
    minimize: bool = True
    guard_every: int = 5
    guard_displacement: float = 0.05

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InvalidInput("scene kind", self.kind, f"one of {KINDS}")
        if self.floor.style not in WALL_STYLES:
            raise InvalidInput("floor style", self.floor.style, f"one of {WALL_STYLES} (fix wall/region styles)")
        if self.damping.kind not in DAMPING_KINDS:
            raise InvalidInput("damping kind", self.damping.kind, f"one of {DAMPING_KINDS}")
        for name in ("dt_factor", "volume_ratio"):
            if not getattr(self, name) > 0:
                raise InvalidInput(name, getattr(self, name), "must be > 0")
        for name in ("dump_every", "thermo_every", "restart_every", "restart_keep"):
            if int(getattr(self.outputs, name)) < 1:
                raise InvalidInput(f"outputs.{name}", getattr(self.outputs, name), "must be >= 1 step")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        subs = {"object": ObjectSpec, "damping": Damping, "outputs": Outputs, "floor": Wall}
        known = {f.name for f in fields(cls)}
        bad = sorted(set(d) - known)
        if bad:
            raise InvalidInput("scene key", bad[0], f"one of {sorted(known)}")
        kw = {}
        for k, v in d.items():
            if k in subs:
                sub_known = {f.name for f in fields(subs[k])}
                extra = sorted(set(v) - sub_known)
                if extra:
                    raise InvalidInput(f"[{k}] key", extra[0], f"one of {sorted(sub_known)}")
                v = subs[k](**{a: tuple(b) if isinstance(b, list) else b for a, b in v.items()})
            elif k == "obstacles":
                v = tuple(_obstacle(o) for o in v)
            elif isinstance(v, list):
                v = tuple(v)
            kw[k] = v
        return cls(**kw)


def _obstacle(d: dict) -> Obstacle:
    known = {f.name for f in fields(Obstacle)}
    extra = sorted(set(d) - known)
    if extra:
        raise InvalidInput("[[obstacles]] key", extra[0], f"one of {sorted(known)}")
    d = {a: tuple(b) if isinstance(b, list) else b for a, b in d.items()}
    if isinstance(d.get("wall"), dict):
        d["wall"] = Wall(**d["wall"])
    return Obstacle(**d)


def load_scene(path: str | os.PathLike) -> Scene:
    """Read a TOML scene file (keys as :class:`Scene`, tables [object] [damping] [outputs] [floor])."""
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InvalidInput("scene file", str(path), f"cannot be read as TOML: {exc}") from exc
    d.setdefault("name", path.stem)
    obj = d.get("object", {})
    if obj.get("fill") and not Path(obj["fill"]).is_absolute():  # relative to the scene file
        obj["fill"] = str((path.parent / obj["fill"]).resolve())
    return Scene.from_dict(d)


#: Built-in scenes.  Drop defaults come from the regime map (benchmarks/regime_map.py):
#: elastic at rho g H / E = 0.002 and impact energy 0.05 eps per particle (RMSD 0.2 % of the
#: size after release), plastic (very deformable) at rho g H / E = 0.1 and 0.3 eps per
#: particle (RMSD 24 %, intact); rho g H / E = 0.1 at 3 eps fragments.
BUILTIN: dict[str, Scene] = {
    "drop-elastic": Scene(kind="drop", name="drop-elastic", object=ObjectSpec(load_ratio=0.002),
                          impact_ratio=0.05, damping=Damping("friction", periods=10.0)),
    # the collapse squeezes the bottom layers hard: at the recommended dt the guard stops it
    # (step ~290, displacement per step > 5 % of r0); half of it runs clean
    "drop-plastic": Scene(kind="drop", name="drop-plastic", object=ObjectSpec(load_ratio=0.1),
                          impact_ratio=0.3, dt_factor=0.5, damping=Damping("friction", periods=10.0)),
    "compress": Scene(kind="compress", name="compress", object=ObjectSpec(shape="cube", size=8), gravity=(0, 0, 0),
                      strain=0.001, damping=Damping("friction", periods=5.0)),
    "volume-change": Scene(kind="volume", name="volume-change", gravity=(0, 0, 0), volume_ratio=1.2,
                           damping=Damping("langevin", periods=5.0)),
    "relax": Scene(kind="relax", name="relax", gravity=(0, 0, 0), minimize=False,
                   damping=Damping("langevin", periods=20.0)),
    "free-fall": Scene(kind="fall", name="free-fall", minimize=False),
}


def builtin(name: str, **changes) -> Scene:
    if name not in BUILTIN:
        raise InvalidInput("scene", name, f"a TOML file or a built-in scene: {sorted(BUILTIN)}")
    return replace(BUILTIN[name], **changes)


# --------------------------------------------------------------------------------------
# material and object


def builtin_material(spec: ObjectSpec, rc_factor: float = 1.6):
    """LJ 12-6 material (:func:`ljworkflow.targets.derive`) of the built-in object: radius,
    Young modulus and density of ``spec``; cutoff ``rc_factor`` r0 (two neighbour shells:
    the shortest the elastic response needs, ~2.4x fewer pairs than eta_c = 0.02)."""
    from .targets import derive

    return derive(spec.particle_radius, young=spec.young_modulus, density=spec.density,
                  rc=rc_factor * 2.0 * spec.particle_radius, dimension=spec.dimension)


def scaled_material(material, stiffness: float = 1.0, length: float = 1.0):
    """``material`` with every epsilon times ``stiffness`` and every r0, rc times ``length``."""
    pairs = tuple((i, j, replace(p, epsilon=p.epsilon * stiffness, r0=p.r0 * length, rc=p.rc * length))
                  for i, j, p in material.pairs)
    return replace(material, pairs=pairs)


def builtin_object(spec: ObjectSpec, material) -> ParticleModel:
    """fcc ``ball`` (radius ``size`` spacings) or ``cube`` (edge ``size`` spacings), centred at 0;
    in 2D (``spec.dimension``) the hexagonal disc / square of the plane's packing."""
    from .lattice import default_packing, equilibrium_spacing

    p = material.pair(1, 1)
    a = equilibrium_spacing(p.potential, p.rc, default_packing(spec.dimension))  # nearest-neighbour distance, m
    if spec.dimension == 2:
        return _hex_object(spec, material, a)
    c = a * math.sqrt(2.0)  # cubic cell
    k = int(math.ceil(spec.size)) + 2
    g = np.arange(-k, k + 1)
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    cells = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 1, 3)
    pts = ((cells + base).reshape(-1, 3)) * c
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
    k = int(math.ceil(spec.size / math.sqrt(0.75))) + 2
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    pts = np.stack([(i + 0.5 * (j % 2)) * a, j * a * math.sqrt(0.75), 0.0 * i], -1).reshape(-1, 3)
    if spec.shape == "ball":
        pts = pts[np.linalg.norm(pts, axis=1) <= spec.size * a + 1e-9 * a]
    elif spec.shape == "cube":
        pts = pts[np.all(np.abs(pts[:, :2]) <= 0.5 * spec.size * a + 1e-9 * a, axis=1)]
    else:
        raise InvalidInput("object shape", spec.shape, "built-in objects: 'ball' or 'cube' (or give a fill)")
    pts = pts - pts.mean(axis=0)
    return ParticleModel(positions=pts, radii=material.radii[0], types=1, masses=material.masses[0], dimension=2)


def load_object(spec: ObjectSpec):
    """(model, material) of the scene's object: a fill run directory or the built-in one."""
    if spec.fill is None:
        material = builtin_material(spec)
        return builtin_object(spec, material), material
    from .fill import load_fill  # the filling stage; reads object.data + manifest

    rec = load_fill(spec.fill)
    return rec.model, rec.material


# --------------------------------------------------------------------------------------
# deck context


def _pair_omega(material, stiffness: float) -> tuple[float, float]:
    """(omega_max rad/s of the stiffest pair, lightest reduced mass kg)."""
    nt = material.ntypes
    om, mu_min = 0.0, math.inf
    for i in range(1, nt + 1):
        for j in range(i, nt + 1):
            p = material.pair(i, j)
            mi, mj = material.masses[i - 1], material.masses[j - 1]
            mu = mi * mj / (mi + mj)
            om = max(om, math.sqrt(p.potential.stiffness * stiffness / mu))
            mu_min = min(mu_min, mu)
    return om, mu_min


def _object_height(model: ParticleModel, axis: np.ndarray) -> float:
    h = model.positions @ axis
    return float(h.max() - h.min() + 2 * model.radii.max())


def _packing(material) -> str:
    from .lattice import default_packing

    return default_packing(material.scales.dimension)


def _object_density(model: ParticleModel, material) -> float:
    """kg/m^3 (2D: kg/m^2): mean mass over the packing's volume (area) per particle."""
    from .lattice import volume_per_particle

    return float(model.masses.mean() / volume_per_particle(_packing(material), _spacing(material)))


def _spacing(material) -> float:
    """Nearest-neighbour distance of the kernel pair's packing (fcc; 2D hexagonal) at zero pressure, m."""
    from .lattice import equilibrium_spacing

    p = material.pair(material.ntypes, material.ntypes)
    return float(equilibrium_spacing(p.potential, p.rc, _packing(material)))


def _material_young(material) -> float:
    """Isotropic (VRH) Young modulus of the kernel pair's packing, Pa (2D: N/m): the bulk stiffness."""
    from .lattice import elastic_constants

    p = material.pair(material.ntypes, material.ntypes)
    return float(elastic_constants(p.potential, p.rc, _packing(material)).young)


#: distance of a wall potential's minimum (the contact) in units of its sigma
_RMIN_OVER_SIGMA = {"lj93": (2 / 5) ** (1 / 6), "lj126": 2 ** (1 / 6), "lj1043": 1.0, "colloid": 1.0, "harmonic": 1.0}


def _wall_contact(wall: Wall, coeffs: tuple[float, float, float]) -> float:
    """Distance from the wall at which a particle rests (the potential's minimum), reduced."""
    return coeffs[2] if wall.style == "harmonic" else coeffs[1] * _RMIN_OVER_SIGMA[wall.style]


def _wall_coeffs(wall: Wall, contact: float, eps: float, k: float, S: Scales) -> tuple[float, float, float]:
    """(epsilon, sigma, cutoff) reduced for ``fix wall/region``, contact at ``contact`` (reduced).

    ``eps`` is the pair depth and ``k`` the pair stiffness (reduced): LJ-type walls take the
    depth, ``harmonic`` (E = K (r - rc)^2) takes K = k / 2, the pair's own contact stiffness.
    """
    rmin_over_sigma = _RMIN_OVER_SIGMA[wall.style]
    # the Wall's epsilon (J), sigma and cutoff (m) in reduced units
    sigma = wall.sigma / S.length if wall.sigma is not None else contact / rmin_over_sigma
    cutoff = wall.cutoff / S.length if wall.cutoff is not None else sigma * rmin_over_sigma
    if wall.style == "harmonic":  # E = K (r - rc)^2: contact at rc, K from eps/sigma^2
        cutoff = contact if wall.cutoff is None else wall.cutoff / S.length
    default = 0.5 * k if wall.style == "harmonic" else eps
    return (wall.epsilon / S.energy if wall.epsilon is not None else default), sigma, cutoff


def deck_context(scene: Scene, model: ParticleModel, material) -> dict:
    """Everything the template needs, in reduced units, plus SI figures for the manifest."""
    S: Scales = material.scales
    spec = scene.object
    g = np.asarray(scene.gravity, dtype=float)
    if model.dimension == 2 and (g[2] != 0 or any(v != 0 for v in (scene.object.velocity[2],))):
        raise InvalidInput("gravity", scene.gravity, "a 2D object moves in the x-y plane: give gravity and "
                           "object.velocity with z = 0, e.g. gravity = [0, -9.81, 0]")
    if model.dimension == 2 and scene.kind == "compress":
        raise InvalidInput("scene kind", scene.kind, "2D compression is not supported: compress a 3D object")
    if model.dimension != material.scales.dimension:
        raise InvalidInput("object dimension", model.dimension, f"the material is {material.scales.dimension}D")
    gnorm = float(np.linalg.norm(g))
    down = g / gnorm if gnorm > 0 else np.array([0.0, 0.0, -1.0])
    up = -down
    height_obj = _object_height(model, up)
    rho = _object_density(model, material)
    young_mat = _material_young(material)
    stiffness = spec.stiffness
    if spec.load_ratio is not None:
        if gnorm == 0:
            raise InvalidInput("object.load_ratio", spec.load_ratio, "needs gravity (rho g H / E)")
        stiffness = rho * gnorm * height_obj / spec.load_ratio / young_mat
    omega, mu_min = _pair_omega(material, stiffness)
    dt = scene.dt if scene.dt is not None else scene.dt_factor * material.dt / math.sqrt(stiffness)
    dt_rec = material.dt / math.sqrt(stiffness)
    nt = material.ntypes

    pairs = []
    for i in range(1, nt + 1):
        for j in range(i, nt + 1):
            p = material.pair(i, j)
            pairs.append(dict(i=i, j=j, epsilon=p.epsilon * stiffness / S.energy, r0=p.r0 / S.length, n=p.n, m=p.m,
                              rc=p.rc / S.length))
    rc_max = max(q["rc"] for q in pairs)
    r_skin = float(material.radii[0]) / S.length
    r0_min = min(q["r0"] for q in pairs)

    # damping
    d = scene.damping
    relax_time = d.time if d.time is not None else d.periods * 2 * math.pi / omega
    damping = {"kind": d.kind, "time": relax_time / S.time, "seed": int(d.seed)}
    if d.kind == "friction":
        from .potentials import PairwiseFriction

        kd = (mu_min / S.mass) / (relax_time / S.time)
        damping["pairs"] = [dict(i=q["i"], j=q["j"], gamma=PairwiseFriction(kd).dpd_gamma(q["r0"], d.cutoff * q["r0"]),
                                 rc=d.cutoff * q["r0"]) for q in pairs]
        damping["rc"] = max(x["rc"] for x in damping["pairs"])
        damping["k_d"] = kd * S.mass / S.time

    # walls: the skin pair's depth and stiffness (reduced)
    eps_wall = pairs[0]["epsilon"]
    k_wall = pairs[0]["epsilon"] * pairs[0]["n"] * pairs[0]["m"] / pairs[0]["r0"] ** 2

    # geometry (reduced), object centred at its centroid
    pos = model.positions / S.length
    pos = pos - pos.mean(axis=0)
    ctx_extra: dict = {}
    t_wave = height_obj / (r0_min * S.length * omega / math.sqrt(2))  # s: transit at the chain sound speed
    g_red = g / S.acceleration
    vel = np.asarray(spec.velocity, float) / S.velocity
    phases = []
    nsteps = lambda t: max(1, int(round(t / dt)))  # noqa: E731
    if scene.kind in ("drop", "fall"):
        h_bottom = float((pos @ up).min())
        if scene.kind == "drop":
            wall = _wall_coeffs(scene.floor, r_skin, eps_wall, k_wall, S)
            gap = 0.25 * r0_min  # start just above contact; the rest of the fall is done exactly
            floor_level = h_bottom - wall[2] - gap
            height = scene.height
            if scene.impact_ratio is not None:
                eps1 = material.pair(1, 1).epsilon * stiffness
                height = scene.impact_ratio * eps1 / (float(model.masses.mean()) * gnorm)
            h_red = max(height / S.length - gap, 0.0)
            vel = vel + down * math.sqrt(2 * float(np.linalg.norm(g_red)) * h_red)
            ctx_extra.update(floor=dict(style=scene.floor.style, eps=wall[0], sigma=wall[1], cutoff=wall[2],
                                        point=(up * floor_level).tolist(), normal=up.tolist()))
            v_imp = float(np.linalg.norm(vel))
            t_contact = gap / v_imp if v_imp > 0 else math.sqrt(2 * gap / float(np.linalg.norm(g_red)))
            duration = scene.duration if scene.duration is not None else t_contact * S.time + 12 * t_wave
            phases.append(dict(name="impact", steps=nsteps(duration), begin=[]))
            release = scene.release if scene.release is not None else 12 * t_wave
            if release > 0:
                phases.append(dict(name="release", steps=nsteps(release), begin=["gravity", "floor"]))
            ctx_extra["height"] = height
        else:
            duration = scene.duration if scene.duration is not None else 6 * t_wave
            phases.append(dict(name="fall", steps=nsteps(duration), begin=[]))
    elif scene.kind == "compress":
        ez = up
        lo, hi = float((pos @ ez).min()), float((pos @ ez).max())
        wall = _wall_coeffs(scene.floor, r_skin, eps_wall, k_wall, S)
        contact = _wall_contact(scene.floor, wall)
        if scene.floor.cutoff is None and scene.floor.style != "harmonic":
            # adhesive plates: the relaxed end faces are domed (~0.01 r0), and a purely repulsive
            # plate touches only their centre -- a punch, not a uniform load (measured nu +28 % at
            # small strain).  The wall's attractive tail out to half a layer holds every end-face
            # particle, the next layer (0.7 r0 further) stays out of reach; laterally it is frictionless.
            wall = (wall[0], wall[1], contact + 0.5 * r0_min)
        rate = scene.strain_rate if scene.strain_rate is not None else scene.strain / (20 * t_wave)
        length = hi - lo
        duration = scene.duration if scene.duration is not None else scene.strain / rate
        speed = rate * S.time * length  # reduced length / reduced time
        # strain from the centres of mass of the two end slabs (1.5 r0 thick), so the
        # plate contact's own compliance does not enter it
        ctx_extra.update(plates=dict(style=scene.floor.style, eps=wall[0], sigma=wall[1], cutoff=wall[2],
                                     bottom=lo - contact, top=hi + contact, speed=speed,
                                     cut_lo=lo + 1.5 * r0_min, cut_hi=hi - 1.5 * r0_min,
                                     mid_lo=0.5 * (lo + hi) - 0.6 * r0_min, mid_hi=0.5 * (lo + hi) + 0.6 * r0_min,
                                     core_half=0.25 * length + 0.1 * r0_min, half_gap=0.2 * r0_min,
                                     core_a=(lo + 0.25 * length - 0.6 * r0_min, lo + 0.25 * length + 0.6 * r0_min),
                                     core_b=(hi - 0.25 * length - 0.6 * r0_min, hi - 0.25 * length + 0.6 * r0_min)))
        phases.append(dict(name="compress", steps=nsteps(duration), begin=[]))
    elif scene.kind == "volume":
        s = scene.volume_ratio ** (1.0 / model.dimension)
        settle = scene.duration if scene.duration is not None else 20 * t_wave
        phases.append(dict(name="settle", steps=nsteps(0.25 * settle), begin=[]))
        phases.append(dict(name="grow", steps=nsteps(settle), begin=["r0"]))
        ctx_extra["scaled_radii"] = [float(r) / S.length * s for r in material.radii]
        ctx_extra["length_scale"] = s
        ctx_extra["scaled_damping"] = dict(damping, pairs=[dict(x, rc=x["rc"] * s) for x in damping["pairs"]]) \
            if d.kind == "friction" else damping
    elif scene.kind == "relax":
        duration = scene.duration if scene.duration is not None else 30 * t_wave
        phases.append(dict(name="relax", steps=nsteps(duration), begin=[]))
    obstacles = []
    for k, ob in enumerate(scene.obstacles):
        w = _wall_coeffs(ob.wall, r_skin, eps_wall, k_wall, S)
        obstacles.append(dict(id=f"ljw_tool{k}", shape=ob.shape, axis=ob.axis,
                              center=(np.asarray(ob.center, float) / S.length).tolist(), radius=ob.radius / S.length,
                              velocity=(np.asarray(ob.velocity, float) / S.velocity).tolist(),
                              omega=ob.angular_velocity * S.time, pivot=(np.asarray(ob.pivot, float) / S.length).tolist(),
                              rotation_axis=list(map(float, ob.rotation_axis)),
                              style=ob.wall.style, eps=w[0], sigma=w[1], cutoff=w[2]))
    ctx_extra["obstacles"] = obstacles
    start = 0
    for ph in phases:
        ph["start"], ph["end"] = start, start + ph["steps"]
        start = ph["end"]
    o = scene.outputs
    box_pad = rc_max + 2.0
    ctx = dict(
        title=f"ljworkflow scene {scene.name} ({scene.kind})", scales=S.to_dict(), dimension=model.dimension,
        boundary="m m m" if model.dimension == 3 else "m m p", pairs=pairs, rc_max=rc_max, damping=damping, gravity=dict(magnitude=float(np.linalg.norm(g_red)),
        vector=down.tolist()) if gnorm > 0 else None, velocity=vel.tolist(), dt=dt / S.time, phases=phases,
        minimize=bool(scene.minimize), dump_every=int(o.dump_every), thermo_every=int(o.thermo_every),
        restart_every=int(o.restart_every), guard_every=int(scene.guard_every), neighbor_skin=0.3 * r0_min,
        dx_max=scene.guard_displacement * r0_min, box_pad=box_pad, ntypes=nt, radii=[float(r) / S.length for r in material.radii],
        kind=scene.kind, **ctx_extra)
    figures = dict(dt=dt, dt_recommended=dt_rec, stiffness=stiffness, young_modulus=young_mat * stiffness,
                   object_height=height_obj, density=rho, omega_max=omega, wave_time=t_wave,
                   relaxation_time=relax_time, load_ratio=rho * gnorm * height_obj / (young_mat * stiffness),
                   steps=start, natoms=len(model), layer_spacing=_spacing(material) / math.sqrt(2.0))
    if "height" in ctx_extra:
        figures["height"] = ctx_extra["height"]
        eps1 = material.pair(1, 1).epsilon * stiffness
        figures["impact_ratio"] = float(model.masses.mean()) * gnorm * ctx_extra["height"] / eps1
    if d.kind == "friction":
        figures["k_d"] = damping["k_d"]
    run_material = scaled_material(material, stiffness)
    return {"deck": ctx, "derived": figures, "positions": pos, "material": run_material,
            "scaled_material": scaled_material(run_material, 1.0, ctx_extra["length_scale"])
            if "length_scale" in ctx_extra else None}


def render_deck(ctx: dict, restart: str | None = None, restart_step: int = 0) -> str:
    scales = Scales.from_dict(ctx["scales"])
    return engine.render(TEMPLATE, **{**ctx, "scales": scales}, restart=restart, restart_step=int(restart_step))


# --------------------------------------------------------------------------------------
# prepare / run / resume


def resolve(scene_or_name, **changes) -> Scene:
    """A Scene from a Scene, a TOML file path or a built-in name."""
    if isinstance(scene_or_name, Scene):
        return replace(scene_or_name, **changes) if changes else scene_or_name
    p = Path(str(scene_or_name))
    if p.suffix == ".toml" or p.exists():
        sc = load_scene(p)
        return replace(sc, **changes) if changes else sc
    return builtin(str(scene_or_name), **changes)


def prepare(scene: Scene, out: str | os.PathLike, model: ParticleModel | None = None, material=None,
            overwrite: bool = False) -> RunDirectory:
    """Write a standalone run directory for ``scene``: object.data, in.lmp, manifest (prepared).

    ``model``/``material`` override the scene's object (Python API); otherwise it is loaded
    from ``scene.object`` (fill directory or built-in).
    """
    if model is None or material is None:
        model, material = load_object(scene.object)
    rd = RunDirectory.create(out, overwrite=overwrite)
    for p in rd.path.iterdir():  # a fresh deck never mixes with an older run's outputs
        if p.is_file() and (_RESTART.match(p.name) or p.name in (DUMP, THERMO, "log.lammps", RESUME_DECK,
                                                                   "final.data", "initial.data")):
            p.unlink()
    c = deck_context(scene, model, material)
    S = material.scales
    placed = replace(model, positions=c["positions"] * S.length, velocities=np.zeros_like(model.positions),
                     box=None)
    write_data(placed, rd.file("object.data"), S, ntypes=material.ntypes, title=f"scene {scene.name}")
    from .rundir import atomic_write_text
    from .tables import write_tables

    files = [DECK, "object.data"]
    for key, mat, name in (("tables", c["material"], "pair.table"), ("scaled_tables", c["scaled_material"],
                                                                      "pair_scaled.table")):
        if mat is not None:
            t = write_tables(mat, rd.path, name)
            c["deck"][key] = t.deck_dict()
            if t.style == "table":
                files.append(name)
            else:  # lj/cut/opt: the deck does not read the file
                rd.file(name).unlink()
    atomic_write_text(rd.file(DECK), render_deck(c["deck"]))
    rd.update(status="prepared", kind="scene", scene=scene.to_dict(), material=material.to_dict(),
              scales=S.to_dict(), deck=c["deck"], derived=c["derived"], files=files)
    return rd


def latest_restart(out: str | os.PathLike) -> tuple[str, int] | None:
    """(file name, step) of the newest ``restart.<step>`` in a run directory."""
    best = None
    for p in Path(out).iterdir():
        m = _RESTART.match(p.name)
        if m and (best is None or int(m.group(1)) > best[1]):
            best = (p.name, int(m.group(1)))
    return best


def prune_restarts(out: str | os.PathLike, keep: int, protect=()) -> list[str]:
    """Delete all but the newest ``keep`` ``restart.<step>`` files of a run directory, never one
    named in ``protect``; returns the deleted names."""
    found = sorted((int(m.group(1)), p) for p in Path(out).iterdir() if (m := _RESTART.match(p.name)))
    gone = [p for _, p in found[:max(0, len(found) - int(keep))] if p.name not in set(protect)]
    for p in gone:
        p.unlink(missing_ok=True)
    return [p.name for p in gone]


def _restart_keep(manifest: dict) -> int:
    return int(manifest.get("scene", {}).get("outputs", {}).get("restart_keep", Outputs.restart_keep))


def prepare_resume(out: str | os.PathLike) -> str:
    """Ready a scene run directory to continue from its newest restart file; the deck to run.

    Dump frames and thermo rows from the restart step on are cut (the resumed run writes them
    again), ``in.resume.lmp`` is written (read_restart, finished phases skipped, outputs
    appended) and older restart files are pruned to ``outputs.restart_keep``.  Returns
    ``in.resume.lmp``, or ``in.lmp`` when no restart file was written yet.  Used by
    :func:`run` (``resume=True``) and inside batch jobs (``ljworkflow.cluster``).
    """
    from .rundir import atomic_write_text

    rd = RunDirectory(Path(out).absolute())
    rs = latest_restart(rd.path)
    if rs is None:
        return DECK
    man = rd.manifest
    _truncate_outputs(rd.path, rs[1])
    atomic_write_text(rd.file(RESUME_DECK), render_deck(man["deck"], restart=rs[0], restart_step=rs[1]))
    prune_restarts(rd.path, _restart_keep(man), protect=(rs[0],))
    return RESUME_DECK


def _truncate_outputs(out: Path, step: int):
    """Drop dump frames and thermo rows from ``step`` on: the resumed run writes both again at
    its first step (dump, and fix print's setup), so they append without a repeated step."""
    from .rundir import atomic_write_text

    th = out / THERMO
    if th.exists():
        lines = th.read_text().splitlines()
        keep = [ln for ln in lines if not ln[:1].isdigit() or int(ln.split(",")[0]) < step]
        atomic_write_text(th, "\n".join(keep) + "\n")
    dp = out / DUMP
    if dp.exists():
        text = dp.read_text()
        frames = text.split("ITEM: TIMESTEP\n")
        keep = [f for f in frames[1:] if int(f.split("\n", 1)[0]) < step]
        atomic_write_text(dp, "".join("ITEM: TIMESTEP\n" + f for f in keep))


_HALT = re.compile(r"Fix halt condition for fix-id (\w+) met on step (\d+)")
#: LAMMPS messages of a system that blew up: the guard's halt; shrink-wrapped boxes grown huge
_EXPLODED = re.compile(r"Fix halt condition for fix-id ljw_|neighbor bins|Neighbor list overflow|"
                       r"Particle outside surface of region|Pair distance < table inner cutoff", re.I)


def _unstable(exc: LammpsError, rd: RunDirectory) -> UnstableSimulation:
    """Turn a guard halt, lost atoms or a non-finite energy into UnstableSimulation(step, suggested dt)."""
    deck = rd.manifest.get("deck", {})
    derived = rd.manifest.get("derived", {})
    dt, dt_rec = derived.get("dt"), derived.get("dt_recommended")
    suggested = None if dt is None else min(0.5 * dt, dt_rec or dt)
    m = _HALT.search(exc.lammps_message or "")
    step = int(m.group(2)) if m else getattr(exc, "step", None)
    if step is None:  # not the guard: the last step the thermo output reached
        from .analysis import read_thermo

        try:
            step = int(read_thermo(rd.path)["step"][-1])
        except (InvalidInput, IndexError, StopIteration):
            step = 0
    what = {"ljw_guard": "non-finite energy", "ljw_jumps": "a per-step displacement (from speed or force) above "
            f"{deck.get('dx_max', 0):.3g} reduced lengths"}.get(m.group(1) if m else "", None)
    if what is None and "outside surface of region" in (exc.lammps_message or ""):
        what = "a particle went through a floor, plate or tool (too soft a wall for this impact, or too large a dt)"
    if what is None:
        what = "lost atoms" if isinstance(exc, LostAtoms) else f"the particles flew apart ({exc.lammps_message})"
    sugg = f"{suggested:.4g} s" if suggested else "a smaller one"
    return UnstableSimulation(f"unstable simulation at step {step}: {what}", exc.log_path,
                              f"reduce the time step (dt = {dt:.4g} s; try dt = {sugg})" if dt else "reduce the time step",
                              step=step, suggested_dt=suggested)


_RUN = re.compile(r"^run\s+(\d+)\s+upto\s*$")


def _execute_inprocess(rd: RunDirectory, deck: str, segment: int, keep: int, protect=()):
    """Run a deck in this process; long ``run N upto`` lines go in segments so SIGINT is seen.

    Segments continue with ``pre no``: no extra neighbour rebuild, so the trajectory equals
    the one of ``lmp -in`` on the same deck.  After each segment the restart files are pruned
    to the newest ``keep`` (and ``protect``).  On SIGINT/SIGTERM a restart file of the
    current step is written before the status becomes ``interrupted``.
    """
    sim = engine.Simulation(rd.path)
    try:
        block: list[str] = []
        try:
            for line in (rd.path / deck).read_text().splitlines():
                m = _RUN.match(line.strip())
                if not m:
                    block.append(line)
                    continue
                sim.commands("\n".join(block))
                block = []
                target, first = int(m.group(1)), True
                while sim.step < target:
                    nxt = min(target, (sim.step // segment + 1) * segment)
                    sim.command(f"run {nxt} upto pre {'yes' if first else 'no'} post no")
                    first = False
                    sim.check_finite()
                    prune_restarts(rd.path, keep, protect)
            sim.commands("\n".join(block))
        except KeyboardInterrupt:
            try:
                sim.command(f"write_restart restart.{sim.step}")
            finally:
                raise
    finally:
        sim.close()


def run(scene_or_dir, out: str | os.PathLike | None = None, np: int = 1, mpirun: bool | None = None,
        model: ParticleModel | None = None, material=None, resume: bool = False, overwrite: bool = False,
        measure_figures: bool = True) -> dict:
    """Prepare (unless ``resume``) and run a scene; return the manifest.

    ``np > 1`` (or ``mpirun=True``) runs ``mpirun -np N lmp -in in.lmp``; otherwise in-process.
    ``resume=True`` continues the run directory ``out`` from its newest restart file.
    Raises UnstableSimulation (step, suggested_dt), RunInterrupted (status interrupted).
    """
    if resume:
        rd = RunDirectory(Path(out).absolute())
        man = rd.manifest
        if man.get("kind") != "scene":
            raise InvalidInput("--resume", str(out), "not a scene run directory (no scene manifest)")
        if man.get("status") == "complete":
            return man
        rs = latest_restart(rd.path)
        deck = prepare_resume(rd.path)
    else:
        rs = None
        scene = resolve(scene_or_dir)
        if out is None:
            out = Path("runs") / scene.name
        rd = prepare(scene, out, model=model, material=material, overwrite=overwrite)
        deck = DECK
    use_mpirun = (np > 1) if mpirun is None else mpirun
    rd.begin("scene", rd.manifest.get("scene", {}), np=int(np), launcher="mpirun" if use_mpirun else "in-process",
             resumed=bool(resume))
    old_term = None
    t0 = time.perf_counter()
    try:
        if use_mpirun:
            res = engine.run_mpirun(rd.path, ranks=np, deck=deck, log="log.lammps" if deck == DECK else "log.resume.lammps")
            timing = {"wall_time": res["wall_time"]}
        else:
            import threading

            if threading.current_thread() is threading.main_thread():
                old_term = signal.signal(signal.SIGTERM, signal.default_int_handler)
            seg = max(1, int(rd.manifest["deck"]["restart_every"]))
            _execute_inprocess(rd, deck, seg, _restart_keep(rd.manifest), protect=(rs[0],) if rs else ())
            timing = {"wall_time": time.perf_counter() - t0}
    except (KeyboardInterrupt, RunInterrupted) as exc:
        rd.set_status("interrupted", error="interrupted by a signal; continue with ljw run --resume")
        raise RunInterrupted(f"run in {rd.path} interrupted; resume with `ljw run --resume --out {rd.path}`") from exc
    except LammpsError as exc:
        err = exc if isinstance(exc, UnstableSimulation) and exc.suggested_dt else exc
        if isinstance(exc, (UnstableSimulation, LostAtoms)) or _EXPLODED.search(exc.lammps_message or ""):
            err = _unstable(exc, rd)
        rd.set_status("failed", error=str(err), failed_step=getattr(err, "step", None),
                      suggested_dt=getattr(err, "suggested_dt", None))
        raise err from None
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    if resume:
        timing["resumed_from"] = rs
    prune_restarts(rd.path, _restart_keep(rd.manifest))  # the resume source is no longer needed
    figures = {}
    if measure_figures:
        from . import analysis

        figures = analysis.measure(rd.path)
    return rd.set_status("complete", timing=timing, figures=figures, finished=now())


def drop(model_or_fill=None, material=None, kind: str = "elastic", out: str | os.PathLike = "runs/drop", np: int = 1,
         **changes) -> dict:
    """Drop an object on the floor (built-in ``drop-elastic`` / ``drop-plastic``); the manifest.

    ``model_or_fill``: a ParticleModel (with ``material``), a fill run directory, or None for the
    built-in ball.  Runs end to end in well under a minute for ~1-3k particles.
    """
    if kind not in ("elastic", "plastic"):
        raise InvalidInput("kind", kind, "'elastic' or 'plastic'")
    scene = BUILTIN[f"drop-{kind}"]
    model = None
    if isinstance(model_or_fill, ParticleModel):
        if material is None:
            raise InvalidInput("material", None, "give the material of the particle model")
        model = model_or_fill
    elif model_or_fill is not None:
        scene = replace(scene, object=replace(scene.object, fill=str(Path(model_or_fill).absolute())))
    if changes:
        scene = replace(scene, **changes)
    return run(scene, out, np=np, model=model, material=material, overwrite=True)
