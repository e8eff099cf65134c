"""Headless figures of particle systems and their meshes, as the paper's figure 5: (a) the
particles as spheres, (b) the mesh, (c) the shaded mesh; frame sequences to PNG and GIF.

Images a person would look at: the spheres ray cast and lit (:mod:`ljworkflow.raster`), the
meshes drawn by matplotlib (Agg, orthographic) at twice the size and scaled down (antialiased),
every image cropped so the object (or the sequence's common bounds) fills the frame, with a
scale bar.  Camera: ``elev`` / ``azim`` in degrees (matplotlib 3D view); image ``size`` in
pixels; ``colors``: one colour per type (layer), matplotlib names or RGB.

Every image is written atomically (encoded in memory, then :func:`~ljworkflow.rundir.atomic_write_bytes`):
a killed or failed render leaves the old file or none, never a half-written PNG or GIF.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from . import raster
from .errors import InvalidInput
from .rundir import atomic_write_bytes
from .surface import DEFAULT_METHOD, dilated_mesh

STYLES = ("spheres", "mesh", "shaded")
#: Supersampling per axis of the matplotlib (mesh) images.
MESH_SUPERSAMPLE = 2
_LAYER_COLORS = ("tab:orange", "tab:blue", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _write_image(path, save) -> Path:
    """Encode an image with ``save(file_object)`` into memory, then write it to ``path`` atomically."""
    buf = io.BytesIO()
    save(buf)
    return atomic_write_bytes(path, buf.getvalue())


def _view_dir(elev, azim):
    """Unit vector towards the camera."""
    return raster.camera(elev, azim)[2]


def _colors(model, colors):
    from matplotlib.colors import to_rgb

    colors = colors or _LAYER_COLORS
    return np.array([to_rgb(colors[(t - 1) % len(colors)]) for t in model.types])


def _draw_mesh(ax, mesh, style, colors, elev, azim, light, bounds):
    """The mesh (``style`` "mesh": its edges; "shaded": Lambert-lit faces) on a 3D axis."""
    from matplotlib.colors import to_rgb
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v, f = mesh.vertices, mesh.faces
    lo, hi = (v.min(0), v.max(0)) if bounds is None else bounds
    c, half = 0.5 * (np.asarray(lo) + hi), 0.5 * float(np.max(np.asarray(hi) - lo))
    for set_, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        set_(c[k] - half, c[k] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_proj_type("ortho")
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    tris = v[f]
    if style == "mesh":
        coll = Poly3DCollection(tris, facecolors=(1, 1, 1, 0.0), edgecolors=(0.1, 0.1, 0.3, 0.8), linewidths=0.4)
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
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) \
        if bounds is not None else v


def _mesh_image(mesh, style, size, colors, elev, azim, light, bounds):
    """(PIL image, pixels per unit): the mesh drawn at MESH_SUPERSAMPLE x ``size``, cropped to the
    object (or ``bounds``) with a margin, scaled to ``size``."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d import proj3d
    from PIL import Image

    w, h = size
    S, dpi = MESH_SUPERSAMPLE, 100
    fig = plt.figure(figsize=(S * w / dpi, S * h / dpi), dpi=dpi)
    try:
        ax = fig.add_axes((0, 0, 1, 1), projection="3d")
        pts = _draw_mesh(ax, mesh, style, colors, elev, azim, light, bounds)
        fig.canvas.draw()
        buf = io.BytesIO()
        fig.savefig(buf, dpi=dpi, format="png")
        # where the object's points (or the bounds' corners) and one unit along the screen land, in pixels
        right = raster.camera(elev, azim)[0]
        probe = np.vstack([pts, pts[:1] + right])
        xs, ys, _ = proj3d.proj_transform(*probe.T, ax.get_proj())
        pix = ax.transData.transform(np.c_[xs, ys])
        H = fig.canvas.get_width_height()[1]
    finally:
        plt.close(fig)
    per_unit = float(np.linalg.norm(pix[-1] - pix[0]))
    x0, x1 = pix[:-1, 0].min(), pix[:-1, 0].max()
    y0, y1 = H - pix[:-1, 1].max(), H - pix[:-1, 1].min()
    # the crop: the object's box grown to the image's aspect, FILL of it
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    k = max((x1 - x0) / w, (y1 - y0) / h) / raster.FILL
    box = (cx - k * w / 2, cy - k * h / 2, cx + k * w / 2, cy + k * h / 2)
    with Image.open(buf) as im:
        out = im.convert("RGB").crop(tuple(int(round(b)) for b in box)).resize((w, h), Image.LANCZOS)
    return out, per_unit / k


def image(model=None, mesh=None, style: str = "shaded", size=(800, 800), colors=None, elev: float = 25.0,
          azim: float = -60.0, light=None, bounds=None, scale_bar: bool = True, length_scale: float = 1.0):
    """One image (PIL, RGB) of ``style``: "spheres" (``model``), "mesh" or "shaded" (``mesh``).

    Parameters
    ----------
    model : ParticleModel, optional
    mesh : SurfaceMesh, optional
    style : str
        One of STYLES.
    size : (2,) int
        Width, height, pixels (each >= 16).
    colors : sequence, optional
        One colour per type (spheres) or the mesh's colour (shaded).
    elev, azim : float
        Camera, degrees.
    light : (3,) float, optional
        Direction towards the light of the shaded mesh (default above and left of the camera).
    bounds : ((3,), (3,)), optional
        Box to frame (a sequence's common one); default: the object.
    scale_bar : bool
        Draw one (lengths in ``length_scale`` metres per unit: SI models 1).
    length_scale : float
        Metres per model unit.

    Returns
    -------
    PIL.Image.Image
    """
    if style not in STYLES:
        raise InvalidInput("style", style, f"must be one of {', '.join(STYLES)}")
    w, h = (int(v) for v in size)
    if w < 16 or h < 16:
        raise InvalidInput("size", size, "image size must be at least 16 x 16 pixels")
    band = raster.bar_band(h) if scale_bar else 0
    h -= band  # the object framed above the bar's band
    if style == "spheres":
        if model is None:
            raise InvalidInput("model", None, "the spheres style needs particles")
        rgb, per_unit = raster.spheres(model.positions, model.radii, _colors(model, colors), (w, h), elev, azim,
                                       bounds)
        from PIL import Image

        im = Image.fromarray((rgb * 255).round().astype(np.uint8))
    else:
        if mesh is None:
            raise InvalidInput("mesh", None, f"the {style} style needs a mesh")
        im, per_unit = _mesh_image(mesh, style, (w, h), colors, elev, azim, light, bounds)
    return raster.scale_bar(im, per_unit / length_scale, band) if scale_bar else im


def render(path: str | os.PathLike, model=None, mesh=None, style: str = "shaded", size=(800, 800), **kw) -> Path:
    """One PNG of ``style`` ("spheres", "mesh" or "shaded"), ``size`` (width, height) pixels (:func:`image`)."""
    im = image(model=model, mesh=mesh, style=style, size=size, **kw)
    return _write_image(path, lambda f: im.save(f, format="PNG"))


def figure5(path, model, mesh, size=(1500, 500), **kw) -> Path:
    """The paper's figure 5: spheres, mesh and shaded mesh side by side in one PNG, each filling its panel."""
    from PIL import Image, ImageDraw, ImageFont

    w, h = int(size[0]) // 3, int(size[1])
    band = max(16, h // 12)
    out = Image.new("RGB", (3 * w, h), "white")
    draw_ = ImageDraw.Draw(out)
    font = ImageFont.load_default(size=max(10, band * 2 // 3))
    for k, (style, title) in enumerate((("spheres", "(a) spheres"), ("mesh", "(b) meshing"),
                                        ("shaded", "(c) mesh with rendering"))):
        out.paste(image(model=model, mesh=mesh, style=style, size=(w, h - band), **kw), (k * w, band))
        draw_.text((k * w + w / 2, band / 2), title, fill=(20, 20, 20), anchor="mm", font=font)
    return _write_image(path, lambda f: out.save(f, format="PNG"))


def render_frames(trajectory, out_dir, style: str = "shaded", method: str = DEFAULT_METHOD, frames=None,
                  gif: str | os.PathLike | None = None, fps: float = 5.0, size=(600, 600), **kw) -> list[Path]:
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
                            bounds=(lo, hi), **kw))
    if gif is not None:
        from PIL import Image

        def rgb(p):  # closes each frame's file once its pixels are read
            with Image.open(p) as im:
                return im.convert("RGB")

        images = [rgb(p) for p in paths]
        _write_image(gif, lambda f: images[0].save(f, format="GIF", save_all=True, append_images=images[1:],
                                                   duration=int(1000 / fps), loop=0))
    return paths
