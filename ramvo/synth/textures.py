"""Procedural, seamlessly tiling textures for the synthetic street world.

Every texture is a grayscale tile, ``float32 [H, 512]`` with values in
``[0, 255]``, that repeats without a seam in both directions (noise is made by
filtering white noise in the Fourier domain, so it is periodic; patterns have
periods that divide the tile). A tile is described by :class:`Tile`: its pixels
and its texel density (texels per metre) used by the scene to map metres to
texels.

The set depends only on the seed. Building them takes well under a second.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import cv2
import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["Tile", "TILE_WIDTH", "make_textures", "ROAD_HALF_WIDTH", "ROAD_LAYOUT"]

TILE_WIDTH = 512

#: Half-width (m) of the textured road strip centred on the driven path.
ROAD_HALF_WIDTH = 8.0

#: Lateral layout of the road strip, metres right of the driven path (negative: left).
ROAD_LAYOUT = {
    "left_sidewalk": (-8.0, -5.45),
    "left_curb": (-5.45, -5.25),
    "left_edge_line": (-5.15, -5.0),
    "centre_line": (-1.83, -1.70),
    "right_edge_line": (1.75, 1.9),
    "parking_lane": (1.9, 3.95),
    "right_curb": (3.95, 4.15),
    "right_sidewalk": (4.15, 8.0),
}


@dataclass(frozen=True)
class Tile:
    """One texture: ``pixels`` float32 ``[H, 512]`` in [0, 255], ``density`` texels/m."""

    name: str
    pixels: np.ndarray
    density: float


# ------------------------------------------------------------------ helpers


def _fbm(rng: np.random.Generator, shape: tuple[int, int], bands: list[tuple[float, float]]) -> np.ndarray:
    """Periodic band-limited noise ``[H, W]``: sum of ``amp * N_sigma`` (unit std each).

    ``N_sigma`` is white noise low-passed by a Gaussian of ``sigma`` texels.
    """
    h, w = shape
    spec = np.fft.rfft2(rng.standard_normal(shape, dtype=np.float32))
    fy2, fx2 = np.fft.fftfreq(h) ** 2, np.fft.rfftfreq(w) ** 2
    out = np.zeros(shape, np.float32)
    for sigma, amp in bands:
        k = -2.0 * (np.pi * sigma) ** 2  # the Gaussian filter is separable
        gain = (np.exp(k * fy2)[:, None] * np.exp(k * fx2)[None, :]).astype(np.float32)
        band = np.fft.irfft2(spec * gain, s=shape)
        out += (amp / (band.std() + 1e-12)) * band
    return out


def _cover(x: np.ndarray, lo: float, hi: float, density: float) -> np.ndarray:
    """Antialiased coverage in [0, 1] of the interval ``[lo, hi]`` (metres) over ``x``."""
    a = np.clip((x - lo) * density + 0.5, 0.0, 1.0)
    b = np.clip((hi - x) * density + 0.5, 0.0, 1.0)
    return np.minimum(a, b)


def _paint(img: np.ndarray, cover: np.ndarray, value: np.ndarray | float) -> np.ndarray:
    return img * (1.0 - cover) + value * cover


def _cells(rng: np.random.Generator, i: np.ndarray, j: np.ndarray, n: int = 4096) -> np.ndarray:
    """A reproducible random value in [-1, 1] per integer cell ``(i, j)``."""
    table = rng.uniform(-1.0, 1.0, n)
    return table[(i * 7919 + j * 104729) % n]


def _grid(h: int, w: int, density: float) -> tuple[np.ndarray, np.ndarray]:
    """Texel-centre coordinates in metres: ``y [H, 1]`` (rows), ``x [1, W]`` (columns)."""
    y = ((np.arange(h) + 0.5) / density)[:, None]
    x = ((np.arange(w) + 0.5) / density)[None, :]
    return y, x


def _rect(img: np.ndarray, x0: float, y0: float, x1: float, y1: float, value: float, density: float) -> None:
    """Fill a rectangle given in metres (in place, texel-aligned)."""
    r0, r1 = int(round(y0 * density)), int(round(y1 * density))
    c0, c1 = int(round(x0 * density)), int(round(x1 * density))
    img[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)] = value


# ------------------------------------------------------------------ ground


def _road(rng: np.random.Generator) -> Tile:
    """Road strip: 16 m across (columns) x 64 m along (rows), 32 texels/m."""
    d = TILE_WIDTH / (2 * ROAD_HALF_WIDTH)
    h = 2048
    s, x = _grid(h, TILE_WIDTH, d)
    lat = x - ROAD_HALF_WIDTH
    L = ROAD_LAYOUT
    img = 92.0 + _fbm(rng, (h, TILE_WIDTH), [(0.6, 14.0), (1.5, 8.0), (6.0, 5.0), (40.0, 8.0), (150.0, 6.0)])
    # repaired patches of darker / lighter asphalt with sharp borders
    patch = _fbm(rng, (h, TILE_WIDTH), [(25.0, 1.0)])
    img += np.where(patch > 1.3, -14.0, 0.0) + np.where(patch < -1.5, 10.0, 0.0)
    # tar-sealed cracks
    canvas = np.zeros((h, TILE_WIDTH), np.uint8)
    for _ in range(70):
        p = np.array([rng.uniform(60, 380), rng.uniform(20, h - 20)])
        pts = [p.copy()]
        heading = rng.uniform(0, 2 * np.pi)
        for _ in range(int(rng.integers(4, 14))):
            heading += rng.normal(0, 0.7)
            p = p + 12.0 * np.array([np.cos(heading), np.sin(heading)])
            pts.append(p.copy())
        cv2.polylines(canvas, [np.array(pts, np.int32)], False, 255, int(rng.integers(1, 3)), cv2.LINE_AA)
    img = _paint(img, canvas / 255.0 * 0.85, 38.0)
    # sidewalks: offset pavers 0.32 m x 0.16 m with joints
    row = np.floor(s / 0.16).astype(np.int64)
    offs = (row % 2) * 0.16
    col = np.floor((lat + 20.0 + offs) / 0.32).astype(np.int64)
    paver = 138.0 + 16.0 * _cells(rng, row, col) + _fbm(rng, (h, TILE_WIDTH), [(0.7, 7.0), (3.0, 4.0)])
    joint = np.maximum(
        _cover(np.mod(s, 0.16), -0.02, 0.015, d), _cover(np.mod(lat + 20.0 + offs, 0.32), -0.02, 0.015, d)
    )
    paver = _paint(paver, joint * 0.8, 80.0)
    for side in ("left_sidewalk", "right_sidewalk"):
        img = _paint(img, _cover(lat, *L[side], d), paver)
    # curbs with joints every metre and a dark gutter on the road side
    curb = 160.0 + _fbm(rng, (h, TILE_WIDTH), [(0.8, 8.0)]) - 70.0 * _cover(np.mod(s, 1.0), 0.0, 0.03, d)
    for side in ("left_curb", "right_curb"):
        img = _paint(img, _cover(lat, *L[side], d), curb)
    img = _paint(img, _cover(lat, -5.25, -5.17, d), 50.0)
    img = _paint(img, _cover(lat, 3.87, 3.95, d), 50.0)
    # lane markings, worn
    wear = np.clip(0.85 + 0.25 * _fbm(rng, (h, TILE_WIDTH), [(1.0, 1.0), (8.0, 1.0)]), 0.0, 1.0)
    dash = _cover(np.mod(s, 8.0), 0.0, 3.0, d)
    for name, cov in (
        ("centre_line", dash),
        ("right_edge_line", 1.0),
        ("left_edge_line", 1.0),
    ):
        img = _paint(img, _cover(lat, *L[name], d) * cov * wear, 205.0)
    # parking bays: short transverse ticks every 6 m
    tick = _cover(np.mod(s, 6.0), 0.0, 0.12, d) * _cover(lat, 1.9, 3.95, d)
    img = _paint(img, tick * wear, 190.0)
    # manhole covers
    yy, xx = np.mgrid[0:h, 0:TILE_WIDTH]
    for _ in range(4):
        cy, cx = rng.uniform(50, h - 50), rng.uniform(160, 330)
        r = np.hypot(yy - cy, xx - cx)
        img = _paint(img, np.clip(11.0 - r, 0, 1), 70.0 + 12.0 * np.cos(r * 1.6))
        img = _paint(img, np.clip(r - 10.0, 0, 1) * np.clip(12.5 - r, 0, 1), 35.0)
    # cast shadows of trees and buildings: large soft-edged dark regions
    low = _fbm(rng, (h, TILE_WIDTH), [(45.0, 1.0), (12.0, 0.25)])
    shadow = np.clip((low - 0.55) * 3.0, 0.0, 1.0)
    img *= 1.0 - 0.68 * shadow
    return Tile("road", img.astype(np.float32), d)


def _terrain(rng: np.random.Generator) -> Tile:
    """Grass and dirt for the ground beyond the road, 32 texels/m."""
    d = 32.0
    n = TILE_WIDTH
    img = 95.0 + _fbm(rng, (n, n), [(0.6, 14.0), (2.0, 10.0), (10.0, 12.0), (60.0, 14.0)])
    dirt = _fbm(rng, (n, n), [(30.0, 1.0)])
    img = _paint(img, np.clip((dirt - 0.8) * 2.0, 0.0, 1.0), 130.0 + _fbm(rng, (n, n), [(1.0, 8.0)]))
    return Tile("terrain", img.astype(np.float32), d)


# ------------------------------------------------------------------ facades


def _windows(
    rng: np.random.Generator,
    img: np.ndarray,
    d: float,
    frame: float,
    glass: float,
    width: float = 1.2,
    height: float = 1.5,
    first_floor: int = 1,
) -> None:
    """Paint a 3 m x 3 m grid of framed windows with sills (in place)."""
    h, w = img.shape
    for fl in range(first_floor, int(h / d / 3.0)):
        for bay in range(int(w / d / 3.0)):
            x0 = bay * 3.0 + 1.5 - width / 2
            y0 = fl * 3.0 + 0.8
            g = glass + rng.uniform(-20, 25)
            _rect(img, x0 - 0.08, y0 - 0.12, x0 + width + 0.08, y0 + height + 0.08, frame, d)
            _rect(img, x0 - 0.15, y0 - 0.16, x0 + width + 0.15, y0 - 0.08, frame + 15.0, d)  # sill
            _rect(img, x0, y0, x0 + width, y0 + height, g, d)
            if rng.random() < 0.35:  # half-closed blind
                _rect(img, x0, y0 + height * rng.uniform(0.4, 0.9), x0 + width, y0 + height, g + 70.0, d)
            _rect(img, x0 + width / 2 - 0.04, y0, x0 + width / 2 + 0.04, y0 + height, frame, d)
            _rect(img, x0, y0 + height * 0.62, x0 + width, y0 + height * 0.62 + 0.07, frame, d)
            _rect(img, x0, y0 + height - 0.12, x0 + width, y0 + height, g - 18.0, d)  # lintel shade


def _ground_floor(rng: np.random.Generator, img: np.ndarray, d: float, frame: float) -> None:
    """Shop windows and doors on the first 3 m (in place)."""
    w = img.shape[1]
    for bay in range(int(w / d / 3.0)):
        x = bay * 3.0
        kind = rng.integers(0, 3)
        if kind == 0:  # door
            _rect(img, x + 0.9, 0.0, x + 2.1, 2.3, frame, d)
            _rect(img, x + 1.0, 0.0, x + 2.0, 2.2, rng.uniform(40, 90), d)
        else:  # shop window
            _rect(img, x + 0.25, 0.35, x + 2.75, 2.6, frame, d)
            _rect(img, x + 0.35, 0.45, x + 2.65, 2.5, rng.uniform(30, 80), d)
            _rect(img, x + 0.35, 2.1, x + 2.65, 2.25, rng.uniform(150, 230), d)  # sign band
    _rect(img, 0.0, 2.75, w / d, 2.95, frame - 30.0, d)  # cornice


def _facade(rng: np.random.Generator, variant: int) -> Tile:
    """Building facade, 12 m wide x 24 m tall (rows go up from the ground)."""
    d = TILE_WIDTH / 12.0
    h = 1024
    y, x = _grid(h, TILE_WIDTH, d)
    if variant == 0:  # light plaster
        img = 212.0 + _fbm(rng, (h, TILE_WIDTH), [(0.7, 6.0), (4.0, 4.0), (50.0, 8.0)])
        _windows(rng, img, d, frame=245.0, glass=35.0)
        _ground_floor(rng, img, d, frame=175.0)
    elif variant == 1:  # brick
        row = np.floor(y / 0.09).astype(np.int64)
        offs = (row % 2) * 0.125
        col = np.floor((x + offs) / 0.25).astype(np.int64)
        img = 118.0 + 18.0 * _cells(rng, row, col) + _fbm(rng, (h, TILE_WIDTH), [(0.6, 6.0), (20.0, 6.0)])
        mortar = np.maximum(
            _cover(np.mod(y, 0.09), -0.01, 0.012, d), _cover(np.mod(x + offs, 0.25), -0.01, 0.012, d)
        )
        img = _paint(img, mortar, 175.0)
        _windows(rng, img, d, frame=215.0, glass=45.0)
        _ground_floor(rng, img, d, frame=205.0)
    elif variant == 2:  # glass and steel office
        panel = _cells(rng, np.floor(y / 1.5).astype(np.int64), np.floor(x / 1.5).astype(np.int64))
        img = 85.0 + 35.0 * panel + 25.0 * np.sin(y / 24.0 * 2 * np.pi) + _fbm(rng, (h, TILE_WIDTH), [(3.0, 8.0)])
        mull = np.maximum(_cover(np.mod(x, 1.5), -0.04, 0.04, d), _cover(np.mod(y, 1.5), -0.04, 0.04, d))
        img = _paint(img, mull, 185.0)
        spandrel = _cover(np.mod(y, 3.0), 0.0, 0.55, d)
        img = _paint(img, spandrel, 150.0 + _fbm(rng, (h, TILE_WIDTH), [(1.0, 6.0)]))
    else:  # painted concrete: low texture, few windows, stains
        img = 178.0 + _fbm(rng, (h, TILE_WIDTH), [(1.0, 3.0), (30.0, 10.0), (120.0, 10.0)])
        img = _paint(img, _cover(np.mod(y, 3.0), 0.0, 0.02, d), 130.0)
        stains = np.clip(_fbm(rng, (h, TILE_WIDTH), [(8.0, 1.0)]) - 1.2, 0.0, 1.0)
        img -= 22.0 * stains
        sub = img[int(3 * d) :].copy()
        _windows(rng, sub, d, frame=200.0, glass=60.0, width=2.0, height=1.2, first_floor=0)
        keep = np.repeat(rng.random(8) < 0.5, int(3 * d))[: sub.shape[0]]
        img[int(3 * d) :][keep] = sub[keep]
        # corrugated garage doors on the ground floor
        door = _cover(x, 0.4, 5.4, d) * _cover(y, 0.0, 2.6, d)
        img = _paint(img, door, 140.0 + 25.0 * np.sin(y * 2 * np.pi / 0.12))
    return Tile(f"facade{variant}", img.astype(np.float32), d)


def _far_facade(rng: np.random.Generator) -> Tile:
    """Distant tall buildings: 40 m x 40 m, small windows."""
    d = TILE_WIDTH / 40.0
    y, x = _grid(TILE_WIDTH, TILE_WIDTH, d)
    img = 165.0 + _fbm(rng, (TILE_WIDTH, TILE_WIDTH), [(1.0, 5.0), (40.0, 10.0)])
    win = _cover(np.mod(x, 2.5), 0.6, 1.9, d) * _cover(np.mod(y, 3.2), 1.0, 2.4, d)
    img = _paint(img, win, 70.0 + 25.0 * _cells(rng, np.floor(y / 3.2).astype(np.int64), np.floor(x / 2.5).astype(np.int64)))
    return Tile("far_facade", img.astype(np.float32), d)


# ------------------------------------------------------------------ objects


def _car(rng: np.random.Generator) -> Tile:
    """Car atlas, four 128-row bands mapped exactly onto box faces.

    Rows 0-127: body side (4.4 m x 1.0 m, wheels); 128-255: body front/back
    (1.8 m x 1.0 m, lights, plate); 256-383: cabin side (glass, pillars);
    384-511: cabin front/back (wind screen). Row index grows upwards.
    """
    n = TILE_WIDTH
    img = 140.0 + _fbm(rng, (n, n), [(1.0, 3.0), (20.0, 5.0)])
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64)
    band_x = xx / n  # 0..1 across the face
    # body side
    side = (yy < 128)
    body_y = yy / 128.0  # 0..1 up the body
    img[side & (body_y < 0.28)] = 60.0  # sill / bumper shadow
    for cx in (0.2, 0.8):
        r = np.hypot((band_x - cx) * 4.4, (body_y - 0.33) * 1.0)
        cov = side & (r < 0.34)
        img[cov] = 28.0 + 60.0 * (r[cov] < 0.16)
        img[side & (np.abs(r - 0.38) < 0.03)] = 40.0  # wheel arch
    img[side & (np.abs(band_x - 0.47) < 0.004) & (body_y > 0.3)] = 70.0  # door seam
    img[side & (np.abs(body_y - 0.7) < 0.05) & (np.abs(band_x - 0.5) < 0.4)] = 165.0  # trim
    # body front / back
    fb = (yy >= 128) & (yy < 256)
    fy = (yy - 128) / 128.0
    img[fb & (fy < 0.3)] = 55.0  # bumper
    img[fb & (np.abs(fy - 0.62) < 0.1) & ((band_x < 0.2) | (band_x > 0.8))] = 235.0  # lights
    img[fb & (np.abs(fy - 0.42) < 0.07) & (np.abs(band_x - 0.5) < 0.15)] = 225.0  # plate
    txt = fb & (np.abs(fy - 0.42) < 0.03) & (np.abs(band_x - 0.5) < 0.12) & (np.mod(xx, 9) < 5)
    img[txt] = 30.0
    # cabin side: glass with pillars
    cs = (yy >= 256) & (yy < 384)
    cy = (yy - 256) / 128.0
    glass = cs & (cy < 0.85) & (np.abs(band_x - 0.5) < 0.46) & (np.abs(band_x - 0.5) > 0.02)
    img[glass] = 45.0 + 35.0 * cy[glass]
    # cabin front/back: wind screen
    cf = yy >= 384
    cfy = (yy - 384) / 128.0
    scr = cf & (cfy < 0.85) & (np.abs(band_x - 0.5) < 0.42 - 0.08 * cfy)
    img[scr] = 50.0 + 40.0 * cfy[scr]
    return Tile("car", img.astype(np.float32), float(n) / 4.4)


def _foliage(rng: np.random.Generator) -> Tile:
    """Leaves: dark gaps and bright blobs at several scales, 128 texels/m."""
    n = TILE_WIDTH
    leaves = _fbm(rng, (n, n), [(1.2, 1.0), (3.0, 0.8), (9.0, 0.6)])
    light = _fbm(rng, (n, n), [(40.0, 1.0)])
    img = 18.0 + np.clip(leaves * 1.8 + 0.2, 0.0, 1.0) * (120.0 + 60.0 * light)
    return Tile("foliage", img.astype(np.float32), 128.0)


def _tree(rng: np.random.Generator) -> Tile:
    """A tree crown with holes, for cut-out quads: value 0 is transparent. Rows go up.

    Leaf clusters at several scales inside a lumpy outline, gaps that open
    towards the edge, and a dark trunk with branches seen through the gaps.
    """
    n = TILE_WIDTH
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64)
    inside = np.full((n, n), -1.0)
    for _ in range(14):
        cx, cy = rng.uniform(130, 382), rng.uniform(150, 380)
        r = rng.uniform(60, 130)
        inside = np.maximum(inside, 1.0 - np.hypot(xx - cx, yy - cy) / r)
    leaves = _fbm(rng, (n, n), [(1.0, 1.0), (2.5, 0.9), (7.0, 0.7), (20.0, 0.5)])
    leaves /= leaves.std()
    light = _fbm(rng, (n, n), [(30.0, 1.0)])
    solid = 0.9 * leaves + 3.5 * inside - 0.45
    value = np.clip(65.0 + 55.0 * leaves + 40.0 * light + 50.0 * (yy / n - 0.5), 10.0, 240.0)
    img = np.where(solid > 0.0, value, 0.0)
    wood = np.zeros((n, n), np.uint8)
    cv2.line(wood, (256, 0), (256, 200), 255, 14)
    for _ in range(9):
        y0 = rng.uniform(120, 260)
        ang = rng.uniform(0.3, 1.3) * rng.choice([-1.0, 1.0])
        length = rng.uniform(80, 190)
        end = (int(256 + length * np.sin(ang)), int(y0 + length * np.cos(ang)))
        cv2.line(wood, (256, int(y0)), end, 255, int(rng.integers(3, 8)), cv2.LINE_AA)
    img = np.where((wood > 128) & (img == 0), 32.0, img)
    return Tile("tree", img.astype(np.float32), n / 5.0)


def _metal(rng: np.random.Generator) -> Tile:
    """Poles: vertical streaks with clamps every metre, 128 texels/m."""
    n = TILE_WIDTH
    y, _ = _grid(n, n, 128.0)
    img = 135.0 + _fbm(rng, (n, n), [(0.8, 5.0)]) + np.repeat(_fbm(rng, (1, n), [(2.0, 12.0)]), n, 0)
    img = _paint(img, _cover(np.mod(y, 1.0), 0.0, 0.05, 128.0), 70.0)
    return Tile("metal", img.astype(np.float32), 128.0)


def _crate(rng: np.random.Generator) -> Tile:
    """Corrugated containers / bins with rust and stencils, 128 texels/m."""
    n = TILE_WIDTH
    y, x = _grid(n, n, 128.0)
    img = 125.0 + 28.0 * np.sin(x * 2 * np.pi / 0.25) + _fbm(rng, (n, n), [(0.8, 6.0), (15.0, 12.0)])
    rust = np.clip(_fbm(rng, (n, n), [(4.0, 1.0)]) - 1.0, 0.0, 1.0)
    img -= 55.0 * rust
    for _ in range(6):
        x0, y0 = rng.uniform(0.0, 3.5, 2)
        w, h = rng.uniform(0.1, 0.4, 2)
        _rect(img, x0, y0, x0 + w, y0 + h, float(rng.choice([30.0, 230.0])), 128.0)
    return Tile("crate", img.astype(np.float32), 128.0)


def _sign(rng: np.random.Generator) -> Tile:
    """A road sign / poster: border and text-like blocks, mapped onto the whole face."""
    n = TILE_WIDTH
    img = np.full((n, n), 225.0) + _fbm(rng, (n, n), [(1.0, 3.0)])
    img[:24] = img[-24:] = 40.0
    img[:, :24] = img[:, -24:] = 40.0
    for r in range(70, 440, 60):
        c = 60
        while c < 440:
            wlen = int(rng.integers(20, 90))
            img[r : r + 30, c : min(c + wlen, 450)] = rng.choice([25.0, 90.0])
            c += wlen + 18
    return Tile("sign", img.astype(np.float32), n / 0.8)


def _sky(rng: np.random.Generator) -> Tile:
    """Sky wall: rows go up from the horizon (row 0) to 31 deg; bright haze and soft clouds."""
    n = TILE_WIDTH
    up = (np.arange(n) + 0.5)[:, None] / n
    clouds = _fbm(rng, (n, n), [(6.0, 0.4), (25.0, 1.0)])
    img = 262.0 - 25.0 * up + 30.0 * np.clip(clouds - 0.3, 0.0, 1.0)
    return Tile("sky", img.astype(np.float32), 0.1)


# ------------------------------------------------------------------ public


@functools.lru_cache(maxsize=4)
def make_textures(seed: int) -> tuple[Tile, ...]:
    """All tiles of the world for ``seed`` (cached). Order defines the tile ids."""
    rng = np.random.default_rng([int(seed), 0x7E47])
    tiles = (
        _road(rng),
        _terrain(rng),
        *(_facade(rng, v) for v in range(4)),
        _far_facade(rng),
        _car(rng),
        _foliage(rng),
        _tree(rng),
        _metal(rng),
        _crate(rng),
        _sign(rng),
        _sky(rng),
    )
    for t in tiles:
        np.clip(t.pixels, 0.0, 255.0, out=t.pixels)
    logger.debug("built %d textures for seed %d", len(tiles), seed)
    return tiles


def tile_index(tiles: tuple[Tile, ...], name: str) -> int:
    """Index of the tile called ``name``."""
    for i, t in enumerate(tiles):
        if t.name == name:
            return i
    raise KeyError(name)
