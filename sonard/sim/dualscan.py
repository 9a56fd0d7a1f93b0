"""Simulated dual ultrasonic scanner and platform camera (Song & Tang 1996, II and IV).

Sonar: at each 1.8° step both transducers (±S_d/2 along the baseline) fire; a surface can
echo only when the angle between the emission axis and its normal is within the incidence
limit α; its echo point is the nearest point of the surface inside the β-wide beam (the
perpendicular foot when inside, else the beam edge or the surface's end), if nothing else
lies between; the first echo is the nearest such point. With no echoing surface the reading
is lost, or with probability ``multipath`` an erroneous long reading from several specular
reflections. Gaussian range noise on each reading.

Camera: a pinhole on the rotation axis, rays cast per column against the surfaces (vertical
rectangles from the floor to their height); grey level per surface, shaded by the angle of
view, floor and ceiling in their own greys, Gaussian pixel noise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sonard.dualscan.camera import Camera
from sonard.dualscan.geometry import DualScanner
from sonard.dualscan.record import DualScanRecord, ImageRef
from sonard.geometry.pose import Pose2

FloatArray = NDArray[np.float64]

FLOOR_GREY = 60.0
CEILING_GREY = 200.0


@dataclass(frozen=True, slots=True)
class Surface:
    """A vertical flat surface: its floor trace p1→p2 (world frame), grey level, height."""

    p1: tuple[float, float]
    p2: tuple[float, float]
    grey: float
    height_m: float = 2.5
    name: str = ""


@dataclass(frozen=True, slots=True)
class DualScene:
    """Surfaces of a scene and its scanning positions (world frame)."""

    name: str
    surfaces: tuple[Surface, ...]
    positions: tuple[Pose2, ...]

    def arrays(self, pose: Pose2 | None = None) -> tuple[FloatArray, FloatArray]:
        """End points (S, 2) each, in the frame of ``pose`` (world when None)."""
        a = np.array([s.p1 for s in self.surfaces], dtype=np.float64)
        b = np.array([s.p2 for s in self.surfaces], dtype=np.float64)
        if pose is None:
            return a, b
        inv = pose.inverse()
        return inv.to_world(a), inv.to_world(b)


@dataclass(frozen=True, slots=True)
class ScanNoise:
    """Reading noise of the simulated scanner."""

    sigma_range_m: float = 0.005
    multipath: float = 0.3  # chance of an erroneous reading where no surface echoes
    pixel_sigma: float = 3.0


@dataclass(frozen=True, slots=True)
class SimulatedScan:
    """One 360° scan: platform angles, readings (NaN: no echo) and (angle, image) pairs."""

    pose: Pose2
    theta: FloatArray
    d1: FloatArray
    d2: FloatArray
    images: tuple[tuple[int, NDArray[np.uint8]], ...] = field(default=())


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    out: FloatArray = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _interval(g0: FloatArray, g1: FloatArray, lo: FloatArray,
              hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Narrow [lo, hi] to where g0 + t g1 ≥ 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -g0 / g1
    lo = np.where(g1 > 0, np.maximum(lo, root), lo)
    hi = np.where(g1 < 0, np.minimum(hi, root), hi)
    none = (g1 == 0) & (g0 < 0)
    hi = np.where(none, -np.inf, hi)
    return lo, hi


def beam_points(sensor: FloatArray, axis: FloatArray, half_beam: float, a: FloatArray,
                b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Nearest point of each segment inside each beam and its distance (inf: none).

    ``sensor``, ``axis``: (N, 2); segments ``a``→``b``: (S, 2). Returns points (N, S, 2) and
    distances (N, S).
    """
    c, s = math.cos(half_beam), math.sin(half_beam)
    em = np.stack([axis[:, 0] * c + axis[:, 1] * s, -axis[:, 0] * s + axis[:, 1] * c], axis=1)
    ep = np.stack([axis[:, 0] * c - axis[:, 1] * s, axis[:, 0] * s + axis[:, 1] * c], axis=1)
    d = (b - a)[None, :, :]  # (1, S, 2)
    rel = a[None, :, :] - sensor[:, None, :]  # A − S, (N, S, 2)
    lo = np.zeros(rel.shape[:2])
    hi = np.ones(rel.shape[:2])
    lo, hi = _interval(_cross(em[:, None, :], rel), _cross(em[:, None, :], d), lo, hi)
    lo, hi = _interval(-_cross(ep[:, None, :], rel), -_cross(ep[:, None, :], d), lo, hi)
    dd = np.sum(d * d, axis=2)
    tf = -np.sum(rel * d, axis=2) / dd
    t = np.clip(tf, lo, np.maximum(lo, hi))
    pts = a[None, :, :] + t[..., None] * d
    dist = np.linalg.norm(pts - sensor[:, None, :], axis=2)
    dist = np.where(lo <= hi, dist, np.inf)
    return pts, dist


def _blocked(sensor: FloatArray, pts: FloatArray, a: FloatArray, b: FloatArray) -> NDArray[
        np.bool_]:
    """Whether the straight path sensor → pts[n, s] crosses another segment (N, S)."""
    ns = pts.shape[1]
    p = sensor[:, None, None, :]  # (N, 1, 1, 2)
    r = pts[:, :, None, :] - p  # (N, S, 1, 2)
    q = a[None, None, :, :]  # (1, 1, S, 2)
    sv = (b - a)[None, None, :, :]
    den = _cross(r, sv)
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(qp, sv) / den
        u = _cross(qp, r) / den
    hit = (np.abs(den) > 1e-12) & (t > 1e-6) & (t < 1.0 - 1e-4) & (u > -1e-9) & (u < 1.0 + 1e-9)
    hit[:, np.arange(ns), np.arange(ns)] = False
    out: NDArray[np.bool_] = np.asarray(hit.any(axis=2), dtype=bool)
    return out


def sonar_readings(scene: DualScene, pose: Pose2, g: DualScanner, noise: ScanNoise,
                   rng: np.random.Generator) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Platform angles and the readings d1, d2 of one scan at ``pose`` (robot frame)."""
    theta = np.arange(g.steps) * g.step_rad
    axis = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    base = np.stack([-np.sin(theta), np.cos(theta)], axis=1) * (0.5 * g.separation_m)
    a, b = scene.arrays(pose)
    seg = b - a
    normal = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / np.linalg.norm(seg, axis=1)[:, None]
    phi = np.arccos(np.clip(np.abs(axis @ normal.T), 0.0, 1.0))  # (N, S) axis-to-normal
    out = []
    for sign in (1.0, -1.0):
        sensor = sign * base
        pts, dist = beam_points(sensor, axis, g.half_beam, a, b)
        safe = np.where(np.isfinite(dist)[..., None], pts, sensor[:, None, :] + axis[:, None, :])
        seen = np.isfinite(dist) & ~_blocked(sensor, safe, a, b)
        echo = np.where(seen & (phi <= g.max_incidence_rad), dist, np.inf).min(axis=1)
        near = np.where(seen, dist, np.inf).min(axis=1)
        lost = ~np.isfinite(echo)
        multi = lost & np.isfinite(near) & (rng.random(theta.size) < noise.multipath)
        r = np.where(multi, near * rng.uniform(1.3, 2.2, theta.size), echo)
        r = r + rng.normal(0.0, noise.sigma_range_m, theta.size)
        out.append(np.where(np.isfinite(r), r, np.nan).astype(np.float64))
    return theta.astype(np.float64), out[0], out[1]


def render(scene: DualScene, pose: Pose2, platform: float, cam: Camera, noise: ScanNoise,
           rng: np.random.Generator) -> NDArray[np.uint8]:
    """Grey-level image of the camera at platform angle ``platform`` (scene seen from pose)."""
    a, b = scene.arrays(pose)
    cols = np.arange(cam.width_px, dtype=np.float64)
    rel = np.arctan((cam.cx_px - cols) / cam.fx_px)
    bearing = platform + rel
    ray = np.stack([np.cos(bearing), np.sin(bearing)], axis=1)  # (W, 2)
    seg = b - a
    den = _cross(ray[:, None, :], seg[None, :, :])  # (W, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(a[None, :, :], seg[None, :, :]) / den  # range along the ray
        u = _cross(a[None, :, :], ray[:, None, :]) / den
    hit = (np.abs(den) > 1e-12) & (t > 1e-6) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf)
    depth = t * np.cos(rel)[:, None]  # along the optical axis
    rows = np.arange(cam.height_px, dtype=np.float64)
    elev = (cam.cy_px - rows) / cam.fy_px  # tan of the elevation per row
    z = cam.height_m + elev[:, None, None] * depth[None, :, :]  # (H, W, S)
    heights = np.array([s.height_m for s in scene.surfaces])
    inside = (z >= 0.0) & (z <= heights[None, None, :]) & np.isfinite(depth)[None, :, :]
    rng_hw = np.where(inside, t[None, :, :], np.inf)
    k = np.argmin(rng_hw, axis=2)  # nearest surface covering the pixel
    any_hit = np.isfinite(np.min(rng_hw, axis=2))
    normal = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / np.linalg.norm(seg, axis=1)[:, None]
    shade = 0.9 + 0.1 * np.abs(ray @ normal.T)  # (W, S): lit by the view direction
    grey = np.array([s.grey for s in scene.surfaces])
    val = grey[k] * np.take_along_axis(shade, k.T, axis=1).T
    bg = np.where(elev[:, None] < 0.0, FLOOR_GREY, CEILING_GREY) * np.ones((1, cam.width_px))
    img = np.where(any_hit, val, bg) + rng.normal(0.0, noise.pixel_sigma, val.shape)
    out: NDArray[np.uint8] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out


def simulate_scan(scene: DualScene, pose: Pose2, g: DualScanner, noise: ScanNoise,
                  rng: np.random.Generator, cam: Camera | None = None) -> SimulatedScan:
    """One 360° scan at ``pose``: readings at every step, an image every ``cam.every_steps``."""
    theta, d1, d2 = sonar_readings(scene, pose, g, noise, rng)
    images: list[tuple[int, NDArray[np.uint8]]] = []
    if cam is not None:
        for k in range(0, theta.size, cam.every_steps):
            images.append((k, render(scene, pose, float(theta[k]), cam, noise, rng)))
    return SimulatedScan(pose=pose, theta=theta, d1=d1, d2=d2, images=tuple(images))


def as_record(scan: SimulatedScan, seq: int, t: float,
              stem: str = "scan") -> tuple[DualScanRecord, list[NDArray[np.uint8]]]:
    """The simulated scan as a recorded dual scan (images named ``{stem}_{seq}_{step}.pgm``)."""
    refs = tuple(ImageRef(k, f"{stem}_{seq:04d}_{k:03d}.pgm") for k, _ in scan.images)
    rec = DualScanRecord(seq=seq, t=t, angles=scan.theta, d1=scan.d1, d2=scan.d2,
                         pose=scan.pose, images=refs)
    return rec, [img for _, img in scan.images]


def first_hits(scene: DualScene, pose: Pose2, bearings: FloatArray) -> tuple[NDArray[np.intp],
                                                                             FloatArray]:
    """Index of the surface first hit along each bearing from the platform, and the range."""
    a, b = scene.arrays(pose)
    ray = np.stack([np.cos(bearings), np.sin(bearings)], axis=1)
    seg = b - a
    den = _cross(ray[:, None, :], seg[None, :, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(a[None, :, :], seg[None, :, :]) / den
        u = _cross(a[None, :, :], ray[:, None, :]) / den
    t = np.where((np.abs(den) > 1e-12) & (t > 1e-6) & (u >= 0.0) & (u <= 1.0), t, np.inf)
    k = np.argmin(t, axis=1)
    return k, t[np.arange(k.size), k]


def visible_ends(scene: DualScene, pose: Pose2, surface: int, bearing: float,
                 resolution: float = math.radians(0.02)) -> tuple[tuple[float, float],
                                                                   tuple[float, float]] | None:
    """Robot-frame ends of the part of ``surface`` seen around ``bearing`` (ground truth).

    Ordered counter-clockwise; None when the surface is not first hit along ``bearing``.
    """
    n = int(round(2.0 * math.pi / resolution))
    bs: FloatArray = bearing + (np.arange(n, dtype=np.float64) - n // 2) * resolution
    k, t = first_hits(scene, pose, bs)
    on = k == surface
    mid = n // 2
    if not on[mid]:
        return None
    lo = mid
    while lo > 0 and on[lo - 1]:
        lo -= 1
    hi = mid
    while hi < n - 1 and on[hi + 1]:
        hi += 1
    return ((float(t[lo] * math.cos(bs[lo])), float(t[lo] * math.sin(bs[lo]))),
            (float(t[hi] * math.cos(bs[hi])), float(t[hi] * math.sin(bs[hi]))))


# ----------------------------------------------------------------------------- scenes

def _box(x0: float, y0: float, x1: float, y1: float, greys: Sequence[float], height: float,
         name: str) -> list[Surface]:
    c = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return [Surface(c[i], c[(i + 1) % 4], greys[i % len(greys)], height, f"{name}{i}")
            for i in range(4)]


def rectangular_room() -> DualScene:
    """IV-A: a rectangular flat-wall space of three wooden plates and a cement wall."""
    walls = _box(-1.6, -1.2, 2.0, 1.5, (120.0, 170.0, 140.0, 95.0), 2.5, "S")
    return DualScene("rectangular", tuple(walls), (Pose2(0.0, 0.0, 0.0),))


def table_room() -> DualScene:
    """IV-B: a closed walled space with a rectangular table inside."""
    walls = _box(-2.0, -1.6, 2.6, 2.0, (120.0, 170.0, 140.0, 95.0), 2.5, "W")
    table = _box(1.0, -0.3, 1.6, 0.9, (235.0, 30.0, 235.0, 30.0), 0.75, "T")
    return DualScene("table", tuple(walls + table), (Pose2(0.0, 0.0, 0.2),))


def merge_scene() -> DualScene:
    """IV-C: an L-shaped room with a cabinet, scanned from 7 positions."""
    outline = [(-1.0, -1.0), (6.0, -1.0), (6.0, 2.0), (3.0, 2.0), (3.0, 5.0), (-1.0, 5.0)]
    greys = (120.0, 170.0, 130.0, 175.0, 95.0, 150.0)
    walls = [Surface(outline[i], outline[(i + 1) % 6], greys[i], 2.5, f"W{i}")
             for i in range(6)]
    cabinet = _box(0.8, 2.6, 1.6, 3.2, (235.0, 30.0, 235.0, 30.0), 1.8, "C")
    positions = (Pose2(0.2, 0.0, 0.0), Pose2(1.8, 0.3, 0.2), Pose2(3.6, 0.5, -0.1),
                 Pose2(5.0, 0.6, 0.0), Pose2(1.2, 1.6, 1.2), Pose2(2.3, 2.9, 1.6),
                 Pose2(1.2, 4.2, 3.0))
    return DualScene("merge", tuple(walls + cabinet), positions)


SCENES = {"rectangular": rectangular_room, "table": table_room, "merge": merge_scene}
