"""Headless figures of particle systems and their meshes (matplotlib Agg), as the paper's figure 5:
(a) the particles as spheres, (b) the mesh, (c) the shaded mesh; frame sequences to PNG and GIF.

Camera: ``elev`` / ``azim`` in degrees (matplotlib 3D view); image ``size`` in pixels;
``colors``: one colour per type (layer), matplotlib names or RGB.

Every image is written atomically (encoded in memory, then :func:`~ljworkflow.rundir.atomic_write_bytes`):
a killed or failed render leaves the old file or none, never a half-written PNG or GIF.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from .errors import InvalidInput
from .rundir import atomic_write_bytes
from .surface import DEFAULT_METHOD, dilated_mesh

STYLES = ("spheres", "mesh", "shaded")
_LAYER_COLORS = ("tab:orange", "tab:blue", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _write_image(path, save) -> Path:
    """Encode an image with ``save(file_object)`` into memory, then write it to ``path`` atomically."""
    buf = io.BytesIO()
    save(buf)
    return atomic_write_bytes(path, buf.getvalue())


def _savefig(fig, path, dpi) -> Path:
    """``fig`` to ``path`` (format from the extension, PNG without one), atomically."""
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    return _write_image(path, lambda f: fig.savefig(f, dpi=dpi, format=fmt))


def _figure(size, dpi):
    # matplotlib (0.5 s) only where a figure is drawn, its Agg backend chosen before pyplot loads
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    w, h = size
    if w < 16 or h < 16:
        raise InvalidInput("size", size, "image size must be at least 16 x 16 pixels")
    fig = plt.figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    return fig, ax


def _frame_axes(ax, lo, hi, elev, azim):
    c, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    for set_, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        set_(c[k] - half, c[k] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def _view_dir(elev, azim):
    e, a = np.radians(elev), np.radians(azim)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def draw(ax, model=None, mesh=None, style: str = "shaded", colors=None, elev: float = 25.0, azim: float = -60.0,
         light=None, bounds=None):
    """Draw one frame on a 3D axis: ``model`` (ParticleModel) for spheres, ``mesh`` (SurfaceMesh) otherwise.

    light : (3,) direction towards the light; default above and left of the camera
    """
    from matplotlib.colors import to_rgb
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if style not in STYLES:
        raise InvalidInput("style", style, f"must be one of {', '.join(STYLES)}")
    if style == "spheres":
        if model is None:
            raise InvalidInput("model", None, "the spheres style needs particles")
        pos, lo, hi = model.positions, model.positions.min(0), model.positions.max(0)
        lo, hi = (lo, hi) if bounds is None else bounds
        _frame_axes(ax, lo, hi, elev, azim)
        colors = colors or _LAYER_COLORS
        rgb = np.array([to_rgb(colors[(t - 1) % len(colors)]) for t in model.types])
        depth = pos @ _view_dir(elev, azim)
        order = np.argsort(depth)  # far first, near ones drawn over them
        shade = 0.55 + 0.45 * (depth - depth.min()) / max(np.ptp(depth), 1e-300)
        # marker area in points^2 from the radius in data units over the axis span
        fig = ax.figure
        span_pts = 0.8 * min(fig.get_size_inches()) * 72.0
        s = (2.0 * model.radii / float(np.max(hi - lo)) * span_pts) ** 2
        ax.scatter(*pos[order].T, s=s[order], c=rgb[order] * shade[order, None], depthshade=False,
                   edgecolors="none", alpha=1.0)
        return ax
    if mesh is None:
        raise InvalidInput("mesh", None, f"the {style} style needs a mesh")
    v, f = mesh.vertices, mesh.faces
    lo, hi = (v.min(0), v.max(0)) if bounds is None else bounds
    _frame_axes(ax, lo, hi, elev, azim)
    tris = v[f]
    if style == "mesh":
        coll = Poly3DCollection(tris, facecolors=(1, 1, 1, 0.0), edgecolors=(0.1, 0.1, 0.3, 0.8), linewidths=0.3)
    else:
        n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        L = _view_dir(elev + 35.0, azim - 35.0) if light is None else np.asarray(light, float)
        L = L / np.linalg.norm(L)
        lambert = np.clip(n @ L, 0.0, 1.0)
        base = np.array(to_rgb((colors or ["lightsteelblue"])[0]))
        rgb = np.clip(base * (0.25 + 0.75 * lambert[:, None]), 0, 1)
        coll = Poly3DCollection(tris, facecolors=rgb, edgecolors=rgb, linewidths=0.2)  # no seams between faces
    ax.add_collection3d(coll)
    return ax


def render(path: str | os.PathLike, model=None, mesh=None, style: str = "shaded", size=(800, 800), dpi: int = 100,
           **kw) -> Path:
    """One PNG of ``style`` ("spheres", "mesh" or "shaded"), ``size`` (width, height) pixels."""
    import matplotlib.pyplot as plt

    fig, ax = _figure(size, dpi)
    try:
        draw(ax, model=model, mesh=mesh, style=style, **kw)
        return _savefig(fig, path, dpi)
    finally:
        plt.close(fig)


def figure5(path, model, mesh, size=(1500, 500), dpi: int = 100, **kw) -> Path:
    """The paper's figure 5: spheres, mesh and shaded mesh side by side in one PNG."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    lo = np.minimum(model.positions.min(0), mesh.vertices.min(0))
    hi = np.maximum(model.positions.max(0), mesh.vertices.max(0))
    try:
        for k, (style, title) in enumerate((("spheres", "(a) spheres"), ("mesh", "(b) meshing"),
                                            ("shaded", "(c) mesh with rendering"))):
            ax = fig.add_subplot(1, 3, k + 1, projection="3d")
            draw(ax, model=model, mesh=mesh, style=style, bounds=(lo, hi), **kw)
            ax.set_title(title)
        return _savefig(fig, path, dpi)
    finally:
        plt.close(fig)


def render_frames(trajectory, out_dir, style: str = "shaded", method: str = DEFAULT_METHOD, frames=None,
                  gif: str | os.PathLike | None = None, fps: float = 5.0, size=(600, 600), dpi: int = 100,
                  **kw) -> list[Path]:
    """PNG per frame of a :class:`~ljworkflow.trajectory.Trajectory` (same camera and bounds), plus a GIF."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames = range(len(trajectory)) if frames is None else list(frames)
    models = [trajectory[k] for k in frames]
    pad = max(float(f.model.radii.max()) for f in models)
    lo = np.min([f.model.positions.min(0) for f in models], axis=0) - pad
    hi = np.max([f.model.positions.max(0) for f in models], axis=0) + pad
    paths = []
    for k, f in zip(frames, models):
        mesh = None if style == "spheres" else dilated_mesh(f.model, method=method)
        paths.append(render(out / f"frame_{k:05d}.png", model=f.model, mesh=mesh, style=style, size=size,
                            dpi=dpi, bounds=(lo, hi), **kw))
    if gif is not None:
        from PIL import Image

        def rgb(p):  # closes each frame's file once its pixels are read
            with Image.open(p) as im:
                return im.convert("RGB")

        images = [rgb(p) for p in paths]
        _write_image(gif, lambda f: images[0].save(f, format="GIF", save_all=True, append_images=images[1:],
                                                   duration=int(1000 / fps), loop=0))
    return paths
