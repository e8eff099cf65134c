"""Scene records (paper §4.1, §6): plain frozen dataclasses, SI throughout, checked on creation.

A :class:`Scene` is read from TOML (:func:`load_scene`), taken from :data:`BUILTIN`
(:func:`builtin`) or built in Python; :func:`resolve` accepts any of the three.  Every value
that reaches a division or a deck line is checked here, so a bad input fails with
:class:`~ljworkflow.errors.InvalidInput` (naming the value and the fix) before any LAMMPS run.
"""

from __future__ import annotations

import math
import numbers
import os
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from ..errors import InvalidInput

KINDS = ("drop", "fall", "compress", "indent", "volume", "relax", "cut")
WALL_STYLES = ("lj93", "lj126", "lj1043", "colloid", "harmonic")
DAMPING_KINDS = ("none", "langevin", "friction")


def _number(value) -> bool:
    """A finite real number (numpy's included), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _positive(name: str, value, what: str, optional: bool = False, zero: bool = False):
    """``value`` a finite number > 0 (>= 0 with ``zero``; None allowed when ``optional``);
    otherwise InvalidInput saying ``what`` it is."""
    if optional and value is None:
        return
    if not (_number(value) and (value >= 0 if zero else value > 0)):
        raise InvalidInput(name, value, f"must be a finite number {'>=' if zero else '>'} 0 ({what})"
                           + ("; leave it out for the automatic value" if optional else ""))


def _steps(name: str, value, what: str):
    """``value`` a whole number of steps >= 1."""
    if not (_number(value) and int(value) >= 1):
        raise InvalidInput(name, value, f"must be >= 1 step ({what})")


def _vector(name: str, value, what: str):
    """``value`` three finite numbers."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        v = None
    if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InvalidInput(name, value, f"must be three finite numbers ({what})")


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
        _positive("object.size", self.size, "the built-in object's radius or edge in particle spacings")
        _positive("object.particle_radius", self.particle_radius, "m")
        _positive("object.density", self.density, "kg/m^3, 2D: kg/m^2")
        _positive("object.young_modulus", self.young_modulus, "Pa, 2D: N/m")
        _positive("object.stiffness", self.stiffness, "the factor on every pair's epsilon, e.g. 1")
        _positive("object.load_ratio", self.load_ratio, "rho g H / E, e.g. 0.002", optional=True)
        _vector("object.velocity", self.velocity, "m/s")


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

    def __post_init__(self):
        _positive("wall epsilon", self.epsilon, "J", optional=True)
        _positive("wall sigma", self.sigma, "m", optional=True)
        _positive("wall cutoff", self.cutoff, "m", optional=True)


@dataclass(frozen=True)
class Obstacle:
    """A rigid obstacle or tool: a LAMMPS region acting through ``fix wall/region``, with a
    prescribed motion: rotation at constant ``angular_velocity`` (rad/s, right-handed about
    ``rotation_axis`` through ``pivot``; region ``rotate`` with an angle variable), then
    translation at constant ``velocity`` (m/s; region ``move`` variables) of the whole, pivot
    included.  Positions in m relative to the object's centroid.

    shape : ``sphere`` (center, radius), ``cylinder`` (axis "x"/"y"/"z", center: the two
    coordinates across the axis + unused third, radius; infinite along the axis) or ``block``
    (center, ``size``: its three edge lengths; a blade is a thin one).  A wall is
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
    size: tuple[float, float, float] = (1e-3, 1e-3, 1e-3)

    def __post_init__(self):
        if self.shape not in ("sphere", "cylinder", "block"):
            raise InvalidInput("obstacle shape", self.shape, "sphere, cylinder or block")
        if self.shape == "block" and self.angular_velocity:
            raise InvalidInput("obstacle angular_velocity", self.angular_velocity, "0 for a block (it translates)")
        _vector("obstacle size", self.size, "m, the block's edge lengths")
        if min(self.size) <= 0:
            raise InvalidInput("obstacle size", self.size, "three edge lengths > 0, m")
        if self.axis not in ("x", "y", "z"):
            raise InvalidInput("obstacle axis", self.axis, "x, y or z")
        _positive("obstacle radius", self.radius, "m")
        if self.wall.style not in WALL_STYLES:
            raise InvalidInput("obstacle wall style", self.wall.style, f"one of {WALL_STYLES} (fix wall/region styles)")
        for name in ("center", "velocity", "rotation_axis", "pivot"):
            _vector(f"obstacle {name}", getattr(self, name), "m, m/s or a direction")
        if not math.isfinite(self.angular_velocity):
            raise InvalidInput("obstacle angular_velocity", self.angular_velocity, "rad/s, a finite number")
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

    def __post_init__(self):
        if self.kind not in DAMPING_KINDS:
            raise InvalidInput("damping kind", self.kind, f"one of {DAMPING_KINDS}")
        _positive("damping.time", self.time, "s, the velocity relaxation time", optional=True)
        _positive("damping.periods", self.periods, "periods of the stiffest pair vibration, e.g. 10")
        if not (_number(self.cutoff) and self.cutoff > 1):
            # the dpd/tstat weight (1 - r/rc)^2 must not vanish at the contact r0
            raise InvalidInput("damping.cutoff", self.cutoff, "must be > 1 (the friction range in units of r0, e.g. 1.5)")
        if not (isinstance(self.seed, numbers.Integral) and not isinstance(self.seed, bool) and self.seed >= 1):
            raise InvalidInput("damping.seed", self.seed, "must be a whole number >= 1 (LAMMPS random seed)")


@dataclass(frozen=True)
class Outputs:
    """Cadence in steps: dumps (``id type x y z vx vy vz radius``), thermo CSV rows, restarts;
    ``restart_keep``: how many of the newest restart files stay (the one a resume reads is never
    deleted while it runs)."""

    dump_every: int = 200
    thermo_every: int = 50
    restart_every: int = 1000
    restart_keep: int = 3

    def __post_init__(self):
        for name in ("dump_every", "thermo_every", "restart_every", "restart_keep"):
            _steps(f"outputs.{name}", getattr(self, name), "a cadence in steps or a count of files")


@dataclass(frozen=True)
class Scene:
    """One deformation scene.  SI throughout.

    duration : s of the main phase (None: automatic from the object's wave transit time)
    dt : s (None: the material's recommended dt, times ``dt_factor``)
    gravity : m/s^2 vector
    height : drop height, m, of the object's bottom above the floor contact
    impact_ratio : if set, the height giving this impact energy per particle / pair binding energy
    release : s of the release phase of a drop (gravity and floor removed: contact gone)
    strain, strain_rate : compression (dimensionless, 1/s); the compression is static (4 increments,
        each minimised, between gripped end layers): strain_rate, duration, floor and damping do not act on it
    strain_steps : compression: the total strains of its increments, ascending in (0, 0.5) (default
        empty: ``strain`` in 4 equal increments); a measured curve's displacements over the length
    indenter_radius : indent: m, the rigid spherical indenter's radius (None: a quarter of the
        object's narrower horizontal extent)
    depth_steps : indent: m, the indenter's depths past first contact at which the object is
        relaxed, ascending (default empty: one skin diameter in 4 increments); a measured curve's
        displacements
    volume_ratio : target V'/V of a volume change
    guard_every : steps between the stability guard's checks; guard_displacement : its limit
    on one step's displacement, in units of the smallest r0
    subdivision : cut: subdivide big particles near the tool (paper §4.1.1), in-process only
    subdivide_every : steps between the subdivision checks; subdivide_distance : m, a particle
        whose surface is nearer the tool is subdivided (None: one skin diameter)
    blade_speed : m/s of the cut's default blade (None: 2 % of the chain sound speed)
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
    strain_steps: tuple[float, ...] = ()
    indenter_radius: float | None = None
    depth_steps: tuple[float, ...] = ()
    volume_ratio: float = 1.2
    minimize: bool = True
    guard_every: int = 5
    guard_displacement: float = 0.05
    subdivision: bool = True
    subdivide_every: int = 20
    subdivide_distance: float | None = None
    blade_speed: float | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InvalidInput("scene kind", self.kind, f"one of {KINDS}")
        if self.floor.style not in WALL_STYLES:
            raise InvalidInput("floor style", self.floor.style, f"one of {WALL_STYLES} (fix wall/region styles)")
        _vector("gravity", self.gravity, "m/s^2, e.g. [0, 0, -9.81]")
        _positive("duration", self.duration, "s of the main phase", optional=True)
        _positive("dt", self.dt, "s, the time step", optional=True)
        _positive("dt_factor", self.dt_factor, "the factor on the recommended time step, e.g. 0.5")
        _positive("height", self.height, "m, the drop height", zero=True)
        _positive("impact_ratio", self.impact_ratio, "impact energy per particle / pair energy, e.g. 0.05",
                  optional=True, zero=True)
        _positive("release", self.release, "s of the release phase; 0: none", optional=True, zero=True)
        _positive("strain", self.strain, "the compression's strain, e.g. 0.01")
        _positive("strain_rate", self.strain_rate, "1/s", optional=True)
        steps = np.asarray(self.strain_steps, float) if all(_number(v) for v in self.strain_steps) else None
        if steps is None or (len(steps) and not (steps[0] > 0 and steps[-1] < 0.5 and np.all(np.diff(steps) > 0))) \
                or len(steps) > 100:
            raise InvalidInput("strain_steps", self.strain_steps, "at most 100 total strains, ascending, each in "
                               "(0, 0.5), e.g. [0.002, 0.004, 0.01]; or none for `strain` in 4 increments")
        object.__setattr__(self, "strain_steps", tuple(float(v) for v in steps))
        _positive("indenter_radius", self.indenter_radius, "m, the spherical indenter's radius", optional=True)
        depths = np.asarray(self.depth_steps, float) if all(_number(v) for v in self.depth_steps) else None
        if depths is None or (len(depths) and not (depths[0] > 0 and np.all(np.isfinite(depths))
                                                   and np.all(np.diff(depths) > 0))) or len(depths) > 100:
            raise InvalidInput("depth_steps", self.depth_steps, "at most 100 indentation depths in m, ascending, "
                               "each > 0, e.g. [1e-4, 2e-4, 4e-4]; or none for one skin diameter in 4 increments")
        object.__setattr__(self, "depth_steps", tuple(float(v) for v in depths))
        _positive("volume_ratio", self.volume_ratio, "V'/V of a volume change, e.g. 1.2")
        if self.kind == "drop" and not np.any(np.asarray(self.gravity, float)):
            # the drop height and the time to contact come from g
            if self.impact_ratio is not None or self.height:
                raise InvalidInput("gravity", self.gravity, "a drop from a height needs gravity, e.g. "
                                   "[0, 0, -9.81]; or give object.velocity and no height / impact_ratio")
            if not np.any(np.asarray(self.object.velocity, float)):
                raise InvalidInput("gravity", self.gravity, "the object never reaches the floor: give gravity, "
                                   "e.g. [0, 0, -9.81], or an object.velocity towards the floor")
        _steps("guard_every", self.guard_every, "steps between the stability guard's checks, e.g. 5")
        _positive("guard_displacement", self.guard_displacement, "the largest step's displacement in units "
                  "of r0, e.g. 0.05")
        _steps("subdivide_every", self.subdivide_every, "steps between subdivision checks, e.g. 20")
        _positive("subdivide_distance", self.subdivide_distance, "m from the tool", optional=True)
        _positive("blade_speed", self.blade_speed, "m/s", optional=True)
        if not isinstance(self.subdivision, bool):
            raise InvalidInput("subdivision", self.subdivision, "true or false")

    def to_dict(self) -> dict:
        """The scene as the manifest stores it.

        Returns
        -------
        dict
            Plain dicts and lists (:func:`dataclasses.asdict`); :meth:`from_dict` reads it back.
        """
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        """A Scene from :meth:`to_dict`'s form or a TOML file's tables.

        Parameters
        ----------
        d : dict
            Keys as :class:`Scene`; ``object``, ``damping``, ``outputs``, ``floor`` as dicts,
            ``obstacles`` a list of dicts; lists become tuples.

        Returns
        -------
        Scene

        Raises
        ------
        InvalidInput
            An unknown key (naming the known ones) or a value out of range.
        """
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
    """Read a TOML scene file.

    Parameters
    ----------
    path : str or path-like
        Keys as :class:`Scene`, tables ``[object] [damping] [outputs] [floor]`` and
        ``[[obstacles]]``; a relative ``object.fill`` is taken from the file's folder.

    Returns
    -------
    Scene
        Named after the file's stem unless it sets ``name``.
    """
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
    # a rigid sphere pressed into the top of the object, its base glued (static increments)
    "indent": Scene(kind="indent", name="indent", object=ObjectSpec(shape="cube", size=8), gravity=(0, 0, 0),
                    damping=Damping("friction", periods=5.0)),
    "volume-change": Scene(kind="volume", name="volume-change", gravity=(0, 0, 0), volume_ratio=1.2,
                           damping=Damping("langevin", periods=5.0)),
    "relax": Scene(kind="relax", name="relax", gravity=(0, 0, 0), minimize=False,
                   damping=Damping("langevin", periods=20.0)),
    "free-fall": Scene(kind="fall", name="free-fall", minimize=False),
    # a thin blade down through the object onto the floor (paper figures 2-3); the default
    # blade is made by the deck from the object (scene.deck._cut)
    "cut": Scene(kind="cut", name="cut", gravity=(0, 0, 0), damping=Damping("friction", periods=10.0)),
    "cut-2d": Scene(kind="cut", name="cut-2d", gravity=(0, 0, 0), damping=Damping("friction", periods=10.0),
                    object=ObjectSpec(dimension=2)),
}


def builtin(name: str, **changes) -> Scene:
    """A built-in scene, optionally changed.

    Parameters
    ----------
    name : str
        A key of :data:`BUILTIN` (``drop-elastic``, ``drop-plastic``, ``compress``, ``indent``,
        ``volume-change``, ``relax``, ``free-fall``, ``cut``, ``cut-2d``).
    **changes
        Fields of :class:`Scene` to replace.

    Returns
    -------
    Scene
    """
    if name not in BUILTIN:
        raise InvalidInput("scene", name, f"a TOML file or a built-in scene: {sorted(BUILTIN)}")
    return replace(BUILTIN[name], **changes)


def resolve(scene_or_name, **changes) -> Scene:
    """A Scene from a Scene, a TOML file path or a built-in name.

    Parameters
    ----------
    scene_or_name : Scene, str or path-like
        A path ending in ``.toml`` (or an existing file) is read with :func:`load_scene`;
        any other string names a built-in scene (:func:`builtin`).
    **changes
        Fields of :class:`Scene` to replace.

    Returns
    -------
    Scene
    """
    if isinstance(scene_or_name, Scene):
        return replace(scene_or_name, **changes) if changes else scene_or_name
    p = Path(str(scene_or_name))
    if p.suffix == ".toml" or p.is_file():  # a directory named like a built-in (a run of it) is not one
        sc = load_scene(p)
        return replace(sc, **changes) if changes else sc
    return builtin(str(scene_or_name), **changes)
