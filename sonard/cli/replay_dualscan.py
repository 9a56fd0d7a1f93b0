"""``sonard replay`` of a recorded dual-scan file (Song & Tang; docs/song-tang.md)."""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from sonard.config.model import SonardConfig
from sonard.dualscan.process import process_scan
from sonard.dualscan.scanfile import iter_scans
from sonard.errors import SonardError
from sonard.geometry.pose import Pose2
from sonard.localization.types import PoseEstimate
from sonard.mapping.global_map import GlobalMap
from sonard.maps import load_map, write_map

# the scanning positions are given (the paper's experiments): a tight, fixed pose covariance
POSE_COV = np.diag([1e-6, 1e-6, 1e-8])


def run_dualscan(args: argparse.Namespace, cfg: SonardConfig) -> int:
    """One result record per scan; the walls of all scans fused into the global map."""
    if getattr(args, "extractor", None) not in (None, "edkf"):
        raise SonardError("--extractor: a dual-scan file has only the edkf method")
    setup = cfg.dual_scanner.setup()
    gm = (GlobalMap.from_line_map(load_map(args.map), cfg.mapping) if args.map
          else GlobalMap(cfg.mapping))
    start: Pose2 | None = None
    if args.reset_pose:
        from sonard.cli.replay import _parse_pose

        start = _parse_pose(args.reset_pose)
    out = open(args.out, "w", encoding="utf-8") if args.out else None  # noqa: SIM115
    n = walls = 0
    rejected = {"range": 0, "pair": 0, "incidence": 0, "accepted": 0}
    began = time.monotonic()
    try:
        for rec, images in iter_scans(args.cycles):
            res = process_scan(rec, images, setup)
            pose = rec.pose or start or Pose2(0.0, 0.0, 0.0)
            pose_rec = {"x_m": pose.x, "y_m": pose.y, "theta_rad": pose.theta,
                        "cov": POSE_COV.tolist(), "lost": False}
            if out is not None:
                out.write(json.dumps(res.record(rec.seq, rec.t, pose_rec),
                                     separators=(",", ":")) + "\n")
            if not args.no_localize:
                gm.integrate(PoseEstimate(pose, POSE_COV),
                             [w.as_extracted() for w in res.walls], rec.t)
            n += 1
            walls += len(res.walls)
            for k, v in res.fused.rejections().items():
                rejected[k] += v
    finally:
        if out is not None:
            out.close()
    gm.consolidate()
    if args.map_out:
        write_map(args.map_out, gm.to_line_map())
    if not args.quiet:
        print(f"sonard replay: {n} dual scans in {time.monotonic() - began:.1f} s, "
              f"{walls} edkf walls, readings accepted {rejected['accepted']}, rejected by "
              f"range {rejected['range']}, pair {rejected['pair']}, incidence "
              f"{rejected['incidence']}; map {len(gm.published())} segments", file=sys.stderr)
    return 0
