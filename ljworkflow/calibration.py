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

:func:`calibrate_to_curve` (issue 30) fits the material to a measured force-displacement curve:
the filled object compressed quasi-statically between gripped end layers at the curve's own
displacements (``Scene.strain_steps``), or indented by a rigid sphere at its depths
(``Scene.depth_steps``), then epsilon by least squares (the static forces scale
with it, so the one run fits every epsilon).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from .analysis import read_thermo
from .elasticity import scale_epsilon
from .errors import InvalidInput
from .fill import load_fill
from .particles import ParticleModel
from .rundir import RunDirectory, atomic_write_json, atomic_write_text
from .scene import run as scene_run
from .scene.deck import GRIP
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


# ---------------------------------------------------------------- a measured curve (issue 30)

#: the fits ``ljw calibrate --fit`` names (``young,damping`` is refused: a static test has no damping)
FITS = ("young", "young,exponents", "young,damping")
TESTS = ("compress", "indent")
#: a measured curve needs this many points, and a compression may strain the object this much
MIN_POINTS, MAX_STRAIN = 4, 0.3
#: a curve whose end stiffness is below this share of its start one is called softening
SOFTENING = 0.8


@dataclass(frozen=True)
class MeasuredCurve:
    """A force-displacement curve of a test machine: ``displacement`` (n,) float m of the moving
    plate, ascending, > 0; ``force`` (n,) float N on it, compression positive."""

    displacement: np.ndarray
    force: np.ndarray
    path: str | None = None

    def __post_init__(self):
        d, f = np.asarray(self.displacement, float), np.asarray(self.force, float)
        if d.ndim != 1 or d.shape != f.shape:
            raise InvalidInput("curve", self.path, "displacement_m and force_N columns of equal length")
        if len(d) < MIN_POINTS:
            raise InvalidInput("curve", self.path, f"too few points ({len(d)}): a fit needs {MIN_POINTS} or more")
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(f))):
            raise InvalidInput("curve", self.path, "a displacement or force is not a finite number")
        if not (d[0] > 0 and np.all(np.diff(d) > 0)):
            raise InvalidInput("curve", self.path, "displacements must be > 0 and strictly ascending (the "
                               "unloaded point 0, 0 is implied)")
        start, end = tangent_stiffness(d, f)
        if start <= 0 or end <= 0:
            where = "at the start" if start <= 0 else f"by {d[-1]:.4g} m"
            raise InvalidInput("curve", self.path, f"negative stiffness {where} (force falls as the plate "
                               "advances): an n-m solid under compression cannot produce it")
        object.__setattr__(self, "displacement", d)
        object.__setattr__(self, "force", f)

    @property
    def stiffening(self) -> float:
        """End over start tangent stiffness (:func:`tangent_stiffness`): > 1 stiffening."""
        start, end = tangent_stiffness(self.displacement, self.force)
        return end / start


def tangent_stiffness(d: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """Tangent stiffness at the first and last displacement of the least-squares quadratic through
    the origin, f = a d + b d^2 (robust to a measured curve's noise).

    Parameters
    ----------
    d, f : (n,) float

    Returns
    -------
    (float, float)
        a, a + 2 b d[-1].
    """
    a, b = np.linalg.lstsq(np.stack([d, d * d], 1), f, rcond=None)[0]
    return float(a), float(a + 2 * b * d[-1])


def read_curve(path: str | os.PathLike) -> MeasuredCurve:
    """A CSV with a header line and the columns ``displacement_m,force_N`` (others ignored).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    MeasuredCurve
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInput("curve", str(path), "does not exist: a CSV file with columns displacement_m,force_N")
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    head = [h.strip() for h in lines[0].split(",")] if lines else []
    if "displacement_m" not in head or "force_N" not in head:
        raise InvalidInput("curve", str(path), f"needs a header with displacement_m and force_N (found {head})")
    try:
        rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], dtype=float).reshape(-1, len(head))
    except ValueError as exc:
        raise InvalidInput("curve", str(path), f"a value is not a number ({exc})") from None
    d, f = rows[:, head.index("displacement_m")], rows[:, head.index("force_N")]
    keep = ~((d == 0) & (f == 0))  # the unloaded point, if given
    return MeasuredCurve(d[keep], f[keep], str(path))


def grip_distance(model: ParticleModel, material) -> float:
    """Distance along z between the centres of the compress scene's gripped end layers, m (the
    deck grips the atoms within GRIP r0 of the relaxed faces)."""
    r0 = min(p.r0 for _, _, p in material.pairs)
    z = model.positions[:, 2]
    lo, hi = z <= z.min() + GRIP * r0, z >= z.max() - GRIP * r0
    return float(z[hi].mean() - z[lo].mean())


def simulated_curve(model: ParticleModel, material, displacements, axis: str, directory, test: str = "compress",
                    indenter_radius: float | None = None, name: str | None = None, ranks: int = 1) -> tuple:
    """The test of ``model`` along ``axis`` at the measured ``displacements`` (SI), one LAMMPS run.

    ``compress``: the compress scene, the grips' distance change; ``indent``: the indent scene,
    a rigid sphere of ``indenter_radius`` (m) pressed into the top (the side the axis points
    to), its depth past the first contact.  The run directory is ``directory / name`` (default
    ``f"{test}_{axis}"``); ``ranks`` > 1 runs it under mpirun.

    Returns
    -------
    displacement, force : (k,) float
        The displacement (m) and load (N, compression positive, the unloaded state's preload
        taken off) of the relaxed increments.
    run_dir : Path
    """
    if axis not in AXES:
        raise InvalidInput("axis", axis, f"one of {sorted(AXES)}")
    if test not in TESTS:
        raise InvalidInput("test", test, f"one of {TESTS}")
    turned = replace(model, positions=model.positions[:, list(AXES[axis])])
    displacements = np.asarray(displacements, float)
    out = Path(directory) / (name or f"{test}_{axis}")
    sc = material.scales
    if test == "indent":
        if indenter_radius is None:
            raise InvalidInput("indenter radius", None, "an indentation needs the indenter's radius: give "
                               "--indenter-radius R (m)")
        scene_run.run(builtin("indent", depth_steps=tuple(displacements), indenter_radius=float(indenter_radius)),
                      out, ranks=ranks, model=turned, material=material, overwrite=True, measure_figures=False)
        th = read_thermo(out)
        load = th["f_indenter_z"]
        return th["depth"][1:] * sc.length, (load[1:] - load[0]) * sc.force, out
    h0 = grip_distance(turned, material)
    strains = displacements / h0
    if strains[-1] > MAX_STRAIN:
        raise InvalidInput("curve", f"{displacements[-1]:.4g} m", f"beyond what a compression of this object can "
                           f"reach: {strains[-1]:.3g} of its gripped length along {axis} ({h0:.4g} m; at most "
                           f"{MAX_STRAIN})")
    scene_run.run(builtin("compress", strain_steps=tuple(strains)), out, ranks=ranks, model=turned, material=material,
                  overwrite=True, measure_figures=False)
    th = read_thermo(out)
    load = 0.5 * (th["f_top_z"] - th["f_bottom_z"])
    return (th["h"][0] - th["h"][1:]) * sc.length, (load[1:] - load[0]) * sc.force, out


#: ``young,exponents``: both exponents scaled together, (n, m) -> lam (n, m), lam searched in this
#: range (0.75: 140 neighbours per particle at eta_c = 0.02, 2.6x 12-6's cost) to this tolerance
#: (Brent's), from a first step of this size, in at most this many LAMMPS runs in all
EXPONENT_SCALES, EXPONENT_TOL, EXPONENT_STEP, MAX_RUNS = (0.75, 3.0), 0.01, 0.25, 12


@dataclass(frozen=True)
class CurveFit:
    """A material fitted to a measured curve.

    material : the fitted Material;  factor : epsilon's scale on the given material (at the
    fitted exponents);  young : its Young modulus target, Pa, scaled by the factor;  rms : RMS
    residual over the peak force;  displacement, measured, simulated : (n,) float the fit's table
    (m, N, N);  runs : the LAMMPS run directories used;  notes : what the user should know about
    the fit (e.g. a softening curve);  exponent_scale : lam, the fitted (n, m) over the given ones
    (1 unless ``young,exponents``).
    """

    material: object
    factor: float
    young: float | None
    rms: float
    displacement: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    runs: tuple
    notes: tuple
    exponent_scale: float = 1.0


def with_exponents(material, scale: float):
    """``material`` with both exponents times ``scale``, rebuilt from its targets.

    :func:`ljworkflow.targets.derive` at the material's Young modulus, cutoff tolerance and
    density with (scale n, scale m), then every epsilon in the proportion the given material
    bears to its own targets' (a calibrated material keeps its calibration), so scale 1 gives
    the material back; a cutoff between the lattice's shells stays between them
    (:func:`~ljworkflow.targets.shell_safe_cutoff`).  One curve fixes one shape parameter: at r0 a pair's third derivative
    over its second is -(n + m + 3) / r0, so a curve's stiffening reads n + m; the ratio n/m is kept.

    Parameters
    ----------
    material : Material
        Every pair with the same n and m.
    scale : float

    Returns
    -------
    Material
    """
    from .targets import SHELL_MARGIN, derive, shell_safe_cutoff

    if scale == 1.0:
        return material
    ex = {(p.n, p.m) for _, _, p in material.pairs}
    if len(ex) != 1 or material.young is None:
        raise InvalidInput("material", f"exponents {sorted(ex)}", "fitting the exponents needs one (n, m) for every "
                           "pair and a Young modulus target: use --fit young")
    (n, m), = ex

    def built(k):
        out = derive(material.radii, young=material.young, eta_c=material.eta_c, n=k * n, m=k * m,
                     density=material.density, dimension=material.dimension, binding=material.binding,
                     modulus=material.extras.get("modulus", "vrh"))
        # a cutoff kept between the lattice's shells stays there at other exponents
        return shell_safe_cutoff(out) if material.extras.get("shell_margin", 0.0) >= SHELL_MARGIN else out

    return scale_epsilon(built(scale), material.pair(1, 1).epsilon / built(1.0).pair(1, 1).epsilon)


def _scale_fit(measured: np.ndarray, sim: np.ndarray) -> tuple[float, float]:
    """Least-squares epsilon factor s of ``measured`` ~ s ``sim`` and the RMS residual over the peak."""
    s = float(np.dot(measured, sim) / np.dot(sim, sim))
    return s, float(np.sqrt(np.mean((measured - s * sim) ** 2)) / np.abs(measured).max())


#: an indentation whose deepest point has fewer particles under the sphere reads single particles
MIN_CONTACTS = 7


def _test_notes(run: Path, test: str) -> list[str]:
    """What the fitted run's own rows say about the fit: a load that drops between increments (a
    particle slipped: a discrete event, not the material's curve) and an indentation carried by
    too few particles."""
    th, notes = read_thermo(run), []
    load = th["f_indenter_z"] if test == "indent" else 0.5 * (th["f_top_z"] - th["f_bottom_z"])
    drops = np.flatnonzero(np.diff(load[1:]) < 0)
    if len(drops):
        notes.append(f"the simulated load drops at increment {int(drops[0]) + 2} of {len(load) - 1}: the model "
                     "rearranged (particles slipped or the object gave way), not a material's curve; a finer fill "
                     "or a smaller displacement range avoids it")
    if test == "indent" and th["contacts"][-1] < MIN_CONTACTS:
        notes.append(f"only {int(th['contacts'][-1])} particle(s) under the indenter at the deepest point: the "
                     "curve reads single particles, not the material; use a larger indenter, a deeper curve or "
                     "a finer fill")
    return notes


@dataclass(frozen=True)
class _Trial:
    """One LAMMPS run of the fit: its material, the simulated force at the curve's displacements,
    the closed-form epsilon factor and RMS, its run directory and the simulated stiffening."""

    material: object
    simulated: np.ndarray
    factor: float
    rms: float
    run: Path
    stiffening: float


class _RunBudget(Exception):
    """The exponent search has used its MAX_RUNS LAMMPS runs."""


def calibrate_to_curve(curve: MeasuredCurve, fill, directory, material=None, test: str = "compress",
                       axis: str = "z", fit: str = "young", indenter_radius: float | None = None,
                       ranks: int = 1) -> CurveFit:
    """Fit the material of a filled object to a measured force-displacement curve.

    Pseudocode::

        model = the fill's released object
        sim = test(model, material, curve.displacement)        # one LAMMPS run, static increments
        s = argmin_s sum (F_measured - s F_sim)^2              # forces scale with epsilon
        material' = material with every epsilon times s        # young' = s young
        if fit == "young,exponents":                           # (n, m) -> lam (n, m), n/m kept
            lam = Brent's minimum of rms(lam), bracketed from 1 and 1 +- 0.25 (towards the
                  measured stiffening); rms(lam) = the scale fit of one run at lam
                                                           # to 1 % in lam, <= 12 runs
            material' = the best run's material, its epsilons times its s

    Inertia stays out: each point is a minimised equilibrium (conjugate gradients, grips or base
    held), so neither the loading rate nor damping enters.  Writes ``directory/fit.csv``, ``fit.png``,
    ``material.json`` (the fitted material, for ``ljw run --material``) and ``manifest.json``.

    Parameters
    ----------
    curve : MeasuredCurve
    fill : str or path-like
        A fill run directory (its released object is tested).
    directory : path-like
        The calibration's run directory.
    material : Material, optional
        Default: the fill's.
    test : {"compress", "indent"}
        Between gripped end layers, or a rigid sphere into the top, the base glued.
    axis : {"x", "y", "z"}
        The test's axis in the object's frame (indent: the sphere comes down along it, onto
        the side it points to).
    fit : {"young", "young,exponents", "young,damping"}
        ``young``: epsilon only (one run); ``young,exponents``: also n and m, scaled together.
    indenter_radius : float, optional
        indent: the sphere's radius, m (required).
    ranks : int
        MPI ranks of each LAMMPS run (> 1: mpirun).

    Returns
    -------
    CurveFit
    """
    if test not in TESTS:
        raise InvalidInput("test", test, f"one of {TESTS}")
    if test == "indent" and (indenter_radius is None or not indenter_radius > 0):
        raise InvalidInput("indenter radius", indenter_radius, "an indentation needs the indenter's radius > 0: "
                           "give --indenter-radius R (m)")
    if fit not in FITS:
        raise InvalidInput("fit", fit, f"one of {FITS}")
    if fit == "young,damping":
        raise InvalidInput("fit", fit, "a static test has no damping to fit (no inertia enters it): use --fit young")
    rec = load_fill(fill)
    material = material or rec.material
    if fit == "young,exponents":
        with_exponents(material, 1.0 + EXPONENT_STEP)  # refuses a material it cannot rebuild, before any run
    model = rec.released if rec.released is not None else rec.model
    rd = RunDirectory.create(directory, overwrite=True)
    rd.begin("calibration", dict(curve=curve.path, fill=str(Path(fill).absolute()), test=test, axis=axis, fit=fit,
                                 indenter_radius=indenter_radius))
    tried: dict[float, _Trial] = {}  # lam -> its run

    def evaluate(k):
        mat = with_exponents(material, k)
        name = f"{test}_{axis}" if fit == "young" else f"{test}_{axis}_exponents_x{k:.4f}"
        obj = model
        if k != 1.0 and "spacing_over_r0" in material.extras:
            # the object at the new exponents' spacing (as their fill would pack it): relaxed from
            # the given one, a 355-particle box rearranged its surface differently at each lam
            # (factors 1.28 and 1.33 at lam 1.080 and 1.086)
            c = model.positions.mean(axis=0)
            grown = mat.extras["spacing_over_r0"] / material.extras["spacing_over_r0"]
            obj = replace(model, positions=c + (model.positions - c) * grown)
        d_sim, f_sim, run = simulated_curve(obj, mat, curve.displacement, axis, rd.path, test, indenter_radius, name,
                                            ranks)
        # at the measured displacements: a material's relaxed object has its own size (its
        # exponents' spacing), so its grips' displacements are not quite the requested ones
        sim = PchipInterpolator(np.r_[0.0, d_sim], np.r_[0.0, f_sim], extrapolate=True)(curve.displacement)
        factor, rms = _scale_fit(curve.force, sim)
        if not factor > 0:
            raise InvalidInput("curve", curve.path, f"the simulated object does not resist the {test} test")
        start, end = tangent_stiffness(d_sim, f_sim)
        tried[k] = _Trial(mat, sim, factor, rms, run, end / start)

    try:
        evaluate(1.0)
        notes = []
        if fit == "young,exponents":
            from scipy.optimize import minimize_scalar

            def residual(k):  # a scale outside the searched range costs no run
                inside = float(np.clip(k, *EXPONENT_SCALES))
                if k != inside:
                    return 1.0 + abs(k - inside)
                if k not in tried:
                    if len(tried) >= MAX_RUNS:
                        raise _RunBudget
                    evaluate(k)
                return tried[k].rms

            toward = 1.0 if curve.stiffening > tried[1.0].stiffening else -1.0
            try:
                minimize_scalar(residual, bracket=(1.0, 1.0 + toward * EXPONENT_STEP), method="brent",
                                tol=EXPONENT_TOL, options=dict(maxiter=MAX_RUNS))
            except _RunBudget:
                notes.append(f"the exponent search stopped at {MAX_RUNS} runs before it settled")
        lam = min(tried, key=lambda k: tried[k].rms)
        best = tried[lam]
        sim, rms, factor, sim_stiffening = best.simulated, best.rms, best.factor, best.stiffening
        fitted = scale_epsilon(best.material, factor)
        if fit == "young,exponents" and min(abs(lam - b) for b in EXPONENT_SCALES) < EXPONENT_TOL:
            notes.append(f"the exponents reached the searched range's end ({lam:g} x the given n, m; range "
                         f"{EXPONENT_SCALES}): the curve's stiffening is beyond what the family gives here")
        if curve.stiffening < SOFTENING:
            notes.append(f"softening curve (end stiffness {curve.stiffening:.2f} of the start's; the simulated "
                         f"one's {sim_stiffening:.2f}): the closest fit reaches RMS {100 * rms:.1f} %")
        notes += _test_notes(best.run, test)
        runs = tuple(str(t.run) for t in tried.values())
        result = CurveFit(fitted, factor, fitted.young, rms, curve.displacement, curve.force, factor * sim, runs,
                          tuple(notes), lam)
        _write_fit(rd, result)
        p = fitted.pair(1, 1)
        rd.set_status("complete", fitted=dict(factor=factor, young=fitted.young, rms=rms, runs=list(runs),
                                              exponent_scale=lam, n=p.n, m=p.m,
                                              trials=[dict(exponent_scale=k, rms=t.rms, factor=t.factor)
                                                      for k, t in tried.items()],
                                              stiffening_measured=curve.stiffening, stiffening_simulated=sim_stiffening,
                                              notes=notes), material=fitted.to_dict())
    except BaseException as exc:
        rd.set_status("failed", error=f"{type(exc).__name__}: {exc}")
        raise
    return result


def _write_fit(rd: RunDirectory, fit: CurveFit) -> None:
    """fit.csv, fit.png and material.json in the calibration's run directory."""
    import matplotlib  # heavy optional: only a calibration draws

    matplotlib.use("Agg")
    import io

    import matplotlib.pyplot as plt

    from .rundir import atomic_write_bytes

    rows = "\n".join(f"{float(d)!r},{float(m)!r},{float(s)!r}" for d, m, s in zip(fit.displacement, fit.measured,
                                                                               fit.simulated))
    atomic_write_text(rd.file("fit.csv"), "displacement_m,force_N,force_sim_N\n" + rows + "\n")
    atomic_write_json(rd.file("material.json"), fit.material.to_dict())
    fig, (ax, res) = plt.subplots(2, 1, figsize=(6, 5), sharex=True, gridspec_kw=dict(height_ratios=(3, 1)))
    mm = 1e3 * fit.displacement
    ax.plot(mm, fit.measured, "o", ms=4, label="measured")
    ax.plot(mm, fit.simulated, "-", label=f"simulated, fitted (E = {fit.young:.4g} Pa)" if fit.young else "simulated")
    ax.set_ylabel("force (N)")
    ax.legend(fontsize=8)
    ax.set_title(f"ljw calibrate: RMS residual {100 * fit.rms:.2f} % of the peak force")
    res.plot(mm, 100 * (fit.measured - fit.simulated) / np.abs(fit.measured).max(), "o-", ms=3)
    res.axhline(0.0, color="k", lw=0.6)
    res.set_xlabel("plate displacement (mm)")
    res.set_ylabel("residual (% peak)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    plt.close(fig)
    atomic_write_bytes(rd.file("fit.png"), buf.getvalue())
