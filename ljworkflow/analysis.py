"""Measurements from a scene's files (dumps, thermo CSV, data files), SI units.

Works on any run directory, however the deck was run (in-process, ``mpirun``, a batch job):
it reads only what LAMMPS wrote and the scales in ``manifest.json``.

* :func:`frames` -- dump frames read lazily (:class:`~ljworkflow.trajectory.Trajectory`);
* :func:`aligned_rmsd` -- RMSD after the optimal rigid alignment (MDAnalysis ``rms.rmsd``
  with centring and Kabsch superposition);
* :func:`volume` -- the object's volume from the dilated skin mesh (ljworkflow.surface,
  paper §5.2), the implicit mesh where the skin mesh is not closed;
* :func:`free_fall` -- acceleration of the centre of mass fitted on ``z(t)``;
* :func:`compression` -- Young modulus and Poisson ratio from two-plate compression;
* :func:`indentation` -- Hertz's modulus and exponent from a spherical indentation;
* :func:`measure` -- the scene's figures for the manifest (dispatch on the scene kind).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .errors import InvalidInput, MeasurementFailed
from .lattice import elastic_constants
from .particles import read_data
from .potentials import LJnm
from .rundir import atomic_write_text, read_manifest
from .surface import dilated_mesh
from .trajectory import Trajectory
from .units import Scales


def _scales(run_dir: Path) -> Scales:
    return Scales.from_dict(read_manifest(run_dir)["scales"])


def read_thermo(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """``thermo.csv`` columns, reduced units, one row per step (a resumed run's last copy wins)."""
    path = Path(run_dir) / "thermo.csv"
    if not path.exists():
        raise InvalidInput("run directory", str(run_dir), "has no thermo.csv: run the scene first")
    lines = path.read_text().splitlines()
    head = next(ln for ln in lines if ln and not ln[0].isdigit() and not ln.startswith("#")).split(",")
    rows = {}
    for ln in lines:
        if ln[:1].isdigit():
            vals = [float(x) for x in ln.split(",")]
            rows[int(vals[0])] = vals
    data = np.array([rows[k] for k in sorted(rows)], dtype=float).reshape(-1, len(head))
    return {h.strip(): data[:, k] for k, h in enumerate(head)}


def frames(run_dir: str | os.PathLike, dump: str = "traj.lammpstrj", scales: Scales | None = None):
    """Yield ``(step, positions (n, 3) float m, radii (n,) float m)`` per dump frame, lazily, in
    LAMMPS's own coordinates (those of the deck's floor and plates).

    Read by :class:`~ljworkflow.trajectory.Trajectory` (atoms by id); a step written twice (a
    resumed run) is yielded once.
    """
    seen = set()
    for frame in Trajectory(Path(run_dir) / dump, scales=scales or _scales(Path(run_dir))):
        if frame.timestep not in seen:
            seen.add(frame.timestep)
            yield frame.timestep, frame.model.positions, frame.model.radii


def aligned_rmsd(a: np.ndarray, b: np.ndarray) -> float:
    """RMSD between ``a`` and ``b`` : (n, 3) float after centring and optimal rotation (Kabsch)."""
    from MDAnalysis.analysis import rms  # MDAnalysis takes ~1 s to import: only where it is used

    return float(rms.rmsd(np.asarray(a, float), np.asarray(b, float), center=True, superposition=True))


def size(positions: np.ndarray, radii: np.ndarray) -> float:
    """Object size, m: the largest extent of the bounding box of the spheres."""
    return float(np.max(positions.max(axis=0) - positions.min(axis=0)) + 2 * radii.max())


def radius_of_gyration(positions: np.ndarray) -> float:
    """sqrt of the mean squared distance of (n, D) positions from their centroid (equal masses)."""
    x = positions - positions.mean(axis=0)
    return float(np.sqrt((x * x).sum(axis=1).mean()))


def aspect_ratio(positions: np.ndarray, dimension: int = 3) -> float:
    """sqrt(smallest / largest eigenvalue) of the gyration tensor of (n, 3) positions: 1 for a ball
    (2D: of the x-y columns, 1 for a disc)."""
    x = positions[:, :dimension] - positions[:, :dimension].mean(axis=0)
    ev = np.linalg.eigvalsh(x.T @ x / len(x))
    return float(np.sqrt(ev[0] / ev[-1]))


def volume(positions: np.ndarray, radii: np.ndarray, method: str = "implicit") -> float:
    """Volume, m^3, inside the dilated surface of the particles (ljworkflow.surface, §5.2).

    ``implicit`` (default for series): marching cubes on the summed-kernel field, closed by
    construction, so every frame is measured the same way.  ``triples``: the paper's skin
    mesh; it is not closed on every frame (a gap in the skin), and where it is closed it
    sits ~4 % inside the implicit surface on a 12-spacing fcc ball -- mixing the two in one
    series would show jumps that are not in the object.
    """
    mesh = dilated_mesh(positions, radii, method=method)
    if method == "triples" and not mesh.watertight:
        return math.nan
    return mesh.volume


def area(positions: np.ndarray, radii: np.ndarray, pixel: float | None = None) -> float:
    """Area, m^2, inside the outline of a 2D object: the union of the particles' discs (the
    dilated skin, §5.2, in the plane) with the packing's enclosed pores filled.

    positions : (n, 3) float (z ignored), radii : (n,) float; rasterised on pixels of
    ``pixel`` (default a tenth of the smallest radius: discretisation error ~0.1 %).
    """
    xy = np.asarray(positions, float)[:, :2]
    radii = np.asarray(radii, float)
    h = 0.1 * float(radii.min()) if pixel is None else float(pixel)
    lo = xy.min(axis=0) - radii.max() - 2 * h
    shape = tuple(np.ceil((xy.max(axis=0) + radii.max() + 2 * h - lo) / h).astype(int))
    grid = np.stack(np.meshgrid(*(lo[k] + h * (np.arange(shape[k]) + 0.5) for k in range(2)), indexing="ij"), -1)
    k = min(len(xy), 6)
    d, i = cKDTree(xy).query(grid.reshape(-1, 2), k=k)
    d, i = d.reshape(len(d), -1), i.reshape(len(i), -1)
    inside = np.any(d <= radii[i], axis=1).reshape(shape)
    return float(ndimage.binary_fill_holes(inside).sum() * h * h)


def _extent(positions: np.ndarray, radii: np.ndarray, dimension: int) -> float:
    """Volume (3D, implicit mesh) or area (2D) of an object: the scenes' volume series."""
    return volume(positions, radii) if dimension == 3 else area(positions, radii)


def largest_cluster(positions: np.ndarray, radii: np.ndarray, reach: float = 1.5) -> np.ndarray:
    """Indices (k,) int of the largest connected piece (particles closer than ``reach (r_i + r_j)``)."""
    pairs = cKDTree(positions).query_pairs(reach * 2 * float(radii.max()), output_type="ndarray")
    n = len(positions)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return np.flatnonzero(labels == np.bincount(labels).argmax())


def regime(reference: np.ndarray, final: np.ndarray, radii: np.ndarray, elastic_rmsd: float = 0.05,
           intact: float = 0.95) -> dict:
    """Elastic / plastic / fragmentation of an object after a load, from reference and final positions (n, 3).

    fragmentation: the largest piece holds less than ``intact`` of the particles; elastic:
    RMSD after rigid alignment below ``elastic_rmsd`` of the size; plastic otherwise.
    """
    keep = largest_cluster(final, radii)
    frac = len(keep) / len(final)
    sz = size(reference, radii)
    rmsd = aligned_rmsd(final[keep], reference[keep]) / sz
    kind = "fragmentation" if frac < intact else ("elastic" if rmsd < elastic_rmsd else "plastic")
    return {"regime": kind, "rmsd_ratio": rmsd, "intact_fraction": frac}


def free_fall(t: np.ndarray, z: np.ndarray) -> dict:
    """Fit ``z = z0 + v0 t + a t^2 / 2``: {'acceleration', 'v0', 'z0', 'residual'} (units of the input)."""
    A = np.stack([np.ones_like(t), t, 0.5 * t**2], axis=1)
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    res = z - A @ coef
    return {"z0": float(coef[0]), "v0": float(coef[1]), "acceleration": float(coef[2]),
            "residual": float(np.sqrt(np.mean(res**2)))}


def langevin_fall(t: np.ndarray, z0: float, v0: float, g: float, damp: float) -> np.ndarray:
    """Analytic fall under gravity ``-g`` with linear drag ``-m v / damp`` (fix langevin at T = 0).

    ``v(t) = -g damp + (v0 + g damp) e^(-t/damp)``, terminal velocity ``-g damp``;
    ``z(t) = z0 - g damp t + (v0 + g damp) damp (1 - e^(-t/damp))``.
    """
    return z0 - g * damp * t + (v0 + g * damp) * damp * (1.0 - np.exp(-t / damp))


#: Poisson's ratio of an isotropic solid of central pair forces at zero stress: Cauchy's relation
#: (C12 = C44) makes lambda = mu, and nu = lambda / (2 (lambda + mu)) = 1/4; reported beside the
#: measured one (a packing's non-affine relaxation and anisotropy move it)
CENTRAL_FORCE_POISSON = 0.25


def _slope(x: np.ndarray, y: np.ndarray, window, what: str) -> float:
    """Slope of ``y`` against ``x`` fitted where ``x`` is in ``window`` (fractions of x's largest value).

    Raises MeasurementFailed when ``x`` never grows (nothing compressed) or the window holds fewer
    than three rows; a least-squares fit of one point is what ended in numpy's "SVD did not converge".
    """
    top = float(np.max(x))
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise MeasurementFailed(f"{what}: non-finite values in thermo.csv")
    if not top > 0:
        raise MeasurementFailed(f"{what}: the strain never became compressive (largest {top:.3g}): the object "
                                "was still relaxing or flowing, not being compressed. Fix: an object at "
                                "equilibrium with its material (a released fill), or a larger strain")
    sel = (x >= window[0] * top) & (x <= window[1] * top)
    if sel.sum() < 3:
        raise MeasurementFailed(f"{what}: {int(sel.sum())} thermo rows in the fit window. Fix: lower "
                                "outputs.thermo_every")
    return float(np.polyfit(x[sel], y[sel], 1)[0])


def compression(th: dict, area: float, scales: Scales, atom_volume: float | None = None,
                strain_window=(0.25, 1.0)) -> dict:
    """Young modulus and Poisson ratio from a plate compression (``thermo.csv`` of a compress scene).

    Axial strain from the distance ``h`` between the centres of mass of the end slabs (the
    plate contacts' own compliance does not enter); stress = the force the object exerts on the
    top grip or plate along +z (``f_top_z``, compression positive) / ``area`` (reduced), averaged
    with the bottom one's (``-f_bottom_z``) where given: signed, so a start that pulls (an
    adhesive preload) is an offset, not a sign flip (``abs`` of it gave -63.6 kPa), and only the
    change of force with strain is the modulus.  Lateral strain from the width of
    the middle slab (``poisson_outer``).  Linear fits over the window (fractions of the largest
    strain).  With ``atom_volume`` (reduced volume per particle) also the interior modulus: the
    virial stress of the central columns against their own strain and width, free of the
    surface layers a small block has (reported as ``young_modulus_interior`` /
    ``poisson_interior`` and used as ``young_modulus`` / ``poisson``).

    Raises
    ------
    MeasurementFailed
        Nothing was compressed (the strain never grew) or too few rows to fit.
    """
    h, wx, wy = th["h"], th["wx"], th["wy"]
    strain = 1.0 - h / h[0]
    force = 0.5 * (th["f_top_z"] - th["f_bottom_z"]) if "f_bottom_z" in th else th["f_top_z"]
    stress = force / area
    lat = 0.5 * ((wx - wx[0]) / wx[0] + (wy - wy[0]) / wy[0])
    E = _slope(strain, stress, strain_window, "plate modulus")
    nu = _slope(strain, lat, strain_window, "Poisson ratio")
    out = {"young_modulus_plates": float(E * scales.pressure), "poisson": float(nu), "max_strain": float(strain.max())}
    if "szz_core" in th and atom_volume:
        # interior: virial stress of the central columns over their volume, strain of the same columns
        s_core = -th["szz_core"] / (th["n_core"] * atom_volume)
        e_core = 1.0 - th["h_core"] / th["h_core"][0]
        out["young_modulus_interior"] = float(_slope(e_core, s_core - s_core[0], strain_window, "interior modulus")
                                              * scales.pressure)
        out["strain_interior_max"] = float(e_core.max())
        if "wx_core" in th:
            lat_c = 0.5 * ((th["wx_core"] - th["wx_core"][0]) / th["wx_core"][0]
                           + (th["wy_core"] - th["wy_core"][0]) / th["wy_core"][0])
            out["poisson_interior"] = _slope(e_core, lat_c, strain_window, "interior Poisson ratio")
    out["young_modulus"] = out.get("young_modulus_interior", out["young_modulus_plates"])
    out["poisson_outer"] = out["poisson"]
    out["poisson"] = out.get("poisson_interior", out["poisson_outer"])
    out["poisson_central_force_limit"] = CENTRAL_FORCE_POISSON
    return out


def finite_size_limit(sizes, values) -> float:
    """Limit at infinite size of ``values`` measured at ``sizes`` (k,) float, fitting ``a + b / size``.

    A block's surface layers change a measured modulus by their share of it, ~ 1 / size.
    """
    sizes, values = np.asarray(sizes, float), np.asarray(values, float)
    return float(np.polyfit(1.0 / sizes, values, 1)[1])


def _series_csv(path: Path, header: str, rows) -> None:
    atomic_write_text(path, header + "\n" + "\n".join(",".join(repr(float(x)) for x in r) for r in rows) + "\n")


def indentation(th: dict, radius: float, scales: Scales, poisson: float) -> dict:
    """Hertz's figures of a spherical indentation (``thermo.csv`` of an indent scene).

    Hertz: a rigid sphere of radius R pressed a depth d into an elastic half-space carries
    F = 4/3 E* R^(1/2) d^(3/2), E* = E / (1 - nu^2).  E* by least squares over the relaxed
    rows, the exponent from the log-log slope; both hold for d << R and a half-space, so an
    object a few indenter radii across reads stiffer and a depth of a particle radius reads the
    discrete surface (the figures say what the particle model gives, not what they should be).

    Parameters
    ----------
    th : dict
        ``depth`` (reduced), ``f_indenter_z`` and ``f_base_z`` (reduced, the indenter pushed up
        positive), ``contacts``.
    radius : float
        The indenter's radius, m.
    scales : Scales
    poisson : float
        The material's Poisson ratio (to turn E* into E).

    Returns
    -------
    dict
        ``depth_max`` (m), ``force_max`` (N), ``hertz_modulus`` (E*, Pa), ``young_modulus_hertz``
        (Pa), ``hertz_exponent``, ``force_balance`` (largest |F + F_base| over the largest F:
        the equilibrium's residual), ``contacts_max``.
    """
    d, force = th["depth"][1:] * scales.length, th["f_indenter_z"][1:] * scales.force
    base = th["f_base_z"][1:] * scales.force
    if not (len(d) >= 2 and np.all(force > 0)):
        raise MeasurementFailed("indentation: the indenter carried no load at some depth (the object is not under "
                                "it). Fix: a larger indenter_radius or depth_steps")
    g = 4.0 / 3.0 * math.sqrt(radius) * d**1.5
    e_star = float(np.dot(force, g) / np.dot(g, g))
    return dict(depth_max=float(d[-1]), force_max=float(force[-1]), hertz_modulus=e_star,
                young_modulus_hertz=e_star * (1.0 - poisson**2),
                hertz_exponent=float(np.polyfit(np.log(d), np.log(force), 1)[0]),
                force_balance=float(np.abs(force + base).max() / np.abs(force).max()),
                contacts_max=int(th["contacts"].max()))


def measure(run_dir: str | os.PathLike) -> dict:
    """The scene's measured figures (SI), also written as CSV series beside the dumps."""
    run_dir = Path(run_dir)
    man = read_manifest(run_dir)
    S = Scales.from_dict(man["scales"])
    kind = man["scene"]["kind"]
    deck, derived = man["deck"], man["derived"]
    ref = read_data(run_dir / "initial.data", S)
    out: dict = {}
    th = read_thermo(run_dir)
    t = th["time"] * S.time
    if kind == "fall":
        fit = free_fall(t, th["zcm"] * S.length)
        g = deck["gravity"]["magnitude"] * S.acceleration if deck["gravity"] else 0.0
        out.update(g_measured=-fit["acceleration"], g_set=g, g_error=(-fit["acceleration"] - g) / g if g else None)
        return out
    if kind == "compress":
        area = _compress_area(ref, derived)
        # the object's own volume per particle (a fill's packing is not fcc's density), the box
        # of the centres widened by one layer spacing each way as for the area
        omega = area * (float(np.ptp(ref.positions[:, 2])) + derived["layer_spacing"]) / len(ref) / S.length**3
        out.update(compression(th, area / S.length**2, S, atom_volume=omega))
        out["reference"] = _reference_moduli(man, elastic_constants)
        out["young_error"] = out["young_modulus"] / out["reference"]["young_100"] - 1.0
        out["young_plates_error"] = out["young_modulus_plates"] / out["reference"]["young_100"] - 1.0
        out["poisson_error"] = out["poisson"] - out["reference"]["poisson_100"]
        return out
    if kind == "indent":
        out.update(indentation(th, derived["indenter_radius"], S, man["material"]["extras"]["poisson"]))
        out["young_hertz_error"] = out["young_modulus_hertz"] / derived["young_modulus"] - 1.0
        return out
    # volume series from the dumps (drop, volume, relax)
    dim = int(man["scales"].get("dimension", 3))
    v0 = _extent(ref.positions, ref.radii, dim)
    up = -np.asarray(deck["gravity"]["vector"]) if deck.get("gravity") else np.array([0.0, 0.0, 1.0])
    rows, last = [], None
    for step, pos, rad in frames(run_dir, scales=S):
        keep = largest_cluster(pos, rad)
        # a fragmented frame has no single volume: that of its largest piece is reported
        v = _extent(pos[keep], rad[keep], dim) if len(keep) > 1 else math.nan
        lowest = float((pos @ up).min()) / S.length
        rows.append((step, step * deck["dt"] * S.time, v, v / v0 - 1.0, lowest))
        last = (pos, rad)
    rows = np.array(rows)
    _series_csv(run_dir / "volume.csv", "step,time_s,volume_m3,relative_change,lowest_reduced", rows)
    if dim == 3:
        out.update(volume_method="implicit (ljworkflow.surface, marching cubes)", volume_initial=v0,
                   volume_initial_triples=volume(ref.positions, ref.radii, "triples"),
                   volume_final_triples=volume(*last, "triples") if len(largest_cluster(*last)) == len(last[0])
                   else math.nan)
    else:  # the "volume" of a 2D scene is its area, m^2
        out.update(volume_method="area inside the outline (union of discs, pores filled)", volume_initial=v0)
    if kind == "drop":
        floor = deck["floor"]
        level = float(np.dot(floor["point"], floor["normal"]))
        contact = rows[:, 4] - level < floor["cutoff"] * 1.0001
        impact_end = deck["phases"][0]["end"]
        settle = 2.0 * derived["wave_time"]
        if contact.any():
            t_contact = rows[contact.argmax(), 1]
            after = (rows[:, 1] >= t_contact + settle) & (rows[:, 0] <= impact_end)
            out.update(first_contact_s=float(t_contact), settle_s=float(settle))
        else:
            after = rows[:, 0] <= impact_end
        out["volume_change_max_after_settle"] = float(np.abs(rows[after, 3]).max()) if after.any() else None
        out["volume_change_max"] = float(np.abs(rows[:, 3]).max())
        pos, rad = last
        sz = size(ref.positions, ref.radii)
        out.update(regime(ref.positions, pos, ref.radii))
        out["recovery_rmsd"] = aligned_rmsd(pos, ref.positions)
        out["recovery_rmsd_ratio"] = out["recovery_rmsd"] / sz
        out["size"] = sz
        out["aspect_ratio_change"] = aspect_ratio(pos, dim) / aspect_ratio(ref.positions, dim)
        if (run_dir / "quenched.data").exists():
            out.update(quenched_set(run_dir, ref, th["pe"][0], S))
    elif kind == "volume":
        settle_end = deck["phases"][0]["end"]
        before = rows[rows[:, 0] <= settle_end][-1]
        out["volume_ratio_target"] = man["scene"]["volume_ratio"]
        out["volume_ratio"] = float(rows[-1, 2] / before[2])
        out["volume_ratio_error"] = out["volume_ratio"] / out["volume_ratio_target"] - 1.0
    elif kind == "relax":
        out["volume_drift_final"] = float(rows[-1, 3])
        out["volume_drift_max"] = float(np.abs(rows[:, 3]).max())
    return out


def quenched_set(run_dir: Path, ref, pe_first: float, scales: Scales) -> dict:
    """What a drop left, from its quenched end state (``quenched.data``, ``quenched.csv``).

    The final frame of a released drop still rings: its shape and energy mix the vibration
    (elastic) with the permanent set (plastic).  The quench minimises the vibration away; what
    remains against the first frame is the set: its RMSD after rigid alignment (also over the
    first frame's radius of gyration) and the potential energy it stores (J; a rearranged
    contact's, over the first frame's binding energy, ``set_energy_ratio``).

    Parameters
    ----------
    run_dir : Path
    ref : ParticleModel
        The first frame (``initial.data``), SI.
    pe_first : float
        Its potential energy, reduced (thermo's first row).
    scales : Scales
    """
    q = read_data(run_dir / "quenched.data", scales)
    stored = float(np.loadtxt(run_dir / "quenched.csv", skiprows=1, ndmin=1)[-1]) - float(pe_first)  # reduced
    rg, rmsd = radius_of_gyration(ref.positions), aligned_rmsd(q.positions, ref.positions)
    return dict(set_rmsd=rmsd, set_rmsd_over_rg=rmsd / rg, radius_of_gyration=rg, set_energy=stored * scales.energy,
                set_energy_ratio=stored / abs(float(pe_first)),
                set_aspect_ratio_change=aspect_ratio(q.positions, q.dimension) / aspect_ratio(ref.positions,
                                                                                               ref.dimension))


def _compress_area(ref, derived) -> float:
    """Cross-section of a compressed block, m^2: centre extents plus one layer spacing each way."""
    d = derived["layer_spacing"]
    ext = np.ptp(ref.positions, axis=0)
    return float((ext[0] + d) * (ext[1] + d))


def _reference_moduli(man: dict, elastic_constants) -> dict:
    """E[100] and nu[100] of the kernel packing (lattice sums, ljworkflow.lattice), SI, stiffness applied."""
    p = man["deck"]["pairs"][-1]
    S = Scales.from_dict(man["scales"])
    el = elastic_constants(LJnm(p["epsilon"], p["r0"], p["n"], p["m"]), p["rc"])
    return {"young_100": el.young_100 * S.pressure, "poisson_100": el.poisson_100, "young_vrh": el.young * S.pressure,
            "poisson_vrh": el.poisson}
