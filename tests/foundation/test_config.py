"""Configuration: shipped files validate; every kind of bad configuration exits 2 naming it."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from sonard.config import load_config
from sonard.errors import ConfigError
from tests.conftest import CONFIG_DIR, ROOT


def sonard(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sonard", *args],
        capture_output=True, text=True, timeout=60, cwd=ROOT, check=False,
    )


@pytest.mark.parametrize("name", ["xr4000.toml", "maid.toml"])
def test_shipped_configs_are_valid(name: str) -> None:
    cfg = load_config(CONFIG_DIR / name)
    assert cfg.sensors.ring().count == 24


def test_check_config_exits_0_on_xr4000() -> None:
    r = sonard("check-config", "config/xr4000.toml")
    assert r.returncode == 0, r.stderr
    assert "168 echo paths" in r.stdout
    assert "60°, 45°, 30°, 15°" in r.stdout


def test_maid_mounts_are_in_periphery_order() -> None:
    ring = load_config(CONFIG_DIR / "maid.toml").sensors.ring()
    import numpy as np

    steps = np.degrees(np.diff(np.unwrap(ring.headings)))
    assert np.all(steps >= 0.0)
    assert np.all(steps <= 22.5 + 1e-9)


BAD = [
    ("unknown key", "[sensors]\ncount = 24\nbogus_key = 1\n", "sensors.bogus_key", "unknown key"),
    ("unknown section", "[sensorz]\ncount = 24\n", "sensorz", "unknown key"),
    ("wrong type", '[sensors]\ncount = "many"\n', "sensors.count", "integer"),
    ("out of range", "[sensors]\ncount = 40\n", "sensors.count", "32"),
    ("negative period", "[daemon]\ncycle_period_s = -0.25\n", "daemon.cycle_period_s", "greater"),
    ("cones never overlap", "[sensors]\ncone_deg = 12.0\nneighbors = 3\n", "sensors.neighbors",
     "never overlap"),
    ("range inverted", "[sensors]\nrange_min_m = 2.5\n", "sensors.range_min_m", "not below"),
    ("count vs mounts", "[sensors]\ncount = 3\n[[sensors.mount]]\nx_m = 0\ny_m = 0\n"
     "heading_deg = 0\n", "sensors.count", "disagrees"),
    ("mount missing field", "[[sensors.mount]]\nx_m = 0\ny_m = 0\n",
     "sensors.mount[0].heading_deg", "required"),
    ("bad zenoh mode", '[zenoh]\nmode = "router"\n', "zenoh.mode", "peer"),
    ("bad toml", "[sensors\ncount = 1\n", "(file)", "TOML"),
    ("neighbours vs count", "[sensors]\ncount = 3\nneighbors = 3\n", "sensors.neighbors",
     "sensor count"),
]


@pytest.mark.parametrize(("label", "text", "key", "reason"), BAD, ids=[b[0] for b in BAD])
def test_bad_config_names_key(tmp_path: Path, label: str, text: str, key: str, reason: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert e.value.key == key, str(e.value)
    assert reason in e.value.reason
    assert str(f) in str(e.value)


@pytest.mark.parametrize(("label", "text", "key", "reason"), BAD, ids=[b[0] for b in BAD])
def test_check_config_exits_2_naming_key(
    tmp_path: Path, label: str, text: str, key: str, reason: str
) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    r = sonard("check-config", str(f))
    assert r.returncode == 2
    assert key in r.stderr
    assert str(f) in r.stderr
    assert reason in r.stderr


def test_missing_file_exits_2(tmp_path: Path) -> None:
    r = sonard("check-config", str(tmp_path / "nope.toml"))
    assert r.returncode == 2
    assert "nope.toml" in r.stderr


def test_cli_help_and_version() -> None:
    r = sonard("--help")
    assert r.returncode == 0
    for cmd in ("run", "replay", "record", "check-config"):
        assert cmd in r.stdout
    v = sonard("--version")
    assert v.returncode == 0
    assert v.stdout.startswith("sonard ")


def test_pose_values_may_start_with_a_minus(tmp_path: Path) -> None:
    out = tmp_path / "c.jsonl"
    r = sonard("sim", "--scenario", "office", "--pose", "-0.5,0.1,-1.0", "--cycles", "1",
               "--noise", "off", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_text().count("\n") == 1


GEN_DOC = ROOT / "tools" / "gen_config_doc.py"


def test_configuration_doc_is_up_to_date() -> None:
    r = subprocess.run([sys.executable, str(GEN_DOC), "--check"], capture_output=True, text=True,
                       timeout=60, cwd=ROOT, check=False)
    assert r.returncode == 0, r.stderr


def test_every_config_key_has_a_meaning() -> None:
    tool = runpy.run_path(str(GEN_DOC))  # __name__ is not "__main__": main() does not run
    rows = tool["rows"](tool["SonardConfig"], "")
    assert len(rows) > 100  # the whole tree was walked
    missing = [key for key, _type, _default, meaning in rows if not meaning.strip()]
    assert missing == [], f"keys without a meaning (add a trailing # comment): {missing}"
