"""``sonard plot map``: trajectory, covariance ellipses and map segments (figures 6.2–6.18).

Reads the result records (interfaces.md section 5). Odometry comes from an ``odom`` field of
the records when present (or from ``args.cycles``, a recorded-cycle file, when the caller
offers one). Aggregated segments are every record's lines moved to the world frame with the
record's pose (thin); the map file given by ``--map-out`` is drawn bold over them.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sonard.errors import InputFileError
from sonard.geometry.pose import Pose2
from sonard.jsonlines import load_line, numbered_lines
from sonard.maps import LineMap, load_map

_ELLIPSES = 25  # at most this many covariance ellipses along the trajectory
_CHI2_95 = 5.991  # χ²(2 dof) at 95 %: ellipse radius factor sqrt(5.991)


@dataclass(slots=True)
class _Track:
    seqs: list[int] = field(default_factory=list)
    est: list[tuple[float, float, float]] = field(default_factory=list)
    cov: list[Any] = field(default_factory=list)
    lost: list[bool] = field(default_factory=list)
    odom: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    segs: list[tuple[tuple[float, float], tuple[float, float], str]] = field(
        default_factory=list)


def _pose(d: Any, file: str, line: int, key: str) -> tuple[float, float, float]:
    try:
        return (float(d["x_m"]), float(d["y_m"]), float(d["theta_rad"]))
    except (KeyError, TypeError, ValueError):
        raise InputFileError(file, line, key, "needs numbers x_m, y_m, theta_rad") from None


def read_results(path: str | Path) -> _Track:
    """Poses, odometry and world-frame lines of a result file; bad lines name file:line."""
    name = str(path)
    tr = _Track()
    for n, raw in numbered_lines(path):
        rec = load_line(raw, name, n)
        if not isinstance(rec, dict):
            raise InputFileError(name, n, "", "a result record must be a JSON object")
        seq = rec.get("seq", n)
        if not isinstance(seq, int):
            raise InputFileError(name, n, "seq", "must be an integer")
        if isinstance(rec.get("odom"), dict):
            tr.odom[seq] = _pose(rec["odom"], name, n, "odom")
        p = rec.get("pose")
        if p is None:
            continue
        x, y, th = _pose(p, name, n, "pose")
        cov = np.asarray(p.get("cov", np.zeros((3, 3))), dtype=np.float64)
        if cov.shape != (3, 3):
            raise InputFileError(name, n, "pose.cov", "must be 3×3")
        tr.seqs.append(seq)
        tr.est.append((x, y, th))
        tr.cov.append(cov)
        tr.lost.append(bool(p.get("lost", False)))
        pose = Pose2(x, y, th)
        for k, ln in enumerate(rec.get("lines") or []):
            try:
                ends = np.array([ln["p1"], ln["p2"]], dtype=np.float64)
                method = str(ln.get("method", "?"))
            except (KeyError, TypeError, ValueError):
                raise InputFileError(name, n, f"lines.{k}", "needs p1 and p2") from None
            if ends.shape != (2, 2):
                raise InputFileError(name, n, f"lines.{k}", "p1 and p2 must be [x, y]")
            if ln.get("pseudo"):
                continue
            w = pose.to_world(ends) if ln.get("frame", "robot") == "robot" else ends
            tr.segs.append(((w[0, 0], w[0, 1]), (w[1, 0], w[1, 1]), method))
    return tr


def read_odometry(path: str | Path) -> dict[int, tuple[float, float, float]]:
    """``seq`` → odom pose from a recorded-cycle file (only those two fields are read)."""
    name = str(path)
    out: dict[int, tuple[float, float, float]] = {}
    for n, raw in numbered_lines(path):
        rec = load_line(raw, name, n)
        if isinstance(rec, dict) and isinstance(rec.get("odom"), dict):
            out[int(rec.get("seq", n))] = _pose(rec["odom"], name, n, "odom")
    return out


def _ellipse(cov: Any, k: float = math.sqrt(_CHI2_95), n: int = 48) -> np.ndarray:
    c = np.asarray(cov, dtype=np.float64)[:2, :2]
    c = 0.5 * (c + c.T)
    w, v = np.linalg.eigh(c)
    w = np.clip(w, 0.0, None)
    t = np.linspace(0.0, 2.0 * math.pi, n)
    circle = np.vstack([np.cos(t), np.sin(t)])
    return np.asarray((v @ (np.sqrt(w)[:, None] * circle) * k).T)


def render(track: _Track, out: str | Path, built: LineMap | None = None,
           prior: LineMap | None = None, title: str | None = None) -> None:
    """Draw and save the figure (PNG by the file's suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    if prior is not None:
        for s in prior.segments:
            ax.plot([s.p1[0], s.p2[0]], [s.p1[1], s.p2[1]], color="0.6", lw=3.0, alpha=0.5,
                    solid_capstyle="butt", zorder=1)
    colors = {"psc": "tab:orange", "tr": "tab:green", "laser": "tab:purple",
              "edkf": "tab:olive"}
    seen: set[str] = set()
    for p1, p2, method in track.segs:
        label = None if method in seen else f"aggregated ({method})"
        seen.add(method)
        ax.plot([p1[0], p2[0]], [p1[1], p2[1]], color=colors.get(method, "tab:gray"), lw=0.8,
                alpha=0.5, zorder=2, label=label)
    if built is not None:
        first = True
        for s in built.segments:
            ax.plot([s.p1[0], s.p2[0]], [s.p1[1], s.p2[1]], color="k", lw=2.2, zorder=4,
                    label="map segments" if first else None)
            first = False
    odo = [track.odom[q] for q in track.seqs if q in track.odom] if track.seqs else []
    if not odo and track.odom:
        odo = [track.odom[q] for q in sorted(track.odom)]
    if odo:
        o = np.array(odo)
        ax.plot(o[:, 0], o[:, 1], color="tab:red", lw=1.2, ls="--", zorder=5, label="odometry")
    if track.est:
        e = np.array(track.est)
        ax.plot(e[:, 0], e[:, 1], color="tab:blue", lw=1.5, zorder=6, label="estimate")
        lost = np.array(track.lost)
        if lost.any():
            ax.plot(e[lost, 0], e[lost, 1], "x", color="red", ms=4, zorder=7, label="lost")
        step = max(1, len(e) // _ELLIPSES)
        for k in range(0, len(e), step):
            el = _ellipse(track.cov[k]) + e[k, :2]
            ax.plot(el[:, 0], el[:, 1], color="tab:cyan", lw=0.8, zorder=6)
            ax.plot([e[k, 0], e[k, 0] + 0.15 * math.cos(e[k, 2])],
                    [e[k, 1], e[k, 1] + 0.15 * math.sin(e[k, 2])], color="tab:blue", lw=0.8)
        ax.plot(e[0, 0], e[0, 1], "o", color="tab:blue", ms=5, zorder=7)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.3)
    ax.set_title(title or "trajectory and global map (ellipses: 95 % position)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(str(out))
    plt.close(fig)


def run_map(args: argparse.Namespace) -> int:
    """Handler of ``sonard plot map RESULTS.jsonl --map-out M2 --out FIG.png``."""
    track = read_results(args.results)
    cycles = getattr(args, "cycles", None)
    if cycles:
        for q, p in read_odometry(cycles).items():
            track.odom.setdefault(q, p)
    built = load_map(args.map_out) if getattr(args, "map_out", None) else None
    prior_path = getattr(args, "map", None)
    prior = load_map(prior_path) if prior_path else None
    out = getattr(args, "out", None) or Path(str(args.results)).with_suffix(".png")
    render(track, out, built, prior, title=f"{Path(str(args.results)).name}")
    return 0
