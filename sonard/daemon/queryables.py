"""The queryables ``map``, ``faults`` and ``pose/reset``. They are called on Zenoh threads:
they read snapshots and hand work to the event loop."""

from __future__ import annotations

import logging
from typing import Any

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


def q_map(st: DaemonState, params: dict[str, str], body: bytes | None) -> Any:
    return st.map_snapshot


def q_faults(st: DaemonState, params: dict[str, str], body: bytes | None) -> Any:
    assert st.faultlog is not None
    entries = st.faultlog.history(
        limit=int(params.get("limit", "100")),
        after_id=int(params.get("after_id", "0")),
        since_t=float(params["since_t"]) if "since_t" in params else None,
        severity=params.get("severity") or None,
        kind=params.get("kind") or None,
    )
    return [e.as_record() for e in entries]


def q_pose_reset(st: DaemonState, params: dict[str, str], body: bytes | None) -> Any:
    """``get sonard/<id>/pose/reset`` with a JSON body {"x_m", "y_m", "theta_rad"} or the
    same as selector parameters: restart the filter at that world pose."""
    if body:
        m = PoseResetMsg.model_validate_json(body)
    else:
        m = PoseResetMsg.model_validate(params)
    pose = Pose2(m.x_m, m.y_m, m.theta_rad)
    loop = st.loop
    assert loop is not None
    assert st.processor is not None
    proc = st.processor
    loop.call_soon_threadsafe(lambda: loop.run_in_executor(st.executor, proc.reset_pose, pose))
    log.info("pose reset requested", extra=pose_record(pose))
    return {"ok": True, "pose": pose_record(pose)}
