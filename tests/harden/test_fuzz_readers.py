"""Property-based fuzzing of every reader (issue 17): recorded cycles (through ``sonard
replay``), configuration TOML (through ``sonard check-config``), map JSON, and the Zenoh
``odom`` / ``laser`` payloads. Whatever the input: exit 0 or 2, or a counted rejection —
never an exception; and what is accepted is finite and within the configured bounds."""

from __future__ import annotations

import contextlib
import io
import json
import math
import tempfile
import warnings
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from sonard.bus.payloads import InputValidator
from sonard.cli import main
from sonard.config import load_config
from sonard.config.model import SonardConfig
from sonard.cycles.bounds import InputBounds
from sonard.errors import MapFileError
from sonard.maps import load_map
from tests.conftest import CONFIG_DIR

XR = str(CONFIG_DIR / "xr4000.toml")
FUZZ = settings(
    max_examples=60, deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

numbers = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e300, -1e300, 65535, 65536, 1e-320, 0.25]),
)
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8))
json_values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=20,
)


def dumps(v: Any) -> str:
    return json.dumps(v, allow_nan=True)  # NaN / Infinity literals as a sloppy writer emits


def quiet_main(*args: str) -> int:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy warning leaking out is a failure too
        code = main(list(args))
    assert "Traceback" not in err.getvalue()
    return code


# -- recorded cycles -------------------------------------------------------------------------

GOOD_CYCLE: dict[str, Any] = {
    "seq": 3, "t": 1.5, "odom": {"x_m": 0.1, "y_m": 0.0, "theta_rad": 0.0},
    "sensor_ok": [True] * 24,
    "echoes": [[0, 0, [2900.0, 6000.0]], [0, 1, [3000.0]], [1, 1, [3100.0]], [2, 2, []]],
    "laser": {"angle_min_rad": -3.14, "angle_increment_rad": 0.5, "ranges_m": [1.0, None, 2.5]},
}


@st.composite
def mutated_cycle(draw: st.DrawFn) -> str:
    rec: Any = json.loads(json.dumps(GOOD_CYCLE))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from([
            ("seq",), ("t",), ("odom", "x_m"), ("odom", "theta_rad"), ("odom",), ("sensor_ok",),
            ("echoes",), ("echoes", 0), ("echoes", 1, 0), ("echoes", 1, 1), ("echoes", 0, 2),
            ("echoes", 0, 2, 0), ("laser",), ("laser", "angle_increment_rad"),
            ("laser", "angle_min_rad"), ("laser", "ranges_m"), ("laser", "ranges_m", 1),
        ]))
        node = rec
        for k in path[:-1]:
            node = node[k] if isinstance(node, (dict, list)) and _has(node, k) else None
            if node is None:
                break
        if node is not None and isinstance(node, (dict, list)) and _has(node, path[-1]):
            node[path[-1]] = draw(json_values)
    return dumps(rec)


def _has(node: Any, k: Any) -> bool:
    return (isinstance(node, dict) and k in node) or (
        isinstance(node, list) and isinstance(k, int) and k < len(node)
    )


cycle_lines = st.one_of(
    mutated_cycle(),
    json_values.map(dumps),
    st.binary(max_size=60).map(lambda b: b.decode("latin-1")),
    st.just("[" * 5000 + "]" * 5000),
)


@FUZZ
@given(st.lists(cycle_lines, min_size=1, max_size=4), st.booleans())
def test_fuzz_replay_cycles_exit_0_or_2_never_an_exception(lines: list[str], skip: bool) -> None:
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "c.jsonl"
        f.write_bytes(b"".join(x.encode("utf-8", "surrogateescape") + b"\n" for x in lines))
        out = Path(d) / "r.jsonl"
        args = ["replay", str(f), "--config", XR, "--quiet", "--out", str(out)]
        code = quiet_main(*args, *(["--skip-bad"] if skip else []))
        assert code in (0, 2)
        if skip:
            assert code == 0
        if code == 0:
            for rec in map(json.loads, out.read_text().splitlines()):
                assert math.isfinite(rec["t"])


# -- configuration TOML ----------------------------------------------------------------------


def _leaf_keys(model: type[BaseModel], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for name, f in model.model_fields.items():
        sub = f.annotation
        if isinstance(sub, type) and issubclass(sub, BaseModel):
            out += _leaf_keys(sub, (*prefix, name))
        else:
            out.append((*prefix, name))
    return out


KEYS = [k for k in _leaf_keys(SonardConfig) if len(k) >= 2 and "mount" not in k]


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


toml_scalars = st.one_of(
    st.booleans(), st.integers(-(2**40), 2**40), st.floats(), st.text(max_size=6),
)
toml_values = st.one_of(toml_scalars, st.lists(toml_scalars, max_size=4))


@FUZZ
@given(
    st.lists(st.tuples(st.sampled_from(KEYS), toml_values), min_size=1, max_size=5),
    st.binary(max_size=40),
)
def test_fuzz_check_config_exit_0_or_2_and_accepted_values_are_finite(
    entries: list[tuple[tuple[str, ...], Any]], junk: bytes
) -> None:
    tables: dict[tuple[str, ...], dict[str, Any]] = {}
    for key, value in entries:
        tables.setdefault(key[:-1], {})[key[-1]] = value
    text = "".join(
        f"[{'.'.join(t)}]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in kv.items())
        for t, kv in tables.items()
    )
    with tempfile.TemporaryDirectory() as d:
        for content in (text.encode(), junk):
            f = Path(d) / "c.toml"
            f.write_bytes(content)
            code = quiet_main("check-config", str(f))
            assert code in (0, 2)
            if code == 0:
                _assert_finite(load_config(f).model_dump())


def _assert_finite(v: Any) -> None:
    if isinstance(v, float):
        assert math.isfinite(v)
    elif isinstance(v, dict):
        for x in v.values():
            _assert_finite(x)
    elif isinstance(v, (list, tuple)):
        for x in v:
            _assert_finite(x)


# -- map JSON --------------------------------------------------------------------------------

GOOD_MAP: dict[str, Any] = {
    "frame": "world",
    "segments": [
        {"p1": [0.0, 0.0], "p2": [4.0, 0.0]},
        {"p1": [4.0, 0.0], "p2": [4.0, 3.0], "reflectivity": 0.5, "observations": 3,
         "cov": [[0.01, 0.0], [0.0, 0.01]], "sonar_visible": False},
    ],
}


@st.composite
def mutated_map(draw: st.DrawFn) -> bytes:
    m: Any = json.loads(json.dumps(GOOD_MAP))
    seg = m["segments"][draw(st.integers(0, 1))]
    key = draw(
        st.sampled_from(["p1", "p2", "reflectivity", "observations", "cov", "laser_visible"])
    )
    if draw(st.booleans()) and isinstance(seg.get(key), list):
        seg[key][draw(st.integers(0, 1))] = draw(json_values)
    else:
        seg[key] = draw(json_values)
    return dumps(m).encode()


@FUZZ
@given(st.one_of(mutated_map(), json_values.map(lambda v: dumps(v).encode()), st.binary()))
def test_fuzz_map_file_is_a_map_or_a_map_file_error(content: bytes) -> None:
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "m.json"
        f.write_bytes(content)
        try:
            m = load_map(f)
        except MapFileError:
            return
        for s in m.segments:
            assert all(math.isfinite(v) for v in (*s.p1, *s.p2))
            assert 0.0 <= s.reflectivity <= 1.0


# -- Zenoh odom and laser payloads -----------------------------------------------------------

GOOD_ODOM = {"t": 1.0, "x_m": 0.5, "y_m": -0.2, "theta_rad": 0.1}
GOOD_LASER = {"t": 1.0, "angle_min_rad": -3.1, "angle_increment_rad": 0.1,
              "ranges_m": [1.0, None, 2.0, 0.0]}


@st.composite
def mutated_payload(draw: st.DrawFn, good: dict[str, Any]) -> bytes:
    d: Any = json.loads(json.dumps(good))
    key = draw(st.sampled_from(sorted(d)))
    if key == "ranges_m" and draw(st.booleans()):
        d[key] = draw(st.lists(st.one_of(st.none(), numbers, st.booleans()), max_size=50))
    else:
        d[key] = draw(json_values)
    return dumps(d).encode()


def payloads(good: dict[str, Any]) -> st.SearchStrategy[bytes]:
    return st.one_of(
        mutated_payload(good), json_values.map(lambda v: dumps(v).encode()), st.binary(),
        st.just(b"[" * 100_000),
    )


@FUZZ
@given(st.lists(payloads(GOOD_ODOM), max_size=6), st.lists(payloads(GOOD_LASER), max_size=6))
def test_fuzz_zenoh_odom_and_laser_payloads_are_accepted_or_counted(
    odoms: list[bytes], lasers: list[bytes]
) -> None:
    b = InputBounds(laser_max_beams=40)
    v = InputValidator(b)
    for k, p in enumerate(odoms, start=1):
        m = v.odom(p)
        assert v.accepted["odom"] + v.rejected["odom"] == k
        if m is not None:
            for x in (m.t, m.x_m, m.y_m, m.theta_rad):
                assert type(x) is float
                assert math.isfinite(x)
    for k, p in enumerate(lasers, start=1):
        m2 = v.laser(p)
        assert v.accepted["laser"] + v.rejected["laser"] == k
        if m2 is not None:
            r = m2.scan.ranges
            assert r.shape[0] <= 40
            assert m2.angle_increment_rad > 0.0
            ok = r[~(r != r)]
            assert ((ok >= 0.0) & (ok <= b.laser_range_max_m)).all()
    assert sum(v.kinds.values()) == v.rejected["odom"] + v.rejected["laser"]
    # the good ones still pass
    assert v.odom(json.dumps(GOOD_ODOM).encode()) is not None
    assert v.laser(json.dumps(GOOD_LASER).encode()) is not None
