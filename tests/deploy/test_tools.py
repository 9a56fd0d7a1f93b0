"""Tools that help: ``watch`` says where it connects and when nothing comes, queryables
answer a bad parameter with ``{"error": …}`` naming it, every subcommand's ``--help`` has a
description and an example, renamed options keep their old spelling for a release, the
zenoh.md subscriber example works as written, ``sonard faults prune`` keeps active faults."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sonard.bus.keys import Keys
from sonard.bus.pubsub import query_json
from sonard.bus.session import open_session
from sonard.cli import build_parser, main
from sonard.cli.help import walk
from sonard.config.daemon import ZenohConfig

ROOT = Path(__file__).resolve().parents[2]
SONARD = [sys.executable, "-m", "sonard"]


def sonard(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SONARD, *args], capture_output=True, text=True, timeout=timeout)


# -- watch -----------------------------------------------------------------------------------


def test_watch_says_where_it_connects_and_that_nobody_publishes(port: int) -> None:
    p = subprocess.Popen(
        [*SONARD, "watch", "pose", "--connect", f"tcp/127.0.0.1:{port}", "--wait-s", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert p.stderr is not None
    lines: list[str] = []
    end = time.monotonic() + 60
    while time.monotonic() < end and not any("no publisher" in ln for ln in lines):
        lines.append(p.stderr.readline())
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=15)
    text = "".join(lines)
    assert f"connecting to tcp/127.0.0.1:{port}" in text
    assert "sonard/robot/pose" in text
    assert "no publisher after 1 s" in text
    assert f"nothing answers at tcp/127.0.0.1:{port}" in text


# -- queryables ------------------------------------------------------------------------------


def test_every_queryable_answers_a_bad_parameter_naming_it(tmp_path: Path, port: int) -> None:
    cfg = tmp_path / "q.toml"
    cfg.write_text(
        f'[daemon]\nrobot_id = "q"\nfault_db = "{tmp_path / "f.sqlite3"}"\n'
        f'[serial]\nport = "emulator"\n[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n'
    )
    d = subprocess.Popen([*SONARD, "run", "--config", str(cfg)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    keys = Keys("q")
    s = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    try:
        ok: list[object] = []
        end = time.monotonic() + 60
        while time.monotonic() < end and not ok:
            ok = query_json(s, keys.map)
            time.sleep(0.2)
        assert ok
        assert "segments" in ok[0]  # type: ignore[operator]

        def err(sel: str) -> str:
            (reply,) = query_json(s, sel)
            assert isinstance(reply, dict), reply
            assert set(reply) == {"error"}, reply  # noqa: PT018
            return str(reply["error"])

        assert "parameter sensor='99'" in err(keys.faults + "?sensor=99")
        assert "parameter limit='abc'" in err(keys.faults + "?limit=abc")
        assert "parameter severity='bad'" in err(keys.faults + "?severity=bad")
        assert "parameter since_t='nan'" in err(keys.faults + "?since_t=nan")
        assert "unknown parameter 'sensors'" in err(keys.faults + "?sensors=5")
        assert "unknown parameter 'x'" in err(keys.map + "?x=1")
        assert "parameter x_m='abc'" in err(keys.pose_reset + "?x_m=abc;y_m=0;theta_rad=0")
        assert "parameter theta_rad" in err(keys.pose_reset + "?x_m=1;y_m=0")
        # no pose at all asks for a relocalisation, which needs a prior map (none here)
        assert err(keys.pose_reset).startswith("pose/reset: no pose given")
        # a good one still works, and sensor filters the history
        assert isinstance(query_json(s, keys.faults + "?sensor=5;limit=3")[0], list)
        reset = query_json(s, keys.pose_reset + "?x_m=1;y_m=2;theta_rad=0.5")
        assert reset == [{"ok": True, "pose": {"x_m": 1.0, "y_m": 2.0, "theta_rad": 0.5}}]
    finally:
        s.close()  # type: ignore[no-untyped-call]
        d.send_signal(signal.SIGTERM)
        d.communicate(timeout=20)
    assert d.returncode == 0


# -- help and option names -------------------------------------------------------------------


def _check_help(path: str, text: str) -> None:
    _, _, rest = text.partition("\n\n")
    description = rest.split("\n\n")[0]
    assert description, path
    assert not description.startswith(("positional", "options")), path
    hint = f"{path}: give it examples in HELP of sonard/cli/help.py"
    assert "examples:\n  sonard " + path.split()[0] in text, hint


def test_every_subcommand_help_has_a_description_and_an_example(
    capsys: pytest.CaptureFixture[str],
) -> None:
    paths = [path for path, _ in walk(build_parser())]
    assert {"run", "replay", "sim", "watch", "faults prune", "plot map"} <= set(paths)
    for path in paths:  # in-process: one interpreter start per command would take minutes
        with pytest.raises(SystemExit) as e:
            main([*path.split(), "--help"])
        assert e.value.code == 0
        _check_help(path, capsys.readouterr().out)
    for path in ("run", "faults prune"):  # and as typed
        p = sonard(*path.split(), "--help")
        assert p.returncode == 0, p.stderr
        _check_help(path, p.stdout)


def test_old_option_spellings_still_work_with_a_warning(tmp_path: Path) -> None:
    cycles = tmp_path / "c.jsonl"
    assert sonard("sim", "--scenario", "office", "--cycles", "3", "--out",
                  str(cycles)).returncode == 0
    cfg = str(ROOT / "config" / "xr4000.toml")
    for opt in ("--pose", "--reset-pose"):
        out = tmp_path / f"r{opt}.jsonl"
        p = sonard("replay", str(cycles), "--config", cfg, opt, "1,0.5,0", "--out", str(out),
                   "--quiet")
        assert p.returncode == 0, p.stderr
        assert len(out.read_text().splitlines()) == 3
        assert ("--reset-pose is now --pose" in p.stderr) == (opt == "--reset-pose")
    p = sonard("replay", str(cycles), "--config", cfg, "--pose", "x", "--quiet")
    assert p.returncode == 2
    assert "--pose: 'x'" in p.stderr


# -- zenoh.md --------------------------------------------------------------------------------


def _block_after(doc: str, marker: str) -> str:
    m = re.search(re.escape(marker) + r".*?```python\n(.*?)```", doc, re.S)
    assert m is not None, marker
    return m.group(1)


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare") or not shutil.which("ip"),
                    reason="needs root, unshare and ip for a private loopback")
@pytest.mark.timeout(450)
def test_the_zenoh_md_subscriber_example_works_as_written(tmp_path: Path) -> None:
    """Run as written (tcp/127.0.0.1:7447, robot "robot") against ``sonard run`` with no
    configuration, both in a private network namespace."""
    code = _block_after((ROOT / "docs" / "zenoh.md").read_text(), "## Subscribing")
    assert len(code.strip().splitlines()) == 3
    (tmp_path / "example.py").write_text(code)
    script = f"""
ip link set lo up
{sys.executable} -m sonard run 2> daemon.log > /dev/null &
daemon=$!
trap 'kill -INT $daemon 2>/dev/null' EXIT
for i in $(seq 900); do grep -q "first cycle processed" daemon.log && break; sleep 0.2; done
timeout 120 {sys.executable} -u example.py > out.txt 2> example.err &
example=$!
for i in $(seq 600); do [ "$(wc -l < out.txt)" -ge 3 ] && break; sleep 0.2; done
kill $example
kill -INT $daemon; wait $daemon
"""
    p = subprocess.Popen(["unshare", "--net", "sh", "-c", script], cwd=tmp_path,
                         start_new_session=True,
                         env={**os.environ, "STATE_DIRECTORY": str(tmp_path)})
    try:
        p.wait(timeout=400)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    out = (tmp_path / "out.txt").read_text().splitlines()
    assert len(out) >= 3, (tmp_path / "example.err").read_text()
    pose = json.loads(out[0])
    assert {"seq", "t", "t_mono", "source", "pose"} <= set(pose)
    assert pose["source"] == "emulator"
