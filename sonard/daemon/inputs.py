"""Input tasks: the ``odom`` and ``laser`` subscribers (validated, latest kept), and the
embedded emulator's odometry going out on ``odom``."""

from __future__ import annotations

import time

from sonard.bus.pubsub import Subscription
from sonard.daemon.state import DaemonState, pose_record
from sonard.geometry.pose import Pose2


def publish_odom(st: DaemonState, t: float, pose: Pose2) -> None:
    """Embedded emulator: its odometry goes out on ``odom`` like a wheelchair's would, on
    the bus clock (``t`` UTC wall clock, ``t_mono`` monotonic; ``t_sim`` the emulator's)."""
    stamp, mono = time.time(), time.monotonic()
    # into the history now, in the loop step that wrote the cycle's frame: through Zenoh it
    # would often arrive after the reader took the frame (a cycle of lag); the copy that comes
    # back on the subscription is known by its stamp and skipped
    st.odom_history.add(mono, pose)
    st.own_odom_stamps.append(stamp)
    if st.pubs is not None:
        st.pubs.put(
            "odom",
            {
                "t": stamp,
                "t_mono": mono,
                "t_sim": t,
                "source": "emulator",
                **pose_record(pose),
            },
        )


async def odom_in(st: DaemonState) -> None:
    assert st.session is not None
    async with Subscription(st.session, st.keys.odom, maxsize=64) as sub:
        st.subscriptions["odom"] = sub  # its drops show in status
        async for r in sub:
            m = st.validator.odom(r.payload)
            if m is not None:
                st.odom = m
                if m.t not in st.own_odom_stamps:  # the embedded emulator's, added already
                    st.odom_history.add(r.mono, m.pose)


async def laser_in(st: DaemonState) -> None:
    assert st.session is not None
    async with Subscription(st.session, st.keys.laser, maxsize=8) as sub:
        st.subscriptions["laser"] = sub
        async for r in sub:
            m = st.validator.laser(r.payload)
            if m is not None:
                st.laser = (r.mono, m.scan)
