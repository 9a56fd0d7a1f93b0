"""Vertical boundaries from the platform camera (Song & Tang section II-E).

1) In an active window (the band of rows about the horizon, the scanner's plane) the image
   is smoothed along the columns (a vertical edge survives, pixel noise does not), sharpened
   (I − k ∇²I), its horizontal gradient taken (Sobel) and binarised with a
   dynamic threshold (median + k·MAD of the window's gradient magnitude, at least a floor);
   a vertical edge is a run of columns where most window rows are set; its sub-pixel column
   is the parabola vertex through the peak of the run's column gradient profile.
2) Edges of two consecutive images (platform turned between them) are matched by bearing
   and polarity; a matched pair is a boundary whose direction is the mean bearing.
3) :func:`sonard.dualscan.walls.fix_ends` fixes segment end points on these directions.

numpy and scipy.ndimage only; the camera is a pinhole on the rotation axis looking along
the platform axis (image column u grows to the right, i.e. clockwise).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Camera:
    """Pinhole intrinsics (pixels), mounting height and capture plan."""

    width_px: int = 320
    height_px: int = 120
    fx_px: float = 360.0
    fy_px: float = 360.0
    cx_px: float = 159.5
    cy_px: float = 59.5
    height_m: float = 0.50  # above the floor, = the scanner's plane
    every_steps: int = 10  # one image every this many platform steps

    @property
    def hfov(self) -> float:
        return 2.0 * math.atan(0.5 * self.width_px / self.fx_px)

    def bearing(self, column: FloatArray | float, platform: float) -> FloatArray:
        """Robot-frame bearing of image column(s) taken at platform angle ``platform``."""
        out: FloatArray = platform + np.arctan((self.cx_px - np.asarray(column)) / self.fx_px)
        return out


@dataclass(frozen=True, slots=True)
class EdgeRules:
    """Parameters of the boundary detection."""

    window_half_rows: int = 12  # active window: cy ± this
    smooth_rows: int = 5  # column-wise mean over this many rows before sharpening (1 = off)
    sharpen: float = 0.5  # k of I − k ∇²I
    threshold_k: float = 3.0  # dynamic threshold: median + k·MAD
    min_contrast: float = 40.0  # floor of the threshold (Sobel units, 8-bit image)
    min_vertical: float = 0.6  # share of window rows set for a vertical edge
    match_tol_rad: float = math.radians(0.6)  # bearings of one edge in two images
    margin_px: int = 3  # columns at the image border are not trusted


@dataclass(frozen=True, slots=True)
class Edge:
    """A vertical edge in one image: sub-pixel column, polarity (+1 brighter to the right)."""

    column: float
    polarity: int
    strength: float


def active_window(image: NDArray[np.uint8], cam: Camera, rules: EdgeRules) -> FloatArray:
    """The band of rows about the horizon row cy (float copy)."""
    r0 = max(0, int(round(cam.cy_px)) - rules.window_half_rows)
    r1 = min(image.shape[0], int(round(cam.cy_px)) + rules.window_half_rows + 1)
    out: FloatArray = np.asarray(image[r0:r1], dtype=np.float64)
    return out


def vertical_edges(image: NDArray[np.uint8], cam: Camera,
                   rules: EdgeRules | None = None) -> list[Edge]:
    """Vertical edges of one image in the active window."""
    rules = rules or EdgeRules()
    win = active_window(image, cam, rules)
    if win.size == 0:
        return []
    if rules.smooth_rows > 1:  # vertical edges survive averaging along the columns; noise not
        win = ndimage.uniform_filter1d(win, size=rules.smooth_rows, axis=0, mode="nearest")
    sharp = win - rules.sharpen * ndimage.laplace(win, mode="nearest")
    gx = ndimage.sobel(sharp, axis=1, mode="nearest")
    mag = np.abs(gx)
    # dynamic threshold from the window's own gradient statistics; median and MAD, so that a
    # few strong edges do not raise it over the weak ones
    med = float(np.median(mag))
    mad = 1.4826 * float(np.median(np.abs(mag - med)))
    thr = max(med + rules.threshold_k * mad, rules.min_contrast)
    binary = mag > thr
    share = binary.mean(axis=0)
    cols = share >= rules.min_vertical
    cols[: rules.margin_px] = False
    cols[len(cols) - rules.margin_px:] = False
    labels, n = ndimage.label(cols)
    if n == 0:
        return []
    # sub-pixel column: parabola through the peak of the column profile of the (unsharpened)
    # horizontal gradient inside each run; sharpening's side lobes would bias a centroid
    profile = ndimage.sobel(win, axis=1, mode="nearest").sum(axis=0)
    weight = np.where(binary, mag, 0.0).sum(axis=0)
    idx = np.arange(1, n + 1)
    peaks = ndimage.maximum_position(np.abs(profile), labels, idx)
    edges = []
    for (j,), s_max in zip(peaks, ndimage.maximum(weight, labels, idx), strict=True):
        j = int(j)
        c = float(j)
        if 0 < j < profile.size - 1:
            a, b, d = abs(profile[j - 1]), abs(profile[j]), abs(profile[j + 1])
            den = a - 2.0 * b + d
            if den < 0.0:
                c = j + 0.5 * (a - d) / den
        edges.append(Edge(c, int(np.sign(profile[j])), float(s_max) / win.shape[0]))
    return edges


def _wrap(a: FloatArray) -> FloatArray:
    out: FloatArray = np.remainder(a + np.pi, 2.0 * np.pi) - np.pi
    return out


def match_boundaries(images: Sequence[tuple[float, NDArray[np.uint8]]], cam: Camera,
                     rules: EdgeRules | None = None, closed: bool = True) -> FloatArray:
    """Boundary bearings (robot frame) from edges matched in consecutive images.

    ``images``: (platform angle, image) in capture order; ``closed``: the last image is
    followed by the first (a full 360° scan). Returns sorted unique bearings in (−π, π].
    """
    rules = rules or EdgeRules()
    per = [(ang, vertical_edges(img, cam, rules)) for ang, img in images]
    found: list[float] = []
    pairs = list(zip(per[:-1], per[1:], strict=True))
    if closed and len(per) > 2:
        pairs.append((per[-1], per[0]))
    for (a0, e0), (a1, e1) in pairs:
        if not e0 or not e1:
            continue
        b0 = cam.bearing(np.array([e.column for e in e0]), a0)
        b1 = cam.bearing(np.array([e.column for e in e1]), a1)
        p0 = np.array([e.polarity for e in e0])
        p1 = np.array([e.polarity for e in e1])
        diff = np.abs(_wrap(b0[:, None] - b1[None, :]))
        diff[p0[:, None] != p1[None, :]] = np.inf
        for i in range(diff.shape[0]):
            j = int(np.argmin(diff[i]))
            if diff[i, j] < rules.match_tol_rad and int(np.argmin(diff[:, j])) == i:
                found.append(float(b0[i] + 0.5 * _wrap(np.array(b1[j] - b0[i]))))
    if not found:
        return np.zeros(0)
    b = np.sort(_wrap(np.array(found)))
    # one boundary matched in several image pairs: average within the tolerance
    groups = np.concatenate([[0], np.cumsum(np.diff(b) > rules.match_tol_rad)])
    if b.size > 1 and abs(float(_wrap(np.array(b[0] - b[-1])))) < rules.match_tol_rad:
        groups[groups == groups[-1]] = 0
    out = []
    for gi in np.unique(groups):
        m = b[groups == gi]
        ref = m[0]
        out.append(float(ref + np.mean(_wrap(m - ref))))
    res: FloatArray = np.sort(_wrap(np.array(out)))
    return res
