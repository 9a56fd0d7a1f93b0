"""``sonard watch [KEYS…]``: print the records the daemon publishes (operators, controllers).

KEYS are short names (``pose``, ``faults``, ``safety/stop``) or full key expressions
(containing ``/`` after ``sonard/``); default: every key of the robot. One line per sample:
``<key> <JSON>``, or the JSON alone with ``--json``. Connects to the daemon at ``--connect``
(default ``tcp/127.0.0.1:7447``) without listening itself.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys
from typing import Any

from sonard.bus.keys import Keys
from sonard.bus.pubsub import Subscription
from sonard.bus.session import listen_endpoints, open_session
from sonard.config.daemon import ZenohConfig
from sonard.config.load import load_config


def add_parser(sub: Any) -> None:
    p = sub.add_parser("watch", help="print the records published on Zenoh")
    p.add_argument("keys", nargs="*", metavar="KEY", help="e.g. pose faults (default: all)")
    p.add_argument("--connect", action="append", help="Zenoh endpoint (repeatable)")
    p.add_argument("--config", help="sonard configuration (robot_id, [zenoh] config_file)")
    p.add_argument("--robot-id", help="robot id of the key prefix (default from --config)")
    p.add_argument("--json", action="store_true", help="print the JSON only")
    p.add_argument("-n", "--count", type=int, default=0, help="stop after N samples")
    p.add_argument(
        "--wait-s",
        type=float,
        default=5.0,
        help="report on stderr when nothing arrived after this many seconds (default 5; "
        "watch keeps waiting)",
    )
    p.set_defaults(handler=run)


def _no_publisher(session: Any, endpoints: list[str], selectors: list[str], wait: float) -> str:
    """The stderr line when nothing arrived after ``wait`` s: is anybody at the endpoint?"""
    peers: list[Any] = []
    with contextlib.suppress(Exception):
        peers = list(session.info.peers_zid()) + list(session.info.routers_zid())
    where = ", ".join(endpoints)
    if not peers:
        why = f"nothing answers at {where} (is sonard run listening there?)"
    else:
        why = f"connected to {where}, but nobody publishes {' '.join(selectors)} (robot id?)"
    return f"sonard watch: no publisher after {wait:g} s: {why}; still waiting"


def _selectors(keys: Keys, names: list[str]) -> list[str]:
    if not names:
        return [keys.all]
    return [n if n.startswith("sonard/") else keys.key(n) for n in names]


def _line(keys: Keys, key: str, payload: bytes, as_json: bool) -> str:
    try:
        text = json.dumps(json.loads(payload.decode("utf-8")), separators=(",", ":"))
    except ValueError:
        text = json.dumps({"undecodable": payload.decode("utf-8", "replace")})
    return text if as_json else f"{keys.name_of(key)} {text}"


async def _watch(args: argparse.Namespace) -> int:
    cfg = load_config(args.config) if args.config else None
    robot = args.robot_id or (cfg.daemon.robot_id if cfg is not None else "robot")
    keys = Keys(robot)
    zc = ZenohConfig(
        mode="peer",
        listen=[],
        connect=args.connect
        or (
            listen_endpoints(cfg.zenoh) if cfg is not None else ["tcp/127.0.0.1:7447"]
        ),
        config_file=cfg.zenoh.config_file if cfg is not None else "",
    )
    selectors = _selectors(keys, args.keys)
    print(f"sonard watch: connecting to {', '.join(zc.connect)}; keys {' '.join(selectors)}",
          file=sys.stderr, flush=True)
    session = open_session(zc)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    seen = 0
    subs = [Subscription(session, sel).open() for sel in selectors]
    queue: asyncio.Queue[tuple[str, bytes]] = asyncio.Queue()

    async def pump(sub: Subscription) -> None:
        async for r in sub:
            await queue.put((r.key, r.payload))

    pumps = [asyncio.create_task(pump(s)) for s in subs]
    stopper = asyncio.create_task(stop.wait())
    reported = False
    try:
        while not stop.is_set():
            getter = asyncio.create_task(queue.get())
            wait = None if seen or reported or args.wait_s <= 0 else args.wait_s
            done, _ = await asyncio.wait(
                {getter, stopper}, timeout=wait, return_when=asyncio.FIRST_COMPLETED
            )
            if not done:  # nothing yet after --wait-s
                getter.cancel()
                reported = True
                print(_no_publisher(session, zc.connect, selectors, args.wait_s),
                      file=sys.stderr, flush=True)
                continue
            if getter not in done:
                getter.cancel()
                break
            key, payload = getter.result()
            try:
                print(_line(keys, key, payload, args.json), flush=True)
            except BrokenPipeError:
                break
            seen += 1
            if args.count and seen >= args.count:
                break
    finally:
        for t in (*pumps, stopper):
            t.cancel()
        for s in subs:
            s.close()
        with contextlib.suppress(Exception):
            session.close()  # type: ignore[no-untyped-call]
    return 0


def run(args: argparse.Namespace) -> int:
    try:
        return asyncio.run(_watch(args))
    except BrokenPipeError:
        with contextlib.suppress(Exception):
            sys.stdout.close()
        return 0
