"""The static 3D street world: trajectories, the road that follows them, and objects.

Frames follow KITTI: camera ``x`` right, ``y`` down, ``z`` forward; the world
frame is the camera frame of frame 0 and the ground is the plane
``y = CAMERA_HEIGHT`` under the camera (it follows the path height when the
trajectory climbs).

The scene is a list of planar convex polygons (triangles and quads) with an
affine texture mapping each. The road is a textured strip along the path;
objects (buildings, parked cars, poles, signs, trees, hedges, bins, distant
towers) are boxes and cut-out quads placed beside it in 30 m chunks of path
length, each chunk from its own random generator keyed by ``(seed, sequence, chunk)``, and no
object is placed within the road clearance of any point of the whole
trajectory (thousands of frames ahead, or the whole pose file). So the world
near frame ``k`` does not depend on how many frames were asked for.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ramvo.geometry import matrix_from_euler

from .textures import ROAD_HALF_WIDTH, Tile, make_textures, tile_index

logger = logging.getLogger(__name__)

__all__ = [
    "CAMERA_HEIGHT",
    "World",
    "WorldBuilder",
    "car_trajectory",
    "build_world",
    "path_clearance",
    "smooth_noise",
]

CAMERA_HEIGHT = 1.65
#: Path length (m) of world built beyond the last frame, so the last frames see a full street.
LOOKAHEAD = 160.0
#: Path length (m) of straight road built behind frame 0.
LOOKBEHIND = 40.0
CHUNK = 30.0
#: Smallest turning radius (m) of generated trajectories.
MIN_RADIUS = 10.0
ROAD_STEP = 2.5
#: Minimum distance (m) from any object footprint to the driven path.
CLEARANCE = 2.0
BUILDING_CLEARANCE = ROAD_HALF_WIDTH + 0.3

#: Shading: sky light plus sun light times the cosine to the sun.
_AMBIENT, _DIRECT = 0.32, 1.45

_SALT_SPEED, _SALT_TURN, _SALT_WOBBLE, _SALT_YAWJIT, _SALT_CHUNK = 11, 12, 13, 14, 15


# ------------------------------------------------------------------ trajectories


def _knot_values(seed: int, seq: int, salt: int, count: int, lo: float, hi: float) -> np.ndarray:
    """``count`` values, knot ``j`` drawn from its own generator (prefix-stable)."""
    return np.array([np.random.default_rng([seed, seq, salt, j]).uniform(lo, hi) for j in range(count)])


def _smooth_knots(values: np.ndarray, step: int, n: int) -> np.ndarray:
    """C1 interpolation of knots placed every ``step`` frames -> ``[n]``."""
    k = np.arange(n) / step
    j = np.floor(k).astype(int)
    t = k - j
    t = t * t * (3.0 - 2.0 * t)
    return values[j] * (1.0 - t) + values[j + 1] * t


def _catmull(values: np.ndarray, step: int, n: int) -> np.ndarray:
    """Catmull-Rom interpolation of knots every ``step`` frames (knot 0 at frame -step) -> ``[n]``."""
    k = np.arange(n) / step + 1.0
    j = np.floor(k).astype(int)
    t = k - j
    p0, p1, p2, p3 = values[j - 1], values[j], values[j + 1], values[j + 2]
    return 0.5 * (
        2 * p1 + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * t**3
    )


def smooth_noise(seed: int, sequence: int, salt: int, frames: int, step: int) -> np.ndarray:
    """Smooth noise in about [-1, 1] per frame ``[frames]``: knots every ``step`` frames.

    Knot ``j`` comes from its own generator ``(seed, sequence, salt, j)``, so a
    longer series extends a shorter one.
    """
    return _catmull(_knot_values(seed, sequence, salt, frames // step + 4, -1.0, 1.0), step, frames)


def _yaw_rates(seed: int, seq: int, n: int) -> np.ndarray:
    """Yaw increment per frame (rad) ``[n]``: raised-cosine turns plus a slow meander."""
    rate = np.zeros(n)
    frame = np.arange(n)
    start = 0.0
    j = 0
    while True:
        rng = np.random.default_rng([seed, seq, _SALT_TURN, j])
        gap = rng.uniform(3.0, 15.0) if j == 0 else rng.uniform(30.0, 140.0)
        angle = np.radians(rng.uniform(15.0, 95.0)) * rng.choice([-1.0, 1.0])
        peak = np.radians(rng.uniform(1.5, 3.0))
        duration = max(2.0 * abs(angle) / peak, 8.0)
        start += gap
        if start >= n:
            break
        phase = (frame - start) / duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        rate[inside] += angle / duration * (1.0 - np.cos(2.0 * np.pi * phase[inside]))
        start += duration
        j += 1
    meander = smooth_noise(seed, seq, _SALT_YAWJIT, n, 20)
    return rate + np.radians(0.12) * meander


def _cap_curvature(rate: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Limit the yaw change per frame so the turning radius stays above ``MIN_RADIUS``."""
    cap = speed / MIN_RADIUS
    return np.clip(rate, -cap, cap)


def car_trajectory(frames: int, seed: int = 0, sequence: int = 0) -> np.ndarray:
    """A car-like camera trajectory ``[frames, 4, 4]`` (camera-to-world, first pose identity).

    Speed varies smoothly in 0.3-1.5 m/frame; heading turns by up to 3 deg/frame
    (first turn within 30 frames) with a turning radius of at least ``MIN_RADIUS``; pitch and roll wobble by a few tenths of a
    degree; the camera stays ``CAMERA_HEIGHT`` above the flat ground. Frame ``k``
    depends only on ``(seed, sequence, k)``: a longer trajectory extends a shorter one.
    """
    n = int(frames)
    speed = _smooth_knots(_knot_values(seed, sequence, _SALT_SPEED, n // 30 + 2, 0.3, 1.5), 30, n)
    rate = _cap_curvature(_yaw_rates(seed, sequence, n), speed)
    yaw = np.concatenate([[0.0], np.cumsum(rate)[:-1]])
    wob = [smooth_noise(seed, sequence, _SALT_WOBBLE + 100 * a, n, 8) for a in range(2)]
    pitch = np.radians(0.35) * (wob[0] - wob[0][0])
    roll = np.radians(0.25) * (wob[1] - wob[1][0])
    heading = yaw + 0.5 * rate
    step = speed[:, None] * np.stack([np.sin(heading), np.zeros(n), np.cos(heading)], axis=1)
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(step, axis=0)[:-1]])
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = matrix_from_euler(np.stack([roll, pitch, yaw], axis=1))
    poses[:, :3, 3] = pos
    return poses


# ------------------------------------------------------------------ road path


@dataclass(frozen=True)
class RoadPath:
    """Ground points under the path resampled every ``ROAD_STEP`` m.

    ``points [M, 3]`` (world), ``s [M]`` path length (m, 0 at frame 0),
    ``right [M, 3]`` horizontal unit normal pointing right of travel.
    """

    points: np.ndarray
    s: np.ndarray
    right: np.ndarray


def _road_path(cams: np.ndarray, s_end: float) -> RoadPath:
    """Resample camera centres ``[K, 3]`` into ground samples from -LOOKBEHIND to ``s_end``."""
    down = np.array([0.0, CAMERA_HEIGHT, 0.0])
    g = cams + down
    seg = np.diff(g, axis=0)
    seglen = np.hypot(seg[:, 0], seg[:, 2])
    keep = np.concatenate([[True], seglen > 1e-6])
    g = g[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(g, axis=0)[:, [0, 2]].T))])
    # directions at the ends from points 2 m apart (a car standing still jitters)
    i = int(np.searchsorted(s, min(2.0, s[-1])))
    fwd0 = g[i] - g[0] if i > 0 else np.array([0.0, 0.0, 1.0])
    fwd0 = fwd0 / (np.linalg.norm(fwd0) + 1e-12)
    i = int(np.searchsorted(s, s[-1] - 2.0))
    last_dir = g[-1] - g[min(i, len(g) - 2)] if len(g) > 1 else fwd0
    last_dir = last_dir / (np.linalg.norm(last_dir) + 1e-12)
    if s[-1] < s_end:  # straight extension past the known poses
        g = np.vstack([g, g[-1] + (s_end - s[-1] + ROAD_STEP) * last_dir])
        s = np.append(s, s_end + ROAD_STEP)
    g = np.vstack([g[0] - LOOKBEHIND * fwd0, g])
    s = np.concatenate([[-LOOKBEHIND], s])
    q = np.arange(-LOOKBEHIND, s_end + 1e-9, ROAD_STEP)
    pts = np.stack([np.interp(q, s, g[:, i]) for i in range(3)], axis=1)
    tang = np.gradient(pts, axis=0)
    right = np.stack([tang[:, 2], np.zeros(len(q)), -tang[:, 0]], axis=1)
    right /= np.linalg.norm(right, axis=1, keepdims=True) + 1e-12
    return RoadPath(pts, q, right)


def path_clearance(path_xz: np.ndarray, points_xz: np.ndarray) -> np.ndarray:
    """Horizontal distance from each of ``points_xz [K, 2]`` to the polyline ``path_xz [M, 2]``."""
    tree = cKDTree(path_xz)
    _, j = tree.query(points_xz)
    best = np.full(len(points_xz), np.inf)
    for a, b in ((j - 1, j), (j, j + 1)):
        ok = (a >= 0) & (b < len(path_xz))
        pa, pb = path_xz[np.clip(a, 0, len(path_xz) - 1)], path_xz[np.clip(b, 0, len(path_xz) - 1)]
        ab = pb - pa
        t = np.clip(np.sum((points_xz - pa) * ab, 1) / (np.sum(ab * ab, 1) + 1e-12), 0.0, 1.0)
        dist = np.linalg.norm(points_xz - (pa + t[:, None] * ab), axis=1)
        best = np.where(ok, np.minimum(best, dist), best)
    return best


# ------------------------------------------------------------------ scene


@dataclass
class World:
    """Planar convex polygons with affine texture maps (all arrays over ``P`` primitives).

    ``verts [P, 4, 3]`` world corners (triangles repeat their last corner),
    ``nverts [P]``, ``normal [P, 3]`` unit, ``offset [P]`` with ``normal . X = offset``,
    ``tex_u [P, 4]`` and ``tex_v [P, 4]``: texel coordinate ``u = tex_u[:3] . X + tex_u[3]``,
    ``tile [P]``, ``gain [P]`` shading factor, ``ground [P]`` road strip flag,
    ``two_sided [P]``, ``cutout [P]`` (texels of value 0 are holes: foliage),
    ``center [P, 3]`` and ``radius [P]`` bounding spheres.
    ``footprints [K, 4, 2]`` are the ground (x, z) corners of every object, for checks.
    """

    tiles: tuple[Tile, ...]
    verts: np.ndarray
    nverts: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    tex_u: np.ndarray
    tex_v: np.ndarray
    tile: np.ndarray
    gain: np.ndarray
    ground: np.ndarray
    two_sided: np.ndarray
    cutout: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    footprints: np.ndarray
    sun: np.ndarray = field(default_factory=lambda: np.array([0.4, -0.6, 0.7]))
    ground_height: float = CAMERA_HEIGHT

    @property
    def size(self) -> int:
        return len(self.verts)


class WorldBuilder:
    """Collects primitives; :meth:`build` freezes them into a :class:`World`."""

    def __init__(self, tiles: tuple[Tile, ...], sun: np.ndarray | None = None) -> None:
        self.tiles = tiles
        sun = np.array([0.4, -0.6, 0.7]) if sun is None else np.asarray(sun, float)
        self.sun = sun / np.linalg.norm(sun)
        self._prims: list[tuple] = []
        self._footprints: list[np.ndarray] = []

    def tile(self, name: str) -> int:
        return tile_index(self.tiles, name)

    def add_polygon(
        self,
        verts: np.ndarray,
        uv: np.ndarray,
        tile: int,
        gain: float = 1.0,
        *,
        ground: bool = False,
        two_sided: bool = False,
        cutout: bool = False,
        lit: bool = True,
    ) -> None:
        """Add a planar convex polygon ``verts [3|4, 3]`` with texel coords ``uv [3|4, 2]``.

        The texture map is the affine map that fits the corners best (exact
        for triangles and for quads that are parallelograms in texture space). The normal follows the right-hand rule of the corner order; a
        one-sided polygon is seen only from the side its normal points to.
        ``cutout``: texels of value 0 are holes (seen through).
        ``lit`` multiplies ``gain`` by a sun-and-sky shading factor.
        """
        v = np.asarray(verts, np.float64)
        uv = np.asarray(uv, np.float64)
        n = np.cross(v[1] - v[0], v[2] - v[0])
        n /= np.linalg.norm(n)
        k = len(v)
        a = np.zeros((k + 1, 4))
        a[:k, :3] = v
        a[:k, 3] = 1.0
        a[k, :3] = n
        rhs = np.vstack([uv, np.zeros((1, 2))])
        tu, tv = np.linalg.lstsq(a, rhs, rcond=None)[0].T
        if lit:
            cos_sun = float(n @ self.sun)
            gain *= _AMBIENT + _DIRECT * (abs(cos_sun) if two_sided else max(0.0, cos_sun))
        v4 = np.vstack([v, v[-1:]]) if len(v) == 3 else v
        self._prims.append((v4, len(v), n, float(n @ v[0]), tu, tv, tile, gain, ground, two_sided, cutout))

    def add_box(
        self,
        base_center: np.ndarray,
        forward: np.ndarray,
        size: tuple[float, float, float],
        tile: int,
        gain: float = 1.0,
        *,
        faces: str = "fbrlt",
        uv_scale: float | None = None,
        uv_origin: tuple[float, float] = (0.0, 0.0),
        face_uv: dict[str, tuple[float, float, float, float]] | None = None,
        footprint: bool = True,
    ) -> None:
        """Add an upright box standing on ``base_center`` (ground point, world).

        ``forward`` is a horizontal direction of the box's length axis;
        ``size = (length, width, height)``. ``faces``: any of f(ront, +forward),
        b(ack), r(ight), l(eft), t(op), d(own). Texture: by default metres times the
        tile density (``uv_scale`` overrides it) from ``uv_origin``, ``u`` along the
        face and ``v`` up; ``face_uv[f] = (u0, v0, u1, v1)`` maps face ``f`` exactly
        onto that texel rectangle instead.
        """
        fwd = np.asarray(forward, float)
        fwd = np.array([fwd[0], 0.0, fwd[2]])
        fwd /= np.linalg.norm(fwd)
        right = np.array([fwd[2], 0.0, -fwd[0]])
        up = np.array([0.0, -1.0, 0.0])
        length, width, height = size
        c = np.asarray(base_center, float)
        dens = self.tiles[tile].density if uv_scale is None else uv_scale

        def corner(i: float, j: float, k: float) -> np.ndarray:
            return c + i * length / 2 * fwd + j * width / 2 * right + k * height * up

        middle = corner(0, 0, 0.5)

        # side faces: (forward, right) multiples of their two bottom corners, and their width
        spec = {
            "f": ((1, -1), (1, 1), width),
            "b": ((-1, 1), (-1, -1), width),
            "r": ((1, 1), (-1, 1), length),
            "l": ((-1, -1), (1, -1), length),
        }
        for f in faces:
            if f in "td":
                k = 1 if f == "t" else 0
                q = np.array([corner(-1, -1, k), corner(-1, 1, k), corner(1, 1, k), corner(1, -1, k)])
                w_, h_ = width, length
            else:
                (i0, j0), (i1, j1), w_ = spec[f]
                q = np.array([corner(i0, j0, 0), corner(i1, j1, 0), corner(i1, j1, 1), corner(i0, j0, 1)])
                h_ = height
            if face_uv and f in face_uv:
                u0, v0, u1, v1 = face_uv[f]
            else:
                u0, v0 = uv_origin
                u1, v1 = u0 + w_ * dens, v0 + h_ * dens
            # corners q: (0,0) (1,0) (1,1) (0,1) of the face in (along, up) order
            uv = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]])
            normal = np.cross(q[1] - q[0], q[2] - q[0])
            if normal @ (q.mean(0) - middle) < 0:  # wind so the normal points outward
                q, uv = q[::-1], uv[::-1]
            self.add_polygon(q, uv, tile, gain)
        if footprint:
            fp = np.array([corner(a, b, 0)[[0, 2]] for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            self._footprints.append(fp)

    def build(self) -> World:
        if not self._prims:
            raise ValueError("empty world")
        cols = list(zip(*self._prims))
        verts = np.stack(cols[0])
        nverts = np.array(cols[1], np.int8)
        center = np.array([v[:k].mean(0) for v, k in zip(verts, nverts)])
        radius = np.array([np.linalg.norm(v[:k] - c, axis=1).max() for v, k, c in zip(verts, nverts, center)])
        return World(
            tiles=self.tiles,
            verts=verts,
            nverts=nverts,
            normal=np.stack(cols[2]),
            offset=np.array(cols[3]),
            tex_u=np.stack(cols[4]),
            tex_v=np.stack(cols[5]),
            tile=np.array(cols[6], np.int32),
            gain=np.array(cols[7], np.float32),
            ground=np.array(cols[8], bool),
            two_sided=np.array(cols[9], bool),
            cutout=np.array(cols[10], bool),
            center=center,
            radius=radius,
            footprints=np.array(self._footprints).reshape(-1, 4, 2),
            sun=self.sun,
        )


# ------------------------------------------------------------------ street generation


def _road_runs(path: RoadPath, max_turn: float = np.radians(0.4), max_len: int = 8, tol: float = 0.005) -> list[tuple[int, int]]:
    """Split the path into runs ``(i, j)`` of samples ``i..j`` straight and planar enough for one quad."""
    d = np.diff(path.points, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 0], d[:, 2]))
    runs = []
    i = 0
    n = len(path.s) - 1
    while i < n:
        j = i + 1
        while j < n and j - i < max_len:
            seg = slice(i, j + 2)
            if np.ptp(heading[i : j + 1]) > max_turn:
                break
            p = path.points[seg]
            t = (path.s[seg] - path.s[i]) / (path.s[j + 1] - path.s[i])
            line = p[0] + t[:, None] * (p[-1] - p[0])
            if np.abs(p - line).max() > tol:
                break
            j += 1
        runs.append((i, j))
        i = j
    return runs


def _add_road(b: WorldBuilder, path: RoadPath) -> None:
    """The road strip along ``path``: one quad per straight run, two triangles per bent segment.

    Drawn far (high ``s``) to near, so where the path crosses itself the
    earlier road wins the (coplanar) depth test.
    """
    tile = b.tile("road")
    dens = b.tiles[tile].density
    period = b.tiles[tile].pixels.shape[0] / dens
    hw = ROAD_HALF_WIDTH
    left = path.points - hw * path.right
    right = path.points + hw * path.right
    u_r = 2 * hw * dens
    for i, j in reversed(_road_runs(path)):
        base = np.floor(path.s[i] / period) * period
        v0, v1 = (path.s[i] - base) * dens, (path.s[j] - base) * dens
        if j - i > 1:
            b.add_polygon(
                np.array([left[i], left[j], right[j], right[i]]),
                np.array([[0.0, v0], [0.0, v1], [u_r, v1], [u_r, v0]]),
                tile, ground=True, two_sided=True,
            )
            continue
        b.add_polygon(
            np.array([left[i], left[j], right[j]]), np.array([[0.0, v0], [0.0, v1], [u_r, v1]]),
            tile, ground=True, two_sided=True,
        )
        b.add_polygon(
            np.array([left[i], right[j], right[i]]), np.array([[0.0, v0], [u_r, v1], [u_r, v0]]),
            tile, ground=True, two_sided=True,
        )


class _Placer:
    """Places boxes beside the path, refusing any that come too close to it."""

    def __init__(self, b: WorldBuilder, path: RoadPath, check_xz: np.ndarray) -> None:
        self.b = b
        self.path = path
        self.check_xz = check_xz
        self.tree = cKDTree(check_xz)

    def frame_at(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ground point, forward and right unit vectors at path length ``s``."""
        p = np.array([np.interp(s, self.path.s, self.path.points[:, i]) for i in range(3)])
        r = np.array([np.interp(s, self.path.s, self.path.right[:, i]) for i in range(3)])
        r /= np.linalg.norm(r)
        fwd = np.array([-r[2], 0.0, r[0]])
        return p, fwd, r

    def clear(self, center: np.ndarray, fwd: np.ndarray, size: tuple[float, float, float], margin: float) -> bool:
        length, width, _ = size
        right = np.array([fwd[2], 0.0, -fwd[0]])
        pts = []
        for a in np.linspace(-1, 1, 5):
            for c in (-1.0, 1.0):
                pts.append(center + a * length / 2 * fwd + c * width / 2 * right)
                pts.append(center + c * length / 2 * fwd + a * width / 2 * right)
        xz = np.array(pts)[:, [0, 2]]
        near = self.tree.query_ball_point(xz, margin + ROAD_STEP)
        if not any(len(n) for n in near):
            return True
        return bool(path_clearance(self.check_xz, xz).min() >= margin)

    def place(
        self,
        s: float,
        lateral: float,
        size: tuple[float, float, float],
        margin: float,
        tile: int,
        gain: float,
        yaw: float = 0.0,
        **box_kw: object,
    ) -> bool:
        """Box of ``size`` centred ``lateral`` m right of the path at ``s``; False if refused."""
        p, fwd, right = self.frame_at(s)
        c = p + lateral * right
        if yaw:
            cy, sy = np.cos(yaw), np.sin(yaw)
            fwd = cy * fwd + sy * right
        if not self.clear(c, fwd, size, margin):
            return False
        self.b.add_box(c, fwd, size, tile, gain, **box_kw)
        return True


def _add_crown(
    b: WorldBuilder, centre: np.ndarray, bottom: float, width: float, height: float, tile: int, rng: np.random.Generator
) -> None:
    """A tree crown: three crossed vertical cut-out quads around ``centre`` (ground point)."""
    texels = b.tiles[tile].pixels.shape
    full = np.array([[0, 0], [texels[1], 0], [texels[1], texels[0]], [0, texels[0]]], float)
    ang0 = rng.uniform(0, np.pi)
    for k in range(3):
        a = ang0 + k * np.pi / 3
        e = np.array([np.cos(a), 0.0, np.sin(a)]) * width / 2
        lo = centre + np.array([0.0, -bottom, 0.0])
        hi = lo + np.array([0.0, -height, 0.0])
        quad = np.array([lo - e, lo + e, hi + e, hi - e])
        uv = full if k % 2 == 0 else full[[1, 0, 3, 2]]  # mirror every other quad
        b.add_polygon(quad, uv, tile, rng.uniform(0.85, 1.15), two_sided=True, cutout=True)


def _chunk(pl: _Placer, seed: int, seq: int, c: int) -> None:
    """Objects for path length ``[c * CHUNK, (c + 1) * CHUNK)``."""
    rng = np.random.default_rng([seed, seq, _SALT_CHUNK, c + 1000])
    b = pl.b
    s0 = c * CHUNK
    facades = [b.tile(f"facade{i}") for i in range(4)]
    # buildings on both sides: partition the chunk into 1-3 lots
    for side in (-1.0, 1.0):
        cuts = np.sort(rng.uniform(0, CHUNK, int(rng.integers(0, 3))))
        edges = np.concatenate([[0.0], cuts, [CHUNK]])
        for a, e in zip(edges[:-1], edges[1:]):
            gap = rng.uniform(1.0, 7.0) if rng.random() < 0.45 else 0.4
            length = e - a - gap
            if length < 5.0 or rng.random() < 0.08:
                continue
            depth = rng.uniform(8.0, 14.0)
            setback = rng.uniform(8.6, 12.0)
            height = rng.uniform(5.5, 15.0)
            tile = int(rng.choice(facades, p=[0.4, 0.2, 0.15, 0.25]))
            dens = b.tiles[tile].density
            margin_u = (length % 3.0) / 2.0
            gain = rng.uniform(0.75, 1.15)
            # where the path bends or comes back, try smaller or further back before giving up
            for shrink, back in ((1.0, 0.0), (0.55, 0.0), (0.55, 5.0), (0.35, 12.0)):
                if pl.place(
                    s0 + a + gap / 2 + length / 2,
                    side * (setback + back + depth / 2),
                    (length * shrink, depth, height),
                    BUILDING_CLEARANCE,
                    tile,
                    gain,
                    yaw=0.0,
                    faces="fbrl",
                    uv_origin=(-margin_u * dens, 0.0),
                ):
                    break
            if gap > 1.5 and rng.random() < 0.6:  # hedge or wall in the gap
                pl.place(
                    s0 + a + gap / 2,
                    side * rng.uniform(8.6, 9.4),
                    (gap + 0.5, 0.6, rng.uniform(0.8, 1.6)),
                    BUILDING_CLEARANCE - 0.4,
                    b.tile("foliage"),
                    rng.uniform(0.8, 1.2),
                    faces="fbrlt",
                )
    # distant towers
    for _ in range(int(rng.integers(0, 3))):
        side = rng.choice([-1.0, 1.0])
        pl.place(
            s0 + rng.uniform(0, CHUNK),
            side * rng.uniform(30.0, 70.0),
            (rng.uniform(15, 35), rng.uniform(15, 30), rng.uniform(18, 50)),
            20.0,
            b.tile("far_facade"),
            rng.uniform(0.8, 1.1),
            yaw=rng.uniform(-0.3, 0.3),
            faces="fbrl",
        )
    # parked cars on the right
    car = b.tile("car")
    x = rng.uniform(0.0, 3.0)
    while x < CHUNK:
        length = rng.uniform(3.9, 4.7)
        if rng.random() < 0.6:
            w, h = rng.uniform(1.7, 1.9), rng.uniform(1.4, 1.6)
            s = s0 + x + length / 2
            lat = rng.uniform(2.85, 3.1)
            yaw = np.radians(rng.normal(0, 2.0))
            paint = float(rng.choice([0.45, 0.7, 1.0, 1.3, 1.6]))
            body = {"f": (0, 128, 512, 256), "b": (0, 128, 512, 256), "r": (0, 0, 512, 128), "l": (512, 0, 0, 128)}
            cabin = {"f": (0, 384, 512, 512), "b": (0, 384, 512, 512), "r": (0, 256, 512, 384), "l": (512, 256, 0, 384)}
            if pl.place(s, lat, (length, w, 0.95), CLEARANCE, car, paint, yaw=yaw, faces="fbrlt", face_uv=body):
                p, fwd, right = pl.frame_at(s)
                cy, sy = np.cos(yaw), np.sin(yaw)
                fwd2 = cy * fwd + sy * right
                top = p + lat * right + np.array([0.0, -0.95, 0.0]) - 0.1 * length * fwd2
                b.add_box(
                    top, fwd2, (length * 0.55, w * 0.9, h - 0.95), car, paint, faces="fbrlt",
                    face_uv=cabin, footprint=False,
                )
        x += length + rng.uniform(0.6, 3.0)
    # poles with signs, trees, bushes, bins on the sidewalks
    for _ in range(int(rng.integers(0, 3))):
        side = rng.choice([-1.0, 1.0])
        lat = side * (rng.uniform(5.0, 6.0) if side > 0 else rng.uniform(5.9, 6.6))
        s = s0 + rng.uniform(0, CHUNK)
        height = rng.uniform(3.0, 8.0)
        gain, has_sign = rng.uniform(0.8, 1.2), rng.random() < 0.6
        y0, half, sign_gain = rng.uniform(2.0, min(3.0, height - 0.7)), rng.uniform(0.3, 0.5), rng.uniform(0.8, 1.1)
        if pl.place(s, lat, (0.14, 0.14, height), CLEARANCE, b.tile("metal"), gain) and has_sign:
            p, fwd, right = pl.frame_at(s)
            c = p + lat * right - 0.09 * fwd
            quad = np.array([c - half * right, c + half * right, c + half * right, c - half * right])
            quad[:, 1] -= np.array([y0, y0, y0 + 2 * half, y0 + 2 * half])
            full = np.array([[0, 0], [512, 0], [512, 512], [0, 512]])
            b.add_polygon(quad, full, b.tile("sign"), sign_gain, two_sided=True)
    foliage = b.tile("foliage")
    tree = b.tile("tree")
    for _ in range(int(rng.integers(2, 6))):
        side = rng.choice([-1.0, 1.0])
        lat = side * rng.uniform(5.8, 7.6)
        s = s0 + rng.uniform(0, CHUNK)
        trunk = rng.uniform(1.8, 3.0)
        crown_w = rng.uniform(3.0, 6.5)
        crown_h = crown_w * rng.uniform(0.9, 1.6)
        crown_rng = np.random.default_rng(rng.integers(1 << 62))
        p, fwd, right = pl.frame_at(s)
        if not pl.clear(p + lat * right, fwd, (crown_w, crown_w, 1.0), CLEARANCE + 0.3):
            continue
        if pl.place(s, lat, (0.25, 0.25, trunk + 0.6), CLEARANCE, b.tile("metal"), 0.55):
            _add_crown(b, p + lat * right, trunk, crown_w, crown_h, tree, crown_rng)
    for _ in range(int(rng.integers(0, 4))):  # bushes and low hedges at the back of the sidewalk
        side = rng.choice([-1.0, 1.0])
        size = (rng.uniform(1.0, 5.0), rng.uniform(0.6, 1.2), rng.uniform(0.5, 1.3))
        pl.place(s0 + rng.uniform(0, CHUNK), side * rng.uniform(7.2, 7.7), size, CLEARANCE, foliage, rng.uniform(0.7, 1.1), faces="fbrlt")
    for _ in range(int(rng.integers(0, 2))):
        side = rng.choice([-1.0, 1.0])
        size = tuple(rng.uniform(0.5, 1.3, 3))
        pl.place(s0 + rng.uniform(0, CHUNK), side * rng.uniform(5.2, 7.5), size, CLEARANCE, b.tile("crate"), rng.uniform(0.7, 1.2), yaw=rng.uniform(-0.5, 0.5))


def build_world(
    cam_positions: np.ndarray,
    s_last: float,
    seed: int = 0,
    sequence: int = 0,
    keep_clear: np.ndarray | None = None,
) -> World:
    """The street around the camera centres ``cam_positions [K, 3]``.

    ``s_last`` is the path length of the last frame to be rendered; objects are
    built up to ``s_last + LOOKAHEAD`` (``cam_positions`` may go further; the
    road is extended straight where it ends). No object comes within the
    clearance of the path through ``keep_clear [L, 3]`` (default:
    ``cam_positions``), and the road runs along all of it: pass the whole
    trajectory, also beyond the frames rendered, so the world does not depend
    on how many frames are asked for.
    Sun direction and textures depend on ``seed`` only.
    """
    tiles = make_textures(seed)
    srng = np.random.default_rng([seed, 0x5A])
    az = srng.uniform(0, 2 * np.pi)
    el = np.radians(srng.uniform(30.0, 50.0))
    sun = np.array([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)])
    b = WorldBuilder(tiles, sun)
    s_end = s_last + LOOKAHEAD
    frames = _road_path(cam_positions, s_end + 80.0)  # beyond s_end: the same frames for any s_end
    clear = cam_positions if keep_clear is None else keep_clear
    d = np.diff(clear, axis=0)
    clear_len = float(np.hypot(d[:, 0], d[:, 2]).sum()) if len(clear) > 1 else 0.0
    check = _road_path(clear, max(clear_len, s_end) + 80.0)
    # the road along the whole kept-clear path, so where the path comes back its road is there
    keep = check.s <= max(clear_len, s_end) + 1e-9
    _add_road(b, RoadPath(check.points[keep], check.s[keep], check.right[keep]))
    pl = _Placer(b, frames, check.points[:, [0, 2]])
    for c in range(int(np.floor(-LOOKBEHIND / CHUNK)), int(np.ceil(s_end / CHUNK))):
        _chunk(pl, seed, sequence, c)
    world = b.build()
    world.ground_height = float(CAMERA_HEIGHT)
    logger.debug("world: %d primitives, %d objects", world.size, len(world.footprints))
    return world
