"""``sonard plot``: figures from recorded cycles and result files (matplotlib, optional extra).

sonard plot cycle CYCLES.jsonl --config C --seq N --out FIG.png   # PSC stages, segments
sonard plot map RESULTS.jsonl --map-out M2 --out FIG.png          # trajectory and map
sonard plot scan SCANS.jsonl --seq N --out FIG.png                # a dual scan (Song & Tang)
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from typing import Any

EXIT_BAD_INPUT = 2


def add_parser(sub: Any) -> None:
    p = sub.add_parser("plot", help="draw a cycle's line extraction or a run's map (matplotlib)")
    kinds = p.add_subparsers(dest="plot_kind", metavar="KIND")
    c = kinds.add_parser("cycle", help="PSC stages and PSC/TR/laser segments of one cycle")
    c.add_argument("cycles", metavar="CYCLES.jsonl", help="recorded cycle file")
    c.add_argument("--config", default=None, help="TOML configuration (default: built-in)")
    c.add_argument("--seq", type=int, default=None, help="cycle seq (default: the first)")
    c.add_argument("--out", required=True, help="figure file (.png, .svg, .pdf)")
    c.add_argument("--extractor", default="psc,tr,laser", help="methods drawn (default all)")
    c.set_defaults(handler=run, plot_run="cycle")
    m = kinds.add_parser("map", help="trajectory, covariance ellipses and map segments")
    m.add_argument("results", metavar="RESULTS.jsonl", help="result records of sonard replay")
    m.add_argument("--map-out", dest="map_out", default=None, help="map written by the run")
    m.add_argument("--map", default=None, help="prior map drawn for comparison")
    m.add_argument("--cycles-file", dest="cycles", default=None,
                   help="recorded cycles for the odometry track (was --cycles)")
    m.add_argument("--out", default=None, help="figure file (default RESULTS.png)")
    m.set_defaults(handler=run, plot_run="map")
    s = kinds.add_parser("scan", help="one recorded dual scan: fused points, EDKF walls, "
                         "camera boundaries (Song & Tang)")
    s.add_argument("scans", metavar="SCANS.jsonl", help="recorded dual-scan file")
    s.add_argument("--config", default=None, help="TOML configuration (default: built-in)")
    s.add_argument("--seq", type=int, default=None, help="scan seq (default: the first)")
    s.add_argument("--out", required=True, help="figure file (.png, .svg, .pdf)")
    s.set_defaults(handler=run, plot_run="scan")
    p.set_defaults(handler=run, plot_run=None)


def run(args: argparse.Namespace) -> int:
    kind = getattr(args, "plot_run", None)
    if kind is None:
        print("sonard plot: choose a kind: cycle, map or scan (see sonard plot --help)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    if importlib.util.find_spec("matplotlib") is None:
        print(
            "sonard plot: matplotlib is not installed; install the plot extra "
            "(pip install 'sonard[plot]')",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if kind == "scan":
        from sonard.plots.dualscan import run_scan

        return run_scan(args)
    if kind == "cycle":
        from sonard.plots.cycle import run_cycle

        return run_cycle(args)
    from sonard.plots.map import run_map  # written by the mapping side

    code: int = run_map(args)
    return code
