"""Rasterise a :class:`~ramvo.synth.world.World` through a pinhole camera.

Per frame, every visible polygon is clipped to the near plane, projected, and
filled (``cv2.fillConvexPoly``) into a mask the size of its screen bounding
box. Inside that box the inverse depth ``w = 1 / z`` of the polygon's plane is an
exact linear function of the pixel coordinates, so the z-buffer test costs a
few array operations per pixel. A deferred pass then computes, for the winning
polygon of each pixel, the texel coordinates of the ray-plane intersection and
samples the texture atlas with trilinear mip-mapping (two ``cv2.remap`` calls
with bilinear interpolation), so textures neither alias nor shimmer. Shading
adds a per-polygon sun factor, distance haze, exposure, vignetting, a slight
lens blur and sensor noise.

Noise and blur are given for KITTI's pixels. A camera with coarser pixels (shorter focal
lengths in pixels, such as ``KITTI_CAMERA.resized(300, 90)``) renders frames that look, in
their statistics, like KITTI-size frames area-averaged down to its size (``cv2.INTER_AREA``):
see :func:`pixel_scale`.

Pixel ``(x, y)`` (integer, centre of the pixel) sees the ray
``((x - cx) / fx, (y - cy) / fy, 1)`` in the camera frame (``x`` right,
``y`` down, ``z`` forward): exactly KITTI's pinhole model.
"""

from __future__ import annotations

import copy

import logging
import math

import cv2
import numpy as np

from ..data.camera import KITTI_CAMERA, Camera
from .textures import TILE_WIDTH, Tile
from .world import World

logger = logging.getLogger(__name__)

__all__ = ["Camera", "KITTI_CAMERA", "Renderer", "render", "pixel_scale"]  # the camera lives in ramvo.data.camera

_PAD = 2
_LEVELS = 7
_NEAR = 0.1
_FAR = 220.0
_GROUND_TOL = 2e-4
_GUARD = 16 * 4096  # fixed-point coordinates beyond this are clipped before filling
_LOD_ANISO = 0.5  # 0: area footprint, 1: longest axis (blurrier)
_SKY_DIST = 4000.0
_SKY_HEIGHT = 3000.0
_N_SKY = 4  # sky walls, the first primitives of every frame
_HAZE_DIST = 450.0
_ALPHA_LEVEL = 2  # mip level whose texels of value 0 are the holes of cut-out polygons
_SKY_DEPTH = 1000.0  # surfaces farther than this count as sky: no haze, depth inf


class _Atlas:
    """All tiles and their mip levels packed in one uint8 image (and the same for alpha).

    Level ``k`` of tile ``t`` sits at column ``x0[k]`` and row ``y0[t, k]``, with a
    wrapped border of ``_PAD`` texels so bilinear samples at tile edges wrap.
    """

    def __init__(self, tiles: tuple[Tile, ...]) -> None:
        widths = [TILE_WIDTH >> k for k in range(_LEVELS)]
        self.x0 = np.cumsum([0] + [w + 2 * _PAD for w in widths[:-1]]).astype(np.float32)
        heights = [t.pixels.shape[0] for t in tiles]
        self.heights = np.array(heights, np.float32)
        total_h = sum(h + 2 * _PAD for h in heights)
        total_w = int(self.x0[-1]) + widths[-1] + 2 * _PAD
        self.image = np.zeros((total_h, total_w), np.uint8)
        self.alpha = np.zeros((total_h, total_w), np.uint8)
        self.y0 = np.zeros((len(tiles), _LEVELS), np.float32)
        row = 0
        for t, tile in enumerate(tiles):
            img, alpha = _bleed(tile.pixels)
            for k in range(_LEVELS):
                if k:
                    half = (img.shape[1] // 2, img.shape[0] // 2)  # 2x2 means: exact for a wrapped tile
                    img = cv2.resize(img, half, interpolation=cv2.INTER_AREA)
                    alpha = cv2.resize(alpha, half, interpolation=cv2.INTER_AREA)
                x, y = int(self.x0[k]), row
                for dst, src in ((self.image, img), (self.alpha, alpha)):
                    padded = np.pad(src, _PAD, mode="wrap")
                    dst[y : y + padded.shape[0], x : x + padded.shape[1]] = np.clip(padded + 0.5, 0, 255)
                self.y0[t, k] = y
            row += tile.pixels.shape[0] + 2 * _PAD
        self.inv_heights = (1.0 / self.heights).astype(np.float32)
        # sample coordinates at level k: x0p[k] + u / 2^k with x0p = x0 + pad - 0.5 (texel centres);
        # at level k + 1: 0.5 * (that) + x_next[k], with x_next[k] = x0p[k + 1] - 0.5 * x0p[k]
        x0p = self.x0 + _PAD - 0.5
        y0p = self.y0 + _PAD - 0.5
        self.x0_pad = x0p.astype(np.float32)
        self.y0_pad = y0p.reshape(-1).astype(np.float32)
        self.x_next = (np.append(x0p[1:], x0p[-1]) - 0.5 * x0p).astype(np.float32)
        self.y_next = (np.concatenate([y0p[:, 1:], y0p[:, -1:]], axis=1) - 0.5 * y0p).reshape(-1).astype(np.float32)


def _bleed(pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colour and alpha (0 or 255) of a tile; transparent texels (value 0) take nearby colours.

    So filtering at the edge of a cut-out mixes in leaf colours, not black.
    """
    img = pixels.astype(np.float32)
    opaque = (pixels > 0).astype(np.float32)
    if opaque.all():
        return img, opaque * 255.0
    def wrap_blur(a: np.ndarray, sigma: float) -> np.ndarray:
        pad = int(3 * sigma) + 1
        return cv2.GaussianBlur(np.pad(a, pad, mode="wrap"), (0, 0), sigma)[pad:-pad, pad:-pad]

    filled = img.copy()
    for sigma in (2.0, 6.0, 20.0):
        num = wrap_blur(img * opaque, sigma)
        den = wrap_blur(opaque, sigma)
        hole = (filled == 0) & (den > 1e-3)
        filled[hole] = num[hole] / den[hole]
    filled[filled == 0] = img[opaque > 0].mean()
    return filled, opaque * 255.0


def _clip_box(p: np.ndarray, lo: tuple[float, float], hi: tuple[float, float]) -> np.ndarray:
    """Clip a convex 2D polygon ``[n, 2]`` to the box ``lo <= p <= hi`` (Sutherland-Hodgman)."""
    for axis in (0, 1):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            out = []
            n = len(p)
            for i in range(n):
                a, b = p[i], p[(i + 1) % n]
                da, db = sign * (a[axis] - bound), sign * (b[axis] - bound)
                if da >= 0:
                    out.append(a)
                if (da >= 0) != (db >= 0):
                    out.append(a + da / (da - db) * (b - a))
            if not out:
                return np.zeros((0, 2))
            p = np.array(out)
    return p


def _clip_near(v: np.ndarray) -> np.ndarray:
    """Clip a convex polygon ``[n, 3]`` (camera frame) to ``z >= _NEAR``."""
    out = []
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        ina, inb = a[2] >= _NEAR, b[2] >= _NEAR
        if ina:
            out.append(a)
        if ina != inb:
            t = (_NEAR - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def pixel_scale(camera: Camera) -> tuple[float, float]:
    """How many KITTI pixels one pixel of ``camera`` spans, across and down (at least 1).

    ``KITTI_CAMERA.fx / fx`` and ``KITTI_CAMERA.fy / fy``: about 4.14 and 4.18 for KITTI's
    camera resized to 300x90, 1 for KITTI's camera and for cameras with finer pixels.
    """
    return (max(1.0, KITTI_CAMERA.fx / abs(camera.fx)), max(1.0, KITTI_CAMERA.fy / abs(camera.fy)))


def _kernel_variance(sigma: float) -> float:
    """Variance (pixels squared) of the kernel ``cv2.GaussianBlur`` uses on float32 images for ``sigma``."""
    if sigma <= 0:
        return 0.0
    size = int(round(sigma * 8.0 + 1.0)) | 1  # OpenCV's kernel size for float images
    kernel = cv2.getGaussianKernel(size, sigma, cv2.CV_64F).ravel()
    offsets = np.arange(size, dtype=np.float64) - size // 2
    return float(kernel @ offsets**2)


def _scaled_blur(blur: float, scale: float) -> float:
    """The blur (sigma, pixels) of pixels ``scale`` KITTI pixels wide: a KITTI frame blurred by
    ``blur`` and area-averaged down by ``scale``, in one Gaussian of the same variance.

    The area average of ``scale`` pixels adds the variance ``(scale**2 - 1) / 12`` (KITTI
    pixels squared) to the blur's; the sum is ``scale**2`` times smaller in the coarse pixels.
    """
    if scale <= 1.0:
        return blur
    target = (_kernel_variance(blur) + (scale * scale - 1.0) / 12.0) / (scale * scale)
    lo, hi = 0.0, math.sqrt(target) + 1.0
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _kernel_variance(mid) < target else (lo, mid)
    return 0.5 * (lo + hi)


def _lod_bias(scale: float) -> float:
    """Mip-level offset for pixels ``scale`` KITTI pixels wide (0 at KITTI's size, -0.71 at a quarter).

    A texture sample of mip level ``k`` is about as blurred as a box of variance ``4**k / 4``
    texels squared (the level's 2x2 averages and the bilinear tent). ``scale`` KITTI pixels at
    level ``k`` averaged together are as blurred as ``4**k (1 / 4 + (scale**2 - 1) / 12)``:
    less than level ``k + log2(scale)``, which the footprint of a coarse pixel picks.
    """
    if scale <= 1.0:
        return 0.0
    return 0.5 * math.log2((scale * scale + 2.0) / (3.0 * scale * scale))


class Renderer:
    """Renders ``(image uint8 [H, W], depth float32 [H, W])`` of a world from a pose.

    ``depth`` is the z coordinate (metres along the optical axis) of the surface
    seen at each pixel centre, ``inf`` for the sky. ``noise`` is the standard
    deviation (grey levels) of additive sensor noise, ``noise_seed`` seeds its
    pattern; ``vignetting`` the relative darkening of the image corners;
    ``blur`` the standard deviation (pixels) of a Gaussian lens blur.

    ``noise`` and ``blur`` are those of KITTI's pixels. Through a camera whose pixels each
    span ``sx x sy`` of KITTI's (:func:`pixel_scale`; ``s = sqrt(sx sy)``), frames get the
    noise of ``s x s`` KITTI pixels averaged (``noise / s``), the blur of ``blur`` and of
    that area average (:func:`_scaled_blur`), and textures from a finer mip level than the
    pixel footprint (:func:`_lod_bias`), so that they look like KITTI frames resized down
    with ``cv2.INTER_AREA``. KITTI's camera, and cameras with finer pixels, render with
    ``noise`` and ``blur`` as given.
    """

    def __init__(
        self,
        world: World,
        camera: Camera = KITTI_CAMERA,
        *,
        noise: float = 1.5,
        noise_seed: int = 0,
        vignetting: float = 0.12,
        haze: float = 240.0,
        exposure: float = 1.0,
        blur: float = 0.5,
    ) -> None:
        self.world = world
        self.cam = camera
        self.atlas = _Atlas(world.tiles)
        self.sky_tile = next(i for i, t in enumerate(world.tiles) if t.name == "sky")
        self.terrain_tile = next(i for i, t in enumerate(world.tiles) if t.name == "terrain")
        H, W = camera.height, camera.width
        self.px = np.arange(W, dtype=np.float64)
        self.py = np.arange(H, dtype=np.float64)
        self.dx = ((self.px - camera.cx) / camera.fx).astype(np.float32)[None, :]
        self.dy = ((self.py - camera.cy) / camera.fy).astype(np.float32)[:, None]
        dnorm = np.sqrt(1.0 + self.dx.astype(np.float64) ** 2 + self.dy.astype(np.float64) ** 2)
        self.gamma = 1.5 + 0.5 * _LOD_ANISO
        self.lod_d = (self.gamma * np.log2(dnorm)).astype(np.float32)
        r2 = ((self.px[None, :] - camera.cx) / (W / 2)) ** 2 + ((self.py[:, None] - camera.cy) / (W / 2)) ** 2
        self.vignette = (1.0 - vignetting * r2).astype(np.float32) * exposure
        scale = math.sqrt(math.prod(pixel_scale(camera)))  # KITTI pixels per pixel, each way on average
        self.noise = noise / scale
        self.noise_pool = (
            np.random.default_rng([noise_seed, 0x401]).standard_normal((2 * H, 2 * W)).astype(np.float32) * self.noise
        )
        self.haze = float(haze)
        self.blur = float(_scaled_blur(blur, scale))
        self.lod_bias = _lod_bias(scale)
        # frustum side planes (inward unit normals) for sphere culling
        planes = []
        for sx in (-1.0, 1.0):
            lim = (camera.cx if sx < 0 else W - camera.cx) / camera.fx + 2.0 / camera.fx
            planes.append(np.array([-sx, 0.0, lim]) / math.hypot(1.0, lim))
        for sy in (-1.0, 1.0):
            lim = (camera.cy if sy < 0 else H - camera.cy) / camera.fy + 2.0 / camera.fy
            planes.append(np.array([0.0, -sy, lim]) / math.hypot(1.0, lim))
        self.frustum = np.array(planes)
        self.px32 = self.px.astype(np.float32)
        self.py32 = self.py.astype(np.float32)
        self.level_scale = np.exp2(-np.arange(_LEVELS, dtype=np.float32))
        self._scratch = (
            np.zeros((H, W), np.uint8),
            np.zeros((H, W), np.float32),
            np.zeros((H, W), bool),
            np.zeros((H, W), np.float32),
        )

    def for_thread(self) -> "Renderer":
        """A renderer of the same world sharing its read-only arrays, with scratch buffers of
        its own: one for each thread that renders at the same time."""
        twin = copy.copy(self)
        twin._scratch = tuple(np.zeros_like(a) for a in self._scratch)
        return twin

    # ------------------------------------------------------------ geometry

    def _sky_polys(self, C: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Four camera-centred sky walls (world): ``(verts [4,3], tex_u [4], tex_v [4])``."""
        D, Hs = _SKY_DIST, _SKY_HEIGHT
        dens_u = 2 * TILE_WIDTH / (2 * D)  # two periods per wall: continuous at corners
        dens_v = TILE_WIDTH / Hs
        y_low, y_high = C[1], C[1] - Hs
        out = []
        for ax, sgn in ((0, 1.0), (0, -1.0), (2, 1.0), (2, -1.0)):
            other = 2 - ax
            e = np.zeros(3)
            e[other] = 1.0
            p0 = C.copy()
            p0[ax] += sgn * D
            a = p0 - D * e
            verts = np.array([a, a + 2 * D * e, a + 2 * D * e, a], float)
            verts[:2, 1] = y_low
            verts[2:, 1] = y_high
            tu = np.zeros(4)
            tu[other] = dens_u
            tu[3] = -dens_u * a[other]
            tv = np.array([0.0, -dens_v, 0.0, dens_v * y_low])
            out.append((verts, tu, tv))
        return out

    # ------------------------------------------------------------ rendering

    def _primitives(self, R: np.ndarray, C: np.ndarray) -> dict[str, np.ndarray]:
        """Visible primitives in the camera frame, sky walls first, then the world's order.

        Returns camera-frame corners ``verts [m, 4, 3]`` and, per primitive, the
        coefficients ``(A, B, C)`` of the linear forms ``A x + B y + C`` in pixel
        coordinates of the inverse depth ``w`` and of ``u w`` and ``v w`` (texel
        coordinates times ``w``), plus tile, gain, lod constant and ground flag.
        """
        cam, world = self.cam, self.world
        cc = (world.center - C) @ R
        r = world.radius
        vis = (cc[:, 2] + r > _NEAR) & (cc[:, 2] - r < _FAR)
        vis &= np.all(cc @ self.frustum.T > -r[:, None], axis=1)
        vis &= world.two_sided | (world.normal @ C - world.offset > 0)
        idx = np.flatnonzero(vis)
        sky = self._sky_polys(C)
        n_sky = len(sky)  # == _N_SKY
        verts_w = np.concatenate([np.stack([v for v, _, _ in sky]), world.verts[idx]])
        normal_w = np.concatenate([np.stack([np.cross(v[1] - v[0], v[2] - v[0]) for v, _, _ in sky]), world.normal[idx]])
        normal_w /= np.linalg.norm(normal_w, axis=1, keepdims=True)
        offset_w = np.einsum("ij,ij->i", normal_w, verts_w[:, 0])
        tex_u = np.concatenate([np.stack([u for _, u, _ in sky]), world.tex_u[idx]])
        tex_v = np.concatenate([np.stack([v for _, _, v in sky]), world.tex_v[idx]])
        tile = np.concatenate([np.full(n_sky, self.sky_tile), world.tile[idx]]).astype(np.int32)
        gain = np.concatenate([np.ones(n_sky), world.gain[idx]])
        ground = np.concatenate([np.zeros(n_sky, bool), world.ground[idx]])
        cutout = np.concatenate([np.zeros(n_sky, bool), world.cutout[idx]])

        verts = (verts_w - C) @ R
        n = normal_w @ R
        c = offset_w - normal_w @ C  # plane n . X = c in the camera frame
        with np.errstate(divide="ignore", invalid="ignore"):
            lin_w = np.stack(
                [
                    n[:, 0] / (cam.fx * c),
                    n[:, 1] / (cam.fy * c),
                    (n[:, 2] - n[:, 0] * cam.cx / cam.fx - n[:, 1] * cam.cy / cam.fy) / c,
                ],
                axis=1,
            )
        heights = self.atlas.heights[tile].astype(np.float64)

        def texel_form(tex: np.ndarray, period: np.ndarray | float) -> np.ndarray:
            a = tex[:, :3] @ R
            a0 = np.mod(tex[:, :3] @ C + tex[:, 3], period)  # shift by whole periods: small numbers
            return np.stack(
                [
                    a[:, 0] / cam.fx + a0 * lin_w[:, 0],
                    a[:, 1] / cam.fy + a0 * lin_w[:, 1],
                    a[:, 2] - a[:, 0] * cam.cx / cam.fx - a[:, 1] * cam.cy / cam.fy + a0 * lin_w[:, 2],
                ],
                axis=1,
            )

        rho = np.sqrt(np.linalg.norm(np.cross(tex_u[:, :3], tex_v[:, :3]), axis=1))
        with np.errstate(divide="ignore"):
            lod = np.log2(rho / cam.fx) + self.lod_bias - 0.5 * (1.0 + _LOD_ANISO) * np.log2(np.abs(c))
        return {
            "verts": verts,
            "lin": np.stack([lin_w, texel_form(tex_u, TILE_WIDTH), texel_form(tex_v, heights)], axis=1),
            "tile": tile,
            "gain": gain,
            "lod": lod,
            "ground": ground,
            "cutout": cutout,
        }

    def _rasterize(self, prims: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Z-buffer pass: inverse depth ``w`` float32 ``[H, W]`` and primitive index + 1 (0: none)."""
        cam = self.cam
        H, W = cam.height, cam.width
        wbuf = np.zeros((H, W), np.float32)
        ibuf = np.zeros((H, W), np.int32)
        mask_buf, wv_buf, test_buf, tmp_buf = self._scratch
        V = prims["verts"]
        lin = prims["lin"].astype(np.float32)
        zmin = V[:, :, 2].min(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            xs = cam.fx * V[:, :, 0] / V[:, :, 2] + cam.cx
            ys = cam.fy * V[:, :, 1] / V[:, :, 2] + cam.cy
            bx0 = np.clip(np.floor(xs.min(1)), 0, W)
            bx1 = np.clip(np.ceil(xs.max(1)) + 1, 0, W)
            by0 = np.clip(np.floor(ys.min(1)), 0, H)
            by1 = np.clip(np.ceil(ys.max(1)) + 1, 0, H)
            fixed = np.stack([(xs - bx0[:, None]) * 16.0, (ys - by0[:, None]) * 16.0], axis=2)
        clipped = zmin < _NEAR
        draw = (clipped | ((bx1 > bx0) & (by1 > by0))) & np.all(np.isfinite(lin), axis=(1, 2))
        guard = ~(np.abs(fixed) <= _GUARD).all(axis=(1, 2))
        boxes = np.stack([bx0, bx1, by0, by1], 1).astype(np.int64).tolist()
        clipped_l, guard_l, ground_l = clipped.tolist(), guard.tolist(), prims["ground"].tolist()
        cutout_l = prims["cutout"].tolist()
        fixed_i = np.zeros(fixed.shape, np.int32)
        easy = ~(clipped | guard)
        fixed_i[easy] = np.round(fixed[easy]).astype(np.int32)
        # row and column terms of the inverse depth, for every primitive at once
        w_rows = self.py32[None, :] * lin[:, 0, 1, None] + lin[:, 0, 2, None]  # [m, H]
        w_cols = self.px32[None, :] * lin[:, 0, 0, None]  # [m, W]
        # objects front to back (so hidden ones can be skipped), then the road in world
        # order (its tie rule needs it), then the sky walls
        ground, sky = prims["ground"], np.arange(len(V)) < _N_SKY
        near = np.maximum(zmin, _NEAR)
        objects = np.flatnonzero(draw & ~ground & ~sky)
        order = np.concatenate(
            [objects[np.argsort(near[objects], kind="stable")], np.flatnonzero(draw & ground), np.flatnonzero(draw & sky)]
        )
        w_near = (1.0 / near).astype(np.float32)
        for j in order.tolist():
            if clipped_l[j]:
                v = _clip_near(V[j])
                if len(v) < 3:
                    continue
                xj = cam.fx * v[:, 0] / v[:, 2] + cam.cx
                yj = cam.fy * v[:, 1] / v[:, 2] + cam.cy
                x0, x1 = max(int(math.floor(xj.min())), 0), min(int(math.ceil(xj.max())) + 1, W)
                y0, y1 = max(int(math.floor(yj.min())), 0), min(int(math.ceil(yj.max())) + 1, H)
                if x0 >= x1 or y0 >= y1:
                    continue
                pts = np.stack([(xj - x0) * 16.0, (yj - y0) * 16.0], axis=1)
            else:
                x0, x1, y0, y1 = boxes[j]
                pts = fixed[j] if guard_l[j] else fixed_i[j]
            wb = wbuf[y0:y1, x0:x1]
            if w_near[j] <= wb.min():  # everything in the box is nearer than the polygon's nearest point
                continue
            if clipped_l[j] or guard_l[j]:
                pts = _clip_box(pts, (-16.0, -16.0), (16.0 * (x1 - x0 + 1), 16.0 * (y1 - y0 + 1)))
                if len(pts) < 3:
                    continue
                pts = np.round(pts).astype(np.int32)
            h, w = y1 - y0, x1 - x0
            mask = mask_buf[:h, :w]
            mask[...] = 0
            cv2.fillConvexPoly(mask, pts, 1, cv2.LINE_8, 4)
            wv = wv_buf[:h, :w]
            np.add(w_rows[j, y0:y1, None], w_cols[j, None, x0:x1], out=wv)
            test = test_buf[:h, :w]
            if ground_l[j]:  # coplanar road pieces (crossings): the later one wins
                np.multiply(wb, 1.0 - _GROUND_TOL, out=tmp_buf[:h, :w])
                np.greater(wv, tmp_buf[:h, :w], out=test)
            else:
                np.greater(wv, wb, out=test)
            np.logical_and(test, mask.view(bool), out=test)
            if cutout_l[j]:
                self._alpha_test(test, wv, lin[j], int(prims["tile"][j]), (x0, x1, y0, y1))
            np.copyto(wb, wv, where=test)
            np.copyto(ibuf[y0:y1, x0:x1], j + 1, where=test)
        return wbuf, ibuf

    def _alpha_test(
        self, test: np.ndarray, w: np.ndarray, lin: np.ndarray, tile: int, box: tuple[int, int, int, int]
    ) -> None:
        """Clear ``test`` (in place) where a cut-out texture is transparent (value 0).

        ``lin [3, 3]``: the primitive's linear forms (rows ``w``, ``u w``, ``v w``).
        The holes come from one fixed mip level, so the outline is the same
        from every viewpoint (it does not flicker from frame to frame).
        """
        x0, x1, y0, y1 = box
        k = _ALPHA_LEVEL
        sc = 2.0**-k
        z = 1.0 / np.maximum(w, 1e-7)
        rows, cols = self.py32[y0:y1, None], self.px32[None, x0:x1]
        u = (rows * lin[1, 1] + lin[1, 2] + cols * lin[1, 0]) * z
        v = (rows * lin[2, 1] + lin[2, 2] + cols * lin[2, 0]) * z
        height = float(self.atlas.heights[tile])
        u -= np.floor(u / TILE_WIDTH) * TILE_WIDTH
        v -= np.floor(v / height) * height
        mx = (u * sc + (float(self.atlas.x0[k]) + _PAD - 0.5)).astype(np.float32)
        my = (v * sc + (float(self.atlas.y0[tile, k]) + _PAD - 0.5)).astype(np.float32)
        alpha = cv2.remap(self.atlas.alpha, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        np.logical_and(test, alpha > 127, out=test)

    def _background(self, R: np.ndarray, C: np.ndarray, wbuf: np.ndarray, ibuf: np.ndarray, gid: int) -> np.ndarray:
        """Give undrawn pixels below the horizon to the terrain plane ``CAMERA_HEIGHT`` below the camera.

        Returns the plane's linear forms ``[3, 3]`` (rows ``w``, ``u w``, ``v w``).
        """
        cam = self.cam
        n = np.array([0.0, -1.0, 0.0]) @ R
        c = -self.world.ground_height
        dens = self.world.tiles[self.terrain_tile].density
        aw, bw = n[0] / (cam.fx * c), n[1] / (cam.fy * c)
        cw = (n[2] - n[0] * cam.cx / cam.fx - n[1] * cam.cy / cam.fy) / c
        forms = [[aw, bw, cw]]
        for axis in (0, 2):
            a = dens * R[axis]  # texel coordinate dens * X_world[axis] in the camera frame
            a0 = math.fmod(dens * C[axis], TILE_WIDTH)
            forms.append(
                [a[0] / cam.fx + a0 * aw, a[1] / cam.fy + a0 * bw, a[2] - a[0] * cam.cx / cam.fx - a[1] * cam.cy / cam.fy + a0 * cw]
            )
        f32 = np.float32
        wg = (self.py32 * f32(bw) + f32(cw))[:, None] + self.px32[None, :] * f32(aw)
        bg = (ibuf == 0) & (wg > 0)
        np.copyto(wbuf, wg, where=bg)
        np.copyto(ibuf, gid, where=bg)
        return np.array(forms)

    def _texture(self, wbuf: np.ndarray, ibuf: np.ndarray, lin: np.ndarray, tile: np.ndarray, lodk: np.ndarray) -> np.ndarray:
        """Trilinear mip-mapped texture samples ``float32 [H, W]`` for every pixel.

        ``lin [n, 3, 3]``, ``tile [n]``, ``lodk [n]``: per index of ``ibuf``.
        """
        w = np.maximum(wbuf, np.float32(1e-7))
        z = np.float32(1.0) / w
        coef = lin.reshape(-1, 9).T.astype(np.float32)
        ibuf = ibuf.astype(np.intp)  # np.take converts other index types on every call

        def texel(row: int) -> np.ndarray:
            a, b, c = (np.take(coef[3 * row + i], ibuf) for i in range(3))
            a *= self.px32[None, :]
            b *= self.py32[:, None]
            a += b
            a += c
            a *= z
            return a

        u, v = texel(1), texel(2)
        t = np.take(tile.astype(np.intp), ibuf)
        u -= np.floor(u * np.float32(1.0 / TILE_WIDTH)) * np.float32(TILE_WIDTH)
        height = np.take(self.atlas.heights, t)
        v -= np.floor(v * np.take(self.atlas.inv_heights, t)) * height
        lod = np.take(lodk, ibuf)
        lod += self.lod_d
        lod -= np.float32(self.gamma) * np.log2(w)
        np.clip(lod, 0.0, _LEVELS - 1.0 - 1e-3, out=lod)
        k0 = np.floor(lod)
        frac = lod - k0
        k0i = k0.astype(np.intp)
        # level k0: x = x0[k] + pad + u / 2^k, y = y0[t, k] + pad + v / 2^k (texel centres at -0.5)
        sc = np.take(self.level_scale, k0i)
        row = t * _LEVELS + k0i
        mx = u * sc
        mx += np.take(self.atlas.x0_pad, k0i)
        my = v * sc
        my += np.take(self.atlas.y0_pad, row)
        s0 = cv2.remap(self.atlas.image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        # level k0 + 1 from the same maps: halve the in-tile offset, move to the next level's origin
        mx *= np.float32(0.5)
        mx += np.take(self.atlas.x_next, k0i)
        my *= np.float32(0.5)
        my += np.take(self.atlas.y_next, row)
        s1 = cv2.remap(self.atlas.image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out = s0.astype(np.float32)
        out += (s1.astype(np.float32) - out) * frac
        return out

    def render(
        self, pose: np.ndarray, exposure: float = 1.0, noise_offset: tuple[int, int] = (0, 0)
    ) -> tuple[np.ndarray, np.ndarray]:
        """Render the camera-to-world ``pose [4, 4]``.

        ``exposure`` scales the image brightness (global gain); ``noise_offset``
        picks the noise pattern. Returns ``(image uint8 [H, W], depth float32 [H, W])``.
        """
        H, W = self.cam.height, self.cam.width
        pose = np.asarray(pose, np.float64)
        R, C = pose[:3, :3], pose[:3, 3]
        prims = self._primitives(R, C)
        wbuf, ibuf = self._rasterize(prims)
        gid = len(prims["tile"]) + 1
        ground_forms = self._background(R, C, wbuf, ibuf, gid)
        dens = self.world.tiles[self.terrain_tile].density
        ground_lod = math.log2(dens / self.cam.fx) + self.lod_bias - 0.5 * (1.0 + _LOD_ANISO) * math.log2(self.world.ground_height)
        # per-index tables: 0 = nothing drawn (haze colour), 1..m = primitives, m + 1 = terrain
        lin = np.concatenate([np.zeros((1, 3, 3)), np.nan_to_num(prims["lin"]), ground_forms[None]])
        tile = np.concatenate([[self.sky_tile], prims["tile"], [self.terrain_tile]]).astype(np.int32)
        gain = np.concatenate([[0.0], prims["gain"], [0.95]]).astype(np.float32)
        lodk = np.concatenate([[_LEVELS], prims["lod"], [ground_lod]]).astype(np.float32)
        tex = self._texture(wbuf, ibuf, lin, tile, lodk)

        sky = wbuf < np.float32(1.0 / _SKY_DEPTH)
        fog = wbuf / (wbuf + np.float32(1.0 / _HAZE_DIST))
        fog[sky] = 1.0
        img = tex * np.take(gain, ibuf)
        img -= self.haze
        img *= fog
        img += self.haze
        np.copyto(img, np.float32(self.haze), where=ibuf == 0)
        img *= self.vignette * np.float32(exposure)
        if self.blur > 0:  # lens blur: also softens the staircase of polygon outlines
            img = cv2.GaussianBlur(img, (0, 0), self.blur)
        oy, ox = noise_offset[0] % H, noise_offset[1] % W
        img += self.noise_pool[oy : oy + H, ox : ox + W]
        img += 0.5
        np.clip(img, 0, 255, out=img)
        depth = np.float32(1.0) / np.maximum(wbuf, np.float32(1e-12))
        depth[sky] = np.inf
        return img.astype(np.uint8), depth


def render(world: World, pose: np.ndarray, camera: Camera = KITTI_CAMERA, **kwargs: float) -> tuple[np.ndarray, np.ndarray]:
    """One-off render of ``world`` from camera-to-world ``pose [4, 4]`` (see :class:`Renderer`).

    Building the texture atlas takes a moment; reuse a :class:`Renderer` for many frames.
    """
    exposure = float(kwargs.pop("exposure", 1.0))
    return Renderer(world, camera, **kwargs).render(pose, exposure=exposure)
