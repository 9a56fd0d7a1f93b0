"""The recorded-cycle file's header record (format 2): written by the importers, skipped by
the reader, checked against the configuration by ``sonard replay``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sonard.config import load_config
from sonard.cycles.header import geometry_differences, header_record, read_header
from sonard.cycles.jsonl import iter_cycles
from sonard.errors import CycleFileError
from tests.conftest import CONFIG_DIR, ROOT
from tests.conftest import run_sonard as sonard

CYCLE = {"seq": 0, "t": 0.0, "echoes": [[0, 0, [2000.0]]]}


def write(path: Path, *recs: dict) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    return path


def test_header_round_trip_and_reader(tmp_path: Path) -> None:
    cfg = load_config(CONFIG_DIR / "scitos.toml")
    head = header_record({"kind": "test", "file": "x"}, cfg.sensors)
    f = write(tmp_path / "c.jsonl", head, CYCLE, {**CYCLE, "seq": 1, "t": 0.1})
    h = read_header(f)
    assert h is not None
    assert h.version == 2
    assert h.source["kind"] == "test"
    assert h.source["program"].startswith("sonard ")
    assert geometry_differences(h, cfg.sensors) == []
    assert [c.seq for c in iter_cycles(f, 24)] == [0, 1]
    assert read_header(write(tmp_path / "v1.jsonl", CYCLE)) is None  # version 1: no header
    other = load_config(CONFIG_DIR / "xr4000.toml").sensors
    diffs = geometry_differences(h, other)
    assert "cone_deg 30.0 in the recording, 60.0 configured" in diffs
    assert any(d.startswith("sensor 1 at (0.280, 0.075) m") for d in diffs)  # radius 0.29/0.25


def test_bad_headers(tmp_path: Path) -> None:
    newer = {"header": {"format": "sonard-cycles", "version": 3}}
    with pytest.raises(CycleFileError, match="header.version: 3 is newer"):
        list(iter_cycles(write(tmp_path / "a.jsonl", newer, CYCLE), 24))
    geo = {"header": {"version": 2, "sensors": {"count": 24, "cone_deg": -1}}}
    with pytest.raises(CycleFileError, match="header.sensors.cone_deg"):
        read_header(write(tmp_path / "b.jsonl", geo, CYCLE))
    late = write(tmp_path / "c.jsonl", CYCLE, {"header": {"version": 2}})
    with pytest.raises(CycleFileError, match=r"c.jsonl:2: seq: Field required"):
        list(iter_cycles(late, 24))


def test_replay_warns_on_other_geometry(tmp_path: Path) -> None:
    scitos = load_config(CONFIG_DIR / "scitos.toml")
    f = write(tmp_path / "c.jsonl", header_record({"kind": "test"}, scitos.sensors), CYCLE)
    r = sonard("replay", f, "--config", CONFIG_DIR / "scitos.toml", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr
    r = sonard("replay", f, "--config", CONFIG_DIR / "xr4000.toml", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr
    assert "disagrees with [sensors]" in r.stderr
    assert "cone_deg 30.0 in the recording, 60.0 configured" in r.stderr or "sensor 0" in r.stderr
    r = sonard("replay", write(tmp_path / "n.jsonl", {"header": {"version": 9}}, CYCLE),
               "--config", CONFIG_DIR / "xr4000.toml")
    assert r.returncode == 2
    assert "n.jsonl:1: header.version" in r.stderr


def test_importers_write_the_header(tmp_path: Path) -> None:
    out = tmp_path / "c.jsonl"
    excerpt = ROOT / "tests" / "data" / "aces-excerpt.log"
    assert sonard("import", "carmen", excerpt, "--out", out, "--quiet").returncode == 0
    h = read_header(out)
    assert h is not None
    assert h.sensors is None  # laser only
    assert h.laser is not None
    assert h.laser["front_offset_m"] == 0.0
    assert h.source["kind"] == "carmen"
    assert h.source["file"] == "aces-excerpt.log"
    table = tmp_path / "t.csv"
    table.write_text(",".join(["1.0"] * 24) + ",Move-Forward\n")
    cfg = CONFIG_DIR / "scitos.toml"
    assert sonard("import", "ranges", table, "--config", cfg, "--out", out).returncode == 0
    h = read_header(out)
    assert h is not None
    assert h.sensors is not None
    assert h.sensors["radius_m"] == 0.29
    assert h.source["kind"] == "ranges"
