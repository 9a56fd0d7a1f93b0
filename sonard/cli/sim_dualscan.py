"""``sonard sim-dualscan``: simulate Song & Tang dual scans into a recorded dual-scan file."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from sonard.config import load_config
from sonard.config.model import SonardConfig
from sonard.dualscan.scanfile import write_scans
from sonard.sim.dualscan import SCENES, ScanNoise, as_record, simulate_scan

NOISE = {"default": ScanNoise(), "large": ScanNoise(0.015, 0.6, 8.0),
         "off": ScanNoise(0.0, 0.0, 0.0)}


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "sim-dualscan", help="simulate dual ultrasonic scans and camera images (Song & Tang)",
        description="One 360° scan per scanning position of a scene (rectangular: IV-A, "
        "table: IV-B, merge: the 7 positions of IV-C) into a recorded dual-scan file "
        "(interfaces.md section 8), images as PGM files beside it.")
    p.add_argument("scene", choices=sorted(SCENES), help="scene of the paper's experiments")
    p.add_argument("--out", required=True, help="dual-scan file to write (JSON Lines)")
    p.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    p.add_argument("--noise", choices=sorted(NOISE), default="default",
                   help="default: σ 5 mm, large: σ 15 mm, off")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--no-camera", action="store_true", help="no images")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config) if args.config else SonardConfig()
    setup = cfg.dual_scanner.setup()
    scene = SCENES[args.scene]()
    rng = np.random.default_rng(args.seed)
    cam = None if args.no_camera else setup.camera
    scans = []
    for n, pose in enumerate(scene.positions):
        sim = simulate_scan(scene, pose, setup.scanner, NOISE[args.noise], rng, cam)
        scans.append(as_record(sim, n, float(n), stem=args.out.rsplit("/", 1)[-1]
                               .removesuffix(".jsonl")))
    write_scans(args.out, scans)
    print(f"sonard sim-dualscan: {len(scans)} scans of {args.scene} to {args.out}",
          file=sys.stderr)
    return 0
