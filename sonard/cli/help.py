"""Descriptions and ``--help`` examples of every subcommand, and the renamed options.

:func:`document` gives each parser (nested ones too) a description where its module set none
and an "examples:" epilog, so ``sonard COMMAND --help`` always says what the command does and
how it is typed. :func:`rename_old_options` accepts the old spelling of a renamed option for
one release, with a warning on stderr.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

# command path → (description, examples); a module's own description is kept
HELP: dict[str, tuple[str, tuple[str, ...]]] = {
    "run": ("", ()),  # sonard/cli/run.py documents itself
    "replay": (
        "Run recorded cycles through extraction, localisation and mapping offline; write one "
        "result record per cycle (t = the recorded time, source = replay).",
        (
            "sonard replay cycles.jsonl --config config/xr4000.toml --out results.jsonl",
            "sonard replay cycles.jsonl --config config/maid.toml --map prior.json "
            "--pose 1.0,0.5,0.0 --extractor psc,tr",
        ),
    ),
    "record": (
        "Record the cycles decoded from the serial port (serial.port of --config) into a "
        "recorded-cycle file (JSON Lines).",
        ("sonard record --config /etc/sonard/sonard.toml --out cycles.jsonl --cycles 400",),
    ),
    "import": (
        "Convert another program's log into a recorded-cycle file that replay reads.",
        ("sonard import carmen fr079.log.gz --out fr079.jsonl --truth fr079.truth.jsonl",),
    ),
    "import carmen": (
        "Convert a CARMEN log (FLASER/RLASER scans with odometry) into recorded cycles.",
        ("sonard import carmen intel.log --out intel.jsonl",),
    ),
    "import ranges": (
        "Convert a range log into recorded cycles.",
        ("sonard import ranges ranges.csv --out cycles.jsonl",),
    ),
    "import rosbag": (
        "Convert a ROS bag's scans and odometry into recorded cycles.",
        ("sonard import rosbag run.bag --out cycles.jsonl",),
    ),
    "check-config": (
        "Validate a configuration file (every key, the Zenoh endpoints and zenoh.config_file) "
        "and summarise the sensor geometry; exit 2 names the wrong key. Warns when "
        "serial.port is not set (sonard run refuses such a file) or is the emulator.",
        ("sonard check-config /etc/sonard/sonard.toml",),
    ),
    "sim": (
        "Simulate recorded cycles (echoes, odometry, optional laser) of a scenario or a map, "
        "with noise and injected faults.",
        (
            "sonard sim --scenario office --cycles 100 --out cycles.jsonl",
            "sonard sim --scenario office --pose 1.0,0.5,0.0 --noise off --fault 3:dead "
            "--out one.jsonl",
            "sonard sim --scenario office --cycles 60 --fault 5:dead --out f.jsonl "
            "--map-out office-map.json",
            "sonard replay f.jsonl --config config/xr4000.toml --map office-map.json",
        ),
    ),
    "sim-dualscan": (
        "Simulate the Song & Tang dual scanner (and camera) over a scene into a recorded "
        "dual-scan file.",
        ("sonard sim-dualscan rectangular --out scans.jsonl --noise large --seed 2",),
    ),
    "emulate": (
        "Emulate the DSP board: write serial frames of a simulated drive to a pseudo-terminal "
        "or serial device (and its odometry on Zenoh) for a daemon to read.",
        (
            "sonard emulate --pty --scenario office          # prints the pty path",
            "sonard emulate --port /dev/ttyUSB1 --rate 4 --connect tcp/127.0.0.1:7447",
        ),
    ),
    "plot": (
        "Draw a cycle's line extraction, a run's map or a dual scan (needs matplotlib: "
        "pip install 'sonard[plot]').",
        ("sonard plot cycle cycles.jsonl --seq 12 --out cycle.png",),
    ),
    "plot cycle": (
        "PSC stages and the PSC/TR/laser segments of one recorded cycle.",
        ("sonard plot cycle cycles.jsonl --seq 12 --out cycle.png --extractor psc,tr",),
    ),
    "plot map": (
        "The trajectory with covariance ellipses and the map segments of a replay.",
        (
            "sonard plot map results.jsonl --map-out built.json --cycles-file cycles.jsonl "
            "--out map.png",
        ),
    ),
    "plot scan": (
        "One recorded dual scan: fused points and the EDKF walls.",
        ("sonard plot scan scans.jsonl --seq 3 --out scan.png",),
    ),
    "watch": (
        "Print the records the daemon publishes on Zenoh, one line per sample (KEY JSON). "
        "Says where it connects and reports when nothing arrives.",
        (
            "sonard watch status -n 1 --config /etc/sonard/sonard.toml",
            "sonard watch pose safety/stop --connect tcp/192.0.2.10:7447 --robot-id maid",
        ),
    ),
    "faults": (
        "Read the fault protocol (SQLite, read-only): list, show, tail, prune.",
        ("sonard faults list --config /etc/sonard/sonard.toml --severity critical",),
    ),
    "faults list": (
        "The newest fault-protocol entries, oldest first.",
        ("sonard faults list --config /etc/sonard/sonard.toml -n 20 --kind link_lost",),
    ),
    "faults show": (
        "One fault-protocol entry with its evidence.",
        ("sonard faults show 42 --db /var/lib/sonard/faults.sqlite3",),
    ),
    "faults tail": (
        "The last entries, then (with --follow) each new one as it is committed.",
        ("sonard faults tail --follow --config /etc/sonard/sonard.toml",),
    ),
    "faults prune": (
        "Delete (or archive) entries older than a retention age; never an entry whose fault "
        "is still active (not cleared).",
        (
            "sonard faults prune --older-than-days 90 --config /etc/sonard/sonard.toml",
            "sonard faults prune --older-than-days 30 --archive old-faults.jsonl --dry-run",
        ),
    ),
}

# command path → {old option: new option}; the old spelling goes in the next release
RENAMED: dict[str, dict[str, str]] = {
    "replay": {"--reset-pose": "--pose"},
    "plot map": {"--cycles": "--cycles-file"},
    "emulate": {"--zenoh-connect": "--connect"},
}


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def walk(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
) -> list[tuple[str, argparse.ArgumentParser]]:
    """Every (command path, parser) below ``parser``."""
    out: list[tuple[str, argparse.ArgumentParser]] = []
    for name, sp in _subparsers(parser).items():
        out.append((" ".join((*path, name)), sp))
        out += walk(sp, (*path, name))
    return out


def document(parser: argparse.ArgumentParser) -> None:
    for path, sp in walk(parser):
        desc, examples = HELP.get(path, ("", ()))
        if not sp.description and desc:
            sp.description = desc
        if not sp.epilog and examples:
            sp.epilog = "examples:\n" + "\n".join(f"  {e}" for e in examples)
        sp.formatter_class = argparse.RawDescriptionHelpFormatter


def rename_old_options(argv: Sequence[str]) -> list[str]:
    """``--reset-pose X`` → ``--pose X`` (and the others of :data:`RENAMED`), with a warning."""
    words = [a for a in argv if not a.startswith("-")]
    out = list(argv)
    for path, renames in RENAMED.items():
        parts = path.split()
        if words[: len(parts)] != parts:
            continue
        for k, arg in enumerate(out):
            name, eq, value = arg.partition("=")
            if name in renames:
                out[k] = renames[name] + eq + value
                print(
                    f"sonard {path}: warning: {name} is now {renames[name]} "
                    "(the old spelling is accepted until the next release)",
                    file=sys.stderr,
                )
    return out
