"""The queryables ``map``, ``faults`` and ``pose/reset``. They are called on Zenoh threads:
they read snapshots and hand work to the event loop.

Every parameter is validated: an unknown or bad one is answered with
``{"error": "<key>: parameter <name>=<value>: <reason>"}`` (an error reply), never ignored.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any, cast

from pydantic import ValidationError

from sonard.bus.payloads import PoseResetMsg
from sonard.bus.pubsub import declare_json_queryable
from sonard.daemon.state import DaemonState, pose_record
from sonard.geometry.pose import Pose2

log = logging.getLogger("sonard.daemon")


def declare(st: DaemonState) -> list[Any]:
    assert st.session is not None
    s, k = st.session, st.keys
    return [
        declare_json_queryable(s, k.map, lambda p, b: q_map(st, p, b)),
        declare_json_queryable(s, k.faults, lambda p, b: q_faults(st, p, b)),
        declare_json_queryable(s, k.pose_reset, lambda p, b: q_pose_reset(st, p, b)),
    ]


class BadQuery(ValueError):
    """A query parameter is wrong; the reply is ``{"error": "<key>: parameter …"}``."""


Converter = Callable[[str], Any]


def _int(lo: int, hi: int | None = None) -> Converter:
    def conv(v: str) -> int:
        n = int(v)
        if n < lo or (hi is not None and n > hi):
            raise ValueError(f"not in {lo}..{hi if hi is not None else '∞'}")
        return n

    return conv


def _finite(v: str) -> float:
    x = float(v)
    if not math.isfinite(x):
        raise ValueError("not a finite number")
    return x


def _choice(*allowed: str) -> Converter:
    def conv(v: str) -> str:
        if v not in allowed:
            raise ValueError(f"not one of {', '.join(allowed)}")
        return v

    return conv


def _nonempty(v: str) -> str:
    if not v:
        raise ValueError("empty")
    return v


def parse_params(
    where: str, params: dict[str, str], known: dict[str, Converter]
) -> dict[str, Any]:
    """The parameters converted, or :class:`BadQuery` naming the first bad one."""
    for k in params:
        if k not in known:
            names = ", ".join(known) or "none"
            raise BadQuery(f"{where}: unknown parameter {k!r} (known: {names})")
    out: dict[str, Any] = {}
    for k, conv in known.items():
        if k in params:
            try:
                out[k] = conv(params[k])
            except ValueError as e:
                reason = str(e).split(":")[0] if "invalid literal" in str(e) else str(e)
                raise BadQuery(f"{where}: parameter {k}={params[k]!r}: {reason}") from None
    return out


def q_map(st: DaemonState, params: dict[str, str], body: bytes | None) -> Any:
    parse_params("map", params, {})
    return st.map_snapshot


MAX_LIMIT = 10_000


def q_faults(st: DaemonState, params: dict[str, str], body: bytes | None) -> Any:
    """``faults?limit=N;after_id=ID;since_t=T;severity=S;kind=K;sensor=I`` (all optional)."""
    assert st.faultlog is not None
    p = parse_params(
        "faults",
        params,
        {
            "limit": _int(1, MAX_LIMIT),
            "after_id": _int(0),
            "since_t": _finite,
            "severity": _choice("critical", "warning", "cleared"),
            "kind": _nonempty,
            "sensor": _int(0, st.cfg.sensors.ring().count - 1),
        },
    )
    limit = p.get("limit", 100)
    sensor = p.get("sensor")
    entries = st.faultlog.history(
        limit=MAX_LIMIT if sensor is not None else limit,
        after_id=p.get("after_id", 0),
        since_t=p.get("since_t"),
        severity=p.get("severity"),
        kind=p.get("kind"),
    )
    records = [e.as_record() for e in entries]
    if sensor is not None:
        records = [r for r in records if sensor in cast(list[int], r["sensors"])][-limit:]
    return records


def q_pose_reset(st: DaemonState, params: dict[str, str], body: bytes | None) -> Any:
    """``get sonard/<id>/pose/reset`` with a JSON body {"x_m", "y_m", "theta_rad"} or the
    same as selector parameters: restart the filter at that world pose. With no pose (no
    body or ``{}``, no parameters): relocalise against the prior map."""
    if not (body or b"").strip(b" \t\r\n{}") and not params:
        return _relocalise(st)
    try:
        if body:
            parse_params("pose/reset", params, {})
            m = PoseResetMsg.model_validate_json(body)
        else:
            p = parse_params(
                "pose/reset", params, {"x_m": _finite, "y_m": _finite, "theta_rad": _finite}
            )
            m = PoseResetMsg.model_validate(p)
    except ValidationError as e:
        err = e.errors()[0]
        name = ".".join(str(x) for x in err["loc"]) or "body"
        raise BadQuery(f"pose/reset: parameter {name}: {err['msg']}") from None
    pose = Pose2(m.x_m, m.y_m, m.theta_rad)
    loop = st.loop
    assert loop is not None
    assert st.processor is not None
    proc = st.processor
    loop.call_soon_threadsafe(lambda: loop.run_in_executor(st.executor, proc.reset_pose, pose))
    log.info("pose reset requested", extra=pose_record(pose))
    return {"ok": True, "pose": pose_record(pose)}


def _relocalise(st: DaemonState) -> Any:
    assert st.processor is not None
    proc = st.processor
    if proc.prior is None or proc.localizer is None:
        raise BadQuery("pose/reset: no pose given and no prior map to relocalise against")
    loop = st.loop
    assert loop is not None
    loop.call_soon_threadsafe(lambda: loop.run_in_executor(st.executor, proc.relocalise))
    log.info("relocalisation requested")
    return {"ok": True, "relocalising": True}
