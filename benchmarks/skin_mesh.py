"""Skin and mesh speed and accuracy (issue 5), one core, side by side in one run.

* skin of ~1M particles (fcc ball, R = 110 r) at several voxel sizes (target <= 10 s);
* skin precision / recall vs voxel size on a ~100k relaxed fill of the paper's cube with holes;
* mesh + dilation of a ~100k-particle cube with holes (target <= 30 s): adjoining triples at
  several gap tolerances, the implicit marching cubes at several voxel sizes, and
  pysplashsurf (SPH colour field + marching cubes, single-threaded) at several cube sizes,
  all measured against the input mesh (volume error, Hausdorff, mean distance);
* the default mesh (ljworkflow.surface.DEFAULT_METHOD) and the paper's triples of real fills
  (``ljworkflow.fill``, one rank) per size: a CSG sphere (smooth) and the cube with holes of
  examples/shapes (sharp-edged), 0.2k-80k particles: closed, non-manifold edges, volume error,
  Hausdorff and mean distance in skin diameters d = 2 r against the input (issue 24, items 4
  and 7: volume within 2 %, Hausdorff <= 0.75 d smooth, <= 1.0 d CSG, closed);
* both meshes of fcc balls of 87k, 365k and 959k particles, each in a fresh process: time and
  peak resident memory (the 1M case of item 7).

Writes benchmarks/results/skin_mesh.csv (+ .meta.json: machine, date, versions, load) and
skin_mesh.png (accuracy vs time).  Run: ``.venv/bin/python -m benchmarks.skin_mesh``
(``--quick`` for a small smoke run, ``--chart`` to redraw the PNG from the CSV).  Times are
medians of ``REPEATS`` runs; the machine is shared, so compare methods within one run.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core, for every library below

import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks import RESULTS, command_line, read_csv, read_meta, save_figure, subplots, write_csv

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import reference_fills as rf  # noqa: E402  (the reference shapes and fills of the tests)

REPEATS = 3
CUBE_TOML = Path(__file__).resolve().parents[1] / "examples" / "shapes" / "cube_with_holes.toml"
#: fills of the default-mesh rows: (shape, skin radius in m, fill method); the sphere has R = 20 mm
FILLS = [("sphere", 2e-3, "lattice"), ("sphere", 1e-3, "lattice"), ("sphere", 1e-3, "growth"),
         ("sphere", 0.5e-3, "lattice"), ("sphere", 0.4e-3, "lattice"),
         ("cube_with_holes", 1.5e-3, "lattice"), ("cube_with_holes", 0.8e-3, "lattice"),
         ("cube_with_holes", 0.8e-3, "growth"), ("cube_with_holes", 0.5e-3, "lattice"),
         ("cube_with_holes", 0.3e-3, "lattice")]
QUICK_FILLS = [("sphere", 2e-3, "lattice"), ("cube_with_holes", 1.5e-3, "lattice")]
SPHERE_R = 20e-3


def _timed(fn, repeats=REPEATS):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def skin_rows(R: float, voxels) -> list[dict]:
    from ljworkflow.skin import skin_mask

    shape = rf.sphere(R)
    p = rf.fcc_points([-R - 1] * 3, [R + 1] * 3, 1.0)
    p = p[shape.sdf(p) >= 1.0]
    rows = []
    for v in voxels:
        t, m = _timed(lambda: skin_mask(p, 1.0, voxel=v))
        rows.append({"task": "skin_speed", "method": "voxel", "param": v, "particles": len(p), "seconds": t,
                     "skin": int(m.sum())})
        print(f"skin {len(p)} particles, voxel {v} r: {t:.2f} s", flush=True)
    return rows


def skin_accuracy_rows(shape, voxels) -> list[dict]:
    from ljworkflow.skin import skin_mask

    p = rf.relaxed_fill(shape, 1.0)
    truth = rf.true_skin(shape, p, 1.0)
    rows = []
    for v in voxels:
        t, m = _timed(lambda: skin_mask(p, 1.0, voxel=v))
        tp = int(np.sum(m & truth))
        rows.append({"task": "skin_accuracy", "method": "voxel", "param": v, "particles": len(p), "seconds": t,
                     "skin": int(m.sum()), "recall": tp / truth.sum(), "precision": tp / m.sum()})
        print(f"skin accuracy voxel {v}: recall {tp / truth.sum():.4f} precision {tp / m.sum():.4f}", flush=True)
    return rows


def _splashsurf(p, cube):
    import pysplashsurf
    import trimesh

    # particle volume = 1 / number density of the packing, (4/3) pi r_eff^3 = 4 sqrt(2) r^3 / ... -> r_eff ~ 1.1 r
    rec = pysplashsurf.reconstruct_surface(p, particle_radius=1.1, rest_density=1000.0, smoothing_length=2.2,
                                           cube_size=cube, iso_surface_threshold=0.5, multi_threading=False)
    return trimesh.Trimesh(np.asarray(rec.mesh.vertices), np.asarray(rec.mesh.triangles))


def mesh_rows(shape, gaps, voxels, cubes, samples) -> list[dict]:
    from ljworkflow.surface import compare, dilated_mesh

    p = rf.dense_fill(shape, 1.0)
    rows = []
    runs = [("triples", g, lambda g=g: dilated_mesh(p, 1.0, method="triples", gap=g)) for g in gaps]
    runs += [("implicit", v, lambda v=v: dilated_mesh(p, 1.0, method="implicit", voxel=v)) for v in voxels]
    runs += [("pysplashsurf", c, lambda c=c: _splashsurf(p, c)) for c in cubes]
    for method, param, fn in runs:
        t, mesh = _timed(fn)
        acc = compare(mesh, shape.mesh, samples=samples)
        rows.append({"task": "mesh", "method": method, "param": param, "particles": len(p), "seconds": t,
                     "volume_error": acc["volume_ratio"] - 1.0, "hausdorff_r": acc["hausdorff"],
                     "mean_distance_r": acc["mean_distance"], "area_ratio": acc["area_ratio"],
                     "watertight": acc["watertight"], "euler": acc["euler"], "reference_euler": acc["reference_euler"]})
        print(f"mesh {method} {param}: {t:.2f} s, volume {100 * (acc['volume_ratio'] - 1):+.2f} %, "
              f"Hausdorff {acc['hausdorff']:.2f} r, euler {acc['euler']}/{acc['reference_euler']}", flush=True)
    return rows


def _shape(name: str):
    """(shape to fill, input surface as trimesh), SI."""
    from ljworkflow.geometry.files import read_shape
    from ljworkflow.shapes import Sphere

    if name == "sphere":
        return Sphere(center=(0.0, 0.0, 0.0), radius=SPHERE_R), rf.sphere(SPHERE_R).mesh
    return read_shape(CUBE_TOML), rf.cube_with_holes(20e-3, 5e-3).mesh


def fill_mesh_rows(fills, samples) -> list[dict]:
    """Default and triples meshes of real fills against the input surface, lengths in d = 2 r."""
    from ljworkflow.fill import fill
    from ljworkflow.surface import DEFAULT_METHOD, METHODS, compare, dilated_mesh

    rows = []
    for name, r, how in fills:
        shape, reference = _shape(name)
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            model = fill(shape, radius=r, method=how, progress=False, out=Path(tmp) / "fill", ranks=1).model
            t_fill = time.perf_counter() - t
        for method in METHODS:
            t, mesh = _timed(lambda: dilated_mesh(model, method=method), repeats=1)
            acc = compare(mesh, reference, samples=samples)
            d = 2.0 * r
            rows.append({"task": "fill_mesh", "method": method, "param": r * 1e3, "particles": len(model),
                         "seconds": t, "shape": name, "fill": how, "fill_seconds": t_fill,
                         "default": method == DEFAULT_METHOD, "closed": mesh.closed,
                         "nonmanifold_edges": mesh.nonmanifold_edges, "holes": mesh.holes,
                         "volume_error": acc["volume_ratio"] - 1.0, "hausdorff_d": acc["hausdorff"] / d,
                         "mean_distance_d": acc["mean_distance"] / d, "euler": acc["euler"],
                         "reference_euler": acc["reference_euler"]})
            print(f"{name} {how} r {r * 1e3:g} mm, {len(model)} particles, {method}: {t:.2f} s, closed "
                  f"{mesh.closed} ({mesh.nonmanifold_edges} non-manifold edges), volume "
                  f"{100 * (acc['volume_ratio'] - 1):+.2f} %, Hausdorff {acc['hausdorff'] / d:.2f} d, "
                  f"euler {acc['euler']}/{acc['reference_euler']}", flush=True)
    return rows


def _ball_mesh(R: float, method: str) -> dict:
    """In a fresh process: one mesh of an fcc ball of radius R r; time and the process's peak memory."""
    from ljworkflow.surface import dilated_mesh

    shape = rf.sphere(R)
    p = rf.fcc_points([-R - 1] * 3, [R + 1] * 3, 1.0)
    p = p[shape.sdf(p) >= 1.0]
    t = time.perf_counter()
    mesh = dilated_mesh(p, 1.0, method=method)
    t = time.perf_counter() - t
    return {"task": "mesh_scaling", "method": method, "param": R, "particles": len(p), "seconds": t,
            "closed": mesh.closed, "nonmanifold_edges": mesh.nonmanifold_edges, "triangles": len(mesh.faces),
            "peak_gib": _peak_resident() / 2**30}


def _peak_resident() -> float:
    """Bytes: this process's peak resident memory (VmHWM; unlike ru_maxrss it starts afresh at
    exec, so a spawned child does not report its parent's peak)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) * 1024.0
    return float("nan")


def scaling_rows(radii) -> list[dict]:
    from ljworkflow.surface import METHODS

    rows = []
    for R in radii:
        for method in METHODS:
            # a fresh process per mesh, so its peak resident memory is this mesh's alone
            with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
                row = pool.submit(_ball_mesh, R, method).result()
            rows.append(row)
            print(f"fcc ball {row['particles']} particles, {method}: {row['seconds']:.1f} s, peak "
                  f"{row['peak_gib']:.2f} GiB, closed {row['closed']}", flush=True)
    return rows


def chart(name: str) -> None:
    """results/<name>.png from the committed CSV; load and versions from its meta.json."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    rows, info = read_csv(name), read_meta(name)
    fig, axes = subplots(1, 4, figsize=(21, 5))
    marks = {"triples": ("o", "tab:blue", "gap"), "implicit": ("s", "tab:orange", "voxel/r"),
             "pysplashsurf": ("^", "tab:green", "cube/r")}
    mesh = [r for r in rows if r["task"] == "mesh"]
    for ax, key, label in ((axes[0], "volume_error", "|volume error| (%)"), (axes[1], "hausdorff_r", "Hausdorff (r)")):
        for method, (mk, col, pname) in marks.items():
            rs = [r for r in mesh if r["method"] == method]
            if not rs:
                continue
            y = [abs(r[key]) * (100 if key == "volume_error" else 1) for r in rs]
            ax.plot([r["seconds"] for r in rs], y, mk + "-", color=col, label=f"{method} ({pname})")
            for r, yy in zip(rs, y):
                ax.annotate(f"{r['param']:g}", (r["seconds"], yy), fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        if key == "volume_error":
            ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("time, 1 core (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].axhline(2.0, color="grey", ls=":", lw=1)
    axes[1].axhline(2.0, color="grey", ls=":", lw=1)
    axes[0].legend(fontsize=8)
    n = int(mesh[0]["particles"]) if mesh else 0
    axes[0].set_title(f"mesh + dilation, cube with holes, {n} particles")
    sk = [r for r in rows if r["task"] == "skin_accuracy"]
    ax = axes[2]
    if sk:
        ax.plot([r["seconds"] for r in sk], [100 * r["precision"] for r in sk], "o-", label="precision")
        ax.plot([r["seconds"] for r in sk], [100 * r["recall"] for r in sk], "s-", label="recall")
        for r in sk:
            ax.annotate(f"voxel {r['param']:g} r", (r["seconds"], 100 * r["precision"]), fontsize=7)
        ax.set_title(f"skin (§5.1), relaxed fill, {int(sk[0]['particles'])} particles")
    sp = [r for r in rows if r["task"] == "skin_speed"]
    if sp:
        ax.set_xlabel("time (s); 1M-particle skin: " + ", ".join(f"{r['param']:g} r {r['seconds']:.1f} s" for r in sp))
    ax.set_ylabel("%")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[3]
    fm = [r for r in rows if r["task"] == "fill_mesh"]
    for (method, shape), (mk, col) in {("implicit", "sphere"): ("s", "tab:orange"),
                                       ("implicit", "cube_with_holes"): ("D", "tab:orange"),
                                       ("triples", "sphere"): ("o", "tab:blue"),
                                       ("triples", "cube_with_holes"): ("^", "tab:blue")}.items():
        rs = [r for r in fm if r["method"] == method and r["shape"] == shape]
        if rs:
            # open markers: the mesh is not closed
            ax.scatter([r["particles"] for r in rs], [r["hausdorff_d"] for r in rs], marker=mk, label=f"{method}, {shape}",
                       facecolors=[col if r["closed"] else "none" for r in rs], edgecolors=col)
    ax.axhline(0.75, color="grey", ls=":", lw=1)
    ax.axhline(1.0, color="grey", ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_xlabel("particles (real fills; open marker: not closed)")
    ax.set_ylabel("Hausdorff to the input (skin diameters)")
    ax.set_title("real fills: Hausdorff (targets 0.75 d smooth, 1.0 d CSG)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="center right")
    # machine and date are in the corner stamp
    fig.suptitle(f"load {info.get('load', '?')} · numpy {info['versions'].get('numpy')} · trimesh "
                 f"{info['versions'].get('trimesh')} · scikit-image {info['versions'].get('scikit-image')} · "
                 f"pysplashsurf {info.get('pysplashsurf', '?')}", fontsize=8)
    save_figure(fig, name)


def _info() -> dict:
    from importlib.metadata import version

    return {"repeats": REPEATS, "threads": 1, "load": " ".join(f"{x:.1f}" for x in os.getloadavg()),
            "pysplashsurf": version("pysplashsurf")}


def main(argv=None) -> int:
    args = command_line(__doc__, argv, ("--quick", dict(action="store_true", help="a smaller, faster set")))
    quick = args.quick
    name = "skin_mesh_quick" if quick else "skin_mesh"
    if args.chart:
        chart(name)
        return 0
    scale = 0.35 if quick else 1.0
    rows = skin_rows(40.0 if quick else 110.0, (1.0,) if quick else (0.75, 1.0, 1.25))
    # ~100k particles: the paper's cube with holes, side 93 r, holes of radius 18.6 r
    side = 93.0 * scale
    shape = rf.cube_with_holes(side, 0.2 * side)
    rows += skin_accuracy_rows(shape, (0.75, 1.0, 1.25))
    rows += mesh_rows(shape, gaps=(0.5, 0.65, 0.8), voxels=(1.0, 0.75, 0.5, 0.35), cubes=(1.0, 0.75, 0.5, 0.35),
                      samples=10_000 if quick else 40_000)
    rows += fill_mesh_rows(QUICK_FILLS if quick else FILLS, samples=10_000 if quick else 20_000)
    rows += scaling_rows((30.0,) if quick else (50.0, 80.0, 110.0))
    write_csv(name, rows, _info())
    chart(name)
    print(f"-> {RESULTS / (name + '.csv')}, {RESULTS / (name + '.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
