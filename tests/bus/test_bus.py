"""The Zenoh bus on real loopback sessions (peer mode, explicit endpoints, no multicast)."""

from __future__ import annotations

import asyncio
import json

import pytest
import zenoh

from sonard.bus.codec import decode, encode
from sonard.bus.keys import Keys
from sonard.bus.payloads import InputValidator
from sonard.bus.pubsub import Publishers, Subscription, declare_json_queryable, query_json
from sonard.bus.session import open_session, zenoh_config
from sonard.config.daemon import ZenohConfig
from sonard.errors import ConfigError


def pair(port: int) -> tuple[zenoh.Session, zenoh.Session]:
    a = open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    b = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    return a, b


def test_keys_follow_spec_section_6() -> None:
    k = Keys("wc1")
    assert k.lines == "sonard/wc1/lines"
    assert k.safety_stop == "sonard/wc1/safety/stop"
    assert k.odom == "sonard/wc1/odom"
    assert k.all == "sonard/wc1/**"
    assert k.name_of("sonard/wc1/safety/stop") == "safety/stop"


def test_config_defaults_disable_multicast_and_use_endpoints(port: int) -> None:
    conf = zenoh_config(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == [f"tcp/127.0.0.1:{port}"]
    assert json.loads(conf.get_json("mode")) == "peer"


def test_port_in_use_is_an_environmental_error(port: int) -> None:
    # another process holding the port is the machine's state, not the configuration (exit 1)
    from sonard.errors import EnvironmentalError

    a = open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    try:
        with pytest.raises(EnvironmentalError, match="cannot open a Zenoh session"):
            open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    finally:
        a.close()


def test_bad_config_file_is_a_config_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "z.json5"
    bad.write_text("{ this is not json5 ")
    with pytest.raises(ConfigError, match="z.json5"):
        open_session(ZenohConfig(config_file=str(bad)))


def test_config_file_is_the_base(tmp_path, port: int) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "z.json5"
    f.write_text("{ scouting: { multicast: { enabled: false } }, adminspace: { enabled: true } }")
    conf = zenoh_config(ZenohConfig(config_file=str(f), listen=[f"tcp/127.0.0.1:{port}"]))
    assert json.loads(conf.get_json("adminspace/enabled")) is True
    assert json.loads(conf.get_json("listen/endpoints")) == [f"tcp/127.0.0.1:{port}"]


def test_codec_nan_becomes_null() -> None:
    import numpy as np

    assert decode(encode({"a": float("nan"), "b": np.float64(1.5), "c": np.arange(2)})) == {
        "a": None,
        "b": 1.5,
        "c": [0, 1],
    }


async def test_publish_subscribe_in_order(port: int) -> None:
    a, b = pair(port)
    keys = Keys("t")
    try:
        async with Subscription(b, keys.all) as sub:
            await asyncio.sleep(0.3)  # let the subscription propagate
            pubs = Publishers(a, keys)
            for i in range(50):
                pubs.put("pose", {"seq": i})
            got = [(await sub.get(2.0)) for _ in range(50)]
        assert [r.json()["seq"] for r in got] == list(range(50))
        assert {r.key for r in got} == {"sonard/t/pose"}
        assert pubs.published["pose"] == 50
    finally:
        a.close()
        b.close()


async def test_subscription_drops_oldest_when_full(port: int) -> None:
    a, b = pair(port)
    try:
        sub = Subscription(b, "x/**", maxsize=5).open()
        await asyncio.sleep(0.3)
        for i in range(20):
            a.put("x/y", str(i).encode())
        await asyncio.sleep(0.5)  # the callbacks land while nobody consumes
        items = [int((await sub.get(1.0)).payload) for _ in range(5)]
        sub.close()
        assert items == list(range(15, 20))
        assert sub.dropped == 15
    finally:
        a.close()
        b.close()


async def test_queryable_replies_json_and_errors(port: int) -> None:
    a, b = pair(port)
    try:

        def handler(params: dict[str, str], body: bytes | None) -> object:
            if "fail" in params:
                raise ValueError("asked to fail")
            return {"n": int(params.get("n", "0")), "body": None if body is None else body.decode()}

        q = declare_json_queryable(a, "sonard/t/map", handler)
        await asyncio.sleep(0.3)
        assert await asyncio.to_thread(query_json, b, "sonard/t/map?n=3") == [
            {"n": 3, "body": None}
        ]
        assert await asyncio.to_thread(query_json, b, "sonard/t/map?fail=1") == [
            {"error": "asked to fail"}
        ]
        q.undeclare()
    finally:
        a.close()
        b.close()


def test_validator_counts_bad_payloads() -> None:
    v = InputValidator()
    ok = v.odom(b'{"t": 1.0, "x_m": 1, "y_m": 2, "theta_rad": 0.5, "extra": 1}')
    assert ok is not None
    assert ok.pose.y == 2.0
    assert v.odom(b"not json") is None
    assert v.odom(b'{"t": 1.0, "x_m": 1}') is None
    assert v.odom(b'{"t": 1.0, "x_m": NaN, "y_m": 0, "theta_rad": 0}') is None
    assert v.odom(b"\xff\xfe") is None
    assert v.rejected["odom"] == 4
    assert v.accepted["odom"] == 1
    scan = v.laser(
        b'{"t": 0, "angle_min_rad": -3.14, "angle_increment_rad": 0.1,'
        b' "ranges_m": [1.0, null, 2.0]}'
    )
    assert scan is not None
    import math

    assert math.isnan(scan.scan.ranges[1])
    bad = b'{"t": 0, "angle_min_rad": 0, "angle_increment_rad": -1, "ranges_m": [1]}'
    assert v.laser(bad) is None
    assert v.rejected["laser"] == 1
