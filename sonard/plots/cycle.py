"""``sonard plot cycle``: one cycle's PSC stages and extracted segments (figures 4.11–4.20, 4.30).

Six panels: the workspace (sensors, echo arcs as circles and ellipses, their discretisation
points, laser samples, PSC / TR / laser segments with the perpendicular reflection lines of
the contributing sensors), the Hough-transformed points, the occupancy grid A, the filtered
grid B with the threshold contour, and the clusters with their centres.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from sonard.config.extraction import ExtractionConfig
from sonard.config.load import load_config
from sonard.cycles.jsonl import iter_cycles
from sonard.cycles.model import Cycle
from sonard.errors import InputFileError, SonardError
from sonard.extraction import echo_set, extract
from sonard.extraction.endpoints import perpendicular_feet, point_at
from sonard.extraction.psc import discretise_arcs, psc_stages
from sonard.extraction.types import ExtractedLine
from sonard.geometry.ring import SensorRing

EXIT_BAD_INPUT = 2
_COLOURS = {"psc": "tab:red", "tr": "tab:blue", "laser": "0.35"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def find_cycle(path: str | Path, sensor_count: int, seq: int | None) -> Cycle:
    """The cycle with ``seq`` (the first one when ``seq`` is None) of a recorded file."""
    for cycle in iter_cycles(path, sensor_count):
        if seq is None or cycle.seq == seq:
            return cycle
    what = "no cycles" if seq is None else f"no cycle with seq {seq}"
    raise InputFileError(str(path), None, "seq", what)


def plot_cycle(
    cycle: Cycle,
    ring: SensorRing,
    cfg: ExtractionConfig,
    out: str | Path,
    methods: tuple[str, ...] = ("psc", "tr", "laser"),
    title: str = "",
) -> list[ExtractedLine]:
    """Draw one cycle to ``out`` (PNG, SVG, PDF by suffix); returns the lines drawn."""
    plt = _pyplot()
    echoes = echo_set(cycle, ring, cfg)
    stages = psc_stages(echoes, ring, cfg.psc)
    lines: list[ExtractedLine] = list(stages.lines) if "psc" in methods else []
    others = tuple(m for m in methods if m != "psc")
    if others:
        lines += extract(cycle, ring, cfg, others)

    fig, axes = plt.subplots(2, 3, figsize=(18, 11.5))
    ws, hough, ga, gb, cl, seg = axes.ravel()
    _workspace(ws, cycle, ring, echoes, stages, lines, detail=False)
    ws.set_title(f"echo arcs and points (np = {cfg.psc.points_per_arc}), extracted segments")
    _workspace(seg, cycle, ring, echoes, stages, lines, detail=True)
    seg.set_title("segments from the outermost perpendicular reflection lines")

    rho, theta = stages.arcs.rho.ravel(), stages.arcs.theta.ravel()
    r_max = stages.rho_step * cfg.psc.rho_bins
    extent = (-math.pi, math.pi, 0.0, r_max)
    hough.scatter(theta, rho, s=4, c="k")
    hough.set_title("Hough transformed potential reflecting lines")
    ga.imshow(stages.grid_a, origin="lower", aspect="auto", extent=extent, cmap="Greys")
    ga.set_title(f"occupancy grid A ({cfg.psc.rho_bins} × {cfg.psc.theta_bins})")
    im = gb.imshow(stages.grid_b, origin="lower", aspect="auto", extent=extent, cmap="viridis")
    fig.colorbar(im, ax=gb, fraction=0.046)
    if stages.grid_b.max() >= cfg.psc.threshold:
        tc = -math.pi + (np.arange(cfg.psc.theta_bins) + 0.5) * stages.theta_step
        rc = (np.arange(cfg.psc.rho_bins) + 0.5) * stages.rho_step
        gb.contour(tc, rc, stages.grid_b, levels=[cfg.psc.threshold], colors="w", linewidths=1)
    gb.set_title(
        f"filtered grid B ({cfg.psc.fir_size}×{cfg.psc.fir_size} FIR, fc/fN = "
        f"{cfg.psc.fir_cutoff}), threshold {cfg.psc.threshold}"
    )
    masked = np.ma.masked_equal(stages.labels, 0)
    cl.imshow(masked, origin="lower", aspect="auto", extent=extent, cmap="tab20", alpha=0.35)
    member = stages.point_cluster.ravel()
    cl.scatter(theta[member < 0], rho[member < 0], s=2, c="0.7")
    cl.scatter(theta[member >= 0], rho[member >= 0], s=5, c=member[member >= 0], cmap="tab10")
    for ln in stages.lines:
        cl.plot(ln.line.theta, ln.line.rho, "r+", ms=14, mew=2)
    cl.set_title(f"clusters and centres ({len(stages.lines)} lines)")
    for ax in (hough, ga, gb, cl):
        ax.set_xlim(-math.pi, math.pi)
        ax.set_ylim(0.0, r_max)
        ax.set_xlabel("θ / rad")
        ax.set_ylabel("ρ / m")
    fig.suptitle(title or f"cycle {cycle.seq}: {echoes.count} echoes")
    fig.tight_layout()
    fig.savefig(str(out), dpi=90)
    plt.close(fig)
    return lines


def _workspace(
    ax: Any,
    cycle: Cycle,
    ring: SensorRing,
    echoes: Any,
    stages: Any,
    lines: list[ExtractedLine],
    detail: bool,
) -> None:
    pos, head = ring.positions, ring.headings
    if cycle.laser is not None:
        pts = cycle.laser.points()
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, c="0.6", zorder=1)
    if not detail:
        dense = discretise_arcs(echoes, ring, 41).points
        for e in range(echoes.count):
            style = "-" if echoes.tx[e] == echoes.rx[e] else "--"
            ax.plot(dense[e, :, 0], dense[e, :, 1], style, lw=0.6, c="tab:green", zorder=2)
        p = stages.arcs.points
        ax.plot(p[..., 0].ravel(), p[..., 1].ravel(), ".", ms=2.5, c="k", zorder=3)
    ax.plot(pos[:, 0], pos[:, 1], "o", ms=3, c="k")
    ax.quiver(pos[:, 0], pos[:, 1], np.cos(head), np.sin(head), scale=25, width=0.003)
    for i, (x, y) in enumerate(pos):
        ax.annotate(
            str(i),
            (x, y),
            fontsize=6,
            xytext=(3 * math.cos(head[i]), 3 * math.sin(head[i])),
            textcoords="offset points",
        )
    for ln in lines:
        colour = _COLOURS.get(ln.method, "m")
        style = ":" if ln.pseudo else "-"
        width = 1.0 if ln.method == "laser" else 2.5
        ax.plot([ln.p1[0], ln.p2[0]], [ln.p1[1], ln.p2[1]], style, c=colour, lw=width, zorder=4)
        if detail and ln.method != "laser":
            rows = [
                k
                for k in range(echoes.count)
                if (int(echoes.tx[k]), int(echoes.rx[k])) in set(ln.paths)
            ]
            origins = echoes.origin[rows]
            for o, t in zip(origins, perpendicular_feet(ln.line, origins), strict=True):
                foot = point_at(ln.line, float(t))
                ax.plot([o[0], foot[0]], [o[1], foot[1]], "--", lw=0.5, c=colour, zorder=3)
    for m, c in _COLOURS.items():
        ax.plot([], [], c=c, lw=2, label=m)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    reach = ring.range_max + float(np.max(np.hypot(pos[:, 0], pos[:, 1])))
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_xlabel("x / m")
    ax.set_ylabel("y / m")
    ax.grid(True, lw=0.3)


def run_cycle(args: argparse.Namespace) -> int:
    """Handler of ``sonard plot cycle CYCLES.jsonl --config C --seq N --out FIG.png``."""
    cfg = load_config(args.config)
    ring = cfg.sensors.ring()
    cycle = find_cycle(args.cycles, ring.count, args.seq)
    methods = tuple(m.strip() for m in args.extractor.split(",") if m.strip())
    bad = [m for m in methods if m not in ("psc", "tr", "laser")]
    if bad:
        raise SonardError(f"--extractor: unknown extractor {bad[0]!r} (known: psc, tr, laser)")
    lines = plot_cycle(
        cycle,
        ring,
        cfg.extraction,
        args.out,
        methods,
        title=f"{Path(args.cycles).name} seq {cycle.seq}",
    )
    counts = {m: sum(ln.method == m for ln in lines) for m in methods}
    print(f"wrote {args.out}: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    return 0
