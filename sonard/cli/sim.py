"""``sonard sim``: simulate cycles of a scenario or map into a recorded-cycle file."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from sonard.config import load_config
from sonard.cycles.jsonl import cycle_to_json
from sonard.errors import ConfigError, SonardError
from sonard.geometry.pose import Pose2
from sonard.maps.mapfile import load_map, write_map
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import RESERVED_PATHS, Scenario, load_scenario, map_scenario
from sonard.sim.simulator import Simulator


def add_parser(sub: Any) -> None:
    p = sub.add_parser("sim", help="simulate echo cycles of a scenario or map")
    p.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--map", help="map file (static pose)")
    src.add_argument("--scenario", help="scenario name in config/scenarios/ or a file")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--pose", help="static robot pose x,y,theta (m, m, rad)")
    where.add_argument(
        "--path", metavar="NAME",
        help="path to follow: static, locations, drive (default) or another drive of the "
        "scenario (paths.drives, e.g. tour for office)",
    )
    p.add_argument("--cycles", type=int, default=1, help="number of cycles (default 1)")
    p.add_argument("--cycles-per-location", type=int, help="with --path locations")
    p.add_argument("--noise", choices=["on", "off"], help="measurement noise (default: config)")
    p.add_argument("--seed", type=int, help="random seed (default: config sim.seed)")
    p.add_argument(
        "--fault", action="append", default=[], metavar="SENSOR:KIND[:PARAM]",
        help="inject a sensor fault (dead, disconnected, covered, hallucinating, "
        "miscalibrated, squinting, intermittent); repeatable",
    )
    p.add_argument("--laser", action="store_true", help="add a simulated laser scan")
    p.add_argument("--out", required=True, help="recorded-cycle file to write (- = stdout)")
    p.add_argument("--truth", help="JSON Lines file of the true poses")
    p.add_argument(
        "--map-out",
        help="write the scene's map (the truth) as a map file: the prior map for "
        "`sonard replay --map`",
    )
    p.set_defaults(handler=run)


def parse_pose(text: str) -> Pose2:
    try:
        x, y, th = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError("--pose", "pose", f"{text!r} is not x,y,theta") from None
    return Pose2(x, y, th)


def check_path(scenario: Scenario, path: str | None) -> None:
    """``--path`` must name one of the scenario's paths (static, locations, drive fall back)."""
    if path is None or path in RESERVED_PATHS or path in scenario.path_names:
        return
    raise ConfigError(
        "--path", "path",
        f"scenario {scenario.name} has no path {path!r} "
        f"(choose from: {', '.join(scenario.path_names)})",
    )


def build_simulator(args: argparse.Namespace, laser: bool) -> Simulator:
    cfg = load_config(args.config)
    if getattr(args, "map", None):
        pose = parse_pose(args.pose) if getattr(args, "pose", None) else None
        scenario: Scenario = map_scenario(load_map(args.map), start=pose)
    else:
        scenario = load_scenario(args.scenario or cfg.sim.scenario)
    try:
        faults = FaultSet.parse([*cfg.sim.faults, *args.fault], cfg.sensors.sensor_count)
    except ValueError as e:
        raise ConfigError("--fault", "fault", str(e)) from None
    check_path(scenario, getattr(args, "path", None))
    noise = None if args.noise is None else args.noise == "on"
    pose = parse_pose(args.pose) if getattr(args, "pose", None) else None
    return Simulator(
        cfg, scenario, noise=noise, faults=faults, seed=args.seed,
        path=getattr(args, "path", None), pose=pose, laser=laser,
        cycles_per_location=getattr(args, "cycles_per_location", None),
    )


def run(args: argparse.Namespace) -> int:
    if args.cycles < 0:
        raise ConfigError("--cycles", "cycles", f"{args.cycles} is negative")
    sim = build_simulator(args, args.laser)
    if args.map_out:
        try:
            write_map(args.map_out, sim.scenario.map)
        except OSError as e:
            raise SonardError(f"--map-out: {args.map_out}: {e.strerror or e}") from None
    if sim.faults.link:
        print("sonard sim: link faults act in the emulator only (ignored)", file=sys.stderr)
    out = sys.stdout if args.out == "-" else open(args.out, "w", encoding="utf-8")  # noqa: SIM115
    truth = open(args.truth, "w", encoding="utf-8") if args.truth else None  # noqa: SIM115
    t0 = time.monotonic()
    last = 0.0
    tty = sys.stderr.isatty()
    try:
        for seq in range(args.cycles):
            sc = sim.cycle(seq)
            out.write(cycle_to_json(sc.cycle) + "\n")
            if truth is not None:
                rec = {"seq": seq, "t": sc.cycle.t, "x_m": sc.truth.x, "y_m": sc.truth.y,
                       "theta_rad": sc.truth.theta}
                truth.write(json.dumps(rec) + "\n")
            now = time.monotonic()
            if tty and (now - last > 0.2 or seq + 1 == args.cycles):
                last = now
                print(f"\rsonard sim: {seq + 1}/{args.cycles} cycles", end="", file=sys.stderr)
            elif not tty and now - last > 5.0:
                last = now
                print(f"sonard sim: {seq + 1}/{args.cycles} cycles", file=sys.stderr)
    finally:
        if out is not sys.stdout:
            out.close()
        if truth is not None:
            truth.close()
    if tty:
        print(file=sys.stderr)
    print(
        f"sonard sim: {args.cycles} cycles of {sim.scenario.name} ({sim.path}) in "
        f"{time.monotonic() - t0:.2f} s -> {args.out}",
        file=sys.stderr,
    )
    return 0
