"""Lit, antialiased images of particle spheres (a z-buffered ray cast in numpy) and a scale bar.

Orthographic camera of matplotlib's ``elev`` / ``azim`` (degrees), the object framed to fill the
image; each sphere is cast exactly (depth and normal per pixel), lit by a Lambert and a
Blinn-Phong term, darkened with depth, on a 2x2 supersampled grid averaged down (antialiasing).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInput

#: Supersampling per axis.
SUPERSAMPLE = 2
#: Spheres cast per occlusion test.
CHUNK = 500
#: Share of the image the object's projected extent fills.
FILL = 0.9
#: Light direction in camera coordinates (right, up, towards the camera): above and left.
LIGHT = (-0.45, 0.6, 0.66)


def camera(elev: float, azim: float) -> np.ndarray:
    """(3, 3) rows right, up, towards the camera of matplotlib's view ``elev``, ``azim`` (degrees)."""
    e, a = math.radians(elev), math.radians(azim)
    back = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    right = np.array([-math.sin(a), math.cos(a), 0.0])
    return np.array([right, np.cross(back, right), back])


def frame(uv_lo, uv_hi, size) -> tuple[np.ndarray, float]:
    """Centre (2,) and pixels per unit fitting the camera-plane box ``uv_lo``-``uv_hi`` (2,) to ``size``."""
    span = np.maximum(np.asarray(uv_hi) - uv_lo, 1e-300)
    return 0.5 * (np.asarray(uv_hi) + uv_lo), FILL * min(size[0] / span[0], size[1] / span[1])


def extent(basis: np.ndarray, positions=None, radii=None, bounds=None) -> tuple[np.ndarray, np.ndarray]:
    """Camera-plane (right, up) box of spheres, or of a 3D box ``bounds`` = (lo, hi) (its corners)."""
    if bounds is not None:
        lo, hi = bounds
        pts = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        uv = pts @ basis[:2].T
        return uv.min(0), uv.max(0)
    uv = np.asarray(positions) @ basis[:2].T
    r = np.asarray(radii)[:, None]
    return (uv - r).min(0), (uv + r).max(0)


def spheres(positions, radii, colors, size=(800, 800), elev: float = 25.0, azim: float = -60.0, bounds=None):
    """RGB image (h, w, 3) float in [0, 1] of lit spheres on white, and the pixels per unit.

    Parameters
    ----------
    positions : (n, 3) float
    radii : (n,) float
    colors : (n, 3) float
        RGB per sphere in [0, 1].
    size : (2,) int
        Width, height in pixels.
    elev, azim : float
        View, degrees.
    bounds : ((3,), (3,)), optional
        Box to frame (default: the spheres').

    Returns
    -------
    image : (h, w, 3) float
    scale : float
        Pixels per unit of ``positions``.
    """
    x, r, c = np.asarray(positions, float), np.asarray(radii, float), np.asarray(colors, float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r)) and np.all(r > 0)):
        raise InvalidInput("spheres", len(x), "finite positions and radii > 0")
    w, h = int(size[0]), int(size[1])
    basis = camera(elev, azim)
    centre, scale = frame(*extent(basis, x, r, bounds), (w, h))
    S = SUPERSAMPLE
    W, H, k = w * S, h * S, scale * S
    cam = x @ basis.T
    px = (cam[:, 0] - centre[0]) * k + W / 2
    py = H / 2 - (cam[:, 1] - centre[1]) * k
    rp = r * k
    zbuf = np.full(H * W, -np.inf)
    frag_pix, frag_z, frag_i, frag_n = [], [], [], []
    # nearest first, in chunks: a sphere whose centre and four rim points lie behind what the
    # chunks before drew is hidden and never cast (a solid's interior costs no fragments)
    order = np.argsort(-cam[:, 2])
    probe = np.array([[0, 0], [0.7, 0], [-0.7, 0], [0, 0.7], [0, -0.7]])
    for chunk in np.array_split(order, max(1, len(order) // CHUNK)):
        qx = np.clip((px[chunk, None] + probe[:, 0] * rp[chunk, None]).astype(int), 0, W - 1)
        qy = np.clip((py[chunk, None] + probe[:, 1] * rp[chunk, None]).astype(int), 0, H - 1)
        hidden = np.all(zbuf[qy * W + qx] > (cam[chunk, 2] + r[chunk])[:, None], axis=1)
        chunk = chunk[~hidden]
        stencil = np.ceil(rp[chunk]).astype(int)
        # spheres of one pixel radius share one stencil: one vectorised pass per radius
        for R in np.unique(stencil):
            sel = chunk[stencil == R]
            oy, ox = np.mgrid[-R:R + 1, -R:R + 1]
            ox, oy = ox.ravel(), oy.ravel()
            X = np.floor(px[sel])[:, None] + ox + 0.5
            Y = np.floor(py[sel])[:, None] + oy + 0.5
            dx, dy = (X - px[sel, None]) / rp[sel, None], (Y - py[sel, None]) / rp[sel, None]
            q = 1.0 - dx**2 - dy**2
            ok = (q > 0) & (X >= 0) & (X < W) & (Y >= 0) & (Y < H)
            nz = np.sqrt(np.where(ok, q, 0.0))
            ii = np.broadcast_to(sel[:, None], ok.shape)[ok]
            pix = Y[ok].astype(int) * W + X[ok].astype(int)
            z = cam[ii, 2] + nz[ok] * r[ii]
            keep = z > zbuf[pix]  # behind what is drawn already: gone
            np.maximum.at(zbuf, pix[keep], z[keep])
            frag_pix.append(pix[keep])
            frag_z.append(z[keep])
            frag_i.append(ii[keep])
            frag_n.append(np.stack([dx[ok][keep], -dy[ok][keep], nz[ok][keep]], axis=1))
    img = np.ones((H * W, 3))
    if frag_pix:
        pix, z, ii, n = (np.concatenate(a) for a in (frag_pix, frag_z, frag_i, frag_n))
        front = z >= zbuf[pix]
        pix, ii, n = pix[front], ii[front], n[front]
        L = np.asarray(LIGHT) / np.linalg.norm(LIGHT)
        half = (L + [0, 0, 1]) / np.linalg.norm(L + [0, 0, 1])
        diffuse = np.clip(n @ L, 0, 1)[:, None]
        spec = np.clip(n @ half, 0, 1)[:, None] ** 40
        # depth cue: farther spheres darker, so a bore or a pocket reads as one
        zc = cam[:, 2]
        near = ((zc[ii] - zc.min()) / max(float(np.ptp(zc)), 1e-300))[:, None]
        img[pix] = np.clip(c[ii] * (0.3 + 0.7 * diffuse) * (0.45 + 0.55 * near) + 0.35 * spec, 0, 1)
    img = img.reshape(h, S, w, S, 3).mean(axis=(1, 3))
    return img, scale


def nice_length(span: float) -> float:
    """A round length (1, 2 or 5 x 10^k) near a fifth of ``span``."""
    target = span / 5
    p = 10 ** math.floor(math.log10(target))
    return min((m * p for m in (1, 2, 5, 10)), key=lambda v: abs(math.log(v / target)))


def length_label(metres: float) -> str:
    """``metres`` as text in m, mm or um."""
    for unit, f in (("m", 1.0), ("mm", 1e-3), ("um", 1e-6)):
        if metres >= 0.999 * f:
            return f"{metres / f:.3g} {unit}"
    return f"{metres:.3g} m"


def bar_band(height: int) -> int:
    """Pixels of the band under an image of total ``height`` that holds its scale bar."""
    return max(14, height // 12)


def scale_bar(image, pixels_per_metre: float, band: int):
    """A PIL image of ``image`` ((h, w, 3) float in [0, 1], or a PIL image) over a white band
    ``band`` pixels high (:func:`bar_band`) holding a scale bar: the object is never under it."""
    from PIL import Image, ImageDraw, ImageFont

    im = image if isinstance(image, Image.Image) else Image.fromarray((np.clip(image, 0, 1) * 255).astype(np.uint8))
    w, h0 = im.size
    out = Image.new("RGB", (w, h0 + band), "white")
    out.paste(im.convert("RGB"), (0, 0))
    length = nice_length(w / pixels_per_metre)
    n = int(round(length * pixels_per_metre))
    d = ImageDraw.Draw(out)
    font = ImageFont.load_default(size=max(9, band * 2 // 3))
    x0, t = max(8, w // 30), max(2, band // 8)
    y0 = h0 + band - t - 2
    d.rectangle([x0, y0, x0 + n - 1, y0 + t - 1], fill=(20, 20, 20))
    d.text((x0 + n + 6, y0 + t), length_label(length), fill=(20, 20, 20), anchor="ls", font=font)
    return out
