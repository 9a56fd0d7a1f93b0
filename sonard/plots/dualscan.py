"""``sonard plot scan``: one recorded dual scan (Song & Tang Fig. 6, 7, 9).

Left: fused wall points (accepted readings), the raw single-transducer points of rejected
readings, the EDKF walls with sonar-only ends (dashed) and camera-fixed ends (solid), the
boundary bearings as rays. Right: the EDKF's (p, q) estimate reading by reading for each wall
(Fig. 6b).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.dualscan.process import process_scan
from sonard.dualscan.scanfile import iter_scans
from sonard.errors import SonardError


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run_scan(args: argparse.Namespace) -> int:
    cfg = load_config(args.config) if args.config else SonardConfig()
    setup = cfg.dual_scanner.setup()
    chosen = None
    for rec, images in iter_scans(args.scans):
        if args.seq is None or rec.seq == args.seq:
            chosen = (rec, images)
            break
    if chosen is None:
        raise SonardError(f"{args.scans}: no scan with seq {args.seq}")
    rec, images = chosen
    res = process_scan(rec, images, setup)
    plt = _pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 6))
    pts = res.fused.points()
    ax.plot(pts[:, 0], pts[:, 1], "k.", ms=3, label="fused distances")
    bad = ~res.fused.accepted & np.isfinite(rec.d1)
    th = rec.angles[bad]
    ax.plot(rec.d1[bad] * np.cos(th), rec.d1[bad] * np.sin(th), "x", color="0.6", ms=3,
            label="rejected (d1)")
    for w, s in zip(res.walls, res.sonar_walls, strict=True):
        ax.plot([s.p1[0], s.p2[0]], [s.p1[1], s.p2[1]], "--", color="tab:orange", lw=1)
        ax.plot([w.p1[0], w.p2[0]], [w.p1[1], w.p2[1]], "-", color="tab:red", lw=2)
    reach = float(np.nanmax(res.fused.d)) if np.any(res.fused.accepted) else 3.0
    for b in res.boundaries:
        ax.plot([0, reach * math.cos(b)], [0, reach * math.sin(b)], ":", color="tab:blue",
                lw=0.8)
    ax.plot([0], [0], "b+", ms=12)
    ax.set_aspect("equal")
    ax.set_title(f"scan {rec.seq}: {len(res.walls)} walls, "
                 f"rejected {res.fused.rejections()}", fontsize=8)
    ax.legend(fontsize=7)
    for k, w in enumerate(res.walls):
        ax2.plot(w.history[:, 0], label=f"p wall {k}")
        ax2.plot(w.history[:, 1], "--", label=f"q wall {k}")
    ax2.set_xlabel("reading")
    ax2.set_ylabel("estimate (1/m)")
    ax2.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    return 0
