"""Headless renders: figure 5 (spheres, mesh, shaded), frame sequences and GIF."""

import numpy as np
import pytest
from PIL import Image

import reference_fills as rf
from ljworkflow import render as R
from ljworkflow.cli import main
from ljworkflow.errors import InvalidInput
from ljworkflow.particles import ParticleModel, write_data
from ljworkflow.surface import dilated_mesh
from ljworkflow.units import Scales


def _image(path, mode=None):
    """(size, frames, pixels as float array in ``mode``) of an image file, closed again."""
    with Image.open(path) as im:
        return im.size, getattr(im, "n_frames", 1), np.asarray(im.convert(mode), float) if mode else None


@pytest.fixture(scope="module")
def ball():
    p = rf.dense_fill(rf.sphere(6.0), 1.0)
    types = np.where(np.linalg.norm(p, axis=1) > 4.5, 2, 1)  # two layers, two colours
    return ParticleModel(p, 1.0, types, 1.0)


def test_styles_size_and_light(ball, tmp_path):
    mesh = dilated_mesh(ball)
    for style in ("spheres", "mesh", "shaded"):
        out = R.render(tmp_path / f"{style}.png", model=ball, mesh=mesh, style=style, size=(320, 240))
        img = _image(out, "RGB")[2]
        assert img.shape == (240, 320, 3)
        assert (img.sum(axis=2) < 700).mean() > 0.03  # something drawn on the white background
    # shaded (Lambert): lit from the camera the visible faces are bright, lit from behind dark
    cam = R._view_dir(25.0, -60.0)
    grey = []
    for name, light in (("front", cam), ("back", -cam)):
        R.render(tmp_path / f"{name}.png", mesh=mesh, style="shaded", size=(200, 200), light=light)
        img = _image(tmp_path / f"{name}.png", "L")[2]
        grey.append(img[img < 250].mean())
    assert grey[0] > grey[1] + 60
    # spheres, depth-sorted: the outer layer (type 2, tab:blue) hides the inner one (type 1, tab:orange)
    sp = _image(tmp_path / "spheres.png", "RGB")[2]
    blue = (sp[..., 2] > sp[..., 0] + 40).mean()
    orange = (sp[..., 0] > sp[..., 2] + 40).mean()
    assert blue > 0.05 and blue > 5 * orange


def test_figure5_and_frames_gif(ball, tmp_path):
    out = R.figure5(tmp_path / "fig5.png", ball, dilated_mesh(ball), size=(900, 300))
    assert _image(out)[0] == (900, 300)
    for k in range(3):
        write_data(ParticleModel(ball.positions + [2.0 * k, 0, 0], 1.0, ball.types, 1.0), tmp_path / f"f{k}.data", Scales())
    assert main(["render", str(tmp_path / "f0.data"), "--style", "shaded", "--size", "200", "200",
                 "--out", str(tmp_path / "one.png")]) == 0
    assert _image(tmp_path / "one.png")[0] == (200, 200)
    from ljworkflow.trajectory import Trajectory

    class Seq:  # three data files as one trajectory
        def __init__(self):
            self.t = [Trajectory(tmp_path / f"f{k}.data")[0] for k in range(3)]

        def __len__(self):
            return 3

        def __getitem__(self, k):
            return self.t[k]

    paths = R.render_frames(Seq(), tmp_path / "frames", style="spheres", gif=tmp_path / "a.gif", size=(160, 160))
    assert len(paths) == 3
    assert _image(tmp_path / "a.gif")[1] == 3
    # same camera and bounds: the ball moves right between frames
    cols = [np.nonzero((_image(p, "L")[2] < 200).any(axis=0))[0].mean() for p in paths]
    assert cols[0] < cols[1] < cols[2]


def test_bad_options(ball, tmp_path):
    with pytest.raises(InvalidInput, match="style"):
        R.render(tmp_path / "x.png", model=ball, style="wire")
    with pytest.raises(InvalidInput, match="mesh"):
        R.render(tmp_path / "x.png", model=ball, style="shaded")
    with pytest.raises(InvalidInput, match="size"):
        R.render(tmp_path / "x.png", model=ball, style="spheres", size=(4, 4))


PNG_MAGIC, GIF_MAGIC = b"\x89PNG\r\n\x1a\n", b"GIF8"


def _frames(model, n=2):
    from types import SimpleNamespace

    return [SimpleNamespace(model=ParticleModel(model.positions + [2.0 * k, 0, 0], 1.0, model.types, 1.0))
            for k in range(n)]


def _leftovers(d):
    return sorted(p.name for p in d.iterdir() if p.name.startswith(".") or p.name.endswith(".tmp"))


def test_images_written_whole(ball, tmp_path):
    """The normal path still writes valid images of the asked size (PNG and GIF)."""
    out = R.render(tmp_path / "a.png", model=ball, style="spheres", size=(200, 120))
    assert out == tmp_path / "a.png" and out.read_bytes()[:8] == PNG_MAGIC
    assert _image(out)[0] == (200, 120)
    out = R.figure5(str(tmp_path / "f5.png"), ball, dilated_mesh(ball), size=(300, 100))
    assert out == tmp_path / "f5.png" and out.read_bytes()[:8] == PNG_MAGIC
    assert _image(out)[0] == (300, 100)
    R.render_frames(_frames(ball), tmp_path / "fr", style="spheres", gif=tmp_path / "d.gif", size=(64, 48))
    assert (tmp_path / "d.gif").read_bytes()[:4] == GIF_MAGIC and _image(tmp_path / "d.gif")[:2] == ((64, 48), 2)
    assert _leftovers(tmp_path) == [] and _leftovers(tmp_path / "fr") == []


def test_failed_image_write_keeps_old_file(ball, tmp_path, monkeypatch):
    """An encoder that dies after writing part of the file (as a killed run would) leaves the old
    figure5.png / drop.gif untouched and no temp file; so does a failure in the final write."""
    import os

    from PIL import GifImagePlugin, PngImagePlugin  # noqa: F401 - register the writers before they are replaced

    def half(fp, magic):
        f = open(fp, "wb") if isinstance(fp, (str, os.PathLike)) else fp
        f.write(magic + b" half an image")
        if f is not fp:
            f.close()
        raise OSError("encoder died midway")

    png, gif = tmp_path / "figure5.png", tmp_path / "drop.gif"
    png.write_bytes(b"old png")
    gif.write_bytes(b"old gif")
    with monkeypatch.context() as m:
        # the images are encoded by PIL (the meshes' matplotlib canvas too, into memory)
        m.setitem(Image.SAVE, "PNG", lambda im, fp, filename: half(fp, PNG_MAGIC))
        for call in (lambda: R.render(png, model=ball, style="spheres", size=(64, 64)),
                     lambda: R.figure5(png, ball, dilated_mesh(ball), size=(192, 64))):
            with pytest.raises(OSError, match="midway"):
                call()
            assert png.read_bytes() == b"old png"
        fresh = tmp_path / "new.png"
        with pytest.raises(OSError, match="midway"):
            R.render(fresh, model=ball, style="spheres", size=(64, 64))
        assert not fresh.exists()
    with monkeypatch.context() as m:
        m.setitem(Image.SAVE_ALL, "GIF", lambda im, fp, filename: half(fp, GIF_MAGIC))
        with pytest.raises(OSError, match="midway"):
            R.render_frames(_frames(ball), tmp_path / "fr", style="spheres", gif=gif, size=(64, 64))
        assert gif.read_bytes() == b"old gif"
    with monkeypatch.context() as m:  # encoded fine, the write itself fails before the rename
        m.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError("disk full")))
        with pytest.raises(OSError, match="disk full"):
            R.render(png, model=ball, style="spheres", size=(64, 64))
        assert png.read_bytes() == b"old png"
    assert _leftovers(tmp_path) == [] and _leftovers(tmp_path / "fr") == []


def test_spheres_fill_the_frame_lit_antialiased_with_a_true_scale_bar(ball, tmp_path):
    from ljworkflow import raster

    n = 400
    R.render(tmp_path / "s.png", model=ball, style="spheres", size=(n, n))
    img = _image(tmp_path / "s.png", "RGB")[2]
    assert img.shape == (n, n, 3)
    h = n - raster.bar_band(n)
    body = img[:h]  # the object's frame, above the scale bar's band
    fg = body.min(axis=2) < 235
    ys, xs = np.nonzero(fg)
    # the object fills the frame: raster.FILL (0.9) of its larger side
    assert max(np.ptp(xs) / n, np.ptp(ys) / h) > 0.85
    # lit from the upper left: the brightest pixels of the object are there
    lum = body.sum(axis=2)
    by, bx = np.nonzero((lum > np.percentile(lum[fg], 99)) & fg)
    assert bx.mean() < xs.mean() and by.mean() < ys.mean()
    # antialiased: the silhouette's edge pixels blend object and background
    edge = fg & ~np.roll(fg, 1, axis=1)
    assert ((lum[edge] > lum[fg].mean()) & (lum[edge] < 3 * 250)).mean() > 0.2
    # the scale bar's length in pixels: its label's length times the frame's pixels per unit
    lo, hi = raster.extent(raster.camera(25.0, -60.0), ball.positions, ball.radii)
    per_unit = raster.FILL * min(n / (hi[0] - lo[0]), h / (hi[1] - lo[1]))
    bar = img[h:].min(axis=2) < 60
    row = bar[bar.sum(axis=1).argmax()].astype(int)
    edges = np.flatnonzero(np.diff(np.r_[0, row, 0]))  # starts and ends of the dark runs: the longest is the bar
    assert abs(np.max(edges[1::2] - edges[::2]) - raster.nice_length(n / per_unit) * per_unit) <= 1.5
