"""The recorded dual-scan file, its images, ``sonard replay`` and ``sonard plot scan``."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sonard.config import load_config
from sonard.dualscan.images import decode, encode_pgm, encode_png
from sonard.dualscan.scanfile import ScanFileError, iter_scans, sniff, write_scans
from sonard.maps import load_map
from sonard.sim.dualscan import ScanNoise, as_record, rectangular_room, simulate_scan

SONARD = [sys.executable, "-m", "sonard"]


def test_pgm_and_png_round_trip() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (17, 23)).astype(np.uint8)
    np.testing.assert_array_equal(decode(encode_pgm(img)), img)
    np.testing.assert_array_equal(decode(encode_png(img)), img)
    with_comment = b"P5\n# made by hand\n23 17\n255\n" + img.tobytes()
    np.testing.assert_array_equal(decode(with_comment), img)


def _write(tmp_path: Path, n: int = 1) -> Path:
    scene = rectangular_room()
    rng = np.random.default_rng(2)
    from sonard.config.dualscan import DualScannerConfig

    setup = DualScannerConfig().setup()
    scans = []
    for k in range(n):
        s = simulate_scan(scene, scene.positions[0], setup.scanner, ScanNoise(), rng,
                          setup.camera)
        scans.append(as_record(s, k, float(k)))
    path = tmp_path / "scans.jsonl"
    write_scans(path, scans)
    return path


def test_scan_file_round_trip(tmp_path: Path) -> None:
    path = _write(tmp_path)
    assert sniff(path)
    (rec, images), = list(iter_scans(path))
    assert rec.angles.size == 200
    assert len(images) == 20
    assert images[0][1].shape == (120, 320)
    first = json.loads(path.read_text().splitlines()[0])
    assert first["format"] == "sonard-dualscan"
    assert first["version"] == 1
    assert None in first["d1_m"]  # lost readings are null


def test_bad_scan_record_names_line_and_field(tmp_path: Path) -> None:
    path = _write(tmp_path)
    rec = json.loads(path.read_text().splitlines()[0])
    rec["d2_m"] = rec["d2_m"][:-1]
    bad = tmp_path / "bad.jsonl"
    bad.write_text(json.dumps(rec) + "\n")
    with pytest.raises(ScanFileError, match=r"bad.jsonl:1: d1_m: .*same non-zero length"):
        list(iter_scans(bad))
    rec = json.loads(path.read_text().splitlines()[0])
    rec["images"][0]["file"] = "missing.pgm"
    bad.write_text("\n" + json.dumps(rec) + "\n")
    with pytest.raises(ScanFileError, match=r"bad.jsonl:2: images\[0\].file"):
        list(iter_scans(bad))
    cfg = tmp_path / "c.toml"
    cfg.write_text("")
    r = subprocess.run([*SONARD, "replay", str(bad), "--config", str(cfg)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "bad.jsonl:2: images[0].file" in r.stderr


def test_replay_and_plot_a_dual_scan_file(tmp_path: Path) -> None:
    path = _write(tmp_path, n=2)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[mapping]\nfusion = "song-tang"\n[dual-scanner]\nseparation_m = 0.30\n')
    assert load_config(cfg).dual_scanner.camera.every_steps == 10
    out, mp = tmp_path / "r.jsonl", tmp_path / "m.json"
    r = subprocess.run([*SONARD, "replay", str(path), "--config", str(cfg), "--out", str(out),
                        "--map-out", str(mp)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "2 dual scans" in r.stderr
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(recs) == 2
    lines = recs[0]["lines"]
    assert len(lines) == 4
    assert {ln["method"] for ln in lines} == {"edkf"}
    rhos = sorted(round(ln["rho_m"], 2) for ln in lines)
    assert rhos == pytest.approx([1.2, 1.5, 1.6, 2.0], abs=0.02)
    assert recs[0]["rejections"]["accepted"] > 80
    assert len(recs[0]["boundaries_rad"]) == 4
    m = load_map(mp)
    assert len(m.segments) == 4  # the two scans' walls merged
    lens = sorted(math.dist(s.p1, s.p2) for s in m.segments)
    assert lens == pytest.approx([2.7, 2.7, 3.6, 3.6], abs=0.05)  # ends from the camera
    fig = tmp_path / "scan.png"
    r = subprocess.run([*SONARD, "plot", "scan", str(path), "--seq", "1", "--out", str(fig)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert fig.stat().st_size > 10000


def test_sim_dualscan_cli_writes_a_replayable_file(tmp_path: Path) -> None:
    out = tmp_path / "rect.jsonl"
    r = subprocess.run([*SONARD, "sim-dualscan", "rectangular", "--no-camera", "--seed", "3",
                        "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    (rec, images), = list(iter_scans(out))
    assert images == []
    assert rec.pose is not None
    r = subprocess.run([*SONARD, "sim-dualscan", "nowhere", "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
